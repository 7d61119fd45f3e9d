"""A Take: one captured performance, its music, and the clock between them."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .audio import Audio
from .motion import Motion


@dataclass(eq=False)
class Take:
    """A motion and (optionally) the music it was danced to.

    The time mapping is ``music_seconds = time_offset + time_scale *
    motion_seconds``; it is the identity until :mod:`dancekit.sync` estimates it.

    Parameters
    ----------
    name : str
    motion : Motion, on the canonical rig
    audio : Audio or None (motion-only capture)
    genre : str or None
    time_offset : float, seconds
    time_scale : float
    report : dict
        Importer findings, e.g. ``reconstruction_error`` for position input.
    """

    name: str
    motion: Motion
    audio: Audio | None = None
    genre: str | None = None
    time_offset: float = 0.0
    time_scale: float = 1.0
    report: dict = field(default_factory=dict)

    def music_time(self, motion_seconds: np.ndarray) -> np.ndarray:
        return self.time_offset + self.time_scale * np.asarray(motion_seconds)

    def motion_time(self, music_seconds: np.ndarray) -> np.ndarray:
        return (np.asarray(music_seconds) - self.time_offset) / self.time_scale


AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".mp3", ".aif", ".aiff")


def find_importer(path, importer: str | None = None):
    """The importer plugin that claims ``path`` (or the one named)."""
    from pathlib import Path

    from .errors import MotionFormatError, require_file
    from .plugins import host

    p = require_file(path, "file or folder")
    if importer:
        return host().get("importer", importer)
    for imp in host().importers():
        if imp.claims(p):
            return imp
    names = ", ".join(sorted(host().providers("importer"))) or "none"
    raise MotionFormatError(f"{Path(p)}: no importer reads this (importers: {names}); "
                            "give a .bvh file or a Tang take folder, or name one with --importer")


def read_takes(path, importer: str | None = None, **options) -> list[Take]:
    """Read ``path`` with the importer that claims it; returns canonical-rig Takes."""
    return find_importer(path, importer).read(path, **options)
