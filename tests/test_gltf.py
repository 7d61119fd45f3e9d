"""The glTF exporter: structure, kinematics, markers, and the Khronos validator.

The file is read back with a small independent reader (GLB chunks parsed by
hand, accessors decoded with numpy, TRS composed with matrices) so that the
tests do not trust the writer's own code.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest

from tests.datapaths import skip_or_fail

from dancekit import rotations as rot
from dancekit.markers import MarkersError, build_markers, schema_path, validate_markers
from dancekit.motion import Motion
from dancekit.skeleton import canonical_skeleton

import dancekit_plugins.gltf as gltf_plugin  # noqa: E402  (a broken plugin must fail, not skip, 51 tests)
GltfExporter = gltf_plugin.GltfExporter
REPO = Path(__file__).resolve().parent.parent
NAME_RULE = re.compile(r"^[\x21-\x7e]+$")
FORBIDDEN = set(":./[], ")


# -- fixtures ----------------------------------------------------------------
def smooth_motion(seed: int = 0, frames: int = 75, fps: float = 30.0, n_keys: int = 4,
                  spread: float = 0.35, flip_signs: bool = True, skeleton=None) -> Motion:
    """Random smooth dance-like motion: slerps between random key poses."""
    sk = skeleton or canonical_skeleton()
    rng = np.random.default_rng(seed)
    J = sk.n_joints
    keys = rot.normalize(np.concatenate([rng.normal(scale=spread, size=(n_keys, J, 3)),
                                         np.ones((n_keys, J, 1))], axis=-1))
    f = np.linspace(0, n_keys - 1, frames)
    i0 = np.minimum(f.astype(int), n_keys - 2)
    q = rot.slerp(keys[i0], keys[i0 + 1], (f - i0)[:, None])
    # Root turns about Y and carries a wandering ground path; it may also tilt a little
    yaw = np.linspace(0, 2.5, frames) + 0.3 * np.sin(f)
    q[:, 0] = rot.multiply(rot.about_y(yaw), q[:, 0] * np.array([0.2, 0.2, 0.2, 1.0]))
    q = rot.normalize(q)
    if flip_signs:  # the exporter must undo random sign flips
        q = q * rng.choice([-1.0, 1.0], size=(frames, J, 1))
    t = np.stack([0.8 * np.sin(0.7 * f), 0.05 * np.sin(3 * f), 0.5 * f], axis=1)
    return Motion(sk, fps, q, t)


def markers_for(motion: Motion) -> dict:
    beats = np.arange(0.1, motion.duration, 0.5)
    return build_markers(beats, tempo_bpm=120.0, beats_per_bar=4,
                         strength=np.linspace(0.2, 1.0, len(beats)),
                         segments=[{"start": 0.0, "end": 1.2, "take": "gWA_sBM_c01", "take_start": 3.0,
                                    "take_end": 4.2, "section": "intro"},
                                   {"start": 1.2, "end": motion.duration, "take": "gWA_sBM_c02",
                                    "mirrored": True}], fps=motion.fps)


# -- an independent reader -------------------------------------------------------
def read_gltf(path: Path) -> tuple[dict, bytes]:
    data = Path(path).read_bytes()
    if data[:4] == b"glTF":
        magic, version, total = struct.unpack_from("<4sII", data, 0)
        assert version == 2 and total == len(data)
        n, kind = struct.unpack_from("<I4s", data, 12)
        assert kind == b"JSON" and (20 + n) % 4 == 0
        js = json.loads(data[20:20 + n])
        n2, kind2 = struct.unpack_from("<I4s", data, 20 + n)
        assert kind2 == b"BIN\0"
        return js, data[28 + n:28 + n + n2]
    js = json.loads(data)
    return js, (Path(path).parent / js["buffers"][0]["uri"]).read_bytes()


DTYPES = {5126: np.float32, 5121: np.uint8, 5123: np.uint16, 5125: np.uint32}
WIDTH = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def accessor(js: dict, blob: bytes, i: int) -> np.ndarray:
    a = js["accessors"][i]
    v = js["bufferViews"][a["bufferView"]]
    dt = np.dtype(DTYPES[a["componentType"]])
    w = WIDTH[a["type"]]
    off = v.get("byteOffset", 0) + a.get("byteOffset", 0)
    arr = np.frombuffer(blob, dtype=dt, count=a["count"] * w, offset=off)
    return arr.reshape(a["count"], w) if w > 1 else arr


def trs_matrix(t, q) -> np.ndarray:
    m = np.zeros(np.shape(q)[:-1] + (4, 4))
    m[..., :3, :3] = rot.to_matrix(np.asarray(q, float))
    m[..., :3, 3] = t
    m[..., 3, 3] = 1
    return m


def keyframe_world_positions(js: dict, blob: bytes) -> dict[str, np.ndarray]:
    """(F, 3) world position of every node at the animation's keyframes."""
    anim = js["animations"][0]
    times = accessor(js, blob, anim["samplers"][0]["input"])
    F = len(times)
    local = {}
    for i, n in enumerate(js["nodes"]):
        t = np.tile(n.get("translation", [0, 0, 0]), (F, 1)).astype(float)
        q = np.tile(n.get("rotation", [0, 0, 0, 1]), (F, 1)).astype(float)
        local[i] = [t, q]
    for ch in anim["channels"]:
        s = anim["samplers"][ch["sampler"]]
        assert accessor(js, blob, s["input"]).tolist() == times.tolist()
        local[ch["target"]["node"]][0 if ch["target"]["path"] == "translation" else 1] = \
            accessor(js, blob, s["output"]).astype(float)
    parent = {c: i for i, n in enumerate(js["nodes"]) for c in n.get("children", [])}
    world = {}

    def w(i):
        if i not in world:
            m = trs_matrix(*local[i])
            world[i] = m if i not in parent else w(parent[i]) @ m
        return world[i]

    return {n["name"]: w(i)[:, :3, 3] for i, n in enumerate(js["nodes"])}


def all_names(js: dict) -> list[str]:
    out = []
    for key in ("nodes", "meshes", "skins", "animations", "materials", "scenes"):
        out += [o["name"] for o in js.get(key, []) if "name" in o]
    return out


# -- validator availability -----------------------------------------------------------
def validator_or_skip():
    from dancekit.validate import ValidatorUnavailableError, validator_command

    try:
        validator_command()
    except ValidatorUnavailableError as e:
        skip_or_fail(f"the glTF validator: {e}")
    from dancekit.validate import validate_gltf
    return validate_gltf


@pytest.fixture(scope="module")
def motion():
    return smooth_motion()


# -- structure -------------------------------------------------------------------
def test_plugin_is_registered_and_claims_both_suffixes():
    from dancekit.plugins import host

    ex = host().get("exporter", "gltf")
    assert isinstance(ex, GltfExporter)
    assert set(ex.extensions) == {".glb", ".gltf"}


def test_hierarchy_skin_and_inverse_bind_matrices(motion, tmp_path):
    js, blob = read_gltf(GltfExporter().write(motion, tmp_path / "c.glb"))
    sk = motion.skeleton
    nodes = js["nodes"]
    scene_roots = js["scenes"][js["scene"]]["nodes"]
    arm = nodes[scene_roots[0]]
    assert arm["name"] == "Armature" and "translation" not in arm and "rotation" not in arm
    root = nodes[arm["children"][0]]
    assert root["name"] == "Root" and nodes[root["children"][0]]["name"] == "Hips"
    skin = js["skins"][0]
    names = [nodes[j]["name"] for j in skin["joints"]]
    assert names == list(sk.names)
    assert scene_roots[0] not in skin["joints"]
    # rest TRS: translation = offset, no rotation; children match the rig
    for j, node_i in enumerate(skin["joints"]):
        n = nodes[node_i]
        np.testing.assert_allclose(n["translation"], sk.offsets[j], atol=1e-7)
        assert n.get("rotation", [0, 0, 0, 1]) == [0, 0, 0, 1] and "scale" not in n
        kids = sorted(names.index(nodes[c]["name"]) for c in n.get("children", []))
        assert kids == sk.children(j)
    # IBM @ rest world matrix == identity for every joint
    ibm = accessor(js, blob, skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
    rest_world = trs_matrix(sk.rest_positions(), np.tile(rot.IDENTITY, (sk.n_joints, 1)))
    np.testing.assert_allclose(ibm @ rest_world, np.tile(np.eye(4), (sk.n_joints, 1, 1)), atol=1e-6)


def test_proxy_body_skinning(motion, tmp_path):
    js, blob = read_gltf(GltfExporter().write(motion, tmp_path / "c.glb"))
    prim = js["meshes"][0]["primitives"][0]
    attrs = prim["attributes"]
    assert {"POSITION", "NORMAL", "JOINTS_0", "WEIGHTS_0"} <= set(attrs)
    joints = accessor(js, blob, attrs["JOINTS_0"])
    weights = accessor(js, blob, attrs["WEIGHTS_0"])
    normals = accessor(js, blob, attrs["NORMAL"])
    assert joints.dtype == np.uint8 and weights.dtype == np.float32
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, atol=1e-7)
    assert np.all(joints[weights == 0] == 0)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-5)
    # every bone with a parent other than Root gets a capsule on that parent
    sk = motion.skeleton
    used = set(np.unique(joints[:, 0]).tolist())
    expected = {int(p) for p in sk.parents[1:] if p > 0} | {j for j in range(1, sk.n_joints) if not sk.children(j)}
    assert used == expected
    # vertices of each joint's capsules lie near that joint's bones (rest pose)
    pos = accessor(js, blob, attrs["POSITION"])
    rest = sk.rest_positions()
    for j in (sk.index("LeftUpperArm"), sk.index("Spine")):
        v = pos[joints[:, 0] == j]
        kids = sk.children(j)
        a, b = rest[j], rest[kids[0]]
        s = np.clip((v - a) @ (b - a) / np.dot(b - a, b - a), 0, 1)
        dist = np.linalg.norm(v - (a + s[:, None] * (b - a)), axis=1)
        assert dist.max() < 0.07


def test_mesh_false_leaves_body_out(motion, tmp_path):
    js, _ = read_gltf(GltfExporter().write(motion, tmp_path / "c.glb", mesh=False))
    assert "meshes" not in js and all("mesh" not in n for n in js["nodes"])
    assert len(js["skins"][0]["joints"]) == motion.skeleton.n_joints


def test_channels_linear_translation_only_on_root_and_hips(motion, tmp_path):
    for root_motion in (True, False):
        js, _ = read_gltf(GltfExporter().write(motion, tmp_path / f"c{root_motion}.glb", root_motion=root_motion))
        (anim,) = js["animations"]
        assert {s["interpolation"] for s in anim["samplers"]} == {"LINEAR"}
        paths = {}
        for ch in anim["channels"]:
            paths.setdefault(ch["target"]["path"], set()).add(js["nodes"][ch["target"]["node"]]["name"])
        assert "scale" not in paths
        assert paths["translation"] == ({"Root", "Hips"} if root_motion else {"Hips"})
        assert paths["rotation"] == set(motion.skeleton.names[int(not root_motion):])


def test_minmax_match_the_float32_data_written(motion, tmp_path):
    js, blob = read_gltf(GltfExporter().write(motion, tmp_path / "c.glb"))
    anim = js["animations"][0]
    required = {s["input"] for s in anim["samplers"]} | {js["meshes"][0]["primitives"][0]["attributes"]["POSITION"]}
    checked = 0
    for i, a in enumerate(js["accessors"]):
        if i in required:
            assert "min" in a and "max" in a
        if "min" in a:
            v = accessor(js, blob, i).reshape(a["count"], -1)
            assert a["min"] == v.min(axis=0).tolist() and a["max"] == v.max(axis=0).tolist()
            checked += 1
    assert checked >= len(anim["samplers"]) + 1


def test_quaternions_unit_and_sign_continuous(tmp_path):
    m = smooth_motion(seed=3, flip_signs=True)
    flips = np.sum(np.sum(m.rotations[1:] * m.rotations[:-1], axis=-1) < 0)
    assert flips > 0  # the input really has sign jumps
    js, blob = read_gltf(GltfExporter().write(m, tmp_path / "c.glb"))
    anim = js["animations"][0]
    n_rot = 0
    for ch in anim["channels"]:
        if ch["target"]["path"] == "rotation":
            q = accessor(js, blob, anim["samplers"][ch["sampler"]]["output"]).astype(float)
            np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
            assert np.all(np.sum(q[1:] * q[:-1], axis=1) >= 0)
            n_rot += 1
    assert n_rot == m.skeleton.n_joints


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_root_motion_world_pose_equals_dancekit_fk(suffix, tmp_path):
    m = smooth_motion(seed=1)
    js, blob = read_gltf(GltfExporter().write(m, tmp_path / f"c{suffix}"))
    world = keyframe_world_positions(js, blob)
    got = np.stack([world[n] for n in m.skeleton.names], axis=1)
    # every body joint (Hips and below) is where dancekit's FK puts it; Root is
    # re-derived as the floor point under the Hips (this motion's Root is not)
    np.testing.assert_allclose(got[:, 1:], m.positions[:, 1:], atol=2e-5)
    assert np.abs(got[:, 0] - m.positions[:, 0]).max() > 0.01
    # Root carries the ground path and heading, Hips the height
    hips = m.positions[:, 1]
    np.testing.assert_allclose(world["Root"][:, [0, 2]], hips[:, [0, 2]], atol=1e-5)
    np.testing.assert_allclose(world["Root"][:, 1], 0.0, atol=1e-7)
    anim = js["animations"][0]
    hips_node = [i for i, n in enumerate(js["nodes"]) if n["name"] == "Hips"][0]
    (hips_t,) = [accessor(js, blob, anim["samplers"][c["sampler"]]["output"]) for c in anim["channels"]
                 if c["target"] == {"node": hips_node, "path": "translation"}]
    np.testing.assert_allclose(hips_t[:, [0, 2]], 0.0, atol=1e-5)
    np.testing.assert_allclose(hips_t[:, 1], hips[:, 1], atol=1e-5)


def floor_rooted(m: Motion) -> Motion:
    """The same body motion with Root on the floor under the Hips, turning about Y only."""
    hips_world = m.positions[:, 1]
    hips_orient = m.global_rotations[:, 1]
    yaw = rot.about_y(rot.yaw_of(hips_orient))
    q = m.rotations.copy()
    q[:, 0] = yaw
    q[:, 1] = rot.multiply(rot.conjugate(yaw), hips_orient)
    return m.replace(rotations=q, root_translation=hips_world * np.array([1.0, 0.0, 1.0]))


def test_floor_rooted_motion_round_trips_every_joint(tmp_path):
    m = floor_rooted(smooth_motion(seed=5))
    js, blob = read_gltf(GltfExporter().write(m, tmp_path / "c.glb"))
    world = keyframe_world_positions(js, blob)
    got = np.stack([world[n] for n in m.skeleton.names], axis=1)
    np.testing.assert_allclose(got, m.positions, atol=2e-5)


def test_in_place_is_motion_minus_hips_ground_path(tmp_path):
    m = smooth_motion(seed=2)
    js, blob = read_gltf(GltfExporter().write(m, tmp_path / "c.glb", root_motion=False))
    world = keyframe_world_positions(js, blob)
    got = np.stack([world[n] for n in m.skeleton.names], axis=1)
    path = m.positions[:, 1] * np.array([1.0, 0.0, 1.0])
    np.testing.assert_allclose(got[:, 1:], m.positions[:, 1:] - path[:, None], atol=2e-5)
    np.testing.assert_allclose(world["Root"], 0.0, atol=0)


def test_fps_option_resamples(tmp_path):
    m = smooth_motion(seed=4, frames=60, fps=30.0)
    js, blob = read_gltf(GltfExporter().write(m, tmp_path / "c.glb", fps=24))
    times = accessor(js, blob, js["animations"][0]["samplers"][0]["input"])
    r = m.resampled(24)
    np.testing.assert_allclose(times, np.arange(r.n_frames) / 24, atol=1e-6)
    world = keyframe_world_positions(js, blob)
    np.testing.assert_allclose(world["LeftHand"], r.positions[:, r.skeleton.index("LeftHand")], atol=2e-5)


# -- names -----------------------------------------------------------------------
def test_export_names_rule():
    raw = ["mixamorig:Hips", "Left Hand.001", "a/b[0],c", "Légs", "Left Hand.001", "ok"]
    out = gltf_plugin.export_names(raw)
    assert len(set(out)) == len(out) == len(raw)
    for n in out:
        assert NAME_RULE.match(n) and not (set(n) & FORBIDDEN), n
    assert out[-1] == "ok"


def test_names_in_file_ascii_unique_and_clean(tmp_path):
    sk = canonical_skeleton()
    names = list(sk.names)
    names[names.index("LeftHand")] = "Left Hand.L"
    names[names.index("RightHand")] = "Left_Hand_L"  # would collide once cleaned
    m = smooth_motion(skeleton=sk.__class__(tuple(names), sk.parents, sk.offsets))
    js, _ = read_gltf(GltfExporter().write(m, tmp_path / "my clip.v2.glb"))
    found = all_names(js)
    assert len(found) == len(set(found))
    for n in found:
        assert NAME_RULE.match(n) and not (set(n) & FORBIDDEN), n


# -- markers ----------------------------------------------------------------------
def test_markers_in_extras_and_sidecar(motion, tmp_path):
    mk = markers_for(motion)
    out = GltfExporter().write(motion, tmp_path / "dance.glb", markers=mk)
    js, _ = read_gltf(out)
    assert js["animations"][0]["extras"]["dancekit"] == mk
    side = json.loads((tmp_path / "dance.beats.json").read_text())
    assert side == mk
    validate_markers(side)
    assert side["time_signature"] == {"beats_per_bar": 4, "beat_unit": 4}
    assert side["downbeat_indices"] == list(range(0, len(side["beat_times"]), 4))
    assert [s["take"] for s in side["segments"]] == ["gWA_sBM_c01", "gWA_sBM_c02"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dance.beats.json", "dance.glb"]  # no temp files


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_empty_marker_lists_survive_in_the_file(motion, suffix, tmp_path):
    """No downbeats and no segments: the (required) empty lists are written, not dropped."""
    mk = build_markers(np.arange(0.1, motion.duration, 0.5), fps=motion.fps)
    assert mk["downbeat_indices"] == [] and mk["segments"] == []
    out = GltfExporter().write(motion, tmp_path / f"dance{suffix}", markers=mk)
    js, _ = read_gltf(out)
    got = js["animations"][0]["extras"]["dancekit"]
    assert got == mk
    validate_markers(got)


def test_build_markers_derives_fields(tmp_path):
    audio = tmp_path / "song.wav"
    audio.write_bytes(b"RIFF fake audio bytes")
    beats = np.array([0.25, 0.75, 1.25, 1.80, 2.25])
    mk = build_markers(beats, downbeats=np.array([0.26, 2.2]), strength=[2, 1, 1, 1, 4],
                       audio_path=audio, audio_offset=12.5, fps=24)
    import hashlib

    assert mk["bpm"] == pytest.approx(60 / np.median(np.diff(beats)))
    assert mk["downbeat_indices"] == [0, 4]
    assert mk["beat_strength"] == [0.5, 0.25, 0.25, 0.25, 1.0]
    assert mk["beat_frames"] == np.rint(beats * 24).astype(int).tolist()
    assert mk["audio"] == {"file": "song.wav", "offset": 12.5,
                           "sha256": hashlib.sha256(audio.read_bytes()).hexdigest()}
    assert "time_signature" not in mk
    assert build_markers([1.0])["bpm"] is None


@pytest.mark.parametrize("breakage", ["missing_key", "negative_time", "bad_sha", "extra_key",
                                      "length_mismatch", "downbeat_out_of_range", "segment_backwards",
                                      "unsorted"])
def test_broken_markers_rejected(motion, breakage, tmp_path):
    mk = json.loads(json.dumps(markers_for(motion)))
    mk["audio"] = {"file": "a.wav", "offset": 0.0, "sha256": "0" * 64}
    validate_markers(mk)  # the unbroken object passes
    from dancekit.markers import SCHEMA_NAME
    from dancekit.resources import schema_accepts

    assert schema_accepts(SCHEMA_NAME, mk)  # on the compiled check alone
    if breakage == "missing_key":
        del mk["beat_times"]
    elif breakage == "negative_time":
        mk["beat_times"][0] = -0.5
    elif breakage == "bad_sha":
        mk["audio"]["sha256"] = "xyz"
    elif breakage == "extra_key":
        mk["colour"] = "red"
    elif breakage == "length_mismatch":
        mk["beat_strength"] = mk["beat_strength"][:-1]
    elif breakage == "downbeat_out_of_range":
        mk["downbeat_indices"].append(len(mk["beat_times"]) + 3)
    elif breakage == "segment_backwards":
        mk["segments"][0]["end"] = mk["segments"][0]["start"] - 0.1
    elif breakage == "unsorted":
        mk["beat_times"][1], mk["beat_times"][2] = mk["beat_times"][2], mk["beat_times"][1]
    assert not schema_accepts(SCHEMA_NAME, mk) or breakage in ("length_mismatch", "downbeat_out_of_range", "segment_backwards",
                                                 "unsorted")  # what the schema cannot say
    with pytest.raises(MarkersError):
        validate_markers(mk)
    with pytest.raises(MarkersError):
        GltfExporter().write(motion, tmp_path / "x.glb", markers=mk)
    assert list(tmp_path.iterdir()) == []  # nothing half-written


def test_schema_file_is_a_valid_schema():
    import jsonschema

    schema = json.loads(schema_path().read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema_path() == REPO / "dancekit" / "schemas" / "beat-markers.schema.json"


def test_bad_suffix_and_rig_errors(motion, tmp_path):
    from dancekit.errors import ArgumentError, RigError

    with pytest.raises(ArgumentError):
        GltfExporter().write(motion, tmp_path / "x.fbx")
    sk = motion.skeleton
    swapped = list(sk.names)
    swapped[1] = "Pelvis"
    bad = motion.replace(skeleton=sk.__class__(tuple(swapped), sk.parents, sk.offsets))
    with pytest.raises(RigError):
        GltfExporter().write(bad, tmp_path / "x.glb")


# -- the Khronos validator ----------------------------------------------------------
@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
@pytest.mark.parametrize("mesh", [True, False])
@pytest.mark.parametrize("root_motion", [True, False])
def test_validator_reports_no_errors_or_warnings(suffix, mesh, root_motion, motion, tmp_path):
    validate_gltf = validator_or_skip()
    out = GltfExporter().write(motion, tmp_path / f"clip{suffix}", markers=markers_for(motion),
                               mesh=mesh, root_motion=root_motion)
    report = validate_gltf(out)
    bad = [m for m in report["messages"] if m["severity"] <= 1]
    assert report["errors"] == 0 and report["warnings"] == 0, bad
    assert report["report"]["info"]["animationCount"] == 1
    assert report["report"]["info"]["hasSkins"] is True


def _export_gltf_pair(motion, tmp_path) -> tuple[Path, dict, bytearray]:
    out = GltfExporter().write(motion, tmp_path / "neg.gltf")
    js = json.loads(out.read_text())
    blob = bytearray((tmp_path / "neg.bin").read_bytes())
    return out, js, blob


def test_validator_catches_missing_input_minmax(motion, tmp_path):
    validate_gltf = validator_or_skip()
    out, js, blob = _export_gltf_pair(motion, tmp_path)
    assert validate_gltf(out)["errors"] == 0
    inp = js["animations"][0]["samplers"][0]["input"]
    del js["accessors"][inp]["min"], js["accessors"][inp]["max"]
    out.write_text(json.dumps(js))
    report = validate_gltf(out)
    errs = [m for m in report["messages"] if m["severity"] == 0]
    n_samplers = len(js["animations"][0]["samplers"])
    assert report["errors"] == n_samplers  # every sampler shares that input accessor
    assert {m["code"] for m in errs} == {"ANIMATION_SAMPLER_INPUT_ACCESSOR_WITHOUT_BOUNDS"}


def test_validator_catches_non_unit_quaternion(motion, tmp_path):
    validate_gltf = validator_or_skip()
    out, js, blob = _export_gltf_pair(motion, tmp_path)
    anim = js["animations"][0]
    ch = next(c for c in anim["channels"] if c["target"]["path"] == "rotation")
    acc_i = anim["samplers"][ch["sampler"]]["output"]
    a = js["accessors"][acc_i]
    off = js["bufferViews"][a["bufferView"]].get("byteOffset", 0)
    q = np.frombuffer(bytes(blob), np.float32, a["count"] * 4, off).reshape(-1, 4).copy()
    q[5] *= 1.2  # one key 20 % too long
    blob[off:off + q.nbytes] = q.tobytes()
    a["min"], a["max"] = q.min(axis=0).tolist(), q.max(axis=0).tolist()  # keep min/max honest
    (tmp_path / "neg.bin").write_bytes(bytes(blob))
    out.write_text(json.dumps(js))
    report = validate_gltf(out)
    errs = [m for m in report["messages"] if m["severity"] == 0]
    assert [m["code"] for m in errs] == ["ACCESSOR_ANIMATION_SAMPLER_OUTPUT_NON_NORMALIZED_QUATERNION"], errs
    assert errs[0]["pointer"] == f"/animations/0/channels/{anim['channels'].index(ch)}/sampler"
    assert "20..23" in errs[0]["message"]  # key 5 = floats 20..23


def test_validator_missing_says_how_to_install(tmp_path, monkeypatch, motion):
    from dancekit.validate import ValidatorUnavailableError, validate_gltf

    out = GltfExporter().write(motion, tmp_path / "c.glb", mesh=False)
    monkeypatch.setenv("DANCEKIT_NODE_MODULES", str(tmp_path / "empty"))
    with pytest.raises(ValidatorUnavailableError, match="npm install --prefix tests/js"):
        validate_gltf(out)
    monkeypatch.setenv("PATH", str(tmp_path))  # no node on PATH
    monkeypatch.delenv("DANCEKIT_NODE_MODULES")
    if shutil.which("node") is None:
        with pytest.raises(ValidatorUnavailableError, match="node is not on PATH"):
            validate_gltf(out)


# -- real capture -------------------------------------------------------------------
@pytest.mark.data
def test_real_capture_exports_clean_and_matches_fk(tmp_path):
    """CMU salsa BVH (shared data) -> canonical Motion -> 30 fps GLB."""
    from tests.datapaths import data_dir
    from dancekit.plugins import host

    bvh = data_dir("cmu-salsa", "60_01_scaled.bvh")
    take = host().get("importer", "bvh").read(bvh)[0]
    m = take.motion.slice(0, min(take.motion.n_frames, 600))
    out = GltfExporter().write(m, tmp_path / "salsa.glb", fps=30, markers=build_markers(
        np.arange(0.0, 4.5, 60 / 95), tempo_bpm=95, beats_per_bar=4,
        segments=[{"start": 0.0, "end": 4.9, "take": take.name}], fps=30))
    r = m.resampled(30)
    js, blob = read_gltf(out)
    world = keyframe_world_positions(js, blob)
    got = np.stack([world[n] for n in r.skeleton.names], axis=1)
    np.testing.assert_allclose(got[:, 1:], r.positions[:, 1:], atol=5e-5)
    if shutil.which("node") is not None or os.environ.get("CI", "").lower() == "true":
        report = validator_or_skip()(out)
        assert report["errors"] == 0 and report["warnings"] == 0, report["messages"][:5]


def test_capsule_is_closed_outward_and_the_right_size():
    """The proxy body's capsule: every edge shared by two faces (closed), faces wound
    outward (their normals agree with the vertex normals), end to end length + 2 radius."""
    from dancekit.errors import ArgumentError
    from dancekit_plugins.gltf import capsule

    for length, radius, sections in ((0.3, 0.05, 10), (0.0, 0.02, 4), (1.0, 0.1, 16)):
        v, n, f = capsule(length, radius, sections)
        assert v.shape == (sections ** 2 + 2, 3) and f.shape == (2 * sections ** 2, 3)
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        assert np.all(counts == 2)
        face_n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        real = np.linalg.norm(face_n, axis=1) > 1e-12       # a zero-length cylinder has flat bands
        assert real.sum() >= 2 * sections * (sections - 1)
        assert np.all(np.sum(face_n * n[f].mean(axis=1), axis=1)[real] > 0)
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
        assert v[:, 2].max() - v[:, 2].min() == pytest.approx(length + 2 * radius)
        np.testing.assert_allclose(np.hypot(v[:, 0], v[:, 1]).max(), radius, rtol=1e-12)
    with pytest.raises(ArgumentError):
        capsule(0.1, 0.01, 5)
