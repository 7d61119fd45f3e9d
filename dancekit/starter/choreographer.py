"""A scripted choreographer: dances the starter moves to a starter song.

The music decides the dance. Every bar of a starter song carries a cue
(:data:`dancekit.starter.music.N_CUES` of them: a lead voice's register and
rhythm), and the bar's move is the one :data:`CUE_MOVES` names for the
section kind and the cue: breakdown -> grooves, chorus -> power and travel,
verse -> arms, grooves and travel, intro and outro -> grooves and arms
(:data:`FAMILY_ODDS` is the share of the cues that name each family). The
move fills the bar: a four-beat move once, a two-beat move twice (left then
right of a left/right pair, forward then back), a one-beat move four times
(on fast music, beats under :data:`HALF_TIME_BELOW_S`, half-time: twice over
two beats each). Of a four-beat left/right pair the one that ends nearer the
centre of the floor is taken (the only choice the music does not make). The
move's energy is the section's energy with an accent on the bar line.
Nothing is drawn at random: the same song is always danced the same way.

Each move is then performed on its own beats: its beat position at time t is
the linear interpolation of t over the true beat times of its span, so a move
of n beats starts and ends exactly on beats whatever the tempo. Consecutive
moves are chained: each one is placed in the frame (floor position and
heading) where the previous one ended.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import rotations as rot
from ..audio import Audio
from ..errors import ArgumentError
from ..motion import Motion
from ..skeleton import canonical_skeleton
from ..take import Take
from .moves import FAMILIES, MOVES
from .music import N_CUES, TRAINING_PROGRESSIONS, Song, make_song, section_bars

#: The move of a bar, by section kind and bar cue (index 0 .. N_CUES - 1). A move of a
#: left/right pair is named by its left one.
CUE_MOVES = {
    "intro": ("bounce", "arm_wave_L", "sway", "clap", "nod_groove", "point_up_L"),
    "verse": ("arm_roll", "march", "side_step_L", "clap_high", "step_touch_L", "quarter_turn_L"),
    "chorus": ("jump", "grapevine_L", "kick_L", "step_forward", "shimmy", "half_turn_L"),
    "breakdown": ("sway", "hip_roll", "bounce", "march", "nod_groove", "step_touch_L"),
    "outro": ("bounce", "arm_wave_L", "sway", "clap", "nod_groove", "point_up_L"),
}
#: Share of the cues that name each move family, per section kind.
FAMILY_ODDS = {kind: {f: sum(MOVES[n].family == f for n in names) / N_CUES for f in FAMILIES
                      if any(MOVES[n].family == f for n in names)}
               for kind, names in CUE_MOVES.items()}
#: Moves that come in pairs: danced one then the other within a bar.
PAIRS = {"step_forward": "step_back", "step_back": "step_forward"}
#: Layouts of the training songs' sections.
SONG_LAYOUTS = (
    ("intro", "verse", "chorus", "breakdown", "chorus", "outro"),
    ("intro", "chorus", "verse", "breakdown", "chorus"),
    ("intro", "verse", "breakdown", "chorus", "outro"),
)
FPS = 30.0
#: Beats shorter than this (faster than ~136 BPM) dance one-beat moves half-time.
HALF_TIME_BELOW_S = 0.44


@dataclass(frozen=True)
class Step:
    """One move of a plan: ``move`` from beat ``start_beat`` for ``beats``
    beats (seconds ``start_s`` to ``end_s``) at ``energy``."""

    move: str
    start_beat: int
    beats: int
    energy: float
    start_s: float
    end_s: float
    section: str


def _twin(name: str) -> str | None:
    if name.endswith("_L"):
        return name[:-2] + "_R"
    if name.endswith("_R"):
        return name[:-2] + "_L"
    return PAIRS.get(name)


def _end_placement(name: str, energy: float, pos: np.ndarray, heading: float):
    """Floor position (x, z) and heading (radians) after ``name`` starting at ``pos``, ``heading``."""
    dx, dz, turn = MOVES[name].end_delta(energy)
    c, s = np.cos(heading), np.sin(heading)
    return pos + np.array([c * dx + s * dz, -s * dx + c * dz]), heading + turn


def bar_moves(name: str, beat_s: float) -> list[tuple[str, int]]:
    """The (move, beats) steps that dance the cue's move ``name`` over one 4-beat bar of beats ``beat_s`` seconds."""
    n = MOVES[name].beats
    if n == 1 and beat_s < HALF_TIME_BELOW_S:
        n = 2  # fast music: a one-beat move half-time
    twin = _twin(name)
    names = [name if i % 2 == 0 or twin is None else twin for i in range(4 // n)]
    return [(m, n) for m in names]


def plan_dance(beat_times: np.ndarray, section_spans: list, bar_cues) -> list[Step]:
    """Which move on which beats: each bar the move its section kind and cue name (:data:`CUE_MOVES`).

    Parameters
    ----------
    beat_times : (B,) seconds, increasing; 4/4 from beat 0, B - 1 a multiple of 4
    section_spans : list of (name, start_s, end_s, energy), whole bars
    bar_cues : ((B - 1) / 4,) int in [0, N_CUES)

    Returns
    -------
    list of Step, consecutive, covering beats 0 .. B-1
    """
    beat_times = np.asarray(beat_times, dtype=float)
    if len(beat_times) < 5 or np.any(np.diff(beat_times) <= 0) or (len(beat_times) - 1) % 4:
        raise ArgumentError("beat times must be increasing and cover whole 4-beat bars (4 k + 1 values)")
    cues = np.asarray(bar_cues, dtype=int)
    n_bars = (len(beat_times) - 1) // 4
    if cues.shape != (n_bars,) or cues.min() < 0 or cues.max() >= N_CUES:
        raise ArgumentError(f"need one cue in 0..{N_CUES - 1} per bar ({n_bars}), got {cues.shape}")
    beat_s = float(np.median(np.diff(beat_times)))
    plan: list[Step] = []
    pos, heading = np.zeros(2), 0.0
    for bar in range(n_bars):
        b = 4 * bar
        mid = 0.5 * (beat_times[b] + beat_times[b + 1])
        span = next((sp for sp in section_spans if sp[1] - 1e-6 <= mid < sp[2]), section_spans[-1])
        kind, sec_energy = span[0], span[3]
        on_bar_line = float(np.clip(sec_energy + 0.05, 0.0, 1.0))  # the accent; later steps sec_energy
        name = CUE_MOVES.get(kind, CUE_MOVES["breakdown"])[cues[bar]]
        twin = _twin(name)
        if MOVES[name].beats == 4 and twin is not None:  # the one that ends nearer the centre
            near = [float(np.linalg.norm(_end_placement(n, on_bar_line, pos, heading)[0])) for n in (name, twin)]
            name = twin if near[1] < near[0] - 1e-9 else name
        for m, n in bar_moves(name, beat_s):
            energy = on_bar_line if b == 4 * bar else float(np.clip(sec_energy, 0.0, 1.0))
            plan.append(Step(m, b, n, energy, float(beat_times[b]), float(beat_times[b + n]), kind))
            pos, heading = _end_placement(m, energy, pos, heading)
            b += n
    return plan


def perform(plan: list[Step], beat_times: np.ndarray, fps: float = FPS) -> Motion:
    """Perform a plan on the canonical rig.

    Parameters
    ----------
    plan : list of Step, consecutive
    beat_times : (B,) seconds
    fps : float

    Returns
    -------
    Motion, frames 0 .. floor(last step end x fps), Root carrying the floor
    position under the hips (y = hips height minus rest height) and heading
    """
    beat_times = np.asarray(beat_times, dtype=float)
    sk = canonical_skeleton()
    end = plan[-1].end_s
    t = np.arange(int(np.floor(end * fps + 1e-9)) + 1) / fps
    F = len(t)
    q = np.empty((F, sk.n_joints, 4))
    root = np.empty((F, 3))
    pos, heading = np.zeros(2), 0.0
    for i, st in enumerate(plan):
        sel = (t >= st.start_s) & ((t < st.end_s) | (i == len(plan) - 1))
        m = MOVES[st.move]
        span = beat_times[st.start_beat: st.start_beat + st.beats + 1]
        u = np.interp(t[sel], span, np.arange(st.beats + 1, dtype=float)) * (m.beats / st.beats)
        qi, ri, _ = m.pose(u, st.energy)
        c, s = np.cos(heading), np.sin(heading)
        root[sel, 0] = pos[0] + c * ri[:, 0] + s * ri[:, 2]
        root[sel, 2] = pos[1] - s * ri[:, 0] + c * ri[:, 2]
        root[sel, 1] = ri[:, 1]
        qi[:, 0] = rot.multiply(rot.about_y(np.full(len(u), heading)), qi[:, 0])
        q[sel] = qi
        pos, heading = _end_placement(st.move, st.energy, pos, heading)
    q = rot.make_continuous(q, axis=0)
    return Motion(sk, fps, q, root, {"generator": "dancekit.starter", "moves": len(plan)})


def choreograph(song: Song, fps: float = FPS) -> tuple[Motion, list[Step]]:
    """Dance the starter moves to ``song`` (its sections and bar cues); returns the Motion and its plan."""
    plan = plan_dance(song.beat_times, song.section_spans, song.bar_cues)
    return perform(plan, song.beat_times, fps), plan


def starter_tempos(n_songs: int) -> np.ndarray:
    """(n_songs,) BPM spread evenly over 80-160."""
    return np.round(np.linspace(80.0, 160.0, n_songs)) if n_songs > 1 else np.array([120.0])


def starter_takes(n_songs: int = 6, seconds: float = 45.0, seed: int = 0,
                  sample_rate: int = 22050) -> list[Take]:
    """The starter training corpus: songs danced by the scripted choreographer.

    Parameters
    ----------
    n_songs : int, songs at tempos spread over 80-160 BPM
    seconds : float, about how long each song lasts
    seed : int
    sample_rate : int, Hz

    Returns
    -------
    list of Take, genre ``"starter"``, motion at 30 fps on the canonical rig,
    music and motion on one clock (offset 0, scale 1); ``report`` holds the
    true ``tempo_bpm``, ``beat_times``, ``downbeats``, ``sections`` and the
    ``moves`` plan.
    """
    if n_songs < 1 or seconds < 8:
        raise ArgumentError(f"need n_songs >= 1 and seconds >= 8, got {n_songs} and {seconds}")
    takes = []
    for i, tempo in enumerate(starter_tempos(n_songs)):
        layout = list(SONG_LAYOUTS[(i + seed) % len(SONG_LAYOUTS)])
        song_seed = 1000 * seed + i
        song = make_song(float(tempo), layout, song_seed, sample_rate, section_bars(seconds, tempo, layout),
                         progression=TRAINING_PROGRESSIONS[(i + seed) % len(TRAINING_PROGRESSIONS)])
        motion, plan = choreograph(song)
        name = f"starter_{i + 1:02d}_{int(tempo)}bpm"
        motion = motion.replace(source=dict(motion.source, take=name, seed=song_seed))
        report = {
            "tempo_bpm": float(tempo),
            "beat_times": song.beat_times.tolist(),
            "downbeats": song.downbeats.tolist(),
            "sections": [list(s) for s in song.section_spans],
            "bar_cues": song.bar_cues.tolist(),
            "moves": [(s.move, s.start_beat, s.beats, round(s.energy, 3)) for s in plan],
        }
        takes.append(Take(name, motion, Audio(song.samples, sample_rate, path=None), genre="starter",
                          time_offset=0.0, time_scale=1.0, report=report))
    return takes


def beat_families(report: dict) -> dict:
    """The scripted answer of a starter take, per beat.

    ``report`` is a starter take's report (:func:`starter_takes`). Returns
    ``beat_times (B,)`` seconds, ``family (B,)`` the move family danced from
    each beat (``""`` after the last step), ``section (B,)`` the section
    kind each beat lies in and ``cue (B,)`` int the cue of its bar (-1 for
    the final hit).
    """
    bt = np.asarray(report["beat_times"], dtype=float)
    family = np.full(len(bt), "", dtype=object)
    for name, start, beats, _ in report["moves"]:
        family[int(start):int(start) + int(beats)] = MOVES[name].family
    section = np.full(len(bt), "", dtype=object)
    for kind, t0, t1, *_ in report["sections"]:
        section[(bt >= float(t0) - 1e-6) & (bt < float(t1) - 1e-6)] = kind
    cue = np.full(len(bt), -1, dtype=int)
    bars = np.asarray(report["bar_cues"], dtype=int)
    cue[:4 * len(bars)] = np.repeat(bars, 4)[:len(bt)]
    return {"beat_times": bt, "family": family, "section": section, "cue": cue}
