"""Songs that change tempo: the beats of ``dancekit synth`` against each part's own beats,
following the change (the default) and with ``--one-tempo``, in one run (issue 12).

    python bench/bench_tempo_change.py [--pack starter] [--pack PACK ...] [--json F]

Songs (written to a temporary folder, never into the repository):

* four starter songs joined on a bar line (128 -> 96, 96 -> 128, 120 -> 150 and
  140 -> 100 BPM, 45 s each; the generator's own beat times are the reference);
* three joins of real music at a beat of the first part (50 s of each; the reference
  is ``librosa.beat.beat_track`` on each part alone, at its own tempo): hacienda
  (129 BPM) -> subsea (152), subsea -> kart_grand_prix (136), hacienda -> the music of
  tang2018 DANCE_R_2 (rumba, 86 BPM).

Each song is danced by a fresh ``dancekit synth SONG --pack PACK --json`` process, as a
user runs it. Per song, pack and mode it prints the share of the clip's beat markers
within 70 ms of a reference beat in each part (at the clip's level: a dance at twice the
music's beat is checked against the reference beats and their midpoints), the tempo map's
change against the join, the dance tempo in each part with its ratio to the part's
reference tempo (one metrical level for the song: the same ratio in both parts) and the
metre found; then the medians over the songs.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".cache" / "numba"))
DATA = Path(os.environ.get("DANCEKIT_DATA", REPO.parent / "shared" / "data"))
CLI = [sys.executable, "-c", "import sys; from dancekit.cli import main; sys.exit(main(sys.argv[1:]))"]
SR = 22050
PART_S = 50.0


def starter_join(a_bpm: float, b_bpm: float, seconds: float = 45.0):
    """(samples, reference beats (s), join (s)): two starter songs joined on a bar line."""
    from dancekit.starter.music import make_song, section_bars

    secs = ["verse", "chorus", "verse"]
    a = make_song(float(a_bpm), secs, 3, SR, section_bars(seconds, a_bpm, secs))
    b = make_song(float(b_bpm), secs, 4, SR, section_bars(seconds, b_bpm, secs))
    at = np.asarray(a.beat_times)
    join = at[0] + (len(at) // 4) * 4 * 60.0 / a_bpm
    cut = int(round(join * SR))
    y = np.concatenate([np.asarray(a.samples[:cut], np.float32), np.asarray(b.samples, np.float32)])
    return y, np.concatenate([at[at < join - 1e-6], np.asarray(b.beat_times) + cut / SR]), cut / SR


def real_join(first: Path, second: Path):
    """(samples, reference beats (s), join (s)): ``PART_S`` s of each file, cut at a beat of
    the first (librosa's, on that part alone), from 20 s into each."""
    import librosa

    from dancekit.audio import load_audio

    parts, refs = [], []
    for k, f in enumerate((first, second)):
        y = load_audio(f, sample_rate=SR).samples
        y = np.asarray(y[int(20 * SR):int((20 + PART_S) * SR)], np.float32)
        _, beats = librosa.beat.beat_track(y=y, sr=SR, units="time")
        if k == 0:  # end the first part on a beat, so the second starts where a beat falls
            y = y[:int(round(beats[-1] * SR))]
            beats = beats[:-1]
        parts.append(y)
        refs.append(np.asarray(beats))
    join = len(parts[0]) / SR
    return np.concatenate(parts), np.concatenate([refs[0], refs[1] + join]), join


def dance(wav: Path, pack: str, out: Path, one_tempo: bool) -> dict:
    cmd = CLI + ["synth", str(wav), "--pack", pack, "--out", str(out), "--json", "--force"]
    r = subprocess.run(cmd + (["--one-tempo"] if one_tempo else []), capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"failed ({r.returncode}): {' '.join(cmd)}\n{r.stderr[-2000:]}")
    report = json.loads(r.stdout)
    markers = json.loads(Path(report["beats"]).read_text())
    report["marker_times"] = np.asarray(markers["beat_times"]) + markers["audio"]["offset"]
    report["markers_tempo_map"] = markers.get("tempo_map")
    return report


def measure(report: dict, ref: np.ndarray, join: float) -> dict:
    """On-beat shares per part against ``ref`` at the clip's level: where the dance is at
    twice the music's beat (``tempo.level`` 2), the reference has the midpoints too."""
    t = report["marker_times"]
    if report["tempo"].get("level") == 2.0:
        halves = [r for r in (ref[ref < join], ref[ref >= join]) if len(r) > 1]
        ref = np.sort(np.concatenate([ref] + [0.5 * (r[1:] + r[:-1]) for r in halves]))
    near = np.min(np.abs(t[:, None] - ref[None, :]), axis=1) < 0.07
    parts = [t < join, t >= join]
    tmap = report["tempo"]["map"]
    change = None if not tmap else min((abs(s["start_s"] - join) for s in tmap[1:]), default=None)
    bpm = [60.0 / float(np.median(np.diff(t[p]))) if p.sum() > 2 else float("nan") for p in parts]
    ref_parts = [ref[ref < join], ref[ref >= join]]
    ref_bpm = [60.0 / float(np.median(np.diff(r))) if len(r) > 2 else float("nan") for r in ref_parts]
    return {"on_beat": [round(float(near[p].mean()), 3) if p.any() else None for p in parts],
            "change_error_s": None if change is None else round(change, 2),
            "dance_bpm": [round(b, 1) for b in bpm],
            "beats_per_bar": report["meter"]["beats_per_bar"],
            "dance_to_music": [round(b / r, 2) for b, r in zip(bpm, ref_bpm)]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--pack", action="append", help="pack name or folder (repeat; default starter)")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    a = ap.parse_args()
    packs = a.pack or ["starter"]
    music = DATA / "music" / "supertuxkart-data"
    songs = {f"starter {x}->{y}": starter_join(x, y) for x, y in ((128, 96), (96, 128), (120, 150), (140, 100))}
    reals = [("hacienda->subsea", music / "hacienda.ogg", music / "subsea.ogg"),
             ("subsea->kart_grand_prix", music / "subsea.ogg", music / "kart_grand_prix.ogg"),
             ("hacienda->DANCE_R_2", music / "hacienda.ogg", DATA / "tang2018" / "DANCE_R_2" / "audio.mp3")]
    for name, f1, f2 in reals:
        if not (f1.exists() and f2.exists()):
            sys.exit(f"{f1} or {f2} is missing; set DANCEKIT_DATA to the shared data folder")
        songs[name] = real_join(f1, f2)
    import soundfile as sf

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for k, (name, (y, ref, join)) in enumerate(songs.items()):
            wav = tmp / f"song{k}.wav"
            sf.write(wav, y, SR)
            for pack in packs:
                for one in (False, True):
                    m = measure(dance(wav, pack, tmp / "out", one), ref, join)
                    rows.append({"song": name, "pack": pack, "mode": "--one-tempo" if one else "follow", **m})
                    print(f"{name:26s} {Path(pack).name:10s} {rows[-1]['mode']:12s} on beat (part 1, 2) "
                          f"{m['on_beat']}  change found {m['change_error_s']} s from the join  "
                          f"dance BPM {m['dance_bpm']} (x music {m['dance_to_music']}), "
                          f"metre {m['beats_per_bar']}", flush=True)
    print()
    for mode in ("follow", "--one-tempo"):
        sel = [r for r in rows if r["mode"] == mode]
        worse = [min(x for x in r["on_beat"] if x is not None) for r in sel]
        same = sum(1 for r in sel if abs(np.log(r["dance_to_music"][0] / r["dance_to_music"][1])) < 0.1)
        metre = sum(1 for r in sel if r["beats_per_bar"])
        print(f"{mode:12s} median over songs x packs of the worse part's on-beat share: "
              f"{statistics.median(worse):.3f} (lowest {min(worse):.3f}, {len(sel)} clips); "
              f"both parts at one dance-to-music ratio on {same}; a metre on {metre}")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
