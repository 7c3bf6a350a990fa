"""The direct method's initial guesses (chapter 5): the straight line or a path round the
obstacles it crosses, a plan's remainder for a re-plan, the fastest time scaling within the
limits, and the fallbacks after a failed solve (docs/decisions.md, Direct method).

:class:`Guesses` is the part of :class:`~quad_drake.planning.direct.planner.DirectMethodPlanner`
that makes them: it reads the planner's variables layout (``i_tau``, ``i_j0``, ``i_jf``,
``i_speed``, ``i_path``, ``scale``), ends, obstacles and row blocks, and evaluates through its
coefficient jets.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial import polynomial as npoly

from quad_drake.flatness import FlatnessSingularityError, flat_to_state_input
from quad_drake.planning.constraints import SphereObstacle, xu_column
from quad_drake.planning.direct.plan import DirectReference


class Guesses:
    """Initial guesses of scaled variables for :class:`~quad_drake.planning.direct.planner.DirectMethodPlanner`."""

    def initial_guess(self, remaining: float | None = None, speed: float | None = None) -> np.ndarray:
        """Scaled variables: jerks along the flight direction, τ_f and the speed from a cruise
        estimate, or from the ``remaining`` flight time of an earlier plan (:meth:`replan`)."""
        t_guess = max(remaining, 0.5) if remaining is not None else self.expected_time(speed)
        zp = self._straight(t_guess)
        # speed: least squares on the free coefficients towards a target profile with the right t_f
        s = np.linspace(0.0, 1.0, 41)
        V0 = self._speed_basis(zp, s)
        if self.options.speed == "lambda":  # uniform progress: t(s) = s t_guess
            target = np.full_like(s, 1.0 / t_guess)
        else:  # a bump of the right mean speed on top of the boundary speeds
            length = max(self.plan_of(zp / self.scale).length(), 1e-3)
            target = np.maximum(V0[0], 0.0) + 16.0 * s**2 * (1 - s) ** 2 * 1.875 * length / t_guess
        A = V0[1]
        zp[self.i_speed] = np.linalg.lstsq(A, target - V0[0], rcond=None)[0]
        z = zp / self.scale
        try:  # rescale the free speed part to the intended flight time
            t = self.plan_of(z).cumulative_time(np.linspace(0.0, 1.0, 9))[-1]
            if np.isfinite(t) and t > 0 and not (self.start.moving or self.end.moving):
                z[self.i_speed] *= t / t_guess
        except (FloatingPointError, ValueError, ZeroDivisionError):
            pass
        return z

    def time_scaled(self, z, steps: int = 6) -> np.ndarray:
        """``z`` with λ scaled by the largest factor k (bisection on log k) that keeps the node
        limits, 3 % inside: the same path flown as fast as the limits allow. Scaling λ by k scales
        the m-th time derivative by k^m (eq. 5.16–5.18), so each trial is one flat map at the
        nodes. Only for rest-to-rest flights with the λ parametrisation (λ is linear in its
        coefficients there); ``z`` unchanged when no factor is feasible."""
        if self.options.speed != "lambda" or self.start.moving or self.end.moving:
            return z
        plan = self.plan_of(z)
        sigma = plan.flat(self.s_nodes)
        t_final = plan.cumulative_time(self.s_nodes)[-1]
        powers = np.arange(5.0)[:, None, None]
        # the optimiser's own node bounds (its row blocks): the limits, then the general rows
        limits = self.blocks.of("limit")
        lo_b = np.column_stack([b.lower for b in limits]) if limits else np.zeros((self.nodes, 0))
        hi_b = np.column_stack([b.upper for b in limits]) if limits else np.zeros((self.nodes, 0))
        general_ub = np.concatenate([b.upper for b in self.blocks.of("general")] or [np.zeros(0)])
        rows = np.array([xu_column(which, i) for which, i, _, _ in self.bounded], dtype=int)

        def feasible(k):
            if t_final / k > self.problem.duration:
                return False
            try:
                x, u = flat_to_state_input(sigma * k**powers, pitch_beyond_90=True)
            except FlatnessSingularityError:
                return False
            v = np.hstack([x, u])[:, rows]
            if np.any(v < lo_b) or np.any(v > hi_b):
                return False
            g = [c.evaluate(x, u).ravel() for c in self.general]
            return not g or bool(np.all(np.concatenate(g) <= general_ub))

        lo, hi = None, 1.0
        for _ in range(8):  # a feasible factor, slowing down if need be
            if feasible(hi):
                lo = hi
                break
            hi *= 0.5
        if lo is None:
            return z
        hi = 2.0 * lo
        while feasible(hi) and hi < 256.0 * lo:
            lo, hi = hi, 2.0 * hi
        for _ in range(steps):
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
        out = z.copy()
        out[self.i_speed] *= 0.97 * lo  # just inside the limits
        return out

    def _straight(self, t_guess):
        """Physical variables of the straight line: τ_f = ``t_guess``, rest-end jerks along the
        line, zero speed and path coefficients."""
        zp = np.zeros(self.n_var)
        delta = self.end.flat[0, :3] - self.start.flat[0, :3]
        if self.i_tau is not None:
            zp[self.i_tau] = t_guess
        for sl in (self.i_j0, self.i_jf):
            if sl is not None:
                zp[sl] = 30.0 * delta if self.distance > 1e-6 else 0.0
        return zp

    def guess_through(self, waypoints, speed: float | None = None) -> np.ndarray:
        """:meth:`initial_guess` with the free path variables (rest-end jerks, higher
        coefficients) fitted by least squares to the polyline start → ``waypoints`` → goal,
        parametrised by arc length (e.g. above a shaft's mouth, mission iii)."""
        z = self.initial_guess(speed=speed)
        pts = np.vstack([self.start.flat[0, :3], np.atleast_2d(np.asarray(waypoints, float)), self.end.flat[0, :3]])
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        knots = np.concatenate([[0.0], np.cumsum(seg)]) / max(seg.sum(), 1e-9)
        s = np.linspace(0.0, 1.0, 61)
        return self._fit_path(z, s, np.stack([np.interp(s, knots, pts[:, j]) for j in range(3)], axis=1))

    def guess_from(self, reference: DirectReference, t: float) -> np.ndarray:
        """Warm start for a re-plan at time ``t`` on an earlier plan ``reference``: τ_f, the path
        and the speed profile fitted by least squares to that plan's remainder, re-parametrised
        to ``s_new = (s − s_t)/(1 − s_t)`` (τ_f = (1 − s_t)/λ_s(s_t) makes λ = 1 at the start)."""
        s_t = float(reference.virtual(t)[0])
        width = max(1.0 - s_t, 1e-6)
        old = reference.plan
        zp = self._straight(max(reference.duration - t, 0.5))
        if self.i_tau is not None:
            zp[self.i_tau] = width / old.lam(np.array([s_t]), 0)[0, 0]
        z = zp / self.scale
        s = np.linspace(0.0, 1.0, 61)
        z = self._fit_path(z, s, old.positions(s_t + width * s))
        zp = z * self.scale
        base, A = self._speed_basis(zp, s)
        if self.options.speed == "lambda":
            target = old.lam(s_t + width * s, 0)[0] / width
        else:
            target = old.speed_at(s_t + width * s)
        zp[self.i_speed] = np.linalg.lstsq(A, target - base, rcond=None)[0]
        return zp / self.scale

    def _fit_path(self, z, s, target):
        """``z`` with the free path variables (rest-end jerks, higher coefficients) fitted by least
        squares to the positions ``target`` (len(s), 3) at ``s``."""
        free = [sl for sl in (self.i_j0, self.i_jf, self.i_path) if sl is not None and sl.stop > sl.start]
        if not free:
            return z
        idx = np.concatenate([np.arange(sl.start, sl.stop) for sl in free])
        C, _, _, _ = self._coefficient_jets(z * self.scale)
        B = np.vander(s, C.shape[1], increasing=True)
        base = B @ C[0, :, :3]
        A = (B @ C[1 + idx, :, :3]).reshape(len(idx), -1).T  # d positions / d z_i
        z = z.copy()
        z[idx] += np.linalg.lstsq(A, (target - base).ravel(), rcond=None)[0]
        return z

    def _speed_basis(self, zp, s):
        """V(s) with zero free coefficients and the matrix of V(s) per free coefficient."""
        C, Vt, Q, Vc = self._coefficient_jets(zp)
        base = npoly.polyval(s, Vc[0])
        A = np.stack([npoly.polyval(s, Vc[1 + self.i_speed.start + c]) / self.scale[self.i_speed.start + c]
                      for c in range(self.options.speed_free)], axis=1)
        return base, A

    def detour_waypoints(self) -> list:
        """Waypoints that take the straight start–goal line round the obstacles it crosses: beside
        a sphere or a building (horizontally, 0.5 m beyond it), 1 m above a shaft's mouth."""
        return list(self._detours)

    def _find_detours(self) -> list:
        if not self.obstacles:
            return []
        p0, p1 = self.start.flat[0, :3], self.end.flat[0, :3]
        line = p0 + np.linspace(0.0, 1.0, 101)[:, None] * (p1 - p0)[None, :]
        d = (p1 - p0) / max(np.linalg.norm(p1 - p0), 1e-9)
        side = np.cross(d, (0.0, 0.0, 1.0))
        side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else np.array([0.0, 1.0, 0.0])
        points = []
        for c in self.obstacles:
            if hasattr(c, "bottom_z"):
                points.append((0.5, np.asarray(c.top, float) - (0.0, 0.0, 1.0)))
                continue
            clear = c.clearance(line)
            if clear.min() >= self.options.obstacle_margin:
                continue
            k = int(np.argmin(clear))
            centre = np.append(c.centre[:2], line[k, 2]) if len(c.centre) == 2 else np.asarray(c.centre, float)
            away = line[k] - centre
            away -= (away @ d) * d
            away[2] = 0.0
            n = away / np.linalg.norm(away) if np.linalg.norm(away) > 1e-3 else side
            reach = c.radius if isinstance(c, SphereObstacle) else float(np.hypot(*c.half_width))
            points.append((k / 100.0, centre + n * (reach + 0.5)))
        return [p for _, p in sorted(points, key=lambda item: item[0])]

    def guess_violation(self, z) -> tuple[float, float]:
        """How far scaled ``z`` is from feasible, as the optimiser's rows see it (margins
        included, natural units): ``(worst obstacle row, worst row)``, the first clipped at 0;
        compared in that order, since SNOPT recovers from an input limit by slowing down but from
        a path through an obstacle only by moving it across. ``(inf, inf)`` where the flight would
        stop midway or the flat map is singular."""
        ev = self._evaluate_flying(z)
        if ev is None:
            return (float("inf"), float("inf"))
        g, _ = self._rows(ev)
        lb, ub = self.blocks.bounds()
        excess = np.maximum(g - ub, lb - g)
        obstacle = np.concatenate([excess[b.rows] for b in self.blocks.of("obstacle")] or [np.zeros(0)])
        return (float(max(obstacle.max(initial=0.0), 0.0)), float(excess.max(initial=0.0)))

    def default_guess(self) -> np.ndarray:
        """The straight line, or round the obstacles it crosses (:meth:`detour_waypoints`); for a
        re-plan (``previous``), the least violating (:meth:`guess_violation`) of that and the
        remainder of the plan being flown (:meth:`guess_from`): a plan made for another world (a
        new obstacle across it, a goal that moved) can be far from any feasible point, and SNOPT
        then spends hundreds of evaluations on getting back (docs/decisions.md)."""
        return self.named_default_guess()[1]

    def named_default_guess(self) -> tuple[str, np.ndarray]:
        """:meth:`default_guess` and its name: ``"warm"`` when it is the plan being flown's
        remainder (:data:`~quad_drake.planning.solve.GUESS_KINDS`), else ``"default"``. A warm
        guess that violates no row wins without the cold one being made (it would lose the tie)."""
        waypoints = self.detour_waypoints()

        def cold():
            return self.guess_through(waypoints) if waypoints else self.initial_guess()

        if self.previous is None:
            return "default", cold()
        warm = self.guess_from(*self.previous)
        violation = self.guess_violation(warm)
        if violation == (0.0, 0.0):
            return "warm", warm
        other = cold()
        return ("warm", warm) if violation <= self.guess_violation(other) else ("default", other)

    def _fallbacks(self, caller_guess: bool):
        """Guesses tried after a solver failure: the default guess (after a caller's guess), the
        straight line (when the default went round obstacles), then a slower cruise."""
        out = [("slow cruise", lambda: self.initial_guess(speed=0.5))]
        if self.detour_waypoints():
            out.insert(0, ("straight line", self.initial_guess))
        if caller_guess:
            out.insert(0, ("default", self.default_guess))
        return lambda: list(out)
