"""synth: choreograph new music with a genre pack (paper 5).

music -> beats -> pairs/windows -> music features -> score matrix R (pack's
learner) -> division segments + solver -> motion-segment path -> assemble.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .assemble import Library, assemble, assembled_contacts
from .audio import as_audio
from .defaults import DEFAULT_GAP, DEFAULT_SOLVER
from .errors import ArgumentError, AudioError, PackError, SynthesisError
from .feature.music import music_features
from .feature.normalise import normalise
from .motion import Motion
from .pack import GenrePack
from .plugins import host
from .storage import one_blas_thread


@dataclass
class SynthResult:
    motion: Motion
    beat_times: np.ndarray
    downbeats: np.ndarray
    tempo_bpm: float
    beats_per_bar: int | None
    strength: np.ndarray
    bounds: np.ndarray
    path: np.ndarray  # graph node per music segment
    segments: list = field(default_factory=list)
    cost: float = 0.0
    timings: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict)
    audio_path: Path | None = None
    idle: np.ndarray | None = None  # (n,) bool per music segment
    sections: list = field(default_factory=list)  # music sections, see dancekit.sections


def pin_items(pins) -> list[tuple[float, int]]:
    """``["TIME=SEGMENT", ...]`` or ``{time: segment}`` -> ``[(seconds, segment), ...]``.

    Raises ArgumentError for a pin that is not TIME=SEGMENT with finite seconds >= 0 and an
    integer segment >= 0 (cheap: synth checks this before any music is analysed)."""
    items = pins.items() if isinstance(pins, dict) else [p.split("=", 1) if isinstance(p, str) else p for p in pins]
    out = []
    for item in items:
        try:
            t, seg = float(item[0]), int(item[1])
        except (ValueError, IndexError, TypeError):
            raise ArgumentError(f"pin {item!r} is not TIME=SEGMENT (seconds=segment number), e.g. 12.5=40") from None
        if not np.isfinite(t) or t < 0 or seg < 0:
            raise ArgumentError(f"pin {item!r}: the time must be seconds >= 0 and the segment a number >= 0")
        out.append((t, seg))
    return out


def parse_pins(pins, bounds: np.ndarray, n_nodes: int) -> dict[int, int]:
    """``["TIME=SEGMENT", ...]`` or ``{time: segment}`` -> {music segment: graph node}."""
    out: dict[int, int] = {}
    for t, seg in pin_items(pins):
        if not (bounds[0, 0] <= t < bounds[-1, 1]):
            raise SynthesisError(f"pin at {t} s is outside the music's beats ({bounds[0, 0]:.2f}-"
                                 f"{bounds[-1, 1]:.2f} s); pin a moment inside the music")
        if not (0 <= seg < n_nodes):
            raise SynthesisError(f"pin {t}={seg}: the pack has no segment {seg} (it has 0-{n_nodes - 1})")
        j = int(np.searchsorted(bounds[:, 1], t, side="right"))
        if j in out and out[j] != seg:
            raise SynthesisError(f"pins contradict: music segment {j} (around {t} s) is pinned to both "
                                 f"{out[j]} and {seg}; keep one")
        out[j] = seg
    return out


@dataclass(frozen=True)
class MusicGrid:
    """The beat grid a song is danced on.

    beats : the tracked beats (:class:`dancekit.beat.Beats`)
    grid_times : (G,) seconds, the tracked beats with the song's start and end
        filled at the same beat period where the tracker found no beat
    grid_downbeats : (D,) indices into ``grid_times`` of the bar starts
    first, last : indices into ``grid_times`` of the first and last tracked beat
    bounds : (n, 2) seconds, the music segments (beats or bars) to dance
    idle : (n,) bool, segments outside the tracked beats or silent
        (:func:`silent_segments`), danced with the pack's calmest motion and
        declared ``idle`` in the markers
    spectrum : the song's :class:`dancekit.spectral.Spectrum` (one STFT, read
        by the beats and the sections)
    """

    beats: object
    grid_times: np.ndarray
    grid_downbeats: np.ndarray
    first: int
    last: int
    bounds: np.ndarray
    idle: np.ndarray
    spectrum: object = None


#: Beat periods at each end of the tracked beats that a song changing tempo is continued at.
END_PERIOD_BEATS = 8


def _extend_grid(times: np.ndarray, downbeats: np.ndarray, beats_per_bar, duration_s: float,
                 tempo_changes: bool = False):
    """Beat times filled back to the song's start and on to its end at the
    median beat period, in whole bars when the metre is known (so the bar
    phase runs on: the tracked downbeats are kept as they are, a tempo change can
    move the bar, and continued from the first and the last). With
    ``tempo_changes`` (the beats follow a tempo map), each end is continued at the
    median of its own :data:`END_PERIOD_BEATS` periods.
    Returns the grid, its downbeat indices and the number of beats put in front."""
    gaps = np.diff(times)
    period = float(np.median(gaps))
    front_period = float(np.median(gaps[:END_PERIOD_BEATS])) if tempo_changes else period
    back_period = float(np.median(gaps[-END_PERIOD_BEATS:])) if tempo_changes else period
    k0 = int(np.floor(times[0] / front_period + 1e-6))
    k1 = int(np.floor((duration_s - times[-1]) / back_period + 1e-6))
    if beats_per_bar and len(downbeats):
        k0 = k0 - (k0 % int(beats_per_bar))  # the prepended beats are whole bars
    k0 = max(k0, 0)
    while k0 > 0 and times[0] - front_period * k0 < 0:  # the floor's 1e-6 may reach just below 0 s
        k0 -= int(beats_per_bar) if (beats_per_bar and len(downbeats) and k0 >= int(beats_per_bar)) else 1
    k0 = max(k0, 0)
    front = times[0] - front_period * np.arange(k0, 0, -1)
    back = times[-1] + back_period * np.arange(1, k1 + 1)
    grid = np.concatenate([front, times, back])
    down = np.asarray(downbeats, dtype=int) + k0
    if beats_per_bar and len(downbeats):  # the tracked bars as they are, continued both ways
        m = int(beats_per_bar)
        down = np.concatenate([np.arange(int(down[0]) % m, int(down[0]), m), down,
                               np.arange(int(down[-1]) + m, len(grid), m)])
    return grid, down, k0


#: Frames (samples at the audio's rate, 46 ms at 22050 Hz) a segment's silence is read in.
SILENT_BLOCK = 1024


def silent_segments(samples: np.ndarray, sample_rate: int, bounds: np.ndarray) -> np.ndarray:
    """``(n,)`` bool: music segments ``bounds (n, 2)`` (seconds) with no sound in them.

    The beat tracker places beats through a silent break at the song's tempo (its
    dynamic programme needs no onsets to go on), so a break in the middle of a song
    was danced through; such a segment is idle instead. Silent: every frame of
    :data:`SILENT_BLOCK` samples in it is quiet (:func:`dancekit.audio.quiet_frames`);
    a quiet passage that still carries music is danced."""
    from .audio import quiet_frames

    quiet = quiet_frames(samples, SILENT_BLOCK)
    nb = len(quiet)
    if nb == 0 or len(bounds) == 0:
        return np.zeros(len(bounds), dtype=bool)
    per = SILENT_BLOCK / float(sample_rate)
    # the frames wholly inside each segment (at least the first one starting in it)
    a = np.clip(np.ceil(np.asarray(bounds[:, 0]) / per - 1e-9).astype(np.int64), 0, nb - 1)
    b = np.clip(np.floor(np.asarray(bounds[:, 1]) / per + 1e-9).astype(np.int64), a + 1, nb)
    loud = np.concatenate([[0], np.cumsum(~quiet)])  # frames with sound before each frame
    return (loud[b] - loud[a]) == 0


def music_segments(audio, unit: str, tempo_hint_bpm: float | None = None, pack_beats_per_bar: int | None = None,
                   start_s: float | None = None, end_s: float | None = None, one_tempo: bool = False) -> MusicGrid:
    """Beats, the grid over the whole song and the music segments (pairs) a pack's unit asks for.

    The pack's metre (``pack_beats_per_bar``) is the tracker's ``meter_prior``: a 2-beat
    reading of music danced in 4 becomes its 4-beat bar.
    ``unit`` ``bar`` cuts at the music's downbeats when its metre is the
    pack's; otherwise (or with no metre found) in
    groups of the pack's beats per bar from the first downbeat (or beat), so
    the steps stay on beats. ``start_s`` / ``end_s`` keep only the segments
    inside that span of the music (seconds). ``one_tempo``: track one tempo even where
    the music changes tempo (:func:`dancekit.beat.tempo_map`).
    """
    from .beat import track_beats
    from .pairs import pairs_from_beats
    from .spectral import analyse

    spectrum = analyse(audio.samples, audio.sample_rate)
    prior = int(pack_beats_per_bar) if pack_beats_per_bar in (2, 3, 4) else None
    beats = track_beats(audio.samples, audio.sample_rate, tempo_hint_bpm=tempo_hint_bpm, name=str(audio.path),
                        spectrum=spectrum, meter_prior=prior, tempo_changes=not one_tempo)
    if len(beats.times) < 3:
        raise AudioError(f"{audio.path}: only {len(beats.times)} beats found; give music at least "
                         "two beats long with a steady pulse")
    down = beats.downbeats if beats.downbeats is not None else np.zeros(0, dtype=int)
    grid, gdown, k0 = _extend_grid(beats.times, down, beats.beats_per_bar, audio.duration,
                                   tempo_changes=bool(beats.info.get("tempo_map")))
    first, last = k0, k0 + len(beats.times) - 1
    if unit == "bar":
        m = pack_beats_per_bar or beats.beats_per_bar
        if not m:
            raise AudioError(f"{audio.path}: no downbeats found and the pack has no metre, so bars cannot "
                             "be cut; use a beat-unit pack")
        if beats.beats_per_bar != m or not len(gdown):
            gdown = np.arange(first % int(m), len(grid), int(m))  # groups from the first tracked beat
        bounds = pairs_from_beats(grid, unit="bar", downbeats=gdown)
    else:
        bounds = pairs_from_beats(grid, unit=unit)
    if len(bounds) < 2:
        raise AudioError(f"{audio.path}: the music gives {len(bounds)} {unit}(s) to dance; give music at least "
                         f"two {unit}s long")
    idle = (bounds[:, 1] <= grid[first] + 1e-6) | (bounds[:, 0] >= grid[last] - 1e-6) \
        | silent_segments(audio.samples, audio.sample_rate, bounds)
    if start_s is not None or end_s is not None:
        lo = 0.0 if start_s is None else float(start_s)
        hi = audio.duration if end_s is None else float(end_s)
        keep = (bounds[:, 0] >= lo - 1e-6) & (bounds[:, 1] <= hi + 1e-6)
        if keep.sum() < 2:
            raise ArgumentError(f"--start {lo:g} / --end {hi:g} s keep fewer than two music segments of "
                                f"{audio.path} ({audio.duration:.1f} s); widen the span")
        bounds, idle = bounds[keep], idle[keep]
    return MusicGrid(beats, grid, np.asarray(gdown, dtype=int), first, last, bounds, idle, spectrum)


@one_blas_thread()
def synthesise(music, pack: GenrePack, solver: str = DEFAULT_SOLVER, fps: float = 30.0, lam: float | None = None,
               pins=None, g: float | None = DEFAULT_GAP, score_backend: str = "numpy", graph: str = "auto",
               blend_seconds: float = 0.5, jobs: int | None = None, progress=None,
               start_s: float | None = None, end_s: float | None = None, foot_lock: bool = True,
               phrase_seams: float | None = None, max_uses: int | None = None,
               one_tempo: bool = False) -> SynthResult:
    """Choreograph ``music`` (a path, or its audio decoded or being decoded already:
    :func:`dancekit.audio.as_audio`) with ``pack``; see the module docstring.

    ``max_uses``: most times one library segment is danced (default: the
    pack's, with which its balance was chosen; scaled up for a
    small library and a long song, :func:`dancekit.solve.use_limit`; the idle
    start and end do not count); 0 is the paper's plain optimum
    (:func:`dancekit.solve.solve_varied`). With the limit, the dance also has a
    foot planted in no more of its frames than the library's segments on
    average plus :data:`dancekit.feet.STANDING_SLACK`
    (:func:`dancekit.feet.standing_limit`; ``variety.standing`` in the report).

    ``phrase_seams`` (good jumps, default :data:`PHRASE_SEAM`; 0 turns it
    off): what playing a take on across a section boundary of the music costs
    (the natural successors made that much dearer into a section's first music
    segment), so the dance changes move where the music starts a phrase.

    ``graph``: ``auto`` (the pack's own: its dense costs, or a sparse pack's kept
    edges), ``dense`` or ``sparse`` (a dense pack's kept edges only).

    ``start_s`` / ``end_s`` (seconds of the music) dance only that span;
    by default the whole song is danced (:func:`music_segments`). ``foot_lock``
    pins planted feet on the floor (:func:`dancekit.feet.lock_feet`). ``one_tempo``
    tracks one tempo even where the music changes tempo (the default follows a
    change, :func:`dancekit.beat.tempo_map`)."""
    from .pairs import windows
    from .solve import Transitions, check_max_uses, solve_varied

    from .pack import synthesis_defaults

    balance = synthesis_defaults(pack.manifest)
    lam = balance["lambda"] if lam is None else lam
    if not (0 <= lam <= 1e6) or not np.isfinite(lam):
        raise ArgumentError(f"--lambda must be between 0 and 1e6, got {lam}")
    if not (1 <= fps <= 240):
        raise ArgumentError(f"--fps must be between 1 and 240, got {fps}")
    if not (0 < blend_seconds <= 5) or not np.isfinite(blend_seconds):
        raise ArgumentError(f"--blend must be more than 0 and at most 5 seconds, got {blend_seconds}")
    phrase_seams = PHRASE_SEAM if phrase_seams is None else phrase_seams
    if not (0 <= phrase_seams <= 100) or not np.isfinite(phrase_seams):
        raise ArgumentError(f"--phrase-seams must be between 0 and 100 good jumps, got {phrase_seams}")
    max_uses = balance["max_uses"] if max_uses is None else max_uses
    max_uses = check_max_uses(max_uses)
    if g is not None and not (0 < g <= 1):
        raise ArgumentError(f"division threshold g must be in (0, 1], got {g}")
    for name, v in (("--start", start_s), ("--end", end_s)):
        if v is not None and not (np.isfinite(v) and v >= 0):
            raise ArgumentError(f"{name} must be a time in seconds >= 0, got {v}")
    if start_s is not None and end_s is not None and end_s <= start_s:
        raise ArgumentError(f"--end ({end_s:g} s) must be after --start ({start_s:g} s)")
    tick = progress or (lambda stage: None)
    pin_items(pins or [])  # syntax, before the beat tracking
    timings = {}
    t = time.perf_counter()
    skeleton = pack.skeleton
    if not skeleton.is_canonical:
        raise PackError(f"pack {pack.name!r} is not on the canonical rig; rebuild it with this dancekit")
    tick("music")
    audio = as_audio(music)
    mg = music_segments(audio, pack.manifest["unit"], pack.manifest.get("tempo_bpm_median"),
                        pack.manifest.get("beats_per_bar"), start_s, end_s, one_tempo)
    beats, bounds = mg.beats, mg.bounds
    timings["beats_s"] = time.perf_counter() - t
    nodes = pack.graph.nodes
    pin_map = parse_pins(pins or [], bounds, len(nodes))  # before the expensive stages
    t = time.perf_counter()
    tick("features")
    music_raw = music_features(audio.samples, audio.sample_rate, windows(bounds))
    music_f = normalise(music_raw, pack.features.music_range)
    from .score import idle_scores, music_descriptors, pack_scores

    music_d = music_descriptors(music_raw, bounds, mg.grid_times, mg.grid_downbeats, beats.beats_per_bar,
                                unit=pack.manifest["unit"])
    timings["features_s"] = time.perf_counter() - t
    t = time.perf_counter()
    tick("score matrix")
    R = pack_scores(pack, nodes, music_f, music_d, backend=score_backend)
    R = idle_scores(R, mg.idle, pack, nodes)
    timings["score_s"] = time.perf_counter() - t
    from .sections import music_sections

    t = time.perf_counter()
    sections = music_sections(audio.samples, audio.sample_rate, bounds, spectrum=mg.spectrum)
    section_starts = phrase_starts(sections, mg.idle)
    timings["sections_s"] = time.perf_counter() - t
    t = time.perf_counter()
    tick("solve")
    from .graph import dense_transitions

    nxt = pack.successor_nodes()
    graph = ("sparse" if pack.graph_kind == "sparse" else "dense") if graph in (None, "auto") else graph
    if graph not in ("dense", "sparse"):
        raise ArgumentError(f"--graph must be auto, dense or sparse, got {graph!r}")
    if graph == "dense" and pack.graph_kind == "sparse":
        raise ArgumentError(f"pack {pack.name} keeps only its nearest transitions (a sparse graph of "
                            f"{len(nodes)} segments); use --graph sparse or auto")
    use_phrase = bool(section_starts) and phrase_seams > 0
    sc = balance["successor_cost"]
    if graph == "sparse":
        edges = pack.edge_list(nxt)
        trans = edges.transitions(sc)
    else:
        edges, dense = None, dense_transitions(pack.graph.costs, nxt, sc)
        trans = Transitions.dense(dense)
    phrase = None
    if use_phrase:  # a dense pack's good jump is over every pair, an older sparse pack's over its kept edges
        jump = good_jump(pack.manifest, pack.graph.costs, nxt) if pack.graph_kind == "dense" \
            else good_jump(pack.manifest, edges=edges)
        phrase = edges.transitions(sc + phrase_seams * jump) if graph == "sparse" else \
            Transitions.dense(dense_transitions(dense, nxt, phrase_seams * jump))
    from .feet import standing_limit

    result = solve_varied(R, trans, lam=lam, max_uses=max_uses, counted=~np.asarray(mg.idle, dtype=bool),
                          standing=standing_limit(pack.library, nodes), pins=pin_map,
                          solver=host().get("solver", solver), g=g, jobs=jobs,
                          phrase_starts=section_starts if use_phrase else None, phrase_transitions=phrase)
    timings["solve_s"] = time.perf_counter() - t
    t = time.perf_counter()
    tick("assemble")
    lib = Library.from_pack(pack)
    seg_ids = nodes[result.path]
    motion, seams = assemble(lib, skeleton, seg_ids, bounds, fps=fps, blend_seconds=blend_seconds)
    feet = {"foot_lock": False}
    contacts = assembled_contacts(lib, seg_ids, bounds, fps, motion.n_frames)
    if foot_lock and contacts is not None:
        from .feet import lock_feet

        motion, lock = lock_feet(motion, contacts)
        feet = {"foot_lock": True, **lock}
        from .assemble import seam_report

        starts = np.rint((bounds[1:, 0] - bounds[0, 0]) * fps).astype(int)
        seams = seam_report(motion, starts[starts < motion.n_frames])  # after the IK: it must add no spike
    if contacts is not None:
        from .feet import foot_figures

        feet.update({k: round(v, 4) for k, v in foot_figures(motion.positions, skeleton.names, fps, contacts).items()})
    timings["assemble_s"] = time.perf_counter() - t
    takes = pack.manifest["takes"]
    segs = []
    for j, (u, s) in enumerate(zip(result.path, seg_ids)):
        tk = takes[int(pack.library.segment_take[s])]
        f0, f1 = pack.library.segment_frames[s]
        segs.append({"music_segment": j, "start_s": float(bounds[j, 0]), "end_s": float(bounds[j, 1]),
                     "segment": int(u), "take": tk["name"], "take_frames": [float(f0), float(f1)],
                     "score": float(R[j, u])})
    strength = beats.strength if getattr(beats, "strength", None) is not None else np.ones(len(beats.times))
    return SynthResult(motion, beats.times, np.asarray(beats.downbeats if beats.downbeats is not None else [], int),
                       float(beats.tempo_bpm), beats.beats_per_bar, np.asarray(strength), bounds,
                       result.path, segs, float(result.cost), {k: round(v, 4) for k, v in timings.items()},
                       {"seams": seams, "fixed": {int(k): int(v) for k, v in result.fixed.items()},
                        "parts": len(result.parts), "music_segments": int(len(bounds)),
                        "library_segments": int(len(nodes)), "solver": solver, "lambda": lam,
                        "successor_cost": balance["successor_cost"], "music_weight": balance["music_weight"],
                        "variety": {"max_uses": int(max_uses), **result.variety,
                                    "distinct_segments": int(len(np.unique(result.path)))},
                        "tempo": {"librosa_bpm": round(float(beats.info.get("librosa_tempo_bpm", float("nan"))), 3),
                                  "candidates_bpm": [round(float(c), 3) for c in beats.info.get("tempo_candidates", [])],
                                  "allowed": [bool(np.isfinite(x)) for x in beats.info.get("tempo_scores", [])],
                                  "pack_bpm": pack.manifest.get("tempo_bpm_median"),
                                  "chosen_bpm": round(float(beats.tempo_bpm), 3),
                                  "level": beats.info.get("level"),
                                  "music_bpm": beats.info.get("music_tempo_bpm"),
                                  "map": beats.info.get("tempo_map")},
                        "meter": {"beats_per_bar": beats.beats_per_bar,
                                  "downbeat_t": _round(beats.info.get("downbeat_t")),
                                  "downbeat_source": beats.info.get("downbeat_level"),
                                  "downbeats": int(len(beats.downbeats))},
                        "coverage": coverage_report(bounds, mg.idle, audio.duration),
                        "sections": len(sections), "phrase_seams": phrase_seam_report(
                            result.path, nxt, section_starts, phrase_seams), "feet": feet,
                        "score_mean": float(R.mean())}, audio.path, mg.idle, sections)


#: Default cost, in good jumps (the pack's typical transition cost), of playing
#: a captured take on across the start of a music section.
PHRASE_SEAM = 1.0


def phrase_starts(sections: list[dict], idle: np.ndarray) -> list[int]:
    """Music segments ``[int]`` that start a section (not the first segment, not idle ones)."""
    idle = np.asarray(idle, dtype=bool)
    return sorted({int(s["first_segment"]) for s in sections
                   if 0 < int(s["first_segment"]) < len(idle) and not idle[int(s["first_segment"])]})


def good_jump(manifest: dict, costs: np.ndarray | None = None, next_node: np.ndarray | None = None,
              edges=None) -> float:
    """A good jump's cost: the pack's own, from its cross-validated balance, or for a sparse
    pack the one its build sampled over all pairs (``graph.typical_jump``), else
    :func:`dancekit.graph.good_jump_cost` of its dense graph ``costs (W, W)`` with the
    natural successors ``next_node (W,)`` (the ``(W, W)`` mask is built only then),
    else (an older sparse pack: its :class:`dancekit.graph.EdgeList` ``edges``) the same
    quantile of its kept edges' costs that are not natural successors (an underestimate:
    those are each segment's cheapest transitions)."""
    from .graph import good_jump_cost, jump_quantile, successor_matrix

    bal = (manifest.get("rating") or {}).get("balance") or {}
    known = bal.get("typical_jump") or (manifest.get("graph") or {}).get("typical_jump")
    if known:
        return float(known)
    if edges is not None:
        return jump_quantile(edges.costs[~edges.successor_edges])
    return good_jump_cost(costs, successor_matrix(next_node))


def phrase_seam_report(path: np.ndarray, next_node: np.ndarray, starts: list[int], weight: float) -> dict:
    """How the dance meets the section starts: the share of them where it changes
    move (a seam, not a natural successor; ``next_node (W,)`` each node's, or -1)
    against the share of seams elsewhere."""
    p = np.asarray(path, dtype=np.int64)
    seam = np.asarray(next_node)[p[:-1]] != p[1:]  # seam[j - 1]: a seam into music segment j
    at = np.zeros(len(seam), dtype=bool)
    at[[j - 1 for j in starts if 1 <= j < len(p)]] = True
    return {"weight_jumps": weight, "section_starts": int(at.sum()),
            "seams_at_section_starts": round(float(seam[at].mean()), 4) if at.any() else None,
            "seams_elsewhere": round(float(seam[~at].mean()), 4) if (~at).any() else None}


def _round(x, nd: int = 3):
    return None if x is None or not np.isfinite(x) else round(float(x), nd)


def coverage_report(bounds: np.ndarray, idle: np.ndarray, duration_s: float) -> dict:
    """Seconds of the song danced, idle (no tracked beat, or a silent break) and not covered (before
    the first and after the last music segment)."""
    span = bounds[:, 1] - bounds[:, 0]
    return {"danced_s": round(float(span[~idle].sum()), 3), "idle_s": round(float(span[idle].sum()), 3),
            "uncovered_start_s": round(float(bounds[0, 0]), 3),
            "uncovered_end_s": round(float(duration_s - bounds[-1, 1]), 3)}


def load_constraints(path) -> list[tuple[float, int]]:
    """Pins from a constraints file validated by ``dancekit/schemas/constraints.schema.json``."""
    import json

    from .errors import require_file
    from .resources import schema_problem

    p = require_file(path, "constraints file")
    try:
        doc = json.loads(p.read_text())
    except ValueError as e:
        raise ArgumentError(f"{p}: not valid JSON ({e})") from None
    problem = schema_problem("constraints.schema.json", doc)
    if problem is not None:
        loc, message, _ = problem
        raise ArgumentError(f"{p}: invalid constraints at {loc}: {message}; see dancekit/schemas/constraints.schema.json") from None
    return [(float(x["time"]), int(x["segment"])) for x in doc["pins"]]
