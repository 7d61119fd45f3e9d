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
