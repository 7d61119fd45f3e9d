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
from functools import cached_property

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
    w = _joint_weights(joint_weights)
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


def successor_nodes(nodes: np.ndarray, segment_take: np.ndarray, segment_frames: np.ndarray) -> np.ndarray:
    """``(W,)`` int: the node that plays on from each node in the same take (contiguous
    frames), or -1.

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
    return np.where(ok, pos[nb], -1)


def successor_matrix(next_node: np.ndarray) -> np.ndarray:
    """``(W, W)`` bool from each node's natural successor ``next_node (W,)`` (-1: none)."""
    nxt = np.asarray(next_node, dtype=np.int64)
    M = np.zeros((len(nxt), len(nxt)), dtype=bool)
    a = np.flatnonzero(nxt >= 0)
    M[a, nxt[a]] = True
    return M


def dense_transitions(costs: np.ndarray, next_node: np.ndarray | None = None,
                      successor_cost: float = 0.0) -> np.ndarray:
    """``(W, W)`` float32 transition costs for the DP, a new array: ``costs``
    plus ``successor_cost`` on each node's natural successor ``next_node (W,)``
    (-1: none; None: no successors, as where the cost is 0), and inf on the
    diagonal (a segment does not follow itself)."""
    out = np.array(costs, dtype=np.float32, copy=True)
    if successor_cost and next_node is not None:
        nxt = np.asarray(next_node, dtype=np.int64)
        a = np.flatnonzero(nxt >= 0)
        out[a, nxt[a]] += np.float32(successor_cost)
    np.fill_diagonal(out, np.inf)
    return out


def node_successors(nodes: np.ndarray, successors: np.ndarray) -> np.ndarray:
    """``(W,)`` int: the graph node of each node's natural successor, or -1, from
    ``successors (S,)`` (each segment's next segment or -1) and the kept ``nodes (W,)``."""
    nodes = np.asarray(nodes, dtype=np.int64)
    S = len(successors)
    pos = np.full(S, -1, dtype=np.int64)
    pos[nodes] = np.arange(len(nodes))
    nxt = np.asarray(successors, dtype=np.int64)[nodes]
    return np.where(nxt >= 0, pos[np.clip(nxt, 0, S - 1)], -1)


#: A good jump is the :data:`JUMP_QUANTILE` quantile of the costs of transitions
#: that are not natural successors: the unit of the successor and phrase-seam costs.
JUMP_QUANTILE = 0.01


def jump_quantile(costs: np.ndarray) -> float:
    """The :data:`JUMP_QUANTILE` quantile of the finite, positive ``costs`` (any shape, the
    jumps' costs only); 1 when there are none."""
    c = np.asarray(costs).ravel()
    c = c[np.isfinite(c) & (c > 0)]
    return float(np.quantile(c, JUMP_QUANTILE)) if c.size else 1.0


def good_jump_cost(costs: np.ndarray, successors: np.ndarray) -> float:
    """The cost of a good jump (> 0): :func:`jump_quantile` of the costs ``(W, W)`` of the
    transitions that are neither natural successors (``successors (W, W)`` bool) nor a
    segment to itself."""
    c = np.asarray(costs)
    return jump_quantile(c[~np.asarray(successors, dtype=bool) & ~np.eye(len(c), dtype=bool)])



# -- sparse transitions for large libraries ---------------------------------------------
def _joint_weights(joint_weights=None) -> np.ndarray:
    return np.array([DEFAULT_JOINT_WEIGHTS[n] for n in CANONICAL_JOINTS]) if joint_weights is None \
        else np.asarray(joint_weights, dtype=float)


def pair_transition_costs(end_pose, end_omega, start_pose, start_omega, sources, targets,
                          joint_weights=None, velocity_weight: float = 0.05, chunk: int = 1 << 16) -> np.ndarray:
    """``T[sources[e], targets[e]]`` of :func:`transition_costs` for the listed pairs only, ``(E,)`` float32.

    Parameters
    ----------
    end_pose, start_pose : (W, J, 4) unit quaternions
    end_omega, start_omega : (W, J, 3) radians per second
    sources, targets : (E,) int, segment indices
    """
    w = _joint_weights(joint_weights)
    src = np.asarray(sources, dtype=np.int64)
    dst = np.asarray(targets, dtype=np.int64)
    out = np.empty(len(src), dtype=np.float32)
    for s in range(0, len(src), chunk):
        a, b = src[s:s + chunk], dst[s:s + chunk]
        dv = end_omega[a] - start_omega[b]                                   # (e, J, 3)
        c = velocity_weight * np.einsum("j,ejk,ejk->e", w, dv, dv)
        d = np.abs(np.einsum("ejk,ejk->ej", end_pose[a], start_pose[b]))
        c += np.einsum("j,ej->e", w, (2.0 * np.arccos(np.clip(d, 0.0, 1.0))) ** 2)
        out[s:s + chunk] = c
    return out


def boundary_features(pose, omega, joint_weights=None, velocity_weight: float = 0.05) -> np.ndarray:
    """``(W, 7 J)`` float32 vectors whose squared Euclidean distance approximates the
    transition cost: ``2 sqrt(w_j) q_j`` (quaternions with w >= 0, so ``4 |q_a - q_b|^2``
    ~ the squared angle for small angles) and ``sqrt(velocity_weight w_j) omega_j``.
    For an index of nearest neighbours; the costs themselves come from
    :func:`pair_transition_costs`."""
    w = _joint_weights(joint_weights)
    q = np.where(pose[..., 3:4] < 0, -pose, pose)
    f = np.concatenate([2.0 * np.sqrt(w)[None, :, None] * q,
                        np.sqrt(velocity_weight * w)[None, :, None] * omega], axis=2)
    return np.ascontiguousarray(f.reshape(len(pose), -1), dtype=np.float32)


#: Transitions kept out of each segment, and into each (so that no segment is left
#: without a way in), and how hard the HNSW index searches.
KNN_OUT = 48
KNN_IN = 12
KNN_SEARCH = 128


def _nearest(faiss, queries: np.ndarray, base: np.ndarray, ask: int, exact: bool, search: int) -> np.ndarray:
    """``(len(queries), ask)`` indices into ``base`` of each query's nearest rows (-1: none)."""
    if exact or len(base) <= 4 * ask:
        index = faiss.IndexFlatL2(base.shape[1])
    else:
        index = faiss.IndexHNSWFlat(base.shape[1], 32)
        index.hnsw.efConstruction = 80
        index.hnsw.efSearch = max(int(search), ask)
    index.add(base)
    return index.search(queries, ask)[1]


def _cheapest(rows, cols, cost, per: int, by_rows: bool = True):
    """The ``per`` cheapest pairs of each row (``by_rows``) or column."""
    key = rows if by_rows else cols
    order = np.lexsort((cols if by_rows else rows, cost, key))
    rows, cols, cost, key = rows[order], cols[order], cost[order], key[order]
    first = np.r_[True, key[1:] != key[:-1]] if len(key) else np.zeros(0, bool)
    rank = np.arange(len(key)) - np.maximum.accumulate(np.where(first, np.arange(len(key)), 0))
    keep = rank < per
    return rows[keep], cols[keep], cost[keep]


def knn_transitions(end_pose, end_omega, start_pose, start_omega, k_out: int = KNN_OUT, k_in: int = KNN_IN,
                    successors: np.ndarray | None = None, exclude: np.ndarray | None = None,
                    joint_weights=None, velocity_weight: float = 0.05, exact: bool = False,
                    search: int = KNN_SEARCH):
    """Each segment's ``k_out`` cheapest transitions out and ``k_in`` cheapest in, found
    through nearest-neighbour indexes over :func:`boundary_features` (faiss: HNSW, or
    ``exact`` brute force) and re-costed exactly with :func:`pair_transition_costs`;
    plus every natural successor. Time and memory grow as ``W k``, not ``W^2``.

    The features' distance approximates the cost, so each index is asked for twice
    the candidates and the cheapest by the exact cost are kept.

    Parameters
    ----------
    end_pose, start_pose : (W, J, 4); end_omega, start_omega : (W, J, 3)
    k_out, k_in : int, transitions kept per segment, out of it and into it
    successors : (W,) int, the natural next segment or -1 (always kept)
    exclude : (W,) bool, segments that may not be used (no edges in or out)

    Returns
    -------
    sources, targets : (E,) int64, by source then cost; costs : (E,) float32
    """
    try:
        import faiss
    except ImportError:
        from .errors import ArgumentError

        raise ArgumentError("sparse transitions need faiss: pip install 'dancekit[scale]'") from None
    W = len(end_pose)
    ok = np.ones(W, dtype=bool) if exclude is None else ~np.asarray(exclude, dtype=bool)
    ids = np.flatnonzero(ok)
    out_f = boundary_features(end_pose, end_omega, joint_weights, velocity_weight)[ids]
    in_f = boundary_features(start_pose, start_omega, joint_weights, velocity_weight)[ids]
    parts = []
    for per, queries, base, forward in ((k_out, out_f, in_f, True), (k_in, in_f, out_f, False)):
        ask = int(min(2 * per + 1, len(ids)))
        if per <= 0 or ask <= 0:
            continue
        nn = _nearest(faiss, queries, base, ask, exact, search)
        q = np.repeat(ids, ask)
        b = np.where(nn >= 0, ids[np.clip(nn, 0, None)], -1).ravel()
        rows, cols = (q, b) if forward else (b, q)
        keep = (b >= 0) & (rows != cols)
        rows, cols = rows[keep], cols[keep]
        cost = pair_transition_costs(end_pose, end_omega, start_pose, start_omega, rows, cols,
                                     joint_weights, velocity_weight)
        parts.append(_cheapest(rows, cols, cost, per, by_rows=forward))
    if successors is not None:
        nxt = np.asarray(successors, dtype=np.int64)
        a = np.flatnonzero((nxt >= 0) & ok)
        a = a[ok[nxt[a]]]
        parts.append((a, nxt[a], pair_transition_costs(end_pose, end_omega, start_pose, start_omega, a, nxt[a],
                                                       joint_weights, velocity_weight)))
    rows = np.concatenate([p[0] for p in parts])
    cols = np.concatenate([p[1] for p in parts])
    cost = np.concatenate([p[2] for p in parts])
    _, first = np.unique(rows * W + cols, return_index=True)
    rows, cols, cost = rows[first], cols[first], cost[first]
    order = np.lexsort((cost, rows))
    return rows[order], cols[order], cost[order]


@dataclass
class SparseMotionGraph:
    """The well-connected part of a sparse transition graph.

    Attributes
    ----------
    nodes : (W,) int, kept segments (library indices), ascending
    edge_sources, edge_targets : (E,) int, indices into ``nodes``
    edge_costs : (E,) float32
    """

    nodes: np.ndarray
    edge_sources: np.ndarray
    edge_targets: np.ndarray
    edge_costs: np.ndarray


def build_sparse_graph(sources, targets, costs, n_segments: int) -> SparseMotionGraph:
    """Keep the largest strongly connected component of the edges ``sources -> targets``
    (indices into ``n_segments`` segments), as :func:`build_graph` does for a dense one."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    src = np.asarray(sources, dtype=np.int64)
    dst = np.asarray(targets, dtype=np.int64)
    S = int(n_segments)
    _, labels = connected_components(csr_matrix((np.ones(len(src)), (src, dst)), shape=(S, S)),
                                     directed=True, connection="strong")
    used = np.zeros(S, dtype=bool)
    used[src] = used[dst] = True
    counts = np.bincount(labels[used], minlength=labels.max() + 1)
    nodes = np.flatnonzero((labels == counts.argmax()) & used)
    remap = -np.ones(S, dtype=np.int64)
    remap[nodes] = np.arange(len(nodes))
    keep = (remap[src] >= 0) & (remap[dst] >= 0)
    return SparseMotionGraph(nodes, remap[src[keep]], remap[dst[keep]],
                             np.asarray(costs, dtype=np.float32)[keep])


@dataclass(frozen=True, eq=False)
class EdgeList:
    """A sparse pack's transition graph: ``w`` nodes, edges ``sources -> targets`` with
    ``costs`` (without any successor cost), and each node's natural successor.

    What the dense ``(W, W)`` costs and successor mask give the balance and synth,
    for graphs too large for a matrix.

    Attributes
    ----------
    w : int
    sources, targets : (E,) int, node indices
    costs : (E,) float32
    next_node : (W,) int, the natural successor of each node or -1
    """

    w: int
    sources: np.ndarray
    targets: np.ndarray
    costs: np.ndarray
    next_node: np.ndarray

    @property
    def successor_edges(self) -> np.ndarray:
        """(E,) bool: the edge is a natural successor."""
        return self.next_node[self.sources] == self.targets

    def transitions(self, successor_extra: float = 0.0):
        """:class:`dancekit.solve.Transitions` (sparse) with ``successor_extra`` added to
        the natural successors' costs."""
        from .solve import Transitions

        c = self.costs.astype(np.float32, copy=True)
        if successor_extra:
            c[self.successor_edges] += np.float32(successor_extra)
        return Transitions.sparse(self.sources, self.targets, c, self.w)

    @cached_property
    def _sorted(self):
        key = self.sources.astype(np.int64) * self.w + self.targets
        order = np.argsort(key, kind="stable")
        return key[order], self.costs[order]

    def cost(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Costs of the transitions ``a[i] -> b[i]`` (inf where there is no edge)."""
        q = np.asarray(a, dtype=np.int64) * self.w + np.asarray(b, dtype=np.int64)
        key, costs = self._sorted
        if not len(key):
            return np.full(q.shape, np.inf)
        i = np.clip(np.searchsorted(key, q), 0, len(key) - 1)
        return np.where(key[i] == q, costs[i], np.inf)

    def is_successor(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return self.next_node[np.asarray(a, dtype=np.int64)] == np.asarray(b, dtype=np.int64)


#: Pairs sampled for a sparse graph's good-jump cost (the quantile is over all pairs,
#: as for a dense graph, not over the kept nearest edges).
JUMP_SAMPLE = 200_000


def sampled_good_jump_cost(end_pose, end_omega, start_pose, start_omega, nodes: np.ndarray,
                           next_node: np.ndarray, seed: int = 0, joint_weights=None,
                           velocity_weight: float = 0.05) -> float:
    """:func:`good_jump_cost` of a graph too large for its dense costs: the
    :data:`JUMP_QUANTILE` quantile of the exact costs of :data:`JUMP_SAMPLE` random
    pairs of distinct nodes that are not natural successors."""
    rng = np.random.default_rng(seed)
    W = len(nodes)
    a = rng.integers(0, W, JUMP_SAMPLE)
    b = rng.integers(0, W, JUMP_SAMPLE)
    keep = (a != b) & (next_node[a] != b)
    return jump_quantile(pair_transition_costs(end_pose, end_omega, start_pose, start_omega, nodes[a[keep]],
                                               nodes[b[keep]], joint_weights, velocity_weight))
