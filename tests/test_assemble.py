"""Assembly: time warp, continuity at seams, hand-over with short segments."""
import numpy as np

from dancekit.assemble import Library, assemble, decaying_offset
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


def test_decaying_offset_starts_at_the_jump_and_ends_flat():
    x0 = np.array([0.3, -0.2, 0.0, 0.1])
    v0 = np.array([1.0, 0.5, -2.0, -30.0])  # the last heads to zero fast: a shorter decay
    T = 0.5
    h = 1e-5
    t = np.array([0.0, h, 2 * h, T - 2 * h, T - h, T, T + 0.1])
    x = decaying_offset(x0, v0, t, T)
    np.testing.assert_allclose(x[0], x0)
    np.testing.assert_allclose((x[1, :3] - x[0, :3]) / h, v0[:3], rtol=1e-3, atol=1e-3)
    np.testing.assert_allclose(x[-2:], 0.0, atol=1e-12)  # zero at and after the end
    assert np.abs((x[-3] - x[-4]) / h).max() < 1e-4  # no velocity left at the end
    t1 = -5 * 0.1 / -30.0  # the fast component reaches zero at -5 x0 / v0 without overshoot
    y = decaying_offset(x0[3:], v0[3:], np.linspace(0, T, 501), T)[:, 0]
    assert y.min() >= -1e-12 and np.all(y[np.linspace(0, T, 501) >= t1] == 0)


def test_a_rounding_sized_offset_still_blends_the_velocity_jump():
    """A jump of rounding size (the heading the anchoring already matched) has no side:
    its velocity jump is spread over the whole blend whichever sign the rounding left,
    where a 1e-16 offset "heading to zero" had been cut to 1 ms (a kink in the turn)."""
    v0 = np.array([-0.3, 0.3, -0.3])
    t = np.linspace(0.0, 0.5, 51)
    curves = [decaying_offset(np.array(x0), v0, t, 0.5) for x0 in ([3e-16, -3e-16, 0.0], [-3e-16, 3e-16, 0.0])]
    np.testing.assert_allclose(curves[0], curves[1], atol=1e-12)
    assert np.abs(curves[0][10]).min() > 0.01  # 0.1 s in, the offset still carries the velocity
    # a real jump heading to zero still decays early, without overshoot
    y = decaying_offset(np.array([0.05]), np.array([-30.0]), t, 0.5)[:, 0]
    assert y.min() >= -1e-12 and y[t >= 5 * 0.05 / 30.0].max() == 0.0


def test_seams_carry_velocity_across():
    """A piece that ends where the next starts but moving the other way: the turn is spread out."""
    from dancekit import rotations as rot

    m = random_motion(F=31, fps=30.0, amount=0.5, seed=4)
    q = np.concatenate([m.rotations, m.rotations[::-1]])  # take 1 is take 0 played backwards
    r = np.concatenate([m.root_translation, m.root_translation[::-1]])
    lib = Library(q, r, np.array([0, 31, 62]), np.array([0, 1]), np.array([[0.0, 15.0], [15.0, 30.0]]), 30.0)
    bounds = np.array([[0.0, 0.5], [0.5, 1.0]])  # both at their own speed
    out, report = assemble(lib, m.skeleton, np.array([0, 1]), bounds, fps=30.0, blend_seconds=0.5)
    assert report["seams"] == 1

    def rates(qs):  # (F-1, J-1, 3) rad/s between frames, joints below the root
        return rot.to_rotvec(rot.multiply(qs[1:, 1:], rot.conjugate(qs[:-1, 1:]))) * 30.0

    w = rates(out.rotations)
    turn = np.linalg.norm(np.diff(w, axis=0), axis=-1) * 30.0  # (F-2, J-1) rad/s^2
    w_lib = rates(m.rotations)
    raw = np.linalg.norm(-w_lib[14] - w_lib[14], axis=-1) * 30.0  # an instant reversal at the seam
    assert raw.mean() > 1.0
    near = turn[12:18]  # frames around the seam (frame 15)
    assert np.all(near.max(axis=0) < 0.8 * raw + 1e-9), (near.max(axis=0), raw)


def test_frames_in_blocks_give_the_same_motion(monkeypatch):
    """The frames are sampled and blended a block at a time (bounded memory): any block size,
    one frame or all, gives the same motion to the bit, seams across block edges included."""
    import dancekit.assemble as A

    m = random_motion(F=400, fps=30.0, amount=0.5, seed=5)
    lib = library_from(m, 9)
    rng = np.random.default_rng(1)
    path = rng.integers(0, len(lib.segment_frames), 40)
    ends = np.cumsum(rng.uniform(0.2, 0.6, 40))
    bounds = np.stack([np.r_[0.0, ends[:-1]], ends], axis=1)
    got = []
    for block in (10 ** 9, 7, 1):
        monkeypatch.setattr(A, "FRAME_BLOCK", block)
        out, report = assemble(lib, m.skeleton, path, bounds, fps=30.0)
        got.append((out.rotations, out.root_translation, report))
    for q, r, rep in got[1:]:
        assert np.array_equal(q, got[0][0]) and np.array_equal(r, got[0][1]) and rep == got[0][2]
    assert got[0][2]["seams"] == 39
