"""Content-addressed cache of computed feature arrays.

A feature array is stored under the SHA-256 of what produced it: the input content (audio samples, text)
and every setting that changes the result. Equal inputs give the same key on any machine, so a second run
loads the ``.npy`` file instead of computing. Files are written to a temporary name and renamed, so a
crash or a concurrent writer never leaves a partial file under a valid key.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ohgesture.atomic import atomic_path

CACHE_ENV = "OHGESTURE_CACHE"


def default_cache_dir() -> Path:
    """``$OHGESTURE_CACHE`` when set, else ``~/.cache/ohgesture/features``."""
    override = os.environ.get(CACHE_ENV)
    return Path(override) if override else Path.home() / ".cache" / "ohgesture" / "features"


def _content_bytes(content: np.ndarray | bytes | str) -> bytes:
    if isinstance(content, np.ndarray):
        # dtype and shape are part of the content: the same bytes read as another array are another input.
        header = f"{content.dtype.str}{content.shape}".encode()
        return header + np.ascontiguousarray(content).tobytes()
    if isinstance(content, str):
        return content.encode("utf-8")
    return bytes(content)


def content_key(settings: Mapping[str, Any], *contents: np.ndarray | bytes | str) -> str:
    """Hex SHA-256 of ``settings`` (as sorted JSON) and each content, each prefixed by its length."""
    digest = hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode())
    for content in contents:
        data = _content_bytes(content)
        digest.update(len(data).to_bytes(8, "little"))
        digest.update(data)
    return digest.hexdigest()


def directory_fingerprint(path: str | Path) -> str:
    """A short hash of the names, sizes and modification times of the files in a model directory.

    Cheap to compute (no file is read) and changes when the model files are replaced, so features
    computed with an old model are not served for a new one kept at the same path.
    """
    entries = sorted(
        (p.relative_to(path).as_posix(), p.stat().st_size, p.stat().st_mtime_ns)
        for p in Path(path).rglob("*")
        if p.is_file()
    )
    return hashlib.sha256(json.dumps(entries).encode()).hexdigest()[:16]


class FeatureCache:
    """A folder of ``<key[:2]>/<key>.npy`` files; ``root`` defaults to :func:`default_cache_dir`."""

    def __init__(self, root: str | Path | None = None):
        self.root = Path(root) if root is not None else default_cache_dir()

    def path(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.npy"

    def load(self, key: str) -> np.ndarray | None:
        """The stored array, or ``None`` when there is none (or it cannot be read, e.g. a foreign file)."""
        try:
            return np.load(self.path(key), allow_pickle=False)
        except (OSError, ValueError, EOFError):
            return None

    def save(self, key: str, array: np.ndarray) -> Path:
        """Write ``array`` atomically under ``key`` and return its path."""
        target = self.path(key)
        with atomic_path(target) as temporary, open(temporary, "wb") as file:
            np.save(file, array, allow_pickle=False)
        return target

    def fetch(
        self,
        settings: Mapping[str, Any],
        *contents: np.ndarray | bytes | str,
        compute: Callable[[], np.ndarray],
    ) -> np.ndarray:
        """The cached array for (settings, contents), computing and storing it on a miss.

        A cache folder that cannot be written only costs the speed-up: the computed array is returned
        with a warning.
        """
        key = content_key(settings, *contents)
        cached = self.load(key)
        if cached is not None:
            return cached
        array = compute()
        try:
            self.save(key, array)
        except OSError as error:
            warnings.warn(f"feature cache {self.root} is not writable ({error}); not caching", stacklevel=2)
        return array
