"""Built-in rating-function learners (paper 4.5).

``boosted`` (the default) combines seven scikit-learn base regressors, the
stand-ins for the paper's ENTOOL models, by AdaBoost for real-valued targets
(Drucker 1997, "AdaBoost.R2"). ``ridge`` is one ridge regression: it shows the
learner slot is swappable.

Saving never uses pickle. ``ridge`` saves its coefficients as arrays. Each
fitted base model of ``boosted`` is saved with skops (a zip of JSON and
arrays, not a pickle) as a ``uint8`` array, and loaded only when every type
it names is one skops trusts by default or one in :data:`TRUSTED_TYPES`;
anything else, including a pickle, is refused with
:class:`~dancekit.errors.PackError` before any of it is run.
"""
from __future__ import annotations

import warnings

import numpy as np
from threadpoolctl import threadpool_limits
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.exceptions import ConvergenceWarning
from sklearn.kernel_ridge import KernelRidge
from sklearn.linear_model import LinearRegression, Ridge
from sklearn.neighbors import KNeighborsRegressor
from sklearn.neural_network import MLPRegressor
from sklearn.svm import SVR
from sklearn.tree import DecisionTreeRegressor

from dancekit.errors import ArgumentError, PackError
from dancekit.hookspecs import hookimpl
from dancekit.plugins import Learner

TRUSTED_TYPES: tuple[str, ...] = (
    "sklearn.tree._tree.Tree",
    "sklearn.neural_network._stochastic_optimizers.AdamOptimizer",
    "sklearn.metrics._dist_metrics.EuclideanDistance64",
)
"""Types beyond skops' defaults that a saved base model may contain."""

ZIP_MAGIC = b"PK\x03\x04"

# name -> (estimator class, keyword arguments, largest training sample or None)
# The sample caps keep the kernel and neighbour methods (cubic or quadratic in
# N) and the MLP fast: above the cap they train on a random subsample of the
# (already weighted) bootstrap, and still predict for every sample.
BASE_LEARNERS: dict[str, tuple[type, dict, int | None]] = {
    "linear": (LinearRegression, {}, None),
    "ridge": (Ridge, {"alpha": 1.0}, None),
    "knn": (KNeighborsRegressor, {"n_neighbors": 10, "weights": "distance", "algorithm": "brute"}, 3000),
    "tree": (DecisionTreeRegressor, {"max_depth": 8, "min_samples_leaf": 5}, None),
    "svr": (SVR, {"kernel": "rbf", "C": 1.0, "epsilon": 0.02, "gamma": "scale"}, 1500),
    "mlp": (MLPRegressor, {"hidden_layer_sizes": (32,), "alpha": 1e-3, "max_iter": 150,
                           "learning_rate_init": 3e-3}, 3000),
    "kernel_ridge": (KernelRidge, {"kernel": "rbf", "alpha": 0.1}, 1500),
}
_RANDOMISED = {"tree", "mlp"}


def _check_xy(X, y=None):
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[0] == 0:
        raise ArgumentError(f"X must be a non-empty (N, K) array, got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ArgumentError("X holds NaN or infinite values")
    if y is None:
        return X
    y = np.asarray(y, dtype=np.float64)
    if y.shape != (X.shape[0],) or not np.all(np.isfinite(y)):
        raise ArgumentError(f"y must be ({X.shape[0]},) finite labels, got {y.shape}")
    return X, y


def _make_base(kind: str, seed: int):
    cls, kwargs, _ = BASE_LEARNERS[kind]
    kw = dict(kwargs)
    if kind in _RANDOMISED:
        kw["random_state"] = int(seed)
    return cls(**kw)


def _fit_base(kind: str, X, y, seed: int):
    """Fit one base model; rows beyond its cap are dropped (rows are in random order)."""
    cap = BASE_LEARNERS[kind][2]
    if cap is not None and len(y) > cap:
        X, y = X[:cap], y[:cap]
    model = _make_base(kind, seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        model.fit(X, y)
    return model


# -- saving base models without pickle ------------------------------------
def dump_model(model) -> np.ndarray:
    """A fitted scikit-learn model as skops bytes in a ``uint8`` array."""
    import skops.io as sio

    return np.frombuffer(sio.dumps(model), dtype=np.uint8).copy()


def load_model(blob: np.ndarray, expected: type | None = None):
    """The model in a skops ``uint8`` array, refusing anything not trusted.

    Raises
    ------
    PackError
        If the bytes are not a skops file (a pickle, for instance: it is never
        unpickled), if they name a type outside skops' defaults and
        :data:`TRUSTED_TYPES`, or if the model is not an ``expected``.
    """
    import skops.io as sio

    data = np.asarray(blob)
    if data.dtype != np.uint8 or data.ndim != 1:
        raise PackError("a saved model must be a 1-D uint8 array of skops bytes; rebuild the pack")
    raw = data.tobytes()
    if not raw.startswith(ZIP_MAGIC):
        raise PackError("a saved model is not a skops file (it may be a pickle, which dancekit "
                        "never loads); rebuild the pack with dancekit")
    try:
        untrusted = sio.get_untrusted_types(data=raw)
    except Exception as e:
        raise PackError(f"a saved model cannot be read ({type(e).__name__}: {e}); rebuild the pack") from None
    refused = sorted(set(untrusted) - set(TRUSTED_TYPES))
    if refused:
        raise PackError(f"a saved model contains untrusted types {refused}; refusing to load it. "
                        "Rebuild the pack with dancekit, or only use packs from people you trust")
    try:
        model = sio.loads(raw, trusted=list(untrusted))
    except Exception as e:
        raise PackError(f"a saved model cannot be loaded ({type(e).__name__}: {e}); rebuild the pack") from None
    if expected is not None and type(model) is not expected:
        raise PackError(f"a saved model is a {type(model).__name__}, expected {expected.__name__}; "
                        "the pack is inconsistent, rebuild it")
    return model


# -- learners --------------------------------------------------------------
class BaseRegressor(Learner, RegressorMixin, BaseEstimator):
    """One base regressor of :class:`BoostedLearner` on its own (for accuracy tables).

    Parameters
    ----------
    kind : str
        A key of :data:`BASE_LEARNERS`.
    random_state : int
    n_threads : int or None
        As for :class:`BoostedLearner`.
    """

    name = "base"

    def __init__(self, kind: str = "ridge", random_state: int = 0, n_threads: int | None = 1):
        self.kind = kind
        self.random_state = random_state
        self.n_threads = n_threads

    def fit(self, X, y):
        if self.kind not in BASE_LEARNERS:
            raise ArgumentError(f"unknown base learner {self.kind!r}; choose from {sorted(BASE_LEARNERS)}")
        X, y = _check_xy(X, y)
        rng = np.random.default_rng(self.random_state)
        order = rng.permutation(len(y))  # a random subsample when capped
        with threadpool_limits(self.n_threads):
            self.model_ = _fit_base(self.kind, X[order], y[order], int(rng.integers(2**31)))
        self.n_features_in_ = X.shape[1]
        return self

    def predict(self, X):
        with threadpool_limits(self.n_threads):
            return self.model_.predict(_check_xy(X))

    def to_state(self):
        return ({"name": self.name, "kind": self.kind, "random_state": int(self.random_state),
                 "n_features": int(self.n_features_in_)}, {"model": dump_model(self.model_)})

    @classmethod
    def from_state(cls, params, arrays):
        kind = params.get("kind")
        if kind not in BASE_LEARNERS:
            raise PackError(f"unknown base learner {kind!r} in a saved model; rebuild the pack")
        self = cls(kind, int(params.get("random_state", 0)))
        self.model_ = load_model(arrays["model"], BASE_LEARNERS[kind][0])
        self.n_features_in_ = int(params["n_features"])
        return self


class BoostedLearner(Learner, RegressorMixin, BaseEstimator):
    """Seven base regressors combined by AdaBoost.R2 (Drucker 1997).

    Each round draws a bootstrap sample with the current sample weights,
    fits every base type on it (the capped types on a subsample, see
    :data:`BASE_LEARNERS`), and keeps the type with the least weighted loss
    ``Lbar = sum_i w_i L_i / sum_i w_i`` over the samples left out of the
    bootstrap, ``L_i = loss(|pred_i - y_i| / max_i |pred_i - y_i|)``.
    (**dancekit**: Drucker sums over the whole training set; with seven
    competing types that rewards the ones that memorise their training rows,
    k-NN and deep trees, every round, so the choice and ``beta`` use the
    out-of-bag rows.) With ``beta = Lbar / (1 - Lbar)`` it gets
    the vote ``log(1 / beta)`` and the sample weights become ``w_i beta^(1 -
    L_i)``, renormalised. Boosting stops early when ``Lbar >= 0.5`` (the
    round is dropped, unless it is the first) or ``Lbar == 0``. The prediction
    is the vote-weighted median of the kept models' predictions.

    Parameters
    ----------
    n_rounds : int
        Boosting rounds (each fits all base types).
    loss : {"linear", "square", "exponential"}
    random_state : int
    bases : tuple of str, optional
        The base types to choose from (default: all seven).
    n_threads : int or None
        BLAS/OpenMP threads while fitting and predicting (threadpoolctl).
        Default 1: the matrices are small, and on a busy 2-core machine one
        thread fitted N = 6000, K = 60 in 17.5 s against 28.7 s with the
        libraries' default; parallelise over folds or genres instead. None
        leaves the libraries' setting alone.

    Notes
    -----
    On N = 6000, K = 60 one round takes about 2-4 s on a shared 2-core
    machine (16-35 s for the default 8 rounds; SVR and kernel ridge, k-NN
    prediction and the tree dominate); time grows linearly with ``n_rounds``.
    """

    name = "boosted"

    def __init__(self, n_rounds: int = 8, loss: str = "linear", random_state: int = 0,
                 bases: tuple[str, ...] | None = None, n_threads: int | None = 1):
        self.n_rounds = n_rounds
        self.loss = loss
        self.random_state = random_state
        self.bases = bases
        self.n_threads = n_threads

    @staticmethod
    def base_factories(random_state: int = 0) -> dict:
        """``{kind: factory() -> BaseRegressor}`` for each base type (accuracy tables)."""
        return {k: (lambda k=k: BaseRegressor(k, random_state)) for k in BASE_LEARNERS}

    def _bases(self) -> tuple[str, ...]:
        bases = tuple(BASE_LEARNERS) if self.bases is None else tuple(self.bases)
        unknown = [b for b in bases if b not in BASE_LEARNERS]
        if unknown or not bases:
            raise ArgumentError(f"unknown base learners {unknown}; choose from {sorted(BASE_LEARNERS)}")
        return bases

    def fit(self, X, y):
        with threadpool_limits(self.n_threads):
            return self._fit(X, y)

    def _fit(self, X, y):
        X, y = _check_xy(X, y)
        if self.loss not in ("linear", "square", "exponential"):
            raise ArgumentError(f"loss must be linear, square or exponential, not {self.loss!r}")
        if int(self.n_rounds) < 1:
            raise ArgumentError(f"n_rounds must be at least 1, got {self.n_rounds}")
        bases = self._bases()
        N = len(y)
        rng = np.random.default_rng(self.random_state)
        w = np.full(N, 1.0 / N)
        models, kinds, votes, losses = [], [], [], []
        for _ in range(int(self.n_rounds)):
            boot = rng.choice(N, size=N, replace=True, p=w)
            seed = int(rng.integers(2**31))
            oob = np.ones(N, dtype=bool)
            oob[boot] = False
            if not oob.any():  # degenerate weights: judge on the whole set
                oob[:] = True
            w_oob = w * oob
            w_oob /= w_oob.sum()
            best = None
            for kind in bases:
                model = _fit_base(kind, X[boot], y[boot], seed)
                err = np.abs(model.predict(X) - y)
                top = err.max()
                L = err / top if top > 0 else np.zeros(N)
                if self.loss == "square":
                    L = L ** 2
                elif self.loss == "exponential":
                    L = 1.0 - np.exp(-L)
                lbar = float(np.dot(w_oob, L))
                if best is None or lbar < best[0]:
                    best = (lbar, kind, model, L)
            lbar, kind, model, L = best
            if lbar <= 0:
                models.append(model); kinds.append(kind); votes.append(1.0); losses.append(lbar)
                break
            if lbar >= 0.5:
                if not models:
                    models.append(model); kinds.append(kind); votes.append(1.0); losses.append(lbar)
                break
            beta = lbar / (1.0 - lbar)
            models.append(model); kinds.append(kind); votes.append(float(np.log(1.0 / beta))); losses.append(lbar)
            w = w * beta ** (1.0 - L)
            w /= w.sum()
        self.models_ = models
        self.kinds_ = kinds
        self.estimator_weights_ = np.asarray(votes)
        self.estimator_losses_ = np.asarray(losses)
        self.n_features_in_ = X.shape[1]
        return self

    def predict(self, X):
        X = _check_xy(X)
        if X.shape[1] != self.n_features_in_:
            raise ArgumentError(f"X has {X.shape[1]} features, the model was trained on {self.n_features_in_}")
        with threadpool_limits(self.n_threads):
            preds = np.stack([m.predict(X) for m in self.models_], axis=1)  # (N, T)
        order = np.argsort(preds, axis=1)
        cum = np.cumsum(self.estimator_weights_[order], axis=1)
        pick = np.argmax(cum >= 0.5 * cum[:, -1:], axis=1)
        return preds[np.arange(len(X)), order[np.arange(len(X)), pick]]

    def to_state(self):
        params = {"name": self.name, "n_rounds": int(self.n_rounds), "loss": self.loss,
                  "n_threads": None if self.n_threads is None else int(self.n_threads),
                  "random_state": int(self.random_state),
                  "bases": None if self.bases is None else list(self.bases),
                  "kinds": list(self.kinds_), "n_features": int(self.n_features_in_)}
        if getattr(self, "base_accuracies", None):
            params["base_accuracies"] = {k: float(v) for k, v in self.base_accuracies.items()}
        arrays = {"estimator_weights": self.estimator_weights_.astype(np.float64),
                  "estimator_losses": self.estimator_losses_.astype(np.float64)}
        for t, m in enumerate(self.models_):
            arrays[f"model_{t:03d}"] = dump_model(m)
        return params, arrays

    @classmethod
    def from_state(cls, params, arrays):
        try:
            kinds = list(params["kinds"])
            self = cls(int(params["n_rounds"]), str(params["loss"]), int(params["random_state"]),
                       None if params.get("bases") is None else tuple(params["bases"]),
                       params.get("n_threads", 1))
            weights = np.asarray(arrays["estimator_weights"], dtype=np.float64)
            losses = np.asarray(arrays.get("estimator_losses", np.zeros(len(kinds))), dtype=np.float64)
            n_features = int(params["n_features"])
        except (KeyError, TypeError, ValueError) as e:
            raise PackError(f"a saved boosted model is incomplete ({e}); rebuild the pack") from None
        if weights.shape != (len(kinds),) or not kinds:
            raise PackError("a saved boosted model's weights do not match its models; rebuild the pack")
        models = []
        for t, kind in enumerate(kinds):
            if kind not in BASE_LEARNERS:
                raise PackError(f"unknown base learner {kind!r} in a saved model; rebuild the pack")
            key = f"model_{t:03d}"
            if key not in arrays:
                raise PackError(f"a saved boosted model lacks {key}; rebuild the pack")
            models.append(load_model(arrays[key], BASE_LEARNERS[kind][0]))
        self.models_, self.kinds_ = models, kinds
        self.estimator_weights_, self.estimator_losses_ = weights, losses
        self.n_features_in_ = n_features
        if "base_accuracies" in params:
            self.base_accuracies = dict(params["base_accuracies"])
        return self


class RidgeLearner(Learner, RegressorMixin, BaseEstimator):
    """A single ridge regression, saved as its coefficients.

    Parameters
    ----------
    alpha : float
        L2 penalty.
    """

    name = "ridge"

    def __init__(self, alpha: float = 1.0):
        self.alpha = alpha

    def fit(self, X, y):
        X, y = _check_xy(X, y)
        m = Ridge(alpha=float(self.alpha)).fit(X, y)
        self.coef_ = np.asarray(m.coef_, dtype=np.float64)
        self.intercept_ = float(m.intercept_)
        self.n_features_in_ = X.shape[1]
        return self

    def predict(self, X):
        X = _check_xy(X)
        if X.shape[1] != self.n_features_in_:
            raise ArgumentError(f"X has {X.shape[1]} features, the model was trained on {self.n_features_in_}")
        return X @ self.coef_ + self.intercept_

    def to_state(self):
        return ({"name": self.name, "alpha": float(self.alpha), "n_features": int(self.n_features_in_)},
                {"coef": self.coef_.copy(), "intercept": np.array([self.intercept_])})

    @classmethod
    def from_state(cls, params, arrays):
        try:
            self = cls(float(params["alpha"]))
            coef = np.asarray(arrays["coef"], dtype=np.float64)
            intercept = np.asarray(arrays["intercept"], dtype=np.float64)
            n = int(params["n_features"])
        except (KeyError, TypeError, ValueError) as e:
            raise PackError(f"a saved ridge model is incomplete ({e}); rebuild the pack") from None
        if coef.dtype == object or coef.shape != (n,) or intercept.shape != (1,):
            raise PackError("a saved ridge model has arrays of the wrong shape; rebuild the pack")
        self.coef_, self.intercept_, self.n_features_in_ = coef, float(intercept[0]), n
        return self


@hookimpl
def dancekit_learners():
    return [BoostedLearner, RidgeLearner]
