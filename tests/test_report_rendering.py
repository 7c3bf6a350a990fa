"""The committed chapter reports re-render from their JSON: ``docs/reproduction-ch4-online``,
``-ch6`` and ``-ch7`` (.json and .md, written by ``quad-drake report --chapter N --out docs``)."""

import json
from pathlib import Path

import pytest

from quad_drake.reports import chapter4_online, chapter6, chapter7

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.mark.parametrize("module", [chapter4_online, chapter6, chapter7], ids=lambda m: m.NAME)
def test_committed_markdown_renders_from_committed_json(module):
    data = json.loads((DOCS / f"{module.NAME}.json").read_text())
    assert module._markdown(data) == (DOCS / f"{module.NAME}.md").read_text()
