"""Section 4.4's gradient study and the chapter 3 report's pieces, on small settings."""

import numpy as np
import pytest
from rendering import assert_renders_from_json

from quad_drake import missions
from quad_drake.planning import gradients
from quad_drake.planning.output_space import OutputSpacePlanner
from quad_drake.planning.problem import PlanningProblem
from quad_drake.planning.bases import condition_table
from quad_drake.reports import write_report_files
from quad_drake.reports.chapter3 import (
    Chapter3Report,
    gradient_study,
    iterations_table,
    plot_topology,
    timing_table,
    topology,
    write_report,
)


@pytest.fixture(scope="module")
def mission_ii():
    problem = PlanningProblem.from_mission(missions.load("ii-b"))
    return problem, OutputSpacePlanner(problem).solve().coefficients.ravel()


@pytest.mark.parametrize("where", ["optimum", "perturbed"])
def test_analytic_gradient_agrees_with_autodiff_and_finite_differences(mission_ii, where):
    problem, optimum = mission_ii
    a = optimum if where == "optimum" else optimum + np.random.default_rng(2).normal(0, 0.05, optimum.size)
    result = gradients.study(OutputSpacePlanner(problem), a, repeats=2)
    assert result.value_check < 1e-12  # the AD route evaluates the same function
    assert result.max_difference["autodiff"] < 1e-9
    assert result.max_difference["finite_difference"] < 1e-5
    assert result.rows > 100 and result.variables == 24


def test_topology_grid_is_centred_on_the_optimum(mission_ii):
    optimum, grids = topology("laguerre", pairs=((0, 1),), points=5, half_width=0.5)
    offsets, cost = grids[(0, 1)]
    assert cost.shape == (5, 5) and np.all(np.isfinite(cost))
    assert offsets[2] == 0.0 and optimum.size == 24


def test_topology_figure(tmp_path):
    assert plot_topology(tmp_path / "t.png", "monomial", pairs=((2, 3),), points=5).stat().st_size > 5000


def test_the_report_renders_from_its_json(tmp_path):
    """The report's studies on one basis, written as write_report writes them (no figures)."""
    cond = condition_table(5, (7.0, 25.0))
    report = Chapter3Report(iterations_table(("laguerre",)), timing_table(repeats=1), gradient_study(),
                            {f"{name}|{T}|{'scaled' if scaled else 'raw'}": v for (name, T, scaled), v in cond.items()})
    write_report_files(tmp_path, "report", report)
    assert_renders_from_json(tmp_path, "report", Chapter3Report)


@pytest.mark.slow
def test_full_report(tmp_path):
    path = write_report(tmp_path, quick=True)
    text = path.read_text()
    assert "Table 3.1" in text and "Table 3.2" in text and "AutoDiffXd" in text
    assert_renders_from_json(tmp_path, "report", Chapter3Report)
