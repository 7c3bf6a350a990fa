"""The committed reports re-render from their JSON: ``docs/reproduction-ch4-online``, ``-ch6``
and ``-ch7`` (.json and .md, written by ``quad-drake report --chapter N --out docs``) and the
planner comparison ``docs/direct-vs-output-space`` (``planner_comparison.write_comparison``)
are read into their typed results, which give back the JSON and render the markdown byte for
byte. (Chapters 3 and 5 commit no JSON; their quick reports are checked the same way where the
suite writes them: test_planning_studies.py, test_direct_report.py.)"""

from pathlib import Path

import pytest
from rendering import assert_renders_from_json

from quad_drake.reports import chapter4_online, chapter6, chapter7
from quad_drake.reports.planner_comparison import PlannerComparison

DOCS = Path(__file__).resolve().parents[1] / "docs"
COMMITTED = {chapter4_online.NAME: chapter4_online.Chapter4Report, chapter6.NAME: chapter6.Chapter6Report,
             chapter7.NAME: chapter7.Chapter7Report, "direct-vs-output-space": PlannerComparison}


@pytest.mark.parametrize("name", COMMITTED)
def test_committed_report_round_trips_and_renders_byte_for_byte(name):
    assert_renders_from_json(DOCS, name, COMMITTED[name])
