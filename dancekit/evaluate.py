"""``dancekit eval``: choreography methods against real dances they have not seen (paper 6.2).

Protocol
--------
Leave one song out per genre: for each held-out take the pack is rebuilt from
the other takes (per-take analysis comes from the :mod:`dancekit.corpus`
cache, so a fold is mostly training), and every method choreographs the
held-out song's *own* music segments: the take is cut into its pairs by the
same analysis as training (``analyse_path``: beats, sync, ``segment_frames``),
the music segments are ``bounds = offset + scale * segment_frames / fps``, so
segment ``j`` of a synthesised dance corresponds to segment ``j`` of the
capture, which is the gold standard. ``folds=K`` evaluates K held-out songs
(a seeded choice) instead of all; ``test_paths`` trains one pack on
``data_paths`` and evaluates other takes.

Every method's path goes through the same :func:`dancekit.assemble.assemble`
at the pack's 30 fps.

Metrics (per held-out song and method)
--------------------------------------
``W``
    Synthesis error (eq. 9): mean over segments of ``Dist_m`` (metres,
    :func:`dancekit.distance.pair_distances` with mirror) between captured
    segment ``j`` and synthesised segment ``j`` (root-relative key joints).
``G``
    Share of the gap from ``random`` to ``oracle`` closed,
    ``(W_random - W) / (W_random - W_oracle)`` (:func:`gap_closed`).
``bas``
    Beat alignment score, Bailando's direction: mean over *music* beats of
    ``exp(-d^2 / (2 sigma^2))``, ``d`` the distance to the nearest motion beat,
    ``sigma = 3 frames at 60 fps = 0.05 s``. Motion beats are the local minima
    of the kinetic velocity (mean joint speed) after a Gaussian smoothing of
    5 frames at 60 fps (0.083 s), as Bailando. ``bas_fact``: the FACT variant,
    the mean over *motion* beats of the Gaussian of the distance to the
    nearest music beat. Only beats inside the danced span count.
``skating``, ``slide_m``, ``float_m``, ``both_up``, ``contact_share``, ``penetration_m``
    Feet (:func:`dancekit.feet.foot_figures`) under contact labels: the
    capture's own (:func:`dancekit.feet.foot_contacts`), and for an
    assembled dance those of the library frames it plays
    (:func:`dancekit.assemble.assembled_contacts`). ``skating`` is the share
    of contact frames whose foot slides faster than
    :data:`dancekit.feet.SKATE_MPS`. Dances are foot-locked unless
    ``foot_lock`` is off. ``skating_height`` is the earlier fixed-height test
    (toes below 5 cm, vertical speed < 0.1 m/s, sliding > 0.1 m/s,
    :func:`foot_skating_ratio`).
``seam_over_p99`` / ``seam_accel_ratio``
    Per seam the peak joint acceleration (max over joints and over +-2
    frames); the share of seams above the captured dance's 99th percentile
    of per-frame peak acceleration, and the median seam peak over that
    percentile. The capture's own figure uses its segment boundaries.
``coverage``
    Share of the pack's graph nodes a method uses for the song; the table
    also gives the pooled share over all songs.
``choice_pct``
    Mean percentile of the chosen segment's ``Dist_m`` to the captured
    segment within the library (0 = the oracle's pick, 50 = chance).
``successor_share``
    Share of a path's transitions that simply play a library take on (the
    natural next segment): 1 means the method replays captured stretches.
``diversity``
    Per method, over its dances of all held-out songs: mean pairwise
    Euclidean distance of the dances' kinetic feature vectors (per joint
    mean and std of speed and of acceleration, :func:`kinetic_features`),
    each feature standardised over all dances of all methods and captures.

Learner diagnostics: the pack's eq.-2 cross-validated accuracy (mean over
folds) and, on the held-out song, ``accuracy_eq2 = 1 - mean |R - L|`` with
``L`` the eq.-1 labels of the true ``Dist_m`` of every (music segment,
library segment) pair, beside ``accuracy_constant``, the same for the best
constant prediction (the median label), the mean per-segment Spearman
correlation between ``R`` and ``Dist_m`` (also for the ``rhythm`` cost, and
``spearman_learned_vs_dist`` and ``accuracy_learned_eq2`` for a descriptor
rating without its music and beat terms, which trade ranking for following
the music) and
``score_spread``, the mean per-segment standard deviation of ``R``.

Statistics: mean and standard deviation over songs; paired Wilcoxon
signed-rank tests (``scipy.stats.wilcoxon``, two-sided) of each method
against ``dancekit`` per metric.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
from .defaults import (DEFAULT_BALANCE, DEFAULT_BEAT_RULE, EVAL_LEARNERS, DEFAULT_MAX_USES, DEFAULT_OBJECTIVE,
                       DEFAULT_SOLVER)

from .errors import ArgumentError, DancekitError
from .alignment import (BAS_SIGMA_S, BAS_SMOOTH_S, beat_alignment, capture_on_music, dance_beat_alignment,
                        music_bounds_of)
from .balance import intensity_correlation
from .methods import ChoreographyContext
from .rating import row_spearman

CONTACT_HEIGHT_M = 0.05
CONTACT_VERTICAL_MPS = 0.1
SLIDE_MPS = 0.1
SEAM_RADIUS_FRAMES = 2
FOOT_JOINTS = ("LeftToes", "RightToes")
REFERENCE = ("random", "oracle")
#: Methods marked "(ref)" in the table: references, not choreographers.
REFERENCE_NAMES = ("oracle", "family_oracle", "section_oracle")
FEET_METRICS = ("skating", "slide_m", "float_m", "both_up", "contact_share", "penetration_m", "skating_height")
PER_SONG_METRICS = ("W", "G", "bas", "bas_fact", *FEET_METRICS, "seam_over_p99", "seam_accel_ratio", "seams_on_bar",
                    "coverage", "choice_pct", "successor_share", "run_length_beats", "intensity_corr",
                    "structure_corr", "W_walk_std", "family_match", "family_chance", "family_odds",
                    "family_odds_chance")
#: Independent walks averaged for a stochastic method (random, sms).
N_WALKS = 10
#: The pack balance's held-out figures each fold's result repeats (``per_song[].balance_choice``).
BALANCE_CHOICE_FIGURES = ("heldout_W_m", "bas", "bas_dancers", "bas_needed", "intensity_corr", "intensity_corr_needed",
                          "intensity_corr_dancers")


# -- metrics -------------------------------------------------------------------
def foot_skating_ratio(foot_positions: np.ndarray, fps: float, height_m: float = CONTACT_HEIGHT_M,
                       vertical_mps: float = CONTACT_VERTICAL_MPS, slide_mps: float = SLIDE_MPS) -> float:
    """Share of foot-frames in contact yet sliding.

    Parameters
    ----------
    foot_positions : (F, K, 3) metres, Y up, floor at Y = 0 (K feet)
    fps : frames per second
    height_m, vertical_mps : contact = height below ``height_m`` and vertical
        speed below ``vertical_mps``
    slide_mps : sliding = horizontal speed above this

    Returns
    -------
    float in [0, 1] (over all F-1 frame steps and K feet)
    """
    p = np.asarray(foot_positions, dtype=float)
    if p.ndim == 2:
        p = p[:, None]
    if len(p) < 2:
        return 0.0
    d = np.diff(p, axis=0) * fps
    h = 0.5 * (p[1:, :, 1] + p[:-1, :, 1])
    contact = (h < height_m) & (np.abs(d[..., 1]) < vertical_mps)
    sliding = np.linalg.norm(d[..., [0, 2]], axis=-1) > slide_mps
    return float((contact & sliding).mean())


def peak_accelerations(positions: np.ndarray, fps: float) -> np.ndarray:
    """Per-frame peak joint acceleration ``(F,)`` m/s^2 (max over joints; ends repeat)."""
    p = np.asarray(positions, dtype=float)
    if len(p) < 3:
        return np.zeros(len(p))
    a = np.linalg.norm(np.diff(p, 2, axis=0), axis=-1).max(axis=1) * fps * fps
    return np.concatenate([a[:1], a, a[-1:]])


def seam_figures(positions: np.ndarray, fps: float, seam_frames: np.ndarray, reference_p99: float,
                 radius: int = SEAM_RADIUS_FRAMES) -> dict:
    """Seam accelerations against a reference 99th percentile.

    Returns ``seam_over_p99`` (share of seams whose peak acceleration within
    +-``radius`` frames exceeds ``reference_p99``) and ``seam_accel_ratio``
    (median seam peak / ``reference_p99``).
    """
    acc = peak_accelerations(positions, fps)
    s = np.asarray(seam_frames, dtype=np.int64)
    s = s[(s >= 0) & (s < len(acc))]
    if s.size == 0 or not reference_p99 > 0:
        return {"seam_over_p99": 0.0, "seam_accel_ratio": 0.0}
    idx = np.clip(s[:, None] + np.arange(-radius, radius + 1)[None, :], 0, len(acc) - 1)
    peak = acc[idx].max(axis=1)
    return {"seam_over_p99": float((peak > reference_p99).mean()),
            "seam_accel_ratio": float(np.median(peak) / reference_p99)}


def kinetic_features(positions: np.ndarray, fps: float) -> np.ndarray:
    """Kinetic feature vector ``(4 J,)`` of a dance: per joint mean/std of speed and acceleration."""
    p = np.asarray(positions, dtype=float)
    v = np.linalg.norm(np.diff(p, axis=0), axis=-1) * fps
    a = np.linalg.norm(np.diff(p, 2, axis=0), axis=-1) * fps * fps
    return np.concatenate([v.mean(0), v.std(0), a.mean(0), a.std(0)])


def diversity(vectors: np.ndarray, mean: np.ndarray | None = None, std: np.ndarray | None = None) -> float:
    """Mean pairwise Euclidean distance of standardised feature vectors ``(N, D)``.

    ``mean``/``std`` standardise (default: the vectors' own); 0 for N < 2.
    """
    X = np.asarray(vectors, dtype=float)
    if len(X) < 2:
        return 0.0
    mu = X.mean(0) if mean is None else mean
    sd = X.std(0) if std is None else std
    Z = (X - mu) / np.where(sd > 1e-12, sd, 1.0)
    d = np.linalg.norm(Z[:, None] - Z[None, :], axis=-1)
    return float(d[np.triu_indices(len(X), 1)].mean())


def segment_kinetic_energy(positions: np.ndarray, fps: float, frames: np.ndarray) -> np.ndarray:
    """Mean kinetic energy per unit mass ``(n,)`` J/kg of each segment: mean over frames of ``sum_j |v_j|^2 / 2``.

    ``positions (F, J, 3)`` metres; ``frames (n, 2)`` int [start, stop) per segment.
    """
    p = np.asarray(positions, dtype=float)
    v2 = (np.gradient(p, axis=0) * fps) ** 2 if len(p) > 1 else np.zeros_like(p)
    e = 0.5 * v2.sum(axis=(1, 2))
    c = np.concatenate([[0.0], np.cumsum(e)])
    a = np.clip(np.asarray(frames)[:, 0], 0, len(e))
    b = np.clip(np.asarray(frames)[:, 1], a + 1, len(e))
    return (c[b] - c[a]) / np.maximum(b - a, 1)


def structure_agreement(music_vectors: np.ndarray, motion_vectors: np.ndarray) -> float:
    """Correlation of the music's and the motion's beat-level self-similarity.

    Both ``(n, D)`` per-segment descriptor vectors are standardised per
    dimension; the self-similarity of segments ``i, j`` is minus their
    Euclidean distance; the result is the Pearson correlation of the two
    matrices' upper triangles (0 when either is constant).
    """
    def ssm(X):
        X = np.asarray(X, dtype=float)
        X = (X - X.mean(0)) / np.where(X.std(0) > 1e-12, X.std(0), 1.0)
        d = np.linalg.norm(X[:, None] - X[None, :], axis=-1)
        return -d[np.triu_indices(len(X), 1)]
    if len(music_vectors) < 3:
        return 0.0
    a, b = ssm(music_vectors), ssm(motion_vectors)
    if a.std() < 1e-12 or b.std() < 1e-12:
        return 0.0
    return float(np.corrcoef(a, b)[0, 1])


def segment_motion_vectors(positions: np.ndarray, fps: float, frames: np.ndarray) -> np.ndarray:
    """Per-segment motion descriptor ``(n, 2 J)``: each joint's mean speed and mean height."""
    p = np.asarray(positions, dtype=float)
    sp = np.linalg.norm(np.gradient(p, axis=0), axis=-1) * fps if len(p) > 1 else np.zeros(p.shape[:2])
    out = []
    for a, b in np.asarray(frames):
        b = max(int(b), int(a) + 1)
        out.append(np.concatenate([sp[a:b].mean(0), p[a:b, :, 1].mean(0)]))
    return np.asarray(out)


def run_length_beats(segments: np.ndarray, library: dict) -> float:
    """Mean length, in music segments, of the runs that play one captured take on."""
    if len(segments) == 0:
        return 0.0
    return float(len(segments) / (int((~plays_on(segments, library)).sum()) + 1))


def gap_closed(w_method, w_random, w_oracle):
    """G = (W_random - W_method) / (W_random - W_oracle); NaN where the gap is 0."""
    num = np.asarray(w_random, dtype=float) - np.asarray(w_method, dtype=float)
    den = np.asarray(w_random, dtype=float) - np.asarray(w_oracle, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.where(np.abs(den) > 1e-12, num / np.where(den == 0, 1, den), np.nan)
    return float(g) if g.ndim == 0 else g


def coverage(paths, n_nodes: int) -> float:
    """Share of ``n_nodes`` library segments used by ``paths`` (one path or a list)."""
    if n_nodes <= 0:
        raise ArgumentError("coverage needs a library with at least one segment")
    if isinstance(paths, np.ndarray) and paths.ndim == 1:
        paths = [paths]
    used = np.unique(np.concatenate([np.asarray(p, dtype=np.int64).ravel() for p in paths]))
    return float(len(used) / n_nodes)


def plays_on(segments: np.ndarray, library) -> np.ndarray:
    """``(n - 1,)`` bool: each transition of a path plays a take on (segment ``s`` to
    ``s + 1`` of the same take, contiguous in its frames), rather than a seam.

    ``segments (n,)`` library segment indices; ``library`` the pack's
    :class:`dancekit.pack_arrays.LibraryArrays` (``segment_take``, ``segment_frames``).
    """
    s = np.asarray(segments, dtype=np.int64)
    if len(s) < 2:
        return np.zeros(0, dtype=bool)
    a, b = s[:-1], s[1:]
    take = np.asarray(library.segment_take)
    fr = np.asarray(library.segment_frames, dtype=float)
    bb = np.minimum(b, len(take) - 1)
    return (b == a + 1) & (b < len(take)) & (take[a] == take[bb]) & (np.abs(fr[bb, 0] - fr[a, 1]) < 0.5)


def successor_share(segments: np.ndarray, library) -> float:
    """Share of a path's transitions that play a take on (:func:`plays_on`); 0 under 2 segments."""
    on = plays_on(segments, library)
    return float(on.mean()) if len(on) else 0.0


def bar_line_seams(segments: np.ndarray, library, music_bar_phase: np.ndarray) -> float:
    """Share of a path's seams (transitions that do not play a take on) that fall
    on a bar line: music segments whose bar phase is 0. Seams into segments of
    unknown phase (-1) are left out; NaN when no seam is left.

    ``segments (n,)`` library segment indices, ``music_bar_phase (n,)`` int.
    """
    ph = np.asarray(music_bar_phase, dtype=np.int64)
    if len(segments) < 2:
        return float("nan")
    seam = ~plays_on(segments, library) & (ph[1:] >= 0)
    return float((ph[1:][seam] == 0).mean()) if seam.any() else float("nan")


def heldout_bar_phase(analysis) -> np.ndarray:
    """``(P,)`` bar phase of each of a held-out take's music segments from its music
    alone (-1 unknown): bar-unit takes cut at the music's downbeats are all 0."""
    n = len(analysis.segment_frames)
    if analysis.info.get("unit") == "bar":
        return np.zeros(n, np.int64) if analysis.info.get("bar_source") == "music" else np.full(n, -1, np.int64)
    ph = analysis.info.get("segment_bar_phase")
    return np.asarray(ph, dtype=np.int64) if ph is not None and len(ph) == n else np.full(n, -1, np.int64)


def paired_wilcoxon(x, y) -> float | None:
    """Two-sided paired Wilcoxon signed-rank p-value, None when undefined (all equal, n < 2)."""
    from scipy.stats import wilcoxon

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 2 or np.allclose(x, y):
        return None
    try:
        return float(wilcoxon(x, y).pvalue)
    except ValueError:
        return None


# -- one held-out song ---------------------------------------------------------------
def capture_segments_of(analysis) -> list[np.ndarray]:
    """Root-relative key-joint positions of each of a take's segments (as build-pack cuts them)."""
    from .distance import segment_key_positions

    pos = analysis.motion.positions
    names = analysis.motion.skeleton.names
    out = []
    for f0, f1 in analysis.segment_frames:
        i0, i1 = int(np.floor(f0)), int(np.ceil(f1)) + 1
        out.append(segment_key_positions(pos[i0:min(i1, len(pos))], names))
    return out


def synth_segment_frames(bounds: np.ndarray, fps: float, n_frames: int) -> np.ndarray:
    """``(n, 2)`` int frame ranges [start, stop) of each music segment in an assembled motion."""
    t0 = bounds[0, 0]
    a = np.clip(np.rint((bounds[:, 0] - t0) * fps).astype(int), 0, n_frames - 1)
    b = np.clip(np.rint((bounds[:, 1] - t0) * fps).astype(int) + 1, a + 2, n_frames)
    return np.stack([a, b], axis=1)


def _mean_std(x) -> dict:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"mean": None, "std": None, "n": 0}
    return {"mean": float(x.mean()), "std": float(x.std(ddof=1)) if x.size > 1 else 0.0, "n": int(x.size)}


def _families_at(answer: dict, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Family, section and bar cue of the scripted beat nearest to each time ``(n,)`` seconds."""
    bt = answer["beat_times"]
    i = np.clip(np.searchsorted(bt, np.asarray(times) - 1e-6), 0, len(bt) - 1)
    j = np.clip(i - 1, 0, len(bt) - 1)
    i = np.where(np.abs(bt[j] - times) < np.abs(bt[i] - times), j, i)
    return answer["family"][i], answer["section"][i], answer["cue"][i]


def library_families(known: dict, pack, nodes: np.ndarray) -> np.ndarray:
    """Scripted family ``(w,)`` (object) of each graph node's first beat ("" for a take not in ``known``)."""
    takes = pack.manifest["takes"]
    L = pack.library
    lib_fam = np.full(len(nodes), "", dtype=object)
    fps = float(pack.manifest["fps"])
    for t in np.unique(L.segment_take[nodes]):
        sel = np.flatnonzero(L.segment_take[nodes] == t)
        name = takes[int(t)]["name"]
        if name in known:
            lib_fam[sel] = _families_at(known[name], L.segment_frames[nodes[sel], 0] / fps)[0]
    return lib_fam


def scripted_answer(known: dict, song: str, bounds: np.ndarray, pack, nodes: np.ndarray) -> dict:
    """The known choreography of a generated song, per music segment and graph node.

    Returns ``family (n,)``, ``section (n,)`` (object), ``cue (n,)`` and
    ``beat_in_bar (n,)`` of each music segment's first beat (starter songs
    are 4/4 from beat 0), and ``library_family (w,)`` (:func:`library_families`).
    """
    a = known[song]
    family, section, cue = _families_at(a, bounds[:, 0])
    beat = np.clip(np.searchsorted(a["beat_times"], bounds[:, 0] - 0.5 * np.median(np.diff(a["beat_times"]))),
                   0, len(a["beat_times"]) - 1)
    return {"family": family, "section": section, "cue": cue, "beat_in_bar": beat % 4,
            "library_family": library_families(known, pack, nodes)}


def family_figures(answer: dict, path: np.ndarray) -> dict:
    """How often a path dances the scripted move family (generated takes, a known answer).

    ``answer`` is :func:`scripted_answer`. ``family_match``: share of music
    segments whose chosen library segment is of the family the scripted
    choreographer danced on that beat; ``family_chance``: the same for a
    library segment drawn at random (the share of the library in that
    family, averaged over the beats); ``family_odds``: mean odds of the
    chosen segment's family under the script's odds for the beat's section
    kind (:data:`FAMILY_ODDS`), and ``family_odds_chance`` the same at random.
    """
    from .starter.choreographer import FAMILY_ODDS

    truth, section, lib_fam = answer["family"], answer["section"], answer["library_family"]
    chosen = lib_fam[np.asarray(path)]
    fams = sorted({f for f in lib_fam if f})
    share = {f: float(np.mean(lib_fam == f)) for f in fams}
    odds = np.array([FAMILY_ODDS.get(k, {}).get(f, 0.0) for k, f in zip(section, chosen)])
    odds_chance = np.array([sum(share.get(f, 0.0) * p for f, p in FAMILY_ODDS.get(k, {}).items()) for k in section])
    return {"family_match": float(np.mean(chosen == truth)),
            "family_chance": float(np.mean([share.get(f, 0.0) for f in truth])),
            "family_odds": float(odds.mean()), "family_odds_chance": float(odds_chance.mean())}


def heldout_music_descriptors(analysis, bounds: np.ndarray) -> dict:
    """Music descriptors of a held-out take's segments (as the descriptor rating reads them)."""
    from .descriptors import music_intensity, song_music_vectors

    phase = analysis.info.get("segment_bar_phase")
    phase = np.asarray(phase if phase is not None and len(phase) == len(bounds) else [-1] * len(bounds),
                       dtype=np.int64)
    return {"intensity_rank": music_intensity(analysis.music_raw), "duration_s": bounds[:, 1] - bounds[:, 0],
            "bar_phase": phase, "music_vectors": song_music_vectors(analysis.music_raw)}


def balance_landscape(ctx, path: np.ndarray, random_paths: list[np.ndarray]) -> dict | None:
    """How well the pack's balance chose for this held-out song: the song's ``W`` at every
    point of the pack's cross-validated balance table, solved as ours solves
    (:meth:`ChoreographyContext.solve` at that point's lambda and transitions: the use
    limit and the standing limit), against the point the pack chose.

    ``W`` here is the DP's (mean ``Dist_m`` between the captured segment and the chosen
    library segment, :attr:`ChoreographyContext.capture_distances`), not the assembled
    dance's, and so is each ``G``: against the random walks' (``random_paths``) and the
    per-beat oracle's DP-level ``W``. ``path (n,)``: ours' choice. Returns None for a pack
    without a balance table (the paper's rating).

    Returns
    -------
    dict: ``points`` (one per table row: ``lambda``, ``successor_cost_rel``,
    ``music_weight``, the balance's ``heldout_W`` and this song's ``test_W``, ``G``),
    ``chosen``, ``best`` and ``median`` (the ``G`` of ours' path, of the table's best point
    for this song and of its median point), ``chosen_point`` (the index of the pack's own
    balance among ``points``; None when ``--lambda`` overrides it) and the DP-level
    ``random_W`` and ``oracle_W``
    """
    from .graph import dense_transitions
    from .score import pack_scores
    from .solve import Transitions

    b = ((ctx.pack.manifest.get("rating") or {}).get("balance") or {})
    table = b.get("table")
    if not table:
        return None
    D = ctx.capture_distances
    rows = np.arange(ctx.n)

    def w_of(p):
        return float(D[rows, np.asarray(p, dtype=np.int64)].mean())

    w_random = float(np.mean([w_of(p) for p in random_paths]))
    w_oracle = float(D.min(axis=1).mean())

    def g_of(w):
        return gap_closed(w, w_random, w_oracle)

    own = ctx.balance
    own_rel = own["successor_cost"] / b["typical_jump"] if b.get("typical_jump") else None
    ratings, graphs, points, own_point = {}, {}, [], None
    for r in table:
        lam, rel, mw = float(r["lambda"]), float(r["successor_cost_rel"]), float(r["music_weight"])
        bw = float(r.get("beat_weight", own["beat_weight"]))  # tables before the beat weight: the pack's
        own_c = own_rel is not None and abs(rel - own_rel) < 1e-4  # the table rounds the relative cost
        if (mw, bw) not in ratings:  # the pack's own weights: ours' rating itself
            ratings[(mw, bw)] = ctx.scores if (mw, bw) == (own["music_weight"], own["beat_weight"]) else \
                pack_scores(ctx.pack, ctx.nodes, ctx.music_features, ctx.music_descriptors, music_weight=mw,
                            beat_weight=bw)
        if rel not in graphs:  # the pack's own successor cost: ours' transitions themselves
            cost = rel * float(b["typical_jump"])
            graphs[rel] = ctx.transitions if own_c else Transitions.dense(
                dense_transitions(ctx.costs, ctx.pack.successor_nodes() if cost else None, cost))
        w = w_of(ctx.solve(ratings[(mw, bw)], max_uses=ctx.max_uses, standing=ctx.standing, lam=lam,
                           transitions=graphs[rel]))
        if own_c and lam == own["lambda"] and (mw, bw) == (own["music_weight"], own["beat_weight"]):
            own_point = len(points)
        points.append({"lambda": lam, "successor_cost_rel": rel, "music_weight": mw, "beat_weight": bw,
                       "heldout_W": float(r["W"]), "test_W": w, "G": g_of(w)})
    gs = np.array([q["G"] for q in points])
    return {"points": points, "chosen": g_of(w_of(path)), "chosen_point": own_point, "best": float(gs.max()),
            "median": float(np.median(gs)), "random_W": w_random, "oracle_W": w_oracle}


def evaluate_song(pack, analysis, methods, seed: int = 0, lam: float | None = None, solver=None,
                  keep_beats: bool = False, walks: int = N_WALKS, known: dict | None = None,
                  foot_lock: bool = True, max_uses: int = DEFAULT_MAX_USES,
                  landscape: bool = False) -> tuple[dict, dict]:
    """Every method on one held-out take.

    Stochastic methods (``random``, ``sms``) are run ``walks`` times with
    independent generators; their figures are the means over the walks
    (``W_walk_std`` is the spread of W between walks). ``landscape``: also
    ``balance_landscape`` (:func:`balance_landscape`; needs ``dancekit`` and ``random``).

    Returns ``(figures, extras)``: figures is JSON-able per-method metrics
    (plus ``capture`` and ``heldout`` diagnostics); extras holds arrays
    (paths, kinetic feature vectors, beats) for the aggregate figures.
    """
    from .assemble import Library
    from .feet import foot_contacts, foot_figures
    from .distance import KEY_JOINTS, key_mirror_indices, labels, pair_distances, segment_key_positions
    fps = float(pack.manifest["fps"])
    bounds = music_bounds_of(analysis)
    cap_segs = capture_segments_of(analysis)
    src = Path(analysis.source)
    audio = src / "audio.mp3" if (src / "audio.mp3").exists() else None
    ctx = ChoreographyContext(pack, bounds, _normalised_music(pack, analysis), analysis.music_raw,
                              seed=seed, audio_path=audio, capture_segments=cap_segs, lam=lam,
                              solver=solver, max_uses=max_uses,
                              music_descriptors=heldout_music_descriptors(analysis, bounds))
    if known is not None:
        ctx.answer = scripted_answer(known, analysis.name, bounds, pack, ctx.nodes)
    library = Library.from_pack(pack)
    skeleton = pack.skeleton
    mirror = key_mirror_indices(KEY_JOINTS)
    names = skeleton.names
    foot = [names.index(j) for j in FOOT_JOINTS]
    music_beats, c_pos, c_beats, first = capture_on_music(analysis, bounds, fps)
    music_int = ctx.music_intensity
    music_vec = np.asarray(analysis.music_raw, float).mean(axis=1)
    bar_phase = heldout_bar_phase(analysis)

    # the capture, on the music clock
    cpos = analysis.motion.positions
    names_c = analysis.motion.skeleton.names
    c_acc_p99 = float(np.percentile(peak_accelerations(c_pos, fps), 99))
    c_seams = np.rint(analysis.segment_frames[1:, 0] - first).astype(int)
    c_seg = np.stack([np.floor(analysis.segment_frames[:, 0]), np.ceil(analysis.segment_frames[:, 1]) + 1],
                     axis=1).astype(int)
    capture = {"bas": beat_alignment(music_beats, c_beats), "bas_fact": beat_alignment(c_beats, music_beats),
               "skating_height": foot_skating_ratio(c_pos[:, foot], fps), "accel_p99_mps2": c_acc_p99,
               **foot_figures(c_pos, names_c, fps, foot_contacts(c_pos, names_c, fps)),
               "intensity_corr": intensity_correlation(music_int, segment_kinetic_energy(cpos, fps, c_seg)),
               "structure_corr": structure_agreement(music_vec, segment_motion_vectors(cpos, fps, c_seg)),
               **seam_figures(c_pos, fps, c_seams, c_acc_p99)}
    extras = {"kinetic": {"capture": kinetic_features(c_pos, fps)}, "paths": {}, "beats": {}, "feet": {},
              "intensity": {"music": music_int,
                            "capture": segment_kinetic_energy(cpos, fps, c_seg)}}
    if keep_beats:
        extras["beats"]["music"] = music_beats
        extras["beats"]["capture"] = c_beats
        from .feet import lowest_foot_heights

        extras["feet"]["capture"] = lowest_foot_heights(c_pos, names_c).min(axis=1)
    capture["bar_offset"] = (analysis.info.get("bar") or {}).get("offset")
    capture["music_meter"] = analysis.info.get("beats_per_bar") if analysis.info.get("unit") != "bar" \
        else (analysis.info.get("beats_per_bar") if analysis.info.get("bar_source") == "music" else None)
    rating = pack.manifest.get("rating") or {}
    figures = {"song": analysis.name, "n_segments": int(len(bounds)), "library_segments": ctx.w,
               "capture": capture, "methods": {}, "balance": dict(ctx.balance),
               "music_metric": rating.get("music_metric"),
               # what the pack's balance measured on its held-out takes when it chose (no table)
               "balance_choice": {k: v for k, v in (rating.get("balance") or {}).items() if k in BALANCE_CHOICE_FIGURES}}
    D = ctx.capture_distances
    pct = (np.argsort(np.argsort(D, axis=1), axis=1) / max(ctx.w - 1, 1)) * 100.0

    def path_figures(m, path):
        path = np.asarray(path, dtype=np.int64)
        if path.shape != (ctx.n,) or path.min() < 0 or path.max() >= ctx.w:
            raise DancekitError(f"method {m.name!r} returned an invalid path; it must give one graph "
                                f"node in [0, {ctx.w}) per music segment ({ctx.n})")
        bas, motion, contacts, s_beats = dance_beat_alignment(library, skeleton, ctx.nodes[path], bounds,
                                                              music_beats, fps, foot_lock=foot_lock)
        spos = motion.positions
        feet = foot_figures(spos, names, fps, contacts) if contacts is not None else {}
        fr = synth_segment_frames(bounds, fps, len(spos))
        s_segs = [segment_key_positions(spos[a:b], names) for a, b in fr]
        dist = pair_distances(cap_segs, s_segs, np.arange(ctx.n), np.arange(ctx.n), fps, mirror_indices=mirror)
        energy = segment_kinetic_energy(spos, fps, fr)
        f = {"W": float(dist.mean()),
             "bas": bas, "bas_fact": beat_alignment(s_beats, music_beats),
             "skating_height": foot_skating_ratio(spos[:, foot], fps), **feet,
             **seam_figures(spos, fps, fr[1:, 0], c_acc_p99),
             "coverage": coverage(path, ctx.w),
             "choice_pct": float(pct[np.arange(ctx.n), path].mean()),
             "successor_share": successor_share(ctx.nodes[path], pack.library),
             "seams_on_bar": bar_line_seams(ctx.nodes[path], pack.library, bar_phase),
             "run_length_beats": run_length_beats(ctx.nodes[path], pack.library),
             "intensity_corr": intensity_correlation(music_int, energy),
             "structure_corr": structure_agreement(music_vec, segment_motion_vectors(spos, fps, fr))}
        if known is not None:
            f.update(family_figures(ctx.answer, path))
        return f, spos, s_beats, energy

    walk_paths: dict = {}
    for m in methods:
        n_walks = walks if getattr(m, "stochastic", False) else 1
        runs = []
        for k in range(n_walks):
            ctx.walk = k
            t = time.perf_counter()
            path = np.asarray(m.choose(ctx), dtype=np.int64)
            t_choose = time.perf_counter() - t
            f, spos, s_beats, energy = path_figures(m, path)
            f["choose_s"] = round(t_choose, 3)
            runs.append((f, path, spos, s_beats, energy))
        ctx.walk = 0
        walk_paths[m.name] = [r[1] for r in runs]
        f = {k: float(np.mean([r[0][k] for r in runs])) for k in runs[0][0]}
        f["choose_s"] = round(f["choose_s"], 3)
        f["W_walk_std"] = float(np.std([r[0]["W"] for r in runs], ddof=1)) if n_walks > 1 else 0.0
        f["walks"] = n_walks
        figures["methods"][m.name] = f
        _, path, spos, s_beats, energy = runs[0]
        extras["paths"][m.name] = path
        extras["kinetic"][m.name] = kinetic_features(spos, fps)
        extras["intensity"][m.name] = energy
        if keep_beats:
            extras["beats"][m.name] = s_beats
            if m.name == "dancekit":
                from .feet import lowest_foot_heights

                extras["feet"][m.name] = lowest_foot_heights(spos, names).min(axis=1)
    ms = figures["methods"]
    if "random" in ms and "oracle" in ms:
        for name, f in ms.items():
            f["G"] = gap_closed(f["W"], ms["random"]["W"], ms["oracle"]["W"])
    heldout = {}
    if any(m.name == "dancekit" for m in methods):
        R = ctx.scores
        L = labels(D)
        heldout["accuracy_eq2"] = float(1.0 - np.abs(R - L).mean())
        heldout["accuracy_constant"] = float(1.0 - np.abs(np.median(L) - L).mean())
        heldout["spearman_R_vs_dist"] = row_spearman(R, D)
        from .pack import rating_kind

        if ctx.music_descriptors is not None and rating_kind(ctx.pack.manifest) == "descriptors":
            from .score import pack_scores

            # the learned part alone: the music and beat terms trade ranking for following
            learned = pack_scores(ctx.pack, ctx.nodes, ctx.music_features, ctx.music_descriptors,
                                  music_weight=0.0, beat_weight=0.0)
            heldout["accuracy_learned_eq2"] = float(1.0 - np.abs(learned - L).mean())
            heldout["spearman_learned_vs_dist"] = row_spearman(learned, D)
        heldout["score_spread"] = float(np.mean(R.std(axis=1)))
    if any(m.name == "rhythm" for m in methods):
        from .methods import RhythmMethod

        heldout["spearman_rhythm_vs_dist"] = row_spearman(RhythmMethod().cost(ctx), D)
    figures["heldout"] = heldout
    if landscape and "dancekit" in walk_paths and "random" in walk_paths:
        figures["balance_landscape"] = balance_landscape(ctx, walk_paths["dancekit"][0], walk_paths["random"])
    return figures, extras


def _normalised_music(pack, analysis) -> np.ndarray:
    from .feature.normalise import normalise

    return normalise(analysis.music_raw, pack.features.music_range)


# -- the protocol ---------------------------------------------------------------
def resolve_methods(methods, plugins, known_answer: bool = False) -> list:
    """Method objects for names (from the method plugins) or objects; adds random and oracle,
    and with ``known_answer`` (generated songs) the answer references
    (:data:`dancekit.methods.ANSWER_REFERENCES`)."""
    from .methods import ANSWER_REFERENCES

    if isinstance(methods, str):
        methods = [m.strip() for m in methods.split(",") if m.strip()]
    provided = dict(plugins.providers("method"))
    answer = [cls() for cls in ANSWER_REFERENCES] if known_answer else []
    provided.update({m.name: m for m in answer})
    out, seen = [], set()
    for m in list(methods or ["dancekit", "sms", "rhythm"]) + list(REFERENCE) + [m.name for m in answer]:
        if isinstance(m, str):
            if m in seen:
                continue
            if m in provided:
                obj = provided[m]
            else:
                known = ", ".join(sorted(provided))
                raise ArgumentError(f"unknown method {m!r}; available: {known}")
        else:
            obj = m
            if obj.name in seen:
                continue
        seen.add(obj.name)
        out.append(obj)
    return out


def evaluate(data_paths, genre: str, methods=("dancekit", "sms", "rhythm", "random"), folds: int | None = None,
             test_paths=None, plots_dir=None, seed: int = 0, progress=None, learner: str | None = None,
             learner_params: dict | None = None, lam: float | None = None, solver: str = DEFAULT_SOLVER,
             unit: str = "auto", negative_ratio: float = 4.0, rating: str = "descriptors",
             sync_method: str = "beats", walks: int = N_WALKS, known: dict | None = None,
             foot_lock: bool = True, plugins=None, balance_rule: str = DEFAULT_BALANCE,
             max_uses: int = DEFAULT_MAX_USES, objective: str = DEFAULT_OBJECTIVE,
             cache: dict | None = None, landscape: bool = False, beat_weight: float | str | None = None) -> dict:
    """Evaluate choreography methods on held-out real dances.

    Parameters
    ----------
    data_paths : take folders of one genre (training data; also the held-out
        songs in leave-one-song-out)
    genre : the genre label
    methods : names (or Method objects); ``random`` and ``oracle`` are always
        added, as G needs them
    folds : evaluate this many held-out songs (a seeded choice), default all
    test_paths : evaluate a pack trained on all of ``data_paths`` against these
        takes instead of leaving one out
    plots_dir : write PNG plots there (:mod:`dancekit.plots`)
    seed : seeds the pack builds, the song choice and every method
    progress : callable ``(stage: str, done: int, total: int)`` or None
    learner, learner_params : the packs' learner (default :data:`dancekit.defaults.EVAL_LEARNERS`
        of ``rating``: ``ridge_nonneg``, or ``ridge`` for the paper's rating)
    rating : the packs' rating, ``descriptors`` or ``paper`` (:func:`dancekit.build.build_pack`)
    sync_method : the motion-to-music clock of every take
    lam, solver : the synthesis objective's settings (``lam`` None: each
        pack's cross-validated lambda and successor cost)
    max_uses : ours' (and the packs' balance's) limit on the uses of one
        segment in a song (:func:`dancekit.solve.solve_varied`; 0: the plain optimum)
    objective : what the packs' descriptor rating fits (:data:`dancekit.rating.OBJECTIVES`)
    beat_weight : the packs' beat-term weight, a number or ``auto`` (:func:`dancekit.build.build_pack`)
    cache : dict, optional: the part of the evaluation no seed changes (the takes analysed
        and cut, the segment distances) is kept there by the first call and read by the
        next ones, which must give the same takes and analysis settings
        (:func:`evaluate_seeds`); their ``timings_s`` then count it as 0
    walks : independent walks averaged for the stochastic baselines
    landscape : also solve every held-out song at every point of its pack's balance
        table (:func:`balance_landscape`); ``balance_landscape`` in the result gives the
        mean over songs of the DP-level G at the chosen, the best and the median point
    known : the scripted answer of generated takes, name ->
        :func:`dancekit.starter.choreographer.beat_families` (``data_paths``
        may then hold :class:`dancekit.take.Take` objects); adds the family
        figures (:func:`family_figures`)

    Returns
    -------
    dict, JSON-able: ``per_song`` figures per method, ``summary`` mean/std per
    method and metric, ``wilcoxon`` p-values of each method against
    ``dancekit``, ``diversity``, ``coverage_pooled``, ``learner_accuracy``,
    ``timeline`` (one song's beats), ``settings`` and ``timings_s``.
    """
    from .build import build_pack
    from .corpus import analyse_path
    from .pack import load_pack

    tick = progress or (lambda stage, done, total: None)
    t_all = time.perf_counter()
    from .plugins import host

    plugins = plugins or host()  # a flow: it resolves its providers here, once
    solver_obj = plugins.get("solver", solver)
    methods = resolve_methods(methods, plugins, known_answer=known is not None)
    from .take import Take

    data_paths = [p if isinstance(p, Take) else Path(p) for p in data_paths]
    test_paths = [p if isinstance(p, Take) else Path(p) for p in (test_paths or [])]
    if not data_paths:
        raise ArgumentError("eval needs take folders of one genre (DATA...)")
    if walks < 1:
        raise ArgumentError(f"walks must be at least 1, got {walks}")
    from .solve import check_max_uses

    max_uses = check_max_uses(max_uses)  # before the takes' analysis
    from .build import check_build_args

    check_build_args(negative_ratio=negative_ratio, objective=objective, rating=rating)  # --rating, --objective
    if unit not in ("auto", "beat", "bar"):
        raise ArgumentError(f"--unit must be auto, beat or bar, got {unit!r}")
    rng = np.random.default_rng(seed)
    if test_paths:
        key = lambda p: p.name if isinstance(p, Take) else str(p.resolve())  # noqa: E731
        overlap = {key(p) for p in data_paths} & {key(p) for p in test_paths}
        if overlap:
            raise ArgumentError("these takes are both training and test data: "
                                + ", ".join(sorted(Path(o).name for o in overlap))
                                + "; give each take once, either in DATA or after --test")
    learner = learner or EVAL_LEARNERS[rating]
    items = data_paths + test_paths
    n_data = len(data_paths)

    def analyse_items():
        """The seed-independent part: every take analysed, on its clock, cut in the unit."""
        analysed = []
        for k, p in enumerate(items):
            if isinstance(p, Take):
                from .corpus import analyse_take

                got = [analyse_take(p, unit="beat", sync_method=sync_method)]
                got[0].genre = genre
            else:
                got = analyse_path(p, plugins, unit="beat", genre=genre, sync_method=sync_method)
            if len(got) != 1 or not got[0].has_music:
                raise DancekitError(f"{p}: eval needs one take with music per path")
            analysed.append(got[0])
            tick("analyse takes", k + 1, len(items))
        # takes whose clock is not trusted get the genre-median scale, as build-pack does
        from .corpus import resync_outliers

        analysed, _ = resync_outliers(analysed, items, "beat", genre, sync_method=sync_method, plugins=plugins)
        from .corpus import align_bars

        analysed, bar_clock = align_bars(analysed, items, genre, sync_method=sync_method, plugins=plugins)
        # bars: the training takes cut at their dancers' bar (as build-pack does, the genre's bar
        # offset from all the data), the held-out takes at their music's own downbeats only
        from .corpus import choose_unit, cut_bars

        unit_, meter = choose_unit(unit, analysed[:n_data], bar_clock)
        if unit_ == "bar":
            from .audio import load_audio

            heldout, training = [], []
            for a in analysed:  # each take's music decoded once for both cuts
                audio = load_audio(a.info["audio_file"]) if a.has_music and a.info.get("audio_file") else None
                heldout.append(cut_bars(a, meter["meter"], use_motion=False, audio=audio))
                training.append(cut_bars(a, meter["meter"], meter["offset"], audio=audio))
            analysed = training
        else:
            heldout = analysed
        return analysed, heldout, unit_, meter

    t = time.perf_counter()
    if cache is not None and "takes" in cache:
        analysed, heldout, unit, meter = cache["takes"]
    else:
        analysed, heldout, unit, meter = analyse_items()
        if cache is not None:
            cache["takes"] = (analysed, heldout, unit, meter)
    t_analyse = time.perf_counter() - t
    if test_paths:
        protocol = "train/test"
        tests = list(range(n_data, len(items)))
        if folds:
            tests = tests[:folds]
        plans = [(i, list(range(n_data))) for i in tests]
    else:
        protocol = "leave-one-song-out"
        if n_data < 3:
            raise ArgumentError("leave-one-song-out needs at least 3 takes (2 to train on)")
        order = list(range(n_data))
        if folds and folds < n_data:
            order = sorted(rng.choice(n_data, size=int(folds), replace=False).tolist())
        plans = [(i, [j for j in range(n_data) if j != i]) for i in order]
    from .distance import SegmentDistanceTable

    t = time.perf_counter()
    tick("segment distances", 0, 1)
    if cache is not None and "distances" in cache:
        table = cache["distances"]
    else:
        table = SegmentDistanceTable(analysed[:n_data], 30.0) if not test_paths else None
        if cache is not None:
            cache["distances"] = table
    tick("segment distances", 1, 1)
    t_table = time.perf_counter() - t
    per_song, extras_all, accuracies, build_s = [], [], [], []
    shared_pack = None
    with tempfile.TemporaryDirectory(prefix="dancekit-eval-") as tmp:
        for k, (test, train) in enumerate(plans):
            tick("folds", k, len(plans))
            t = time.perf_counter()
            if shared_pack is None or not test_paths:
                out = Path(tmp) / f"fold{k}"
                summary = build_pack([analysed[j] for j in train], genre, out, learner=learner, seed=seed,
                                     unit=unit, negative_ratio=negative_ratio, learner_params=learner_params,
                                     rating=rating, sync_method=sync_method, solver=solver,
                                     segment_distances=table, plugins=plugins, balance_rule=balance_rule,
                                     max_uses=max_uses, objective=objective, beat_weight=beat_weight)
                pack = load_pack(out, plugins)
                accuracies.append(summary["accuracy"])
                if test_paths:
                    shared_pack = pack
            else:
                pack = shared_pack
            b = time.perf_counter() - t
            build_s.append(b)
            t = time.perf_counter()
            figures, extras = evaluate_song(pack, heldout[test], methods, seed=seed + k, lam=lam, solver=solver_obj,
                                            keep_beats=(k == 0), walks=walks, known=known, foot_lock=foot_lock,
                                            max_uses=max_uses, landscape=landscape)
            figures["train_takes"] = [analysed[j].name for j in train]
            figures["build_s"] = round(b, 2)
            figures["eval_s"] = round(time.perf_counter() - t, 2)
            per_song.append(figures)
            extras_all.append(extras)
        tick("folds", len(plans), len(plans))
    result = aggregate(per_song, extras_all, [m.name for m in methods], accuracies)
    result.update(genre=genre, protocol=protocol, folds=len(plans),
                  train_takes=[str(p) if not isinstance(p, Take) else p.name for p in data_paths],
                  songs=[f["song"] for f in per_song],
                  test_takes=[analysed[tp].name for tp, _ in plans])
    scapes = [f["balance_landscape"] for f in per_song if f.get("balance_landscape")]
    if scapes:
        result["balance_landscape"] = {k: _mean_std([x[k] for x in scapes]) for k in ("chosen", "best", "median")}
        result["balance_landscape"]["songs"] = len(scapes)
    result["settings"] = {
        "rating": rating, "balance": balance_rule, "sync": sync_method, "walks": walks, "foot_lock": foot_lock,
        "max_uses": max_uses, "objective": objective,
        "beat_weight": DEFAULT_BEAT_RULE if beat_weight is None else beat_weight,
        "learner": learner, "learner_params": learner_params or {}, "lambda": lam, "solver": solver,
        "unit": unit, "meter": meter, "negative_ratio": negative_ratio, "seed": seed, "fps": 30.0,
        "bas_sigma_s": BAS_SIGMA_S, "bas_smooth_s": BAS_SMOOTH_S,
        "skating_height": {"joints": list(FOOT_JOINTS), "contact_height_m": CONTACT_HEIGHT_M,
                    "contact_vertical_mps": CONTACT_VERTICAL_MPS, "slide_mps": SLIDE_MPS},
        "seam_radius_frames": SEAM_RADIUS_FRAMES,
        "descriptions": {m.name: getattr(m, "description", "") for m in methods},
    }
    result["timings_s"] = {"analyse": round(t_analyse, 2), "segment_distances": round(t_table, 2), "build_total": round(sum(build_s), 2),
                           "eval_total": round(sum(f["eval_s"] for f in per_song), 2),
                           "total": round(time.perf_counter() - t_all, 2)}
    if plots_dir is not None:
        from .plots import write_plots

        result["plots"] = [str(p) for p in write_plots(result, plots_dir)]
    return result


#: Most seeds one ``eval --seeds`` call runs.
MAX_SEEDS = 20


def check_seeds(seeds) -> int:
    """``seeds`` as an int in [1, :data:`MAX_SEEDS`], else :class:`ArgumentError`."""
    if isinstance(seeds, bool) or not isinstance(seeds, (int, np.integer)) or not 1 <= seeds <= MAX_SEEDS:
        raise ArgumentError(f"--seeds must be a whole number of runs from 1 to {MAX_SEEDS}, got {seeds!r}")
    return int(seeds)


def evaluate_seeds(data_paths, genre: str, *args, seeds: int = 1, seed: int = 0, plots_dir=None, **kwargs) -> dict:
    """:func:`evaluate` (its arguments as they are) run ``seeds`` times, at ``seed``, ``seed + 1``, ...

    Everything random in an evaluation follows its seed: the packs' training rows,
    held-out takes and music metric, and the baselines' walks (and, with ``folds``, which
    songs are held out). Their effect on G is of the size of the changes one measures
    (tang2018 waltz, ours: G 0.258, 0.231, 0.247 at seeds 0, 1, 2), so a change is judged
    over several seeds. The takes are analysed, and their segment distances computed,
    once for all the runs (``evaluate``'s ``cache``).

    Returns the first run's result (its plots, if ``plots_dir``) with ``over_seeds``
    added when ``seeds > 1``: ``seeds`` (list) and, per method, the runs' mean ``W``
    and ``G`` (``runs``) with their mean and standard deviation.
    """
    seeds = check_seeds(seeds)
    shared: dict = {}
    runs = [evaluate(data_paths, genre, *args, seed=seed + k, plots_dir=plots_dir if k == 0 else None,
                     cache=shared, **kwargs) for k in range(seeds)]
    result = runs[0]
    if seeds > 1:
        def spread(values):
            v = np.asarray(values, dtype=float)
            return {"runs": [float(x) for x in v], "mean": float(v.mean()), "std": float(v.std(ddof=1))}

        result["over_seeds"] = {
            "seeds": [seed + k for k in range(seeds)],
            "methods": {m: {f: spread([r["summary"][m][f]["mean"] for r in runs]) for f in ("W", "G")}
                        for m in result["methods"]}}
    return result


def aggregate(per_song: list[dict], extras: list[dict], method_names: list[str], accuracies: list[dict]) -> dict:
    """Mean/std tables, Wilcoxon p-values, diversity, pooled coverage and learner accuracy."""
    summary = {}
    for name in method_names:
        summary[name] = {k: _mean_std([s["methods"][name].get(k, np.nan) for s in per_song])
                         for k in PER_SONG_METRICS}
    capture = {k: _mean_std([s["capture"].get(k, np.nan) for s in per_song])
               for k in ("bas", "bas_fact", *FEET_METRICS, "seam_over_p99", "seam_accel_ratio", "intensity_corr",
                         "structure_corr")}
    wilcoxon = {}
    if "dancekit" in method_names:
        for name in method_names:
            if name == "dancekit":
                continue
            wilcoxon[name] = {k: paired_wilcoxon([s["methods"][name].get(k, np.nan) for s in per_song],
                                                 [s["methods"]["dancekit"].get(k, np.nan) for s in per_song])
                              for k in ("W", "bas", "bas_fact", "skating", "intensity_corr", "structure_corr")}
        wilcoxon["capture"] = {k: paired_wilcoxon([s["capture"][k] for s in per_song],
                                                  [s["methods"]["dancekit"][k] for s in per_song])
                               for k in ("intensity_corr", "structure_corr", "bas")}
    # diversity: standardise over every dance of every method and the captures
    vecs = {name: np.stack([e["kinetic"][name] for e in extras]) for name in method_names + ["capture"]}
    pool = np.concatenate(list(vecs.values()))
    mu, sd = pool.mean(0), pool.std(0)
    div = {name: diversity(v, mu, sd) for name, v in vecs.items()}
    n_nodes = [s["library_segments"] for s in per_song]
    pooled = {}
    for name in method_names:
        # songs use different packs in leave-one-out: pool the per-song shares of distinct nodes
        used = sum(len(np.unique(e["paths"][name])) for e in extras)
        pooled[name] = float(used / max(sum(n_nodes), 1))
    acc = {}
    for a in accuracies:
        for k, v in a.items():
            if v is not None:
                acc.setdefault(k, []).append(v)
    heldout = {}
    for s in per_song:
        for k, v in s.get("heldout", {}).items():
            heldout.setdefault(k, []).append(v)
    timeline = None
    if extras and extras[0]["beats"]:
        b = extras[0]["beats"]
        timeline = {"song": per_song[0]["song"], **{k: np.asarray(v).round(4).tolist() for k, v in b.items()}}
    intensity_timeline = None
    if extras and extras[0].get("intensity"):
        intensity_timeline = {"song": per_song[0]["song"],
                              **{k: np.asarray(v, float).round(5).tolist() for k, v in extras[0]["intensity"].items()}}
    feet_timeline = None
    if extras and extras[0].get("feet"):
        feet_timeline = {"song": per_song[0]["song"], "fps": 30.0,
                         **{k: np.asarray(v, float).round(4).tolist() for k, v in extras[0]["feet"].items()}}
    return {"methods": method_names, "per_song": per_song, "summary": summary, "capture_summary": capture,
            "intensity_timeline": intensity_timeline, "feet_timeline": feet_timeline,
            "wilcoxon": wilcoxon, "diversity": div, "coverage_pooled": pooled,
            "learner_accuracy": {k: _mean_std(v) for k, v in acc.items()},
            "heldout_learner": {k: _mean_std(v) for k, v in heldout.items()}, "timeline": timeline}


# -- the table --------------------------------------------------------------------
def _fmt(ms: dict, digits: int = 3) -> str:
    if ms is None or ms.get("mean") is None:
        return "-"
    return f"{ms['mean']:.{digits}f} ± {ms['std']:.{digits}f}"


def _p(p) -> str:
    return "-" if p is None else (f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}")


def format_table(result: dict) -> str:
    """The evaluation as markdown: one row per method plus the captured dance."""
    s, w = result["summary"], result.get("wilcoxon", {})
    head = ("| method | W (m) | G | p(W) | BAS | p(BAS) | BAS-FACT | intensity corr | p(int) | structure corr "
            "| skating | seams > p99 | seam acc / p99 | coverage (pooled) | choice pct | take replay | run (beats) "
            "| seams on bar | diversity |")
    settings = result.get("settings", {})
    lines = [f"**{result.get('genre', '')}**: {result.get('protocol', '')}, {result.get('folds', len(result['per_song']))} "
             f"held-out songs; rating {settings.get('rating', '?')}, learner {settings.get('learner', '?')} "
             f"(objective {settings.get('objective', 'label')}), "
             f"clock {settings.get('sync', '?')}; ours dances a segment at most {settings.get('max_uses', '?')} times "
             f"a song (0: no limit); random and sms: mean of {settings.get('walks', 1)} walks per song; "
             f"p = paired Wilcoxon vs dancekit", "", head, "|" + "---|" * 19]
    for name in result["methods"]:
        m = s[name]
        pw = w.get(name, {})
        walk = m.get("W_walk_std") or {}
        spread = f" (walks ± {walk['mean']:.3f})" if walk.get("mean") else ""
        lines.append(
            f"| {name}{' (ref)' if name in REFERENCE_NAMES else ''} | {_fmt(m['W'])}{spread} | {_fmt(m['G'], 2)} | {_p(pw.get('W'))} "
            f"| {_fmt(m['bas'])} | {_p(pw.get('bas'))} | {_fmt(m['bas_fact'])} "
            f"| {_fmt(m.get('intensity_corr'))} | {_p(pw.get('intensity_corr'))} | {_fmt(m.get('structure_corr'))} "
            f"| {_fmt(m['skating'])} "
            f"| {_fmt(m['seam_over_p99'], 2)} | {_fmt(m['seam_accel_ratio'], 2)} "
            f"| {result['coverage_pooled'][name]:.3f} | {_fmt(m['choice_pct'], 1)} | {_fmt(m.get('successor_share'), 2)} "
            f"| {_fmt(m.get('run_length_beats'), 1)} | {_fmt(m.get('seams_on_bar'), 2)} "
            f"| {result['diversity'][name]:.2f} |")
    c = result["capture_summary"]
    pc = w.get("capture", {})
    lines.append(f"| captured dance | 0 | - | - | {_fmt(c['bas'])} | {_p(pc.get('bas'))} | {_fmt(c['bas_fact'])} "
                 f"| {_fmt(c.get('intensity_corr'))} | {_p(pc.get('intensity_corr'))} | {_fmt(c.get('structure_corr'))} "
                 f"| {_fmt(c['skating'])} "
                 f"| {_fmt(c['seam_over_p99'], 2)} | {_fmt(c['seam_accel_ratio'], 2)} | - | - | 1 | - | - "
                 f"| {result['diversity']['capture']:.2f} |")
    lines += ["", "Feet (contacts: the capture's own, the source frames' for the others; foot lock "
              + ("on" if settings.get("foot_lock", True) else "off") + "):", "",
              "| method | skating | slide per contact (m) | lowest foot median (m) | both feet up | contact share "
              "| penetration (m) |", "|" + "---|" * 7]
    for name, m in list((n, s[n]) for n in result["methods"]) + [("captured dance", c)]:
        lines.append(f"| {name} | {_fmt(m.get('skating'))} | {_fmt(m.get('slide_m'))} | {_fmt(m.get('float_m'))} "
                     f"| {_fmt(m.get('both_up'))} | {_fmt(m.get('contact_share'))} | {_fmt(m.get('penetration_m'))} |")
    if s.get("dancekit", {}).get("family_match", {}).get("mean") is not None:
        lines += ["", "Known answer (scripted move families): " + "; ".join(
            f"{name} match {s[name]['family_match']['mean']:.3f} (chance {s[name]['family_chance']['mean']:.3f}), "
            f"section odds {s[name]['family_odds']['mean']:.3f} (chance {s[name]['family_odds_chance']['mean']:.3f})"
            for name in result["methods"] if s[name].get("family_match", {}).get("mean") is not None)]
        ceiling = s.get("section_oracle", {}).get("G", {}).get("mean")
        ours = s["dancekit"].get("G", {}).get("mean")
        if ceiling is not None and ours is not None:
            lines += ["", f"Ceiling of a choice from the music alone (section_oracle: section kind, bar cue and "
                          f"beat in bar known): G {ceiling:.2f}; "
                          f"dancekit G {ours:.2f}" + (f", {ours / ceiling:.0%} of it" if ceiling > 0 else "")]
    mt = settings.get("meter") or {}
    if mt.get("meter"):
        before = mt.get("agreement_before_bar_clock") or {}
        lines += ["", f"Unit {settings.get('unit')}; metre {mt['meter']}: the music's bar agrees with the dancer's on "
                      f"{mt['agree']}/{mt['takes']} takes ({mt['share']:.0%}; under the beat clock alone "
                      f"{before.get('agree', '?')}/{before.get('takes', '?')}); on "
                      f"{mt.get('agree_reproducible', '?')} of the {mt.get('reproducible', '?')} takes whose halves "
                      f"show the dancer the same bar; dancers' motion period {mt.get('motion_period_beats')} beats"]
    lines += ["", "Test takes: " + ", ".join(Path(t).name for t in result.get("test_takes", [])),
              "Training takes: " + (", ".join(Path(t).name for t in result.get("train_takes", []))
                                    + (" (each fold leaves its test take out)"
                                       if result.get("protocol") == "leave-one-song-out" else ""))]
    acc = result.get("learner_accuracy", {})
    if acc:
        lines += ["", "Learner accuracy (eq. 2, 10-fold CV in each fold's pack): " +
                  ", ".join(f"{k} {_fmt(v)}" for k, v in acc.items())]
    ho = result.get("heldout_learner", {})
    if ho:
        lines += ["Held-out song: " + ", ".join(f"{k} {_fmt(v)}" for k, v in ho.items())]
    scape = result.get("balance_landscape")
    if scape:
        lines += ["", f"Balance landscape ({scape['songs']} songs; DP-level G, each song solved at every point of its "
                      f"pack's balance table): the pack's choice {_fmt(scape['chosen'])}, the table's best point for "
                      f"the song {_fmt(scape['best'])}, its median point {_fmt(scape['median'])}"]
    over = result.get("over_seeds")
    if over:
        lines += ["", f"Over seeds {', '.join(map(str, over['seeds']))} (the table is seed {over['seeds'][0]}'s): "
                  + "; ".join(m + ("" if m in ("random", "oracle") else  # G 0 and 1 by definition
                                   " G " + " / ".join(f"{g:.3f}" for g in v["G"]["runs"])
                                   + f" ({v['G']['mean']:.3f} ± {v['G']['std']:.3f}),")
                              + f" W {v['W']['mean']:.4f} ± {v['W']['std']:.4f}" for m, v in over["methods"].items())]
    t = result.get("timings_s")
    if t:
        lines += ["Timings (s): " + ", ".join(f"{k} {v}" for k, v in t.items())]
    return "\n".join(lines) + "\n"
