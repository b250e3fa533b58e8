"""Checks of values read from an input file (material card, case, loading path, measurement plan).

A :class:`Validator` knows its source (the file name) and the exception class to raise; every
message reads ``SOURCE: key 'KEY.PATH[3]': what is allowed (got what was given)``.

One policy for all inputs:

* a number is an int or a float: not a bool (``true`` is not 1), not text even when it reads
  as a number (YAML already gives numbers; a quoted ``"1.5"`` or YAML 1.1's ``2e5`` is text);
* a number is finite: NaN and infinities are refused;
* a range is an interval, ``[`` ``]`` closed, ``(`` ``)`` open; an infinite end is always
  open: ``(0, inf)``, ``(-inf, 1]``.
"""
from __future__ import annotations

import math
import numbers
from typing import NamedTuple


class Range(NamedTuple):
    """An interval of allowed values, with the unit named in messages."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""


def _bound(x) -> str:
    if isinstance(x, numbers.Integral):
        return str(int(x))
    return f"{x:g}"


def interval(lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False) -> str:
    """The interval as text: ``[0, 1)``, ``(0, inf)`` (an infinite end is open)."""
    left = "(" if lo_open or lo == -math.inf else "["
    right = ")" if hi_open or hi == math.inf else "]"
    return f"{left}{_bound(lo)}, {_bound(hi)}{right}"


def in_interval(v: float, lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False) -> bool:
    """Whether finite ``v`` lies in the interval."""
    return (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)


def key_path(*parts) -> str:
    """``key_path("material", "hardening", "pb", 3)`` is ``material.hardening.pb[3]``."""
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += f".{p}" if out else str(p)
    return out


def is_number(value) -> bool:
    """Whether ``value`` is a real number of the kind an input may give (a bool is not)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _got(value, integer: bool = False) -> str:
    if isinstance(value, str):
        if integer:
            # an integer key takes digits only: 2.0e+5 would be a float
            try:
                digits = int(float(value)) if float(value).is_integer() else None
            except (ValueError, OverflowError):
                digits = None
            return f"got {value!r}, text: write an integer's digits unquoted" + (f", {digits}" if digits is not None else "")
        return f"got {value!r}, text: write numbers unquoted; YAML 1.1 reads 2e5 as text, write 2.0e+5"
    return f"got {value!r}"


def name_value_pairs(items, option: str, error: type[Exception] = ValueError,
                     expected: str = "NAME=VALUE") -> dict[str, str]:
    """``NAME=VALUE`` texts (command-line options such as ``--set R=0.88``) -> {NAME: VALUE text}.

    The name is stripped of spaces; a later item replaces an earlier one of the same name.  An item
    without '=' or without a name raises ``error`` naming ``option``, the item and the ``expected`` form.
    """
    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise error(f"{option} {item!r}: expected {expected}")
        out[name.strip()] = value
    return out


class Validator:
    """Checks of one input file's values; each failure raises ``error`` naming the file and key."""

    def __init__(self, source: str, error: type[Exception] = ValueError):
        self.src, self.error = source, error

    def fail(self, key: str, msg: str):
        raise self.error(f"{self.src}: key '{key}': {msg}")

    # ---- scalars ------------------------------------------------------------
    def number(self, key, value, lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False, unit="",
               note="") -> float:
        """A finite number in the interval; ``unit`` and ``note`` (e.g. why the bound) go into messages."""
        rng = interval(lo, hi, lo_open, hi_open)
        tail = (f" {unit}" if unit else "") + (f" {note}" if note else "")
        if not is_number(value) or not math.isfinite(value):
            bounded = lo != -math.inf or hi != math.inf
            where = f" in {rng}" if bounded else (" in" if unit else "")
            self.fail(key, f"must be a finite number{where}{tail} ({_got(value)})")
        v = float(value)
        if not in_interval(v, lo, hi, lo_open, hi_open):
            self.fail(key, f"must lie in {rng}{tail} (got {v:g})")
        return v

    def integer(self, key, value, lo=-math.inf, hi=math.inf) -> int:
        """An integer in [lo, hi] (a float such as 2.0 is not one: YAML writes integers without a point)."""
        rng = interval(lo, hi)
        if not isinstance(value, numbers.Integral) or isinstance(value, bool):
            self.fail(key, f"must be an integer in {rng} ({_got(value, integer=True)})")
        if not lo <= value <= hi:
            self.fail(key, f"must lie in {rng} (got {value})")
        return int(value)

    def boolean(self, key, value) -> bool:
        if not isinstance(value, bool):
            self.fail(key, f"must be true or false (got {value!r})")
        return value

    def one_of(self, key, value, allowed):
        if value not in allowed:
            self.fail(key, f"must be one of {', '.join(map(str, allowed))} (got {value!r})")
        return value

    # ---- containers ---------------------------------------------------------
    def mapping(self, key, value, allowed, what="") -> dict:
        """A mapping whose keys are among ``allowed``; ``what`` names what it is, for messages."""
        if not isinstance(value, dict):
            self.fail(key, f"must be {what + ': ' if what else ''}a mapping with keys {', '.join(allowed)} "
                           f"(got {value!r})")
        unknown = sorted(set(value) - set(allowed), key=str)
        if unknown:
            self.fail(key_path(key, str(unknown[0])), f"unknown key; allowed keys are {', '.join(allowed)}")
        return value

    def pair(self, key, value, unit="", increasing=False, names=("low", "high")) -> tuple[float, float]:
        """Two finite numbers ``[a, b]``; with ``increasing``, b > a."""
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            self.fail(key, f"must be a pair [{names[0]}, {names[1]}] of numbers{' in ' + unit if unit else ''} "
                           f"(got {value!r})")
        a, b = (self.number(key_path(key, i), v, unit=unit) for i, v in enumerate(value))
        if increasing and not b > a:
            self.fail(key, f"needs {names[1]} > {names[0]} (got [{a:g}, {b:g}])")
        return a, b

    def sequence(self, key, value, rng: Range = Range(), min_len=1) -> list[float]:
        """A list of at least ``min_len`` numbers, each in ``rng`` (its elements named ``key[i]``)."""
        if not isinstance(value, (list, tuple)) or len(value) < min_len:
            self.fail(key, f"must be a list of at least {min_len} numbers (got {value!r})")
        return [self.number(key_path(key, i), v, *rng) for i, v in enumerate(value)]

    def increasing(self, key, values):
        if any(b <= a for a, b in zip(values, values[1:])):
            self.fail(key, f"must be strictly increasing (got {list(values)})")

    def table(self, key, value, xkey, ykey, x: Range = Range(), y: Range = Range(), min_len=1):
        """(x, y) tuples of a mapping ``{xkey: [...], ykey: [...]}`` of equal lengths, x strictly increasing."""
        value = self.mapping(key, value, (xkey, ykey))
        for k in (xkey, ykey):
            if k not in value:
                self.fail(key_path(key, k), "is required")
        xs = self.sequence(key_path(key, xkey), value[xkey], x, min_len)
        ys = self.sequence(key_path(key, ykey), value[ykey], y, min_len)
        if len(xs) != len(ys):
            self.fail(key, f"{xkey} and {ykey} must have equal length ({len(xs)} != {len(ys)})")
        self.increasing(key_path(key, xkey), xs)
        return tuple(xs), tuple(ys)
