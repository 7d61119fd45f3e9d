"""A scripted choreographer: dances the starter moves to a starter song.

The plan is made beat by beat. At each beat the section's kind decides the
odds of each move family (:data:`FAMILY_ODDS`: breakdown -> groove, chorus
-> power and travel, verse -> arms and groove, ...), a seeded generator draws
a family and then a move of it that fits before the section ends; moves of
four beats start only on a bar line, the same move is not drawn three times
running, on fast music (beats under :data:`HALF_TIME_BELOW_S`) a short move
is often danced half-time over twice its beats, and of a left/right (or forward/back) pair the one that ends nearer
the centre of the floor is taken. The move's energy is the section's energy
with a little jitter and an accent on bar lines.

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
from .moves import FAMILIES, MOVES, moves_in
from .music import TRAINING_PROGRESSIONS, Song, make_song, section_bars

#: Odds of each move family per section kind.
FAMILY_ODDS = {
    "intro": {"groove": 0.7, "arms": 0.3},
    "verse": {"groove": 0.35, "arms": 0.4, "travel": 0.25},
    "chorus": {"power": 0.45, "travel": 0.35, "arms": 0.2},
    "breakdown": {"groove": 0.85, "arms": 0.15},
    "outro": {"groove": 0.75, "arms": 0.25},
}
#: Moves that come in pairs; the choreographer takes the one ending nearer the centre.
PAIRS = {"step_forward": "step_back", "step_back": "step_forward"}
#: Layouts of the training songs' sections.
SONG_LAYOUTS = (
    ("intro", "verse", "chorus", "breakdown", "chorus", "outro"),
    ("intro", "chorus", "verse", "breakdown", "chorus"),
    ("intro", "verse", "breakdown", "chorus", "outro"),
)
FPS = 30.0
#: Beats shorter than this (faster than ~136 BPM) invite half-time moves.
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


def plan_dance(beat_times: np.ndarray, section_spans: list, seed: int) -> list[Step]:
    """Which move on which beats.

    Parameters
    ----------
    beat_times : (B,) seconds, increasing; the dance runs from the first to the last
    section_spans : list of (name, start_s, end_s, energy)
    seed : int

    Returns
    -------
    list of Step, consecutive, covering beats 0 .. B-1
    """
    beat_times = np.asarray(beat_times, dtype=float)
    if len(beat_times) < 2 or np.any(np.diff(beat_times) <= 0):
        raise ArgumentError("beat times must be at least two increasing values")
    rng = np.random.default_rng(seed)
    beat_s = float(np.median(np.diff(beat_times)))
    mids = beat_times[:-1] + 1e-6
    sec_idx = np.zeros(len(mids), dtype=int)
    for i, (_, a, b, _) in enumerate(section_spans):
        sec_idx[(mids >= a - 1e-6) & (mids < b - 1e-6)] = i
    last = len(beat_times) - 1
    plan: list[Step] = []
    pos, heading = np.zeros(2), 0.0
    b = 0
    while b < last:
        kind, _, _, sec_energy = section_spans[sec_idx[b]]
        sec_end = b
        while sec_end < last and sec_idx[sec_end] == sec_idx[b]:
            sec_end += 1
        room = sec_end - b
        odds = FAMILY_ODDS.get(kind, {"groove": 1.0})
        fams = [f for f in FAMILIES if f in odds]
        p = np.array([odds[f] for f in fams])
        energy = float(np.clip(sec_energy + rng.normal(0.0, 0.07) + (0.05 if b % 4 == 0 else 0.0), 0.0, 1.0))
        name = None
        for _ in range(8):
            fam = fams[int(rng.choice(len(fams), p=p / p.sum()))]
            options = [n for n in moves_in(fam) if MOVES[n].beats <= room
                       and (MOVES[n].beats < 4 or b % 4 == 0)
                       and not (len(plan) >= 2 and plan[-1].move == plan[-2].move == n)]
            if options:
                name = options[int(rng.integers(len(options)))]
                break
        if name is None:  # nothing of the drawn families fits: one-beat groove
            name = "bounce"
        twin = _twin(name)
        if twin is not None and MOVES[twin].beats == MOVES[name].beats:
            ends = [_end_placement(n, energy, pos, heading) for n in (name, twin)]
            near = [float(np.linalg.norm(e[0])) for e in ends]
            if near[1] < near[0] - 1e-9 and rng.random() < 0.85:
                name = twin
        n = MOVES[name].beats
        # fast music: often dance a short move half-time, over twice its beats
        if beat_s < HALF_TIME_BELOW_S and n <= 2 and 2 * n <= room and rng.random() < 0.6:
            n *= 2
        plan.append(Step(name, b, n, energy, float(beat_times[b]), float(beat_times[b + n]), kind))
        pos, heading = _end_placement(name, energy, pos, heading)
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


def choreograph(song: Song, seed: int, fps: float = FPS) -> tuple[Motion, list[Step]]:
    """Dance the starter moves to ``song``; returns the Motion and its plan."""
    plan = plan_dance(song.beat_times, song.section_spans, seed)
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
        motion, plan = choreograph(song, song_seed)
        name = f"starter_{i + 1:02d}_{int(tempo)}bpm"
        motion = motion.replace(source=dict(motion.source, take=name, seed=song_seed))
        report = {
            "tempo_bpm": float(tempo),
            "beat_times": song.beat_times.tolist(),
            "downbeats": song.downbeats.tolist(),
            "sections": [list(s) for s in song.section_spans],
            "moves": [(s.move, s.start_beat, s.beats, round(s.energy, 3)) for s in plan],
        }
        takes.append(Take(name, motion, Audio(song.samples, sample_rate, path=None), genre="starter",
                          time_offset=0.0, time_scale=1.0, report=report))
    return takes


def beat_families(report: dict) -> dict:
    """The scripted answer of a starter take, per beat.

    ``report`` is a starter take's report (:func:`starter_takes`). Returns
    ``beat_times (B,)`` seconds, ``family (B,)`` the move family danced from
    each beat (``""`` after the last step) and ``section (B,)`` the section
    kind each beat lies in.
    """
    bt = np.asarray(report["beat_times"], dtype=float)
    family = np.full(len(bt), "", dtype=object)
    for name, start, beats, _ in report["moves"]:
        family[int(start):int(start) + int(beats)] = MOVES[name].family
    section = np.full(len(bt), "", dtype=object)
    for kind, t0, t1, *_ in report["sections"]:
        section[(bt >= float(t0) - 1e-6) & (bt < float(t1) - 1e-6)] = kind
    return {"beat_times": bt, "family": family, "section": section}
