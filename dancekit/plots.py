"""PNG plots of an evaluation (:func:`dancekit.evaluate.evaluate` result), with matplotlib.

* ``w_per_song.png``: synthesis error W (metres) per held-out song, one
  marker series per method;
* ``bas_per_method.png``: beat alignment score (Bailando and FACT
  directions) per method, mean with a standard-deviation bar, the captured
  dances' score as a reference line;
* ``beat_timeline.png``: for the first held-out song, music beats against
  the motion beats (kinetic-velocity minima) of the capture and of ours;
* ``music_following.png``: does the dance follow the music? Per method the
  per-beat correlation of music intensity with motion intensity (kinetic
  energy) and the structure agreement (correlation of the music's and the
  motion's beat-level self-similarity), mean with a standard-deviation bar,
  the captured dances' figures as reference lines;
* ``foot_height.png``: for the first held-out song, the lowest foot point
  over time, capture vs ours.
* ``intensity_timeline.png``: for the first held-out song, music intensity
  and the motion energy of the capture and of ours per music segment
  (each standardised).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, path) -> Path:
    """Lay out, write the PNG and free the figure."""
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_w_per_song(result: dict, path) -> Path:
    """W per song per method."""
    plt = _pyplot()
    songs = [s["song"] for s in result["per_song"]]
    x = np.arange(len(songs))
    fig, ax = plt.subplots(figsize=(max(6, 0.45 * len(songs) + 3), 4))
    for k, name in enumerate(result["methods"]):
        w = [s["methods"][name]["W"] for s in result["per_song"]]
        ax.plot(x + (k - len(result["methods"]) / 2) * 0.06, w, "o", label=name, ms=5)
    ax.set_xticks(x, songs, rotation=60, ha="right", fontsize=8)
    ax.set_ylabel("W = mean Dist_m to the capture (m)")
    ax.set_title(f"{result.get('genre', '')}: synthesis error per held-out song")
    ax.legend(fontsize=8, ncol=3)
    ax.grid(alpha=0.3)
    return _save(plt, fig, path)


def plot_bas(result: dict, path) -> Path:
    """BAS (both directions) per method with the captured dances' reference."""
    plt = _pyplot()
    names = result["methods"]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(max(5, 1.1 * len(names) + 2), 4))
    for off, key, label in ((-0.18, "bas", "BAS (over music beats)"), (0.18, "bas_fact", "BAS-FACT (over motion beats)")):
        m = [result["summary"][n][key]["mean"] for n in names]
        s = [result["summary"][n][key]["std"] for n in names]
        ax.bar(x + off, m, 0.36, yerr=s, label=label, capsize=3)
        ax.axhline(result["capture_summary"][key]["mean"], ls="--" if key == "bas" else ":", color="k", lw=1)
    ax.set_xticks(x, names)
    ax.set_ylabel("beat alignment score")
    ax.set_ylim(0, 1)
    ax.set_title(f"{result.get('genre', '')}: beat alignment (dashed/dotted: captured dances)")
    ax.legend(fontsize=8)
    return _save(plt, fig, path)


def plot_beat_timeline(timeline: dict, path, seconds: float = 20.0) -> Path:
    """Music beats vs motion beats of the capture and of ours over the first ``seconds``."""
    plt = _pyplot()
    music = np.asarray(timeline.get("music", []))
    t0 = music[0] if len(music) else 0.0
    rows = [("music beats", music, "k"), ("capture motion beats", np.asarray(timeline.get("capture", [])), "C0"),
            ("ours motion beats", np.asarray(timeline.get("dancekit", [])), "C3")]
    fig, ax = plt.subplots(figsize=(10, 2.6))
    for k, (label, t, color) in enumerate(rows):
        t = t[(t >= t0) & (t <= t0 + seconds)]
        ax.vlines(t, k - 0.35, k + 0.35, color=color, lw=1.5)
    for t in music[(music >= t0) & (music <= t0 + seconds)]:
        ax.axvline(t, color="k", alpha=0.12, lw=0.8)
    ax.set_yticks(range(len(rows)), [r[0] for r in rows])
    ax.set_xlabel("music time (s)")
    ax.set_title(f"{timeline.get('song', '')}: beats, first {seconds:.0f} s")
    return _save(plt, fig, path)


def plot_music_following(result: dict, path) -> Path:
    """Intensity correlation and structure agreement per method, captured dances as reference."""
    plt = _pyplot()
    names = [n for n in result["methods"] if result["summary"][n].get("intensity_corr", {}).get("mean") is not None]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(max(5, 1.1 * len(names) + 2), 4))
    for off, key, label, ls in ((-0.18, "intensity_corr", "intensity correlation (per beat)", "--"),
                                (0.18, "structure_corr", "structure agreement (self-similarity)", ":")):
        m = [result["summary"][n][key]["mean"] for n in names]
        s = [result["summary"][n][key]["std"] for n in names]
        ax.bar(x + off, m, 0.36, yerr=s, label=label, capsize=3)
        ref = result["capture_summary"].get(key, {}).get("mean")
        if ref is not None:
            ax.axhline(ref, ls=ls, color="k", lw=1)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xticks(x, names)
    ax.set_ylabel("correlation")
    ax.set_title(f"{result.get('genre', '')}: does the dance follow the music? (lines: captured dances)")
    ax.legend(fontsize=8)
    return _save(plt, fig, path)


def plot_intensity_timeline(timeline: dict, path) -> Path:
    """Music intensity and motion energy per music segment, first held-out song."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 3))
    for key, label, color in (("music", "music intensity", "k"), ("capture", "capture energy", "C0"),
                              ("dancekit", "ours energy", "C3")):
        v = np.asarray(timeline.get(key, []), dtype=float)
        if v.size:
            ax.plot((v - v.mean()) / (v.std() or 1.0), color=color, lw=1.2, label=label)
    ax.set_xlabel("music segment (beat)")
    ax.set_ylabel("standardised")
    ax.set_title(f"{timeline.get('song', '')}: music intensity and motion energy")
    ax.legend(fontsize=8, ncol=3)
    return _save(plt, fig, path)


def plot_foot_height(timeline: dict, path, seconds: float = 30.0) -> Path:
    """Height of the lower foot's lowest point over time, capture vs ours (first held-out song)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 3))
    fps = float(timeline.get("fps", 30.0))
    for key, label, color in (("capture", "capture", "C0"), ("dancekit", "ours", "C3")):
        v = np.asarray(timeline.get(key, []), dtype=float)[: int(seconds * fps)]
        if v.size:
            ax.plot(np.arange(v.size) / fps, v * 100, color=color, lw=1.0, label=label)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("seconds")
    ax.set_ylabel("lowest foot point (cm)")
    ax.set_title(f"{timeline.get('song', '')}: feet above the floor, first {seconds:.0f} s")
    ax.legend(fontsize=8)
    return _save(plt, fig, path)


def write_plots(result: dict, plots_dir) -> list[Path]:
    """Write the three plots into ``plots_dir`` (created); returns their paths."""
    d = Path(plots_dir)
    d.mkdir(parents=True, exist_ok=True)
    out = [plot_w_per_song(result, d / "w_per_song.png"), plot_bas(result, d / "bas_per_method.png")]
    if result.get("timeline"):
        out.append(plot_beat_timeline(result["timeline"], d / "beat_timeline.png"))
    if any(result["summary"][n].get("intensity_corr", {}).get("mean") is not None for n in result["methods"]):
        out.append(plot_music_following(result, d / "music_following.png"))
    if result.get("intensity_timeline"):
        out.append(plot_intensity_timeline(result["intensity_timeline"], d / "intensity_timeline.png"))
    if result.get("feet_timeline"):
        out.append(plot_foot_height(result["feet_timeline"], d / "foot_height.png"))
    return out
