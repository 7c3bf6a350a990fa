"""The chapter 5 reproduction report (quad_drake.reports.chapter5), in quick mode."""

import json
import math

import pytest
from rendering import assert_renders_from_json

from quad_drake.cli import main
from quad_drake.reports.chapter5 import Chapter5Report, bang_bang, eq549_optimum, equivalent_w
from quad_drake.vehicle import DRAGANFLYER_V


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch5")
    assert main(["report", "--chapter", "5", "--quick", "--out", str(out)]) == 0  # the CLI's dispatch
    return out, (out / "report.md").read_text(), json.loads((out / "report.json").read_text())


def test_bang_bang_matches_the_closed_form_for_a_5_m_climb():
    limits = DRAGANFLYER_V.limits
    bb = bang_bang(5.0, limits.u1_max, limits.u1_min)
    a1, a2 = limits.u1_max - 9.81, 9.81 - limits.u1_min
    s = 1 / a1 + 1 / a2
    assert bb["t_final_s"] == pytest.approx(math.sqrt(2 * 5.0 / s) * s)
    # distance covered: v²/(2 a1) + v²/(2 a2) = 5 m
    assert bb["v_peak"] ** 2 * s / 2 == pytest.approx(5.0)


def test_eq549_optimum_and_equivalent_w_are_inverse():
    t = eq549_optimum(0.3, 5.0, 5.0)
    assert t > 5.0
    assert equivalent_w(t, 5.0, 5.0) == pytest.approx(0.3)


def test_quick_report_writes_markdown_json_and_figures(report):
    out, md, data = report
    assert md.startswith("# Chapter 5 reproduction")
    figures = [f for study in ("min_time", "arrival", "w_sweep", "table_5_1", "radial", "topology")
               for f in data[study]["figures"]]
    assert len(figures) == 11
    for name in figures:
        assert (out / name).stat().st_size > 1000, name
        assert f"({name})" in md
    assert data["mode"] == "quick"


def test_the_report_renders_from_its_json(report):
    assert_renders_from_json(report[0], "report", Chapter5Report)


def test_minimum_time_is_within_25_percent_of_bang_bang(report):
    run = report[2]["min_time"]
    assert run["run"]["success"], run["run"]["message"]
    assert 1.0 <= run["run"]["ratio_to_bang_bang"] <= 1.25


def test_table_5_1_each_plan_is_best_at_its_own_cost(report):
    _, md, data = report
    assert "| Min Fuel |" in md and "| Min Distance |" in md
    rows = data["table_5_1"]["rows"]
    fuel, distance = rows["min_fuel"], rows["min_distance"]
    assert fuel["success"], fuel["message"]
    assert distance["success"], distance["message"]
    assert fuel["fuel_cost"] < distance["fuel_cost"]
    assert distance["distance_cost"] < fuel["distance_cost"]


def test_failures_are_listed_not_hidden(report):
    _, md, data = report
    rows = [data["min_time"]["run"], *data["arrival"]["rows"], *data["w_sweep"]["rows"],
            *data["table_5_1"]["rows"].values(), *data["radial"]["rows"], data["topology"]["run"]]
    failed = [r for r in rows if not r["success"]]
    assert len(data["failed_runs"]) == len(failed)
    assert md.count("**no**") >= len(failed)


def test_topology_grids_are_square_and_mask_singular_points(report):
    data = report[2]["topology"]
    n = data["points"]
    for grid in data["grids"]:
        for key in ("cost", "max_speed", "min_clearance"):
            assert len(grid[key]) == n and all(len(row) == n for row in grid[key])
        masked = sum(v is None for row in grid["cost"] for v in row)
        assert masked == grid["singular_points"]
    assert data["singular_points"] > 0  # the speed coefficient's grid reaches λ <= 0 (section 8.4)
