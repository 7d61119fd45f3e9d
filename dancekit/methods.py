"""Choreography methods compared by ``dancekit eval`` (paper 6.2).

Every method gets the same :class:`ChoreographyContext` (a pack, the music
segments of one song) and returns a *path*: one graph node (an index into
``pack.graph.nodes``) per music segment. The evaluation then sends every
path through the same :func:`dancekit.assemble.assemble`, so methods differ
only in which segments they pick.

Methods
-------
``dancekit``
    Ours: the pack's learned rating ``R`` (:func:`dancekit.score.score_matrix`)
    and the exact dynamic programme of eq. 3 (:func:`dancekit.solve.solve`,
    lambda and division threshold g from :mod:`dancekit.defaults`) with no
    segment used more than the context's ``max_uses`` times
    (:func:`dancekit.solve.solve_varied`), as ``dancekit synth`` does.
``sms``
    Smoothness only (paper 6.2): a walk from a random node; at each step a
    uniform pick among the 1 % cheapest transitions (at least one) out of
    the current node, by the dense transition cost, the node itself excluded.
``rhythm``
    Rhythm and intensity matching without learning, after Kim et al. 2003
    and Shiratori et al. 2006. Music intensity of segment ``j`` is the mean of
    the normalised ranks (in [0, 1], over the song's segments) of its onset
    strength (mean ``librosa.onset.onset_strength`` over the segment, from the
    song's audio when the context has it, else the RMS feature) and of its
    loudness (the RMS-energy music feature, mean over the six windows).
    Motion intensity of library segment ``u`` is the normalised rank (over
    the library) of its kinetic intensity, the mean joint speed. Its beat
    alignment ``a(u)`` in [0, 1] is the Gaussian (sigma 0.1 s) of the distance
    from each of the segment's two boundary beats to the nearest local minimum
    of the take's kinetic velocity, averaged over both ends. The hand-chosen
    cost ``C(j, u) = |I_music(j) - I_motion(u)| + 0.5 (1 - a(u))`` replaces the
    learned rating in the same solver, with the same transitions and lambda.
``random``
    A graph-respecting random walk: a uniform random start node, then a
    uniform pick among the kept out-edges (``graph.edge_sources``, ``graph.edge_targets``).
``oracle``
    A reference, not a method: per music segment the library segment nearest
    (``Dist_m``) to the captured motion of the song, ignoring smoothness.
    Needs the capture (``capture_segments``).
``family_oracle``, ``section_oracle``
    References for generated starter songs only, whose choreography is known
    (``context.answer``): the ceilings of a choice that follows the music.
    ``family_oracle`` knows the scripted move family of every beat (rating 0
    for a library segment of that family, 1 otherwise, same DP).
    ``section_oracle`` knows only what the music decides, the section kind,
    the bar's cue and the beat in the bar; its rating is the mean ``Dist_m``
    of a library segment to the song's captured segments of the same kind,
    cue and beat in the bar (scaled to [0, 1] per music segment; same DP):
    the ceiling of a choice from the music alone.

Every method is deterministic given ``context.seed``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from .errors import ArgumentError
from .defaults import DEFAULT_GAP, DEFAULT_MAX_USES
from .plugins import Method

SMS_QUANTILE = 0.01
RHYTHM_ALIGN_WEIGHT = 0.5
RHYTHM_ALIGN_SIGMA_S = 0.1


def normalised_rank(x: np.ndarray) -> np.ndarray:
    """Ranks of ``x (N,)`` scaled to [0, 1] (ties share their mean rank; 0 for N < 2)."""
    from .descriptors import mean_ranks

    x = np.asarray(x, dtype=float)
    if len(x) < 2:
        return np.zeros(len(x))
    return (mean_ranks(x) - 1.0) / (len(x) - 1.0)


def kinetic_speed(positions: np.ndarray, fps: float) -> np.ndarray:
    """Kinetic velocity: mean joint speed per frame, ``(F,)`` m/s.

    ``positions (F, J, 3)`` metres; central differences (one-sided at the
    ends), so the speed of frame ``f`` is centred on frame ``f``.
    """
    p = np.asarray(positions, dtype=float)
    if len(p) < 2:
        return np.zeros(len(p))
    return np.linalg.norm(np.gradient(p, axis=0), axis=-1).mean(axis=1) * fps


def local_minima(x: np.ndarray) -> np.ndarray:
    """Indices of strict-left / non-strict-right local minima of ``x (F,)`` (inner frames only)."""
    x = np.asarray(x, dtype=float)
    if len(x) < 3:
        return np.zeros(0, dtype=np.int64)
    m = (x[1:-1] < x[:-2]) & (x[1:-1] <= x[2:])
    return np.flatnonzero(m) + 1


@dataclass
class ChoreographyContext:
    """What a method may use to choreograph one song with one pack.

    Parameters
    ----------
    pack : GenrePack
    bounds : (n, 2) seconds, start and end of each music segment
    music_features : (n, 6, 38) music features normalised by the pack
    music_raw : (n, 6, 38) raw music features (for hand-chosen methods)
    seed : int, seeds every random choice
    audio_path : path of the song's audio, optional (``rhythm`` onsets)
    capture_segments : list of (F_j, K, 3) root-relative key-joint positions
        (metres) of the captured dance to this song, one per music segment;
        only the ``oracle`` reads it
    lam, g : the synthesis objective's settings (``lam`` None: the pack's
        cross-validated lambda, and its natural-successor cost)
    max_uses : ours' limit on the uses of one segment (:func:`dancekit.solve.solve_varied`; 0: none)
    solver : the Solver object (:class:`dancekit.plugins.Solver`) the DP runs on
    music_descriptors : the song's per-segment music descriptors
        (:func:`dancekit.score.music_descriptors`), for descriptor-rating packs
    walk : which of several independent walks a stochastic method draws
        (seeds its generator with the song's seed)
    answer : the scripted choreography of a generated song, for the
        answer references only: ``family (n,)``, ``section (n,)`` and
        ``beat_in_bar (n,)`` per music segment, ``library_family (w,)`` per
        graph node (:func:`dancekit.evaluate.scripted_answer`)
    """

    pack: object
    bounds: np.ndarray
    music_features: np.ndarray
    music_raw: np.ndarray | None = None
    seed: int = 0
    audio_path: Path | None = None
    capture_segments: list | None = None
    lam: float | None = None
    g: float | None = DEFAULT_GAP
    solver: object = None
    music_descriptors: dict | None = None
    walk: int = 0
    answer: dict | None = None
    max_uses: int = DEFAULT_MAX_USES
    cache: dict = field(default_factory=dict)

    # -- shared, lazily computed -----------------------------------------
    @property
    def n(self) -> int:
        return int(len(self.bounds))

    @property
    def nodes(self) -> np.ndarray:
        return np.asarray(self.pack.graph.nodes, dtype=np.int64)

    @property
    def w(self) -> int:
        return int(len(self.nodes))

    @property
    def fps(self) -> float:
        return float(self.pack.manifest["fps"])

    @cached_property
    def costs(self) -> np.ndarray:
        """Dense transition costs ``(w, w)`` float32 between graph nodes."""
        if self.pack.graph.costs is None:  # a sparse pack keeps only its kept edges' costs
            raise ArgumentError(f"the evaluation methods need a dense pack; {self.pack.name} keeps only its "
                                "nearest transitions (build it with --graph dense)")
        return np.asarray(self.pack.graph.costs, dtype=np.float32)

    @cached_property
    def balance(self) -> dict:
        """The pack's ``lambda``, ``successor_cost`` and ``music_weight`` (``lam`` overrides lambda)."""
        from .pack import synthesis_defaults

        b = synthesis_defaults(self.pack.manifest)
        if self.lam is not None:
            b["lambda"] = float(self.lam)
        return b

    @cached_property
    def transitions(self):
        from .graph import dense_transitions
        from .solve import Transitions

        cost = self.balance["successor_cost"]
        return Transitions.dense(dense_transitions(self.costs, self.pack.successor_nodes() if cost else None, cost))

    @cached_property
    def out_edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Kept edges as CSR ``(indptr (w+1,), targets (E,))``, targets ascending per source."""
        src = np.asarray(self.pack.graph.edge_sources, dtype=np.int64)
        dst = np.asarray(self.pack.graph.edge_targets, dtype=np.int64)
        order = np.lexsort((dst, src))
        indptr = np.zeros(self.w + 1, dtype=np.int64)
        np.cumsum(np.bincount(src, minlength=self.w), out=indptr[1:])
        return indptr, dst[order]

    @cached_property
    def scores(self) -> np.ndarray:
        """The learned rating ``R (n, w)`` (lower is better)."""
        from .score import pack_scores

        return pack_scores(self.pack, self.nodes, self.music_features, self.music_descriptors)

    @cached_property
    def take_positions(self) -> list[np.ndarray]:
        """Joint positions ``(F_t, J, 3)`` metres of every library take (its own bone lengths)."""
        from .motion import Motion

        L = self.pack.library
        skel = self.pack.skeleton
        start = L.take_frame_start
        out = []
        for t in range(len(start) - 1):
            a, b = int(start[t]), int(start[t + 1])
            m = Motion(skel.with_offsets(L.take_offsets[t].astype(float)), self.fps,
                       L.rotations[a:b].astype(float), L.root_translation[a:b].astype(float))
            out.append(m.positions)
        return out

    @cached_property
    def library_segments(self) -> list[np.ndarray]:
        """Root-relative key-joint positions ``(F_u, K, 3)`` of each graph node."""
        from .distance import segment_key_positions

        names = self.pack.skeleton.names
        L = self.pack.library
        out = []
        for s in self.nodes:
            pos = self.take_positions[int(L.segment_take[s])]
            f0, f1 = L.segment_frames[s]
            i0, i1 = int(np.floor(f0)), int(np.ceil(f1)) + 1
            out.append(segment_key_positions(pos[i0:min(i1, len(pos))], names))
        return out

    @cached_property
    def capture_distances(self) -> np.ndarray:
        """``Dist_m (n, w)`` metres between each captured segment and each graph node."""
        from .distance import KEY_JOINTS, key_mirror_indices, pair_distances

        if self.capture_segments is None:
            raise ArgumentError("this method needs the captured dance (capture_segments); "
                                "it is a reference for evaluation only")
        ia, ib = np.meshgrid(np.arange(self.n), np.arange(self.w), indexing="ij")
        d = pair_distances(self.capture_segments, self.library_segments, ia.ravel(), ib.ravel(), self.fps,
                           mirror_indices=key_mirror_indices(KEY_JOINTS))
        return d.reshape(self.n, self.w)

    @cached_property
    def motion_intensity(self) -> np.ndarray:
        """Kinetic intensity (mean joint speed, m/s) of each graph node, ``(w,)``."""
        return np.array([kinetic_speed(s, self.fps).mean()
                         for s in self.library_segments])

    @cached_property
    def motion_beat_alignment(self) -> np.ndarray:
        """Beat alignment ``a(u)`` in [0, 1] of each graph node's boundaries, ``(w,)``."""
        L = self.pack.library
        minima = [local_minima(kinetic_speed(p, self.fps)) for p in self.take_positions]
        f = L.segment_frames[self.nodes]
        take = L.segment_take[self.nodes]
        out = np.zeros(self.w)
        for t in np.unique(take):
            sel = np.flatnonzero(take == t)
            m = minima[int(t)].astype(float)
            if len(m) == 0:
                continue
            ends = f[sel]  # (k, 2) frames
            d = np.abs(ends[..., None] - m[None, None, :]).min(axis=-1) / self.fps  # seconds
            out[sel] = np.exp(-0.5 * (d / RHYTHM_ALIGN_SIGMA_S) ** 2).mean(axis=1)
        return out

    @cached_property
    def music_intensity(self) -> np.ndarray:
        """Music intensity ``(n,)`` in [0, 1]: mean rank of onset strength and loudness."""
        from .feature.music import MUSIC_FEATURE_NAMES

        raw = self.music_raw if self.music_raw is not None else self.music_features
        loud = raw[:, :, MUSIC_FEATURE_NAMES.index("rms_energy")].mean(axis=1)
        onset = self.onset_strength
        if onset is None:
            onset = loud
        return 0.5 * (normalised_rank(onset) + normalised_rank(loud))

    @cached_property
    def onset_strength(self) -> np.ndarray | None:
        """Mean onset strength ``(n,)`` per music segment, or None without audio."""
        if self.audio_path is None:
            return None
        from .audio import load_audio
        from .beat import onset_envelope

        audio = load_audio(self.audio_path)
        env, rate = onset_envelope(audio.samples, audio.sample_rate)
        a = np.clip(np.floor(self.bounds[:, 0] * rate).astype(int), 0, len(env) - 1)
        b = np.clip(np.ceil(self.bounds[:, 1] * rate).astype(int), a + 1, len(env))
        c = np.concatenate([[0.0], np.cumsum(env)])
        return (c[b] - c[a]) / (b - a)

    def rng(self, salt: str) -> np.random.Generator:
        """A generator seeded by the context's seed and a method name."""
        return np.random.default_rng([int(self.seed), int(self.walk), *map(ord, salt)])

    def solve(self, R: np.ndarray, max_uses: int = 0, standing=None, lam: float | None = None,
              transitions=None) -> np.ndarray:
        """Path ``(n,)`` minimising eq. 3 with rating ``R (n, w)``, no segment used more than
        ``max_uses`` times and, with ``standing`` (:attr:`standing`), a foot planted no more
        than that limit (:func:`dancekit.solve.solve_varied`; 0: no limit). ``lam`` and
        ``transitions`` (a :class:`dancekit.solve.Transitions`) replace the balance's
        lambda and :attr:`transitions` (another point of the balance's grid)."""
        from .solve import solve_varied

        res = solve_varied(np.ascontiguousarray(R, dtype=np.float32),
                           self.transitions if transitions is None else transitions,
                           lam=self.balance["lambda"] if lam is None else lam,
                           max_uses=max_uses, standing=standing, pins={}, solver=self.solver, g=self.g)
        return np.asarray(res.path, dtype=np.int64)

    @cached_property
    def standing(self):
        """``(share (w,), limit)``: each node's planted-foot share and the most a dance may
        have (:func:`dancekit.feet.standing_limit`), as synth solves; None without contacts."""
        from .feet import standing_limit

        return standing_limit(self.pack.library, self.nodes)


# -- methods -----------------------------------------------------------------
class DancekitMethod(Method):
    """Ours: learned rating + exact DP (see the module docstring)."""

    name = "dancekit"
    description = "learned rating (pack's learner) + exact dynamic programme (eq. 3)"
    respects_graph = False  # dense transitions, as `dancekit synth`
    needs_capture = False

    def choose(self, ctx: ChoreographyContext) -> np.ndarray:
        return ctx.solve(ctx.scores, max_uses=ctx.max_uses, standing=ctx.standing)


class SmoothestMethod(Method):
    """SMS (paper 6.2): random pick among the 1 % smoothest transitions."""

    name = "sms"
    description = "smoothness only: uniform pick among the 1 % cheapest transitions"
    stochastic = True
    respects_graph = False
    needs_capture = False

    def __init__(self, quantile: float = SMS_QUANTILE):
        self.quantile = quantile

    def candidates(self, ctx: ChoreographyContext) -> np.ndarray:
        """``(w, k)`` the ``k = max(1, ceil(quantile (w - 1)))`` cheapest targets of each node."""
        T = ctx.costs.astype(np.float64, copy=True)
        np.fill_diagonal(T, np.inf)
        k = max(1, int(np.ceil(self.quantile * (ctx.w - 1))))
        k = min(k, max(ctx.w - 1, 1))
        if ctx.w == 1:
            return np.zeros((1, 1), dtype=np.int64)
        return np.argpartition(T, k - 1, axis=1)[:, :k]

    def choose(self, ctx: ChoreographyContext) -> np.ndarray:
        rng = ctx.rng(self.name)
        key = ("sms_candidates", self.quantile)
        if key not in ctx.cache:  # the same for every walk of a song
            ctx.cache[key] = self.candidates(ctx)
        cand = ctx.cache[key]
        picks = rng.integers(0, cand.shape[1], size=ctx.n)
        path = np.empty(ctx.n, dtype=np.int64)
        path[0] = rng.integers(0, ctx.w)
        for j in range(1, ctx.n):  # a walk: each step depends on the last
            path[j] = cand[path[j - 1], picks[j]]
        return path


class RhythmMethod(Method):
    """Kim/Shiratori-style intensity and beat matching, no learning."""

    name = "rhythm"
    description = "hand-chosen: music onset/loudness rank vs motion speed rank + motion-beat alignment, same DP"
    respects_graph = False
    needs_capture = False

    def cost(self, ctx: ChoreographyContext) -> np.ndarray:
        """``C (n, w)`` = |I_music(j) - I_motion(u)| + 0.5 (1 - a(u))."""
        im = normalised_rank(ctx.motion_intensity)
        return (np.abs(ctx.music_intensity[:, None] - im[None, :])
                + RHYTHM_ALIGN_WEIGHT * (1.0 - ctx.motion_beat_alignment)[None, :])

    def choose(self, ctx: ChoreographyContext) -> np.ndarray:
        return ctx.solve(self.cost(ctx))


class RandomWalkMethod(Method):
    """Uniform random walk over the kept edges of the motion graph."""

    name = "random"
    description = "graph-respecting random walk, uniform over kept out-edges"
    stochastic = True
    respects_graph = True
    needs_capture = False

    def choose(self, ctx: ChoreographyContext) -> np.ndarray:
        rng = ctx.rng(self.name)
        indptr, targets = ctx.out_edges
        deg = np.diff(indptr)
        path = np.empty(ctx.n, dtype=np.int64)
        path[0] = rng.integers(0, ctx.w)
        u = rng.random(ctx.n)
        for j in range(1, ctx.n):  # a walk: each step depends on the last
            a = path[j - 1]
            if deg[a] == 0:  # cannot happen inside the kept strongly connected part
                path[j] = rng.integers(0, ctx.w)
                continue
            path[j] = targets[indptr[a] + min(int(u[j] * deg[a]), deg[a] - 1)]
        return path


class OracleMethod(Method):
    """Reference: nearest library segment (Dist_m) to the capture, per segment."""

    name = "oracle"
    description = "reference: per segment the library segment nearest to the captured motion"
    respects_graph = False
    needs_capture = True

    def choose(self, ctx: ChoreographyContext) -> np.ndarray:
        return np.argmin(ctx.capture_distances, axis=1).astype(np.int64)


class FamilyOracleMethod(Method):
    """Reference on starter songs: knows the scripted move family of every beat."""

    name = "family_oracle"
    description = "reference: the scripted move family of each beat known (starter songs), same DP"
    respects_graph = False
    needs_capture = False

    def choose(self, ctx: ChoreographyContext) -> np.ndarray:
        a = _answer(ctx, self.name)
        return ctx.solve((a["library_family"][None, :] != a["family"][:, None]).astype(np.float32))


class SectionOracleMethod(Method):
    """Reference on starter songs: knows the section kind, the bar's cue and the beat in the bar."""

    name = "section_oracle"
    description = "reference: mean Dist_m given the section kind, bar cue and beat in bar (starter songs), same DP"
    respects_graph = False
    needs_capture = True

    def choose(self, ctx: ChoreographyContext) -> np.ndarray:
        a = _answer(ctx, self.name)
        key = np.array([f"{s}/{c}/{b}" for s, c, b in zip(a["section"], a["cue"], a["beat_in_bar"])])
        D = ctx.capture_distances
        R = np.empty_like(D)
        for k in np.unique(key):
            sel = key == k
            R[sel] = D[sel].mean(axis=0)
        R -= R.min(axis=1, keepdims=True)
        R /= np.maximum(R.max(axis=1, keepdims=True), 1e-12)
        return ctx.solve(R)


def _answer(ctx: ChoreographyContext, name: str) -> dict:
    if ctx.answer is None:
        raise ArgumentError(f"{name} needs a known choreography; it runs only on generated starter songs "
                            "(dancekit eval --starter N)")
    return ctx.answer


ANSWER_REFERENCES = (FamilyOracleMethod, SectionOracleMethod)
"""References that need a known choreography (``dancekit eval --starter``)."""

METHODS: dict[str, type] = {c.name: c for c in
                            (DancekitMethod, SmoothestMethod, RhythmMethod, RandomWalkMethod, OracleMethod)}
"""The built-in methods by name (registered by the ``dancekit_plugins.methods`` plugin)."""


def builtin_methods() -> list[Method]:
    """One instance of each built-in method."""
    return [cls() for cls in METHODS.values()]
