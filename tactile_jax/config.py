"""Validated construction of the library's frozen parameter objects from plain mappings.

Hydra composes YAML into a DictConfig; the entry points turn it into plain containers
(``OmegaConf.to_container``) and then into frozen, hashable dataclasses with :func:`from_dict`,
so nothing mutable or traced reaches ``jax.jit``. A wrong key or value fails at start with a
:class:`ConfigError` that names the field (``estimator.ransac.n_triplet: unknown field ...``).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, Mapping


class ConfigError(ValueError):
    """A configuration value that cannot be used; the message names the field."""


def _coerce(tp: Any, v: Any, where: str) -> Any:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if v is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(a, v, where)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0] if errors else f"{where}: got {v!r}")
    if origin is tuple:
        if not isinstance(v, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {v!r}")
        inner = args[0] if args else Any
        return tuple(_coerce(inner, x, f"{where}[{i}]") for i, x in enumerate(v))
    if tp is Any:
        return v
    if tp is bool:
        if not isinstance(v, bool):
            raise ConfigError(f"{where}: expected true or false, got {v!r}")
        return v
    if tp is int:
        if isinstance(v, bool) or not isinstance(v, int):
            if isinstance(v, float) and v.is_integer():
                return int(v)
            raise ConfigError(f"{where}: expected an integer, got {v!r}")
        return v
    if tp is float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {v!r}")
        return float(v)
    if tp is str:
        if not isinstance(v, str):
            raise ConfigError(f"{where}: expected a string, got {v!r}")
        return v
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, v, where)
    return v


def from_dict(cls: type, d: Mapping | None, where: str):
    """``cls(**d)`` for a frozen dataclass, recursively, with every key and value checked.

    Nested dataclass fields take nested mappings; fields left out keep their defaults. Errors
    (unknown keys, wrong types, values the class's own checks refuse) are :class:`ConfigError`
    naming ``where.field``.
    """
    if d is None:
        d = {}
    if dataclasses.is_dataclass(d) and isinstance(d, cls):
        return d
    if not isinstance(d, Mapping):
        raise ConfigError(f"{where}: expected a mapping of {cls.__name__} fields, got {d!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs = {}
    for k, v in d.items():
        if k not in fields:
            raise ConfigError(f"{where}.{k}: unknown field of {cls.__name__}; known: {sorted(fields)}")
        kwargs[k] = _coerce(hints[k], v, f"{where}.{k}")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as e:
        raise ConfigError(f"{where}: {e}") from None


def to_dict(obj) -> dict:
    """The inverse of :func:`from_dict` for JSON: nested dataclasses as dicts, tuples as lists."""
    def conv(v):
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v) if f.init}
        if isinstance(v, (tuple, list)):
            return [conv(x) for x in v]
        return v
    return conv(obj)
