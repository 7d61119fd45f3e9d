"""Bad input: one clear line naming the file and the problem, non-zero exit."""
import json

import numpy as np
import pytest
import soundfile as sf

from dancekit.cli import main
from dancekit.plugins import host

BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 10 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.033333
"""
ROW = "0 90 0 0 0 0 0 0 0\n"


def run(capsys, *args):
    code = main(list(args))
    err = capsys.readouterr().err.strip()
    return code, err


def assert_one_line(code, err, *needles):
    assert code != 0
    assert len(err.splitlines()) == 1, err
    assert err.startswith("dancekit: error:")
    assert "Traceback" not in err
    for n in needles:
        assert str(n) in err, (n, err)


def test_missing_path(capsys, tmp_path):
    p = tmp_path / "nope.bvh"
    assert_one_line(*run(capsys, "inspect", str(p)), p, "no such")


def test_text_file_given_as_audio(capsys, tmp_path):
    p = tmp_path / "song.wav"
    p.write_text("this is not audio\n")
    assert_one_line(*run(capsys, "inspect", str(p)), p, "not readable as audio")


def test_zero_length_audio(capsys, tmp_path):
    p = tmp_path / "empty.wav"
    sf.write(p, np.zeros(0, dtype=np.float32), 22050)
    assert_one_line(*run(capsys, "inspect", str(p)), p, "zero length")


def test_silent_audio(capsys, tmp_path):
    p = tmp_path / "silence.flac"
    sf.write(p, np.zeros(22050 * 3, dtype=np.float32), 22050)
    assert_one_line(*run(capsys, "inspect", str(p)), p, "silent")


def test_bvh_cut_short(capsys, tmp_path):
    p = tmp_path / "short.bvh"
    p.write_text(BVH + ROW * 2)
    assert_one_line(*run(capsys, "inspect", str(p)), p)


def test_bvh_with_nan(capsys, tmp_path):
    p = tmp_path / "nan.bvh"
    p.write_text(BVH + ROW + "0 90 0 nan 0 0 0 0 0\n" + ROW)
    code, err = run(capsys, "inspect", str(p))
    assert_one_line(code, err, p)
    assert "nan" in err.lower()


def test_bvh_unknown_channel(capsys, tmp_path):
    p = tmp_path / "chan.bvh"
    p.write_text(BVH.replace("Zrotation Xrotation Yrotation", "Zrotation Xrotation Wobble") + ROW * 3)
    assert_one_line(*run(capsys, "inspect", str(p)), p, "Wobble")


def test_tang_folder_without_skeletons(capsys, tmp_path):
    d = tmp_path / "DANCE_W_99"
    d.mkdir()
    (d / "config.json").write_text(json.dumps({"start_position": 0, "end_position": 10}))
    assert_one_line(*run(capsys, "inspect", str(d)), d, "skeletons.json")


def _faulty_tang_take(tmp_path, edit):
    """A copy of a real Tang take with its skeletons edited (the audio linked, not copied)."""
    from tests.datapaths import data_dir

    src = data_dir("tang2018", "DANCE_W_23")
    d = tmp_path / "DANCE_W_23"
    d.mkdir(parents=True)
    raw = json.loads((src / "skeletons.json").read_text())
    sk, c = np.array(raw["skeletons"], dtype=float), np.array(raw["center"], dtype=float)
    edit(sk, c)
    (d / "skeletons.json").write_text(json.dumps({"skeletons": sk.tolist(), "center": c.tolist()}))
    (d / "config.json").write_text((src / "config.json").read_text())
    (d / "audio.mp3").symlink_to(src / "audio.mp3")
    return d


def _zero_frame(sk, c):
    sk[100], c[100] = 0.0, 0.0  # a tracking dropout: the whole frame comes back as zeros


def _nan_and_huge(sk, c):
    sk[200, 5] = np.nan
    sk[300:302, 9] = 1e300


def test_short_tracking_dropouts_are_repaired_and_reported(capsys, tmp_path):
    from dancekit.describe import describe

    for edit, frames in ((_zero_frame, [[100, 100]]), (_nan_and_huge, [[200, 200], [300, 301]])):
        d = _faulty_tang_take(tmp_path / edit.__name__, edit)
        rep = describe(d, host())["takes"][0]
        assert rep["repaired"]["spans"] == frames, rep.get("repaired")
        assert main(["inspect", str(d)]) == 0
        assert "repaired:" in capsys.readouterr().out


def test_long_dropouts_and_collapsed_takes_are_one_line_errors(capsys, tmp_path):
    def long_gap(sk, c):
        sk[500:540], c[500:540] = 0.0, 0.0

    def all_collapsed(sk, c):
        sk[:] = 0.0  # every point on the centre

    d = _faulty_tang_take(tmp_path / "gap", long_gap)
    assert_one_line(*run(capsys, "inspect", str(d)), "skeletons.json", "frames 500-539", "head point 0")
    d = _faulty_tang_take(tmp_path / "flat", all_collapsed)
    assert_one_line(*run(capsys, "inspect", str(d)), "skeletons.json", "every frame")


def test_unknown_file_kind(capsys, tmp_path):
    p = tmp_path / "notes.txt"
    p.write_text("hello")
    assert_one_line(*run(capsys, "inspect", str(p)), p, "no importer")


def test_unknown_pack(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("DANCEKIT_PACKS", str(tmp_path))
    song = tmp_path / "s.wav"
    t = np.arange(22050 * 4) / 22050
    sf.write(song, (0.3 * np.sin(2 * np.pi * 220 * t)).astype(np.float32), 22050)
    code, err = run(capsys, "synth", str(song), "--pack", "no-such-pack", "--out", str(tmp_path / "o"))
    assert_one_line(code, err, "no-such-pack", "unknown pack")
    assert not (tmp_path / "o").exists()


def test_validate_exit_status_reaches_the_shell(tmp_path, monkeypatch, capsys):
    """A command's own exit status (typer.Exit) is the process's: validate with errors exits 1."""
    import dancekit.validate as val
    from dancekit.cli import main

    clip = tmp_path / "clip.glb"
    clip.write_bytes(b"glTF")
    monkeypatch.setattr(val, "validate_gltf", lambda f: {"errors": 2, "warnings": 0, "infos": 0, "messages": []})
    assert main(["validate", str(clip)]) == 1
    monkeypatch.setattr(val, "validate_gltf", lambda f: {"errors": 0, "warnings": 1, "infos": 0, "messages": []})
    assert main(["validate", str(clip)]) == 0
    assert "0 errors" in capsys.readouterr().out


def test_export_refuses_an_absurd_fps_before_reading(tmp_path, capsys):
    from dancekit.cli import main

    src = tmp_path / "m.npz"
    src.write_bytes(b"not read")
    assert main(["export", str(src), "--fps", "1e6"]) == 2
    assert "--fps must be between 1 and 240" in capsys.readouterr().err


def test_exporter_options_reach_the_exporter_typed_or_fail_before_work(tmp_path, capsys):
    """``--exporter-option NAME=VALUE``: a declared option converted by its type (glb's mesh=false
    writes no proxy body); an undeclared name or a bad value is a one-line error, nothing written."""
    import pygltflib

    from dancekit.cli import main
    from dancekit.motion import Motion
    from dancekit.skeleton import canonical_skeleton

    sk = canonical_skeleton()
    rot = np.zeros((10, len(sk.names), 4))
    rot[..., 3] = 1.0
    src = tmp_path / "m.npz"
    np.savez(src, **Motion(sk, 30.0, rot, np.zeros((10, 3)) + [0, 1, 0]).to_npz_dict())
    for mesh, out in (("true", tmp_path / "a.glb"), ("false", tmp_path / "b.glb")):
        assert main(["export", str(src), "--out", str(out), "--exporter-option", f"mesh={mesh}"]) == 0
    assert len(pygltflib.GLTF2().load(str(tmp_path / "a.glb")).meshes) > 0
    assert len(pygltflib.GLTF2().load(str(tmp_path / "b.glb")).meshes) == 0
    # an --exporter-option beats the command's own flag for the same option (docs/plugins.md)
    assert main(["export", str(src), "--out", str(tmp_path / "d.glb"), "--no-mesh", "--exporter-option",
                 "mesh=true"]) == 0
    assert len(pygltflib.GLTF2().load(str(tmp_path / "d.glb")).meshes) > 0
    capsys.readouterr()
    for opt, needle in (("colour=red", "takes mesh, root_motion"), ("mesh=maybe", "not a bool"),
                        ("mesh", "give NAME=VALUE"), ("root_motion=", "not a bool")):
        assert main(["export", str(src), "--out", str(tmp_path / "c.glb"), "--exporter-option", opt]) == 2
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1, err
    assert main(["synth", str(src), "--pack", "starter", "--out", str(tmp_path / "o"), "--format", "bvh",
                 "--exporter-option", "mesh=false"]) == 2
    assert "exporter 'bvh' takes no options" in capsys.readouterr().err
    assert not (tmp_path / "c.glb").exists() and not (tmp_path / "o").exists()


def test_interrupt_exits_130_with_a_message_and_writes_nothing(tmp_path, monkeypatch, capsys):
    import dancekit.synth as synth
    from dancekit.cli import main

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(synth, "synthesise", interrupted)
    song = tmp_path / "song.wav"
    song.write_bytes(b"RIFF")
    out = tmp_path / "out"
    assert main(["synth", str(song), "--pack", "starter", "--out", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists()


def test_truncated_or_foreign_motion_npz_is_one_line(capsys, tmp_path):
    cut = tmp_path / "clip.npz"
    cut.write_bytes(b"PK\x03\x04" + b"\x00" * 60)  # a zip cut short
    other = tmp_path / "other.npz"
    np.savez(other, something=np.zeros(3))  # a real npz, not a motion
    for f in (cut, other):
        assert_one_line(*run(capsys, "export", str(f), "--format", "bvh", "--out", str(tmp_path / "x.bvh")),
                        f.name, "not a dancekit motion .npz")
        assert_one_line(*run(capsys, "preview", str(f), "--out", str(tmp_path / "x.mp4")), f.name, "not a dancekit")
    assert not (tmp_path / "x.bvh").exists() and not (tmp_path / "x.mp4").exists()


def test_exporter_option_strings_keep_their_spaces_and_numbers_are_trimmed():
    import types as _types

    from dancekit.cli import _exporter_options

    exporter = _types.SimpleNamespace(name="fake", options=("sep", "n", "mesh"),
                                      option_types={"n": int, "mesh": bool})
    got = _exporter_options(exporter, ["sep= ", "n= 3 ", "mesh= off"])
    assert got == {"sep": " ", "n": 3, "mesh": False}


def test_prefetched_audio_is_load_audio_and_keeps_its_errors(tmp_path):
    from dancekit.audio import load_audio, prefetch_audio
    from dancekit.errors import AudioError, DancekitError

    song = tmp_path / "s.wav"
    t = np.arange(22050 * 3) / 44100
    sf.write(song, (0.3 * np.sin(2 * np.pi * 220 * t)).astype(np.float32), 44100)  # resampled to 22050
    got, direct = prefetch_audio(song).result(), load_audio(song)
    assert got.sample_rate == direct.sample_rate == 22050
    assert np.array_equal(got.samples, direct.samples) and got.path == direct.path
    bad = tmp_path / "bad.wav"
    bad.write_text("not audio")
    with pytest.raises(AudioError, match="not readable as audio"):
        prefetch_audio(bad).result()
    with pytest.raises(DancekitError, match="no such"):
        prefetch_audio(tmp_path / "none.ogg").result()


def test_a_fresh_synth_that_fails_while_its_music_decodes_exits_cleanly(tmp_path):
    # the music is decoded on a thread beside the pack load; a pack error meanwhile must end
    # the process with its one-line error and exit 2, not crash it mid-decode (a daemon
    # thread in libsndfile at interpreter exit gave a segmentation fault)
    import subprocess
    import sys

    from tests.datapaths import data_dir

    song = data_dir("music", "supertuxkart-data", "subsea.ogg")
    cmd = [sys.executable, "-c", "import sys; from dancekit.cli import main; sys.exit(main(sys.argv[1:]))",
           "synth", str(song), "--pack", "no-such-pack", "--out", str(tmp_path / "o")]
    for _ in range(2):
        proc = subprocess.run(cmd, capture_output=True, text=True, env={**__import__("os").environ,
                                                                       "DANCEKIT_PACKS": str(tmp_path)})
        assert proc.returncode == 2, (proc.returncode, proc.stderr[-500:])
        assert_one_line(proc.returncode, proc.stderr.strip(), "no-such-pack", "unknown pack")
    assert not (tmp_path / "o").exists()
