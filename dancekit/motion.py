"""Motion: a skeleton animated by local joint rotations and a root path."""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from . import rotations as rot
from .errors import MotionFormatError
from .skeleton import Skeleton

MIRROR_QUAT = np.array([1.0, -1.0, -1.0, 1.0])  # reflect x: (x, y, z, w) -> (x, -y, -z, w)
MIRROR_VEC = np.array([-1.0, 1.0, 1.0])


@dataclass(frozen=True, eq=False)
class Motion:
    """An animated skeleton.

    Parameters
    ----------
    skeleton : Skeleton
    fps : float
        Frames per second.
    rotations : ndarray, (F, J, 4)
        Local joint rotations as unit quaternions (x, y, z, w), each relative
        to the parent's frame, applied on top of the rest offsets.
    root_translation : ndarray, (F, 3), metres
        World position of joint 0 (``Root``) per frame.
    source : dict
        Free-form provenance (file, importer, take name, ...).
    """

    skeleton: Skeleton
    fps: float
    rotations: np.ndarray
    root_translation: np.ndarray
    source: dict = field(default_factory=dict)

    def __post_init__(self):
        r = np.asarray(self.rotations, dtype=np.float64)
        t = np.asarray(self.root_translation, dtype=np.float64)
        J = self.skeleton.n_joints
        if r.ndim != 3 or r.shape[1:] != (J, 4):
            raise MotionFormatError(f"rotations must be (F, {J}, 4), got {r.shape}")
        if t.shape != (r.shape[0], 3):
            raise MotionFormatError(f"root_translation must be ({r.shape[0]}, 3), got {t.shape}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise MotionFormatError(f"fps must be positive, got {self.fps}")
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(t))):
            raise MotionFormatError("motion contains NaN or infinite values")
        norms = np.linalg.norm(r, axis=-1)
        if r.size and np.max(np.abs(norms - 1.0)) > 1e-12:  # leave unit input bit-exact
            r = rot.normalize(r)
        object.__setattr__(self, "rotations", r)
        object.__setattr__(self, "root_translation", t)
        object.__setattr__(self, "fps", float(self.fps))

    # -- sizes -----------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return self.rotations.shape[0]

    @property
    def duration(self) -> float:
        """Seconds from the first to one frame past the last."""
        return self.n_frames / self.fps

    @property
    def times(self) -> np.ndarray:
        """(F,) seconds of each frame."""
        return np.arange(self.n_frames) / self.fps

    # -- kinematics ------------------------------------------------------
    @cached_property
    def _fk(self) -> tuple[np.ndarray, np.ndarray]:
        return forward_kinematics(self.skeleton, self.rotations, self.root_translation)

    @property
    def positions(self) -> np.ndarray:
        """(F, J, 3) metres: world joint positions (forward kinematics)."""
        return self._fk[0]

    @property
    def global_rotations(self) -> np.ndarray:
        """(F, J, 4): world orientation of each joint."""
        return self._fk[1]

    # -- edits -------------------------------------------------------------
    def replace(self, **changes) -> "Motion":
        d = dict(skeleton=self.skeleton, fps=self.fps, rotations=self.rotations,
                 root_translation=self.root_translation, source=self.source)
        d.update(changes)
        return Motion(**d)

    def slice(self, start: int, stop: int) -> "Motion":
        """Frames ``start:stop``."""
        if not (0 <= start < stop <= self.n_frames):
            raise MotionFormatError(f"frame range {start}:{stop} outside 0:{self.n_frames}")
        return self.replace(rotations=self.rotations[start:stop],
                            root_translation=self.root_translation[start:stop])

    def mirrored(self) -> "Motion":
        """Left-right mirror through the YZ plane: x -> -x, sides swapped."""
        m = self.skeleton.mirror_indices
        return Motion(self.skeleton.mirrored(), self.fps,
                      self.rotations[:, m] * MIRROR_QUAT,
                      self.root_translation * MIRROR_VEC,
                      dict(self.source, mirrored=not self.source.get("mirrored", False)))

    def resampled(self, fps: float) -> "Motion":
        """The motion at another frame rate (slerp of rotations, linear root)."""
        last = (self.n_frames - 1) / self.fps  # seconds of the last frame
        return self.sample(np.arange(int(np.floor(last * fps + 1e-9)) + 1) / fps, fps)

    def sample(self, times_seconds: np.ndarray, fps: float | None = None) -> "Motion":
        """The motion at arbitrary ``times_seconds (T,)``, clamped to its span."""
        f = np.clip(np.asarray(times_seconds, dtype=float) * self.fps, 0, self.n_frames - 1)
        i0 = np.floor(f).astype(int)
        i1 = np.minimum(i0 + 1, self.n_frames - 1)
        a = (f - i0)
        q = rot.slerp(self.rotations[i0], self.rotations[i1], a[:, None])
        t = self.root_translation[i0] * (1 - a[:, None]) + self.root_translation[i1] * a[:, None]
        return self.replace(rotations=q, root_translation=t, fps=fps or self.fps)

    def to_npz_dict(self) -> dict:
        import json
        return {
            "fps": np.float64(self.fps),
            "rotations": self.rotations.astype(np.float32),
            "root_translation": self.root_translation.astype(np.float32),
            "skeleton": np.array(json.dumps(self.skeleton.to_dict())),
        }

    @classmethod
    def from_npz_dict(cls, d) -> "Motion":
        import json
        try:
            sk = Skeleton.from_dict(json.loads(str(d["skeleton"])))
            return cls(sk, float(d["fps"]), np.asarray(d["rotations"], dtype=float),
                       np.asarray(d["root_translation"], dtype=float))
        except KeyError as e:
            raise MotionFormatError(f"motion npz lacks array {e}") from None


def forward_kinematics(skeleton: Skeleton, rotations: np.ndarray, root_translation: np.ndarray):
    """World positions and orientations.

    Parameters
    ----------
    rotations : (F, J, 4) local unit quaternions
    root_translation : (F, 3) metres

    Returns
    -------
    positions : (F, J, 3) metres
    global_rotations : (F, J, 4)
    """
    F, J = rotations.shape[:2]
    pos = np.empty((F, J, 3))
    glob = np.empty((F, J, 4))
    pos[:, 0] = root_translation
    glob[:, 0] = rotations[:, 0]
    parents = skeleton.parents
    offsets = skeleton.offsets
    for j in range(1, J):
        p = parents[j]
        glob[:, j] = rot.multiply(glob[:, p], rotations[:, j])
        pos[:, j] = pos[:, p] + rot.apply(glob[:, p], offsets[j])
    return pos, glob


def mirror_positions(positions: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """Mirror world positions ``(F, J, 3)`` through x = 0 and swap sides."""
    return positions[:, skeleton.mirror_indices] * MIRROR_VEC
