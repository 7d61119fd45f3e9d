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
    """The choreography DP over the kNN graph comes within 0.1 % of the dense optimum's cost
    (real costs, random ratings): the transitions it drops are not ones an optimum takes."""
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
    assert dense.cost * (1 - 1e-9) <= sparse.cost <= dense.cost * 1.001


def test_knn_needs_faiss(monkeypatch, states):
    import sys

    from dancekit.errors import ArgumentError

    monkeypatch.setitem(sys.modules, "faiss", None)
    ep, eo, sp, so, _ = states
    with pytest.raises(ArgumentError, match=r"dancekit\[scale\]"):
        knn_transitions(ep, eo, sp, so)


@pytest.fixture(scope="module")
def knn_pack(tmp_path_factory):
    """Three waltz takes (the small_pack's two and DANCE_W_1: three, so the balance runs
    on held-out takes) built with the sparse kNN graph."""
    from tests.datapaths import data_dir

    from dancekit.build import build_pack

    root = data_dir("tang2018")
    out = tmp_path_factory.mktemp("packs") / "waltz-knn"
    summary = build_pack([root / "DANCE_W_10", root / "DANCE_W_23", root / "DANCE_W_1"], "waltz", out,
                         learner="ridge", seed=3, graph="knn")
    return out, summary


def test_sparse_pack_builds_loads_and_dances(knn_pack, small_pack, tmp_path):
    """build-pack --graph knn stores only the kept edges, balances on them, and synth dances
    with them (auto): every step of the dance is a kept edge."""
    from tests.datapaths import data_dir

    from dancekit.errors import ArgumentError
    from dancekit.pack import load_pack
    from dancekit.plugins import host
    from dancekit.synth import synthesise

    out, summary = knn_pack
    pack = load_pack(out, host())
    assert summary["graph"] == "knn" and pack.graph_kind == "sparse"
    assert pack.graph.costs is None and pack.graph.edge_costs.shape == pack.graph.edge_sources.shape
    from dancekit.graph import KNN_IN, KNN_OUT

    assert pack.manifest["graph"]["edges"] <= pack.n_segments * (KNN_OUT + KNN_IN + 1)
    rating = pack.manifest["rating"]
    assert rating["balance"]["typical_jump"] > 0 and len(rating["balance"]["table"]) >= 30
    # the good jump the build sampled over all pairs is kept for synth (packs without a balance)
    from dancekit.synth import good_jump

    sampled = pack.manifest["graph"]["typical_jump"]
    assert sampled == pytest.approx(rating["balance"]["typical_jump"], rel=1e-4)
    no_balance = dict(pack.manifest, rating={k: v for k, v in rating.items() if k != "balance"})
    assert good_jump(no_balance, edges=pack.edge_list()) == pytest.approx(sampled)
    older = dict(no_balance, graph={k: v for k, v in pack.manifest["graph"].items() if k != "typical_jump"})
    assert good_jump(older, edges=pack.edge_list()) < sampled  # the kept edges' quantile underestimates
    assert rating["lambda"] > 0
    song = data_dir("music", "supertuxkart-data", "hacienda.ogg")
    r = synthesise(song, pack, solver="cpu")
    e = pack.edge_list()
    taken = e.cost(r.path[:-1], r.path[1:])
    assert np.isfinite(taken).all()                      # every step is a kept edge
    with pytest.raises(ArgumentError, match="sparse"):
        synthesise(song, pack, graph="dense")
    assert load_pack(small_pack[0], host()).graph_kind == "dense"


@pytest.mark.parametrize("change, message", [
    (lambda g: g.update(edge_costs=g["edge_costs"][:-1]), "costs do not match"),
    (lambda g: g.update(edge_costs=np.where(np.arange(len(g["edge_costs"])) == 3, np.nan, g["edge_costs"])
                        .astype(np.float32)), "NaN"),
    (lambda g: g.pop("edge_costs"), "lack 'edge_costs'"),
])
def test_tampered_sparse_graph_is_refused(knn_pack, tmp_path, change, message):
    import shutil

    from tests.test_pack import resign

    from dancekit.errors import PackError
    from dancekit.pack import load_pack
    from dancekit.pack_arrays import write_npz
    from dancekit.plugins import host

    out, _ = knn_pack
    bad = tmp_path / "bad"
    shutil.copytree(out, bad)
    with np.load(bad / "graph.npz") as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays)
    write_npz(bad / "graph.npz", arrays)
    resign(bad)
    with pytest.raises(PackError, match=message):
        load_pack(bad, host())


def test_edge_list_lookups_and_sampled_jump(states):
    from dancekit.graph import EdgeList, good_jump_cost, sampled_good_jump_cost

    ep, eo, sp, so, succ = states
    W = len(ep)
    src, dst, cost = knn_transitions(ep, eo, sp, so, k_out=8, k_in=2, successors=succ, exact=True)
    e = EdgeList(W, src, dst, cost, succ)
    np.testing.assert_array_equal(e.cost(src[::7], dst[::7]), cost[::7])
    missing = np.ones((W, W), dtype=bool)
    missing[src, dst] = False
    a, b = np.nonzero(missing)
    assert np.isinf(e.cost(a[:100], b[:100])).all()
    assert np.isinf(EdgeList(W, src[:0], dst[:0], cost[:0], succ).cost(a[:3], b[:3])).all()
    np.testing.assert_array_equal(e.successor_edges, succ[src] == dst)
    # the sampled good jump estimates the dense graph's (the 1 % quantile over all pairs)
    T = transition_costs(ep, eo, sp, so)
    mask = np.zeros((W, W), dtype=bool)
    ok = succ >= 0
    mask[np.flatnonzero(ok), succ[ok]] = True
    dense = good_jump_cost(T, mask)
    sampled = sampled_good_jump_cost(ep, eo, sp, so, np.arange(W), succ)
    assert sampled == pytest.approx(dense, rel=0.1)


def test_auto_graph_is_knn_above_the_threshold(monkeypatch, tmp_path):
    """--graph auto: dense up to KNN_ABOVE segments, knn above (here with the bar lowered)."""
    from tests.datapaths import data_dir

    from dancekit import build

    monkeypatch.setattr(build, "KNN_ABOVE", 50)
    root = data_dir("tang2018")
    s = build.build_pack([root / "DANCE_W_10", root / "DANCE_W_23"], "waltz", tmp_path / "p", learner="ridge", seed=3)
    assert s["graph"] == "knn" and s["segments"] > 50
