"""What `dancekit inspect` reports about a motion or audio file."""
from __future__ import annotations

from .errors import MotionFormatError, require_file
from .audio import AUDIO_SUFFIXES, audio_beside
from .take import read_takes


def describe_audio(path) -> dict:
    """Duration (s), sample rate (Hz), tempo estimate (BPM), beat count, metre, and where
    the music changes tempo its spans (``tempo_map``, see :func:`dancekit.beat.tempo_map`;
    None for one tempo)."""
    from .audio import load_audio
    from .beat import track_beats

    audio = load_audio(path)
    beats = track_beats(audio.samples, audio.sample_rate, name=str(path))
    return {
        "kind": "audio", "path": str(path), "duration_s": round(audio.duration, 3),
        "sample_rate_hz": audio.info["source_sample_rate"], "channels": audio.info["channels"],
        "tempo_bpm": round(float(beats.tempo_bpm), 2), "beats": int(len(beats.times)),
        "beats_per_bar": beats.beats_per_bar, "tempo_map": beats.info.get("tempo_map"),
    }


def describe_motion(path, plugins, importer: str | None = None, **options) -> dict:
    """fps, frames, duration, joints, rig mapping and reconstruction error."""
    takes = read_takes(path, plugins, importer, with_audio=False, **options)
    out = []
    for take in takes:
        m = take.motion
        d = {
            "name": take.name, "fps": m.fps, "frames": m.n_frames, "duration_s": round(m.duration, 3),
            "joints": m.skeleton.n_joints, "canonical": m.skeleton.is_canonical,
        }
        rep = take.report
        if "nominal_fps" in rep:
            d["fps_nominal"] = rep["nominal_fps"]
        if "source_joints" in rep:
            d["source_joints"] = len(rep["source_joints"])
            d["source_joint_names"] = list(rep["source_joints"])
        if "source_points" in rep:
            d["source_points"] = rep["source_points"]
        if "mapping" in rep:
            d["mapping"] = rep["mapping"]
        if "reconstruction" in rep:
            r = rep["reconstruction"]
            d["reconstruction_error"] = {k: r[k] for k in ("mean_error_m", "p99_error_m", "max_error_m",
                                                           "bone_length_jitter_mean_m",
                                                           "bone_length_jitter_p99_m") if k in r}
            d["sides_swapped"] = r.get("sides_swapped")
            if (r.get("repaired") or {}).get("frames"):
                d["repaired"] = r["repaired"]
            if "floor_drift_m" in r:
                d["floor"] = {"floor_m": r["floor_m"], "drift_removed_m": r["floor_drift_m"]}
        if "units" in rep:
            d["units"] = rep["units"]
        if m.skeleton.is_canonical:
            from .feet import foot_contacts, foot_figures

            c = foot_contacts(m.positions, m.skeleton.names, m.fps)
            f = foot_figures(m.positions, m.skeleton.names, m.fps, c)
            d["feet"] = {"contact_share_left": round(float(c[:, 0].mean()), 3),
                         "contact_share_right": round(float(c[:, 1].mean()), 3),
                         **{k: round(v, 4) for k, v in f.items()}}
        out.append(d)
    result = {"kind": "motion", "path": str(path), "takes": out}
    if len(out) == 1:
        result.update(out[0])
    return result


def describe_sync(path, plugins, importer: str | None = None, **options) -> dict | None:
    """The motion-to-music clock of a take with music: scale, offset, confidence and the
    capture's beat alignment under the raw clock and the chosen one (None without music);
    the take read as :func:`describe_motion` reads it (``importer``, ``options``)."""
    from .corpus import analyse_path

    got = analyse_path(path, plugins, importer=importer, read_options=options)
    if len(got) != 1 or not got[0].has_music or not got[0].info.get("sync"):
        return None
    s = got[0].info["sync"]
    return {k: s.get(k) for k in ("scale", "offset_s", "confidence", "method", "at_limit", "bas_raw", "bas",
                                  "estimated")} | {"tempo_bpm": got[0].info.get("tempo_bpm"),
                                                  "beats_per_bar": got[0].info.get("beats_per_bar")}


def describe(path, plugins, importer: str | None = None, **options) -> dict:
    """What ``inspect`` shows of ``path`` (audio, a motion file or a take folder), with the
    importers of ``plugins`` (a :class:`dancekit.plugins.PluginHost`)."""
    p = require_file(path, "file or folder")
    if p.is_file() and p.suffix.lower() in AUDIO_SUFFIXES and importer is None:
        return describe_audio(p)
    d = describe_motion(p, plugins, importer, **options)
    if len(d["takes"]) == 1 and (p.is_dir() and any(f.suffix.lower() in AUDIO_SUFFIXES for f in p.iterdir())
                                 or p.is_file() and audio_beside(p)):
        try:
            d["sync"] = describe_sync(p, plugins, importer, **options)
        except MotionFormatError as e:  # the motion reads, its music does not (two candidates): say so
            d["sync"] = {"error": str(e)}
    return d
