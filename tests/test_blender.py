"""Debian's Blender (3.4) imports an exported GLB headless.

Skips when ``blender`` is not on PATH, except under CI (``CI=true``, where
.ci/run installs it) or with ``DANCEKIT_REQUIRE_BLENDER=1``: then it fails
(``DANCEKIT_SKIP_BLENDER=1``, which also tells .ci/install-js.sh to leave
Blender out, makes it skip). One Blender run takes about 2 s on this machine.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import time

import numpy as np
import pytest

from tests.datapaths import skip_or_fail
from tests.test_gltf import GltfExporter, markers_for, smooth_motion

pytestmark = pytest.mark.slow

BLENDER_SCRIPT = r'''
import json, sys
import numpy as np
np.bool = bool  # Blender 3.4's glTF importer still calls np.bool (gone since numpy 1.24)
import bpy

path = sys.argv[sys.argv.index("--") + 1]
frames = [int(f) for f in sys.argv[sys.argv.index("--") + 2].split(",")]
bpy.ops.wm.read_factory_settings(use_empty=True)  # no default cube, camera or light
bpy.ops.import_scene.gltf(filepath=path)
arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
arm = arms[0]
heads = []
for frame in frames:
    bpy.context.scene.frame_set(frame)
    heads.append([list(arm.matrix_world @ pb.head) for pb in arm.pose.bones])
out = {
    "version": bpy.app.version_string,
    "armatures": [a.name for a in arms],
    "bones": [b.name for b in arm.data.bones],
    "action": arm.animation_data.action.name if arm.animation_data and arm.animation_data.action else None,
    "actions": {ac.name: list(ac.frame_range) for ac in bpy.data.actions},
    "fps": bpy.context.scene.render.fps / bpy.context.scene.render.fps_base,
    "meshes": [o.name for o in bpy.data.objects if o.type == "MESH"],
    "pose_names": [pb.name for pb in arm.pose.bones],
    "heads": heads,
}
print("DANCEKIT_JSON " + json.dumps(out))
'''


def _blender() -> str:
    exe = shutil.which("blender")
    if exe is None:
        msg = "blender is not installed (apt-get install blender python3-numpy; .ci/install-js.sh)"
        if os.environ.get("DANCEKIT_REQUIRE_BLENDER") == "1":
            pytest.fail(msg + " but DANCEKIT_REQUIRE_BLENDER=1")
        if os.environ.get("DANCEKIT_SKIP_BLENDER") == "1":  # .ci/install-js.sh was told to leave it out
            pytest.skip(msg + " (DANCEKIT_SKIP_BLENDER=1)")
        skip_or_fail(msg)
    return exe


def _blender_env(**extra) -> dict:
    """The environment for Debian's Blender: its embedded Python takes its prefix from the
    first ``python3`` on PATH, so a pyenv or venv python ahead of /usr/bin would hide the
    system numpy its glTF importer needs."""
    return dict(os.environ, PATH=os.pathsep.join(["/usr/bin", os.environ.get("PATH", "")]), **extra)


def test_blender_imports_bones_and_frame_range(tmp_path):
    exe = _blender()
    m = smooth_motion(seed=1, frames=75, fps=30.0)
    clip = GltfExporter().write(m, tmp_path / "clip.glb", markers=markers_for(m))
    script = tmp_path / "import_clip.py"
    script.write_text(BLENDER_SCRIPT)
    frames = [0, 12, 24, 36, 48]  # at 24 fps: 0, 0.5, ... 2 s, keyframes of the 30 fps clip
    t0 = time.perf_counter()
    run = subprocess.run([exe, "-b", "--factory-startup", "--python", str(script), "--", str(clip),
                          ",".join(map(str, frames))], capture_output=True, text=True, timeout=300,
                         env=_blender_env())
    seconds = time.perf_counter() - t0
    lines = [ln for ln in run.stdout.splitlines() if ln.startswith("DANCEKIT_JSON ")]
    assert run.returncode == 0 and lines, (run.stdout[-3000:], run.stderr[-3000:])
    res = json.loads(lines[0].split(" ", 1)[1])
    print(f"\nBlender {res['version']} import + 5 frame evaluations: {seconds:.1f} s")
    assert res["armatures"] == ["Armature"]
    assert sorted(res["bones"]) == sorted(m.skeleton.names)
    assert len(res["bones"]) == m.skeleton.n_joints
    assert res["meshes"] == ["Body"]
    # keys at t x scene fps: frames 0 .. (F - 1) / clip fps x scene fps
    start, end = res["actions"][res["action"]]
    assert start == pytest.approx(0.0, abs=1e-6)
    assert end == pytest.approx((m.n_frames - 1) / m.fps * res["fps"], abs=1e-3)
    # bone heads (Blender Z up: glTF (x, y, z) -> (x, -z, y)) agree with dancekit's FK
    heads = np.array(res["heads"])  # (5, J, 3)
    heads = np.stack([heads[..., 0], heads[..., 2], -heads[..., 1]], axis=-1)
    order = [res["pose_names"].index(n) for n in m.skeleton.names]
    want = m.sample(np.array(frames) / res["fps"]).positions
    err_mm = 1000 * np.linalg.norm(heads[:, order][:, 1:] - want[:, 1:], axis=-1).max()
    print(f"Blender bone heads vs dancekit FK: max {err_mm:.4f} mm")
    assert err_mm < 1.0


MARKERS_SCRIPT = r'''
import json, sys
import numpy as np
np.bool = bool  # Blender 3.4's glTF importer still calls np.bool (gone since numpy 1.24)
args = sys.argv[sys.argv.index("--") + 1:]
addon_dir, clip, sidecar = args
sys.path.insert(0, addon_dir)
import bpy, addon_utils
bpy.ops.wm.read_factory_settings(use_empty=True)
addon_utils.enable("dancekit_markers", default_set=True)
bpy.ops.import_scene.gltf(filepath=clip)
scene = bpy.context.scene
arm = [o for o in bpy.data.objects if o.type == "ARMATURE"][0]
action = arm.animation_data.action
out = {"fps": scene.render.fps / scene.render.fps_base, "frame_start": scene.frame_start,
       "timeline": [[m.name, m.frame] for m in scene.timeline_markers],
       "pose": [[m.name, m.frame] for m in action.pose_markers],
       "prop": action.get("dancekit")}
scene.timeline_markers.clear()
scene.timeline_markers.new("mine", frame=3)
bpy.ops.import_scene.dancekit_markers(filepath=sidecar)
out["from_sidecar"] = [[m.name, m.frame] for m in scene.timeline_markers]
print("DANCEKIT_JSON " + json.dumps(out))
'''


def test_blender_addon_turns_beat_markers_into_timeline_markers(tmp_path):
    """engines/blender/dancekit_markers.py: one timeline marker per beat on import."""
    from pathlib import Path

    from dancekit.markers import build_markers

    exe = _blender()
    m = smooth_motion(seed=2, frames=150, fps=30.0)
    beats = np.arange(0.1, m.duration, 0.5)
    markers = build_markers(beats, tempo_bpm=120.0, beats_per_bar=4, fps=m.fps,
                            sections=[{"start": 0.0, "end": 2.0, "label": "A"},
                                      {"start": 2.0, "end": float(m.duration), "label": "B"}])
    clip = GltfExporter().write(m, tmp_path / "clip.glb", markers=markers)
    sidecar = tmp_path / "clip.beats.json"
    sidecar.write_text(json.dumps(markers))
    script = tmp_path / "markers.py"
    script.write_text(MARKERS_SCRIPT)
    addon_dir = Path(__file__).resolve().parent.parent / "engines" / "blender"
    env = _blender_env(BLENDER_USER_CONFIG=str(tmp_path / "config"), BLENDER_USER_SCRIPTS=str(tmp_path / "scripts"))
    run = subprocess.run([exe, "-b", "--factory-startup", "--python", str(script), "--", str(addon_dir), str(clip),
                          str(sidecar)], capture_output=True, text=True, timeout=300, env=env)
    lines = [ln for ln in run.stdout.splitlines() if ln.startswith("DANCEKIT_JSON ")]
    assert run.returncode == 0 and lines, (run.stdout[-3000:], run.stderr[-3000:])
    res = json.loads(lines[0].split(" ", 1)[1])
    want = [int(round(t * res["fps"])) for t in beats]  # the importer keys the clip at t x fps from frame 0
    down = set(markers["downbeat_indices"])
    assert len(down) == int(np.ceil(len(beats) / 4))
    beat_marks = [(n, f) for n, f in res["timeline"] if n.startswith(("beat ", "bar "))]
    assert len(beat_marks) == len(beats)
    assert [f for _, f in beat_marks] == want  # one timeline marker per beat, on its frame
    assert [n for n, _ in beat_marks] == [f"bar {sorted(down).index(i) + 1}" if i in down else f"beat {i + 1}"
                                          for i in range(len(beats))]
    assert [[n, f] for n, f in res["timeline"] if n.startswith("section ")] == \
        [["section A", 0], ["section B", int(round(2.0 * res["fps"]))]]
    assert sorted(f for n, f in res["pose"]) == want
    assert json.loads(res["prop"])["beat_times"] == pytest.approx(list(beats))
    # the import operator on the sidecar: the same beats, other markers kept
    side = res["from_sidecar"]
    assert ["mine", 3] in side and [f for n, f in side if n.startswith(("beat ", "bar "))] == want
