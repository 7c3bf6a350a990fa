"""The committed block diagrams in diagrams/ are those the builders produce now."""

import re
import shutil

import numpy as np
import pytest

from quad_drake.diagrams.export import DIAGRAMS_DIR, graphviz_texts, write_diagrams
from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram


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


def _cheap_reference():
    from quad_drake.planning.bases import make_basis
    from quad_drake.planning.reference import Reference

    coefficients = np.zeros((6, 4))
    coefficients[3:, 0] = [10.0, -15.0, 6.0]  # 1 m north, rest to rest
    return Reference(make_basis("monomial"), coefficients, 5.0)


@pytest.mark.parametrize("form", ["compiled", "python"])
@pytest.mark.parametrize("model", ["control", "full"])
@pytest.mark.parametrize("link", ["fixed", "bluetooth"])
def test_every_quad_drake_system_names_all_its_ports(model, link, form):
    """No Drake default names (``u0``, ``y1``): systems read their inputs by named port handles."""
    built = build_lqr_diagram(LqrConfig(model=model, link=link, reference=_cheap_reference(), form=form))
    ours = [s for s in built.diagram.GetSystems() if type(s).__module__.startswith("quad_drake")]
    scalar = [c for s in ours for c in (s.ToAutoDiffXdMaybe(), s.ToSymbolicMaybe()) if c is not None]
    # The compiled form logs what the sensors read and evaluates them after the flight.
    sensors = {"sensors"} if form == "python" else set()
    assert {"plant", "lqr", "wind", "reference"} | sensors <= {s.get_name() for s in ours}
    for system in ours + scalar:
        ports = [system.get_input_port(i) for i in range(system.num_input_ports())]
        ports += [system.get_output_port(i) for i in range(system.num_output_ports())]
        for port in ports:
            assert not re.fullmatch(r"[uy]\d+", port.get_name()), f"{system.get_name()}: {port.get_name()}"
