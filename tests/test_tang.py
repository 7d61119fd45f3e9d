"""Position-only capture onto the canonical rig: synthetic checks and all 36 Tang takes."""
import time

import numpy as np

from dancekit.retarget import motion_from_points
from dancekit.skeleton import CANONICAL_JOINTS, mirror_name
from dancekit_plugins.tang import TangImporter, label_points
from tests.datapaths import data_dir
from tests.test_motion import random_motion


def points_of(motion):
    P = motion.positions
    return {n: P[:, i] for i, n in enumerate(CANONICAL_JOINTS) if n != "Root"}


def test_retarget_reproduces_fk_positions():
    m = random_motion(F=60, amount=0.15)
    solved, report = motion_from_points(points_of(m), m.fps)
    assert report["mean_error_m"] < 2e-3
    assert report["p99_error_m"] < 1e-2
    assert not report["sides_swapped"]
    assert solved.skeleton.is_canonical
    # Bone lengths are recovered from the data, not the default rig.
    np.testing.assert_allclose(np.linalg.norm(solved.skeleton.offsets[2:], axis=1),
                               np.linalg.norm(m.skeleton.offsets[2:], axis=1), atol=5e-3)


def test_retarget_decides_sides_from_the_data():
    m = random_motion(F=30, amount=0.1)
    swapped = {mirror_name(k): v for k, v in points_of(m).items()}
    solved, report = motion_from_points(swapped, m.fps)
    assert report["sides_swapped"]
    i = solved.skeleton.index("LeftHand")
    # The solved LeftHand follows the original LeftHand, but for the floor removed under
    # each frame (a vertical shift shared by every joint of that frame).
    d = solved.positions[:, i] - m.positions[:, m.skeleton.index("LeftHand")]
    assert np.ptp(d[:, [0, 2]], axis=0).max() < 5e-3
    h = solved.positions[:, solved.skeleton.index("Head")] - m.positions[:, m.skeleton.index("Head")]
    assert np.abs(d[:, 1] - h[:, 1]).max() < 5e-3


def test_tang_labels_left_from_the_data():
    rng = np.random.default_rng(0)
    m = random_motion(F=20, amount=0.05)
    P = m.positions
    ix = {n: i for i, n in enumerate(CANONICAL_JOINTS)}
    pos = np.zeros((20, 23, 3))
    # Build a Tang-layout take whose "first" arm and leg are the body's RIGHT side.
    layout = {3: "RightUpperArm", 4: "RightLowerArm", 5: "RightHand", 12: "LeftUpperArm",
              13: "LeftLowerArm", 14: "LeftHand", 7: "RightUpperLeg", 8: "RightLowerLeg", 9: "RightFoot",
              11: "RightToes", 16: "LeftUpperLeg", 17: "LeftLowerLeg", 18: "LeftFoot", 20: "LeftToes",
              2: "Spine"}
    for k, n in layout.items():
        pos[:, k] = P[:, ix[n]]
    pos[:, 10] = P[:, ix["RightFoot"]] + [0, -0.02, -0.05]
    pos[:, 19] = P[:, ix["LeftFoot"]] + [0, -0.02, -0.05]
    pos[:, 0] = P[:, ix["Head"]] + [0.05, 0.05, 0]
    pos[:, 1] = P[:, ix["Head"]] + [-0.05, 0.05, 0]
    pos[:, 6] = P[:, ix["RightHand"]] + [-0.1, 0, 0]
    pos[:, 15] = P[:, ix["LeftHand"]] + [0.1, 0, 0]
    pos[:, 21] = P[:, ix["LeftHand"]] + [0.02, 0, 0.04]
    pos[:, 22] = P[:, ix["RightHand"]] + [-0.02, 0, 0.04]
    pos += rng.normal(scale=1e-4, size=pos.shape)
    points, aux, derived, decided = label_points(pos)
    assert decided["left_arm_points"] == [12, 13, 14, 15]
    assert decided["left_leg_points"] == [16, 17, 18]
    assert decided["toe_points"] == [20, 11]
    assert decided["head_left_point"] == 0


def test_all_tang_takes_import_with_small_error():
    root = data_dir("tang2018")
    takes = sorted(p for p in root.iterdir() if (p / "skeletons.json").exists())
    assert len(takes) == 36
    imp = TangImporter()
    t0 = time.perf_counter()
    reports = {}
    for p in takes:
        take = imp.read(p, with_audio=False)[0]
        assert take.motion.fps == 25.0 and take.motion.skeleton.is_canonical
        reports[p.name] = take.report["reconstruction"]
    elapsed = time.perf_counter() - t0
    means = np.array([r["mean_error_m"] for r in reports.values()])
    assert means.mean() < 0.02, means.mean()
    # What constant bone lengths cannot follow: each take's p99 error stays
    # within its own bone-length jitter (observed lengths vs their median).
    for name, r in reports.items():
        assert r["p99_error_m"] < 1.5 * r["bone_length_jitter_p99_m"] + 0.01, (name, r)
    print(f"36 takes in {elapsed:.1f} s; mean error {means.mean() * 100:.2f} cm; "
          f"max p99 {max(r['p99_error_m'] for r in reports.values()) * 100:.2f} cm")


def test_inspect_tang_take_json(capsys):
    import json

    from dancekit.cli import main

    take = data_dir("tang2018", "DANCE_W_1")
    assert main(["inspect", str(take), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["fps_nominal"] == 25.0 and d["frames"] == 1430
    assert 0 < d["reconstruction_error"]["mean_error_m"] < 0.05


def test_a_take_folder_reads_its_music_in_any_format_we_decode(tmp_path):
    """``audio.mp3`` is the layout's, but a studio's take folder may hold ``audio.wav``."""
    import shutil

    import pytest
    import soundfile as sf

    from dancekit.audio import load_audio
    from dancekit.errors import MotionFormatError

    src = data_dir("tang2018", "DANCE_W_20")
    take = tmp_path / "DANCE_W_99"
    take.mkdir()
    for f in ("skeletons.json", "config.json"):
        shutil.copy(src / f, take / f)
    with pytest.raises(MotionFormatError, match="no audio.mp3 .or audio.wav"):
        TangImporter().read(take)
    music = load_audio(src / "audio.mp3")
    sf.write(take / "audio.wav", music.samples, music.sample_rate)
    got = TangImporter().read(take)[0]
    assert got.audio is not None and got.genre == "waltz"
    assert abs(got.audio.duration - music.duration) < 0.01
    sf.write(take / "audio.flac", music.samples[: music.sample_rate * 10], music.sample_rate)
    with pytest.raises(MotionFormatError, match="more than one music file"):
        TangImporter().read(take)
    shutil.copy(src / "audio.mp3", take / "audio.mp3")  # the layout's own file wins
    assert TangImporter().read(take)[0].audio.path.name == "audio.mp3"
