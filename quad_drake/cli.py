"""The ``quad-drake`` command (docs/architecture.md, Contracts; docs/decisions.md, Failure
contract and outputs).

Exit codes: 0 success; 1 a run that completed but failed its goal, or an unexpected error (one
line naming it and where its traceback was written); 2 bad input (one line, no traceback);
130 interrupted (Ctrl-C); 143 terminated (SIGTERM). :func:`main` is the one place that turns
exceptions into these.
"""

from __future__ import annotations

import _thread
import argparse
import atexit
import json
import os
import re
import signal
import sys
import tempfile
import threading
import time
import traceback
from contextlib import contextmanager
from pathlib import Path

from quad_drake.analysis.sweep_limits import (
    MAX_WORKERS,
    REGISTERED_FUNCTIONS,
    SCHEDULER_ADDRESS,
    SweepSpecError,
    check_scheduler,
)
from quad_drake.atomic import FILE, FOLDER, SET, check_writable, signals_deferred
from quad_drake.limits import (
    ARRIVAL_WEIGHT,
    DELAY,
    DIRECT_ORDER,
    GRID,
    LATENCY,
    MARGIN_PERIOD,
    MAX_RUNS,
    NODES,
    ORDER,
    RENDEZVOUS_STEPS,
    SAMPLES,
    SEED,
    SENSING_RANGE,
    TIME,
    WORKERS,
)
from quad_drake.names import CENTRES, CONSTRAINTS, FEEDBACKS, FORMS, POSITION_SENSORS
from quad_drake.schema import cli_type

os.environ.setdefault("MPLBACKEND", "Agg")  # figures are files; no display needed

INTERRUPTED, TERMINATED = 130, 143
"""Exit codes after SIGINT and SIGTERM: 128 + the signal's number, as a shell reports them."""
BAD_INPUT = (("quad_drake.missions", "MissionError"), ("quad_drake.online.planners", "UnsupportedMissionError"),
             ("quad_drake.planning.problem", "PlanningError"), ("quad_drake.atomic", "OutputPathError"))
"""The errors that mean bad input (exit 2), by module and name."""


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # "-1e-300" is a (negative) value, not an option: argparse's own pattern misses exponents
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$|^-(inf|nan)$")

    def error(self, message):  # one line, exit 2 (argparse's default prints the usage too)
        raise SystemExit(_fail(f"{self.prog}: {message}"))


def _fail(message: str, code: int = 2) -> int:
    """Print ``message`` as one line (a newline or other control character in it, e.g. from a
    file name, shown escaped) and return ``code``."""
    message = "".join(c if c.isprintable() else repr(c)[1:-1] for c in message)
    print(f"quad-drake: {message}" if not message.startswith("quad-drake") else message, file=sys.stderr)
    return code


def _output_dir(args, path, kind: str = FOLDER, inputs=(), what: str = "a set of outputs") -> Path:
    """``path``, checked before the work starts as a folder written into (or a ``kind`` SET
    replaced whole) under the output rule (:mod:`quad_drake.atomic`); an unexpected error's
    log goes beside it."""
    args.output_dir = check_writable(path, kind, inputs, what)
    return args.output_dir


def _output_file(path, inputs=()) -> Path | None:
    """``path`` (None stays None), checked before the work starts: a regular file or new, and
    none of the run's ``inputs``."""
    return None if path is None else check_writable(path, FILE, inputs)


def cmd_missions(args) -> int:
    from quad_drake.mission_reference import reference_markdown
    from quad_drake.missions import list_missions

    if args.reference:
        print(reference_markdown())
        return 0
    for mission in list_missions():
        print(mission.summary())
    return 0


def cmd_fly(args) -> int:
    from quad_drake import flight, missions
    from quad_drake.online.config import OnlineConfig
    from quad_drake.simulation import FlightDivergedError

    mission = missions.load(args.mission)
    out = _output_dir(args, Path(args.out) if args.out else Path("out") / mission.id, SET, [mission.source],
                      flight.FLIGHT)
    latency = args.latency if args.latency in (None, "measured") else _seconds(args.latency, "--latency")
    on_line = [option for option, value in (("--rti", args.rti), ("--latency", args.latency),
                                            ("--sensing-range", args.sensing_range)) if value is not None]
    controller = args.controller or flight.default_controller(mission)
    if on_line and controller == "lqr":
        return _fail(f"fly: {', '.join(on_line)} configure{'s' if len(on_line) == 1 else ''} the on-line controllers "
                     f"(mbpc, combined); {mission.id} is flown by lqr here (give --controller mbpc or combined)")
    if args.position is not None and args.feedback != "sensors":
        return _fail("fly: --position chooses the position sensor of --feedback sensors; the controller sees "
                     "the true state here (give --feedback sensors)")
    if args.ground_effect and (args.model or mission.control.model) == "control":
        return _fail("fly: --ground-effect acts on the rotors of the full model; the control model (eq. 2.31) has "
                     "none (give --model full)")
    if args.delay is not None and args.delay >= mission.duration_s:
        return _fail(f"fly: --delay {args.delay:g} s must be shorter than the flight ({mission.duration_s:g} s)")
    overrides = flight.FlightOverrides(weights=args.weights, form=args.form, delay_s=args.delay,
                                       feedback=args.feedback, position=args.position or POSITION_SENSORS[0],
                                       ground_effect=args.ground_effect)
    try:
        choices = {} if args.rti is None else {"rti": args.rti}
        online = OnlineConfig(latency_s=latency, sensing_range_m=args.sensing_range, **choices)
        flight.lqr_config(mission, model=args.model, seed=args.seed, overrides=overrides)  # refuses what it cannot fly
    except ValueError as err:
        return _fail(f"fly: {err}")
    try:
        with _progress_bar(f"{mission.id} flown") as progress:
            summary, _ = flight.fly(mission, model=args.model, seed=args.seed, out=out, overrides=overrides,
                                    method=None if args.method == "mission" else args.method,
                                    controller=args.controller, online=online, html=args.html, progress=progress)
    except (FlightDivergedError, flight.PlanFailedError) as err:
        print(f"quad-drake: {mission.id}: {err}", file=sys.stderr)
        return 1
    print(json.dumps(summary, indent=2))
    extra = ", replay.html" if args.html else ""
    print(f"wrote {out}/summary.json, log.npz, figures{extra}", file=sys.stderr)
    if "outcome" in summary:
        print(f"{mission.id}: {summary['outcome']}", file=sys.stderr)
    return 1 if summary["reached_goal"] is False or summary.get("collided") else 0


def _seconds(text: str, option: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if LATENCY.problem(value):
        raise SystemExit(_fail(f"{option} must be a time {LATENCY} or 'measured', got {text!r}"))
    return value


TEST_CASES = {"1": "rendezvous-1", "2": "rendezvous-2", "3": "rendezvous-3"}
"""Section 6.5's test cases (Tables 6.1, 6.3, 6.7) by number."""


def cmd_rendezvous(args) -> int:
    from quad_drake import missions
    from quad_drake.rendezvous import CircumcenterLaw, kinematic_run
    from quad_drake.reports.rendezvous_files import RENDEZVOUS, write_rendezvous

    mission = missions.load(TEST_CASES.get(args.case, args.case))
    if mission.kind != "rendezvous":
        return _fail(f"rendezvous: {mission.id} is a {mission.kind} mission, not a rendezvous one")
    mode = "kinematic" if args.kinematic else "flown"
    out = _output_dir(args, Path(args.out) if args.out else Path("out") / f"{mission.id}-{mode}", SET,
                      [mission.source], RENDEZVOUS)
    spec = mission.rendezvous
    steps = mission.rendezvous_steps(args.steps)
    if args.kinematic and args.feedback != "truth":
        return _fail("rendezvous: --kinematic runs the law alone, with no vehicles to sense anything "
                     "(drop --feedback sensors or --kinematic)")
    if args.kinematic:
        law = CircumcenterLaw(spec.visibility_m, spec.step_s, centre=args.centre, constraint=args.law)
        run = kinematic_run(law, spec.positions, steps)
    else:
        from quad_drake.planning.problem import PlanFailedError
        from quad_drake.rendezvous_flight import fly_rendezvous
        from quad_drake.simulation import FlightDivergedError

        try:
            with _progress_bar(f"{mission.id} flown") as progress:
                run = fly_rendezvous(mission, centre=args.centre, law=args.law, steps=steps, seed=args.seed,
                                     progress=progress, feedback=args.feedback)
        except (FlightDivergedError, PlanFailedError) as err:
            print(f"quad-drake: {mission.id}: {err}", file=sys.stderr)
            return 1
    summary, _ = write_rendezvous(out, mission, run, html=args.html)
    final = ", ".join(f"v{k + 1} ({', '.join(f'{c:.2f}' for c in p)})" for k, p in enumerate(summary["positions"][-1][:5]))
    d_t = summary["total_distance_at_steps_m"]
    print(f"{mission.id} ({mode}, {args.centre} centre, {args.law} law): {summary['steps']} steps; final {final}"
          f"{', ...' if summary['vehicles'] > 5 else ''}")
    print(f"D_t {d_t[0]:.2f} -> {d_t[-1]:.2f} m (minimum {summary['total_distance_floor_m']:g} m); minimum separation "
          f"{summary['min_separation_m']:.3f} m; {len(summary['hover_events'])} hover events; "
          f"{len(summary['links_lost'])} links lost; {len(summary['groups_at_end'])} group(s) at the end")
    extra = ", replay.html" if args.html else ""
    print(f"wrote {out}/summary.json, figures{extra}", file=sys.stderr)
    return 1 if summary["split"] else 0


@contextmanager
def _progress_bar(label: str):
    """A progress callback ``(t_done_s, t_total_s)`` drawing a bar on stderr when it is a terminal
    (a log or a pipe keeps its one-line messages), closed afterwards."""
    from tqdm import tqdm

    bar = None

    def progress(done: float, total: float):
        nonlocal bar
        if bar is None:
            bar = tqdm(total=round(total, 1), desc=label, unit="s", file=sys.stderr, leave=False, disable=None)
        bar.update(round(done, 1) - bar.n)

    try:
        yield progress
    finally:
        if bar is not None:
            bar.close()


def cmd_plan(args) -> int:
    from dataclasses import replace

    from quad_drake import missions
    from quad_drake.atomic import write_json_atomic
    from quad_drake.online.planners import FLIGHT_DIRECT_PLAN, first_plan, flight_options, flight_problem
    from quad_drake.planning.problem import PlanFailedError
    from quad_drake.reports.plan_files import plan_json, write_plan_figures

    mission = missions.load(args.mission)
    method = args.method or mission.planner.method
    direct_only = [option for option, value in (("--w", args.w), ("--arrival", args.arrival), ("--cost", args.cost),
                                                ("--speed", args.speed)) if value is not None]
    if direct_only and method != "direct":
        return _fail(f"plan: {', '.join(direct_only)} only with --method direct (the output-space planner flies in "
                     "the mission's duration at its own cost, eq. 3.48)")
    if args.basis is not None and method == "direct":
        return _fail("plan: --basis only with --method output-space (the direct method's path is a polynomial, eq. 5.23)")
    json_path = _output_file(args.json, [mission.source])
    out = _output_dir(args, Path(args.out) if args.out else Path("out") / f"plan-{mission.id}")
    # the flight's options (what `fly` flies), with the ones given here replaced
    if method == "direct":  # chapter 5
        if args.stability_disk:
            return _fail("plan: --stability-disk applies to the output-space method only")
        given = ("order", "nodes", "solver", "cost", "w", "arrival", "speed")
        options = replace(FLIGHT_DIRECT_PLAN, **{k: getattr(args, k) for k in given if getattr(args, k) is not None})
    else:
        given = ("basis", "solver", "order", "nodes")
        options = replace(flight_options(mission), **{k: getattr(args, k) for k in given if getattr(args, k) is not None},
                          stability_disk=args.stability_disk)
    try:
        result = first_plan(mission, options, method)
        problem = flight_problem(mission, method)
    except PlanFailedError as err:  # the goal lies inside an obstacle
        print(f"{mission.id}: INFEASIBLE: {err}")
        return 1
    if args.stability_disk:
        problem = problem.with_stability_disk()
    data = plan_json(mission.id, method, result, args.samples)
    if json_path is not None:
        write_json_atomic(json_path, data)
    figures = write_plan_figures(out, mission.id, problem, result, args.samples, method)
    verdict = "feasible" if result.success else "INFEASIBLE"
    t_final = "none" if data["t_final"] is None else f"{data['t_final']:.3f} s"
    print(f"{mission.id}: {verdict}: {result.message}; cost {data['cost']}, t_final {t_final}, "
          f"{1e3 * result.solve_time_s:.1f} ms; " + (f"figures in {out}" if figures else "no figures (no states)"))
    return 0 if result.success else 1


def cmd_report(args) -> int:
    chapter = getattr(args, "chapter", 3)
    if chapter == 4:
        from quad_drake.reports.chapter4_online import write_report
    elif chapter == 5:
        from quad_drake.reports.chapter5 import write_report
    elif chapter == 6:
        from quad_drake.reports.chapter6 import write_report
    elif chapter == 7:
        from quad_drake.reports.chapter7 import write_report
    else:
        from quad_drake.reports.chapter3 import write_report
    if args.workers is not None and chapter != 7:
        return _fail(f"report: --workers sets the processes of chapter 7's flights; chapter {chapter} flies in one")
    workers = {} if chapter != 7 else {"workers": args.workers}
    path = write_report(_output_dir(args, Path(args.out)), quick=args.quick, **workers)
    print(path.read_text())
    print(f"wrote {path} and figures", file=sys.stderr)
    return 0


def cmd_sweep(args) -> int:
    from quad_drake.analysis.sweep import main_sweep

    backend = "dask" if args.dask or args.scheduler else "process"
    # main_sweep checks --out before the first run
    return main_sweep(args.spec, workers=args.workers, scheduler=args.scheduler, out=args.out, backend=backend,
                      allow_callable=args.allow_callable)


def cmd_robustness(args) -> int:
    from quad_drake.analysis.robustness import STUDIES, write_study

    names = args.studies or list(STUDIES)
    unknown = [n for n in names if n not in STUDIES]
    if unknown:
        return _fail(f"robustness: unknown study {', '.join(unknown)}; known: {', '.join(STUDIES)}")
    _output_dir(args, Path(args.out))
    failed = 0
    for name in names:
        result = write_study(name, Path(args.out), workers=args.workers, quick=args.quick)
        failed += result["failed"]
        print(f"## {name}: {result['recovered']}/{result['runs']} recovered\n{result['table']}\n")
    return 1 if failed else 0


def cmd_swarms(args) -> int:
    from quad_drake.analysis.swarms import NAME, write_figures, write_study

    if args.table:  # plots and table beside a `quad-drake sweep` output
        import pandas as pd

        table = Path(args.table)
        for suffix in (".png", ".md"):
            _output_file(table.parent / f"{NAME}{suffix}", [table])
        if not table.is_file():
            return _fail(f"swarms: --table {table}: " + ("not a regular file" if table.exists() else "no such file"))
        try:
            df = pd.read_parquet(table)
            text = write_figures(df, table.parent)
        except (OSError, ValueError) as err:
            return _fail(f"swarms: --table {table}: not a swarm table ({type(err).__name__}: {err})")
        print(text)
        print(f"wrote {table.parent / NAME}.png and .md", file=sys.stderr)
        return 0
    _output_dir(args, Path(args.out))
    result = write_study(Path(args.out), workers=args.workers, quick=args.quick)
    print(f"## random swarms: {result['converged']}/{result['runs']} converged\n{result['table']}")
    return 1 if result["failed"] else 0


def cmd_envelope(args) -> int:
    from quad_drake.analysis.envelope_report import envelope_report
    from quad_drake.atomic import write_json_atomic

    if args.scheduler is not None:
        try:
            check_scheduler(args.scheduler)
        except SweepSpecError as err:
            return _fail(f"envelope: --{err}")
    json_path = _output_file(args.json)
    out = _output_dir(args, Path(args.out))
    out.mkdir(parents=True, exist_ok=True)
    report = envelope_report(args.weights, path_prefix=out / args.weights, n=args.grid, nonlinear=args.nonlinear,
                             workers=args.workers, scheduler=args.scheduler, progress=True)
    if json_path is not None:
        write_json_atomic(json_path, report.to_json())
    print(f"weights {args.weights}: r_s = {report.r_s_deg} deg ({' and '.join(report.checks)} checks)")
    if args.nonlinear:
        print(report.comparison_text)
    print(f"figures: {', '.join(report.figures)}", file=sys.stderr)
    return 0


def cmd_latency(args) -> int:
    from quad_drake.analysis.latency_margin import latency_study, margin_table, radius_curve
    from quad_drake.atomic import write_json_atomic
    from quad_drake.names import MODELS, WEIGHT_SETS
    from quad_drake.plots import plot_latency_margin

    json_path = _output_file(args.json)
    out = _output_dir(args, Path(args.out))
    weights = WEIGHT_SETS if args.weights is None else (args.weights,)
    models = MODELS if args.model is None else (args.model,)
    feedbacks = None if args.feedback is None else (args.feedback,)
    try:
        cases = latency_study(weights, models, args.period, feedbacks=feedbacks)
    except ValueError as err:
        return _fail(f"latency: {err}")
    curves = {c.label: radius_curve(c) for c in cases}
    out.mkdir(parents=True, exist_ok=True)
    figure = plot_latency_margin(out / "latency_margin.png", curves, {c.label: c.margin_s for c in cases},
                                 args.period)
    if json_path is not None:
        write_json_atomic(json_path, {"cases": [c.to_json() for c in cases]})
    print(margin_table(cases))
    print(f"figure: {figure}", file=sys.stderr)
    return 0 if all(c.bracketed or c.margin_s is None for c in cases) else 1


def cmd_diagrams(args) -> int:
    from quad_drake.diagrams.export import DIAGRAMS_DIR, write_diagrams

    out = _output_dir(args, Path(args.out)) if args.out else check_writable(DIAGRAMS_DIR, FOLDER)
    written, rendered = write_diagrams(out)
    for path in written:
        print(path)
    if not rendered:
        print("Graphviz 'dot' not found: wrote .dot files only (install graphviz for SVG)", file=sys.stderr)
    return 0


def cmd_bench(args) -> int:
    from quad_drake.benchmarks import run_benchmarks

    return run_benchmarks(args.names, json_path=_output_file(args.json))


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="quad-drake", description="Quadrotor autonomy (Cowling's thesis) on Drake")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    missions = sub.add_parser("missions", help="list missions with one-line descriptions")
    missions.add_argument("--reference", action="store_true",
                          help="print instead the mission-file reference (docs/mission-files.md)")
    missions.set_defaults(run=cmd_missions)

    fly = sub.add_parser("fly", help="fly a mission: LQR along one plan, MBPC, or the combined controller")
    fly.add_argument("mission", help="mission id (see 'quad-drake missions') or path to a mission file")
    fly.add_argument("--controller", choices=["lqr", "mbpc", "combined"], default=None,
                     help="lqr: one plan, tracked; mbpc: re-solved at 10 Hz; combined: re-planned when the "
                          "update switch says so (default: combined for a mission with events, else lqr)")
    fly.add_argument("--latency", default=None,
                     help=f"model each re-plan's computation time as latency: seconds ({LATENCY}), or 'measured'")
    fly.add_argument("--sensing-range", type=cli_type(SENSING_RANGE), default=None,
                     help=f"obstacles are known only within this distance of the vehicle ({SENSING_RANGE})")
    fly.add_argument("--rti", action=argparse.BooleanOptionalAction, default=None,
                     help="re-plan output-space flights by real-time iteration (QP steps with DAQP; the "
                          "default) or, with --no-rti, by SNOPT")
    fly.add_argument("--html", action="store_true", help="also write replay.html, a 3-D replay (Meshcat)")
    fly.add_argument("--model", choices=["control", "full"], default=None,
                     help="plant (default: the mission's, normally full)")
    fly.add_argument("--form", choices=FORMS, default=FORMS[0],
                     help="evaluate the loop's equations compiled (Drake's C++ and compiled kernels; the default) "
                          "or in the readable Python systems (python); both fly the same flight")
    fly.add_argument("--seed", type=cli_type(SEED, integer=True), default=0,
                     help=f"seed of gusts, sensor noise and link jitter ({SEED})")
    fly.add_argument("--feedback", choices=FEEDBACKS, default=FEEDBACKS[0],
                     help="what the controller sees: the true state through the measurement delay (truth, the "
                          "default) or the EKF's estimate from the sensors through the Bluetooth link (sensors, "
                          "chapter 7)")
    fly.add_argument("--position", choices=POSITION_SENSORS, default=None,
                     help="position sensor of --feedback sensors: motion capture (mocap, the default) or "
                          "rangers to the walls of the default room (walls: docs/decisions.md)")
    fly.add_argument("--delay", type=cli_type(DELAY), default=None,
                     help=f"measurement-to-control delay, a whole number of 0.05 s control periods shorter than "
                          f"the flight ({DELAY}): of the true state (default: the mission's, normally 0.1 s), or "
                          f"with --feedback sensors of the EKF's estimate (default 0: the EKF predicts through "
                          f"the link's own 50 ms; this is the groundstation's computation and uplink)")
    fly.add_argument("--ground-effect", action="store_true",
                     help="fly the full model in ground effect (Cheeseman-Bennett, section 7.3) over the "
                          "mission's ground: missions with a mineshaft")
    fly.add_argument("--weights", choices=["thesis", "identity"], default=None,
                     help="LQR weights (default: the mission's)")
    fly.add_argument("--method", choices=["mission", "output-space", "direct"], default="mission",
                     help="planner of a trajectory mission (default: the mission file's)")
    fly.add_argument("--out", help="output directory (default out/<mission>)")
    fly.set_defaults(run=cmd_fly)

    plan = sub.add_parser("plan", help="plan a mission's reference trajectory as `fly` flies it (chapter 3, or 5 "
                                       "with --method direct); an option given replaces the flight's")
    plan.add_argument("mission", help="mission id or path to a mission file")
    plan.add_argument("--method", choices=["output-space", "direct"], default=None,
                      help="output-space optimisation (chapter 3) or Taranenko's direct method (chapter 5) "
                           "(default: the mission file's)")
    plan.add_argument("--basis", choices=["laguerre", "chebyshev", "taylor", "monomial"], default=None,
                      help="output-space basis (default: the flight's, laguerre)")
    plan.add_argument("--solver", choices=["snopt", "ipopt"], default=None,
                      help="nonlinear programming solver of MathematicalProgram (default snopt)")
    plan.add_argument("--order", type=cli_type(ORDER, integer=True), default=None,
                      help=f"polynomial order M, {ORDER} (direct: {DIRECT_ORDER}; default: the flight's)")
    plan.add_argument("--nodes", type=cli_type(NODES, integer=True), default=None,
                      help=f"optimisation nodes, {NODES} (default: the flight's)")
    plan.add_argument("--cost", choices=["distance", "fuel", "radial"], default=None,
                      help="direct method: eq. 5.49 (default), 5.50 (minimum fuel) or 5.53 (radial speed)")
    plan.add_argument("--w", type=cli_type(ARRIVAL_WEIGHT), default=None,
                      help=f"direct method: w of eq. 5.49, {ARRIVAL_WEIGHT} (default: the mission's)")
    plan.add_argument("--arrival", type=cli_type(TIME), default=None,
                      help=f"direct method: T of eq. 5.49, {TIME}, 0 = minimum time (default: the mission's)")
    plan.add_argument("--speed", choices=["lambda", "V"], default=None,
                      help="direct method: polynomial in λ = dτ/dt (default) or the speed V of eq. 5.48")
    plan.add_argument("--stability-disk", action="store_true", help="add eq. 4.13's tilt disk")
    plan.add_argument("--samples", type=cli_type(SAMPLES, integer=True), default=501,
                      help=f"points in the JSON samples, {SAMPLES} (default 501)")
    plan.add_argument("--json", help="write the plan JSON here")
    plan.add_argument("--out", help="figure directory (default out/plan-<mission>)")
    plan.set_defaults(run=cmd_plan)

    sweep = sub.add_parser("sweep", help="run a sweep spec (robustness studies) on local processes or Dask")
    sweep.add_argument("spec", help=f"sweep spec: a TOML file, or a packaged spec's name (e.g. wind_x); "
                                   f"at most {MAX_RUNS} runs")
    sweep.add_argument("--workers", type=int, default=None,
                       help=f"worker processes, 1..{MAX_WORKERS} (default: CPU count)")
    sweep.add_argument("--scheduler", help=f"Dask scheduler address, {SCHEDULER_ADDRESS}")
    sweep.add_argument("--dask", action="store_true",
                       help="use a local Dask cluster (every server on 127.0.0.1) instead of a process pool")
    sweep.add_argument("--allow-callable", action="store_true",
                       help=f"let the spec's function be one not registered (registered: "
                            f"{', '.join(REGISTERED_FUNCTIONS)}); it is imported and run, so only for a "
                            "spec you trust, and it is named in the table's metadata")
    sweep.add_argument("--out", required=True, help="result table (Parquet), checked writable before the first run")
    sweep.set_defaults(run=cmd_sweep)

    robust = sub.add_parser("robustness", help="section 4.2.4's robustness studies (sweeps with plots and tables)")
    robust.add_argument("studies", nargs="*", help="wind_x, gusts, initial_errors, mass (default: all)")
    robust.add_argument("--workers", type=cli_type(WORKERS, integer=True), default=None,
                        help=f"worker processes, {WORKERS} (default: CPU count)")
    robust.add_argument("--quick", action="store_true", help="every fourth design point")
    robust.add_argument("--out", default="out/robustness")
    robust.set_defaults(run=cmd_robustness)

    swarms = sub.add_parser("swarms", help="random swarm rendezvous (sweeps/rendezvous_swarms.toml) with plots and a table")
    swarms.add_argument("--workers", type=cli_type(WORKERS, integer=True), default=None,
                        help=f"worker processes, {WORKERS} (default: CPU count)")
    swarms.add_argument("--quick", action="store_true", help="two swarms per design point")
    swarms.add_argument("--table", help="plot this `quad-drake sweep` table instead, beside it (no runs)")
    swarms.add_argument("--out", default="out/swarms")
    swarms.set_defaults(run=cmd_swarms)

    envelope = sub.add_parser("envelope", help="linearised stability envelope (section 4.2.2) and its nonlinear check")
    envelope.add_argument("--weights", choices=["thesis", "identity"], default="thesis",
                          help="LQR weights of the loop whose envelope is computed (default thesis, as Fig. 4.5)")
    envelope.add_argument("--grid", type=cli_type(GRID, integer=True), default=61,
                          help=f"points per angle axis, {GRID} (default 61)")
    envelope.add_argument("--nonlinear", action="store_true",
                          help="also fly the nonlinear ring check and compare: 64 runs, a sweep of 24 flights "
                               "(mirror images share one), each stopped once its verdict is clear (seconds on 2 "
                               "workers for the thesis weights)")
    envelope.add_argument("--workers", type=cli_type(WORKERS, integer=True), default=None,
                          help=f"worker processes of the ring check, {WORKERS} (default: CPU count)")
    envelope.add_argument("--scheduler", help=f"fly the ring check on this Dask scheduler, {SCHEDULER_ADDRESS}")
    envelope.add_argument("--json", help="write the report as JSON here")
    envelope.add_argument("--out", default="out/envelope", help="figure directory (default out/envelope)")
    envelope.set_defaults(run=cmd_envelope)

    latency = sub.add_parser("latency", help="latency margin of the LQR hover loop (sections 4.2.3, 7.2.2): the "
                                             "largest stable measurement delay, bracketed by flights")
    latency.add_argument("--weights", choices=["thesis", "identity"], default=None,
                         help="LQR weights (default: both)")
    latency.add_argument("--model", choices=["control", "full"], default=None, help="plant (default: both)")
    latency.add_argument("--feedback", choices=FEEDBACKS, default=None,
                         help="what the controller sees: the true state, delayed, or the EKF's estimate from the "
                              "sensors, delayed (default: both at the EKF's 0.05 s period, else truth)")
    latency.add_argument("--period", type=cli_type(MARGIN_PERIOD), default=0.05,
                         help=f"control period (s), {MARGIN_PERIOD} (default 0.05, the 20 Hz loop)")
    latency.add_argument("--json", help="write the cases (margin_s per case, the bracketing flights) as JSON here")
    latency.add_argument("--out", default="out/latency", help="figure directory (default out/latency)")
    latency.set_defaults(run=cmd_latency)

    rendezvous = sub.add_parser("rendezvous", help="chapter 6: rendezvous of several vehicles by the circumcentre law")
    rendezvous.add_argument("case", help=f"test case {', '.join(TEST_CASES)} (Tables 6.1, 6.3, 6.7), or a "
                                         "rendezvous mission id or file")
    rendezvous.add_argument("--centre", choices=CENTRES, default=CENTRES[0],
                            help="each target: the exact minimum enclosing ball (default) or the thesis's "
                                 "greatest-distances procedure (sections 6.2.2, 6.3)")
    rendezvous.add_argument("--law", choices=CONSTRAINTS, default=CONSTRAINTS[0],
                            help="ando: move only as far as keeps every link (default); unconstrained: "
                                 "straight to the centre (Table 6.6)")
    rendezvous.add_argument("--kinematic", action="store_true",
                            help="the law alone: each vehicle jumps to its target every step (milliseconds); "
                                 "default: flown, each vehicle planned and flown with its collision avoidance")
    rendezvous.add_argument("--steps", type=cli_type(RENDEZVOUS_STEPS, integer=True), default=None,
                            help=f"circumcentre steps, {RENDEZVOUS_STEPS} (default: the mission's)")
    rendezvous.add_argument("--seed", type=cli_type(SEED, integer=True), default=0,
                            help=f"seed of a flown run's gusts, each vehicle its own stream; unused with --kinematic ({SEED})")
    rendezvous.add_argument("--feedback", choices=FEEDBACKS, default=FEEDBACKS[0],
                            help="what each vehicle's controller sees: its true state (truth, the default) or its "
                                 "own EKF's estimate from chapter 7's sensors and motion capture (sensors)")
    rendezvous.add_argument("--html", action="store_true", help="also write replay.html, a 3-D replay (Meshcat)")
    rendezvous.add_argument("--out", help="output directory (default out/<mission>-flown or -kinematic)")
    rendezvous.set_defaults(run=cmd_rendezvous)

    report = sub.add_parser("report", help="chapter 3 reproduction: Tables 3.1-3.2, Fig. 3.5-3.11, gradients "
                                           "(or --chapter 4, 5, 6, 7)")
    report.add_argument("--out", default="out/report",
                        help="directory (default out/report; the repository's docs/ copies of chapters 4, 6 and 7: "
                             "--out docs)")
    report.add_argument("--quick", action="store_true",
                        help="fewer bases, repeats and grid points (chapter 4: missions i-a and iv only; chapter "
                             "6: the law alone, no flights)")
    report.add_argument("--chapter", type=int, choices=[3, 4, 5, 6, 7], default=3,
                        help="3: output-space planner (default); 4: LQR only, MBPC and the combined controller "
                             "on missions i-a..iii-a and iv-vi; 5: direct method, Table 5.1, Fig. 5.3-5.22; "
                             "6: rendezvous, Tables 6.2, 6.4-6.7 (docs/reproduction-ch6.md); 7: every mission on "
                             "the truth and on the estimate, the notch, the latency margin, ground effect "
                             "(docs/reproduction-ch7.md)")
    report.add_argument("--workers", type=cli_type(WORKERS, integer=True), default=None,
                        help=f"chapter 7: processes flying the missions ({WORKERS}; default one per CPU)")
    report.set_defaults(run=cmd_report)

    diagrams = sub.add_parser("diagrams", help="write every builder's block diagram")
    diagrams.add_argument("--out", help="directory (default: the repository's diagrams/)")
    diagrams.set_defaults(run=cmd_diagrams)

    bench = sub.add_parser("bench", help="run the benchmarks (all, or the named ones)")
    bench.add_argument("names", nargs="*")
    bench.add_argument("--json", help="write results as JSON to this file")
    bench.set_defaults(run=cmd_bench)
    return parser


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM while a command runs. Not KeyboardInterrupt itself: CPython ends the
    process by SIGINT, whatever its exit code, once that exact class has crossed embedded Python
    (as in Drake's solver callbacks), even if it was caught."""


@contextmanager
def _interrupts_raised(received: list):
    """While the command runs, SIGINT and SIGTERM (unless ignored) raise :class:`Interrupted`
    where the program is, so its ``finally:`` clean-ups run, and are appended to ``received``.
    Code that swallows the exception cannot lose the interrupt: a finaliser's (which Python would
    print as "Exception ignored") is not printed, and if the command is still running a second
    later the interrupt is raised once more (compiled code can clear it unseen)."""
    over = threading.Event()

    def again(signum):
        if not over.is_set():
            _thread.interrupt_main(signum)

    def handler(signum, frame):
        received.append(signum)
        if len(received) == 1:
            timer = threading.Timer(1.0, again, (signum,))
            timer.daemon = True
            timer.start()
        raise Interrupted

    def hook(unraisable):
        if not isinstance(unraisable.exc_value, KeyboardInterrupt):
            previous_hook(unraisable)

    previous_hook = sys.unraisablehook
    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)
                if signal.getsignal(s) is not signal.SIG_IGN}
    sys.unraisablehook = hook
    try:
        yield
    finally:
        over.set()
        sys.unraisablehook = previous_hook
        for s, old in previous.items():
            signal.signal(s, old)


def _import_drake() -> None:
    """Import all of Drake with SIGINT and SIGTERM held (under a second): interrupted inside
    its initialisation, Drake prints a traceback itself before raising ImportError."""
    with signals_deferred():
        import pydrake.all  # noqa: F401


def main(argv=None) -> int:
    """Run one command and turn however it ends into the exit contract (module docstring)."""
    args, received = None, []
    if argv is None:  # the process itself (the console script, python -m): its last moments too
        _late_signals_exit()
    try:
        with _interrupts_raised(received):
            args = build_parser().parse_args(argv)
            if args.run is not cmd_missions:
                _import_drake()
            code = args.run(args)
            sys.stdout.flush()  # a closed pipe shows here, not at exit
        return code
    except BrokenPipeError:  # `quad-drake missions | head -1`: the reader has what it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nothing left to flush at exit
        return 0
    except KeyboardInterrupt:
        return _interrupted(received)
    except Exception as err:  # noqa: BLE001 - the contract: one line, never a traceback
        if received:  # the interrupt, re-raised as another error by Drake (a solver's callback, an import)
            return _interrupted(received)
        return _failure(err, args, sys.argv[1:] if argv is None else argv)


def _late_signals_exit() -> None:
    """Make a SIGINT or SIGTERM that arrives outside a command (after its last line, while the
    interpreter shuts down Drake and matplotlib, a quarter of a second) end the process with
    130 or 143 and one line, as during the command, instead of by the signal itself; the
    command's outputs were complete by then. Inside the command :func:`_interrupts_raised`
    takes over and puts this back when it ends."""

    def late(signum, frame):
        try:
            sys.stdout.flush()
        except (OSError, ValueError):
            pass
        terminated = signum == signal.SIGTERM
        os.write(2, b"quad-drake: terminated\n" if terminated else b"quad-drake: interrupted\n")
        os._exit(TERMINATED if terminated else INTERRUPTED)

    for s in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(s) is not signal.SIG_IGN:
            signal.signal(s, late)


def _interrupted(received: list) -> int:
    if received and received[0] == signal.SIGTERM:
        return _fail("terminated", TERMINATED)
    return _fail("interrupted", INTERRUPTED)


def _failure(err: Exception, args, argv) -> int:
    """Bad input (exit 2) or an unexpected error (exit 1, its traceback in a file)."""
    if _is_bad_input(err):
        return _fail(str(err))
    if isinstance(err, OSError):  # e.g. an output directory that stopped being writable
        return _fail(f"{err.filename or ''}: {err.strerror or err}")
    text = f"quad-drake {' '.join(map(str, argv))}\n{time.strftime('%Y-%m-%d %H:%M:%S %z')}\n\n{traceback.format_exc()}"
    path = _write_error_log(text, getattr(args, "output_dir", None))
    message = " ".join(str(err).split())
    message = message if len(message) <= 300 else message[:300] + " ..."
    where = f"full traceback in {path}" if path else "no traceback written: no writable file"
    return _fail(f"internal error: {type(err).__name__}: {message} ({where})", 1)


def _is_bad_input(err: Exception) -> bool:
    """``err`` is one of :data:`BAD_INPUT`. Only modules already imported are consulted: an error
    cannot come from a module never loaded, and reporting one must not import Drake."""
    return any(isinstance(err, getattr(sys.modules[module], name))
               for module, name in BAD_INPUT if module in sys.modules)


def _write_error_log(text: str, directory) -> Path | None:
    """A new ``<directory>.error-XXXX.log`` beside the output directory (never inside it: that
    holds a complete set or nothing), or where that cannot be written (or there is no directory)
    a new ``quad-drake-error-XXXX.log`` in the temp dir; None if neither can be written. A new
    name each time: no file is ever replaced."""
    places = [] if directory is None else [(Path(os.path.realpath(directory)), None)]
    for folder, prefix in places + [(None, "quad-drake-error-")]:
        try:
            if folder is not None:
                prefix = f"{folder.name}.error-"
                folder = folder.parent
                folder.mkdir(parents=True, exist_ok=True)
            fd, name = tempfile.mkstemp(prefix=prefix, suffix=".log", dir=folder, text=True)
            with os.fdopen(fd, "w") as f:
                f.write(text)
            return Path(name)
        except OSError:
            continue
    return None


def run() -> None:
    """The console script (and ``python -m quad_drake.cli``): :func:`main`, then the exit at once.
    The command's outputs are complete and its pools and clusters closed when :func:`main`
    returns; the interpreter's own shutdown (a quarter of a second with Drake loaded) resets the
    signal handlers first, so a Ctrl-C there would end the process by the signal, with no line
    and no exit code of the contract. Skipping it keeps the contract to the last instant."""
    code = main()
    atexit._run_exitfuncs()  # noqa: SLF001 - what the skipped shutdown would have run; none of ours
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


if __name__ == "__main__":
    run()
