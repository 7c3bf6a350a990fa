"""The mission-file reference, ``docs/mission-files.md`` (``quad-drake missions --reference``):
every field of a mission file with its type, unit, default, bounds and meaning, generated from
the declarations in :mod:`quad_drake.missions` (so it cannot drift from them), and what the
largest accepted inputs cost.
"""

from __future__ import annotations

from quad_drake.limits import (
    DURATION,
    MAX_EVENTS,
    MAX_OBSTACLES,
    MAX_SETPOINT_STEPS,
    MAX_VEHICLE_STEPS,
    MAX_VEHICLES,
)
from quad_drake.missions import (
    Building,
    ControlSpec,
    Event,
    Goal,
    Mineshaft,
    Mission,
    MissionWind,
    PlannerSpec,
    RendezvousSpec,
    SetpointStep,
    Sphere,
    StartState,
)
from quad_drake.schema import fmt

__all__ = ["reference_markdown"]

_UNNAMED = {"name": "`<kind>-<n>`"}
_REFERENCE_SECTIONS = (
    ("top level", Mission, "Required: `description`, `kind`, `duration_s`.", None),
    ("[start]", StartState, "Default: hover at the origin.", None),
    ("[goal]", Goal, "Required for kinds hover, trajectory and retarget; not allowed for rendezvous.", None),
    ("[wind]", MissionWind, "Default: no wind.", None),
    ("[control]", ControlSpec, "", None),
    ("[planner]", PlannerSpec, "`w` and `arrival_s` only with `method = \"direct\"`.",
     {"arrival_s": "duration_s"}),
    ('[[obstacles]] kind = "sphere"', Sphere, f"At most {MAX_OBSTACLES} obstacles, names unique.", _UNNAMED),
    ('[[obstacles]] kind = "building"', Building, "An infinitely tall superellipse column (eq. 3.40–3.41).",
     _UNNAMED),
    ('[[obstacles]] kind = "mineshaft"', Mineshaft, "A vertical cylinder below ground (mission iii).", _UNNAMED),
    ("[[events]]", Event, f"At most {MAX_EVENTS}, in strictly increasing time. obstacle-appears: `obstacle`; "
     "target-moves: `position`; shaft-moves: `top` [, `obstacle`] [, `position`].", None),
    ("[[setpoint_steps]]", SetpointStep, f"Kind regulation only; at most {MAX_SETPOINT_STEPS}, in "
     "non-decreasing time.", None),
    ("[rendezvous]", RendezvousSpec, "Kind rendezvous only; `min_separation_m` below `visibility_m`, "
     f"`steps × step_s` within `duration_s`, vehicles × steps at most {MAX_VEHICLE_STEPS}.", None),
)


def _cost_lines() -> list[str]:
    """What the largest accepted inputs cost (measured on a shared 2-core machine under a 4 GB
    address-space cap, ``tests/test_bounds.py``; docs/decisions.md, "Work bounded by its inputs")."""
    from quad_drake.limits import (MAX_FLOWN_VEHICLE_SECONDS, MAX_FLOWN_VEHICLES, MAX_RUNS,
                                   PLANT_MASS, WORKERS)

    return [
        "## Cost of the largest accepted inputs", "",
        "Every bound below that bounds work is chosen so that the largest accepted input runs in "
        "bounded time and memory; measured on a shared 2-core machine, each under a 4 GB "
        "address-space cap (`tests/test_bounds.py`):", "",
        "| input | largest accepted | time | memory |", "|---|---|---|---|",
        f"| mission, LQR (`fly`) | `duration_s = {fmt(DURATION.hi)}` | about 20 s (plan, simulation, figures); "
        "with `delay_s = 1` (unstable) over 5 min | 0.3 GB |",
        "| mission, MBPC (`fly --controller mbpc`) | any | 0.6 s per simulated second for a 60 s flight, "
        "10 s per simulated second early in a 600 s one (each tick re-solves the whole remaining "
        "horizon), then figures about twice the simulation; a progress bar shows the simulation | 0.35 GB |",
        f"| rendezvous, `--kinematic` | {MAX_VEHICLES} vehicles × {MAX_VEHICLE_STEPS // MAX_VEHICLES} steps "
        f"(vehicles × steps ≤ {MAX_VEHICLE_STEPS}) | 5.5 min (law, summary and figures; 1000 × 1: 45 s) | under 4 GB |",
        f"| rendezvous, flown | {MAX_FLOWN_VEHICLES} vehicles; vehicles × steps × step_s ≤ "
        f"{fmt(MAX_FLOWN_VEHICLE_SECONDS)} s | 50 vehicles × 60 s: 3.4 min (0.02–0.07 s a simulated "
        "vehicle-second; a progress bar shows it) | under 4 GB (0.3 GB at 20 vehicles) |",
        f"| sweep (`sweep`) | {MAX_RUNS} runs, {int(WORKERS.hi)} workers | the runs' flights ÷ the "
        "workers; the design of 100000 runs, every value checked, in seconds | the table, plus one "
        "flight (≤ 0.35 GB) per worker |", "",
        "A sweep's parameters are read as the mission fields they replace (`delay_s` as "
        "`[control] delay_s`, `wind_x` as one number of `[wind] constant`, `dx` of "
        f"`[start] position`, …; `mass_kg` {PLANT_MASS}), so a sweep is refused exactly where a "
        "mission file would be. A flown rendezvous larger than its bounds is refused before "
        "anything is built (`--kinematic` takes the law alone).", "",
    ]


def reference_markdown() -> str:
    """``docs/mission-files.md``: every field of a mission file with its type, unit, default,
    bounds and meaning, generated from the declarations in :mod:`quad_drake.missions`."""
    from quad_drake.schema import MAX_FILE_BYTES, MAX_NESTING, MAX_NUMBER_CHARS, field_rows

    lines = [
        "# Mission files (generated by `quad-drake missions --reference`; do not edit)", "",
        "A mission is a TOML file (`missions/<id>.toml`, or any path); its id is the file's stem. "
        "Earth axes, x north, y east, **z down**; metres, seconds; angles in degrees in the file "
        "(stored in radians). Unknown keys, values outside their bounds, NaN and infinities are "
        "refused with one line naming the file, the field path (0-based indices) and the line. "
        f"Only a regular file is read (a directory, FIFO, device or link loop is refused, named); one "
        f"larger than {MAX_FILE_BYTES} bytes, nested more than {MAX_NESTING} levels deep (brackets or "
        f"dotted keys) or holding a number written with more than {MAX_NUMBER_CHARS} characters is "
        "refused before it is parsed. The bounds are in `quad_drake/limits.py`.", "",
    ]
    lines += _cost_lines()
    for title, cls, note, defaults in _REFERENCE_SECTIONS:
        lines += [f"## {title}", ""] + ([note, ""] if note else [])
        lines += ["| key | type | unit | default | bounds | meaning |", "|---|---|---|---|---|---|"]
        lines += [f"| `{key}` | {kind} | {unit} | {default} | {bounds} | {doc} |"
                  for key, kind, unit, default, bounds, doc in field_rows(cls, defaults)]
        lines.append("")
    return "\n".join(lines)
