"""Validated construction of the library's frozen parameter objects from plain mappings.

Hydra composes YAML into a DictConfig; the entry points turn it into plain containers
(``OmegaConf.to_container``) and then into frozen dataclasses with :func:`from_dict`, so nothing
mutable reaches ``jax.jit``. A wrong key or value fails at start with a :class:`ConfigError` that
names the field (``estimator.ransac.n_triplet: unknown field ...``).

The parameter classes are also pytrees (:func:`param_tree`): their real values are traced jit
arguments and only shapes and loop counts are static, so one compiled program serves a sweep.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, Mapping

import numpy as np


class ConfigError(ValueError):
    """A configuration value that cannot be used; the message names the field."""


def _named(where: str, msg: str) -> str:
    """``msg`` of a class's own check ("ransac.d_outlier: ...") under the path of the mapping it
    came from ("estimator.ransac"): the field's full name once, not twice."""
    head = msg.split(":", 1)[0]
    if not where:
        return msg
    if " " not in head and (head == where or head.startswith(where + ".")):
        return msg
    parent, _, last = where.rpartition(".")
    if " " not in head and head.split(".")[0] == last:
        return f"{parent}.{msg}" if parent else msg
    return f"{where}: {msg}"


def check_number(where: str, v: Any, lo: float | None = None, lo_open: bool = False,
                 hi: float | None = None, why: str = "", error: type = ValueError) -> None:
    """Refuse a concrete number that is not finite or lies outside [lo, hi] (``lo_open``: > lo),
    naming ``where`` (``estimator.d_outlier``) and saying why the bound is there. Arrays inside
    jit (the traced copies of a parameter object) are not checked: they were, when it was made.
    ``error``: the exception class raised (ConfigError where a config is read)."""
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        if hasattr(v, "shape"):             # an array leaf of a traced parameter pytree
            return
        raise error(f"{where}: expected a number, got {v!r}")
    if not np.isfinite(v):
        raise error(f"{where}: expected a finite number, got {v!r}")
    below = lo is not None and (v <= lo if lo_open else v < lo)
    if below or (hi is not None and v > hi):
        rng = (f"{'>' if lo_open else '≥'} {lo}" if hi is None else
               f"in {'(' if lo_open else '['}{lo}, {hi}]")
        raise error(f"{where}: must be {rng}, got {v!r}" + (f" ({why})" if why else ""))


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


def _field_default(f: dataclasses.Field):
    """A dataclass field's default value (its factory called), or None if it has none."""
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def from_dict(cls: type, d: Mapping | None, where: str, base=None):
    """``cls(**d)`` for a frozen dataclass, recursively, with every key and value checked.

    Nested dataclass fields take nested mappings; fields left out keep their defaults. A nested
    mapping that gives only some fields fills the others from the *enclosing* default, not the
    nested class's: ``{"ransac": {"w_prune": 1000}}`` for :class:`BRICPPFParams` keeps BRICPPF's
    own Batch RANSAC settings (per-object quota, geometric registrations) and changes W alone.
    ``base`` (an instance of ``cls``) is that default for the top level (None: the class's).
    Errors (unknown keys, wrong types, values the class's own checks refuse) are
    :class:`ConfigError` naming ``where.field``.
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
        path = f"{where}.{k}" if where else str(k)      # where "": the top of a config tree
        if k not in fields:
            raise ConfigError(f"{path}: unknown field of {cls.__name__}; known: {sorted(fields)}")
        inner = getattr(base, k) if base is not None else _field_default(fields[k])
        if isinstance(v, Mapping) and dataclasses.is_dataclass(inner) and not isinstance(inner, type):
            kwargs[k] = from_dict(type(inner), v, path, base=inner)   # a partial block over that default
        else:
            kwargs[k] = _coerce(hints[k], v, path)
    try:
        return dataclasses.replace(base, **kwargs) if base is not None else cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as e:
        msg = str(e)
        if msg.split(":", 1)[0] in fields:            # "fine_res: must be ..." of the class's own check
            raise ConfigError(f"{where}.{msg}" if where else msg) from None
        raise ConfigError(_named(where, msg)) from None


def to_dict(obj) -> dict:
    """The inverse of :func:`from_dict` for JSON: nested dataclasses as dicts, tuples as lists."""
    def conv(v):
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v) if f.init}
        if isinstance(v, (tuple, list)):
            return [conv(x) for x in v]
        return v
    return conv(obj)


# --------------------------------------------------------------------------- traced parameters
#
# Parameter objects are frozen dataclasses that are also pytrees (as dynamax's and optax's
# parameter containers): their real values are *leaves*, traced under jit, and only what sets a
# shape or a loop count (counts, capacities, grid sizes, kinds) is *static* auxiliary data. One
# compiled program therefore serves every value of λ, σ, d_outlier, noise, ... at fixed shapes;
# the tree structure (the static part) is what keys jit's cache.
#
# The class is the one source of truth for names, defaults and validation: ``float`` fields are
# traced unless declared ``static_field``; ``int``/``bool``/``str``/tuple fields are static unless
# declared ``traced_field`` (e.g. a pad index that two sensor profiles set differently); nested
# parameter objects are sub-trees. Validation (``__post_init__``) runs on construction from
# plain values only: unflattening with tracers bypasses ``__init__``.

_STATIC, _TRACED, _LABEL = "tj_static", "tj_traced", "tj_label"


def static_field(default=dataclasses.MISSING, **kw):
    """A dataclass field kept static under jit even though it is a real number (it sets a shape
    or a loop count: a grid's cell side, a kept fraction that becomes a count, ...)."""
    return dataclasses.field(default=default, metadata={_STATIC: True}, **kw)


def traced_field(default=dataclasses.MISSING, **kw):
    """A non-float dataclass field that is nevertheless a traced leaf (an index or a mask that
    differs between settings of the same shape)."""
    return dataclasses.field(default=default, metadata={_TRACED: True}, **kw)


def label_field(default=dataclasses.MISSING, **kw):
    """A descriptive string (a profile's name) carried through jit without keying its cache: two
    objects that differ only in labels share one compiled program."""
    return dataclasses.field(default=default, metadata={_LABEL: True}, **kw)


class _Label:
    """Auxiliary data that compares equal to every other label (so it never splits jit's cache)."""

    __slots__ = ("value",)

    def __init__(self, value):
        self.value = value

    def __eq__(self, other):
        return isinstance(other, _Label)

    def __hash__(self):
        return 0

    def __repr__(self):
        return repr(self.value)


def _is_params(tp) -> bool:
    return isinstance(tp, type) and getattr(tp, "__tj_params__", False)


def param_tree(cls):
    """Class decorator: register a frozen dataclass of parameters as a pytree (see above)."""
    import jax

    cls.__tj_params__ = True
    # resolved lazily: forward references (``"FollowParams"``) name classes defined later
    layout: list = []

    def split():
        if layout:
            return layout
        try:
            hints = typing.get_type_hints(cls)
        except NameError:            # a forward reference not importable here: read the strings
            hints = {n: (float if a in ("float", float) else a) for n, a in cls.__annotations__.items()}
        data, meta = [], []
        for f in dataclasses.fields(cls):
            tp = hints.get(f.name)
            if f.metadata.get(_LABEL):
                meta.append((f.name, True))
            elif f.metadata.get(_STATIC):
                meta.append((f.name, False))
            elif f.metadata.get(_TRACED) or tp is float or _is_params(_unoptional(tp)):
                data.append(f.name)
            else:
                meta.append((f.name, False))
        layout.extend([tuple(data), tuple(meta)])
        return layout

    def flatten(obj):
        data, meta = split()
        aux = tuple(_Label(getattr(obj, n)) if lab else getattr(obj, n) for n, lab in meta)
        return [getattr(obj, n) for n in data], aux

    def flatten_with_keys(obj):
        data, meta = split()
        children, aux = flatten(obj)
        return [(jax.tree_util.GetAttrKey(n), c) for n, c in zip(data, children)], aux

    def unflatten(aux, children):
        data, meta = split()
        obj = object.__new__(cls)
        for n, c in zip(data, children):
            object.__setattr__(obj, n, c)
        for (n, lab), a in zip(meta, aux):
            object.__setattr__(obj, n, a.value if lab else a)
        return obj

    jax.tree_util.register_pytree_with_keys(cls, flatten_with_keys, unflatten, flatten)
    return cls


def _unoptional(tp):
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return args[0] if len(args) == 1 else tp
    return tp


def replace_traced(p, **changes):
    """``dataclasses.replace`` of a parameter pytree that works under jit: the traced fields in
    ``changes`` replaced without running the constructor, whose checks read concrete values (a
    traced profile's noise set to 0 inside a program). A static field or an unknown name is
    refused (that would need another program, or is a typo)."""
    import copy

    import jax
    children, _ = jax.tree_util.tree_flatten_with_path(p, is_leaf=lambda x: x is not p)
    data = {path[0].name for path, _ in children}
    bad = sorted(set(changes) - data)
    if bad:
        raise ValueError(f"replace_traced: {', '.join(bad)} is not a traced field of {type(p).__name__}")
    out = copy.copy(p)
    for n, v in changes.items():
        object.__setattr__(out, n, v)
    return out


def traced(p):
    """``p`` with every leaf as a NumPy scalar of a fixed dtype (float32, int32 or bool), so that
    a Python float, a NumPy float64 and a float32 give jit the same abstract value: sweeping a
    parameter never recompiles because of how its value was written."""
    import jax

    def conv(x):
        if isinstance(x, (bool, np.bool_)):
            return np.bool_(x)
        if isinstance(x, (int, np.integer)):
            return np.int32(x)
        if isinstance(x, (float, np.floating)):
            return np.float32(x)
        return x

    return jax.tree.map(conv, p)


def static_part(p):
    """The hashable static part of a parameter object (its tree structure): equal for two objects
    that one compiled program serves."""
    import jax
    return jax.tree.structure(p)
