"""The OpenCL solver: one work-item per target motion segment per relaxation step.

The whole pass stays on the device: ``R`` and the weighted costs are uploaded
once, ``m`` kernels are enqueued on an in-order queue (ping-pong ``H``
buffers), and the back-pointers ``(m, w)`` are read once at the end. Dense
kernel: work-item ``b`` scans sources ``a`` ascending over column ``b`` of the
``[source, target]`` matrix (neighbouring work-items read neighbouring
addresses); sparse kernel: work-item ``b`` scans its CSR in-edges. Kernels only
add and compare float32 (no multiply, so no contraction to FMA), strict ``<``:
same path and cost as the numpy solver.

Device: ``PYOPENCL_CTX`` if set, else the first device that builds the kernels
(:func:`dancekit.opencl.build_on_usable_device`). Built once per process. Without pyopencl or a device,
:meth:`OpenCLSolver.solve_chain` raises a :class:`~dancekit.errors.DancekitError`
(this module still imports).
"""
from __future__ import annotations

import threading

import numpy as np

from dancekit.hookspecs import hookimpl
from dancekit.opencl import build_on_usable_device, import_pyopencl
from dancekit.plugins import ForwardPassSolver

cl = None  # pyopencl, imported by device() on first use (0.1 s a process that never asks for it saves)

KERNELS = r"""
__kernel void relax_dense(__global const float *H, __global const float *L,
                          __global const float *R, __global float *Hn,
                          __global int *back, const int w, const int k)
{
    const int b = get_global_id(0);
    if (b >= w) return;
    float best = INFINITY;
    int arg = 0;
    for (int a = 0; a < w; ++a) {
        const float v = H[a] + L[(size_t)a * w + b];
        if (v < best) { best = v; arg = a; }
    }
    Hn[b] = best + R[(size_t)k * w + b];
    back[(size_t)k * w + b] = arg;
}

__kernel void relax_sparse(__global const float *H, __global const long *indptr,
                           __global const int *sources, __global const float *costs,
                           __global const float *R, __global float *Hn,
                           __global int *back, const int w, const int k)
{
    const int b = get_global_id(0);
    if (b >= w) return;
    float best = INFINITY;
    int arg = 0;
    for (long e = indptr[b]; e < indptr[b + 1]; ++e) {
        const int a = sources[e];
        const float v = H[a] + costs[e];
        if (v < best) { best = v; arg = a; }
    }
    Hn[b] = best + R[(size_t)k * w + b];
    back[(size_t)k * w + b] = arg;
}
"""


class _Device:
    """A context, queue and built program (one per process)."""

    def __init__(self):
        self.ctx, self.program = build_on_usable_device(cl, KERNELS, what="the opencl solver")
        self.queue = cl.CommandQueue(self.ctx)
        self.dense = cl.Kernel(self.program, "relax_dense")
        self.sparse = cl.Kernel(self.program, "relax_sparse")
        self.name = ", ".join(d.name for d in self.ctx.devices)


_device: _Device | None = None
_lock = threading.Lock()  # kernel arguments are per kernel object: one pass at a time


def device() -> _Device:
    """The process-wide OpenCL device; raises DancekitError when none can be had."""
    global _device, cl
    if _device is None:
        if cl is None:
            cl = import_pyopencl("the opencl solver")
        _device = _Device()
    return _device


def _graph_buffers(dev: _Device, weighted):
    key = ("opencl", id(dev.ctx))
    bufs = weighted.solver_cache.get(key)
    if bufs is None:
        mf = cl.mem_flags
        ro = mf.READ_ONLY | mf.COPY_HOST_PTR
        if weighted.is_sparse:
            # a graph without edges still needs non-empty buffers
            src = weighted.in_sources if weighted.in_sources.size else np.zeros(1, np.int32)
            cost = weighted.in_costs if weighted.in_costs.size else np.zeros(1, np.float32)
            bufs = (cl.Buffer(dev.ctx, ro, hostbuf=np.ascontiguousarray(weighted.in_indptr, np.int64)),
                    cl.Buffer(dev.ctx, ro, hostbuf=np.ascontiguousarray(src, np.int32)),
                    cl.Buffer(dev.ctx, ro, hostbuf=np.ascontiguousarray(cost, np.float32)))
        else:
            bufs = (cl.Buffer(dev.ctx, ro, hostbuf=weighted.matrix),)
        weighted.solver_cache[key] = bufs
    return bufs


def forward_pass_opencl(H0, weighted, R_steps):
    """OpenCL forward relaxation with the signature of :func:`dancekit.solve.forward_pass_numpy`."""
    dev = device()
    R_steps = np.ascontiguousarray(R_steps, dtype=np.float32)
    m, w = R_steps.shape
    back = np.zeros((m, w), dtype=np.int32)
    H0 = np.ascontiguousarray(H0, dtype=np.float32)
    if m == 0:
        return H0.copy(), back
    mf = cl.mem_flags
    with _lock:
        graph = _graph_buffers(dev, weighted)
        Rb = cl.Buffer(dev.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=R_steps)
        Ha = cl.Buffer(dev.ctx, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=H0)
        Hb = cl.Buffer(dev.ctx, mf.READ_WRITE, H0.nbytes)
        Bb = cl.Buffer(dev.ctx, mf.WRITE_ONLY, back.nbytes)
        kern = dev.sparse if weighted.is_sparse else dev.dense
        size = (w,)
        for k in range(m):
            kern.set_args(Ha, *graph, Rb, Hb, Bb, np.int32(w), np.int32(k))
            cl.enqueue_nd_range_kernel(dev.queue, kern, size, None)
            Ha, Hb = Hb, Ha
        H = np.empty(w, dtype=np.float32)
        cl.enqueue_copy(dev.queue, H, Ha)
        cl.enqueue_copy(dev.queue, back, Bb)
        dev.queue.finish()
    return H, back


class OpenCLSolver(ForwardPassSolver):
    """DP on an OpenCL device (dense and sparse kernels)."""

    name = "opencl"
    description = "dynamic programme on an OpenCL device (pyopencl)"
    forward_pass = staticmethod(forward_pass_opencl)


@hookimpl
def dancekit_solvers():
    return [OpenCLSolver()]
