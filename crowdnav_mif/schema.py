"""Typed config schemas (pydantic v2): one default, unit and range per key, errors by key path.

A config section is a :class:`Section` model whose fields are made by :func:`key`
(default, description with the unit in brackets, bounds). User dicts are validated into a
model at the edge by :func:`validate`, which turns pydantic's errors into the project's
one-line :class:`~crowdnav_mif.config.ConfigError` naming the key path, the reason and the
allowed values; the rest of the code keeps reading plain dicts (:func:`defaults`,
``model_dump()``). :func:`key_table` renders a model as the Markdown key table of the docs.

Numbers are checked as the hand-written validators did: a real is any finite int/float
(numpy included, never a bool or a string), an integer is an int (never 1.0 or True), a
switch is a bool.
"""

from __future__ import annotations

import math
import numbers
import typing
from collections.abc import Mapping
from typing import Annotated, Any, get_args

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError
from pydantic_core import PydanticCustomError

from .config import ConfigError


class UnknownKeyError(ConfigError):
    """A key absent from the schema; the message lists the known keys.

    Attributes:
        key: the unknown key. known: the keys allowed there, sorted.
        path: the dotted path of its parent below the config's top ("" at the top).
    """

    def __init__(self, key: str, where: str, known: list[str], path: str = "") -> None:
        self.key, self.known, self.path = key, known, path
        at = f"{where}.{path}" if path else where
        super().__init__(f"unknown key '{key}' in {at} (known keys: {', '.join(known)})")


def _real(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise PydanticCustomError("number_type", "must be a number")
    x = float(v)
    if not math.isfinite(x):
        raise PydanticCustomError("finite_number", "must be finite")
    return x


def _int(v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise PydanticCustomError("int_type", "must be an integer")
    return int(v)


def _bool(v: Any) -> bool:
    if not isinstance(v, bool) and type(v).__name__ != "bool_":  # numpy's bool_ too
        raise PydanticCustomError("bool_type", "must be true or false")
    return bool(v)


#: a finite real number [any unit]; ints and numpy numbers are accepted
Real = Annotated[float, BeforeValidator(_real)]
#: an integer (an int or a numpy integer; never a float or a bool)
Int = Annotated[int, BeforeValidator(_int)]
#: true or false (never 0/1 or "yes")
Bool = Annotated[bool, BeforeValidator(_bool)]


class Section(BaseModel):
    """Base of every config section: unknown keys are errors, values validated on assignment."""

    model_config = ConfigDict(extra="forbid", validate_default=True)


def key(default: Any, doc: str, unit: str = "", *, note: str = "", **bounds: Any) -> Any:
    """A schema field: ``default``, a description ``"doc [unit]"`` and bounds (ge, gt, le).

    Args:
        default: the one default of the key (a dict/list default is copied per instance).
        doc: what the key means.
        unit: its unit, e.g. ``"m"``, ``"m/s"`` (shown in brackets); "" when unitless.
        note: why the upper bound is what it is (shown in range errors, e.g. "a seed").
        **bounds: ``ge``, ``gt``, ``le`` as for :func:`pydantic.Field`.
    """
    extra = {"unit": unit, "note": note} if unit or note else None
    text = f"{doc} [{unit}]" if unit else doc
    # pydantic deep-copies a mutable default (list, dict, section) for each instance
    return Field(default, description=text, json_schema_extra=extra, **bounds)


def defaults(model: type[Section]) -> dict[str, Any]:
    """The model's defaults as a plain nested dict."""
    return model().model_dump()


def validate(model: type[Section], data: Mapping[str, Any] | Section | None,
             where: str = "config") -> dict[str, Any]:
    """``data`` (partial, nested; or a model instance) validated into ``model``; the full dict.

    Raises:
        UnknownKeyError: a key not in the schema, named by its path.
        ConfigError: a bad value, e.g. ``env config 'v_max' must be finite, got inf``.
    """
    if isinstance(data, BaseModel):
        data = data.model_dump()
    if data is not None and not isinstance(data, Mapping):
        raise ConfigError(f"{where} must be a mapping, got {data!r}")
    try:
        return model.model_validate(dict(data or {})).model_dump()
    except ValidationError as exc:
        errors = sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")
        raise _config_error(model, errors[0], where) from None


def _field_at(model: type[BaseModel], loc: tuple[Any, ...]) -> Any:
    """The FieldInfo at a key path, or None below an open dict / list."""
    info = None
    for part in loc:
        if not (isinstance(model, type) and issubclass(model, BaseModel)):
            return None
        info = model.model_fields.get(str(part))
        if info is None:
            return None
        model = info.annotation
    return info


def _bound(info: Any, name: str) -> Any:
    for meta in getattr(info, "metadata", []):
        if hasattr(meta, name):
            return getattr(meta, name)
    return None


def _config_error(model: type[Section], err: Any, where: str) -> ConfigError:
    loc = tuple(p for p in err["loc"] if not isinstance(p, int))
    path, kind, v = ".".join(map(str, loc)), err["type"], err.get("input")
    if kind == "extra_forbidden":
        parent = _field_at(model, loc[:-1]).annotation if loc[:-1] else model
        return UnknownKeyError(str(loc[-1]), where, sorted(parent.model_fields),
                               ".".join(map(str, loc[:-1])))
    if not loc:  # a model validator: a rule across keys
        return ConfigError(f"{where}: {err.get('ctx', {}).get('error', err['msg'])}")
    return ConfigError(f"{where} '{path}' {_reason(_field_at(model, loc), kind, v, err)}")


def _reason(info: Any, kind: str, v: Any, err: Any) -> str:
    """The "must be ..." part of a value error."""
    extra = (info.json_schema_extra or {}) if info is not None else {}
    parts = [f"[{extra['unit']}]" if extra.get("unit") else "", extra.get("note", "")]
    why = f" ({'; '.join(p for p in parts if p)})" if any(parts) else ""
    is_int = info is not None and info.annotation is int
    lo = _bound(info, "ge")
    if kind == "number_type":
        return f"must be a number, got {v!r} ({type(v).__name__})"
    if kind == "finite_number":
        return f"must be finite, got {float(v)!r}"
    if kind == "int_type":
        return f"must be an integer >= {lo}, got {v!r}" if lo is not None else \
            f"must be an integer, got {v!r}"
    if kind in ("greater_than", "greater_than_equal", "less_than_equal"):
        op, bound = {"greater_than": (">", "gt"), "greater_than_equal": (">=", "ge"),
                     "less_than_equal": ("<=", "le")}[kind]
        b, tail = err["ctx"][bound], why if kind == "less_than_equal" else ""
        if is_int:
            return f"must be an integer {op} {b}{tail}, got {v!r}"
        return f"must be {op} {b:g}{tail}, got {float(v)!r}"
    if kind == "bool_type":
        return f"must be true or false, got {v!r}"
    if kind == "literal_error":
        return f"must be one of {get_args(info.annotation)}, got {v!r}"
    if kind == "value_error":
        return str(err["ctx"]["error"])
    return f"{err['msg'][:1].lower()}{err['msg'][1:]}, got {v!r}"


def key_table(model: type[Section], prefix: str = "") -> list[str]:
    """Markdown rows ``| key | default | range | description |`` of a model, nested dotted."""
    rows = []
    for name, info in model.model_fields.items():
        ann, dotted = info.annotation, f"{prefix}{name}"
        if isinstance(ann, type) and issubclass(ann, Section):
            rows += key_table(ann, f"{dotted}.")
            continue
        default = info.get_default(call_default_factory=True)
        text = (info.description or "").replace("|", "\\|")
        rows.append(f"| `{dotted}` | `{_show(default)}` | {_range(info)} | {text} |")
    return rows


def _show(v: Any) -> str:
    import json

    return json.dumps(v.model_dump() if isinstance(v, BaseModel) else v)


def _range(info: Any) -> str:
    choices = get_args(info.annotation) if typing.get_origin(info.annotation) is \
        typing.Literal else ()
    if choices:
        return " \\| ".join(f"`{c!r}`".replace("'", '"') for c in choices)
    lo = _bound(info, "ge")
    gt = _bound(info, "gt")
    hi = _bound(info, "le")
    low = f"≥ {_num(lo)}" if lo is not None else (f"> {_num(gt)}" if gt is not None else "")
    high = f"≤ {_num(hi)}" if hi is not None else ""
    return ", ".join(p for p in (low, high) if p)


def _num(x: float) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"
