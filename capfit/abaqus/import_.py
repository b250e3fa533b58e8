"""ABAQUS material keywords -> a material card (``solver.card``).

Read from one ``*Material`` block (the keywords after ``*Material, name=...``
up to the next ``*Material``):

- ``*Elastic`` (TYPE=ISOTROPIC): rows E, nu[, temperature, field 1];
- ``*Cap Plasticity``: rows d, beta, R, ev_pl0, alpha, K[, temperature, field 1];
  ev_pl0 and alpha blank -> 0, K 0 or blank -> 1.0 (the ABAQUS defaults);
- ``*Cap Hardening``: rows pb, ev_pl[, temperature] -> the piecewise-linear table.

``DEPENDENCIES=1`` tables are read with field variable 1 taken as the relative
density (the convention of docs/abaqus.md); each column becomes a density table,
or a constant when all its rows agree.  What a card cannot hold is refused with
the line: more than one field variable, temperature-dependent rows, and, since a
card's ev_pl0, alpha and K are single numbers, rows where they vary.

ABAQUS decks do not carry the fill and theoretical densities: they come from the
``** capfit: fill_density = ...`` comments that :mod:`.export` writes, or from the
caller (the CLI's ``--fill-density`` / ``--theoretical-density``, which win).
"""
from __future__ import annotations

import re

from solver.card import CardError, MaterialCard, load_material

from .parse import Deck, DeckError, Keyword, integer_param, number, read_deck

_META = re.compile(r"^capfit:\s*(fill_density|theoretical_density)\s*=\s*(\S+)")
_ROWS = re.compile(r"^capfit:\s*rows\s*\*([A-Za-z ]+?)\s*=\s*(\d+)\s*$")

CAP_COLUMNS = ("d", "beta", "R", "ev_pl0", "alpha", "K")
ELASTIC_COLUMNS = ("E", "nu")
HARDENING_COLUMNS = ("pb", "ev_pl")


def material_blocks(deck: Deck) -> dict[str, list[Keyword]]:
    """Material name (as written) -> the keywords of its block."""
    blocks: dict[str, list[Keyword]] = {}
    current = None
    for kw in deck.keywords:
        if kw.name == "MATERIAL":
            current = kw.params.get("NAME")
            if not current:
                raise deck.error(kw.line, "*Material needs a NAME parameter")
            blocks[current] = []
        elif current is not None:
            blocks[current].append(kw)
    return blocks


def _table(deck: Deck, kw: Keyword, columns: tuple[str, ...], required: int, blanks: dict) -> list[tuple]:
    """Rows of a keyword as (line, {column: value}, field1 or None); checks column counts."""
    deps = integer_param(deck, kw, "DEPENDENCIES", 0)
    if deps not in (0, 1):
        raise deck.error(kw.line, f"*{kw.name}: DEPENDENCIES={deps} is not supported; only 0 or 1"
                                  " (field variable 1 = relative density)")
    if not kw.data:
        raise deck.error(kw.line, f"*{kw.name} has no data lines")
    width = len(columns) + 1 + deps          # + temperature (+ field variable 1)
    names = ", ".join(columns) + ", temperature" + (", field variable 1" if deps else "")
    rows = []
    for dl in kw.data:
        f = list(dl.fields)
        lo = width if deps else required
        if not lo <= len(f) <= width:
            raise deck.error(dl.line, f"*{kw.name}: expected {lo if lo == width else f'{lo} to {width}'}"
                                      f" fields ({names}), got {len(f)}")
        f += [""] * (width - len(f))
        values = {}
        for col, text in zip(columns, f):
            if text == "":
                if col not in blanks:
                    raise deck.error(dl.line, f"*{kw.name}: {col} must not be blank")
                values[col] = blanks[col]
            else:
                values[col] = number(deck, dl.line, text, f"*{kw.name} {col}")
        temp = f[len(columns)]
        if temp != "":
            values["_temperature"] = number(deck, dl.line, temp, f"*{kw.name} temperature")
        if deps and f[-1] == "":
            raise deck.error(dl.line, f"*{kw.name}: field variable 1 (relative density) must not be blank")
        fv = number(deck, dl.line, f[-1], f"*{kw.name} field variable 1") if deps else None
        rows.append((dl.line, values, fv))
    temps = {r[1].get("_temperature") for r in rows}
    if len(temps) > 1:
        raise deck.error(rows[0][0], f"*{kw.name}: temperature-dependent rows cannot be represented in a card")
    if deps:
        rows.sort(key=lambda r: r[2])
        for a, b in zip(rows, rows[1:]):
            if b[2] == a[2]:
                raise deck.error(b[0], f"*{kw.name}: field variable {b[2]!r} repeats line {a[0]}"
                                       " (one row per relative density)")
    elif len(rows) > 1 and kw.name != "CAP HARDENING":
        raise deck.error(rows[1][0], f"*{kw.name}: several rows without DEPENDENCIES=1")
    return rows


def _column(rows, name):
    """A constant when all rows agree, else {relative_density, value}."""
    values = [r[1][name] for r in rows]
    if all(v == values[0] for v in values):
        return values[0]
    return {"relative_density": [r[2] for r in rows], "value": values}


def _single(deck, kw, rows, name):
    for line, values, _ in rows[1:]:
        if values[name] != rows[0][1][name]:
            raise deck.error(line, f"*{kw.name}: {name} = {values[name]!r} differs from"
                                   f" {rows[0][1][name]!r} on line {rows[0][0]}; a card holds one {name}")
    return rows[0][1][name]


def deck_to_dict(deck: Deck, material: str | None = None, fill_density: float | None = None,
                 theoretical_density: float | None = None, notes: list | None = None) -> dict:
    """The card mapping of one material of a parsed deck (not yet validated); what the import
    cannot check (a table at the end of the file without a stated row count) is added to ``notes``."""
    blocks = material_blocks(deck)
    if not blocks:
        raise DeckError(f"{deck.source}: no *Material in the deck")
    if material is None:
        if len(blocks) > 1:
            raise DeckError(f"{deck.source}: several materials ({', '.join(blocks)}); choose one by name")
        material = next(iter(blocks))
    lookup = {k.upper(): k for k in blocks}
    if material.upper() not in lookup:
        raise DeckError(f"{deck.source}: no material named {material!r} (found {', '.join(blocks)})")
    kws = blocks[lookup[material.upper()]]
    found_notes = check_complete(deck, kws)
    if notes is not None:
        notes += found_notes
    found = {}
    for kw in kws:
        if kw.name in ("ELASTIC", "CAP PLASTICITY", "CAP HARDENING"):
            if kw.name in found:
                raise deck.error(kw.line, f"*{kw.name} given twice for material {material!r}"
                                          f" (first on line {found[kw.name].line})")
            found[kw.name] = kw
    for name in ("ELASTIC", "CAP PLASTICITY", "CAP HARDENING"):
        if name not in found:
            raise DeckError(f"{deck.source}: material {material!r} has no *{name.title()}")
    el = found["ELASTIC"]
    if el.params.get("TYPE", "ISOTROPIC").upper() != "ISOTROPIC":
        raise deck.error(el.line, f"*Elastic, TYPE={el.params['TYPE']} is not supported (ISOTROPIC only)")
    out = {}
    rows = _table(deck, el, ELASTIC_COLUMNS, 2, {})
    out["E"], out["nu"] = _column(rows, "E"), _column(rows, "nu")

    cp = found["CAP PLASTICITY"]
    rows = _table(deck, cp, CAP_COLUMNS, 4, {"ev_pl0": 0.0, "alpha": 0.0, "K": 0.0})
    for line, values, _ in rows:
        if values["K"] == 0.0:
            values["K"] = 1.0        # ABAQUS: K of 0 or blank means 1.0
    for name in ("d", "beta", "R"):
        out[name] = _column(rows, name)
    for name in ("ev_pl0", "alpha", "K"):
        out[name] = _single(deck, cp, rows, name)

    ch = found["CAP HARDENING"]
    if integer_param(deck, ch, "DEPENDENCIES", 0) != 0:
        raise deck.error(ch.line, "*Cap Hardening with DEPENDENCIES cannot be represented in a card")
    rows = _table(deck, ch, HARDENING_COLUMNS, 2, {})
    for a, b in zip(rows, rows[1:]):
        if not (b[1]["pb"] > a[1]["pb"] and b[1]["ev_pl"] > a[1]["ev_pl"]):
            raise deck.error(b[0], f"*Cap Hardening: pb and ev_pl must both increase from line {a[0]}"
                                   f" ({a[1]['pb']!r}, {a[1]['ev_pl']!r}) to ({b[1]['pb']!r}, {b[1]['ev_pl']!r})")
    out["hardening"] = {"pb": [r[1]["pb"] for r in rows], "ev_pl": [r[1]["ev_pl"] for r in rows]}

    meta = {}
    for line, text in deck.comments:
        m = _META.match(text)
        if m:
            meta[m.group(1)] = number(deck, line, m.group(2), m.group(1))
    for key, given in (("fill_density", fill_density), ("theoretical_density", theoretical_density)):
        if given is not None:
            meta[key] = float(given)
        if key not in meta:
            raise DeckError(f"{deck.source}: the deck does not give {key} (ABAQUS decks carry no fill or"
                            f" theoretical density); pass --{key.replace('_', '-')} in g/cm3")
        out[key] = meta[key]
    return out


def check_complete(deck: Deck, kws: list[Keyword]) -> list[str]:
    """Refuse a deck cut short: a table whose row count differs from the one the export's header
    states (``** capfit: rows *Cap Hardening = 51``), or a last line cut off mid-line (no line end).
    Without a stated count a table that runs to the end of the file cannot be told from a complete
    one: the returned notes say so."""
    stated = {}
    for line, text in deck.comments:
        m = _ROWS.match(text)
        if m:
            stated[" ".join(m.group(1).upper().split())] = (int(m.group(2)), line)
    for kw in kws:
        if kw.name in stated:
            n, line = stated[kw.name]
            if len(kw.data) != n:
                last = kw.data[-1].line if kw.data else kw.line
                raise deck.error(last, f"*{kw.name.title()} has {len(kw.data)} rows but line {line} states {n}: "
                                       "the deck is cut short (or was edited); export it again")
    if deck.unterminated:
        raise deck.error(deck.n_lines, "the last line has no line end: the deck looks cut short (a number "
                                       "may be cut); if it is complete, end it with a newline")
    notes = []
    last = max(kws, key=lambda k: k.line)
    if last.data and last.data[-1].line == deck.last_data_line and last.name not in stated:
        notes.append(f"{deck.source}: *{last.name.title()} ({len(last.data)} rows) runs to the end of the file; "
                     "a deck cut there cannot be told from a complete one: check its last row "
                     f"(line {last.data[-1].line})")
    return notes


def import_card(path, material: str | None = None, fill_density: float | None = None,
                theoretical_density: float | None = None, notes: list | None = None) -> MaterialCard:
    """Read a deck and return the validated card; card errors are prefixed with the deck path."""
    deck = read_deck(path)
    data = deck_to_dict(deck, material, fill_density, theoretical_density, notes)
    try:
        return load_material(data, source=f"{deck.source} (imported)")
    except CardError as exc:
        raise DeckError(str(exc)) from None
