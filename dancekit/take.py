"""A Take: one captured performance, its music, and the clock between them."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .audio import AUDIO_SUFFIXES, Audio  # noqa: F401 (AUDIO_SUFFIXES' home before dancekit.audio)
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


def find_importer(path, plugins, importer: str | None = None):
    """The importer plugin that reads ``path`` (or the one named), from ``plugins``
    (a :class:`dancekit.plugins.PluginHost`)."""
    from .errors import require_file

    return plugins.importer_for(require_file(path, "file or folder"), importer)


def read_takes(path, plugins, importer: str | None = None, **options) -> list[Take]:
    """Read ``path`` with the importer that reads it (from ``plugins``); returns canonical-rig Takes."""
    return find_importer(path, plugins, importer).read(path, **options)
