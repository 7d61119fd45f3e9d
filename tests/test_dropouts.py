"""Capture faults in point tracks: found, short ones filled, long ones named."""
import numpy as np
import pytest

from dancekit.dropouts import bad_points, repair_points
from dancekit.errors import MotionFormatError


def _walk(F=60, fps=30.0):
    """Three points moving on straight lines: a 'body' whose true values between frames are linear."""
    t = np.arange(F)[:, None] / fps
    base = np.array([[0.0, 1.0, 0.0], [0.0, 1.5, 0.0], [0.3, 1.0, 0.0]])
    return base[None] + t[..., None] * np.array([0.5, 0.0, 0.2])


def test_faults_are_found_and_short_ones_filled_exactly():
    pos = _walk()
    broken = pos.copy()
    broken[10] = 0.0                      # dropout: the whole frame zero
    broken[20, 2] = np.nan                # a lost point
    broken[30, 1] = [1e300, 0.0, 0.0]     # an absurd value
    broken[40, 2] += [0.0, 0.0, 0.8]      # a point jumped: its bone from point 0 stretched
    bad = bad_points(broken, bones=[(0, 1), (0, 2)])
    assert set(zip(*np.nonzero(bad))) == {(10, 0), (10, 1), (10, 2), (20, 2), (30, 1), (40, 2)}
    fixed, rep = repair_points(broken, bad, 30.0)
    np.testing.assert_allclose(fixed, pos, atol=1e-12)  # linear motion is restored exactly
    assert rep["frames"] == 4 and rep["points"] == 6 and rep["spans"] == [[10, 10], [20, 20], [30, 30], [40, 40]]
    assert not bad_points(pos, bones=[(0, 1), (0, 2)]).any()  # clean capture: nothing found


def test_long_or_total_faults_are_errors_naming_the_point():
    pos = _walk(F=90)
    pos[30:50, 2] = np.nan  # 20 frames at 30 fps: 0.67 s
    bad = bad_points(pos)
    with pytest.raises(MotionFormatError, match="wrist .* frames 30-49"):
        repair_points(pos, bad, 30.0, names=["hip", "head", "wrist"], where="take")
    pos[:, 2] = np.nan
    with pytest.raises(MotionFormatError, match="every frame"):
        repair_points(pos, bad_points(pos), 30.0)
    flat = np.zeros((20, 3, 3))
    assert bad_points(flat).all()  # a body without size is collapsed on every frame


def test_a_jumping_parent_is_found_and_restored():
    pos = _walk()
    broken = pos.copy()
    broken[25, 0] += [-0.6, -0.9, 0.0]  # the parent (both bones from it stretch), not its children
    bad = bad_points(broken, bones=[(0, 1), (0, 2)])
    assert bad[25, 0]
    fixed, _ = repair_points(broken, bad, 30.0)
    np.testing.assert_allclose(fixed, pos, atol=1e-12)


def _bvh(rows):
    from tests.test_errors import BVH

    return BVH.replace("Frames: 3", f"Frames: {len(rows)}") + "".join(" ".join(f"{x:g}" for x in r) + "\n" for r in rows)


def test_bvh_dropout_frames_are_filled_and_reported(tmp_path):
    """A BVH frame written as all zeros (a lost frame) is filled from its neighbours, the
    angles the short way across 180 degrees; the report names the frames."""
    from dancekit_plugins.bvh import BvhImporter, read_bvh, repaired_file

    F = 40
    t = np.arange(F)
    rows = np.zeros((F, 9))
    rows[:, 1] = 90.0 + 0.5 * t            # the root rises 0.5 cm a frame
    rows[:, 3] = 170.0 + 1.0 * t           # Zrotation runs across +180 (wraps to -180)
    rows[:, 3] = (rows[:, 3] + 180.0) % 360.0 - 180.0
    rows[:, 6] = 10.0                      # the spine bends a little
    lost = [20, 21]
    rows[lost] = 0.0
    f = tmp_path / "lost.bvh"
    f.write_text(_bvh(rows))
    fixed, report = repaired_file(read_bvh(f))
    assert report["frames"] == 2 and report["spans"] == [[20, 21]]
    np.testing.assert_allclose(fixed.values[lost, 1], 90.0 + 0.5 * np.array(lost), atol=1e-9)
    wrapped = (fixed.values[lost, 3] + 180.0) % 360.0 - 180.0
    np.testing.assert_allclose(wrapped, (170.0 + np.array(lost) + 180.0) % 360.0 - 180.0, atol=1e-9)
    np.testing.assert_allclose(fixed.values[lost, 6], 10.0)
    # a whole canonical take: the lost frames come back near the truth, reported
    from dancekit_plugins.bvh import bvh_text
    from tests.test_bvh import _canonical_motion

    motion = _canonical_motion(frames=60, fps=30.0)
    f = tmp_path / "take.bvh"
    f.write_text(_zeroed(bvh_text(motion), [20]))  # (frame 30 holds the gimbal-lock pose)
    take = BvhImporter().read(f)[0]
    assert take.report["repaired"]["frames"] == 1 and "repaired" not in BvhImporter().read(
        _write(tmp_path / "clean.bvh", bvh_text(motion)))[0].report
    err = np.linalg.norm(take.motion.positions[20] - motion.positions[20], axis=-1).max()
    assert err < 0.05  # metres: an interpolated pose, not the rest pose at the origin


def _zeroed(text, frames):
    """BVH text with the given MOTION frames written as all zeros."""
    head, motion = text.split("Frame Time:", 1)
    lines = motion.split("\n")
    for k in frames:  # line 0 holds the frame time
        lines[1 + k] = " ".join("0" for _ in lines[1 + k].split())
    return head + "Frame Time:" + "\n".join(lines)


def _write(path, text):
    path.write_text(text)
    return path


def test_bvh_long_dropout_is_an_error_naming_the_frames(tmp_path, capsys):
    from dancekit.cli import main
    from dancekit_plugins.bvh import bvh_text, read_bvh, repaired_file
    from tests.test_bvh import _canonical_motion

    text = bvh_text(_canonical_motion(frames=60, fps=30.0))
    f = _write(tmp_path / "gap.bvh", _zeroed(text, range(10, 40)))  # one second lost
    code = main(["inspect", str(f)])
    err = capsys.readouterr().err
    assert code == 2 and "frames 10-39" in err and "dropouts" in err and len(err.strip().splitlines()) == 1, err
    still = _write(tmp_path / "rest.bvh", _bvh(np.zeros((5, 9))))  # every frame 0: a rest pose
    assert repaired_file(read_bvh(still))[1] is None
