"""The motion graph: which segments and edges a pack keeps."""
import numpy as np
import pytest

from dancekit.errors import DancekitError
from dancekit.graph import build_graph, segment_speeds


def test_segment_speeds_measure_each_segment():
    fps = 30.0
    F, J = 91, 4
    P = np.zeros((F, J, 3))
    P[30:61, :, 0] = np.arange(31)[:, None] * 0.05  # frames 30-60 move at 0.05 m/frame = 1.5 m/s
    P[61:, :, 0] = P[60, :, 0]
    frames = np.array([[0, 30], [30, 60], [60, 90]], dtype=float)
    np.testing.assert_allclose(segment_speeds(P, frames, fps), [0.0, 1.5, 0.0], atol=1e-12)


def _ring(S, rng):
    T = rng.random((S, S)).astype(np.float32) + 1.0
    succ = np.r_[np.arange(1, S), -1]  # one take: 0 -> 1 -> ... -> S-1
    return T, succ


def test_excluded_segments_are_not_in_the_graph():
    rng = np.random.default_rng(0)
    T, succ = _ring(40, rng)
    still = np.zeros(40, bool)
    still[[0, 1, 17, 39]] = True
    T[17, 18] = T[16, 17] = 0.0  # cheap edges into and out of a still segment
    g = build_graph(T, succ, exclude=still)
    assert not np.isin([0, 1, 17, 39], g.nodes).any()
    assert len(g.nodes) == 36
    full = build_graph(T, succ)
    assert len(full.nodes) == 40  # without the exclusion every segment stays


def test_all_still_is_a_clear_error():
    rng = np.random.default_rng(1)
    T, succ = _ring(10, rng)
    with pytest.raises(DancekitError, match="still"):
        build_graph(T, succ, exclude=np.ones(10, bool))


def test_dense_transitions_add_the_successor_cost_only_on_natural_successors():
    from dancekit.graph import dense_transitions

    costs = np.arange(16, dtype=np.float32).reshape(4, 4)
    before = costs.copy()
    nxt = np.array([1, -1, 3, 2])
    T = dense_transitions(costs, nxt, 0.5)
    np.testing.assert_array_equal(costs, before)  # a new array
    assert T.dtype == np.float32 and np.isinf(np.diag(T)).all()
    expect = before.copy()
    expect[[0, 2, 3], [1, 3, 2]] += 0.5  # node 1 has no successor
    np.fill_diagonal(expect, np.inf)
    np.testing.assert_array_equal(T, expect)
    plain = before.copy()
    np.fill_diagonal(plain, np.inf)
    np.testing.assert_array_equal(dense_transitions(costs), plain)  # no successors: no cost
    np.testing.assert_array_equal(dense_transitions(costs, nxt, 0.0), plain)
