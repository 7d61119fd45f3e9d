"""Build the built-in starter pack (``dancekit/genres/starter``) from the starter material.

The material is made by code (:func:`dancekit.starter.starter_takes`) and
goes through the ordinary build-pack pipeline, so the committed pack can be
regenerated and compared byte for byte (apart from the manifest's
``created`` time, which is fixed here too).
"""
from __future__ import annotations

from pathlib import Path

from ..build import build_pack
from ..defaults import DEFAULT_BEAT_WEIGHT, DEFAULT_LEARNERS
from .choreographer import starter_takes

STARTER_DIR = Path(__file__).resolve().parent.parent / "genres" / "starter"
CREATED = "2026-12-12T00:00:00+00:00"
SEED = 0


def build_starter_pack(out=STARTER_DIR, progress=None) -> dict:
    """Regenerate the starter pack at ``out``; returns the build summary."""
    takes = starter_takes(seed=SEED)
    for take in takes:
        take.report["time_mapping_known"] = True
    # the fixed beat weight, not build-pack's default (auto): auto chooses on assembled held-out
    # dances' beat alignment, whose near-ties can fall another way on another CPU, and the
    # committed pack must rebuild the same everywhere
    return build_pack(takes, "starter", Path(out), name="starter", learner=DEFAULT_LEARNERS["descriptors"], seed=SEED,
                      negative_ratio=3.0, beat_weight=DEFAULT_BEAT_WEIGHT, use_cache=False, progress=progress, created=CREATED,
                      description="dancekit's own starter pack: keyed moves danced by a scripted "
                                  "choreographer to synthesised music (no captured data).")
