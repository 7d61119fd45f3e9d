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
:class:`~dancekit.errors.PackError` before any of it is run. The RBF models
(SVR, kernel ridge) also save the arrays of their :class:`KernelExpansion`
(centres, coefficients, gamma, intercept) as plain float64 arrays.

Prediction is the hot path of synthesis: the rating of every (music segment,
motion segment) pair, about 1.2 million rows per song. See
:class:`BoostedLearner` for what keeps it fast.
"""
from __future__ import annotations

import warnings

import numpy as np
from threadpoolctl import threadpool_limits

from dancekit.errors import ArgumentError, PackError, keep_interrupts
from dancekit.hookspecs import hookimpl
from dancekit.plugins import Learner

TRUSTED_TYPES: tuple[str, ...] = (
    "sklearn.tree._tree.Tree",
    "sklearn.neural_network._stochastic_optimizers.AdamOptimizer",
    "sklearn.metrics._dist_metrics.EuclideanDistance64",
)
"""Types beyond skops' defaults that a saved base model may contain."""

ZIP_MAGIC = b"PK\x03\x04"

KNN_CAP = 500
SVR_CAP = 300
KERNEL_RIDGE_CAP = 300

# name -> (estimator class, keyword arguments, largest training sample or None)
# The sample caps keep the kernel and neighbour methods fast to fit (cubic or
# quadratic in N) and, above all, to evaluate: their prediction costs grow
# with the number of rows they keep (support vectors, kernel centres,
# reference points), and synthesis evaluates about 1.2 million rows per song.
# Above the cap they train on a random subsample of the (already weighted)
# bootstrap, and still predict for every sample. Measured costs are in
# BoostedLearner's docstring.
# The classes are named, not imported: scikit-learn (1.7 s to import) is loaded only
# when a base model is fitted or loaded, not by every process that loads this plugin
# (a ridge pack's synth never needs it).
BASE_LEARNERS: dict[str, tuple[str, dict, int | None]] = {
    "linear": ("sklearn.linear_model.LinearRegression", {}, None),
    "ridge": ("sklearn.linear_model.Ridge", {"alpha": 1.0}, None),
    "knn": ("sklearn.neighbors.KNeighborsRegressor",
            {"n_neighbors": 10, "weights": "distance", "algorithm": "brute"}, KNN_CAP),
    "tree": ("sklearn.tree.DecisionTreeRegressor", {"max_depth": 8, "min_samples_leaf": 5}, None),
    "svr": ("sklearn.svm.SVR", {"kernel": "rbf", "C": 1.0, "epsilon": 0.02, "gamma": "scale"}, SVR_CAP),
    "mlp": ("sklearn.neural_network.MLPRegressor", {"hidden_layer_sizes": (32,), "alpha": 1e-3,
                                                    "max_iter": 150, "learning_rate_init": 3e-3}, 3000),
    "kernel_ridge": ("sklearn.kernel_ridge.KernelRidge", {"kernel": "rbf", "alpha": 0.1}, KERNEL_RIDGE_CAP),
}
COST_ORDER: tuple[str, ...] = ("linear", "ridge", "tree", "mlp", "svr", "kernel_ridge", "knn")
"""Base types from cheapest to dearest to evaluate (measured on 1.2M x 30 rows,
see :class:`BoostedLearner`); the tie-break of ``prefer_cheap``."""
_RANDOMISED = {"tree", "mlp"}


def estimator_class(kind: str) -> type:
    """The scikit-learn class of base type ``kind`` (a key of :data:`BASE_LEARNERS`), imported now."""
    import importlib

    module, _, cls = BASE_LEARNERS[kind][0].rpartition(".")
    return getattr(importlib.import_module(module), cls)


def _kernel_model(model) -> bool:
    """True for a fitted RBF ``SVR`` or ``KernelRidge`` (saved with a :class:`KernelExpansion`)."""
    return type(model) in (estimator_class("svr"), estimator_class("kernel_ridge"))


class _Estimator:
    """scikit-learn's estimator conventions without importing it: ``get_params`` and
    ``set_params`` over the ``__init__`` arguments (build-pack records them)."""

    def get_params(self, deep: bool = True) -> dict:
        import inspect

        names = [p for p in inspect.signature(type(self).__init__).parameters if p != "self"]
        return {n: getattr(self, n) for n in names}

    def set_params(self, **params):
        for k, v in params.items():
            setattr(self, k, v)
        return self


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
    _, kwargs, _ = BASE_LEARNERS[kind]
    cls = estimator_class(kind)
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
    with warnings.catch_warnings(), keep_interrupts():  # the MLP swallows Ctrl-C: raise it again
        from sklearn.exceptions import ConvergenceWarning

        warnings.simplefilter("ignore", ConvergenceWarning)
        model.fit(X, y)
    return model


# -- fast evaluation of the RBF models -------------------------------------
class KernelExpansion:
    """An RBF kernel expansion ``f(x) = sum_i coef_i exp(-gamma |x - c_i|^2) + intercept``.

    The prediction of a fitted RBF :class:`~sklearn.svm.SVR` (centres: its
    support vectors, coefficients: its dual coefficients) or RBF
    :class:`~sklearn.kernel_ridge.KernelRidge` (centres: its training rows,
    no intercept), evaluated blockwise in float32 BLAS: ``-gamma |x - c|^2 =
    2 gamma x.c - gamma |c|^2 - gamma |x|^2`` is one ``sgemm`` per block of
    rows plus two broadcast subtractions, then one in-place ``exp`` and one
    ``sgemv`` with the coefficients. The rows and centres are first shifted by
    the centres' mean (distances do not change), which keeps the cancellation
    in the float32 distances small; predictions match scikit-learn's within
    1e-5 (worst seen 6e-6 with <= 500 centres,
    1.1e-5 for a pack with ~1100 support vectors; tested). Block edges change BLAS's summation order,
    so results can differ in float32 rounding between block sizes. The cost is one exponential and ~2K flops per (row,
    centre): it is proportional to the number of centres.

    Parameters
    ----------
    centres : (m, K) float
    coef : (m,) float
    gamma : float
        Kernel width, 1 / feature units squared.
    intercept : float
    """

    def __init__(self, centres, coef, gamma: float, intercept: float = 0.0):
        centres = np.asarray(centres, dtype=np.float64)
        coef = np.asarray(coef, dtype=np.float64)
        if centres.ndim != 2 or coef.shape != (len(centres),) or not len(coef):
            raise PackError(f"a kernel expansion needs (m, K) centres and (m,) coefficients, "
                            f"got {centres.shape} and {coef.shape}; rebuild the pack")
        if not (np.all(np.isfinite(centres)) and np.all(np.isfinite(coef))
                and np.isfinite(gamma) and gamma > 0 and np.isfinite(intercept)):
            raise PackError("a kernel expansion holds non-finite values or gamma <= 0; rebuild the pack")
        self.centres, self.coef = centres, coef
        self.gamma, self.intercept = float(gamma), float(intercept)
        self._shift = centres.mean(axis=0)
        c = centres - self._shift
        self._c2g = (2.0 * self.gamma * c).astype(np.float32)              # (m, K)
        self._gcc = (self.gamma * np.einsum("ij,ij->i", c, c)).astype(np.float32)  # (m,)
        self._coef32 = coef.astype(np.float32)

    @classmethod
    def from_model(cls, model) -> "KernelExpansion":
        """The expansion of a fitted RBF ``SVR`` or ``KernelRidge``."""
        from sklearn.kernel_ridge import KernelRidge
        from sklearn.svm import SVR

        if isinstance(model, SVR):
            return cls(model.support_vectors_, model.dual_coef_[0], model._gamma, model.intercept_[0])
        if isinstance(model, KernelRidge):
            gamma = model.gamma if model.gamma is not None else 1.0 / model.X_fit_.shape[1]
            return cls(model.X_fit_, np.ravel(model.dual_coef_), gamma, 0.0)
        raise ArgumentError(f"no kernel expansion for a {type(model).__name__}")

    @property
    def n_centres(self) -> int:
        return len(self.coef)

    def predict(self, X, block_elements: int = 1 << 20) -> np.ndarray:
        """``f(X)`` ``(N,)`` float64 for ``X`` ``(N, K)``, ``block_elements`` (row, centre) pairs at a time."""
        X = np.asarray(X)
        n, m = len(X), self.n_centres
        out = np.empty(n)
        b = max(64, min(n, block_elements // m))
        buf = np.empty((b, m), dtype=np.float32)
        for s in range(0, n, b):
            xb = (X[s:s + b] - self._shift).astype(np.float32)
            g = buf[:len(xb)]
            np.matmul(xb, self._c2g.T, out=g)
            g -= self._gcc
            g -= (self.gamma * np.einsum("ij,ij->i", xb, xb))[:, None]
            np.minimum(g, 0.0, out=g)       # -gamma |x - c|^2 <= 0, also under rounding
            np.exp(g, out=g)
            out[s:s + b] = g @ self._coef32
        out += self.intercept
        return out

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """Plain float64 arrays ``{prefix}_centres``, ``_coef``, ``_gamma_intercept``."""
        return {f"{prefix}_centres": self.centres.copy(), f"{prefix}_coef": self.coef.copy(),
                f"{prefix}_gamma_intercept": np.array([self.gamma, self.intercept])}

    @classmethod
    def from_arrays(cls, arrays, prefix: str, model=None) -> "KernelExpansion":
        """The expansion saved by :meth:`to_arrays`, or, for packs without it, ``model``'s.

        Raises
        ------
        PackError
            If the arrays are not plain numbers of consistent shapes, or do not
            match ``model`` (its number of centres and features).
        """
        keys = [f"{prefix}_centres", f"{prefix}_coef", f"{prefix}_gamma_intercept"]
        if not all(k in arrays for k in keys):
            if model is None:
                raise PackError(f"a saved model lacks {keys}; rebuild the pack")
            return cls.from_model(model)
        centres, coef, gi = (np.asarray(arrays[k]) for k in keys)
        if any(a.dtype.kind not in "fiu" for a in (centres, coef, gi)) or gi.shape != (2,):
            raise PackError(f"a saved kernel expansion {prefix} has arrays of the wrong type or shape; "
                            "rebuild the pack")
        self = cls(centres, coef, float(gi[0]), float(gi[1]))
        if model is not None:
            ref = model.support_vectors_ if hasattr(model, "support_vectors_") else model.X_fit_
            if ref.shape != self.centres.shape:
                raise PackError(f"a saved kernel expansion {prefix} has {self.centres.shape} centres, "
                                f"its model {ref.shape}; the pack is inconsistent, rebuild it")
        return self


def evaluator(model):
    """What predicts for a fitted base model: its :class:`KernelExpansion` for SVR and
    kernel ridge, the model itself otherwise."""
    return KernelExpansion.from_model(model) if _kernel_model(model) else model


# -- saving base models without pickle ------------------------------------
def dump_model(model) -> np.ndarray:
    """A fitted scikit-learn model as skops bytes in a ``uint8`` array, the same bytes every time."""
    import skops.io as sio

    return np.frombuffer(canonical_skops(sio.dumps(model)), dtype=np.uint8).copy()


def canonical_skops(raw: bytes) -> bytes:
    """The skops zip ``raw`` with its run-dependent parts made fixed.

    skops names objects by their memory address (``"__id__"`` and the
    ``<id>.npy`` members) and stamps each member with the current time, so
    the same model gave different bytes on every build. Addresses are renumbered
    1, 2, ... in order of first appearance in ``schema.json`` (one mapping for
    both, so shared references stay shared), members are written in name order
    with a fixed 1980-01-01 time and the original compression.
    """
    import io
    import re
    import zipfile

    src = zipfile.ZipFile(io.BytesIO(raw))
    schema = src.read("schema.json").decode("utf-8")
    ids: dict[str, str] = {}
    for m in re.finditer(r'"__id__": (\d+)|"(\d+)\.npy"', schema):
        ids.setdefault(m.group(1) or m.group(2), str(len(ids) + 1))
    schema = re.sub(r'("__id__": )(\d+)', lambda m: m.group(1) + ids[m.group(2)], schema)
    schema = re.sub(r'"(\d+)\.npy"', lambda m: f'"{ids[m.group(1)]}.npy"', schema)
    members = {}
    for info in src.infolist():
        name = info.filename
        if name == "schema.json":
            data = schema.encode("utf-8")
        else:
            stem = name[:-len(".npy")] if name.endswith(".npy") else None
            if stem is None or stem not in ids:
                raise PackError(f"unexpected member {name!r} in a skops file; is skops newer than "
                                "dancekit knows?")
            name, data = f"{ids[stem]}.npy", src.read(info.filename)
        members[name] = (data, info.compress_type)
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as dst:
        for name in sorted(members):
            data, compress = members[name]
            dst.writestr(zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0)), data, compress_type=compress)
    return out.getvalue()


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


def choose_base(losses, kinds, prefer_cheap: float = 0.02) -> int:
    """Index of the base model a boosting round keeps.

    The cheapest to evaluate (by :data:`COST_ORDER`) among those whose loss is
    within ``prefer_cheap`` (relative) of the least, ``loss <= (1 +
    prefer_cheap) * min(losses)``; on equal cost, the first of least loss.
    ``prefer_cheap = 0`` keeps the least loss (the first on ties).

    Parameters
    ----------
    losses : (B,) float
        Out-of-bag weighted losses ``Lbar`` of the candidates.
    kinds : (B,) str
        Their base types, keys of :data:`BASE_LEARNERS`.
    prefer_cheap : float
        Relative tolerance, >= 0.
    """
    losses = np.asarray(losses, dtype=np.float64)
    near = np.flatnonzero(losses <= (1.0 + prefer_cheap) * losses.min())
    cost = np.array([COST_ORDER.index(kinds[i]) for i in near])
    cheapest = near[cost == cost.min()]
    return int(cheapest[np.argmin(losses[cheapest])])


def _load_evaluator(model, arrays, prefix: str):
    if _kernel_model(model):
        return KernelExpansion.from_arrays(arrays, prefix, model)
    return model


# -- learners --------------------------------------------------------------
class BaseRegressor(_Estimator, Learner):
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
        self.evaluator_ = evaluator(self.model_)
        self.n_features_in_ = X.shape[1]
        return self

    def predict(self, X):
        with threadpool_limits(self.n_threads):
            return self.evaluator_.predict(_check_xy(X))

    def to_state(self):
        arrays = {"model": dump_model(self.model_)}
        if isinstance(self.evaluator_, KernelExpansion):
            arrays.update(self.evaluator_.to_arrays("model"))
        return ({"name": self.name, "kind": self.kind, "random_state": int(self.random_state),
                 "n_features": int(self.n_features_in_)}, arrays)

    @classmethod
    def from_state(cls, params, arrays):
        kind = params.get("kind")
        if kind not in BASE_LEARNERS:
            raise PackError(f"unknown base learner {kind!r} in a saved model; rebuild the pack")
        self = cls(kind, int(params.get("random_state", 0)))
        self.model_ = load_model(arrays["model"], estimator_class(kind))
        self.evaluator_ = _load_evaluator(self.model_, arrays, "model")
        self.n_features_in_ = int(params["n_features"])
        return self


class BoostedLearner(_Estimator, Learner):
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

    prefer_cheap : float
        Cost-aware choice (:func:`choose_base`): each round keeps the cheapest
        type to evaluate, by :data:`COST_ORDER`, among those whose out-of-bag
        loss is within this relative tolerance of the round's least
        (``Lbar <= (1 + prefer_cheap) min Lbar``). 0 keeps the least loss.
        Saved packs from before this parameter load with 0 (as they were fitted).
    chunk_rows : int
        ``predict`` works on this many rows at a time, so its memory stays
        bounded whatever N is.

    Attributes
    ----------
    models_ : list
        The kept scikit-learn models, one per round (saved with skops).
    evaluators_ : list
        What predicts for each: a :class:`KernelExpansion` for SVR and kernel
        ridge, the model itself otherwise.
    kinds_ : list of str
    estimator_weights_, estimator_losses_ : (T,) float
        Votes ``log(1 / beta)`` and out-of-bag losses of the kept models.
    candidate_losses_ : (R, B) float
        Every base type's out-of-bag loss in each round tried (fit only, not
        saved; R is T or T + 1 when the last round was dropped).

    Notes
    -----
    **Prediction cost.** Synthesis rates about 1.2 million rows per song. Times
    for ``predict`` on 1.2M x 30 float32 rows, one thread, models fitted on N
    = 5000 random rows with signal (``bench/bench_learner.py``; a 2-core
    machine shared with other jobs, load 4-6, so absolute times are ~2-3x
    those of an idle machine; ratios are from the same run):

    ============  ==================================  ==========  ===========
    type          how it stays cheap                  fast path   before
    ============  ==================================  ==========  ===========
    linear        one matrix-vector product           0.06-0.12   0.13-0.18
    ridge         one matrix-vector product           0.07-0.08   0.4-0.9
    tree          depth 8, scikit-learn's predict     0.2         0.3-0.8
    mlp           32 hidden units                     0.3-0.6     0.4-0.6
    svr           <= 300 support vectors (fitted on   2.1         190-250
                  <= 300 rows, was 1500; 256 here),
                  exact float32 :class:`KernelExpansion`
    kernel_ridge  300 centres (was 1500), the same    2.5         37-100
                  expansion (sklearn's predict would
                  also build an (N, 1500) float64
                  kernel matrix, 14 GB for 1.2M rows)
    knn           500 reference rows (was 3000),      7.7-9.2     32-57
                  brute force (a KD- or ball tree was
                  2-7x *slower* than brute force at
                  K = 30 and no faster at K = 7 on
                  such data)
    ============  ==================================  ==========  ===========

    (seconds, two runs; "before" = the old caps with scikit-learn's predict,
    SVR/kernel ridge/k-NN timed on 20k rows and scaled.) With 500 centres
    SVR took 4.7 s and kernel ridge 2.8 s. The RBF and neighbour costs are
    proportional to their centres, about 1.2M x m exponentials (or
    distances) per model, which no exact evaluation avoids. Hence
    :data:`COST_ORDER` and ``prefer_cheap``: those types enter the vote only
    when they beat the cheap ones by more than the tolerance. On the bench
    data the default model (tree, mlp, tree, svr, tree, linear, tree, tree)
    predicted 1.2M rows in 2.9 s against 133 s before (45x; 11x against
    scikit-learn's predict of the same models), two thirds of it the one SVR
    round; held-out eq.-2 accuracy 0.936 against 0.938 before. The worst
    case, 8 SVR rounds (``bases=("svr",)``), took 12-20 s. Peak memory of the
    fast path (tracemalloc) was 58 MiB for 1.2M rows. The 1.5 s goal for
    1.2M rows holds only when at most about one RBF round is kept and the
    machine is not shared.

    **Fit.** On N = 6000, K = 60 one round takes about 2-4 s on a shared 2-core
    machine (16-35 s for the default 8 rounds; the smaller caps make it
    faster); time grows linearly with ``n_rounds``.
    """

    name = "boosted"

    def __init__(self, n_rounds: int = 8, loss: str = "linear", random_state: int = 0,
                 bases: tuple[str, ...] | None = None, n_threads: int | None = 1,
                 prefer_cheap: float = 0.02, chunk_rows: int = 100_000):
        self.n_rounds = n_rounds
        self.loss = loss
        self.random_state = random_state
        self.bases = bases
        self.n_threads = n_threads
        self.prefer_cheap = prefer_cheap
        self.chunk_rows = chunk_rows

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
        if not (np.isfinite(self.prefer_cheap) and self.prefer_cheap >= 0):
            raise ArgumentError(f"prefer_cheap must be a relative tolerance >= 0, got {self.prefer_cheap}")
        models, kinds, votes, losses, evals, candidates = [], [], [], [], [], []
        for _ in range(int(self.n_rounds)):
            boot = rng.choice(N, size=N, replace=True, p=w)
            seed = int(rng.integers(2**31))
            oob = np.ones(N, dtype=bool)
            oob[boot] = False
            if not oob.any():  # degenerate weights: judge on the whole set
                oob[:] = True
            w_oob = w * oob
            w_oob /= w_oob.sum()
            tried = []
            for kind in bases:
                model = _fit_base(kind, X[boot], y[boot], seed)
                fast = evaluator(model)
                err = np.abs(fast.predict(X) - y)
                top = err.max()
                L = err / top if top > 0 else np.zeros(N)
                if self.loss == "square":
                    L = L ** 2
                elif self.loss == "exponential":
                    L = 1.0 - np.exp(-L)
                tried.append((float(np.dot(w_oob, L)), kind, model, fast, L))
            pick = choose_base([t[0] for t in tried], [t[1] for t in tried], self.prefer_cheap)
            lbar, kind, model, fast, L = tried[pick]
            candidates.append([t[0] for t in tried])
            if lbar <= 0:
                models.append(model); kinds.append(kind); votes.append(1.0); losses.append(lbar)
                evals.append(fast)
                break
            if lbar >= 0.5:
                if not models:
                    models.append(model); kinds.append(kind); votes.append(1.0); losses.append(lbar)
                    evals.append(fast)
                break
            beta = lbar / (1.0 - lbar)
            models.append(model); kinds.append(kind); votes.append(float(np.log(1.0 / beta))); losses.append(lbar)
            evals.append(fast)
            w = w * beta ** (1.0 - L)
            w /= w.sum()
        self.models_ = models
        self.evaluators_ = evals
        self.candidate_losses_ = np.asarray(candidates)
        self.kinds_ = kinds
        self.estimator_weights_ = np.asarray(votes)
        self.estimator_losses_ = np.asarray(losses)
        self.n_features_in_ = X.shape[1]
        return self

    def predict(self, X):
        """Ratings ``(N,)`` float64 for ``X`` ``(N, K)`` (any float dtype), ``chunk_rows`` rows at a time."""
        X = np.asarray(X)
        if X.ndim != 2 or X.shape[0] == 0:
            raise ArgumentError(f"X must be a non-empty (N, K) array, got {X.shape}")
        if X.shape[1] != self.n_features_in_:
            raise ArgumentError(f"X has {X.shape[1]} features, the model was trained on {self.n_features_in_}")
        step = max(1, int(self.chunk_rows))
        out = np.empty(len(X))
        with threadpool_limits(self.n_threads):
            for s in range(0, len(X), step):
                out[s:s + step] = self._predict_block(_check_xy(X[s:s + step]))
        return out

    def _predict_block(self, X):
        preds = np.stack([m.predict(X) for m in self.evaluators_], axis=1)  # (N, T)
        if preds.shape[1] == 1:
            return preds[:, 0]
        order = np.argsort(preds, axis=1)
        cum = np.cumsum(self.estimator_weights_[order], axis=1)
        pick = np.argmax(cum >= 0.5 * cum[:, -1:], axis=1)
        return np.take_along_axis(preds, np.take_along_axis(order, pick[:, None], 1), 1)[:, 0]

    def to_state(self):
        params = {"name": self.name, "n_rounds": int(self.n_rounds), "loss": self.loss,
                  "n_threads": None if self.n_threads is None else int(self.n_threads),
                  "random_state": int(self.random_state),
                  "bases": None if self.bases is None else list(self.bases),
                  "prefer_cheap": float(self.prefer_cheap), "chunk_rows": int(self.chunk_rows),
                  "kinds": list(self.kinds_), "n_features": int(self.n_features_in_)}
        if getattr(self, "base_accuracies", None):
            params["base_accuracies"] = {k: float(v) for k, v in self.base_accuracies.items()}
        arrays = {"estimator_weights": self.estimator_weights_.astype(np.float64),
                  "estimator_losses": self.estimator_losses_.astype(np.float64)}
        for t, (m, e) in enumerate(zip(self.models_, self.evaluators_)):
            arrays[f"model_{t:03d}"] = dump_model(m)
            if isinstance(e, KernelExpansion):
                arrays.update(e.to_arrays(f"model_{t:03d}"))
        return params, arrays

    @classmethod
    def from_state(cls, params, arrays):
        try:
            kinds = list(params["kinds"])
            self = cls(int(params["n_rounds"]), str(params["loss"]), int(params["random_state"]),
                       None if params.get("bases") is None else tuple(params["bases"]),
                       params.get("n_threads", 1), float(params.get("prefer_cheap", 0.0)),
                       int(params.get("chunk_rows", 100_000)))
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
            models.append(load_model(arrays[key], estimator_class(kind)))
        self.models_, self.kinds_ = models, kinds
        self.evaluators_ = [_load_evaluator(m, arrays, f"model_{t:03d}") for t, m in enumerate(models)]
        self.estimator_weights_, self.estimator_losses_ = weights, losses
        self.n_features_in_ = n_features
        if "base_accuracies" in params:
            self.base_accuracies = dict(params["base_accuracies"])
        return self


class RidgeLearner(_Estimator, Learner):
    """A single ridge regression, saved as its coefficients.

    Parameters
    ----------
    alpha : float
        L2 penalty.
    """

    name = "ridge"
    linear = True

    def __init__(self, alpha: float = 1.0):
        self.alpha = alpha

    def fit(self, X, y):
        X, y = _check_xy(X, y)
        from sklearn.linear_model import Ridge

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

    def linear_coefficients(self):
        return self.coef_, self.intercept_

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


class NonNegativeRidgeLearner(RidgeLearner):
    """A ridge regression whose coefficients are all at least zero, saved as its coefficients
    (the optimum ``sklearn``'s ``Ridge(positive=True)`` approaches iteratively).

    The descriptor rating's default (:data:`dancekit.defaults.DEFAULT_LEARNERS`): each of
    its descriptors is a distance or a mismatch, so none may rate a pair *better* the
    further its music and motion lie apart. Fitted freely (``ridge``), pointwise labels
    that differ between songs gave two of them negative weights (tang2018 waltz: tempo
    mismatch -0.059, intensity mismatch -0.012, against the motion prior's 0.054): the
    rating then preferred library segments that must be time-warped most.

    Parameters
    ----------
    alpha : float
        L2 penalty.
    """

    name = "ridge_nonneg"

    def fit(self, X, y):
        """The exact constrained optimum: ``X`` and ``y`` centred (the intercept is free, as
        in ``Ridge``), then non-negative least squares (``scipy.optimize.nnls``, an active-set
        method: no iteration tolerance, so a pack rebuilds the same) on ``X`` stacked over
        ``sqrt(alpha) I``."""
        X, y = _check_xy(X, y)
        from scipy.optimize import nnls

        x_mean, y_mean = X.mean(axis=0), float(y.mean())
        k = X.shape[1]
        A = np.vstack([X - x_mean, np.sqrt(float(self.alpha)) * np.eye(k)])
        coef, _ = nnls(A, np.concatenate([y - y_mean, np.zeros(k)]))
        self.coef_ = np.asarray(coef, dtype=np.float64)
        self.intercept_ = float(y_mean - x_mean @ self.coef_)
        self.n_features_in_ = k
        return self


@hookimpl
def dancekit_learners():
    return [BoostedLearner, RidgeLearner, NonNegativeRidgeLearner]
