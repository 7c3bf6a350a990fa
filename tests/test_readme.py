"""The README's 'Compose your own diagram' example runs and does what it says."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def block(containing):
    found = [b for b in re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S) if containing in b]
    assert len(found) == 1, f"one README example using {containing}"
    return found[0]


def test_readme_example_flies_to_hover_in_wind(capsys):
    namespace = {}
    exec(compile(block("DiagramBuilder"), str(README), "exec"), namespace)
    x = namespace["x"]
    assert abs(-x[2, -1] - 2.0) < 0.1  # reached 2 m altitude
    assert abs(x[0, -1]) < 0.1  # the 0.5 m/s wind drift was corrected
    assert "altitude after 15 s" in capsys.readouterr().out


def test_readme_planning_example_plans_mission_ii(capsys):
    namespace = {}
    exec(compile(block("OutputSpacePlanner"), str(README), "exec"), namespace)
    assert namespace["result"].success and namespace["x"].shape == (501, 12)
    assert "True" in capsys.readouterr().out


def test_readme_direct_method_example_plans_and_replans(capsys):
    namespace = {}
    exec(compile(block("DirectMethodPlanner"), str(README), "exec"), namespace)
    assert namespace["plan"].success and namespace["again"].success
    assert abs(namespace["again"].t_final - 7.0) < 0.1
    assert capsys.readouterr().out.startswith("True")


def test_the_module_table_names_every_module_and_only_real_ones():
    """README's "What is here": every module of the package is named (or its package is), and
    every name is a module, so the table cannot go stale."""
    import importlib.util
    import pkgutil

    import quad_drake

    table = README.read_text().split("## What is here", 1)[1].split("\n\n", 2)[1]
    named = set()
    for row in table.splitlines()[2:]:
        first, *siblings = re.findall(r"`([\w.]+)`", row.split("|")[1])
        parent = first.rsplit(".", 1)[0]
        named |= {first, *(f"{parent}.{name}" for name in siblings)}
    for name in sorted(named):
        assert importlib.util.find_spec(name) is not None, f"README names {name}, which does not exist"
    modules = [m.name for m in pkgutil.walk_packages(quad_drake.__path__, "quad_drake.") if not m.ispkg]
    missing = [m for m in modules if not any(m == n or m.startswith(n + ".") for n in named)]
    assert not missing, f"README's module table misses {missing}"


def test_readme_parameter_example_linearises_a_heavier_vehicle_at_hover(capsys):
    namespace = {}
    exec(compile(block("hover_context"), str(README), "exec"), namespace)
    assert namespace["B"][5, 0] < 0  # more volts push up (z down)
    assert "per volt" in capsys.readouterr().out
