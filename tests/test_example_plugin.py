"""The example third-party plugin (examples/dancekit-example-plugin), pip-installed into a
fresh venv, listed by `dancekit plugins` and used from the CLI: a synthesised clip
written with its exporter (`--format csv`) and a pack built with its learner."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import venv
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
EXAMPLE = REPO / "examples" / "dancekit-example-plugin"
pytestmark = pytest.mark.slow


def _run(cmd, cwd, env, timeout=600):
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{cmd} exited {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


@pytest.fixture(scope="module")
def venv_python(tmp_path_factory):
    """A venv that sees this environment's dancekit and libraries, plus the example plugin."""
    root = tmp_path_factory.mktemp("plugin-venv")
    venv.EnvBuilder(system_site_packages=True, with_pip=True, symlinks=True).create(root / "venv")
    py = root / "venv" / "bin" / "python"
    _run([py, "-m", "pip", "install", "--no-deps", "--disable-pip-version-check", EXAMPLE], cwd=root,
         env=dict(os.environ))
    return py


def test_example_plugin_is_listed_and_reachable(venv_python, tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "DANCEKIT_LOAD_PLUGINS"}
    dk = [venv_python, "-m", "dancekit.cli"]
    plugins = json.loads(_run(dk + ["plugins", "--json"], tmp_path, env).stdout)
    ex = {p["name"]: p for p in plugins["plugins"]}["example"]
    assert ex["distribution"] == "dancekit-example-plugin" and ex["version"] == "0.1.0" and ex["error"] is None
    assert sorted(ex["kinds"]) == ["exporter", "learner"] and plugins["formats"]["csv"] == "csv"
    # not in the plugins the switch names: not loaded
    off = json.loads(_run(dk + ["plugins", "--json"], tmp_path, dict(env, DANCEKIT_LOAD_PLUGINS="")).stdout)
    assert "DANCEKIT_LOAD_PLUGINS" in {p["name"]: p for p in off["plugins"]}["example"]["error"]

    # the exporter, from the CLI: a synthesised clip as CSV, one row per frame with the beats
    import soundfile as sf

    from dancekit.starter import demo_song

    song = demo_song(12.0)
    sf.write(tmp_path / "song.wav", np.asarray(song.samples, dtype=np.float32), 22050)
    rep = json.loads(_run(dk + ["synth", tmp_path / "song.wav", "--pack", "starter", "--format", "csv",
                                "--out", tmp_path / "out", "--json"], tmp_path, env).stdout)
    assert rep["clip"].endswith("song.csv")
    rows = list(csv.reader((tmp_path / "out" / "song.csv").open()))
    markers = json.loads((tmp_path / "out" / "song.beats.json").read_text())
    head, body = rows[0], rows[1:]
    assert head[:4] == ["frame", "time_s", "beat", "downbeat"] and "Hips_y" in head
    with np.load(tmp_path / "out" / "song.npz") as z:
        assert len(body) == len(z["rotations"])
    assert sum(int(r[2]) for r in body) == len(markers["beat_times"])
    assert sum(int(r[3]) for r in body) == len(markers["downbeat_indices"])
    assert min(float(r[head.index("Hips_y")]) for r in body) > 0.5  # world positions in metres, Y up
    assert len(body[0][head.index("Hips_y")].split(".")[1]) == 5  # the exporter's default precision
    assert plugins["exporter_options"]["csv"] == {"precision": "int"}

    # the plugin's own option, from the CLI: export the same motion with 2 decimals
    rep = json.loads(_run(dk + ["export", tmp_path / "out" / "song.npz", "--format", "csv", "--out",
                                tmp_path / "two.csv", "--exporter-option", "precision=2", "--json"],
                          tmp_path, env).stdout)
    two = list(csv.reader((tmp_path / "two.csv").open()))
    assert rep["written"].endswith("two.csv") and len(two) == len(rows)
    assert len(two[1][head.index("Hips_y")].split(".")[1]) == 2
    bad = subprocess.run([str(a) for a in dk + ["export", tmp_path / "out" / "song.npz", "--format", "csv", "--out",
                                                 tmp_path / "bad.csv", "--exporter-option", "decimals=2"]],
                         cwd=tmp_path, env=env, capture_output=True, text=True)
    assert bad.returncode == 2 and "takes precision" in bad.stderr and not (tmp_path / "bad.csv").exists()

    # the learner: a pack built with it, loaded back through its state
    code = (
        "import sys, numpy as np\n"
        "from dancekit.build import build_pack\n"
        "from dancekit.pack import load_pack\n"
        "from dancekit.plugins import host\n"
        "from dancekit.starter.choreographer import starter_takes\n"
        "takes = starter_takes(n_songs=3, seconds=20, seed=0)\n"
        "for t in takes: t.report['time_mapping_known'] = True\n"
        "s = build_pack(takes, 'starter', sys.argv[1], learner='knn', seed=0)\n"
        "p = load_pack(sys.argv[1], host())\n"
        "print(type(p.model).__module__, type(p.model).__name__, p.manifest['learner']['name'])\n")
    out = _run([venv_python, "-c", code, tmp_path / "knn-pack"], tmp_path, env).stdout.split()
    assert out[-3:] == ["dancekit_example", "KnnLearner", "knn"]
    rep = json.loads(_run(dk + ["synth", tmp_path / "song.wav", "--pack", tmp_path / "knn-pack", "--out",
                                tmp_path / "out2", "--json"], tmp_path, env).stdout)
    assert Path(rep["clip"]).is_file() and rep["pack"] == "knn-pack"
