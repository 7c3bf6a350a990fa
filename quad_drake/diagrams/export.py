"""Write every builder's block diagram (Drake's ``GetGraphvizString``) to ``diagrams/``.

System ids in Drake's Graphviz text change from run to run; :func:`canonical_graphviz` renumbers
them in order of appearance so the committed files are stable and a test can spot stale ones.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

from quad_drake.diagrams.combined import build_combined_diagram
from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.diagrams.mbpc import build_mbpc_diagram
from quad_drake.diagrams.swarm import build_swarm_diagram
from quad_drake.missions import load as load_mission
from quad_drake.online.planners import FLIGHT_DIRECT_PLAN, FlightPlanner
from quad_drake.online.world import world_at
from quad_drake.rendezvous.law import CircumcenterLaw


def _online(build, mission_id: str):
    """An on-line diagram of ``mission_id`` around its first plan (full model, default loop)."""
    mission = load_mission(mission_id)
    planner = FlightPlanner(mission)
    world = world_at(mission, 0.0)
    first = planner.plan(world)
    return build(LqrConfig(model="full", reference=first.reference), mission, planner, first, world).diagram


def _swarm(mission_id: str):
    """The rendezvous diagram of ``mission_id`` (full models, the default law)."""
    mission = load_mission(mission_id)
    spec = mission.rendezvous
    law = CircumcenterLaw(spec.visibility_m, spec.step_s)
    return build_swarm_diagram(LqrConfig(model="full"), law, spec.positions, spec.steps, FLIGHT_DIRECT_PLAN,
                               mission.planner.arrival_s, mission.planner.w, spec.min_separation_m).diagram


BUILDERS = {
    "lqr_full": lambda: build_lqr_diagram(LqrConfig(model="full")).diagram,
    "lqr_control": lambda: build_lqr_diagram(LqrConfig(model="control")).diagram,
    "lqr_sensors_full": lambda: build_lqr_diagram(LqrConfig(model="full", feedback="sensors")).diagram,
    "mbpc_full": lambda: _online(build_mbpc_diagram, "ii-a"),
    "combined_full": lambda: _online(build_combined_diagram, "iv"),
    "swarm_full": lambda: _swarm("rendezvous-1"),
}
"""Diagram name → function building it with default settings."""
DEPTHS = {"swarm_full": 2}
"""Graphviz depth of a diagram drawn deeper than one level (the swarm: its vehicles' insides)."""

DIAGRAMS_DIR = Path(__file__).resolve().parents[2] / "diagrams"
_ID = re.compile(r"\b(_|clusters?|s)(\d+)")


def canonical_graphviz(text: str) -> str:
    """``text`` with Drake's system ids renumbered 0, 1, 2, … in order of first appearance and
    each run of edge lines sorted (Drake emits edges in pointer order)."""
    ids: dict[str, str] = {}

    def renumber(match):
        number = ids.setdefault(match.group(2), str(len(ids)))
        return match.group(1) + number

    lines, edges = [], []
    for line in _ID.sub(renumber, text).splitlines():
        if " -> " in line:
            edges.append(line)
            continue
        lines.extend(sorted(edges))
        edges = []
        lines.append(line)
    lines.extend(sorted(edges))
    return "\n".join(lines) + "\n"


def graphviz_texts() -> dict[str, str]:
    """Canonical Graphviz text of every builder's diagram."""
    return {name: canonical_graphviz(build().GetGraphvizString(max_depth=DEPTHS.get(name, 1)))
            for name, build in BUILDERS.items()}


def write_diagrams(out: Path = DIAGRAMS_DIR) -> tuple[list[Path], bool]:
    """Write ``<name>.dot`` (and ``<name>.svg`` when Graphviz's ``dot`` is installed).

    Returns the written paths and whether SVGs were rendered.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    dot = shutil.which("dot")
    written = []
    for name, text in graphviz_texts().items():
        path = out / f"{name}.dot"
        path.write_text(text)
        written.append(path)
        if dot:
            svg = out / f"{name}.svg"
            subprocess.run([dot, "-Tsvg", str(path), "-o", str(svg)], check=True)
            written.append(svg)
    return written, dot is not None
