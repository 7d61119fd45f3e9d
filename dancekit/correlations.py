"""Music-to-motion correlation coefficients (paper 4.1, METHOD.md step 4).

For a motion segment with features ``Fm (6, 132)`` over its 6 windows and a
music segment with ``Fa (6, 38)``, the coefficient of motion feature ``p`` and
music feature ``q`` is the Pearson correlation over the 6 windows of
``Fm[:, p]`` and ``Fa[:, q]``: 132 x 38 = 5016 coefficients, flattened
p-major: **index = p * 38 + q** (names from :func:`correlation_names`).

Computation: each feature is standardised over the windows once,
``z = (x - mean) / ||x - mean||`` (so ``r = sum_k z_m z_a``), and every
coefficient is then a sum of 6 products (einsum/matmul; no loop over pairs).

Constant signals: a feature whose standard deviation over the windows is at
most ``1e-6 * max|x| + 1e-12`` (constant up to float32 rounding) has z = 0,
so every coefficient involving it is **0** (no correlation), never NaN.

Cross correlations for synthesis (every music segment against every motion
segment) are ``(n, W, 5016)``, too large for real sizes:
:func:`iter_correlations_cross` computes only the selected coefficient columns
and yields chunks over music segments; :func:`correlations_cross_opencl` does
the same stage with OpenCL (one work item per output element).
"""
from __future__ import annotations

from typing import Iterator

import numpy as np

from dancekit.errors import ArgumentError
from dancekit.opencl import build_on_usable_device, import_pyopencl

__all__ = [
    "N_MOTION", "N_MUSIC", "N_COEFFICIENTS", "standardise", "correlation_names", "correlations",
    "correlations_cross", "iter_correlations_cross", "correlations_cross_selected",
    "correlations_cross_opencl",
]

N_MOTION = 132
N_MUSIC = 38
N_COEFFICIENTS = N_MOTION * N_MUSIC

_RTOL = 1e-6
_ATOL = 1e-12


def standardise(features: np.ndarray) -> np.ndarray:
    """Centre each feature over the windows and scale it to unit norm.

    Parameters
    ----------
    features : np.ndarray, shape (S, 6, K)
        Per-window features of S segments (any window count >= 2).

    Returns
    -------
    np.ndarray, shape (S, 6, K), float64
        ``z`` with ``sum_k z[s, k, f] ** 2 == 1``, or all 0 for a feature that
        is constant over the windows (see the module docstring).
    """
    x = np.asarray(features, dtype=np.float64)
    if x.ndim != 3 or x.shape[1] < 2:
        raise ArgumentError(f"features have shape {x.shape}; expected (segments, windows >= 2, K)")
    if not np.all(np.isfinite(x)):
        raise ArgumentError("features hold NaN or infinite values; check the feature extraction")
    c = x - x.mean(axis=1, keepdims=True)
    norm = np.sqrt((c * c).sum(axis=1, keepdims=True))
    std = norm / np.sqrt(x.shape[1])
    constant = std <= _RTOL * np.abs(x).max(axis=1, keepdims=True) + _ATOL
    return np.where(constant, 0.0, c / np.where(constant, 1.0, norm))


def correlation_names(motion_names=None, music_names=None) -> list[str]:
    """Names of the 5016 coefficients, ``"<motion feature>~<music feature>"``, p-major."""
    if motion_names is None:
        from dancekit.feature.motion import MOTION_FEATURE_NAMES as motion_names
    if music_names is None:
        from dancekit.feature.music import MUSIC_FEATURE_NAMES as music_names
    return [f"{p}~{q}" for p in motion_names for q in music_names]


def _check_pair(motion_feats, music_feats):
    m = np.asarray(motion_feats)
    a = np.asarray(music_feats)
    if m.ndim != 3 or a.ndim != 3 or m.shape[1] != a.shape[1]:
        raise ArgumentError(f"motion features {m.shape} and music features {a.shape} must be "
                            "(segments, windows, K) with the same number of windows")
    return m, a


def correlations(motion_feats: np.ndarray, music_feats: np.ndarray) -> np.ndarray:
    """Correlation coefficients of paired segments (pair i: motion i with music i).

    Parameters
    ----------
    motion_feats : np.ndarray, shape (A, 6, 132)
    music_feats : np.ndarray, shape (A, 6, 38)

    Returns
    -------
    np.ndarray, shape (A, 132 * 38), float32
        ``out[i, p * 38 + q]`` = Pearson r over the windows of motion feature p
        and music feature q of pair i (0 where either is constant).
    """
    m, a = _check_pair(motion_feats, music_feats)
    if m.shape[0] != a.shape[0]:
        raise ArgumentError(f"{m.shape[0]} motion segments but {a.shape[0]} music segments: "
                            "correlations pairs row i with row i; use correlations_cross for all pairs")
    zm, za = standardise(m), standardise(a)
    r = np.einsum("ikp,ikq->ipq", zm, za, optimize=True)
    return r.reshape(m.shape[0], -1).astype(np.float32)


def correlations_cross(motion_feats: np.ndarray, music_feats: np.ndarray) -> np.ndarray:
    """All coefficients of every music segment against every motion segment.

    Parameters
    ----------
    motion_feats : np.ndarray, shape (W, 6, 132)
    music_feats : np.ndarray, shape (n, 6, 38)

    Returns
    -------
    np.ndarray, shape (n, W, 132 * 38), float32
        ``out[j, w]`` equals ``correlations(motion[w], music[j])``. Memory is
        ``n * W * 5016 * 4`` bytes: for real sizes use
        :func:`iter_correlations_cross` with the selected coefficients.
    """
    m, a = _check_pair(motion_feats, music_feats)
    zm, za = standardise(m).astype(np.float32), standardise(a).astype(np.float32)
    # (n, k, q) x (W, k, p) -> (n, W, p, q) as one matmul over the window axis
    n, K, Q = za.shape
    W, _, P = zm.shape
    lhs = zm.transpose(0, 2, 1).reshape(W * P, K)               # (W*P, k)
    rhs = za.transpose(1, 0, 2).reshape(K, n * Q)               # (k, n*Q)
    r = (lhs @ rhs).reshape(W, P, n, Q).transpose(2, 0, 1, 3)
    return np.ascontiguousarray(r).reshape(n, W, P * Q)


def _selected_columns(selected, n_motion: int, n_music: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    sel = np.asarray(selected, dtype=np.int64).reshape(-1)
    if sel.size == 0:
        raise ArgumentError("no coefficients selected; select at least one correlation coefficient")
    if np.any(sel < 0) or np.any(sel >= n_motion * n_music):
        raise ArgumentError(f"selected coefficients must lie in 0..{n_motion * n_music - 1}")
    return sel, sel // n_music, sel % n_music


def _selected_standardised(motion_feats, music_feats, selected):
    m, a = _check_pair(motion_feats, music_feats)
    _, p, q = _selected_columns(selected, m.shape[2], a.shape[2])
    # standardising is per column, so select first (cheaper), then standardise
    zm = np.ascontiguousarray(standardise(m[:, :, p]), dtype=np.float32)   # (W, k, K)
    za = np.ascontiguousarray(standardise(a[:, :, q]), dtype=np.float32)   # (n, k, K)
    return zm, za


def iter_correlations_cross(motion_feats: np.ndarray, music_feats: np.ndarray, selected,
                            chunk: int = 64) -> Iterator[np.ndarray]:
    """Selected cross coefficients, in chunks of music segments.

    Parameters
    ----------
    motion_feats : np.ndarray, shape (W, 6, 132)
    music_feats : np.ndarray, shape (n, 6, 38)
    selected : array of int, shape (K,)
        Coefficient indices ``p * 38 + q`` (e.g. the mRMR selection).
    chunk : int
        Music segments per block.

    Yields
    ------
    block : np.ndarray, shape (n_chunk, W, K), float32
        Music segments ``i * chunk .. i * chunk + n_chunk - 1`` for the i-th
        block (``n_chunk = chunk`` except for the last block):
        ``block[j, w, s] = correlations(motion[w], music[i * chunk + j])[selected[s]]``.
    """
    zm, za = _selected_standardised(motion_feats, music_feats, selected)
    chunk = max(1, int(chunk))
    for s in range(0, za.shape[0], chunk):
        e = min(za.shape[0], s + chunk)
        yield np.einsum("jks,wks->jws", za[s:e], zm)


def correlations_cross_selected(motion_feats: np.ndarray, music_feats: np.ndarray, selected,
                                chunk: int = 64, out: np.ndarray | None = None) -> np.ndarray:
    """All selected cross coefficients at once: shape (n, W, K), float32.

    Same values as the blocks of :func:`iter_correlations_cross`, written into
    ``out`` (a C-contiguous float32 ``(n, W, K)`` array to reuse) if given.
    """
    zm, za = _selected_standardised(motion_feats, music_feats, selected)
    out = _output(out, (za.shape[0], zm.shape[0], zm.shape[2]))
    chunk = max(1, int(chunk))
    for s in range(0, za.shape[0], chunk):
        e = min(za.shape[0], s + chunk)
        np.einsum("jks,wks->jws", za[s:e], zm, out=out[s:e])
    return out


def _output(out, shape):
    if out is None:
        return np.empty(shape, dtype=np.float32)
    if out.shape != shape or out.dtype != np.float32 or not out.flags.c_contiguous:
        raise ArgumentError(f"out must be a C-contiguous float32 array of shape {shape}")
    return out


# ----------------------------------------------------------------------------- OpenCL

_KERNEL_SOURCE = r"""
/* One work item per (motion segment w, music segment j); it writes the K
   selected coefficients out[j, w, :], each a sum over the NWIN windows. */
__kernel void cross_correlate(__global const float *zm,   /* (W, NWIN, K) */
                              __global const float *za,   /* (n, NWIN, K) */
                              __global float *out,        /* (n, W, K)    */
                              const int W, const int K)
{
    const int w = get_global_id(0);
    const int j = get_global_id(1);
    if (w >= W) return;
    const __global float *m = zm + (size_t)w * NWIN * K;
    const __global float *a = za + (size_t)j * NWIN * K;
    __global float *o = out + ((size_t)j * W + w) * K;
    for (int s = 0; s < K; ++s) {
        float acc = 0.0f;
        for (int k = 0; k < NWIN; ++k)
            acc += m[k * K + s] * a[k * K + s];
        o[s] = acc;
    }
}
"""

_PROGRAMS: dict = {}


def _opencl():
    return import_pyopencl("the OpenCL correlation path")


def opencl_context():
    """An OpenCL context chosen without prompting: ``PYOPENCL_CTX`` when set (pyopencl's
    own rule), else the first device that builds the correlation kernel
    (:func:`dancekit.opencl.build_on_usable_device`)."""
    ctx, _ = build_on_usable_device(_opencl(), _KERNEL_SOURCE, ["-DNWIN=1"],
                                    what="the OpenCL correlation path")
    return ctx


def _program(ctx, n_windows: int):
    key = (ctx.int_ptr, n_windows)
    prg = _PROGRAMS.get(key)
    if prg is None:
        cl = _opencl()
        prg = cl.Program(ctx, _KERNEL_SOURCE).build(options=[f"-DNWIN={n_windows}"])
        _PROGRAMS[key] = prg
    return prg


_CONTEXT = None


def correlations_cross_opencl(motion_feats: np.ndarray, music_feats: np.ndarray, selected,
                              ctx=None, out: np.ndarray | None = None) -> np.ndarray:
    """Selected cross coefficients computed with OpenCL.

    Same result as :func:`correlations_cross_selected` (to float32 rounding,
    ~1e-6). Standardisation and column selection run in numpy; the (n, W, K)
    sums over the windows run on the device, one work item per (music,
    motion) pair. On a CPU device the kernel writes straight into the host
    array (``USE_HOST_PTR``); elsewhere the result is copied back.

    Parameters
    ----------
    motion_feats : np.ndarray, shape (W, 6, 132)
    music_feats : np.ndarray, shape (n, 6, 38)
    selected : array of int, shape (K,)
    ctx : pyopencl.Context, optional
        Default: a context made once by :func:`opencl_context` and reused.
    out : np.ndarray, shape (n, W, K), float32, optional
        C-contiguous array to write into (reuse it across calls).

    Returns
    -------
    np.ndarray, shape (n, W, K), float32

    Raises
    ------
    DancekitError
        pyopencl is not installed or there is no OpenCL device.
    """
    global _CONTEXT
    cl = _opencl()
    zm, za = _selected_standardised(motion_feats, music_feats, selected)
    W, nwin, K = zm.shape
    n = za.shape[0]
    out = _output(out, (n, W, K))
    if out.size == 0:
        return out
    if ctx is None:
        if _CONTEXT is None:
            _CONTEXT = opencl_context()
        ctx = _CONTEXT
    prg = _program(ctx, nwin)
    queue = cl.CommandQueue(ctx)
    mf = cl.mem_flags
    on_cpu = all(d.type & cl.device_type.CPU for d in ctx.devices)
    zm_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=zm)
    za_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=za)
    if on_cpu:
        out_buf = cl.Buffer(ctx, mf.WRITE_ONLY | mf.USE_HOST_PTR, hostbuf=out)
    else:
        out_buf = cl.Buffer(ctx, mf.WRITE_ONLY, out.nbytes)
    kernel = cl.Kernel(prg, "cross_correlate")
    kernel.set_args(zm_buf, za_buf, out_buf, np.int32(W), np.int32(K))
    cl.enqueue_nd_range_kernel(queue, kernel, (W, n), None)
    if on_cpu:
        # map/unmap makes the device's writes visible in ``out`` (no copy on PoCL)
        mapped, _ = cl.enqueue_map_buffer(queue, out_buf, cl.map_flags.READ, 0, out.shape, out.dtype)
        mapped.base.release(queue)
    else:
        cl.enqueue_copy(queue, out, out_buf)
    queue.finish()
    return out
