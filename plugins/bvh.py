"""BVH (Biovision Hierarchy) motion files: importer and exporter.

Reading
-------
:func:`parse_bvh` turns the text into a :class:`BvhFile` (the hierarchy as
arrays plus the MOTION values), :func:`bvh_forward_kinematics` gives world
positions of every joint and End Site, and :class:`BvhImporter` maps the
skeleton onto the canonical rig:

- a file whose skeleton *is* the canonical rig (same joint names and
  parents, e.g. what :class:`BvhExporter` writes) becomes a Motion directly
  from its rotations and offsets (exact round trip);
- any other skeleton is mapped by joint name (:data:`ALIASES`: the canonical
  names, CMU's ``hip/abdomen/chest/lShldr/...``, Mixamo's
  ``mixamorig:LeftUpLeg/...`` and other common spellings) and retargeted
  through world positions with :func:`dancekit.retarget.motion_from_points`.

BVH conventions honoured here: each joint's local transform is
``T(t) @ R`` where ``t`` is its OFFSET, with any position channels replacing
the matching offset components (so a root's position channels are its
position in the parent space), and ``R`` is the product of its rotation
channels *in the order listed*: ``Zrotation Xrotation Yrotation`` means
``R = Rz @ Rx @ Ry`` acting on column vectors. Angles are degrees. A joint
may carry any subset of the six channels in any order.

The parser is written here rather than taken from PyPI: the readers there
(``bvh`` 0.3 from 2017, ``bvhio`` on PyGLM and per-frame Python objects,
``pymo`` on pandas) either are unmaintained, are slow on 120 fps capture, or
do not report malformed files with the file name and a fix, which dancekit's
error contract needs.

Writing
-------
:class:`BvhExporter` writes any Motion (normally the canonical rig) with the
root on 6 channels (``Xposition Yposition Zposition Zrotation Xrotation
Yrotation``), every other joint on 3 rotation channels in ZXY order, End Sites
on the leaves, offsets and positions in metres, atomically.
"""
from __future__ import annotations

import json
import re
import warnings
from bisect import bisect_right
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dancekit import rotations as rot
from dancekit.errors import MotionFormatError, RigError, require_file
from dancekit.hookspecs import hookimpl
from dancekit.storage import write_atomic
from dancekit.motion import Motion
from dancekit.plugins import Exporter, Importer
from dancekit.skeleton import CANONICAL_JOINTS, CANONICAL_PARENTS, Skeleton
from dancekit.take import Take

CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
#: Bounds of what the parser represents: channels per joint, nesting depth, seconds per frame.
MAX_CHANNELS = 6
MAX_DEPTH = 256
MIN_FRAME_TIME_S = 1e-4
MAX_FRAME_TIME_S = 10.0
_CHANNEL_LOOKUP = {c.lower(): c for c in CHANNEL_NAMES}
_AXIS = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}

UNIT_SCALES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
EXPORT_ROTATION_ORDER = "ZXY"
HEAD_TIP_M = 0.1  # metres above the head joint, in its rest frame, when the file has no head tip
END_SITE = " End Site"  # suffix of an End Site's name: "lFoot End Site" (cannot clash with a joint)

REQUIRED_POINTS = (
    "Hips", "LeftUpperLeg", "RightUpperLeg", "LeftLowerLeg", "RightLowerLeg", "LeftFoot", "RightFoot",
    "LeftToes", "RightToes", "LeftUpperArm", "RightUpperArm", "LeftLowerArm", "RightLowerArm",
    "LeftHand", "RightHand", "Neck", "Head",
)
OPTIONAL_POINTS = ("Spine", "Chest", "UpperChest", "LeftShoulder", "RightShoulder")
AUX_POINTS = ("LeftHandTip", "RightHandTip", "LeftThumb", "RightThumb", "HeadTip", "HeadLeft", "HeadRight",
              "LeftHeel", "RightHeel")
MAPPABLE = frozenset(REQUIRED_POINTS + OPTIONAL_POINTS + AUX_POINTS)


# -- the name-alias table ---------------------------------------------------
def normalize_joint_name(name: str) -> str:
    """Lower-case joint name without namespace (``mixamorig:``) or separators."""
    name = re.split(r"[:|]", name)[-1]
    name = re.sub(r"[\s_\-.]", "", name).lower()
    return re.sub(r"^bip\d*", "", name)  # 3ds Max Biped: "Bip01 L Thigh" -> "lthigh"


_CENTRE_ALIASES = {
    "Hips": ("hips", "hip", "pelvis"),
    "Spine": ("spine", "abdomen", "lowerback", "spine0"),
    "Chest": ("chest", "spine1", "thorax"),
    "UpperChest": ("upperchest", "spine2", "chest2"),
    "Neck": ("neck",),
    "Head": ("head",),
    "HeadTip": ("headtop", "headtopend", "headend"),
}
# Side-less stems of sided joints; each is matched with a left/right prefix or suffix
# (LeftArm, lShldr, upperarm_l, Arm.L, ...). None: known but not part of the rig.
_SIDED_ALIASES = {
    "Shoulder": ("shoulder", "collar", "clavicle"),
    "UpperArm": ("upperarm", "shldr", "arm", "uparm"),
    "LowerArm": ("lowerarm", "forearm", "lowarm", "elbow"),
    "Hand": ("hand", "wrist"),
    "UpperLeg": ("upperleg", "thigh", "upleg"),
    "LowerLeg": ("lowerleg", "shin", "leg", "lowleg", "calf", "knee"),
    "Foot": ("foot", "ankle"),
    "Toes": ("toes", "toe", "toebase", "toe0", "ball"),
    "Heel": ("heel",),
    "HandTip": ("mid1", "handmiddle1", "middle1", "handtip"),
    "Thumb": ("thumb1", "handthumb1"),
    "Eye": ("eye",),
    None: ("buttock", "hipjoint"),
}


def _alias_table() -> dict[str, str | None]:
    table: dict[str, str | None] = {}
    for canon, names in _CENTRE_ALIASES.items():
        for n in names:
            table[n] = canon
    for stem, names in _SIDED_ALIASES.items():
        for side, short in (("Left", "l"), ("Right", "r")):
            if stem is None:
                canon = None
            elif stem == "Eye":
                canon = "Head" + side
            else:
                canon = side + stem
            for n in names:
                for key in (side.lower() + n, short + n, n + short, n + side.lower()):
                    table.setdefault(key, canon)
    return table


ALIASES: dict[str, str | None] = _alias_table()
"""Normalized source joint name -> canonical joint or aux point (None: skip)."""


# -- the parsed file ----------------------------------------------------------
@dataclass(frozen=True, eq=False)
class BvhFile:
    """A parsed BVH file, in the file's own units.

    Parameters
    ----------
    names : tuple of str, (N,)
        Joint names, End Sites named ``"<parent> End Site"``; parents first.
    parents : ndarray of int, (N,)
        Parent index, -1 for the root.
    offsets : ndarray, (N, 3), file units
        OFFSET of each node in its parent's frame.
    channels : tuple of tuple of str, (N,)
        Channel names per node in file order (End Sites have none).
    is_end_site : ndarray of bool, (N,)
    frame_time : float, seconds
    frame_time_text : str
        The Frame Time as written (its decimals bound its precision).
    values : ndarray, (F, C)
        MOTION values, C = total channel count, file order.
    path : str
    """

    names: tuple
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple
    is_end_site: np.ndarray
    frame_time: float
    frame_time_text: str
    values: np.ndarray
    path: str = "<string>"

    @property
    def n_frames(self) -> int:
        return self.values.shape[0]

    @property
    def fps(self) -> float:
        """Frames per second; snapped to an integer when the written Frame Time allows it."""
        fps = 1.0 / self.frame_time
        decimals = len(self.frame_time_text.split(".")[1]) if "." in self.frame_time_text else 0
        if "e" not in self.frame_time_text.lower() and round(fps) > 0:
            tol = 0.5 * 10.0 ** -decimals + 1e-12
            if abs(self.frame_time - 1.0 / round(fps)) <= tol:
                return float(round(fps))
        return fps

    @property
    def joint_names(self) -> list[str]:
        """Names of the joints proper (End Sites excluded)."""
        return [n for n, e in zip(self.names, self.is_end_site) if not e]

    @property
    def channel_starts(self) -> np.ndarray:
        """(N,) column of each node's first channel in ``values``."""
        counts = np.array([len(c) for c in self.channels])
        return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(int)

    def rest_positions(self) -> np.ndarray:
        """(N, 3) file units: node positions with all channels at zero offsets/angles."""
        pos = np.zeros((len(self.names), 3))
        for j in range(1, len(self.names)):
            pos[j] = pos[self.parents[j]] + self.offsets[j]
        return pos


# -- parsing -----------------------------------------------------------------
class _Tokens:
    """Whitespace/brace tokens of the HIERARCHY text with line numbers."""

    def __init__(self, text: str, path: str):
        self.path = path
        self.items = [(m.group(0), m.start()) for m in re.finditer(r"[{}]|[^\s{}]+", text)]
        self.newlines = [m.start() for m in re.finditer("\n", text)]
        self.i = 0

    def line(self, k: int | None = None) -> int:
        k = self.i if k is None else k
        pos = self.items[min(k, len(self.items) - 1)][1] if self.items else 0
        return bisect_right(self.newlines, pos) + 1

    def fail(self, problem: str, k: int | None = None):
        raise MotionFormatError(
            f"{self.path}: bad BVH hierarchy at line {self.line(k)}: {problem}; "
            "fix the HIERARCHY section (each JOINT/End Site needs '{', OFFSET x y z, "
            "CHANNELS n names..., children, '}') or re-export the file")

    def peek(self) -> str | None:
        return self.items[self.i][0] if self.i < len(self.items) else None

    def take(self, what: str = "a token") -> str:
        if self.i >= len(self.items):
            self.fail(f"file ends where {what} was expected")
        tok = self.items[self.i][0]
        self.i += 1
        return tok

    def expect(self, word: str) -> None:
        tok = self.take(repr(word))
        if tok != word:
            self.fail(f"expected {word!r}, found {tok!r}", self.i - 1)

    def number(self, what: str) -> float:
        tok = self.take(what)
        try:
            v = float(tok)
        except ValueError:
            self.fail(f"expected a number for {what}, found {tok!r}", self.i - 1)
        if not np.isfinite(v):
            self.fail(f"{what} is {tok!r}; offsets must be finite numbers", self.i - 1)
        return v


def _parse_hierarchy(text: str, path: str):
    tk = _Tokens(text, path)
    tk.expect("HIERARCHY")
    tk.expect("ROOT")
    names: list[str] = []
    parents: list[int] = []
    offsets: list[tuple] = []
    channels: list[tuple] = []
    end: list[bool] = []

    def node(name: str, parent: int, is_end: bool, depth: int = 0) -> None:
        if depth > MAX_DEPTH:
            tk.fail(f"the joint chain is deeper than {MAX_DEPTH} joints at {name!r}; no body has such a chain "
                    "(a missing '}' nests the joints that follow)", tk.i - 1)
        j = len(names)
        if name in names:
            tk.fail(f"joint name {name!r} is used twice; joint names must be unique", tk.i - 1)
        names.append(name)
        parents.append(parent)
        end.append(is_end)
        tk.expect("{")
        tk.expect("OFFSET")
        offsets.append(tuple(tk.number(f"OFFSET {a} of {name!r}") for a in "xyz"))
        chans: tuple = ()
        if not is_end:
            if tk.peek() != "CHANNELS":
                tk.fail(f"joint {name!r} has no CHANNELS line after its OFFSET")
            tk.take()
            count_tok = tk.take("the channel count")
            if not re.fullmatch(r"[0-9]{1,3}", count_tok):  # ASCII digits: str.isdigit() takes '³'
                tk.fail(f"channel count of {name!r} is {count_tok!r}, not a whole number", tk.i - 1)
            if int(count_tok) > MAX_CHANNELS:
                tk.fail(f"joint {name!r} has {int(count_tok)} channels; a BVH joint has at most {MAX_CHANNELS} "
                        "(3 positions, 3 rotations)", tk.i - 1)
            chans_list = []
            for _ in range(int(count_tok)):
                raw = tk.take(f"a channel name of {name!r}")
                c = _CHANNEL_LOOKUP.get(raw.lower())
                if c is None:
                    raise MotionFormatError(
                        f"{path}: unknown BVH channel name {raw!r} on joint {name!r} (line {tk.line(tk.i - 1)}); "
                        f"valid channels are {', '.join(CHANNEL_NAMES)}; fix the CHANNELS line or check the "
                        "channel count")
                chans_list.append(c)
            chans = tuple(chans_list)
        channels.append(chans)
        while True:
            tok = tk.take("'}' or a child JOINT")
            if tok == "}":
                return
            if is_end:
                tk.fail(f"End Site of {names[parent]!r} has {tok!r} where only OFFSET and '}}' may be", tk.i - 1)
            if tok == "JOINT":
                node(tk.take("a joint name"), j, False, depth + 1)
            elif tok == "End":
                tk.expect("Site")
                node(name + END_SITE, j, True, depth + 1)
            else:
                tk.fail(f"unexpected {tok!r} inside joint {name!r}", tk.i - 1)

    node(tk.take("the root joint name"), -1, False)
    if tk.peek() is not None:
        tk.fail(f"unexpected {tk.peek()!r} after the root joint's closing brace "
                "(only one ROOT per file is supported)")
    return (tuple(names), np.array(parents, dtype=np.int64), np.array(offsets, dtype=float).reshape(-1, 3),
            tuple(channels), np.array(end, dtype=bool))


def parse_bvh(text: str, path: str = "<string>") -> BvhFile:
    """Parse BVH text.

    Parameters
    ----------
    text : str
        Whole file contents.
    path : str
        Used in error messages.

    Returns
    -------
    BvhFile

    Raises
    ------
    MotionFormatError
        Bad hierarchy syntax, unknown channel name, missing or bad MOTION
        header, zero frames, fewer frame lines than ``Frames:`` says, a line
        with the wrong number of values, non-numeric or NaN/infinite values.
    """
    m = re.search(r"^\s*MOTION\s*$", text, flags=re.MULTILINE)
    if m is None:
        raise MotionFormatError(f"{path}: no MOTION section; a BVH file needs HIERARCHY then MOTION "
                                "with Frames: and Frame Time: lines; re-export the file")
    names, parents, offsets, channels, is_end = _parse_hierarchy(text[:m.start()], path)
    hier_lines = text[:m.start()].count("\n")
    lines = text[m.end():].split("\n")
    # Header: "Frames: N" and "Frame Time: t" on the first non-empty lines.
    header: list[tuple[int, str]] = []
    k = 0
    while k < len(lines) and len(header) < 2:
        if lines[k].strip():
            header.append((k, lines[k].strip()))
        k += 1
    frames_m = re.fullmatch(r"Frames:\s*(\S+)", header[0][1]) if header else None
    time_m = re.fullmatch(r"Frame\s+Time:\s*(\S+)", header[1][1]) if len(header) > 1 else None
    if frames_m is None or time_m is None:
        raise MotionFormatError(f"{path}: MOTION section must start with 'Frames: N' and 'Frame Time: "
                                "seconds' lines; fix the header or re-export the file")
    try:
        n_frames = int(frames_m.group(1))
        frame_time = float(time_m.group(1))
    except ValueError:
        raise MotionFormatError(f"{path}: bad MOTION header ({header[0][1]!r}, {header[1][1]!r}); "
                                "Frames must be a whole number and Frame Time seconds") from None
    if n_frames <= 0:
        raise MotionFormatError(f"{path}: the file has zero frames (Frames: {n_frames}); "
                                "export the take with its motion, not only the skeleton")
    if not (np.isfinite(frame_time) and MIN_FRAME_TIME_S <= frame_time <= MAX_FRAME_TIME_S):
        written = time_m.group(1) if len(time_m.group(1)) <= 24 else time_m.group(1)[:20] + "..."
        raise MotionFormatError(f"{path}: Frame Time is {written} s; it must be seconds per frame between "
                                f"{MIN_FRAME_TIME_S:g} and {MAX_FRAME_TIME_S:g} (1/fps: {1 / MAX_FRAME_TIME_S:g}-"
                                f"{1 / MIN_FRAME_TIME_S:g} fps); fix the header")
    n_channels = sum(len(c) for c in channels)
    first_line = hier_lines + 1 + k + 1  # 1-based file line of data line 0
    data = [(i, ln) for i, ln in enumerate(lines[k:]) if ln.strip()]
    if len(data) < n_frames:
        raise MotionFormatError(
            f"{path}: MOTION section cut short: 'Frames: {n_frames}' but only {len(data)} frame lines; "
            "the file was probably truncated: re-export or re-download it, or set Frames to the real count")
    data = data[:n_frames]
    split = [ln.split() for _, ln in data]
    counts = np.fromiter((len(s) for s in split), dtype=np.int64, count=len(split))
    bad = np.flatnonzero(counts != n_channels)
    if bad.size:
        i = int(bad[0])
        short = "cut short" if counts[i] < n_channels else "too long"
        raise MotionFormatError(
            f"{path}: MOTION frame {i} (line {first_line + data[i][0]}) is {short}: {counts[i]} values where "
            f"the hierarchy has {n_channels} channels; the file is truncated or its CHANNELS lines disagree "
            "with the data: re-export it")
    column_names = [f"{ch} of {names[j]!r}" for j, chans in enumerate(channels) for ch in chans]
    try:
        values = np.array([v for s in split for v in s], dtype=float).reshape(n_frames, n_channels)
    except ValueError:
        f, c = next((f, c) for f, s in enumerate(split) for c, v in enumerate(s) if not _is_number(v))
        raise MotionFormatError(
            f"{path}: MOTION frame {f} (line {first_line + data[f][0]}) holds {split[f][c]!r} in "
            f"{column_names[c]}, not a number; fix or re-export the file") from None
    if not np.all(np.isfinite(values)):
        f, c = np.argwhere(~np.isfinite(values))[0]
        raise MotionFormatError(
            f"{path}: MOTION frame {f} (line {first_line + data[f][0]}) has a NaN or infinite value in "
            f"{column_names[c]}; fill the gap in the capture (interpolate) and re-export")
    return BvhFile(names, parents, offsets, channels, is_end, frame_time, time_m.group(1), values, path)


def _is_number(token: str) -> bool:
    try:
        float(token)
        return True
    except ValueError:
        return False


def repaired_file(bvh: BvhFile) -> tuple[BvhFile, dict | None]:
    """``bvh`` with its dropout frames (every channel 0) filled from the frames around
    them (:func:`dancekit.dropouts.repair_channels`), and the repair report (None: none
    found). A run longer than :data:`dancekit.dropouts.MAX_GAP_S` is an error naming it."""
    from dataclasses import replace

    from dancekit.dropouts import dropout_frames, repair_channels

    bad = dropout_frames(bvh.values)
    if not bad.any():
        return bvh, None
    angles = np.array([c.endswith("rotation") for chans in bvh.channels for c in chans], dtype=bool)
    values, report = repair_channels(bvh.values, bad, bvh.fps, angles, where=bvh.path)
    return replace(bvh, values=values), report


def read_bvh(path) -> BvhFile:
    """Read and parse a BVH file (see :func:`parse_bvh`)."""
    p = require_file(path, "BVH file")
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except IsADirectoryError:
        raise MotionFormatError(f"{p}: is a folder, not a BVH file") from None
    return parse_bvh(text, str(p))


# -- kinematics ----------------------------------------------------------------
def channel_rotation(channels: tuple, angles_degrees: np.ndarray) -> np.ndarray:
    """Local rotation of one joint from its channels.

    Parameters
    ----------
    channels : tuple of str, (C,)
        The joint's channel names in file order.
    angles_degrees : ndarray, (F, C)
        The joint's channel values (position channels are ignored here).

    Returns
    -------
    ndarray, (F, 4)
        Unit quaternions of ``R = R_c1 @ R_c2 @ ...`` over the rotation
        channels in the order listed.
    """
    F = angles_degrees.shape[0]
    q = np.tile(rot.IDENTITY, (F, 1))
    for c, name in enumerate(channels):
        if name.endswith("rotation"):
            half = 0.5 * np.deg2rad(angles_degrees[:, c])
            qc = np.zeros((F, 4))
            qc[:, :3] = np.sin(half)[:, None] * _AXIS[name[0]]
            qc[:, 3] = np.cos(half)
            q = rot.multiply(q, qc)
    return q


def bvh_local_transforms(bvh: BvhFile, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame local translations and rotations of every node.

    Returns
    -------
    translations : ndarray, (F, N, 3), file units x ``scale``
        OFFSET with position channels replacing the matching components.
    rotations : ndarray, (F, N, 4)
        Local unit quaternions (identity for End Sites).
    """
    F, N = bvh.n_frames, len(bvh.names)
    trans = np.broadcast_to(bvh.offsets * scale, (F, N, 3)).copy()
    quats = np.empty((F, N, 4))
    starts = bvh.channel_starts
    for j, chans in enumerate(bvh.channels):
        block = bvh.values[:, starts[j]:starts[j] + len(chans)]
        quats[:, j] = channel_rotation(chans, block)
        for c, name in enumerate(chans):
            if name.endswith("position"):
                trans[:, j, "XYZ".index(name[0])] = block[:, c] * scale
    return trans, quats


def bvh_forward_kinematics(bvh: BvhFile, scale: float = 1.0, return_rotations: bool = False):
    """World positions of every joint and End Site.

    Parameters
    ----------
    bvh : BvhFile
    scale : float
        Metres per file unit.
    return_rotations : bool
        Also return the world orientations.

    Returns
    -------
    positions : ndarray, (F, N, 3), metres (file units x ``scale``)
    global_rotations : ndarray, (F, N, 4), only with ``return_rotations``
    """
    trans, quats = bvh_local_transforms(bvh, scale)
    F, N = quats.shape[:2]
    pos = np.empty((F, N, 3))
    glob = np.empty((F, N, 4))
    pos[:, 0] = trans[:, 0]
    glob[:, 0] = quats[:, 0]
    for j in range(1, N):
        p = bvh.parents[j]
        glob[:, j] = rot.multiply(glob[:, p], quats[:, j])
        pos[:, j] = pos[:, p] + rot.apply(glob[:, p], trans[:, j])
    return (pos, glob) if return_rotations else pos


def detect_unit_scale(bvh: BvhFile) -> tuple[str, float]:
    """Guess the file's length unit from the rest skeleton's size.

    A person is 1.5-2 m tall: the largest extent of the rest pose (height
    or arm span) is compared on a log scale against metres and centimetres;
    above 10 file units the file is taken to be in centimetres.

    Returns
    -------
    unit : ``"m"`` or ``"cm"``
    scale : float, metres per file unit
    """
    rest = bvh.rest_positions()
    extent = float(np.max(np.ptp(rest, axis=0))) if len(rest) > 1 else 0.0
    return ("cm", 0.01) if extent > 10.0 else ("m", 1.0)


# -- mapping onto the canonical rig --------------------------------------------
def auto_mapping(bvh: BvhFile) -> dict[str, str | None]:
    """Source node name -> canonical joint / aux point (or None) by :data:`ALIASES`.

    When two source joints claim the same target, the first in file order
    keeps it. A foot's End Site becomes the toes, a head's End Site the head
    tip, and a hand's End Site the hand tip, when nothing else claimed them.
    """
    mapping: dict[str, str | None] = {}
    taken: set[str] = set()
    for n, e in zip(bvh.names, bvh.is_end_site):
        target = None if e else ALIASES.get(normalize_joint_name(n))
        if target in taken:
            target = None
        if target is not None:
            taken.add(target)
        mapping[n] = target
    _map_end_sites(bvh, mapping)
    return mapping


def _map_end_sites(bvh: BvhFile, mapping: dict) -> None:
    fill = {"Foot": "Toes", "Hand": "HandTip"}
    taken = {v for v in mapping.values() if v}
    for j in np.flatnonzero(bvh.is_end_site):
        parent_target = mapping.get(bvh.names[bvh.parents[j]])
        target = None
        if parent_target == "Head":
            target = "HeadTip"
        elif parent_target:
            for side in ("Left", "Right"):
                for stem, tip in fill.items():
                    if parent_target == side + stem:
                        target = side + tip
        if target is not None and target not in taken and mapping.get(bvh.names[j]) is None:
            mapping[bvh.names[j]] = target
            taken.add(target)


def resolve_mapping(bvh: BvhFile, override: dict | None = None) -> dict[str, str | None]:
    """The automatic mapping with the user's ``override`` (source -> target or None) on top."""
    mapping = {n: None for n in bvh.names}
    auto = auto_mapping(bvh)
    if not override:
        return auto
    unknown = [k for k in override if k not in mapping]
    if unknown:
        raise RigError(f"{bvh.path}: mapping names source joints not in the file: {', '.join(unknown)}; "
                       f"the file's joints are {', '.join(bvh.names)}")
    bad = [f"{k}->{v}" for k, v in override.items() if v is not None and v not in MAPPABLE]
    if bad:
        raise RigError(f"{bvh.path}: mapping targets unknown: {', '.join(bad)}; targets must be one of "
                       f"{', '.join(sorted(MAPPABLE))} or None")
    claimed = {v for v in override.values() if v is not None}
    for k, v in auto.items():
        if k not in override:
            mapping[k] = None if v in claimed else v
    mapping.update(override)
    _map_end_sites(bvh, mapping)
    return mapping


def _is_canonical_file(bvh: BvhFile) -> bool:
    joints = [j for j in range(len(bvh.names)) if not bvh.is_end_site[j]]
    names = [bvh.names[j] for j in joints]
    if sorted(names) != sorted(CANONICAL_JOINTS):
        return False
    for j in joints:
        p = bvh.parents[j]
        if (bvh.names[p] if p >= 0 else None) != CANONICAL_PARENTS[bvh.names[j]]:
            return False
        if j != 0 and any(c.endswith("position") for c in bvh.channels[j]):
            return False  # a translating non-root joint: the canonical Motion cannot hold it
    return True


def _canonical_motion(bvh: BvhFile, scale: float, fps: float, source: dict) -> Motion:
    trans, quats = bvh_local_transforms(bvh, scale)
    order = [bvh.names.index(n) for n in CANONICAL_JOINTS]
    parents = [-1] + [CANONICAL_JOINTS.index(CANONICAL_PARENTS[n]) for n in CANONICAL_JOINTS[1:]]
    offsets = bvh.offsets[order] * scale
    offsets[0] = 0.0
    skeleton = Skeleton(CANONICAL_JOINTS, np.array(parents), offsets)
    return Motion(skeleton, fps, quats[:, order], trans[:, order[0]], source)


def _error_figures(a: np.ndarray, b: np.ndarray) -> dict:
    e = np.linalg.norm(a - b, axis=-1).ravel()
    return {"mean_error_m": float(e.mean()), "p99_error_m": float(np.percentile(e, 99)),
            "max_error_m": float(e.max())}


def music_beside(path) -> Path | None:
    """The music a BVH take was danced to: the audio file beside it with the same stem
    (``take.bvh`` + ``take.wav``, any of :data:`dancekit.audio.AUDIO_SUFFIXES`, any case),
    or None; :class:`MotionFormatError` for more than one such file
    (:func:`dancekit.audio.music_file_beside`)."""
    from dancekit.audio import music_file_beside

    return music_file_beside(Path(path))


class BvhImporter(Importer):
    """Reads ``*.bvh`` files into one Take each (genre None). A take danced to music has
    its music beside it under the same stem (:func:`music_beside`: ``salsa_01.bvh`` +
    ``salsa_01.wav``); its clock starts as the identity (motion and music start
    together) and build-pack estimates the drift and offset (:mod:`dancekit.sync`)."""

    name = "bvh"
    description = "Biovision BVH motion capture (any channels, cm or m), mapped onto the canonical rig"

    def claims(self, path) -> bool:
        p = Path(path)
        return p.suffix.lower() == ".bvh" and p.is_file()

    def read(self, path, units: str = "auto", fps: float | None = None,
             mapping: dict | None = None, with_audio: bool = True, sample_rate: int = 22050,
             **options) -> list[Take]:
        """Read one BVH file, and the music beside it (:func:`music_beside`) unless
        ``with_audio`` is False (resampled to ``sample_rate`` Hz).

        Parameters
        ----------
        path : path-like
        units : ``"auto"``, ``"m"``, ``"cm"`` (also ``"mm"``, ``"in"``)
            Length unit of the file; ``"auto"`` guesses from the rest
            skeleton's size (:func:`detect_unit_scale`). Output is metres.
        fps : float, optional
            Resample the motion to this frame rate (default: the file's).
        mapping : dict of str -> str or None, optional
            Source joint (or ``"<joint> End Site"``) -> canonical joint or aux
            point, overriding the name-alias table; None drops a joint.

        Returns
        -------
        list of one Take; ``report`` holds ``source_joints``, ``end_sites``,
        ``mapping``, ``units``, ``unit_scale``, ``rest_extent_m``,
        ``direct`` (canonical skeleton read as is) and ``reconstruction``
        (error figures of the canonical motion against the file's FK).
        """
        bvh, repaired = repaired_file(read_bvh(path))
        if units == "auto":
            unit, scale = detect_unit_scale(bvh)
        elif units in UNIT_SCALES:
            unit, scale = units, UNIT_SCALES[units]
        else:
            from dancekit.errors import ArgumentError
            raise ArgumentError(f"units must be 'auto' or one of {', '.join(UNIT_SCALES)}, got {units!r}")
        src_fps = bvh.fps
        p = Path(bvh.path)
        source = {"file": str(p), "importer": "bvh", "format": "bvh", "units": unit}
        positions, world_rot = bvh_forward_kinematics(bvh, scale, return_rotations=True)
        rest = bvh.rest_positions() * scale
        report: dict = {
            "format": "bvh",
            "frames": bvh.n_frames,
            "fps": src_fps,
            "frame_time_s": bvh.frame_time,
            "source_joints": bvh.joint_names,
            "end_sites": [n for n, e in zip(bvh.names, bvh.is_end_site) if e],
            "units": unit,
            "unit_scale": scale,
            "rest_extent_m": float(np.max(np.ptp(rest, axis=0))) if len(rest) > 1 else 0.0,
        }
        if repaired is not None:
            report["repaired"] = repaired
        if not mapping and _is_canonical_file(bvh):
            motion = _canonical_motion(bvh, scale, src_fps, source)
            order = [bvh.names.index(n) for n in CANONICAL_JOINTS]
            report["direct"] = True
            report["mapping"] = {n: (None if e else n) for n, e in zip(bvh.names, bvh.is_end_site)}
            report["reconstruction"] = _error_figures(motion.positions, positions[:, order])
        else:
            full = resolve_mapping(bvh, mapping)
            report["direct"] = False
            report["mapping"] = {n: full[n] for n in bvh.names}
            targets = {v: k for k, v in full.items() if v is not None}
            missing = [k for k in REQUIRED_POINTS if k not in targets]
            if missing:
                raise RigError(
                    f"{p}: cannot map the skeleton onto the canonical rig: no source joint for "
                    f"{', '.join(missing)}; rename those joints in the file or pass mapping="
                    "{'<source joint>': '<canonical joint>', ...} to the importer "
                    f"(source joints: {', '.join(bvh.joint_names)})")
            idx = {n: i for i, n in enumerate(bvh.names)}
            points = {t: positions[:, idx[s]] for t, s in targets.items()
                      if t in REQUIRED_POINTS or t in OPTIONAL_POINTS}
            aux = {t: positions[:, idx[s]] for t, s in targets.items() if t in AUX_POINTS}
            if "HeadTip" not in aux:
                # The head's own up axis (+Y of its rest frame, 0.1 m) fixes the head's
                # orientation; the neck-to-head line alone tilts it by the head's nod.
                h = idx[targets["Head"]]
                aux["HeadTip"] = positions[:, h] + rot.apply(world_rot[:, h], np.array([0.0, HEAD_TIP_M, 0.0]))
                report["derived_aux"] = ["HeadTip"]
            from dancekit.retarget import motion_from_points
            motion, rec = motion_from_points(points, src_fps, aux=aux, source=source)
            report["reconstruction"] = rec
        if fps is not None and float(fps) != motion.fps:
            motion = motion.resampled(float(fps))
            report["resampled_fps"] = float(fps)
        audio = None
        music = music_beside(p) if with_audio else None
        if music is not None:
            from dancekit.audio import load_audio

            audio = load_audio(music, sample_rate)
            report["music_file"] = str(music)
        return [Take(name=p.stem, motion=motion, audio=audio, genre=None, report=report)]


# -- writing -----------------------------------------------------------------
def _end_site_offset(skeleton: Skeleton, j: int) -> np.ndarray:
    """A short tip beyond leaf ``j``: along its bone, forward for toes (metres)."""
    off = skeleton.offsets[j]
    length = float(np.linalg.norm(off))
    if skeleton.names[j].endswith("Toes"):
        return np.array([0.0, 0.0, max(0.5 * length, 0.02)])
    if length < 1e-9:
        return np.array([0.0, 0.05, 0.0])
    return 0.5 * off


def bvh_text(motion: Motion) -> str:
    """BVH text of ``motion``: root 6 channels, others ZXY rotations, metres."""
    sk = motion.skeleton
    order = EXPORT_ROTATION_ORDER
    rot_channels = " ".join(f"{a}rotation" for a in order)
    out = ["HIERARCHY"]

    def fmt(v) -> str:
        return " ".join(f"{x:.6f}" for x in v)

    def emit(j: int, depth: int) -> None:
        ind = "\t" * depth
        if j == 0:
            out.append(f"ROOT {sk.names[0]}")
            out.append("{")
            out.append(f"\tOFFSET {fmt((0.0, 0.0, 0.0))}")
            out.append(f"\tCHANNELS 6 Xposition Yposition Zposition {rot_channels}")
        else:
            out.append(f"{ind}JOINT {sk.names[j]}")
            out.append(f"{ind}{{")
            out.append(f"{ind}\tOFFSET {fmt(sk.offsets[j])}")
            out.append(f"{ind}\tCHANNELS 3 {rot_channels}")
        kids = sk.children(j)
        for c in kids:
            emit(c, depth + 1)
        if not kids:
            out.append(f"{ind}\tEnd Site")
            out.append(f"{ind}\t{{")
            out.append(f"{ind}\t\tOFFSET {fmt(_end_site_offset(sk, j))}")
            out.append(f"{ind}\t}}")
        out.append(f"{ind}}}")

    emit(0, 0)
    # Channel columns follow the depth-first order of the hierarchy above.
    dfs: list[int] = []
    stack = [0]
    while stack:
        j = stack.pop()
        dfs.append(j)
        stack.extend(reversed(sk.children(j)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gimbal-lock notices: the angles still compose exactly
        angles = np.rad2deg(rot.to_euler(order, motion.rotations[:, dfs]))
    data = np.concatenate([motion.root_translation, angles.reshape(motion.n_frames, -1)], axis=1)
    out.append("MOTION")
    out.append(f"Frames: {motion.n_frames}")
    out.append(f"Frame Time: {1.0 / motion.fps:.10f}")
    body = "\n".join(" ".join(row) for row in np.char.mod("%.6f", data))
    return "\n".join(out) + "\n" + body + "\n"


class BvhExporter(Exporter):
    """Writes a Motion as BVH (canonical rig, metres, ZXY rotations)."""

    name = "bvh"
    extensions = (".bvh",)
    description = "Biovision BVH: root 6 channels, joints 3 rotation channels (ZXY), offsets in metres"

    def write(self, motion: Motion, path, markers: dict | None = None, fps: float | None = None,
              **options) -> Path:
        """Write ``motion`` to ``path`` atomically.

        Parameters
        ----------
        motion : Motion
        path : path-like, the ``.bvh`` file
        markers : dict, optional
            Beat markers; written beside the clip as ``<clip>.beats.json``.
        fps : float, optional
            Frame rate of the file (the motion is resampled); default its own.

        Returns
        -------
        Path of the BVH file.
        """
        path = Path(path)
        if not path.parent.exists():
            from dancekit.errors import InputNotFoundError
            raise InputNotFoundError(f"{path.parent}: no such folder for the BVH clip; create it first")
        if fps is not None and float(fps) != motion.fps:
            motion = motion.resampled(float(fps))
        write_atomic(path, bvh_text(motion))
        if markers is not None:
            side = path.with_name(path.stem + ".beats.json")
            write_atomic(side, json.dumps(markers, indent=1, default=_json_default))
        return path


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"cannot write {type(o).__name__} into beat markers JSON")


@hookimpl
def dancekit_importers():
    return [BvhImporter()]


@hookimpl
def dancekit_importer_for(path):
    imp = BvhImporter()
    return imp if imp.claims(path) else None


@hookimpl
def dancekit_exporters():
    return [BvhExporter()]
