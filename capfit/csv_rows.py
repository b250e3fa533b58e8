"""Rows of a small measurement CSV (lab-test sheets, press records, photo manifests): one reader for the header,
comment and cell checks, and one number check, each error naming the file, line and column.

(The material-test sheets of :mod:`capfit.reductions.sheets` use pandas and allow positive
numbers only; these sheets allow empty cells in plans and zero where the quantity can be zero.)
"""
from __future__ import annotations

import csv
import math
import re
from pathlib import Path

from solver.validation import in_interval, interval


def read_rows(path, columns, what: str, error, units: str = "", optional=(), extra_ok: bool = False,
              rows_are: str = "rows") -> list[tuple[int, dict]]:
    """[(line, {column: cell text})] of a CSV with the ``columns`` (any order), the ``optional`` ones
    if given ("" where absent) and, with ``extra_ok``, any others (kept); cells may be quoted;
    lines starting with ``#``, blank lines and rows of empty cells (a spreadsheet's ",,,") skipped;
    ``error`` the exception class; ``what`` names the file kind, ``rows_are`` what its rows are (for
    the message of a sheet without any).  Line numbers are the file's."""
    path = Path(path)
    try:
        # utf-8-sig: a spreadsheet's "CSV UTF-8" starts with a byte-order mark, invisible in a message
        text = path.read_bytes().decode("utf-8-sig")
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc})") from None
    except UnicodeDecodeError as exc:
        line = exc.object[:exc.start].count(b"\n") + 1
        raise error(f"{path}, line {line}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x}); save the {what} as "
                    "UTF-8 (a spreadsheet's 'CSV UTF-8')") from None
    lines = [(i, ln) for i, ln in enumerate(text.splitlines(), start=1)
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise error(f"{path}: empty {what}; expected a header {','.join(columns)} and rows")
    header_line, header = lines[0]
    expected = ",".join(columns) + (f" (optional: {','.join(optional)})" if optional else "")
    if "," not in header:
        for sep, name in ((";", "semicolons"), ("\t", "tabs")):
            if sep in header:
                raise error(f"{path}, line {header_line}: the columns are separated by {name}; save the {what} "
                            f"comma-separated with '.' as the decimal point (expected {expected})")
    cols = [c.strip() for c in _cells(header)]
    missing = [c for c in columns if c not in cols]
    unknown = [] if extra_ok else [c for c in cols if c not in columns and c not in optional]
    if missing or unknown:
        problems = [f"missing column(s) {', '.join(missing)}"] if missing else []
        problems += [f"unknown column(s) {', '.join(unknown)}"] if unknown else []
        raise error(f"{path}, line {header_line}: {'; '.join(problems)}; expected {expected} "
                    f"(units are part of the names{': ' + units if units else ''}); the header reads "
                    f"{','.join(cols)}")
    rows = []
    for line, row in lines[1:]:
        cells = [c.strip() for c in _cells(row)]
        if not any(cells):
            continue
        if len(cells) != len(cols):
            raise error(f"{path}, line {line}: {len(cells)} cells, the header has {len(cols)}"
                        + (" (decimal commas? write 3.5, not 3,5)" if len(cells) > len(cols) else ""))
        rec = dict(zip(cols, cells))
        rows.append((line, {**{c: "" for c in optional}, **rec}))
    if not rows:
        raise error(f"{path}: the {what} has a header but no {rows_are}")
    return rows


def _cells(line: str) -> list[str]:
    """The comma-separated cells of one line, double quotes as in any CSV."""
    return next(csv.reader([line]))


#: a plain decimal number, as a spreadsheet writes it (sign, digits, point, exponent); also inf/nan,
#: so that those get the range's message
_DECIMAL = re.compile(r"[+-]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|inf|infinity|nan)", re.IGNORECASE)


def number(rec: dict, col: str, where: str, error, lo: float = 0.0, hi: float = math.inf,
           lo_open: bool = False, empty_ok: bool = False) -> float:
    """The cell ``col`` of row ``rec`` as a finite number in [lo, hi] ((lo, hi] with lo_open); an
    empty cell is NaN when ``empty_ok``.  ``where``: 'FILE, line N' for the message.  A CSV cell is
    text, so it is parsed here; the range is written as in :mod:`solver.validation`."""
    s = rec[col]
    if s == "" and empty_ok:
        return math.nan
    # Python's float() also reads "1_5" as 15 and non-ASCII digits: a CSV number is plain decimal
    if not _DECIMAL.fullmatch(s):
        comma = " (a decimal comma? write it with a point)" if re.fullmatch(r"[+-]?[0-9]*,[0-9]+", s) else ""
        raise error(f"{where}, column {col}: {s!r} is not a number{comma}")
    v = float(s)
    if not math.isfinite(v) or not in_interval(v, lo, hi, lo_open):
        raise error(f"{where}, column {col}: {s} outside {interval(lo, hi, lo_open)}")
    return v
