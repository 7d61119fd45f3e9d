"""build-pack: learn a genre from captured dance and its music (paper 3-5.1).

Data flows one way, one named stage after another (:func:`build_pack`):

1. :func:`analyse_corpus`: per-take analysis (:mod:`dancekit.corpus`), clocks, bars;
2. :func:`normalised_features`: the paper's features, normalised over the corpus;
3. the rating: :func:`descriptor_rating` (default) or :func:`paper_rating` (eq.-1
   labels, correlation coefficients, mRMR selection, learner);
4. :func:`motion_graph_of`: the motion graph, dense or kNN;
5. :func:`descriptor_balance`: lambda, successor cost, music weight and beat weight on held-out
   takes (the beat weight from the held-out dances assembled, :class:`HeldoutDances`);
6. :func:`pack_manifest` and the arrays (:mod:`dancekit.pack_arrays`), written by
   :func:`dancekit.pack.write_pack`.
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
from sklearn.dummy import DummyRegressor

from .correlations import correlation_names, correlations
from .corpus import (PACK_FPS, TakeAnalysis, align_bars, analyse_path, analyse_take, choose_unit, cut_bars,
                     pack_skeleton, resync_outliers)
from .feet import foot_contacts
from .distance import KEY_JOINTS, key_mirror_indices, labels, pair_distances, segment_positions
from .defaults import (DEFAULT_BALANCE, DEFAULT_BEAT_RULE, DEFAULT_LEARNERS, DEFAULT_MAX_USES, DEFAULT_OBJECTIVE,
                       DEFAULT_SOLVER, SELECTION_LEARNER)
from .errors import ArgumentError, DancekitError
from .feature.motion import FEATURE_JOINTS, MOTION_FEATURE_NAMES
from .feature.music import MUSIC_FEATURE_NAMES
from .feature.normalise import fit_normaliser, normalise
from .graph import (KNN_IN, KNN_OUT, EdgeList, boundary_states, build_graph, build_sparse_graph, dense_transitions,
                    good_jump_cost, knn_transitions, node_successors, sampled_good_jump_cost, segment_speeds,
                    successor_matrix, transition_costs)
from .pack import write_pack
from .pack_arrays import FeatureArrays, GraphArrays, LibraryArrays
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


#: build-pack's transition graphs (see :func:`build_pack`).
GRAPHS = ("auto", "dense", "knn")
#: ``--graph auto`` builds the sparse kNN graph above this many segments (counted before
#: still ones are left out), when faiss is installed: there the dense costs take 14 s and
#: 1 GiB and grow as W^2 (62 s and 3.1 GiB at 10,000; bench/bench_scale.py), while the
#: DP over the kNN graph reached the dense optimum's cost (random ratings) to 5 digits at
#: 5,000 segments and within 0.06 % at 10,000.
KNN_ABOVE = 5000


def _has_faiss() -> bool:
    try:
        import faiss  # noqa: F401
    except ImportError:
        return False
    return True


def _need_faiss() -> None:
    if not _has_faiss():
        raise ArgumentError("--graph knn needs faiss: pip install 'dancekit[scale]'")


def _edge_list(g, successors: np.ndarray) -> EdgeList:
    """The sparse graph ``g`` (:class:`dancekit.graph.SparseMotionGraph`) with each node's
    natural successor (``successors (S,)`` segment -> next segment or -1) as a node index."""
    return EdgeList(len(g.nodes), g.edge_sources, g.edge_targets, g.edge_costs,
                    node_successors(g.nodes, successors))


def _take_files(path: Path) -> dict[str, bytes]:
    """A take file or folder as ``{path relative to its parent: bytes}``."""
    path = Path(path)
    files = sorted(f for f in path.rglob("*") if f.is_file()) if path.is_dir() else [path]
    return {str(f.relative_to(path.parent)): f.read_bytes() for f in files}


def _analyse_sent(name: str, files: dict[str, bytes], genre: str, sync_method: str):
    """On a Dask worker: analyse one take sent as its files; return ``(folder, analyses)``.

    The worker needs no shared file system and uses its own plugins; the folder the
    take was written to is returned so the client can put its own path back."""
    import tempfile

    from .plugins import host

    with tempfile.TemporaryDirectory(prefix="dancekit-take-") as tmp:
        for rel, blob in files.items():
            f = Path(tmp) / rel
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_bytes(blob)
        found = analyse_path(Path(tmp) / name, host(), unit="beat", genre=genre, use_cache=False,
                             sync_method=sync_method)
    return tmp, found


def analyse_on_cluster(client, paths, analyse_here, genre: str, sync_method: str, on_done=None) -> list:
    """Each take's analysis on a Dask cluster (takes travel as their files' bytes), in
    the order of ``paths``; analyses and takes made in memory run here (``analyse_here``).
    The results are the sequential run's: analysis runs BLAS on one thread, and file
    paths in them are the client's."""
    from dataclasses import replace

    futures = {}
    for i, p in enumerate(paths):
        if isinstance(p, (str, Path)):
            p = Path(p)
            futures[i] = client.submit(_analyse_sent, p.name, _take_files(p), genre, sync_method, pure=False)
    out: list = []
    for i, p in enumerate(paths):
        if i not in futures:
            out += analyse_here(p)
        else:
            tmp, found = futures[i].result()
            theirs = Path(tmp) / Path(p).name
            swap = _path_swapper((str(theirs), str(theirs.resolve())), str(Path(p).resolve()))
            for a in found:
                motion = a.motion.replace(source=swap(a.motion.source)) if a.motion.source else a.motion
                out.append(replace(a, source=swap(a.source), info=swap(a.info), motion=motion))
        if on_done is not None:
            on_done(i + 1)
    return out


def _path_swapper(theirs: tuple[str, ...], here: str):
    """A function that replaces the worker's take path (any of ``theirs``) by ``here`` in a
    string, and in every string inside nested dicts, lists and tuples."""
    def swap(x):
        if isinstance(x, str):
            for t in theirs:
                x = x.replace(t, here)
            return x
        if isinstance(x, dict):
            return {k: swap(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return type(x)(swap(v) for v in x)
        return x
    return swap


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


def check_build_args(min_motion: float = 0.15, negative_ratio: float = 4.0,
                     objective: str = DEFAULT_OBJECTIVE, rating: str = "descriptors",
                     beat_weight=None) -> None:
    """Raise :class:`ArgumentError` for out-of-range build options (cheap; before any work)."""
    from .balance import check_beat_weight
    from .rating import check_objective

    if rating not in RATINGS:
        raise ArgumentError(f"--rating must be one of {', '.join(RATINGS)}, got {rating!r}")
    check_objective(objective, rating)
    if beat_weight is not None:
        check_beat_weight(beat_weight)
    if not (0 <= min_motion < 1):
        raise ArgumentError(f"--min-motion must be in [0, 1) (a fraction of the median segment speed), "
                            f"got {min_motion}")
    if not (negative_ratio > 0) or not np.isfinite(negative_ratio):
        raise ArgumentError(f"negative ratio must be positive, got {negative_ratio}")


def build_pack(paths, genre: str, out, name: str | None = None, learner: str | None = None,
               unit: str = "auto", jobs: int | None = None, seed: int = 0, negative_ratio: float = 4.0,
               graph_velocity_weight: float = 0.05, keep_quantile: float = 0.05, min_motion: float = 0.15,
               motion_only: tuple = (), use_cache: bool = True, progress=None,
               learner_params: dict | None = None, created: str | None = None,
               description: str | None = None, rating: str = "descriptors",
               sync_method: str = "beats", solver: str = DEFAULT_SOLVER, segment_distances=None, plugins=None,
               balance_rule: str = DEFAULT_BALANCE, graph: str = "auto", client=None,
               max_uses: int = DEFAULT_MAX_USES, objective: str = DEFAULT_OBJECTIVE,
               beat_weight: float | str | None = None) -> dict:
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
    rating : ``descriptors`` (default: motion prior, intensity, tempo and bar
        phase descriptors, :mod:`dancekit.descriptors`, with lambda, successor
        cost and music weight chosen by cross-validation, :mod:`dancekit.balance`)
        or ``paper`` (the paper's correlation coefficients, mRMR and learner)
    learner : the regressor (default ``ridge_nonneg`` for descriptors, ``boosted`` for paper;
        :data:`dancekit.defaults.DEFAULT_LEARNERS`)
    sync_method : the motion-to-music clock (:data:`dancekit.corpus.SYNC_METHODS`)
    segment_distances : callable ``(library, idx_a, idx_b) -> Dist_m (N,)`` metres
        between the library's segments, or None to compute them
        (:class:`dancekit.distance.SegmentDistanceTable` shares them between builds)
    plugins : the :class:`dancekit.plugins.PluginHost` whose importers, learners and
        solvers the build uses (default: the installed plugins)
    balance_rule : how the descriptor rating's music weight is chosen
        (:data:`dancekit.balance.BALANCE_RULES`): ``w`` (default) for the lowest
        held-out ``W``, ``energy`` for a dance as energetic as the held-out dancers
    graph : ``dense`` (every pair's cost, a (W, W) matrix), ``knn`` (each segment's
        cheapest transitions from a nearest-neighbour index,
        :func:`dancekit.graph.knn_transitions`; needs the ``scale`` extra) or ``auto``:
        ``knn`` above :data:`KNN_ABOVE` segments
    client : a ``distributed.Client``: the takes' analysis runs on its workers
        (:func:`analyse_on_cluster`); the rest of the build runs here
    max_uses : the synthesis's limit on the uses of one segment in a song, with
        which the balance is cross-validated (:func:`dancekit.solve.solve_varied`;
        recorded in the pack, synth's default)
    objective : what the descriptor rating's learner fits (:data:`dancekit.rating.OBJECTIVES`):
        ``rank`` (how the candidates for one music segment differ) or ``label`` (eq. 1 as is)
    beat_weight : the descriptor rating's beat term: a fixed weight (label units) or ``auto``
        (default, :data:`dancekit.defaults.DEFAULT_BEAT_RULE`), the smallest of
        :data:`dancekit.balance.BEAT_WEIGHT_GRID` whose held-out dances exceed their dancers'
        beat alignment (:class:`HeldoutDances`) by :data:`dancekit.balance.BEAT_MARGIN`, within
        :data:`dancekit.balance.BEAT_TOLERANCE` of the held-out ``W`` at :data:`dancekit.descriptors.BEAT_WEIGHT`; that fixed weight where
        there are no held-out takes to choose on (warned when ``auto`` was asked for)
    Returns the summary dict (takes, beats, pairs, sync per take, selected
    coefficients, accuracy per learner, stage timings).
    """
    if unit not in UNITS:
        raise ArgumentError(f"--unit must be one of {', '.join(UNITS)}, got {unit!r}")
    from .balance import BALANCE_RULES

    if balance_rule not in BALANCE_RULES:
        raise ArgumentError(f"--balance must be one of {', '.join(BALANCE_RULES)}, got {balance_rule!r}")
    from .solve import check_max_uses

    max_uses = check_max_uses(max_uses)
    if graph not in GRAPHS:
        raise ArgumentError(f"--graph must be one of {', '.join(GRAPHS)}, got {graph!r}")
    if graph == "knn":
        _need_faiss()
    learner = learner or DEFAULT_LEARNERS[rating]
    if not paths:
        raise ArgumentError("build-pack needs at least one take with music")
    check_build_args(min_motion=min_motion, negative_ratio=negative_ratio, objective=objective, rating=rating,
                     beat_weight=beat_weight)
    from .balance import check_beat_weight
    from .descriptors import BEAT_WEIGHT

    asked = beat_weight is not None  # the default falls back to the fixed weight without a warning
    beat_weight = check_beat_weight(DEFAULT_BEAT_RULE if beat_weight is None else beat_weight)
    check_out(out, name)
    created = created or build_time()  # a bad SOURCE_DATE_EPOCH fails before any work
    plugins = plugins or host()  # the flow resolves its providers here, once
    learner_cls = plugins.get("learner", learner)
    st = Stages(progress)
    rng = np.random.default_rng(seed)

    with st.stage("analyse takes"):
        corpus = analyse_corpus(paths, motion_only, genre, unit, plugins, st, jobs=jobs, use_cache=use_cache,
                                sync_method=sync_method, client=client)
    if rating == "descriptors" and len(corpus.library) < 2:  # a motion-only take is another take
        raise DancekitError(
            f"the descriptor rating learns from several dancers (each take's music is rated against the other "
            f"takes' motion), but only one take was given ({corpus.library[0].name}); add another take of genre "
            f"{genre!r} (with its music, or --motion-only), or build with --rating paper (the paper's correlation "
            f"rating, which one take can train)")
    with st.stage("features"):
        feats = normalised_features(corpus)
    if feats.pairs < 10:
        raise DancekitError(f"only {feats.pairs} motion-music pairs were cut; give longer or more takes")
    dist_fn = segment_distance_fn(corpus.library, segment_distances)

    def make():
        return make_learner(learner_cls, seed, learner_params)

    if rating == "paper":
        learned = paper_rating(feats, dist_fn, make, learner, learner_cls, plugins, st, rng,
                               negative_ratio=negative_ratio, seed=seed)
    else:
        learned = descriptor_rating(corpus, dist_fn, make, learner, st, rng, seed=seed, objective=objective)
    with st.stage("graph"):
        built = motion_graph_of(corpus.library, graph, min_motion=min_motion, velocity_weight=graph_velocity_weight,
                                keep_quantile=keep_quantile, seed=seed)
    genres = sorted({a.genre or genre for a in corpus.library})
    library = LibraryArrays.from_takes(
        corpus.library, [genres.index(a.genre or genre) for a in corpus.library],
        [foot_contacts(a.motion.positions, a.motion.skeleton.names, a.motion.fps) for a in corpus.library])
    balance = None
    if rating == "descriptors" and len(learned.heldout):
        with st.stage("balance"):
            from .assemble import Library

            dances = HeldoutDances(corpus.library, Library.from_arrays(library, PACK_FPS),
                                   pack_skeleton(corpus.library)) if beat_weight == "auto" else None
            balance = descriptor_balance(learned.training_rows, make, built.graph, built.successors,
                                         corpus.segment_take, learned.heldout, plugins.get("solver", solver),
                                         rule=balance_rule, edges=built.edges, jump=built.jump,
                                         max_uses=max_uses, objective=objective, dance=dances,
                                         beat_weight=BEAT_WEIGHT if dances else beat_weight)
    if asked and beat_weight == "auto" and "bas_needed" not in (balance or {}):
        import warnings

        warnings.warn(f"--beat-weight auto: no held-out takes with music to choose it on (it needs "
                      f"--rating descriptors and held-out takes with a music clock); the fixed "
                      f"{BEAT_WEIGHT} is used and the pack says so (rating.beat_weight_rule)")
    with st.stage("write"):
        features = feature_arrays(feats, learned.training_rows)
        params, model_arrays = learned.model.to_state()
        manifest = pack_manifest(corpus, learned, built, balance, genres, genre=genre, beat_weight=beat_weight,
                                 name=name or Path(out).resolve().name, created=created, description=description,
                                 learner=learner, rating=rating, graph_velocity_weight=graph_velocity_weight,
                                 keep_quantile=keep_quantile, min_motion=min_motion, negative_ratio=negative_ratio,
                                 seed=seed, max_uses=max_uses, objective=objective)
        write_pack(out, manifest, library, features, GraphArrays.from_graph(built.graph, built.sparse), params,
                   model_arrays)
    music_takes = corpus.music_takes
    return {
        "pack": str(out), "takes": len(corpus.library), "music_takes": len(music_takes),
        "motion_only_takes": [a.name for a in corpus.extra],
        "beats": int(sum(a.info.get("beats", 0) for a in music_takes)), "pairs": int(learned.pairs),
        "segments": int(built.n_segments), "graph": "knn" if built.sparse else "dense",
        "graph_nodes": int(len(built.graph.nodes)), "graph_edges": int(len(built.graph.edge_sources)),
        "still_segments": int(built.still.sum()),
        "unit": corpus.unit, "meter": corpus.meter,
        "sync": {a.name: a.info.get("sync") for a in music_takes},
        "resynced_with_genre_median_scale": corpus.resynced,
        "selected_coefficients": int(len(learned.selected)), "selection_order": learned.order_method,
        "accuracy": manifest["accuracy"], "rating": manifest["rating"],
        "timings_s": st.timings,
    }


# -- the build's stages, in order ----------------------------------------------------


@dataclass
class Corpus:
    """The analysed takes a pack is built from, cut in the pack's unit (build stage 1).

    ``music_takes`` were danced to music (their segments are the training pairs);
    ``extra`` are motion-only captures (graph nodes only). ``library`` is both, in
    pack order: the order of the pack's takes and segments.
    """

    music_takes: list
    extra: list
    unit: str
    meter: dict
    resynced: list

    @property
    def library(self) -> list:
        return self.music_takes + self.extra

    @cached_property
    def segment_take(self) -> np.ndarray:
        """(S,) int, the library take of each segment."""
        return np.concatenate([np.full(len(a.segment_frames), t) for t, a in enumerate(self.library)])

    @cached_property
    def segment_has_music(self) -> np.ndarray:
        """(S,) bool, the segment was danced to music."""
        return np.concatenate([np.full(len(a.segment_frames), a.has_music) for a in self.library])


def analyse_corpus(paths, motion_only, genre: str, unit: str, plugins, st: Stages, jobs: int | None = None,
                   use_cache: bool = True, sync_method: str = "beats", client=None) -> Corpus:
    """Analyse every take (in threads, or on a Dask ``client``), put outlier clocks on the
    genre's median, align the takes' bars, choose the unit and cut bars where it is ``bar``."""
    from concurrent.futures import ThreadPoolExecutor

    def analyse(p):
        if isinstance(p, TakeAnalysis):  # analysed already (evaluation folds)
            return [p]
        if isinstance(p, Take):  # takes made in memory (the starter material)
            a = analyse_take(p, unit="beat", sync_method=sync_method)
            a.genre = a.genre or genre
            return [a]
        return analyse_path(p, plugins, unit="beat", genre=genre, use_cache=use_cache, sync_method=sync_method)

    total = len(paths) + len(motion_only)
    analyses: list[TakeAnalysis] = []
    if client is not None:
        analyses = analyse_on_cluster(client, paths, analyse, genre, sync_method,
                                      on_done=lambda k: st.progress("analyse takes", k, total))
    else:
        # Per-take analysis is independent: threads (numpy releases the GIL in its loops).
        with ThreadPoolExecutor(max_workers=max(1, jobs or 1)) as pool:
            for k, found in enumerate(pool.map(analyse, paths)):
                analyses += found
                st.progress("analyse takes", k + 1, total)
    if len(analyses) == len(paths):
        analyses, resynced = resync_outliers(analyses, list(paths), "beat", genre, use_cache, plugins=plugins,
                                             sync_method=sync_method)
        analyses, bar_clock = align_bars(analyses, list(paths), genre, use_cache, sync_method=sync_method,
                                         plugins=plugins)
    else:
        resynced, bar_clock = [], {"before": None, "shifted": {}}
    music_takes = [a for a in analyses if a.has_music]
    extra = [a for a in analyses if not a.has_music]  # a take given without its music: graph nodes only
    for p in motion_only:
        extra += analyse_path(p, plugins, unit="beat", use_cache=use_cache, with_audio=False)
    if not music_takes:
        raise DancekitError("none of the takes has music; build-pack needs takes danced to music")
    unit, meter = choose_unit(unit, music_takes, bar_clock)
    if unit == "bar":
        def bars(a):  # evaluation folds may hand in takes cut in bars already
            return a if a.info.get("unit") == "bar" else cut_bars(a, meter["meter"], meter["offset"])

        music_takes = [bars(a) for a in music_takes]
        extra = [bars(a) for a in extra]
    return Corpus(music_takes, extra, unit, meter, resynced)


@dataclass
class NormalisedFeatures:
    """The paper's per-segment features (3.2), min-max normalised over the corpus.

    music : (P, 6, 38) one row per music segment (the training pairs, in order);
    motion : (S, 6, M) one row per library segment; the ranges (2, 38) / (2, M).
    """

    music: np.ndarray
    motion: np.ndarray
    music_range: np.ndarray
    motion_range: np.ndarray

    @property
    def pairs(self) -> int:
        return int(len(self.music))


def normalised_features(corpus: Corpus) -> NormalisedFeatures:
    music_raw = np.concatenate([a.music_raw for a in corpus.music_takes])
    motion_raw = np.concatenate([a.motion_raw for a in corpus.library])
    music_range, motion_range = fit_normaliser(music_raw), fit_normaliser(motion_raw)
    return NormalisedFeatures(normalise(music_raw, music_range), normalise(motion_raw, motion_range),
                              np.asarray(music_range), np.asarray(motion_range))


def segment_distance_fn(library: list, segment_distances=None):
    """``(idx_a, idx_b) -> Dist_m (N,)`` metres between library segments (eq. 1), from
    ``segment_distances`` (a shared table) where it answers, else computed."""
    seg_pos = segment_positions(library)

    def dist_fn(ia, ib):
        if segment_distances is not None:
            d = segment_distances(library, ia, ib)
            if d is not None:
                return np.asarray(d, dtype=np.float64)
        return pair_distances(seg_pos, seg_pos, ia, ib, PACK_FPS, mirror_indices=key_mirror_indices(KEY_JOINTS))
    return dist_fn


@dataclass
class LearnedRating:
    """The rating function a pack carries (build stage 3).

    model : the fitted learner; selected, history, order_method : the paper's chosen
    correlation coefficients and how (empty for descriptors); accuracy : eq.-2 accuracy
    per learner on held-out groups; training : the manifest's ``training`` entry;
    training_rows : the descriptor rating's training data
    (:func:`descriptor_training`; None for ``paper``); heldout : the takes the balance
    is chosen on; pairs : motion-music pairs.
    """

    model: object
    selected: np.ndarray
    history: list
    order_method: str
    accuracy: dict
    training: dict
    pairs: int
    training_rows: dict | None = None
    heldout: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


def paper_rating(feats: NormalisedFeatures, dist_fn, make, learner: str, learner_cls, plugins, st: Stages,
                 rng: np.random.Generator, negative_ratio: float, seed: int) -> LearnedRating:
    """The paper's rating (3-5.1): eq.-1 labels of random pairs, correlation coefficients,
    mRMR selection, the learner, and the accuracy table against the constant predictor."""
    P = feats.pairs
    pair_genre = np.zeros(P, dtype=np.int64)  # one genre per pack
    with st.stage("labels"):
        neg_i, neg_j = negative_pairs(pair_genre, negative_ratio, rng)
        dist = dist_fn(neg_i, neg_j)
        motion_idx = np.concatenate([np.arange(P), neg_i])
        music_idx = np.concatenate([np.arange(P), neg_j])
        y = np.concatenate([np.zeros(P), labels(dist)]).astype(np.float64)
    with st.stage("correlations"):
        X = correlations(feats.motion[motion_idx], feats.music[music_idx])
    with st.stage("selection"):
        from .rating import cross_validated_accuracy
        from .selection import select_features, selection_order

        quick = plugins.get("learner", SELECTION_LEARNER)

        def evaluate(idx):
            return cross_validated_accuracy(lambda: quick(), X[:, idx], y, folds=5, seed=seed, groups=music_idx)

        order, order_method = selection_order(X, y)
        selected, history = select_features(X, y, evaluate, order=order)
        selected = np.asarray(selected, dtype=np.int64)
    with st.stage("learner"):
        from .rating import accuracy_table

        model = make().fit(X[:, selected], y)
        factories = dict(learner_cls.base_factories(seed)) if hasattr(learner_cls, "base_factories") else {}
        factories[learner] = make
        factories["constant"] = lambda: DummyRegressor(strategy="median")  # the floor to beat
        accuracy = accuracy_table(factories, X[:, selected], y, folds=10, seed=seed, groups=music_idx)
    training = {"pairs": int(P), "negatives": int(len(neg_i)), "negative_ratio": negative_ratio, "seed": seed,
                "label_mean": float(y[P:].mean())}
    return LearnedRating(model, selected, history, order_method, accuracy, training, P)


def descriptor_rating(corpus: Corpus, dist_fn, make, learner: str, st: Stages, rng: np.random.Generator,
                      seed: int, objective: str = DEFAULT_OBJECTIVE) -> LearnedRating:
    """The descriptor rating (:mod:`dancekit.descriptors`): the motion prior against
    reference music segments, the learner on pair descriptors fitted to ``objective``
    (``label`` or ``rank``, :func:`objective_rows`), its accuracy against the constant
    predictor and the prior alone (eq. 2 on the objective's own targets, cross-validated
    over music takes), and the takes held out for the balance."""
    from .balance import HELDOUT_TAKES
    from .rating import accuracy_table

    seg_take, has_music = corpus.segment_take, corpus.segment_has_music
    music_ids = np.unique(seg_take[has_music])
    # two takes are enough: each is held out against the other (descriptor_balance)
    heldout = np.sort(rng.choice(music_ids, size=min(HELDOUT_TAKES, len(music_ids)), replace=False)) \
        if len(music_ids) >= 2 else np.zeros(0, dtype=np.int64)
    with st.stage("prior"):
        tr = descriptor_training(corpus.library, dist_fn, seg_take, has_music, rng, heldout)
    with st.stage("learner"):
        X, y = objective_rows(tr, make, objective)
        model = make().fit(X, y)
        factories = {learner: make, "constant": lambda: DummyRegressor(strategy="median")}
        n_groups = len(np.unique(tr["row_music_take"]))
        accuracy = accuracy_table(factories, X, y, folds=min(10, n_groups), seed=seed,
                                  groups=tr["row_music_take"]) if n_groups >= 2 else {learner: None, "constant": None}
        if n_groups >= 2:  # the motion prior alone, for comparison (not used by the rating)
            accuracy["prior only"] = accuracy_table({"p": lambda: _FirstColumn(make)},
                                                    *objective_rows(tr, make, objective, X=tr["X_all"]),
                                                    folds=min(10, n_groups), seed=seed,
                                                    groups=tr["row_music_take"])["p"]
    P = int(has_music.sum())
    training = {"pairs": P, "rows": int(len(tr["y"])), "rows_per_reference": ROWS_PER_REFERENCE,
                "references": int(len(tr["refs"])), "seed": seed, "label_mean": float(tr["y"].mean())}
    return LearnedRating(model, np.zeros(0, dtype=np.int64), [], "descriptors", accuracy, training, P, tr, heldout)


@dataclass
class BuiltGraph:
    """The motion graph (paper 4; build stage 4).

    graph : :class:`dancekit.graph.MotionGraph` (dense) or its sparse kin; successors :
    (S,) each segment's natural successor segment or -1; still, speed : (S,) segments
    left out as still, and their mean joint speed m/s; edges, jump : a sparse graph's
    :class:`dancekit.graph.EdgeList` and sampled good-jump cost (None when dense);
    n_segments : segments before pruning.
    """

    graph: object
    successors: np.ndarray
    still: np.ndarray
    speed: np.ndarray
    edges: EdgeList | None = None
    jump: float | None = None

    @property
    def sparse(self) -> bool:
        return self.edges is not None

    @property
    def threshold(self) -> float | None:
        """A dense graph's keep-quantile edge threshold (the manifest's ``graph.threshold``)."""
        return None if self.sparse else float(self.graph.threshold)

    @property
    def n_segments(self) -> int:
        return int(len(self.successors))


def motion_graph_of(library: list, graph: str, min_motion: float, velocity_weight: float, keep_quantile: float,
                    seed: int) -> BuiltGraph:
    """The library's motion graph: boundary states of every segment, natural successors,
    still segments left out, then the dense costs or the kNN graph (``graph``)."""
    ends, starts, succ = [], [], []
    offset = 0
    for a in library:
        r = a.motion.rotations
        ends.append(boundary_states(r, PACK_FPS, a.segment_frames[:, 1]))
        starts.append(boundary_states(r, PACK_FPS, a.segment_frames[:, 0]))
        n = len(a.segment_frames)
        nxt = np.arange(1, n + 1) + offset
        contiguous = np.abs(a.segment_frames[1:, 0] - a.segment_frames[:-1, 1]) < 0.5
        succ.append(np.where(np.r_[contiguous, False], nxt, -1))
        offset += n
    ep = np.concatenate([e[0] for e in ends]); eo = np.concatenate([e[1] for e in ends])
    sp = np.concatenate([s[0] for s in starts]); so = np.concatenate([s[1] for s in starts])
    S_all = len(ep)
    # Still segments (the dancer waiting, frozen capture) would make a standing
    # loop the cheapest choreography: they stay in training but not in the graph.
    speed = np.concatenate([segment_speeds(a.motion.positions, a.segment_frames, PACK_FPS) for a in library])
    still = speed < min_motion * float(np.median(speed))
    successors = np.concatenate(succ)
    sparse = graph == "knn" or (graph == "auto" and S_all > KNN_ABOVE and _has_faiss())
    if graph == "auto" and S_all > KNN_ABOVE and not sparse:
        import warnings

        warnings.warn(f"{S_all} segments: the dense graph's costs grow as W^2 (about 60 s and 3 GiB at "
                      "10,000); pip install 'dancekit[scale]' for the kNN graph", stacklevel=3)
    if sparse and still.all():
        raise DancekitError("every motion segment is still (no joint moves); the takes hold no dance")
    if sparse:
        src, dst, cst = knn_transitions(ep, eo, sp, so, successors=successors, exclude=still,
                                        velocity_weight=velocity_weight)
        g = build_sparse_graph(src, dst, cst, S_all)
        edges = _edge_list(g, successors)
        jump = sampled_good_jump_cost(ep, eo, sp, so, g.nodes, edges.next_node, seed=seed,
                                      velocity_weight=velocity_weight)
        return BuiltGraph(g, successors, still, speed, edges, jump)
    T = transition_costs(ep, eo, sp, so, velocity_weight=velocity_weight)
    g = build_graph(T, successors, keep_quantile=keep_quantile, exclude=still)
    return BuiltGraph(g, successors, still, speed)


def feature_arrays(feats: NormalisedFeatures, tr: dict | None) -> FeatureArrays:
    """The pack's ``features.npz``: normalised motion features and normalisers, and the
    descriptor rating's per-segment descriptors and references (``tr``; None for ``paper``)."""
    descriptors = {} if tr is None else {
        "motion_prior_z": tr["prior_z"], "motion_intensity_rank": tr["intensity_rank"],
        "segment_duration_s": tr["duration_s"], "segment_bar_phase": tr["bar_phase"],
        "segment_beat_alignment": tr["beat_alignment"], "reference_distances": tr["distances"],
        "reference_music": tr["ref_music"], "music_metric": tr["music_metric"]}
    return FeatureArrays(motion_features=feats.motion, music_range=feats.music_range,
                         motion_range=feats.motion_range, **descriptors)


def pack_manifest(corpus: Corpus, learned: LearnedRating, built: BuiltGraph, balance: dict | None,
                  genres: list[str], genre: str, name: str, created: str, description: str | None, learner: str,
                  rating: str, graph_velocity_weight: float, keep_quantile: float, min_motion: float,
                  negative_ratio: float, seed: int, max_uses: int = DEFAULT_MAX_USES,
                  objective: str = DEFAULT_OBJECTIVE, beat_weight: float | str | None = None) -> dict:
    """pack.json without its files table and digest (:func:`dancekit.pack.write_pack` adds them);
    ``objective``: what the descriptor rating was fitted to (``rating.objective``);
    ``beat_weight``: the build's fixed beat weight, or ``auto`` (the balance's choice)."""
    names = correlation_names()
    meter = corpus.meter
    take_entries = [{
        "name": a.name, "source": a.source, "genre": a.genre or genre, "frames": a.motion.n_frames,
        "fps": a.motion.fps, "sync": a.info.get("sync"), "beats": int(a.info.get("beats", 0)),
        "segments": int(len(a.segment_frames)), "tempo_bpm": a.info.get("tempo_bpm"), "has_music": a.has_music,
    } for a in corpus.library]
    model, selected, sparse = learned.model, learned.selected, built.sparse
    return {
        "name": name,
        **({"description": description} if description else {}),
        "genre": genre,
        "created": created,
        "rig": {"name": "canonical-vrm1", "skeleton": pack_skeleton(corpus.library).to_dict()},
        "fps": PACK_FPS,
        "unit": corpus.unit,
        **({"beats_per_bar": int(meter["meter"])} if meter["meter"] else {}),
        "meter": meter,
        "genres": genres,
        "features": {"music": {"names": list(MUSIC_FEATURE_NAMES)},
                     "motion": {"names": list(MOTION_FEATURE_NAMES), "joints": list(FEATURE_JOINTS)},
                     "windows": 6, "normaliser": "min-max over the training corpus, clipped to [0, 1]"},
        "selected_coefficients": selected.tolist(),
        "selected_names": [names[i] for i in selected],
        "selection_history": [list(map(float, h)) for h in learned.history],
        "selection_order": learned.order_method,
        "learner": {"name": learner, "params": model.get_params() if hasattr(model, "get_params") else {}},
        "accuracy": {k: (None if v is None else round(float(v), 4)) for k, v in learned.accuracy.items()},
        "training": learned.training,
        "graph": {"nodes": int(len(built.graph.nodes)), "edges": int(len(built.graph.edge_sources)),
                  **({"kind": "sparse", "knn_out": KNN_OUT, "knn_in": KNN_IN,
                      "typical_jump": round(float(built.jump), 6)} if sparse else {}),
                  "segments_before_pruning": built.n_segments,
                  **({} if sparse else {"threshold": built.threshold}),
                  "velocity_weight": graph_velocity_weight,
                  **({} if sparse else {"keep_quantile": keep_quantile}),
                  "min_motion": min_motion, "still_segments": int(built.still.sum()),
                  "median_segment_speed_mps": round(float(np.median(built.speed)), 4)},
        "rating": rating_entry(rating, learned.training_rows, balance, max_uses, objective, beat_weight),
        "tempo_bpm_median": float(np.median([a.info["tempo_bpm"] for a in corpus.music_takes])),
        "takes": take_entries,
    }


#: Pack units: ``beat``, ``bar`` (the genre's metre, from its takes) or ``auto``
#: (bars when the dancers' motion period is one or two bars, :func:`dancekit.corpus.genre_meter`).
UNITS = ("auto", "beat", "bar")

# -- the descriptor rating (default) ---------------------------------------------------
RATINGS = ("descriptors", "paper")
ROWS_PER_REFERENCE = 24  # library segments paired with each reference music segment in training
def reference_segments(segment_take: np.ndarray, has_music: np.ndarray, rng: np.random.Generator,
                       keep_takes=(), limit: int | None = None) -> np.ndarray:
    """Indices ``(R,)`` of the music segments the motion prior is measured against.

    Every music segment up to ``limit`` (:data:`dancekit.descriptors.PRIOR_REFERENCES`);
    beyond it all segments of ``keep_takes`` (the balance's held-out takes)
    and a seeded sample of the rest.
    """
    from .descriptors import PRIOR_REFERENCES

    limit = PRIOR_REFERENCES if limit is None else int(limit)
    music = np.flatnonzero(has_music)
    if len(music) <= limit:
        return music
    must = music[np.isin(segment_take[music], np.asarray(keep_takes, dtype=np.int64))]
    rest = np.setdiff1d(music, must)
    k = max(0, limit - len(must))
    return np.union1d(must, np.sort(rng.choice(rest, size=min(k, len(rest)), replace=False)))


def _leave_out_prior(per_take_sum: np.ndarray, per_take_n: np.ndarray, u: np.ndarray, *out_takes) -> np.ndarray:
    """Mean distance of segments ``u`` to the references outside ``out_takes`` (arrays of take ids per row)."""
    total = per_take_sum[u].sum(axis=1)
    n = np.full(len(u), per_take_n.sum())
    seen = np.zeros((len(u), per_take_sum.shape[1]), dtype=bool)
    for t in out_takes:
        t = np.broadcast_to(np.asarray(t, dtype=np.int64), (len(u),))
        fresh = ~seen[np.arange(len(u)), t]
        total = total - np.where(fresh, per_take_sum[u, t], 0.0)
        n = n - np.where(fresh, per_take_n[t], 0.0)
        seen[np.arange(len(u)), t] = True
    return np.where(n > 0, total / np.maximum(n, 1), per_take_sum[u].sum(axis=1) / max(per_take_n.sum(), 1))


def descriptor_training(library: list, dist_fn, seg_take: np.ndarray, has_music: np.ndarray,
                        rng: np.random.Generator, heldout: np.ndarray):
    """Everything the descriptor rating is fitted and balanced on.

    Returns a dict: per-segment descriptors (``prior_z``, ``intensity_rank``,
    ``duration_s``, ``bar_phase``, ``music_intensity``), the reference
    indices and their ``distances (S, R)``, per-take distance sums, the
    prior's mean/std, and the training rows ``X (N, 4)``, ``y (N,)``,
    ``row_music_take``, ``row_motion_take``, ``row_reference`` (the row's reference
    music segment, an index into ``refs``).
    """
    from .descriptors import (MUSIC_CONTEXT, choose_music_metric, motion_prior, music_context, music_intensity,
                              neighbour_weights, normalised_rank, pair_descriptors, song_music_vectors)
    from .pack_arrays import N_MUSIC_FEATURES

    S = len(seg_take)
    refs = reference_segments(seg_take, has_music, rng, keep_takes=heldout)
    ii, rr = np.meshgrid(np.arange(S), refs, indexing="ij")
    D = dist_fn(ii.ravel(), rr.ravel()).reshape(S, len(refs))
    ref_take = seg_take[refs]
    prior = motion_prior(D, seg_take, ref_take)
    mu, sd = float(prior.mean()), float(prior.std()) or 1.0
    n_takes = int(seg_take.max()) + 1
    per_take_sum = np.stack([D[:, ref_take == t].sum(axis=1) for t in range(n_takes)], axis=1)
    per_take_n = np.array([(ref_take == t).sum() for t in range(n_takes)], dtype=float)
    speed = np.concatenate([segment_speeds(a.motion.positions, a.segment_frames, PACK_FPS) for a in library])
    duration = np.concatenate([(a.segment_frames[:, 1] - a.segment_frames[:, 0]) / PACK_FPS for a in library])
    phase = np.concatenate([np.asarray(a.info.get("segment_bar_phase") or [-1] * len(a.segment_frames),
                                       dtype=np.int64) for a in library])
    m_int = np.concatenate([music_intensity(a.music_raw) if a.has_music else np.full(len(a.segment_frames), 0.5)
                            for a in library])
    intensity_rank = normalised_rank(speed)
    from .descriptors import segment_beat_alignment

    beat_align = np.concatenate([segment_beat_alignment(a.motion.positions, PACK_FPS, a.segment_frames)
                                 for a in library])
    # music neighbours: each reference's neighbours among the references of other takes
    width = N_MUSIC_FEATURES * (1 + MUSIC_CONTEXT)
    ref_music = np.concatenate([music_context(song_music_vectors(a.music_raw)) if a.has_music else
                                np.zeros((len(a.segment_frames), width)) for a in library])[refs]
    metric, metric_choice = choose_music_metric(ref_music, D, refs, ref_take, seg_take,
                                                rng.spawn(1)[0])  # leaves rng's stream as it was
    scaled = ref_music * np.sqrt(metric)
    nb = neighbour_weights(scaled, scaled, k=metric_choice["neighbours"], exclude=ref_take[:, None] == ref_take[None, :])
    nbr_z = ((nb @ D.T) - mu) / sd  # (R, S)
    # training rows: each reference music segment k against library segments of other takes
    k = np.repeat(refs, ROWS_PER_REFERENCE)
    r_of_k = np.repeat(np.arange(len(refs)), ROWS_PER_REFERENCE)
    u = rng.integers(0, S, size=len(k))
    ok = seg_take[u] != seg_take[k]
    k, r_of_k, u = k[ok], r_of_k[ok], u[ok]
    row_prior = _leave_out_prior(per_take_sum, per_take_n, u, seg_take[k], seg_take[u])
    # music rows are references (r_of_k), motion columns library segments (u)
    X = pair_descriptors(np.zeros(S), intensity_rank, duration, phase, m_int[refs], duration[refs], phase[refs],
                         r_of_k, u, nbr_z)
    X[:, 0] = (row_prior - mu) / sd
    y = labels(D[u, r_of_k])
    from .descriptors import descriptor_columns

    X_all = X
    X = X_all[:, descriptor_columns()]
    return {"X_all": X_all, "refs": refs, "distances": D, "ref_take": ref_take, "per_take_sum": per_take_sum,
            "per_take_n": per_take_n, "prior_mean_m": mu, "prior_std_m": sd, "prior_z": (prior - mu) / sd,
            "intensity_rank": intensity_rank, "duration_s": duration, "bar_phase": phase,
            "music_intensity": m_int, "X": X, "y": y, "row_music_take": seg_take[k],
            "ref_music": ref_music, "music_metric": metric, "music_metric_choice": metric_choice, "neighbours_z": nbr_z.astype(np.float32), "beat_alignment": beat_align,
            "row_motion_take": seg_take[u], "row_reference": r_of_k}


class HeldoutDances:
    """The balance's held-out takes danced by library segments, as synth assembles them, for
    their beat alignment (BAS) against their music and their captures' own.

    ``takes``: the corpus's library (pack order); ``library``: it as a
    :class:`dancekit.assemble.Library`; ``skeleton``: the pack's rig.
    """

    def __init__(self, takes: list, library, skeleton):
        self.takes, self.library, self.skeleton = takes, library, skeleton
        self._beats: dict = {}

    def _music(self, t: int):
        if t not in self._beats:
            from .alignment import beat_alignment, capture_on_music, music_bounds_of

            a = self.takes[t]
            bounds = music_bounds_of(a)
            music_beats, _, c_beats, _ = capture_on_music(a, bounds, a.motion.fps)
            self._beats[t] = (bounds, music_beats, beat_alignment(music_beats, c_beats))
        return self._beats[t]

    def fits(self, t: int, n: int) -> bool:
        """Take ``t`` has music and ``n`` segments (one path step per segment)."""
        a = self.takes[t]
        return bool(a.has_music and (a.info.get("sync") or {}) and len(a.segment_frames) == n)

    def capture_bas(self, t: int) -> float:
        """BAS of take ``t``'s capture on its music (as ``dancekit eval`` reports it)."""
        return float(self._music(t)[2])

    def bas(self, t: int, segments: np.ndarray) -> float:
        """BAS of take ``t``'s music danced by library ``segments (n,)`` (one per segment of ``t``)."""
        from .alignment import dance_beat_alignment

        bounds, music_beats, _ = self._music(t)
        return dance_beat_alignment(self.library, self.skeleton, np.asarray(segments, dtype=np.int64), bounds,
                                    music_beats, PACK_FPS)[0]


def descriptor_balance(tr: dict, make, graph, successors: np.ndarray, seg_take: np.ndarray,
                       heldout: np.ndarray, solver, rule: str = DEFAULT_BALANCE, edges: EdgeList | None = None,
                       jump: float | None = None, max_uses: int = 0, objective: str = DEFAULT_OBJECTIVE,
                       dance: "HeldoutDances | None" = None, beat_weight: float | None = None) -> dict:
    """Cross-validated lambda, successor cost, music weight and (with ``dance``) beat weight
    (:func:`dancekit.balance.choose_balance`) of the rating fitted to ``objective``
    (:func:`objective_rows`). ``beat_weight``: the beat term's weight of the grid (default
    :data:`dancekit.descriptors.BEAT_WEIGHT`), kept unless ``dance`` is given.

    Each held-out take gets a model fitted without it and a motion prior that
    leaves it out; its own segments are not candidates. With two takes no row
    leaves a take out altogether (each pairs one's music with the other's
    motion), so the model is fitted without the held-out take's music only
    (``heldout_fit_with_motion``); without this a two-take pack had no balance
    and replayed its takes (eval of three BVH salsa takes: take replay 0.99 at
    the default lambda 0.6). Also returns the
    held-out Spearman correlation of the rating (and of the motion prior
    alone) with the true ``Dist_m``, per take. A sparse graph comes as ``edges``
    (:class:`dancekit.graph.EdgeList`) with its good-jump cost ``jump``
    (:func:`dancekit.graph.sampled_good_jump_cost`); a dense one is read from ``graph``.
    """
    from .balance import FOLLOW_LAMBDA_GRID, choose_balance
    from .descriptors import pair_descriptors
    from .rating import row_spearman

    nodes = np.asarray(graph.nodes, dtype=np.int64)
    W = len(nodes)
    if edges is None:
        costs = dense_transitions(graph.costs)  # no self-loops; the balance adds the successor costs
        succ = successor_matrix(node_successors(nodes, successors))
    else:
        costs, succ = edges, None
    refs, D = tr["refs"], tr["distances"]
    cases, spearman, spearman_prior, kept, partial = [], {}, {}, [], []
    for t in heldout:
        r_idx = np.flatnonzero(tr["ref_take"] == t)
        if len(r_idx) < 4:
            continue
        keep = (tr["row_music_take"] != t) & (tr["row_motion_take"] != t)
        if not keep.any():  # two takes: every row pairs one's music with the other's motion
            keep = tr["row_music_take"] != t  # the held-out music stays out; its motion is no candidate
            partial.append(int(t))
        model = make().fit(*objective_rows(tr, make, objective, keep))
        prior_t = _leave_out_prior(tr["per_take_sum"], tr["per_take_n"], nodes, np.full(W, t), seg_take[nodes])
        pz = np.zeros(len(seg_take))
        pz[nodes] = (prior_t - tr["prior_mean_m"]) / tr["prior_std_m"]
        jj, uu = np.meshgrid(r_idx, nodes, indexing="ij")
        X = pair_descriptors(pz, tr["intensity_rank"], tr["duration_s"], tr["bar_phase"], tr["music_intensity"][refs],
                             tr["duration_s"][refs], tr["bar_phase"][refs], jj.ravel(), uu.ravel(), tr["neighbours_z"])
        from .descriptors import descriptor_columns

        base = model.predict(X[:, descriptor_columns()]).reshape(len(r_idx), W)
        mis = X[:, 1].reshape(len(r_idx), W)
        own = seg_take[nodes] == t
        truth = D[nodes][:, r_idx].T  # (n_t, W)
        spearman[int(t)] = row_spearman(base[:, ~own], truth[:, ~own])
        spearman_prior[int(t)] = row_spearman(np.broadcast_to(pz[nodes][~own], truth[:, ~own].shape), truth[:, ~own])
        cases.append((base, mis, own, truth))
        kept.append(int(t))

    from .descriptors import BEAT_WEIGHT

    off_beat = (1.0 - tr["beat_alignment"][nodes])[None, :]

    def rate(k, mw, bw):
        base, mis, own, _ = cases[k]
        R = np.clip(base + mw * mis + bw * off_beat, 0.0, 1.0)
        R[:, own] = np.inf
        return R

    if jump is None:
        jump = good_jump_cost(costs, succ)
    intensity = None
    if rule == "energy":  # how energetic each held-out dancer is: the mean intensity rank of its own segments
        intensity = (tr["intensity_rank"][nodes], [float(tr["intensity_rank"][seg_take == t].mean()) for t in kept])
    follow = None
    if rule == "follow":  # each held-out take's music loudness per segment, and its dancer's own link to it
        from .balance import intensity_correlation

        ref_music, ref_motion = tr["music_intensity"][refs], tr["intensity_rank"][refs]
        of_take = [tr["ref_take"] == t for t in kept]
        music = [ref_music[sel] for sel in of_take]
        own = [intensity_correlation(ref_music[sel], ref_motion[sel]) for sel in of_take]
        follow = (tr["intensity_rank"][nodes], music, own)
    beat = None
    if dance is not None:  # the beat weight: held-out dances assembled, their BAS against the captures'
        if all(dance.fits(t, int((tr["ref_take"] == t).sum())) for t in kept):
            beat = (lambda k, path: dance.bas(kept[k], nodes[path]), [dance.capture_bas(t) for t in kept])
    out = choose_balance(rate, [c[3] for c in cases], costs, succ, jump, solver, intensity=intensity,
                         follow_lambdas=FOLLOW_LAMBDA_GRID,
                         max_uses=max_uses, follow=follow, beat=beat,
                         beat_weight=BEAT_WEIGHT if beat_weight is None else float(beat_weight))
    out["rule"] = rule
    out["typical_jump"] = jump
    out["heldout_takes"] = [int(t) for t in heldout]
    out["heldout_fit_with_motion"] = partial  # takes whose held-out model saw their motion (two-take packs)
    out["heldout_spearman"] = spearman
    out["heldout_spearman_prior"] = spearman_prior
    return out


def objective_rows(tr: dict, make, objective: str, keep: np.ndarray | None = None, X: np.ndarray | None = None):
    """The training rows ``(X (N, K), y (N,))`` the descriptor rating's learner is fitted
    on for ``objective``, ``rank`` or ``label`` (:data:`dancekit.rating.OBJECTIVES`).

    ``keep (rows,)`` bool selects rows (a held-out fit), ``X`` replaces ``tr["X"]`` (the
    accuracy table's prior-only rows). ``rank`` moves each reference music segment's
    rows onto the overall mean (:func:`dancekit.rating.within_groups`), descriptors too
    when the learner is linear (:attr:`dancekit.plugins.Learner.linear`).
    """
    from .rating import within_groups

    X = tr["X"] if X is None else X
    y = tr["y"]
    if keep is not None:
        X, y = X[keep], y[keep]
    if objective == "label":
        return X, y
    groups = tr["row_reference"] if keep is None else tr["row_reference"][keep]
    return within_groups(X, y, groups, features=bool(getattr(make(), "linear", False)))


class _FirstColumn:
    """A learner on the first descriptor only (the motion prior), for the accuracy table."""

    def __init__(self, make):
        self.make = make

    def fit(self, X, y):
        self.model_ = self.make().fit(np.asarray(X)[:, :1], y)
        return self

    def predict(self, X):
        return self.model_.predict(np.asarray(X)[:, :1])


def _rounded(q: float) -> float | None:
    """A held-out Spearman for the manifest: 4 places, None when it could not be measured."""
    return round(float(q), 4) if np.isfinite(q) else None


def rating_entry(rating: str, tr: dict | None, balance: dict | None, max_uses: int = DEFAULT_MAX_USES,
                 objective: str = DEFAULT_OBJECTIVE, beat_weight: float | str | None = None) -> dict:
    """The manifest's ``rating`` entry: kind, descriptors, prior scale, synthesis balance and
    the use limit (``max_uses``) synth applies, with which the balance was chosen."""
    from .descriptors import DESCRIPTOR_NAMES
    from .defaults import DEFAULT_LAMBDA

    if rating == "paper":
        return {"kind": "paper", "lambda": DEFAULT_LAMBDA, "successor_cost": 0.0, "music_weight": 0.0,
                "max_uses": int(max_uses)}
    from .descriptors import BEAT_WEIGHT, MUSIC_CONTEXT, RATING_DESCRIPTORS

    chosen = balance is not None and "bas_needed" in balance
    mc = tr.get("music_metric_choice")
    entry = {"kind": "descriptors", "descriptors": list(DESCRIPTOR_NAMES),
             "beat_weight": balance["beat_weight"] if balance is not None else
             (BEAT_WEIGHT if beat_weight in (None, "auto") else float(beat_weight)),
             # "auto": chosen by the balance; "fixed": as given (or auto that had no held-out takes)
             "beat_weight_rule": "auto" if chosen else "fixed",
             "objective": objective,
             "music_context": MUSIC_CONTEXT,
             # the music distance the neighbours are found with, and each candidate's held-out ranking
             "music_metric": {"chosen": mc["chosen"], **{k: _rounded(mc[k]) for k in ("fitted", "euclidean")},
                              # the music neighbours' count, and each count's held-out ranking under the distance
                              "neighbours": mc["neighbours"],
                              "by_neighbours": {str(k): _rounded(q) for k, q in mc["by_neighbours"].items()}}
             if mc else None,
             "descriptors_used": list(RATING_DESCRIPTORS),
             "prior": {"references": int(len(tr["refs"])), "mean_m": round(tr["prior_mean_m"], 6),
                       "std_m": round(tr["prior_std_m"], 6)},
             "lambda": DEFAULT_LAMBDA, "successor_cost": 0.0, "music_weight": 0.0, "max_uses": int(max_uses),
             "balance": None}
    if balance is not None:
        entry.update({"lambda": balance["lambda"], "successor_cost": round(balance["successor_cost"], 6),
                      "music_weight": balance["music_weight"],
                      "balance": {"heldout_takes": balance["heldout_takes"],
                                  **({"heldout_fit_with_motion": balance["heldout_fit_with_motion"]}
                                     if balance["heldout_fit_with_motion"] else {}),  # two-take packs
                                  "successor_cost_rel": balance["successor_cost_rel"],
                                  "typical_jump": round(balance["typical_jump"], 6),
                                  "heldout_W_m": round(balance["W"], 5), "rule": balance["rule"],
                                  **({k: round(balance[k], 5) for k in ("bas", "bas_dancers", "bas_needed")}
                                     if "bas_needed" in balance else {}),
                                  # rule follow: the held-out dances' loudness-to-intensity link and the need
                                  **({k: round(balance[k], 5) for k in ("intensity_corr", "intensity_corr_needed",
                                                                         "intensity_corr_dancers")}
                                     if "intensity_corr_needed" in balance else {}),
                                  "heldout_spearman": {str(k): round(v, 4) for k, v in balance["heldout_spearman"].items()},
                                  "heldout_spearman_prior": {str(k): round(v, 4) for k, v in
                                                             balance["heldout_spearman_prior"].items()},
                                  "table": [{k: (round(v, 5) if isinstance(v, float) else v) for k, v in r.items()}
                                            for r in balance["table"]]}})
    return entry
