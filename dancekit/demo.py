"""`dancekit demo`: a 30 s song nobody danced to, choreographed with the starter pack."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .defaults import DEFAULT_SOLVER


def run_demo(out_dir, seconds: float = 30.0, preview: str | None = "mp4", solver: str = DEFAULT_SOLVER,
             progress=None) -> dict:
    """Write ``demo.wav``, ``demo.glb``, ``demo.beats.json``, ``demo.npz`` and a preview.

    Returns a report dict (paths, timings, objective).
    """
    import soundfile as sf

    from .errors import ArgumentError
    from .pack import load_pack
    from .starter import demo_song
    from .synth import synthesise
    from .clip import write_clip

    if not (4.0 <= seconds <= 600.0):
        raise ArgumentError(f"demo length must be 4-600 s, got {seconds}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    song = demo_song(seconds)
    wav = out / "demo.wav"
    tmp = out / ".demo.wav.tmp.wav"
    sf.write(tmp, np.asarray(song.samples, dtype=np.float32), 22050)
    tmp.replace(wav)
    from .plugins import host  # a flow: it resolves its providers itself

    plugins = host()
    pack = load_pack("starter", plugins)
    result = synthesise(wav, pack, solver=solver, progress=progress)
    report = write_clip(result, out, "demo", "glb", fps=30.0, exporter=plugins.exporter_for("glb"))
    if preview:
        from .preview import render_video

        import json

        markers = json.loads(Path(report["beats"]).read_text())
        video = render_video(result.motion, out / f"demo.{preview}", audio_path=wav, markers=markers)
        report["preview"] = str(video)
    report["music"] = str(wav)
    return report
