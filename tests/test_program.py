"""The bridge to Drake's MathematicalProgram (planning/program.py): a program rebound to another
problem of its shape (a re-plan's) solves that problem, on every row and on its working set."""

import numpy as np
import pytest

from quad_drake.planning.program import ProgramCache, SolverSettings


def towards(target):
    """``min |z − target|²`` with the rows ``g(z) = z``: the solution is ``target`` clipped to the bounds."""
    target = np.asarray(target, dtype=float)

    def evaluate(z):
        return float(((z - target) ** 2).sum()), 2.0 * (z - target), z.copy(), np.eye(len(z))

    return evaluate


@pytest.mark.parametrize("kind", ["all", "warm"])
def test_a_rebound_program_solves_its_new_rows_and_bounds(kind):
    cache = ProgramCache()
    settings = SolverSettings()
    free = np.full(2, -np.inf)
    first = cache.program(2, towards([3.0, 3.0]), free, [1.0, 1.0], settings)
    # from near its bounds the warm solve's working set is both rows: the rebound one reuses it
    np.testing.assert_allclose(first.solve(np.array([0.9, 0.9]), kind=kind).solution, [1.0, 1.0], atol=1e-4)
    again = cache.program(2, towards([3.0, -1.0]), free, [2.0, 0.5], settings)
    assert again is first
    stats = again.solve(np.array([1.9, 0.45]), kind=kind)
    assert stats.converged
    np.testing.assert_allclose(stats.solution, [2.0, -1.0], atol=1e-4)  # SNOPT optimality 1e-4


def test_programs_of_other_shapes_are_other_programs_and_the_cache_is_bounded():
    cache = ProgramCache()
    settings = SolverSettings()
    programs = [cache.program(n, towards(np.zeros(n)), np.full(n, -np.inf), np.ones(n), settings)
                for n in range(1, ProgramCache.SHAPES + 2)]
    assert len({id(p) for p in programs}) == len(programs)
    assert cache.program(1, towards([0.0]), [-np.inf], [1.0], settings) is not programs[0]  # the oldest went
    last = ProgramCache.SHAPES + 1
    assert cache.program(last, towards(np.zeros(last)), np.full(last, -np.inf), np.ones(last), settings) is programs[-1]


def test_a_rebound_program_solves_its_new_linear_rows_and_box():
    cache = ProgramCache()
    settings = SolverSettings()
    free, unbounded = np.full(2, -np.inf), np.full(2, np.inf)
    first = cache.program(2, towards([3.0, 3.0]), free, unbounded, settings,
                          linear=[(np.array([[1.0, 1.0]]), [-np.inf], [1.0])], box=(free, np.array([np.inf, 0.5])))
    np.testing.assert_allclose(first.solve(np.zeros(2)).solution, [0.5, 0.5], atol=1e-4)
    again = cache.program(2, towards([3.0, 3.0]), free, unbounded, settings,
                          linear=[(np.array([[1.0, -1.0]]), [-np.inf], [0.0])], box=(free, np.array([2.0, np.inf])))
    assert again is first
    np.testing.assert_allclose(again.solve(np.zeros(2)).solution, [2.0, 3.0], atol=1e-4)


def test_an_unknown_kind_of_guess_is_a_clear_error():
    program = ProgramCache().program(1, towards([0.0]), [-np.inf], [1.0], SolverSettings())
    with pytest.raises(ValueError, match="unknown kind of guess 'warmm'; known: all, warm, cold, refined"):
        program.solve(np.zeros(1), kind="warmm")
