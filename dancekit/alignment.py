"""Beat alignment of motion to music: motion beats, the beat alignment score (BAS), and a
take's capture or an assembled dance put on its music's clock.

Shared by ``dancekit eval`` (:mod:`dancekit.evaluate`), the build's balance
(:class:`dancekit.build.HeldoutDances`) and the take report's clock figures (``sync.bas``,
``sync.bas_raw``: :func:`capture_bas`), so all of them score a dance the same way. Times are
seconds; positions ``(F, J, 3)`` metres.
"""
from __future__ import annotations

import numpy as np

from .errors import DancekitError
from .filters import gaussian_filter1d
from .methods import kinetic_speed, local_minima

#: Bailando's BAS: Gaussian of the beat distance, sigma 3 frames at 60 fps.
BAS_SIGMA_S = 3.0 / 60.0
#: smoothing sigma of the kinetic velocity before its minima are read (5 frames at 60 fps).
BAS_SMOOTH_S = 5.0 / 60.0


def motion_beats(positions: np.ndarray, fps: float, smooth_s: float = BAS_SMOOTH_S) -> np.ndarray:
    """Motion beats, seconds from frame 0: local minima of the smoothed kinetic velocity.

    Parameters
    ----------
    positions : (F, J, 3) metres
    fps : frames per second
    smooth_s : Gaussian smoothing sigma of the velocity, seconds (0 = none)
    """
    v = kinetic_speed(positions, fps)
    if smooth_s > 0 and len(v) > 2:
        v = gaussian_filter1d(v, smooth_s * fps)
    return local_minima(v) / float(fps)


def beat_alignment(reference_beats, other_beats, sigma_s: float = BAS_SIGMA_S) -> float:
    """Mean over ``reference_beats`` of ``exp(-d^2 / (2 sigma^2))``, ``d`` to the nearest of ``other_beats``.

    With music beats as reference this is Bailando's BAS; with motion beats
    as reference, FACT's. Seconds in, score in [0, 1]; 0 when either is empty.
    """
    r = np.asarray(reference_beats, dtype=float).ravel()
    o = np.sort(np.asarray(other_beats, dtype=float).ravel())
    if r.size == 0 or o.size == 0:
        return 0.0
    i = np.clip(np.searchsorted(o, r), 1, max(o.size - 1, 1))
    d = np.minimum(np.abs(r - o[i - 1]), np.abs(r - o[np.minimum(i, o.size - 1)]))
    return float(np.exp(-0.5 * (d / sigma_s) ** 2).mean())


def on_clock(frames, fps: float, scale: float, offset: float) -> np.ndarray:
    """Music seconds of capture ``frames`` (any shape) under the clock
    ``music_seconds = offset + scale * frame / fps``."""
    return offset + scale * np.asarray(frames, float) / fps


def music_bounds_of(analysis) -> np.ndarray:
    """Music seconds ``(P, 2)`` of a take's segments on its own clock (:func:`on_clock`)."""
    sync = analysis.info.get("sync") or {}
    if not sync:
        raise DancekitError(f"take {analysis.name} has no music sync; evaluate takes danced to music")
    return on_clock(analysis.segment_frames, analysis.motion.fps, sync["scale"], sync["offset_s"])


def capture_on_clock(positions: np.ndarray, fps: float, beat_times, scale: float, offset: float,
                     span: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """A capture's music beats and motion beats over ``span`` (music seconds) under the clock
    ``music_seconds = offset + scale * frame / fps``.

    ``positions (F, J, 3)`` metres; ``beat_times (B,)`` music seconds. Returns ``music_beats
    (B',)`` inside the span, the positions ``(F', J, 3)`` whose music time is inside it, their
    motion beats ``(M,)`` in music seconds (:func:`motion_beats` mapped by the clock;
    ``beat_alignment(music_beats, motion_beats)`` is the capture's BAS) and the frame that
    ``F'`` starts at. No frame inside: ``F' = 0``, no motion beats, start frame 0.
    """
    music_beats = np.asarray(beat_times, float).ravel()
    music_beats = music_beats[(music_beats >= span[0] - 1e-6) & (music_beats <= span[1] + 1e-6)]
    c_frames = np.arange(len(positions))
    c_music_t = on_clock(c_frames, fps, scale, offset)
    inside = (c_music_t >= span[0]) & (c_music_t <= span[1])
    c_pos = positions[inside]
    if not inside.any():
        return music_beats, c_pos, np.zeros(0), 0
    first = int(c_frames[inside][0])
    c_beats = offset + scale * (motion_beats(c_pos, fps) + first / fps)  # on_clock, in seconds
    return music_beats, c_pos, c_beats, first


def capture_bas(positions: np.ndarray, fps: float, beat_times, scale: float, offset: float,
                segment_frames: np.ndarray) -> float:
    """The capture's BAS under a clock, over the span its segments ``(P, 2)`` (frames) cover on
    that clock: what ``dancekit eval`` reports for the capture when the clock is the take's."""
    seg = np.asarray(segment_frames, float)
    if seg.size == 0:
        return 0.0
    span = tuple(on_clock([seg[0, 0], seg[-1, 1]], fps, scale, offset))
    music_beats, _, c_beats, _ = capture_on_clock(positions, fps, beat_times, scale, offset, span)
    return beat_alignment(music_beats, c_beats)


def capture_on_music(analysis, bounds: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """:func:`capture_on_clock` for a take's analysis on its own clock (``info["sync"]``) over the
    span of its segments ``bounds (P, 2)`` (music seconds, :func:`music_bounds_of`); ``fps``: the
    capture's frame rate."""
    sync = analysis.info["sync"]
    return capture_on_clock(analysis.motion.positions, fps, analysis.beat_times, sync["scale"], sync["offset_s"],
                            (bounds[0, 0], bounds[-1, 1]))


def dance_beat_alignment(library, skeleton, segments: np.ndarray, bounds: np.ndarray, music_beats: np.ndarray,
                         fps: float, foot_lock: bool = True) -> tuple[float, object, np.ndarray | None, np.ndarray]:
    """BAS of the dance that plays library ``segments (n,)`` on music segments ``bounds (n, 2)``
    (music seconds), assembled as synth assembles it (:func:`dancekit.assemble.assemble`, feet
    pinned with ``foot_lock``), against ``music_beats (B,)`` seconds.

    Returns ``(bas, motion, contacts, beats)``: the score in [0, 1], the assembled
    :class:`dancekit.motion.Motion`, its foot contacts ``(F, 2)`` (None without labels) and its
    motion beats ``(M,)`` in music seconds.
    """
    from .assemble import assemble, assembled_contacts
    from .feet import lock_feet

    motion, _ = assemble(library, skeleton, segments, bounds, fps=fps)
    contacts = assembled_contacts(library, segments, bounds, fps, motion.n_frames)
    if foot_lock and contacts is not None:
        motion, _ = lock_feet(motion, contacts)
    beats = bounds[0, 0] + motion_beats(motion.positions, fps)
    return beat_alignment(music_beats, beats), motion, contacts, beats
