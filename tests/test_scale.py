"""Sparse k-nearest transitions (dancekit.graph.knn_transitions) on real capture."""
from __future__ import annotations

import numpy as np
import pytest

from dancekit.graph import (build_sparse_graph, knn_transitions, pair_transition_costs,
                            transition_costs)


@pytest.fixture(scope="module")
def states():
    """Boundary states of two real waltz takes and their mirror images (~600 segments)."""
    from tests.datapaths import data_dir

    from dancekit.corpus import PACK_FPS, analyse_path
    from dancekit.graph import boundary_states
    from dancekit.plugins import host

    parts, succ, off = [], [], 0
    for name in ("DANCE_W_10", "DANCE_W_23"):
        for a in analyse_path(data_dir("tang2018", name), host()):
            f = a.segment_frames
            for motion in (a.motion, a.motion.mirrored()):
                ep, eo = boundary_states(motion.rotations, PACK_FPS, f[:, 1])
                sp, so = boundary_states(motion.rotations, PACK_FPS, f[:, 0])
                parts.append((ep, eo, sp, so))
                nxt = np.where(np.r_[np.abs(f[1:, 0] - f[:-1, 1]) < 0.5, False], np.arange(1, len(f) + 1) + off, -1)
                succ.append(nxt)
                off += len(f)
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(4)) + (np.concatenate(succ),)


def test_knn_transitions_find_the_cheapest_and_cost_them_exactly(states):
    ep, eo, sp, so, succ = states
    W = len(ep)
    T = transition_costs(ep, eo, sp, so)
    src, dst, cost = knn_transitions(ep, eo, sp, so, k_out=16, k_in=4, successors=succ)
    np.testing.assert_allclose(cost, T[src, dst], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(pair_transition_costs(ep, eo, sp, so, src[:50], dst[:50]), T[src[:50], dst[:50]],
                               rtol=1e-6, atol=1e-6)
    assert not np.any(src == dst)
    has = np.zeros((W, W), dtype=bool)
    has[src, dst] = True
    a = np.flatnonzero(succ >= 0)
    assert has[a, succ[a]].all()                      # every natural successor is kept
    off = T.copy()
    np.fill_diagonal(off, np.inf)
    best = np.argpartition(off, 15, axis=1)[:, :16]
    recall = has[np.arange(W)[:, None], best].mean()
    assert recall >= 0.9, recall                      # the index finds the cheapest transitions
    assert np.all(np.bincount(dst, minlength=W) >= 4)  # a way into every segment
    per = np.bincount(src, minlength=W)
    assert per.min() >= 16 and per.mean() <= 16 + 4 + 1  # k out, plus in-edges and successors


def test_sparse_graph_loses_nothing_in_the_dp(states):
    """The choreography DP over the kNN graph reaches the dense optimum's cost (real costs,
    random ratings): the cheap transitions it drops are not ones an optimum takes."""
    from dancekit.solve import Transitions, solve

    ep, eo, sp, so, succ = states
    exclude = np.zeros(len(ep), dtype=bool)
    exclude[::17] = True
    src, dst, cost = knn_transitions(ep, eo, sp, so, successors=succ, exclude=exclude, exact=True)
    assert not exclude[src].any() and not exclude[dst].any()
    g = build_sparse_graph(src, dst, cost, len(ep))
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    W = len(g.nodes)
    n_comp, _ = connected_components(csr_matrix((np.ones(len(g.edge_sources)), (g.edge_sources, g.edge_targets)),
                                                shape=(W, W)), connection="strong")
    assert n_comp == 1 and W > 0.9 * (~exclude).sum()
    T = transition_costs(ep, eo, sp, so)[np.ix_(g.nodes, g.nodes)]
    np.fill_diagonal(T, np.inf)
    from dancekit.plugins import host

    cpu = host().get("solver", "cpu")
    R = np.random.default_rng(0).random((60, W), dtype=np.float32) * 0.3
    sparse = solve(R, Transitions.sparse(g.edge_sources, g.edge_targets, g.edge_costs, W), lam=0.3, solver=cpu, g=None)
    dense = solve(R, Transitions.dense(T), lam=0.3, solver=cpu, g=None)
    assert dense.cost * (1 - 1e-9) <= sparse.cost <= dense.cost * 1.01


def test_knn_needs_faiss(monkeypatch, states):
    import sys

    from dancekit.errors import ArgumentError

    monkeypatch.setitem(sys.modules, "faiss", None)
    ep, eo, sp, so, _ = states
    with pytest.raises(ArgumentError, match=r"dancekit\[scale\]"):
        knn_transitions(ep, eo, sp, so)
