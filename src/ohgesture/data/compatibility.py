"""Whether two sets of feature settings describe the same data: a cache and a re-run of preprocessing, or
a cache and the checkpoint of a model trained on another one.

Features made at another frame rate, on another skeleton or with another speech encoder have the same
shapes often enough that nothing fails: the scores would simply be wrong. So every setting is compared.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ohgesture.motion import read_bvh

CACHE_VERSION = 2
"""Bumped when a feature's definition changes. 2: Whisper windows padded to 10 s, not 30 s."""
SPEECH_FEATURES_SINCE = 2
"""The oldest cache version whose speech-encoder features this code still computes."""

IGNORED = frozenset({"mirror"})
"""Settings that change which takes a cache holds, not what its features mean."""


def setting_changes(before: Mapping[str, Any], now: Mapping[str, Any]) -> list[str]:
    """``"key old -> new"`` for every (dotted) setting that differs, in key order."""
    old, new = flat(before), flat(now)
    keys = sorted((old.keys() | new.keys()) - IGNORED)
    return [f"{key} {old.get(key)!r} -> {new.get(key)!r}" for key in keys if old.get(key) != new.get(key)]


def flat(values: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested settings as dotted keys: ``{"representation.rotation": "6d", ...}``."""
    result: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, Mapping):
            result.update(flat(value, f"{prefix}{key}."))
        else:
            result[f"{prefix}{key}"] = value
    return result


def checkpoint_cache_changes(record: Mapping[str, Any], index: Mapping[str, Any], folder: Path) -> list[str]:
    """What differs between the data a checkpoint's model was trained on (its ``config.json``) and the
    cache in ``folder`` (its ``index.json`` and the joints of its ``skeleton.bvh``)."""
    cache_joints = read_bvh(folder / "skeleton.bvh").skeleton.names
    changes = setting_changes(record["preprocess"], index["settings"])
    if list(record["joints"]) != list(cache_joints):
        changes.append(f"skeleton {len(record['joints'])} joints -> {len(cache_joints)} other joints")
    acoustic = record.get("acoustic_settings"), index.get("acoustic_settings")
    if "acoustic" in record["audio_features"] and acoustic[0] != acoustic[1]:
        changes.append("acoustic_settings differ")
    if (record.get("cache_version") or 1) != (index.get("version") or 1):
        changes.append(f"cache version {record.get('cache_version') or 1} -> {index.get('version') or 1}")
    missing = [name for name in record["audio_features"] if name not in index["features"]]
    if missing:
        changes.append(f"the cache has no {', '.join(missing)} features")
    return changes


def stale_speech_features(version: int | None, audio_features) -> str | None:
    """Why speech features of cache ``version`` (None: from before versions were recorded, 1) differ
    from what this code computes for a model using ``audio_features``; None when they do not."""
    if (version or 1) >= SPEECH_FEATURES_SINCE or all(name == "acoustic" for name in audio_features):
        return None
    return (f"its speech features are of cache version {version or 1}, and this ohgesture computes "
            f"version {CACHE_VERSION} (Whisper windows of 10 s, no longer padded to 30 s)")
