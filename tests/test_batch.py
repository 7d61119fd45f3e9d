"""Batch synth: many songs in one call, resumable, with workers, one failure not stopping the rest."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dancekit.batch import clip_files, expand_songs, is_complete, longest_first, plan_batch
from dancekit.errors import ArgumentError


def _song(path, seconds=8.0, seed=0):
    import soundfile as sf

    from dancekit.starter import demo_song

    s = demo_song(seconds, seed=seed)
    sf.write(path, np.asarray(s.samples, dtype=np.float32), 22050)
    return path


@pytest.mark.slow
def test_jobs_batch_dances_its_longest_song_in_this_process(tmp_path, monkeypatch):
    """With --jobs 2 this process dances the longest song (with its pack, while the worker
    starts) and the worker the other; every song reported once, in plan order."""
    import dancekit.batch as B
    from dancekit.pack import load_pack
    from dancekit.plugins import host

    short, long_ = _song(tmp_path / "a.wav", 8.0, seed=1), _song(tmp_path / "b.wav", 16.0, seed=2)  # 11 s, 15 s
    here = []
    real = B.dance_song

    def recorded(song, *args, **kwargs):
        here.append(Path(song).name)
        return real(song, *args, **kwargs)

    monkeypatch.setattr(B, "dance_song", recorded)
    plan = B.plan_batch([short, long_], tmp_path / "out", "glb")
    assert B.batch_order(plan, 2) == [1, 0] and B.batch_order(plan, 1) == [0, 1]
    told = []
    res = B.run_batch(plan, load_pack("starter", host()), "starter", tmp_path / "out", B.SynthSettings(),
                      host().exporter_for("glb"), jobs=2, on_result=told.append)
    assert here == ["b.wav"]  # a.wav went to the worker
    assert [r["stem"] for r in res] == ["a", "b"] and all(r["status"] == "ok" for r in res)
    assert sorted(r["stem"] for r in told) == ["a", "b"]


def test_expand_songs_from_files_folders_and_lists(tmp_path):
    (tmp_path / "album" / "cd2").mkdir(parents=True)
    for p in ("album/b.wav", "album/a.ogg", "album/cd2/c.flac", "album/notes.pdf", "solo.mp3"):
        (tmp_path / p).write_bytes(b"x")
    lst = tmp_path / "songs.txt"
    lst.write_text("# the batch\nsolo.mp3\n\n" + str(tmp_path / "album" / "a.ogg") + "\n")
    got = expand_songs([tmp_path / "album", lst])
    assert [p.relative_to(tmp_path).as_posix() for p in got] == ["album/a.ogg", "album/b.wav", "album/cd2/c.flac",
                                                                 "solo.mp3"]  # a.ogg once
    with pytest.raises(ArgumentError, match="no such song file: .*gone.wav"):
        expand_songs([tmp_path / "solo.mp3", tmp_path / "gone.wav"])
    lst.write_text("missing.wav\n")
    with pytest.raises(ArgumentError, match="listed in"):
        expand_songs([lst])
    (tmp_path / "empty").mkdir()
    with pytest.raises(ArgumentError, match="no songs found"):
        expand_songs([tmp_path / "empty"])


def test_a_folder_of_songs_yields_only_files_the_audio_loader_reads(tmp_path):
    import soundfile as sf

    from dancekit.audio import AUDIO_SUFFIXES, load_audio

    tone = (0.3 * np.sin(2 * np.pi * 440 * np.arange(48000) / 48000)).astype(np.float32)
    formats = {".wav": {}, ".flac": {}, ".ogg": {}, ".opus": {"format": "OGG", "subtype": "OPUS"},
               ".mp3": {"format": "MP3"}, ".aif": {"format": "AIFF"}, ".aiff": {"format": "AIFF"}}
    assert set(AUDIO_SUFFIXES) == set(formats)  # a suffix added must be one load_audio reads (below)
    for suffix, kw in formats.items():
        sf.write(tmp_path / f"tone{suffix}", tone, 48000, **kw)
    (tmp_path / "tone.m4a").write_bytes(b"\x00\x00\x00\x20ftypM4A ")  # libsndfile reads no m4a
    got = expand_songs([tmp_path])
    assert sorted(p.suffix for p in got) == sorted(AUDIO_SUFFIXES)
    for p in got:
        assert abs(load_audio(p).duration - 1.0) < 0.1, p


def test_workers_take_the_longest_songs_first(tmp_path):
    lengths = {"a": 12.0, "b": 20.0, "c": 10.0, "d": 16.0}  # demo songs round to whole bars
    plan = [{"song": _song(tmp_path / f"{k}.wav", seconds=v), "stem": k} for k, v in lengths.items()]
    broken = tmp_path / "e.wav"
    broken.write_text("not audio")
    plan.append({"song": broken, "stem": "e"})
    order = longest_first(plan, list(range(len(plan))))
    assert [plan[i]["stem"] for i in order] == ["b", "d", "a", "c", "e"]  # unreadable: last, not refused
    assert longest_first(plan, [2, 0]) == [0, 2]  # a subset, reordered


def test_plan_skips_complete_sets_and_refuses_stem_clashes(tmp_path):
    a, b = tmp_path / "x" / "song.wav", tmp_path / "y" / "song.ogg"
    for p in (a, b):
        p.parent.mkdir()
        p.write_bytes(b"x")
    with pytest.raises(ArgumentError, match="both be written as song"):
        plan_batch([a, b], tmp_path / "out", "glb")
    out = tmp_path / "out"
    out.mkdir()
    files = clip_files(out, "song", "glb")
    assert [f.name for f in files] == ["song.glb", "song.npz", "song.beats.json", "song.choreography.json"]
    for f in files[:-1]:
        f.write_bytes(f.name.encode())
    assert not is_complete(out, "song", "glb") and not plan_batch([a], out, "glb")[0]["skip"]
    import hashlib

    table = {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in files[:-1]}
    files[-1].write_text(json.dumps({"files": table}))  # the choreography's manifest of the set
    assert plan_batch([a], out, "glb")[0]["skip"] and not plan_batch([a], out, "glb", force=True)[0]["skip"]
    assert not plan_batch([a], out, "bvh")[0]["skip"]  # another format's set is not this one
    files[0].write_bytes(b"another writer's clip")  # a mix of two sets is not complete
    assert not is_complete(out, "song", "glb")
    files[0].write_bytes(files[0].name.encode())
    del table["song.glb"]  # the manifest of an npz run beside an older run's glb
    files[-1].write_text(json.dumps({"files": table}))
    assert not is_complete(out, "song", "glb") and is_complete(out, "song", "npz")
    c = tmp_path / "z" / "Song.wav"
    c.parent.mkdir()
    c.write_bytes(b"x")
    with pytest.raises(ArgumentError, match="differ only in case"):
        plan_batch([a, c], out, "glb")


def test_plan_and_publish_in_the_folder_layout(tmp_path):
    """A set published by bytes (as a Dask batch does) into OUT/<stem>/ counts as complete
    there, not in the flat place, and is skipped on the next run."""
    import hashlib

    from dancekit.clip import ClipLock, publish_files

    song = tmp_path / "song.wav"
    song.write_bytes(b"x")
    out = tmp_path / "out"
    names = [f.name for f in clip_files(out, "song", "glb", "folder")]
    assert [f.parent for f in clip_files(out, "song", "glb", "folder")] == [out / "song"] * 4
    files = {n: n.encode() for n in names[:-1]}
    files[names[-1]] = json.dumps({"files": {n: hashlib.sha256(b).hexdigest() for n, b in files.items()}}).encode()
    with ClipLock(out, "song") as lock:
        publish_files(out, "song", files, lock, layout="folder")
    assert (out / "song").is_symlink() and is_complete(out, "song", "glb", "folder")
    assert not is_complete(out, "song", "glb")
    assert plan_batch([song], out, "glb", layout="folder")[0]["skip"]
    assert not plan_batch([song], out, "glb")[0]["skip"]


def _cli(*args, cwd, env=None):
    import os

    code = "import sys; from dancekit.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=600, env=None if env is None else {**os.environ, **env})


@pytest.mark.slow
def test_batch_synth_resumes_reports_failures_and_workers_agree(tmp_path):
    import soundfile as sf

    songs = tmp_path / "songs"
    songs.mkdir()
    _song(songs / "one.wav", 8.0, seed=1)
    _song(songs / "two.wav", 10.0, seed=2)
    sf.write(songs / "hush.wav", np.zeros(22050 * 6, dtype=np.float32), 22050)  # silent: fails
    r = _cli("synth", songs, "--pack", "starter", "--out", "out", "--json", cwd=tmp_path)
    assert r.returncode == 1, r.stderr  # a song failed; the others were danced
    lines = [json.loads(ln) for ln in r.stdout.splitlines()]
    by = {d["stem"]: d for d in lines[:-1]}
    summary = lines[-1]["summary"]
    assert by["hush"]["status"] == "failed" and "silent" in by["hush"]["error"]
    assert by["one"]["status"] == by["two"]["status"] == "ok"
    assert (summary["ok"], summary["failed"], summary["skipped"]) == (2, 1, 0)
    assert is_complete(tmp_path / "out", "one", "glb") and is_complete(tmp_path / "out", "two", "glb")
    assert not any((tmp_path / "out").glob("hush*")) and not any((tmp_path / "out").glob(".*"))
    first = (tmp_path / "out" / "two.glb").read_bytes()

    # resumable: complete songs are skipped, --force dances them again
    r = _cli("synth", songs / "one.wav", songs / "two.wav", "--pack", "starter", "--out", "out", "--json",
             cwd=tmp_path)
    assert r.returncode == 0 and json.loads(r.stdout.splitlines()[-1])["summary"]["skipped"] == 2

    # two at a time (this process dances the longest song while a worker starts and takes the others):
    # the same clips, byte for byte, and the failing song reported without stopping the rest
    r = _cli("synth", songs, "--pack", "starter", "--out", "out2", "--jobs", "2", "--json", cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    lines = [json.loads(ln) for ln in r.stdout.splitlines()]
    assert {d["stem"]: d["status"] for d in lines[:-1]} == {"one": "ok", "two": "ok", "hush": "failed"}
    assert (lines[-1]["summary"]["ok"], lines[-1]["summary"]["failed"]) == (2, 1)
    assert (tmp_path / "out2" / "two.glb").read_bytes() == first
    for suffix in (".npz", ".beats.json"):
        assert (tmp_path / "out2" / f"one{suffix}").read_bytes() == (tmp_path / "out" / f"one{suffix}").read_bytes()

    # the longest song (this process's) cannot be danced: reported, the worker's song danced
    more = tmp_path / "more"
    more.mkdir()
    sf.write(more / "long_hush.wav", np.zeros(22050 * 14, dtype=np.float32), 22050)
    r = _cli("synth", more / "long_hush.wav", songs / "one.wav", "--pack", "starter", "--out", "out4", "--jobs", "2",
             "--json", cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    by = {d["stem"]: d for d in map(json.loads, r.stdout.splitlines()[:-1])}
    assert by["long_hush"]["status"] == "failed" and "silent" in by["long_hush"]["error"]
    assert (tmp_path / "out4" / "one.glb").read_bytes() == (tmp_path / "out" / "one.glb").read_bytes()

    # one song's options do not apply to a batch; bad --jobs
    r = _cli("synth", songs, "--pack", "starter", "--out", "out3", "--name", "x", cwd=tmp_path)
    assert r.returncode == 2 and "single song" in r.stderr
    r = _cli("synth", songs, "--pack", "starter", "--out", "out3", "--jobs", "0", cwd=tmp_path)
    assert r.returncode == 2 and "--jobs" in r.stderr
    assert not (tmp_path / "out3").exists()


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_clips(tmp_path):
    """The batch on a Dask LocalCluster of 2 worker processes: songs go to the workers as
    bytes, clip sets come back and are published here; byte for byte the sequential clips."""
    import soundfile as sf

    import distributed  # noqa: F401  (a test dependency: a missing one fails, never skips)

    songs = tmp_path / "songs"
    songs.mkdir()
    _song(songs / "one.wav", 8.0, seed=1)
    _song(songs / "two.wav", 10.0, seed=2)
    sf.write(songs / "hush.wav", np.zeros(22050 * 6, dtype=np.float32), 22050)
    seq = _cli("synth", songs / "one.wav", songs / "two.wav", "--pack", "starter", "--out", "seq", "--json",
               cwd=tmp_path)
    assert seq.returncode == 0, seq.stderr
    r = _cli("synth", songs, "--pack", "starter", "--out", "dask", "--scheduler", "local", "--jobs", "2", "--json",
             cwd=tmp_path)
    assert r.returncode == 1, r.stderr  # hush fails on its worker; the others are danced
    lines = [json.loads(ln) for ln in r.stdout.splitlines()]
    summary = lines[-1]["summary"]
    assert (summary["ok"], summary["failed"], summary["scheduler"]) == (2, 1, "local")
    assert "silent" in {d["stem"]: d for d in lines[:-1]}["hush"]["error"]
    for stem in ("one", "two"):
        for suffix in (".glb", ".npz", ".beats.json"):
            assert (tmp_path / "dask" / f"{stem}{suffix}").read_bytes() == \
                (tmp_path / "seq" / f"{stem}{suffix}").read_bytes(), (stem, suffix)
        assert is_complete(tmp_path / "dask", stem, "glb")
    assert not any(p.name.startswith(".") for p in (tmp_path / "dask").iterdir())
    # resumable there too: complete sets are skipped without contacting a worker for them
    r = _cli("synth", songs / "one.wav", songs / "two.wav", "--pack", "starter", "--out", "dask",
             "--scheduler", "local", "--json", cwd=tmp_path)
    assert r.returncode == 0 and json.loads(r.stdout.splitlines()[-1])["summary"]["skipped"] == 2
    # the folder layout: the same bytes in dask-f/<stem>/, and the report names them there
    r = _cli("synth", songs / "one.wav", "--pack", "starter", "--out", "dask-f", "--scheduler", "local", "--jobs",
             "2", "--layout", "folder", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert tmp_path / json.loads(r.stdout.splitlines()[0])["clip"] == tmp_path / "dask-f" / "one" / "one.glb"
    assert (tmp_path / "dask-f" / "one").is_symlink()
    assert (tmp_path / "dask-f" / "one" / "one.glb").read_bytes() == (tmp_path / "seq" / "one.glb").read_bytes()


def test_recovery_matches_only_its_own_stem(tmp_path):
    """Stems are not glob patterns: 'Title [Remix]' finds its own temporaries, '[ab]' not 'a's."""
    from dancekit.clip import PUBLISH_MARK, recover_clips

    own = tmp_path / ".Title [Remix].tmp-1"
    own.mkdir()
    (own / PUBLISH_MARK).write_bytes(b"")
    (own / "Title [Remix].glb").write_bytes(b"new")
    other = tmp_path / ".a.tmp-2"
    other.mkdir()
    (other / "a.glb").write_bytes(b"someone else's")
    assert recover_clips(tmp_path, "[ab]") == []
    assert other.is_dir()
    assert recover_clips(tmp_path, "Title [Remix]") == ["finished publishing .Title [Remix].tmp-1"]
    assert (tmp_path / "Title [Remix].glb").read_bytes() == b"new" and not own.exists()
    # a clip whose name starts with another's: 'a' leaves 'a.v-b' (folder layout) alone
    import os

    theirs = tmp_path / ".a.v-b.v-abc123"
    theirs.mkdir()
    os.symlink(theirs.name, tmp_path / "a.v-b")
    (tmp_path / ".a.v-b.link-1-ff").symlink_to(theirs.name)  # a writer of a.v-b mid-swap
    # clip 'a.link-x''s link mid-swap: '.a.link-*' matches its name, only the writer's own form does not
    (tmp_path / ".a.link-x.link-2-ee").symlink_to(theirs.name)
    stale = tmp_path / ".a.v-old1"
    stale.mkdir()
    assert recover_clips(tmp_path, "a") == ["removed unfinished .a.tmp-2", "removed unused version .a.v-old1"]
    assert theirs.is_dir() and (tmp_path / ".a.v-b.link-1-ff").is_symlink() and not stale.exists()
    assert (tmp_path / ".a.link-x.link-2-ee").is_symlink()


def test_build_pack_analysis_on_dask_gives_the_same_pack(tmp_path):
    """build-pack --scheduler local: the takes' analysis runs on 2 Dask worker processes
    (takes sent as their files, no cache); the pack is the sequential build's, file for file."""
    import distributed  # noqa: F401  (a test dependency: a missing one fails, never skips)

    from tests.datapaths import data_dir

    root = data_dir("tang2018")
    takes = [root / n for n in ("DANCE_W_10", "DANCE_W_23", "DANCE_W_1")]
    env = {"SOURCE_DATE_EPOCH": "1700000000"}
    seq = _cli("build-pack", *takes, "--genre", "waltz", "--out", "seq", "--name", "w", "--no-cache", "--json",
               cwd=tmp_path, env=env)
    assert seq.returncode == 0, seq.stderr
    r = _cli("build-pack", *takes, "--genre", "waltz", "--out", "dask", "--name", "w", "--scheduler", "local",
             "--jobs", "2", "--json", cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    a, b = json.loads((tmp_path / "seq" / "pack.json").read_text()), json.loads((tmp_path / "dask" / "pack.json").read_text())
    assert a["digest"] == b["digest"]
    for name in a["files"]:
        assert (tmp_path / "seq" / name).read_bytes() == (tmp_path / "dask" / name).read_bytes(), name


def test_synth_exporter_option_beats_the_no_mesh_flag(tmp_path):
    """As for export (test_errors): ``--exporter-option mesh=true`` wins over ``--no-mesh``, one song
    and a batch alike (both write through ``dance_song``)."""
    import pygltflib

    from dancekit.cli import main

    song = _song(tmp_path / "s.wav")
    for args, glb in (([str(song)], tmp_path / "one" / "s.glb"), ([str(tmp_path)], tmp_path / "many" / "s.glb")):
        out = glb.parent
        assert main(["synth", *args, "--pack", "starter", "--out", str(out), "--no-mesh"]) == 0
        assert len(pygltflib.GLTF2().load(str(glb)).meshes) == 0
        assert main(["synth", *args, "--pack", "starter", "--out", str(out), "--force", "--no-mesh",
                     "--exporter-option", "mesh=true"]) == 0
        assert len(pygltflib.GLTF2().load(str(glb)).meshes) > 0
