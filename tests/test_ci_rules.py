"""Tests cannot hide a failure: under CI a missing tool fails the test instead of skipping it."""
import re
from pathlib import Path

import pytest

from tests.datapaths import in_ci, skip_or_fail

TESTS = Path(__file__).resolve().parent


@pytest.mark.parametrize("value, ci", [("true", True), ("1", True), ("TRUE", True), ("", False), ("false", False)])
def test_missing_tool_fails_under_ci_and_skips_elsewhere(monkeypatch, value, ci):
    monkeypatch.setenv("CI", value)
    assert in_ci() is ci
    with pytest.raises(pytest.fail.Exception if ci else pytest.skip.Exception, match="the tool"):
        skip_or_fail("the tool is missing")


def test_no_test_skips_around_the_ci_rule():
    """Every skip goes through skip_or_fail; the one exception is an explicit opt-out variable."""
    offenders = []
    for f in sorted(TESTS.glob("*.py")):
        if f.name in ("datapaths.py", Path(__file__).name):
            continue
        for i, line in enumerate(f.read_text().splitlines(), 1):
            if "importorskip" in line or re.search(r"\bpytest\.skip\(", line) and "DANCEKIT_SKIP_BLENDER" not in line:
                offenders.append(f"{f.name}:{i}: {line.strip()}")
    assert not offenders, offenders
