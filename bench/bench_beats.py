"""Beat fidelity of `dancekit synth` over the shared music (issue 12's measures).

For each song and pack: the clip's beat markers (``beats.json``) against
librosa's plain ``beat_track`` on the same file: share of markers within
70 ms of a librosa beat, the median distance, the tempo ratio (clip / librosa),
the undanced seconds at the start and end (music before the first marker and
after the last), and the downbeats and beats per bar the markers carry.

    python bench/bench_beats.py --pack PACK [--pack PACK2 ...] [--music FILE ...]

Runs `dancekit synth` in a fresh process per song (what a user runs).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

DATA = Path(os.environ.get("DANCEKIT_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
SONGS = [DATA / "music/supertuxkart-data/hacienda.ogg", DATA / "music/supertuxkart-data/kart_grand_prix.ogg",
         DATA / "music/supertuxkart-data/subsea.ogg", DATA / "music/nexuiz-music/subcities.ogg"]


def librosa_beats(path: Path):
    import librosa
    import soundfile as sf

    y, sr = sf.read(str(path), dtype="float32", always_2d=True)
    y = y.mean(axis=1)
    tempo, frames = librosa.beat.beat_track(y=y, sr=sr, units="time")
    return float(np.atleast_1d(tempo)[0]), np.asarray(frames), len(y) / sr


def measure(song: Path, pack: str) -> dict:
    with tempfile.TemporaryDirectory() as out:
        r = subprocess.run([sys.executable, "-m", "dancekit.cli", "synth", str(song), "--pack", pack, "--out", out,
                            "--format", "npz", "--json"], capture_output=True, text=True)
        if r.returncode != 0:
            return {"song": song.name, "pack": pack, "error": r.stderr.strip()[-300:]}
        rep = json.loads(r.stdout)
        markers = json.loads(Path(rep["beats"]).read_text())
    tempo, ref, dur = librosa_beats(song)
    t = np.asarray(markers["beat_times"], dtype=float) + float(markers.get("audio", {}).get("offset", 0.0))
    d = np.abs(t[:, None] - ref[None, :]).min(axis=1) if len(ref) else np.full(len(t), np.inf)
    return {"song": song.name, "pack": pack, "librosa_bpm": round(tempo, 1), "clip_bpm": round(rep["tempo_bpm"], 1),
            "ratio": round(rep["tempo_bpm"] / tempo, 3), "within_70ms": round(float((d <= 0.07).mean()), 3),
            "median_ms": round(float(np.median(d) * 1000), 1), "undanced_start_s": round(float(t[0]), 1),
            "undanced_end_s": round(float(dur - t[-1]), 1), "beats_per_bar": (markers.get("time_signature") or {}).get("beats_per_bar"),
            "downbeats": len(markers.get("downbeat_indices", []))}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pack", action="append", required=True)
    ap.add_argument("--music", action="append", type=Path)
    a = ap.parse_args()
    rows = [measure(s, p) for p in a.pack for s in (a.music or SONGS)]
    keys = ["song", "pack", "librosa_bpm", "clip_bpm", "ratio", "within_70ms", "median_ms", "undanced_start_s",
            "undanced_end_s", "beats_per_bar", "downbeats"]
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        print("| " + " | ".join(str(r.get(k, r.get("error", ""))) for k in keys) + " |")


if __name__ == "__main__":
    main()
