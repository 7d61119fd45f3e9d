"""Files on disk: atomic writes and checksums; and what keeps their bytes reproducible.

Every file dancekit writes goes through :func:`write_atomic`: a temporary file
in the same folder, flushed, then renamed over the target, so a failed run
never leaves a half-written clip, sidecar or pack file behind.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path

from .errors import ArgumentError


def write_atomic(path, data: bytes | str, mode: int = 0o644) -> Path:
    """Write ``data`` (bytes, or text as UTF-8) to ``path`` atomically; returns the path."""
    path = Path(path)
    if isinstance(data, str):
        data = data.encode("utf-8")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, mode)  # mkstemp makes files private; clips and packs are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def sha256_of(path) -> str:
    """Hex sha256 of a file's bytes, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def build_time() -> str:
    """The pack's ``created`` stamp: ``SOURCE_DATE_EPOCH`` (seconds, as in reproducible builds) or now, UTC.

    Imports nothing heavy, so the CLI checks the variable with it before numpy's
    f2py (imported by scipy) would crash on a malformed value.
    """
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch is None:
        return datetime.now(timezone.utc).isoformat(timespec="seconds")
    try:
        when = datetime.fromtimestamp(int(epoch), timezone.utc)
    except (ValueError, OverflowError, OSError):
        raise ArgumentError(f"SOURCE_DATE_EPOCH must be whole seconds since 1970, got {epoch!r}; "
                            "unset it to stamp the pack with the current time") from None
    return when.isoformat(timespec="seconds")


@contextmanager
def one_blas_thread():
    """Run BLAS on one thread (threadpoolctl), as a context or a decorator.

    A multi-threaded matrix product sums in an order that depends on the
    thread count, so librosa's spectrograms (and the beats, features and the
    dance after them) would change in the last bits with the machine's cores
    or the process's ``OPENBLAS_NUM_THREADS``, which Dask workers set to 1.
    Analysis and synthesis run inside this, so a clip is the same byte for
    byte on a laptop, a build server and a Dask worker. It costs nothing
    measurable: a 3-min synth took 8.99-9.46 s on one BLAS thread against
    9.79-9.81 s on two (this machine).
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield
