"""Skeletons and the canonical humanoid rig.

The canonical rig is the VRM 1.0 humanoid bone set with Godot/Unity
PascalCase names: Y up, +Z forward (the character faces +Z, so its left is
+X), metres, feet on Y = 0. ``Root`` sits on the floor under the hips and is
the only joint that carries translation in a :class:`~dancekit.motion.Motion`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import RigError

CANONICAL_JOINTS: tuple[str, ...] = (
    "Root", "Hips", "Spine", "Chest", "UpperChest", "Neck", "Head",
    "LeftShoulder", "LeftUpperArm", "LeftLowerArm", "LeftHand",
    "RightShoulder", "RightUpperArm", "RightLowerArm", "RightHand",
    "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToes",
    "RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToes",
)

CANONICAL_PARENTS: dict[str, str | None] = {
    "Root": None, "Hips": "Root", "Spine": "Hips", "Chest": "Spine",
    "UpperChest": "Chest", "Neck": "UpperChest", "Head": "Neck",
    "LeftShoulder": "UpperChest", "LeftUpperArm": "LeftShoulder",
    "LeftLowerArm": "LeftUpperArm", "LeftHand": "LeftLowerArm",
    "RightShoulder": "UpperChest", "RightUpperArm": "RightShoulder",
    "RightLowerArm": "RightUpperArm", "RightHand": "RightLowerArm",
    "LeftUpperLeg": "Hips", "LeftLowerLeg": "LeftUpperLeg",
    "LeftFoot": "LeftLowerLeg", "LeftToes": "LeftFoot",
    "RightUpperLeg": "Hips", "RightLowerLeg": "RightUpperLeg",
    "RightFoot": "RightLowerLeg", "RightToes": "RightFoot",
}

# Rest offsets (metres) from the parent, T-pose, of a 1.75 m adult.
_LEFT_REST = {
    "LeftShoulder": (0.03, 0.09, 0.0),
    "LeftUpperArm": (0.12, 0.0, 0.0),
    "LeftLowerArm": (0.28, 0.0, 0.0),
    "LeftHand": (0.25, 0.0, 0.0),
    "LeftUpperLeg": (0.09, -0.06, 0.0),
    "LeftLowerLeg": (0.0, -0.42, 0.0),
    "LeftFoot": (0.0, -0.41, 0.0),
    "LeftToes": (0.0, -0.06, 0.13),
}
_CENTRE_REST = {
    "Root": (0.0, 0.0, 0.0),
    "Hips": (0.0, 0.95, 0.0),
    "Spine": (0.0, 0.10, 0.0),
    "Chest": (0.0, 0.12, 0.0),
    "UpperChest": (0.0, 0.12, 0.0),
    "Neck": (0.0, 0.12, 0.0),
    "Head": (0.0, 0.10, 0.0),
}


def mirror_name(name: str) -> str:
    """The joint name on the other side (``LeftHand`` <-> ``RightHand``)."""
    if name.startswith("Left"):
        return "Right" + name[4:]
    if name.startswith("Right"):
        return "Left" + name[5:]
    return name


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint hierarchy with rest offsets.

    Parameters
    ----------
    names : tuple of str, (J,)
        Joint names; parents come before children.
    parents : ndarray of int, (J,)
        Parent index of each joint, -1 for the root.
    offsets : ndarray of float, (J, 3), metres
        Rest translation of each joint from its parent, in the parent's frame.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    _index: dict = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        parents = np.asarray(self.parents, dtype=np.int64)
        offsets = np.asarray(self.offsets, dtype=np.float64)
        names = tuple(self.names)
        if offsets.shape != (len(names), 3) or parents.shape != (len(names),):
            raise RigError(
                f"skeleton arrays disagree: {len(names)} names, parents {parents.shape}, "
                f"offsets {offsets.shape}"
            )
        if len(set(names)) != len(names):
            raise RigError("skeleton has duplicate joint names")
        for j, p in enumerate(parents):
            if p >= j or (p < 0 and j != 0):
                raise RigError(
                    f"skeleton joint {names[j]!r} has parent index {p}; parents must "
                    "come before children and only joint 0 may be the root"
                )
        if not np.all(np.isfinite(offsets)):
            raise RigError("skeleton offsets contain NaN or infinity")
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "_index", {n: i for i, n in enumerate(names)})

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of joint ``name``; raises :class:`RigError` if absent."""
        try:
            return self._index[name]
        except KeyError:
            raise RigError(f"skeleton has no joint {name!r}") from None

    def children(self, j: int) -> list[int]:
        return [int(c) for c in np.flatnonzero(self.parents == j)]

    @property
    def is_canonical(self) -> bool:
        """True when the joints are exactly the canonical rig's, in order."""
        if self.names != CANONICAL_JOINTS:
            return False
        expected = [-1] + [CANONICAL_JOINTS.index(CANONICAL_PARENTS[n]) for n in CANONICAL_JOINTS[1:]]
        return bool(np.array_equal(self.parents, expected))

    @property
    def mirror_indices(self) -> np.ndarray:
        """(J,) index of each joint's mirror partner (itself for centre joints)."""
        return np.array([self._index.get(mirror_name(n), i) for i, n in enumerate(self.names)])

    def mirrored(self) -> "Skeleton":
        """Skeleton reflected through the YZ plane (x -> -x), sides swapped."""
        m = self.mirror_indices
        offsets = self.offsets[m] * np.array([-1.0, 1.0, 1.0])
        return Skeleton(self.names, self.parents, offsets)

    def with_offsets(self, offsets: np.ndarray) -> "Skeleton":
        return Skeleton(self.names, self.parents, offsets)

    def rest_positions(self) -> np.ndarray:
        """(J, 3) metres: joint positions in the rest pose (no rotation)."""
        pos = np.zeros((self.n_joints, 3))
        for j in range(1, self.n_joints):
            pos[j] = pos[self.parents[j]] + self.offsets[j]
        return pos

    def to_dict(self) -> dict:
        return {
            "names": list(self.names),
            "parents": self.parents.tolist(),
            "offsets": np.round(self.offsets, 6).tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Skeleton":
        return cls(tuple(d["names"]), np.asarray(d["parents"]), np.asarray(d["offsets"], dtype=float))


def canonical_skeleton(height_scale: float = 1.0) -> Skeleton:
    """The canonical rig in its T-pose rest, scaled by ``height_scale``."""
    rest = dict(_CENTRE_REST)
    for name, off in _LEFT_REST.items():
        rest[name] = off
        x, y, z = off
        rest[mirror_name(name)] = (-x, y, z)
    names = CANONICAL_JOINTS
    parents = [-1] + [names.index(CANONICAL_PARENTS[n]) for n in names[1:]]
    offsets = np.array([rest[n] for n in names]) * float(height_scale)
    return Skeleton(names, np.array(parents), offsets)
