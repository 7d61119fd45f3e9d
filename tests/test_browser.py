"""three.js in headless Debian chromium plays an exported GLB like dancekit does.

A local http server (a thread) serves tests/js/three_page.html, the GLB and
three.js from tests/js/node_modules; tests/js/sample_three.mjs drives the
system chromium with playwright-core. GLTFLoader + AnimationMixer need no
WebGL, so this runs without a GPU.
"""
from __future__ import annotations

import functools
import http.server
import json
import os
import shutil
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tests.datapaths import skip_or_fail

from tests.test_gltf import GltfExporter, floor_rooted, markers_for, smooth_motion

JS = Path(__file__).resolve().parent / "js"
CHROMIUM = os.environ.get("DANCEKIT_CHROMIUM", "/usr/bin/chromium")


def _modules() -> Path:
    return Path(os.environ.get("DANCEKIT_NODE_MODULES", JS / "node_modules"))


def _require_tools():
    missing = []
    if shutil.which("node") is None:
        missing.append("node (apt-get install nodejs npm)")
    if not Path(CHROMIUM).exists():
        missing.append(f"chromium at {CHROMIUM} (apt-get install chromium)")
    for pkg in ("three", "playwright-core"):
        if not (_modules() / pkg / "package.json").exists():
            missing.append(f"npm package {pkg} (npm install --prefix tests/js)")
    if missing:
        skip_or_fail("browser test needs " + ", ".join(missing) + "; .ci/install-js.sh installs them")


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@pytest.fixture
def served(tmp_path):
    """(folder, base URL) of a local http server with the page and three.js."""
    _require_tools()
    shutil.copy(JS / "three_page.html", tmp_path / "index.html")
    (tmp_path / "three").symlink_to(_modules() / "three", target_is_directory=True)
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0),
                                             functools.partial(_QuietHandler, directory=str(tmp_path)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield tmp_path, f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


def sample_in_browser(base: str, glb_name: str, times: np.ndarray) -> dict:
    cmd = ["node", str(JS / "sample_three.mjs"), f"{base}/index.html", f"{base}/{glb_name}",
           json.dumps([float(t) for t in times]), CHROMIUM]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=90,
                         env=dict(os.environ, DANCEKIT_NODE_MODULES=str(_modules())))
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads(run.stdout)


def test_three_js_plays_the_clip_like_dancekit_fk(served):
    folder, base = served
    general = smooth_motion(seed=11, frames=90)
    m = floor_rooted(general)  # Root already the floor point under the Hips: every joint comparable
    markers = markers_for(m)
    GltfExporter().write(m, folder / "clip.glb", markers=markers)
    GltfExporter().write(general, folder / "general.glb")
    last = (m.n_frames - 1) / m.fps
    times = np.array([0.0, 0.37, 1.234, 2.05, last - 0.01])  # mostly between keyframes
    t0 = time.perf_counter()
    res = sample_in_browser(base, "clip.glb", times)
    seconds = time.perf_counter() - t0
    assert res["pageErrors"] == []
    assert res["revision"] == "187"
    assert res["names"] == list(m.skeleton.names)
    assert all(res["isBone"]) and res["skinnedBoneCounts"] == [m.skeleton.n_joints]
    assert res["duration"] == pytest.approx(last, abs=1e-5)
    got = np.array(res["positions"])  # (5, J, 3)
    want = m.sample(times).positions
    err_mm = 1000 * np.abs(np.linalg.norm(got - want, axis=-1)).max()
    print(f"\nthree.js r{res['revision']} in {res['browserVersion']}: max joint error {err_mm:.4f} mm "
          f"over 5 times x {m.skeleton.n_joints} joints ({seconds:.1f} s)")
    assert err_mm < 1.0
    # the check can fail: a different time is far off
    assert 1000 * np.abs(got[2] - m.sample(times[2:3] + 0.2).positions[0]).max() > 1.0
    # beat markers survive as clip.userData
    assert res["userData"]["dancekit"] == markers
    # Root-motion split of a motion whose Root tilts: body joints still within 1 mm between keys
    res2 = sample_in_browser(base, "general.glb", times)
    got2 = np.array(res2["positions"])
    err2_mm = 1000 * np.linalg.norm(got2[:, 1:] - general.sample(times).positions[:, 1:], axis=-1).max()
    print(f"tilted-Root motion, body joints: max error {err2_mm:.4f} mm")
    assert err2_mm < 1.0


@pytest.mark.data
def test_three_js_plays_a_real_capture(served):
    """CMU salsa BVH (shared data), 30 fps GLB: body joints within 1 mm in three.js."""
    from tests.datapaths import data_dir
    from dancekit.plugins import host

    folder, base = served
    take = host().get("importer", "bvh").read(data_dir("cmu-salsa", "60_01_scaled.bvh"))[0]
    m = take.motion.slice(0, 600).resampled(30)
    GltfExporter().write(m, folder / "salsa.glb")
    times = np.array([0.05, 1.01, 2.22, 3.33, 4.44])
    got = np.array(sample_in_browser(base, "salsa.glb", times)["positions"])
    err_mm = 1000 * np.linalg.norm(got[:, 1:] - m.sample(times).positions[:, 1:], axis=-1).max()
    print(f"\nsalsa capture in three.js: max body-joint error {err_mm:.4f} mm")
    assert err_mm < 1.0
