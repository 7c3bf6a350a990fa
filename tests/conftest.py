"""Shared fixtures: the ``quad-drake`` command driven in-process (a few tests in test_cli.py
still start real processes, to show there is no traceback there either)."""

from typing import NamedTuple

import pytest

from quad_drake.cli import main


class CliResult(NamedTuple):
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def cli(capsys):
    """``cli("plan", "ii-b", ...)`` runs the command in this process and returns its exit code
    and output (argparse's own exits included)."""

    def run(*args) -> CliResult:
        capsys.readouterr()
        try:
            code = main([str(a) for a in args])
        except SystemExit as exit_:
            code = exit_.code if isinstance(exit_.code, int) else 2
        out = capsys.readouterr()
        return CliResult(code, out.out, out.err)

    return run


HEAVY_FIRST = ("test_online.py", "test_notebooks.py", "test_direct_report.py", "test_sweep.py", "test_robustness.py",
               "test_envelope.py")
"""Modules with the longest tests, run first so that the workers finish together."""


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(HEAVY_FIRST)))
