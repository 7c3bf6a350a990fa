"""The one feasibility rule of every plan: a dense check on the exact geometry.

A plan is feasible when every constraint holds between the optimiser's nodes, not only at them
(thesis section 3.4: the nodes alone let a path cut corners). The check depends on the reference
and the constraints only, so the same reference gets the same verdict whichever planner made it:

* the reference is sampled on its own parameter (time for a chapter 3 plan, the virtual
  argument for a chapter 5 plan: no time inversion), uniformly, at least :data:`MIN_POINTS`
  points and at most :data:`MAX_SPACING_S` apart in time (capped at :data:`MAX_POINTS`);
* obstacles are judged by their exact signed distance ``-clearance(p)`` (m), never by the
  optimiser's smooth rows (the superellipse building, the smoothed mineshaft);
* terminal constraints at the last point only, every other constraint by its ``evaluate``;
* the five highest local maxima within :data:`ZOOM_BAND` of the tolerance are then zoomed into
  twice (33-point sub-grids of the parameter), so a narrow violation between samples cannot
  hide.

A basis reference is sampled and judged in one compiled call (:func:`_judged`; linear rows, norm
bounds and obstacles in the kernel, other constraints by their ``evaluate``): the same verdicts,
at compiled speed (docs/decisions.md, "An MBPC tick's dense check in one compiled call").
"""

from __future__ import annotations

from functools import reduce
from typing import NamedTuple

import numpy as np

from quad_drake.flatness import SINGULARITY_TOL, FlatnessSingularityError, flat_map_kernel
from quad_drake.jit import compiled
from quad_drake.planning.constraints import ObstacleConstraint, Violation, clearance_at, norm_bound_row
from quad_drake.planning.reference import flat_outputs
from quad_drake.vehicle import G

MIN_POINTS = 400
"""Fewest samples of a plan."""
MAX_SPACING_S = 0.01
"""Largest time between samples (s)."""
MAX_POINTS = 20001
"""Most samples of a plan (a very long plan is checked at coarser spacing)."""
TOLERANCE = 1e-6
"""Largest constraint value accepted (natural units: m, m/s, rad, m/s²)."""
ZOOM_BAND = 0.05
"""Only local maxima within this of the tolerance are zoomed into: between samples at most
``MAX_SPACING_S`` apart a smooth row rises above its sampled maximum by about h²|g''|/8, so a
violation could hide there only where |g''| exceeds 8 · 0.05 / 0.01² = 4000 units/s²."""
EXACT_ROW = "clearance >= 0 (exact signed distance)"
CHUNK = 64
"""Points a compiled dense check samples at a time (:func:`_judge_samples`)."""


def violations(constraint, x, u, margin: float = 0.0) -> np.ndarray:
    """``(N, rows)`` values of one constraint as the dense check judges them (> 0 violated):
    an obstacle's exact penetration ``margin - clearance``, any other constraint's ``evaluate``."""
    if isinstance(constraint, ObstacleConstraint):
        return margin - constraint.clearance(x[:, :3])[:, None]
    return constraint.evaluate(x, u)


def worst_per_point(constraints, x, u, terminal: bool = True, margin: float = 0.0) -> np.ndarray:
    """Worst value over ``constraints`` at each point (N,); terminal constraints count at the
    last point only, and not at all with ``terminal=False`` (a sub-grid inside the flight);
    obstacles must be cleared by ``margin`` (m). Linear rows and obstacles are judged in one
    compiled pass (:func:`_worst_rows`), the other constraints by their ``evaluate``."""
    form = _kernel_form(tuple(constraints))
    worst = np.full(x.shape[0], -np.inf)
    if form.judged:
        worst_rows(np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(u, dtype=float), *form[:5],
                   form.kinds, form.shapes, float(margin), worst)
    return _judge_others(form, x, u, worst, terminal, margin)


def _judge_others(form, x, u, worst, terminal, margin) -> np.ndarray:
    """``worst`` raised to the constraints :func:`_worst_rows` does not judge (``form.others``)."""
    for c in form.others:
        if not c.terminal:
            worst = reduce(np.maximum, violations(c, x, u, margin).T, worst)  # column by column: numpy's
            # max over a short last axis is 5x slower
        elif terminal:
            worst[-1] = max(worst[-1], violations(c, x[-1:], u[-1:]).max())
    return worst


class _KernelForm(NamedTuple):
    """Constraints as :func:`_worst_rows` reads them: the stacked linear rows ``A [x, u] + b``
    by their nonzero entries (row ``r``'s columns ``columns[starts[r]:starts[r + 1]]``, ascending,
    and their ``coefficients``), the obstacles' shapes
    (:func:`~quad_drake.planning.constraints._clearance_at`), how many constraints that judges,
    the norm bounds and the others (judged by their ``evaluate``)."""

    starts: np.ndarray
    columns: np.ndarray
    coefficients: np.ndarray
    b: np.ndarray
    norms: np.ndarray
    """``(start, stop, bound)`` of each norm bound (:func:`~quad_drake.planning.constraints._norm_bound_row`)."""
    kinds: np.ndarray
    shapes: np.ndarray
    judged: int
    others: tuple


class _LastCall:
    """The result of the last call of a pure function of an immutable object, by the object's
    identity (and a few plain values): the object is held, so its identity cannot be reused, and
    the entry is read once per call, so a thread sees one whole entry or another."""

    def __init__(self):
        self._entry = None

    def get(self, owner, *values):
        """The kept result for ``owner`` and ``values``, or None."""
        entry = self._entry
        return entry[2] if entry is not None and entry[0] is owner and entry[1] == values else None

    def keep(self, result, owner, *values):
        """Keep ``result`` for ``owner`` and ``values``; returns it."""
        self._entry = (owner, values, result)
        return result


def _kernel_form(constraints: tuple) -> _KernelForm:
    """The :class:`_KernelForm` of ``constraints`` (kept for the last tuple seen: a plan's
    constraints are one tuple, judged many times)."""
    form = _LAST_FORM.get(constraints)
    if form is not None:
        return form
    linear, norms, obstacles, others = [], [], [], []
    for c in constraints:
        if c.terminal:
            others.append(c)
        elif isinstance(c, ObstacleConstraint) and c.shape[0] >= 0 \
                and type(c).clearance is ObstacleConstraint.clearance:
            obstacles.append(c.shape)
        elif not isinstance(c, ObstacleConstraint) and c.linear_form is not None:
            linear.append(c.linear_form)
        elif not isinstance(c, ObstacleConstraint) and c.norm_form is not None:
            norms.append(c.norm_form)
        else:
            others.append(c)
    shapes = np.zeros((len(obstacles), max([len(q) for _, q in obstacles], default=0)))
    for row, (_, q) in zip(shapes, obstacles):
        row[:len(q)] = q
    A = np.vstack([A for A, _ in linear]) if linear else np.zeros((0, 16))
    rows, columns = np.nonzero(A)  # row by row, columns ascending
    form = _KernelForm(np.searchsorted(rows, np.arange(len(A) + 1)), columns, A[rows, columns],
                       np.concatenate([b for _, b in linear]) if linear else np.zeros(0),
                       np.array(norms, dtype=float).reshape(-1, 3),
                       np.array([kind for kind, _ in obstacles], dtype=np.int64), shapes,
                       len(linear) + len(norms) + len(obstacles), tuple(others))
    return _LAST_FORM.keep(form, constraints)


_LAST_FORM = _LastCall()
"""The last :func:`_kernel_form`."""


def _worst_rows(x, u, starts, columns, coefficients, b, norms, kinds, shapes, margin, worst):
    """``worst[n]`` raised to the linear rows ``A [x_n, u_n] + b`` (by their nonzero entries,
    :class:`_KernelForm`), the norm bounds and the obstacles' exact penetrations
    ``margin - clearance`` at each point, as ``np.maximum`` would (a NaN stays); row by row over
    all the points."""
    row = np.empty(x.shape[0])
    for r in range(b.size):
        row[:] = 0.0
        for e in range(starts[r], starts[r + 1]):
            i, c = columns[e], coefficients[e]
            if i < 12:
                for n in range(x.shape[0]):
                    row[n] += c * x[n, i]
            else:
                for n in range(x.shape[0]):
                    row[n] += c * u[n, i - 12]
        for n in range(x.shape[0]):
            v, w = row[n] + b[r], worst[n]
            worst[n] = w if (w != w or w >= v) else v
    for k in range(norms.shape[0]):
        start, stop, bound = int(norms[k, 0]), int(norms[k, 1]), norms[k, 2]
        for n in range(x.shape[0]):
            square_sum = x[n, start] * x[n, start]  # summed in numpy's order
            for i in range(start + 1, stop):
                square_sum += x[n, i] * x[n, i]
            v, w = norm_bound_row(square_sum, bound), worst[n]
            worst[n] = w if (w != w or w >= v) else v
    for o in range(kinds.size):
        kind, q = kinds[o], shapes[o]
        for n in range(x.shape[0]):
            v = margin - clearance_at(kind, q, x[n, 0], x[n, 1], x[n, 2])
            w = worst[n]
            worst[n] = w if (w != w or w >= v) else v
    return worst


worst_rows = compiled(_worst_rows)


def _judge_samples(kind, scaled, argument, factors, coefficients, g, tol, starts, columns, entries, b, norms,
                   kinds, shapes, margin, x, u, worst, status, chunk):
    """A basis reference's flat outputs (:func:`~quad_drake.planning.reference.flat_outputs`),
    states and inputs (:func:`~quad_drake.flatness.flat_map_kernel`, ``status`` its singular
    points) and :func:`_worst_rows` at its points, in one call, ``chunk`` points at a time (the
    basis columns and flat outputs of a few points stay in the cache; of 1 441 points they were
    0.6 MB)."""
    no_x, no_u = np.zeros((0, 12, 5, 4)), np.zeros((0, 4, 5, 4))
    for start in range(0, argument.size, chunk):
        stop = min(start + chunk, argument.size)
        sigma = np.empty((factors.size, 4, stop - start))
        flat_outputs(kind, scaled, argument[start:stop], factors, coefficients, sigma)
        flat_map_kernel(sigma, g, tol, False, True, x[start:stop], u[start:stop], no_x, no_u, status[start:stop])
    if not status.any():
        worst_rows(x, u, starts, columns, entries, b, norms, kinds, shapes, margin, worst)
    return worst


judge_samples = compiled(_judge_samples)


def _judged(reference, parameters, constraints: tuple, terminal: bool = True, margin: float = 0.0):
    """``(t, x, u, worst_per_point)`` of ``reference`` at ``parameters``: in one compiled call
    (:func:`_judge_samples`) for a basis reference (``kernel_arguments``) under the constraints the
    kernel judges (the others then by their ``evaluate``), else by ``samples_at`` and
    :func:`worst_per_point`."""
    form = _kernel_form(constraints)
    if hasattr(reference, "kernel_arguments"):
        n = len(parameters)
        x, u, worst, status = np.empty((n, 12)), np.empty((n, 4)), np.full(n, -np.inf), np.zeros(n, dtype=np.int8)
        judge_samples(*reference.kernel_arguments(parameters), float(G), float(SINGULARITY_TOL), *form[:5],
                      form.kinds, form.shapes, float(margin), x, u, worst, status, CHUNK)
        if not status.any():  # else samples_at raises for the first singular point
            return parameters, x, u, _judge_others(form, x, u, worst, terminal, margin)
    t, x, u = reference.samples_at(parameters)
    return t, x, u, worst_per_point(constraints, x, u, terminal, margin)


def dense_samples(reference, from_time: float = 0.0):
    """The dense check's grid of ``reference``'s parameter (after ``from_time`` s of it) and
    ``(t, x, u)`` on it (read-only arrays; a basis reference's sampled as the compiled check
    samples it, :func:`_judged`). The last reference's are kept (:data:`_LAST_SAMPLES`)."""
    samples = _LAST_SAMPLES.get(reference, from_time)
    if samples is None:
        grid = reference.dense_parameters(MIN_POINTS, MAX_SPACING_S, MAX_POINTS, from_time=from_time)
        samples = _keep_samples(reference, from_time, (grid, *_judged(reference, grid, ())[:3]))
    return samples


_LAST_SAMPLES = _LastCall()
"""The last dense samples, of a reference after a time: a refinement samples again the plan the
dense check has just judged."""


def _keep_samples(reference, from_time: float, samples: tuple) -> tuple:
    """``samples`` made read-only and kept in :data:`_LAST_SAMPLES`."""
    for array in samples:
        array.setflags(write=False)
    return _LAST_SAMPLES.keep(samples, reference, from_time)


def dense_check(reference, constraints, from_time: float = 0.0, margin: float = 0.0) -> Violation:
    """The worst constraint value over ``reference`` from ``from_time`` s (its own clock) to its
    end (see the module docstring): the whole plan by default, the remaining horizon for the
    update switch (section 4.3.1), which also asks obstacles to be cleared by ``margin`` m.

    ``reference`` has ``dense_parameters(min_points, max_spacing_s, max_points, from_time)`` (a
    uniform grid of its parameter) and ``samples_at(p) -> (t, x, u)``. Returns a
    :class:`Violation` (value > 0 is infeasible); a flat-map singularity (zero thrust, 90° roll)
    is an infinite violation.
    """
    constraints = tuple(constraints)
    if not constraints:
        return Violation(-np.inf, None, None, None)
    try:
        kept = _LAST_SAMPLES.get(reference, from_time)
        if kept is not None:
            grid, t, x, u = kept
            worst = worst_per_point(constraints, x, u, margin=margin)
        else:
            grid = reference.dense_parameters(MIN_POINTS, MAX_SPACING_S, MAX_POINTS, from_time=from_time)
            t, x, u, worst = _judged(reference, grid, constraints, margin=margin)
            _keep_samples(reference, from_time, (grid, t, x, u))  # as dense_samples would give them
    except FlatnessSingularityError as err:
        return Violation(np.inf, "flat map", err.condition, None)
    k = int(np.argmax(worst))
    best = (float(worst[k]), t[k:k + 1], x[k:k + 1], u[k:k + 1], k == len(grid) - 1)
    interior = (worst[1:-1] >= worst[:-2]) & (worst[1:-1] >= worst[2:])
    peaks = np.concatenate(([0], np.flatnonzero(interior) + 1, [len(grid) - 1]))  # np.r_ is 10x dearer
    peaks = peaks[worst[peaks] > TOLERANCE - ZOOM_BAND]
    centres = grid[peaks[np.argsort(worst[peaks])[::-1][:5]]]
    half = float(grid[1] - grid[0]) if len(grid) > 1 else 0.0
    zoomed = any(not c.terminal for c in constraints)
    for _ in range(2 if len(centres) and half > 0 and zoomed else 0):
        offsets = np.linspace(-half, half, 33)
        sub = np.clip(centres[:, None] + offsets[None, :], grid[0], grid[-1]).ravel()
        try:
            ts, xs, us, values = _judged(reference, sub, constraints, terminal=False, margin=margin)
        except FlatnessSingularityError as err:
            return Violation(np.inf, "flat map", err.condition, None)
        k = int(np.argmax(values))
        if values[k] > best[0]:
            best = (float(values[k]), ts[k:k + 1], xs[k:k + 1], us[k:k + 1], False)
        rows = values.reshape(len(centres), -1)
        centres = sub.reshape(rows.shape)[np.arange(len(centres)), rows.argmax(axis=1)]
        half = offsets[1] - offsets[0]
    return _explain(constraints, margin, *best)


def _explain(constraints, margin, value, t, x, u, at_end) -> Violation:
    """Name the constraint and row that reach ``value`` at the point ``(t, x, u)``."""
    best = (-np.inf, None, None)
    for c in constraints:
        if c.terminal and not at_end:
            continue
        g = violations(c, x, u, margin)[0]
        j = int(np.argmax(g))
        if g[j] > best[0]:
            row = EXACT_ROW if isinstance(c, ObstacleConstraint) else c.row_names[j]
            best = (g[j], c.name, row)
    return Violation(float(value), best[1], best[2], float(t[0]))


def is_feasible(violation: Violation) -> bool:
    """Whether a :func:`dense_check` verdict passes (:data:`TOLERANCE`)."""
    return bool(violation.value <= TOLERANCE)
