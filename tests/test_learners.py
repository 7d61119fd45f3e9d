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
    names = {c.name for c in L.dancekit_learners()}
    assert names == {"boosted", "ridge"}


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
    preds = np.stack([m.predict(X[:50]) for m in boosted.models_], 1)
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
