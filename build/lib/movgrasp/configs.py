"""One way to turn a plain config mapping into a dataclass: :func:`config_from_mapping`.

Stages convert their composed Hydra group to plain containers
(``OmegaConf.to_container``) and hand it here with the group's dotted key. The field
types of the dataclass say what is accepted, so the structure of every config is checked
in one place, and each module keeps only its own semantic checks (ranges, names):

* unknown keys are refused (a typo must not silently fall back to a default);
* a field without a default must be given;
* ``bool``, ``int``, ``float`` and ``str`` are checked (a bool is not an int, an int
  is accepted as a float and becomes one); ``X | None`` also accepts null;
* nested dataclasses are parsed from nested mappings, ``list[X]`` and ``tuple[X, ...]``
  (or fixed ``tuple[X, Y]``) from lists, ``dict[K, V]`` from mappings;
* any other type (``Any``, ``Sequence[int]``) is passed through as given.

Every error is one :class:`~movgrasp.errors.ConfigError` line naming the full dotted
key, e.g. ``augment.proposed: unknown keys ['ratios'] (allowed: ...)``.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, Mapping, TypeVar

from movgrasp.errors import ConfigError

T = TypeVar("T")


def config_from_mapping(cls: type[T], data: Any, key: str) -> T:
    """Build dataclass ``cls`` from the plain mapping ``data``; errors name ``key.<field>``.

    An instance of ``cls`` is returned as it is (a caller may pass a built section).
    """
    if isinstance(data, cls):
        return data
    if not isinstance(data, Mapping):
        raise ConfigError(f"{key}: expected a mapping of {cls.__name__} fields, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if f.init]
    names = [f.name for f in fields]
    unknown = sorted(set(data) - set(names), key=str)
    if unknown:
        raise ConfigError(f"{key}: unknown keys {unknown} (allowed: {', '.join(names)})")
    for f in fields:
        if f.name not in data and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{key}.{f.name}: missing (a required key of {cls.__name__})")
    kwargs = {name: _check_value(value, hints[name], f"{key}.{name}") for name, value in data.items()}
    return cls(**kwargs)


def _check_value(value: Any, hint: Any, key: str) -> Any:
    """``value`` checked against the type ``hint`` (and converted: list -> tuple, int -> float)."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for option in (a for a in args if a is not type(None)):
            try:
                return _check_value(value, option, key)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{key}: {value!r} is none of the allowed types")
    if dataclasses.is_dataclass(hint):
        return config_from_mapping(hint, value, key)
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: must be a list, got {value!r}")
        if origin is list:
            (inner,) = args or (Any,)
            return [_check_value(v, inner, f"{key}[{i}]") for i, v in enumerate(value)]
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_check_value(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{key}: must be a list of {len(args)} entries, got {value!r}")
        return tuple(_check_value(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key}: must be a mapping, got {value!r}")
        key_hint, value_hint = args or (Any, Any)
        return {_check_value(k, key_hint, key): _check_value(v, value_hint, f"{key}.{k}") for k, v in value.items()}
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    return value
