"""Rating-model prediction throughput: the fast evaluation path vs scikit-learn's.

At synthesis the pack's rating model rates every (music segment, motion
segment) pair: ``predict`` on about 1.2 million rows of K selected
coefficients per song (n ~ 400 x W ~ 3000). This fits every base type of
:class:`dancekit_plugins.learners.BoostedLearner` and the boosted model itself
on N random rows with some signal, then times prediction on ``--rows`` float32
rows (median of ``--runs`` runs after a warm-up) on two paths:

- original: the configuration before the fast path (SVR and kernel ridge
  fitted on at most 1500 rows, k-NN on 3000, every round keeps the least
  loss) predicted by scikit-learn's own ``predict`` on all rows at once;
- fast: the current configuration (smaller caps, ``prefer_cheap``), predicted
  by :func:`~dancekit_plugins.learners.evaluator` (exact float32 RBF
  expansion for SVR and kernel ridge) in ``chunk_rows`` blocks.

The original path of SVR, kernel ridge and k-NN is too slow (and, for kernel
ridge, too large: an (N, 1500) float64 kernel matrix) to run on 1.2M rows, so
it runs on ``--ref-rows`` rows and is scaled linearly to ``--rows`` (marked
``*``); so is the boosted original path. Also printed: scikit-learn's predict
of the *same* fitted model as the fast path (the evaluator's own speed-up), the
largest difference between the two, and the peak memory (tracemalloc) of the
boosted fast predict, and the held-out eq.-2 accuracy of both boosted models.

    python bench/bench_learner.py [--rows 1200000] [--k 30] [--n-train 5000] [--runs 3]
"""
from __future__ import annotations

import argparse
import contextlib
import time
import tracemalloc

import numpy as np
from threadpoolctl import threadpool_limits

from dancekit_plugins import learners as L
from timing import median_time  # bench/timing.py (this folder is on sys.path)

ORIGINAL_CAPS = {"knn": 3000, "svr": 1500, "kernel_ridge": 1500}
SLOW_ORIGINAL = {"knn", "svr", "kernel_ridge"}


@contextlib.contextmanager
def original_configuration():
    """BASE_LEARNERS with the caps the learners had before the fast path."""
    saved = dict(L.BASE_LEARNERS)
    try:
        for kind, cap in ORIGINAL_CAPS.items():
            cls, kw, _ = saved[kind]
            L.BASE_LEARNERS[kind] = (cls, kw, cap)
        yield
    finally:
        L.BASE_LEARNERS.clear()
        L.BASE_LEARNERS.update(saved)


def signal_rows(n, k, rng):
    X = rng.uniform(-1, 1, (n, k))
    y = np.clip(0.5 + 0.25 * np.sin(2.5 * X[:, 0]) + 0.2 * X[:, 1] * X[:, 2]
                + 0.1 * X[:, 3:].mean(axis=1) + 0.05 * rng.normal(size=n), 0, 1)
    return X, y


def chunked(predict, X, step=100_000):
    out = np.empty(len(X))
    for s in range(0, len(X), step):
        out[s:s + step] = predict(np.asarray(X[s:s + step], dtype=np.float64))
    return out


def boosted_sklearn_path(model, X):
    """BoostedLearner.predict as it was: sklearn predict of every model on all rows."""
    X = np.asarray(X, dtype=np.float64)
    preds = np.stack([m.predict(X) for m in model.models_], axis=1)
    order = np.argsort(preds, axis=1)
    cum = np.cumsum(model.estimator_weights_[order], axis=1)
    pick = np.argmax(cum >= 0.5 * cum[:, -1:], axis=1)
    return preds[np.arange(len(X)), order[np.arange(len(X)), pick]]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=1_200_000, help="rows to rate (n x W pairs)")
    ap.add_argument("--k", type=int, default=30, help="selected coefficients (features)")
    ap.add_argument("--n-train", type=int, default=5000, help="training rows")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--ref-rows", type=int, default=20_000,
                    help="rows for the slow original paths, scaled to --rows")
    ap.add_argument("--threads", type=int, default=1, help="BLAS/OpenMP threads")
    args = ap.parse_args(argv)

    rng = np.random.default_rng(0)
    X, y = signal_rows(args.n_train, args.k, rng)
    Xq = rng.uniform(-1, 1, (args.rows, args.k)).astype(np.float32)
    Xref = Xq[:args.ref_rows]
    scale = args.rows / len(Xref)
    print(f"predict on {args.rows} x {args.k} float32 rows, models fitted on N={args.n_train}, "
          f"{args.threads} thread(s), median of {args.runs}; * = timed on {len(Xref)} rows, scaled")
    print(f"{'model':<14}{'original s':>12}{'sklearn same s':>16}{'fast s':>9}{'orig/fast':>11}"
          f"{'sk/fast':>9}{'max |diff|':>12}  centres")
    with threadpool_limits(args.threads):
        for kind in L.COST_ORDER:
            with original_configuration():
                orig = L._fit_base(kind, X, y, 0)
            model = L._fit_base(kind, X, y, 0)
            fast = L.evaluator(model)
            slow = kind in SLOW_ORIGINAL
            rows = Xref if slow else Xq
            t_orig, _ = median_time(lambda: orig.predict(np.asarray(rows, dtype=np.float64)), args.runs)
            t_same, ref = median_time(lambda: model.predict(np.asarray(rows, dtype=np.float64)), args.runs)
            t_fast, got = median_time(lambda: chunked(fast.predict, Xq), args.runs)
            if slow:
                t_orig, t_same = t_orig * scale, t_same * scale
            diff = np.abs(got[:len(ref)] - ref).max()
            m = getattr(fast, "n_centres", None) or getattr(model, "n_samples_fit_", "")
            print(f"{kind:<14}{t_orig:>11.3f}{'*' if slow else ' '}{t_same:>15.3f}{'*' if slow else ' '}"
                  f"{t_fast:>9.3f}{t_orig / t_fast:>11.1f}{t_same / t_fast:>9.1f}{diff:>12.1e}  {m}")

        t0 = time.perf_counter()
        with original_configuration():
            orig_b = L.BoostedLearner(prefer_cheap=0.0).fit(X, y)
        t_fit_orig = time.perf_counter() - t0
        t0 = time.perf_counter()
        boosted = L.BoostedLearner().fit(X, y)
        t_fit = time.perf_counter() - t0
        worst = L.BoostedLearner(bases=("svr",)).fit(X, y)
        t_orig, _ = median_time(lambda: boosted_sklearn_path(orig_b, Xref), args.runs)
        t_orig *= scale
        t_same, ref = median_time(lambda: boosted_sklearn_path(boosted, Xref), args.runs)
        t_same *= scale
        t_fast, got = median_time(lambda: boosted.predict(Xq), args.runs)
        t_worst, _ = median_time(lambda: worst.predict(Xq), 1)
    tracemalloc.start()
    boosted.predict(Xq)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    diff = np.abs(got[:len(ref)] - ref).max()
    print(f"{'boosted':<14}{t_orig:>11.3f}*{t_same:>15.3f}*{t_fast:>9.3f}{t_orig / t_fast:>11.1f}"
          f"{t_same / t_fast:>9.1f}{diff:>12.1e}")
    print(f"  original rounds: {orig_b.kinds_} (fit {t_fit_orig:.1f} s)")
    print(f"  fast rounds:     {boosted.kinds_} (fit {t_fit:.1f} s, prefer_cheap={boosted.prefer_cheap})")
    print(f"  fast-path peak memory (tracemalloc) {peak / 2**20:.0f} MiB for {args.rows} rows")
    print(f"  worst case, {len(worst.kinds_)} SVR rounds: {t_worst:.3f} s (1 run)")
    Xt, yt = signal_rows(20_000, args.k, np.random.default_rng(1))
    for name, m in (("original", orig_b), ("fast", boosted)):
        acc = 1 - np.mean(np.abs(np.clip(m.predict(Xt), 0, 1) - yt))
        print(f"  held-out eq.-2 accuracy, {name}: {acc:.4f}")

if __name__ == "__main__":
    main()
