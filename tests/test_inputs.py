"""Inputs are data (issue 11, docs/decisions.md "Inputs are data"): one declared schema per file
type, bounds on every field and option, limits checked before parsing, and a property-based
test that mutates the repository's own mission files: every mutation either loads or is refused
with one line naming the file (exit 2 from the command), never a traceback."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from quad_drake import limits, missions
from quad_drake.mission_reference import reference_markdown
from quad_drake.missions import MISSIONS_DIR, MissionError, load
from quad_drake.schema import MAX_FILE_BYTES, MAX_NESTING, MAX_NUMBER_CHARS, Document, Range, scan

REPO = Path(__file__).resolve().parent.parent
SOURCES = sorted(MISSIONS_DIR.glob("*.toml"))


def write(tmp_path, text: str, name: str = "m.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


BASE = 'description = "d"\nkind = "trajectory"\nduration_s = 10.0\n[goal]\nposition = [1.0, 0.0, -1.0]\n'


def test_the_mission_file_reference_is_generated_from_the_schema():
    assert (REPO / "docs" / "mission-files.md").read_text() == reference_markdown() + "\n"


def test_the_reference_states_every_field_with_its_bounds():
    text = reference_markdown()
    for cls in (missions.StartState, missions.Goal, missions.MissionWind, missions.ControlSpec,
                missions.PlannerSpec, missions.Sphere, missions.Building, missions.Mineshaft, missions.Event,
                missions.SetpointStep, missions.RendezvousSpec):
        for f in missions.fields(cls):
            if "setting" in f.metadata:
                key = f.metadata["setting"].key or f.name
                assert f"| `{key}` |" in text, (cls.__name__, key)
    assert "| `duration_s` | number | s | required | [1, 600] |" in text


@pytest.mark.parametrize("text, field, problem", [
    (BASE.replace("10.0", "1e6"), "duration_s", "must be in [1, 600] s, got 1000000"),
    (BASE.replace("10.0", "1e-6"), "duration_s", "must be in [1, 600] s, got 1e-06"),
    (BASE.replace("[1.0, 0.0, -1.0]", "[1e308, 0.0, -1.0]"), "goal.position[0]", "got 1e+308"),
    (BASE + "[[obstacles]]\nkind = 'sphere'\ncentre = [3, 0, 0]\nradius = 1e308\n", "obstacles[0].radius",
     "must be in [0.001, 100] m"),
    (BASE + "[wind]\nconstant = [6e2, 0, 0]\n", "wind.constant[0]", "[-30, 30] m/s"),
    (BASE + "[wind]\ngust_variance = [0, 0, 1e9]\n", "wind.gust_variance[2]", "[0, 25] (m/s)^2"),
    (BASE + "[control]\ndelay_s = 5\n", "control.delay_s", "[0, 1] s"),
    (BASE.replace('kind = "trajectory"', "kind = 3"), "kind", "expected a string"),
])
def test_values_beyond_their_bounds_are_refused_with_plain_numbers(tmp_path, text, field, problem):
    with pytest.raises(MissionError) as info:
        load(write(tmp_path, text))
    message = str(info.value)
    assert f": {field}: " in message and problem in message, message
    assert "np.float64" not in message and "\n" not in message


def test_counts_are_bounded(tmp_path):
    spheres = "".join(f"[[obstacles]]\nkind = 'sphere'\ncentre = [{10 + 3 * k}, 0, 0]\nradius = 1\n"
                      for k in range(limits.MAX_OBSTACLES + 1))
    with pytest.raises(MissionError, match=rf"obstacles: at most {limits.MAX_OBSTACLES} "):
        load(write(tmp_path, BASE + spheres))


@pytest.mark.parametrize("opening, closing", [("[", "]"), ("{a = ", "}")])
def test_deep_nesting_is_refused_before_parsing(tmp_path, opening, closing):
    depth = 5000  # tomllib would recurse past Python's limit
    text = BASE + "x = " + opening * depth + "1" + closing * depth + "\n"
    with pytest.raises(MissionError) as info:
        load(write(tmp_path, text))
    assert f"nested {depth} levels deep; at most {MAX_NESTING}" in str(info.value)


@pytest.mark.parametrize("deep", ["x" + ".a" * 5000 + " = 1\n", "[x" + ".a" * 5000 + "]\n"])
def test_deep_dotted_keys_and_table_headers_are_refused(tmp_path, deep):
    with pytest.raises(MissionError) as info:
        load(write(tmp_path, BASE + deep))
    assert f"levels deep; at most {MAX_NESTING}" in str(info.value) and "\n" not in str(info.value)


def test_the_scan_ignores_brackets_dots_and_digits_in_strings_and_comments():
    text = 'a = "[[[[[[[[[[[[" # {{{{{{{{{{{{{{\nb = \'\'\'[[[[[[[[[[[[\n[[[[\'\'\'\nc = [[1], [2]]\n'
    shape = scan(text + 'd = "a.b.c.d.e.f.g.h.i 1111111111" # 22222222222.2.2.2.2\n[x.y]\ne = 1.5\nf.g.h = 0x1f\n')
    assert (shape.depth, shape.depth_line) == (2, 4)
    assert (shape.dotted, shape.dotted_line) == (3, 8)  # f.g.h; a float counts 2
    assert (shape.number, shape.number_line) == (4, 8)  # 0x1f


@pytest.mark.parametrize("number", ["1" + "0" * 400, "7" * 5000, "0x" + "f" * 5000, "1" + "0" * 400 + ".0"])
def test_numbers_too_long_to_convert_are_refused_before_parsing(tmp_path, number):
    """Before: OverflowError (1 followed by 400 zeros) or Python's 4300-digit limit, as internal errors."""
    with pytest.raises(MissionError, match=rf"duration_s|a number written with \d+ characters; at most {MAX_NUMBER_CHARS}"):
        load(write(tmp_path, BASE.replace("10.0", number)))
    with pytest.raises(MissionError, match=rf"a number written with \d+ characters; at most {MAX_NUMBER_CHARS}"):
        load(write(tmp_path, BASE + f"[start]\nposition = [{number}, 0, 0]\n"))


def test_a_file_starting_with_a_byte_order_mark_loads(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + (MISSIONS_DIR / "i-a.toml").read_bytes())
    assert load(path).goal.position == load("i-a").goal.position


def special_file(tmp_path, kind: str) -> Path:
    """A path to something that is not a regular file: reading it would block, never end or fail."""
    import os

    path = tmp_path / f"{kind}.toml"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "device":
        return Path("/dev/zero")
    elif kind == "directory":
        path.mkdir()
    elif kind == "loop":
        (tmp_path / "other.toml").symlink_to(path)
        path.symlink_to(tmp_path / "other.toml")
    return path


@pytest.mark.parametrize(("kind", "problem"), [("fifo", "a FIFO"), ("device", "a device"), ("directory", "a directory"),
                                               ("loop", "a symbolic link loop")])
def test_only_regular_files_are_read(tmp_path, cli, kind, problem):
    """Before: a FIFO hung, /dev/zero filled memory, and the rest read "no such mission file"."""
    from quad_drake.analysis.sweep_spec import SweepSpecError, load_spec

    path = special_file(tmp_path, kind)
    with pytest.raises(MissionError, match=f"{problem}, not a regular file"):
        load(path)
    with pytest.raises(SweepSpecError, match=f"{problem}, not a regular file"):
        load_spec(path)
    result = cli("fly", path, "--out", tmp_path / "out")
    assert result.returncode == 2 and f"{problem}, not a regular file" in result.stderr


def test_finding_the_line_of_an_error_is_linear_in_the_line_length():
    """Before: a regular expression backtracked on ``[[a`` + 160 000 spaces (40 s; 900 000: minutes)."""
    import time

    text = BASE + 'note = """\n[[a' + " " * 900_000 + "\n[" + " " * 900_000 + '\n"""\n'
    started = time.perf_counter()
    assert Document(text, None).line_of(("goal", "position")) == 5
    assert time.perf_counter() - started < 5.0


def test_a_path_with_a_newline_is_one_line(cli, tmp_path):
    result = cli("fly", tmp_path / "two\nlines.toml")
    assert result.returncode == 2 and len(result.stderr.splitlines()) == 1 and "two\\nlines.toml" in result.stderr


FRAGMENTS = st.one_of(
    st.integers(1, 20_000).map(lambda n: "x = " + "[" * n + "1" + "]" * n + "\n"),
    st.integers(1, 20_000).map(lambda n: "x = " + "{a = " * n + "1" + "}" * n + "\n"),
    st.integers(1, 40_000).map(lambda n: "a" + ".a" * n + " = 1\n"),
    st.integers(1, 40_000).map(lambda n: "[a" + ".a" * n + "]\n"),
    st.integers(1, 10_000).map(lambda n: "n = " + "9" * n + "\n"),
    st.integers(1, 10_000).map(lambda n: "n = 0x" + "f" * n + "\n"),
    st.integers(1, 400_000).map(lambda n: 's = """\n[[a' + " " * n + '\n"""\n'),
    st.integers(1, 400_000).map(lambda n: "[[a" + " " * n + "\n"),
)


@seed(20261223)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(source=st.sampled_from(SOURCES), fragments=st.lists(FRAGMENTS, min_size=1, max_size=3), at=st.floats(0, 1),
       special=st.sampled_from([None] * 6 + ["fifo", "device", "directory", "loop"]))
def test_the_reader_is_bounded_in_time_and_memory(tmp_path_factory, source, fragments, at, special):
    """Deep nesting, long dotted keys and lines, huge integers and special files, under a memory
    cap: every file loads or is refused with one line, promptly."""
    import resource
    import time

    tmp_path = tmp_path_factory.mktemp("reader")
    if special is None:
        lines = source.read_text().splitlines(keepends=True)
        cut = int(at * len(lines))
        path = write(tmp_path, "".join(lines[:cut]) + "".join(fragments) + "".join(lines[cut:]), source.name)
    else:
        path = special_file(tmp_path, special)
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    with open("/proc/self/statm") as f:
        in_use = int(f.read().split()[0]) * resource.getpagesize()
    resource.setrlimit(resource.RLIMIT_AS, (in_use + (1 << 30), hard))  # 1 GB beyond what the worker holds
    started = time.perf_counter()
    try:
        load(path)
    except MissionError as err:
        assert "\n" not in str(err) and "MemoryError" not in str(err), str(err)
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
    assert time.perf_counter() - started < 10.0


def test_big_files_and_binary_garbage_are_refused(tmp_path):
    big = write(tmp_path, BASE + "# " + "x" * MAX_FILE_BYTES + "\n", "big.toml")
    with pytest.raises(MissionError, match="bytes; at most"):
        load(big)
    garbage = tmp_path / "garbage.toml"
    garbage.write_bytes(bytes(range(256)) * 8)
    with pytest.raises(MissionError, match="not a text file"):
        load(garbage)


def test_a_range_reads_as_its_bounds():
    assert str(limits.DURATION) == "in [1, 600] s"
    assert str(Range(0.0, 1.0, lo_open=True)) == "in (0, 1]"
    assert limits.SEED.problem(-1) == "must be in [0, 4294967295], got -1"
    assert limits.POSITION.problem(math.nan) == "must be a finite number, got nan"
    assert limits.DURATION.problem(600.0) is None and limits.DURATION.problem(600.5)


@pytest.mark.parametrize("args, problem", [
    (("plan", "i-a", "--order", "1000"), "--order: must be in [1, 20], got 1000"),
    (("plan", "i-a", "--method", "direct", "--order", "1000"), "--order: must be in [1, 20], got 1000"),
    (("plan", "i-a", "--samples", "10000000"), "--samples: must be in [2, 100000]"),
    (("plan", "i-a", "--nodes", "3"), "--nodes: must be in [4, 200], got 3"),
    (("plan", "i-a", "--w", "nan"), "--w: expected a finite number"),
    (("fly", "i-a", "--seed", "-1"), "--seed: must be in [0, 4294967295], got -1"),
    (("fly", "i-a", "--sensing-range", "0"), "--sensing-range: must be in (0, 1000] m, got 0"),
    (("fly", "i-a", "--latency", "1e9"), "--latency must be a time in [0, 10] s or 'measured'"),
    (("envelope", "--grid", "0"), "--grid: must be in [3, 401], got 0"),
    (("envelope", "--grid", "-1"), "--grid: must be in [3, 401], got -1"),
    (("envelope", "--nonlinear", "--workers", "0"), "--workers: must be in [1, 256], got 0"),
    (("envelope", "--nonlinear", "--scheduler", "tcp://host"), "envelope: --scheduler: expected an address"),
])
def test_cli_options_are_bounded(cli, args, problem):
    result = cli(*args)
    assert result.returncode == 2 and problem in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("command, option, bounds", [
    ("plan", "--order", limits.ORDER), ("plan", "--nodes", limits.NODES), ("plan", "--samples", limits.SAMPLES),
    ("fly", "--seed", limits.SEED), ("envelope", "--grid", limits.GRID), ("envelope", "--workers", limits.WORKERS),
])
def test_cli_help_states_each_bound(cli, command, option, bounds):
    text = " ".join(cli(command, "--help").stdout.split())
    assert re.search(re.escape(option) + r" \w+ [^-]*" + re.escape(str(bounds)), text), text


# -- property-based: mutated real mission files ----------------------------------------------------

def _leaves(data, path=()):
    """Every (path, value) leaf of a TOML document."""
    if isinstance(data, dict):
        for key, value in data.items():
            yield from _leaves(value, (*path, key))
    elif isinstance(data, list) and data and isinstance(data[0], (dict, list)):
        for index, value in enumerate(data):
            yield from _leaves(value, (*path, index))
    else:
        yield path, data


def _set(data, path, value):
    for part in path[:-1]:
        data = data[part]
    if value is _DELETE:
        del data[path[-1]]
    else:
        data[path[-1]] = value


_DELETE = object()
REPLACEMENTS = st.one_of(
    st.just(_DELETE), st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-6, 1e6, 1e308, -1e308, 2**63 - 1]), st.text(max_size=30),
    st.lists(st.floats(), max_size=5), st.lists(st.integers(), max_size=5),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=3),
)


def _toml(value) -> str:
    """A value as TOML (None, which TOML lacks, becomes an empty inline table)."""
    if value is None:
        return "{}"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value == math.inf else "-inf" if value == -math.inf
                                                 else repr(value))
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"').encode("unicode_escape").decode() + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml(str(k))} = {_toml(v)}" for k, v in value.items()) + "}"
    return str(value)


def _document(data, prefix="") -> str:
    """``data`` as a TOML document (tables and arrays of tables as headers)."""
    plain = [f"{_toml(k)} = {_toml(v)}" for k, v in data.items()
             if not isinstance(v, dict) and not (isinstance(v, list) and v and all(isinstance(i, dict) for i in v))]
    out = ["\n".join(plain)]
    for key, value in data.items():
        name = f"{prefix}{_toml(key)}"
        if isinstance(value, dict):
            out.append(f"[{name}]\n" + _document(value, name + "."))
        elif isinstance(value, list) and value and all(isinstance(i, dict) for i in value):
            out += [f"[[{name}]]\n" + _document(item, name + ".") for item in value]
    return "\n".join(out) + "\n"


def _mutated(source: Path, data) -> dict:
    """``source``'s document with one to three leaves replaced or deleted, and perhaps a table of
    an array of tables duplicated (hypothesis draws which)."""
    document = tomllib.loads(source.read_text())
    leaves = list(_leaves(document))
    for _ in range(data.draw(st.integers(1, 3))):
        path, _value = data.draw(st.sampled_from(leaves))
        try:
            _set(document, path, data.draw(REPLACEMENTS))
        except (KeyError, IndexError, TypeError):
            pass  # a deletion removed its parent's sibling already
    arrays = [k for k, v in document.items() if isinstance(v, list) and v and isinstance(v[0], dict)]
    if arrays and data.draw(st.booleans()):
        key = data.draw(st.sampled_from(arrays))
        document[key].append(dict(document[key][0]))
    return document


@seed(20261216)
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(source=st.sampled_from(SOURCES), data=st.data())
def test_mutated_mission_files_load_or_fail_with_one_line(tmp_path, source, data):
    path = write(tmp_path, _document(_mutated(source, data)), source.name)
    try:
        mission = load(path)
    except MissionError as err:
        message = str(err)
        assert "\n" not in message and message.split(": ")[0].endswith(source.name), message
        assert "np.float64" not in message and "Traceback" not in message
    else:
        assert limits.DURATION.problem(mission.duration_s) is None
        assert all(limits.POSITION.problem(v) is None for v in mission.start.position)


SPECS = sorted((REPO / "sweeps").glob("*.toml"))


@seed(20261217)
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(source=st.sampled_from(SPECS), data=st.data())
def test_mutated_sweep_specs_load_or_fail_with_one_line(tmp_path, source, data):
    from quad_drake.analysis.sweep_spec import SweepSpecError, load_spec, validate_spec
    from quad_drake.analysis.sweep_limits import REGISTERED_FUNCTIONS

    path = write(tmp_path, _document(_mutated(source, data)), source.name)
    try:
        spec = load_spec(path)
    except SweepSpecError as err:
        message = str(err)
        assert "\n" not in message and "Traceback" not in message and "np.float64" not in message, message
    else:  # what loads is normalised (validating it again changes nothing) and runs a registered function
        assert validate_spec(spec) == spec
        assert spec["function"] in REGISTERED_FUNCTIONS


LONGEST = ('description = "the longest flight accepted"\nkind = "trajectory"\nduration_s = 600.0\n'
           '[goal]\nposition = [100.0, 0.0, -5.0]\n')


@pytest.mark.parametrize("options", [
    ("--nodes", "200", "--samples", "100000"),
    ("--method", "direct", "--order", "20", "--nodes", "200"),
])
def test_the_largest_accepted_plans_fit_in_4_gb(tmp_path, options):
    """The bounds, not the operating system, stop a long mission: the longest flight with the
    largest options plans within a 4 GB address-space limit (docs/decisions.md, "Inputs are data")."""
    import resource
    import subprocess
    import sys

    mission = write(tmp_path, LONGEST, "longest.toml")

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))

    done = subprocess.run([sys.executable, "-m", "quad_drake.cli", "plan", str(mission), *options,
                           "--out", str(tmp_path / "fig")], preexec_fn=limit, capture_output=True, text=True,
                          timeout=300)  # 3-4 s and 0.2-0.4 GB here
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.startswith("longest: feasible: feasible on the dense grid"), done.stdout


@seed(20261218)
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(source=st.sampled_from(SOURCES), data=st.data())
def test_mission_files_with_corrupted_bytes_load_or_fail_with_one_line(tmp_path, source, data):
    raw = bytearray(source.read_bytes())
    for _ in range(data.draw(st.integers(1, 4))):
        at = data.draw(st.integers(0, len(raw)))
        edit = data.draw(st.sampled_from(["insert", "replace", "delete"]))
        chunk = data.draw(st.binary(min_size=1, max_size=8))
        if edit == "insert":
            raw[at:at] = chunk
        elif edit == "replace":
            raw[at:at + len(chunk)] = chunk
        else:
            del raw[at:at + len(chunk)]
    path = tmp_path / source.name
    path.write_bytes(bytes(raw))
    try:
        load(path)
    except MissionError as err:
        assert "\n" not in str(err) and str(err).split(": ")[0].endswith(source.name), str(err)


# --- issue 24: what surfaced as internal errors or unclear messages ------------------------------

SPHERE_AROUND_START = '\n[[obstacles]]\nkind = "sphere"\ncentre = [0.0, 0.0, -1.0]\nradius = 2.0\n'


@pytest.mark.parametrize(("text", "expected"), [
    (BASE.replace("10.0", "1" + "0" * 400), "a number written with 401 characters; at most 100"),
    (BASE.replace("10.0", "7" * 5000), "a number written with 5000 characters; at most 100"),
    (BASE + '[[obstacles]]\nkind = "sphere"\ncentre = [5.0, 0.0, 0.0]\nradius = 1e-300\n',
     "obstacles[0].radius: must be in [0.001, 100] m, got 1e-300"),
    (BASE + '[[obstacles]]\nkind = "building"\ncentre = [5.0, 0.0]\nhalf_width = [100, 1e-300]\n',
     "obstacles[0].half_width[1]: must be in [0.001, 100] m, got 1e-300"),
    (BASE.replace("10.0", "600.0001"), "duration_s: must be in [1, 600] s, got 600.0001"),
])
def test_values_that_once_overflowed_are_refused_in_one_line(cli, tmp_path, text, expected):
    result = cli("plan", write(tmp_path, text), "--out", tmp_path / "out")
    assert result.returncode == 2 and expected in result.stderr and len(result.stderr.splitlines()) == 1, \
        result.stderr


def test_an_enormous_seed_count_is_refused_in_one_line(tmp_path):
    from quad_drake.analysis.sweep_spec import SweepSpecError, load_spec

    spec = (REPO / "sweeps" / "gusts.toml").read_text()
    path = write(tmp_path, spec.replace("count = 20", "count = 1" + "0" * 400), "s.toml")
    with pytest.raises(SweepSpecError, match="a number written with 401 characters"):
        load_spec(path)


def test_a_start_inside_an_obstacle_says_so(cli, tmp_path):
    """Before: "u1 <= u1_max ..." — the solver's symptom, not the cause."""
    mission = write(tmp_path, (MISSIONS_DIR / "i-a.toml").read_text() + SPHERE_AROUND_START, "inside.toml")
    result = cli("plan", mission, "--out", tmp_path / "out")
    assert result.returncode == 1 and "INFEASIBLE: the start (0, 0, 0) lies inside sphere-1" in result.stdout
    result = cli("fly", mission, "--out", tmp_path / "fly")
    assert result.returncode == 1 and "the start (0, 0, 0) lies inside sphere-1" in result.stderr


def test_a_rendezvous_without_a_planner_table_arrives_within_its_step(tmp_path):
    """Before: refused over planner.arrival_s, a field the file never set (its default was the duration)."""
    text = (MISSIONS_DIR / "rendezvous-1.toml").read_text()
    mission = load(write(tmp_path, text[:text.index("[planner]")], "rv.toml"))
    assert mission.planner.arrival_s == mission.rendezvous.step_s == 10.0
    with pytest.raises(MissionError, match=r"planner.arrival_s: 12 s exceeds a rendezvous step \(10 s\)"):
        load(write(tmp_path, text.replace("arrival_s = 10.0", "arrival_s = 12.0"), "rv.toml"))


def test_an_event_may_not_hide_an_obstacle_known_from_the_start(tmp_path):
    """Before: the sphere was hidden until the event and the flight collided with it."""
    text = (MISSIONS_DIR / "iv.toml").read_text().replace("appears_at_s = 5.0\n", "")
    with pytest.raises(MissionError, match=r"'sphere-2' is known from the start \(appears_at_s = 0\); to detect "
                                           r"it at 5 s give it appears_at_s = 5"):
        load(write(tmp_path, text, "iv.toml"))


@pytest.mark.parametrize(("args", "expected"), [
    (["fly", "i-a", "--rti"], "fly: --rti configures the on-line controllers (mbpc, combined); i-a is flown by lqr"),
    (["fly", "i-a", "--latency", "0.1", "--sensing-range", "5"], "fly: --latency, --sensing-range configure the"),
    (["fly", "iv", "--controller", "mbpc", "--latency", "-1e-300"], "--latency must be a time in [0, 10] s"),
    (["plan", "ii-b", "--w", "0.5"], "plan: --w only with --method direct"),
    (["plan", "ii-b", "--method", "direct", "--basis", "taylor"], "plan: --basis only with --method output-space"),
    (["swarms", "--table", "nope.parquet"], "swarms: --table nope.parquet: no such file"),
])
def test_options_that_would_be_ignored_or_misread_are_refused(cli, args, expected):
    result = cli(*args)
    assert result.returncode == 2 and expected in result.stderr and len(result.stderr.splitlines()) == 1, \
        result.stderr
