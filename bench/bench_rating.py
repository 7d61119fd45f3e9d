"""The descriptor rating's score stage at library scale: closed form against the descriptor table.

A pack whose learner is linear (``ridge``, the default) is rated over the
``(n, W)`` grid in closed form (:func:`dancekit.descriptors.descriptor_scores`);
any other learner gets the ``(n * W, 5)`` descriptor table and ``predict``.
This times both on the same pack and song in one run: the whole score stage
as synth runs it (:func:`dancekit.score.pack_scores`: music neighbours, the
rating, the clip), median of ``--runs`` after a warm-up, the peak memory
each allocates (tracemalloc), their ratio and the largest difference.

    python bench/bench_rating.py --pack /path/to/pack [--music FILE] [--runs 5]
"""
from __future__ import annotations

import argparse
import os
import sys
import tracemalloc
from pathlib import Path

import numpy as np

from timing import median_time  # bench/timing.py (this folder is on sys.path)

REPO = Path(__file__).resolve().parent.parent
DATA = Path(os.environ.get("DANCEKIT_DATA", REPO.parent / "shared" / "data"))


class TableOnly:
    """The pack's learner without ``linear_coefficients``: the descriptor-table path."""

    def __init__(self, model):
        self.predict = model.predict


def peak_mib(fn) -> float:
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pack", required=True)
    ap.add_argument("--music", default=str(DATA / "music" / "supertuxkart-data" / "subsea.ogg"))
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args(argv)
    from dancekit.audio import load_audio
    from dancekit.feature.music import music_features
    from dancekit.pairs import windows
    from dancekit.pack import load_pack, rating_kind
    from dancekit.plugins import host
    from dancekit.score import music_descriptors, pack_scores
    from dancekit.synth import music_segments

    pack = load_pack(a.pack, host())
    if rating_kind(pack.manifest) != "descriptors" or pack.model.linear_coefficients() is None:
        print(f"pack {pack.name}: not a linear descriptor rating; nothing to compare")
        return 2
    audio = load_audio(a.music)
    mg = music_segments(audio, pack.manifest["unit"], pack.manifest.get("tempo_bpm_median"),
                        pack.manifest.get("beats_per_bar"))
    raw = music_features(audio.samples, audio.sample_rate, windows(mg.bounds))
    music = music_descriptors(raw, mg.bounds, mg.grid_times, mg.grid_downbeats, mg.beats.beats_per_bar,
                              unit=pack.manifest["unit"])
    nodes = pack.graph.nodes
    linear = pack.model

    def closed():
        pack.model = linear
        return pack_scores(pack, nodes, None, music)

    def table():
        pack.model = TableOnly(linear)
        return pack_scores(pack, nodes, None, music)

    t_closed, R_closed = median_time(closed, a.runs)
    t_table, R_table = median_time(table, a.runs)
    m_closed, m_table = peak_mib(closed), peak_mib(table)
    pack.model = linear
    n, W = R_closed.shape
    print(f"pack {pack.name}: W={W} graph nodes; music {Path(a.music).name}: n={n} segments")
    print(f"closed form : {t_closed:7.3f} s  peak {m_closed:7.0f} MiB")
    print(f"table       : {t_table:7.3f} s  peak {m_table:7.0f} MiB")
    print(f"table / closed: time {t_table / t_closed:.2f}x, memory {m_table / m_closed:.2f}x; "
          f"largest difference {float(np.abs(R_closed - R_table).max()):.2e}; "
          f"same best segment per music segment: {bool((R_closed.argmin(1) == R_table.argmin(1)).all())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
