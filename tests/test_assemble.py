"""Assembly: time warp, continuity at seams, hand-over with short segments."""
import numpy as np

from dancekit.assemble import Library, assemble
from dancekit.motion import Motion
from tests.test_motion import random_motion


def library_from(motion: Motion, seg_frames: int):
    F = motion.n_frames
    starts = np.arange(0, F - seg_frames, seg_frames)
    frames = np.stack([starts, starts + seg_frames], axis=1).astype(float)
    return Library(motion.rotations, motion.root_translation, np.array([0, F]), np.zeros(len(frames), int),
                   frames, motion.fps)


def test_contiguous_path_rebuilds_the_take():
    m = random_motion(F=121, fps=30.0, amount=0.2)
    lib = library_from(m, 10)
    n = len(lib.segment_frames)
    bounds = lib.segment_frames / 30.0
    out, report = assemble(lib, m.skeleton, np.arange(n), bounds, fps=30.0)
    P = out.positions
    ref = m.positions[: len(P)]
    # Same shape of motion (root shifted to start at the origin on the floor plane).
    d = P - ref
    assert np.ptp(d, axis=0).max() < 1e-6
    assert report["seams"] == n - 1


def test_short_segments_hand_over_the_blended_pose():
    m = random_motion(F=400, fps=30.0, amount=0.5, seed=3)
    lib = library_from(m, 9)  # 0.3 s segments
    rng = np.random.default_rng(0)
    path = rng.permutation(len(lib.segment_frames))[:30]
    bounds = np.stack([np.arange(30) * 0.3, np.arange(1, 31) * 0.3], axis=1)
    out, report = assemble(lib, m.skeleton, path, bounds, fps=30.0, blend_seconds=0.5)
    P = out.positions[:, 1:]
    step = np.linalg.norm(np.diff(P, axis=0), axis=-1).max(axis=1)  # (F-1,) largest joint step
    seams = np.array([int(round(0.3 * k * 30)) for k in range(1, 30)])
    at_seam = step[seams - 1]
    inside = np.delete(step, seams - 1)
    assert at_seam.max() < 1.5 * inside.max(), (at_seam.max(), inside.max())
