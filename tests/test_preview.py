"""Previews: the stick-figure video (.mp4 with music, .gif) and the three.js viewer page.

Videos are checked from the outside: the ffmpeg binary probes streams and
duration (its ``-i`` report parsed here) and decodes the music back, and the
decoded frames show the figure moving, a still figure standing still and the
background flashing on the frames nearest the beats. The viewer page is opened
from file:// in headless Debian chromium (playwright-core, as in
tests/test_browser.py): the bones' world positions match dancekit's FK and the
page fetches nothing but itself.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from tests.datapaths import skip_or_fail
import soundfile as sf

from dancekit import preview
from dancekit import rotations as rot
from dancekit.errors import DancekitError
from dancekit.markers import build_markers
from dancekit.motion import Motion
from dancekit.plugins import host
from dancekit.preview import (PreviewError, beat_flash, camera_path, frame_motion_stats, project,
                              render_video, three_import_map, write_viewer_html)
from dancekit.skeleton import canonical_skeleton

import imageio_ffmpeg  # noqa: E402  (required dependencies: a missing one fails)
import matplotlib  # noqa: E402,F401
FFMPEG = imageio_ffmpeg.get_ffmpeg_exe()
JS = Path(__file__).resolve().parent / "js"
CHROMIUM = os.environ.get("DANCEKIT_CHROMIUM", "/usr/bin/chromium")
SIZE = (320, 240)


# -- fixtures made by code ----------------------------------------------------------
def dancing(seconds: float = 2.0, fps: float = 30.0, seed: int = 3, walk_m: float = 1.2) -> Motion:
    """Slerps between random key poses; Root on the floor, turning and walking along +X."""
    sk = canonical_skeleton()
    rng = np.random.default_rng(seed)
    F, K, J = int(seconds * fps), 5, sk.n_joints
    keys = rot.normalize(np.concatenate([rng.normal(scale=0.35, size=(K, J, 3)), np.ones((K, J, 1))], -1))
    f = np.linspace(0, K - 1, F)
    i0 = np.minimum(f.astype(int), K - 2)
    q = rot.slerp(keys[i0], keys[i0 + 1], (f - i0)[:, None])
    q[:, 0] = rot.about_y(0.6 * np.sin(np.linspace(0, 3, F)))
    q[:, 1] = rot.normalize(q[:, 1] * np.array([0.3, 0.3, 0.3, 1.0]))  # hips lean only a little
    t = np.stack([np.linspace(0, walk_m, F), np.zeros(F), 0.2 * np.sin(np.linspace(0, 4, F))], axis=1)
    return Motion(sk, fps, q, t)


def standing(seconds: float = 2.0, fps: float = 30.0) -> Motion:
    sk = canonical_skeleton()
    F = int(seconds * fps)
    return Motion(sk, fps, np.tile(rot.IDENTITY, (F, sk.n_joints, 1)), np.zeros((F, 3)))


def click_track(path: Path, seconds: float, click_at_s: float, sr: int = 22050) -> Path:
    """Silence with one 15 ms burst of noise at ``click_at_s`` (audio time)."""
    x = np.zeros(int(seconds * sr), dtype=np.float32)
    i = int(click_at_s * sr)
    x[i:i + int(0.015 * sr)] = np.random.default_rng(0).uniform(-0.8, 0.8, int(0.015 * sr))
    sf.write(path, x, sr)
    return path


# -- independent probes (the ffmpeg binary itself) -------------------------------------
def ffmpeg_report(path: Path) -> dict:
    """Duration and stream kinds from ``ffmpeg -i FILE`` (stderr)."""
    err = subprocess.run([FFMPEG, "-hide_banner", "-i", str(path)], capture_output=True, text=True).stderr
    h, m, s = re.search(r"Duration: (\d+):(\d+):([\d.]+)", err).groups()
    streams = re.findall(r"Stream #\d+:\d+.*?: (Video|Audio): (\w+)", err)
    return {"duration_s": 3600 * int(h) + 60 * int(m) + float(s), "streams": streams, "text": err}


def decoded_audio(path: Path, sr: int = 16000) -> np.ndarray:
    raw = subprocess.run([FFMPEG, "-v", "error", "-i", str(path), "-vn", "-ac", "1", "-ar", str(sr),
                          "-f", "s16le", "-"], capture_output=True, check=True).stdout
    return np.frombuffer(raw, dtype=np.int16).astype(float) / 32768


def video_frames(path: Path, fps: float) -> np.ndarray:
    gen = imageio_ffmpeg.read_frames(str(path), output_params=["-r", str(fps)])
    w, h = next(gen)["size"]
    return np.stack([np.frombuffer(b, np.uint8).reshape(h, w, 3) for b in gen]).astype(float)


def n_video_frames(motion: Motion, fps: float) -> int:
    return int(np.floor((motion.n_frames - 1) / motion.fps * fps + 1e-9)) + 1


# -- video ---------------------------------------------------------------------
@pytest.mark.parametrize("offset", [0.4, -0.3])
def test_mp4_carries_the_music_from_the_offset_and_the_figure_moves(tmp_path, offset):
    m = dancing()
    click_s = 1.0
    wav = click_track(tmp_path / "music.wav", 4.0, click_s)
    beats = np.arange(0.2, m.duration, 0.5)
    markers = build_markers(beats, beats_per_bar=4, audio_path=wav, audio_offset=offset, fps=m.fps)
    out = tmp_path / "clip.mp4"
    t0 = time.perf_counter()
    assert render_video(m, out, audio_path=wav, markers=markers, fps=20, size=SIZE) == out
    seconds = time.perf_counter() - t0
    n = n_video_frames(m, 20)
    print(f"\nmp4 {n} frames {SIZE[0]}x{SIZE[1]} at 20 fps with music: {seconds:.2f} s")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4", "music.wav"]  # no temp file left
    rep = ffmpeg_report(out)
    assert ("Video", "h264") in rep["streams"] and ("Audio", "aac") in rep["streams"], rep["text"]
    assert rep["duration_s"] == pytest.approx(n / 20, abs=0.06)
    # the click heard at clip time click_s - offset: the music starts at audio time `offset`
    sound = decoded_audio(out)
    onset = np.flatnonzero(np.abs(sound) > 0.2)[0] / 16000
    assert onset == pytest.approx(click_s - offset, abs=0.03)
    assert len(sound) / 16000 == pytest.approx(n / 20, abs=0.08)
    stats = frame_motion_stats(out)
    assert stats["n_frames"] == n and stats["size"] == SIZE
    assert np.median(stats["diffs"]) > 0.3  # consecutive frames differ: the figure (and floor) move
    assert stats["from_first"][-1] > 2.0


def test_still_figure_gives_still_frames_and_beats_flash_on_their_frames(tmp_path):
    fps = 20.0
    m = standing(2.0)
    still = frame_motion_stats(render_video(m, tmp_path / "still.gif", fps=fps, size=SIZE), fps=fps)
    n = n_video_frames(m, fps)
    assert still["n_frames"] == n
    assert still["from_first"].max() < 0.05  # nothing changes without beats
    beats = np.array([0.25, 0.62, 1.0, 1.41, 1.8])
    markers = build_markers(beats, downbeats=[0, 3], fps=m.fps)
    t0 = time.perf_counter()
    flashing = frame_motion_stats(render_video(m, tmp_path / "beats.gif", markers=markers, fps=fps, size=SIZE),
                                  fps=fps)
    print(f"\ngif {n} frames {SIZE[0]}x{SIZE[1]}: {time.perf_counter() - t0:.2f} s")
    b = flashing["brightness"]
    nearest = np.rint(beats * fps).astype(int)
    before = nearest - 1
    # brightest on the frame nearest each beat, brighter than the frame before it
    assert np.all(b[nearest] > b[before] + 2.0)
    peaks = np.flatnonzero((b[1:-1] > b[:-2]) & (b[1:-1] >= b[2:])) + 1
    np.testing.assert_array_equal(peaks, nearest)
    # downbeats (0 and 3) flash harder than the other beats
    assert min(b[nearest[[0, 3]]]) > max(b[nearest[[1, 2, 4]]]) + 2.0
    # before the first beat nothing changes, and the picture is the still one (up to the GIF's palette)
    assert flashing["from_first"][:nearest[0]].max() < 0.05
    assert np.abs(b[:nearest[0]] - still["brightness"][:nearest[0]]).max() < 1.0
    assert flashing["duration_s"] == pytest.approx(n / fps, abs=0.06)


def test_gif_and_mp4_show_the_same_pictures(tmp_path):
    m = dancing(1.0)
    gif = video_frames(render_video(m, tmp_path / "a.gif", fps=20, size=SIZE), 20)
    mp4 = video_frames(render_video(m, tmp_path / "a.mp4", fps=20, size=SIZE), 20)
    assert gif.shape == mp4.shape
    err = np.abs(gif - mp4).mean(axis=(1, 2, 3))
    other = np.abs(gif[1:] - mp4[:-1]).mean(axis=(1, 2, 3))  # a frame's neighbour differs more
    assert err.max() < 3.0 and np.all(err[1:] < other)


def test_a_thirty_second_clip_renders_in_well_under_thirty_seconds(tmp_path):
    m = dancing(30.0, walk_m=6.0)
    wav = click_track(tmp_path / "music.wav", 31.0, 5.0)
    markers = build_markers(np.arange(0.1, 30, 0.5), beats_per_bar=4, audio_path=wav, fps=m.fps)
    t0 = time.perf_counter()
    render_video(m, tmp_path / "long.mp4", audio_path=wav, markers=markers)  # 640x480, 30 fps
    seconds = time.perf_counter() - t0
    print(f"\n30 s clip, 640x480 at 30 fps, H.264 + AAC: {seconds:.1f} s")
    assert ffmpeg_report(tmp_path / "long.mp4")["duration_s"] == pytest.approx(30.0, abs=0.1)
    assert seconds < 30.0


# -- what a frame shows: known answers ------------------------------------------------------
def test_beat_flash_known_values():
    beats = np.array([0.5, 1.0, 1.5])
    t = np.array([0.0, 0.49, 0.5, 0.62, 1.0, 1.5, 1.62])
    s, k, down = beat_flash(t, beats, [1], fps=30)
    np.testing.assert_array_equal(k, [-1, 0, 0, 0, 1, 2, 2])
    np.testing.assert_array_equal(down, [False, False, False, False, True, False, False])
    d = preview.FLASH_DECAY_S
    want = [0, preview.BEAT_FLASH, preview.BEAT_FLASH, preview.BEAT_FLASH * np.exp(-0.12 / d), 1.0,
            preview.BEAT_FLASH, preview.BEAT_FLASH * np.exp(-0.12 / d)]
    np.testing.assert_allclose(s, want)
    assert np.all(beat_flash(t, [], [], 30)[0] == 0)


def test_projection_known_answers():
    eye = np.zeros((1, 3))
    basis = np.eye(3)  # right = +x, up = +y, looking along +z
    pts = np.array([[[0, 0, 2.0], [1.0, 0.5, 2.0], [-1.0, 0, 4.0]]])
    xy, depth = project(pts, eye, basis, focal_px=100.0, size=(200, 100))
    np.testing.assert_allclose(xy[0], [[100, 50], [150, 75], [75, 50]])
    np.testing.assert_allclose(depth[0], [2, 2, 4])


def test_follow_camera_keeps_the_dancer_centred_and_fixed_camera_sees_the_whole_path():
    m = dancing(4.0, walk_m=4.0)
    pos = m.positions
    W, H = 640, 480
    focal = 0.5 * H / np.tan(np.deg2rad(40.0) / 2)
    hx = {}
    for cam in ("follow", "fixed"):
        eye, basis, _ = camera_path(pos, m.fps, cam)
        xy, _ = project(pos, eye, basis, focal, (W, H))
        hx[cam] = xy[:, 1, 0]
        assert np.all((xy >= 0) & (xy <= [W, H])), cam  # every joint in the picture
    assert np.ptp(hx["follow"]) < 0.2 * W
    assert np.ptp(hx["fixed"]) > 2 * np.ptp(hx["follow"])  # the walk crosses the fixed view


# -- errors -------------------------------------------------------------------------
def test_bad_suffix_missing_ffmpeg_and_bad_music_are_named(tmp_path, monkeypatch):
    m = standing(0.5)
    with pytest.raises(PreviewError, match=r"\.mp4.*\.gif"):
        render_video(m, tmp_path / "clip.avi")
    with pytest.raises(DancekitError, match="even"):
        render_video(m, tmp_path / "clip.mp4", size=(321, 240))
    with pytest.raises(DancekitError, match="camera"):
        render_video(m, tmp_path / "clip.gif", camera="drone")
    bad = tmp_path / "noise.wav"
    bad.write_text("not a wav")
    with pytest.raises(PreviewError, match="ffmpeg failed"):
        render_video(m, tmp_path / "clip.mp4", audio_path=bad, size=SIZE)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["noise.wav"]  # nothing half-written

    def gone():
        raise RuntimeError("No ffmpeg exe could be found")

    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", gone)
    with pytest.raises(PreviewError, match="imageio-ffmpeg"):
        render_video(m, tmp_path / "clip.mp4", size=SIZE)
    render_video(m, tmp_path / "clip.gif", size=SIZE)  # a GIF needs no ffmpeg
    assert (tmp_path / "clip.gif").read_bytes()[:6] == b"GIF89a"


def test_missing_three_names_the_npm_install(tmp_path, monkeypatch):
    monkeypatch.setenv("DANCEKIT_THREE_DIR", str(tmp_path / "nothing"))
    monkeypatch.delenv("DANCEKIT_NODE_MODULES", raising=False)
    monkeypatch.setattr(preview, "REPO_ROOT", tmp_path)
    glb = tmp_path / "c.glb"
    host().get("exporter", "gltf").write(standing(0.5), glb)
    with pytest.raises(PreviewError, match=r"npm install --prefix tests/js"):
        write_viewer_html(glb, tmp_path / "v.html")
    assert not (tmp_path / "v.html").exists()


# -- the viewer page ------------------------------------------------------------------
def _three_or_skip() -> Path:
    try:
        return preview.three_dir()
    except PreviewError as e:
        skip_or_fail(str(e))


def test_import_map_is_closed_and_has_no_relative_imports():
    _three_or_skip()
    import base64

    imports = three_import_map()["imports"]
    assert {"three", "three/addons/loaders/GLTFLoader.js", "three/addons/controls/OrbitControls.js"} <= set(imports)
    for key, url in imports.items():
        text = base64.b64decode(url.split(",", 1)[1]).decode("utf-8")
        specs = re.findall(r"""^\s*(?:import|export)\b[^'";]*?\bfrom\s*['"]([^'"]+)['"]""", text, re.M)
        assert not [s for s in specs if s.startswith(".")], key
        assert set(specs) <= set(imports), (key, set(specs) - set(imports))


def _require_browser():
    missing = []
    if shutil.which("node") is None:
        missing.append("node (apt-get install nodejs npm)")
    if not Path(CHROMIUM).exists():
        missing.append(f"chromium at {CHROMIUM} (apt-get install chromium)")
    modules = Path(os.environ.get("DANCEKIT_NODE_MODULES", JS / "node_modules"))
    if not (modules / "playwright-core" / "package.json").exists():
        missing.append("npm package playwright-core (npm install --prefix tests/js)")
    if missing:
        skip_or_fail("viewer test needs " + ", ".join(missing) + "; .ci/install-js.sh installs them")
    _three_or_skip()
    return modules


def test_viewer_page_plays_the_clip_like_dancekit_fk_offline(tmp_path):
    modules = _require_browser()
    m = dancing(3.0)
    wav = click_track(tmp_path / "music.wav", 3.5, 1.0)
    beats = np.arange(0.25, m.duration, 0.5)
    markers = build_markers(beats, beats_per_bar=4, audio_path=wav, audio_offset=0.2, fps=m.fps)
    glb = host().get("exporter", "gltf").write(m, tmp_path / "clip.glb", markers=markers)
    t0 = time.perf_counter()
    page = write_viewer_html(glb, tmp_path / "clip.html", audio_path=wav)
    written = time.perf_counter() - t0
    html = page.read_text()
    assert "http://" not in html.split("<script type=\"importmap\">")[0]  # no external links in the head
    times = np.array([0.37, 1.234, 2.71])  # between keyframes
    flash_times = [beats[0], beats[1], beats[0] + 0.25, 0.1]
    cmd = ["node", str(JS / "viewer_check.mjs"), str(page), json.dumps(times.tolist()),
           json.dumps([float(t) for t in flash_times]), CHROMIUM]
    t0 = time.perf_counter()
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, DANCEKIT_NODE_MODULES=str(modules)))
    seconds = time.perf_counter() - t0
    assert run.returncode == 0, run.stderr[-3000:]
    res = json.loads(run.stdout)
    print(f"\nviewer page {page.stat().st_size / 1e6:.1f} MB written in {written:.2f} s, "
          f"checked in {res['browserVersion']} in {seconds:.1f} s (WebGL: {res['webgl']})")
    assert res["pageErrors"] == []
    assert res["requests"] and all(u.split(":", 1)[0] in ("file", "data", "blob") for u in res["requests"])
    assert res["names"] == list(m.skeleton.names)
    assert res["duration"] == pytest.approx((m.n_frames - 1) / m.fps, abs=1e-5)
    ud = res["userData"]["dancekit"]  # the exporter's markers (an empty list may be dropped on the way)
    assert {k: ud[k] for k in ("beat_times", "downbeat_indices", "audio")} == \
        {k: markers[k] for k in ("beat_times", "downbeat_indices", "audio")}
    assert res["helper"]
    got = np.array([[p[n] for n in m.skeleton.names] for p in res["positions"]])  # (3, J, 3)
    fk = m.sample(times).positions
    err_mm = 1000 * np.linalg.norm(got[:, 1:] - fk[:, 1:], axis=-1).max()
    print(f"viewer bones vs dancekit FK: max error {err_mm:.4f} mm over 3 times x {m.skeleton.n_joints - 1} joints")
    assert err_mm < 1.0
    # Root is the floor point under the hips in the exported clip
    np.testing.assert_allclose(got[:, 0], fk[:, 1] * [1, 0, 1], atol=1e-3)
    # the check can fail: another time is far off
    assert 1000 * np.abs(got[1] - m.sample(times[1:2] + 0.2).positions[0]).max() > 1.0
    # beat flash: full at a downbeat, weaker on a beat, faded between, none before the first
    f = res["flash"]
    assert f[0] == pytest.approx(1.0) and f[1] == pytest.approx(preview.BEAT_FLASH)
    assert f[2] < 0.2 and f[3] == 0
    # the embedded music decodes in the page
    assert res["audio"]["error"] is None
    assert res["audio"]["duration"] == pytest.approx(3.5, abs=0.05)
