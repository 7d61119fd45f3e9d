"""The `dancekit` command line: parses arguments, calls the library, reports.

Every command that a pipeline would read has ``--json``. Errors a user can
cause print one line (``dancekit: error: ...``) and exit with status 2.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import List, Optional

import typer

from .errors import DancekitError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Choreograph music with beat-length pieces of captured dance.")
pack_app = typer.Typer(add_completion=False, no_args_is_help=True, help="Genre packs.")
app.add_typer(pack_app, name="pack")


def _emit(obj, as_json: bool, text: str | None = None):
    if as_json:
        typer.echo(json.dumps(obj, indent=2, default=str))
    else:
        typer.echo(text if text is not None else json.dumps(obj, indent=2, default=str))


@app.command("plugins")
def plugins_cmd(as_json: bool = typer.Option(False, "--json", help="Print JSON.")):
    """List every plugin: name, kinds, distribution and version, or its load error."""
    from .plugins import host

    infos = [i.to_dict() for i in host().infos]
    lines = []
    for i in infos:
        where = f"{i['distribution']} {i['version']}" if i["distribution"] else "(no distribution)"
        if i["error"]:
            lines.append(f"{i['name']:<16} FAILED  {where}: {i['error']}")
        else:
            lines.append(f"{i['name']:<16} {','.join(i['kinds']) or '-':<24} {where}  ({i['module']})")
    _emit({"plugins": infos}, as_json, "\n".join(lines))


@app.command("inspect")
def inspect_cmd(path: Path = typer.Argument(..., help="A motion file/folder or an audio file."),
                importer: Optional[str] = typer.Option(None, help="Importer to use (default: the one that claims PATH)."),
                units: str = typer.Option("auto", help="BVH length units: auto, m or cm."),
                as_json: bool = typer.Option(False, "--json", help="Print JSON.")):
    """Report fps, frames, joints and rig mapping of motion, or tempo and beats of audio."""
    from .describe import describe

    opts = {"units": units} if path.suffix.lower() == ".bvh" else {}
    d = describe(path, importer, **opts)
    if as_json:
        _emit(d, True)
        return
    if d["kind"] == "audio":
        typer.echo(f"{d['path']}: audio, {d['duration_s']} s, {d['sample_rate_hz']} Hz, "
                   f"tempo {d['tempo_bpm']} BPM, {d['beats']} beats")
        return
    for t in d["takes"]:
        line = (f"{t['name']}: {t['frames']} frames at {t['fps']:g} fps ({t['duration_s']} s), "
                f"{t['joints']} canonical joints")
        if "source_joints" in t:
            line += f", {t['source_joints']} source joints"
        if "reconstruction_error" in t:
            r = t["reconstruction_error"]
            line += f", reconstruction error mean {r['mean_error_m'] * 100:.2f} cm, p99 {r['p99_error_m'] * 100:.2f} cm"
        typer.echo(line)
        if "mapping" in t:
            mapped = {k: v for k, v in t["mapping"].items() if v}
            typer.echo("  mapping: " + ", ".join(f"{k}->{v}" for k, v in mapped.items()))


def main(argv: list[str] | None = None) -> int:
    """Console entry point: run the app, turn DancekitError into one line + exit 2."""
    try:
        app(args=argv, standalone_mode=False)
    except DancekitError as e:
        msg = " ".join(str(e).split())
        typer.echo(f"dancekit: error: {msg}", err=True)
        return e.exit_code
    except (typer.Exit,) as e:
        return e.exit_code
    except typer.Abort:
        typer.echo("dancekit: aborted", err=True)
        return 130
    except Exception as e:  # click usage errors
        import click

        if isinstance(e, click.ClickException):
            e.show()
            return e.exit_code
        raise
    return 0


def run():
    """Console script ``dancekit``."""
    sys.exit(main())


if __name__ == "__main__":
    run()
