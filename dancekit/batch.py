"""Dancing many songs in one call: ``dancekit synth SONG... --out OUT``.

One process loads the pack once and dances every song; with ``jobs > 1`` it
dances the longest song itself while ``jobs - 1`` local worker processes
each load the pack once, and all of them take songs from one queue. Each song's clip set (:func:`clip_files`) is written
atomically by :func:`dancekit.clip.write_clip`, so a song whose set is
complete was danced to the end: a rerun skips it (resumable) unless
``force``. A song that fails is reported and the others go on.

Data flow: song paths -> :func:`expand_songs` -> :func:`plan_batch` (stems,
what to skip) -> :func:`run_batch` (one :func:`dance_song` per song) ->
per-song results.
"""
from __future__ import annotations

import threading
import time
from contextlib import contextmanager, nullcontext
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .audio import AUDIO_SUFFIXES
from .errors import ArgumentError, DancekitError
from .defaults import DEFAULT_GAP, DEFAULT_SOLVER

#: A song list: one path per line (relative to the list's folder), ``#`` comments.
LIST_SUFFIXES = (".txt", ".list", ".m3u")


@dataclass(frozen=True)
class SynthSettings:
    """What every song of a batch is danced and written with (see :func:`dancekit.synth.synthesise`)."""

    fmt: str = "glb"
    solver: str = DEFAULT_SOLVER
    fps: float = 30.0
    lam: float | None = None
    g: float = DEFAULT_GAP
    score_backend: str = "numpy"
    graph: str = "auto"
    blend_seconds: float = 0.5
    start_s: float | None = None
    end_s: float | None = None
    foot_lock: bool = True
    phrase_seams: float | None = None
    max_uses: int | None = None
    one_tempo: bool = False
    mesh: bool = True
    pins: tuple = field(default_factory=tuple)
    layout: str = "flat"
    exporter_options: dict = field(default_factory=dict)


def expand_songs(paths) -> list[Path]:
    """Song files from files, folders (their audio files, recursively, in name order) and
    list files (one path per line); duplicates dropped, order kept.

    Raises
    ------
    ArgumentError
        a path that does not exist, a list naming a missing file, or no song at all
    """
    out, seen, missing = [], set(), []

    def add(p: Path):
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            out.append(p)

    for p in map(Path, paths):
        if p.is_dir():
            for f in sorted(q for q in p.rglob("*") if q.is_file() and q.suffix.lower() in AUDIO_SUFFIXES):
                add(f)
        elif p.is_file() and p.suffix.lower() in LIST_SUFFIXES:
            for line in p.read_text(errors="replace").splitlines():
                line = line.strip()
                if not line or line.startswith("#"):
                    continue
                f = Path(line) if Path(line).is_absolute() else p.parent / line
                (add(f) if f.is_file() else missing.append(f"{f} (listed in {p})"))
        elif p.is_file():
            add(p)
        else:
            missing.append(str(p))
    if missing:
        raise ArgumentError("no such song file: " + ", ".join(missing[:5])
                            + (f" and {len(missing) - 5} more" if len(missing) > 5 else "") + "; check the paths")
    if not out:
        raise ArgumentError("no songs found (folders are searched for " + ", ".join(AUDIO_SUFFIXES)
                            + " files); give music files, folders of them or a list file")
    return out


def clip_files(out_dir, stem: str, fmt: str, layout: str = "flat") -> list[Path]:
    """The files :func:`dancekit.clip.write_clip` writes for one song (:data:`dancekit.clip.LAYOUTS`)."""
    from .clip import NATIVE_FORMAT, clip_dir

    out = clip_dir(out_dir, stem, layout)
    names = [f"{stem}.{fmt}"] + ([f"{stem}.{NATIVE_FORMAT}"] if fmt != NATIVE_FORMAT else [])
    return [out / n for n in names + [f"{stem}.beats.json", f"{stem}.choreography.json"]]


def is_complete(out_dir, stem: str, fmt: str, layout: str = "flat") -> bool:
    """True when the song's clip set in ``fmt`` was published whole by one writer
    (:func:`dancekit.clip.clip_set_complete`: the choreography's file table matches)."""
    from .clip import clip_set_complete

    # the set in this format: each of its files is in the manifest (not left by an older run)
    return clip_set_complete(out_dir, stem, required=[f.name for f in clip_files(out_dir, stem, fmt, layout)[:-1]],
                             layout=layout)


def plan_batch(songs: list[Path], out_dir, fmt: str, force: bool = False, layout: str = "flat") -> list[dict]:
    """One entry per song: ``song``, ``stem`` and ``skip`` (its clip set is complete and not ``force``).

    Raises
    ------
    ArgumentError
        two songs with the same file stem (their clips would overwrite each other)
    """
    from .clip import check_clip_out

    by_stem: dict[str, Path] = {}
    folded: dict[str, str] = {}
    plan = []
    for s in songs:
        stem = s.stem
        if stem in by_stem:
            raise ArgumentError(f"{by_stem[stem]} and {s} would both be written as {stem}.*; "
                                "rename one or dance them into different --out folders")
        by_stem[stem] = s
        if stem.casefold() in folded and folded[stem.casefold()] != stem:  # the same files on macOS / Windows
            raise ArgumentError(f"{by_stem[folded[stem.casefold()]]} and {s} differ only in case ({stem}); on a "
                                "case-insensitive file system their clips would overwrite each other: rename one")
        folded[stem.casefold()] = stem
        check_clip_out(out_dir, stem, layout)
        plan.append({"song": s, "stem": stem, "skip": (not force) and is_complete(out_dir, stem, fmt, layout)})
    return plan


def dance_song(song: Path, pack, out_dir, stem: str, settings: SynthSettings, exporter, progress=None,
               lock=None, audio=None) -> dict:
    """Dance one song with a loaded pack and write its clip set; returns the synth report.

    ``lock``: the clip's :class:`dancekit.clip.ClipLock` when the caller already holds
    it (else it is taken here, from before the work until the set is published).
    ``audio``: the song's audio when the caller decoded it or is decoding it already
    (:func:`dancekit.audio.as_audio`)."""
    from .clip import ClipLock, write_clip
    from .synth import synthesise

    t0 = time.perf_counter()
    with (nullcontext(lock) if lock is not None else ClipLock(out_dir, stem)) as held:
        result = synthesise(song if audio is None else audio, pack, solver=settings.solver, fps=settings.fps,
                            lam=settings.lam, pins=list(settings.pins), g=settings.g, score_backend=settings.score_backend,
                            graph=settings.graph, blend_seconds=settings.blend_seconds, progress=progress,
                            start_s=settings.start_s, end_s=settings.end_s, foot_lock=settings.foot_lock,
                            phrase_seams=settings.phrase_seams, max_uses=settings.max_uses,
                            one_tempo=settings.one_tempo)
        t1 = time.perf_counter()
        report = write_clip(result, out_dir, stem, settings.fmt, fps=settings.fps, mesh=settings.mesh,
                            exporter=exporter, lock=held, layout=settings.layout,
                            exporter_options=settings.exporter_options)
    report.update({"objective": result.cost, "solver": settings.solver, "pack": pack.name,
                   "tempo_bpm": result.tempo_bpm, "duration_s": round(result.motion.duration, 3),
                   "segments_used": len(result.segments),
                   "timings_s": dict(result.timings, write_s=round(time.perf_counter() - t1, 4),
                                     song_s=round(time.perf_counter() - t0, 4)),
                   **result.report})
    return report


def _outcome(entry: dict, fn) -> dict:
    t0 = time.perf_counter()
    base = {"song": str(entry["song"]), "stem": entry["stem"]}
    try:
        report = fn()
    except DancekitError as e:
        return {**base, "status": "failed", "error": " ".join(str(e).split()),
                "seconds": round(time.perf_counter() - t0, 3)}
    except Exception as e:  # an unforeseen fault in one song must not stop the batch
        return {**base, "status": "failed", "error": f"{type(e).__name__}: {e} (unexpected; please report it)",
                "seconds": round(time.perf_counter() - t0, 3)}
    return {**base, "status": "ok", "clip": report["clip"], "duration_s": report["duration_s"],
            "tempo_bpm": round(float(report["tempo_bpm"]), 2), "seconds": round(time.perf_counter() - t0, 3)}


# -- worker processes -----------------------------------------------------------------
_WORKER: dict = {}


def _init_worker(pack_ref: str, fmt: str, settings: dict):
    from .clip import NATIVE_FORMAT
    from .pack import load_pack
    from .plugins import host  # a worker is an edge: it resolves its providers once

    plugins = host()
    _WORKER["pack"] = load_pack(pack_ref, plugins)
    _WORKER["exporter"] = None if fmt == NATIVE_FORMAT else plugins.exporter_for(fmt)
    _WORKER["settings"] = SynthSettings(**settings)


def _worker_song(entry: dict, out_dir: str) -> dict:
    w = _WORKER
    return _outcome(entry, lambda: dance_song(Path(entry["song"]), w["pack"], out_dir, entry["stem"],
                                              w["settings"], w["exporter"]))


def _skipped(plan: list[dict], out_dir, fmt: str, tell, layout: str = "flat") -> tuple[dict, list[int]]:
    """The results of the songs ``plan`` skips (reported through ``tell``) and the indices to dance."""
    results, todo = {}, []
    for i, e in enumerate(plan):
        if e["skip"]:
            results[i] = {"song": str(e["song"]), "stem": e["stem"], "status": "skipped",
                          "clip": str(clip_files(out_dir, e["stem"], fmt, layout)[0]), "seconds": 0.0}
            tell(results[i])
        else:
            todo.append(i)
    return results, todo


def song_seconds(song) -> float:
    """A song's length (seconds) from its file header, 0.0 when it cannot be read (the song
    then fails in its own turn, with its own error)."""
    import soundfile as sf

    try:
        return float(sf.info(str(song)).duration)
    except Exception:  # unreadable or not audio: reported when the song is danced
        return 0.0


def longest_first(plan: list[dict], todo: list[int]) -> list[int]:
    """``todo`` (indices into ``plan``) with the longest songs first, for several workers:
    one long song started last would run alone at the end (the shared songs: subcities is
    462 of their 838 s)."""
    return sorted(todo, key=lambda i: -song_seconds(plan[i]["song"]))


def batch_order(plan: list[dict], jobs: int) -> list[int]:
    """The indices into ``plan`` of the songs :func:`run_batch` dances, in the order it
    starts them: those not skipped, in plan order, or with several jobs the longest first
    (:func:`longest_first`; the first is the one this process dances)."""
    todo = [i for i, e in enumerate(plan) if not e["skip"]]
    return longest_first(plan, todo) if jobs > 1 and len(todo) > 1 else todo


def run_batch(plan: list[dict], pack, pack_ref: str, out_dir, settings: SynthSettings, exporter,
              jobs: int = 1, on_result=None, order=None, ahead=None) -> list[dict]:
    """Dance every song of ``plan`` (:func:`plan_batch`) not marked ``skip``.

    Parameters
    ----------
    pack : the loaded pack (this process dances with it)
    pack_ref : its name or folder (each worker loads it once when ``jobs > 1``)
    exporter : the exporter of ``settings.fmt`` (None for npz)
    jobs : songs danced at once (1: in this process, the next song decoding on a thread
        while one dances; N: this process and ``N - 1`` worker processes, the longest
        songs first (:func:`longest_first`): this process dances the longest, with the
        pack it has loaded while the workers start, then takes songs from the same queue)
    on_result : callable ``(result: dict)`` called as each song ends, in finishing order
        (from one thread at a time)
    order : :func:`batch_order` of ``plan`` and ``jobs``, when the caller has it (it reads
        every song's length from its file)
    ahead : the :func:`dancekit.audio.prefetch_audio` of ``order[0]``, when the caller
        started it (used only if it is that song)

    Returns
    -------
    list of dict, one per song in ``plan`` order: ``song``, ``stem``,
    ``status`` (ok, skipped, failed), ``seconds``, and ``clip`` or ``error``
    """
    from .audio import prefetch_audio

    if jobs < 1:
        raise ArgumentError(f"--jobs must be at least 1, got {jobs}")
    tell = on_result or (lambda r: None)
    results, todo = _skipped(plan, out_dir, settings.fmt, tell, settings.layout)
    if not todo:
        return [results[i] for i in range(len(plan))]
    order = batch_order(plan, jobs) if order is None else list(order)
    jobs = min(jobs, len(todo))
    if ahead is None or Path(ahead.path) != Path(plan[order[0]]["song"]).resolve():
        ahead = prefetch_audio(plan[order[0]]["song"])

    def here(i, audio):
        e = plan[i]
        return _outcome(e, lambda: dance_song(Path(e["song"]), pack, out_dir, e["stem"], settings, exporter,
                                              audio=audio))

    if jobs == 1:
        # the next song decodes on a thread while this one dances (libsndfile releases the GIL)
        for k, i in enumerate(order):
            audio = ahead
            ahead = prefetch_audio(plan[order[k + 1]]["song"]) if k + 1 < len(order) else None
            results[i] = here(i, audio)
            tell(results[i])
        return [results[i] for i in range(len(plan))]

    import multiprocessing as mp
    from collections import deque
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    queue = deque(order[1:])
    taking, telling = threading.Lock(), threading.Lock()
    stopped = threading.Event()  # the batch was interrupted: nothing more is reported

    def take():
        with taking:
            return queue.popleft() if queue else None

    def give_back(i):
        with taking:
            queue.appendleft(i)

    def done(i, r):
        with telling:
            if stopped.is_set():
                return
            results[i] = r
            tell(r)

    def failed(i, e):
        return {"song": str(plan[i]["song"]), "stem": plan[i]["stem"], "status": "failed",
                "error": f"worker process failed: {type(e).__name__}: {e}", "seconds": 0.0}

    # spawn: numba's and BLAS's threads do not survive a fork
    pool = ProcessPoolExecutor(max_workers=jobs - 1, mp_context=mp.get_context("spawn"),
                               initializer=_init_worker, initargs=(str(pack_ref), settings.fmt, asdict(settings)))

    fault: list = []

    def feed():
        """Keep every worker on a song from the queue until it is empty (a thread of its own;
        what goes wrong in it is raised again in this thread, after the songs here)."""
        try:
            _feed()
        except BaseException as e:
            fault.append(e)

    def _feed():
        running, broken = {}, []

        def submit():
            i = None if broken or stopped.is_set() else take()
            if i is not None:
                try:
                    running[pool.submit(_worker_song, {"song": str(plan[i]["song"]), "stem": plan[i]["stem"]},
                                        str(out_dir))] = i
                except Exception:  # the pool broke (a worker was killed): this process dances the rest
                    broken.append(i)
                    give_back(i)
            return i

        for _ in range(jobs - 1):
            submit()
        while running:
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for f in finished:
                i = running.pop(f)
                try:
                    r = f.result()
                except Exception as e:  # the worker itself died (killed, out of memory)
                    r = failed(i, e)
                done(i, r)
                submit()

    feeder = threading.Thread(target=feed, name="dancekit-batch-feeder", daemon=True)
    feeder.start()
    try:
        # this process: the longest song, with the pack it has, while the workers start; then
        # songs from the same queue
        i, audio = order[0], ahead
        while i is not None:
            done(i, here(i, audio))
            i, audio = take(), None
        feeder.join()
        # a song the feeder gave back after this loop found the queue empty (the pool broke
        # between its take and its submit) is danced here too
        while (i := take()) is not None:
            done(i, here(i, None))
        if fault:
            raise fault[0]
    except BaseException:  # Ctrl-C: drop the queued songs rather than dance them all first
        stopped.set()
        queue.clear()
        pool.shutdown(wait=False, cancel_futures=True)
        feeder.join(timeout=1.0)
        raise
    pool.shutdown()
    return [results[i] for i in range(len(plan))]


# -- on a Dask cluster -------------------------------------------------------------------
_WORKER_SONG = threading.Lock()

def _dask_song(pack, song_name: str, audio: bytes, stem: str, settings: dict) -> dict:
    """On a Dask worker: dance one song sent as bytes; return its clip set as bytes.

    The worker needs no shared file system: the music comes in the task and
    the files go back in the result, and the client publishes them.
    """
    import tempfile

    from .clip import NATIVE_FORMAT
    from .plugins import host

    cfg = SynthSettings(**dict(settings, layout="flat"))  # the client publishes in its own layout
    # One song at a time per worker process: BLAS is limited to one thread process-wide while
    # a song is danced (storage.one_blas_thread), so songs overlapping on a multi-thread
    # worker would turn it back on for each other and change the clips' last bits.
    with _WORKER_SONG, tempfile.TemporaryDirectory(prefix="dancekit-worker-") as tmp:
        song = Path(tmp) / Path(song_name).name
        song.write_bytes(audio)
        out = Path(tmp) / "out"
        exporter = None if cfg.fmt == NATIVE_FORMAT else host().exporter_for(cfg.fmt)
        res = _outcome({"song": song_name, "stem": stem},
                       lambda: dance_song(song, pack, out, stem, cfg, exporter))
        if res["status"] == "ok":
            res["files"] = {f.name: f.read_bytes() for f in sorted(out.iterdir()) if not f.name.startswith(".")}
    return res


@contextmanager
def dask_session(scheduler: str, jobs: int | None = None):
    """A ``distributed.Client`` for one command, closed (with the LocalCluster it started) on
    leaving: ``local`` starts ``max(jobs, 2)`` one-thread worker processes, anything else is
    a scheduler address (``tcp://HOST:PORT``)."""
    client = dask_client(scheduler, workers=max(jobs or 0, 2))  # the worker count matters for 'local' only
    cluster = client.cluster if scheduler == "local" else None
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def dask_client(scheduler: str, workers: int = 2):
    """A ``distributed.Client``: ``local`` starts a LocalCluster of ``workers`` one-thread
    processes; anything else is a scheduler address (``tcp://HOST:PORT``)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ArgumentError("--scheduler needs Dask: pip install 'dancekit[dask]'") from None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        return Client(cluster)
    try:
        return Client(scheduler, timeout="20s")
    except OSError as e:
        raise ArgumentError(f"cannot reach the Dask scheduler at {scheduler} ({e}); start it, or check "
                            "--scheduler / DASK_SCHEDULER_ADDRESS") from None


def run_batch_dask(plan: list[dict], pack, out_dir, settings: SynthSettings, client, on_result=None,
                   in_flight: int | None = None) -> list[dict]:
    """:func:`run_batch` on a Dask cluster: the pack is sent to every worker once
    (``scatter(broadcast=True)``), each song goes as bytes to a worker, and each
    finished clip set comes back as bytes and is published here under its lock.
    At most ``in_flight`` songs (default two per worker thread) are out at once,
    so a long batch never holds all its music in memory.
    """
    from distributed import as_completed

    from .clip import ClipLock, clip_dir, publish_files

    tell = on_result or (lambda r: None)
    results, todo = _skipped(plan, out_dir, settings.fmt, tell, settings.layout)
    if not todo:
        return [results[i] for i in range(len(plan))]
    threads = sum(client.nthreads().values()) or 1
    limit = in_flight or 2 * threads
    pack_f = client.scatter(pack, broadcast=True)
    cfg = asdict(settings)
    queue = longest_first(plan, todo)
    futures = {}

    def submit():
        """The next readable song's future (an unreadable one is reported and skipped), or None."""
        while queue:
            i = queue.pop(0)
            e = plan[i]
            try:
                audio = Path(e["song"]).read_bytes()
            except OSError as err:
                results[i] = {"song": str(e["song"]), "stem": e["stem"], "status": "failed",
                              "error": f"{e['song']}: cannot read it ({err.strerror or err})", "seconds": 0.0}
                tell(results[i])
                continue
            f = client.submit(_dask_song, pack_f, str(e["song"]), audio, e["stem"], cfg, pure=False)
            futures[f] = i
            return f
        return None

    first = [f for f in (submit() for _ in range(min(limit, len(queue)))) if f is not None]
    running = as_completed(first)
    for fut in running:
        i = futures.pop(fut)
        e = plan[i]
        try:
            res = fut.result()
        except Exception as err:  # the worker died
            res = {"song": str(e["song"]), "stem": e["stem"], "status": "failed",
                   "error": f"Dask worker failed: {type(err).__name__}: {err}", "seconds": 0.0}
        files = res.pop("files", None)
        if res["status"] == "ok":
            try:
                with ClipLock(out_dir, e["stem"]) as lock:
                    publish_files(out_dir, e["stem"], files, lock, layout=settings.layout)
                res["clip"] = str(clip_dir(out_dir, e["stem"], settings.layout) / Path(res["clip"]).name)
            except DancekitError as err:
                res = {**res, "status": "failed", "error": " ".join(str(err).split())}
            except OSError as err:  # disk full, folder gone: this song fails, the batch goes on
                res = {**res, "status": "failed", "error": f"{out_dir}: cannot write {e['stem']} ({err})"}
        results[i] = res
        tell(res)
        nxt = submit()
        if nxt is not None:
            running.add(nxt)
    return [results[i] for i in range(len(plan))]


def summarise(results: list[dict], wall_s: float) -> dict:
    """Counts per status, the songs danced per hour of wall time, and the failures."""
    n = {s: sum(r["status"] == s for r in results) for s in ("ok", "skipped", "failed")}
    return {"songs": len(results), **n, "wall_s": round(wall_s, 3),
            "songs_per_hour": round(3600.0 * n["ok"] / wall_s, 1) if wall_s > 0 and n["ok"] else 0.0,
            "failed_songs": [{"song": r["song"], "error": r["error"]} for r in results if r["status"] == "failed"]}
