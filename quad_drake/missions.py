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

Every field, with its type, unit, default and bounds, is in ``docs/mission-files.md``, generated
from the dataclasses below (:mod:`quad_drake.mission_reference`, ``quad-drake missions
--reference``). A small one::

    description = "Around a 1 m sphere at (3,0,0) to (6,0,0) in 15 s"
    kind = "trajectory"
    duration_s = 15.0
    [goal]
    position = [6, 0, 0]
    [[obstacles]]
    kind = "sphere"
    centre = [3, 0, 0]
    radius = 1.0

Every problem raises :class:`MissionError` with a one-line message
``"<file>: <field path>: <what is wrong> (line N)"``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import re
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Callable, NoReturn, Union

import numpy as np

from quad_drake.limits import (
    ANGLE,
    ARRIVAL_WEIGHT,
    DELAY,
    DURATION,
    HEADING,
    MAX_EVENTS,
    MAX_OBSTACLES,
    MAX_SETPOINT_STEPS,
    MAX_VEHICLE_STEPS,
    MAX_VEHICLES,
    POSITION,
    RATE,
    RENDEZVOUS_STEPS,
    SETPOINT_VALUE,
    SIZE,
    SPEED,
    STEP_TIME,
    SUPERELLIPSE_EXPONENT,
    TIME,
    TOLERANCE,
    VISIBILITY,
)
from quad_drake.names import DEFAULT_WEIGHTS, LINKS, MODELS, PLAN_METHODS, STATE_NAMES, WEIGHT_SETS
from quad_drake.rendezvous.law import SEPARATION_M, STEP_S, VISIBILITY_M
from quad_drake.schema import (
    KeyPath,
    Setting,
    Table,
    fmt,
    fmt_vector,
    load_toml,
    read,
    setting,
)
from quad_drake.systems.wind_spec import ZERO3, Vec3, WindSpec
from quad_drake.vehicle import VEHICLES as _VEHICLE_REGISTRY

MISSIONS_DIR = resources.files("quad_drake") / "data" / "missions"
"""The packaged missions (package data ``quad_drake/data/missions/``, linked from the checkout's
``missions/``): one ``<id>.toml`` per mission; a :class:`Path`, the package being installed as files."""

KINDS = ("hover", "regulation", "trajectory", "retarget", "rendezvous")
VEHICLES = tuple(_VEHICLE_REGISTRY)
EVENT_KINDS = ("obstacle-appears", "target-moves", "shaft-moves")
_ANGULAR_STATES = frozenset(STATE_NAMES[6:])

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
# The mission as data: each field's type, default, unit and bounds (quad_drake.limits), declared
# once (quad_drake.schema)


def _radians(values):
    """Degrees to radians, for a number or a tuple of numbers."""
    if isinstance(values, tuple):
        return tuple(math.radians(v) for v in values)
    return math.radians(values)


@dataclass(frozen=True)
class StartState:
    """Initial state of the vehicle (order and units of docs/conventions.md); default: hover at the origin."""

    position: Vec3 = setting(ZERO3, kind="vector", length=3, range=POSITION,
                             doc="(x, y, z), earth axes, z down")
    velocity: Vec3 = setting(ZERO3, kind="vector", length=3, range=SPEED, doc="(xd, yd, zd)")
    attitude: Vec3 = setting(ZERO3, kind="vector", length=3, range=ANGLE, key="attitude_deg", convert=_radians,
                             doc="(phi, theta, psi), written in degrees, stored in rad")
    rates: Vec3 = setting(ZERO3, kind="vector", length=3, range=RATE, key="rates_deg_s", convert=_radians,
                          doc="(phid, thetad, psid), written in deg/s, stored in rad/s")

    def state(self) -> np.ndarray:
        """The 12-state vector [x, y, z, xd, yd, zd, phi, theta, psi, phid, thetad, psid]."""
        return np.array([*self.position, *self.velocity, *self.attitude, *self.rates], dtype=float)


@dataclass(frozen=True)
class Goal:
    """Destination: hover at ``position`` with heading ``yaw``."""

    position: Vec3 = setting(kind="vector", length=3, range=POSITION, doc="(x, y, z), z down (5 m up is z = -5)")
    yaw: float = setting(0.0, kind="number", range=HEADING, key="yaw_deg", convert=_radians,
                         doc="heading psi at arrival, written in degrees, stored in rad")
    tolerance_m: float = setting(0.25, kind="number", range=TOLERANCE,
                                 doc="half-width of the terminal box around the position (eq. 3.42)")


@dataclass(frozen=True)
class MissionWind(WindSpec):
    """A mission's ``[wind]``: a :class:`~quad_drake.systems.wind_spec.WindSpec`, optionally
    calm in the mineshaft."""

    calm_below_ground_in_shaft: bool = setting(False, kind="flag",
                                               doc="no wind inside the mineshaft below ground level (mission iii)")


@dataclass(frozen=True)
class ControlSpec:
    """How the mission is flown (also :class:`~quad_drake.diagrams.lqr_tracking.LqrConfig`'s defaults)."""

    weights: str = setting(DEFAULT_WEIGHTS, kind="choice", choices=WEIGHT_SETS,
                           doc="LQR weights: thesis (eq. 4.8–4.10) or identity (Q = I12, R = I4, section 4.2.3)")
    delay_s: float = setting(0.1, kind="number", range=DELAY,
                             doc="delay between state measurement and control action (section 4.2.3)")
    link: str = setting("fixed", kind="choice", choices=LINKS,
                        doc="measurement link: a fixed delay, or bluetooth (50 ± 5 ms latency, chapter 7)")
    model: str = setting("full", kind="choice", choices=MODELS,
                         doc="plant: the control model (eq. 2.31) or the full model (Appendix A)")


@dataclass(frozen=True)
class PlannerSpec:
    """Trajectory-generation settings.

    ``"output-space"`` (chapter 3) flies in exactly ``duration_s``; ``"direct"`` (chapter 5)
    minimises eq. 5.49, ``(1 - w)·(mean weighted speed) + w·(t_f - T)^2`` with ``T = arrival_s``.
    """

    method: str = setting("output-space", kind="choice", choices=PLAN_METHODS,
                          doc="output-space (chapter 3) or direct (chapter 5)")
    w: float = setting(1.0, kind="number", range=ARRIVAL_WEIGHT,
                       doc="direct only: weight of the arrival-time term of eq. 5.49")
    arrival_s: float | None = setting(None, kind="number", range=TIME,
                                      doc="direct only: desired arrival time T of eq. 5.49, 0 = minimum time")
    """After loading, always a number: the mission's ``duration_s`` unless the file gives it (for
    the output-space method it is ``duration_s``; for rendezvous it is per step)."""


_NAME = dict(kind="line", max_length=60, doc="unique name (a file may leave it out: `<kind>-<n>`, n from 1)")
_APPEARS = dict(kind="number", range=TIME,
                doc="time it is detected, 0: known from the start (> 0 needs an obstacle-appears event)")


@dataclass(frozen=True)
class Sphere:
    """Spherical obstacle, ``radius - |p - centre| <= 0`` outside (eq. 3.39)."""

    name: str = setting(**_NAME)
    centre: Vec3 = setting(kind="vector", length=3, range=POSITION, doc="(X, Y, Z)")
    radius: float = setting(kind="number", range=SIZE, doc="R_s")
    appears_at_s: float = setting(0.0, **_APPEARS)
    kind = "sphere"


@dataclass(frozen=True)
class Building:
    """Infinitely tall cuboid building as a superellipse (eq. 3.40–3.41, 5.56).

    Feasible (outside) when ``R - ((x-X)^N / w_x + (y-Y)^N / w_y)^(1/N) <= 0``. The file gives the
    footprint's half-widths ``(a_x, a_y)`` and optionally ``R``; the weights follow from the
    boundary crossing the x axis at ``a_x``: ``w_x = (a_x / R)^N``, ``w_y = (a_y / R)^N``
    (so a square of half-width R has ``w_x = w_y = 1``). ``R`` defaults to ``max(a_x, a_y)``.
    """

    name: str = setting(**_NAME)
    centre: tuple[float, float] = setting(kind="vector", length=2, range=POSITION, doc="(X, Y) of the footprint centre")
    half_width: tuple[float, float] = setting(kind="vector", length=2, range=SIZE,
                                              doc="(a_x, a_y): half-widths of the footprint along north and east")
    exponent: int = setting(12, kind="integer", range=SUPERELLIPSE_EXPONENT, doc="N of eq. 3.40 (the thesis uses 12)")
    radius: float | None = setting(None, kind="number", range=SIZE, doc="R_s of eq. 3.41 (default max(half_width))")
    appears_at_s: float = setting(0.0, **_APPEARS)
    w_x: float = dataclasses.field(init=False)
    """Weight w_x of eq. 3.41 (dimensionless)."""
    w_y: float = dataclasses.field(init=False)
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

    name: str = setting(**_NAME)
    top: Vec3 = setting(kind="vector", length=3, range=POSITION,
                        doc="centre of the opening at ground level; ground is at its z")
    radius: float = setting(2.0, kind="number", range=SIZE, doc="shaft radius")
    depth: float = setting(5.0, kind="number", range=SIZE, doc="depth below the top (the floor is at top z + depth)")
    appears_at_s: float = setting(0.0, **_APPEARS)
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

    t_s: float = setting(kind="number", range=TIME, doc="time of the change, within the flight")
    kind: str = setting(kind="choice", choices=EVENT_KINDS, doc="what changes")
    obstacle: str | None = setting(None, kind="line", max_length=60,
                                   doc="the obstacle concerned (obstacle-appears; shaft-moves: default the only shaft)")
    position: Vec3 | None = setting(None, kind="vector", length=3, range=POSITION,
                                    doc="new destination (target-moves; shaft-moves: default the goal moved with the shaft)")
    top: Vec3 | None = setting(None, kind="vector", length=3, range=POSITION, doc="new top of the mineshaft (shaft-moves)")


@dataclass(frozen=True)
class SetpointStep:
    """A step change in one component of the regulation reference (section 4.2.3)."""

    t_s: float = setting(kind="number", range=TIME, doc="time of the step, within the flight")
    state: str = setting(kind="choice", choices=STATE_NAMES, doc="state name (eq. 2.12's order)")
    value: float = setting(kind="number", range=SETPOINT_VALUE,
                           doc="new reference value: m, m/s; deg (deg/s) for an angle (rate), stored in rad (rad/s)")

    @property
    def index(self) -> int:
        """Index of ``state`` in the 12-state vector."""
        return STATE_NAMES.index(self.state)


@dataclass(frozen=True)
class RendezvousSpec:
    """Multiple-vehicle rendezvous by the circumcentre law (chapter 6, section 6.2)."""

    positions: tuple[Vec3, ...] = setting(kind="matrix", length=3, rows=(2, MAX_VEHICLES), range=POSITION,
                                          doc="initial position of each vehicle, one row per vehicle (Tables 6.1, 6.3, 6.7)")
    steps: int = setting(kind="integer", range=RENDEZVOUS_STEPS, doc="number of circumcentre steps to run")
    visibility_m: float = setting(VISIBILITY_M, kind="number", range=VISIBILITY,
                                  doc="radius of each vehicle's visibility sphere")
    step_s: float = setting(STEP_S, kind="number", range=STEP_TIME, doc="time allowed for each step")
    min_separation_m: float = setting(SEPARATION_M, kind="number", range=SIZE,
                                      doc="direct-consequence distance: hover while another vehicle is this close on the path")


@dataclass(frozen=True, kw_only=True)
class Mission:
    """One mission file, validated. Units: SI, angles in rad, earth axes with z down."""

    id: str
    """Mission id: the file's stem, e.g. ``"i-a"``."""
    description: str = setting(kind="line", doc="one-line description")
    kind: str = setting(kind="choice", choices=KINDS,
                        doc="hover (regulate to the goal), regulation (set-point steps), trajectory (plan and "
                            "track to the goal), retarget (a trajectory whose destination moves), rendezvous")
    vehicle: str = setting("draganflyer-v", kind="choice", choices=VEHICLES, doc="vehicle (quad_drake.vehicle)")
    duration_s: float = setting(kind="number", range=DURATION,
                                doc="flight (arrival) time T; for the direct method the longest flight accepted")
    start: StartState
    goal: Goal | None
    wind: MissionWind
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

    def rendezvous_steps(self, steps: int | None) -> int:
        """``steps`` of this rendezvous (None: the file's), refused (:class:`MissionError`) outside
        :data:`~quad_drake.limits.RENDEZVOUS_STEPS`, when ``steps × step_s`` exceeds ``duration_s`` or ``vehicles × steps`` exceeds
        :data:`~quad_drake.limits.MAX_VEHICLE_STEPS`: the bounds of the file hold for
        ``--steps`` too."""
        spec = self.rendezvous
        steps = spec.steps if steps is None else steps
        if RENDEZVOUS_STEPS.problem(steps):
            raise MissionError(self.id, "steps", RENDEZVOUS_STEPS.problem(steps))
        vehicles = len(spec.positions)
        if steps * spec.step_s > self.duration_s:
            raise MissionError(self.id, "steps", f"{steps} steps x {fmt(spec.step_s)} s = "
                               f"{fmt(steps * spec.step_s)} s, longer than duration_s ({fmt(self.duration_s)} s)")
        if vehicles * steps > MAX_VEHICLE_STEPS:
            raise MissionError(self.id, "steps", f"{vehicles} vehicles x {steps} steps = {vehicles * steps}, "
                               f"more than {MAX_VEHICLE_STEPS} vehicle-steps")
        return steps

    def wind_config(self):
        """The :class:`quad_drake.systems.wind.WindConfig` of this mission (imports Drake)."""
        from quad_drake.systems.wind import CalmShaft, WindConfig

        calm = None
        shaft = self.mineshaft
        if self.wind.calm_below_ground_in_shaft and shaft is not None:
            calm = CalmShaft(shaft.top[0], shaft.top[1], shaft.radius, ground_z=shaft.top[2])
        spec = {f.name: getattr(self.wind, f.name) for f in fields(WindSpec)}
        return WindConfig(**spec, calm=calm)

    def summary(self) -> str:
        """One line: id, kind, vehicle, time, destination and the description."""
        if self.goal is not None:
            where = "to " + fmt_vector(self.goal.position)
        elif self.rendezvous is not None:
            where = f"{len(self.rendezvous.positions)} vehicles"
        else:
            where = "at " + fmt_vector(self.start.position)
        duration = f"{fmt(self.duration_s)} s"
        return (f"{self.id:<13} {self.kind:<10} {self.vehicle:<13} {duration:>5}  {where:<18} "
                f"{self.description}")


# --------------------------------------------------------------------------------------------
# Public functions


def load(name_or_path: str | os.PathLike) -> Mission:
    """Load and validate a mission: an id (a file stem in ``MISSIONS_DIR``) or a path to a file.

    Raises :class:`MissionError` (one line) for an unknown id, a file name that is not an id
    (:func:`_check_id`), an unreadable, oversized, too deeply nested or malformed file, and any
    value outside its bounds.
    """
    path = _resolve(name_or_path)
    display = _display(path)
    _check_id(path, display)

    def error(field: str, problem: str, line: int | None) -> MissionError:
        return MissionError(display, field, problem, line)

    data, document = load_toml(path, display, error)
    return _build_mission(Table(document, data), path)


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
        if not os.path.lexists(path):
            raise MissionError(text, "<file>", "no such mission file")
        return path  # a directory, FIFO or link loop: the reader says which (schema.load_toml)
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
    except (ValueError, OSError, RuntimeError):  # elsewhere, or a symbolic link loop
        return str(path)


# --------------------------------------------------------------------------------------------
# Reading a mission: the settings above, plus what relates one field to another

_SECTIONS = ("start", "goal", "wind", "control", "planner", "obstacles", "events",
             "setpoint_steps", "rendezvous")
_OBSTACLE_KINDS: dict[str, type] = {"sphere": Sphere, "building": Building, "mineshaft": Mineshaft}
_EVENT_FIELDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    # kind: (the fields it may hold besides t_s and kind, those it must give)
    "obstacle-appears": (("obstacle",), ("obstacle",)),
    "target-moves": (("position",), ("position",)),
    "shaft-moves": (("top", "obstacle", "position"), ("top",)),
}


def _build_mission(root: Table, path: Path) -> Mission:
    head = read(root, Mission, extra=_SECTIONS)
    duration = head["duration_s"]
    goal_table = root.table("goal")
    goal = Goal(**read(goal_table, Goal)) if goal_table is not None else None
    obstacles = _read_obstacles(root)
    events = _read_events(root, duration, obstacles, goal)
    rendezvous = _read_rendezvous(root.table("rendezvous"))
    per_plan = ((rendezvous.step_s, "a rendezvous step") if rendezvous is not None and head["kind"] == "rendezvous"
                else (duration, "duration_s"))
    mission = Mission(
        id=path.stem,
        **head,
        start=StartState(**read(root.table("start"), StartState)),
        goal=goal,
        wind=MissionWind(**read(root.table("wind"), MissionWind)),
        control=ControlSpec(**read(root.table("control"), ControlSpec)),
        obstacles=obstacles,
        events=events,
        setpoint_steps=_read_setpoint_steps(root, duration),
        rendezvous=rendezvous,
        planner=_read_planner(root.table("planner"), *per_plan),
        source=path,
    )
    _check_mission(root, mission)
    return mission


def _kind(table: Table, kinds) -> str:
    """A table's required ``kind``, one of ``kinds`` (read as a declared choice)."""
    if not table.has("kind"):
        table.fail("kind", f"missing required field (one of {', '.join(kinds)})")
    return Setting("choice", "", choices=tuple(kinds)).read(table, "kind")


def _read_obstacles(root: Table) -> tuple[Obstacle, ...]:
    obstacles: list[Obstacle] = []
    names: set[str] = set()
    for index, table in enumerate(root.tables("obstacles", MAX_OBSTACLES)):
        kind = _kind(table, _OBSTACLE_KINDS)
        values = read(table, _OBSTACLE_KINDS[kind], defaults={"name": f"{kind}-{index + 1}"}, extra=("kind",),
                      where=f" for a {kind}")
        if values["name"] in names:
            table.fail("name", f"duplicate obstacle name {values['name']!r}")
        names.add(values["name"])
        obstacles.append(_OBSTACLE_KINDS[kind](**values))
    return tuple(obstacles)


def _read_events(root: Table, duration: float, obstacles: tuple[Obstacle, ...],
                 goal: Goal | None) -> tuple[Event, ...]:
    """Read ``[[events]]``, checked against the obstacles: each ``appears_at_s`` > 0 is named by
    exactly one obstacle-appears event at that time, and no event names one known from the start."""
    scene = _Scene({o.name: o for o in obstacles}, goal)
    events: list[Event] = []
    for table in root.tables("events", MAX_EVENTS):
        kind = _kind(table, EVENT_KINDS)
        allowed, required = _EVENT_FIELDS[kind]
        values = read(table, Event, only=("t_s", "kind", *allowed), required=required, where=f" for {kind}")
        t = values["t_s"]
        if t > duration:
            table.fail("t_s", f"{fmt(t)} s is after the end of the flight ({fmt(duration)} s)")
        if events and t <= events[-1].t_s:
            table.fail("t_s", f"{fmt(t)} s is not after the previous event "
                              f"({fmt(events[-1].t_s)} s); events must be in increasing time")
        _EVENT_CHECKS[kind](table, values, scene)
        events.append(Event(**values))
    for index, obstacle in enumerate(obstacles):
        if obstacle.appears_at_s > 0 and obstacle.name not in scene.appears:
            raise root.document.error(("obstacles", index, "appears_at_s"),
                                      f"{obstacle.name!r} appears at {fmt(obstacle.appears_at_s)} s but no "
                                      "obstacle-appears event names it; add one")
    return tuple(events)


@dataclass
class _Scene:
    """What the event checks need: the obstacles by name, the goal, detections so far."""

    obstacles: dict[str, Obstacle]
    goal: Goal | None
    appears: dict[str, float] = dataclasses.field(default_factory=dict)

    def named(self, table: Table, name: str, *types: type) -> Obstacle:
        """The obstacle ``name`` of one of ``types``, else an error at ``table.obstacle``."""
        if name not in self.obstacles:
            known = ", ".join(self.obstacles) or "none"
            table.fail("obstacle", f"no obstacle named {name!r} (obstacles: {known})")
        obstacle = self.obstacles[name]
        if types and not isinstance(obstacle, types):
            table.fail("obstacle", f"{name!r} is a {obstacle.kind}, expected a {types[0].kind}")
        return obstacle


def _check_obstacle_appears(table: Table, values: dict, scene: _Scene) -> None:
    obstacle, t = scene.named(table, values["obstacle"]), values["t_s"]
    if obstacle.name in scene.appears:
        table.fail("obstacle", f"{obstacle.name!r} already appears at {fmt(scene.appears[obstacle.name])} s")
    if obstacle.appears_at_s == 0.0:  # known from the start: an event must not hide it until then
        table.fail("obstacle", f"{obstacle.name!r} is known from the start (appears_at_s = 0); to detect it at "
                               f"{fmt(t)} s give it appears_at_s = {fmt(t)}")
    if obstacle.appears_at_s != t:
        table.fail("t_s", f"{fmt(t)} s disagrees with obstacle {obstacle.name!r}'s "
                          f"appears_at_s = {fmt(obstacle.appears_at_s)} s")
    scene.appears[obstacle.name] = t


def _check_target_moves(table: Table, values: dict, scene: _Scene) -> None:
    if scene.goal is None:
        table.fail("kind", "target-moves needs a [goal] to move")


def _check_shaft_moves(table: Table, values: dict, scene: _Scene) -> None:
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


_EVENT_CHECKS: dict[str, Callable[[Table, dict, _Scene], None]] = {
    "obstacle-appears": _check_obstacle_appears,
    "target-moves": _check_target_moves,
    "shaft-moves": _check_shaft_moves,
}


def _read_setpoint_steps(root: Table, duration: float) -> tuple[SetpointStep, ...]:
    steps: list[SetpointStep] = []
    for table in root.tables("setpoint_steps", MAX_SETPOINT_STEPS):
        values = read(table, SetpointStep)
        if values["t_s"] > duration:
            table.fail("t_s", f"{fmt(values['t_s'])} s is after the end of the flight ({fmt(duration)} s)")
        if steps and values["t_s"] < steps[-1].t_s:
            table.fail("t_s", f"{fmt(values['t_s'])} s is before the previous step ({fmt(steps[-1].t_s)} s)")
        if values["state"] in _ANGULAR_STATES:
            values["value"] = math.radians(values["value"])
        steps.append(SetpointStep(**values))
    return tuple(steps)


def _read_rendezvous(table: Table | None) -> RendezvousSpec | None:
    if table is None:
        return None
    spec = RendezvousSpec(**read(table, RendezvousSpec))
    if spec.min_separation_m >= spec.visibility_m:
        table.fail("min_separation_m", f"must be below visibility_m ({fmt(spec.visibility_m)} m)")
    return spec


def _read_planner(table: Table | None, duration: float, what: str = "duration_s") -> PlannerSpec:
    """``[planner]``; ``duration``: how long one plan may fly (``what``: the mission's
    ``duration_s``, or a rendezvous's step), the default arrival time."""
    values = read(table, PlannerSpec)
    if values["method"] == "output-space":
        for key in ("w", "arrival_s"):
            if table is not None and table.has(key):
                table.fail(key, "only used by method 'direct' (output-space flies in duration_s)")
        values["arrival_s"] = duration
    elif values["arrival_s"] is None:
        values["arrival_s"] = duration
    elif values["arrival_s"] > duration:
        table.fail("arrival_s", f"{fmt(values['arrival_s'])} s exceeds {what} ({fmt(duration)} s)")
    return PlannerSpec(**values)


_NEEDS_GOAL = ("hover", "trajectory", "retarget")


def _check_mission(root: Table, m: Mission) -> None:
    """Cross-field rules: what each kind needs and forbids."""
    def fail(path: KeyPath, problem: str) -> NoReturn:
        raise root.document.error(path, problem)

    if m.kind in _NEEDS_GOAL and m.goal is None:
        fail(("goal",), f"missing [goal] table, required for kind {m.kind!r}")
    if m.kind == "rendezvous":
        if m.rendezvous is None:
            fail(("rendezvous",), "missing [rendezvous] table, required for kind 'rendezvous'")
        if m.goal is not None:
            fail(("goal",), "not used by kind 'rendezvous' (each step's goal is the circumcentre)")
        if m.planner.arrival_s > m.rendezvous.step_s:
            fail(("planner", "arrival_s"), f"{fmt(m.planner.arrival_s)} s is longer than a "
                                           f"rendezvous step ({fmt(m.rendezvous.step_s)} s)")
        try:
            m.rendezvous_steps(None)
        except MissionError as err:
            fail(("rendezvous", "steps"), err.problem)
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
