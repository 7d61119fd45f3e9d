"""Debian's Blender (3.4) imports an exported GLB headless.

Skips when ``blender`` is not on PATH, unless ``DANCEKIT_REQUIRE_BLENDER=1``
(then it fails). One Blender run takes about 2 s on this machine.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import time

import numpy as np
import pytest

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
        pytest.skip(msg)
    return exe


def test_blender_imports_bones_and_frame_range(tmp_path):
    exe = _blender()
    m = smooth_motion(seed=1, frames=75, fps=30.0)
    clip = GltfExporter().write(m, tmp_path / "clip.glb", markers=markers_for(m))
    script = tmp_path / "import_clip.py"
    script.write_text(BLENDER_SCRIPT)
    frames = [0, 12, 24, 36, 48]  # at 24 fps: 0, 0.5, ... 2 s, keyframes of the 30 fps clip
    t0 = time.perf_counter()
    run = subprocess.run([exe, "-b", "--factory-startup", "--python", str(script), "--", str(clip),
                          ",".join(map(str, frames))], capture_output=True, text=True, timeout=300)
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
