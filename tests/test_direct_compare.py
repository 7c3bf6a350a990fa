"""The direct-method / output-space comparison (quad_drake.reports.planner_comparison) in its quick
setting, and the direct method's re-plan from a moving state: position, velocity, acceleration
and jerk continuous at the junction (thesis eq. 5.24–5.29, as the planner's docstring states)."""

import json
import math

import numpy as np
import pytest

from quad_drake import missions
from quad_drake.reports.planner_comparison import (
    FIELDS,
    compare_planners,
    direct_poor_guess,
    markdown_table,
    summarise,
    write_comparison,
)
from quad_drake.planning.direct.planner import Boundary, DirectMethodPlanner

POOR = 1


@pytest.fixture(scope="module")
def rows():
    return compare_planners(missions=("ii-b",), repeats=1, poor_guesses=POOR, seed=0)


def test_rows_cover_both_planners_and_all_guess_kinds(rows):
    assert len(rows) == 2 * (1 + POOR)
    assert {(r["planner"], r["guess"]) for r in rows} == {
        ("direct", "default"), ("output-space", "zero"),
        *{(p, f"poor-{k + 1}") for p in ("direct", "output-space") for k in range(POOR)},
    }  # fmt: skip
    for r in rows:
        assert set(FIELDS) <= set(r)
        assert r["mission"] == "ii-b"
        assert r["kind"] == ("default" if r["guess"] in ("default", "zero") else "poor")
        assert isinstance(r["success"], bool) and isinstance(r["from_guess"], bool)
        assert r["from_guess"] <= r["success"]  # converging without fallbacks implies success
        assert isinstance(r["evaluations"], int) and r["evaluations"] >= 1
        assert r["refinements"] >= 0
        assert math.isfinite(r["median_solve_s"]) and 0.0 < r["median_solve_s"] < 60.0
        if r["success"]:
            assert math.isfinite(r["cost"])
            assert 0.0 < r["t_final"] <= missions.load("ii-b").duration_s + 1e-6
    # both default guesses solve mission ii-b
    assert all(r["success"] for r in rows if r["kind"] == "default")


def test_summary_table_and_files(rows, tmp_path):
    summary = summarise(rows)
    assert set(summary["per_planner"]) == {"ii-b/direct", "ii-b/output-space"}
    for s in summary["per_planner"].values():
        assert s["poor"] == POOR
        assert 0.0 <= s["poor_from_guess_rate"] <= s["poor_success_rate"] <= 1.0
        assert s["poor_time_ratio"] > 0
    assert isinstance(summary["claim_holds"], bool) and summary["missions"] == 1
    table = markdown_table(rows, summary)
    assert table.count("\n| ii-b |") == len(rows) + 2  # rows + one summary line per planner
    md, js = write_comparison(tmp_path / "cmp.md", rows=rows)
    assert md.read_text().startswith("# Direct method vs output-space planner")
    data = json.loads(js.read_text())  # strict JSON (no NaN)
    assert len(data["rows"]) == len(rows) and "summary" in data


def test_a_comparison_without_poor_guesses_writes_dashes_not_nan(rows, tmp_path):
    """No poor guesses: the rates are NaN in the summary, None in the JSON, ``—`` in the markdown
    (the .md is rendered from the JSON by the one report writer)."""
    defaults = [r for r in rows if r["kind"] == "default"]
    md, js = write_comparison(tmp_path / "none", rows=defaults)
    assert json.loads(js.read_text())["summary"]["per_planner"]["ii-b/direct"]["poor_success_rate"] is None
    text = md.read_text()
    assert "nan" not in text and "| ii-b | direct | — | — |" in text


def test_a_failed_solve_is_written_with_dashes(rows, tmp_path):
    """A row whose solve failed has no cost or final time (NaN; None in the JSON the markdown
    is rendered from): the table shows a dash."""
    failed = [dict(rows[0], cost=float("nan"), t_final=float("nan"), success=False)] + rows[1:]
    md, _ = write_comparison(tmp_path / "failed", rows=failed)
    assert "| NO |" in md.read_text() and "nan" not in md.read_text()


def test_poor_guesses_are_seeded_and_differ_from_the_default():
    planner = DirectMethodPlanner(missions.load("ii-b"))
    a = direct_poor_guess(planner, np.random.default_rng(3))
    b = direct_poor_guess(planner, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (planner.n_var,) and not np.allclose(a, planner.guess_through(planner.detour_waypoints()))


@pytest.mark.parametrize("name", ["i-w075", "ii-b"])
def test_replan_from_moving_state_is_continuous_to_jerk(name):
    t = 3.0
    planner = DirectMethodPlanner(missions.load(name))
    first = planner.solve()
    assert first.success, first.message
    flat = first.reference.flat([t])[:, :, 0]
    start = Boundary.from_flat(flat)
    assert start.moving
    again = planner.replan(start, t)
    assert again.success, again.message
    new = again.reference.flat([0.0])[:4, :, 0]
    old = flat[:4]
    # position, velocity, acceleration, jerk of x, y, z, ψ: equal to 1e-6 relative
    np.testing.assert_allclose(new, old, rtol=1e-6, atol=1e-6 * max(1.0, np.abs(old).max()))
    x0, _ = first.reference.states_inputs([t])
    x1, _ = again.reference.states_inputs([0.0])
    np.testing.assert_allclose(x1[0], x0[0], atol=1e-6)  # the 12 states agree too


def test_a_replan_depends_on_its_arguments_not_on_the_replans_before():
    """Re-plans share their planner's programs (planning/program.py ProgramCache, rebound to
    each re-plan's rows and bounds): a re-plan after others of the same shape, and the same
    re-plan by a new planner, give the same plan, so one diagram flown twice flies one flight."""
    mission = missions.load("ii-b")
    planner = DirectMethodPlanner(mission)
    first = planner.solve()
    (x_a, x_b), _ = first.reference.states_inputs([1.0, 3.0])
    once = planner.replan(x_a, 1.0, previous=first)
    other = planner.replan(x_b, 3.0, previous=first)
    again = planner.replan(x_a, 1.0, previous=first)
    fresh = DirectMethodPlanner(mission).replan(x_a, 1.0, previous=first)
    assert once.success and other.success and other.nodes == once.nodes
    assert other.t_final != once.t_final  # another problem of the same shape came between
    for result in (again, fresh):
        assert result.evaluations == once.evaluations
        np.testing.assert_array_equal(result.variables, once.variables)
