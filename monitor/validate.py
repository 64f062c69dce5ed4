"""The checks of every config dataclass in ``monitor``: each failure names its key.

A frozen dataclass calls these from ``__post_init__`` with its section (``"link"``,
``"pipeline"``, ...) and field names; a bad value raises ``ConfigError`` as
``"<section>.<field>: must be ..., got <value>"``. ``number`` and ``integer`` also store the value
back as a plain ``float`` / ``int`` (numpy scalars and YAML integers included).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Collection

from monitor.errors import ConfigError

__all__ = ["check", "choice", "flag", "integer", "number", "positive", "string"]


def check(cond: bool, key: str, msg: str, value: object) -> None:
    """Raise ``ConfigError("<key>: <msg>, got <value>")`` unless ``cond``."""
    if not cond:
        raise ConfigError(f"{key}: {msg}, got {value!r}")


def _key(section: str, name: str) -> str:
    return f"{section}.{name}" if section else name


def _span(lo: float | None, hi: float | None, lo_open: bool) -> str:
    if hi is None:
        return "" if lo is None else f" {'>' if lo_open else '>='} {lo:g}"
    if lo is None:
        return f" <= {hi:g}"
    return f" in {'(' if lo_open else '['}{lo:g}, {hi:g}]"


def number(
    obj: object,
    section: str,
    *names: str,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
) -> None:
    """Each field a finite real number (not a bool) in ``[lo, hi]`` (``(lo, hi]`` with
    ``lo_open``); stored back as a ``float``."""
    for name in names:
        v = getattr(obj, name)
        ok = isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
        if ok and lo is not None:
            ok = v > lo if lo_open else v >= lo
        if ok and hi is not None:
            ok = v <= hi
        check(ok, _key(section, name), "must be a finite number" + _span(lo, hi, lo_open), v)
        object.__setattr__(obj, name, float(v))


def positive(obj: object, section: str, *names: str) -> None:
    """Each field a finite number > 0."""
    number(obj, section, *names, lo=0.0, lo_open=True)


def integer(
    obj: object, section: str, *names: str, lo: int | None = None, hi: int | None = None
) -> None:
    """Each field an integer (not a bool) in ``[lo, hi]``; stored back as an ``int``."""
    for name in names:
        v = getattr(obj, name)
        ok = isinstance(v, numbers.Integral) and not isinstance(v, bool)
        ok = ok and (lo is None or v >= lo) and (hi is None or v <= hi)
        check(ok, _key(section, name), "must be an integer" + _span(lo, hi, False), v)
        object.__setattr__(obj, name, int(v))


def flag(obj: object, section: str, *names: str) -> None:
    """Each field ``True`` or ``False``."""
    for name in names:
        v = getattr(obj, name)
        check(isinstance(v, bool), _key(section, name), "must be true or false", v)


def string(obj: object, section: str, *names: str) -> None:
    """Each field a string."""
    for name in names:
        v = getattr(obj, name)
        check(isinstance(v, str), _key(section, name), "must be a string", v)


def choice(obj: object, section: str, name: str, options: Collection[object]) -> None:
    """The field one of ``options``."""
    v = getattr(obj, name)
    shown = ", ".join(repr(o) for o in options)
    check(v in options, _key(section, name), f"must be one of {shown}", v)
