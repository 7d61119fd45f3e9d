"""The errors a user can cause. Each names what was wrong and what to do."""
from __future__ import annotations

from contextlib import contextmanager


class DancekitError(Exception):
    """Base of every error dancekit raises for bad input or bad use.

    The CLI prints the message on one line, without a traceback, and exits
    with a non-zero status.
    """

    exit_code = 2


class InputNotFoundError(DancekitError):
    """A path given by the user does not exist."""


class AudioError(DancekitError):
    """Audio that cannot be read or that holds no usable music."""


class MotionFormatError(DancekitError):
    """A motion file (BVH, Tang layout, npz) that is malformed."""


class RigError(DancekitError):
    """A skeleton that cannot be mapped onto the canonical rig."""


class PackError(DancekitError):
    """A genre pack that is missing, unknown, malformed or altered."""


class PackIntegrityError(PackError):
    """A pack file whose checksum or size does not match its manifest."""


class SynthesisError(DancekitError):
    """A synthesis request that cannot be satisfied (pins, lambda, music)."""


class PluginError(DancekitError):
    """A plugin that is unknown or that failed to load."""


class ArgumentError(DancekitError):
    """An absurd or contradictory argument."""


def require_file(path, what: str = "file"):
    """Return ``pathlib.Path(path)`` or raise :class:`InputNotFoundError`."""
    from pathlib import Path

    p = Path(path)
    if not p.exists():
        raise InputNotFoundError(f"{p}: no such {what}; check the path")
    return p


@contextmanager
def keep_interrupts():
    """Re-raise a Ctrl-C (SIGINT) that a library swallowed.

    scikit-learn's MLP catches KeyboardInterrupt inside ``fit``, stops
    training and returns as if it had finished, so a build would go on and
    write a pack the user asked to stop. Inside this context a SIGINT is
    recorded as well as raised; if the code returns normally after one, the
    KeyboardInterrupt is raised again on leaving. Only the main thread
    receives signals; elsewhere this does nothing.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hit = []
    previous = signal.getsignal(signal.SIGINT)
    if previous is signal.SIG_IGN:  # interrupts are ignored here: keep it so
        yield
        return

    def handler(signum, frame):
        hit.append(signum)
        if callable(previous):
            previous(signum, frame)  # Python's default handler raises KeyboardInterrupt
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if hit:
        raise KeyboardInterrupt
