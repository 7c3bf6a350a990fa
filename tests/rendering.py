"""A written report's typed results read back from its JSON (``from_json``) give the JSON back
byte for byte (``to_json``, as ``reports.write_report_files`` writes it) and render its markdown
byte for byte."""

import json
from pathlib import Path


def assert_renders_from_json(folder: Path, name: str, report_type) -> None:
    """``folder/<name>.json`` round-trips through ``report_type`` and renders ``folder/<name>.md``."""
    text = (Path(folder) / f"{name}.json").read_text()
    report = report_type.from_json(json.loads(text))
    assert json.dumps(report.to_json(), indent=1) == text
    assert report.markdown() == (Path(folder) / f"{name}.md").read_text()
