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
