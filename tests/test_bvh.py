"""BVH importer and exporter: parsing, kinematics, units, errors, mapping, round trip, real data."""
from __future__ import annotations

import json
import re
import time

import numpy as np
import pytest

from dancekit import rotations as rot
from dancekit.errors import MotionFormatError, RigError
from dancekit.motion import Motion
from dancekit.skeleton import CANONICAL_JOINTS, canonical_skeleton
from dancekit_plugins.bvh import (
    ALIASES, REQUIRED_POINTS, BvhExporter, auto_mapping, normalize_joint_name, BvhImporter, bvh_forward_kinematics, bvh_text, channel_rotation,
    detect_unit_scale, parse_bvh, read_bvh,
)
from tests.datapaths import data_dir


# -- an independent reference: explicit 4x4 matrices ---------------------------
def _r(axis: str, degrees: float) -> np.ndarray:
    a = np.deg2rad(degrees)
    c, s = np.cos(a), np.sin(a)
    m = {"X": [[1, 0, 0], [0, c, -s], [0, s, c]],
         "Y": [[c, 0, s], [0, 1, 0], [-s, 0, c]],
         "Z": [[c, -s, 0], [s, c, 0], [0, 0, 1]]}[axis]
    return np.array(m, dtype=float)


def _reference_fk(nodes, values_row):
    """World positions by explicit T @ R products. nodes: (name, parent, offset, channels)."""
    world, out, col = {}, [], 0
    for name, parent, offset, chans in nodes:
        t = np.array(offset, dtype=float)
        r = np.eye(3)
        for c in chans:
            v = values_row[col]
            col += 1
            if c.endswith("position"):
                t["XYZ".index(c[0])] = v
            else:
                r = r @ _r(c[0], v)
        local = np.eye(4)
        local[:3, :3] = r
        local[:3, 3] = t
        world[name] = local if parent is None else world[parent] @ local
        out.append(world[name][:3, 3])
    return np.array(out)


ODD_BVH = """HIERARCHY
ROOT Base
{
  OFFSET 0.5 0.0 -0.2
  CHANNELS 3 Yrotation Xrotation Zrotation
  JOINT Mid
  {
    OFFSET 0.0 0.4 0.1
    CHANNELS 6 Zrotation Xposition Yrotation Yposition Xrotation Zposition
    JOINT Arm
    {
      OFFSET 0.3 0.0 0.0
      CHANNELS 3 Xrotation Yrotation Zrotation
      End Site
      {
        OFFSET 0.2 0.05 0.0
      }
    }
    JOINT Twist
    {
      OFFSET -0.1 0.2 0.0
      CHANNELS 2 Zrotation Xrotation
      JOINT Tip
      {
        OFFSET 0.0 0.1 0.0
        CHANNELS 1 Yposition
        End Site { OFFSET 0.0 0.05 0.0 }
      }
    }
  }
  JOINT Leg
  {
    OFFSET 0.1 -0.3 0.0
    CHANNELS 3 Yrotation Xrotation Zrotation
    End Site
    {
      OFFSET 0.0 -0.4 0.05
    }
  }
}
MOTION
Frames: {frames}
Frame Time: 0.04
{data}
"""
ODD_NODES = [
    ("Base", None, (0.5, 0.0, -0.2), ("Yrotation", "Xrotation", "Zrotation")),
    ("Mid", "Base", (0.0, 0.4, 0.1), ("Zrotation", "Xposition", "Yrotation", "Yposition", "Xrotation", "Zposition")),
    ("Arm", "Mid", (0.3, 0.0, 0.0), ("Xrotation", "Yrotation", "Zrotation")),
    ("Arm End Site", "Arm", (0.2, 0.05, 0.0), ()),
    ("Twist", "Mid", (-0.1, 0.2, 0.0), ("Zrotation", "Xrotation")),
    ("Tip", "Twist", (0.0, 0.1, 0.0), ("Yposition",)),
    ("Tip End Site", "Tip", (0.0, 0.05, 0.0), ()),
    ("Leg", "Base", (0.1, -0.3, 0.0), ("Yrotation", "Xrotation", "Zrotation")),
    ("Leg End Site", "Leg", (0.0, -0.4, 0.05), ()),
]


def _odd_values(frames=7, seed=0):
    rng = np.random.default_rng(seed)
    cols = [c for *_, ch in ODD_NODES for c in ch]
    v = np.where([c.endswith("rotation") for c in cols], rng.uniform(-170, 170, (frames, len(cols))),
                 rng.uniform(-0.5, 0.5, (frames, len(cols))))
    return np.round(v, 6)


def _odd_text(values, newline="\n"):
    data = "\n".join(" ".join(f"{x:.6f}" for x in row) for row in values)
    text = ODD_BVH.replace("{frames}", str(len(values))).replace("{data}", data)
    return text.replace("\n", newline)


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


# -- rotations ------------------------------------------------------------------
@pytest.mark.parametrize("order", ["ZXY", "XYZ", "YXZ", "ZYX", "YZX", "XZY"])
def test_euler_orders_are_products_in_listed_order(order):
    rng = np.random.default_rng(1)
    angles = rng.uniform(-180, 180, (20, 3))
    expected = np.array([_r(order[0], a) @ _r(order[1], b) @ _r(order[2], c) for a, b, c in angles])
    got_scipy = rot.to_matrix(rot.from_euler(order, np.deg2rad(angles)))
    got_channels = rot.to_matrix(channel_rotation(tuple(a + "rotation" for a in order), angles))
    np.testing.assert_allclose(got_scipy, expected, atol=1e-12)
    np.testing.assert_allclose(got_channels, expected, atol=1e-12)
    # and back: to_euler gives angles that rebuild the same rotation
    back = rot.to_euler(order, rot.from_euler(order, np.deg2rad(angles)))
    np.testing.assert_allclose(rot.to_matrix(rot.from_euler(order, back)), expected, atol=1e-12)


# -- parsing and kinematics --------------------------------------------------------
def test_odd_channels_fk_matches_explicit_matrices(tmp_path):
    values = _odd_values()
    bvh = read_bvh(_write(tmp_path, "odd.bvh", _odd_text(values)))
    assert bvh.names == tuple(n for n, *_ in ODD_NODES)
    assert [bvh.names[p] if p >= 0 else None for p in bvh.parents] == [p for _, p, *_ in ODD_NODES]
    assert bvh.channels == tuple(c for *_, c in ODD_NODES)
    assert bvh.n_frames == len(values) and bvh.fps == 25.0
    np.testing.assert_array_equal(bvh.values, values)
    got = bvh_forward_kinematics(bvh)
    ref = np.array([_reference_fk(ODD_NODES, row) for row in values])
    np.testing.assert_allclose(got, ref, atol=1e-9)


def test_end_sites_and_crlf(tmp_path):
    values = _odd_values(3, seed=2)
    a = read_bvh(_write(tmp_path, "lf.bvh", _odd_text(values)))
    b = read_bvh(_write(tmp_path, "crlf.bvh", _odd_text(values, "\r\n")))
    assert list(np.array(a.names)[a.is_end_site]) == ["Arm End Site", "Tip End Site", "Leg End Site"]
    assert a.joint_names == ["Base", "Mid", "Arm", "Twist", "Tip", "Leg"]
    assert a.channels[3] == ()
    np.testing.assert_array_equal(a.values, b.values)
    pos = bvh_forward_kinematics(a)
    # an End Site sits at its parent's world transform applied to its offset
    leg_world = _reference_fk(ODD_NODES[:8], values[0])[-1]
    assert np.linalg.norm(pos[0, 8] - leg_world) == pytest.approx(np.linalg.norm([0.0, -0.4, 0.05]), abs=1e-9)


def test_fps_snaps_only_when_frame_time_precision_allows():
    def with_time(t):
        return parse_bvh(_odd_text(_odd_values(2)).replace("Frame Time: 0.04", f"Frame Time: {t}"))
    assert with_time("0.008333").fps == 120.0
    assert with_time("0.0333333333").fps == 30.0
    assert with_time("0.033367").fps == pytest.approx(1 / 0.033367)  # 29.97 fps stays


# -- units -----------------------------------------------------------------------
def test_unit_detection_on_tiny_skeleton(tmp_path):
    values = _odd_values(2)
    m = parse_bvh(_odd_text(values))
    assert detect_unit_scale(m) == ("m", 1.0)
    cm_text = re.sub(r"OFFSET ([-\d.]+) ([-\d.]+) ([-\d.]+)",
                     lambda g: "OFFSET " + " ".join(f"{100 * float(x):.4f}" for x in g.groups()), _odd_text(values))
    assert detect_unit_scale(parse_bvh(cm_text)) == ("cm", 0.01)


def _canonical_motion(frames=40, fps=60.0, seed=3, scale=1.0):
    rng = np.random.default_rng(seed)
    J = len(CANONICAL_JOINTS)
    t = np.linspace(0, 1, frames)[:, None, None]
    axes = rng.normal(size=(1, J, 3))
    ang = rng.uniform(-1.2, 1.2, (1, J, 1)) * np.sin(2 * np.pi * t + rng.uniform(0, 6, (1, J, 1)))
    rv = axes / np.linalg.norm(axes, axis=-1, keepdims=True) * ang
    from scipy.spatial.transform import Rotation
    q = Rotation.from_rotvec(rv.reshape(-1, 3)).as_quat().reshape(frames, J, 4)
    q[frames // 2, 5] = rot.from_euler("ZXY", np.deg2rad([[30.0, 90.0, -40.0]]))[0]  # exact gimbal lock
    root = np.stack([np.linspace(0, 1.5, frames), np.zeros(frames), np.sin(np.linspace(0, 3, frames))], -1)
    sk = canonical_skeleton()
    return Motion(sk.with_offsets(sk.offsets * scale), fps, q, root * scale)


def test_cm_file_detected_and_override(tmp_path):
    motion = _canonical_motion()
    cm = motion.replace(skeleton=motion.skeleton.with_offsets(motion.skeleton.offsets * 100),
                        root_translation=motion.root_translation * 100)
    path = _write(tmp_path, "cm.bvh", bvh_text(cm))
    take = BvhImporter().read(path)[0]
    assert take.report["units"] == "cm" and take.report["direct"]
    np.testing.assert_allclose(take.motion.positions, motion.positions, atol=1e-6)
    forced = BvhImporter().read(path, units="m")[0]
    assert forced.report["units"] == "m"
    np.testing.assert_allclose(forced.motion.positions, 100 * motion.positions, atol=1e-4)
    also = BvhImporter().read(path, units="cm")[0]
    np.testing.assert_allclose(also.motion.positions, take.motion.positions, atol=1e-12)


# -- errors ----------------------------------------------------------------------
def _good_text():
    return _odd_text(_odd_values(4, seed=5))


def _drop_last_line(t):
    return t.rstrip("\n").rsplit("\n", 1)[0] + "\n"


def _short_line(t):
    lines = t.rstrip("\n").split("\n")
    lines[-2] = " ".join(lines[-2].split()[:-3])
    return "\n".join(lines) + "\n"


def _set_value(t, token):
    lines = t.rstrip("\n").split("\n")
    vals = lines[-1].split()
    vals[4] = token
    lines[-1] = " ".join(vals)
    return "\n".join(lines) + "\n"


BAD = {
    "cut_short": (_drop_last_line, "cut short"),
    "short_line": (_short_line, "cut short"),
    "nan": (lambda t: _set_value(t, "nan"), "NaN or infinite value in Xposition of 'Mid'"),
    "infinite": (lambda t: _set_value(t, "inf"), "NaN or infinite"),
    "unknown_channel": (lambda t: t.replace("CHANNELS 2 Zrotation Xrotation", "CHANNELS 2 Zrotation Xrot"),
                        "unknown BVH channel name 'Xrot'"),
    "short_offset": (lambda t: t.replace("      OFFSET 0.3 0.0 0.0", "      OFFSET 0.3 0.0"), "hierarchy"),
    "missing_brace": (lambda t: t.replace("JOINT Arm\n    {", "JOINT Arm\n"), "expected '{'"),
    "no_offset": (lambda t: t.replace("OFFSET 0.1 -0.3 0.0", ""), "hierarchy"),
    "unclosed": (lambda t: t.replace("}\nMOTION", "\nMOTION"), "hierarchy"),
    "zero_frames": (lambda t: re.sub(r"Frames: \d+", "Frames: 0", t), "zero frames"),
    "no_motion": (lambda t: t.split("MOTION")[0], "no MOTION"),
    "bad_header": (lambda t: t.replace("Frame Time: 0.04", "Frame Rate: 25"), "Frame Time"),
    "not_a_number": (lambda t: _set_value(t, "x.y"), "'x.y' in Xposition of 'Mid', not a number"),
    "superscript_count": (lambda t: t.replace("CHANNELS 2 Zrotation Xrotation", "CHANNELS \u00b2 Zrotation Xrotation"),
                          "not a whole number"),
    "too_many_channels": (lambda t: t.replace("CHANNELS 2 Zrotation Xrotation", "CHANNELS 9 Zrotation Xrotation"),
                          "at most 6"),
    "long_decimal_time": (lambda t: t.replace("Frame Time: 0.04", "Frame Time: 0." + "0" * 400 + "4"),
                          "Frame Time is 0.000000000000000000... s"),
    "denormal_time": (lambda t: t.replace("Frame Time: 0.04", "Frame Time: 1e-320"), "between 0.0001 and 10"),
    "deep_chain": (lambda t: t.replace("JOINT Arm\n    {", "".join(
        f"JOINT D{i}\n{{\nOFFSET 0 1 0\nCHANNELS 1 Xrotation\n" for i in range(300)) + "JOINT Arm\n    {", 1),
                   "deeper than 256"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_malformed_files_raise_motion_format_error(tmp_path, case):
    edit, words = BAD[case]
    text = edit(_good_text())
    assert text != _good_text()
    path = _write(tmp_path, f"bad_{case}.bvh", text)
    with pytest.raises(MotionFormatError) as e:
        BvhImporter().read(path)
    msg = str(e.value)
    assert path.name in msg and words in msg
    assert "\n" not in msg


def test_good_text_parses():  # the base of the error cases is itself valid
    assert parse_bvh(_good_text()).n_frames == 4


# -- mapping -----------------------------------------------------------------------
ALIAS_CASES = {
    "hip": "Hips", "abdomen": "Spine", "chest": "Chest", "neck": "Neck", "head": "Head",
    "lCollar": "LeftShoulder", "rShldr": "RightUpperArm", "lForeArm": "LeftLowerArm", "rHand": "RightHand",
    "lThigh": "LeftUpperLeg", "rShin": "RightLowerLeg", "lFoot": "LeftFoot", "lButtock": None,
    "lMid1": "LeftHandTip", "rThumb1": "RightThumb", "leftEye": "HeadLeft", "rightEye": "HeadRight",
    "mixamorig:LeftUpLeg": "LeftUpperLeg", "mixamorig1:RightToeBase": "RightToes", "mixamorig:Spine1": "Chest",
    "LeftArm": "LeftUpperArm", "RightForeArm": "RightLowerArm", "LeftLeg": "LeftLowerLeg",
    "LeftHandMiddle1": "LeftHandTip", "RightHandThumb1": "RightThumb", "HeadTop_End": "HeadTip",
    "Bip01 L Calf": "LeftLowerLeg", "Bip01 Pelvis": "Hips", "upperarm_r": "RightUpperArm", "Hand.L": "LeftHand",
    "LeftUpperArm": "LeftUpperArm", "RightToes": "RightToes", "UpperChest": "UpperChest",
}


@pytest.mark.parametrize("name", sorted(ALIAS_CASES))
def test_alias_table(name):
    assert ALIASES.get(normalize_joint_name(name)) == ALIAS_CASES[name]


def test_first_claim_wins_and_end_sites_fill_toes():
    text = """HIERARCHY
ROOT Hips
{ OFFSET 0 0 0 CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LowerBack { OFFSET 0 0.1 0 CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Spine { OFFSET 0 0.1 0 CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT Spine1 { OFFSET 0 0.1 0 CHANNELS 3 Zrotation Xrotation Yrotation
        End Site { OFFSET 0 0.1 0 } } } }
  JOINT LeftFoot { OFFSET 0.1 -0.8 0 CHANNELS 3 Zrotation Xrotation Yrotation
    End Site { OFFSET 0 0 0.1 } }
}
MOTION
Frames: 1
Frame Time: 0.1
""" + " ".join(["0"] * 18) + "\n"
    mapping = auto_mapping(parse_bvh(text))
    assert mapping == {"Hips": "Hips", "LowerBack": "Spine", "Spine": None, "Spine1": "Chest",
                       "Spine1 End Site": None, "LeftFoot": "LeftFoot", "LeftFoot End Site": "LeftToes"}


MIXAMO = {"Hips": "mixamorig:Hips", "Spine": "mixamorig:Spine", "Chest": "mixamorig:Spine1",
          "UpperChest": "mixamorig:Spine2", "Neck": "mixamorig:Neck", "Head": "mixamorig:Head",
          "LeftShoulder": "mixamorig:LeftShoulder", "LeftUpperArm": "mixamorig:LeftArm",
          "LeftLowerArm": "mixamorig:LeftForeArm", "LeftHand": "mixamorig:LeftHand",
          "LeftUpperLeg": "mixamorig:LeftUpLeg", "LeftLowerLeg": "mixamorig:LeftLeg",
          "LeftFoot": "mixamorig:LeftFoot", "LeftToes": "mixamorig:LeftToeBase"}
MIXAMO.update({k.replace("Left", "Right"): v.replace("Left", "Right") for k, v in MIXAMO.items() if "Left" in k})


def _renamed(text, names):
    for canon in sorted(names, key=len, reverse=True):
        text = re.sub(rf"(JOINT|ROOT) {canon}\n", rf"\1 {names[canon]}\n", text)
    return text


def test_mixamo_names_map_and_retarget(tmp_path):
    motion = _canonical_motion(frames=30)
    path = _write(tmp_path, "mixamo.bvh", _renamed(bvh_text(motion), MIXAMO))
    take = BvhImporter().read(path)[0]
    assert not take.report["direct"]
    mapping = take.report["mapping"]
    for canon, src in MIXAMO.items():
        assert mapping[src] == canon
    assert mapping["Root"] is None
    assert take.report["source_joints"] == [MIXAMO.get(n, n) for n in CANONICAL_JOINTS]
    assert take.motion.skeleton.is_canonical
    per = take.report["reconstruction"]["per_point_mean_m"]
    assert all(per[k] < 1e-3 for k in REQUIRED_POINTS)


def test_missing_joint_raises_rig_error_and_mapping_fixes_it(tmp_path):
    motion = _canonical_motion(frames=20)
    names = dict(MIXAMO, LeftLowerLeg="KneeBoneA")
    path = _write(tmp_path, "odd_names.bvh", _renamed(bvh_text(motion), names))
    with pytest.raises(RigError) as e:
        BvhImporter().read(path)
    assert "LeftLowerLeg" in str(e.value) and path.name in str(e.value) and "mapping" in str(e.value)
    take = BvhImporter().read(path, mapping={"KneeBoneA": "LeftLowerLeg"})[0]
    assert take.report["mapping"]["KneeBoneA"] == "LeftLowerLeg"
    with pytest.raises(RigError):
        BvhImporter().read(path, mapping={"NoSuchJoint": "LeftLowerLeg"})
    with pytest.raises(RigError):
        BvhImporter().read(path, mapping={"KneeBoneA": "LeftKnee"})


# -- exporter round trip -------------------------------------------------------------
@pytest.mark.parametrize("fps", [None, 30.0, 24.0])
def test_export_round_trip(tmp_path, fps):
    motion = _canonical_motion(frames=61, fps=60.0)
    markers = {"version": 1, "beat_times": np.array([0.25, 0.75])}
    out = BvhExporter().write(motion, tmp_path / "clip.bvh", markers=markers, fps=fps)
    assert out == tmp_path / "clip.bvh"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.beats.json", "clip.bvh"]  # no temp files left
    assert json.loads((tmp_path / "clip.beats.json").read_text()) == {"version": 1, "beat_times": [0.25, 0.75]}
    text = out.read_text()
    assert "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" in text
    assert text.count("CHANNELS 3 Zrotation Xrotation Yrotation") == len(CANONICAL_JOINTS) - 1
    assert text.count("End Site") == 5  # Head, hands, toes
    expected = motion if fps is None else motion.resampled(fps)
    take = BvhImporter().read(out)[0]
    assert take.report["direct"] and take.report["units"] == "m"
    assert take.motion.fps == expected.fps and take.motion.n_frames == expected.n_frames
    assert np.abs(take.motion.positions - expected.positions).max() < 1e-4
    # independent check: the file's own FK (End Sites dropped) is the same motion
    bvh = read_bvh(out)
    fk = bvh_forward_kinematics(bvh)[:, ~bvh.is_end_site]
    assert np.abs(fk - expected.positions[:, [CANONICAL_JOINTS.index(n) for n in bvh.joint_names]]).max() < 1e-4


def test_exporter_leaves_nothing_on_failure(tmp_path):
    motion = _canonical_motion(frames=5)
    with pytest.raises(TypeError):
        BvhExporter().write(motion, tmp_path / "c.bvh", markers={"bad": object()})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.bvh"]  # the clip, but no partial sidecar/temp


def test_plugins_are_registered_through_entry_points(tmp_path):
    from dancekit.plugins import host
    imp = host().get("importer", "bvh")
    exp = host().get("exporter", "bvh")
    assert isinstance(imp, BvhImporter) and isinstance(exp, BvhExporter) and exp.extensions == (".bvh",)
    p = _write(tmp_path, "x.bvh", _good_text())
    assert imp.claims(p) and not imp.claims(tmp_path / "x.json") and not imp.claims(tmp_path)


# -- real data ---------------------------------------------------------------------
CMU = ["60_01_scaled.bvh", "60_02_scaled.bvh", "61_01_scaled.bvh", "61_02_scaled.bvh"]


@pytest.mark.data
def test_cmu_salsa_imports():
    folder = data_dir("cmu-salsa")
    timings = {}
    for name in CMU:
        path = folder / name
        text = path.read_text()
        header_frames = int(re.search(r"Frames:\s*(\d+)", text).group(1))
        joints = re.findall(r"^\s*(?:ROOT|JOINT)\s+(\S+)", text, flags=re.MULTILINE)
        ends = len(re.findall(r"End Site", text))
        t0 = time.perf_counter()
        take = BvhImporter().read(path)[0]
        timings[name] = time.perf_counter() - t0
        r = take.report
        assert r["fps"] == 120.0 and take.motion.fps == 120.0
        assert r["frames"] == header_frames == take.motion.n_frames
        assert r["source_joints"] == joints and len(r["end_sites"]) == ends
        assert r["units"] == "m"
        mapped = {v for v in r["mapping"].values() if v}
        assert set(REQUIRED_POINTS) <= mapped
        assert r["mapping"]["hip"] == "Hips" and r["mapping"]["lFoot End Site"] == "LeftToes"
        assert r["mapping"]["lButtock"] is None and r["mapping"]["lMid1"] == "LeftHandTip"
        assert take.motion.skeleton.is_canonical and take.audio is None and take.genre is None
        rec = r["reconstruction"]
        assert rec["mean_error_m"] < 0.01 and rec["p99_error_m"] < 0.06
    print("cmu-salsa import seconds:", {k: round(v, 3) for k, v in timings.items()})
    assert len(timings) == 4


@pytest.mark.data
def test_cmu_60_01_header():
    path = data_dir("cmu-salsa", "60_01_scaled.bvh")
    bvh = read_bvh(path)
    assert bvh.n_frames == 2242 and bvh.fps == 120.0
    assert len(bvh.joint_names) == 43 and bvh.values.shape == (2242, 6 + 42 * 3)


def test_bvh_takes_with_their_music_beside_them_build_a_pack(tmp_path, monkeypatch, capsys):
    """``take.bvh`` + ``take.wav`` is a take danced to music: build-pack syncs and learns from
    it, inspect reports its clock, the analysis cache follows the music file, a BVH with no
    music joins as graph nodes only, and ``--motion-only`` leaves a take's music out."""
    import soundfile as sf

    from dancekit.cli import main
    from dancekit.corpus import _source_key
    from dancekit.starter.choreographer import starter_takes

    monkeypatch.setenv("DANCEKIT_CACHE", str(tmp_path / "cache"))
    takes = tmp_path / "takes"
    takes.mkdir()
    for i, t in enumerate(starter_takes(n_songs=4, seconds=16, seed=0)):
        BvhExporter().write(t.motion, takes / f"tk{i}.bvh")
        if i < 3:
            sf.write(takes / f"tk{i}.wav", np.asarray(t.audio.samples, dtype=np.float32), t.audio.sample_rate)
    assert BvhImporter().read(takes / "tk0.bvh")[0].audio is not None
    assert BvhImporter().read(takes / "tk0.bvh", with_audio=False)[0].audio is None
    assert BvhImporter().read(takes / "tk3.bvh")[0].audio is None

    out = tmp_path / "pack"
    assert main(["build-pack", str(takes), "--genre", "starter", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["music_takes"] == 3 and summary["motion_only_takes"] == ["tk3"]
    assert set(summary["sync"]) == {"tk0", "tk1", "tk2"} and all(s["estimated"] for s in summary["sync"].values())

    assert main(["inspect", str(takes / "tk1.bvh"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["sync"]["method"] == "beats"

    key = _source_key(takes / "tk0.bvh", {}, BvhImporter())
    sf.write(takes / "tk0.wav", np.zeros(22050 * 16, dtype=np.float32) + 0.1, 22050)  # other music
    assert _source_key(takes / "tk0.bvh", {}, BvhImporter()) != key

    out2 = tmp_path / "pack2"
    assert main(["build-pack", str(takes / "tk1.bvh"), str(takes / "tk2.bvh"), "--motion-only", str(takes / "tk0.bvh"),
                 "--genre", "starter", "--out", str(out2), "--json"]) == 0
    s2 = json.loads(capsys.readouterr().out)
    assert s2["music_takes"] == 2 and s2["motion_only_takes"] == ["tk0"]
    # without --json build-pack says which music distance and how many music neighbours it chose
    rating = json.loads((out2 / "pack.json").read_text())["rating"]
    assert main(["build-pack", str(takes / "tk1.bvh"), str(takes / "tk2.bvh"), "--motion-only", str(takes / "tk0.bvh"),
                 "--genre", "starter", "--out", str(tmp_path / "pack3")]) == 0
    text = capsys.readouterr().out
    assert f"music distance: {rating['music_metric']['chosen']}" in text
    assert f"music neighbours: {rating['music_metric']['neighbours']} (" in text

    (takes / "tk1.ogg").write_bytes((takes / "tk1.wav").read_bytes())
    with pytest.raises(MotionFormatError, match="more than one music file beside it"):
        BvhImporter().read(takes / "tk1.bvh")


def test_music_beside_a_bvh_is_its_own_stem_only(tmp_path, capsys):
    """``salsa.bvh`` takes ``salsa.wav``, not ``salsa.01.wav`` (another take's music); two
    files of its own stem are an error that inspect reports as the clock's, motion still shown."""
    import soundfile as sf

    from dancekit.cli import main
    from dancekit_plugins.bvh import music_beside
    from dancekit.starter.choreographer import starter_takes

    t = starter_takes(n_songs=1, seconds=10, seed=0)[0]
    BvhExporter().write(t.motion, tmp_path / "salsa.bvh")
    tone = np.asarray(t.audio.samples, dtype=np.float32)
    for name in ("salsa.01.wav", "salsa.02.WAV"):
        sf.write(tmp_path / name, tone, t.audio.sample_rate)
    assert music_beside(tmp_path / "salsa.bvh") is None
    sf.write(tmp_path / "salsa.wav", tone, t.audio.sample_rate)
    assert music_beside(tmp_path / "salsa.bvh") == tmp_path / "salsa.wav"
    sf.write(tmp_path / "salsa.flac", tone, t.audio.sample_rate)
    assert main(["inspect", str(tmp_path / "salsa.bvh"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["frames"] == t.motion.n_frames and "more than one music file" in d["sync"]["error"]


def test_inspect_reads_the_clocks_take_as_asked(tmp_path, capsys, monkeypatch):
    """``inspect --units cm`` reads the take with those units for its clock as for its motion
    report (the clock's analysis read it with the importer's defaults before)."""
    import soundfile as sf

    from dancekit.cli import main
    from dancekit.starter.choreographer import starter_takes

    t = starter_takes(n_songs=1, seconds=10, seed=0)[0]
    BvhExporter().write(t.motion, tmp_path / "salsa.bvh")
    sf.write(tmp_path / "salsa.wav", np.asarray(t.audio.samples, dtype=np.float32), t.audio.sample_rate)
    units = []
    read = BvhImporter.read

    def spy(self, path, **options):
        units.append(options.get("units", "auto"))
        return read(self, path, **options)

    monkeypatch.setattr(BvhImporter, "read", spy)
    monkeypatch.setenv("DANCEKIT_CACHE", str(tmp_path / "cache"))
    assert main(["inspect", str(tmp_path / "salsa.bvh"), "--units", "cm", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert "scale" in d["sync"], d["sync"]  # the clock was estimated ...
    assert len(units) >= 2 and set(units) == {"cm"}  # ... from the take read as the motion report read it
