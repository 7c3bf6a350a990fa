"""The committed block diagrams in diagrams/ are those the builders produce now."""

import shutil

import pytest

from quad_drake.diagrams.export import DIAGRAMS_DIR, graphviz_texts, write_diagrams


def test_committed_diagrams_are_current():
    for name, text in graphviz_texts().items():
        committed = DIAGRAMS_DIR / f"{name}.dot"
        assert committed.exists(), f"{committed} missing: run `quad-drake diagrams`"
        assert committed.read_text() == text, f"{committed} is stale: run `quad-drake diagrams`"


def test_diagram_text_is_stable_across_builds():
    assert graphviz_texts() == graphviz_texts()


def test_write_diagrams_renders_svg_when_dot_exists(tmp_path):
    written, rendered = write_diagrams(tmp_path)
    assert rendered == (shutil.which("dot") is not None)
    assert {p.suffix for p in written} == ({".dot", ".svg"} if rendered else {".dot"})
    if rendered:
        assert (tmp_path / "lqr_full.svg").read_text().lstrip().startswith(("<?xml", "<svg"))
    else:
        pytest.skip("Graphviz 'dot' not installed: only .dot written")
