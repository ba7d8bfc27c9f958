"""Checks of single setting values, each refusing a bad one with a :class:`ConfigError` that names the
key, the value and what is expected (``model.lr=-1.0: expected a finite number > 0``), and the
nearest of a list of known names (for a typo).  The layers' own setting checks are built from these."""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable

from acopfbench.core.errors import ConfigError


def nearest(name: str, known: Iterable[str]) -> str | None:
    """The known name closest to ``name`` (``difflib``'s ratio), or None where none is close.  A
    dotted key is matched by its last part among the known keys under the same head first
    (``data.n_sampels`` finds ``data.n_samples``), then whole (ratio at least 0.8)."""
    known = list(known)
    head, _, last = name.rpartition(".")
    if head:
        same_head = [k.rpartition(".")[2] for k in known if k.rpartition(".")[0] == head]
        hit = difflib.get_close_matches(last, same_head, n=1, cutoff=0.6)
        if hit:
            return f"{head}.{hit[0]}"
        hit = difflib.get_close_matches(name, known, n=1, cutoff=0.8)
    else:
        hit = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
    return hit[0] if hit else None


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """`` (did you mean <name>?)`` for a refused choice (``difflib``'s closest, ratio at least
    0.6), or nothing where none is close."""
    hit = difflib.get_close_matches(str(name), list(known), n=1)
    return f" (did you mean {hit[0]}?)" if hit else ""


def nearest_hint(name: str, known: Iterable[str]) -> str:
    """`` (nearest: <name>)`` for a message, or nothing where no known name is close."""
    hit = nearest(name, known)
    return f" (nearest: {hit})" if hit else ""


def choice(key: str, value, options: Iterable) -> None:
    """``value`` is one of ``options``."""
    options = list(options)
    if not any(value == o and type(value) is type(o) for o in options):
        shown = ", ".join(str(o) for o in options)
        hint = nearest_hint(str(value), [str(o) for o in options]) if isinstance(value, str) else ""
        raise ConfigError(f"{key}={value!r}: expected one of {shown}{hint}")


def boolean(key: str, value) -> None:
    if not isinstance(value, bool):
        raise ConfigError(f"{key}={value!r}: expected true or false")


def integer(key: str, value, lo: int | None = None, hi: int | None = None, none_ok: bool = False) -> None:
    """``value`` is an integer in [lo, hi] (None allowed where ``none_ok``)."""
    if value is None and none_ok:
        return
    ok = isinstance(value, int) and not isinstance(value, bool)
    ok = ok and (lo is None or value >= lo) and (hi is None or value <= hi)
    if not ok:
        raise ConfigError(f"{key}={value!r}: expected {_range('an integer', lo, hi, False, False)}")


def number(key: str, value, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
           hi_open: bool = False, none_ok: bool = False) -> None:
    """``value`` is a finite number in the interval from ``lo`` to ``hi`` (open at an end where
    ``lo_open`` / ``hi_open``; None allowed where ``none_ok``)."""
    if value is None and none_ok:
        return
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value < hi if hi_open else value <= hi
    if not ok:
        raise ConfigError(f"{key}={value!r}: expected {_range('a finite number', lo, hi, lo_open, hi_open)}")


def _range(what: str, lo, hi, lo_open: bool, hi_open: bool) -> str:
    if lo is not None and hi is not None:
        return f"{what} in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{what} {'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"{what} {'<' if hi_open else '<='} {hi:g}"
    return what
