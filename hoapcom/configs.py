"""One idiom for every configuration: frozen dataclasses of documented, validated fields.

A configuration class is a frozen dataclass that derives from :class:`Config` and declares
each field with :func:`setting`: its default, its unit, one line of meaning (with its source:
the paper, or "choose" and why) and its allowed range. From that one declaration

- construction validates every field (type, finiteness, range, choices) and raises the class's
  error naming the field, the value and what is allowed (``Config._error``);
- :meth:`Config.to_dict` / :meth:`Config.from_dict` convert to and from plain JSON values,
  nested configurations included, refusing unknown keys with the list of valid ones;
- :func:`field_docs` lists every field with type, unit, default and meaning, for the docs page
  and ``--help``; the class docstring gets the same list (so the API reference shows it).

Cross-field rules go in the class's ``_validate`` method, which runs after the fields'.
Imports nothing but the standard library and numpy, so every package can use it.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import MISSING
from typing import Any, ClassVar, NoReturn

import numpy as np

__all__ = ["Config", "FieldDoc", "field_docs", "setting"]

_REAL = (int, float, np.integer, np.floating)


def setting(
    default: Any = MISSING,
    *,
    doc: str,
    unit: str = "",
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    choices: tuple[Any, ...] | None = None,
    finite: bool = True,
    default_factory: Any = MISSING,
) -> Any:
    """A documented, range-checked dataclass field.

    ``doc``: one line of meaning and source; ``unit``: e.g. ``"m/s"`` (``""``: none);
    ``ge``/``gt``/``le``/``lt``: bounds of a number (of every entry of a tuple); ``choices``:
    the allowed values of a string; ``finite=False`` lets a number be +-inf.
    """
    meta = {"doc": doc, "unit": unit, "ge": ge, "gt": gt, "le": le, "lt": lt, "choices": choices}
    meta["finite"] = finite
    if default_factory is not MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


@dataclasses.dataclass(frozen=True)
class FieldDoc:
    """One field of a configuration, for docs and ``--help``."""

    name: str
    type: str
    unit: str
    default: Any
    doc: str
    allowed: str


class Config:
    """Base of the configuration dataclasses (see the module docstring).

    Subclasses are ``@dataclass(frozen=True)`` and set ``_error`` to their package's
    configuration error (an exception class taking ``(message, field=..., value=...)``).
    """

    _error: ClassVar[type[Exception]] = ValueError

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)

    def __post_init__(self) -> None:
        hints = _hints(type(self))
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = _coerce(type(self), f, hints[f.name], getattr(self, f.name))
            object.__setattr__(self, f.name, value)
        self._validate()

    def _validate(self) -> None:
        """Cross-field rules (subclasses); raise with :meth:`_fail`."""

    @classmethod
    def _fail(cls, name: str, value: object, allowed: str) -> NoReturn:
        raise _error(cls, name, value, allowed)

    # ------------------------------------------------------------------ dicts
    def to_dict(self) -> dict[str, Any]:
        """The fields as plain JSON values (nested configurations as dicts, tuples as lists)."""
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Any:
        """Build from a mapping; missing keys take their defaults, unknown keys are refused."""
        if not isinstance(d, Mapping):
            raise _error(cls, "<section>", d, "a table of fields")
        valid = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
        unknown = sorted(set(d) - set(valid))
        if unknown:
            raise _error(
                cls,
                unknown[0],
                d[unknown[0]],
                f"one of the fields {', '.join(valid)} (unknown: {', '.join(unknown)})",
                what=f"unknown {cls.__name__} field(s) {unknown}; valid fields are {valid}",
            )
        hints = _hints(cls)
        kwargs = {}
        for k, v in d.items():
            sub = _config_class(hints[k])
            kwargs[k] = sub.from_dict(v) if sub is not None and isinstance(v, Mapping) else v
        return cls(**kwargs)

    def replace(self, **changes: Any) -> Any:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]


def field_docs(cls: type) -> list[FieldDoc]:
    """Every field of a configuration class: name, type, unit, default, meaning, range."""
    hints = _hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if f.default is not MISSING:
            default = f.default
        elif f.default_factory is not MISSING:
            default = f.default_factory()
        else:
            default = MISSING
        if isinstance(default, Config):
            default = type(default).__name__ + "()"
        out.append(
            FieldDoc(
                name=f.name,
                type=_type_name(hints[f.name]),
                unit=f.metadata.get("unit", ""),
                default=default,
                doc=f.metadata.get("doc", ""),
                allowed=_allowed(f, hints[f.name]),
            )
        )
    return out


def document(cls: type) -> type:
    """Append the field list to a configuration class's docstring (for the API reference)."""
    rows = [
        f"- ``{d.name}`` ({d.type}{', ' + d.unit if d.unit else ''}; default ``{d.default!r}``): "
        f"{d.doc}"
        for d in field_docs(cls)
    ]
    cls.__doc__ = (
        (cls.__doc__ or "").rstrip() + "\n\n    Fields:\n\n" + "\n".join("    " + r for r in rows)
    )
    return cls


# ---------------------------------------------------------------------- internals
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _config_class(tp: Any) -> type[Config] | None:
    for t in _options(tp):
        if isinstance(t, type) and issubclass(t, Config):
            return t
    return None


def _options(tp: Any) -> tuple[Any, ...]:
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return typing.get_args(tp)
    return (tp,)


def _type_name(tp: Any) -> str:
    names = []
    for t in _options(tp):
        if t is type(None):
            names.append("None")
        elif typing.get_origin(t) is tuple:
            (inner, *_rest) = typing.get_args(t)
            names.append(f"list of {getattr(inner, '__name__', str(inner))}")
        elif typing.get_origin(t) is typing.Literal:
            names.append("str")
        else:
            names.append(getattr(t, "__name__", str(t)))
    return " or ".join(names)


def _allowed(f: dataclasses.Field, tp: Any) -> str:
    m = f.metadata
    parts = []
    if m.get("choices"):
        parts.append("one of " + ", ".join(repr(c) for c in m["choices"]))
    for key, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if m.get(key) is not None:
            parts.append(f"{sym} {m[key]:g}")
    if not parts:
        base = [t for t in _options(tp) if t is not type(None)]
        if base and base[0] in (float,):
            return "a finite number"
        if base and base[0] is bool:
            return "true or false"
        return _type_name(tp)
    return " and ".join(parts)


def _error(cls: type, name: str, value: object, allowed: str, what: str | None = None) -> Exception:
    err = getattr(cls, "_error", ValueError)
    msg = what or f"{cls.__name__}.{name} = {value!r} is out of range: allowed is {allowed}"
    try:
        return err(msg, field=name, value=value)  # type: ignore[call-arg]
    except TypeError:
        return err(msg)


def _coerce(cls: type, f: dataclasses.Field, tp: Any, value: Any) -> Any:
    """The field's value checked against its type and range (numbers coerced to it)."""
    opts = _options(tp)
    if value is None and type(None) in opts:
        return None
    base = [t for t in opts if t is not type(None)]
    t = base[0] if base else tp
    origin = typing.get_origin(t)
    allowed = _allowed(f, tp)
    if isinstance(t, type) and issubclass(t, Config):
        if not isinstance(value, t):
            raise _error(cls, f.name, value, f"a {t.__name__}", f"{cls.__name__}.{f.name} must "
                         f"be a {t.__name__}, got {type(value).__name__}")  # fmt: skip
        return value
    if origin is tuple:
        inner = typing.get_args(t)[0]
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if isinstance(value, int | float) and not isinstance(value, bool) and inner is not str:
            value = (value,)
        if not isinstance(value, list | tuple):
            raise _error(cls, f.name, value, f"a list ({allowed})")
        return tuple(_scalar(cls, f, inner, v, allowed) for v in value)
    if origin is typing.Literal:
        if value not in typing.get_args(t):
            raise _error(cls, f.name, value, "one of " + ", ".join(map(repr, typing.get_args(t))))
        return value
    if t is Any:
        return value
    return _scalar(cls, f, t, value, allowed)


def _scalar(cls: type, f: dataclasses.Field, t: Any, value: Any, allowed: str) -> Any:
    m = f.metadata
    if t is bool:
        if not isinstance(value, bool | np.bool_):
            raise _error(cls, f.name, value, "true or false")
        return bool(value)
    if t is int:
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise _error(cls, f.name, value, f"an integer{_and(allowed)}")
        value = int(value)
    elif t is float:
        if isinstance(value, bool) or not isinstance(value, _REAL):
            raise _error(cls, f.name, value, f"a finite number{_and(allowed)}")
        value = float(value)
        if math.isnan(value) or (m.get("finite", True) and not math.isfinite(value)):
            raise _error(cls, f.name, value, f"a finite number{_and(allowed)}")
    elif t is str:
        if not isinstance(value, str):
            raise _error(cls, f.name, value, f"a string{_and(allowed)}")
        if m.get("choices") and value not in m["choices"]:
            raise _error(cls, f.name, value, allowed)
        return value
    else:
        return value
    lo_ok = (m.get("ge") is None or value >= m["ge"]) and (m.get("gt") is None or value > m["gt"])
    hi_ok = (m.get("le") is None or value <= m["le"]) and (m.get("lt") is None or value < m["lt"])
    if not (lo_ok and hi_ok):
        raise _error(cls, f.name, value, allowed)
    return value


def _and(allowed: str) -> str:
    return "" if allowed in ("a finite number", "int", "float", "str") else f", {allowed}"


def _plain(v: Any) -> Any:
    if isinstance(v, Config):
        return v.to_dict()
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v
