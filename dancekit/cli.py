"""The `dancekit` command line: parses arguments, calls the library, reports.

Every command that a pipeline would read has ``--json``. Errors a user can
cause print one line (``dancekit: error: ...``) and exit with status 2.
"""
from __future__ import annotations

import json
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import List, Optional

import numpy as np
import typer

from .errors import DancekitError
from .defaults import (DEFAULT_BALANCE, DEFAULT_BEAT_WEIGHT, DEFAULT_GAP, DEFAULT_MAX_USES, DEFAULT_OBJECTIVE,
                       DEFAULT_SOLVER)
from .storage import build_time
from .balance import BEAT_MARGIN, BEAT_TOLERANCE, MIN_FOLLOW, MUSIC_TOLERANCE
from .plugins import host

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Choreograph music with beat-length pieces of captured dance.")
pack_app = typer.Typer(add_completion=False, no_args_is_help=True, help="Genre packs.")
app.add_typer(pack_app, name="pack")


def _print_version(value: bool):
    if value:
        from . import __version__

        typer.echo(f"dancekit {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                                       help="Print dancekit's version and exit.")):
    """Choreograph music with beat-length pieces of captured dance."""


def _emit(obj, as_json: bool, text: str | None = None):
    if as_json:
        typer.echo(json.dumps(obj, indent=2, default=str))
    else:
        typer.echo(text if text is not None else json.dumps(obj, indent=2, default=str))


def _read_json(path: Path, what: str):
    try:
        return json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise DancekitError(f"{path}: not valid JSON {what} ({e}); give the file dancekit wrote") from None


@app.command("plugins")
def plugins_cmd(as_json: bool = typer.Option(False, "--json", help="Print JSON.")):
    """List every plugin: name, kinds, distribution, version and origin, or why it is not loaded;
    then the clip formats the exporters write."""
    from .plugins import LOAD_PLUGINS_ENV

    h = host()
    infos = [i.to_dict() for i in h.infos]
    formats = {fmt: exp.name for fmt, exp in sorted(h.formats().items())}
    exporter_options = {exp.name: {o: getattr((getattr(exp, "option_types", None) or {}).get(o, str), "__name__", "str")
                                   for o in getattr(exp, "options", ())} for exp in h.formats().values()}
    lines = []
    for i in infos:
        where = f"{i['distribution']} {i['version']}" if i["distribution"] else "(no distribution)"
        if i["error"]:
            lines.append(f"{i['name']:<16} FAILED  {where}: {i['error']}")
        else:
            lines.append(f"{i['name']:<16} {','.join(i['kinds']) or '-':<24} {where}  "
                         f"({i['module']}, {i['origin'] or 'no file'})")
    lines.append("clip formats: npz (dancekit), " + ", ".join(f"{f} ({e})" for f, e in formats.items()))
    lines += [f"exporter {e} options (--exporter-option NAME=VALUE): " + ", ".join(f"{o} ({t})" for o, t in opts.items())
              for e, opts in sorted(exporter_options.items()) if opts]
    if PLUGIN_COMMANDS:
        lines.append("plugin commands: " + ", ".join(f"{c} ({p})" for c, p in sorted(PLUGIN_COMMANDS.items())))
    lines += [f"commands of {p} refused: {why}" for p, why in sorted(REFUSED_COMMANDS.items())]
    lines.append(f"({LOAD_PLUGINS_ENV}=name,name restricts the third-party plugins that load)")
    _emit({"plugins": infos, "formats": formats, "exporter_options": exporter_options,
           "commands": dict(PLUGIN_COMMANDS),
           "refused_commands": dict(REFUSED_COMMANDS)}, as_json, "\n".join(lines))


@app.command("inspect")
def inspect_cmd(path: Path = typer.Argument(..., help="A motion file/folder or an audio file."),
                importer: Optional[str] = typer.Option(None, help="Importer to use (default: the one that claims PATH)."),
                units: str = typer.Option("auto", help="BVH length units: auto, m or cm."),
                as_json: bool = typer.Option(False, "--json", help="Print JSON.")):
    """Report fps, frames, joints and rig mapping of motion, or tempo and beats of audio."""
    from .describe import describe

    # the importer's own default (auto) is left out: the clock's analysis is then the one build-pack caches
    opts = {"units": units} if path.suffix.lower() == ".bvh" and units != "auto" else {}
    d = describe(path, host(), importer, **opts)
    if as_json:
        _emit(d, True)
        return
    if d["kind"] == "audio":
        typer.echo(f"{d['path']}: audio, {d['duration_s']} s, {d['sample_rate_hz']} Hz, "
                   f"tempo {d['tempo_bpm']} BPM, {d['beats']} beats")
        if d.get("tempo_map"):
            typer.echo("  changes tempo: " + ", ".join(f"{x['bpm']:.1f} BPM from {x['start_s']:.1f} s"
                                                       for x in d["tempo_map"]))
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
        if "repaired" in t:
            rp = t["repaired"]
            typer.echo(f"  repaired: {rp['points']} broken or missing points on {rp['frames']} frames (tracking dropouts, "
                       f"at most {rp['max_gap_frames']} frames long) filled by interpolation; frames "
                       + ", ".join(f"{a}-{b}" if b > a else f"{a}" for a, b in rp["spans"]))
        if "floor" in t:
            typer.echo(f"  floor: {t['floor']['floor_m'] * 100:.1f} cm removed, drift {t['floor']['drift_removed_m'] * 100:.1f} cm "
                       "removed with it (feet on y = 0 in every frame)")
        if "feet" in t:
            ft = t["feet"]
            typer.echo(f"  feet: contact left {ft['contact_share_left']:.0%}, right {ft['contact_share_right']:.0%}; "
                       f"lowest foot median {ft['float_m'] * 100:.1f} cm, both up {ft['both_up']:.0%}, "
                       f"skating {ft['skating']:.0%} of contact frames")
        if "mapping" in t:
            mapped = {k: v for k, v in t["mapping"].items() if v}
            typer.echo("  mapping: " + ", ".join(f"{k}->{v}" for k, v in mapped.items()))
    s = d.get("sync")
    if s and "error" in s:
        typer.echo(f"  clock: not estimated: {s['error']}")
    elif s:
        conf = s.get("confidence")
        typer.echo(f"  clock: music = {s['offset_s']:+.3f} s + {s['scale']:.4f} x motion ({s['method']}"
                   + (f", confidence {conf:.2f}" if conf is not None else "") + (", at the search limit" if s["at_limit"] else "")
                   + f"); capture's beat alignment (BAS) {s['bas_raw']:.3f} under the raw clock, {s['bas']:.3f} under this one")


@contextmanager
def _progress(enabled: bool = True):
    """A rich progress bar on stderr; yields a callback (stage, done, total). rich is imported
    only for a terminal (30 ms of a pipeline's cold start otherwise)."""
    if not (enabled and sys.stderr.isatty()):
        yield lambda *a, **k: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    tasks = {}
    with Progress(TextColumn("{task.description:<16}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TimeElapsedColumn(), console=Console(stderr=True), transient=False) as bar:
        def update(stage, done=0, total=1):
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=total)
            bar.update(tasks[stage], completed=done, total=total)
        yield update


def expand_takes(paths: list[Path], genre: str | None) -> tuple[list[Path], list[str]]:
    """Folders of takes become their takes; takes of another genre are skipped."""
    from .take import find_importer

    out, skipped = [], []
    for p in paths:
        try:
            imp = find_importer(p, host())
            candidates = [(p, imp)]
        except DancekitError:
            if not p.is_dir():
                raise
            candidates = []
            for child in sorted(p.iterdir()):
                try:
                    candidates.append((child, find_importer(child, host())))
                except DancekitError:
                    continue
            if not candidates:
                raise
        for c, imp in candidates:
            hint = getattr(imp, "genre_hint", lambda path: None)(c)  # optional in the contract
            if genre and hint and hint != genre:
                skipped.append(c.name)
            else:
                out.append(c)
    return out, skipped


@app.command("build-pack")
def build_pack_cmd(data: List[Path] = typer.Argument(..., help="Takes with music, or folders of takes."),
                   genre: str = typer.Option(..., help="Genre of the pack (takes of other genres are skipped)."),
                   out: Path = typer.Option(..., help="Pack folder to write."),
                   name: Optional[str] = typer.Option(None, help="Pack name (default: the folder name)."),
                   learner: Optional[str] = typer.Option(None, help="Learner plugin (default: ridge_nonneg for the descriptor rating, a ridge regression with no negative weight; ridge: the free fit; boosted for the paper's)."),
                   rating: str = typer.Option("descriptors", help="Rating: descriptors (music neighbours, motion prior, intensity, tempo, bar phase) or paper (correlation coefficients, mRMR)."),
                   sync: str = typer.Option("beats", help="Motion-to-music clock: beats (music beats on the dancer's kinetic minima) or envelope (onset cross-correlation)."),
                   balance: str = typer.Option(DEFAULT_BALANCE, "--balance", help=f"Music weight of the descriptor rating: follow (the default: the lowest held-out W whose dance follows the music's loudness at least as closely as the held-out dancers do, and with a correlation of at least {MIN_FOLLOW}), w (the largest whose held-out W is within {MUSIC_TOLERANCE:.0%} of the lowest), energy (the dance as energetic as the held-out dancers: fewer planted feet and calm repeats, lower G)."),
                   objective: str = typer.Option(DEFAULT_OBJECTIVE, "--objective", help="What the descriptor rating's learner fits: label (the default: the eq.-1 label of every pair as it is) or rank (how the candidates for one music segment differ from each other)."),
                   unit: str = typer.Option("auto", help="Segment unit: beat, bar (the genre's metre), or auto (bars when the dancers' motion repeats every one or two bars)."),
                   graph: str = typer.Option("auto", help="Transition graph: dense (every pair's cost), knn (each segment's nearest transitions from a faiss index; pip install 'dancekit[scale]'), or auto (knn above 5000 segments when faiss is installed)."),
                   max_uses: int = typer.Option(DEFAULT_MAX_USES, "--max-uses", help="Most times synth dances one captured segment in a song (0: no limit, the paper's plain optimum); the balance is cross-validated with it and the pack keeps it as synth's default."),
                   beat_weight: Optional[str] = typer.Option(None, "--beat-weight", show_default=False, help=f"Weight of the descriptor rating's beat term (label units; segments cut away from their dancer's kinetic minima rate worse): a number, or auto (the default): the smallest of 0-{DEFAULT_BEAT_WEIGHT} whose held-out dances exceed their dancers' beat alignment (BAS) by {BEAT_MARGIN:.0%} without dancing more than {BEAT_TOLERANCE:.0%} further from them than at {DEFAULT_BEAT_WEIGHT} ({DEFAULT_BEAT_WEIGHT} where there are no held-out takes to choose on). On tang2018 auto raised cha-cha's G, left waltz's and rumba's level, and made cha-cha's seams rougher (see README)."),
                   scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Analyse the takes on Dask: a scheduler address (tcp://HOST:PORT) or 'local' (a LocalCluster of max(--jobs, 2) workers)."),
                   motion_only: List[Path] = typer.Option([], "--motion-only", help="Capture without music (BVH) to add as graph nodes."),
                   negatives: float = typer.Option(4.0, help="Negative examples per positive."),
                   min_motion: float = typer.Option(0.15, "--min-motion", help="Leave segments moving slower than this fraction of the median segment out of the graph (0: keep all)."),
                   jobs: Optional[int] = typer.Option(None, help="Worker threads."),
                   seed: int = typer.Option(0, help="Random seed."),
                   no_cache: bool = typer.Option(False, "--no-cache", help="Recompute per-take analysis."),
                   as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON.")):
    """Learn a genre from captured dance and its music into a genre pack."""
    from .build import build_pack, check_build_args

    check_build_args(min_motion=min_motion, negative_ratio=negatives, objective=objective, rating=rating,
                     beat_weight=beat_weight)  # before reading any take
    from .solve import check_max_uses

    check_max_uses(max_uses)
    takes, skipped = expand_takes(data, genre)
    if not takes:
        raise DancekitError(f"no takes of genre {genre!r} in {', '.join(map(str, data))}")
    from contextlib import nullcontext

    from .batch import dask_session

    with (dask_session(scheduler, jobs) if scheduler else nullcontext()) as client, _progress() as progress:
        summary = build_pack(takes, genre, out, name=name, learner=learner, unit=unit, jobs=jobs, seed=seed,
                             negative_ratio=negatives, motion_only=tuple(motion_only),
                             min_motion=min_motion, use_cache=not no_cache, progress=progress,
                             rating=rating, sync_method=sync, balance_rule=balance, graph=graph,
                             client=client, max_uses=max_uses, objective=objective, beat_weight=beat_weight)
    summary["skipped_other_genres"] = skipped
    if as_json:
        _emit(summary, True)
        return
    typer.echo(f"pack {summary['pack']}: {summary['takes']} takes ({summary['music_takes']} with music), "
               f"{summary['beats']} beats, {summary['pairs']} pairs, {summary['graph_nodes']} graph nodes "
               f"of {summary['segments']} segments ({summary['still_segments']} still ones left out), "
               f"{summary['graph_edges']} edges ({summary['graph']} graph)")
    if summary["motion_only_takes"]:
        typer.echo("takes without music (graph nodes only, not training pairs): " + ", ".join(summary["motion_only_takes"]))
    typer.echo("sync per take (scale, offset s, confidence; capture's beat alignment under the raw clock -> chosen):")
    for k, v in summary["sync"].items():
        if v:
            conf = v.get("confidence")
            typer.echo(f"  {k:<14} {v['scale']:.4f} {v['offset_s']:+.3f}"
                       + (f"  conf {conf:.2f}" if conf is not None else "")
                       + (f"  BAS {v['bas_raw']:.3f} -> {v['bas']:.3f}" if v.get("bas") is not None else "")
                       + ("  (genre-median fallback)" if v.get("fallback") else ""))
    r = summary.get("rating") or {}
    if r.get("kind") == "paper":
        typer.echo(f"selected coefficients: {summary['selected_coefficients']}")
    typer.echo("accuracy (eq. 2, cross-validated by take): " + ", ".join(
        f"{k} {v:.3f}" for k, v in summary["accuracy"].items() if v is not None))
    if r.get("balance"):
        b = r["balance"]
        sp = list(b["heldout_spearman"].values())
        typer.echo(f"rating on held-out takes: Spearman with Dist_m {np.mean(sp):.3f} (prior alone "
                   f"{np.mean(list(b['heldout_spearman_prior'].values())):.3f}); chosen lambda {r['lambda']}, "
                   f"successor cost {r['successor_cost']:.4f}, music weight {r['music_weight']} "
                   f"(held-out W {b['heldout_W_m']:.4f} m, each segment danced at most "
                   f"{r.get('max_uses', 0) or 'any number of'} times a song)")
    line = music_metric_line(r)
    if line:
        typer.echo(line)
    typer.echo("stage timings (s): " + ", ".join(f"{k} {v:.1f}" for k, v in summary["timings_s"].items()))


def music_metric_line(rating: dict) -> str | None:
    """The pack rating's music-distance choice in words (None for packs without one)."""
    mm = rating.get("music_metric") if isinstance(rating.get("music_metric"), dict) else {}
    if not mm.get("chosen"):
        return None
    line = (f"music distance: {mm['chosen']} (the music neighbours' held-out ranking, Spearman: fitted "
            f"{mm.get('fitted')}, euclidean {mm.get('euclidean')})")
    by_k = mm.get("by_neighbours") if isinstance(mm.get("by_neighbours"), dict) else {}
    if "neighbours" in mm:  # packs built before the count was chosen have 24 and no line
        line += (f"; music neighbours: {mm['neighbours']}"
                 + (" (" + ", ".join(f"{k}: {q}" for k, q in by_k.items()) + ")" if by_k else ""))
    return line


@app.command("packs")
def packs_cmd(as_json: bool = typer.Option(False, "--json", help="Print JSON.")):
    """List the genre packs found (DANCEKIT_PACKS, per-user folder, the built-in dancekit/genres, plugins)."""
    from .pack import list_packs, pack_search_path, plugin_pack_dirs

    extra = plugin_pack_dirs(host())
    packs = list_packs(extra)
    lines = [f"{p['name']:<16} {p.get('genre', '?'):<10} {p.get('segments', '?'):>6} segments  {p['path']}"
             + ("  (shadowed)" if p.get("shadowed") else "") + (f"  ERROR {p['error']}" if "error" in p else "")
             for p in packs] or ["no packs found; searched: " + ", ".join(map(str, pack_search_path(extra)))]
    _emit({"packs": packs, "search_path": [str(p) for p in pack_search_path(extra)]}, as_json, "\n".join(lines))


@pack_app.command("info")
def pack_info_cmd(name: str = typer.Argument(..., help="Pack name or folder."),
                  as_json: bool = typer.Option(False, "--json", help="Print JSON.")):
    """Print a pack's manifest (after checking every file's checksum)."""
    from .pack import find_pack, plugin_pack_dirs, read_manifest, verify_files

    d = find_pack(name, plugin_pack_dirs(host()))
    manifest = read_manifest(d)
    verify_files(d, manifest)
    manifest = dict(manifest, path=str(d))
    if as_json:
        _emit(manifest, True)
        return
    m = manifest
    typer.echo(f"{m['name']} ({m['genre']}), format {m['format_version']}, dancekit {m['dancekit_version']}, {d}")
    typer.echo(f"  unit {m['unit']}, {m['fps']:g} fps, {len(m['takes'])} takes, graph {m['graph']['nodes']} nodes "
               f"/ {m['graph']['edges']} edges")
    mt = m.get("meter") if isinstance(m.get("meter"), dict) else {}
    if mt.get("meter"):
        typer.echo(f"  metre {mt['meter']} (the music's bar agrees with the dancer's on {mt.get('agree')}/"
                   f"{mt.get('takes')} takes, on {mt.get('agree_reproducible', '?')} of the "
                   f"{mt.get('reproducible', '?')} whose halves show the dancer the same bar; dancers' motion "
                   f"period {mt.get('motion_period_beats')} beats)")
    r = m.get("rating") if isinstance(m.get("rating"), dict) else {"kind": "paper"}
    if r.get("kind") == "descriptors":
        typer.echo(f"  rating descriptors ({', '.join(r.get('descriptors_used') or r.get('descriptors') or [])}), "
                   f"learner {m['learner']['name']} fitted to {r.get('objective', 'label')}; lambda {r.get('lambda')}, successor cost "
                   f"{r.get('successor_cost')}, music weight {r.get('music_weight')}, beat weight {r.get('beat_weight')}")
        b = r.get("balance") if isinstance(r.get("balance"), dict) else {}
        if "bas_needed" in b:
            typer.echo(f"  beat weight chosen on the held-out takes: their dances' BAS {b.get('bas')} "
                       f"against their dancers' {b.get('bas_dancers', '?')} (needed {b.get('bas_needed')})")
        line = music_metric_line(r)
        if line:
            typer.echo("  " + line)
    else:
        typer.echo(f"  rating paper, learner {m['learner']['name']}, {len(m['selected_coefficients'])} selected coefficients")
    on = " (eq. 2 on the rank objective's targets)" if r.get("objective") == "rank" else ""
    typer.echo(f"  accuracy{on}: " + ", ".join(f"{k} {v}" for k, v in m["accuracy"].items()))
    for t in m["takes"]:
        s = t.get("sync") or {}
        typer.echo(f"  take {t['name']:<14} {t['genre']:<8} {t['frames']:>6} frames, {t.get('segments', 0):>4} segments"
                   + (f", sync scale {s['scale']:.4f} offset {s['offset_s']:+.3f} s" if s else ""))
    files = ", ".join(f"{k} ({v['bytes']} B)" for k, v in m["files"].items())
    typer.echo(f"  files: {files}")
    typer.echo(f"  digest: {m['digest']} (sha256 of pack.json without it; covers every file)")


from .clip import NATIVE_FORMAT, export_motion  # noqa: E402


@app.command("synth")
def synth_cmd(ctx: typer.Context,
              music: List[Path] = typer.Argument(..., help="Music file (wav, flac, ogg, mp3); several, folders of them or a list file (one path per line) dance as a batch."),
              pack: str = typer.Option(..., help="Pack name or folder."),
              out: Path = typer.Option(..., help="Output folder."),
              solver: str = typer.Option(DEFAULT_SOLVER, help="Solver plugin: cpu, opencl or numpy."),
              fmt: str = typer.Option("glb", "--format", help="Clip format: glb, gltf, bvh, npz, or a format an exporter plugin adds (`dancekit plugins`)."),
              fps: float = typer.Option(30.0, help="Output frames per second."),
              pin: List[str] = typer.Option([], help="TIME=SEGMENT: tie the music moment (s) to a pack segment."),
              constraints: Optional[Path] = typer.Option(None, help="JSON constraints file (dancekit/schemas/constraints.schema.json)."),
              lam: Optional[float] = typer.Option(None, "--lambda", help="Weight of smoothness against music matching (default: the pack's cross-validated value)."),
              gap: float = typer.Option(DEFAULT_GAP, "--division-gap", help="Division-segment threshold g."),
              graph: str = typer.Option("auto", help="Transition graph: auto (the pack's: dense costs, or a large pack's nearest transitions), dense, or sparse (kept edges only)."),
              blend: float = typer.Option(0.5, "--blend", help="Seconds over which each seam's jump decays."),
              score_backend: str = typer.Option("numpy", "--score-backend", help="Correlation stage: numpy or opencl."),
              seed: int = typer.Option(0, help="Random seed (recorded; the optimum is deterministic)."),
              name: Optional[str] = typer.Option(None, help="Clip name (default: the music file's stem)."),
              no_mesh: bool = typer.Option(False, "--no-mesh", help="glTF without the proxy body."),
              no_foot_lock: bool = typer.Option(False, "--no-foot-lock", help="Leave the feet as assembled (no IK pinning of planted feet)."),
              phrase_seams: Optional[float] = typer.Option(None, "--phrase-seams", help="What playing a captured take on across the start of a music section costs, in good jumps (default 1; 0: no preference for changing move there)."),
              max_uses: Optional[int] = typer.Option(None, "--max-uses", help="Most times one captured segment is danced in the song (default: the pack's, 4 in packs built with the default; more where a small library dances a long song; 0: no limit, the paper's plain optimum, which loops a few calm segments)."),
              one_tempo: bool = typer.Option(False, "--one-tempo", help="Track one tempo for the whole song, even where the music changes tempo (by default the beats follow a change; the markers' tempo_map says where)."),
              start: Optional[float] = typer.Option(None, "--start", help="Dance from this second of the music (default: its start)."),
              end: Optional[float] = typer.Option(None, "--end", help="Dance up to this second of the music (default: its end)."),
              jobs: int = typer.Option(1, "--jobs", help="Batch: local worker processes (each loads the pack once)."),
              force: bool = typer.Option(False, "--force", help="Batch: dance songs whose clips are already complete in --out again."),
              scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Batch on Dask: a scheduler address (tcp://HOST:PORT) or 'local' (a LocalCluster of max(--jobs, 2) workers); a batch without it uses DASK_SCHEDULER_ADDRESS when set."),
              exporter_option: List[str] = typer.Option([], "--exporter-option", help="NAME=VALUE: an option the clip's exporter declares (`dancekit plugins` lists them; e.g. mesh=false for glb)."),
              layout: str = typer.Option("flat", "--layout", help="flat: OUT/NAME.glb beside NAME.npz, NAME.beats.json, NAME.choreography.json (published file by file, the choreography last); folder: the same files in OUT/NAME/, a link swapped in one atomic step, so a reader always finds a whole set."),
              as_json: bool = typer.Option(False, "--json", help="Print the report as JSON (a batch: one JSON line per song, then a summary line).")):
    """Choreograph MUSIC with a genre pack; writes the clip, an .npz and <clip>.beats.json.

    Several songs (files, folders, list files) are danced in one process as a
    batch: resumable (complete clip sets are skipped unless --force), --jobs N
    workers, a failing song reported without stopping the rest (exit 1 at the end)."""
    from .batch import LIST_SUFFIXES

    early = (ctx.obj or {}).get("music_audio")  # decoding since main() began (_prefetch_synth_music)
    one = not scheduler and len(music) == 1
    music_audio = early if one and early is not None and early.path == music[0].resolve() else None
    exporter = _exporter_for(fmt)
    exporter_options = _exporter_options(exporter, list(exporter_option))

    if not (1 <= jobs <= 256):
        raise DancekitError(f"--jobs must be between 1 and 256, got {jobs}")
    settings = dict(solver=solver, fps=fps, lam=lam, g=gap, score_backend=score_backend, graph=graph,
                    blend_seconds=blend, start_s=start, end_s=end, foot_lock=not no_foot_lock,
                    phrase_seams=phrase_seams, max_uses=max_uses, one_tempo=one_tempo, mesh=not no_mesh, layout=layout,
                    exporter_options=exporter_options)
    if scheduler or len(music) != 1 or music[0].is_dir() or music[0].suffix.lower() in LIST_SUFFIXES:
        return _synth_batch(music, pack, out, fmt, exporter, jobs, force, as_json, name=name, pins=list(pin),
                            scheduler=scheduler, constraints=constraints, settings=settings)
    music = music[0]
    from .clip import ClipLock, check_clip_out

    check_clip_out(out, name or music.stem, layout)  # before any work
    with ClipLock(out, name or music.stem) as lock:  # a second writer of this clip fails now, not later
        _synth_one(music, pack, out, fmt, exporter, lock, name, list(pin), constraints, settings, seed, as_json,
                   music_audio)


def _synth_one(music, pack, out, fmt, exporter, lock, name, pins, constraints, settings: dict, seed, as_json,
               music_audio=None):
    """``dancekit synth`` of one song (:func:`dancekit.batch.dance_song`), with its clip name locked;
    ``music_audio``: its :func:`dancekit.audio.prefetch_audio`, when started."""
    import time

    from .batch import SynthSettings, dance_song
    from .pack import load_pack
    from .synth import load_constraints

    t0 = time.perf_counter()
    p = load_pack(pack, host())
    if constraints is not None:
        pins = pins + load_constraints(constraints)
    load_s = time.perf_counter() - t0
    cfg = SynthSettings(fmt=fmt, pins=tuple(pins), **settings)
    with _progress(not as_json) as progress:
        report = dance_song(music, p, out, name or music.stem, cfg, exporter,
                            progress=lambda s: progress(s, 1, 1), lock=lock, audio=music_audio)
    clip, beats_path, choreo_path = Path(report["clip"]), Path(report["beats"]), Path(report["choreography"])
    report["seed"] = seed
    report["timings_s"]["load_pack_s"] = round(load_s, 4)
    if as_json:
        _emit(report, True)
        return
    typer.echo(f"wrote {clip} ({report['duration_s']} s, {report['segments_used']} segments, tempo "
               f"{report['tempo_bpm']:.1f} BPM), {beats_path.name}, {choreo_path.name}")
    typer.echo(f"objective {report['objective']:.4f} (lambda {report['lambda']}), solver {report['solver']}, "
               f"parts {report['parts']}")
    typer.echo("timings (s): " + ", ".join(f"{k[:-2]} {v:.3f}" for k, v in report["timings_s"].items()
                                           if k != "song_s"))  # song_s: the stages' total
    sm = report["seams"]
    if "seam_max_speed_mps" in sm:
        typer.echo(f"seams: {sm['seams']}, max speed {sm['seam_max_speed_mps']} m/s at seams vs "
                   f"{sm['inside_max_speed_mps']} inside; max accel {sm['seam_max_accel_mps2']} vs "
                   f"{sm['inside_max_accel_mps2']} m/s^2")
    v, ft = report.get("variety") or {}, report.get("feet") or {}
    if v.get("max_uses"):
        typer.echo(f"variety: {v['distinct_segments']} distinct segments, most used {v['most_uses']} times "
                   f"(limit {v['use_limit']}; over it by {v['over']}; {v['rounds']} solves, "
                   f"{v.get('repair_solves', 0)} window solves to repair)")
    if "contact_share" in ft:
        stand = f" (limit {v['standing_limit']:.0%})" if "standing_limit" in v else ""
        typer.echo(f"feet: a foot planted in {ft['contact_share']:.0%} of frames{stand}, skating "
                   f"{ft['skating']:.1%} of those, lock {'on' if ft.get('foot_lock') else 'off'}")


def _synth_batch(music, pack, out, fmt, exporter, jobs, force, as_json, name, pins, constraints, settings,
                 scheduler=None):
    """``dancekit synth`` of several songs (:mod:`dancekit.batch`), here or on a Dask cluster."""
    import time

    from .audio import prefetch_audio
    from .batch import (SynthSettings, batch_order, dask_session, expand_songs, plan_batch, run_batch, run_batch_dask,
                        summarise)
    from .pack import load_pack

    if name or pins or constraints:
        raise DancekitError("--name, --pin and --constraints name one song's clip or moments; "
                            "give them with a single song, not a batch")
    import os

    scheduler = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    t0 = time.perf_counter()
    songs = expand_songs(music)
    fmt = fmt.lstrip(".").lower()
    plan = plan_batch(songs, out, fmt, force=force, layout=settings["layout"])  # before any work: stems, --out
    order = None if scheduler else batch_order(plan, jobs)
    ahead = prefetch_audio(plan[order[0]]["song"]) if order else None  # decoding while the pack loads
    p = load_pack(pack, host())  # an unknown or broken pack fails here, once
    cfg = SynthSettings(fmt=fmt, **settings)
    with _progress(not as_json) as progress:
        done = [0]

        def tell(r):
            done[0] += 1
            progress("songs", done[0], len(plan))
            if as_json:
                typer.echo(json.dumps(r))
            else:
                what = {"ok": f"wrote {r.get('clip')} ({r.get('duration_s')} s, {r.get('seconds')} s to dance)",
                        "skipped": "complete, skipped (--force dances it again)",
                        "failed": f"FAILED: {r.get('error')}"}[r["status"]]
                typer.echo(f"{r['stem']}: {what}", err=r["status"] == "failed")

        progress("songs", 0, len(plan))
        if scheduler:
            with dask_session(scheduler, jobs) as client:
                results = run_batch_dask(plan, p, out, cfg, client, on_result=tell)
        else:
            results = run_batch(plan, p, pack, out, cfg, exporter, jobs=jobs, on_result=tell, order=order,
                                ahead=ahead)
    summary = summarise(results, time.perf_counter() - t0)
    summary.update(jobs=jobs, pack=p.name, out=str(out), scheduler=scheduler)
    if as_json:
        typer.echo(json.dumps({"summary": summary}))
    else:
        typer.echo(f"{summary['ok']} danced, {summary['skipped']} skipped, {summary['failed']} failed "
                   f"of {summary['songs']} songs in {summary['wall_s']:.1f} s ({summary['songs_per_hour']} songs/h)")
    if summary["failed"]:
        raise typer.Exit(1)


def _exporter_for(fmt: str):
    """The exporter of ``--format`` (None for dancekit's own npz), resolved once at the edge."""
    if fmt.lstrip(".").lower() == NATIVE_FORMAT:
        return None
    return host().exporter_for(fmt)


def _exporter_options(exporter, items: list[str]) -> dict:
    """``--exporter-option NAME=VALUE`` items as the keyword options ``exporter`` declares
    (``Exporter.options``), each converted by its ``option_types`` (``str`` where not given)."""
    if not items:
        return {}
    name = "npz (dancekit's own)" if exporter is None else f"exporter {exporter.name!r}"
    declared = tuple(getattr(exporter, "options", ())) if exporter is not None else ()
    types = dict(getattr(exporter, "option_types", {}) or {})
    import click

    out = {}
    for item in items:
        key, eq, raw = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise DancekitError(f"--exporter-option {item!r}: give NAME=VALUE")
        if key not in declared:
            raise DancekitError(f"--exporter-option {key}: {name} takes "
                                f"{', '.join(declared) if declared else 'no options'}")
        kind = types.get(key, str)
        try:  # click's own conversion, as for any typed option (true/false/on/off/1/0 for bool)
            if kind is not str and not raw.strip():  # click reads an empty bool as False
                raise click.BadParameter(raw)
            # a string keeps its spaces (a separator " " is a value); numbers and bools are trimmed
            value = click.types.convert_type(kind).convert(raw if kind is str else raw.strip(), None, None)
            if isinstance(value, float) and not np.isfinite(value):
                raise click.BadParameter(raw)
        except click.BadParameter:
            raise DancekitError(f"--exporter-option {key}={raw!r}: not a {getattr(kind, '__name__', kind)}") from None
        out[key] = value
    return out


def _motion_npz(path: Path):
    """A Motion from dancekit's own .npz; a truncated, foreign or pickled file is a DancekitError."""
    import zipfile

    from .motion import Motion

    try:
        with np.load(path, allow_pickle=False) as z:
            return Motion.from_npz_dict({k: z[k] for k in z.files})
    except (DancekitError, ValueError, OSError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as e:
        raise DancekitError(f"{path}: not a dancekit motion .npz ({type(e).__name__}: {e}); give the .npz that "
                            "dancekit synth or export wrote") from None


@app.command("export")
def export_cmd(motion_path: Path = typer.Argument(..., help="Motion: .npz from synth, .bvh, or a Tang take folder."),
               fmt: str = typer.Option("glb", "--format", help="glb, gltf, bvh, npz, or a format an exporter plugin adds (`dancekit plugins`)."),
               out: Optional[Path] = typer.Option(None, help="Output file (default: beside the input)."),
               markers: Optional[Path] = typer.Option(None, help="A beats.json to embed."),
               fps: Optional[float] = typer.Option(None, help="Resample to this fps."),
               no_mesh: bool = typer.Option(False, "--no-mesh", help="glTF without the proxy body."),
               in_place: bool = typer.Option(False, "--in-place", help="glTF with the root held at the origin."),
               exporter_option: List[str] = typer.Option([], "--exporter-option", help="NAME=VALUE: an option the exporter declares (`dancekit plugins` lists them)."),
               as_json: bool = typer.Option(False, "--json", help="Print JSON.")):
    """Convert a motion to an engine format."""
    from .errors import require_file
    from .take import read_takes

    exporter = _exporter_for(fmt)
    options = dict({"mesh": not no_mesh, "root_motion": not in_place}, **_exporter_options(exporter, list(exporter_option)))
    if fps is not None and not (1 <= fps <= 240):
        raise DancekitError(f"--fps must be between 1 and 240, got {fps}")
    src = require_file(motion_path, "motion file")
    if src.suffix.lower() == ".npz":
        motion = _motion_npz(src)
    else:
        motion = read_takes(src, host(), with_audio=False)[0].motion
    if fps:
        motion = motion.resampled(fps)
    mk = None
    if markers is not None:
        mk = _read_json(require_file(markers, "markers file"), "beat markers")
    if out is not None:
        target = out
    elif src.is_file():
        target = src.with_suffix(f".{fmt}")
    else:  # a take folder
        target = src.parent / f"{src.name}.{fmt}"
    if target.resolve() == src.resolve():
        raise DancekitError(f"{target}: output would overwrite the input; give --out")
    path = export_motion(motion, target, exporter, mk, **options)
    _emit({"written": str(path), "frames": motion.n_frames, "fps": motion.fps}, as_json, f"wrote {path}")


@app.command("validate")
def validate_cmd(file: Path = typer.Argument(..., help="A .glb or .gltf file."),
                 as_json: bool = typer.Option(False, "--json", help="Print the validator's report as JSON.")):
    """Run the Khronos glTF-Validator on a clip (needs node and the npm package)."""
    from .validate import validate_gltf

    report = validate_gltf(file)
    if as_json:
        _emit(report, True)
    else:
        typer.echo(f"{file}: {report['errors']} errors, {report['warnings']} warnings, {report['infos']} infos")
        for m in report.get("messages", [])[:20]:
            typer.echo(f"  {m.get('severity')}: {m.get('code')} {m.get('message')} {m.get('pointer', '')}")
    if report["errors"]:
        raise typer.Exit(1)


@app.command("demo")
def demo_cmd(out: Path = typer.Option(Path("demo-out"), help="Output folder."),
             seconds: float = typer.Option(30.0, help="Length of the demo song (s)."),
             preview: str = typer.Option("mp4", help="Preview format: mp4, gif or none."),
             solver: str = typer.Option(DEFAULT_SOLVER, help="Solver plugin."),
             as_json: bool = typer.Option(False, "--json", help="Print the report as JSON.")):
    """Make a demo song, dance it with the built-in starter pack, write GLB, markers and a preview."""
    from .demo import run_demo

    if preview not in ("mp4", "gif", "none"):
        raise DancekitError(f"--preview must be mp4, gif or none, got {preview!r}")
    with _progress(not as_json) as progress:
        report = run_demo(out, seconds=seconds, preview=None if preview == "none" else preview, solver=solver,
                          progress=lambda s: progress(s, 1, 1))
    if as_json:
        _emit(report, True)
        return
    typer.echo(f"demo song {report['music']}")
    typer.echo(f"clip      {report['clip']}  (markers {Path(report['beats']).name})")
    if "preview" in report:
        typer.echo(f"preview   {report['preview']}")


def _load_clip_motion(clip: Path):
    """A Motion from a clip path: .npz, .bvh, or a .glb/.gltf with its .npz beside it."""
    from .errors import require_file
    from .take import read_takes

    src = require_file(clip, "clip")
    npz = src if src.suffix.lower() == ".npz" else src.with_suffix(".npz")
    if npz.exists():
        return _motion_npz(npz)
    if src.suffix.lower() in (".glb", ".gltf"):
        raise DancekitError(f"{src}: previewing needs the motion: keep the {npz.name} that synth writes beside it")
    return read_takes(src, host())[0].motion


@app.command("preview")
def preview_cmd(clip: Path = typer.Argument(..., help="A clip: .npz/.bvh, or .glb with its .npz beside it."),
                out: Path = typer.Option(..., help="FILE.mp4 or FILE.gif (or FILE.html with --html)."),
                audio: Optional[Path] = typer.Option(None, help="Music to mux into the mp4."),
                html: bool = typer.Option(False, "--html", help="Write a self-contained three.js viewer page."),
                three: str = typer.Option("auto", "--three", help="three.js for --html: embed (an installed three package; the page works offline), cdn (loaded from jsDelivr when the page opens) or auto (embed when installed)."),
                as_json: bool = typer.Option(False, "--json", help="Print JSON.")):
    """Render a stick-figure preview with the beats flashing, or a three.js viewer page."""
    from . import preview as pv

    if three not in pv.THREE_SOURCES:
        raise DancekitError(f"--three must be one of {', '.join(pv.THREE_SOURCES)}, got {three!r}")
    three_source = None

    beats = clip.with_suffix(".beats.json")
    markers = _read_json(beats, "beat markers") if beats.exists() else None
    if html:
        glb = clip if clip.suffix.lower() == ".glb" else None
        if glb is None:
            glb = out.with_suffix(".glb")
            host().get("exporter", "gltf").write(_load_clip_motion(clip), glb, markers=markers)
        three_source = three if three != "auto" else ("embed" if pv.find_three_dir() is not None else "cdn")
        path = pv.write_viewer_html(glb, out, audio_path=audio, three=three_source)
        if three_source == "cdn" and not as_json:
            typer.echo(f"note: no three.js installed here; the page loads three.js {pv.THREE_VERSION} from "
                       "cdn.jsdelivr.net when opened. For a page that works offline: npm install three@"
                       f"{pv.THREE_VERSION} and set DANCEKIT_THREE_DIR to its folder", err=True)
    else:
        path = pv.render_video(_load_clip_motion(clip), out, audio_path=audio, markers=markers)
    _emit({"written": str(path), **({"three": three_source} if three_source else {})}, as_json, f"wrote {path}")


@app.command("eval")
def eval_cmd(data: Optional[List[Path]] = typer.Argument(None, help="Takes with music, or folders of takes."),
             genre: Optional[str] = typer.Option(None, help="Genre to evaluate (required with DATA)."),
             starter: int = typer.Option(0, "--starter", help="Evaluate on this many generated starter songs instead of DATA (a known answer: the scripted move families)."),
             methods: str = typer.Option("dancekit,sms,rhythm,random", help="Comma-separated methods."),
             folds: Optional[int] = typer.Option(None, help="Evaluate this many held-out songs (default: all)."),
             test: List[Path] = typer.Option([], "--test", help="Evaluate a pack trained on DATA against these takes (several paths may follow one --test)."),
             out: Path = typer.Option(Path("eval-out"), help="Folder for the table (markdown, JSON)."),
             plots: Optional[Path] = typer.Option(None, help="Folder for PNG plots."),
             seed: int = typer.Option(0, help="Random seed."),
             seeds: int = typer.Option(1, "--seeds", help="Run the whole evaluation this many times, at --seed, --seed + 1, ..., and report each method's G and W over the runs (the table and plots are the first run's)."),
             rating: str = typer.Option("descriptors", help="Rating of the evaluation packs: descriptors or paper."),
             balance: str = typer.Option(DEFAULT_BALANCE, "--balance", help="Music weight of the evaluation packs: follow, w or energy (see build-pack)."),
             objective: str = typer.Option(DEFAULT_OBJECTIVE, "--objective", help="What the evaluation packs' rating fits: label or rank (see build-pack)."),
             learner: Optional[str] = typer.Option(None, help="Learner for the evaluation packs (default: ridge_nonneg, a ridge regression with no negative weight; ridge, the free fit, with --rating paper)."),
             sync: str = typer.Option("beats", help="Motion-to-music clock: beats or envelope."),
             walks: int = typer.Option(10, help="Independent walks averaged for random and sms."),
             unit: str = typer.Option("auto", help="Segment unit of the evaluation packs: auto, beat or bar."),
             no_foot_lock: bool = typer.Option(False, "--no-foot-lock", help="Assemble every method's dance without pinning planted feet."),
             lam: Optional[float] = typer.Option(None, "--lambda", help="Smoothness weight (default: each pack's cross-validated value)."),
             max_uses: int = typer.Option(DEFAULT_MAX_USES, "--max-uses", help="Most times ours dances one segment in a song (0: the paper's plain optimum); the evaluation packs' balance is chosen with it."),
             beat_weight: Optional[str] = typer.Option(None, "--beat-weight", show_default=False, help="Beat-term weight of the evaluation packs: a number or auto (the default; see build-pack)."),
             landscape: bool = typer.Option(False, "--landscape", help="Also solve each held-out song at every point of its pack's balance table and report how the pack's choice compares with the table's best and median point for that song (DP-level G)."),
             as_json: bool = typer.Option(False, "--json", help="Print the result as JSON.")):
    """Leave-one-song-out evaluation against SMS, rhythm-matching and random baselines."""
    from .evaluate import check_seeds, evaluate_seeds, format_table
    from .solve import check_max_uses

    check_max_uses(max_uses)  # before reading any take
    check_seeds(seeds)
    from .balance import check_beat_weight

    beat_weight = None if beat_weight is None else check_beat_weight(beat_weight)  # None: build-pack's default
    from .rating import check_objective

    check_objective(objective, rating)
    known = None
    if starter:
        if data or test:
            raise DancekitError("give either DATA (and --test) or --starter N, not both")
        if not 3 <= starter <= 60:
            raise DancekitError(f"--starter must be between 3 and 60 songs, got {starter}")
        from .starter.choreographer import beat_families, starter_takes

        takes = starter_takes(n_songs=starter, seed=seed)
        for tk in takes:
            tk.report["time_mapping_known"] = True
        known = {tk.name: beat_families(tk.report) for tk in takes}
        genre, test_takes = "starter", None
    else:
        if not data or not genre:
            raise DancekitError("eval needs DATA and --genre (or --starter N)")
        takes, _ = expand_takes(data, genre)
        test_takes = expand_takes(test, genre)[0] if test else None
        if not takes:
            raise DancekitError(f"no takes of genre {genre!r} in {', '.join(map(str, data))}")
    with _progress(not as_json) as progress:
        result = evaluate_seeds(takes, genre, seeds=seeds,
                                methods=[m.strip() for m in methods.split(",") if m.strip()], folds=folds,
                                test_paths=test_takes, plots_dir=plots, seed=seed, progress=progress,
                                learner=learner, lam=lam, rating=rating, sync_method=sync, walks=walks, known=known,
                                balance_rule=balance, max_uses=max_uses, objective=objective, beat_weight=beat_weight,
                                unit=unit, foot_lock=not no_foot_lock, landscape=landscape)
    out.mkdir(parents=True, exist_ok=True)
    table = format_table(result)
    from .clip import write_atomic

    write_atomic(out / f"eval-{genre}.md", table.encode())
    write_atomic(out / f"eval-{genre}.json", json.dumps(result, indent=1, default=float).encode())
    if as_json:
        _emit(result, True)
    else:
        typer.echo(table)
        typer.echo(f"wrote {out / f'eval-{genre}.md'} and .json")


def spread_multi_options(argv: list[str], option: str = "--test") -> list[str]:
    """``--test A B C`` -> ``--test A --test B --test C`` (every value up to the next option).

    A typer list option takes one value per flag, so the paths after the
    first would otherwise be read as more DATA: held-out takes would end up
    in the training data.
    """
    out, taking = [], False
    for a in argv:
        if a == "--":
            taking = False
            out.append(a)
        elif a.startswith("-"):
            taking = a == option
            if a.startswith(option + "="):
                out.append(a)
            elif not taking:
                out.append(a)
        elif taking:
            out += [option, a]
        else:
            out.append(a)
    return out


#: Commands plugins added to ``app`` (name -> plugin), and plugins whose commands were refused.
PLUGIN_COMMANDS: dict[str, str] = {}
REFUSED_COMMANDS: dict[str, str] = {}
_COMMANDS_ADDED = False


def _command_name(c) -> str:
    return c.name or c.callback.__name__.replace("_", "-")


def add_plugin_commands(plugins) -> None:
    """Let each plugin of ``plugins`` add its commands (the ``dancekit_commands`` hook), once.

    A plugin whose hook raises, or whose commands take a name already taken, adds none
    (:data:`REFUSED_COMMANDS` says why); the others are not affected.
    """
    global _COMMANDS_ADDED
    if _COMMANDS_ADDED:
        return
    _COMMANDS_ADDED = True
    for impl in plugins.pm.hook.dancekit_commands.get_hookimpls():
        taken = {_command_name(c) for c in app.registered_commands} | {g.name for g in app.registered_groups}
        before = len(app.registered_commands)
        try:
            impl.function(app=app)
            new = [_command_name(c) for c in app.registered_commands[before:]]
            clash = sorted(set(new) & taken) or sorted({n for n in new if new.count(n) > 1})
            if clash:
                raise DancekitError(f"command name(s) {', '.join(clash)} already taken")
        except Exception as e:  # a broken plugin must not break the command line
            del app.registered_commands[before:]
            REFUSED_COMMANDS[impl.plugin_name] = f"{type(e).__name__}: {e}"
            continue
        PLUGIN_COMMANDS.update({n: impl.plugin_name for n in new})


def _prefetch_synth_music(argv: list[str]):
    """The :func:`dancekit.audio.prefetch_audio` of the one existing audio file among
    ``dancekit synth``'s arguments, decoding from now on while the
    plugins load and typer parses (~0.35 s of a fresh process, which the decoding, ~0.55 s
    for a 3-min ogg, would otherwise follow); None unless exactly one, and with ``--help``
    or ``--scheduler``. ``synth`` uses it only when it is the song it was given. A command
    that fails meanwhile exits once the decoding ends (the thread is not a daemon)."""
    from .audio import AUDIO_SUFFIXES, prefetch_audio

    if {"--help", "--scheduler"} & set(argv):  # nothing danced here, or not in this process
        return None
    found = [Path(a) for a in argv[1:] if not a.startswith("-") and Path(a).suffix.lower() in AUDIO_SUFFIXES]
    found = [p for p in found if p.is_file()]
    return prefetch_audio(found[0]) if len(found) == 1 else None


def main(argv: list[str] | None = None, plugins=None) -> int:
    """Console entry point: run the app, turn DancekitError into one line + exit 2.

    ``plugins`` (a :class:`dancekit.plugins.PluginHost`, default the installed
    plugins) may add commands first (:func:`add_plugin_commands`)."""
    try:
        build_time()  # numpy's f2py crashes on a malformed SOURCE_DATE_EPOCH: say so first
        argv = list(sys.argv[1:] if argv is None else argv)
        early = _prefetch_synth_music(argv) if argv[:1] == ["synth"] else None
        if argv[:1] != ["--version"]:
            add_plugin_commands(plugins or host())
        if argv[:1] == ["eval"]:
            argv = spread_multi_options(argv)
        # click hands back a command's exit status (typer.Exit) instead of raising it
        # when not standalone: keep it
        rv = app(args=argv, standalone_mode=False, obj={"music_audio": early})
        if rv == 130:  # typer turns KeyboardInterrupt (SIGINT) into Exit(130)
            typer.echo("dancekit: interrupted; nothing was written", err=True)
        if isinstance(rv, int) and rv != 0:
            return rv
    except DancekitError as e:
        msg = " ".join(str(e).split())
        typer.echo(f"dancekit: error: {msg}", err=True)
        return e.exit_code
    except (typer.Exit,) as e:
        return e.exit_code
    except typer.Abort:
        typer.echo("dancekit: aborted", err=True)
        return 130
    except Exception as e:  # usage errors from typer's (vendored) click
        if hasattr(e, "show") and isinstance(getattr(e, "exit_code", None), int):
            e.show()
            return e.exit_code
        raise
    return 0


def run():
    """Console script ``dancekit``."""
    sys.exit(main())


if __name__ == "__main__":
    run()
