"""Typed, frozen config objects validated at the edge.

A config section is a frozen dataclass whose fields carry their constraints in
``field(metadata=...)`` (built with :func:`spec`).  :func:`parse` turns a plain
mapping (from YAML) into that dataclass, or raises one :class:`ConfigError`
naming the file, the key path (``gimbal.joints[1].limits_deg``), what was found
and what was expected.  Every config section of the project (gimbal, hardware,
plant, controller, sweeps) uses this one mechanism.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from typing import Any, Mapping

from .. import GimbalJaxError

__all__ = ["ConfigError", "spec", "parse", "to_dict", "UNIT_TOLERANCE"]

#: a ``unit_vector`` may be off norm 1 by this much (it is normalised)
UNIT_TOLERANCE = 1e-2


class ConfigError(GimbalJaxError, ValueError):
    """A user-facing configuration error: file, key path, found, expected."""

    def __init__(self, path: str, message: str, file: str | None = None):
        self.path = path
        self.file = file
        self.detail = message
        super().__init__(self._render())

    def _render(self) -> str:
        where = f"{self.file}: " if self.file else ""
        key = f"{self.path}: " if self.path else ""
        return f"{where}{key}{self.detail}"

    def with_file(self, file: str) -> "ConfigError":
        return ConfigError(self.path, self.detail, file=file)


def spec(
    default: Any = dataclasses.MISSING,
    *,
    doc: str = "",
    gt: float | None = None,
    ge: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    length: int | None = None,
    unit_vector: bool = False,
    increasing: bool = False,
    choices: tuple | None = None,
    min_items: int | None = None,
) -> Any:
    """A dataclass field with validation metadata.

    ``gt/ge/le/lt`` bound every number of the value; ``length`` fixes the length
    of a vector; ``unit_vector`` requires norm 1 within ``UNIT_TOLERANCE`` (1 %) and
    normalises it (rejecting zero);
    ``increasing`` requires a strictly increasing vector (``[lo, hi]`` limits);
    ``choices`` restricts a string.
    """
    meta = dict(doc=doc, gt=gt, ge=ge, le=le, lt=lt, length=length,
                unit_vector=unit_vector, increasing=increasing, choices=choices,
                min_items=min_items)
    if isinstance(default, (list, dict)):
        raise TypeError("use a tuple or a default_factory-free immutable default")
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _describe(value: Any) -> str:
    if isinstance(value, bool):
        return f"boolean {value}"
    if isinstance(value, (int, float)):
        return f"number {value!r}"
    if isinstance(value, str):
        return f"string {value!r}"
    if value is None:
        return "null"
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)} items"
    return type(value).__name__


def _number(value: Any, path: str, want_int: bool = False) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(path, f"expected {'an integer' if want_int else 'a number'}, "
                                f"found {_describe(value)}")
    if want_int:
        if isinstance(value, float):
            if not value.is_integer():
                raise ConfigError(path, f"expected an integer, found {value!r}")
            value = int(value)
        return int(value)
    try:
        value = float(value)
    except OverflowError:  # a YAML integer too large for a float
        value = math.inf if value > 0 else -math.inf
    if not math.isfinite(value):
        raise ConfigError(path, f"expected a finite number, found {value!r}")
    return value


def _plain(value: Any, path: str, depth: int = 0) -> Any:
    if isinstance(value, bool) or isinstance(value, str) or value is None:
        return value
    if isinstance(value, (int, float)):
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(path, f"expected a finite number, found {value!r}")
        return value
    if isinstance(value, (list, tuple)) and depth == 0:
        return tuple(_plain(v, f"{path}[{i}]", 1) for i, v in enumerate(value))
    raise ConfigError(path, f"expected a number, string or boolean, found {_describe(value)}")


def _check_bounds(x: float, path: str, meta: Mapping) -> None:
    if meta.get("gt") is not None and not x > meta["gt"]:
        raise ConfigError(path, f"expected a value > {meta['gt']}, found {x!r}")
    if meta.get("ge") is not None and not x >= meta["ge"]:
        raise ConfigError(path, f"expected a value >= {meta['ge']}, found {x!r}")
    if meta.get("lt") is not None and not x < meta["lt"]:
        raise ConfigError(path, f"expected a value < {meta['lt']}, found {x!r}")
    if meta.get("le") is not None and not x <= meta["le"]:
        raise ConfigError(path, f"expected a value <= {meta['le']}, found {x!r}")


def _is_dataclass_type(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _convert(tp: Any, value: Any, path: str, meta: Mapping) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    # Optional[X] / X | None
    if origin in (typing.Union, types.UnionType):
        non_none = [a for a in args if a is not type(None)]
        if value is None and len(non_none) < len(args):
            return None
        if len(non_none) == 1:
            return _convert(non_none[0], value, path, meta)
        raise TypeError(f"unsupported union {tp}")
    if _is_dataclass_type(tp):
        return parse(tp, value, path)
    if tp is Any:  # a scalar, or a list of scalars (sweep values, seeds)
        return _plain(value, path)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, f"expected true or false, found {_describe(value)}")
        return value
    if tp is int:
        x = _number(value, path, want_int=True)
        _check_bounds(x, path, meta)
        return x
    if tp is float:
        x = _number(value, path)
        _check_bounds(x, path, meta)
        return x
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, f"expected a string, found {_describe(value)}")
        choices = meta.get("choices")
        if choices and value not in choices:
            hint = difflib.get_close_matches(value, choices, n=1)
            extra = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise ConfigError(path, f"expected one of {', '.join(map(repr, choices))}, "
                                    f"found {value!r}{extra}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(path, f"expected a list, found {_describe(value)}")
        item_tp = args[0]
        n = meta.get("length")
        if n is not None and len(value) != n:
            raise ConfigError(path, f"expected a list of {n} items, found {len(value)}")
        if meta.get("min_items") is not None and len(value) < meta["min_items"]:
            raise ConfigError(path, f"expected at least {meta['min_items']} items, "
                                    f"found {len(value)}")
        item_meta = {k: v for k, v in meta.items()
                     if k in ("gt", "ge", "lt", "le", "choices")}
        out = tuple(_convert(item_tp, v, f"{path}[{i}]", item_meta)
                    for i, v in enumerate(value))
        if meta.get("unit_vector"):
            norm = math.sqrt(sum(x * x for x in out))
            if norm < 1e-12:
                raise ConfigError(path, f"expected a unit vector, found the zero vector {list(out)}")
            if abs(norm - 1.0) > UNIT_TOLERANCE:
                raise ConfigError(path, f"expected a unit vector (norm within "
                                        f"{UNIT_TOLERANCE:g} of 1, then normalised), found "
                                        f"{list(out)} with norm {norm:.6g}")
            # a hand-written measured axis (norm 1.00001) is normalised, as MuJoCo and
            # URDF parsers do
            out = tuple(x / norm for x in out)
        if meta.get("increasing"):
            if any(not a < b for a, b in zip(out, out[1:])):
                raise ConfigError(path, f"expected [lo, hi] with lo < hi, found {list(out)}")
        return out
    raise TypeError(f"unsupported field type {tp!r} at {path}")


def parse(cls: type, data: Any, path: str = "") -> Any:
    """Validate ``data`` (a mapping) against the dataclass ``cls``.

    Unknown keys, missing required keys and wrong values raise
    :class:`ConfigError`.  After the fields, ``cls.__validate__(self, path)``
    (if defined) runs cross-field checks.
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(path, f"expected a mapping, found {_describe(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in data:
        if not isinstance(key, str) or key not in fields:
            hint = difflib.get_close_matches(str(key), list(fields), n=1)
            extra = f" (did you mean {hint[0]!r}?)" if hint else ""
            where = f"{path}.{key}" if path else str(key)
            raise ConfigError(where, f"unknown key{extra}; expected one of "
                                     f"{', '.join(sorted(fields))}")
    kwargs = {}
    for name, f in fields.items():
        where = f"{path}.{name}" if path else name
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], where, f.metadata)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(where, "missing required key")
    obj = cls(**kwargs)
    check = getattr(obj, "__validate__", None)
    if check is not None:
        check(path)
    return obj


def to_dict(obj: Any) -> Any:
    """The plain-data (YAML/JSON-ready) form of a config object."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [to_dict(v) for v in obj]
    return obj
