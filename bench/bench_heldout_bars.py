"""Bars on held-out captured songs (issue 12): each song danced by a pack built without it.

For each chosen take of DATA: `dancekit build-pack` on the other takes (a
fresh process), then `dancekit synth` on the take's own music, and the clip's
markers measured as in ``bench_beats.py`` (markers on librosa's beats, tempo
ratio, undanced span, metre, seams on bar lines). Prints one row per song and
the medians.

    python bench/bench_heldout_bars.py DATA... --genre waltz [--songs 6] [--json out.json]

The takes' analyses are read from the analysis cache, so the builds cost the
pack stages only once it is warm.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_beats import measure  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", nargs="+", type=Path)
    ap.add_argument("--genre", required=True)
    ap.add_argument("--songs", type=int, default=6, help="Held-out songs (evenly spread over DATA).")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    takes = sorted(a.data)
    pick = [takes[int(i)] for i in np.linspace(0, len(takes) - 1, min(a.songs, len(takes))).round()]
    rows = []
    for take in pick:
        with tempfile.TemporaryDirectory() as tmp:
            pack = Path(tmp) / f"{a.genre}-without-{take.name}"
            r = subprocess.run([sys.executable, "-m", "dancekit.cli", "build-pack",
                                *[str(t) for t in takes if t != take], "--genre", a.genre, "--out", str(pack),
                                "--json"], capture_output=True, text=True)
            if r.returncode != 0:
                rows.append({"song": take.name, "error": r.stderr.strip()[-300:]})
                continue
            unit = json.loads((pack / "pack.json").read_text())["unit"]
            row = measure(take / "audio.mp3", str(pack))
            row.update(song=take.name, pack=f"{a.genre} without it ({unit})")
            rows.append(row)
            print(json.dumps(row), flush=True)
    keys = ["song", "pack", "librosa_bpm", "clip_bpm", "ratio", "within_70ms", "within_70ms_untrimmed",
            "undanced_beat_span_s", "idle_s",
            "beats_per_bar", "downbeats", "seams", "seams_on_bar"]
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        print("| " + " | ".join(str(r.get(k, r.get("error", ""))) for k in keys) + " |")
    ok = [r for r in rows if "error" not in r]
    if ok:
        med = {k: float(np.median([r[k] for r in ok if r.get(k) is not None]))
               for k in ("within_70ms", "within_70ms_untrimmed", "undanced_beat_span_s", "seams_on_bar") if any(r.get(k) is not None for r in ok)}
        print("medians: " + ", ".join(f"{k} {v:.3f}" for k, v in med.items()))
        print(f"metre 3 on {sum(r.get('beats_per_bar') == 3 for r in ok)}/{len(ok)} songs")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
