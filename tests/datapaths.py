"""Where the shared test data lives, and what to do when it is missing.

Tests read ``../shared/data`` in place (override with ``DANCEKIT_DATA``).
When it is missing they skip locally but fail in CI (``CI=true``).
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def in_ci() -> bool:
    """True under CI (``CI=true`` or ``CI=1``), where .ci/run has installed every tool the tests use."""
    return os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


def skip_or_fail(msg: str):
    """Skip a test that needs a missing tool; in CI, where .ci/run installs it, fail instead."""
    if in_ci():
        pytest.fail(f"{msg} (CI installs it, so this is a failure, not a skip)")
    pytest.skip(msg)


def data_dir(*parts: str) -> Path:
    """Path under the shared data folder; skip (or fail in CI) if absent."""
    root = Path(os.environ.get("DANCEKIT_DATA", REPO.parent / "shared" / "data"))
    p = root.joinpath(*parts)
    if not p.exists():
        skip_or_fail(f"shared data {p} is missing; set DANCEKIT_DATA to the data folder")
    return p
