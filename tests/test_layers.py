"""The layer contract (docs/architecture.md) holds, and import-linter catches an upward import."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LINT = Path(sys.executable).with_name("lint-imports")

pytestmark = pytest.mark.skipif(not LINT.exists(), reason="import-linter is not installed")


def lint(root: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(LINT), "--config", str(root / "pyproject.toml"), "--no-cache"], cwd=root,
                          env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"}, capture_output=True, text=True)


def test_the_package_keeps_its_layers():
    result = lint(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr


def test_an_upward_import_breaks_the_contract(tmp_path):
    """A planning module that draws figures (imports plots) is refused."""
    shutil.copytree(ROOT / "quad_drake", tmp_path / "quad_drake", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    reference = tmp_path / "quad_drake" / "planning" / "reference.py"
    reference.write_text(reference.read_text() + "\nfrom quad_drake.plots import plt  # noqa: E402\n")
    result = lint(tmp_path)
    assert result.returncode != 0
    assert "quad_drake.planning is not allowed to import quad_drake.plots" in result.stdout


def test_every_top_level_module_has_a_layer():
    """A module outside the contract could import anything (``timing`` was, until issue 23)."""
    import pkgutil
    import tomllib

    import quad_drake

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"][0]
    placed = {name.strip() for layer in config["layers"] for name in layer.split("|")}
    top = {f"quad_drake.{m.name}" for m in pkgutil.iter_modules(quad_drake.__path__)}
    assert not top - placed, f"modules in no layer: {sorted(top - placed)}"
