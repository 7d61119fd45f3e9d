"""Motion model: forward kinematics, mirroring, resampling, quaternions."""
import numpy as np
import pytest

from dancekit import rotations as rot
from dancekit.errors import MotionFormatError, RigError
from dancekit.motion import Motion, mirror_positions
from dancekit.skeleton import CANONICAL_JOINTS, Skeleton, canonical_skeleton


def random_motion(F=40, seed=0, fps=30.0, amount=0.3):
    rng = np.random.default_rng(seed)
    sk = canonical_skeleton()
    keys = rot.normalize(rng.normal(size=(4, sk.n_joints, 4)) * amount + [0, 0, 0, 1])
    t = np.linspace(0, 3, F)
    i0 = np.minimum(np.floor(t).astype(int), 2)
    q = rot.slerp(keys[i0], keys[i0 + 1], (t - i0)[:, None])
    root = np.c_[np.sin(t), 0.05 * np.cos(3 * t), t]
    return Motion(sk, fps, q, root)


def test_fk_matches_matrix_chain():
    m = random_motion()
    sk = m.skeleton
    R = rot.to_matrix(m.rotations)  # (F, J, 3, 3)
    F, J = m.rotations.shape[:2]
    G = np.zeros((F, J, 3, 3))
    P = np.zeros((F, J, 3))
    G[:, 0], P[:, 0] = R[:, 0], m.root_translation
    for j in range(1, J):
        p = sk.parents[j]
        G[:, j] = G[:, p] @ R[:, j]
        P[:, j] = P[:, p] + np.einsum("fij,j->fi", G[:, p], sk.offsets[j])
    np.testing.assert_allclose(m.positions, P, atol=1e-12)


def test_rest_pose_feet_on_floor_and_left_is_plus_x():
    sk = canonical_skeleton()
    rest = sk.rest_positions()
    assert rest[sk.index("LeftToes"), 1] == pytest.approx(0.0, abs=1e-9)
    assert rest[sk.index("LeftHand"), 0] > 0 > rest[sk.index("RightHand"), 0]
    assert sk.is_canonical and sk.names == CANONICAL_JOINTS


def test_mirror_reflects_positions_and_is_an_involution():
    m = random_motion()
    mm = m.mirrored()
    np.testing.assert_allclose(mm.positions, mirror_positions(m.positions, m.skeleton), atol=1e-12)
    np.testing.assert_allclose(mm.mirrored().positions, m.positions, atol=1e-12)
    assert not np.allclose(mm.positions, m.positions)


def test_resample_keeps_frames_at_common_times():
    m = random_motion(F=31, fps=30.0)
    up = m.resampled(60.0)
    assert up.n_frames == 61
    np.testing.assert_allclose(up.positions[::2], m.positions, atol=1e-9)
    same = m.resampled(30.0)
    assert same.n_frames == m.n_frames
    # Halfway frames are slerps: unit quaternions between the neighbours.
    np.testing.assert_allclose(np.linalg.norm(up.rotations, axis=-1), 1.0, atol=1e-12)


def test_slerp_halfway_angle():
    a = rot.about_y(np.array(0.0))
    b = rot.about_y(np.array(1.0))
    h = rot.slerp(a, b, 0.5)
    assert rot.yaw_of(h) == pytest.approx(0.5)


def test_make_continuous_flips_signs():
    q = rot.about_y(np.linspace(0, 6, 50))
    q[::3] *= -1
    c = rot.make_continuous(q)
    assert np.all(np.sum(c[1:] * c[:-1], axis=-1) >= 0)
    np.testing.assert_allclose(rot.to_matrix(c), rot.to_matrix(q), atol=1e-12)


def test_bad_motion_arrays_raise():
    sk = canonical_skeleton()
    q = np.tile([0, 0, 0, 1.0], (5, sk.n_joints, 1))
    with pytest.raises(MotionFormatError):
        Motion(sk, 30, q[:, :3], np.zeros((5, 3)))
    q2 = q.copy()
    q2[2, 3, 0] = np.nan
    with pytest.raises(MotionFormatError, match="NaN"):
        Motion(sk, 30, q2, np.zeros((5, 3)))
    with pytest.raises(RigError):
        Skeleton(("a", "b"), np.array([-1, 1]), np.zeros((2, 3)))


def test_numpy_rotation_conversions_match_scipy():
    """rotations' numpy to_matrix / to_rotvec / from_rotvec agree with scipy's Rotation,
    including tiny angles (the series branch), angles near pi and unnormalised input."""
    from scipy.spatial.transform import Rotation

    from dancekit import rotations as rot

    rng = np.random.default_rng(5)
    q = rng.standard_normal((400, 4)) * rng.uniform(0.5, 2.0, (400, 1))
    q[:50, :3] *= 1e-5                 # angles ~1e-5 rad
    q[50:100, 3] *= 1e-6               # angles near pi, both signs of w
    ref = Rotation.from_quat(q)
    np.testing.assert_allclose(rot.to_matrix(q), ref.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(rot.to_rotvec(q), ref.as_rotvec(), atol=1e-12)
    v = ref.as_rotvec()
    back = rot.from_rotvec(v)
    np.testing.assert_allclose(np.abs(np.sum(back * Rotation.from_rotvec(v).as_quat(), axis=-1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(rot.to_matrix(back), Rotation.from_rotvec(v).as_matrix(), atol=1e-12)
    assert rot.to_matrix(q.reshape(20, 20, 4)).shape == (20, 20, 3, 3)
    assert rot.to_rotvec(q.reshape(20, 20, 4)).shape == (20, 20, 3)


@pytest.mark.parametrize("shapes", [((5, 3), (3,)), ((4, 7, 3), (4, 7, 3)), ((6, 1, 3), (1, 5, 3)), ((3,), (2, 3))])
def test_rotation_helpers_match_numpys_own_to_the_bit(shapes):
    # assembly calls them per seam on small arrays; they must give numpy's values exactly
    # (the clips are byte-identical to those from np.cross and np.linalg.norm)
    from dancekit.rotations import cross, multiply, norm

    rng = np.random.default_rng(len(shapes[0]))
    big = np.array([100000, 200000, 3], dtype=np.int32)  # squared, these overflow int32
    assert norm(big) == np.linalg.norm(big)
    a, b = rng.standard_normal(shapes[0]), rng.standard_normal(shapes[1])
    assert np.array_equal(cross(a, b), np.cross(a, b))
    assert np.array_equal(norm(a), np.linalg.norm(a, axis=-1))
    assert np.array_equal(norm(a, keepdims=True), np.linalg.norm(a, axis=-1, keepdims=True))
    # the product composes rotations: rotating by q * r is rotating by r, then by q
    from dancekit.rotations import apply, normalize

    q = normalize(rng.standard_normal(shapes[0][:-1] + (4,)))
    r = normalize(rng.standard_normal(shapes[1][:-1] + (4,)))
    v = rng.standard_normal(3)
    assert np.allclose(apply(multiply(q, r), v), apply(q, apply(r, v)), atol=1e-12)
    assert not np.allclose(apply(multiply(r, q), v), apply(q, apply(r, v)))  # the order matters
