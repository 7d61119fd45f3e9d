"""Importer for the Tang et al. 2018 dance layout (positions + music).

A take is a folder holding ``skeletons.json`` (``center`` (T, 3) and
``skeletons`` (T, 23, 3), centimetres, joints as offsets from the centre),
``config.json`` (the song span the dance covers, in 25 fps frames) and
``audio.mp3``. Positions become a canonical-rig Motion by
:func:`dancekit.retarget.motion_from_points`; which side is left is decided
from the data (the body's left is up x forward, forward from heel to toe).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dancekit.audio import load_audio
from dancekit.errors import MotionFormatError, require_file
from dancekit.hookspecs import hookimpl
from dancekit.plugins import Importer
from dancekit.retarget import motion_from_points
from dancekit.take import Take

NOMINAL_FPS = 25.0
N_POINTS = 23
# Point indices of the layout (the dataset's own drawing code).
HEAD = (0, 1)
PELVIS = 2
ARMS = ((3, 4, 5, 6), (12, 13, 14, 15))  # shoulder, elbow, wrist, hand
LEGS = ((7, 8, 9, 10, 11), (16, 17, 18, 19, 20))  # hip, knee, ankle, two foot points
EXTRA = (21, 22)
GENRES = {"W": "waltz", "R": "rumba", "C": "cha-cha", "T": "tango"}
#: What each point is, for messages (sides are decided later, from the data).
POINT_NAMES = ("head point 0", "head point 1", "pelvis",
               "arm A shoulder", "arm A elbow", "arm A wrist", "arm A hand",
               "leg A hip", "leg A knee", "leg A ankle", "leg A foot point 10", "leg A foot point 11",
               "arm B shoulder", "arm B elbow", "arm B wrist", "arm B hand",
               "leg B hip", "leg B knee", "leg B ankle", "leg B foot point 19", "leg B foot point 20",
               "extra point 21", "extra point 22")


def read_positions(folder: Path) -> tuple[np.ndarray, dict]:
    """World positions ``(T, 23, 3)`` metres and the config of a take folder."""
    sk_path = folder / "skeletons.json"
    if not sk_path.exists():
        raise MotionFormatError(f"{folder}: Tang take folder has no skeletons.json; "
                                "give a folder with skeletons.json, config.json and audio.mp3")
    try:
        d = json.loads(sk_path.read_text())
        skeletons = np.asarray(d["skeletons"], dtype=float)
        center = np.asarray(d["center"], dtype=float)
    except (ValueError, KeyError, TypeError) as e:
        raise MotionFormatError(f"{sk_path}: not a Tang skeletons file ({type(e).__name__}: {e}); "
                                "it needs 'center' (T, 3) and 'skeletons' (T, 23, 3)") from None
    if skeletons.ndim != 3 or skeletons.shape[1:] != (N_POINTS, 3) or center.shape != (len(skeletons), 3):
        raise MotionFormatError(f"{sk_path}: skeletons {skeletons.shape} and center {center.shape} "
                                f"do not match (T, {N_POINTS}, 3) and (T, 3)")
    if len(skeletons) < 2:
        raise MotionFormatError(f"{sk_path}: holds {len(skeletons)} frames; a take needs at least 2")
    config = {}
    if (folder / "config.json").exists():
        try:
            config = json.loads((folder / "config.json").read_text())
        except ValueError as e:
            raise MotionFormatError(f"{folder / 'config.json'}: not valid JSON ({e})") from None
    with np.errstate(invalid="ignore", over="ignore"):
        return (skeletons + center[:, None, :]) / 100.0, config


def layout_bones() -> list[tuple[int, int]]:
    """(parent, child) point pairs of the layout whose length a dancer keeps."""
    bones = []
    for hip, knee, ankle, f1, f2 in LEGS:
        bones += [(PELVIS, hip), (hip, knee), (knee, ankle), (ankle, f1), (ankle, f2)]
    for sh, el, wr, hand in ARMS:
        bones += [(PELVIS, sh), (sh, el), (el, wr), (wr, hand)]
    return bones


def repaired_positions(pos: np.ndarray, where: str) -> tuple[np.ndarray, dict]:
    """Short tracking dropouts filled (:mod:`dancekit.dropouts`); longer ones are an error."""
    from dancekit.dropouts import bad_points, repair_points

    bad = bad_points(pos, layout_bones())
    return repair_points(pos, bad, NOMINAL_FPS, names=[f"{n} (point {i})" for i, n in enumerate(POINT_NAMES)], where=where)


def label_points(pos: np.ndarray) -> tuple[dict, dict, tuple[str, ...], dict]:
    """Map the 23 points onto canonical joints and aux points, sides from the data.

    Returns ``points``, ``aux``, the derived (interpolated) joint names, and
    what was decided (which arm/leg/foot point is which).
    """
    def med_dist(a, b):
        return float(np.median(np.linalg.norm(pos[:, a] - pos[:, b], axis=-1)))

    # Toe = the foot point farther from the ankle (the ankle joins their midpoint).
    feet = []
    for hip, knee, ankle, f1, f2 in LEGS:
        toe, heel = (f1, f2) if med_dist(ankle, f1) > med_dist(ankle, f2) else (f2, f1)
        feet.append((hip, knee, ankle, toe, heel))
    hip_mid = 0.5 * (pos[:, LEGS[0][0]] + pos[:, LEGS[1][0]])
    sh_mid = 0.5 * (pos[:, ARMS[0][0]] + pos[:, ARMS[1][0]])
    up = sh_mid - hip_mid
    fwd = sum(pos[:, t] - pos[:, a] for _, _, a, t, _ in feet) * np.array([1.0, 0.0, 1.0])
    left = np.cross(up, fwd)

    def first_is_left(a, b):
        return float(np.median(np.sum((pos[:, a] - pos[:, b]) * left, axis=-1))) > 0

    legs = feet if first_is_left(feet[0][0], feet[1][0]) else feet[::-1]
    arms = ARMS if first_is_left(ARMS[0][0], ARMS[1][0]) else ARMS[::-1]
    head_l, head_r = HEAD if first_is_left(*HEAD) else HEAD[::-1]
    points, aux = {}, {}
    for side, (sh, el, wr, hand) in zip(("Left", "Right"), arms):
        points[side + "UpperArm"], points[side + "LowerArm"], points[side + "Hand"] = pos[:, sh], pos[:, el], pos[:, wr]
        aux[side + "HandTip"] = pos[:, hand]
        thumb = min(EXTRA, key=lambda e: med_dist(e, wr))
        aux[side + "Thumb"] = pos[:, thumb]
    for side, (hip, knee, ankle, toe, heel) in zip(("Left", "Right"), legs):
        points[side + "UpperLeg"], points[side + "LowerLeg"] = pos[:, hip], pos[:, knee]
        points[side + "Foot"], points[side + "Toes"] = pos[:, ankle], pos[:, toe]
        aux[side + "Heel"] = pos[:, heel]
    points["Hips"] = hip_mid
    points["Spine"] = pos[:, PELVIS]
    points["Neck"] = sh_mid
    points["Head"] = 0.5 * (pos[:, head_l] + pos[:, head_r])
    aux["HeadLeft"], aux["HeadRight"] = pos[:, head_l], pos[:, head_r]
    decided = {"left_arm_points": list(arms[0]), "left_leg_points": list(legs[0][:3]),
               "toe_points": [legs[0][3], legs[1][3]], "heel_points": [legs[0][4], legs[1][4]],
               "head_left_point": head_l}
    return points, aux, ("Hips", "Neck", "Head"), decided


def take_music(folder: Path) -> Path:
    """A take folder's music: ``audio.mp3`` (the layout's), else the one other ``audio.*``
    that :func:`dancekit.audio.load_audio` reads (``audio.wav``, ``audio.flac`` ...)."""
    from dancekit.audio import music_file_beside

    music = music_file_beside(folder / "audio", prefer="audio.mp3")
    if music is None:
        raise MotionFormatError(f"{folder}: Tang take folder has no audio.mp3 (or audio.wav, .flac, .ogg ...); "
                                "add it, or give the take with --motion-only")
    return music


class TangImporter(Importer):
    name = "tang"
    description = "Tang et al. 2018 take folders (skeletons.json + config.json + audio.mp3)"

    def claims(self, path: Path) -> bool:
        path = Path(path)
        return path.is_dir() and any((path / f).exists() for f in ("skeletons.json", "config.json"))

    def genre_hint(self, path) -> str | None:
        """The genre the folder name encodes (``DANCE_W_1`` -> waltz), or None."""
        parts = Path(path).name.split("_")
        return GENRES.get(parts[1]) if len(parts) > 2 and parts[0] == "DANCE" else None

    def read(self, path, with_audio: bool = True, sample_rate: int = 22050, **options) -> list[Take]:
        folder = require_file(path, "Tang take folder")
        pos, config = read_positions(folder)
        pos, repaired = repaired_positions(pos, str(folder / "skeletons.json"))
        points, aux, derived, decided = label_points(pos)
        motion, report = motion_from_points(points, NOMINAL_FPS, aux,
                                            source={"file": str(folder), "importer": self.name},
                                            derived=derived)
        report["labels"] = decided
        report["repaired"] = repaired
        try:
            start = float(config.get("start_position", 0)) / NOMINAL_FPS
        except (AttributeError, TypeError, ValueError):
            raise MotionFormatError(f"{folder / 'config.json'}: start_position must be a number of 25 fps "
                                    "frames, in an object like {\"start_position\": 0}") from None
        audio = None
        if with_audio:
            audio = load_audio(take_music(folder), sample_rate)
        genre = self.genre_hint(folder)
        return [Take(folder.name, motion, audio, genre=genre, time_offset=start,
                     report={"reconstruction": report, "config": config, "nominal_fps": NOMINAL_FPS,
                             "source_points": N_POINTS})]


@hookimpl
def dancekit_importers():
    return [TangImporter()]


@hookimpl
def dancekit_importer_for(path):
    imp = TangImporter()
    return imp if imp.claims(path) else None
