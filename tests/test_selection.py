"""Feature selection: MDL discretisation, mRMR ranking, the 7-at-a-time stopping rule."""
from __future__ import annotations

import numpy as np
import pytest

from dancekit import selection as S
from dancekit.errors import ArgumentError


def entropy_bits(counts):
    p = counts[counts > 0] / counts.sum()
    return float(-(p * np.log2(p)).sum())


def brute_mi(a, b):
    """I(a; b) in bits from a Python-built contingency table."""
    table = {}
    for u, v in zip(a, b):
        table[(u, v)] = table.get((u, v), 0) + 1
    n = len(a)
    pa = {u: np.mean(a == u) for u in set(a)}
    pb = {v: np.mean(b == v) for v in set(b)}
    return sum(c / n * np.log2((c / n) / (pa[u] * pb[v])) for (u, v), c in table.items())


def test_mdl_finds_the_step_and_no_cut_on_noise():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 1, 400)
    y = (x > 0.37).astype(int)
    cuts = S.mdl_discretise(x, y)
    assert len(cuts) == 1
    below, above = x[x <= 0.37].max(), x[x > 0.37].min()
    assert below < cuts[0] < above
    # a feature unrelated to the classes gets no cut
    noise = rng.uniform(0, 1, 400)
    assert len(S.mdl_discretise(noise, y)) == 0
    # three classes on three intervals: two cuts
    y3 = np.digitize(x, [0.3, 0.7])
    cuts3 = S.mdl_discretise(x, y3)
    assert len(cuts3) == 2
    np.testing.assert_allclose(cuts3, [0.3, 0.7], atol=0.02)


def test_mdl_single_split_agrees_with_exhaustive_search():
    # with a noisy step, the one accepted cut is the entropy-minimising boundary
    rng = np.random.default_rng(1)
    x = rng.normal(size=300)
    y = ((x + 0.3 * rng.normal(size=300)) > 0.2).astype(int)
    cuts = S.mdl_discretise(x, y)
    assert len(cuts) >= 1
    xs = np.sort(np.unique(x))
    mids = (xs[1:] + xs[:-1]) / 2
    def split_entropy(t):
        l, r = y[x <= t], y[x > t]
        return (len(l) * entropy_bits(np.bincount(l, minlength=2)) +
                len(r) * entropy_bits(np.bincount(r, minlength=2))) / len(y)
    best = mids[np.argmin([split_entropy(t) for t in mids])]
    assert np.min(np.abs(cuts - best)) < 1e-12


def test_discretise_codes_match_per_column_cuts():
    rng = np.random.default_rng(2)
    X = rng.uniform(-1, 1, (500, 4))
    y = np.digitize(X[:, 0] + 0.5 * X[:, 2], [-0.5, 0.0, 0.5])
    codes = S.discretise(X, y)
    assert codes.shape == (500, 4)
    for k in range(4):
        np.testing.assert_array_equal(codes[:, k], np.searchsorted(S.mdl_discretise(X[:, k], y), X[:, k]))
    assert codes[:, 0].max() >= 2 and codes[:, 1].max() == 0
    with pytest.raises(ArgumentError):
        S.discretise(np.full((3, 2), np.nan), np.array([0, 1, 0]))


def test_discretise_target_equal_frequency_with_ties():
    y = np.concatenate([np.zeros(300), np.linspace(0.1, 1.0, 700)])
    c = S.discretise_target(y, 5)
    assert np.all(c[:300] == 0)          # the tied positives share a class
    counts = np.bincount(c)
    assert len(counts) >= 3 and np.all(counts > 0)
    assert np.all(np.diff(c[300:]) >= 0)  # monotone in y


def test_relevance_matches_brute_force_mi():
    rng = np.random.default_rng(3)
    codes = rng.integers(0, 4, (300, 3))
    y = (codes[:, 0] + rng.integers(0, 2, 300)) % 3
    got = S.relevance(codes, y)
    for k in range(3):
        assert got[k] == pytest.approx(brute_mi(codes[:, k], y), abs=1e-12)


def test_mrmr_prefers_a_second_relevant_feature_over_a_redundant_copy():
    rng = np.random.default_rng(4)
    N = 3000
    x1, x2 = rng.uniform(size=N), rng.uniform(size=N)
    copy = x1 + 1e-3 * rng.normal(size=N)
    noise = rng.uniform(size=(N, 3))
    X = np.column_stack([noise[:, 0], x2, copy, noise[:, 1], x1, noise[:, 2]])
    y = 2 * x1 + x2                     # x1 (and its copy) more relevant than x2
    yc = S.discretise_target(y, 6)
    codes = S.discretise(X, yc)
    rel = S.relevance(codes, yc)
    # relevance alone would put both x1 and its copy before x2
    assert min(rel[2], rel[4]) > rel[1] > max(rel[[0, 3, 5]])
    order = list(S.mrmr_order(codes, yc))
    assert order[0] in (2, 4)           # x1 or its copy
    assert order[1] == 1                # then x2, not the redundant copy
    other = 4 if order[0] == 2 else 2
    assert order.index(other) > 1


def test_stopping_rule_on_scripted_accuracy():
    order = np.arange(40)
    # accuracy by feature count: +10 %, +5 %, +2 % (stop), ...
    script = {7: 0.50, 14: 0.55, 21: 0.5775, 28: 0.589, 35: 0.70, 40: 0.71}
    seen = []

    def evaluate(idx):
        seen.append(len(idx))
        np.testing.assert_array_equal(idx, order[:len(idx)])
        return script[len(idx)]

    selected, history = S.select_features(None, None, evaluate, order=order)
    assert len(selected) == 21
    assert history == [(7, 0.50), (14, 0.55), (21, 0.5775), (28, 0.589)]
    assert seen == [7, 14, 21, 28]
    # a looser threshold admits the next step, a max caps the set
    selected, history = S.select_features(None, None, evaluate, order=order, min_gain=0.01)
    assert len(selected) == 40 and history[-1] == (40, 0.71)
    selected, _ = S.select_features(None, None, evaluate, order=order, min_gain=0.0, max_features=21)
    assert len(selected) == 21


def test_select_features_end_to_end_picks_the_signal():
    rng = np.random.default_rng(5)
    N, K = 1500, 60
    X = rng.uniform(-1, 1, (N, K))
    signal = [7, 23, 41]
    y = np.clip(0.5 + 0.3 * X[:, 7] - 0.25 * X[:, 23] + 0.2 * X[:, 41] + 0.05 * rng.normal(size=N), 0, 1)

    def evaluate(idx):  # least-squares fit accuracy, eq. 2 style
        A = np.column_stack([X[:, idx], np.ones(N)])
        pred = A @ np.linalg.lstsq(A, y, rcond=None)[0]
        return 1 - np.mean(np.abs(pred - y))

    selected, history = S.select_features(X, y, evaluate, step=2, min_gain=0.03)
    assert set(signal) <= set(selected.tolist())
    assert len(selected) <= 6


def test_selection_order_falls_back_when_mdl_admits_no_cut():
    from dancekit.selection import selection_order

    rng = np.random.default_rng(4)
    X = rng.normal(size=(400, 40))
    weak = np.clip(0.5 + 0.08 * X[:, 11] + 0.3 * rng.normal(size=400), 0, 1)
    order, how = selection_order(X, weak)
    assert how == "spearman-fallback" and order[0] == 11
    strong = np.clip(0.5 + 0.5 * np.sign(X[:, 3]) + 0.02 * rng.normal(size=400), 0, 1)
    order, how = selection_order(X, strong)
    assert how == "mrmr" and order[0] == 3
