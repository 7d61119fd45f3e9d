"""The score matrix R (paper 5.3.1): the rating of every music segment
against every motion segment of a pack, from the pack's learner.
"""
from __future__ import annotations

import numpy as np

from .correlations import correlations_cross_opencl, iter_correlations_cross
from .errors import ArgumentError


def score_matrix(model, motion_feats: np.ndarray, music_feats: np.ndarray, selected: np.ndarray,
                 backend: str = "numpy", chunk: int = 32) -> np.ndarray:
    """R ``(n, W)`` float32, lower is a better match (predicted eq.-1 label).

    Parameters
    ----------
    model : the pack's learner (``predict(X (N, K)) -> (N,)``)
    motion_feats : (W, 6, 132) normalised features of the graph's segments
    music_feats : (n, 6, 38) normalised features of the new music's segments
    selected : (K,) selected coefficient indices
    backend : "numpy" or "opencl" for the correlation stage
    """
    n, W = len(music_feats), len(motion_feats)
    R = np.empty((n, W), dtype=np.float32)
    if backend == "opencl":
        C = correlations_cross_opencl(motion_feats, music_feats, selected)
        blocks = (C[s:s + chunk] for s in range(0, n, chunk))
    elif backend == "numpy":
        blocks = iter_correlations_cross(motion_feats, music_feats, selected, chunk=chunk)
    else:
        raise ArgumentError(f"unknown score backend {backend!r}; use numpy or opencl")
    row = 0
    for block in blocks:
        k = block.shape[0]
        R[row:row + k] = model.predict(block.reshape(k * W, -1)).reshape(k, W)
        row += k
    return np.clip(R, 0.0, 1.0)  # labels live in [0, 1]; division gaps assume it
