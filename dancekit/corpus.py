"""Per-take analysis for training: beats, sync, pairs, windows and raw features.

The expensive part of building a pack is per take and does not depend on
the other takes, so each take's analysis is cached on disk (``.npz``, no
pickles) under ``DANCEKIT_CACHE`` (default ``~/.cache/dancekit``), keyed by
the source files' sizes and modification times, the dancekit version and the
analysis parameters.
"""
from __future__ import annotations

import glob
import hashlib
import json
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from . import __version__
from .feature.motion import feature_joint_indices, motion_features
from .feature.music import music_features
from .motion import Motion
from .skeleton import Skeleton
from .storage import one_blas_thread
from .take import Take

PACK_FPS = 30.0
ANALYSIS_VERSION = 6


@dataclass
class TakeAnalysis:
    """One take, analysed.

    Attributes
    ----------
    name, genre, source : str
    motion : Motion at ``PACK_FPS`` on the canonical rig
    segment_frames : (P, 2) float, start/end motion frames of each segment
    music_raw : (P, 6, 38) float32 or None for motion-only takes
    motion_raw : (P, 6, 132) float32
    beat_times : (B,) seconds of music (or motion-rhythm beats for motion-only)
    info : dict (tempo, sync, beats per bar, reconstruction error, ...)
    """

    name: str
    genre: str | None
    source: str
    motion: Motion
    segment_frames: np.ndarray
    motion_raw: np.ndarray
    music_raw: np.ndarray | None
    beat_times: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def has_music(self) -> bool:
        return self.music_raw is not None


def cache_dir() -> Path:
    return Path(os.environ.get("DANCEKIT_CACHE", Path.home() / ".cache" / "dancekit")) / "takes"


_ANALYSIS_MODULES = ("corpus.py", "beat.py", "sync.py", "pairs.py", "descriptors.py", "retarget.py", "feet.py", "motion.py",
                     "feature/music.py", "feature/motion.py", "audio.py")


@lru_cache(maxsize=1)
def _code_digest() -> str:
    """Hash of the analysis code, so a changed analysis never reads a stale cache."""
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in _ANALYSIS_MODULES:
        h.update((here / name).read_bytes())
    return h.hexdigest()[:16]


@lru_cache(maxsize=16)
def _module_digest(module: str) -> str:
    """Hash of an importer's module source ('' when it has no file)."""
    import sys

    f = getattr(sys.modules.get(module), "__file__", None)
    return hashlib.sha256(Path(f).read_bytes()).hexdigest()[:16] if f else ""


def _source_key(path: Path, params: dict, importer=None) -> str:
    """Cache key of an analysis: the analysis code, the importer's code, the files and ``params``."""
    h = hashlib.sha256()
    h.update(_code_digest().encode())
    if importer is not None:
        h.update(f"{importer.name}:{_module_digest(type(importer).__module__)}".encode())
    # a file's take may read files beside it under its stem (a BVH take's music, take.wav): all of
    # them, not only the audio an importer reads today (a stale analysis costs more than a rerun)
    files = sorted(path.rglob("*")) if path.is_dir() else sorted({path, *path.parent.glob(f"{glob.escape(path.stem)}.*")})
    for f in files:
        if f.is_file():
            st = f.stat()
            h.update(f"{f.name}:{st.st_size}:{st.st_mtime_ns};".encode())
    h.update(json.dumps(dict(params, v=__version__, a=ANALYSIS_VERSION), sort_keys=True).encode())
    return h.hexdigest()[:24]




def rhythm_beats(positions: np.ndarray, fps: float) -> tuple[np.ndarray, float]:
    """Beat times (s) of motion without music, from the motion's own rhythm.

    The dominant period of the kinetic envelope sets a grid; its phase is the
    one whose grid points fall on the lowest kinetic energy (dancers slow at
    beats), and each grid point then snaps to the nearest local minimum within
    a quarter period.
    """
    from .sync import kinetic_envelope, motion_periods

    from .errors import MotionFormatError

    if len(positions) < 4 * fps:
        raise MotionFormatError(f"a motion-only take of {len(positions) / fps:.1f} s is too short to find "
                                "its rhythm; give at least 4 s of dance")
    env = kinetic_envelope(positions, fps)
    periods = np.atleast_1d(motion_periods(positions, fps))
    if periods.size == 0:
        raise MotionFormatError("no rhythm found in a motion-only take (no periodic movement); leave it out")
    period = float(next((p for p in periods if 0.33 <= p <= 1.2), periods[0]))
    step = period * fps
    phases = np.arange(0, step, 0.5)
    grid = lambda ph: np.arange(ph, len(env) - 1, step)  # noqa: E731
    best = min(phases, key=lambda ph: env[np.rint(grid(ph)).astype(int)].mean())
    frames = []
    r = max(1, int(step / 4))
    for g in grid(best):
        a, b = max(0, int(g) - r), min(len(env), int(g) + r + 1)
        frames.append(a + int(np.argmin(env[a:b])))
    frames = np.unique(frames)
    if len(frames) < 3:
        raise MotionFormatError("a motion-only take gave fewer than 3 rhythm beats; give a longer take")
    return frames / fps, 60.0 / period


def _finite(x) -> float | None:
    return float(x) if np.isfinite(x) else None


SCALE_PRIOR_DEV = 0.003  # search half-width around a prior scale


SYNC_METHODS = ("beats", "envelope")


@one_blas_thread()
def analyse_take(take: Take, unit: str = "beat", fps: float = PACK_FPS,
                 scale_prior: float | None = None, sync_method: str = "beats",
                 beat_shift: int = 0) -> TakeAnalysis:
    """Beats, sync, pairs, windows and raw features of one take.

    ``sync_method``: ``beats`` (default) puts the music's beats on the
    dancer's kinetic minima (:func:`dancekit.sync.estimate_beat_sync`);
    ``envelope`` is the earlier onset/motion-accent cross-correlation
    (:func:`dancekit.sync.estimate_sync`).
    ``scale_prior``: search the motion-to-music time scale only within
    ``SCALE_PRIOR_DEV`` of this value (the genre's median, for takes whose own
    estimate was not trusted; the offset is still searched +-1 s).
    ``beat_shift``: move the estimated clock by this many beats (the beat
    clock cannot tell whole-beat shifts apart; :func:`align_bars` picks the
    one that puts the dancer's bar on the music's).
    """
    from .beat import onset_envelope, track_beats
    from .pairs import motion_frames_for, pairs_from_beats, windows
    from .alignment import capture_bas
    from .sync import (SyncResult, beat_speed_profile, estimate_beat_sync,
                       estimate_sync, kinetic_envelope, motion_periods)

    if sync_method not in SYNC_METHODS:
        from .errors import ArgumentError

        raise ArgumentError(f"unknown sync method {sync_method!r}; use one of {', '.join(SYNC_METHODS)}")
    motion = take.motion.resampled(fps) if abs(take.motion.fps - fps) > 1e-6 else take.motion
    pos = motion.positions
    jidx = feature_joint_indices(motion.skeleton.names)
    info = {"reconstruction": take.report.get("reconstruction")}
    if take.audio is None:
        beat_times, tempo = rhythm_beats(pos, fps)
        seg = np.stack([beat_times[:-1], beat_times[1:]], axis=1) * fps
        info.update(tempo_bpm=float(tempo), beats=int(len(beat_times)), sync=None)
        motion_raw = motion_features(pos, fps, jidx, windows(seg))
        return TakeAnalysis(take.name, take.genre, str(take.motion.source.get("file", take.name)), motion,
                            seg, motion_raw, None, beat_times, info)
    audio = take.audio
    periods = motion_periods(pos, fps)
    beats = track_beats(audio.samples, audio.sample_rate, prefer_periods_seconds=periods,
                        name=str(audio.path))
    # absolute: the cache is keyed by the take's content, so a later run from another folder reads it
    info["audio_file"] = None if audio.path is None else str(Path(audio.path).resolve())
    info["motion_period_beats"] = (float(periods[0] * beats.tempo_bpm / 60.0) if len(periods) else None)
    prior = {} if scale_prior is None else {"scale_centre": float(scale_prior),
                                            "max_scale_dev": SCALE_PRIOR_DEV}
    if take.report.get("time_mapping_known"):
        # Motion made to its music (the starter material): the clock is exact.
        sync = SyncResult(scale=take.time_scale, offset=take.time_offset, score=float("nan"),
                          score_identity=float("nan"), at_limit=False)
    elif sync_method == "beats":
        sync = estimate_beat_sync(beat_speed_profile(pos, fps), fps, beats.times,
                                  initial_offset=take.time_offset, **prior)
    else:
        env, rate = onset_envelope(audio.samples, audio.sample_rate)
        sync = estimate_sync(kinetic_envelope(pos, fps), fps, env, rate, initial_offset=take.time_offset,
                             **prior)
    if beat_shift:
        from dataclasses import replace

        sync = replace(sync, offset=float(sync.offset) + int(beat_shift) * float(np.median(np.diff(beats.times))))
    offset, scale = float(sync.offset), float(sync.scale)  # the caller's Take is left as it was
    span = (offset, offset + scale * (motion.n_frames - 1) / fps)
    inside = (beats.times >= span[0]) & (beats.times <= span[1])
    bt = beats.times[inside]
    down = None
    if beats.downbeats is not None and len(beats.downbeats):
        idx = np.flatnonzero(inside)
        down = np.searchsorted(idx, np.intersect1d(beats.downbeats, idx))
    bounds = pairs_from_beats(bt, unit=unit, downbeats=down, beats_per_bar=beats.beats_per_bar)
    seg = motion_frames_for(bounds, offset, scale, fps)
    ok = (seg[:, 0] >= 0) & (seg[:, 1] <= motion.n_frames - 1) & (seg[:, 1] - seg[:, 0] >= 3)
    bounds, seg = bounds[ok], seg[ok]
    music_raw = music_features(audio.samples, audio.sample_rate, windows(bounds))
    motion_raw = motion_features(pos, fps, jidx, windows(seg))
    estimated = not take.report.get("time_mapping_known", False)
    from .descriptors import segment_bar_phase

    phase = segment_bar_phase(bounds[:, 0], bt, down, beats.beats_per_bar) if unit == "beat" \
        else np.zeros(len(bounds), dtype=np.int64)
    info.update(tempo_bpm=float(beats.tempo_bpm), beats=int(len(bt)), beats_per_bar=beats.beats_per_bar,
                downbeat_beats=None if down is None else [int(d) for d in down],
                bar=_bar_agreement(pos, fps, bt, down, beats.beats_per_bar, offset, scale),
                segment_bar_phase=[int(x) for x in phase],
                sync={"scale": float(sync.scale), "offset_s": float(sync.offset),
                      "score": _finite(sync.score), "score_identity": _finite(sync.score_identity),
                      "confidence": _finite(sync.confidence),
                      "at_limit": bool(sync.at_limit), "method": sync_method if estimated else "known",
                      "scale_prior": None if scale_prior is None else float(scale_prior),
                      "fallback": scale_prior is not None, "beat_shift": int(beat_shift),
                      "bas_raw": capture_bas(pos, fps, beats.times, 1.0, float(take.time_offset), seg),
                      "bas": capture_bas(pos, fps, beats.times, scale, offset, seg),
                      "estimated": estimated})
    source = str(Path(audio.path).resolve().parent) if audio.path else str(take.motion.source.get("file", take.name))
    return TakeAnalysis(take.name, take.genre, source, motion,
                        seg, motion_raw, music_raw, bt, info)


def _bar_agreement(pos, fps, beat_times, downbeats, beats_per_bar, offset, scale) -> dict | None:
    """The music's bar phase beside the dancer's own (:func:`dancekit.sync.motion_bar_phase`):
    ``offset`` = (music phase - motion phase) mod beats per bar, the same on every take of a
    genre when the downbeats are right. None without a meter."""
    from .sync import motion_bar_phase

    if not beats_per_bar or downbeats is None or len(downbeats) == 0:
        return None
    m = int(beats_per_bar)
    frames = (np.asarray(beat_times) - offset) / scale * fps
    motion_phase, t = motion_bar_phase(pos, fps, frames, m)
    music_phase = int(downbeats[0]) % m
    return {"beats_per_bar": m, "music_phase": music_phase, "motion_phase": motion_phase,
            "motion_t": _finite(t),
            "offset": None if motion_phase is None else int((music_phase - motion_phase) % m)}


#: A take's own motion decides its bar phase (:func:`cut_bars`) when the Welch t of its
#: accented step reaches this.
MIN_MOTION_BAR_T = 2.0


def cut_bars(a: TakeAnalysis, beats_per_bar: int, genre_offset: int | None = None,
             use_motion: bool = True, audio=None) -> TakeAnalysis:
    """A beat-unit analysis re-cut into bars of ``beats_per_bar`` beats.

    The bar phase is, in order of preference: with ``use_motion`` (training
    takes) the dancer's own accented step (:func:`dancekit.sync.motion_bar_phase`,
    if its t reaches :data:`MIN_MOTION_BAR_T`) shifted by the genre's
    ``genre_offset`` (:func:`bar_agreement`); the music's own downbeats when
    its metre is ``beats_per_bar``; else the first beat. The source is
    recorded in ``info["bar_source"]`` (``motion``, ``music``, ``none``).
    Motion-only takes (no music) use their rhythm beats and the motion phase.
    ``audio``: the take's decoded music, when the caller has it (else it is read from
    ``info["audio_file"]``).
    """
    from .audio import load_audio
    from .pairs import motion_frames_for, pairs_from_beats, windows
    from .sync import motion_bar_phase

    m = int(beats_per_bar)
    bt = np.asarray(a.beat_times, dtype=float)
    fps = a.motion.fps
    pos = a.motion.positions
    sync = a.info.get("sync") or {}
    offset, scale = (float(sync["offset_s"]), float(sync["scale"])) if sync else (0.0, 1.0)
    phase, source = None, "none"
    if (use_motion or not a.has_music) and (genre_offset is not None or not a.has_music):
        mp, t = motion_bar_phase(pos, fps, _motion_beat_frames(a), m)
        if mp is not None and (t >= MIN_MOTION_BAR_T or not a.has_music):
            phase, source = (mp + (genre_offset or 0)) % m, "motion"
    own = a.info.get("downbeat_beats")
    if phase is None and a.info.get("beats_per_bar") == m and own:
        phase, source = int(own[0]) % m, "music"
    if phase is None:
        phase = 0
    down = np.arange(phase, len(bt), m)
    if len(down) < 2:
        from .errors import DancekitError

        raise DancekitError(f"take {a.name}: {len(bt)} beats make no two bars of {m}; leave it out or build "
                            "with --unit beat")
    bounds = pairs_from_beats(bt, unit="bar", downbeats=down)
    seg = motion_frames_for(bounds, offset, scale, fps) if a.has_music else bounds * fps
    ok = (seg[:, 0] >= 0) & (seg[:, 1] <= a.motion.n_frames - 1) & (seg[:, 1] - seg[:, 0] >= 3)
    bounds, seg = bounds[ok], seg[ok]
    jidx = feature_joint_indices(a.motion.skeleton.names)
    motion_raw = motion_features(pos, fps, jidx, windows(seg))
    music_raw = None
    if a.has_music and audio is None:
        if not a.info.get("audio_file"):
            from .errors import DancekitError

            raise DancekitError(f"take {a.name}: its music file is not known, so it cannot be cut in bars; "
                                "build with --unit beat")
        audio = load_audio(a.info["audio_file"])
    if a.has_music:
        music_raw = music_features(audio.samples, audio.sample_rate, windows(bounds))
    info = dict(a.info, unit="bar", bar_source=source, beats_per_bar=m,
                downbeat_beats=[int(d) for d in down], segment_bar_phase=[0] * len(bounds))
    return TakeAnalysis(a.name, a.genre, a.source, a.motion, seg, motion_raw, music_raw, bt, info)


def genre_meter(analyses) -> dict:
    """The genre's metre as its takes show it: :func:`bar_agreement` plus the
    median of the dancers' dominant motion period in beats
    (``motion_period_beats``) and whether bars are the genre's natural unit
    (``bar_unit``: a metre agreed on by at least half the takes, and a motion
    period within 10 % of one or two bars)."""
    agree = bar_agreement(analyses)
    per = [a.info.get("motion_period_beats") for a in analyses]
    per = [p for p in per if p]
    med = float(np.median(per)) if per else None
    m = agree["meter"]
    natural = bool(m and agree["share"] >= 0.5 and med is not None
                   and min(abs(np.log(med / (k * m))) for k in (1, 2)) <= np.log(1.1))
    return dict(agree, motion_period_beats=None if med is None else round(med, 3), bar_unit=natural)


def choose_unit(unit: str, analyses, bar_clock: dict | None = None) -> tuple[str, dict]:
    """The unit a pack is cut in and the genre's metre (:func:`genre_meter`, with the
    bar clock's report): ``auto`` becomes ``bar`` where the metre is the dancers'
    natural unit, else ``beat``.

    Raises
    ------
    DancekitError
        ``bar`` asked for, but no metre was found in the takes' music.
    """
    from .errors import DancekitError

    bar_clock = bar_clock or {"before": None, "shifted": {}}
    meter = dict(genre_meter(analyses), agreement_before_bar_clock=bar_clock["before"],
                 bar_clock_shifted=bar_clock["shifted"])
    if unit == "auto":
        unit = "bar" if meter["bar_unit"] else "beat"
    if unit == "bar" and not meter["meter"]:
        raise DancekitError("--unit bar: no metre was found in the takes' music; use --unit beat")
    return unit, meter


def bar_agreement(analyses) -> dict:
    """Share of takes whose music bar phase agrees with the dancer's: the takes'
    ``info["bar"]["offset"]`` against the genre's most common (meter, offset).

    The dancer's phase is a reading of the motion that can itself be noise: a take is
    ``reproducible`` when the two halves of its beats, read alone, give the dancer the
    same phase (:func:`motion_phase_halves`). On tang2018 (takes whose music shows the
    genre's metre): waltz 20 of 23, 18 of them agreeing; rumba 2 of 6, both agreeing;
    cha-cha 0 of 3. Rumba and cha-cha dancers step every 2 beats of a 4-beat bar, and no
    motion cue tried (root travel, joint or foot speed, bounce, their profile over the bar
    against the genre's) read their bar alike in both halves of more than half the takes,
    so an agreement there says little either way.

    Returns ``{"takes", "with_meter", "meter", "offset", "agree", "share",
    "reproducible", "agree_reproducible"}``; ``share`` counts every take (one without a
    meter disagrees); ``agree_reproducible`` counts the reproducible takes that agree.
    """
    from collections import Counter

    bars = [a.info.get("bar") for a in analyses]
    keys = Counter((b["beats_per_bar"], b["offset"]) for b in bars if b and b.get("offset") is not None)
    n = len(bars)
    if not keys:
        return {"takes": n, "with_meter": 0, "meter": None, "offset": None, "agree": 0, "share": 0.0,
                "reproducible": 0, "agree_reproducible": 0}
    (meter, off), agree = keys.most_common(1)[0]
    same = [bool(b and b["beats_per_bar"] == meter
                 and motion_phase_halves(a.motion.positions, a.motion.fps, _motion_beat_frames(a), int(meter)))
            for a, b in zip(analyses, bars)]
    return {"takes": n, "with_meter": int(sum(1 for b in bars if b)), "meter": int(meter), "offset": int(off),
            "agree": int(agree), "share": round(agree / max(n, 1), 3), "reproducible": int(sum(same)),
            "agree_reproducible": int(sum(1 for s, b in zip(same, bars) if s and b.get("offset") == off))}


def _motion_beat_frames(a: TakeAnalysis) -> np.ndarray:
    """``(B,)`` motion frames (float) of the take's music beats, under its clock."""
    sync = a.info.get("sync") or {}
    offset, scale = (float(sync["offset_s"]), float(sync["scale"])) if sync else (0.0, 1.0)
    return (np.asarray(a.beat_times, dtype=float) - offset) / scale * a.motion.fps


def motion_phase_halves(positions: np.ndarray, fps: float, beat_frames: np.ndarray, beats_per_bar: int) -> bool:
    """Whether the dancer's bar phase (:func:`dancekit.sync.motion_bar_phase`) read on the
    first half of the beats alone is the one read on the second half alone (the halves
    split at a bar of the beats, so their phases count alike).

    ``positions (F, J, 3)`` metres, joint 0 the root; ``beat_frames (B,)`` motion frames
    (float) of the music's beats."""
    from .sync import motion_bar_phase

    frames = np.asarray(beat_frames, dtype=float)
    m = int(beats_per_bar)
    h = (len(frames) // 2) // m * m
    first, _ = motion_bar_phase(positions, fps, frames[:h + 1], m)
    second, _ = motion_bar_phase(positions, fps, frames[h:], m)
    return first is not None and first == second


def _save(path: Path, a: TakeAnalysis):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}.npz")
    # Full precision: a pack built from the cache must equal one built fresh.
    arrays = dict(a.motion.to_npz_dict(), rotations=a.motion.rotations, root_translation=a.motion.root_translation,
                  skeleton_offsets=a.motion.skeleton.offsets,
                  segment_frames=a.segment_frames, motion_raw=a.motion_raw,
                  beat_times=a.beat_times,
                  meta=np.array(json.dumps({"name": a.name, "genre": a.genre, "source": a.source,
                                            "info": a.info})))
    if a.music_raw is not None:
        arrays["music_raw"] = a.music_raw
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def _load(path: Path) -> TakeAnalysis:
    with np.load(path, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    meta = json.loads(str(d["meta"]))
    motion = Motion.from_npz_dict(d)
    motion = motion.replace(skeleton=motion.skeleton.with_offsets(d["skeleton_offsets"]))
    return TakeAnalysis(meta["name"], meta["genre"], meta["source"], motion,
                        d["segment_frames"], d["motion_raw"], d.get("music_raw"), d["beat_times"], meta["info"])


def analyse_path(path, plugins, unit: str = "beat", fps: float = PACK_FPS, genre: str | None = None,
                 use_cache: bool = True, scale_prior: float | None = None,
                 sync_method: str = "beats", beat_shift: int = 0, with_audio: bool = True,
                 importer: str | None = None, read_options: dict | None = None) -> list[TakeAnalysis]:
    """Import ``path`` with its importer from ``plugins`` (a
    :class:`dancekit.plugins.PluginHost`; the one named ``importer``, else the one that
    claims it) and analyse each of its takes, through the cache.
    ``with_audio=False``: as motion only (the importer leaves the music it would read out).
    ``read_options``: passed to the importer's ``read`` (a BVH's ``units``)."""
    from .take import find_importer

    path = Path(path)
    read_options = dict(read_options or {})
    reader = find_importer(path, plugins, importer)
    key = _source_key(path, {"unit": unit, "fps": fps, "scale_prior": scale_prior, "sync": sync_method,
                             **({"beat_shift": int(beat_shift)} if beat_shift else {}),
                             **({} if with_audio else {"audio": False}),
                             **({"read": read_options} if read_options else {})}, reader)
    cached = cache_dir() / f"{path.name}-{key}.npz"
    if use_cache and cached.exists():
        try:
            a = _load(cached)
            a.genre = genre or a.genre
            return [a]
        except Exception:  # a stale or broken cache entry is recomputed
            cached.unlink(missing_ok=True)
    takes = reader.read(path, **read_options) if with_audio else reader.read(path, with_audio=False, **read_options)
    out = []
    for take in takes:
        if not with_audio:  # motion only, also from an importer that does not know the option
            take.audio = None
        if genre:
            take.genre = genre
        a = analyse_take(take, unit=unit, fps=fps, scale_prior=scale_prior, sync_method=sync_method,
                         beat_shift=beat_shift)
        out.append(a)
    if use_cache and len(out) == 1:
        _save(cached, out[0])
    return out


def pack_skeleton(analyses: list[TakeAnalysis]) -> Skeleton:
    """One skeleton for the library: the median of the takes' bone offsets."""
    offsets = np.median(np.stack([a.motion.skeleton.offsets for a in analyses]), axis=0)
    return analyses[0].motion.skeleton.with_offsets(offsets)




def trusted_sync(sync: dict | None) -> bool:
    """Whether a take's estimated clock can be used as it is.

    Not when the estimate fell on the edge of its search, nor (for the beat
    clock) when its confidence is below :data:`dancekit.sync.MIN_SYNC_CONFIDENCE`.
    """
    from .sync import MIN_SYNC_CONFIDENCE

    if not sync or not sync.get("estimated"):
        return True
    if sync.get("at_limit"):
        return False
    c = sync.get("confidence")
    return not (sync.get("method") == "beats" and c is not None and c < MIN_SYNC_CONFIDENCE)


def resync_outliers(analyses: list[TakeAnalysis], paths: list, unit: str, genre: str | None,
                    use_cache: bool = True, sync_method: str = "beats", *,
                    plugins) -> tuple[list[TakeAnalysis], list[str]]:
    """Re-analyse takes whose clock is not trusted (:func:`trusted_sync`).

    Such an estimate is a failure of the alignment, not a clock (the captures
    drift by 1-1.5 %); the take is re-synced with its scale held near the
    median scale of the takes whose clocks are trusted (the offset is still
    searched), and its sync is flagged ``fallback``.
    Returns the analyses and the names of the takes that were re-synced.
    """
    good = [a.info["sync"]["scale"] for a in analyses
            if a.info.get("sync") and a.info["sync"].get("estimated") and trusted_sync(a.info["sync"])]
    if len(good) < 2:
        return analyses, []
    # rounded, so that builds over slightly different sets of takes (evaluation folds)
    # ask for the same prior and share the cached analysis
    median = round(float(np.median(good)), 3)
    out, redone = [], []
    for a, p in zip(analyses, paths):
        s = a.info.get("sync")
        if s and s.get("estimated") and not trusted_sync(s) and isinstance(p, (str, Path)):
            a = analyse_path(p, plugins, unit=unit, genre=genre, use_cache=use_cache, scale_prior=median,
                             sync_method=sync_method)[0]
            redone.append(a.name)
        out.append(a)
    return out, redone


#: A whole-beat shift of a take's clock is taken only when it costs the beat
#: objective at most this many standard deviations of the objective over the
#: offset window (measured on the tang2018 waltzes: shifts of one beat cost
#: -0.6 to +0.8 sd, i.e. the beat clock cannot tell them apart).
BAR_SHIFT_TOLERANCE_SD = 1.0


def bar_shift_cost(a: TakeAnalysis, k: int) -> float:
    """The beat objective's change (in sd over the +-1 s offset window) when
    ``a``'s clock moves by ``k`` beats."""
    from .sync import _beat_objective, beat_speed_profile

    s = a.info["sync"]
    bt = np.asarray(a.beat_times, dtype=float)
    period = float(np.median(np.diff(bt)))
    prof = beat_speed_profile(a.motion.positions, a.motion.fps)
    sc = np.array([float(s["scale"])])
    window = float(s["offset_s"]) + np.arange(-1.0, 1.0 + 1e-9, 0.01)
    w = _beat_objective(prof, a.motion.fps, bt, sc, window)[0]
    sd = float(np.std(w[np.isfinite(w)])) if np.isfinite(w).sum() > 1 else 0.0
    o = _beat_objective(prof, a.motion.fps, bt, sc, float(s["offset_s"]) + period * np.array([0.0, float(k)]))[0]
    return float((o[1] - o[0]) / sd) if sd > 1e-12 and np.all(np.isfinite(o)) else float("inf")


def align_bars(analyses: list[TakeAnalysis], paths: list, genre: str | None, use_cache: bool = True,
               sync_method: str = "beats", *, plugins) -> tuple[list[TakeAnalysis], dict]:
    """The bar-level clock: move takes whose dancer's bar sits one beat off the music's.

    The beat clock (:func:`dancekit.sync.estimate_beat_sync`) fixes the
    offset only up to whole beats (their objectives differ by less than the
    noise; the offset prior then picks the one nearest the capture's start).
    A take whose bar offset (music downbeat vs the dancer's accented step,
    :func:`bar_agreement`) differs from the genre's most common one by one
    beat, with a clear motion phase (:data:`MIN_MOTION_BAR_T`) and a shift
    the beat objective allows (:data:`BAR_SHIFT_TOLERANCE_SD`), is
    re-analysed with its clock moved by that beat.

    Returns the analyses and ``{"before": bar_agreement, "shifted": {take: beats}}``.
    """
    before = bar_agreement(analyses)
    m, o0 = before["meter"], before["offset"]
    shifted = {}
    if m is None:
        return analyses, {"before": before, "shifted": shifted}
    out = []
    for a, p in zip(analyses, paths):
        b = a.info.get("bar")
        if (b and b.get("offset") is not None and b["beats_per_bar"] == m and b["offset"] != o0
                and (b.get("motion_t") or 0) >= MIN_MOTION_BAR_T and isinstance(p, (str, Path))
                and not (a.info.get("sync") or {}).get("beat_shift")):
            k = (b["offset"] - o0) % m
            k = k if k <= m // 2 else k - m
            if abs(k) == 1 and bar_shift_cost(a, k) <= BAR_SHIFT_TOLERANCE_SD:
                a = analyse_path(p, plugins, unit="beat", genre=genre, use_cache=use_cache,
                                 scale_prior=(a.info.get("sync") or {}).get("scale_prior"),
                                 sync_method=sync_method, beat_shift=k)[0]
                shifted[a.name] = int(k)
        out.append(a)
    return out, {"before": before, "shifted": shifted}
