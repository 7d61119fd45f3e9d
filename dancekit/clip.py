"""Writing a synthesised clip: the motion, its beat markers and its choreography."""
from __future__ import annotations

import json
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path

import numpy as np

from .storage import write_atomic

#: dancekit's own motion format, written by the core; every other format is an exporter's.
NATIVE_FORMAT = "npz"
#: How a clip set lies in ``--out``:
#:
#: - ``flat`` (the default): ``OUT/<stem>.glb`` beside ``<stem>.npz``, ``<stem>.beats.json`` and
#:   ``<stem>.choreography.json``. The set is published file by file, the choreography
#:   last; its ``files`` table tells a reader whether the files are one writer's set
#:   (:func:`clip_set_complete`), and the next writer finishes a publish cut short.
#: - ``folder``: the same files in ``OUT/<stem>/``, a symbolic link to a hidden version
#:   folder ``OUT/.<stem>.v-*``. A new set is written into a new version folder and
#:   published by renaming a new link over ``OUT/<stem>``: one atomic step, so at every
#:   moment, kill -9 included, a reader that resolves ``OUT/<stem>`` once and reads the set
#:   there finds the previous complete set or the new one (the replaced version is removed
#:   after the swap). POSIX only (:func:`_check_links`).
LAYOUTS = ("flat", "folder")


def clip_dir(out_dir, stem: str, layout: str = "flat") -> Path:
    """The folder a clip set's files are in: ``out_dir`` (``flat``) or ``out_dir/stem`` (``folder``)."""
    return Path(out_dir) if layout == "flat" else Path(out_dir) / stem


def _check_layout(layout: str) -> None:
    from .errors import ArgumentError

    if layout not in LAYOUTS:
        raise ArgumentError(f"--layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")


def check_clip_out(out_dir, stem: str, layout: str = "flat") -> None:
    """Fail before any work if a clip could not be written: ``stem`` must be a plain
    file name and ``out_dir`` a folder this process can create and write in; with the
    ``folder`` layout, ``out_dir/stem`` must be absent or a clip folder link dancekit made.

    Raises
    ------
    ArgumentError
    """
    import os
    import re
    import tempfile

    from .errors import ArgumentError

    _check_layout(layout)
    if not re.fullmatch(r"[^/\\\x00]+", stem) or stem in (".", "..") or stem.startswith("."):
        raise ArgumentError(f"clip name {stem!r} must be a plain file name (no folders, not hidden); "
                            "pass another --name")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ArgumentError(f"{out}: exists and is not a folder; give an output folder")
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ArgumentError(f"{out}: cannot write there (permission denied); give a writable --out folder")
    if out.exists():
        try:
            with tempfile.TemporaryFile(dir=out):
                pass
        except OSError as e:
            raise ArgumentError(f"{out}: cannot write there ({e.strerror}); give a writable --out folder") from None
    if layout == "folder":
        _version_of(out, stem)
        _check_links(out)


@lru_cache(maxsize=64)
def _links_work(probe: str) -> str | None:
    """None when a symbolic link can be made in folder ``probe``, else the OS's reason
    (probed once per folder and process: a batch checks its --out once, not per song)."""
    import os
    import secrets

    test = Path(probe) / f".dancekit-link-probe-{os.getpid()}-{secrets.token_hex(4)}"
    try:
        os.symlink(".", test, target_is_directory=True)
    except OSError as e:
        return e.strerror or str(e)
    finally:
        if os.path.lexists(test):
            os.unlink(test)
    return None


def _check_links(out: Path) -> None:
    """The folder layout needs symbolic links that a rename can replace: refuse it, before
    any work, where they cannot be made (Windows, where a rename cannot replace a folder
    link either; a file system or user without symlinks)."""
    import os

    from .errors import ArgumentError

    fix = "use --layout flat"
    if os.name == "nt":
        raise ArgumentError(f"--layout folder needs POSIX symbolic links, which Windows cannot swap atomically; {fix}")
    probe = out
    while not probe.exists():
        probe = probe.parent
    why = _links_work(str(probe.resolve()))
    if why is not None:
        raise ArgumentError(f"{probe}: cannot make symbolic links there ({why}); {fix}")


def _version_of(out: Path, stem: str) -> str | None:
    """The version folder ``OUT/<stem>`` links to (None when there is no clip folder yet).

    Raises
    ------
    ArgumentError
        ``OUT/<stem>`` is something else (a real folder or file, a link elsewhere)
    """
    import os
    import re

    from .errors import ArgumentError

    link = out / stem
    if not link.is_symlink():
        if os.path.lexists(link):
            raise ArgumentError(f"{link}: exists and is not a clip folder dancekit made (a link to a hidden "
                                f".{stem}.v-* folder); move it away, or give another --name or --layout flat")
        return None
    target = os.readlink(link)
    if not re.fullmatch(re.escape(f".{stem}.v-") + r"[A-Za-z0-9_]+", target):
        raise ArgumentError(f"{link}: links to {target}, not to a clip version folder dancekit made; move it "
                            "away, or give another --name or --layout flat")
    return target


def markers_for(result, fps: float) -> dict:
    from .corpus import PACK_FPS
    from .markers import build_markers

    t0 = float(result.bounds[0, 0])
    keep = (result.beat_times >= t0 - 1e-6) & (result.beat_times <= result.bounds[-1, 1] + 1e-6)
    idx = np.flatnonzero(keep)
    down = np.intersect1d(result.downbeats, idx)
    down = np.searchsorted(idx, down)
    segs = [{"start": s["start_s"] - t0, "end": s["end_s"] - t0, "take": s["take"],
             "take_start": s["take_frames"][0] / PACK_FPS, "take_end": s["take_frames"][1] / PACK_FPS}
            for s in result.segments]
    b = np.asarray(result.bounds, dtype=float)
    idle = np.zeros(len(b), dtype=bool) if result.idle is None else np.asarray(result.idle, dtype=bool)
    spans = []
    for j in range(len(b)):  # runs of dance / idle segments
        kind = "idle" if idle[j] else "dance"
        if spans and spans[-1]["kind"] == kind:
            spans[-1]["end"] = b[j, 1] - t0
        else:
            spans.append({"start": b[j, 0] - t0, "end": b[j, 1] - t0, "kind": kind})
    sections = [{"start": s["start"] - t0, "end": s["end"] - t0, "label": s["label"]} for s in result.sections]
    tempo_map = (result.report.get("tempo") or {}).get("map")
    if tempo_map:  # clip time: the spans that start before the clip start with it
        clip_end = float(result.bounds[-1, 1]) - t0
        starts = [max(0.0, float(x["start_s"]) - t0) for x in tempo_map]
        tempo_map = [{"start": a, "bpm": float(x["bpm"])} for k, (a, x) in enumerate(zip(starts, tempo_map))
                     if a < clip_end and (k + 1 == len(starts) or starts[k + 1] > 0.0)]
        tempo_map = tempo_map if len(tempo_map) > 1 else None  # a clip trimmed to one tempo has none
    return build_markers(result.beat_times[idx] - t0, downbeats=down if len(down) else None,
                         tempo_bpm=result.tempo_bpm, beats_per_bar=result.beats_per_bar,
                         strength=result.strength[idx], segments=segs, audio_path=result.audio_path,
                         audio_offset=t0, fps=fps, spans=spans, sections=sections, tempo_map=tempo_map or None)


def export_motion(motion, out_path: Path, exporter, markers: dict | None, **options) -> Path:
    """Write ``motion`` to ``out_path`` with ``exporter`` (an :class:`~dancekit.plugins.Exporter`),
    or as dancekit's own ``.npz`` when ``exporter`` is None.

    ``options`` (e.g. ``mesh``, ``root_motion``) reach the exporter only where it
    declares them (``exporter.options``).
    """
    if exporter is None:
        import io

        buf = io.BytesIO()
        np.savez(buf, **motion.to_npz_dict())
        write_atomic(out_path, buf.getvalue())
        return out_path
    accepted = set(getattr(exporter, "options", ()))
    return exporter.write(motion, out_path, markers=markers, **{k: v for k, v in options.items() if k in accepted})


#: Inside a clip's temporary folder: present once every file is complete and publishing began.
PUBLISH_MARK = ".publish"


class ClipLock:
    """An exclusive lock on one clip name in one folder (``.<stem>.lock``, ``flock``).

    Held by ``dancekit synth`` from before the work until the clip set is
    published, so a second writer of the same ``--out`` and ``--name`` fails
    at once instead of racing. The lock dies with its process (kill -9
    included, which leaves the empty lock file; the next writer takes it).
    A writer removes the file while still holding the lock, and a taker
    checks that the file it locked is still the one at the path.
    """

    def __init__(self, out_dir, stem: str):
        self.out, self.stem, self.fd = Path(out_dir), stem, None

    def __enter__(self):
        import os

        from .errors import ArgumentError

        try:
            import fcntl
        except ImportError:  # Windows: no flock; an exclusively created file is the lock
            fcntl = None
        busy = (f"{self.out / self.stem}: another dancekit is writing this clip now; wait for it to finish or "
                "give another --name or --out")
        self.created = not self.out.exists()
        self.out.mkdir(parents=True, exist_ok=True)
        self.path = self.out / f".{self.stem}.lock"
        if fcntl is None:
            try:
                self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                raise ArgumentError(busy + f" (or a killed one left {self.path}: remove it)") from None
            return self._recover()
        for _ in range(100):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise ArgumentError(busy) from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self.fd = fd
                break
            os.close(fd)  # the holder removed it as we opened it: take the new one
        else:
            raise ArgumentError(f"{self.path}: could not take the clip lock; remove the file and retry")
        return self._recover()

    def _recover(self):
        try:
            recover_clips(self.out, self.stem)
        except BaseException:
            self.__exit__(None, None, None)  # no lock held without its owner
            raise
        return self

    def __exit__(self, *exc):
        import os

        if self.fd is not None:
            if os.name == "nt":  # an open file cannot be removed there
                os.close(self.fd)
            try:
                os.unlink(self.path)  # while still locked: a waiting taker sees a new file
            except FileNotFoundError:
                pass
            if os.name != "nt":
                os.close(self.fd)  # releases the flock
            self.fd = None
            if self.created:  # a failed first run leaves no empty folder behind
                try:
                    self.out.rmdir()
                except OSError:
                    pass


def recover_clips(out_dir, stem: str) -> list[str]:
    """Finish or discard what an interrupted writer of ``stem`` left (call with the lock held).

    A temporary folder with :data:`PUBLISH_MARK` held a complete new set whose
    publishing was cut short: its remaining files are moved in (roll forward),
    so the folder holds the new complete set. One without it never finished
    writing: it is deleted, and the previous set is untouched. Returns what
    was done, one line per folder.
    """
    import shutil

    from .errors import ArgumentError

    done = []
    out = Path(out_dir)
    for tmp in _own(out, stem, "tmp"):
        if not tmp.is_dir():
            continue
        if (tmp / PUBLISH_MARK).exists():
            _publish(tmp, out, stem)
            done.append(f"finished publishing {tmp.name}")
        else:
            done.append(f"removed unfinished {tmp.name}")
        shutil.rmtree(tmp, ignore_errors=True)
    # the folder layout: versions the link does not point at (unfinished, or replaced), stray links
    for link in _own(out, stem, "link"):
        link.unlink(missing_ok=True)
        done.append(f"removed unused link {link.name}")
    try:
        current = _version_of(out, stem)
    except ArgumentError:  # OUT/<stem> is not ours: leave every version alone
        return done
    for v in _own(out, stem, "v"):
        if v.is_dir() and not v.is_symlink() and v.name != current:
            shutil.rmtree(v, ignore_errors=True)
            done.append(f"removed unused version {v.name}")
    return done


def _own(out: Path, stem: str, kind: str) -> list[Path]:
    """The hidden ``.<stem>.<kind>-*`` entries this clip's writers made (``tmp`` folders,
    ``v`` versions, ``link`` links), not another clip's whose name merely starts the same
    (``.a.v-*`` must not match clip ``a.v-b``'s ``.a.v-b.v-*``)."""
    import glob
    import re

    own = re.compile(re.escape(f".{stem}.{kind}-") + r"[A-Za-z0-9_-]+")
    return sorted(p for p in out.glob(f".{glob.escape(stem)}.{kind}-*") if own.fullmatch(p.name))


def _publish(work: Path, out: Path, stem: str) -> None:
    """Move a complete set in: every file but the choreography, then the choreography (its
    ``files`` table is the set's manifest, so it goes last)."""
    last = f"{stem}.choreography.json"
    for f in sorted(work.iterdir()):
        if f.name not in (PUBLISH_MARK, last):
            f.replace(out / f.name)
    if (work / last).exists():
        (work / last).replace(out / last)


def publish_files(out_dir, stem: str, files: dict, lock: ClipLock, layout: str = "flat") -> None:
    """Publish a clip set made elsewhere (``files``: file name -> bytes, as :func:`write_clip`
    wrote them, the choreography included) the same atomic way (call with ``lock`` held)."""
    from .errors import ArgumentError

    if lock is None or lock.fd is None or lock.stem != stem:
        raise ArgumentError(f"publishing {stem} needs its ClipLock held")
    bad = [n for n in files if Path(n).name != n or not n.startswith(stem + ".") or n == PUBLISH_MARK]
    if bad or f"{stem}.choreography.json" not in files:
        raise ArgumentError(f"not a clip set of {stem}: {', '.join(bad) or 'no choreography'}")
    with _stage(out_dir, stem, layout) as work:
        for name, data in files.items():
            write_atomic(work / name, data)


def _stage(out_dir, stem: str, layout: str):
    """The staging of one clip set in ``layout`` (:data:`LAYOUTS`)."""
    _check_layout(layout)
    return _staged(out_dir, stem) if layout == "flat" else _staged_version(out_dir, stem)


@contextmanager
def _staged(out_dir, stem: str):
    """A temporary folder beside the clips to write a complete set into; on leaving, the set
    is marked (the mark fsynced) and published (:func:`_publish`). A failure before the mark
    removes the folder and leaves the previous set untouched; one after it leaves the folder
    for the next writer to roll forward (:func:`recover_clips`)."""
    import shutil
    import tempfile

    out = Path(out_dir)
    work = Path(tempfile.mkdtemp(prefix=f".{stem}.tmp-", dir=out))
    published = False
    try:
        yield work
        write_atomic(work / PUBLISH_MARK, b"")
        _sync_dir(work)  # the mark is on disk before the first file moves
        _publish(work, out, stem)
        published = True
    finally:
        if published or not (work / PUBLISH_MARK).exists():
            shutil.rmtree(work, ignore_errors=True)


@contextmanager
def _staged_version(out_dir, stem: str):
    """A new version folder ``OUT/.<stem>.v-*`` to write a complete set into; on leaving, it
    is fsynced and ``OUT/<stem>`` is made to link to it by renaming a new link over the old
    one (atomic: a reader follows the old link or the new), then the old version is
    removed. A failure (or a kill) before the rename leaves the previous set as it was;
    what a kill leaves unused is removed by the next writer (:func:`recover_clips`)."""
    import os
    import secrets
    import shutil
    import tempfile

    from .errors import ArgumentError

    out = Path(out_dir)
    previous = _version_of(out, stem)
    work = Path(tempfile.mkdtemp(prefix=f".{stem}.v-", dir=out))
    swapped = False
    try:
        yield work
        os.chmod(work, 0o755)  # mkdtemp makes it private; clips are meant to be shared
        _sync_dir(work)
        link = out / f".{stem}.link-{os.getpid()}-{secrets.token_hex(4)}"
        try:
            os.symlink(work.name, link, target_is_directory=True)
        except OSError as e:
            raise ArgumentError(f"{out}: cannot make the clip folder link ({e.strerror}); this file system or "
                                "user may not make symbolic links: use --layout flat") from None
        try:
            os.replace(link, out / stem)
        except BaseException:
            link.unlink(missing_ok=True)
            raise
        swapped = True
        _sync_dir(out)
    finally:
        if not swapped:
            shutil.rmtree(work, ignore_errors=True)
    if previous is not None and previous != work.name:
        shutil.rmtree(out / previous, ignore_errors=True)


def _sync_dir(path: Path) -> None:
    """fsync a folder, so the names in it are on disk (POSIX; Windows cannot open folders)."""
    import os

    if os.name == "nt":
        return
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def clip_set_complete(out_dir, stem: str, required=(), layout: str = "flat") -> bool:
    """True when ``<stem>.choreography.json`` exists and every file its ``files`` table lists
    is there with that sha256: the set one writer published, not a mix of two. ``required``
    file names must be in the table too (a set of another format does not count)."""
    from .storage import sha256_of

    out = clip_dir(out_dir, stem, layout)
    if layout != "flat":  # follow the link once: the whole check reads one version
        out = out.resolve()
    try:
        files = json.loads((out / f"{stem}.choreography.json").read_text())["files"]
        return (bool(files) and all(n in files for n in required)
                and all((out / n).is_file() and sha256_of(out / n) == h for n, h in files.items()))
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return False


def write_clip(result, out_dir, stem: str, fmt: str = "glb", fps: float = 30.0, mesh: bool = True,
               exporter=None, lock: ClipLock | None = None, layout: str = "flat",
               exporter_options: dict | None = None) -> dict:
    """Write ``<stem>.<fmt>``, ``<stem>.npz``, ``<stem>.beats.json`` and ``<stem>.choreography.json``.

    ``exporter`` writes ``fmt`` (one of its ``extensions``); the caller picks
    it (``PluginHost.exporter_for``). ``fmt`` ``npz`` needs none.

    The set is written into a temporary folder beside them; when every file
    is complete a publish mark is written there and the files are moved in,
    the choreography last (it lists the others' sha256:
    :func:`clip_set_complete`). A failure before the mark leaves the previous
    set untouched; a kill during the moves is finished by the next writer
    (:func:`recover_clips`). With ``layout`` ``folder`` the set goes into
    ``out_dir/stem/``, published in one atomic step (:data:`LAYOUTS`). ``lock`` is
    the caller's :class:`ClipLock` on ``stem``; without one, one is taken for the
    write. ``exporter_options`` are further keyword options the exporter declares
    (``Exporter.options``). Returns the paths.
    """
    from .errors import ArgumentError
    from .storage import sha256_of

    fmt = str(fmt).lstrip(".").lower()
    if fmt != NATIVE_FORMAT:
        if exporter is None:
            raise ArgumentError(f"writing a .{fmt} clip needs its exporter (dancekit.plugins.PluginHost.exporter_for)")
        if f".{fmt}" not in exporter.extensions:
            raise ArgumentError(f"exporter {exporter.name!r} writes {', '.join(exporter.extensions)}, not .{fmt}")
    out = Path(out_dir)
    if lock is None:
        with ClipLock(out, stem) as held:
            return write_clip(result, out, stem, fmt, fps=fps, mesh=mesh, exporter=exporter, lock=held,
                              layout=layout, exporter_options=exporter_options)
    markers = markers_for(result, fps)
    with _stage(out, stem, layout) as work:
        if fmt != NATIVE_FORMAT:
            export_motion(result.motion, work / f"{stem}.{fmt}", exporter, markers,
                          **{"mesh": mesh, **(exporter_options or {})})
        export_motion(result.motion, work / f"{stem}.{NATIVE_FORMAT}", None, None)
        write_atomic(work / f"{stem}.beats.json", (json.dumps(markers, indent=1) + "\n").encode())
        files = {f.name: sha256_of(f) for f in sorted(work.iterdir())}
        choreo = {"objective": result.cost, "tempo_bpm": result.tempo_bpm, "timings_s": result.timings,
                  "report": result.report, "segments": result.segments, "files": files}
        write_atomic(work / f"{stem}.choreography.json", (json.dumps(choreo, indent=1) + "\n").encode())
    where = clip_dir(out, stem, layout)
    return {"clip": str(where / f"{stem}.{fmt}"), "beats": str(where / f"{stem}.beats.json"),
            "choreography": str(where / f"{stem}.choreography.json")}
