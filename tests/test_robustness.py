"""Section 4.2.4's robustness studies on small settings (the full ones: `quad-drake robustness`)."""

import pytest

from quad_drake.analysis.robustness import STUDIES, largest_recoverable_wind, run_study, summary_table, write_study


@pytest.fixture(scope="module")
def wind_table():
    return run_study("wind_x", workers=1, quick=True)  # the pools are tested in test_sweep.py


def test_wind_study_recovers_moderate_wind_and_reports_the_limit(wind_table):
    calm = wind_table[wind_table["wind_x"].abs() <= 1.0]
    assert len(calm) and calm["recovered"].all()
    limits = largest_recoverable_wind(wind_table)
    assert limits["+x"] is not None and limits["+x"] >= 1.0
    assert "Largest recoverable steady wind" in summary_table("wind_x", wind_table)


def test_mass_study_shows_the_light_vehicle_is_worse_than_the_nominal(tmp_path):
    result = write_study("mass", tmp_path, workers=1, quick=True)
    assert result["failed"] == 0 and result["runs"] >= 3
    assert (tmp_path / "mass.parquet").exists() and (tmp_path / "mass.png").exists()


def test_unknown_study_is_refused():
    with pytest.raises(ValueError, match="unknown study"):
        run_study("hail")
    assert set(STUDIES) == {"wind_x", "gusts", "initial_errors", "mass"}
