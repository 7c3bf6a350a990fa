"""Sweep specs: the runs of a parameter sweep of a flat, picklable function (e.g. robustness
sweeps, section 4.2.4), read and checked before anything runs (:mod:`quad_drake.analysis.sweep`
runs them).

A sweep is a TOML **spec** naming a function, the parameters fixed for every run and a design
(a full-factorial grid, seeded random draws, or both, replicated over flight seeds)::

    # sweep.toml
    function = "quad_drake.analysis.sweep_flight:sweep_flight"   # the default; registered functions: analysis/sweep_limits.py

    [fixed]                  # passed to every run
    mission = "ii-b"
    model = "full"

    [grid]                   # full factorial; the last key varies fastest
    wind_x = [0.0, 1.0, 2.0]
    delay_s = [0.0, 0.02]

    [random]                 # `runs` draws with numpy.random.default_rng(seed)
    runs = 4
    seed = 7
    mass_kg = {uniform = [0.9, 1.1]}
    dx = {normal = [0.0, 0.05]}
    weights = {choice = ["thesis", "identity"]}

    [seeds]                  # every design point flown with seed = start, ..., start + count - 1
    count = 2
    start = 0

The packaged specs (package data ``quad_drake/data/sweeps/``, linked from the checkout's
``sweeps/``) are named by their file stem: ``load_spec("wind_x")``, ``quad-drake sweep wind_x``
(:func:`packaged_spec`); anything else is a path.

Allowed top-level keys: ``function``, ``description`` (free text), ``[fixed]``, ``[grid]``,
``[random]``, ``[seeds]``; values are numbers, strings or booleans (one type per parameter).

A spec is data, so it may name only a registered function
(:data:`~quad_drake.analysis.sweep_limits.REGISTERED_FUNCTIONS`); any other ``"module:function"``
(or callable) is refused before its module is imported, unless the caller passes
``allow_callable=True`` (``quad-drake sweep --allow-callable``). A sweep has at most
:data:`~quad_drake.limits.MAX_RUNS` runs (grid points × random draws × seeds),
checked before anything is drawn (docs/decisions.md, Sweeps).

Runs (:func:`design`) are ordered grid point (``itertools.product`` of the ``[grid]`` lists, in
the order the keys are written), then random draw, then seed (innermost); they are numbered
``run = 0, 1, ...``. Random parameters are drawn in the order they are written, each as one
vector of ``runs`` values from a single ``default_rng(seed)``, so the same spec always gives the
same runs. With neither ``[grid]`` nor ``[random]`` the design is the single point ``[fixed]``.

Every parameter name must be a keyword of the function (unless it takes ``**kwargs``), its
required parameters must be given, and a name may appear in only one of ``[fixed]``, ``[grid]``,
``[random]`` (and not as ``seed`` when ``[seeds]`` is used). Violations raise
:class:`SweepSpecError` with a one-line message naming the field (``grid.wind_x: ...``).
"""

from __future__ import annotations

import importlib
import inspect
import itertools
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from quad_drake.analysis.sweep_limits import DEFAULT_FUNCTION, SweepSpecError, check_function, function_name
from quad_drake.limits import MAX_RUNS, SEED
from quad_drake.schema import Document, Range, Table, closed, load_toml, read, setting, settings

__all__ = [
    "DEFAULT_FUNCTION",
    "SweepSpecError",
    "SPECS_DIR",
    "packaged_spec",
    "load_spec",
    "validate_spec",
    "design",
    "resolve_function",
]

RESERVED = ("run", "ok", "error", "elapsed_s")
DISTRIBUTIONS = ("uniform", "normal", "choice")
_SECTIONS = ("fixed", "grid", "random", "seeds")


@dataclass(frozen=True)
class SpecHead:
    """A spec's top-level fields (its sections are read apart: their keys are parameter names)."""

    function: str = setting(DEFAULT_FUNCTION, kind="line", doc="'module:function' of a registered sweep function")
    description: str | None = setting(None, kind="line", max_length=1000, doc="free text")


@dataclass(frozen=True)
class Draws:
    """``[random]``'s own fields (its other keys are the parameters' distributions)."""

    runs: int = setting(kind="integer", range=closed(1, MAX_RUNS), doc="number of random draws")
    seed: int = setting(0, kind="integer", range=SEED, doc="seed of numpy's default_rng for the draws")


@dataclass(frozen=True)
class Seeds:
    """``[seeds]``: every design point flown with ``seed = start, ..., start + count - 1``."""

    count: int = setting(kind="integer", range=closed(1, MAX_RUNS), doc="number of flight seeds per design point")
    start: int = setting(0, kind="integer", range=Range(0, SEED.hi - MAX_RUNS), doc="first flight seed")


def _spec_table(raw: Mapping, document: Document | None, path: tuple = ()) -> Table:
    """``raw`` (at ``path``) as a schema table whose errors are one-line :class:`SweepSpecError`
    (naming the file and line when ``document`` is the file's)."""
    document = document or Document("", lambda field, problem, line: SweepSpecError(f"{field}: {problem}"))
    return Table(document, dict(raw), path)


def resolve_function(path: str | Callable, allow_callable: bool = False) -> Callable:
    """The callable named by ``"package.module:function"`` (a callable is returned as is).

    Refused before any import unless registered or ``allow_callable``
    (:func:`~quad_drake.analysis.sweep_limits.check_function`).
    """
    check_function(path, allow_callable)
    return import_function(path)


def import_function(path: str | Callable) -> Callable:
    """The callable named by ``"package.module:function"``, imported without the registry's check
    (:func:`resolve_function` checks it; the sweep's workers import the function it passed)."""
    if callable(path):
        return path
    if not isinstance(path, str) or path.count(":") != 1 or not all(path.split(":")):
        raise SweepSpecError(f"function: expected 'module:function', got {path!r}")
    module_name, attr = path.split(":")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:
        raise SweepSpecError(f"function: cannot import module {module_name!r} ({one_line(exc)})") from None
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise SweepSpecError(f"function: module {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise SweepSpecError(f"function: {path!r} is not callable")
    return obj


SPECS_DIR = resources.files("quad_drake") / "data" / "sweeps"
"""The packaged sweep specs, one ``<name>.toml`` each (a :class:`Path`: the package is installed as files)."""


def packaged_spec(name: str) -> Path:
    """The packaged spec called ``name`` (its file stem); :class:`SweepSpecError` naming the
    packaged ones when there is none."""
    path = SPECS_DIR / f"{name}.toml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in SPECS_DIR.glob("*.toml")))
        raise SweepSpecError(f"no sweep spec {name!r}: give a path to a TOML file or a packaged spec ({known})")
    return path


def load_spec(path: str | os.PathLike, allow_callable: bool = False) -> dict:
    """Parse and validate a sweep spec: a TOML file, or a packaged spec's name (a bare name,
    no ``.toml``, no folder: :func:`packaged_spec`; see the module docstring)."""
    text = os.fspath(path)
    is_name = not isinstance(path, os.PathLike) and "/" not in text and os.sep not in text and not text.endswith(".toml")
    path = packaged_spec(text) if is_name else Path(path)

    def error(field: str, problem: str, line: int | None) -> SweepSpecError:
        return SweepSpecError(f"{path}: {field}: {problem}" + (f" (line {line})" if line else ""))

    raw, document = load_toml(path, str(path), error)  # size and nesting bounded before parsing
    return validate_spec(raw, allow_callable, document)


def validate_spec(raw: Mapping, allow_callable: bool = False, document: Document | None = None) -> dict:
    """Check a parsed spec and return it normalised (defaults filled in; idempotent); ``document``
    (the file's, from :func:`load_spec`) adds the file and line to messages of declared fields."""
    if not isinstance(raw, Mapping):
        raise SweepSpecError(f"spec: expected a table, got {_type_name(raw)}")
    function = raw.get("function", DEFAULT_FUNCTION)
    table = _spec_table({k: v for k, v in raw.items() if k != "function" or not callable(v)}, document)
    head = read(table, SpecHead, extra=_SECTIONS)
    function = function if callable(function) else head["function"]  # a callable: programmatic use only
    check_function(function, allow_callable)  # before anything is imported
    spec: dict[str, Any] = {"function": function}
    if head["description"] is not None:
        spec["description"] = head["description"]

    owner: dict[str, str] = {}  # parameter -> the section that sets it

    def claim(section: str, name: str) -> None:
        if not isinstance(name, str) or not name.isidentifier():
            raise SweepSpecError(f"{section}.{name}: not a valid parameter name")
        if name in RESERVED:
            raise SweepSpecError(f"{section}.{name}: reserved name (a result column)")
        if name in owner:
            raise SweepSpecError(f"{section}.{name}: parameter already set in [{owner[name]}]")
        owner[name] = section

    fixed = _table(raw, "fixed")
    for name, value in fixed.items():
        claim("fixed", name)
        _check_scalar(f"fixed.{name}", value)
    spec["fixed"] = dict(fixed)

    if "grid" in raw:
        grid = _table(raw, "grid")
        if not grid:
            raise SweepSpecError("grid: empty table (give each parameter a list of values)")
        for name, values in grid.items():
            claim("grid", name)
            if not isinstance(values, list):
                raise SweepSpecError(f"grid.{name}: expected a list of values, got {_type_name(values)}")
            if not values:
                raise SweepSpecError(f"grid.{name}: empty list")
            for i, value in enumerate(values):
                _check_scalar(f"grid.{name}[{i}]", value)
            _check_one_kind(f"grid.{name}", values)
        spec["grid"] = {name: list(values) for name, values in grid.items()}

    if "random" in raw:
        random = _table(raw, "random")
        draws = read(table.table("random"), Draws, extra=tuple(k for k in random if k not in ("runs", "seed")))
        runs, seed = draws["runs"], draws["seed"]
        dists = {}
        for name, dist in random.items():
            if name in ("runs", "seed"):
                continue
            field = f"random.{name}"
            claim("random", name)
            if not isinstance(dist, Mapping) or len(dist) != 1 or next(iter(dist)) not in DISTRIBUTIONS:
                raise SweepSpecError(f"{field}: expected one of {{uniform = [lo, hi]}}, {{normal = [mean, std]}}, "
                                     f"{{choice = [...]}}, got {dist!r}")
            kind, args = next(iter(dist.items()))
            field = f"{field}.{kind}"
            if not isinstance(args, list):
                raise SweepSpecError(f"{field}: expected a list, got {_type_name(args)}")
            if kind == "choice":
                if not args:
                    raise SweepSpecError(f"{field}: empty list")
                for i, value in enumerate(args):
                    _check_scalar(f"{field}[{i}]", value)
                _check_one_kind(field, args)
            else:
                if len(args) != 2 or not all(_is_number(a) for a in args):
                    raise SweepSpecError(f"{field}: expected two numbers, got {args!r}")
                if not all(math.isfinite(a) for a in args):
                    raise SweepSpecError(f"{field}: expected finite numbers, got {args!r}")
                if kind == "uniform" and args[0] > args[1]:
                    raise SweepSpecError(f"{field}: lo > hi in {args!r}")
                if kind == "normal" and args[1] < 0:
                    raise SweepSpecError(f"{field}: negative std in {args!r}")
            dists[name] = {kind: list(args)}
        if not dists:
            raise SweepSpecError("random: no parameter distributions (add e.g. x = {uniform = [0, 1]})")
        spec["random"] = {"runs": int(runs), "seed": int(seed), **dists}

    if "seeds" in raw:
        seeds = read(table.table("seeds"), Seeds)
        count, start = seeds["count"], seeds["start"]
        if "seed" in owner:
            raise SweepSpecError(f"seeds: parameter 'seed' is also set in [{owner['seed']}]")
        owner["seed"] = "seeds"
        spec["seeds"] = {"count": int(count), "start": int(start)}

    _check_size(spec)
    callable_ = resolve_function(function, allow_callable)
    _check_signature(callable_, function_name(function), owner)
    _check_values(callable_, spec, table.document)
    return spec


def _check_values(function: Callable, spec: Mapping, document: Document) -> None:
    """Each value the spec gives a parameter, read as ``function.parameters`` (a dataclass of
    settings, if it has one: :class:`quad_drake.analysis.sweep_flight.SweepFlightParameters`) declares it, so
    within the bounds of the mission field it replaces: fixed values, grid values, a uniform
    draw's ends and every choice (a normal draw's values: :func:`design`)."""
    parameters = getattr(function, "parameters", None)
    for name in spec["fixed"]:
        _check_value(parameters, name, Table(document, spec["fixed"], ("fixed",)), name)
    for name, values in spec.get("grid", {}).items():
        _check_all(parameters, name, Table(document, dict(enumerate(values)), ("grid", name)))
    for name, dist in spec.get("random", {}).items():
        if name not in ("runs", "seed") and "normal" not in dist:
            (kind, args), = dist.items()
            _check_all(parameters, name, Table(document, dict(enumerate(args)), ("random", name, kind)))


def _check_all(parameters, name: str, table: Table) -> None:
    for key in table.data:
        _check_value(parameters, name, table, key)


def _check_value(parameters, name: str, table: Table, key) -> None:
    """``table.data[key]`` read as ``parameters`` declares ``name`` (undeclared: not checked)."""
    declared = {f.name: s for f, s in settings(parameters)} if parameters is not None else {}
    if name in declared:
        declared[name].read(table, key)
        problem = parameters.check(name, table.data[key]) if hasattr(parameters, "check") else None
        if problem:
            table.fail(key, problem)


def design(spec: Mapping | str | os.PathLike, allow_callable: bool = False) -> list[dict]:
    """The runs of a spec (parsed dict or TOML path): ``[{"run": 0, **params}, ...]``."""
    spec = (load_spec(spec, allow_callable) if isinstance(spec, (str, os.PathLike))
            else validate_spec(spec, allow_callable))
    grid = spec.get("grid", {})
    grid_points = [dict(zip(grid, values)) for values in itertools.product(*grid.values())] if grid else [{}]
    random_points: list[dict] = [{}]
    if "random" in spec:
        random = spec["random"]
        n = random["runs"]
        rng = np.random.default_rng(random["seed"])
        parameters = getattr(resolve_function(spec["function"], allow_callable), "parameters", None)
        columns = {}
        for name, dist in random.items():
            if name in ("runs", "seed"):
                continue
            (kind, args), = dist.items()
            if kind == "uniform":
                columns[name] = [float(v) for v in rng.uniform(args[0], args[1], size=n)]
            elif kind == "normal":
                columns[name] = [float(v) for v in rng.normal(args[0], args[1], size=n)]
                _check_all(parameters, name, _spec_table(dict(enumerate(columns[name])), None, ("random", name, kind)))
            else:
                columns[name] = [args[int(i)] for i in rng.integers(0, len(args), size=n)]
        random_points = [{name: values[i] for name, values in columns.items()} for i in range(n)]
    seeds = spec.get("seeds")
    seed_points = [{"seed": s} for s in range(seeds["start"], seeds["start"] + seeds["count"])] if seeds else [{}]
    runs = []
    for g, r, s in itertools.product(grid_points, random_points, seed_points):
        runs.append({"run": len(runs), **spec["fixed"], **g, **r, **s})
    return runs


# --------------------------------------------------------------------------- helpers


def _check_signature(function: Callable, name: str, owner: Mapping[str, str]) -> None:
    try:
        signature = inspect.signature(function)
    except (TypeError, ValueError):
        return
    parameters = signature.parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()):
        accepted = None
    else:
        accepted = {n for n, p in parameters.items()
                    if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)}
    for param, section in owner.items():
        if accepted is not None and param not in accepted:
            field = "seeds" if section == "seeds" else f"{section}.{param}"
            raise SweepSpecError(f"{field}: unknown parameter {param!r} of {name} "
                                 f"(accepted: {', '.join(sorted(accepted))})")
    for n, p in parameters.items():
        if p.default is inspect.Parameter.empty and n not in owner and p.kind in (
                inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY):
            raise SweepSpecError(f"fixed.{n}: missing required parameter {n!r} of {name}")


def _check_size(spec: Mapping) -> None:
    """At most MAX_RUNS runs, counted from the spec before anything is drawn or allocated."""
    factors = {"grid points": math.prod(len(values) for values in spec["grid"].values()) if "grid" in spec else 1,
               "random draws": spec["random"]["runs"] if "random" in spec else 1,
               "seeds": spec["seeds"]["count"] if "seeds" in spec else 1}
    runs = math.prod(factors.values())
    if runs > MAX_RUNS:
        terms = " x ".join(f"{n} {what}" for what, n in factors.items() if n > 1)
        raise SweepSpecError(f"spec: {terms} = {runs} runs, more than the limit of {MAX_RUNS}")


def _table(raw: Mapping, key: str) -> Mapping:
    value = raw.get(key, {})
    if not isinstance(value, Mapping):
        raise SweepSpecError(f"{key}: expected a table, got {_type_name(value)}")
    return value


def _check_scalar(field: str, value: Any) -> None:
    if not isinstance(value, (bool, int, float, str)):
        raise SweepSpecError(f"{field}: expected a number, string or boolean, got {_type_name(value)}")


def _check_one_kind(field: str, values: list) -> None:
    """One column type per parameter (numbers may mix ints and floats), so the table is writable."""
    kinds = sorted({"boolean" if isinstance(v, bool) else "string" if isinstance(v, str) else "number"
                    for v in values})
    if len(kinds) > 1:
        raise SweepSpecError(f"{field}: mixed value types ({' and '.join(kinds)})")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _type_name(value: Any) -> str:
    return {list: "array", dict: "table", str: "string", bool: "boolean", int: "integer",
            float: "float"}.get(type(value), type(value).__name__)


def one_line(exc: BaseException) -> str:
    """``exc`` as ``"Type: message"`` on one line (the error of a spec's function or of a run)."""
    message = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {message}" if message else type(exc).__name__
