"""The chapter 4 on-line report (quad_drake.reports.chapter4_online), in quick mode: LQR only,
MBPC and the combined controller on missions i-a and iv, through the CLI's dispatch."""

import json

import numpy as np
import pytest
from rendering import assert_renders_from_json

from quad_drake.cli import main
from quad_drake.online.config import OnlineConfig
from quad_drake.reports.chapter4_online import NAME, CONTROLLERS, QUICK_MISSIONS, Chapter4Report, control_effort, fly_one
from quad_drake.vehicle import G


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch4-online")
    assert main(["report", "--chapter", "4", "--quick", "--out", str(out)]) == 0
    md = (out / "reproduction-ch4-online.md").read_text()
    data = json.loads((out / "reproduction-ch4-online.json").read_text())
    rows = {(r["mission"], r["controller"]): r for r in data["rows"]}
    return out, md, data, rows


def _table_rows(md):
    """The markdown table's rows as ``{(mission, controller label): cells}``."""
    lines = md.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| mission | controller |"))
    header = [c.strip() for c in lines[start].strip("|").split("|")]
    table = {}
    for line in lines[start + 2:]:
        if not line.startswith("| "):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert len(cells) == len(header), line
        table[(cells[0], cells[1])] = dict(zip(header, cells))
    return table


def test_one_row_per_mission_and_controller_in_json_and_markdown(report):
    out, md, data, rows = report
    assert data["mode"] == "quick" and data["models"] == ["control"]
    assert set(rows) == {(m, c) for m in QUICK_MISSIONS for c in CONTROLLERS}
    assert all(r["status"] == "flown" for r in rows.values())
    table = _table_rows(md)
    labels = {"lqr": "LQR only", "mbpc": "MBPC", "combined": "combined"}
    for (mission, controller), row in rows.items():
        cells = table[(mission, labels[controller])]
        assert float(cells["arrival error (m)"]) == pytest.approx(row["final_position_error_m"], abs=5e-4)
        assert cells["re-plans flown / attempted"].startswith(f"{row['replans']} / {row['replan_attempts']}")
    for name in data["figures"]:
        assert (out / "reproduction-ch4-online" / name).stat().st_size > 1000, name
        assert f"(reproduction-ch4-online/{name})" in md
    assert "replans-iv.png" in data["figures"]


def test_the_report_renders_from_its_json(report):
    assert_renders_from_json(report[0], NAME, Chapter4Report)


def test_the_numbers_tell_the_thesis_story_on_mission_iv(report):
    rows = report[3]
    lqr, mbpc, combined = (rows[("iv", c)] for c in ("lqr", "mbpc", "combined"))
    # LQR alone flies its first plan through the sphere that appears at 5 s; the others do not.
    assert lqr["collided"] and lqr["min_clearance_m"] < 0
    assert not combined["collided"] and combined["min_clearance_m"] > 0 and combined["reached_goal"]
    assert combined["airborne_clearance_m"] >= combined["min_clearance_m"]
    assert rows[("i-a", "lqr")]["min_clearance_m"] is None  # a climb in the open
    assert not mbpc["collided"] and mbpc["min_clearance_m"] > 0
    # The combined controller re-plans on the event; MBPC re-solves every tick of its period.
    assert combined["replans"] >= 1
    period = report[2]["online"]["mbpc_period_s"]
    arrival = (1.0 - OnlineConfig.arrival_reserve) * 15.0  # MBPC's first plan, and so its ticks, arrive early
    assert mbpc["replan_attempts"] >= 0.9 * (arrival - 0.5) / period and mbpc["replans"] > 10 * combined["replans"]
    assert rows[("i-a", "mbpc")]["replans"] > 10 and rows[("i-a", "lqr")]["replans"] == 0
    # Computation: LQR one solve, combined a few, MBPC many more.
    assert lqr["replan_computation_s"] == 0 and lqr["computation_s"] == pytest.approx(lqr["first_plan_s"])
    assert mbpc["computation_s"] > 3 * combined["computation_s"] > 0
    for row in rows.values():
        assert row["computation_s"] == pytest.approx(row["first_plan_s"] + sum(s[1] for s in row["solves"]))
        assert row["control_effort"] > 0


def test_control_effort_is_the_held_squared_departure_from_hover():
    t = np.array([0.0, 0.05, 0.10])
    u = np.array([[G + 1.0, 0.0, 2.0, 0.0], [G, 0.0, 0.0, 0.0], [G + 5.0, 0.0, 0.0, 0.0]])
    assert control_effort(t, u) == pytest.approx((1.0 + 4.0) * 0.05)  # the last sample is held for no time
    assert control_effort(t, np.tile([G, 0.0, 0.0, 0.0], (3, 1))) == 0.0


def test_a_flight_that_cannot_be_planned_is_a_row_not_a_crash(tmp_path):
    mission = tmp_path / "unreachable.toml"
    mission.write_text('description = "goal inside a sphere"\nkind = "trajectory"\nduration_s = 5.0\n'
                       '[goal]\nposition = [3.0, 0.0, 0.0]\n[[obstacles]]\nkind = "sphere"\nname = "rock"\n'
                       'centre = [3.0, 0.0, 0.0]\nradius = 1.0\n')
    flight = fly_one(str(mission), "combined", model="control")
    assert flight.log is None and flight.row.status.startswith("PlanFailedError")
