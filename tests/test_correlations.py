"""Music-to-motion correlation coefficients (paper 4.1)."""
from __future__ import annotations

import numpy as np
import pytest

from tests.datapaths import skip_or_fail

from dancekit.correlations import (
    N_COEFFICIENTS, correlation_names, correlations, correlations_cross,
    correlations_cross_opencl, correlations_cross_selected, iter_correlations_cross, standardise,
)
from dancekit.errors import ArgumentError
from dancekit.feature.motion import MOTION_FEATURE_NAMES
from dancekit.feature.music import MUSIC_FEATURE_NAMES
from dancekit.feature.normalise import fit_normaliser, normalise


def random_feats(rng, n, k):
    return rng.random((n, 6, k)).astype(np.float32)


def test_paired_equals_numpy_corrcoef_element_by_element():
    rng = np.random.default_rng(0)
    m, a = random_feats(rng, 3, 132), random_feats(rng, 3, 38)
    r = correlations(m, a)
    assert r.shape == (3, N_COEFFICIENTS) == (3, 5016) and r.dtype == np.float32
    for i in range(3):
        ref = np.corrcoef(m[i].T.astype(np.float64), a[i].T.astype(np.float64))[:132, 132:]
        np.testing.assert_allclose(r[i].reshape(132, 38), ref, atol=2e-6)
        # p-major flattening: index p * 38 + q
        p, q = 57, 11
        assert r[i, p * 38 + q] == pytest.approx(np.corrcoef(m[i, :, p], a[i, :, q])[0, 1], abs=2e-6)


def test_names_follow_the_flattening_order():
    names = correlation_names()
    assert len(names) == 5016 == len(set(names))
    assert names[5 * 38 + 7] == f"{MOTION_FEATURE_NAMES[5]}~{MUSIC_FEATURE_NAMES[7]}"


def test_constant_signals_give_zero():
    rng = np.random.default_rng(1)
    m, a = random_feats(rng, 2, 132), random_feats(rng, 2, 38)
    m[0, :, 3] = 0.7                         # constant motion feature
    a[1, :, 5] = 0.0                         # constant (zero) music feature
    a[0, :, 9] = np.float32(0.3)
    a[0, 2, 9] = np.nextafter(np.float32(0.3), np.float32(1))   # constant up to one float32 ulp
    r = correlations(m, a).reshape(2, 132, 38)
    assert np.all(np.isfinite(r))
    np.testing.assert_array_equal(r[0, 3, :], 0.0)
    np.testing.assert_array_equal(r[1, :, 5], 0.0)
    np.testing.assert_array_equal(r[0, :, 9], 0.0)
    # everything else is a real correlation, untouched
    ref = np.corrcoef(m[0, :, 4], a[0, :, 5])[0, 1]
    assert r[0, 4, 5] == pytest.approx(ref, abs=2e-6) and ref != 0
    z = standardise(m)
    np.testing.assert_allclose((z ** 2).sum(axis=1)[0, :3], 1.0)
    np.testing.assert_array_equal(z[0, :, 3], 0.0)


def test_correlations_ignore_the_normaliser():
    rng = np.random.default_rng(2)
    m, a = random_feats(rng, 8, 132) * 5 - 1, random_feats(rng, 8, 38) * 3
    nm, na = fit_normaliser(m), fit_normaliser(a)
    np.testing.assert_allclose(correlations(normalise(m, nm), normalise(a, na)), correlations(m, a), atol=1e-5)


def test_cross_diagonal_equals_paired():
    rng = np.random.default_rng(3)
    m, a = random_feats(rng, 5, 132), random_feats(rng, 4, 38)
    c = correlations_cross(m, a)
    assert c.shape == (4, 5, 5016)
    paired = correlations(m[:4], a)
    np.testing.assert_allclose(c[np.arange(4), np.arange(4)], paired, atol=1e-6)
    # off the diagonal too: music j against motion w is the pair (w, j)
    np.testing.assert_allclose(c[1, 4], correlations(m[4:5], a[1:2])[0], atol=1e-6)


def test_selected_chunks_equal_the_full_cross_columns():
    rng = np.random.default_rng(4)
    m, a = random_feats(rng, 9, 132), random_feats(rng, 11, 38)
    m[2, :, 0] = 1.0
    sel = np.array([0, 37, 38, 5015, 2500, 0, 1234])
    full = correlations_cross(m, a)[:, :, sel]
    blocks = list(iter_correlations_cross(m, a, sel, chunk=4))
    assert [b.shape for b in blocks] == [(4, 9, 7), (4, 9, 7), (3, 9, 7)]
    np.testing.assert_allclose(np.concatenate(blocks), full, atol=1e-6)
    np.testing.assert_allclose(correlations_cross_selected(m, a, sel, chunk=3), full, atol=1e-6)
    with pytest.raises(ArgumentError):
        next(iter_correlations_cross(m, a, [5016]))


def test_bad_shapes_raise():
    rng = np.random.default_rng(5)
    with pytest.raises(ArgumentError):
        correlations(random_feats(rng, 3, 132), random_feats(rng, 2, 38))
    with pytest.raises(ArgumentError):
        correlations(random_feats(rng, 2, 132), rng.random((2, 5, 38)))
    bad = random_feats(rng, 2, 38)
    bad[0, 0, 0] = np.nan
    with pytest.raises(ArgumentError):
        correlations(random_feats(rng, 2, 132), bad)


def test_opencl_equals_numpy():
    try:
        import pyopencl as cl
    except ImportError:
        skip_or_fail("pyopencl is not installed (pip install -e '.[opencl]')")
    try:
        if not any(p.get_devices() for p in cl.get_platforms()):
            skip_or_fail("no OpenCL device")
    except cl.Error:
        skip_or_fail("no OpenCL platform")
    rng = np.random.default_rng(6)
    m, a = random_feats(rng, 37, 132), random_feats(rng, 23, 38)
    m[3, :, 10] = 0.5
    sel = rng.choice(5016, 13, replace=False)
    sel[0] = 10 * 38 + 2                      # a coefficient of the constant motion feature
    got = correlations_cross_opencl(m, a, sel)
    ref = correlations_cross_selected(m, a, sel)
    assert got.shape == (23, 37, 13) and got.dtype == np.float32
    np.testing.assert_allclose(got, ref, atol=1e-5)
    np.testing.assert_array_equal(got[:, 3, 0], 0.0)
    # a second call reuses the cached context and program
    np.testing.assert_allclose(correlations_cross_opencl(m[:5], a[:2], sel), ref[:2, :5], atol=1e-5)


def test_opencl_missing_says_how_to_install(monkeypatch):
    import sys

    from dancekit.errors import DancekitError

    monkeypatch.setitem(sys.modules, "pyopencl", None)      # import pyopencl -> ImportError
    rng = np.random.default_rng(7)
    with pytest.raises(DancekitError, match=r"pip install 'dancekit\[opencl\]'"):
        correlations_cross_opencl(random_feats(rng, 2, 132), random_feats(rng, 2, 38), [0, 1])
