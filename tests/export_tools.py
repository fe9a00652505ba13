"""Independent checkers for the exported files: the Khronos glTF Validator (node) and headless Chromium.

A missing tool skips the test on a developer's machine and fails it under CI (``OHGESTURE_REQUIRE_DATA=1``,
set by ``.ci/run``, which installs them from the repository's package.json and pyproject).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
VALIDATOR = REPO / "tests" / "js" / "validate_gltf.mjs"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def unavailable(reason: str) -> None:
    """Skip, or fail under CI, for a tool that is not installed."""
    if os.environ.get("OHGESTURE_REQUIRE_DATA") == "1" or os.environ.get("CI") == "true":
        pytest.fail(reason + "; CI requires it")
    pytest.skip(reason)


def validate(*paths: Path) -> list[dict]:
    """The Khronos validator's report of each file: errors, warnings, messages, info."""
    node = shutil.which("node")
    if node is None:
        unavailable("node is not installed")
    if not (REPO / "node_modules" / "gltf-validator").is_dir():
        unavailable("the gltf-validator npm package is not installed (run npm ci in the repository)")
    done = subprocess.run([node, str(VALIDATOR), *map(str, paths)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def assert_valid(*paths: Path) -> None:
    for report in validate(*paths):
        assert report["errors"] == 0 and report["warnings"] == 0, report["messages"]
