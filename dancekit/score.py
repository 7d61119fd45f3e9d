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


def music_descriptors(music_raw: np.ndarray, bounds: np.ndarray, beat_times=None, downbeats=None,
                      beats_per_bar=None, unit: str = "beat") -> dict:
    """Per-segment music descriptors ``(n,)`` of a song for the descriptor rating.

    Parameters
    ----------
    music_raw : (n, 6, 38) raw music features of the song's segments
    bounds : (n, 2) seconds, the segments
    beat_times, downbeats, beats_per_bar : the song's beats (bar phase; -1 where unknown)
    unit : ``beat`` or ``bar`` (bar segments all start on a downbeat)
    """
    from .descriptors import music_intensity, segment_bar_phase

    b = np.asarray(bounds, dtype=float)
    if unit == "bar":
        phase = np.zeros(len(b), dtype=np.int64)
    elif beat_times is None:
        phase = np.full(len(b), -1, dtype=np.int64)
    else:
        phase = segment_bar_phase(b[:, 0], beat_times, downbeats, beats_per_bar)
    from .descriptors import song_music_vectors

    return {"intensity_rank": music_intensity(music_raw), "duration_s": b[:, 1] - b[:, 0], "bar_phase": phase,
            "music_vectors": song_music_vectors(music_raw)}


def pack_scores(pack, nodes: np.ndarray, music_feats: np.ndarray, music: dict | None = None,
                music_weight: float | None = None, backend: str = "numpy",
                beat_weight: float | None = None) -> np.ndarray:
    """The rating ``R (n, W)`` of a pack's graph nodes, by the pack's kind of rating.

    ``paper`` packs: :func:`score_matrix` over the selected correlation
    coefficients. ``descriptors`` packs: :func:`dancekit.descriptors.descriptor_scores`
    with the music descriptors ``music`` (:func:`music_descriptors`) and the
    pack's cross-validated music weight and beat weight unless ``music_weight`` or
    ``beat_weight`` is given.
    """
    from .pack import rating_kind, synthesis_defaults

    nodes = np.asarray(nodes, dtype=np.int64)
    if rating_kind(pack.manifest) != "descriptors":
        return score_matrix(pack.model, pack.features.motion_features[nodes], music_feats, pack.selected,
                            backend=backend)
    from .descriptors import descriptor_scores

    if music is None:
        raise ArgumentError("a descriptor-rating pack needs the music's descriptors")
    F = pack.features
    if "neighbours_z" not in music and "music_vectors" in music:
        from .descriptors import music_context, music_neighbours, neighbour_means, neighbour_weights

        prior = pack.manifest["rating"]["prior"]
        scale = np.sqrt(F.music_metric) if F.music_metric is not None else 1.0  # older packs: Euclidean
        query = music_context(music["music_vectors"], int(pack.manifest["rating"].get("music_context", 0)))
        nb = neighbour_weights(query * scale, F.reference_music * scale, k=music_neighbours(pack.manifest))
        music = dict(music, neighbours_z=(neighbour_means(nb, F.reference_distances, nodes) - prior["mean_m"])
                     / prior["std_m"])
    motion = {"prior_z": F.motion_prior_z[nodes], "intensity_rank": F.motion_intensity_rank[nodes],
              "duration_s": F.segment_duration_s[nodes], "bar_phase": F.segment_bar_phase[nodes]}
    if F.segment_beat_alignment is not None:
        motion["beat_alignment"] = F.segment_beat_alignment[nodes]
    mw = synthesis_defaults(pack.manifest)["music_weight"] if music_weight is None else float(music_weight)
    from .descriptors import descriptor_columns

    names = pack.manifest["rating"].get("descriptors_used") or list(pack.manifest["rating"]["descriptors"])
    bw = synthesis_defaults(pack.manifest)["beat_weight"] if beat_weight is None else float(beat_weight)
    return descriptor_scores(pack.model, motion, music, music_weight=mw, columns=descriptor_columns(tuple(names)),
                             beat_weight=bw)


def idle_scores(R: np.ndarray, idle: np.ndarray, pack, nodes: np.ndarray) -> np.ndarray:
    """``R`` with the idle music segments' rows (the song's start and end where
    no beat was tracked) replaced by each node's motion-intensity rank in
    [0, 1], so the DP dances them with the pack's calmest motion. Packs
    without intensity ranks (``paper`` ratings) keep their rating there.

    Parameters
    ----------
    R : (n, W) float32 rating
    idle : (n,) bool
    nodes : (W,) library segment of each graph node
    """
    idle = np.asarray(idle, dtype=bool)
    if not idle.any() or pack.features.motion_intensity_rank is None:
        return R
    calm = np.asarray(pack.features.motion_intensity_rank, dtype=np.float32)[np.asarray(nodes, dtype=np.int64)]
    out = R.copy()
    out[idle] = np.clip(calm, 0.0, 1.0)[None, :]
    return out
