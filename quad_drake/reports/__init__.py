"""Written studies and files for people: chapter reports, planner comparisons, plan outputs."""

from pathlib import Path

from quad_drake.atomic import write_atomic, write_json_atomic

def write_report_files(out: Path, name: str, data: dict, text: str, figures: list[str]) -> Path:
    """Write a report's ``<name>.json`` (``data``) and ``<name>.md`` (``text``) atomically into
    ``out``, after removing the figures in ``out/<name>/`` that ``figures`` no longer lists (e.g.
    a re-plan figure of a flight that no longer re-plans). Returns the markdown's path."""
    for stale in (out / name).glob("*.png"):
        if stale.name not in figures:
            stale.unlink()
    write_json_atomic(out / f"{name}.json", data, indent=1)
    path = out / f"{name}.md"
    write_atomic(path, lambda tmp: Path(tmp).write_text(text))
    return path
