"""dancekit as a wheel: built with `python -m build`, installed into a fresh venv,
run from a folder outside the checkout (issue 15, item 1).

The venv sees the test environment's libraries (``--system-site-packages``)
so nothing is downloaded but the build backend; dancekit itself comes only
from the wheel (the test checks where it is imported from).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.slow


def _run(cmd, cwd, env, timeout=600):
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))} exited {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    dist = tmp / "dist"
    _run([sys.executable, "-m", "build", "--sdist", "--wheel", "--outdir", str(dist), str(REPO)], cwd=tmp,
         env=dict(os.environ), timeout=900)
    wheels = sorted(dist.glob("dancekit-*.whl"))
    sdists = sorted(dist.glob("dancekit-*.tar.gz"))
    assert len(wheels) == 1 and len(sdists) == 1, sorted(p.name for p in dist.iterdir())
    env_dir = tmp / "venv"
    venv.EnvBuilder(system_site_packages=True, with_pip=True, symlinks=True).create(env_dir)
    py = env_dir / "bin" / "python"
    _run([str(py), "-m", "pip", "install", "--no-deps", "--no-index", "--disable-pip-version-check", str(wheels[0])],
         cwd=tmp, env=dict(os.environ))
    work = tmp / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items()
           if k not in ("DANCEKIT_PACKS", "DANCEKIT_THREE_DIR", "DANCEKIT_NODE_MODULES", "PYTHONPATH")}
    env.update(XDG_DATA_HOME=str(tmp / "xdg"), PATH=f"{env_dir / 'bin'}{os.pathsep}{env.get('PATH', '')}")
    return {"wheel": wheels[0], "python": py, "dancekit": env_dir / "bin" / "dancekit", "cwd": work, "env": env,
            "venv": env_dir}


def test_wheel_holds_the_package_data(installed):
    names = set(zipfile.ZipFile(installed["wheel"]).namelist())
    for f in ("pack.schema.json", "beat-markers.schema.json", "constraints.schema.json"):
        assert f"dancekit/schemas/{f}" in names
    for f in ("pack.json", "library.npz", "features.npz", "graph.npz", "model.npz", "model.json"):
        assert f"dancekit/genres/starter/{f}" in names
    assert "dancekit/starter/music.py" in names and "dancekit_plugins/gltf.py" in names
    meta = next(n for n in names if n.endswith(".dist-info/METADATA"))
    requires = [ln for ln in zipfile.ZipFile(installed["wheel"]).read(meta).decode().splitlines()
                if ln.startswith("Requires-Dist:")]
    assert any(ln.split()[1].startswith("numba") for ln in requires)


def test_installed_wheel_runs_from_outside_the_checkout(installed):
    run = lambda *a: _run([str(installed["dancekit"]), *a], cwd=installed["cwd"], env=installed["env"])  # noqa: E731
    where = _run([str(installed["python"]), "-c", "import dancekit, dancekit_plugins; "
                  "print(dancekit.__file__); print(dancekit_plugins.__file__)"],
                 cwd=installed["cwd"], env=installed["env"]).stdout.split()
    assert all(Path(w).is_relative_to(installed["venv"]) for w in where), where  # not the checkout

    from dancekit import __version__

    assert run("--version").stdout.strip() == f"dancekit {__version__}"
    packs = run("packs").stdout
    assert "starter" in packs and str(installed["venv"]) in packs
    run("demo", "--out", "demo")
    demo = installed["cwd"] / "demo"
    assert (demo / "demo.glb").stat().st_size > 10_000 and (demo / "demo.beats.json").is_file()
    res = json.loads(run("synth", str(demo / "demo.wav"), "--pack", "starter", "--out", "out", "--json").stdout)
    glb = installed["cwd"] / "out" / "demo.glb"
    assert glb.is_file() and Path(res["clip"]).name == "demo.glb" and res["music_segments"] > 10
    r = run("preview", str(glb), "--html", "--out", "view.html")
    page = (installed["cwd"] / "view.html").read_text()
    # no three.js is installed beside the wheel: the page loads it from the CDN, and says so
    assert "cdn.jsdelivr.net/npm/three@" in page and "cdn.jsdelivr.net" in r.stderr
    assert 'id="dancekit-glb">Z2xURg' in page  # the clip itself is embedded ("glTF" in base64)
