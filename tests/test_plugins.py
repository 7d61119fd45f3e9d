"""The plugin host: built-ins and a third-party distribution through entry points."""
import json
import subprocess
import sys
import textwrap

from dancekit.plugins import PluginHost

PLUGIN = '''
from pathlib import Path
from dancekit.hookspecs import hookimpl
from dancekit.plugins import Importer

CALLS = []

class ToyImporter(Importer):
    name = "toy"
    def claims(self, path):
        return Path(path).suffix == ".toy"
    def read(self, path, **options):
        CALLS.append(str(path))
        return []

@hookimpl
def dancekit_importers():
    return [ToyImporter()]

@hookimpl
def dancekit_pack_dirs():
    return [Path(__file__).parent / "packs"]
'''


def make_distribution(root, name="dancekit_toy", broken=False):
    """A throwaway installed distribution: a module plus a .dist-info with entry points."""
    (root / f"{name}.py").write_text(PLUGIN if not broken else "raise ImportError('toy plugin is broken')\n")
    info = root / f"{name}-0.3.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.3.1\n")
    (info / "entry_points.txt").write_text(f"[dancekit]\n{name.split('_')[-1]} = {name}\n")


def test_builtins_load_through_entry_points():
    host = PluginHost()
    by_name = {i.name: i for i in host.infos}
    assert {"bvh", "tang"} <= set(by_name)
    assert by_name["tang"].distribution == "dancekit"
    assert "importer" in by_name["tang"].kinds and by_name["tang"].error is None
    assert {"bvh", "tang"} <= set(host.providers("importer"))


def test_third_party_distribution_is_listed_and_called(tmp_path, monkeypatch):
    make_distribution(tmp_path)
    make_distribution(tmp_path, "dancekit_brokenplug", broken=True)
    monkeypatch.syspath_prepend(str(tmp_path))
    host = PluginHost()
    info = {i.name: i for i in host.infos}
    assert info["toy"].distribution == "dancekit_toy" and info["toy"].version == "0.3.1"
    assert set(info["toy"].kinds) == {"importer", "packs"}
    assert "toy plugin is broken" in info["brokenplug"].error
    assert info["tang"].error is None  # the others keep working
    imp = host.get("importer", "toy")
    f = tmp_path / "x.toy"
    f.write_text("")
    assert imp.claims(f) and imp.read(f) == []
    import dancekit_toy
    assert dancekit_toy.CALLS == [str(f)]
    assert tmp_path / "packs" in host.pack_dirs()


def test_cli_plugins_json_lists_third_party(tmp_path):
    make_distribution(tmp_path)
    env_code = textwrap.dedent(f"""
        import sys; sys.path.insert(0, {str(tmp_path)!r})
        from dancekit.cli import main; sys.exit(main(['plugins', '--json']))
    """)
    out = subprocess.run([sys.executable, "-c", env_code], capture_output=True, text=True, check=True)
    plugins = {p["name"]: p for p in json.loads(out.stdout)["plugins"]}
    assert plugins["toy"]["kinds"] == ["importer", "packs"]
    assert plugins["bvh"]["distribution"] == "dancekit"


BAD_PLUGIN = '''
from dancekit.hookspecs import hookimpl
from dancekit.plugins import Exporter, Learner

class HalfExporter(Exporter):
    name = "half"
    extensions = (".half",)        # but no write()

class NoStateLearner(Learner):
    name = "nostate"
    def fit(self, X, y):
        return self
    def predict(self, X):
        return X[:, 0]             # but no to_state() / from_state()

@hookimpl
def dancekit_exporters():
    return [HalfExporter()]

@hookimpl
def dancekit_learners():
    return [NoStateLearner]
'''


def test_a_provider_that_breaks_its_contract_is_refused_by_name(tmp_path, monkeypatch):
    (tmp_path / "dancekit_badplug.py").write_text(BAD_PLUGIN)
    info = tmp_path / "dancekit_badplug-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: dancekit_badplug\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[dancekit]\nbadplug = dancekit_badplug\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    host = PluginHost()
    bad = {i.name: i for i in host.infos}["badplug"]
    assert "exporter 'half': no write()" in bad.error
    assert "learner 'nostate': no to_state(), no from_state()" in bad.error and bad.kinds == []
    assert "half" not in host.providers("exporter") and "nostate" not in host.providers("learner")
    assert "half" not in host.formats() and {"glb", "gltf", "bvh"} <= set(host.formats())
    import pytest

    with pytest.raises(Exception, match="unknown clip format 'half'; available: bvh, glb, gltf, npz"):
        host.exporter_for("half")


def test_load_plugins_switch_keeps_builtins_and_named_ones(tmp_path, monkeypatch):
    make_distribution(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    host = PluginHost(load_only="")
    info = {i.name: i for i in host.infos}
    assert "DANCEKIT_LOAD_PLUGINS" in info["toy"].error and "toy" not in host.providers("importer")
    assert info["tang"].error is None and "tang" in host.providers("importer")  # dancekit's own always load
    monkeypatch.setenv("DANCEKIT_LOAD_PLUGINS", "toy")
    host = PluginHost()
    assert "toy" in host.providers("importer")
    assert {i.name: i for i in host.infos}["toy"].origin.endswith("dancekit_toy.py")
