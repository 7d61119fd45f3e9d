"""Shared fixtures: a small real-data pack built once per test session."""
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".cache" / "numba"))


@pytest.fixture(scope="session", autouse=True)
def analysis_cache(tmp_path_factory):
    """Tests never write into the user's analysis cache."""
    old = os.environ.get("DANCEKIT_CACHE")
    os.environ["DANCEKIT_CACHE"] = str(tmp_path_factory.mktemp("dancekit-cache"))
    yield
    if old is None:
        os.environ.pop("DANCEKIT_CACHE", None)
    else:
        os.environ["DANCEKIT_CACHE"] = old


@pytest.fixture(autouse=True)
def cpu_solver_runs_its_kernels(monkeypatch):
    """In-process tests of the cpu solver test its numba kernels: a fresh process's first
    small solves would otherwise run numpy's forward pass (``NUMPY_FIRST_SECONDS``), and a
    comparison of the cpu and numpy solvers would compare numpy with itself.
    tests/test_solve.py checks that path on its own."""
    from dancekit_plugins import solver_cpu

    monkeypatch.setattr(solver_cpu, "NUMPY_FIRST_SECONDS", 0.0)


@pytest.fixture(scope="session")
def small_pack(tmp_path_factory):
    """A waltz pack from two Tang takes (ridge learner, quick, the fixed beat weight), and its build summary."""
    from dancekit.build import build_pack
    from tests.datapaths import data_dir

    root = data_dir("tang2018")
    out = tmp_path_factory.mktemp("packs") / "waltz-mini"
    summary = build_pack([root / "DANCE_W_10", root / "DANCE_W_23"], "waltz", out, learner="ridge", seed=3,
                         beat_weight=0.05)
    return out, summary
