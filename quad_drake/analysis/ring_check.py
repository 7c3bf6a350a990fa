"""Nonlinear check of the stability envelope (section 4.2.2): the LQR loop flown from tilted
attitudes on rings of growing radius, set against the linear answer of
:mod:`quad_drake.analysis.envelope` (eq. 4.12–4.13).

The linear test is a frozen-attitude heuristic (the thesis: "not rigorous ... only an
indicator"), so disagreements are expected and are what :func:`compare` is for.
:func:`nonlinear_check` flies the rings as one sweep of the registered :func:`ring_flight`, each
flight stopped once its verdict is clear (docs/decisions.md, "The ring check stops early"). Its
rows are :class:`Ring` (one per radius, with a :class:`RingRun` per direction) and
:func:`compare`'s :class:`RingComparison` (with a :class:`Difference` per disagreeing run); their
``to_json()`` is the form ``quad-drake envelope --nonlinear --json`` writes.

The loop flown (diagram and hover forecast) is built once per process and kept in ``_LOOPS``: a
built diagram keeps nothing a flight changes (state lives in the Context, docs/architecture.md),
and every flight runs in a new Simulator and Context of it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from quad_drake.analysis.envelope import EnvelopeResult, mirror_symmetric, operating_point
from quad_drake.atomic import json_safe
from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.simulation import DIVERGENCE_LIMIT, flight_simulator
from quad_drake.systems.lqr import lqr_gain
from quad_drake.vehicle import DRAGANFLYER_V, G, Vehicle

RETURNING_FRACTION = 0.01
"""A non-recovered run whose final position error is below this fraction of its largest excursion
(attitude within tolerance) is reported as still *returning*."""

RING_FUNCTION = "quad_drake.analysis.ring_check:ring_flight"
"""The sweep function of the ring check (registered in :mod:`quad_drake.analysis.sweep_limits`)."""

CHECK_S = 5.0
"""A ring flight is flown in chunks of this many seconds (a whole number of control periods) and
judged after each (docs/decisions.md, "The ring check stops early")."""
LINEAR_ATTITUDE_DEG = 5.0
"""The hover forecast is trusted while the attitude stays within this angle, over the chunk just
flown and over the whole forecast: there eq. 2.31's sines and cosines differ from their
linearisation by < 0.4 %."""
VERDICT_MARGIN = 1.25
"""A forecast verdict is taken only if every threshold it depends on is cleared by this factor
(the forecast is below threshold / 1.25 or above threshold × 1.25)."""


def _verdict(position_error_m, attitude_deg, excursion_m, position_tol_m, attitude_tol_deg, margin=1.0):
    """``"recovered"``, ``"returning"`` or ``"not recovered"`` (:func:`nonlinear_check`) from the
    final position error, largest attitude angle and largest excursion; None if a threshold the
    verdict depends on is not cleared by ``margin`` (a factor)."""

    def below(value, threshold):  # True, False, or None when within the margin
        return True if value < threshold / margin else False if value >= threshold * margin else None

    attitude_ok = below(attitude_deg, attitude_tol_deg)
    if attitude_ok is None:
        return None
    if not attitude_ok:
        return "not recovered"
    close = below(position_error_m, position_tol_m)
    if close is None:
        return None
    if close:
        return "recovered"
    still = below(position_error_m, RETURNING_FRACTION * excursion_m)
    return None if still is None else "returning" if still else "not recovered"


class _HoverForecast:
    """The linearised hover loop sampled at the control period (eq. 2.31 at hover through Drake's
    zero-order-hold ``DiscreteTimeApproximation``, the LQR acting on the measurement ``n`` periods
    old): ``z_(k+1) = Phi z_k`` on ``z_k = (x_k, x_(k−1), ..., x_(k−n))``, exact for the linear
    loop the LQR was designed on."""

    BLOCK = 200

    def __init__(self, vehicle: Vehicle, weights: str, delay_s: float, period_s: float):
        from pydrake.systems.analysis import DiscreteTimeApproximation
        from pydrake.systems.primitives import LinearSystem

        from quad_drake.dynamics.linear import hover_linearization

        lin = hover_linearization(vehicle)
        discrete = DiscreteTimeApproximation(LinearSystem(lin.A, lin.B, np.zeros((0, 12)), np.zeros((0, 4))),
                                             period_s)
        self.delay_steps = n = round(delay_s / period_s)
        size = 12 * (n + 1)
        phi = np.zeros((size, size))
        phi[:12, :12] = discrete.A()
        phi[:12, 12 * n:] -= discrete.B() @ lqr_gain(vehicle, weights)
        phi[12:, :-12] = np.eye(12 * n)  # the delay line shifts
        powers = [np.eye(size)]
        for _ in range(self.BLOCK):
            powers.append(phi @ powers[-1])
        self._powers, self._jump = np.array(powers[:-1]), powers[-1]  # Phi^0..Phi^(B-1), Phi^B

    def states(self, recent: np.ndarray, steps: int) -> np.ndarray:
        """x_k for k = 0..steps (rows) from ``recent`` (12, ≥ n + 1): the logged states up to now."""
        z = recent[:, ::-1][:, : self.delay_steps + 1].T.reshape(-1)
        blocks = []
        for _ in range(steps // self.BLOCK + 1):
            blocks.append(self._powers @ z)
            z = self._jump @ z
        return np.concatenate(blocks)[: steps + 1, :12]


_LOOPS: dict = {}


def _ring_loop(vehicle: str, model: str, weights: str, delay_s: float, period_s: float):
    """``(built diagram, forecast or None)`` of a ring flight, made once per process: the LQR loop
    (no wind, no sensors) and, for the control model, its hover forecast."""
    key = (vehicle, model, weights, delay_s, period_s)
    if key not in _LOOPS:
        from quad_drake.vehicle import get_vehicle

        flown = get_vehicle(vehicle)
        config = LqrConfig(vehicle=flown, model=model, weights=weights, delay_s=delay_s, sensors=None,
                           control_period_s=period_s)
        forecast = _HoverForecast(flown, weights, delay_s, period_s) if model == "control" else None
        _LOOPS[key] = (build_lqr_diagram(config), forecast)
    return _LOOPS[key]


def ring_flight(theta0_rad: float, phi0_rad: float, weights: str = "thesis", duration_s: float = 20.0,
                model: str = "control", delay_s: float = 0.0, control_period_s: float = 0.05,
                vehicle: str = DRAGANFLYER_V.name, position_tol_m: float = 0.25, attitude_tol_deg: float = 2.0,
                early_stop: bool = True) -> dict:
    """One flight of the ring check (:func:`nonlinear_check`) from the tilt ``(theta0, phi0)`` at
    hover thrust, all other states zero, to the hover reference at the origin; flat arguments, so
    a sweep can run it (the diagram is built once per process).

    Flown with Drake's Simulator exactly as :func:`quad_drake.simulation.simulate` flies it (RK3,
    accuracy 1e-4, steps of at most one control period), in chunks of :data:`CHECK_S` s:
    ``AdvanceTo`` at sample instants, so the trajectory is the one-shot flight's, bit for bit.
    With ``early_stop`` the flight ends as soon as its verdict at ``duration_s`` is clear
    (docs/decisions.md, "The ring check stops early"):

    * **diverged**: the simulator failed, or a logged state is non-finite or beyond
      :data:`~quad_drake.simulation.DIVERGENCE_LIMIT` — the full flight keeps that sample and
      raises :class:`~quad_drake.simulation.FlightDivergedError`, so this is its verdict exactly;
    * **forecast** (control model only): the attitude stayed within :data:`LINEAR_ATTITUDE_DEG`
      over the chunk just flown and stays so over the whole exact forecast of the linearised hover
      loop (:class:`_HoverForecast`) to ``duration_s``, and that forecast's verdict clears each
      threshold it rests on by :data:`VERDICT_MARGIN`.

    Returns ``diverged``, ``recovered``, ``returning`` (the verdict), ``final_position_error_m``,
    ``final_attitude_deg`` (at ``duration_s``: flown, or forecast when ``stop`` is
    ``"forecast"``; inf when diverged), ``max_excursion_m`` (over the flight, forecast included),
    ``flown_s`` (simulated seconds), ``stop`` (``"diverged"``, ``"forecast"`` or ``"duration"``)
    and ``divergence`` (why it diverged, else empty).
    """
    from quad_drake.limits import ANGLE, DURATION, TOLERANCE

    DURATION.require(duration_s, "duration_s")
    for name, value in (("theta0_rad", theta0_rad), ("phi0_rad", phi0_rad)):
        ANGLE.require(math.degrees(value), f"{name} (in degrees)")
    TOLERANCE.require(position_tol_m, "position_tol_m")
    ANGLE.require(attitude_tol_deg, "attitude_tol_deg")
    built, forecast = _ring_loop(vehicle, model, weights, float(delay_s), float(control_period_s))
    x0, _ = operating_point(theta0_rad, phi0_rad, G)
    simulator = flight_simulator(built, x0)  # as simulate() flies it
    context = simulator.get_mutable_context()
    log = built.loggers["x"]
    period = control_period_s
    chunk = max(1, round(CHECK_S / period))  # periods per chunk
    total = int(round(duration_s / period))
    ends = [k * period for k in range(chunk, total, chunk)] if early_stop else []
    ends.append(duration_s)
    excursion = 0.0
    simulator.Initialize()
    for end in ends:
        try:
            simulator.AdvanceTo(end)
        except RuntimeError as err:
            return _ring_result("diverged", context.get_time(), divergence=f"simulation failed at t = "
                                f"{context.get_time():.3f} s: {' '.join(str(err).split())}")
        x = log.FindLog(context).data()
        out = ~np.isfinite(x).all(axis=0) | (np.abs(x) > DIVERGENCE_LIMIT).any(axis=0)
        if out.any():
            when = log.FindLog(context).sample_times()[int(np.argmax(out))]
            return _ring_result("diverged", end, divergence=f"flight diverged: state out of range at t = {when:.2f} s")
        excursion = max(excursion, float(np.max(np.linalg.norm(x[:3], axis=0))))
        if end == duration_s:
            break
        recent_att = np.degrees(np.max(np.abs(x[6:9, -(chunk + 1):])))
        if forecast is None or recent_att > LINEAR_ATTITUDE_DEG:
            continue
        future = forecast.states(x, total - int(round(end / period)))
        if np.degrees(np.max(np.abs(future[:, 6:9]))) > LINEAR_ATTITUDE_DEG:
            continue
        pos = float(np.linalg.norm(future[-1, :3]))
        att = float(np.degrees(np.max(np.abs(future[-1, 6:9]))))
        reach = max(excursion, float(np.max(np.linalg.norm(future[:, :3], axis=1))))
        verdict = _verdict(pos, att, reach, position_tol_m, attitude_tol_deg, VERDICT_MARGIN)
        if verdict is not None:
            return _ring_result(verdict, end, pos, att, reach, stop="forecast")
    final = x[:, -1]  # flown to duration_s
    pos, att = float(np.linalg.norm(final[:3])), float(np.degrees(np.max(np.abs(final[6:9]))))
    verdict = _verdict(pos, att, excursion, position_tol_m, attitude_tol_deg)
    return _ring_result(verdict, duration_s, pos, att, excursion, stop="duration")


def _ring_result(verdict, flown_s, position_error_m=math.inf, attitude_deg=math.inf, excursion_m=math.inf,
                 stop="diverged", divergence=""):
    return {
        "diverged": verdict == "diverged", "recovered": verdict == "recovered",
        "returning": verdict == "returning", "final_position_error_m": position_error_m,
        "final_attitude_deg": attitude_deg, "max_excursion_m": excursion_m, "flown_s": float(flown_s),
        "stop": stop, "divergence": divergence,
    }  # fmt: skip



DEFAULT_DURATION_S = {"identity": 20.0, "thesis": 600.0}
"""Default nonlinear flight length per weight set: the thesis weights' position loop has poles
near −0.04 1/s (gains ~1e-7 on position), so it needs minutes, not 20 s, to come back."""


@dataclass(frozen=True)
class RingRun:
    """One initial attitude of a ring, ``theta0 = r cos(alpha)``, ``phi0 = r sin(alpha)``, and the
    verdict of the :func:`ring_flight` that judged it (its mirror image's on the control model)."""

    alpha_deg: float
    theta0_deg: float
    phi0_deg: float
    flight: int
    """Index of the flight that judged this run (mirror images share one)."""
    mirror_image: bool
    """The flight was flown from this tilt's mirror image (:data:`~quad_drake.analysis.envelope.MIRRORS`)."""
    diverged: bool
    recovered: bool
    returning: bool
    final_position_error_m: float
    final_attitude_deg: float
    max_excursion_m: float
    flown_s: float
    stop: str
    """``"diverged"``, ``"forecast"`` or ``"duration"`` (:func:`ring_flight`)."""
    divergence: str

    @property
    def verdict(self) -> str:
        """``"diverged"``, ``"recovered"``, ``"returning"`` or ``"not recovered"``."""
        return ("diverged" if self.diverged else "recovered" if self.recovered
                else "returning" if self.returning else "not recovered")  # fmt: skip

    def to_json(self) -> dict:
        """JSON-ready (non-finite numbers become ``None``)."""
        return json_safe(asdict(self))


@dataclass(frozen=True)
class Ring:
    """One ring of :func:`nonlinear_check`: the counts of its runs' verdicts and its flights."""

    radius_deg: float
    runs: int
    recovered: int
    returning: int
    diverged: int
    recovery_fraction: float
    worst_final_position_error_m: float
    worst_final_attitude_deg: float
    max_excursion_m: float
    flights: int
    """Flights flown for the ring's runs (mirror images share one)."""
    stopped_early: int
    """Flights that stopped before ``duration_s`` (diverged or forecast)."""
    flown_s: float
    """Simulated seconds of the ring's flights."""
    model: str
    delay_s: float
    duration_s: float
    runs_detail: tuple[RingRun, ...]

    def to_json(self) -> dict:
        """JSON-ready (non-finite numbers become ``None``), ``runs_detail`` a list of run dicts."""
        return json_safe(asdict(self))


def nonlinear_check(
    weights: str = "thesis",
    radii_deg=(10, 20, 30, 40, 50, 60, 70, 80),
    directions: int = 8,
    duration: float = 20.0,
    model: str = "control",
    delay_s: float = 0.0,
    control_period_s: float = 0.05,
    vehicle: Vehicle = DRAGANFLYER_V,
    position_tol_m: float = 0.25,
    attitude_tol_deg: float = 2.0,
    early_stop: bool = True,
    workers: int | None = 1,
    scheduler=None,
    progress: bool = False,
) -> list[Ring]:
    """Fly the nonlinear LQR loop (hover reference at the origin, no wind, no sensors) from
    initial attitudes ``theta0 = r cos(alpha)``, ``phi0 = r sin(alpha)`` (``directions`` values of
    alpha evenly over 360°, all other states zero) for each ring radius r.

    A run *recovers* if it does not diverge (:class:`~quad_drake.simulation.FlightDivergedError`)
    and after ``duration`` s its position error is < ``position_tol_m`` and its largest attitude
    angle |phi|, |theta|, |psi| < ``attitude_tol_deg``. A run that has not recovered but has not
    diverged is *returning* if its attitude is within tolerance and its final position error is
    below ``RETURNING_FRACTION`` (1 %) of its largest excursion: still converging, only slowly
    (the thesis weights' position loop needs minutes).

    The flights are one sweep of :func:`ring_flight` (:func:`~quad_drake.analysis.sweep.run_sweep`:
    ``workers`` local processes, 1 = in this process, None = one per CPU; or the Dask
    ``scheduler``; ``progress`` shows its progress bar). With ``early_stop`` each ends as soon as
    its verdict at ``duration`` is clear (:func:`ring_flight`); the verdicts are those of the
    full-length flights. On the control model, runs whose tilts are mirror images
    (:data:`~quad_drake.analysis.envelope.MIRRORS`: (±theta0, ±phi0), to 1e-12 rad) share one
    flight, flown from the first-quadrant tilt: 3 flights for a ring of 8 directions. Returns one
    :class:`Ring` per radius, its :class:`RingRun` s naming the ``flight`` that judged each run and
    whether the run is its ``mirror_image``.
    """
    from quad_drake.analysis.sweep import run_sweep
    from quad_drake.vehicle import VEHICLES

    if VEHICLES.get(vehicle.name) != vehicle:
        raise ValueError(f"nonlinear_check flies registered vehicles only ({', '.join(VEHICLES)}), "
                         f"got a changed {vehicle.name!r}")
    # Tilts that are mirror images (MIRRORS) share one flight when the loop has the symmetry: the
    # control model flies a mirrored start as the mirror image of the flight, bit for bit; the full
    # model does not (its rotors spin one way).
    mirrored = model == "control" and mirror_symmetric(lqr_gain(vehicle, weights))
    flights, tilts, flight_of = [], [], {}
    for r_deg in radii_deg:
        r = math.radians(r_deg)
        for k in range(directions):
            alpha = 2 * math.pi * k / directions
            theta0, phi0 = r * math.cos(alpha), r * math.sin(alpha)
            key = (float(r_deg), round(abs(theta0), 12), round(abs(phi0), 12)) if mirrored else (float(r_deg), k)
            if key not in flight_of:
                flight_of[key] = len(flights)
                flights.append({
                    "run": len(flights), "weights": weights, "duration_s": float(duration), "model": model,
                    "theta0_rad": abs(theta0) if mirrored else theta0, "phi0_rad": abs(phi0) if mirrored else phi0,
                    "delay_s": float(delay_s), "control_period_s": float(control_period_s),
                    "vehicle": vehicle.name, "position_tol_m": float(position_tol_m),
                    "attitude_tol_deg": float(attitude_tol_deg), "early_stop": bool(early_stop),
                })  # fmt: skip
            tilts.append((float(r_deg), alpha, theta0, phi0, flight_of[key]))
    table = run_sweep(flights, workers=workers, scheduler=scheduler, progress=progress, function=RING_FUNCTION)
    failed = table[~table["ok"]]
    if len(failed):
        raise RuntimeError(f"ring flight {int(failed['run'].iloc[0])} failed: {failed['error'].iloc[0]}")
    results = table.to_dict("records")  # sorted by run
    keys = ("diverged", "recovered", "returning", "final_position_error_m", "final_attitude_deg",
            "max_excursion_m", "flown_s", "stop", "divergence")
    by_radius: dict = {}
    for r_deg, alpha, theta0, phi0, flight in tilts:
        mirror_image = (theta0, phi0) != (flights[flight]["theta0_rad"], flights[flight]["phi0_rad"])
        run = RingRun(alpha_deg=math.degrees(alpha), theta0_deg=math.degrees(theta0), phi0_deg=math.degrees(phi0),
                      flight=flight, mirror_image=mirror_image, **{key: results[flight][key] for key in keys})
        by_radius.setdefault(r_deg, []).append(run)
    rings = []
    for r_deg, runs in by_radius.items():
        recovered = sum(run.recovered for run in runs)
        flown = {run.flight: run for run in runs}.values()
        rings.append(Ring(
            radius_deg=r_deg,
            runs=len(runs),
            recovered=int(recovered),
            returning=int(sum(run.returning for run in runs)),
            diverged=int(sum(run.diverged for run in runs)),
            recovery_fraction=recovered / len(runs),
            worst_final_position_error_m=max(run.final_position_error_m for run in runs),
            worst_final_attitude_deg=max(run.final_attitude_deg for run in runs),
            max_excursion_m=max(run.max_excursion_m for run in runs),
            flights=len(flown),
            stopped_early=int(sum(run.stop != "duration" for run in flown)),
            flown_s=float(sum(run.flown_s for run in flown)),
            model=model,
            delay_s=float(delay_s),
            duration_s=float(duration),
            runs_detail=tuple(runs),
        ))  # fmt: skip
    return rings


@dataclass(frozen=True)
class Difference:
    """A run where the nonlinear flight and a linear answer disagree (:func:`compare`)."""

    alpha_deg: float
    theta0_deg: float
    phi0_deg: float
    kind: str
    """``"disk stable, not recovered"``, ``"S stable, not recovered"`` or ``"S unstable, recovered"``."""
    nonlinear: str
    """The flight's verdict (:attr:`RingRun.verdict`)."""

    def to_json(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class RingComparison:
    """One ring, linear against nonlinear (:func:`compare`)."""

    radius_deg: float
    linear_disk: str
    """``"stable"`` inside r_s, else ``"no claim"`` (S_c is only a sufficient inner bound)."""
    linear_set_stable_fraction: float
    """Fraction of the ring's runs inside the stable set S (eq. 4.12)."""
    recovery_fraction: float
    returning: int
    diverged: int
    agree: bool
    differences: tuple[Difference, ...]

    def to_json(self) -> dict:
        return json_safe(asdict(self))


def compare(result: EnvelopeResult, rings: list[Ring], reading: str = "worst") -> list[RingComparison]:
    """Linear against nonlinear, one row per ring, with the runs where they differ.

    Two linear answers per initial attitude: the disk (inside r_s ⇒ "stable", outside: no claim,
    since S_c is only a sufficient inner bound) and the stability set itself (abscissa of
    ``reading`` at that attitude < 0 ⇒ "stable", else "unstable"). A difference is

    * ``"disk stable, not recovered"`` — inside r_s but the nonlinear flight did not recover;
    * ``"S stable, not recovered"`` — in S (outside the disk) but not recovered;
    * ``"S unstable, recovered"`` — outside S but the nonlinear flight recovered.
    """
    r_s = result.disks[reading].r_s
    table = []
    for ring in rings:
        inside_disk = math.radians(ring.radius_deg) < r_s
        diffs, in_set = [], 0
        for run in ring.runs_detail:
            th, ph = math.radians(run.theta0_deg), math.radians(run.phi0_deg)
            set_stable = bool(result.abscissa_at(th, ph, reading) < 0.0)
            in_set += set_stable
            kind = None
            if inside_disk and not run.recovered:
                kind = "disk stable, not recovered"
            elif set_stable and not run.recovered:
                kind = "S stable, not recovered"
            elif not set_stable and run.recovered:
                kind = "S unstable, recovered"
            if kind:
                diffs.append(Difference(alpha_deg=run.alpha_deg, theta0_deg=run.theta0_deg, phi0_deg=run.phi0_deg,
                                        kind=kind, nonlinear=run.verdict))
        n = max(len(ring.runs_detail), 1)
        table.append(RingComparison(
            radius_deg=ring.radius_deg,
            linear_disk="stable" if inside_disk else "no claim",
            linear_set_stable_fraction=in_set / n,
            recovery_fraction=ring.recovery_fraction,
            returning=ring.returning,
            diverged=ring.diverged,
            agree=not diffs,
            differences=tuple(diffs),
        ))  # fmt: skip
    return table


def format_comparison(table: list[RingComparison], r_s_deg: float | None = None) -> str:
    """A plain-text table of :func:`compare`'s rows."""
    head = "radius  disk      in S   recovered  returning  diverged  differences"
    lines = [head if r_s_deg is None else f"{head}   (r_s = {r_s_deg:.2f}°)"]
    for row in table:
        kinds = sorted({d.kind for d in row.differences})
        lines.append(
            f"{row.radius_deg:5.0f}°  {row.linear_disk:8s}  {row.linear_set_stable_fraction:4.2f}"
            f"   {row.recovery_fraction:7.2f}   {row.returning:8d}   {row.diverged:7d}   "
            f"{len(row.differences)}{' (' + '; '.join(kinds) + ')' if kinds else ''}"
        )
    return "\n".join(lines)
