"""Shared test fixtures: where the real recordings in ``../shared/data`` are, scratch folders, and torch's
thread count kept from leaking from one test module into the next.

The real data live beside the repository (their licences forbid committing them). ``OHGESTURE_DATA``
overrides the location. When the folder is absent the tests that need it skip with the reason, unless
``OHGESTURE_REQUIRE_DATA=1`` (set by ``.ci/run``), where a missing folder fails them instead.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]

os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO_ROOT / ".cache" / "numba"))
os.environ.setdefault("HF_HUB_OFFLINE", "1")


def shared_data_dir() -> Path:
    return Path(os.environ.get("OHGESTURE_DATA", REPO_ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The folder of real recordings, or a skip (a failure in CI) when it is not there."""
    path = shared_data_dir()
    if not path.is_dir():
        reason = f"real data folder {path} not found (set OHGESTURE_DATA)"
        if os.environ.get("OHGESTURE_REQUIRE_DATA") == "1":
            pytest.fail(reason + "; OHGESTURE_REQUIRE_DATA=1 requires it")
        pytest.skip(reason)
    return path


@pytest.fixture(autouse=True, scope="module")
def torch_threads():
    """Each test module starts with the thread count torch had before it. Some modules set their own
    (one thread, for speed beside the other tests, or for the bits they compare); without this the
    setting leaked into every later module, whose float sums then came out in another order: the
    server tests compare this process's ``ohgesture generate`` with a server process on the default."""
    import torch

    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)
