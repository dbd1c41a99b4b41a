"""Issue 9 parts 3 and 4: rollback through the master (every FMU's fmi2Get/SetFMUstate, with the master's
held values and link buffers) restores exactly, bitwise, after any number of steps, including the adaptive
controller's estimator and the plant's integrator; the same scenario twice gives bitwise identical
results.csv; a sweep with --jobs 2 equals the serial one."""
from __future__ import annotations

import ctypes

import pytest

pytest.importorskip("fmpy")

from harness.engine import Execution  # noqa: E402
from harness.runs.assembly import build_system  # noqa: E402
from harness.runs.scenarios import load_scenario  # noqa: E402
from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)


def _snapshot(ex):
    """Everything a restore has to bring back: FMU states, the master's held values and link buffers."""
    states = {n: s.get_state() for n, s in ex.simulators.items()}
    held = {n: (bytes(s.values), bytes(s.input_values), s.time) for n, s in ex.simulators.items()}
    links = [list(l.buffer) for l in ex.algorithm.links]
    return states, held, links, ex.step_count


def _restore(ex, snap):
    states, held, links, k = snap
    for n, s in ex.simulators.items():
        s.set_state(states[n])
        v, u, t = held[n]
        ctypes.memmove(s.values, v, len(v))
        ctypes.memmove(s.input_values, u, len(u))
        s.time = t
    for l, b in zip(ex.algorithm.links, links):
        l.buffer.clear()
        l.buffer.extend(b)
    ex.step_count = k


def _trace(ex, n):
    out = []
    for _ in range(n):
        ex.step(1)
        out.append(b"".join(bytes(s.values) for s in ex.simulators.values()))
    return out


@pytest.mark.parametrize("scenario,sets,save_after,replay", [
    ("twolink-rigid-ctc", ["update_mode=C", "update_interval=0.003"], [0, 1, 7, 250], 40),
    ("ch6-6link-adaptive-zero", [], [0, 3, 60], 25),  # RLS estimator, parameter hold, flexible plant
    ("t3776-case2", [], [5, 120], 30),
])
def test_rollback_is_bitwise_after_any_number_of_steps(scenario_fmus, scenario, sets, save_after, replay):
    p = build_system(load_scenario(scenario, ["interface=cs"] + sets), scenario_fmus)  # the co-simulation path
    assert all(i.info.can_get_set_state for i in p.system.instances.values())
    with Execution(p.system) as ex:
        ex.setup(stop_time=p.scenario.duration)
        ex.initialize()
        for k in save_after:
            ex.step(k - ex.step_count)
            snap = _snapshot(ex)
            reference = _trace(ex, replay)
            for _ in range(2):  # the same state restored twice
                _restore(ex, snap)
                assert _trace(ex, replay) == reference, (scenario, k)
            for n, s in ex.simulators.items():
                s.free_state(snap[0][n])
        assert ex.error is None


def test_same_scenario_twice_is_bitwise_identical(scenario_fmus, tmp_path):
    from harness.runs.run import run_scenario

    for name, sets in (("twolink-rigid-ctc", ["duration=1", "interface=cs"]),
                       ("ch6-6link-adaptive-zero", ["duration=0.02", "interface=cs"])):
        a = run_scenario(name, tmp_path / name / "a", quiet=True, build_dir=scenario_fmus, sets=sets, plots=False)
        b = run_scenario(name, tmp_path / name / "b", quiet=True, build_dir=scenario_fmus, sets=sets, plots=False)
        assert a["status"] == b["status"] == "ok"
        assert (tmp_path / name / "a" / "results.csv").read_bytes() == (tmp_path / name / "b" / "results.csv").read_bytes()
        assert (tmp_path / name / "a" / "system.ssp").read_bytes() != b"" 


def test_sweep_with_two_jobs_equals_the_serial_sweep(scenario_fmus, tmp_path):
    import csv

    from harness.runs.sweep import sweep

    values = ["0.001", "0.002", "0.005"]
    for jobs in (1, 2):
        sweep("twolink-rigid-ctc", "update_interval", values, jobs, tmp_path / f"j{jobs}", build_dir=scenario_fmus,
              sets=["duration=0.3", "interface=cs"])

    def table(d):
        rows = list(csv.DictReader((d / "sweep.csv").open()))
        return [{k: v for k, v in r.items() if k not in ("wall_s", "rtf")} for r in rows]

    assert table(tmp_path / "j1") == table(tmp_path / "j2")
    p1 = sorted((tmp_path / "j1" / "points").glob("*/results.csv"))
    p2 = sorted((tmp_path / "j2" / "points").glob("*/results.csv"))
    assert len(p1) == len(values) and [p.parent.name for p in p1] == [p.parent.name for p in p2]
    for a, b in zip(p1, p2):
        assert a.read_bytes() == b.read_bytes(), a
