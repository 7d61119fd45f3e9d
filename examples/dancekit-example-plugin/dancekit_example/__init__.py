"""An example third-party dancekit plugin (see docs/plugins.md).

It adds two providers:

* ``csv``, an exporter: ``dancekit synth SONG --pack P --format csv`` (or
  ``dancekit export clip.npz --format csv``) writes one row per frame with the
  clip time, the beat and downbeat flags and every joint's world position, a
  table that spreadsheets and engine data-table importers (Unreal's DataTable,
  Unity's TextAsset readers) take as it is;
* ``knn``, a rating learner: ``dancekit build-pack ... --learner knn`` rates a
  pair by the labels of its nearest training pairs.
"""
from __future__ import annotations

import csv
import io
import os
import tempfile
from pathlib import Path

import numpy as np

from dancekit.hookspecs import hookimpl
from dancekit.plugins import Exporter, Learner

__version__ = "0.1.0"


class CsvExporter(Exporter):
    """Joint world positions per frame, with beat flags, as CSV."""

    name = "csv"
    extensions = (".csv",)
    #: ``--exporter-option precision=N``: decimals of the positions (default 5)
    options = ("precision",)
    option_types = {"precision": int}
    description = "one row per frame: time, beat and downbeat flags, joint world positions (m, Y up)"

    def write(self, motion, path, markers: dict | None = None, precision: int = 5, **options) -> Path:
        path = Path(path)
        if not 0 <= precision <= 12:
            from dancekit.errors import ArgumentError

            raise ArgumentError(f"csv exporter: precision must be 0-12 decimals, got {precision}")
        fps = float(motion.fps)
        pos = motion.positions  # (F, J, 3) metres
        F = len(pos)
        beat = np.zeros(F, dtype=int)
        down = np.zeros(F, dtype=int)
        if markers:
            frames = np.clip(np.rint(np.asarray(markers.get("beat_times", []), float) * fps).astype(int), 0, F - 1)
            beat[frames] = 1
            idx = [i for i in markers.get("downbeat_indices", []) if 0 <= i < len(frames)]
            down[frames[idx]] = 1
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        names = motion.skeleton.names
        w.writerow(["frame", "time_s", "beat", "downbeat"] + [f"{n}_{a}" for n in names for a in "xyz"])
        for f in range(F):
            w.writerow([f, f"{f / fps:.6f}", beat[f], down[f]] + [f"{v:.{precision}f}" for v in pos[f].ravel()])
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)  # atomic: no half-written file
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(buf.getvalue())
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return path


class KnnLearner(Learner):
    """k-nearest-neighbours regression of the rating label (distance-weighted)."""

    name = "knn"
    description = "k-nearest-neighbours regressor (scikit-learn), state = the training rows"

    def __init__(self, n_neighbors: int = 15):
        self.n_neighbors = int(n_neighbors)
        self._model = None

    def get_params(self, deep: bool = True) -> dict:
        return {"n_neighbors": self.n_neighbors}

    def fit(self, X, y):
        from sklearn.neighbors import KNeighborsRegressor

        X = np.asarray(X, dtype=np.float64)
        self._model = KNeighborsRegressor(n_neighbors=min(self.n_neighbors, len(X)), weights="distance")
        self._model.fit(X, np.asarray(y, dtype=np.float64))
        self._X, self._y = X, np.asarray(y, dtype=np.float64)
        self.n_features_in_ = X.shape[1]
        return self

    def predict(self, X):
        return np.clip(self._model.predict(np.asarray(X, dtype=np.float64)), 0.0, 1.0)

    def to_state(self):
        return {"n_neighbors": self.n_neighbors}, {"X": self._X, "y": self._y}

    @classmethod
    def from_state(cls, params, arrays):
        return cls(int(params["n_neighbors"])).fit(arrays["X"], arrays["y"])


@hookimpl
def dancekit_exporters():
    return [CsvExporter()]


@hookimpl
def dancekit_learners():
    return [KnnLearner]
