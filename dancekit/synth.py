"""synth: choreograph new music with a genre pack (paper 5).

music -> beats -> pairs/windows -> music features -> score matrix R (pack's
learner) -> division segments + solver -> motion-segment path -> assemble.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .assemble import Library, assemble
from .audio import load_audio
from .errors import ArgumentError, AudioError, PackError, SynthesisError
from .feature.music import music_features
from .feature.normalise import normalise
from .motion import Motion
from .pack import GenrePack
from .plugins import host
from .skeleton import Skeleton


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


def parse_pins(pins, bounds: np.ndarray, n_nodes: int) -> dict[int, int]:
    """``["TIME=SEGMENT", ...]`` or ``{time: segment}`` -> {music segment: graph node}."""
    out: dict[int, int] = {}
    items = pins.items() if isinstance(pins, dict) else [p.split("=", 1) if isinstance(p, str) else p for p in pins]
    for item in items:
        try:
            t, seg = float(item[0]), int(item[1])
        except (ValueError, IndexError, TypeError):
            raise ArgumentError(f"pin {item!r} is not TIME=SEGMENT (seconds=segment number), e.g. 12.5=40") from None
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


def music_segments(audio, unit: str, tempo_hint_bpm: float | None = None):
    """Beats and the music segments (pairs) a pack's unit asks for."""
    from .beat import track_beats
    from .pairs import pairs_from_beats

    beats = track_beats(audio.samples, audio.sample_rate, tempo_hint_bpm=tempo_hint_bpm, name=str(audio.path))
    if len(beats.times) < 3:
        raise AudioError(f"{audio.path}: only {len(beats.times)} beats found; give music at least "
                         "two beats long with a steady pulse")
    down = beats.downbeats if beats.downbeats is not None else np.zeros(0, dtype=int)
    if unit == "bar" and len(down) < 2:
        raise AudioError(f"{audio.path}: no downbeats found, so bars cannot be cut; use a beat-unit pack")
    bounds = pairs_from_beats(beats.times, unit=unit, downbeats=down, beats_per_bar=beats.beats_per_bar)
    return beats, bounds


def synthesise(music, pack: GenrePack, solver: str = "cpu", fps: float = 30.0, lam: float | None = None,
               pins=None, g: float | None = 0.86, score_backend: str = "numpy", graph: str = "dense",
               blend_seconds: float = 0.5, jobs: int | None = None, progress=None) -> SynthResult:
    """Choreograph ``music`` (a path) with ``pack``; see the module docstring."""
    from .pairs import windows
    from .solve import Transitions, solve

    from .pack import synthesis_defaults

    balance = synthesis_defaults(pack.manifest)
    lam = balance["lambda"] if lam is None else lam
    if not (0 <= lam <= 1e6) or not np.isfinite(lam):
        raise ArgumentError(f"--lambda must be between 0 and 1e6, got {lam}")
    if not (1 <= fps <= 240):
        raise ArgumentError(f"--fps must be between 1 and 240, got {fps}")
    if not (0 < blend_seconds <= 5) or not np.isfinite(blend_seconds):
        raise ArgumentError(f"--blend must be more than 0 and at most 5 seconds, got {blend_seconds}")
    if g is not None and not (0 < g <= 1):
        raise ArgumentError(f"division threshold g must be in (0, 1], got {g}")
    tick = progress or (lambda stage: None)
    timings = {}
    t = time.perf_counter()
    skeleton = Skeleton.from_dict(pack.manifest["rig"]["skeleton"])
    if not skeleton.is_canonical:
        raise PackError(f"pack {pack.name!r} is not on the canonical rig; rebuild it with this dancekit")
    tick("music")
    audio = load_audio(music)
    beats, bounds = music_segments(audio, pack.manifest["unit"], pack.manifest.get("tempo_bpm_median"))
    timings["beats_s"] = time.perf_counter() - t
    nodes = pack.graph["nodes"]
    pin_map = parse_pins(pins or [], bounds, len(nodes))  # before the expensive stages
    t = time.perf_counter()
    tick("features")
    music_raw = music_features(audio.samples, audio.sample_rate, windows(bounds))
    music_f = normalise(music_raw, pack.features["music_range"])
    from .score import music_descriptors, pack_scores

    music_d = music_descriptors(music_raw, bounds, beats.times, beats.downbeats, beats.beats_per_bar,
                                unit=pack.manifest["unit"])
    timings["features_s"] = time.perf_counter() - t
    t = time.perf_counter()
    tick("score matrix")
    R = pack_scores(pack, nodes, music_f, music_d, backend=score_backend)
    timings["score_s"] = time.perf_counter() - t
    t = time.perf_counter()
    tick("solve")
    costs = pack.graph["costs"]
    if balance["successor_cost"] > 0:
        from .graph import successor_mask

        costs = costs + np.float32(balance["successor_cost"]) * successor_mask(
            nodes, pack.library["segment_take"], pack.library["segment_frames"]).astype(np.float32)
    if graph == "sparse":
        trans = Transitions.sparse(pack.graph["edge_sources"], pack.graph["edge_targets"],
                                   costs[pack.graph["edge_sources"], pack.graph["edge_targets"]], len(nodes))
    elif graph == "dense":
        dense = costs.copy()
        np.fill_diagonal(dense, np.inf)  # a segment does not follow itself (as in the graph)
        trans = Transitions.dense(dense)
    else:
        raise ArgumentError(f"--graph must be dense or sparse, got {graph!r}")
    result = solve(R, trans, lam=lam, pins=pin_map, solver=host().get("solver", solver), g=g, jobs=jobs)
    timings["solve_s"] = time.perf_counter() - t
    t = time.perf_counter()
    tick("assemble")
    lib = Library.from_pack(pack)
    seg_ids = nodes[result.path]
    motion, seams = assemble(lib, skeleton, seg_ids, bounds, fps=fps, blend_seconds=blend_seconds)
    timings["assemble_s"] = time.perf_counter() - t
    takes = pack.manifest["takes"]
    segs = []
    for j, (u, s) in enumerate(zip(result.path, seg_ids)):
        tk = takes[int(pack.library["segment_take"][s])]
        f0, f1 = pack.library["segment_frames"][s]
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
                        "tempo": {"librosa_bpm": round(float(beats.info.get("librosa_tempo_bpm", float("nan"))), 3),
                                  "candidates_bpm": [round(float(c), 3) for c in beats.info.get("tempo_candidates", [])],
                                  "allowed": [bool(np.isfinite(x)) for x in beats.info.get("tempo_scores", [])],
                                  "pack_bpm": pack.manifest.get("tempo_bpm_median"),
                                  "chosen_bpm": round(float(beats.tempo_bpm), 3)},
                        "score_mean": float(R.mean())}, audio.path)


def load_constraints(path) -> list[tuple[float, int]]:
    """Pins from a constraints file validated by ``schemas/constraints.schema.json``."""
    import json

    import jsonschema

    from .errors import require_file
    from .pack import load_schema

    p = require_file(path, "constraints file")
    try:
        doc = json.loads(p.read_text())
    except ValueError as e:
        raise ArgumentError(f"{p}: not valid JSON ({e})") from None
    try:
        jsonschema.validate(doc, load_schema("constraints.schema.json"))
    except jsonschema.ValidationError as e:
        loc = "/".join(str(x) for x in e.absolute_path) or "(top)"
        raise ArgumentError(f"{p}: invalid constraints at {loc}: {e.message}; see schemas/constraints.schema.json") from None
    return [(float(x["time"]), int(x["segment"])) for x in doc["pins"]]
