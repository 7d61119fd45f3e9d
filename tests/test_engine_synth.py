"""Export issue, done-when: a synth result from a shared-data pack as GLB and BVH,
checked by the Khronos validator, three.js in headless chromium, and Blender."""
import json
import subprocess
import time

import numpy as np
import pytest

from dancekit.clip import write_clip
from dancekit.pack import load_pack
from dancekit.synth import synthesise
from tests.datapaths import data_dir
from tests.test_browser import sample_in_browser, served  # noqa: F401  (fixture)
from tests.test_gltf import validator_or_skip
from dancekit.plugins import host


@pytest.fixture(scope="module")
def synth_clip(small_pack, tmp_path_factory):
    out = tmp_path_factory.mktemp("engine")
    result = synthesise(data_dir("music", "supertuxkart-data", "kart_grand_prix.ogg"), load_pack(small_pack[0], host()))

    write_clip(result, out, "kart", "glb", exporter=host().exporter_for("glb"))
    write_clip(result, out, "kart", "bvh", exporter=host().exporter_for("bvh"))
    return out, result.motion


def test_synth_glb_passes_the_validator(synth_clip):
    validate_gltf = validator_or_skip()
    report = validate_gltf(synth_clip[0] / "kart.glb")
    assert report["errors"] == 0 and report["warnings"] == 0, report["messages"][:5]


def test_synth_bvh_reads_back(synth_clip):
    from dancekit_plugins.bvh import BvhImporter

    back = BvhImporter().read(synth_clip[0] / "kart.bvh")[0].motion
    m = synth_clip[1]
    assert back.n_frames == m.n_frames
    np.testing.assert_allclose(back.positions, m.positions, atol=1e-4)


def test_synth_glb_plays_in_three_js_like_dancekit_fk(synth_clip, served):  # noqa: F811
    import shutil

    folder, base = served
    shutil.copy(synth_clip[0] / "kart.glb", folder / "kart.glb")
    m = synth_clip[1]
    times = np.array([0.5, 10.03, 33.3, 61.7, (m.n_frames - 1) / m.fps - 0.02])
    res = sample_in_browser(base, "kart.glb", times)
    assert res["pageErrors"] == []
    got = np.array(res["positions"])
    err_mm = 1000 * np.linalg.norm(got[:, 1:] - m.sample(times).positions[:, 1:], axis=-1).max()
    print(f"\nsynth clip in three.js: max body-joint error {err_mm:.4f} mm")
    assert err_mm < 1.0
    assert res["userData"]["dancekit"]["beat_times"] == json.loads(
        (synth_clip[0] / "kart.beats.json").read_text())["beat_times"]


@pytest.mark.slow
def test_synth_glb_imports_into_blender(synth_clip, tmp_path):
    from tests.test_blender import BLENDER_SCRIPT, _blender, _blender_env

    exe = _blender()
    script = tmp_path / "import_clip.py"
    script.write_text(BLENDER_SCRIPT)
    t0 = time.perf_counter()
    run = subprocess.run([exe, "-b", "--factory-startup", "--python", str(script), "--",
                          str(synth_clip[0] / "kart.glb"), "0,24,48"], capture_output=True, text=True, timeout=600,
                         env=_blender_env())
    lines = [ln for ln in run.stdout.splitlines() if ln.startswith("DANCEKIT_JSON ")]
    assert run.returncode == 0 and lines, (run.stdout[-2000:], run.stderr[-2000:])
    res = json.loads(lines[0].split(" ", 1)[1])
    m = synth_clip[1]
    print(f"\nBlender import of the synth clip: {time.perf_counter() - t0:.1f} s")
    assert len(res["bones"]) == m.skeleton.n_joints
    start, end = res["actions"][res["action"]]
    assert start == pytest.approx(0.0, abs=1e-6)
    assert end == pytest.approx((m.n_frames - 1) / m.fps * res["fps"], abs=1e-3)
