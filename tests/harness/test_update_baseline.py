"""The update-rate study's continuous baseline (harness/studies/update_baseline.py) and the ranges of what the
seed cannot pin (harness/studies/ch6_ranges.py): short runs through the FMU path and the references."""
from __future__ import annotations

import csv
import json
import math

import pytest

from harness.studies import ch6_ranges as R
from harness.studies.update_baseline import baseline_row, baseline_sets, difference_rows
from harness.studies.update_study import _row, run_many, run_study

T = 0.3  # s: long enough for the 100 ms hold to act three times


@pytest.fixture(scope="module")
def short_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("update_baseline")
    res = run_study(out, jobs=2, sweep=dict(intervals_ms=(1, 100), modes=("B",), controllers=("Adaptive",),
                                            duration=T), ablation_duration=T, baseline=True)
    return out, res


def test_baseline_column_is_the_continuous_loop(short_study):
    """The marked baseline row is the continuous reference run (cached with its settings); the sampled FMU
    runs approach it as the interval shrinks (1 ms, then 0.25 ms at a 0.25 ms base step: trace R in the fast
    early fall of R is first order in the hold), the 100 ms hold does not come near."""
    out, res = short_study
    base = res["baselines"]["Adaptive"]
    cached = json.loads((out / "baseline" / f"continuous-adaptive-{T:g}s.json").read_text())
    assert cached["row"]["rms_err_deg"] == base["rms_err_deg"]
    assert cached["settings"]["sets"] == baseline_sets("Adaptive", T)[1]
    assert len(base["diag_R_stop"]) == 10 and math.isclose(sum(base["diag_R_stop"]), base["final_trace_R"], rel_tol=1e-9)
    diff = {(r["mode"], r["interval_ms"]): r for r in res["comparison"]}
    assert diff[("continuous (baseline)", 0)]["rms_err_deg"] == base["rms_err_deg"]
    fine, coarse = diff[("B", 1)], diff[("B", 100)]
    # a quarter of the interval, through the same FMUs and the same row/difference code
    tiny_dir = out / "tiny"
    s = run_many([("ch6-6link-100hz-zero", ["update_mode=B", "base_step=0.00025", "update_interval=0.00025",
                                            f"duration={T!r}"], tiny_dir, False)], jobs=1)[0]
    tiny = difference_rows([_row({"controller": "Adaptive", "mode": "B", "interval_ms": 0.25}, s, tiny_dir)],
                           {"Adaptive": base})[1]
    assert abs(tiny["d_rms_err_deg"]) < 0.01 * base["rms_err_deg"], tiny
    assert abs(tiny["d_final_trace_R"]) < 0.15 * base["final_trace_R"], tiny
    assert abs(tiny["d_final_trace_R"]) < 0.4 * abs(fine["d_final_trace_R"]), (tiny, fine)
    assert abs(fine["d_rms_err_deg"]) < 0.02 * base["rms_err_deg"], fine
    assert abs(coarse["d_final_trace_R"]) > 5 * base["final_trace_R"], coarse
    # the difference is the row minus the baseline, as the tables say
    row = next(r for r in res["rows"] if r["interval_ms"] == 100)
    assert math.isclose(coarse["d_peak_err_deg"], row["peak_err_deg"] - base["peak_err_deg"])
    rows = list(csv.DictReader(open(out / "update_rate_vs_continuous.csv")))
    assert rows[0]["mode"] == "continuous (baseline)" and len(rows) == 3
    assert "**continuous (baseline)**" in (out / "update_rate_vs_continuous.md").read_text()


def test_baseline_reused_only_with_the_same_settings(short_study, monkeypatch):
    out, res = short_study
    import harness.reference.continuous as cont

    def no_run(*a, **k):
        raise AssertionError("the cached baseline should have been reused")
    monkeypatch.setattr(cont, "scenario_run", no_run)
    assert baseline_row(out, "Adaptive", T) == res["baselines"]["Adaptive"]
    with pytest.raises(AssertionError, match="reused"):
        baseline_row(out, "Adaptive", T, rtol=1e-7)  # other settings: computed again


def test_difference_rows_leave_missing_and_not_applicable_empty():
    base = {"Adaptive": {"status": "ok", "rms_err_deg": 2.0, "estimation_stop_time_s": None}}
    rows = [{"controller": "Adaptive", "mode": "A", "interval_ms": 10, "status": "ok", "rms_err_deg": 3.0,
             "estimation_stop_time_s": 1.5, "applicable": True},
            {"controller": "CTC", "mode": "A", "interval_ms": 10, "status": "not applicable", "applicable": False}]
    d = difference_rows(rows, base)
    assert d[1]["d_rms_err_deg"] == 1.0 and d[1]["d_estimation_stop_time_s"] is None
    assert d[2]["d_rms_err_deg"] is None


def test_ranges_contain_their_endpoint_runs(tmp_path):
    """Two thresholds large enough to stop within 0.5 s: each range's ends are runs of the study, the seed's
    value is marked against them, and every run carries diag R with its trace."""
    res = R.study_ranges(tmp_path, thresholds=(1000.0, 4000.0), starts=("undeflected",), placements=("link3",),
                         twists=("A",), sets=("zero",), t_max=0.5, jobs=1, continuous=False, progress=lambda *a: None)
    rows = res["rows"]
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)
    stops = [r["stop_time_s"] for r in rows]
    assert all(s is not None and 0 < s < 0.5 for s in stops), rows
    assert stops[0] >= stops[1]  # a larger threshold stops no later
    for r in rows:
        assert len(r["diag_R_at_stop"]) == 10
        assert math.isclose(sum(r["diag_R_at_stop"]), r["trace_R_at_stop"], rel_tol=1e-6)
    g = next(x for x in res["ranges"] if x["quantity"] == "stop_time_s")
    assert (g["min"], g["max"]) == (min(stops), max(stops)) and g["runs"] == 2
    assert g["at_min"].startswith("threshold 4000") and g["at_max"].startswith("threshold 1000")
    seed = 1.07  # the seed's zero-initial stop (L4792), compared, not reported as ours
    assert g["seed_mark"] == ("inside" if g["min"] <= seed <= g["max"] else "outside")
    assert (tmp_path / "ranges.csv").is_file() and "| zero | 100 Hz: estimation stop time" in (tmp_path / "RANGES.md").read_text()


@pytest.mark.parametrize("field,value", [("threshold", -1.0), ("threshold", "half"), ("twist", "C"),
                                         ("placement", "link5"), ("start", "sagged")])
def test_bad_reading_is_one_clear_error(field, value):
    r = {"threshold": 0.5, "start": "undeflected", "placement": "link3", "twist": "A", field: value}
    with pytest.raises(ValueError, match=f"reading field '{field}'"):
        R.validate_reading(r)


def test_bad_study_inputs_are_refused_before_running(tmp_path):
    with pytest.raises(ValueError, match="threshold"):
        R.study_ranges(tmp_path, thresholds=(0.0,), progress=lambda *a: None)
    with pytest.raises(ValueError, match="initial set"):
        R.study_ranges(tmp_path, sets=("under",), progress=lambda *a: None)
    with pytest.raises(ValueError, match="t_max"):
        R.study_ranges(tmp_path, t_max=-1, progress=lambda *a: None)
    with pytest.raises(ValueError, match="controller"):
        baseline_sets("PID", 1.0)
    assert not list(tmp_path.iterdir())  # nothing written


@pytest.mark.slow
def test_ranges_study_full(tmp_path):
    """The slow study itself: every reading, both sets; the scenario's reading is one of the runs."""
    res = R.study_ranges(tmp_path, jobs=2, progress=lambda *a: None)
    assert all(r["status"] == "ok" for r in res["rows"]), [r for r in res["rows"] if r["status"] != "ok"]
    for g in res["ranges"]:
        assert g["min"] <= g["max"]
