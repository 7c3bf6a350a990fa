"""Random connected swarms (issue 13): the seeded generator, Ando's constraint on them, the hold
rule, the sweep row, the spec and a small sweep through the engine with its figures."""

import numpy as np
import pandas as pd
import pytest

from quad_drake.analysis.swarms import SPEC, law_names, write_figures
from quad_drake.analysis.sweep import run_sweep
from quad_drake.analysis.sweep_spec import design, load_spec
from quad_drake.rendezvous import CircumcenterLaw
from quad_drake.rendezvous.swarm import (
    closest_approach,
    connected,
    random_swarm,
    swarm_rendezvous,
)

FUNCTION = "quad_drake.rendezvous.swarm:swarm_rendezvous"


def test_swarms_are_connected_spaced_and_reproducible_from_their_seed():
    law = CircumcenterLaw()
    for seed in range(20):
        swarm = random_swarm(int(5 + 10 * seed), seed)
        assert swarm.shape == (5 + 10 * seed, 3) and connected(law.visible(swarm))
        gaps = np.linalg.norm(swarm[:, None] - swarm[None], axis=2) + np.diag(np.full(len(swarm), np.inf))
        assert gaps.min() >= 2.0
    assert np.array_equal(random_swarm(30, 4), random_swarm(30, 4))
    assert not np.array_equal(random_swarm(30, 4), random_swarm(30, 5))


def test_connected_sees_a_split_graph():
    seen = np.zeros((4, 4), dtype=bool)
    seen[0, 1] = seen[1, 0] = seen[2, 3] = seen[3, 2] = True
    assert not connected(seen)
    seen[1, 2] = seen[2, 1] = True
    assert connected(seen)


@pytest.mark.parametrize("centre", ["exact", "thesis"])
def test_ando_never_loses_a_link_on_random_swarms(centre):
    for seed in range(12):
        row = swarm_rendezvous(int(5 + 4 * seed), seed, centre=centre, constraint="ando", max_rounds=40)
        assert row["links_lost"] == 0 and row["stayed_connected"] and row["converged"], (seed, row)


def test_closest_approach_sees_a_crossing_inside_the_round():
    start = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    end = np.array([[10.0, 1.0, 0.0], [0.0, 1.0, 0.0]])  # they pass each other 0 m apart at s = 1/2
    assert closest_approach(start, end) == pytest.approx(0.0, abs=1e-12)
    assert closest_approach(start, start + [0.0, 0.0, 1.0]) == pytest.approx(10.0)


def test_a_row_on_a_small_swarm():
    row = swarm_rendezvous(10, 3)
    assert set(row) == {"converged", "settled", "rounds", "final_radius_m", "links_lost", "stayed_connected",
                        "min_separation_m", "hold_events"}
    assert row["converged"] and not row["settled"] and 1 <= row["rounds"] < 40
    assert row["final_radius_m"] <= 0.5 and row["links_lost"] == 0 and row["hold_events"] == 0
    assert row == swarm_rendezvous(10, 3)


def test_the_hold_rule_keeps_the_vehicles_apart_and_counts_its_holds():
    free, held = swarm_rendezvous(8, 1), swarm_rendezvous(8, 1, hold_m=2.0)
    assert free["min_separation_m"] < 0.5 and free["hold_events"] == 0
    assert held["min_separation_m"] > 1.5 and held["hold_events"] > 0 and held["links_lost"] == 0
    assert held["settled"] and not held["converged"]


@pytest.mark.parametrize("call, message", [
    (lambda: random_swarm(1, 0), r"vehicles must be an integer in \[2, 1000\], got 1"),
    (lambda: random_swarm(2.5, 0), "vehicles must be an integer"),
    (lambda: random_swarm(5, -1), "seed must be"),
    (lambda: random_swarm(5, 0, spacing_m=25.0), r"spacing_m must be in \(0, visibility_m"),
    (lambda: swarm_rendezvous(5, 0, hold_m=-1.0), "hold_m must be 0 .no hold rule. or"),
    (lambda: swarm_rendezvous(5, 0, ball_m=0.0), "ball_m must be"),
    (lambda: swarm_rendezvous(5, 0, max_rounds=0), "max_rounds must be"),
    (lambda: swarm_rendezvous(5, 0, centre="mean"), "unknown centre 'mean'"),
])
def test_bad_input_is_one_line(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_the_spec_parses_to_every_law_size_and_seed():
    spec = load_spec(SPEC)
    assert spec["function"] == FUNCTION
    runs = design(SPEC)
    assert len(runs) == 6 * 2 * 2 * 20
    assert {run["vehicles"] for run in runs} == {5, 10, 20, 50, 100, 200}
    assert {(run["centre"], run["constraint"]) for run in runs} == {
        ("exact", "ando"), ("exact", "unconstrained"), ("thesis", "ando"), ("thesis", "unconstrained")}


def test_a_small_sweep_runs_through_the_engine_and_is_plotted(tmp_path):
    spec = {**load_spec(SPEC), "grid": {"vehicles": [5, 12], "centre": ["exact", "thesis"],
                                        "constraint": ["unconstrained"]}, "seeds": {"count": 2, "start": 0}}
    table = run_sweep(spec, workers=2, progress=False)
    assert len(table) == 8 and table["ok"].all(), table["error"].tolist()
    assert table.attrs["function"] == FUNCTION and not table.attrs["allowed_callable"]
    assert set(law_names(table)) == {"exact + unconstrained", "thesis + unconstrained"}
    again = run_sweep(spec, workers=1, progress=False)
    pd.testing.assert_frame_equal(table.drop(columns="elapsed_s"), again.drop(columns="elapsed_s"))
    markdown = write_figures(table, tmp_path)
    assert (tmp_path / "rendezvous_swarms.png").stat().st_size > 0
    assert "| exact + unconstrained | 5 | 2 |" in markdown and markdown in (tmp_path / "rendezvous_swarms.md").read_text()


def test_the_command_plots_a_sweep_table_beside_it(tmp_path, cli):
    runs = [{"vehicles": 5, "centre": "exact", "constraint": "ando", "seed": seed} for seed in range(2)]
    table = run_sweep(runs, workers=1, progress=False,
                      function=FUNCTION)
    table.to_parquet(tmp_path / "swarms.parquet")
    result = cli("swarms", "--table", tmp_path / "swarms.parquet")
    assert result.returncode == 0 and "| exact + ando | 5 | 2 | 2 |" in result.stdout
    assert (tmp_path / "rendezvous_swarms.png").exists() and (tmp_path / "rendezvous_swarms.md").exists()
