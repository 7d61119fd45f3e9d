"""build-pack: learn a genre from captured dance and its music (paper 3-5.1).

Data flows one way: takes -> per-take analysis (:mod:`dancekit.corpus`) ->
normalised features -> training pairs with labels (eq. 1) -> correlation
coefficients -> mRMR selection -> learner -> motion graph -> pack.
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from sklearn.dummy import DummyRegressor

from . import rotations as rot
from .correlations import correlation_names, correlations
from .corpus import PACK_FPS, TakeAnalysis, analyse_path, analyse_take, pack_skeleton, resync_outliers
from .distance import KEY_JOINTS, key_mirror_indices, labels, pair_distances, segment_key_positions
from .errors import ArgumentError, DancekitError
from .feature.motion import FEATURE_JOINTS, MOTION_FEATURE_NAMES
from .feature.music import MUSIC_FEATURE_NAMES
from .feature.normalise import fit_normaliser, normalise
from .graph import boundary_states, build_graph, segment_speeds, transition_costs
from .pack import write_pack
from .storage import build_time
from .plugins import host
from .take import Take


class Stages:
    """Times each stage and drives an optional progress callback."""

    def __init__(self, progress=None):
        self.timings: dict[str, float] = {}
        self.progress = progress or (lambda stage, done, total: None)

    @contextmanager
    def stage(self, name: str):
        t0 = time.perf_counter()
        self.progress(name, 0, 1)
        yield
        self.timings[name] = round(time.perf_counter() - t0, 3)
        self.progress(name, 1, 1)


def segment_positions(analyses: list[TakeAnalysis]) -> list[np.ndarray]:
    """Root-relative key-joint positions ``(F_s, K, 3)`` of every segment."""
    out = []
    for a in analyses:
        pos = a.motion.positions
        names = a.motion.skeleton.names
        for f0, f1 in a.segment_frames:
            i0, i1 = int(np.floor(f0)), int(np.ceil(f1)) + 1
            out.append(segment_key_positions(pos[i0:min(i1, len(pos))], names))
    return out


def negative_pairs(pair_genre: np.ndarray, ratio: float, rng: np.random.Generator):
    """Random (motion i, music j) with i != j of the same genre, ``ratio`` per positive."""
    P = len(pair_genre)
    n = int(round(ratio * P))
    i = rng.integers(0, P, size=n)
    j = np.empty(n, dtype=np.int64)
    for g in np.unique(pair_genre):
        members = np.flatnonzero(pair_genre == g)
        sel = pair_genre[i] == g
        j[sel] = rng.choice(members, size=int(sel.sum()))
    same = i == j
    j[same] = (j[same] + 1) % P  # rare: move to a neighbour (same genre in practice)
    return i, j


def check_out(out, name: str | None):
    """Fail before any work if the pack could not be written to ``out`` under ``name``."""
    import re

    from .pack import MANIFEST

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ArgumentError(f"{out}: exists and is not a folder; give a new folder for --out")
    if out.is_dir() and not (out / MANIFEST).exists() and any(out.iterdir()):
        raise ArgumentError(f"{out}: exists and is not a pack; choose an empty or new --out folder")
    pack_name = name or out.resolve().name
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", pack_name):
        raise ArgumentError(f"pack name {pack_name!r} may hold only letters, digits, '_', '.' and '-'; "
                            "pass --name or choose another --out folder")


def make_learner(learner_cls, seed: int, params: dict | None = None):
    """A fresh learner, seeded when its constructor takes ``random_state``."""
    import inspect

    kw = dict(params or {})
    if "random_state" in inspect.signature(learner_cls.__init__).parameters:
        kw.setdefault("random_state", seed)
    return learner_cls(**kw)


def check_build_args(min_motion: float = 0.15, negative_ratio: float = 4.0) -> None:
    """Raise :class:`ArgumentError` for out-of-range build options (cheap; before any work)."""
    if not (0 <= min_motion < 1):
        raise ArgumentError(f"--min-motion must be in [0, 1) (a fraction of the median segment speed), "
                            f"got {min_motion}")
    if not (negative_ratio > 0) or not np.isfinite(negative_ratio):
        raise ArgumentError(f"negative ratio must be positive, got {negative_ratio}")


def build_pack(paths, genre: str, out, name: str | None = None, learner: str = "boosted",
               unit: str = "beat", jobs: int | None = None, seed: int = 0, negative_ratio: float = 4.0,
               graph_velocity_weight: float = 0.05, keep_quantile: float = 0.05, min_motion: float = 0.15,
               motion_only: tuple = (), use_cache: bool = True, progress=None,
               learner_params: dict | None = None, created: str | None = None,
               description: str | None = None) -> dict:
    """Build a genre pack from takes with music (and optional motion-only takes).

    Parameters
    ----------
    paths : list of take paths with music (Tang folders, ...)
    genre : genre label of the pack and of the takes
    out : pack folder to write (atomically)
    motion_only : paths of capture without music (BVH), added as graph nodes
    negative_ratio : negatives per positive in the training set
    min_motion : segments whose mean joint speed is below this fraction of the
        median segment's are left out of the motion graph (0 keeps all)
    Returns the summary dict (takes, beats, pairs, sync per take, selected
    coefficients, accuracy per learner, stage timings).
    """
    if unit not in ("beat", "bar"):
        raise ArgumentError(f"--unit must be 'beat' or 'bar', got {unit!r}")
    if not paths:
        raise ArgumentError("build-pack needs at least one take with music")
    check_build_args(min_motion=min_motion, negative_ratio=negative_ratio)
    check_out(out, name)
    created = created or build_time()  # a bad SOURCE_DATE_EPOCH fails before any work
    learner_cls = host().get("learner", learner)
    st = Stages(progress)
    rng = np.random.default_rng(seed)

    with st.stage("analyse takes"):
        analyses: list[TakeAnalysis] = []
        from concurrent.futures import ThreadPoolExecutor

        def analyse(p):
            if isinstance(p, Take):  # takes made in memory (the starter material)
                a = analyse_take(p, unit=unit)
                a.genre = a.genre or genre
                return [a]
            return analyse_path(p, unit=unit, genre=genre, use_cache=use_cache)

        # Per-take analysis is independent: threads (librosa, numpy and numba release the GIL).
        with ThreadPoolExecutor(max_workers=max(1, jobs or 1)) as pool:
            for k, found in enumerate(pool.map(analyse, paths)):
                analyses += found
                st.progress("analyse takes", k + 1, len(paths) + len(motion_only))
        if len(analyses) == len(paths):
            analyses, resynced = resync_outliers(analyses, list(paths), unit, genre, use_cache)
        else:
            resynced = []
        music_takes = [a for a in analyses if a.has_music]
        extra = []
        for p in motion_only:
            extra += analyse_path(p, unit=unit, use_cache=use_cache)
        if not music_takes:
            raise DancekitError("none of the takes has music; build-pack needs takes danced to music")
        library = music_takes + extra
    with st.stage("features"):
        music_raw = np.concatenate([a.music_raw for a in music_takes])
        motion_raw_all = np.concatenate([a.motion_raw for a in library])
        music_range = fit_normaliser(music_raw)
        motion_range = fit_normaliser(motion_raw_all)
        music_f = normalise(music_raw, music_range)
        motion_f = normalise(motion_raw_all, motion_range)
        P = len(music_f)  # pairs = the segments of the music takes, in order
        pair_genre = np.zeros(P, dtype=np.int64)  # one genre per pack
    if P < 10:
        raise DancekitError(f"only {P} motion-music pairs were cut; give longer or more takes")
    with st.stage("labels"):
        seg_pos = segment_positions(library)
        neg_i, neg_j = negative_pairs(pair_genre, negative_ratio, rng)
        dist = pair_distances(seg_pos, seg_pos, neg_i, neg_j, PACK_FPS,
                              mirror_indices=key_mirror_indices(KEY_JOINTS))
        motion_idx = np.concatenate([np.arange(P), neg_i])
        music_idx = np.concatenate([np.arange(P), neg_j])
        y = np.concatenate([np.zeros(P), labels(dist)]).astype(np.float64)
    with st.stage("correlations"):
        X = correlations(motion_f[motion_idx], music_f[music_idx])
    with st.stage("selection"):
        from .rating import cross_validated_accuracy
        from .selection import selection_order, select_features

        quick = host().get("learner", "ridge")

        def evaluate(idx):
            return cross_validated_accuracy(lambda: quick(), X[:, idx], y, folds=5, seed=seed,
                                            groups=music_idx)

        order, order_method = selection_order(X, y)
        selected, history = select_features(X, y, evaluate, order=order)
        selected = np.asarray(selected, dtype=np.int64)
    with st.stage("learner"):
        from .rating import accuracy_table

        def make():
            return make_learner(learner_cls, seed, learner_params)

        model = make().fit(X[:, selected], y)
        factories = dict(learner_cls.base_factories(seed)) if hasattr(learner_cls, "base_factories") else {}
        factories[learner] = make
        factories["constant"] = lambda: DummyRegressor(strategy="median")  # the floor to beat
        accuracy = accuracy_table(factories, X[:, selected], y, folds=10, seed=seed, groups=music_idx)
    with st.stage("graph"):
        ends, starts, succ = [], [], []
        offset = 0
        for a in library:
            r = a.motion.rotations
            ep, eo = boundary_states(r, PACK_FPS, a.segment_frames[:, 1])
            sp, so = boundary_states(r, PACK_FPS, a.segment_frames[:, 0])
            ends.append((ep, eo))
            starts.append((sp, so))
            n = len(a.segment_frames)
            nxt = np.arange(1, n + 1) + offset
            contiguous = np.abs(a.segment_frames[1:, 0] - a.segment_frames[:-1, 1]) < 0.5
            nxt = np.where(np.r_[contiguous, False], nxt, -1)
            succ.append(nxt)
            offset += n
        ep = np.concatenate([e[0] for e in ends]); eo = np.concatenate([e[1] for e in ends])
        sp = np.concatenate([s[0] for s in starts]); so = np.concatenate([s[1] for s in starts])
        T = transition_costs(ep, eo, sp, so, velocity_weight=graph_velocity_weight)
        # Still segments (the dancer waiting, frozen capture) would make a standing
        # loop the cheapest choreography: they stay in training but not in the graph.
        speed = np.concatenate([segment_speeds(a.motion.positions, a.segment_frames, PACK_FPS)
                                for a in library])
        still = speed < min_motion * float(np.median(speed))
        graph = build_graph(T, np.concatenate(succ), keep_quantile=keep_quantile, exclude=still)
    with st.stage("write"):
        skeleton = pack_skeleton(library)
        frame_start = np.cumsum([0] + [a.motion.n_frames for a in library])
        seg_take = np.concatenate([np.full(len(a.segment_frames), t) for t, a in enumerate(library)])
        genres = sorted({a.genre or genre for a in library})
        seg_genre = np.concatenate([np.full(len(a.segment_frames), genres.index(a.genre or genre))
                                    for a in library])
        arrays = {
            "library.npz": {
                "rotations": np.concatenate([rot.make_continuous(a.motion.rotations) for a in library]).astype(np.float32),
                "root_translation": np.concatenate([a.motion.root_translation for a in library]).astype(np.float32),
                "take_frame_start": frame_start.astype(np.int64),
                "take_offsets": np.stack([a.motion.skeleton.offsets for a in library]).astype(np.float32),
                "segment_take": seg_take.astype(np.int64),
                "segment_frames": np.concatenate([a.segment_frames for a in library]).astype(np.float64),
                "segment_genre": seg_genre.astype(np.int64),
                "segment_has_music": np.concatenate([np.full(len(a.segment_frames), a.has_music)
                                                     for a in library]),
            },
            "features.npz": {
                "motion_features": motion_f.astype(np.float32),
                "music_range": np.asarray(music_range, dtype=np.float32),
                "motion_range": np.asarray(motion_range, dtype=np.float32),
            },
            "graph.npz": {
                "nodes": graph.nodes.astype(np.int64),
                "costs": graph.costs.astype(np.float32),
                "edge_sources": graph.edge_sources.astype(np.int64),
                "edge_targets": graph.edge_targets.astype(np.int64),
            },
        }
        params, model_arrays = model.to_state()
        arrays["model.npz"] = model_arrays
        names = correlation_names()
        take_entries = []
        for a in library:
            take_entries.append({
                "name": a.name, "source": a.source, "genre": a.genre or genre, "frames": a.motion.n_frames,
                "fps": a.motion.fps, "sync": a.info.get("sync"), "beats": int(a.info.get("beats", 0)),
                "segments": int(len(a.segment_frames)), "tempo_bpm": a.info.get("tempo_bpm"),
                "has_music": a.has_music,
            })
        manifest = {
            "name": name or Path(out).resolve().name,
            **({"description": description} if description else {}),
            "genre": genre,
            "created": created,
            "rig": {"name": "canonical-vrm1", "skeleton": skeleton.to_dict()},
            "fps": PACK_FPS,
            "unit": unit,
            "genres": genres,
            "features": {"music": {"names": list(MUSIC_FEATURE_NAMES)},
                         "motion": {"names": list(MOTION_FEATURE_NAMES), "joints": list(FEATURE_JOINTS)},
                         "windows": 6, "normaliser": "min-max over the training corpus, clipped to [0, 1]"},
            "selected_coefficients": selected.tolist(),
            "selected_names": [names[i] for i in selected],
            "selection_history": [list(map(float, h)) for h in history],
            "selection_order": order_method,
            "learner": {"name": learner, "params": model.get_params() if hasattr(model, "get_params") else {}},
            "accuracy": {k: (None if v is None else round(float(v), 4)) for k, v in accuracy.items()},
            "training": {"pairs": int(P), "negatives": int(len(neg_i)), "negative_ratio": negative_ratio,
                         "seed": seed, "label_mean": float(y[P:].mean())},
            "graph": {"nodes": int(len(graph.nodes)), "edges": int(len(graph.edge_sources)),
                      "segments_before_pruning": int(len(T)), "threshold": float(graph.threshold),
                      "velocity_weight": graph_velocity_weight, "keep_quantile": keep_quantile,
                      "min_motion": min_motion, "still_segments": int(still.sum()),
                      "median_segment_speed_mps": round(float(np.median(speed)), 4)},
            "tempo_bpm_median": float(np.median([a.info["tempo_bpm"] for a in music_takes])),
            "takes": take_entries,
        }
        write_pack(out, manifest, arrays, params)
    return {
        "pack": str(out), "takes": len(library), "music_takes": len(music_takes),
        "beats": int(sum(a.info.get("beats", 0) for a in music_takes)), "pairs": int(P),
        "segments": int(len(T)), "graph_nodes": int(len(graph.nodes)), "graph_edges": int(len(graph.edge_sources)),
        "still_segments": int(still.sum()),
        "sync": {a.name: a.info.get("sync") for a in music_takes},
        "resynced_with_genre_median_scale": resynced,
        "selected_coefficients": int(len(selected)), "selection_order": order_method,
        "accuracy": manifest["accuracy"],
        "timings_s": st.timings,
    }
