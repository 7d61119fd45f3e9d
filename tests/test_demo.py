"""The README's main job: `dancekit demo` writes a valid GLB, markers and a moving preview."""
import json

import numpy as np
import pytest

from dancekit.cli import main
from dancekit.markers import validate_markers
from tests.test_gltf import validator_or_skip


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--out", str(out), "--preview", "gif", "--json"]) == 0
    return out


def test_demo_writes_clip_markers_and_preview(demo):
    for name in ("demo.wav", "demo.glb", "demo.beats.json", "demo.npz", "demo.gif", "demo.choreography.json"):
        assert (demo / name).exists(), name
    markers = json.loads((demo / "demo.beats.json").read_text())
    validate_markers(markers)
    assert 50 <= len(markers["beat_times"]) <= 70  # 30 s at 118 BPM
    assert markers["bpm"] == pytest.approx(118, rel=0.04)
    assert markers["audio"]["file"] == "demo.wav"


def test_demo_glb_passes_the_validator(demo):
    validate_gltf = validator_or_skip()
    report = validate_gltf(demo / "demo.glb")
    assert report["errors"] == 0 and report["warnings"] == 0, report["messages"][:5]


def test_demo_preview_shows_a_moving_figure(demo):
    from dancekit.preview import frame_motion_stats

    stats = frame_motion_stats(demo / "demo.gif", fps=20)
    assert stats["n_frames"] > 100
    assert np.median(stats["from_first"]) > 0.5  # the picture changes over time
    assert np.mean(stats["diffs"] > 0) > 0.8


def test_synthesised_clip_exports_and_previews(demo, tmp_path, capsys):
    assert main(["export", str(demo / "demo.npz"), "--format", "bvh", "--out", str(tmp_path / "d.bvh")]) == 0
    from dancekit_plugins.bvh import BvhImporter

    from dancekit.motion import Motion

    with np.load(demo / "demo.npz") as z:
        m = Motion.from_npz_dict({k: z[k] for k in z.files})
    back = BvhImporter().read(tmp_path / "d.bvh")[0].motion
    np.testing.assert_allclose(back.positions, m.positions, atol=1e-4)
    assert main(["preview", str(demo / "demo.glb"), "--out", str(tmp_path / "p.gif")]) == 0
    assert (tmp_path / "p.gif").stat().st_size > 10_000
