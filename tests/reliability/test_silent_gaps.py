"""Issue 18 item 7: no silent gaps. The final state of a run is always recorded, a recording interval longer
than the run is refused (scenario) or warned about (engine), and the metrics of a run that stopped early are
those of what was recorded, or null with a note, never the zeros of t = 0 alone.

Each case failed on the code before issue 18: the last row of a run whose duration is not a multiple of the
recording interval was missing; a recording interval longer than the run gave the t = 0 row only with
status ok and a max tracking error of [0, 0]; a run that diverged at 4 ms reported [0, 0].
"""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("fmpy")

from harness.engine import simulate  # noqa: E402
from harness.engine.faults import FaultAt  # noqa: E402
from harness.engine.timeseries import TimeSeries  # noqa: E402
from harness.runs.assembly import build_system  # noqa: E402
from harness.runs.run import run_one  # noqa: E402
from harness.runs.scenarios import load_scenario  # noqa: E402
from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)

SCENARIO = "twolink-rigid-ctc"


def prepared(build_dir, *sets):
    return build_system(load_scenario(SCENARIO, ["interface=cs", *sets]), build_dir)


def test_the_final_state_is_recorded_off_the_grid(scenario_fmus, tmp_path):
    """0.105 s recorded every 10 ms: the last row is t = 0.105, the state a run recording every step has
    there, bit for bit; the summary's recorded_until says so."""
    s = run_one(prepared(scenario_fmus, "duration=0.105"), tmp_path / "a", plots=False, write_ssp=False)
    a = TimeSeries.from_csv(tmp_path / "a" / "results.csv")
    run_one(prepared(scenario_fmus, "duration=0.105", "record_interval=0.001"), tmp_path / "b", plots=False,
            write_ssp=False)
    b = TimeSeries.from_csv(tmp_path / "b" / "results.csv")
    assert a.times[-2:].tolist() == [0.1, 0.105] and len(a) == 12 == s["rows"]
    np.testing.assert_array_equal(a.data[-1], b.data[-1])
    np.testing.assert_array_equal(a.data[:-1], b.data[::10][:11])
    assert s["recorded_until"] == 0.105


def test_a_recording_interval_longer_than_the_run_records_the_end_and_warns(scenario_fmus):
    r = simulate(prepared(scenario_fmus, "duration=0.05").system, 0.05, record_interval=0.1)
    assert r.status == "ok" and r.series.times.tolist() == [0.0, 0.05]
    assert any("longer than the run" in w for w in r.warnings), r.warnings


def test_a_run_that_diverged_before_its_first_row_has_null_metrics(scenario_fmus, tmp_path):
    """Diverged at 4 ms, rows every 10 ms: only t = 0 was recorded, so the metrics say nothing about the run
    (null, with a note), not the zero error of the initial state."""
    p = prepared(scenario_fmus, "duration=0.2")
    p.manipulators.append(FaultAt(0.003, "plant", "nonfinite", variable="theta[2]", value=math.nan))
    s = run_one(p, tmp_path, plots=False, write_ssp=False)
    assert s["status"] == "diverged" and "t = 0.004" in s["message"], s["message"]
    assert s["rows"] == 1 and s["recorded_until"] == 0.0
    for key in ("max_tracking_error_deg", "rms_tracking_error_deg", "final_tracking_error_deg", "max_voltage_V",
                "max_torque"):
        assert s[key] is None, (key, s[key])
    assert any("no row was recorded after t = 0" in n and "metrics are null" in n for n in s["notes"]), s["notes"]


def test_a_run_that_diverged_later_has_the_metrics_of_its_rows(scenario_fmus, tmp_path):
    p = prepared(scenario_fmus, "duration=0.2")
    p.manipulators.append(FaultAt(0.105, "plant", "nonfinite", variable="theta[2]", value=math.nan))
    s = run_one(p, tmp_path / "d", plots=False, write_ssp=False)
    rows = TimeSeries.from_csv(tmp_path / "d" / "results.csv")
    err = np.degrees(rows.matrix(["plant.theta[1]", "plant.theta[2]"])
                     - rows.matrix(["trajectory.theta_ref[1]", "trajectory.theta_ref[2]"]))
    assert s["status"] == "diverged" and s["recorded_until"] == 0.1 and s["rows"] == 11
    np.testing.assert_array_equal(s["max_tracking_error_deg"], np.max(np.abs(err), axis=0))
