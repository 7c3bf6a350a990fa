"""``quad-drake report --chapter 7`` (issue 22 items 4–7): the quick mode end to end, and its option."""

import json

import pytest
from rendering import assert_renders_from_json

from quad_drake.cli import main
from quad_drake.reports.chapter7 import NAME, QUICK_MISSIONS, Chapter7Report, write_report
from quad_drake.systems.estimator import STATE_GROUPS


def test_the_quick_chapter_7_report(tmp_path):
    path = write_report(tmp_path, quick=True, workers=1)
    text = path.read_text()
    for heading in ("Every mission flown on the truth and on the estimate", "The EM-noise notch",
                    "The latency margin", "Ground effect", "Take-offs from the ground"):
        assert heading in text
    data = json.loads((tmp_path / f"{NAME}.json").read_text())
    assert data["mode"] == "quick" and data["flight_count"] == 2 * len(QUICK_MISSIONS) + 2
    flights = data["flights"]
    assert all(r["ok"] for r in flights), [r["error"] for r in flights if not r["ok"]]
    on_sensors = [r for r in flights if r["feedback"] == "sensors" and not r["ground_effect"]]
    assert all(r["reached_goal"] for r in on_sensors)
    assert all(r["position_rms"] < 0.01 and set(f"{g}_worst" for g in STATE_GROUPS) <= set(r) for r in on_sensors)
    kicks = {r["ground_effect"]: r["climb_overshoot_m"] for r in flights if r["mission"] == "iii-a" and r["feedback"] == "truth"}
    assert kicks[True] > kicks[False] + 0.2  # ground effect shows in the take-off
    assert all(abs(p["thrust"] - p["closed_form"]) < 1e-4 for p in data["hover_curve"])
    assert all(r["rc_notch_rms"] < r["rc_rms"] for r in data["notch"] if not r["signal"].startswith("ekf_"))
    assert all(c["below_settled"] and not c["above_settled"] for c in data["latency"])
    assert all((tmp_path / NAME / f).stat().st_size > 10_000 for f in data["figures"])
    assert_renders_from_json(tmp_path, NAME, Chapter7Report)


def test_workers_belong_to_chapter_7(tmp_path, capsys):
    assert main(["report", "--chapter", "6", "--quick", "--workers", "2", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--workers sets the processes of chapter 7's flights" in err[0]
    with pytest.raises(SystemExit):
        main(["report", "--chapter", "7", "--workers", "0"])
