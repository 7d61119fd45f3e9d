"""The starter material: move library, synthesised music, choreographer."""
import os

import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".cache", "numba"))

from dancekit import rotations as rot  # noqa: E402
from dancekit.motion import Motion  # noqa: E402
from dancekit.skeleton import canonical_skeleton  # noqa: E402
from dancekit.starter import FAMILIES, MOVES, demo_song, make_song, moves_in, starter_takes  # noqa: E402
from dancekit.starter.choreographer import choreograph, starter_tempos  # noqa: E402
from dancekit.starter.moves import base_pose, hermite  # noqa: E402
from dancekit.starter.music import DEMO_PROGRESSION, DEMO_TEMPO_BPM, TRAINING_PROGRESSIONS  # noqa: E402

SK = canonical_skeleton()
J = {n: i for i, n in enumerate(SK.names)}
ANKLE_REST_Y = SK.rest_positions()[J["LeftFoot"], 1]


def motion_of(move, energy, beat_seconds=0.5, fps=60.0):
    q, root, yaw = move(energy=energy, fps=fps, beat_seconds=beat_seconds)
    return Motion(SK, fps, q, root), yaw


def mean_joint_speed(motion):
    p = motion.positions
    return float(np.mean(np.linalg.norm(np.diff(p, axis=0), axis=-1)) * motion.fps)


# -- moves -----------------------------------------------------------------

def test_library_has_twenty_moves_in_every_family():
    assert len(MOVES) >= 20
    assert {m.family for m in MOVES.values()} == set(FAMILIES)
    for fam in FAMILIES:
        assert len(moves_in(fam)) >= 3, fam
    assert all(1 <= m.beats <= 4 for m in MOVES.values())


def test_hermite_matches_scipy_with_catmull_rom_tangents():
    t = np.array([0.0, 0.4, 1.0, 1.7, 2.0])
    v = np.array([[0.0], [1.0], [-0.5], [0.3], [0.0]])
    m = np.zeros_like(v)
    m[1:-1] = (v[2:] - v[:-2]) / (t[2:] - t[:-2])[:, None]
    u = np.linspace(0, 2, 101)
    ref = CubicHermiteSpline(t, v[:, 0], m[:, 0])(u)
    np.testing.assert_allclose(hermite(t, v, u)[:, 0], ref, atol=1e-12)
    np.testing.assert_allclose(hermite(t, v, t)[:, 0], v[:, 0], atol=1e-12)  # passes through keys
    # a hold (equal neighbouring keys) stays exactly flat: no overshoot past a landing
    t2, v2 = np.array([0.0, 0.5, 1.0, 2.0]), np.array([[0.0], [0.2], [0.3], [0.3]])
    u2 = np.linspace(1.0, 2.0, 21)
    np.testing.assert_allclose(hermite(t2, v2, u2)[:, 0], 0.3, atol=1e-12)
    assert np.all(np.diff(hermite(t2, v2, np.linspace(0, 1, 41))[:, 0]) >= -1e-12)


@pytest.mark.parametrize("name", sorted(MOVES))
def test_move_is_valid_and_energy_raises_speed(name):
    move = MOVES[name]
    speeds = []
    for e in (0.2, 1.0):
        q, root, yaw = move(energy=e, fps=30, beat_seconds=0.5)
        assert q.shape == (int(move.beats * 15) + 1, len(SK.names), 4)
        assert np.all(np.isfinite(q)) and np.all(np.isfinite(root)) and np.all(np.isfinite(yaw))
        np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-9)
        # starts and ends in the base pose (so moves chain); the end turned by the move's turn
        base = base_pose()
        for f in (0, -1):
            ang = rot.angle(rot.multiply(rot.conjugate(base[1:]), q[f, 1:]))
            assert np.rad2deg(ang).max() < 0.5, (name, f)
        assert yaw[0] == pytest.approx(0.0, abs=1e-9)
        assert np.rad2deg(yaw[-1]) == pytest.approx(move.turn_deg, abs=1e-6)
        speeds.append(mean_joint_speed(Motion(SK, 30, q, root)))
    assert speeds[1] > 1.1 * speeds[0], (name, speeds)


def test_moves_differ_from_each_other():
    pos = {}
    for name, m in MOVES.items():
        motion, _ = motion_of(m, 0.6, fps=30)
        p = motion.positions
        pos[name] = (p - p[:, :1]).reshape(len(p), -1)
    names = sorted(pos)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if len(pos[a]) == len(pos[b]):
                assert np.abs(pos[a] - pos[b]).max() > 0.05, (a, b)


def test_base_pose_arms_hang_well_below_horizontal():
    p = Motion(SK, 30, base_pose()[None], np.array([[0.0, -0.02, 0.0]])).positions[0]
    for side in ("Left", "Right"):
        arm = p[J[side + "Hand"]] - p[J[side + "UpperArm"]]
        below = np.rad2deg(np.arcsin(-arm[1] / np.linalg.norm(arm)))
        assert 60.0 < below < 85.0, (side, below)
    # and feet flat on the floor at the stance
    assert p[J["LeftToes"], 1] == pytest.approx(0.0, abs=0.005)
    assert p[J["LeftFoot"], 0] == pytest.approx(-p[J["RightFoot"], 0], abs=1e-9)


def test_bounce_bends_knees_with_both_feet_planted():
    motion, _ = motion_of(MOVES["bounce"], 1.0)
    p = motion.positions
    assert p[:, J["Hips"], 1].max() - p[:, J["Hips"], 1].min() > 0.05  # hips really go down
    knee = np.rad2deg(rot.angle(motion.rotations[:, J["LeftLowerLeg"]])).max()
    assert knee > 25.0
    for side in ("Left", "Right"):
        ankle = p[:, J[side + "Foot"]]
        assert np.abs(ankle[:, 1] - ANKLE_REST_Y).max() < 0.03
        assert np.abs(p[:, J[side + "Toes"], 1]).max() < 0.03
        assert np.linalg.norm(ankle[:, [0, 2]] - ankle[0, [0, 2]], axis=1).max() < 0.01  # no sliding


@pytest.mark.parametrize("energy", [0.2, 1.0])
def test_side_step_keeps_the_support_foot_planted(energy):
    motion, _ = motion_of(MOVES["side_step_L"], energy)
    p = motion.positions
    u = motion.times / 0.5  # beats
    lf, rf = p[:, J["LeftFoot"]], p[:, J["RightFoot"]]
    # beat 0-1: the right foot carries the weight; beat 1-2 (after landing): the left
    for foot, span in ((rf, u <= 1.0), (lf, u >= 1.0)):
        assert np.abs(foot[span, 1] - ANKLE_REST_Y).max() < 0.03
        assert np.linalg.norm(foot[span][:, [0, 2]] - foot[span][0, [0, 2]], axis=1).max() < 0.01
    assert np.minimum(lf[:, 1], rf[:, 1]).max() - ANKLE_REST_Y < 0.03  # always one foot down
    assert lf[:, 1].max() - ANKLE_REST_Y > 0.04  # the stepping foot does lift
    assert p[-1, J["Root"], 0] - p[0, J["Root"], 0] > 0.2  # travels to the character's left (+x)


def test_right_moves_are_mirrors_of_left_moves():
    for name in ("side_step_L", "kick_L", "arm_wave_L", "quarter_turn_L"):
        left, _ = motion_of(MOVES[name], 0.7, fps=30)
        right, _ = motion_of(MOVES[name[:-2] + "_R"], 0.7, fps=30)
        np.testing.assert_allclose(left.mirrored().positions, right.positions, atol=1e-6)


def test_turns_change_heading_and_keep_feet_apart():
    motion, yaw = motion_of(MOVES["half_turn_L"], 0.8)
    assert np.rad2deg(rot.yaw_of(motion.global_rotations[-1, J["Hips"]])) == pytest.approx(180.0, abs=0.5)
    p = motion.positions
    gap = np.linalg.norm(p[:, J["LeftFoot"], [0, 2]] - p[:, J["RightFoot"], [0, 2]], axis=1)
    assert gap.min() > 0.1
    assert (np.minimum(p[:, J["LeftFoot"], 1], p[:, J["RightFoot"], 1]) - ANKLE_REST_Y).max() < 0.03


def test_clap_hands_meet_at_every_energy():
    for e in (0.0, 1.0):
        q, root, _ = MOVES["clap"].pose(np.array([0.5]), e)
        p = Motion(SK, 30, q, root).positions[0]
        assert np.linalg.norm(p[J["LeftHand"]] - p[J["RightHand"]]) < 0.1
        assert p[J["LeftHand"], 2] > 0.2  # in front of the body


# -- music -----------------------------------------------------------------

def small_song(tempo=120.0, seed=3, sections=("intro", "verse", "chorus", "breakdown"), bars=2):
    return make_song(tempo, list(sections), seed, bars_per_section=bars)


def test_song_is_deterministic_for_a_seed():
    a, b, c = small_song(seed=3), small_song(seed=3), small_song(seed=4)
    np.testing.assert_array_equal(a.samples, b.samples)
    np.testing.assert_array_equal(a.beat_times, b.beat_times)
    assert not np.array_equal(a.samples, c.samples)
    assert a.samples.dtype == np.float32 and np.abs(a.samples).max() <= 1.0


def test_song_grid_and_sections():
    s = small_song(tempo=100.0, bars=2)
    np.testing.assert_allclose(np.diff(s.beat_times), 0.6)
    assert len(s.beat_times) == 4 * 4 * 2 + 1  # every beat plus the final hit
    np.testing.assert_array_equal(s.downbeats, np.arange(0, len(s.beat_times), 4))
    ends = [sp[2] for sp in s.section_spans]
    starts = [sp[1] for sp in s.section_spans]
    assert starts[0] == 0.0 and np.allclose(starts[1:], ends[:-1]) and ends[-1] == pytest.approx(s.beat_times[-1])
    # the chorus is louder than the breakdown
    sr = 22050

    def rms(span):
        x = s.samples[int(span[1] * sr): int(span[2] * sr)]
        return float(np.sqrt(np.mean(x.astype(float) ** 2)))
    names = [sp[0] for sp in s.section_spans]
    assert rms(s.section_spans[names.index("chorus")]) > 1.3 * rms(s.section_spans[names.index("breakdown")])


@pytest.mark.parametrize("tempo", [84.0, 150.0])
def test_beat_tracker_finds_the_song_tempo_and_beats(tempo):
    from dancekit.beat import track_beats

    s = make_song(tempo, ["intro", "verse", "chorus", "breakdown", "chorus"], 11, bars_per_section=2)
    beats = track_beats(s.samples, 22050)
    ratios = beats.tempo_bpm / tempo * np.array([1.0, 2.0, 0.5])
    assert np.min(np.abs(ratios - 1.0)) < 0.04, beats.tempo_bpm
    err = np.abs(s.beat_times[:, None] - beats.times[None, :]).min(axis=1)
    if abs(ratios[0] - 1.0) >= 0.04:  # octave: compare on the coarser grid
        err = np.abs(beats.times[:, None] - s.beat_times[None, :]).min(axis=1)
    assert np.mean(err < 0.05) >= 0.8


def test_demo_song_is_new_music_of_about_thirty_seconds():
    s = demo_song(30.0)
    assert abs(len(s.samples) / 22050 - 30.0) < 2.5
    assert DEMO_TEMPO_BPM not in starter_tempos(6)
    assert DEMO_PROGRESSION not in TRAINING_PROGRESSIONS
    np.testing.assert_allclose(np.diff(s.beat_times), 60.0 / DEMO_TEMPO_BPM)
    np.testing.assert_array_equal(demo_song(30.0).samples, s.samples)


# -- choreographer -----------------------------------------------------------

def test_moves_change_exactly_on_beats_and_chain():
    song = make_song(132.0, ["intro", "verse", "chorus", "breakdown"], 5, bars_per_section=3)
    motion, plan = choreograph(song)
    starts = np.array([s.start_s for s in plan])
    ends = np.array([s.end_s for s in plan])
    np.testing.assert_array_equal(starts, song.beat_times[[s.start_beat for s in plan]])
    np.testing.assert_array_equal(ends, song.beat_times[[s.start_beat + s.beats for s in plan]])
    np.testing.assert_array_equal(starts[1:], ends[:-1])
    assert starts[0] == 0.0 and ends[-1] == song.beat_times[-1]
    assert len({s.move for s in plan}) >= 8
    # at each boundary the body is in the base pose (the move ends there)
    at = motion.sample(ends[:-1])
    ang = rot.angle(rot.multiply(rot.conjugate(base_pose()[None, 1:]), at.rotations[:, 1:]))
    assert np.rad2deg(ang).max() < 4.0
    # chained: no jump anywhere, the Root only yaws, feet on the floor except in jumps
    p = motion.positions
    assert np.linalg.norm(np.diff(p, axis=0), axis=-1).max() * motion.fps < 15.0
    np.testing.assert_allclose(motion.rotations[:, 0, [0, 2]], 0.0, atol=1e-9)
    low = np.minimum(p[:, J["LeftFoot"], 1], p[:, J["RightFoot"], 1]) - ANKLE_REST_Y
    jumping = np.zeros(motion.n_frames, bool)
    for s in plan:
        if s.move == "jump":
            jumping |= (motion.times >= s.start_s) & (motion.times <= s.end_s)
    assert low[~jumping].max() < 0.03


def test_section_decides_the_family():
    song = make_song(110.0, ["breakdown", "chorus"], 2, bars_per_section=8)
    _, plan = choreograph(song)
    fam = {k: [MOVES[s.move].family for s in plan if s.section == k] for k in ("breakdown", "chorus")}
    assert set(fam["breakdown"]) == {"groove"}
    assert set(fam["chorus"]) <= {"power", "travel"} and len(set(fam["chorus"])) == 2
    e = {k: np.mean([s.energy for s in plan if s.section == k]) for k in fam}
    assert e["chorus"] > e["breakdown"] + 0.4


def test_the_bar_cue_decides_the_move():
    """Each bar's move is the one CUE_MOVES names for its section and cue: the same
    (section, cue) is danced the same way in every song, different cues differently."""
    from dancekit.starter.choreographer import CUE_MOVES
    from dancekit.starter.music import N_CUES

    assert all(len(names) == N_CUES and set(names) <= set(MOVES) for names in CUE_MOVES.values())
    seen = {}
    for seed, tempo in ((2, 100.0), (7, 124.0)):
        song = make_song(tempo, ["verse", "chorus", "breakdown"], seed, bars_per_section=6)
        assert song.bar_cues.shape == (18,) and set(song.bar_cues) <= set(range(N_CUES))
        assert np.all(np.diff(song.bar_cues) != 0)  # no cue twice running
        _, plan = choreograph(song)
        for st in plan:
            bar = st.start_beat // 4
            kind, cue = ["verse", "chorus", "breakdown"][bar // 6], int(song.bar_cues[bar])
            base = CUE_MOVES[kind][cue]
            assert st.move in (base, base.replace("_L", "_R"), "step_back" if base == "step_forward" else base)
            seen.setdefault((kind, cue), set()).add(st.move)
    assert len({m for ms in seen.values() for m in ms}) >= 10
    # the cue is in the music: under the music features, bars of one cue sound more alike
    # than bars of different cues, within a section and across songs
    from dancekit.feature.music import music_features

    vec, cue = [], []
    for seed in (4, 9):
        song = make_song(120.0, ["verse"], seed, bars_per_section=12)
        bt = song.beat_times
        f = music_features(song.samples, 22050, np.c_[bt[:-1], bt[1:]][:, None, :]).reshape(12, 4, -1).mean(1)
        vec.append((f - f.mean(0)) / np.maximum(f.std(0), 1e-9))
        cue.append(song.bar_cues)
    vec, cue = np.concatenate(vec), np.concatenate(cue)
    d = np.linalg.norm(vec[:, None] - vec[None], axis=-1)
    same = (cue[:, None] == cue[None]) & ~np.eye(len(cue), dtype=bool)
    assert d[same].mean() < 0.7 * d[cue[:, None] != cue[None]].mean()


def test_starter_takes_are_deterministic_takes():
    a = starter_takes(n_songs=2, seconds=12, seed=0)
    b = starter_takes(n_songs=2, seconds=12, seed=0)
    c = starter_takes(n_songs=2, seconds=12, seed=1)
    assert [t.name for t in a] == [t.name for t in b]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.motion.rotations, y.motion.rotations)
        np.testing.assert_array_equal(x.motion.root_translation, y.motion.root_translation)
        np.testing.assert_array_equal(x.audio.samples, y.audio.samples)
    assert not np.array_equal(a[0].audio.samples, c[0].audio.samples)
    assert [t.report["tempo_bpm"] for t in a] == [80.0, 160.0]
    for t in a:
        assert t.genre == "starter" and t.time_offset == 0.0 and t.time_scale == 1.0
        assert t.motion.fps == 30.0 and t.motion.skeleton.is_canonical
        assert t.audio.sample_rate == 22050 and t.audio.path is None
        assert abs(t.motion.duration - t.report["beat_times"][-1]) < 0.05
        assert t.audio.duration > t.motion.duration
