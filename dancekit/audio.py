"""Audio loading: wav, flac, ogg (vorbis, opus), mp3 and aiff to mono float32; silence."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import AudioError, require_file

DEFAULT_SAMPLE_RATE = 22050
SILENCE_RMS = 1e-4  # below this RMS (full scale 1.0) a file counts as silent
#: Suffixes of the audio files :func:`load_audio` reads (libsndfile: wav, flac, ogg vorbis
#: and opus, mp3, aiff), case-insensitive; folders of songs and takes are searched for these.
AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".opus", ".mp3", ".aif", ".aiff")


#: A stretch of a song is silent when it lies this far below the song's median RMS (dB):
#: a break the music makes, not a quiet passage (those are a third of the median or so).
SILENT_DB = -40.0


def quiet_frames(samples: np.ndarray, frame: int) -> np.ndarray:
    """``(len(samples) // frame,)`` bool: the non-overlapping frames of ``frame`` samples
    whose RMS lies :data:`SILENT_DB` below the song's median frame RMS (or under
    :data:`SILENCE_RMS`)."""
    x = np.asarray(samples, dtype=np.float32)
    nb = len(x) // int(frame)
    if nb == 0:
        return np.zeros(0, dtype=bool)
    r = x[:nb * frame].reshape(nb, frame)
    rms = np.sqrt(np.einsum("ij,ij->i", r, r) / frame)  # no float64 copy of the song (9x faster)
    return rms < max(SILENCE_RMS, float(np.median(rms)) * 10.0 ** (SILENT_DB / 20.0))


def audio_beside(path) -> list[Path]:
    """The audio files beside ``path`` with its stem (``take.bvh`` -> ``take.wav``,
    :data:`AUDIO_SUFFIXES`, any case), in name order: a motion file's music."""
    import glob

    p = Path(path)
    return sorted(f for f in p.parent.glob(f"{glob.escape(p.stem)}.*")  # not salsa.01.wav for salsa.bvh
                  if f != p and f.stem == p.stem and f.suffix.lower() in AUDIO_SUFFIXES and f.is_file())


def music_file_beside(path, prefer: str | None = None) -> Path | None:
    """The one music file beside ``path`` under its stem (:func:`audio_beside`), the file
    named ``prefer`` when it is among them (a layout's own, ``audio.mp3``), or None.

    Raises
    ------
    MotionFormatError
        several candidates and none preferred: which one the take was danced to is not guessed
    """
    from .errors import MotionFormatError

    found = audio_beside(path)
    chosen = [f for f in found if prefer is not None and f.name.lower() == prefer.lower()] or found
    if len(chosen) > 1:
        raise MotionFormatError(f"{path}: more than one music file beside it ({', '.join(f.name for f in found)}); "
                                "keep the one it was danced to, or give the take with --motion-only")
    return chosen[0] if chosen else None


@dataclass(frozen=True, eq=False)
class Audio:
    """Mono audio.

    Parameters
    ----------
    samples : ndarray, (N,) float32, full scale +-1
    sample_rate : int, Hz
    path : Path or None
    """

    samples: np.ndarray
    sample_rate: int
    path: Path | None = None
    info: dict = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Seconds."""
        return len(self.samples) / self.sample_rate

    def slice_seconds(self, start: float, stop: float) -> "Audio":
        a = max(0, int(round(start * self.sample_rate)))
        b = min(len(self.samples), int(round(stop * self.sample_rate)))
        return Audio(self.samples[a:b], self.sample_rate, self.path, self.info)


def channel_mean(data: np.ndarray) -> np.ndarray:
    """``(N,)`` float32 mean of ``data (N, C)``'s channels, the columns added in order and
    divided by ``C``: the same numbers as ``data.mean(axis=1)`` for ``C`` under 8, about 10x
    faster (numpy's reduction along a short axis: 0.41 s against 0.04 s on a 462 s stereo song)."""
    mono = data[:, 0].copy()
    for c in range(1, data.shape[1]):
        mono += data[:, c]
    if data.shape[1] > 1:
        mono /= np.float32(data.shape[1])
    return mono


def load_audio(path, sample_rate: int = DEFAULT_SAMPLE_RATE, allow_silent: bool = False) -> Audio:
    """Read an audio file as mono float32 resampled to ``sample_rate`` Hz.

    Raises :class:`AudioError` for unreadable, empty or silent files.
    """
    import soundfile as sf

    p = require_file(path, "audio file")
    if p.is_dir():
        raise AudioError(f"{p}: is a folder, not an audio file")
    try:
        data, sr = sf.read(str(p), dtype="float32", always_2d=True)
    except Exception as e:  # soundfile raises LibsndfileError / RuntimeError
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise AudioError(
            f"{p}: not readable as audio ({msg}); give a wav, flac, ogg or mp3 file"
        ) from None
    if data.shape[0] == 0:
        raise AudioError(f"{p}: audio file holds no samples (zero length); give a file with music")
    mono = channel_mean(data)
    if not np.all(np.isfinite(mono)):
        raise AudioError(f"{p}: audio contains NaN or infinite samples")
    if sr != sample_rate:
        from .spectral import resample

        mono = resample(mono, sr, sample_rate)
    mono = np.ascontiguousarray(mono, dtype=np.float32)
    rms = float(np.sqrt(np.mean(mono.astype(np.float64) ** 2)))
    if rms < SILENCE_RMS and not allow_silent:
        raise AudioError(f"{p}: audio is silent (RMS {rms:.2e}); give a file with music")
    return Audio(mono, int(sample_rate), p, {"source_sample_rate": int(sr), "channels": int(data.shape[1]),
                                            "rms": rms})


class PrefetchedAudio:
    """Audio being decoded on a thread (:func:`prefetch_audio`); :meth:`result` waits
    for it and gives the :class:`Audio`, or raises the error :func:`load_audio` raised."""

    def __init__(self, path, sample_rate: int = DEFAULT_SAMPLE_RATE):
        import threading

        self.path = Path(path).resolve()
        self._box: dict = {}
        # Not a daemon thread: the interpreter joins it before it finalises, so a caller
        # that fails meanwhile (an unknown pack) exits after the decoding, not in the middle
        # of it (which crashed the process).
        self._thread = threading.Thread(target=self._work, args=(path, sample_rate), name="dancekit-audio",
                                        daemon=False)
        self._thread.start()

    def _work(self, path, sample_rate):
        try:
            self._box["audio"] = load_audio(path, sample_rate)
        except BaseException as e:  # handed to the caller, in its own thread
            self._box["error"] = e

    def result(self) -> Audio:
        self._thread.join()
        if "error" in self._box:
            raise self._box["error"]
        return self._box["audio"]


def prefetch_audio(path, sample_rate: int = DEFAULT_SAMPLE_RATE) -> PrefetchedAudio:
    """Start :func:`load_audio` of ``path`` on a thread (:class:`PrefetchedAudio`).

    libsndfile decodes with the GIL released, so the caller's own work meanwhile
    (``dancekit synth`` loads its plugins and pack) runs beside it: a fresh synth of a
    3-min ogg waits about 0.1 s for its music instead of 0.53-0.61 s (2-core machine).
    """
    return PrefetchedAudio(path, sample_rate)


def as_audio(music) -> Audio:
    """The :class:`Audio` of ``music``: a path (read now), an :class:`Audio`, or a
    :class:`PrefetchedAudio` (waited for)."""
    if isinstance(music, Audio):
        return music
    if isinstance(music, PrefetchedAudio):
        return music.result()
    return load_audio(music)
