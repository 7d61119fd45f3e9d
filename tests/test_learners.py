"""Rating learners (boosted, ridge), pickle-free saving, training examples, eq. 2 accuracy."""
from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

from dancekit import rating
from dancekit.distance import LABEL_SCALE_M
from dancekit.errors import ArgumentError, PackError
from dancekit_plugins import learners as L


def toy(n, k=5, seed=0, noise=0.03):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, k))
    y = np.clip(0.5 + 0.25 * np.sin(2.5 * X[:, 0]) + 0.2 * X[:, 1] * X[:, 2]
                + noise * rng.normal(size=n), 0, 1)
    return X, y


@pytest.fixture(scope="module")
def data():
    return toy(600, seed=1), toy(400, seed=2, noise=0.0)


@pytest.fixture(scope="module")
def boosted(data):
    (X, y), _ = data
    return L.BoostedLearner(n_rounds=4, random_state=3).fit(X, y)


def test_learners_registered_as_plugins():
    from dancekit.plugins import host

    assert host().get("learner", "boosted") is L.BoostedLearner
    assert host().get("learner", "ridge") is L.RidgeLearner
    assert host().get("learner", "ridge_nonneg") is L.NonNegativeRidgeLearner
    names = {c.name for c in L.dancekit_learners()}
    assert names == {"boosted", "ridge", "ridge_nonneg"}


def test_nonnegative_ridge_gives_no_descriptor_a_negative_weight():
    """A descriptor whose free ridge weight comes out negative (a mismatch that would rate a
    pair better) gets weight 0; the others keep their sign and the fit still beats the mean."""
    rng = np.random.default_rng(7)
    X = rng.uniform(0, 1, (800, 3))
    y = 0.3 + 0.4 * X[:, 0] - 0.2 * X[:, 1] + 0.1 * X[:, 2] + 0.02 * rng.normal(size=800)
    free = L.RidgeLearner(alpha=0.1).fit(X, y)
    signed = L.NonNegativeRidgeLearner(alpha=0.1).fit(X, y)
    assert free.coef_[1] < -0.1  # the free fit follows the data
    assert signed.coef_[1] == 0.0 and np.all(signed.coef_ >= 0)
    assert signed.coef_[0] > 0.3 and signed.coef_[2] > 0.05
    assert np.mean(np.abs(signed.predict(X) - y)) < 0.9 * np.mean(np.abs(y - y.mean()))
    # where every true weight is positive the constraint changes nothing that matters
    y2 = 0.3 + 0.4 * X[:, 0] + 0.2 * X[:, 1] + 0.02 * rng.normal(size=800)
    np.testing.assert_allclose(L.NonNegativeRidgeLearner(alpha=0.1).fit(X, y2).coef_,
                               L.RidgeLearner(alpha=0.1).fit(X, y2).coef_, atol=0.02)
    from sklearn.linear_model import Ridge  # the same optimum as sklearn's iterative fit

    np.testing.assert_allclose(signed.coef_, Ridge(alpha=0.1, positive=True).fit(X, y).coef_, atol=1e-4)
    back = round_trip(signed)
    assert type(back) is L.NonNegativeRidgeLearner
    np.testing.assert_array_equal(back.predict(X), signed.predict(X))


@pytest.mark.parametrize("make", [lambda: L.RidgeLearner(), lambda: L.BoostedLearner(n_rounds=3)]
                         + [lambda k=k: L.BaseRegressor(k) for k in L.BASE_LEARNERS],
                         ids=["ridge", "boosted"] + [f"base-{k}" for k in L.BASE_LEARNERS])
def test_learner_beats_predicting_the_mean(make, data):
    (X, y), (Xt, yt) = data
    model = make().fit(X, y)
    err = np.mean(np.abs(model.predict(Xt) - yt))
    err_mean = np.mean(np.abs(y.mean() - yt))
    assert err < 0.9 * err_mean


def test_boosted_is_at_least_as_good_as_its_worst_base():
    X, y = toy(400, seed=4)
    factories = dict(L.BoostedLearner.base_factories(random_state=0))
    factories["boosted"] = lambda: L.BoostedLearner(n_rounds=3, random_state=0)
    table = rating.accuracy_table(factories, X, y, folds=4, seed=0)
    assert set(table) == set(L.BASE_LEARNERS) | {"boosted"}
    assert all(0 < a <= 1 for a in table.values())
    worst = min(v for k, v in table.items() if k != "boosted")
    assert table["boosted"] >= worst
    # the linear models cannot fit sin(2.5 x): boosting with the others does better
    assert table["boosted"] > table["linear"]


def test_boosted_weighted_median_and_rounds(boosted, data):
    (X, _), _ = data
    assert 1 <= len(boosted.models_) <= 4
    assert all(k in L.BASE_LEARNERS for k in boosted.kinds_)
    assert np.all(boosted.estimator_weights_ > 0) and np.all(boosted.estimator_losses_ < 0.5)
    preds = np.stack([e.predict(X[:50]) for e in boosted.evaluators_], 1)
    # the fast evaluators predict what the scikit-learn models do
    np.testing.assert_allclose(preds, np.stack([m.predict(X[:50]) for m in boosted.models_], 1), atol=1e-5)
    got = boosted.predict(X[:50])
    w = boosted.estimator_weights_
    for i in range(50):  # weighted median, by definition
        below = w[preds[i] < got[i]].sum()
        above = w[preds[i] > got[i]].sum()
        assert below < 0.5 * w.sum() + 1e-12 and above <= 0.5 * w.sum() + 1e-12
        assert got[i] in preds[i]


def test_boosted_is_deterministic_for_a_seed(data):
    (X, y), (Xt, _) = data
    a = L.BoostedLearner(n_rounds=2, random_state=7).fit(X[:300], y[:300]).predict(Xt)
    b = L.BoostedLearner(n_rounds=2, random_state=7).fit(X[:300], y[:300]).predict(Xt)
    np.testing.assert_array_equal(a, b)


def round_trip(model):
    params, arrays = model.to_state()
    params = json.loads(json.dumps(params))           # JSON-able
    # arrays go to .npz: they must be plain numeric arrays
    assert all(isinstance(v, np.ndarray) and v.dtype != object for v in arrays.values())
    return type(model).from_state(params, arrays)


def test_round_trip_gives_identical_predictions(boosted, data):
    (X, y), (Xt, _) = data
    back = round_trip(boosted)
    np.testing.assert_array_equal(back.predict(Xt), boosted.predict(Xt))
    ridge = L.RidgeLearner(alpha=0.5).fit(X, y)
    np.testing.assert_array_equal(round_trip(ridge).predict(Xt), ridge.predict(Xt))
    for kind in L.BASE_LEARNERS:  # every base type saves and loads under the trusted list
        m = L.BaseRegressor(kind).fit(X[:200], y[:200])
        np.testing.assert_array_equal(round_trip(m).predict(Xt), m.predict(Xt))


class Planted:
    """A type no skops default or TRUSTED_TYPES entry covers."""

    def __init__(self):
        self.value = 1


def test_untrusted_type_is_refused(boosted):
    params, arrays = boosted.to_state()
    from sklearn.linear_model import LinearRegression
    m = LinearRegression().fit(np.eye(3), np.arange(3.0))
    m.planted_ = Planted()
    arrays = dict(arrays, model_000=L.dump_model(m))
    params = dict(params, kinds=["linear"] + params["kinds"][1:])
    with pytest.raises(PackError, match="untrusted"):
        L.BoostedLearner.from_state(params, arrays)


def test_model_of_the_wrong_type_is_refused(boosted):
    params, arrays = boosted.to_state()
    kinds = list(params["kinds"])
    kinds[0] = "svr" if kinds[0] != "svr" else "ridge"
    with pytest.raises(PackError, match="expected"):
        L.BoostedLearner.from_state(dict(params, kinds=kinds), arrays)


class FileMaker:
    """Unpickling this creates a file: the proof a pickle was run."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_pickle_is_refused_without_being_unpickled(boosted, tmp_path):
    target = tmp_path / "unpickled.txt"
    blob = pickle.dumps(FileMaker(str(target)))
    pickle.loads(blob).close()                     # the blob really does make the file...
    assert target.exists()
    target.unlink()
    params, arrays = boosted.to_state()
    for payload in (blob, L.ZIP_MAGIC + blob):     # ...also when disguised as a zip
        evil = dict(arrays, model_000=np.frombuffer(payload, dtype=np.uint8).copy())
        with pytest.raises(PackError):
            L.BoostedLearner.from_state(params, evil)
        with pytest.raises(PackError):
            L.BaseRegressor.from_state({"kind": "linear", "n_features": 5}, {"model": evil["model_000"]})
        assert not target.exists()
    with pytest.raises(PackError):
        L.RidgeLearner.from_state({"alpha": 1.0, "n_features": 5},
                                  {"coef": np.array([FileMaker(str(target))], dtype=object),
                                   "intercept": np.zeros(1)})
    assert not target.exists()


def test_bad_arguments_are_dancekit_errors(data):
    (X, y), _ = data
    with pytest.raises(ArgumentError):
        L.BoostedLearner(loss="cubic").fit(X, y)
    with pytest.raises(ArgumentError):
        L.BoostedLearner(bases=("svm",)).fit(X, y)
    with pytest.raises(ArgumentError):
        L.RidgeLearner().fit(X, y[:-1])


# -- training examples and accuracy (dancekit.rating) ---------------------
def test_training_set_positives_negatives_and_labels():
    genre = np.array(["w"] * 6 + ["c"] * 4 + ["t"])    # the lone tango pair has no negatives
    seen = []

    def dist_fn(a, b):
        seen.append((a.copy(), b.copy()))
        return 0.1 * np.abs(a - b) + 0.01 * a          # any known function of the pair

    mot, mus, lab = rating.training_set(11, genre, dist_fn, negative_ratio=20, seed=5)
    assert len(mot) == len(mus) == len(lab) == 11 + 220
    np.testing.assert_array_equal(mot[:11], np.arange(11))
    np.testing.assert_array_equal(mus[:11], np.arange(11))
    assert np.all(lab[:11] == 0)
    m, u = mot[11:], mus[11:]
    assert np.all(m != u) and np.all(genre[m] == genre[u]) and not np.any(u == 10)
    # Dist_m is asked of (motion danced to music j, motion i), and eq. 1 applied
    (a, b), = seen
    np.testing.assert_array_equal(a, u)
    np.testing.assert_array_equal(b, m)
    np.testing.assert_allclose(lab[11:], 1 - np.exp(-(0.1 * np.abs(u - m) + 0.01 * u) / LABEL_SCALE_M))
    # every other same-genre motion can be drawn for a music segment
    for j in range(6):
        assert set(m[u == j]) <= set(range(6)) - {j}
    assert set(m[genre[u] == "w"]) == set(range(6))
    # deterministic for a seed, different for another
    again = rating.training_set(11, genre, dist_fn, negative_ratio=20, seed=5)
    for x, z in zip((mot, mus, lab), again):
        np.testing.assert_array_equal(x, z)
    other = rating.training_set(11, genre, dist_fn, negative_ratio=20, seed=6)
    assert not np.array_equal(other[0], mot)


def test_training_set_needs_a_genre_with_two_pairs():
    with pytest.raises(ArgumentError):
        rating.training_set(2, ["a", "b"], lambda a, b: np.zeros(len(a)))
    mot, mus, lab = rating.training_set(2, ["a", "b"], lambda a, b: np.zeros(len(a)), negative_ratio=0)
    assert len(lab) == 2


def test_accuracy_eq2():
    assert rating.accuracy([0.1, 0.5, 0.9], [0.1, 0.5, 0.9]) == 1.0
    assert rating.accuracy([0.2, 0.4], [0.0, 0.5]) == pytest.approx(1 - 0.15)
    assert rating.accuracy([1.7, -0.3], [1.0, 0.0]) == 1.0   # scores clipped to [0, 1]


def test_cross_validated_accuracy_matches_manual_folds():
    X, y = toy(230, seed=8)
    got = rating.cross_validated_accuracy(lambda: L.RidgeLearner(alpha=0.0), X, y, folds=10, seed=3)
    fold = rating.fold_assignment(230, 10, 3)
    assert np.all(np.bincount(fold) >= 23)
    pred = np.empty(230)
    for k in range(10):
        tr, te = fold != k, fold == k
        A = np.column_stack([X[tr], np.ones(tr.sum())])
        coef = np.linalg.lstsq(A, y[tr], rcond=None)[0]
        pred[te] = np.column_stack([X[te], np.ones(te.sum())]) @ coef
    assert got == pytest.approx(1 - np.mean(np.abs(np.clip(pred, 0, 1) - y)), rel=1e-10)
    assert got == rating.cross_validated_accuracy(lambda: L.RidgeLearner(alpha=0.0), X, y, folds=10, seed=3)
    # grouped folds keep a group's examples together
    groups = np.arange(230) // 5
    pg = rating.cross_validated_predictions(lambda: L.RidgeLearner(), X, y, folds=5, seed=0, groups=groups)
    assert pg.shape == (230,)
    with pytest.raises(ArgumentError):
        rating.cross_validated_accuracy(lambda: L.RidgeLearner(), X, y, folds=1)


# -- fast prediction: RBF expansion, cost-aware choice, chunking ------------
def rbf_reference(X, centres, coef, gamma, intercept):
    """sum_i coef_i exp(-gamma |x - c_i|^2) + intercept, in float64 by brute force."""
    d2 = ((X[:, None, :] - centres[None, :, :]) ** 2).sum(-1)
    return np.exp(-gamma * d2) @ coef + intercept


@pytest.mark.parametrize("kind", ["svr", "kernel_ridge"])
@pytest.mark.parametrize("k", [5, 30])
def test_kernel_expansion_equals_sklearn_predict(kind, k):
    X, y = toy(700, k=k, seed=11)
    Xt = np.random.default_rng(12).uniform(-1.3, 1.3, (3000, k))
    model = L._fit_base(kind, X, y, 0)
    fast = L.evaluator(model)
    assert isinstance(fast, L.KernelExpansion)
    ref = model.predict(Xt)
    np.testing.assert_allclose(fast.predict(Xt), ref, rtol=0, atol=1e-5)
    np.testing.assert_allclose(fast.predict(Xt.astype(np.float32)), ref, rtol=0, atol=1e-5)
    # many small blocks give the same numbers as one large block (to float32 rounding:
    # BLAS sums in a different order at block edges)
    np.testing.assert_allclose(fast.predict(Xt, block_elements=1000), fast.predict(Xt), rtol=0, atol=1e-5)
    # and the extracted arrays are the model: brute-force expansion in float64
    np.testing.assert_allclose(rbf_reference(Xt[:200], fast.centres, fast.coef, fast.gamma, fast.intercept),
                               ref[:200], rtol=0, atol=1e-10)
    assert fast.n_centres <= L.BASE_LEARNERS[kind][2]
    assert L.evaluator(L._fit_base("tree", X, y, 0)).__class__.__name__ == "DecisionTreeRegressor"


def test_choose_base_prefers_the_cheaper_within_tolerance():
    kinds = ["svr", "knn", "tree", "linear"]
    # svr is best, tree within 2 %, linear 10 % worse: tree
    assert L.choose_base([0.200, 0.300, 0.203, 0.220], kinds, 0.02) == 2
    assert L.choose_base([0.200, 0.300, 0.203, 0.220], kinds, 0.0) == 0       # disabled: the best
    assert L.choose_base([0.200, 0.300, 0.203, 0.220], kinds, 0.15) == 3      # linear now within
    # a large gap keeps the better one, whatever it costs
    assert L.choose_base([0.100, 0.300, 0.150, 0.200], kinds, 0.02) == 0
    # brute force over random losses: the pick is within tolerance, no cheaper one is
    rng = np.random.default_rng(0)
    names = list(L.COST_ORDER)
    for _ in range(200):
        losses = rng.uniform(0.2, 0.25, len(names))
        i = L.choose_base(losses, names, 0.05)
        ok = losses <= 1.05 * losses.min()
        assert ok[i] and not ok[:i].any()


def test_boosted_round_choice_follows_the_cost_rule():
    X, y = toy(500, seed=13)
    kinds = ("svr", "tree", "linear")
    for tol in (0.0, 0.02, 0.3):
        b = L.BoostedLearner(n_rounds=3, random_state=1, bases=kinds, prefer_cheap=tol).fit(X, y)
        for t, kind in enumerate(b.kinds_):
            assert kind == kinds[L.choose_base(b.candidate_losses_[t], kinds, tol)]
            losses = b.candidate_losses_[t]
            assert losses[kinds.index(kind)] <= (1 + tol) * losses.min() + 1e-15
    # linear cannot fit sin(2.5 x): with a small tolerance it is never kept over the others
    b = L.BoostedLearner(n_rounds=3, random_state=1, bases=kinds, prefer_cheap=0.02).fit(X, y)
    assert b.candidate_losses_[0, 2] > 1.1 * b.candidate_losses_[0, :2].min()
    assert "linear" not in b.kinds_[:1]
    # with a huge tolerance the cheapest always wins
    b = L.BoostedLearner(n_rounds=3, random_state=1, bases=kinds, prefer_cheap=100.0).fit(X, y)
    assert set(b.kinds_) == {"linear"}
    with pytest.raises(ArgumentError):
        L.BoostedLearner(prefer_cheap=-0.1).fit(X, y)


def test_close_losses_pick_the_cheaper_model():
    # a linear target: svr and linear fit it about equally well
    rng = np.random.default_rng(14)
    X = rng.uniform(-1, 1, (400, 4))
    y = 0.5 + 0.2 * X[:, 0] - 0.1 * X[:, 1] + 0.02 * rng.normal(size=400)
    b0 = L.BoostedLearner(n_rounds=1, random_state=2, bases=("svr", "linear"), prefer_cheap=0.0).fit(X, y)
    svr, lin = b0.candidate_losses_[0]
    assert abs(svr - lin) <= 0.2 * min(svr, lin)        # the construction: close losses
    tol = abs(svr - lin) / min(svr, lin) + 0.01
    b = L.BoostedLearner(n_rounds=1, random_state=2, bases=("svr", "linear"), prefer_cheap=tol).fit(X, y)
    assert b.kinds_ == ["linear"]
    assert b0.kinds_ == [("svr", "linear")[int(np.argmin(b0.candidate_losses_[0]))]]


@pytest.fixture(scope="module")
def kernel_boosted(data):
    (X, y), _ = data
    return L.BoostedLearner(n_rounds=4, random_state=5, bases=("svr", "kernel_ridge"), prefer_cheap=0.0).fit(X, y)


def test_kernel_models_round_trip_with_plain_arrays(kernel_boosted, data):
    _, (Xt, _) = data
    b = kernel_boosted
    assert set(b.kinds_) <= {"svr", "kernel_ridge"} and b.kinds_
    params, arrays = b.to_state()
    for t, e in enumerate(b.evaluators_):
        np.testing.assert_array_equal(arrays[f"model_{t:03d}_centres"], e.centres)
        assert arrays[f"model_{t:03d}_coef"].dtype == np.float64
    back = round_trip(b)
    assert back.prefer_cheap == b.prefer_cheap and back.chunk_rows == b.chunk_rows
    np.testing.assert_array_equal(back.predict(Xt), b.predict(Xt))
    # a pack saved before the expansion arrays existed loads the same model
    old = {k: v for k, v in arrays.items() if not k.endswith(("_centres", "_coef", "_gamma_intercept"))}
    np.testing.assert_array_equal(L.BoostedLearner.from_state(params, old).predict(Xt), b.predict(Xt))
    # inconsistent or non-numeric expansion arrays are refused
    bad = dict(arrays, model_000_centres=arrays["model_000_centres"][:-1])
    with pytest.raises(PackError):
        L.BoostedLearner.from_state(params, dict(bad, model_000_coef=arrays["model_000_coef"][:-1]))
    with pytest.raises(PackError):
        L.BoostedLearner.from_state(params, bad)
    with pytest.raises(PackError):
        L.BoostedLearner.from_state(params, dict(arrays, model_000_gamma_intercept=np.array([0.0, 1.0])))
    with pytest.raises(PackError):
        L.BoostedLearner.from_state(params, dict(arrays, model_000_coef=np.array(
            [FileMaker("/nonexistent")] * len(arrays["model_000_coef"]), dtype=object)))


def test_predict_in_chunks_equals_one_block(kernel_boosted, boosted, data):
    _, (Xt, _) = data
    for b in (kernel_boosted, boosted):
        whole = b.predict(Xt)
        b.chunk_rows = 37
        try:
            np.testing.assert_allclose(b.predict(Xt), whole, rtol=0, atol=1e-5)
        finally:
            b.chunk_rows = 100_000
        x32 = Xt.astype(np.float32)
        np.testing.assert_array_equal(b.predict(x32), b.predict(x32.astype(np.float64)))
    with pytest.raises(ArgumentError):
        boosted.predict(Xt[:, :3])
    with pytest.raises(ArgumentError):
        boosted.predict(np.full((2, Xt.shape[1]), np.nan))


def test_saved_base_models_are_the_same_bytes_every_time():
    """skops names objects by memory address and stamps the time; dancekit's copy is canonical."""
    import skops.io as sio
    from sklearn.svm import SVR

    from dancekit_plugins.learners import canonical_skops, dump_model, load_model

    rng = np.random.default_rng(0)
    X, y = rng.random((60, 3)), rng.random(60)
    a, b = SVR().fit(X, y), SVR().fit(X, y)  # equal models, different objects
    assert sio.dumps(a) != sio.dumps(b)  # what skops gives
    blob_a, blob_b = dump_model(a), dump_model(b)
    assert blob_a.tobytes() == blob_b.tobytes()
    assert canonical_skops(blob_a.tobytes()) == blob_a.tobytes()  # already canonical
    np.testing.assert_array_equal(load_model(blob_a, SVR).predict(X), a.predict(X))


def test_ctrl_c_during_an_mlp_fit_is_not_swallowed():
    """scikit-learn's MLP catches KeyboardInterrupt and returns as if done; the base fit raises it again."""
    import os
    import signal
    import threading

    from dancekit_plugins.learners import _fit_base

    rng = np.random.default_rng(0)
    X = rng.normal(size=(3000, 30))
    y = np.tanh(X[:, 0]) * 0.5 + 0.5
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            for _ in range(200):  # each fit is short: keep fitting until the signal lands in one
                _fit_base("mlp", X, y, seed=0)
    finally:
        timer.cancel()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler was put back
