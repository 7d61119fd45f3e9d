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

class TypoExporter(Exporter):
    name = "typo"
    extensions = (".typo",)
    options = ("scale",)
    option_types = {"sclae": float}  # a type for an option it does not declare
    def write(self, motion, path, markers=None, **options):
        return path

class NoStateLearner(Learner):
    name = "nostate"
    def fit(self, X, y):
        return self
    def predict(self, X):
        return X[:, 0]             # but no to_state() / from_state()

@hookimpl
def dancekit_exporters():
    return [HalfExporter(), TypoExporter()]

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
    assert "exporter 'typo': option_types that are not bool/int/float/str of its declared options" in bad.error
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


def _answering_plugin():
    """A plugin answering the firstresult importer hook for ``.seq`` files only."""
    import types

    from dancekit.hookspecs import hookimpl
    from dancekit.plugins import Importer

    class SeqImporter(Importer):
        name = "seq"

        asked: list = []

        def claims(self, path):  # the fallback for paths no plugin answered for
            self.asked.append(path.name)
            return False

        def read(self, path, **options):
            return []

    plug = types.ModuleType("answering")
    plug.importer = SeqImporter()
    plug.dancekit_importers = hookimpl(lambda: [plug.importer])
    plug.dancekit_importer_for = hookimpl(lambda path: plug.importer if path.suffix == ".seq" else None)
    return plug


def test_importer_is_found_by_the_firstresult_hook_then_by_claims(tmp_path, monkeypatch):
    import pytest

    from dancekit.errors import MotionFormatError

    plug = _answering_plugin()
    make_distribution(tmp_path)  # the toy plugin lists an importer but does not answer the hook
    monkeypatch.syspath_prepend(str(tmp_path))
    host = PluginHost(extra_plugins=[("answering", plug)])
    seq, bvh, toy, other = (tmp_path / n for n in ("a.seq", "b.bvh", "c.toy", "d.xyz"))
    for f in (seq, bvh, toy, other):
        f.write_text("")
    assert host.importer_for(seq) is plug.importer          # this plugin's answer
    assert host.importer_for(bvh).name == "bvh"             # the built-in bvh plugin's answer
    assert host.importer_for(toy).name == "toy"             # nobody answers: claims()
    assert host.importer_for(other, "toy").name == "toy"    # named
    with pytest.raises(MotionFormatError, match="no importer reads this"):
        host.importer_for(other)
    assert "a.seq" not in plug.importer.asked and "c.toy" in plug.importer.asked


def test_only_the_cli_and_the_flows_look_plugins_up_and_imports_have_no_cycle():
    """Providers are passed down: no module under dancekit/ but the CLI and the flows calls
    host(), and the package's import graph (function-level imports too) has no cycle."""
    import ast
    from pathlib import Path

    import dancekit

    root = Path(dancekit.__file__).parent
    edge = {"cli", "build", "synth", "evaluate", "batch", "demo", "plugins"}
    mods = {".".join(f.relative_to(root).with_suffix("").parts).replace(".__init__", "") or "__init__": f
            for f in root.rglob("*.py")}
    callers, graph = set(), {m: set() for m in mods}
    for m, f in mods.items():
        pkg = m.split(".")[:-1] if f.name != "__init__.py" else m.split(".")
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "host":
                callers.add(m)
            if isinstance(node, ast.ImportFrom) and node.level:
                base = pkg[:len(pkg) - node.level + 1] + ([node.module] if node.module else [])
                for t in [".".join(base)] + [".".join(base + [a.name]) for a in node.names]:
                    if t in mods and t != m:
                        graph[m].add(t)
    assert callers - edge == set(), f"modules looking plugins up themselves: {sorted(callers - edge)}"
    state = {}

    def visit(m, trail):
        state[m] = "open"
        for t in graph[m]:
            assert state.get(t) != "open", "import cycle: " + " -> ".join(trail + [m, t])
            if t not in state:
                visit(t, trail + [m])
        state[m] = "done"

    for m in mods:
        if m not in state:
            visit(m, [])


def _commands_plugin(name, clash=False):
    import types

    import typer

    from dancekit.hookspecs import hookimpl

    plug = types.ModuleType(name)

    def dancekit_commands(app):
        @app.command("synth" if clash else "hello")
        def hello(who: str = typer.Option("world", help="Whom to greet."),
                  as_json: bool = typer.Option(False, "--json")):
            """Greet (a plugin's command)."""
            typer.echo(json.dumps({"hello": who}) if as_json else f"hello {who}")

    plug.dancekit_commands = hookimpl(dancekit_commands)
    return plug


def test_defaults_have_one_home():
    """The solver, lambda, gap and learner defaults are written only in dancekit/defaults.py:
    every parameter (and CLI option) of that name elsewhere takes its default from there."""
    import ast
    from pathlib import Path

    import dancekit

    names = {"solver", "lam", "g", "gap", "learner"}
    found = []
    for f in Path(dancekit.__file__).parent.rglob("*.py"):
        if f.name == "defaults.py":
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ClassDef):  # dataclass fields: solver: str = "cpu"
                for st in node.body:
                    if isinstance(st, ast.AnnAssign) and isinstance(st.target, ast.Name) \
                            and st.target.id in names and isinstance(st.value, ast.Constant) \
                            and st.value.value is not None:
                        found.append(f"{f.name}:{st.lineno} {node.name}.{st.target.id} = {st.value.value!r}")
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            a = node.args
            pos = a.posonlyargs + a.args
            pairs = list(zip(pos[len(pos) - len(a.defaults):], a.defaults)) + list(zip(a.kwonlyargs, a.kw_defaults))
            for arg, d in pairs:
                if arg.arg not in names or d is None:
                    continue
                if isinstance(d, ast.Call) and d.args:  # typer.Option(DEFAULT, ...)
                    d = d.args[0]
                if isinstance(d, ast.Constant) and d.value is not None and d.value is not ...:
                    found.append(f"{f.name}:{node.lineno} {node.name}({arg.arg}={d.value!r})")
    assert not found, found


def test_plugins_add_commands_and_cannot_take_dancekits_own(monkeypatch, capsys):
    from dancekit import cli

    n_before = len(cli.app.registered_commands)
    monkeypatch.setattr(cli, "PLUGIN_COMMANDS", {})
    monkeypatch.setattr(cli, "REFUSED_COMMANDS", {})
    monkeypatch.setattr(cli, "_COMMANDS_ADDED", False)
    monkeypatch.setattr(cli.app, "registered_commands", list(cli.app.registered_commands))
    host = PluginHost(extra_plugins=[("greeter", _commands_plugin("greeter")),
                                     ("squatter", _commands_plugin("squatter", clash=True))])
    assert cli.main(["hello", "--who", "dancer", "--json"], plugins=host) == 0
    assert json.loads(capsys.readouterr().out) == {"hello": "dancer"}
    assert cli.PLUGIN_COMMANDS == {"hello": "greeter"}
    assert "synth" in cli.REFUSED_COMMANDS["squatter"] and "already taken" in cli.REFUSED_COMMANDS["squatter"]
    assert len(cli.app.registered_commands) == n_before + 1  # the squatter's command is gone
    assert cli.main(["hello", "--bogus"], plugins=host) == 2  # typer's usage error, as for any command
    assert cli.main(["plugins", "--json"], plugins=host) == 0
    listed = json.loads(capsys.readouterr().out)
    assert listed["commands"] == {"hello": "greeter"} and "squatter" in listed["refused_commands"]
