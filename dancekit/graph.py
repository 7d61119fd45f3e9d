"""The motion graph (paper 5.1): segments as nodes, transition costs as edges.

The transition cost from segment ``a`` to segment ``b`` compares the pose and
joint velocities at ``a``'s end boundary with those at ``b``'s start
boundary: ``T(a, b) = sum_j w_j [d_angle(a_end_j, b_start_j)^2 +
velocity_weight * |omega(a_end)_j - omega(b_start)_j|^2]``, joint angles
in radians, angular velocities in radians per second. Because a segment's
end boundary is its natural successor's start boundary, playing a take on
costs exactly zero.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import rotations as rot
from .skeleton import CANONICAL_JOINTS

# Weights per canonical joint: torso and upper limbs matter more than hands and toes.
DEFAULT_JOINT_WEIGHTS = {
    "Root": 0.0, "Hips": 1.0, "Spine": 1.0, "Chest": 0.8, "UpperChest": 0.6, "Neck": 0.3, "Head": 0.3,
    "LeftShoulder": 0.3, "LeftUpperArm": 0.8, "LeftLowerArm": 0.5, "LeftHand": 0.1,
    "RightShoulder": 0.3, "RightUpperArm": 0.8, "RightLowerArm": 0.5, "RightHand": 0.1,
    "LeftUpperLeg": 1.0, "LeftLowerLeg": 0.8, "LeftFoot": 0.4, "LeftToes": 0.05,
    "RightUpperLeg": 1.0, "RightLowerLeg": 0.8, "RightFoot": 0.4, "RightToes": 0.05,
}


def boundary_states(rotations: np.ndarray, fps: float, frames: np.ndarray):
    """Pose and angular velocity at (fractional) frames.

    Parameters
    ----------
    rotations : (F, J, 4) local joint rotations of one take
    fps : float
    frames : (S,) frame positions (rounded to the nearest frame)

    Returns
    -------
    pose : (S, J, 4) unit quaternions, sign-normalised (w >= 0)
    omega : (S, J, 3) radians per second, central difference in the local frame
    """
    F = len(rotations)
    i = np.clip(np.rint(frames).astype(int), 0, F - 1)
    a = np.clip(i - 1, 0, F - 1)
    b = np.clip(i + 1, 0, F - 1)
    dq = rot.multiply(rot.conjugate(rotations[a]), rotations[b])
    dt = np.maximum(b - a, 1)[:, None, None] / fps
    omega = rot.to_rotvec(dq) / dt
    pose = rotations[i]
    pose = np.where(pose[..., 3:4] < 0, -pose, pose)
    return pose, omega


def transition_costs(end_pose, end_omega, start_pose, start_omega, joint_weights=None,
                     velocity_weight: float = 0.05, chunk: int = 1024) -> np.ndarray:
    """Dense transition costs ``T (W, W)`` float32; ``T[a, b]`` from a's end to b's start.

    Parameters
    ----------
    end_pose, start_pose : (W, J, 4) unit quaternions
    end_omega, start_omega : (W, J, 3) radians per second
    joint_weights : (J,) or None for :data:`DEFAULT_JOINT_WEIGHTS`
    velocity_weight : float, weight of squared angular-velocity difference (s^2)
    """
    W, J = end_pose.shape[:2]
    w = np.array([DEFAULT_JOINT_WEIGHTS[n] for n in CANONICAL_JOINTS]) if joint_weights is None \
        else np.asarray(joint_weights, dtype=float)
    T = np.zeros((W, W), dtype=np.float64)
    # Velocity term: sum_j w_j |e_j - s_j|^2 by the expansion |e|^2 + |s|^2 - 2 e.s.
    ew = end_omega * np.sqrt(w)[None, :, None]
    sw = start_omega * np.sqrt(w)[None, :, None]
    E = ew.reshape(W, -1)
    S = sw.reshape(W, -1)
    vel = (E * E).sum(1)[:, None] + (S * S).sum(1)[None, :] - 2.0 * E @ S.T
    T += velocity_weight * np.maximum(vel, 0.0)
    for j in range(J):
        if w[j] == 0:
            continue
        for r0 in range(0, W, chunk):
            d = np.abs(end_pose[r0:r0 + chunk, j] @ start_pose[:, j].T)
            T[r0:r0 + chunk] += w[j] * (2.0 * np.arccos(np.clip(d, 0.0, 1.0))) ** 2
    return T.astype(np.float32)


@dataclass
class MotionGraph:
    """Kept nodes and edges of the motion graph.

    Attributes
    ----------
    nodes : (W,) int, indices of the kept segments in the library
    costs : (W, W) float32, transition costs between kept nodes
    edge_sources, edge_targets : (E,) int, kept edges (indices into ``nodes``)
    threshold : float, cost below which an edge is kept
    """

    nodes: np.ndarray
    costs: np.ndarray
    edge_sources: np.ndarray
    edge_targets: np.ndarray
    threshold: float

    @property
    def edge_costs(self) -> np.ndarray:
        return self.costs[self.edge_sources, self.edge_targets]


def segment_speeds(positions: np.ndarray, frames: np.ndarray, fps: float) -> np.ndarray:
    """Mean joint speed (m/s) within each segment.

    Parameters
    ----------
    positions : (F, J, 3) joint positions, metres
    frames : (S, 2) start and end frame of each segment (fractional frames allowed)
    fps : frames per second

    Returns
    -------
    (S,) the mean over the segment's frames and the joints of ``|dP/dt|``
    """
    step = np.linalg.norm(np.diff(positions, axis=0), axis=-1).mean(axis=1) * fps  # (F-1,)
    csum = np.concatenate([[0.0], np.cumsum(step)])
    i0 = np.clip(np.floor(frames[:, 0]).astype(int), 0, len(step))
    i1 = np.clip(np.ceil(frames[:, 1]).astype(int), 0, len(step))
    n = np.maximum(i1 - i0, 1)
    return (csum[i1] - csum[i0]) / n


def build_graph(T: np.ndarray, successors: np.ndarray, keep_quantile: float = 0.05,
                min_out: int = 8, exclude: np.ndarray | None = None) -> MotionGraph:
    """Keep the well-connected part of the graph.

    An edge is kept if its cost is within the ``keep_quantile`` of all costs,
    or among a node's ``min_out`` cheapest out-edges, or a natural successor.
    Nodes outside the largest strongly connected component of kept edges are
    dropped (they could be entered but never left, or vice versa).

    Parameters
    ----------
    T : (S, S) float32 dense costs over all segments
    successors : (S,) int, the natural next segment in the same take or -1
    exclude : (S,) bool or None, segments that may not be used at all (still ones)
    """
    S = len(T)
    off = T.copy()
    np.fill_diagonal(off, np.inf)  # a segment does not follow itself
    if exclude is not None and np.any(exclude):
        if np.all(exclude):
            from .errors import DancekitError

            raise DancekitError("every motion segment is still (no joint moves); the takes hold no dance")
        off[exclude, :] = np.inf
        off[:, exclude] = np.inf
    threshold = float(np.quantile(off[np.isfinite(off)], keep_quantile)) if S > 1 else 0.0
    keep = off <= threshold
    k = min(min_out, S - 1)
    if k > 0:
        nearest = np.argpartition(off, k - 1, axis=1)[:, :k]
        keep[np.arange(S)[:, None], nearest] = True
    has = successors >= 0
    keep[np.flatnonzero(has), successors[has]] = True
    np.fill_diagonal(keep, False)
    if exclude is not None:
        keep[exclude, :] = False
        keep[:, exclude] = False
    from scipy.sparse import csr_matrix  # build time only: synth never needs scipy.sparse
    from scipy.sparse.csgraph import connected_components

    src, dst = np.nonzero(keep)
    n_comp, labels = connected_components(csr_matrix((np.ones(len(src)), (src, dst)), shape=(S, S)),
                                          directed=True, connection="strong")
    biggest = np.bincount(labels).argmax()
    nodes = np.flatnonzero(labels == biggest)
    remap = -np.ones(S, dtype=int)
    remap[nodes] = np.arange(len(nodes))
    inside = (remap[src] >= 0) & (remap[dst] >= 0)
    costs = T[np.ix_(nodes, nodes)].astype(np.float32)
    return MotionGraph(nodes, costs, remap[src[inside]], remap[dst[inside]], threshold)


def successor_mask(nodes: np.ndarray, segment_take: np.ndarray, segment_frames: np.ndarray) -> np.ndarray:
    """``(W, W)`` bool: node ``b`` plays on from node ``a`` in the same take (contiguous frames).

    Parameters
    ----------
    nodes : (W,) segment index of each graph node
    segment_take : (S,) take of each segment
    segment_frames : (S, 2) start and end frame of each segment
    """
    nodes = np.asarray(nodes, dtype=np.int64)
    W = len(nodes)
    pos = np.full(len(segment_take) + 1, -1, dtype=np.int64)
    pos[nodes] = np.arange(W)
    nxt = nodes + 1
    valid = nxt < len(segment_take)
    nb = np.where(valid, nxt, 0)
    ok = valid & (segment_take[nb] == segment_take[nodes]) \
        & (np.abs(segment_frames[nb, 0] - segment_frames[nodes, 1]) < 0.5) & (pos[nb] >= 0)
    M = np.zeros((W, W), dtype=bool)
    a = np.flatnonzero(ok)
    M[a, pos[nb[a]]] = True
    return M


#: A good jump is the :data:`JUMP_QUANTILE` quantile of the costs of transitions
#: that are not natural successors: the unit of the successor and phrase-seam costs.
JUMP_QUANTILE = 0.01


def good_jump_cost(costs: np.ndarray, successors: np.ndarray) -> float:
    """The cost of a good jump (> 0): the :data:`JUMP_QUANTILE` quantile of the finite,
    positive costs ``(W, W)`` of the transitions that are neither natural successors
    (``successors (W, W)`` bool) nor a segment to itself; 1 when there are none."""
    c = np.asarray(costs)
    jump = ~np.asarray(successors, dtype=bool) & ~np.eye(len(c), dtype=bool) & np.isfinite(c) & (c > 0)
    off = c[jump]
    return float(np.quantile(off, JUMP_QUANTILE)) if off.size else 1.0

