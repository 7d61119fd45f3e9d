"""Previews of a dance clip: a stick-figure video and a three.js viewer page.

:func:`render_video` draws the forward-kinematics skeleton of a
:class:`~dancekit.motion.Motion` with matplotlib (Agg, no display) as a stick
figure over a floor grid, with its shadow, seen by a camera that follows the
hips (or stands still), and flashes the background on every beat (stronger on
downbeats). An ``.mp4`` is H.264 from the ffmpeg binary that imageio-ffmpeg
ships, with the music muxed in; a ``.gif`` is written with Pillow.

:func:`write_viewer_html` writes one self-contained HTML file: the GLB, the
music and three.js (with GLTFLoader and OrbitControls) are embedded, so the
page plays the clip from ``file://`` with no network.

Clip time 0 is audio time ``markers["audio"]["offset"]`` (see
:mod:`dancekit.markers`).
"""
from __future__ import annotations

import base64
import json
import os
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np

import dancekit

from .errors import ArgumentError, DancekitError, require_file
from .motion import Motion

REPO_ROOT = Path(dancekit.__file__).resolve().parent.parent
VIDEO_SUFFIXES = (".mp4", ".gif")
CAMERAS = ("follow", "fixed")
GRID_SPACING_M = 0.5
FLASH_DECAY_S = 0.12          # e-folding time of a beat flash
BEAT_FLASH = 0.45             # flash strength of an ordinary beat (downbeat: 1)
BACKGROUND = np.array([0.07, 0.08, 0.11])
BEAT_COLOUR = np.array([0.22, 0.32, 0.52])
DOWNBEAT_COLOUR = np.array([0.62, 0.34, 0.12])
LEFT_COLOUR, RIGHT_COLOUR, CENTRE_COLOUR = "#4fc3f7", "#ffb74d", "#f5f5f5"
AUDIO_MIME = {".ogg": "audio/ogg", ".oga": "audio/ogg", ".opus": "audio/ogg", ".wav": "audio/wav",
              ".mp3": "audio/mpeg", ".flac": "audio/flac", ".m4a": "audio/mp4", ".aac": "audio/aac"}


class PreviewError(DancekitError):
    """A preview that cannot be made (format, ffmpeg, three.js)."""


# -- tools ---------------------------------------------------------------------
def ffmpeg_exe() -> str:
    """Path of the ffmpeg binary that imageio-ffmpeg ships (or ``IMAGEIO_FFMPEG_EXE``)."""
    try:
        import imageio_ffmpeg
    except ImportError as e:
        raise PreviewError("writing an .mp4 preview needs ffmpeg: pip install imageio-ffmpeg") from e
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as e:
        raise PreviewError(f"no ffmpeg binary found ({e}); reinstall imageio-ffmpeg "
                           "(pip install --force-reinstall imageio-ffmpeg) or set IMAGEIO_FFMPEG_EXE") from e


def _atomic_target(out_path: Path) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f".{out_path.stem}.", suffix=".partial" + out_path.suffix,
                               dir=out_path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a preview is an ordinary file
    return Path(tmp)


# -- what a frame shows ------------------------------------------------------------
def beat_flash(times: np.ndarray, beat_times, downbeat_indices=(), fps: float = 30.0):
    """Flash strength of the background at ``times``.

    Parameters
    ----------
    times : (T,) seconds, clip time of each video frame
    beat_times : (B,) seconds, increasing
    downbeat_indices : indices into ``beat_times`` of the bars' first beats
    fps : float, video frame rate; a beat counts from the frame nearest to it

    Returns
    -------
    strength : (T,) in [0, 1]; 1 at a downbeat, ``BEAT_FLASH`` at another
        beat, decaying with time constant ``FLASH_DECAY_S`` until the next
    last_beat : (T,) int, index of the beat that flashes (-1 before the first)
    is_downbeat : (T,) bool, whether ``last_beat`` starts a bar
    """
    times = np.asarray(times, dtype=float)
    b = np.asarray(beat_times, dtype=float).reshape(-1)
    down = np.zeros(len(b), dtype=bool)
    idx = np.asarray(downbeat_indices, dtype=int).reshape(-1)
    down[idx[(idx >= 0) & (idx < len(b))]] = True
    k = np.searchsorted(b, times + 0.5 / fps, side="right") - 1
    have = k >= 0
    kk = np.maximum(k, 0)
    if len(b) == 0:
        return np.zeros_like(times), np.full(times.shape, -1), np.zeros(times.shape, dtype=bool)
    dt = np.maximum(times - b[kk], 0.0)
    w = np.where(down[kk], 1.0, BEAT_FLASH)
    strength = np.where(have, w * np.exp(-dt / FLASH_DECAY_S), 0.0)
    return strength, np.where(have, k, -1), have & down[kk]


def _camera_basis(azimuth_deg: float, elevation_deg: float):
    az, el = np.deg2rad(azimuth_deg), np.deg2rad(elevation_deg)
    back = np.array([np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])  # target -> eye
    forward = -back
    right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return back, np.stack([right, up, forward])  # rows: camera x, y, depth


def camera_path(positions: np.ndarray, fps: float, camera: str = "follow",
                azimuth_deg: float = 25.0, elevation_deg: float = 12.0, fov_deg: float = 40.0):
    """Eye positions and orientation of the preview camera.

    Parameters
    ----------
    positions : (T, J, 3) metres, joint 1 the hips
    fps : float
    camera : ``"follow"`` (keeps the hips' ground point, smoothed over about
        0.6 s, in view) or ``"fixed"`` (one place that sees the whole path)

    Returns
    -------
    eye : (T, 3) metres
    basis : (3, 3), rows the camera's right, up and viewing direction
    target : (T, 3) metres, the point looked at (on the floor grid's centre)
    """
    T = positions.shape[0]
    hips = positions[:, 1 if positions.shape[1] > 1 else 0]
    ground = hips[:, [0, 2]]
    height = float(np.clip(np.median(hips[:, 1]), 0.3, 3.0))
    back, basis = _camera_basis(azimuth_deg, elevation_deg)
    half = np.tan(np.deg2rad(fov_deg) / 2)
    if camera == "follow":
        win = max(1, int(round(0.6 * fps)))
        pad = np.pad(ground, ((win // 2, win - 1 - win // 2), (0, 0)), mode="edge")
        kernel = np.ones(win) / win
        smooth = np.stack([np.convolve(pad[:, i], kernel, mode="valid") for i in range(2)], axis=1)
        centre = smooth
        distance = max(1.6 * height / half, 2.0)
    else:
        lo, hi = ground.min(axis=0), ground.max(axis=0)
        centre = np.tile((lo + hi) / 2, (T, 1))
        reach = 0.5 * float(np.linalg.norm(hi - lo)) + 0.6
        distance = max(1.6 * height / half, (reach + 0.8) / half, 2.0)
    target = np.column_stack([centre[:, 0], np.full(T, 0.9 * height), centre[:, 1]])
    return target + distance * back, basis, target


def project(points: np.ndarray, eye: np.ndarray, basis: np.ndarray, focal_px: float, size):
    """Pinhole projection to pixel coordinates (y up, origin bottom-left).

    Parameters
    ----------
    points : (T, N, 3) metres
    eye : (T, 3) metres
    basis : (3, 3) camera rows (right, up, forward)
    focal_px : float, focal length in pixels
    size : (width, height) pixels

    Returns
    -------
    (T, N, 2) pixels and (T, N) depth in metres (clamped to >= 0.05)
    """
    cam = np.einsum("tnk,ck->tnc", points - eye[:, None, :], basis)
    depth = np.maximum(cam[..., 2], 0.05)
    w, h = size
    xy = np.stack([w / 2 + focal_px * cam[..., 0] / depth, h / 2 + focal_px * cam[..., 1] / depth], axis=-1)
    return xy, depth


def _grid_points(target: np.ndarray, half_size_m: float) -> np.ndarray:
    """(T, 4 n, 3) end points of floor lines snapped to the world grid around ``target``."""
    n = int(np.ceil(half_size_m / GRID_SPACING_M))
    ticks = np.arange(-n, n + 1) * GRID_SPACING_M
    cx = np.round(target[:, 0] / GRID_SPACING_M) * GRID_SPACING_M
    cz = np.round(target[:, 2] / GRID_SPACING_M) * GRID_SPACING_M
    T, L = len(target), len(ticks)
    xs = cx[:, None] + ticks  # (T, L)
    zs = cz[:, None] + ticks
    zero = np.zeros((T, L))
    a_x = np.stack([xs, zero, np.broadcast_to(cz[:, None] - n * GRID_SPACING_M, (T, L))], -1)
    b_x = np.stack([xs, zero, np.broadcast_to(cz[:, None] + n * GRID_SPACING_M, (T, L))], -1)
    a_z = np.stack([np.broadcast_to(cx[:, None] - n * GRID_SPACING_M, (T, L)), zero, zs], -1)
    b_z = np.stack([np.broadcast_to(cx[:, None] + n * GRID_SPACING_M, (T, L)), zero, zs], -1)
    return np.concatenate([np.stack([a_x, b_x], 2), np.stack([a_z, b_z], 2)], 1).reshape(T, -1, 3)


def _bones(skeleton):
    """(B,) child and parent joint indices of the drawn bones (none hanging from Root)."""
    parents = np.asarray(skeleton.parents)
    child = np.flatnonzero(parents > 0)
    return child, parents[child]


# -- video ------------------------------------------------------------------------
def _frame_rate(motion: Motion, fps, suffix: str) -> float:
    if fps is None:
        fps = float(np.clip(motion.fps, 15.0, 30.0)) if suffix == ".mp4" else 20.0
    fps = float(fps)
    if not (np.isfinite(fps) and 1.0 <= fps <= 60.0):
        raise ArgumentError(f"preview fps must lie in 1..60, got {fps}; 15-30 is usual")
    if suffix == ".gif":  # GIF frame delays are whole hundredths of a second
        fps = 100.0 / max(1, round(100.0 / fps))
    return fps


def render_video(motion: Motion, out_path, audio_path=None, markers: dict | None = None,
                 fps: float | None = None, size=(640, 480), camera: str = "follow") -> Path:
    """Render a stick-figure preview of ``motion`` to ``out_path``.

    Parameters
    ----------
    motion : Motion
        Drawn from its forward kinematics (``positions (F, J, 3)`` metres,
        Y up); bones from joint 0 (``Root``, a floor point) are not drawn.
    out_path : path
        ``.mp4`` (H.264, yuv420p, with AAC music when ``audio_path`` is given)
        or ``.gif`` (no sound; ``audio_path`` is ignored).
    audio_path : path or None
        Music file (anything ffmpeg reads: .wav, .ogg, .mp3, .flac, ...). Clip
        time 0 is audio time ``markers["audio"]["offset"]`` (0 without it);
        a negative offset delays the music.
    markers : dict or None
        Beat markers (:func:`dancekit.markers.build_markers`): the background
        flashes at each of ``beat_times`` (clip seconds), stronger at
        ``downbeat_indices``.
    fps : float or None
        Video frame rate; None: the motion's rate clamped to 15..30 for .mp4,
        20 for .gif. A GIF's rate is rounded to 100 / n (whole centiseconds).
    size : (width, height) pixels, even for .mp4
    camera : ``"follow"`` (tracks the hips) or ``"fixed"`` (sees the whole path)

    Returns
    -------
    Path of the written file, written atomically (temporary file in the same
    folder, then renamed). The video has ``floor(last_frame_s * fps) + 1``
    frames, ``i / fps`` seconds of clip time each.
    """
    out_path = Path(out_path)
    suffix = out_path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise PreviewError(f"{out_path}: a preview is an .mp4 (with music) or a .gif; change the suffix")
    if not out_path.parent.is_dir():
        raise ArgumentError(f"{out_path.parent}: output folder does not exist; create it first")
    if camera not in CAMERAS:
        raise ArgumentError(f"camera {camera!r} is not one of {CAMERAS}")
    try:
        width, height = (int(v) for v in size)
    except (TypeError, ValueError) as e:
        raise ArgumentError(f"size must be (width, height) in pixels, got {size!r}") from e
    if width < 64 or height < 64 or width > 4096 or height > 4096:
        raise ArgumentError(f"preview size {width}x{height} must lie within 64..4096 pixels")
    if suffix == ".mp4" and (width % 2 or height % 2):
        raise ArgumentError(f"an H.264 preview needs even width and height, got {width}x{height}")
    fps = _frame_rate(motion, fps, suffix)
    markers = markers or {}
    offset = float((markers.get("audio") or {}).get("offset", 0.0))
    if suffix == ".mp4":
        exe = ffmpeg_exe()
        audio = None if audio_path is None else require_file(audio_path, "audio file")
    last = (motion.n_frames - 1) / motion.fps
    times = np.arange(int(np.floor(last * fps + 1e-9)) + 1) / fps
    positions = motion.positions if fps == motion.fps else motion.sample(times).positions
    draw, flash, is_down = _stick_figure(motion.skeleton, positions, times, fps, (width, height), camera,
                                         markers.get("beat_times", ()), markers.get("downbeat_indices", ()))
    tmp = _atomic_target(out_path)
    try:
        if suffix == ".mp4":
            _write_mp4(draw, len(times), tmp, exe, (width, height), fps, audio, offset)
        else:
            _write_gif(draw, len(times), tmp, fps, flash, is_down)
        os.replace(tmp, out_path)
    finally:
        tmp.unlink(missing_ok=True)
    return out_path


def _stick_figure(skeleton, positions, times, fps, size, camera, beat_times, downbeat_indices):
    """A function ``draw(k) -> (H, W, 3) uint8`` of frame ``k``, drawn on one reused
    figure, with the frames' flash strength (T,) and downbeat flags (T,)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    width, height = size
    T, J, _ = positions.shape
    eye, basis, target = camera_path(positions, fps, camera)
    focal = 0.5 * height / np.tan(np.deg2rad(40.0) / 2)
    child, parent = _bones(skeleton)
    names = skeleton.names
    colours = [LEFT_COLOUR if names[c].startswith("Left") else RIGHT_COLOUR if names[c].startswith("Right")
               else CENTRE_COLOUR for c in child]
    body, depth = project(positions, eye, basis, focal, size)                   # (T, J, 2)
    shadow, _ = project(positions * np.array([1.0, 0.0, 1.0]), eye, basis, focal, size)
    ground = positions[:, :, [0, 2]]
    reach = float(np.max(np.linalg.norm(ground - target[:, None, [0, 2]], axis=-1), initial=0.0))
    grid_xy, _ = project(_grid_points(target, max(3.0, reach + 1.5)), eye, basis, focal, size)
    grid_xy = grid_xy.reshape(T, -1, 2, 2)
    bone_xy = np.stack([body[:, child], body[:, parent]], axis=2)                # (T, B, 2, 2)
    shadow_xy = np.stack([shadow[:, child], shadow[:, parent]], axis=2)
    flash, beat, is_down = beat_flash(times, beat_times, downbeat_indices, fps)
    colour = np.where(is_down[:, None], DOWNBEAT_COLOUR, BEAT_COLOUR)
    background = BACKGROUND + flash[:, None] * (colour - BACKGROUND)             # (T, 3)
    down = np.asarray(downbeat_indices, dtype=int).reshape(-1)
    bar_start = np.where(beat >= 0, down[np.maximum(np.searchsorted(down, beat, side="right") - 1, 0)]
                         if down.size else 0, 0)
    in_bar = np.where((beat >= 0) & (beat >= bar_start), beat - bar_start + 1, 0)
    head = names.index("Head") if "Head" in names else int(np.argmax(positions[0, :, 1]))
    head_pt = np.clip(0.17 * focal / depth[:, head] * 72 / 100, 2, 80)           # head diameter, points

    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, width)
    ax.set_ylim(0, height)
    ax.set_axis_off()
    grid = LineCollection([], colors=[(0.45, 0.5, 0.6, 0.35)], linewidths=0.8)
    shade = LineCollection([], colors=[(0.0, 0.0, 0.0, 0.45)], linewidths=5.0, capstyle="round")
    bones = LineCollection([], colors=colours, linewidths=3.2, capstyle="round")
    for artist in (grid, shade, bones):
        ax.add_collection(artist)
    joints = Line2D([], [], linestyle="none", marker="o", markersize=3.5, color="#e0e0e0")
    head_dot = Line2D([], [], linestyle="none", marker="o", color=CENTRE_COLOUR)
    ax.add_line(joints)
    ax.add_line(head_dot)
    r = 0.035 * height
    beat_dot = Line2D([width - 1.6 * r], [height - 1.6 * r], linestyle="none", marker="o",
                      markersize=2 * r * 72 / dpi, color="white")
    ax.add_line(beat_dot)
    label = ax.text(width - 3.0 * r, height - 1.6 * r, "", ha="right", va="center", color="white",
                    fontsize=max(8, height / 40))

    state = {"label": None}

    def draw(k: int) -> np.ndarray:
        fig.patch.set_facecolor(background[k])
        grid.set_segments(grid_xy[k])
        shade.set_segments(shadow_xy[k])
        bones.set_segments(bone_xy[k])
        joints.set_data(body[k, :, 0], body[k, :, 1])
        head_dot.set_data(body[k, head:head + 1, 0], body[k, head:head + 1, 1])
        head_dot.set_markersize(head_pt[k])
        beat_dot.set_color((0.25 + 0.75 * flash[k] * (1.0 if is_down[k] else 0.8),) * 3)
        if in_bar[k] != state["label"]:
            state["label"] = in_bar[k]
            label.set_text(f"beat {in_bar[k]}" if in_bar[k] else "")
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[:, :, :3]

    return draw, flash, is_down


def _write_mp4(draw, n_frames: int, path: Path, exe: str, size, fps: float, audio, offset: float):
    width, height = size
    duration_s = n_frames / fps
    cmd = [exe, "-y", "-hide_banner", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
           "-s", f"{width}x{height}", "-r", f"{fps:.6f}", "-i", "-"]
    if audio is not None:
        if offset >= 0:
            cmd += ["-ss", f"{offset:.6f}", "-i", str(audio)]
        else:
            cmd += ["-i", str(audio)]
        cmd += ["-map", "0:v:0", "-map", "1:a:0", "-c:a", "aac", "-b:a", "160k"]
        if offset < 0:
            cmd += ["-af", f"adelay={-offset * 1000:.3f}:all=1"]
    cmd += ["-c:v", "libx264", "-preset", "veryfast", "-crf", "20", "-pix_fmt", "yuv420p",
            "-t", f"{duration_s:.6f}", "-movflags", "+faststart", "-f", "mp4", str(path)]
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=err)
        broken = False
        try:
            for k in range(n_frames):
                frame = draw(k)
                if frame.shape[:2] != (height, width):
                    raise PreviewError(f"matplotlib drew {frame.shape[1]}x{frame.shape[0]} frames for a "
                                       f"{width}x{height} preview; pick another size")
                proc.stdin.write(np.ascontiguousarray(frame).tobytes())
        except (BrokenPipeError, OSError):
            broken = True
        finally:
            try:
                proc.stdin.close()
            except OSError:
                broken = True
            rc = proc.wait()
        if rc != 0 or broken:
            err.seek(0)
            tail = err.read().decode("utf-8", "replace").strip()[-800:]
            what = f" (is {audio} a readable music file?)" if audio is not None else ""
            raise PreviewError(f"ffmpeg failed writing {path.name}{what}: {tail or f'exit status {rc}'}")


def _write_gif(draw, n_frames: int, path: Path, fps: float, flash: np.ndarray, is_down: np.ndarray):
    """One palette for all frames, taken from frames spread over the clip and
    from the brightest beat and downbeat flashes (and their fading)."""
    from PIL import Image

    picks = set(np.linspace(0, n_frames - 1, min(n_frames, 10)).astype(int).tolist())
    for sel in (is_down, ~is_down):
        if np.any(sel & (flash > 0)):
            k = int(np.flatnonzero(sel)[np.argmax(flash[sel])])
            picks.update(range(k, min(k + 4, n_frames)))
    swatch = Image.fromarray(np.concatenate([draw(k) for k in sorted(picks)], axis=0))
    levels = np.linspace(0.0, 1.0, 24)[:, None]
    flat = [BACKGROUND + levels * (c - BACKGROUND) for c in (BEAT_COLOUR, DOWNBEAT_COLOUR)]
    flat.append(np.repeat(np.linspace(0.25, 1.0, 16)[:, None], 3, axis=1))  # the beat dot's greys
    exact = np.unique(np.rint(255 * np.concatenate(flat)).astype(np.uint8), axis=0)  # kept exact, unmerged
    adaptive = swatch.quantize(colors=256 - len(exact))
    n = len(adaptive.getcolors(256 * 256) or []) or 256 - len(exact)
    colours = np.concatenate([exact, np.asarray(adaptive.getpalette()[:3 * n], np.uint8).reshape(-1, 3)])[:256]
    palette = Image.new("P", (1, 1))
    palette.putpalette(colours.ravel().tolist() + [0] * (768 - colours.size))
    images = [Image.fromarray(np.ascontiguousarray(draw(k))).quantize(palette=palette, dither=Image.Dither.NONE)
              for k in range(n_frames)]
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:],
                   duration=int(round(1000.0 / fps)), loop=0)


# -- reading a preview back -----------------------------------------------------------
def read_video(video_path, fps: float | None = None) -> tuple[np.ndarray, dict]:
    """Decode every frame of a video (.mp4, .gif, ...) with ffmpeg.

    Parameters
    ----------
    video_path : path
    fps : float or None
        Resample to this constant rate (repeating frames). Give it for a GIF:
        a GIF stores a run of identical frames as one longer frame.

    Returns
    -------
    frames : (N, H, W, 3) uint8 RGB
    meta : dict from imageio-ffmpeg (``fps``, ``size``, ``duration`` seconds, ...)
    """
    import imageio_ffmpeg

    path = require_file(video_path, "video")
    ffmpeg_exe()
    out = None if fps is None else ["-r", f"{float(fps):.6f}"]
    reader = imageio_ffmpeg.read_frames(str(path), output_params=out)
    meta = next(reader)
    w, h = meta["size"]
    frames = [np.frombuffer(b, dtype=np.uint8).reshape(h, w, 3) for b in reader]
    return np.stack(frames) if frames else np.zeros((0, h, w, 3), np.uint8), meta


def frame_motion_stats(video_path, fps: float | None = None) -> dict:
    """How much a video's picture changes (``fps``: see :func:`read_video`).

    Returns
    -------
    dict with ``n_frames``, ``fps``, ``size`` (width, height), ``duration_s``,
    ``brightness (N,)`` mean pixel value per frame (0..255), ``diffs (N-1,)``
    mean absolute difference of consecutive frames and ``from_first (N,)``
    mean absolute difference from frame 0 (0..255).
    """
    frames, meta = read_video(video_path, fps)
    f = frames.astype(np.int16)
    return {
        "n_frames": len(frames), "fps": float(fps or meta.get("fps") or 0.0), "size": tuple(meta["size"]),
        "duration_s": float(meta.get("duration") or 0.0),
        "brightness": f.mean(axis=(1, 2, 3)),
        "diffs": np.abs(np.diff(f, axis=0)).mean(axis=(1, 2, 3)) if len(f) > 1 else np.zeros(0),
        "from_first": np.abs(f - f[:1]).mean(axis=(1, 2, 3)) if len(f) else np.zeros(0),
    }


# -- three.js viewer page -------------------------------------------------------------
_IMPORT = re.compile(r"""^(\s*(?:import|export)\b[^'";]*?\bfrom\s*|\s*import\s*)(['"])([^'"]+)\2""", re.M)
VIEWER_ENTRIES = ("three", "three/addons/loaders/GLTFLoader.js", "three/addons/controls/OrbitControls.js")


#: The three.js release the viewer is written against (and tested with, tests/js/package.json).
THREE_VERSION = "0.187.0"
#: Where a page without an embedded three.js loads it from.
THREE_CDN = f"https://cdn.jsdelivr.net/npm/three@{THREE_VERSION}/"
#: ``--three``: ``auto`` is resolved by the caller (:func:`find_three_dir`) to one of the others.
THREE_SOURCES = ("auto", "embed", "cdn")


def find_three_dir() -> Path | None:
    """:func:`three_dir`, or None when no three.js is installed."""
    try:
        return three_dir()
    except PreviewError:
        return None


def cdn_import_map() -> dict:
    """An import map that loads three.js :data:`THREE_VERSION` from :data:`THREE_CDN`."""
    return {"imports": {"three": THREE_CDN + "build/three.module.js", "three/addons/": THREE_CDN + "examples/jsm/"}}


def three_dir() -> Path:
    """The npm ``three`` package folder: ``$DANCEKIT_THREE_DIR``, else
    ``$DANCEKIT_NODE_MODULES/three``, else ``tests/js/node_modules/three``
    of a checkout."""
    candidates = []
    if os.environ.get("DANCEKIT_THREE_DIR"):
        candidates.append(Path(os.environ["DANCEKIT_THREE_DIR"]))
    if os.environ.get("DANCEKIT_NODE_MODULES"):
        candidates.append(Path(os.environ["DANCEKIT_NODE_MODULES"]) / "three")
    candidates.append(REPO_ROOT / "tests" / "js" / "node_modules" / "three")
    for c in candidates:
        if (c / "build" / "three.module.js").is_file() and (c / "examples" / "jsm").is_dir():
            return c
    raise PreviewError("the HTML viewer embeds three.js but none was found (looked in "
                       + ", ".join(str(c) for c in candidates)
                       + "); run `npm install --prefix tests/js` or set DANCEKIT_THREE_DIR to a three package")


def _module_key(path: Path, root: Path) -> str:
    rel = path.relative_to(root).as_posix()
    if rel == "build/three.module.js":
        return "three"
    if rel.startswith("examples/jsm/"):
        return "three/addons/" + rel[len("examples/jsm/"):]
    return "three/" + rel


def _module_file(spec: str, root: Path) -> Path:
    if spec == "three":
        return root / "build" / "three.module.js"
    if spec.startswith("three/addons/"):
        return root / "examples" / "jsm" / spec[len("three/addons/"):]
    return root / spec[len("three/"):]


def three_import_map(root: Path | None = None, entries=VIEWER_ENTRIES) -> dict:
    """An import map of three.js modules as base64 ``data:`` URLs.

    Each module's relative imports (``./three.core.js``) are rewritten to bare
    specifiers (``three/build/three.core.js``), since a ``data:`` URL cannot
    be a base for relative ones; every module a listed entry needs is
    included.

    Returns
    -------
    ``{"imports": {specifier: "data:text/javascript;base64,..."}}``
    """
    root = three_dir() if root is None else Path(root)
    todo, sources = list(entries), {}
    while todo:
        key = todo.pop()
        if key in sources:
            continue
        file = _module_file(key, root)
        if not file.is_file():
            raise PreviewError(f"three.js module {key} ({file}) is missing; reinstall three "
                               "(npm install --prefix tests/js)")
        text = file.read_text(encoding="utf-8")

        def rewrite(m, here=file.parent):
            spec = m.group(3)
            if spec.startswith("."):
                spec = _module_key((here / spec).resolve(), root.resolve())
            elif not (spec == "three" or spec.startswith("three/")):
                return m.group(0)
            todo.append(spec)
            return f"{m.group(1)}{m.group(2)}{spec}{m.group(2)}"

        sources[key] = _IMPORT.sub(rewrite, text)
    return {"imports": {k: "data:text/javascript;base64," + base64.b64encode(v.encode("utf-8")).decode("ascii")
                        for k, v in sorted(sources.items())}}


def write_viewer_html(glb_path, out_html, audio_path=None, three: str = "embed") -> Path:
    """Write a self-contained three.js viewer page for a GLB clip.

    The page embeds the GLB (base64), three.js with GLTFLoader and
    OrbitControls (from :func:`three_dir`) as ``data:`` module URLs in an
    import map, and optionally the music; it works from ``file://`` with no
    network. With ``three="cdn"`` (what ``dancekit preview --html`` picks when
    no three.js is installed, as in a plain ``pip install dancekit``) the
    import map loads three.js :data:`THREE_VERSION` from :data:`THREE_CDN`
    instead, so the page needs the network when it is opened. It plays the first animation with an ``AnimationMixer``, draws a
    skeleton helper, flashes on the beats of ``clip.userData.dancekit`` (the
    exporter's beat markers) and keeps the music at audio time
    ``clip time + markers.audio.offset``.

    ``window.dancekitViewer`` exposes ``ready`` (a Promise), ``mixer``,
    ``clip``, ``audio``, ``names``, ``setTime(t)``, ``beatFlash(t)`` and
    ``boneWorldPositions(t) -> {joint name: [x, y, z] metres}``.

    Parameters
    ----------
    glb_path : path, a binary glTF clip (``.glb``)
    out_html : path, the page to write
    audio_path : path or None, music to embed

    Returns
    -------
    Path of the page, written atomically.
    """
    if three not in ("embed", "cdn"):
        raise ArgumentError(f"three must be embed or cdn, got {three!r}")
    glb = require_file(glb_path, "GLB clip")
    data = glb.read_bytes()
    if data[:4] != b"glTF":
        raise PreviewError(f"{glb}: not a binary glTF (.glb) file; export the clip with a .glb suffix")
    out_html = Path(out_html)
    if not out_html.parent.is_dir():
        raise ArgumentError(f"{out_html.parent}: output folder does not exist; create it first")
    audio_tag = ""
    if audio_path is not None:
        audio = require_file(audio_path, "audio file")
        mime = AUDIO_MIME.get(audio.suffix.lower())
        if mime is None:
            raise PreviewError(f"{audio}: the viewer embeds .ogg, .wav, .mp3, .flac or .m4a music; convert it")
        audio_tag = (f'<audio id="dancekit-audio" preload="auto" src="data:{mime};base64,'
                     f'{base64.b64encode(audio.read_bytes()).decode("ascii")}"></audio>')
    imports = json.dumps(three_import_map() if three == "embed" else cdn_import_map(), separators=(",", ":"))
    page = (_VIEWER_TEMPLATE
            .replace("@TITLE@", _html_escape(glb.stem))
            .replace("@IMPORTMAP@", imports)
            .replace("@AUDIO@", audio_tag)
            .replace("@GLB@", base64.b64encode(data).decode("ascii"))
            .replace("@SCRIPT@", _VIEWER_SCRIPT))
    tmp = _atomic_target(out_html)
    try:
        tmp.write_text(page, encoding="utf-8")
        os.replace(tmp, out_html)
    finally:
        tmp.unlink(missing_ok=True)
    return out_html


def _html_escape(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


_VIEWER_TEMPLATE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>@TITLE@ - dancekit viewer</title>
<link rel="icon" href="data:,">
<style>
html, body { margin: 0; height: 100%; background: #12141c; color: #eee; font: 14px system-ui, sans-serif; overflow: hidden; }
#stage { position: absolute; inset: 0; }
#flash { position: absolute; inset: 0; pointer-events: none; opacity: 0; box-shadow: inset 0 0 0 12px #5a8cd8; }
#bar { position: absolute; left: 0; right: 0; bottom: 0; display: flex; gap: 10px; align-items: center;
       padding: 8px 12px; background: rgba(0,0,0,.45); }
#bar input[type=range] { flex: 1; }
#beat { width: 18px; height: 18px; border-radius: 50%; background: #444; }
#note { position: absolute; top: 8px; left: 12px; opacity: .8; }
</style>
<script type="importmap">@IMPORTMAP@</script>
</head>
<body>
<div id="stage"></div>
<div id="flash"></div>
<div id="note">@TITLE@</div>
<div id="bar"><button id="play">Play</button><input id="seek" type="range" min="0" max="1" step="0.001" value="0">
<span id="clock">0.00 s</span><div id="beat"></div></div>
@AUDIO@
<script type="application/octet-stream" id="dancekit-glb">@GLB@</script>
<script type="module">@SCRIPT@</script>
</body>
</html>
"""

_VIEWER_SCRIPT = r"""
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const viewer = { mixer: null, clip: null, scene: null, renderer: null, names: [], bones: [],
                 audio: document.getElementById('dancekit-audio'), markers: null };
let resolveReady, rejectReady;
viewer.ready = new Promise((res, rej) => { resolveReady = res; rejectReady = rej; });
window.dancekitViewer = viewer;

function decodeBase64(text) {
  const bin = atob(text.trim());
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return bytes.buffer;
}

// Flash strength at clip time t: 1 on a downbeat, 0.45 on another beat, fading.
function beatFlash(t) {
  const m = viewer.markers;
  if (!m || !m.beat_times || m.beat_times.length === 0) return { strength: 0, beat: -1, down: false };
  const b = m.beat_times;
  let lo = 0, hi = b.length;            // first index with b[i] > t
  while (lo < hi) { const mid = (lo + hi) >> 1; if (b[mid] <= t + 1e-6) lo = mid + 1; else hi = mid; }
  const k = lo - 1;
  if (k < 0) return { strength: 0, beat: -1, down: false };
  const down = (m.downbeat_indices || []).includes(k);
  return { strength: (down ? 1 : 0.45) * Math.exp(-(t - b[k]) / 0.12), beat: k, down };
}
viewer.beatFlash = (t) => beatFlash(t).strength;

async function start() {
  const gltf = await new GLTFLoader().parseAsync(decodeBase64(document.getElementById('dancekit-glb').textContent), '');
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x12141c);
  scene.add(gltf.scene);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x303040, 2.0));
  const sun = new THREE.DirectionalLight(0xffffff, 1.5);
  sun.position.set(2, 5, 3);
  scene.add(sun);
  scene.add(new THREE.GridHelper(20, 40, 0x667088, 0x2a3040));
  const clip = gltf.animations[0];
  const mixer = new THREE.AnimationMixer(gltf.scene);
  mixer.clipAction(clip).play();
  const json = gltf.parser.json;
  const joints = json.skins && json.skins.length ? json.skins[0].joints : json.nodes.map((_, i) => i);
  viewer.names = joints.map((i) => json.nodes[i].name);
  viewer.bones = viewer.names.map((n) => gltf.scene.getObjectByName(n));
  const helper = new THREE.SkeletonHelper(gltf.scene);
  scene.add(helper);
  Object.assign(viewer, { mixer, clip, scene, gltf, markers: (clip.userData || {}).dancekit || null });
  const offset = (viewer.markers && viewer.markers.audio) ? viewer.markers.audio.offset : 0;
  document.getElementById('seek').max = String(clip.duration);

  let clock = 0, playing = false, last = performance.now();
  const audio = viewer.audio;
  const setTime = (t) => {
    clock = Math.min(Math.max(t, 0), clip.duration);
    mixer.setTime(clock);
    gltf.scene.updateMatrixWorld(true);
  };
  viewer.setTime = setTime;
  viewer.boneWorldPositions = (t) => {
    const keep = clock;
    setTime(t);
    const out = {};
    viewer.bones.forEach((b, i) => { out[viewer.names[i]] = b.getWorldPosition(new THREE.Vector3()).toArray(); });
    setTime(keep);
    return out;
  };
  const syncAudio = () => {
    if (!audio) return;
    const at = clock + offset;
    if (playing && at >= 0 && at < (audio.duration || Infinity)) {
      if (Math.abs(audio.currentTime - at) > 0.08) audio.currentTime = at;
      if (audio.paused) audio.play().catch(() => {});
    } else if (!audio.paused) audio.pause();
  };
  const button = document.getElementById('play');
  button.onclick = () => { playing = !playing; button.textContent = playing ? 'Pause' : 'Play'; last = performance.now(); syncAudio(); };
  const seek = document.getElementById('seek');
  seek.oninput = () => { setTime(parseFloat(seek.value)); syncAudio(); };

  let renderer = null, camera = null, controls = null;
  try {
    renderer = new THREE.WebGLRenderer({ antialias: true });
    renderer.setPixelRatio(window.devicePixelRatio);
    document.getElementById('stage').appendChild(renderer.domElement);
    camera = new THREE.PerspectiveCamera(40, 1, 0.05, 200);
    camera.position.set(2.0, 2.1, 4.4);
    controls = new OrbitControls(camera, renderer.domElement);
    controls.target.set(0, 0.9, 0);
    controls.update();
    const resize = () => {
      renderer.setSize(window.innerWidth, window.innerHeight);
      camera.aspect = window.innerWidth / Math.max(1, window.innerHeight);
      camera.updateProjectionMatrix();
    };
    window.addEventListener('resize', resize);
    resize();
  } catch (e) {
    renderer = null;
    document.getElementById('note').textContent += ' (no WebGL here: ' + e.message + ')';
  }
  viewer.renderer = renderer;

  const flash = document.getElementById('flash'), dot = document.getElementById('beat');
  const clockText = document.getElementById('clock');
  const hips = viewer.bones[viewer.names.indexOf('Hips')] || null;
  function frame(now) {
    const dt = (now - last) / 1000;
    last = now;
    if (playing) {
      if (audio && !audio.paused && !audio.seeking) clock = audio.currentTime - offset;
      else clock += dt;
      if (clock >= clip.duration) clock = 0;
      setTime(clock);
      seek.value = String(clock);
      syncAudio();
    }
    const f = beatFlash(clock);
    flash.style.opacity = String(f.strength);
    flash.style.boxShadow = 'inset 0 0 0 12px ' + (f.down ? '#e08a3c' : '#5a8cd8');
    dot.style.background = f.strength > 0.05 ? (f.down ? '#ffb060' : '#8ab4ff') : '#444';
    clockText.textContent = clock.toFixed(2) + ' s';
    if (renderer) {
      if (hips) {
        const p = hips.getWorldPosition(new THREE.Vector3());
        const shift = new THREE.Vector3(p.x - controls.target.x, 0, p.z - controls.target.z);
        controls.target.add(shift);
        camera.position.add(shift);
        controls.update();
      }
      renderer.render(scene, camera);
    }
    requestAnimationFrame(frame);
  }
  setTime(0);
  requestAnimationFrame(frame);
  return viewer;
}

start().then(resolveReady, (e) => { document.getElementById('note').textContent = 'failed: ' + e; rejectReady(e); });
"""
