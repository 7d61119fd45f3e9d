"""Where the shared test data lives, and what to do when it is missing.

Tests read ``../shared/data`` in place (override with ``DANCEKIT_DATA``).
When it is missing they skip locally but fail in CI (``CI=true``).
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def data_dir(*parts: str) -> Path:
    """Path under the shared data folder; skip (or fail in CI) if absent."""
    root = Path(os.environ.get("DANCEKIT_DATA", REPO.parent / "shared" / "data"))
    p = root.joinpath(*parts)
    if not p.exists():
        msg = f"shared data {p} is missing; set DANCEKIT_DATA to the data folder"
        if os.environ.get("CI", "").lower() in ("true", "1"):
            pytest.fail(msg)
        pytest.skip(msg)
    return p
