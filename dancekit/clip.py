"""Writing a synthesised clip: the motion, its beat markers and its choreography."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .storage import write_atomic

#: dancekit's own motion format, written by the core; every other format is an exporter's.
NATIVE_FORMAT = "npz"


def check_clip_out(out_dir, stem: str) -> None:
    """Fail before any work if a clip could not be written: ``stem`` must be a plain
    file name and ``out_dir`` a folder this process can create and write in.

    Raises
    ------
    ArgumentError
    """
    import os
    import re
    import tempfile

    from .errors import ArgumentError

    if not re.fullmatch(r"[^/\\\x00]+", stem) or stem in (".", "..") or stem.startswith("."):
        raise ArgumentError(f"clip name {stem!r} must be a plain file name (no folders, not hidden); "
                            "pass another --name")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ArgumentError(f"{out}: exists and is not a folder; give an output folder")
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ArgumentError(f"{out}: cannot write there (permission denied); give a writable --out folder")
    if out.exists():
        try:
            with tempfile.TemporaryFile(dir=out):
                pass
        except OSError as e:
            raise ArgumentError(f"{out}: cannot write there ({e.strerror}); give a writable --out folder") from None


def markers_for(result, fps: float) -> dict:
    from .corpus import PACK_FPS
    from .markers import build_markers

    t0 = float(result.bounds[0, 0])
    keep = (result.beat_times >= t0 - 1e-6) & (result.beat_times <= result.bounds[-1, 1] + 1e-6)
    idx = np.flatnonzero(keep)
    down = np.intersect1d(result.downbeats, idx)
    down = np.searchsorted(idx, down)
    segs = [{"start": s["start_s"] - t0, "end": s["end_s"] - t0, "take": s["take"],
             "take_start": s["take_frames"][0] / PACK_FPS, "take_end": s["take_frames"][1] / PACK_FPS}
            for s in result.segments]
    b = np.asarray(result.bounds, dtype=float)
    idle = np.zeros(len(b), dtype=bool) if result.idle is None else np.asarray(result.idle, dtype=bool)
    spans = []
    for j in range(len(b)):  # runs of dance / idle segments
        kind = "idle" if idle[j] else "dance"
        if spans and spans[-1]["kind"] == kind:
            spans[-1]["end"] = b[j, 1] - t0
        else:
            spans.append({"start": b[j, 0] - t0, "end": b[j, 1] - t0, "kind": kind})
    sections = [{"start": s["start"] - t0, "end": s["end"] - t0, "label": s["label"]} for s in result.sections]
    return build_markers(result.beat_times[idx] - t0, downbeats=down if len(down) else None,
                         tempo_bpm=result.tempo_bpm, beats_per_bar=result.beats_per_bar,
                         strength=result.strength[idx], segments=segs, audio_path=result.audio_path,
                         audio_offset=t0, fps=fps, spans=spans, sections=sections)


def export_motion(motion, out_path: Path, exporter, markers: dict | None, **options) -> Path:
    """Write ``motion`` to ``out_path`` with ``exporter`` (an :class:`~dancekit.plugins.Exporter`),
    or as dancekit's own ``.npz`` when ``exporter`` is None.

    ``options`` (e.g. ``mesh``, ``root_motion``) reach the exporter only where it
    declares them (``exporter.options``).
    """
    if exporter is None:
        import io

        buf = io.BytesIO()
        np.savez(buf, **motion.to_npz_dict())
        write_atomic(out_path, buf.getvalue())
        return out_path
    accepted = set(getattr(exporter, "options", ()))
    return exporter.write(motion, out_path, markers=markers, **{k: v for k, v in options.items() if k in accepted})


def write_clip(result, out_dir, stem: str, fmt: str = "glb", fps: float = 30.0, mesh: bool = True,
               exporter=None) -> dict:
    """Write ``<stem>.<fmt>``, ``<stem>.npz``, ``<stem>.beats.json`` and ``<stem>.choreography.json``.

    ``exporter`` writes ``fmt`` (one of its ``extensions``); the caller picks
    it (``PluginHost.exporter_for``). ``fmt`` ``npz`` needs none. The set is
    written into a temporary folder beside them and moved in only when every
    file is complete, so a failure leaves none of them behind. Returns their
    paths.
    """
    import shutil
    import tempfile

    from .errors import ArgumentError

    fmt = str(fmt).lstrip(".").lower()
    if fmt != NATIVE_FORMAT:
        if exporter is None:
            raise ArgumentError(f"writing a .{fmt} clip needs its exporter (dancekit.plugins.PluginHost.exporter_for)")
        if f".{fmt}" not in exporter.extensions:
            raise ArgumentError(f"exporter {exporter.name!r} writes {', '.join(exporter.extensions)}, not .{fmt}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    markers = markers_for(result, fps)
    work = Path(tempfile.mkdtemp(prefix=f".{stem}.tmp-", dir=out))
    try:
        if fmt != NATIVE_FORMAT:
            export_motion(result.motion, work / f"{stem}.{fmt}", exporter, markers, mesh=mesh)
        export_motion(result.motion, work / f"{stem}.{NATIVE_FORMAT}", None, None)
        write_atomic(work / f"{stem}.beats.json", (json.dumps(markers, indent=1) + "\n").encode())
        choreo = {"objective": result.cost, "tempo_bpm": result.tempo_bpm, "timings_s": result.timings,
                  "report": result.report, "segments": result.segments}
        write_atomic(work / f"{stem}.choreography.json", (json.dumps(choreo, indent=1) + "\n").encode())
        for f in sorted(work.iterdir()):
            f.replace(out / f.name)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return {"clip": str(out / f"{stem}.{fmt}"), "beats": str(out / f"{stem}.beats.json"),
            "choreography": str(out / f"{stem}.choreography.json")}
