"""The errors a user can cause. Each names what was wrong and what to do."""
from __future__ import annotations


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
