"""Write a large capture library for the scale benchmark: every take of a genre in
../shared/data/tang2018, as captured and mirrored, at five tempi (issue 16, item 4).

    python bench/make_scale_takes.py OUT [--genre W] [--tempi 0.9,0.95,1,1.05,1.1]

Each variant is a Tang take folder under OUT (never inside the repository):
``mirrored`` reflects the world through x = 0 (the importer finds the sides from
the body itself, so the dancer's left becomes the right); a tempo ``s`` stretches the
motion and the music together, as a record played at 1/s speed: the positions are
resampled to ``s`` times as many 25 fps frames and the audio to ``s`` times as many
samples at the same rate (pitch drops with the tempo), so the dance stays on its music.
25 waltz takes give 250 takes, ~20,000 beat segments. Then, for example:

    dancekit build-pack OUT --genre waltz --unit beat --graph knn --out PACK
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
DATA = REPO.parent / "shared" / "data"


def stretch(x: np.ndarray, factor: float) -> np.ndarray:
    """``x (T, ...)`` resampled to ``round(T * factor)`` frames by linear interpolation."""
    T = len(x)
    n = max(2, int(round(T * factor)))
    t = np.linspace(0.0, T - 1.0, n)
    flat = x.reshape(T, -1)
    out = np.stack([np.interp(t, np.arange(T), flat[:, i]) for i in range(flat.shape[1])], axis=1)
    return out.reshape((n,) + x.shape[1:])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("--genre", default="W", help="tang2018 genre letter: W, R, C or T")
    ap.add_argument("--tempi", default="0.9,0.95,1,1.05,1.1")
    a = ap.parse_args()
    import soundfile as sf

    from dancekit.spectral import resample

    if REPO in a.out.resolve().parents:
        sys.exit("write the library outside the repository")
    tempi = [float(s) for s in a.tempi.split(",")]
    takes = sorted((DATA / "tang2018").glob(f"DANCE_{a.genre}_*"))
    n = 0
    for take in takes:
        sk = json.loads((take / "skeletons.json").read_text())
        cfg = json.loads((take / "config.json").read_text())
        y, sr = sf.read(str(take / "audio.mp3"), dtype="float32", always_2d=True)
        y = y.mean(axis=1)
        for mirrored in (False, True):
            center = np.asarray(sk["center"], dtype=float)
            skel = np.asarray(sk["skeletons"], dtype=float)
            if mirrored:
                center[:, 0] *= -1.0
                skel[..., 0] *= -1.0
            for s in tempi:
                name = f"{take.name}_{'m' if mirrored else 'c'}{int(round(s * 100)):03d}"
                d = a.out / name
                d.mkdir(parents=True, exist_ok=True)
                (d / "skeletons.json").write_text(json.dumps({
                    "center": stretch(center, s).round(3).tolist(),
                    "skeletons": stretch(skel, s).round(3).tolist()}))
                (d / "config.json").write_text(json.dumps({k: int(round(v * s)) for k, v in cfg.items()}))
                audio = y if s == 1.0 else resample(y, sr, int(round(sr * s)))
                sf.write(str(d / "audio.mp3"), audio, sr, format="MP3")
                n += 1
                print(f"\r{n} takes written ({name})   ", end="", flush=True)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
