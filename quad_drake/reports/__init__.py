"""Written studies and files for people: chapter reports, planner comparisons, plan outputs.

A chapter report is a :class:`Record` of typed study results, each of which renders its own
markdown rows; :func:`write_report_files` writes its JSON and the markdown rendered from that JSON.
"""

from __future__ import annotations

import types
import typing
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from pathlib import Path

from quad_drake.atomic import json_safe, prune_outputs, write_atomic, write_json_atomic


def optional(default=None):
    """A :class:`Record` field that a result has only sometimes: left out of ``to_json()`` when
    None (e.g. a plan's sampled numbers when the planner returned no reference)."""
    return field(default=default, metadata={"optional": True})


def flat(default=MISSING):
    """A :class:`Record` field whose JSON keys sit in the record's own (a nested record, left out
    when None, or a dict of keys defined elsewhere, e.g. a sweep function's metrics)."""
    return field(default=default, metadata={"flat": True})


@dataclass(frozen=True)
class Record:
    """A report's result: ``to_json()`` is its fields in order, JSON-safe (numpy to Python, NaN
    and inf to None; nested results by their own ``to_json()``; :func:`optional` fields left out
    when None), and ``from_json()`` builds it back from that form, by the fields' types."""

    def to_json(self) -> dict:
        data = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.metadata.get("flat"):
                data |= {} if value is None else _json(value)
            elif value is not None or not f.metadata.get("optional"):
                data[f.name] = _json(value)
        return data

    @classmethod
    def from_json(cls, data: dict):
        return load(cls, data)


def _json(value):
    if hasattr(value, "to_json"):  # a Record, or an analysis result (e.g. MarginCase)
        return json_safe(value.to_json())
    if isinstance(value, dict):
        return {str(k): _json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json(v) for v in value]
    return json_safe(value)


def load(cls, data: dict):
    """The dataclass ``cls`` from its JSON form ``data``: each field read by its type (nested
    dataclasses, ``tuple[X, ...]``, ``dict[str, X]``, ``X | None``); fields absent take their
    defaults."""
    hints = typing.get_type_hints(cls)
    own = {f.name for f in fields(cls) if not f.metadata.get("flat")}
    values = {}
    for f in fields(cls):
        if f.metadata.get("flat"):
            hint = _strip_none(hints[f.name])
            if is_dataclass(hint):
                keys = {g.name for g in fields(hint)}
                part = {k: v for k, v in data.items() if k in keys}
                values[f.name] = _load(hint, part) if part else None
            else:
                values[f.name] = {k: v for k, v in data.items() if k not in own}
        elif f.name in data:
            values[f.name] = _load(hints[f.name], data[f.name])
    return cls(**values)


def _strip_none(hint):
    """``X`` of ``X | None``."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return next(a for a in typing.get_args(hint) if a is not type(None))
    return hint


def _load(hint, value):
    if value is None:
        return None
    hint = _strip_none(hint)
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if is_dataclass(hint):
        return hint.from_json(value) if hasattr(hint, "from_json") else load(hint, value)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_load(args[0], v) for v in value)
        return tuple(_load(a, v) for a, v in zip(args, value))
    if origin is dict:
        return {k: _load(args[1], v) for k, v in value.items()}
    return value


def report_command(chapter: int, mode: str) -> str:
    """The command that writes chapter ``chapter``'s report in ``mode`` (``quick`` or ``full``)."""
    return f"quad-drake report --chapter {chapter}" + (" --quick" if mode == "quick" else "")


class Report(typing.Protocol):
    """What :func:`write_report_files` writes: a :class:`Record` that renders as markdown."""

    def to_json(self) -> dict: ...

    @classmethod
    def from_json(cls, data: dict) -> Report: ...

    def markdown(self) -> str: ...


def write_report_files(out: Path, name: str, report: Report, figures: list[str] | None = None) -> Path:
    """Write ``report`` as ``<name>.json`` (its ``to_json()``) and ``<name>.md`` (the markdown of
    the report read back from that JSON, so the .md is exactly what the .json renders to)
    atomically into ``out``, after removing the figures in ``out/<name>/`` that an earlier report
    wrote and ``figures`` no longer lists (e.g. a re-plan figure of a flight that no longer
    re-plans; a file the report did not write is kept, :func:`quad_drake.atomic.prune_outputs`).
    Returns the markdown's path. ``figures`` None: the report keeps no figure folder (its figures
    sit in ``out`` under fixed names)."""
    if figures is not None:
        prune_outputs(out / name, figures, f"the {name} report")
    data = report.to_json()
    text = type(report).from_json(data).markdown()
    write_json_atomic(out / f"{name}.json", data, indent=1)
    path = out / f"{name}.md"
    write_atomic(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    return path
