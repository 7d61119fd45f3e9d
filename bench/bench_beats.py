"""Beat fidelity of `dancekit synth` over the shared music (issue 12's measures).

For each song and pack: the clip's beat markers (``beats.json``) against
librosa's plain ``beat_track`` on the same file (``librosa.load`` at its
default 22.05 kHz, as librosa's own examples): share of markers within
70 ms of a librosa beat, the median distance, the tempo ratio (clip / librosa),
the seconds not covered by the clip at the start and end, the longest span of
librosa beats with no dance (outside the clip or in an ``idle`` span), the
beats per bar and downbeats the markers carry, and the share of seams (cuts
between pieces that do not follow each other in their take) that fall on a
bar line (within 70 ms of a downbeat marker), and the share of section starts
where the dance changes move against the share elsewhere (`--phrase-seams W`
is passed to synth).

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

    y, sr = librosa.load(str(path))
    tempo, frames = librosa.beat.beat_track(y=y, sr=sr, units="time")
    _, untrimmed = librosa.beat.beat_track(y=y, sr=sr, units="time", trim=False)
    return float(np.atleast_1d(tempo)[0]), np.asarray(frames), len(y) / sr, np.asarray(untrimmed)


def undanced_span(ref: np.ndarray, dance: list[tuple[float, float]]) -> float:
    """Longest run (seconds, first to last beat of the run) of reference beats
    that lie in no dance span."""
    inside = np.zeros(len(ref), dtype=bool)
    for a, b in dance:
        inside |= (ref >= a - 1e-6) & (ref <= b + 1e-6)
    longest, start = 0.0, None
    for t, ok in zip(ref, inside):
        if not ok:
            start = t if start is None else start
            longest = max(longest, t - start)
        else:
            start = None
    return longest


def seam_times(choreography: dict, offset: float) -> np.ndarray:
    """Clip-timeline seconds of the seams: where a piece does not continue the previous one in its take."""
    segs = choreography["segments"]
    out = []
    for a, b in zip(segs[:-1], segs[1:]):
        if not (a["take"] == b["take"] and abs(a["take_frames"][1] - b["take_frames"][0]) < 1e-6):
            out.append(b["start_s"] - offset)
    return np.asarray(out)


def measure(song: Path, pack: str, extra: tuple = ()) -> dict:
    with tempfile.TemporaryDirectory() as out:
        r = subprocess.run([sys.executable, "-m", "dancekit.cli", "synth", str(song), "--pack", pack, "--out", out,
                            "--format", "npz", "--json", *extra], capture_output=True, text=True)
        if r.returncode != 0:
            return {"song": song.name, "pack": pack, "error": r.stderr.strip()[-300:]}
        rep = json.loads(r.stdout)
        markers = json.loads(Path(rep["beats"]).read_text())
        choreo = json.loads(Path(rep["choreography"]).read_text())
    tempo, ref, dur, ref_all = librosa_beats(song)
    off = float(markers.get("audio", {}).get("offset", 0.0))
    t = np.asarray(markers["beat_times"], dtype=float) + off
    d = np.abs(t[:, None] - ref[None, :]).min(axis=1) if len(ref) else np.full(len(t), np.inf)
    clip_end = off + float(rep["duration_s"])
    spans = markers.get("spans") or [{"start": 0.0, "end": clip_end - off, "kind": "dance"}]
    dance = [(off + s["start"], off + s["end"]) for s in spans if s["kind"] == "dance"]
    down = t[np.asarray(markers.get("downbeat_indices", []), dtype=int)] if markers.get("downbeat_indices") else np.zeros(0)
    seams = seam_times(choreo, 0.0)
    on_bar = (np.abs(seams[:, None] - down[None, :]).min(axis=1) <= 0.07).mean() if len(seams) and len(down) else None
    return {"song": song.name, "pack": pack, "librosa_bpm": round(tempo, 1), "clip_bpm": round(rep["tempo_bpm"], 1),
            "ratio": round(rep["tempo_bpm"] / tempo, 3), "within_70ms": round(float((d <= 0.07).mean()), 3),
            # librosa's default trims weak leading/trailing beats; against its untrimmed beats too
            "within_70ms_untrimmed": round(float((np.abs(t[:, None] - ref_all[None, :]).min(axis=1) <= 0.07).mean()), 3)
            if len(ref_all) else None,
            "median_ms": round(float(np.median(d) * 1000), 1), "uncovered_start_s": round(off, 1),
            "uncovered_end_s": round(float(dur - clip_end), 1),
            "undanced_beat_span_s": round(undanced_span(ref, dance), 1),
            "idle_s": round(sum(s["end"] - s["start"] for s in spans if s["kind"] == "idle"), 1),
            "beats_per_bar": (markers.get("time_signature") or {}).get("beats_per_bar"),
            "downbeats": len(markers.get("downbeat_indices", [])), "seams": int(len(seams)),
            "seams_on_bar": None if on_bar is None else round(float(on_bar), 3),
            "sections": len(markers.get("sections", [])),
            # changes of move where a music section starts, against the other music segments
            "seams_at_section_starts": (rep.get("phrase_seams") or {}).get("seams_at_section_starts"),
            "seams_elsewhere": (rep.get("phrase_seams") or {}).get("seams_elsewhere")}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pack", action="append", required=True)
    ap.add_argument("--music", action="append", type=Path)
    ap.add_argument("--json", type=Path, help="Also write the rows as JSON here.")
    ap.add_argument("--phrase-seams", type=float, help="Passed to synth (default: synth's).")
    a = ap.parse_args()
    extra = () if a.phrase_seams is None else ("--phrase-seams", str(a.phrase_seams))
    rows = [measure(s, p, extra) for p in a.pack for s in (a.music or SONGS)]
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))
    keys = ["song", "pack", "librosa_bpm", "clip_bpm", "ratio", "within_70ms", "within_70ms_untrimmed", "median_ms",
            "uncovered_start_s",
            "uncovered_end_s", "undanced_beat_span_s", "idle_s", "beats_per_bar", "downbeats", "seams",
            "seams_on_bar", "sections", "seams_at_section_starts", "seams_elsewhere"]
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        print("| " + " | ".join(str(r.get(k, r.get("error", ""))) for k in keys) + " |")


if __name__ == "__main__":
    main()
