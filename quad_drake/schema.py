"""Declared inputs: each field's type, default, unit, bounds and meaning in one place
(docs/decisions.md, "Inputs are data").

A frozen dataclass declares its file fields with :func:`setting`; :func:`read` reads them from
a TOML table generically (types, bounds, defaults, unknown keys), :func:`field_rows` documents
them (``docs/mission-files.md`` is generated from it), and :func:`cli_type` gives an argparse
option the same bounds, stated in its ``--help``. :func:`load_toml` refuses a file too large
or nested too deep *before* parsing it (one bounded reader for every input file). Every problem is reported through the caller's error
type, as one line naming the field path and, where known, the line.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import errno
import math
import numbers
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, NoReturn, Union

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

MAX_FILE_BYTES = 1_000_000
"""An input file larger than this is refused unread (the repository's largest is ~3 kB)."""
MAX_NESTING = 8
"""Arrays and tables nested deeper than this, or dotted keys of more parts, are refused before
parsing (the schemas need 3)."""
MAX_NUMBER_CHARS = 100
"""A number written with more characters is refused before parsing (a float needs under 30;
Python refuses integers of more than 4300 digits, and 1 followed by 400 zeros overflows a float)."""

REQUIRED = dataclasses.MISSING
"""The default of a setting that a file must give."""

KeyPath = tuple[Union[str, int], ...]


def fmt(value: float) -> str:
    """A number as people write it, and exactly: ``6``, ``0.25``, ``600.0001``, ``4294967295``,
    ``1e+20`` (the shortest text that reads back as the same float; never a numpy repr)."""
    value = float(value)
    if value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


def fmt_vector(values) -> str:
    """``(6, 0, -2.5)``: numbers as :func:`fmt` writes them."""
    return "(" + ", ".join(fmt(v) for v in values) + ")"


@dataclass(frozen=True)
class Range:
    """A closed or open numeric interval, with its unit for messages and documentation."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""

    def problem(self, value: float) -> str | None:
        """Why ``value`` is outside (or not finite), or None."""
        if not math.isfinite(value):
            return f"must be a finite number, got {value}"
        below = self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo)
        above = self.hi is not None and (value >= self.hi if self.hi_open else value > self.hi)
        if below or above:
            return f"must be {self}, got {fmt(value)}"
        return None

    def require(self, value: float, name: str, error: type[Exception] = ValueError) -> None:
        """Raise ``error("<name> must be …, got …")`` when ``value`` is outside."""
        problem = self.problem(value)
        if problem:
            raise error(f"{name} {problem}")

    def __str__(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        if self.lo is not None and self.hi is not None:
            left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
            return f"in {left}{fmt(self.lo)}, {fmt(self.hi)}{right}{unit}"
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {fmt(self.lo)}{unit}"
        if self.hi is not None:
            return f"{'<' if self.hi_open else '<='} {fmt(self.hi)}{unit}"
        return "any finite number"


def number(value: Any, name: str, bounds: Range | None = None, error: type[Exception] = ValueError) -> float:
    """``value`` as a float when it is a real number (not a bool or a string), finite and within
    ``bounds``; else a one-line ``error`` naming ``name``. With :func:`integer`, :func:`flag` and
    :func:`numbers_of`, the one check of what the Python API is given (constructors and options),
    so nothing malformed reaches Drake."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise error(f"{name} must be a number, got {show_value(value)}")
    value = float(value)
    (bounds or Range()).require(value, name, error)
    return value


def integer(value: Any, name: str, bounds: Range | None = None, error: type[Exception] = ValueError) -> int:
    """``value`` when it is an integer (not a bool) within ``bounds``; else a one-line ``error``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise error(f"{name} must be an integer, got {show_value(value)}")
    (bounds or Range()).require(value, name, error)
    return int(value)


def flag(value: Any, name: str, error: type[Exception] = ValueError) -> bool:
    """``value`` when it is a bool; else a one-line ``error``."""
    if not isinstance(value, bool):
        raise error(f"{name} must be True or False, got {show_value(value)}")
    return value


def numbers_of(value: Any, name: str, length: int, bounds: Range | None = None,
               error: type[Exception] = ValueError) -> tuple[float, ...]:
    """``value`` as ``length`` floats, each checked by :func:`number`; else a one-line ``error``
    naming ``name`` (and the index of a bad entry)."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise error(f"{name} must be {length} numbers, got {show_value(value)}")
    if len(value) != length:
        raise error(f"{name} must be {length} numbers, got {len(value)}")
    return tuple(number(v, f"{name}[{i}]", bounds, error) for i, v in enumerate(value))


def show_value(value: Any) -> str:
    """A short repr for a message (at most 60 characters)."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def closed(lo: float, hi: float, unit: str = "") -> Range:
    return Range(lo, hi, unit=unit)


def positive(hi: float, unit: str = "") -> Range:
    """``(0, hi]``."""
    return Range(0.0, hi, lo_open=True, unit=unit)


def symmetric(limit: float, unit: str = "") -> Range:
    """``[-limit, limit]``."""
    return Range(-limit, limit, unit=unit)


@dataclass(frozen=True)
class Setting:
    """How one dataclass field is written in a file (the ``metadata["setting"]`` of the field)."""

    kind: str
    """``number``, ``integer``, ``vector``, ``matrix``, ``choice``, ``line`` or ``flag``."""
    doc: str
    range: Range | None = None
    length: int | None = None
    """Numbers per vector (or per matrix row)."""
    rows: tuple[int, int] | None = None
    """Allowed numbers of matrix rows, ``(min, max)``."""
    choices: tuple[str, ...] = ()
    key: str | None = None
    """The file's key when it differs from the attribute (``attitude_deg`` for ``attitude``)."""
    convert: Callable[[Any], Any] | None = None
    """From the file's unit to the stored one (degrees to radians)."""
    max_length: int = 200
    """Characters a ``line`` may hold."""

    def read(self, table: Table, key: str) -> Any:
        return _READERS[self.kind](self, table, key)

    def type_text(self) -> str:
        """The field's type as ``docs/mission-files.md`` writes it."""
        if self.kind == "vector":
            return f"{self.length} numbers"
        if self.kind == "matrix":
            return f"{self.rows[0]}–{self.rows[1]} rows of {self.length} numbers"
        if self.kind == "choice":
            return " \\| ".join(f"`{c}`" for c in self.choices)
        return {"line": "string (one line)", "flag": "boolean"}.get(self.kind, self.kind)


def setting(default: Any = REQUIRED, *, kind: str, doc: str, **spec) -> Any:
    """A dataclass field read from files as :class:`Setting` (``kind``, ``doc`` and ``spec``)
    says, with ``default`` (:data:`REQUIRED`: the file must give it)."""
    return dataclasses.field(default=default, metadata={"setting": Setting(kind, doc, **spec)})


def setting_like(cls, name: str, default: Any = REQUIRED, *, doc: str, kind: str | None = None) -> Any:
    """A field read with the bounds (range, choices) of ``cls``'s setting ``name`` — one
    definition for one quantity wherever it is given (a sweep parameter as the mission field it
    replaces); ``kind`` reads one number of a vector setting."""
    s = next(s for f, s in settings(cls) if f.name == name)
    return setting(default, kind=kind or s.kind, doc=doc, range=s.range, choices=s.choices)


def settings(cls) -> list[tuple[dataclasses.Field, Setting]]:
    """The declared settings of dataclass ``cls``, in declaration order."""
    return [(f, f.metadata["setting"]) for f in dataclasses.fields(cls) if "setting" in f.metadata]


def file_key(f: dataclasses.Field, s: Setting) -> str:
    return s.key or f.name


# --------------------------------------------------------------------------------------------
# The file being read


def path_text(path: KeyPath) -> str:
    """``obstacles[1].radius`` (0-based indices)."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def toml_type(value: Any) -> str:
    names = {bool: "boolean", int: "integer", float: "float", str: "string", list: "array", dict: "table"}
    return names.get(type(value), "date/time")


def show(value: Any) -> str:
    text = str(value).lower() if isinstance(value, bool) else repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


class Document:
    """A file being read: its text (for line numbers) and the caller's error type,
    ``make_error(field path, problem, line)``."""

    def __init__(self, text: str, make_error: Callable[[str, str, int | None], Exception]):
        self.lines = text.splitlines()
        self.make_error = make_error

    def error(self, path: KeyPath, problem: str) -> Exception:
        return self.make_error(path_text(path) or "<root>", problem, self.line_of(path))

    def line_of(self, path: KeyPath) -> int | None:
        """Best-effort line of ``path``: the key's line, else its table's header line (string
        operations only, linear in the text: no regular expression that could backtrack)."""
        best, best_len = None, 0
        prefix: KeyPath = ()
        counts: dict[tuple, int] = {}
        for number, raw in enumerate(self.lines, start=1):
            line = raw.strip()
            if line.startswith("[["):
                name = _key_parts(line[2:].partition("]]")[0]) if "]]" in line else None
                if name is None:
                    continue
                counts[name] = counts.get(name, -1) + 1
                prefix = (*name, counts[name])
                candidates = [prefix, name]
            elif line.startswith("["):
                name = _key_parts(line[1:].partition("]")[0]) if "]" in line else None
                if name is None:
                    continue
                prefix = name
                candidates = [prefix]
            elif "=" in line and (key := _key_parts(line.partition("=")[0])) is not None:
                candidates = [(*prefix, *key)]
            else:
                continue
            for candidate in candidates:
                n = len(candidate)
                if n > best_len and tuple(path[:n]) == candidate:
                    best, best_len = number, n
        return best


def _key_parts(text: str) -> tuple[str, ...] | None:
    """``("a", "b")`` of a bare dotted key ``a . b``, else None."""
    parts = tuple(part.strip() for part in text.split("."))
    return parts if all(part and _BARE_KEY.issuperset(part) for part in parts) else None


_BARE_KEY = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-")


class Table:
    """A TOML table being read, with its path for messages."""

    def __init__(self, document: Document, data: dict, path: KeyPath = ()):
        self.document, self.data, self.path = document, data, path

    def fail(self, key: str | int | None, problem: str) -> NoReturn:
        raise self.document.error(self.path if key is None else (*self.path, key), problem)

    def has(self, key: str) -> bool:
        return key in self.data

    def table(self, key: str) -> Table | None:
        """The sub-table ``key``, or None when absent."""
        if key not in self.data:
            return None
        value = self.data[key]
        if not isinstance(value, dict):
            self.fail(key, f"expected a table, got {toml_type(value)}")
        return Table(self.document, value, (*self.path, key))

    def tables(self, key: str, max_items: int) -> list[Table]:
        """The array of tables ``key`` (``[[key]]``; at most ``max_items``), empty when absent."""
        value = self.data.get(key, [])
        if not isinstance(value, list):
            self.fail(key, f"expected an array of tables ([[{key}]]), got {toml_type(value)}")
        if len(value) > max_items:
            self.fail(key, f"at most {max_items} [[{key}]] tables, got {len(value)}")
        out = []
        for index, item in enumerate(value):
            if not isinstance(item, dict):
                self.fail(key, f"item {index} should be a table, got {toml_type(item)}")
            out.append(Table(self.document, item, (*self.path, key, index)))
        return out

    def items(self, key: str) -> Table:
        """The array at ``key`` as a table indexed 0, 1, ... (for element paths)."""
        return Table(self.document, dict(enumerate(self.data[key])), (*self.path, key))

    def check_keys(self, allowed, where: str = "") -> None:
        """Reject keys outside ``allowed``, naming them and the allowed ones."""
        for key in self.data:
            if key not in allowed:
                close = difflib.get_close_matches(str(key), list(allowed), n=1)
                hint = f"did you mean {close[0]!r}? " if close else ""
                self.fail(key, f"unknown key {key!r}{where}; {hint}allowed: {', '.join(allowed)}")


def read(table: Table | None, cls, *, only: tuple[str, ...] | None = None, required: tuple[str, ...] = (),
         defaults: dict[str, Any] | None = None, extra: tuple[str, ...] = (), where: str = "") -> dict[str, Any]:
    """The settings of dataclass ``cls`` read from ``table`` (None: all defaults), by attribute.

    ``only``: the attributes this table may hold (default: all settings); ``required``: those
    it must give although they have a default; ``defaults``: what a file leaving one out gets
    instead of the dataclass's default (or although it has none); ``extra``: other keys the
    caller reads itself. Any other key is refused, naming the allowed ones.
    """
    defaults = defaults or {}
    chosen = [(f, s) for f, s in settings(cls) if only is None or f.name in only]
    if table is None:
        table = Table(Document("", lambda field, problem, line: ValueError(f"{field}: {problem}")), {}, ())
    table.check_keys([file_key(f, s) for f, s in chosen] + list(extra), where)
    out = {}
    for f, s in chosen:
        key = file_key(f, s)
        if table.has(key):
            value = s.read(table, key)
            out[f.name] = s.convert(value) if s.convert else value
        elif f.name in defaults:
            out[f.name] = defaults[f.name]
        elif f.default is REQUIRED or f.name in required:
            table.fail(key, "missing required field")
        else:
            out[f.name] = f.default
    return out


# --------------------------------------------------------------------------------------------
# Readers: ``reader(setting, table, key)``; they see a value that is present.


def _number(s: Setting, table: Table, key) -> float:
    value = table.data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        table.fail(key, f"expected a number, got {toml_type(value)} {show(value)}")
    if isinstance(value, float) and not math.isfinite(value):
        table.fail(key, f"{value} is not a finite number")
    value = float(value)  # TOML integers are 64-bit: always within float range
    problem = s.range.problem(value) if s.range else None
    if problem:
        table.fail(key, problem)
    return value


def _integer(s: Setting, table: Table, key) -> int:
    value = table.data[key]
    if isinstance(value, bool) or not isinstance(value, int):
        table.fail(key, f"expected an integer, got {toml_type(value)} {show(value)}")
    problem = s.range.problem(value) if s.range else None
    if problem:
        table.fail(key, problem)
    return value


def _vector(s: Setting, table: Table, key) -> tuple[float, ...]:
    value = table.data[key]
    if not isinstance(value, list):
        table.fail(key, f"expected an array of {s.length} numbers, got {toml_type(value)} {show(value)}")
    if len(value) != s.length:
        table.fail(key, f"expected {s.length} numbers, got {len(value)}")
    items = table.items(key)
    return tuple(_number(s, items, i) for i in range(s.length))


def _matrix(s: Setting, table: Table, key) -> tuple[tuple[float, ...], ...]:
    value = table.data[key]
    if not isinstance(value, list):
        table.fail(key, f"expected an array of rows, got {toml_type(value)}")
    low, high = s.rows
    if not low <= len(value) <= high:
        table.fail(key, f"expected {low} to {high} rows, got {len(value)}")
    rows = table.items(key)
    return tuple(_vector(s, rows, i) for i in range(len(value)))


def _choice(s: Setting, table: Table, key) -> str:
    value = _text(table, key)
    if value not in s.choices:
        close = difflib.get_close_matches(value, list(s.choices), n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        table.fail(key, f"unknown value {show(value)}; {hint}allowed: {', '.join(s.choices)}")
    return value


def _text(table: Table, key) -> str:
    value = table.data[key]
    if not isinstance(value, str):
        table.fail(key, f"expected a string, got {toml_type(value)} {show(value)}")
    return value


def _line(s: Setting, table: Table, key) -> str:
    value = _text(table, key).strip()
    if not value or "\n" in value:
        table.fail(key, "must be one non-empty line")
    if len(value) > s.max_length:
        table.fail(key, f"at most {s.max_length} characters, got {len(value)}")
    return value


def _flag(s: Setting, table: Table, key) -> bool:
    value = table.data[key]
    if not isinstance(value, bool):
        table.fail(key, f"expected true or false, got {toml_type(value)} {show(value)}")
    return value


_READERS = {"number": _number, "integer": _integer, "vector": _vector, "matrix": _matrix,
            "choice": _choice, "line": _line, "flag": _flag}


# --------------------------------------------------------------------------------------------
# Files


def load_toml(path: Path, display: str, make_error: Callable[[str, str, int | None], Exception]):
    """``(data, document)`` of the TOML file at ``path``, read by the one bounded reader of
    every input file: a regular file only (a directory, FIFO, device or symbolic-link loop is
    refused, and nothing is read that could block), at most :data:`MAX_FILE_BYTES` read, UTF-8
    text (a leading byte-order mark is skipped), and unparsed when :func:`scan` finds it nested
    deeper than :data:`MAX_NESTING` (brackets or dotted keys) or a number longer than
    :data:`MAX_NUMBER_CHARS` — the cases where the parser itself would take quadratic time or
    memory, recurse past Python's limit or fail on Python's integer-size limit. ``display``
    names the file in messages."""

    def fail(field: str, problem: str, line: int | None = None) -> NoReturn:
        raise make_error(field, problem, line)

    raw = _read_regular(path, lambda problem: fail("<file>", problem))
    try:
        text = raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError:
        fail("<file>", "not a text file (not UTF-8)")
    if "\x00" in text:
        fail("<file>", "not a text file (it holds NUL bytes)")
    shape = scan(text)
    if shape.depth > MAX_NESTING:
        fail("<toml>", f"nested {shape.depth} levels deep; at most {MAX_NESTING}", shape.depth_line)
    if shape.dotted > MAX_NESTING:
        fail("<toml>", f"a dotted key or table name nested {shape.dotted} levels deep; at most {MAX_NESTING}",
             shape.dotted_line)
    if shape.number > MAX_NUMBER_CHARS:
        fail("<toml>", f"a number written with {shape.number} characters; at most {MAX_NUMBER_CHARS}",
             shape.number_line)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        message, at = _split_toml_message(str(exc))
        fail("<toml>", f"syntax error: {message}", at)
    depth = data_depth(data)  # dotted keys inside nested tables add up
    if depth > MAX_NESTING:
        fail("<toml>", f"nested {depth} levels deep; at most {MAX_NESTING}")
    return data, Document(text, make_error)


def _read_regular(path: Path, fail: Callable[[str], NoReturn]) -> bytes:
    """The bytes of ``path`` if it is a regular file of at most :data:`MAX_FILE_BYTES` (opened
    without blocking, checked again once open, read no further than the cap)."""
    try:
        kind = _file_kind(os.stat(path).st_mode)
        if kind is not None:
            fail(f"{kind}, not a regular file")
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as f:
            kind = _file_kind(os.fstat(f.fileno()).st_mode)
            if kind is not None:
                fail(f"{kind}, not a regular file")
            raw = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        fail("no such file")
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            fail("a symbolic link loop, not a regular file")
        fail(f"cannot read: {exc.strerror or exc}")
    if len(raw) > MAX_FILE_BYTES:
        fail(f"more than {MAX_FILE_BYTES} bytes; at most {MAX_FILE_BYTES} are read")
    return raw


def _file_kind(mode: int) -> str | None:
    """What a file that is not a regular one is (``"a directory"``, ``"a FIFO"``, ...), else None."""
    for test, kind in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a device"),
                       (stat.S_ISBLK, "a device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return kind
    return None if stat.S_ISREG(mode) else "not a file"


def data_depth(data) -> int:
    """How deeply tables and arrays nest in parsed ``data`` (iteratively: no recursion limit)."""
    deepest, stack = 0, [(data, 0)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, (dict, list)):
            deepest = max(deepest, depth + 1)
            stack.extend((v, depth + 1) for v in (value.values() if isinstance(value, dict) else value))
    return deepest


@dataclass(frozen=True)
class TextShape:
    """What :func:`scan` measured of a TOML text, outside strings and comments, with the line of each."""

    depth: int
    """Deepest nesting of ``[`` / ``{``."""
    depth_line: int | None
    dotted: int
    """Most parts of one dotted key or table name (``a.b.c``: 3; a float ``1.5`` counts 2)."""
    dotted_line: int | None
    number: int
    """Longest number (digits, and the letters and ``_`` of hex, octal, binary or exponent forms)."""
    number_line: int | None


_SEGMENT_ENDS = frozenset("=,[]{}\n")
_NUMBER_CHARS = frozenset("0123456789abcdefABCDEFxXoO_")


def scan(text: str) -> TextShape:
    """One linear pass over ``text`` (:class:`TextShape`): a bracket count, the dots between
    separators and the length of each number, skipping strings and comments, so a file that
    would make the parser recurse, grow quadratically or overflow is refused before parsing."""
    depth = deepest = dots = most_dots = longest = 0
    where = dots_where = number_where = None
    line, i, n = 1, 0, len(text)
    while i < n:
        c = text[i]
        if c in _SEGMENT_ENDS:
            dots = 0
        if c == "\n":
            line += 1
        elif c == "#":
            while i < n and text[i] != "\n":
                i += 1
            continue
        elif c in "\"'":
            quote = text[i:i + 3] if text[i:i + 3] in ('"""', "'''") else c
            i += len(quote)
            while i < n and not text.startswith(quote, i):
                if text[i] == "\\" and c == '"':
                    i += 1
                elif text[i] == "\n":
                    line += 1
                    if len(quote) == 1:
                        break  # an unterminated one-line string: the parser reports it
                i += 1
            i += len(quote)
            continue
        elif c in "[{":
            depth += 1
            if depth > deepest:
                deepest, where = depth, line
        elif c in "]}":
            depth -= 1
        elif c == ".":
            dots += 1
            if dots + 1 > most_dots:
                most_dots, dots_where = dots + 1, line
        elif c.isdigit() and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            j = i
            while j < n and text[j] in _NUMBER_CHARS:
                j += 1
            if j - i > longest:
                longest, number_where = j - i, line
            i = j
            continue
        i += 1
    return TextShape(deepest, where, most_dots, dots_where, longest, number_where)


def _split_toml_message(message: str) -> tuple[str, int | None]:
    match = re.search(r"\s*\(at line (\d+), column (\d+)\)", message)
    if match is None:
        return message, None
    return f"{message[:match.start()]} at column {match.group(2)}", int(match.group(1))


# --------------------------------------------------------------------------------------------
# Documentation and the command line


def field_rows(cls, defaults: dict[str, str] | None = None) -> list[tuple[str, str, str, str, str, str]]:
    """``(key, type, unit, default, bounds, meaning)`` of each setting of ``cls``;
    ``defaults`` overrides the shown default (e.g. "the mission's duration_s")."""
    rows = []
    for f, s in settings(cls):
        if defaults and f.name in defaults:
            default = defaults[f.name]
        elif f.default is REQUIRED:
            default = "required"
        elif f.default is None:
            default = "—"
        else:
            default = _default_text(f.default, s)
        bounds = str(s.range) if s.range else ("1 line" if s.kind == "line" else "")
        if bounds.startswith("in "):
            bounds = bounds[3:]
        if s.range and s.range.unit and bounds.endswith(" " + s.range.unit):
            bounds = bounds[: -len(s.range.unit) - 1]
        rows.append((file_key(f, s), s.type_text(), s.range.unit if s.range else "", default, bounds, s.doc))
    return rows


def _default_text(value: Any, s: Setting) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, tuple):
        shown = value
        if s.convert is not None:  # stored in radians, written in degrees
            shown = tuple(math.degrees(v) for v in value)
        return "[" + ", ".join(fmt(v) for v in shown) + "]"
    if isinstance(value, float):
        return fmt(math.degrees(value) if s.convert is not None else value)
    return f"`{value}`" if isinstance(value, str) else str(value)


def cli_type(bounds: Range, integer: bool = False) -> Callable[[str], float | int]:
    """An argparse ``type=`` reading a number within ``bounds`` (its message names them)."""

    def parse(text: str):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {'an integer' if integer else 'a number'}, got {text!r}")
        if not integer and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
        problem = bounds.problem(value)
        if problem:
            raise argparse.ArgumentTypeError(problem)
        return value

    parse.__name__ = "integer" if integer else "number"
    return parse
