"""Mission files: load and validate ``missions/<id>.toml`` (docs/decisions.md, Missions).

A mission says where the vehicle starts, where it must go and by when, the wind, the obstacles
(some detected only during the flight), the scenario changes (events) and how it is controlled.
The missions are those of the thesis: section 3.1 (i–iii and their wind variants), 4.2.3 (X-Pro
hover, step changes), 4.3.2 (iv–vi), 5.5 (vii, retargeting, direct-method vertical flights) and
chapter 6 (rendezvous test cases).

Conventions (docs/conventions.md): earth axes x north, y east, **z down** (altitude is ``-z``), metres and
seconds. Angles are written in **degrees** in the files (keys ending ``_deg``, ``_deg_s``, and the
``value`` of a step in an angle or rate) and stored in radians. Field paths in error messages use
0-based indices: ``obstacles[1].radius`` is the radius of the second ``[[obstacles]]`` table.

Schema (at the top level only ``description``, ``kind`` and ``duration_s`` are required; inside a
table, the keys without a default below are)::

    description = "Vertical climb of 5 m in 7 s"   # one line
    kind = "trajectory"          # hover | regulation | trajectory | retarget | rendezvous
    vehicle = "draganflyer-v"    # draganflyer-v | x-pro
    duration_s = 7.0             # flight (arrival) time T, s; the time budget for the direct method

    [start]                      # defaults: hover at the origin
    position = [0, 0, 0]         # m
    velocity = [0, 0, 0]         # m/s
    attitude_deg = [0, 0, 0]     # phi, theta, psi, deg
    rates_deg_s = [0, 0, 0]      # phid, thetad, psid, deg/s

    [goal]
    position = [0, 0, -5]        # m (5 m up)
    yaw_deg = 0.0
    tolerance_m = 0.25           # terminal box half-width, eq. 3.42

    [wind]
    constant = [0.1, 0, 0]       # m/s
    gust_variance = [0, 0, 0]    # (m/s)^2
    gust_mean = [0, 0, 0]        # m/s
    gust_period_s = 0.05
    calm_below_ground_in_shaft = false

    [control]
    weights = "identity"         # identity (default) | thesis
    delay_s = 0.1                # measurement-to-control latency, s
    link = "fixed"               # fixed | bluetooth
    model = "full"               # control | full

    [planner]                    # default: output-space, flying in exactly duration_s
    method = "direct"            # output-space | direct
    w = 1.0                      # direct only: weight of eq. 5.49, in [0, 1]
    arrival_s = 7.0              # direct only: T of eq. 5.49, 0 = minimum time (default duration_s)

    [[obstacles]]                # kind sphere: centre (3), radius
    kind = "sphere"              # building: centre (x, y), half_width (2), exponent, radius
    name = "ball"                # mineshaft: top (3), radius, depth; name default "<kind>-<n>"
    centre = [3, 0, 0]
    radius = 1.0
    appears_at_s = 0.0           # > 0: detected during the flight (needs an obstacle-appears event)

    [[events]]                   # obstacle-appears: obstacle
    t_s = 5.0                    # target-moves: position
    kind = "obstacle-appears"    # shaft-moves: top [, obstacle] [, position = new goal]
    obstacle = "ball"

    [[setpoint_steps]]           # kind regulation only
    t_s = 1.0
    state = "phi"                # x y z xd yd zd phi theta psi phid thetad psid
    value = 10.0                 # deg (deg/s) for angles (rates), SI otherwise

    [rendezvous]                 # kind rendezvous only
    positions = [[10, 10, -10], [10, 10, 10]]   # m, one row per vehicle
    visibility_m = 20.0
    step_s = 10.0
    min_separation_m = 2.0
    steps = 5

Every problem raises :class:`MissionError` with a one-line message
``"<file>: <field path>: <what is wrong> (line N)"``.
"""

from __future__ import annotations

import difflib
import math
import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, NoReturn, Union

import numpy as np

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

MISSIONS_DIR = Path(__file__).resolve().parent.parent / "missions"
"""The repository's ``missions/`` folder: one ``<id>.toml`` per mission."""

KINDS = ("hover", "regulation", "trajectory", "retarget", "rendezvous")
VEHICLES = ("draganflyer-v", "x-pro")
WEIGHTS = ("thesis", "identity")
LINKS = ("fixed", "bluetooth")
MODELS = ("control", "full")
METHODS = ("output-space", "direct")
EVENT_KINDS = ("obstacle-appears", "target-moves", "shaft-moves")
STATE_NAMES = ("x", "y", "z", "xd", "yd", "zd", "phi", "theta", "psi", "phid", "thetad", "psid")
"""State names in the order of eq. 2.12 (docs/conventions.md)."""
_ANGULAR_STATES = frozenset(STATE_NAMES[6:])

Vec3 = tuple[float, float, float]


# --------------------------------------------------------------------------------------------
# Errors


class MissionError(ValueError):
    """A mission file (or name) that cannot be used.

    ``str(error)`` is one line: ``"<file>: <field path>: <what is wrong>"``, followed by
    ``" (line N)"`` when the line is known. The parts are kept as attributes.
    """

    def __init__(self, file: str, field: str, problem: str, line: int | None = None):
        self.file = str(file)
        self.field = field
        self.problem = " ".join(str(problem).split())  # one line, whatever the cause said
        self.line = line
        super().__init__(str(self))

    def __str__(self) -> str:
        where = f" (line {self.line})" if self.line is not None else ""
        return f"{self.file}: {self.field}: {self.problem}{where}"


# --------------------------------------------------------------------------------------------
# The mission as data


@dataclass(frozen=True)
class StartState:
    """Initial state of the vehicle (order and units of docs/conventions.md); default: hover at the origin."""

    position: Vec3 = (0.0, 0.0, 0.0)
    """(x, y, z) in m, earth axes, z down."""
    velocity: Vec3 = (0.0, 0.0, 0.0)
    """(xd, yd, zd) in m/s."""
    attitude: Vec3 = (0.0, 0.0, 0.0)
    """(phi, theta, psi) in rad (degrees in the file, key ``attitude_deg``)."""
    rates: Vec3 = (0.0, 0.0, 0.0)
    """(phid, thetad, psid) in rad/s (deg/s in the file, key ``rates_deg_s``)."""

    def state(self) -> np.ndarray:
        """The 12-state vector [x, y, z, xd, yd, zd, phi, theta, psi, phid, thetad, psid]."""
        return np.array([*self.position, *self.velocity, *self.attitude, *self.rates], dtype=float)


@dataclass(frozen=True)
class Goal:
    """Destination: hover at ``position`` with heading ``yaw``."""

    position: Vec3
    """(x, y, z) in m, z down (altitude 5 m is z = -5)."""
    yaw: float = 0.0
    """Heading psi at arrival in rad (degrees in the file, key ``yaw_deg``)."""
    tolerance_m: float = 0.25
    """Half-width of the terminal box around ``position`` in m (eq. 3.42)."""


@dataclass(frozen=True)
class WindSpec:
    """Wind as kinematic drift (section 3.1.1; docs/conventions.md): constant vector plus Gaussian gusts."""

    constant: Vec3 = (0.0, 0.0, 0.0)
    """Steady wind velocity in m/s, earth axes (a positive z component blows downward)."""
    gust_variance: Vec3 = (0.0, 0.0, 0.0)
    """Variance of the gust on each axis in (m/s)^2 (the thesis's "variance of 0.01 m/s")."""
    gust_mean: Vec3 = (0.0, 0.0, 0.0)
    """Mean of the gust on each axis in m/s (non-zero only in the X-Pro hover demo)."""
    gust_period_s: float = 0.05
    """Each gust sample is held this long, in s (20 Hz, chapter 7's sample rate)."""
    calm_below_ground_in_shaft: bool = False
    """No wind inside the mineshaft below ground level (mission iii)."""

    @property
    def calm(self) -> bool:
        """Whether there is no wind at all."""
        return not any(self.constant) and not any(self.gust_variance) and not any(self.gust_mean)


@dataclass(frozen=True)
class ControlSpec:
    """How the mission is flown."""

    weights: str = "identity"
    """LQR weights: ``"thesis"`` (eq. 4.8–4.10) or ``"identity"`` (Q = I12, R = I4, 4.2.3)."""
    delay_s: float = 0.1
    """Delay between state measurement and control action in s (section 4.2.3)."""
    link: str = "fixed"
    """Measurement link: ``"fixed"`` delay or ``"bluetooth"`` (50 ± 5 ms latency, chapter 7)."""
    model: str = "full"
    """Plant: ``"control"`` model (eq. 2.31) or ``"full"`` model (Appendix A)."""


@dataclass(frozen=True)
class PlannerSpec:
    """Trajectory-generation settings.

    ``"output-space"`` (chapter 3) flies in exactly ``duration_s``; ``"direct"`` (chapter 5)
    minimises eq. 5.49, ``(1 - w)·(mean weighted speed) + w·(t_f - T)^2`` with ``T = arrival_s``.
    """

    method: str = "output-space"
    """``"output-space"`` or ``"direct"``."""
    w: float = 1.0
    """Weight of the arrival-time term of eq. 5.49, in [0, 1] (direct method only)."""
    arrival_s: float = 0.0
    """Desired arrival time T of eq. 5.49 in s; 0 means minimum time. For the output-space
    method it is the mission's ``duration_s``; for rendezvous it is per step."""


@dataclass(frozen=True)
class Sphere:
    """Spherical obstacle, ``radius - |p - centre| <= 0`` outside (eq. 3.39)."""

    name: str
    centre: Vec3
    """(X, Y, Z) in m."""
    radius: float
    """R_s in m (> 0)."""
    appears_at_s: float = 0.0
    """Time it is detected, s (0: known from the start)."""
    kind = "sphere"


@dataclass(frozen=True)
class Building:
    """Infinitely tall cuboid building as a superellipse (eq. 3.40–3.41, 5.56).

    Feasible (outside) when ``R - ((x-X)^N / w_x + (y-Y)^N / w_y)^(1/N) <= 0``. The file gives the
    footprint's half-widths ``(a_x, a_y)`` and optionally ``R``; the weights follow from the
    boundary crossing the x axis at ``a_x``: ``w_x = (a_x / R)^N``, ``w_y = (a_y / R)^N``
    (so a square of half-width R has ``w_x = w_y = 1``). ``R`` defaults to ``max(a_x, a_y)``.
    """

    name: str
    centre: tuple[float, float]
    """(X, Y) of the footprint centre in m."""
    half_width: tuple[float, float]
    """(a_x, a_y): half-widths of the footprint along north and east, m (> 0)."""
    exponent: int = 12
    """N of eq. 3.40 (the thesis uses 12)."""
    radius: float | None = None
    """R_s of eq. 3.41 in m; None in the constructor means ``max(half_width)``."""
    appears_at_s: float = 0.0
    """Time it is detected, s (0: known from the start)."""
    w_x: float = field(init=False)
    """Weight w_x of eq. 3.41 (dimensionless)."""
    w_y: float = field(init=False)
    """Weight w_y of eq. 3.41 (dimensionless)."""
    kind = "building"

    def __post_init__(self):
        radius = max(self.half_width) if self.radius is None else self.radius
        object.__setattr__(self, "radius", float(radius))
        object.__setattr__(self, "w_x", (self.half_width[0] / radius) ** self.exponent)
        object.__setattr__(self, "w_y", (self.half_width[1] / radius) ** self.exponent)


@dataclass(frozen=True)
class Mineshaft:
    """Vertical cylinder the vehicle must stay inside below ground level (mission iii)."""

    name: str
    top: Vec3
    """Centre of the opening at ground level (x, y, z) in m; ground is at ``top[2]``."""
    radius: float = 2.0
    """Shaft radius in m (> 0)."""
    depth: float = 5.0
    """Depth below the top in m (> 0); the bottom is ``top + (0, 0, depth)`` (z down)."""
    appears_at_s: float = 0.0
    """Time it is detected, s (0: known from the start)."""
    kind = "mineshaft"

    @property
    def bottom(self) -> Vec3:
        """Centre of the shaft's floor (m)."""
        return (self.top[0], self.top[1], self.top[2] + self.depth)


Obstacle = Union[Sphere, Building, Mineshaft]
"""A mission obstacle (data only): :func:`quad_drake.planning.constraints.obstacle_constraint` gives
its constraint and exact clearance."""


@dataclass(frozen=True)
class Event:
    """A change of the scenario during the flight.

    ``"obstacle-appears"``: ``obstacle`` is detected (its ``appears_at_s`` equals ``t_s``).
    ``"target-moves"``: the destination becomes ``position``.
    ``"shaft-moves"``: the mineshaft ``obstacle`` is found at ``top``; the destination becomes
    ``position`` (by default the old goal moved with the shaft).
    """

    t_s: float
    """Time of the change, s, within [0, duration_s]."""
    kind: str
    """One of ``EVENT_KINDS``."""
    obstacle: str | None = None
    """Name of the obstacle concerned (obstacle-appears, shaft-moves)."""
    position: Vec3 | None = None
    """New destination in m (target-moves; shaft-moves when the mission has a goal)."""
    top: Vec3 | None = None
    """New top of the mineshaft in m (shaft-moves)."""


@dataclass(frozen=True)
class SetpointStep:
    """A step change in one component of the regulation reference (section 4.2.3)."""

    t_s: float
    """Time of the step, s."""
    state: str
    """State name, one of ``STATE_NAMES``."""
    value: float
    """New reference value, SI units: m, m/s, rad, rad/s (degrees, deg/s in the file)."""

    @property
    def index(self) -> int:
        """Index of ``state`` in the 12-state vector."""
        return STATE_NAMES.index(self.state)


@dataclass(frozen=True)
class RendezvousSpec:
    """Multiple-vehicle rendezvous by the circumcentre law (chapter 6, section 6.2)."""

    positions: tuple[Vec3, ...]
    """Initial position of each vehicle (m), one row per vehicle (Tables 6.1, 6.3, 6.7)."""
    steps: int
    """Number of circumcentre steps to run."""
    visibility_m: float = 20.0
    """Radius of each vehicle's visibility sphere, m."""
    step_s: float = 10.0
    """Time allowed for each step, s."""
    min_separation_m: float = 2.0
    """Direct-consequence distance: hover while another vehicle is this close on the path, m."""


@dataclass(frozen=True)
class Mission:
    """One mission file, validated. Units: SI, angles in rad, earth axes with z down."""

    id: str
    """Mission id: the file's stem, e.g. ``"i-a"``."""
    description: str
    """One-line description."""
    kind: str
    """``"hover"`` (regulate to the goal), ``"regulation"`` (set-point steps), ``"trajectory"``
    (plan and track to the goal), ``"retarget"`` (a trajectory whose destination moves) or
    ``"rendezvous"`` (several vehicles)."""
    vehicle: str
    """Vehicle name in :mod:`quad_drake.vehicle`: ``"draganflyer-v"`` or ``"x-pro"``."""
    duration_s: float
    """Flight (arrival) time T in s; for the direct method the longest flight accepted."""
    start: StartState
    goal: Goal | None
    wind: WindSpec
    control: ControlSpec
    obstacles: tuple[Obstacle, ...]
    events: tuple[Event, ...]
    """Scenario changes in strictly increasing time."""
    setpoint_steps: tuple[SetpointStep, ...]
    """Reference steps (regulation missions), in non-decreasing time."""
    rendezvous: RendezvousSpec | None
    planner: PlannerSpec
    source: Path
    """The file the mission was read from."""

    def obstacle(self, name: str) -> Obstacle:
        """The obstacle called ``name``."""
        for obstacle in self.obstacles:
            if obstacle.name == name:
                return obstacle
        raise KeyError(f"mission {self.id}: no obstacle {name!r}")

    @property
    def mineshaft(self) -> Mineshaft | None:
        """The mission's (first) mineshaft, if any."""
        return next((o for o in self.obstacles if isinstance(o, Mineshaft)), None)

    def wind_config(self):
        """The :class:`quad_drake.systems.wind.WindConfig` of this mission (imports Drake)."""
        from quad_drake.systems.wind import CalmShaft, WindConfig

        calm = None
        shaft = self.mineshaft
        if self.wind.calm_below_ground_in_shaft and shaft is not None:
            calm = CalmShaft(shaft.top[0], shaft.top[1], shaft.radius, ground_z=shaft.top[2])
        return WindConfig(constant=self.wind.constant, gust_variance=self.wind.gust_variance,
                          gust_mean=self.wind.gust_mean, gust_period_s=self.wind.gust_period_s,
                          calm=calm)

    def summary(self) -> str:
        """One line: id, kind, vehicle, time, destination and the description."""
        if self.goal is not None:
            where = "to " + _fmt_vec(self.goal.position)
        elif self.rendezvous is not None:
            where = f"{len(self.rendezvous.positions)} vehicles"
        else:
            where = "at " + _fmt_vec(self.start.position)
        duration = f"{_fmt_num(self.duration_s)} s"
        return (f"{self.id:<13} {self.kind:<10} {self.vehicle:<13} {duration:>5}  {where:<18} "
                f"{self.description}")


def _fmt_num(value: float) -> str:
    return f"{value:g}"


def _fmt_vec(values) -> str:
    return "(" + ", ".join(_fmt_num(v) for v in values) + ")"


# --------------------------------------------------------------------------------------------
# Public functions


def load(name_or_path: str | os.PathLike) -> Mission:
    """Load and validate a mission: an id (a file stem in ``MISSIONS_DIR``) or a path to a file.

    Raises :class:`MissionError` (one line) for an unknown id, a file name that is not an id
    (:func:`_check_id`), an unreadable or malformed file.
    """
    path = _resolve(name_or_path)
    display = _display(path)
    _check_id(path, display)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionError(display, "<file>", f"cannot read: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        message, line = _split_toml_message(str(exc))
        raise MissionError(display, "<toml>", f"syntax error: {message}", line) from None
    reader = _Context(display, text)
    _reject_non_finite(reader, data, ())
    return _build_mission(_Table(reader, data, ()), path)


def list_missions() -> list[Mission]:
    """Every mission in ``MISSIONS_DIR``, loaded and validated, sorted by id."""
    return [load(path) for path in sorted(MISSIONS_DIR.glob("*.toml"), key=lambda p: p.stem)]


def mission_ids() -> list[str]:
    """The ids of the missions in ``MISSIONS_DIR``, sorted (without loading them)."""
    return sorted(path.stem for path in MISSIONS_DIR.glob("*.toml"))


def _resolve(name_or_path: str | os.PathLike) -> Path:
    text = os.fspath(name_or_path)
    looks_like_path = (isinstance(name_or_path, os.PathLike) or text.endswith(".toml")
                       or os.sep in text or "/" in text)
    if looks_like_path:
        path = Path(text)
        if not path.is_file():
            raise MissionError(text, "<file>", "no such mission file")
        return path
    path = MISSIONS_DIR / f"{text}.toml"
    if not path.is_file():
        known = mission_ids()
        close = difflib.get_close_matches(text, known, n=3, cutoff=0.5)
        hint = f"did you mean {', '.join(close)}? " if close else ""
        shown = ", ".join(known[:8]) + (", ..." if len(known) > 8 else "")
        raise MissionError(text, "<mission>", f"unknown mission {text!r}; {hint}"
                           f"known ({len(known)}): {shown}")
    return path


_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")


def _check_id(path: Path, display: str) -> None:
    """A mission's id is its file stem, and names its output folder (``out/<id>``): letters,
    digits, ``.``, ``_`` and ``-``, starting with a letter or digit, so no id escapes the folder."""
    if not _ID.fullmatch(path.stem):
        raise MissionError(display, "<file>", f"the file name gives the mission id {path.stem!r}, which is not "
                           "an id: use letters, digits, '.', '_' and '-', starting with a letter or digit")


def _display(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _split_toml_message(message: str) -> tuple[str, int | None]:
    match = re.search(r"\s*\(at line (\d+), column (\d+)\)", message)
    if match is None:
        return message, None
    return f"{message[:match.start()]} at column {match.group(2)}", int(match.group(1))


# --------------------------------------------------------------------------------------------
# Typed reading of TOML tables

_REQUIRED = object()
_KeyPath = tuple[Union[str, int], ...]


def _path_str(path: _KeyPath) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def _toml_type(value: Any) -> str:
    names = {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
             dict: "table"}
    return names.get(type(value), "date/time")


def _show(value: Any) -> str:
    text = str(value).lower() if isinstance(value, bool) else repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


class _Context:
    """The file being read: its display name and text (to find lines for messages)."""

    def __init__(self, display: str, text: str):
        self.display = display
        self.lines = text.splitlines()

    def error(self, path: _KeyPath, problem: str) -> MissionError:
        return MissionError(self.display, _path_str(path) or "<root>", problem, self.line_of(path))

    def line_of(self, path: _KeyPath) -> int | None:
        """Best-effort line of ``path``: the key's line, else its table's header line."""
        best, best_len = None, 0
        prefix: _KeyPath = ()
        counts: dict[tuple, int] = {}
        for number, raw in enumerate(self.lines, start=1):
            if m := re.match(r"\s*\[\[\s*([\w\-. ]+?)\s*\]\]", raw):
                name = tuple(s.strip() for s in m.group(1).split("."))
                counts[name] = counts.get(name, -1) + 1
                prefix = (*name, counts[name])
                candidates = [prefix, name]
            elif m := re.match(r"\s*\[\s*([\w\-. ]+?)\s*\]", raw):
                prefix = tuple(s.strip() for s in m.group(1).split("."))
                candidates = [prefix]
            elif m := re.match(r"\s*([\w\-]+(?:\s*\.\s*[\w\-]+)*)\s*=", raw):
                candidates = [(*prefix, *(s.strip() for s in m.group(1).split(".")))]
            else:
                continue
            for candidate in candidates:
                n = len(candidate)
                if n > best_len and tuple(path[:n]) == candidate:
                    best, best_len = number, n
        return best


def _reject_non_finite(context: _Context, value: Any, path: _KeyPath) -> None:
    """TOML allows ``nan`` and ``inf``: no mission field may hold them."""
    if isinstance(value, float) and not math.isfinite(value):
        raise context.error(path, f"{value} is not a finite number")
    if isinstance(value, dict):
        for key, item in value.items():
            _reject_non_finite(context, item, (*path, key))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            _reject_non_finite(context, item, (*path, index))


class _Table:
    """A TOML table being read, with its path for messages."""

    def __init__(self, context: _Context, data: dict, path: _KeyPath):
        self.context, self.data, self.path = context, data, path

    def fail(self, key: str | int | None, problem: str) -> NoReturn:
        raise self.context.error(self.path if key is None else (*self.path, key), problem)

    def has(self, key: str) -> bool:
        return key in self.data

    def table(self, key: str) -> _Table | None:
        """The sub-table ``key``, or None when absent."""
        if key not in self.data:
            return None
        value = self.data[key]
        if not isinstance(value, dict):
            self.fail(key, f"expected a table, got {_toml_type(value)}")
        return _Table(self.context, value, (*self.path, key))

    def tables(self, key: str) -> list[_Table]:
        """The array of tables ``key`` (``[[key]]``), empty when absent."""
        value = self.data.get(key, [])
        if not isinstance(value, list):
            self.fail(key, f"expected an array of tables ([[{key}]]), got {_toml_type(value)}")
        out = []
        for index, item in enumerate(value):
            if not isinstance(item, dict):
                self.fail(key, f"item {index} should be a table, got {_toml_type(item)}")
            out.append(_Table(self.context, item, (*self.path, key, index)))
        return out

    def check_keys(self, allowed, where: str = "") -> None:
        """Reject keys outside ``allowed``, naming them and the allowed ones."""
        for key in self.data:
            if key not in allowed:
                close = difflib.get_close_matches(key, list(allowed), n=1)
                hint = f"did you mean {close[0]!r}? " if close else ""
                self.fail(key, f"unknown key {key!r}{where}; {hint}allowed: {', '.join(allowed)}")


# Field readers: ``reader(table, key) -> value``; they see a value that is present.

Reader = Callable[[_Table, str], Any]


def _number(*, gt: float | None = None, ge: float | None = None, le: float | None = None) -> Reader:
    """A finite number (integers accepted) with optional bounds."""

    def read(table: _Table, key: str) -> float:
        value = table.data[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            table.fail(key, f"expected a number, got {_toml_type(value)} {_show(value)}")
        value = float(value)
        if gt is not None and not value > gt:
            table.fail(key, f"must be > {_fmt_num(gt)}, got {_fmt_num(value)}")
        if ge is not None and not value >= ge:
            table.fail(key, f"must be >= {_fmt_num(ge)}, got {_fmt_num(value)}")
        if le is not None and not value <= le:
            table.fail(key, f"must be <= {_fmt_num(le)}, got {_fmt_num(value)}")
        return value

    return read


def _integer(*, ge: int) -> Reader:
    def read(table: _Table, key: str) -> int:
        value = table.data[key]
        if isinstance(value, bool) or not isinstance(value, int):
            table.fail(key, f"expected an integer, got {_toml_type(value)} {_show(value)}")
        if value < ge:
            table.fail(key, f"must be >= {ge}, got {value}")
        return value

    return read


def _vector(n: int, *, ge: float | None = None, gt: float | None = None) -> Reader:
    """An array of ``n`` numbers, as a tuple of floats."""
    element = _number(ge=ge, gt=gt)

    def read(table: _Table, key: str) -> tuple[float, ...]:
        value = table.data[key]
        if not isinstance(value, list):
            table.fail(key, f"expected an array of {n} numbers, "
                            f"got {_toml_type(value)} {_show(value)}")
        if len(value) != n:
            table.fail(key, f"expected {n} numbers, got {len(value)}")
        items = _Table(table.context, dict(enumerate(value)), (*table.path, key))
        return tuple(element(items, i) for i in range(n))

    return read


def _matrix(cols: int, *, min_rows: int) -> Reader:
    """An array of at least ``min_rows`` arrays of ``cols`` numbers."""
    row = _vector(cols)

    def read(table: _Table, key: str) -> tuple[tuple[float, ...], ...]:
        value = table.data[key]
        if not isinstance(value, list):
            table.fail(key, f"expected an array of rows, got {_toml_type(value)}")
        if len(value) < min_rows:
            table.fail(key, f"expected at least {min_rows} rows, got {len(value)}")
        rows = _Table(table.context, dict(enumerate(value)), (*table.path, key))
        return tuple(row(rows, i) for i in range(len(value)))

    return read


def _choice(*options: str) -> Reader:
    def read(table: _Table, key: str) -> str:
        value = _text(table, key)
        if value not in options:
            table.fail(key, f"unknown value {value!r}; allowed: {', '.join(options)}")
        return value

    return read


def _text(table: _Table, key: str) -> str:
    value = table.data[key]
    if not isinstance(value, str):
        table.fail(key, f"expected a string, got {_toml_type(value)} {_show(value)}")
    return value


def _line(table: _Table, key: str) -> str:
    value = _text(table, key).strip()
    if not value or "\n" in value:
        table.fail(key, "must be one non-empty line")
    return value


def _flag(table: _Table, key: str) -> bool:
    value = table.data[key]
    if not isinstance(value, bool):
        table.fail(key, f"expected true or false, got {_toml_type(value)} {_show(value)}")
    return value


def _radians(values):
    """Degrees to radians, for a number or a tuple of numbers."""
    if isinstance(values, tuple):
        return tuple(math.radians(v) for v in values)
    return math.radians(values)


@dataclass(frozen=True)
class _Field:
    """How one key of a table is read: reader, default (``_REQUIRED``), attribute, conversion."""

    key: str
    read: Reader
    default: Any = _REQUIRED
    attr: str | None = None
    convert: Callable[[Any], Any] | None = None


def _read_fields(table: _Table | None, fields: tuple[_Field, ...], *, extra=(),
                 where: str = "") -> dict[str, Any]:
    """Read ``fields`` from ``table`` (None: all defaults), rejecting any other key."""
    if table is None:
        table = _Table(_Context("", ""), {}, ())
    table.check_keys([f.key for f in fields] + list(extra), where)
    out = {}
    for f in fields:
        if table.has(f.key):
            value = f.read(table, f.key)
        elif f.default is _REQUIRED:
            table.fail(f.key, "missing required field")
        else:
            value = f.default
        out[f.attr or f.key] = f.convert(value) if f.convert and value is not None else value
    return out


# --------------------------------------------------------------------------------------------
# The schema, section by section

_ZERO3 = (0.0, 0.0, 0.0)
_TIME = _number(ge=0.0)

_ROOT_FIELDS = (
    _Field("description", _line),
    _Field("kind", _choice(*KINDS)),
    _Field("vehicle", _choice(*VEHICLES), "draganflyer-v"),
    _Field("duration_s", _number(gt=0.0)),
)
_SECTIONS = ("start", "goal", "wind", "control", "planner", "obstacles", "events",
             "setpoint_steps", "rendezvous")

_START_FIELDS = (
    _Field("position", _vector(3), _ZERO3),
    _Field("velocity", _vector(3), _ZERO3),
    _Field("attitude_deg", _vector(3), _ZERO3, attr="attitude", convert=_radians),
    _Field("rates_deg_s", _vector(3), _ZERO3, attr="rates", convert=_radians),
)
_GOAL_FIELDS = (
    _Field("position", _vector(3)),
    _Field("yaw_deg", _number(), 0.0, attr="yaw", convert=_radians),
    _Field("tolerance_m", _number(gt=0.0), 0.25),
)
_WIND_FIELDS = (
    _Field("constant", _vector(3), _ZERO3),
    _Field("gust_variance", _vector(3, ge=0.0), _ZERO3),
    _Field("gust_mean", _vector(3), _ZERO3),
    _Field("gust_period_s", _number(gt=0.0), 0.05),
    _Field("calm_below_ground_in_shaft", _flag, False),
)
_CONTROL_FIELDS = (
    _Field("weights", _choice(*WEIGHTS), "identity"),
    _Field("delay_s", _number(ge=0.0), 0.1),
    _Field("link", _choice(*LINKS), "fixed"),
    _Field("model", _choice(*MODELS), "full"),
)
_PLANNER_FIELDS = (
    _Field("method", _choice(*METHODS), "output-space"),
    _Field("w", _number(ge=0.0, le=1.0), 1.0),
    _Field("arrival_s", _number(ge=0.0), None),
)
_RENDEZVOUS_FIELDS = (
    _Field("positions", _matrix(3, min_rows=2)),
    _Field("steps", _integer(ge=1)),
    _Field("visibility_m", _number(gt=0.0), 20.0),
    _Field("step_s", _number(gt=0.0), 10.0),
    _Field("min_separation_m", _number(gt=0.0), 2.0),
)
_SETPOINT_FIELDS = (
    _Field("t_s", _TIME),
    _Field("state", _choice(*STATE_NAMES)),
    _Field("value", _number()),
)

_OBSTACLE_COMMON = (
    _Field("kind", _text),
    _Field("name", _line, None),
    _Field("appears_at_s", _TIME, None),
)
_OBSTACLE_KINDS: dict[str, tuple[type, tuple[_Field, ...]]] = {
    "sphere": (Sphere, (
        _Field("centre", _vector(3)),
        _Field("radius", _number(gt=0.0)),
    )),
    "building": (Building, (
        _Field("centre", _vector(2)),
        _Field("half_width", _vector(2, gt=0.0)),
        _Field("exponent", _integer(ge=2), 12),
        _Field("radius", _number(gt=0.0), None),
    )),
    "mineshaft": (Mineshaft, (
        _Field("top", _vector(3)),
        _Field("radius", _number(gt=0.0), 2.0),
        _Field("depth", _number(gt=0.0), 5.0),
    )),
}

_EVENT_COMMON = (_Field("t_s", _TIME), _Field("kind", _choice(*EVENT_KINDS)))
_EVENT_KINDS: dict[str, tuple[_Field, ...]] = {
    "obstacle-appears": (_Field("obstacle", _line),),
    "target-moves": (_Field("position", _vector(3)),),
    "shaft-moves": (_Field("top", _vector(3)), _Field("obstacle", _line, None),
                    _Field("position", _vector(3), None)),
}


def _build_mission(root: _Table, path: Path) -> Mission:
    head = _read_fields(root, _ROOT_FIELDS, extra=_SECTIONS)
    duration = head["duration_s"]
    goal_table = root.table("goal")
    goal = Goal(**_read_fields(goal_table, _GOAL_FIELDS)) if goal_table is not None else None
    obstacles = _read_obstacles(root)
    events, obstacles = _read_events(root, duration, obstacles, goal)
    mission = Mission(
        id=path.stem,
        description=head["description"],
        kind=head["kind"],
        vehicle=head["vehicle"],
        duration_s=duration,
        start=StartState(**_read_fields(root.table("start"), _START_FIELDS)),
        goal=goal,
        wind=WindSpec(**_read_fields(root.table("wind"), _WIND_FIELDS)),
        control=ControlSpec(**_read_fields(root.table("control"), _CONTROL_FIELDS)),
        obstacles=obstacles,
        events=events,
        setpoint_steps=_read_setpoint_steps(root, duration),
        rendezvous=_read_rendezvous(root.table("rendezvous")),
        planner=_read_planner(root.table("planner"), duration),
        source=path,
    )
    _check_mission(root, mission)
    return mission


def _read_obstacles(root: _Table) -> tuple[Obstacle, ...]:
    obstacles: list[Obstacle] = []
    names: set[str] = set()
    for index, table in enumerate(root.tables("obstacles")):
        if not table.has("kind"):
            table.fail("kind", f"missing required field (one of {', '.join(_OBSTACLE_KINDS)})")
        kind = _choice(*_OBSTACLE_KINDS)(table, "kind")
        cls, fields = _OBSTACLE_KINDS[kind]
        values = _read_fields(table, _OBSTACLE_COMMON + fields, where=f" for a {kind}")
        values.pop("kind")
        values["name"] = values["name"] or f"{kind}-{index + 1}"
        values["appears_at_s"] = values["appears_at_s"] or 0.0
        if values["name"] in names:
            table.fail("name", f"duplicate obstacle name {values['name']!r}")
        names.add(values["name"])
        obstacles.append(cls(**values))
    return tuple(obstacles)


def _read_events(root: _Table, duration: float, obstacles: tuple[Obstacle, ...],
                 goal: Goal | None) -> tuple[tuple[Event, ...], tuple[Obstacle, ...]]:
    """Read ``[[events]]``; return them with the obstacles' ``appears_at_s`` set from them."""
    scene = _Scene({o.name: o for o in obstacles}, goal)
    events: list[Event] = []
    for table in root.tables("events"):
        if not table.has("kind"):
            table.fail("kind", f"missing required field (one of {', '.join(EVENT_KINDS)})")
        kind = _choice(*EVENT_KINDS)(table, "kind")
        values = _read_fields(table, _EVENT_COMMON + _EVENT_KINDS[kind], where=f" for {kind}")
        t = values["t_s"]
        if t > duration:
            table.fail("t_s", f"{_fmt_num(t)} s is after the end of the flight "
                              f"({_fmt_num(duration)} s)")
        if events and t <= events[-1].t_s:
            table.fail("t_s", f"{_fmt_num(t)} s is not after the previous event "
                              f"({_fmt_num(events[-1].t_s)} s); events must be in increasing time")
        _EVENT_CHECKS[kind](table, values, scene)
        events.append(Event(**values))
    for index, obstacle in enumerate(obstacles):
        if obstacle.appears_at_s > 0 and obstacle.name not in scene.appears:
            raise root.context.error(
                ("obstacles", index, "appears_at_s"),
                f"{obstacle.name!r} appears at {_fmt_num(obstacle.appears_at_s)} s but no "
                "obstacle-appears event names it; add one")
    obstacles = tuple(replace(o, appears_at_s=scene.appears.get(o.name, o.appears_at_s))
                      for o in obstacles)
    return tuple(events), obstacles


@dataclass
class _Scene:
    """What the event checks need: the obstacles by name, the goal, detections so far."""

    obstacles: dict[str, Obstacle]
    goal: Goal | None
    appears: dict[str, float] = field(default_factory=dict)

    def named(self, table: _Table, name: str, *types: type) -> Obstacle:
        """The obstacle ``name`` of one of ``types``, else an error at ``table.obstacle``."""
        if name not in self.obstacles:
            known = ", ".join(self.obstacles) or "none"
            table.fail("obstacle", f"no obstacle named {name!r} (obstacles: {known})")
        obstacle = self.obstacles[name]
        if types and not isinstance(obstacle, types):
            table.fail("obstacle", f"{name!r} is a {obstacle.kind}, expected a {types[0].kind}")
        return obstacle


def _check_obstacle_appears(table: _Table, values: dict, scene: _Scene) -> None:
    obstacle, t = scene.named(table, values["obstacle"]), values["t_s"]
    if obstacle.name in scene.appears:
        table.fail("obstacle", f"{obstacle.name!r} already appears at "
                               f"{_fmt_num(scene.appears[obstacle.name])} s")
    if obstacle.appears_at_s not in (0.0, t):
        table.fail("t_s", f"{_fmt_num(t)} s disagrees with obstacle {obstacle.name!r}'s "
                          f"appears_at_s = {_fmt_num(obstacle.appears_at_s)} s")
    scene.appears[obstacle.name] = t


def _check_target_moves(table: _Table, values: dict, scene: _Scene) -> None:
    if scene.goal is None:
        table.fail("kind", "target-moves needs a [goal] to move")


def _check_shaft_moves(table: _Table, values: dict, scene: _Scene) -> None:
    """Default the shaft to the only one, and the new goal to the old one moved with the shaft."""
    if values["obstacle"] is None:
        shafts = [o.name for o in scene.obstacles.values() if isinstance(o, Mineshaft)]
        if len(shafts) != 1:
            table.fail("obstacle", f"name the mineshaft to move ({len(shafts)} in the mission)")
        values["obstacle"] = shafts[0]
    shaft = scene.named(table, values["obstacle"], Mineshaft)
    if values["position"] is None and scene.goal is not None:
        shift = np.subtract(values["top"], shaft.top)
        values["position"] = tuple(float(v) for v in np.add(scene.goal.position, shift))


_EVENT_CHECKS: dict[str, Callable[[_Table, dict, _Scene], None]] = {
    "obstacle-appears": _check_obstacle_appears,
    "target-moves": _check_target_moves,
    "shaft-moves": _check_shaft_moves,
}


def _read_setpoint_steps(root: _Table, duration: float) -> tuple[SetpointStep, ...]:
    steps: list[SetpointStep] = []
    for table in root.tables("setpoint_steps"):
        values = _read_fields(table, _SETPOINT_FIELDS)
        if values["t_s"] > duration:
            table.fail("t_s", f"{_fmt_num(values['t_s'])} s is after the end of the flight "
                              f"({_fmt_num(duration)} s)")
        if steps and values["t_s"] < steps[-1].t_s:
            table.fail("t_s", f"{_fmt_num(values['t_s'])} s is before the previous step "
                              f"({_fmt_num(steps[-1].t_s)} s)")
        if values["state"] in _ANGULAR_STATES:
            values["value"] = math.radians(values["value"])
        steps.append(SetpointStep(**values))
    return tuple(steps)


def _read_rendezvous(table: _Table | None) -> RendezvousSpec | None:
    if table is None:
        return None
    spec = RendezvousSpec(**_read_fields(table, _RENDEZVOUS_FIELDS))
    if spec.min_separation_m >= spec.visibility_m:
        table.fail("min_separation_m",
                   f"must be below visibility_m ({_fmt_num(spec.visibility_m)} m)")
    return spec


def _read_planner(table: _Table | None, duration: float) -> PlannerSpec:
    values = _read_fields(table, _PLANNER_FIELDS)
    if values["method"] == "output-space":
        for key in ("w", "arrival_s"):
            if table is not None and table.has(key):
                table.fail(key, "only used by method 'direct' (output-space flies in duration_s)")
        values["arrival_s"] = duration
    elif values["arrival_s"] is None:
        values["arrival_s"] = duration
    elif values["arrival_s"] > duration:
        table.fail("arrival_s", f"{_fmt_num(values['arrival_s'])} s exceeds duration_s "
                                f"({_fmt_num(duration)} s)")
    return PlannerSpec(**values)


_NEEDS_GOAL = ("hover", "trajectory", "retarget")


def _check_mission(root: _Table, m: Mission) -> None:
    """Cross-field rules: what each kind needs and forbids."""
    def fail(path: _KeyPath, problem: str) -> NoReturn:
        raise root.context.error(path, problem)

    if m.kind in _NEEDS_GOAL and m.goal is None:
        fail(("goal",), f"missing [goal] table, required for kind {m.kind!r}")
    if m.kind == "rendezvous":
        if m.rendezvous is None:
            fail(("rendezvous",), "missing [rendezvous] table, required for kind 'rendezvous'")
        if m.goal is not None:
            fail(("goal",), "not used by kind 'rendezvous' (each step's goal is the circumcentre)")
        if m.planner.arrival_s > m.rendezvous.step_s:
            fail(("planner", "arrival_s"), f"{_fmt_num(m.planner.arrival_s)} s is longer than a "
                                           f"rendezvous step ({_fmt_num(m.rendezvous.step_s)} s)")
        needed = m.rendezvous.steps * m.rendezvous.step_s
        if m.duration_s < needed:
            fail(("duration_s",), f"{_fmt_num(m.duration_s)} s is shorter than steps x step_s "
                                  f"= {_fmt_num(needed)} s")
    elif m.rendezvous is not None:
        fail(("rendezvous",), f"only allowed for kind 'rendezvous', not {m.kind!r}")
    if m.kind == "regulation" and not m.setpoint_steps:
        fail(("setpoint_steps",), "kind 'regulation' needs at least one [[setpoint_steps]]")
    if m.kind != "regulation" and m.setpoint_steps:
        fail(("setpoint_steps",), f"only allowed for kind 'regulation', not {m.kind!r}")
    if m.kind == "retarget" and not any(e.kind == "target-moves" for e in m.events):
        fail(("events",), "kind 'retarget' needs a target-moves event")
    if m.wind.calm_below_ground_in_shaft and m.mineshaft is None:
        fail(("wind", "calm_below_ground_in_shaft"), "true but the mission has no mineshaft")
