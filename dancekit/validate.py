"""Check glTF files with the Khronos glTF-Validator (npm ``gltf-validator``).

The validator runs under node through ``tests/js/validate.mjs``; the npm
package is looked up in ``$DANCEKIT_NODE_MODULES`` or ``tests/js/node_modules``
(``npm install --prefix tests/js``).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import dancekit

from .errors import DancekitError, require_file

INSTALL_HINT = ("install node (Debian: apt-get install nodejs npm) and the validator with "
                "`npm install --prefix tests/js` in the dancekit source tree, or point "
                "DANCEKIT_NODE_MODULES at a node_modules folder that holds gltf-validator")


class ValidatorUnavailableError(DancekitError):
    """node or the gltf-validator npm package is not installed."""


def _js_dir() -> Path:
    return Path(dancekit.__file__).resolve().parent.parent / "tests" / "js"


def node_modules() -> Path:
    """The node_modules folder holding gltf-validator; raises when absent."""
    env = os.environ.get("DANCEKIT_NODE_MODULES")
    p = Path(env) if env else _js_dir() / "node_modules"
    if not (p / "gltf-validator" / "package.json").exists():
        raise ValidatorUnavailableError(f"the glTF validator npm package is not in {p}; {INSTALL_HINT}")
    return p


def validator_command() -> list[str]:
    """``[node, validate.mjs]``; raises :class:`ValidatorUnavailableError` when missing."""
    node = shutil.which("node")
    if node is None:
        raise ValidatorUnavailableError(f"node is not on PATH; {INSTALL_HINT}")
    script = _js_dir() / "validate.mjs"
    if not script.exists():
        raise ValidatorUnavailableError(f"{script} is missing; run from a dancekit source checkout ({INSTALL_HINT})")
    node_modules()
    return [node, str(script)]


def validate_gltf(path, max_issues: int = 1000, timeout_s: float = 120) -> dict:
    """Validate a .glb or .gltf file.

    Parameters
    ----------
    path : path
        The file (a .gltf's external buffers are read beside it).
    max_issues : int
        Most messages reported.

    Returns
    -------
    dict
        ``errors``, ``warnings``, ``infos``, ``hints`` (counts), ``messages``
        (list of ``{code, message, severity, pointer}``; severity 0 error,
        1 warning, 2 info, 3 hint), ``validator`` (version) and ``report``
        (the validator's full JSON report).
    """
    p = require_file(path, "glTF file")
    cmd = validator_command() + [str(p.resolve()), str(int(max_issues))]
    env = dict(os.environ, DANCEKIT_NODE_MODULES=str(node_modules()))
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, env=env)
    if run.returncode != 0:
        raise DancekitError(f"the glTF validator failed on {p}: {run.stderr.strip()[-2000:]}")
    report = json.loads(run.stdout)
    issues = report.get("issues", {})
    return {
        "errors": issues.get("numErrors", 0),
        "warnings": issues.get("numWarnings", 0),
        "infos": issues.get("numInfos", 0),
        "hints": issues.get("numHints", 0),
        "messages": issues.get("messages", []),
        "validator": report.get("validatorVersion"),
        "report": report,
    }
