"""A small ABAQUS ``.inp`` keyword parser that remembers line numbers.

Rules followed (ABAQUS Analysis User's Guide, "Input syntax rules"):
- a line starting ``**`` is a comment; a line starting ``*`` is a keyword line;
  any other non-blank line is a data line of comma-separated fields;
- keywords and parameter names are case-insensitive and blanks in them do not
  matter (``*CAP PLASTICITY`` = ``*cap plasticity``); parameter values keep their text;
- a keyword line ending in a comma continues on the next line;
- a field left blank (``1., , 3.``) is empty; a trailing comma adds no field;
- numbers may use a Fortran ``D`` exponent (``1.5D3``).

``*INCLUDE`` is not followed (an error names its line).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path


class DeckError(ValueError):
    """A malformed or unsupported deck; the message starts with ``file:line:``."""


@dataclass(frozen=True)
class DataLine:
    line: int                 # 1-based line number
    fields: tuple[str, ...]   # stripped text of each field ('' when blank)


@dataclass(frozen=True)
class Keyword:
    name: str                 # upper case, single blanks: "CAP PLASTICITY"
    params: dict              # upper-case name -> value text ('' for a bare flag)
    line: int                 # line number of the keyword line
    data: tuple[DataLine, ...] = field(default=())


@dataclass(frozen=True)
class Deck:
    source: str
    keywords: tuple[Keyword, ...]
    comments: tuple[tuple[int, str], ...]   # (line, text after '**')
    n_lines: int = 0                        # lines in the text
    last_data_line: int = 0                 # line number of the last data line (0: none)
    unterminated: bool = False              # the text ends in a data line without a line end

    def error(self, line: int, message: str) -> DeckError:
        return DeckError(f"{self.source}:{line}: {message}")


def _norm(name: str) -> str:
    return " ".join(name.upper().split())


def _keyword(text: str, line: int, source: str) -> Keyword:
    parts = [p.strip() for p in text[1:].split(",")]
    name = _norm(parts[0])
    if not name:
        raise DeckError(f"{source}:{line}: a keyword line needs a keyword after '*'")
    params = {}
    for part in parts[1:]:
        if not part:
            continue
        key, _, value = part.partition("=")
        params[_norm(key)] = value.strip()
    return Keyword(name, params, line)


def parse_deck(text: str, source: str = "<deck>") -> Deck:
    """Split a deck into keywords with their data lines; comments kept apart."""
    keywords: list[Keyword] = []
    comments: list[tuple[int, str]] = []
    pending: tuple[int, str] | None = None   # a keyword line being continued
    data: list[DataLine] = []

    def close():
        if keywords and data:
            k = keywords[-1]
            keywords[-1] = Keyword(k.name, k.params, k.line, tuple(data))
        data.clear()

    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if pending is not None:
            if line.startswith("**"):
                comments.append((number, line[2:].strip()))
                continue
            start, acc = pending
            acc += line
            if acc.rstrip().endswith(","):
                pending = (start, acc)
                continue
            pending = None
            keywords.append(_keyword(acc, start, source))
            continue
        if not line:
            continue
        if line.startswith("**"):
            comments.append((number, line[2:].strip()))
            continue
        if line.startswith("*"):
            close()
            if line.endswith(","):
                pending = (number, line)
                continue
            kw = _keyword(line, number, source)
            if kw.name == "INCLUDE":
                raise DeckError(f"{source}:{number}: *INCLUDE is not followed; paste the included"
                                f" material keywords into the deck ({kw.params.get('INPUT', '')})")
            keywords.append(kw)
            continue
        if not keywords:
            raise DeckError(f"{source}:{number}: data line before any keyword")
        fields = [f.strip() for f in line.split(",")]
        if len(fields) > 1 and fields[-1] == "":
            fields.pop()  # trailing comma
        data.append(DataLine(number, tuple(fields)))
    if pending is not None:
        raise DeckError(f"{source}:{pending[0]}: keyword line ends with ',' but the deck ends")
    close()
    lines = text.splitlines()
    last_data = max((d.line for k in keywords for d in k.data), default=0)
    unterminated = bool(lines) and not text.endswith(("\n", "\r")) and last_data == len(lines)
    return Deck(source, tuple(keywords), tuple(comments), len(lines), last_data, unterminated)


def read_deck(path: str | Path) -> Deck:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise DeckError(f"{path}: cannot read deck ({exc.strerror})") from None
    return parse_deck(text, str(path))


_FORTRAN_D = re.compile(r"(?<=[0-9.])[dD](?=[+-]?[0-9])")


def number(deck: Deck, line: int, text: str, what: str) -> float:
    """A data field as a float; the error names the line and the field."""
    try:
        return float(_FORTRAN_D.sub("e", text))
    except ValueError:
        raise deck.error(line, f"{what} must be a number (got {text!r})") from None


def integer_param(deck: Deck, kw: Keyword, name: str, default: int) -> int:
    text = kw.params.get(name)
    if text is None:
        return default
    try:
        return int(text)
    except ValueError:
        raise deck.error(kw.line, f"*{kw.name}: {name}={text!r} must be an integer") from None
