"""Written studies and files for people: chapter reports, planner comparisons, plan outputs."""

from pathlib import Path

from quad_drake.atomic import prune_outputs, write_atomic, write_json_atomic

def write_report_files(out: Path, name: str, data: dict, text: str, figures: list[str] | None = None) -> Path:
    """Write a report's ``<name>.json`` (``data``) and ``<name>.md`` (``text``) atomically into
    ``out``, after removing the figures in ``out/<name>/`` that an earlier report wrote and
    ``figures`` no longer lists (e.g. a re-plan figure of a flight that no longer re-plans; a
    file the report did not write is kept, :func:`quad_drake.atomic.prune_outputs`). Returns the
    markdown's path. ``figures`` None: the report keeps no figure folder (its figures sit in
    ``out`` under fixed names)."""
    if figures is not None:
        prune_outputs(out / name, figures, f"the {name} report")
    write_json_atomic(out / f"{name}.json", data, indent=1)
    path = out / f"{name}.md"
    write_atomic(path, lambda tmp: Path(tmp).write_text(text))
    return path
