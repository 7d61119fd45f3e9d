"""synth end to end on real music with a real-data pack; solvers agree; bad input."""
import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import soundfile as sf

from dancekit.cli import main
from dancekit.defaults import DEFAULT_LAMBDA
from dancekit.markers import validate_markers
from dancekit.pack import load_pack
from dancekit.resources import load_schema
from dancekit.synth import synthesise
from tests.datapaths import data_dir
from dancekit.plugins import host


@pytest.fixture(scope="module")
def song():
    return data_dir("music", "supertuxkart-data", "hacienda.ogg")


@pytest.fixture(scope="module")
def pack(small_pack):
    return load_pack(small_pack[0], host())


@pytest.fixture(scope="module")
def results(song, pack):
    return {s: synthesise(song, pack, solver=s) for s in ("numpy", "cpu", "opencl")}


def test_all_solvers_agree(results):
    ref = results["numpy"]
    for name, r in results.items():
        np.testing.assert_array_equal(r.path, ref.path, err_msg=name)
        assert r.cost == pytest.approx(ref.cost, rel=1e-5), name


def test_result_covers_the_music_and_is_continuous(results, pack):
    r = results["cpu"]
    n = len(r.bounds)
    assert len(r.path) == n and n > 50
    assert r.motion.fps == 30.0
    assert r.motion.duration == pytest.approx(r.bounds[-1, 1] - r.bounds[0, 0], abs=0.05)
    # Root continuity: no jump at seams larger than the largest in-segment step.
    root = r.motion.root_translation
    steps = np.linalg.norm(np.diff(root[:, [0, 2]], axis=0), axis=1)
    assert steps.max() < 0.2  # metres per frame at 30 fps
    seams = r.report["seams"]
    assert seams["seams"] == n - 1
    assert seams["seam_max_speed_mps"] < 3 * seams["inside_max_speed_mps"]
    # Every chosen segment is a node of the pack's graph.
    assert r.path.min() >= 0 and r.path.max() < pack.n_segments


def test_cli_writes_clip_markers_and_motion(song, small_pack, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["synth", str(song), "--pack", str(small_pack[0]), "--out", str(out), "--json"])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert (out / "hacienda.glb").exists() and (out / "hacienda.npz").exists()
    markers = json.loads((out / "hacienda.beats.json").read_text())
    validate_markers(markers)
    jsonschema.validate(markers, load_schema("beat-markers.schema.json"))
    choreo = json.loads((out / "hacienda.choreography.json").read_text())
    assert len(choreo["segments"]) == report["music_segments"]
    assert all("take" in s and "score" in s for s in choreo["segments"])
    assert report["objective"] > 0 and set(report["timings_s"]) >= {"score_s", "solve_s"}


def test_markers_land_on_librosa_beats_and_the_whole_song_is_danced(results, song):
    """Issue 12: markers on the music's own beats (librosa's plain tracker), the
    tempo a metrical level of the music's, no undanced span over 2 s."""
    import librosa

    r = results["cpu"]
    y, sr = librosa.load(str(song))
    tempo, ref = librosa.beat.beat_track(y=y, sr=sr, units="time")
    d = np.abs(r.beat_times[:, None] - ref[None, :]).min(axis=1)
    assert (d <= 0.07).mean() >= 0.9
    ratio = r.tempo_bpm / float(np.atleast_1d(tempo)[0])
    assert min(abs(np.log(ratio / k)) for k in (0.5, 1.0, 2.0)) < 0.03, ratio
    duration = len(y) / sr
    cov = r.report["coverage"]
    assert cov["uncovered_start_s"] < 2.0 and cov["uncovered_end_s"] < 2.0
    # the segments tile the covered span without gaps
    np.testing.assert_allclose(r.bounds[1:, 0], r.bounds[:-1, 1])
    assert r.bounds[-1, 1] <= duration + 1e-6
    # idle segments lie only before the first and after the last tracked beat
    idle = r.idle
    inside = (r.bounds[:, 0] >= r.beat_times[0] - 1e-6) & (r.bounds[:, 1] <= r.beat_times[-1] + 1e-6)
    assert not idle[inside].any()


def test_markers_declare_spans_and_sections(results, tmp_path):
    from dancekit.clip import markers_for

    r = results["cpu"]
    m = markers_for(r, 30.0)
    validate_markers(m)
    spans = m["spans"]
    assert spans[0]["start"] == pytest.approx(0.0) and spans[-1]["end"] == pytest.approx(r.motion.duration, abs=0.05)
    assert all(a["end"] == pytest.approx(b["start"]) for a, b in zip(spans[:-1], spans[1:]))
    assert {s["kind"] for s in spans} <= {"dance", "idle"} and any(s["kind"] == "dance" for s in spans)
    sec = m["sections"]
    assert len(sec) >= 2 and sec[0]["start"] == pytest.approx(0.0)
    assert all(a["end"] == pytest.approx(b["start"]) for a, b in zip(sec[:-1], sec[1:]))
    bad = dict(m, spans=[{"start": 2.0, "end": 1.0, "kind": "dance"}])
    with pytest.raises(Exception, match="spans 0 ends"):
        validate_markers(bad)


def test_start_and_end_trim_the_dance(song, pack):
    r = synthesise(song, pack, solver="cpu", start_s=20.0, end_s=40.0)
    assert r.bounds[0, 0] >= 20.0 - 1e-6 and r.bounds[-1, 1] <= 40.0 + 1e-6
    period = float(np.median(np.diff(r.bounds[:, 0])))
    assert r.bounds[0, 0] - 20.0 < period + 1e-6 and 40.0 - r.bounds[-1, 1] < period + 1e-6
    assert r.motion.duration == pytest.approx(r.bounds[-1, 1] - r.bounds[0, 0], abs=0.05)


def test_pins_are_honoured(song, pack, results):
    free = results["cpu"]
    j = len(free.bounds) // 2
    t = float(free.bounds[j].mean())
    target = int((free.path[j] + 7) % pack.n_segments)
    pinned = synthesise(song, pack, solver="cpu", pins=[f"{t}={target}"], g=None, max_uses=0)
    unpinned = synthesise(song, pack, solver="cpu", g=None, max_uses=0)
    assert pinned.path[j] == target
    assert pinned.cost >= unpinned.cost - 1e-6  # without divisions, a pin cannot lower the optimum
    varied = synthesise(song, pack, solver="cpu", pins=[f"{t}={target}"], g=None)
    assert varied.path[j] == target  # the use limit's prices keep the pins


def test_phrase_seams_move_the_changes_of_move_to_section_starts(song, pack, results):
    """A dear natural successor at the section starts makes the dance change move
    there; at 0 the report still counts them, and the optimum is the plain one. With
    free natural successors and the default lambda, so that the plain dance plays
    takes on across some section starts (this pack's own balance, a successor as dear
    as a good jump, changes move at every one of them)."""
    from dataclasses import replace

    free = replace(pack, manifest=dict(pack.manifest, rating=dict(pack.manifest["rating"], successor_cost=0.0)))
    plain = synthesise(song, free, solver="cpu", phrase_seams=0, max_uses=0, lam=DEFAULT_LAMBDA)
    strong = synthesise(song, free, solver="cpu", phrase_seams=20, max_uses=0, lam=DEFAULT_LAMBDA)
    rp, rs = plain.report["phrase_seams"], strong.report["phrase_seams"]
    assert rp["section_starts"] == rs["section_starts"] >= 2
    assert rs["seams_at_section_starts"] == 1.0 > rp["seams_at_section_starts"]
    assert results["cpu"].report["phrase_seams"]["weight_jumps"] == 1.0
    assert plain.cost <= strong.cost  # the phrase costs only add


def test_bvh_output_reads_back(song, small_pack, tmp_path, capsys):
    from dancekit_plugins.bvh import BvhImporter

    out = tmp_path / "o"
    assert main(["synth", str(song), "--pack", str(small_pack[0]), "--out", str(out), "--format", "bvh"]) == 0
    take = BvhImporter().read(out / "hacienda.bvh")[0]
    assert take.motion.skeleton.is_canonical and take.motion.n_frames > 100
    # the summary says how varied the dance is and how it stands, with the report's figures
    text = capsys.readouterr().out
    report = json.loads((out / "hacienda.choreography.json").read_text())["report"]
    v, ft = report["variety"], report["feet"]
    assert f"variety: {v['distinct_segments']} distinct segments, most used {v['most_uses']} times" in text
    assert f"feet: a foot planted in {ft['contact_share']:.0%} of frames (limit {v['standing_limit']:.0%})" in text


def tone(path, seconds, sr=22050, silent=False):
    t = np.arange(int(seconds * sr)) / sr
    y = np.zeros_like(t) if silent else 0.3 * np.sin(2 * np.pi * 440 * t)
    sf.write(path, y.astype(np.float32), sr)
    return path


@pytest.mark.parametrize("args, needle", [
    (["--lambda", "-1"], "lambda"),
    (["--pin", "5=999999"], "no segment"),
    (["--pin", "9999=1"], "outside the music"),
    (["--pin", "20=1", "--pin", "20.01=2"], "contradict"),
    (["--fps", "0"], "fps"),
    (["--blend", "0"], "--blend"),
    (["--solver", "nosuch"], "unknown solver"),
    (["--start", "40", "--end", "10"], "--end"),
    (["--start", "-3"], "--start"),
    (["--start", "104", "--end", "105"], "fewer than two"),
    (["--name", "../../escape"], "plain file name"),
    (["--pin", "soon=3"], "TIME=SEGMENT"),
    (["--phrase-seams", "-1"], "--phrase-seams"),
    (["--max-uses", "-1"], "--max-uses"),
    (["--max-uses", "100000"], "--max-uses"),
])
def test_bad_arguments(song, small_pack, tmp_path, capsys, args, needle):
    out = tmp_path / "bad"
    code = main(["synth", str(song), "--pack", str(small_pack[0]), "--out", str(out)] + args)
    err = capsys.readouterr().err
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists() or not any(out.iterdir())


def test_music_without_beats_and_silence(small_pack, tmp_path, capsys):
    short = tone(tmp_path / "short.wav", 0.5)
    silent = tone(tmp_path / "silent.wav", 5, silent=True)
    for f, needle in ((short, "beat"), (silent, "silent")):
        out = tmp_path / f"o-{f.stem}"
        code = main(["synth", str(f), "--pack", str(small_pack[0]), "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 2 and needle in err, err
        assert not out.exists()


def test_a_second_writer_of_the_same_clip_fails_at_once(song, small_pack, tmp_path, capsys):
    from dancekit.clip import ClipLock

    out = tmp_path / "busy"
    with ClipLock(out, "song"):
        code = main(["synth", str(song), "--pack", str(small_pack[0]), "--out", str(out), "--name", "song"])
    err = capsys.readouterr().err
    assert code == 2 and "another dancekit is writing" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()  # the lock holder made the folder and, empty, removed it


def test_interrupted_publish_rolls_forward_and_stale_temporaries_go(results, tmp_path, monkeypatch):
    import dancekit.clip as clip

    glb = host().exporter_for("glb")
    out = tmp_path / "clip-out"
    clip.write_clip(results["numpy"], out, "song", "glb", fps=24.0, exporter=glb)  # the previous set, unlike the next
    assert clip.clip_set_complete(out, "song")
    real = clip._publish

    def killed_midway(work, out_, stem):  # the process dies after moving one file
        f = sorted(p for p in work.iterdir() if p.name != clip.PUBLISH_MARK)[0]
        f.replace(out_ / f.name)
        raise KeyboardInterrupt

    monkeypatch.setattr(clip, "_publish", killed_midway)
    with pytest.raises(KeyboardInterrupt):
        clip.write_clip(results["cpu"], out, "song", "glb", exporter=glb)
    assert not clip.clip_set_complete(out, "song")  # a reader that trusts the manifest sees the mix
    new_files = json.loads(next(out.glob(".song.tmp-*/song.choreography.json")).read_text())["files"]
    monkeypatch.setattr(clip, "_publish", real)
    (out / ".song.tmp-stale").mkdir()  # a writer killed before its set was complete
    (out / ".song.tmp-stale" / "song.glb").write_bytes(b"half")
    with clip.ClipLock(out, "song"):  # the next writer finishes the publish and drops the stale one
        pass
    assert clip.clip_set_complete(out, "song")
    assert json.loads((out / "song.choreography.json").read_text())["files"] == new_files
    assert sorted(p.name for p in out.iterdir()) == ["song.beats.json", "song.choreography.json", "song.glb",
                                                     "song.npz"]


@pytest.mark.slow
def test_kill_9_during_synth_leaves_a_complete_clip(song, small_pack, tmp_path):
    """SIGKILL at several moments of a synth over a previous clip: after the next writer's
    recovery the folder holds one complete set (the previous or the new), never a mix."""
    import signal
    import subprocess
    import sys
    import time

    from dancekit.clip import ClipLock, clip_set_complete

    out = tmp_path / "k"
    cmd = [sys.executable, "-c", "import sys; from dancekit.cli import main; sys.exit(main(sys.argv[1:]))",
           "synth", str(song), "--pack", str(small_pack[0]), "--out", str(out), "--name", "song", "--end", "40"]
    subprocess.run(cmd, check=True, capture_output=True)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    full = time.perf_counter() - t0
    for share in (0.3, 0.6, 0.85, 0.95, 0.99):
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(share * full)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        with ClipLock(out, "song"):
            pass
        assert clip_set_complete(out, "song"), (share, sorted(p.name for p in out.iterdir()))
        assert not list(out.glob(".song.tmp-*"))


def test_folder_layout_swaps_the_whole_set_in_one_step(results, tmp_path, monkeypatch):
    """``layout="folder"``: OUT/song links to a version folder; a new set replaces the link in one
    rename, a write cut short before it leaves the previous set whole, and the old version goes."""
    import os

    import dancekit.clip as clip
    from dancekit.errors import ArgumentError

    glb = host().exporter_for("glb")
    out = tmp_path / "clips"
    first = clip.write_clip(results["numpy"], out, "song", "glb", fps=24.0, exporter=glb, layout="folder")
    link = out / "song"
    assert link.is_symlink() and first["clip"] == str(link / "song.glb")
    assert clip.clip_set_complete(out, "song", layout="folder")
    assert not clip.clip_set_complete(out, "song")  # nothing in the flat place
    v1 = os.readlink(link)
    before = json.loads((link / "song.choreography.json").read_text())["files"]

    real = os.replace

    def killed_before_the_swap(src, dst):
        if Path(dst) == link:
            raise KeyboardInterrupt
        return real(src, dst)

    monkeypatch.setattr(os, "replace", killed_before_the_swap)
    with pytest.raises(KeyboardInterrupt):
        clip.write_clip(results["cpu"], out, "song", "glb", exporter=glb, layout="folder")
    monkeypatch.setattr(os, "replace", real)
    assert os.readlink(link) == v1 and clip.clip_set_complete(out, "song", layout="folder")
    assert json.loads((link / "song.choreography.json").read_text())["files"] == before
    clip.write_clip(results["cpu"], out, "song", "glb", exporter=glb, layout="folder")
    assert os.readlink(link) != v1 and clip.clip_set_complete(out, "song", layout="folder")
    assert json.loads((link / "song.choreography.json").read_text())["files"] != before
    (out / ".song.v-stale").mkdir()  # what a kill between the swap and the clean-up leaves
    with clip.ClipLock(out, "song"):
        pass
    assert sorted(p.name for p in out.iterdir()) == [os.readlink(link), "song"]
    (out / "mine").mkdir()  # a folder that is not dancekit's is never replaced
    with pytest.raises(ArgumentError, match="not a clip folder dancekit made"):
        clip.check_clip_out(out, "mine", "folder")
    with pytest.raises(ArgumentError, match="--layout must be one of"):
        clip.check_clip_out(out, "song", "tree")
    # where links cannot be made, the folder layout is refused before any work
    clip._links_work.cache_clear()

    def no_links(*a, **k):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "symlink", no_links)
    with pytest.raises(ArgumentError, match="cannot make symbolic links there .*use --layout flat"):
        clip.check_clip_out(tmp_path / "new", "song", "folder")
    clip.check_clip_out(tmp_path / "new", "song", "flat")  # the flat layout needs none
    clip._links_work.cache_clear()


def test_synth_layout_folder_from_the_cli(song, small_pack, tmp_path, capsys):
    out = tmp_path / "o"
    code = main(["synth", str(song), "--pack", str(small_pack[0]), "--out", str(out), "--name", "song",
                 "--end", "20", "--layout", "folder", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["clip"] == str(out / "song" / "song.glb")
    assert sorted(p.name for p in (out / "song").iterdir()) == ["song.beats.json", "song.choreography.json",
                                                                "song.glb", "song.npz"]
    code = main(["synth", str(song), "--pack", str(small_pack[0]), "--out", str(tmp_path / "p"), "--layout", "x"])
    assert code == 2 and "--layout must be one of" in capsys.readouterr().err
    assert not (tmp_path / "p").exists()


@pytest.mark.slow
def test_kill_9_during_synth_never_shows_a_mix_with_the_folder_layout(song, small_pack, tmp_path):
    """The folder layout at every kill moment, before any recovery: the previous complete set
    or the new one; the next writer then removes the unused versions."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from dancekit.clip import ClipLock, clip_set_complete

    out = tmp_path / "k"
    cmd = [sys.executable, "-c", "import sys; from dancekit.cli import main; sys.exit(main(sys.argv[1:]))",
           "synth", str(song), "--pack", str(small_pack[0]), "--out", str(out), "--name", "song", "--end", "40",
           "--layout", "folder"]
    subprocess.run(cmd, check=True, capture_output=True)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    full = time.perf_counter() - t0
    for share in (0.5, 0.85, 0.95, 0.98, 0.99, 1.0):
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(share * full)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert clip_set_complete(out, "song", layout="folder"), (share, sorted(p.name for p in out.iterdir()))
        with ClipLock(out, "song"):
            pass
        assert sorted(p.name for p in out.iterdir()) == [os.readlink(out / "song"), "song"]


def test_failed_clip_write_leaves_nothing(results, tmp_path, monkeypatch):
    import dancekit.clip as clip

    real = clip.export_motion

    def failing(motion, out_path, exporter, markers, **kw):
        if exporter is None:  # the .npz, written after the .glb
            raise OSError("disk full")
        return real(motion, out_path, exporter, markers, **kw)


    glb = host().exporter_for("glb")
    monkeypatch.setattr(clip, "export_motion", failing)
    out = tmp_path / "clip-out"
    with pytest.raises(OSError):
        clip.write_clip(results["cpu"], out, "song", "glb", exporter=glb)
    assert not out.exists()  # nothing written, not even the folder it would have made
    monkeypatch.setattr(clip, "export_motion", real)
    with pytest.raises(Exception, match="needs its exporter"):
        clip.write_clip(results["cpu"], out, "song", "glb")
    written = clip.write_clip(results["cpu"], out, "song", "glb", exporter=glb)
    assert sorted(p.name for p in out.iterdir()) == ["song.beats.json", "song.choreography.json", "song.glb",
                                                     "song.npz"]
    assert written["clip"] == str(out / "song.glb")


@pytest.mark.parametrize("max_uses", [None, 0])
def test_fresh_synth_imports_no_heavy_library(tmp_path, max_uses):
    """What the README's start-up section claims: a fresh `dancekit synth` with the starter
    pack imports neither librosa, scikit-learn, pyopencl nor trimesh; with the plain solve
    (--max-uses 0) not numba (nor scipy, which numba imports) either: its work stays under
    the numpy forward pass's budget. The default's use-limit rounds usually stay under it
    too, but that budget is in seconds (solver_cpu.NUMPY_FIRST_SECONDS), so on a slow or
    busy machine they may load numba: not asserted."""
    import subprocess
    import sys

    song = data_dir("music", "supertuxkart-data", "hacienda.ogg")
    more = [] if max_uses is None else ["--max-uses", str(max_uses)]
    code = ("import sys, atexit\n"
            "atexit.register(lambda: print('TOP', ' '.join(sorted({m.split('.')[0] for m in sys.modules}))))\n"
            f"sys.argv = ['dancekit', 'synth', {str(song)!r}, '--pack', 'starter', '--out', {str(tmp_path)!r}, "
            f"'--json', *{more!r}]\n"
            "from dancekit.cli import run\nrun()\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (tmp_path / "hacienda.glb").exists()
    loaded = set(next(line for line in out.stdout.splitlines() if line.startswith("TOP ")).split()[1:])
    assert {"numpy", "dancekit", "pygltflib"} <= loaded
    assert not loaded & {"librosa", "sklearn", "pyopencl", "trimesh"}, loaded
    if max_uses == 0:
        assert not loaded & {"scipy", "numba"}, loaded


def test_synth_dances_no_segment_more_than_the_use_limit(song, pack, results):
    """The default limits the uses of one library segment (the pack's max_uses, with which
    its balance was chosen); 0 is the plain optimum, which loops fewer segments at a
    lower eq.-3 cost. Every solver gives the same varied path."""
    from dancekit.pack import synthesis_defaults
    from dancekit.solve import VARIETY_SLACK

    varied = results["cpu"]
    v = varied.report["variety"]
    assert pack.manifest["rating"]["max_uses"] == synthesis_defaults(pack.manifest)["max_uses"] == v["max_uses"] == 4
    plain = synthesise(song, pack, solver="cpu", max_uses=0)
    assert plain.report["variety"] == {"max_uses": 0, "distinct_segments": len(np.unique(plain.path))}
    counts = np.bincount(plain.path)
    assert counts.max() > v["use_limit"]  # the plain optimum loops a segment (else this test shows nothing)
    uses = np.bincount(varied.path)  # hacienda's start and end are danced (no idle segments)
    assert v["most_uses"] == uses.max() and np.maximum(uses - v["use_limit"], 0).sum() == v["over"]
    assert v["over"] <= VARIETY_SLACK * len(varied.path)
    assert v["distinct_segments"] > plain.report["variety"]["distinct_segments"]
    from dancekit.feet import standing_limit

    share, most = standing_limit(pack.library, pack.graph.nodes)  # the dance stands no more than that
    assert v["standing_limit"] == round(most, 4) and v["standing"] <= most
    danced = varied.path[~varied.idle]  # the idle start and end do not count
    assert v["standing"] == pytest.approx(share[danced].mean(), abs=1e-4)
    assert plain.cost <= varied.cost
    assert all(r.path.tolist() == varied.path.tolist() for r in results.values())


def test_a_silent_break_in_the_song_is_idle_and_keeps_the_bar(tmp_path):
    """The tracker carries beats through a silent break at the song's tempo; the segments
    inside it are idle (declared in the markers), the music either side is danced, and
    the break's silence does not blur the bar (its chroma read as harmony changes)."""
    from dancekit.starter import demo_song

    x = np.asarray(demo_song(40.0, seed=3).samples, dtype=np.float32)
    gap = x.copy()
    gap[16 * 22050:24 * 22050] = 0.0
    pack = load_pack("starter", host())
    whole = synthesise(_wav(tmp_path / "whole.wav", x), pack)
    broken = synthesise(_wav(tmp_path / "gap.wav", gap), pack)
    assert not whole.idle[1:-1].any()
    mid = (broken.bounds[:, 0] >= 16.0) & (broken.bounds[:, 1] <= 24.0)
    assert mid.sum() >= 12 and broken.idle[mid].all()  # 8 s at ~117 BPM: 15 beats, all idle
    sounding = (broken.bounds[:, 1] < 15.5) | (broken.bounds[:, 0] > 24.5)
    assert not broken.idle[sounding][1:-1].any()
    assert broken.beats_per_bar == whole.beats_per_bar == 4
    assert broken.report["coverage"]["idle_s"] >= 7.0


def _wav(path, x):
    sf.write(path, x, 22050)
    return path


def test_silent_segments_are_silence_not_quiet_music():
    from dancekit.synth import silent_segments

    sr = 22050
    t = np.arange(12 * sr) / sr
    x = (0.5 * np.sin(2 * np.pi * 220 * t)).astype(np.float32)
    x[4 * sr:6 * sr] *= 0.1  # 20 dB down: quiet music, danced
    x[8 * sr:10 * sr] = 1e-6 * np.sin(2 * np.pi * 50 * t[8 * sr:10 * sr])  # a break
    bounds = np.stack([np.arange(0, 11.5, 0.5), np.arange(0.5, 12.0, 0.5)], axis=1)
    got = silent_segments(x, sr, bounds)
    assert got.tolist() == [bool(8.0 <= a and b <= 10.0) for a, b in bounds]


def test_music_too_short_for_a_pulse_says_so(song, small_pack, tmp_path, capsys):
    """A 3 s cut of real music has too few beats for its pulse to show: the error says the
    cut is short, not only that the music has no steady pulse; a 6 s cut dances."""
    x, sr = sf.read(song, dtype="float32")
    for seconds, ok in ((3, False), (6, True)):
        f = tmp_path / f"cut{seconds}.wav"
        sf.write(f, x[20 * sr:(20 + seconds) * sr], sr)
        code = main(["synth", str(f), "--pack", str(small_pack[0]), "--out", str(tmp_path / f"o{seconds}")])
        err = capsys.readouterr().err
        assert (code == 0) == ok, err
        if not ok:
            assert "only 3.0 s long" in err and code == 2


def test_a_song_that_changes_tempo_is_danced_on_both_tempi(tmp_path, capsys):
    """synth follows a change of tempo: markers on the beats of both parts, the change in
    the markers' ``tempo_map`` (valid against the schema) and ``--json``; ``--one-tempo``
    keeps one tempo, with every other step of the second part between its beats."""
    from tests.test_beat import _tempo_change_song

    y, true, join = _tempo_change_song(128, 96)
    wav = _wav(tmp_path / "change.wav", y)
    got = {}
    for flag in ([], ["--one-tempo"]):
        out = tmp_path / ("one" if flag else "follow")
        assert main(["synth", str(wav), "--pack", "starter", "--out", str(out), "--json", *flag]) == 0
        report = json.loads(capsys.readouterr().out)
        markers = json.loads((out / "change.beats.json").read_text())
        validate_markers(markers)
        t = np.asarray(markers["beat_times"]) + markers["audio"]["offset"]
        near = np.min(np.abs(t[:, None] - true[None, :]), axis=1) < 0.07
        got[bool(flag)] = (report, markers, near[t >= join + 1.0].mean())
    report, markers, second = got[False]
    assert [round(x["bpm"]) for x in report["tempo"]["map"]] == [129, 96]
    assert len(markers["tempo_map"]) == 2 and markers["tempo_map"][0]["start"] == 0.0
    assert abs(markers["tempo_map"][1]["start"] + markers["audio"]["offset"] - join) < 2.0
    assert second >= 0.95
    report, markers, second = got[True]
    assert report["tempo"]["map"] is None and "tempo_map" not in markers
    assert second < 0.5
    # inspect names the change
    assert main(["inspect", str(wav)]) == 0
    assert "changes tempo: 129.2 BPM from 0.0 s, 95.7 BPM from" in capsys.readouterr().out
    # trimmed to the first part: one tempo in the clip, so its markers have no map
    out = tmp_path / "trimmed"
    assert main(["synth", str(wav), "--pack", "starter", "--out", str(out), "--end", "30", "--json"]) == 0
    capsys.readouterr()
    assert "tempo_map" not in json.loads((out / "change.beats.json").read_text())
