"""Configuration: nested frozen dataclasses, read from YAML, overridden by dotted ``key=value`` pairs.

Any key can be overridden on the command line (``model.layers=4 train.lr=1e-4``); values are parsed
as YAML scalars. A misspelt key, in a file or an override, is a :class:`~ohgesture.errors.ConfigError`
that names the nearest valid keys.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

from ohgesture.errors import ConfigError

T = TypeVar("T")


def dotted_keys(cls: type, prefix: str = "") -> list[str]:
    """Every leaf key of a dataclass tree, dotted (``train.lr``, ``model.ohgesture.layers``, ...)."""
    keys = []
    hints = typing.get_type_hints(cls)
    for field in dataclasses.fields(cls):
        kind = hints[field.name]
        if dataclasses.is_dataclass(kind):
            keys += dotted_keys(kind, f"{prefix}{field.name}.")
        else:
            keys.append(f"{prefix}{field.name}")
    return keys


def from_dict(cls: type[T], values: Mapping[str, Any], source: str = "config", prefix: str = "") -> T:
    """Build dataclass ``cls`` from a nested mapping; unknown keys raise with suggestions."""
    if not isinstance(values, Mapping):
        raise ConfigError(f"{source}: {prefix.rstrip('.') or 'the top level'} must be a mapping")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    for key in values:
        if key not in names:
            raise ConfigError(f"{source}: unknown key {prefix}{key}{_suggest(f'{prefix}{key}', cls, prefix)}")
    kwargs = {}
    for key, value in values.items():
        kind = hints[key]
        if dataclasses.is_dataclass(kind):
            kwargs[key] = from_dict(kind, value, source, f"{prefix}{key}.")
        else:
            kwargs[key] = _coerce(value, kind, f"{prefix}{key}", source)
    return cls(**kwargs)


def to_dict(config: Any) -> dict[str, Any]:
    """A dataclass tree as plain nested dicts (JSON/YAML ready; tuples become lists)."""
    return _plain(dataclasses.asdict(config))


def load_config(cls: type[T], path: str | Path | None = None, overrides: Iterable[str] = ()) -> T:
    """``cls`` defaults, updated by the YAML file at ``path``, then by ``key=value`` overrides."""
    values: dict[str, Any] = {}
    source = "config"
    if path is not None:
        source = str(path)
        try:
            loaded = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        except OSError as error:
            raise ConfigError(f"{path}: cannot read the config ({error.strerror or error})") from None
        except UnicodeDecodeError:
            raise ConfigError(f"{path}: not a text file (a YAML config is UTF-8 text)") from None
        except yaml.YAMLError as error:
            raise ConfigError(f"{path}: not valid YAML ({error})") from None
        values = loaded or {}
    for override in overrides:
        _set_dotted(values, override, cls)
    return from_dict(cls, values, source)


def _set_dotted(values: dict[str, Any], override: str, cls: type) -> None:
    if "=" not in override:
        raise ConfigError(f"override {override!r} must look like key=value")
    key, text = override.split("=", 1)
    key = key.strip()
    if key not in dotted_keys(cls):
        raise ConfigError(f"unknown key {key}{_suggest(key, cls, '')}")
    node = values
    *parents, leaf = key.split(".")
    for part in parents:
        node = node.setdefault(part, {})
    node[leaf] = yaml.safe_load(text) if text.strip() else None


def _suggest(key: str, cls: type, prefix: str) -> str:
    candidates = dotted_keys(cls, prefix)
    close = difflib.get_close_matches(key, candidates, n=3, cutoff=0.5)
    return f" (did you mean {', '.join(close)}?)" if close else f" (valid: {', '.join(candidates)})"


def _coerce(value: Any, kind: Any, key: str, source: str) -> Any:
    """Check (and gently convert) a leaf value against its annotation."""
    origin = typing.get_origin(kind)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(kind)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _coerce(value, option, key, source)
            except ConfigError as error:
                errors.append(error)
        raise errors[0]
    if origin is typing.Literal:
        if value not in typing.get_args(kind):
            choices = ", ".join(map(str, typing.get_args(kind)))
            raise ConfigError(f"{source}: {key} must be one of {choices}, not {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{source}: {key} must be a list, not {value!r}")
        inner = typing.get_args(kind)[0] if typing.get_args(kind) else Any
        return tuple(_coerce(v, inner, key, source) for v in value)
    is_number = isinstance(value, int | float) and not isinstance(value, bool)
    if kind is float and is_number:
        return float(value)
    wrong_type = not isinstance(value, kind) or (kind is int and isinstance(value, bool))
    if kind in (int, float, str, bool) and wrong_type:
        raise ConfigError(f"{source}: {key} must be {kind.__name__}, not {value!r}")
    return value


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value
