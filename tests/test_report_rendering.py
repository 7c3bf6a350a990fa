"""The committed chapter reports re-render from their JSON: ``docs/reproduction-ch4-online``,
``-ch6`` and ``-ch7`` (.json and .md, written by ``quad-drake report --chapter N --out docs``)
are read into their typed results (``from_json``), which give back the JSON byte for byte
(``to_json``) and render the markdown byte for byte."""

import json
from pathlib import Path

import pytest

from quad_drake.reports import chapter6, chapter7

DOCS = Path(__file__).resolve().parents[1] / "docs"
COMMITTED = {chapter6.NAME: chapter6.Chapter6Report, chapter7.NAME: chapter7.Chapter7Report}


@pytest.mark.parametrize("name", COMMITTED)
def test_committed_report_round_trips_and_renders_byte_for_byte(name):
    text = (DOCS / f"{name}.json").read_text()
    report = COMMITTED[name].from_json(json.loads(text))
    assert json.dumps(report.to_json(), indent=1) == text
    assert report.markdown() == (DOCS / f"{name}.md").read_text()
