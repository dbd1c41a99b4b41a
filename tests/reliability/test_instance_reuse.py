"""Instance reuse (harness/engine/pool.py): a run on FMU instances kept from earlier runs (fmi2Reset instead of
free + instantiate) gives the same results.csv bytes as a run on fresh instances, whatever ran on them
before; failed and interrupted instances are never kept; a reset that fails falls back to a fresh instance;
and runs on kept instances leave no memory behind (issue 9 part 5: the soak is flat)."""
from __future__ import annotations

import gc
import sys

import pytest

pytest.importorskip("fmpy")

from harness.engine.faults import FaultAt  # noqa: E402
from harness.engine import simulate  # noqa: E402
from harness.engine.pool import InstancePool, reuse_enabled  # noqa: E402
from harness.runs.assembly import build_system  # noqa: E402
from harness.runs.run import run_one, run_scenario
from harness.runs.scenarios import load_scenario  # noqa: E402
from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)
from tests.reliability.common import rss_kib  # noqa: E402


def _run(build_dir, out, scenario, sets, pool=None, want="ok"):
    s = run_one(build_system(load_scenario(scenario, ["interface=cs"] + list(sets)), build_dir), out, plots=False, write_ssp=False,
                pool=pool)
    assert want is None or s["status"] == want, s["message"]
    return (out / "results.csv").read_bytes()


@pytest.mark.parametrize("scenario,sets,other,other_status", [
    # the other run changes what an instance could carry over: gains, update mode, delays, estimates
    ("twolink-rigid-ctc", ["duration=0.3", "update_mode=C", "update_interval=0.003"],
     ["duration=0.2", "update_mode=B", "update_interval=0.01", "plant.payload_mass=2.0"], "ok"),
    # (the 20 ms hold without the hand-off of the motor damping, which needs a fresh command at every exchange)
    ("ch6-6link-adaptive-zero", ["duration=0.3"], ["duration=0.5", "update_mode=B", "update_interval=0.02",
                                                   "controller.derivative_to_plant=0"], "ok"),
    ("t3776-case1", ["duration=0.2"], ["duration=0.1", "update_mode=B", "update_interval=0.002"], "ok"),
    # in between, a run whose plant fails (singular mass matrix at 8.4 ms): the plant is freed, the
    # controller, motors and trajectory are kept with what that run left in them
    # (at the 20 us exchange without the derivative hand-off, whose held derivative diverges in mode C)
    ("twolink-flexible-ced", ["duration=0.2", "base_step=2e-5", "controller.derivative_to_plant=0"],
     ["duration=0.3", "base_step=2e-5", "controller.derivative_to_plant=0", "update_mode=C",
      "update_interval=0.001"], "diverged"),
])
def test_a_reused_instance_gives_the_bytes_of_a_fresh_one(scenario_fmus, tmp_path, scenario, sets, other,
                                                         other_status):
    fresh = _run(scenario_fmus, tmp_path / "fresh", scenario, sets)
    with InstancePool() as pool:
        first = _run(scenario_fmus, tmp_path / "a", scenario, sets, pool)  # fresh instances, then kept
        n = len(pool)
        _run(scenario_fmus, tmp_path / "b", scenario, other, pool, want=other_status)  # on the kept ones
        kept = len(pool)
        again = _run(scenario_fmus, tmp_path / "c", scenario, sets, pool)
        assert n == 4 and kept == (4 if other_status == "ok" else 3)
        assert pool.taken == n + kept and len(pool) == n and pool.freed == 0
    assert first == fresh and again == fresh
    assert pool.freed == n and len(pool) == 0  # closing the pool frees what waits


def test_run_scenario_reuses_the_process_pool_and_the_variable_turns_it_off(scenario_fmus, tmp_path,
                                                                           monkeypatch):
    from harness.engine import pool as pool_module

    own = InstancePool()
    monkeypatch.setattr(pool_module, "_SHARED", own)
    kw = dict(build_dir=scenario_fmus, sets=["duration=0.1", "interface=cs"], plots=False, write_ssp=False, quiet=True)
    run_scenario("twolink-rigid-ctc", tmp_path / "1", **kw)
    run_scenario("twolink-rigid-ctc", tmp_path / "2", **kw)
    assert own.given == 8 and own.taken == 4 and len(own) == 4
    monkeypatch.setenv("FLEXARM_REUSE_INSTANCES", "0")
    assert not reuse_enabled()
    run_scenario("twolink-rigid-ctc", tmp_path / "3", **kw)
    assert own.given == 8 and own.taken == 4  # not used
    assert (tmp_path / "1" / "results.csv").read_bytes() == (tmp_path / "3" / "results.csv").read_bytes()
    own.close()


def test_a_failed_instance_is_freed_and_the_others_are_kept(scenario_fmus, tmp_path):
    p = build_system(load_scenario("twolink-rigid-ctc", ["duration=0.2", "interface=cs"]), scenario_fmus)
    fresh = _run(scenario_fmus, tmp_path / "fresh", "twolink-rigid-ctc", ["duration=0.2"])
    with InstancePool() as pool:
        r = simulate(p.system, 0.2, manipulators=[FaultAt(0.105, "plant", "discard")], pool=pool)
        assert r.status == "error" and "fmi2Discard" in r.message
        kept = sorted(k[0][2] for k in pool._idle)
        assert kept == ["controller", "motors", "trajectory"]  # not the plant, whose doStep failed
        assert _run(scenario_fmus, tmp_path / "after", "twolink-rigid-ctc", ["duration=0.2"], pool) == fresh
        assert pool.taken == 3
        # an exception in the master's loop (here raised from the plant's doStep entry point) does not say
        # which instance is at fault: none is kept
        r = simulate(p.system, 0.2, manipulators=[FaultAt(0.105, "plant", "raise")], pool=pool)
        assert r.status == "error" and "InjectedFault" in r.message and len(pool) == 0


def test_an_interrupted_run_frees_every_instance(scenario_fmus):
    p = build_system(load_scenario("twolink-rigid-ctc", ["duration=0.2", "interface=cs"]), scenario_fmus)
    with InstancePool() as pool:
        assert simulate(p.system, 0.2, pool=pool).status == "ok" and len(pool) == 4
        fault = FaultAt(0.105, "plant", "interrupt")
        r = simulate(p.system, 0.2, manipulators=[fault], pool=pool)
        assert r.status == "interrupted" and pool.taken == 4
        assert len(pool) == 0 and all(s.state == "freed" for s in fault.execution.simulators.values())


def test_a_reset_that_fails_falls_back_to_a_fresh_instance(scenario_fmus, tmp_path):
    fresh = _run(scenario_fmus, tmp_path / "fresh", "twolink-rigid-ctc", ["duration=0.2"])
    with InstancePool() as pool:
        _run(scenario_fmus, tmp_path / "a", "twolink-rigid-ctc", ["duration=0.2"], pool)
        for inst in pool._idle.values():
            if inst.fmu.instanceName == "plant":
                inst.fmu.reset = lambda: 3  # fmi2Error
        assert _run(scenario_fmus, tmp_path / "b", "twolink-rigid-ctc", ["duration=0.2"], pool) == fresh
        assert pool.freed == 1 and pool.taken == 4 and len(pool) == 4


def _nan_torque_after(t0):
    from harness.engine import TransferHook

    return TransferHook(lambda c, k, t, v: float("nan") if t >= t0 else v, ["plant.torque[1]"])


def test_messages_of_a_reused_instance_reach_the_run_using_it(scenario_fmus):
    """The FMU keeps the logger callbacks it was instantiated with; a reused one must log into the new
    execution's log (here: the plant refusing a non-finite torque on its second run), also after other FMUs
    were instantiated in between (FMPy's printf proxy keeps one target per process: the logger of the last
    callbacks it saw)."""
    p = build_system(load_scenario("twolink-rigid-ctc", ["duration=0.2", "interface=cs"]), scenario_fmus)
    other = build_system(load_scenario("ch6-6link-adaptive-zero", ["duration=0.01", "interface=cs"]), scenario_fmus)
    with InstancePool() as pool:
        first = simulate(p.system, 0.2, pool=pool)
        assert first.ok and simulate(other.system, 0.01, pool=pool).ok
        second = simulate(p.system, 0.2, manipulators=[_nan_torque_after(0.1)], pool=pool)
        assert pool.taken == 4 and second.status == "error"
        assert any("torque[1]" in m for m in second.fmu_log.get("plant", [])), second.fmu_log
        assert "FMU log:" in second.message
        assert not any("torque[1]" in m for m in first.fmu_log.get("plant", []))


def test_two_executions_alive_at_once_keep_their_own_messages(scenario_fmus):
    """Without a pool as well: instances of an execution set up before another keep logging to their own."""
    from harness.engine import Execution

    p = build_system(load_scenario("twolink-rigid-ctc", ["duration=0.2", "interface=cs"]), scenario_fmus)
    a, b = Execution(p.system), Execution(p.system)
    a.add_manipulator(_nan_torque_after(0.05))
    with a, b:
        for ex in (a, b):  # b's callbacks are the last the proxy saw
            ex.setup(stop_time=0.2)
            ex.initialize()
        b.step(10)
        with pytest.raises(Exception):
            a.run()
    assert any("torque[1]" in m for m in a.fmu_log.get("plant", [])), a.fmu_log
    assert not any("torque[1]" in m for m in b.fmu_log.get("plant", [])), b.fmu_log


def test_pool_bounds_and_arguments():
    class Fake:
        def __init__(self):
            self.freed = False

        def freeInstance(self):
            self.freed = True

    class Channel:
        sink = "log"

    from harness.engine.pool import PooledInstance

    pool = InstancePool(max_idle=2)
    items = [PooledInstance(Fake(), Channel()) for _ in range(3)]
    for i, it in enumerate(items):
        pool.give(("k", i % 2), it)
    assert len(pool) == 2 and items[0].fmu.freed and items[0].channel.sink is None  # oldest evicted
    assert pool.take(("k", 0)) is items[2] and pool.take(("k", 0)) is None
    pool.close()
    assert items[1].fmu.freed and len(pool) == 0
    with pytest.raises(ValueError, match="max_idle"):
        InstancePool(max_idle=-1)


BOUND_BLOCKS_PER_RUN = 10
"""Python memory blocks a run on kept instances may leave behind. Fresh instances leave 174 per run of the
6-link study (the wrapper's per-instantiation leftovers, docs/reliability.md); measured with reuse: 0-1."""


def test_runs_on_kept_instances_leave_no_memory_behind(scenario_fmus, tmp_path):
    """The CI form of the soak: 180 runs of the 6-link study on kept instances, Python blocks and RSS level
    after a 60-run warm-up (the 10-minute soak of benchmarks/soak.py levels off after ~50 runs)."""
    p = build_system(load_scenario("ch6-6link-adaptive-zero", ["duration=0.02", "interface=cs"]), scenario_fmus)
    samples = []
    with InstancePool() as pool:
        for i in range(180):
            r = simulate(p.system, 0.02, record=[], pool=pool)
            assert r.ok, r.message
            if i in (59, 179):
                gc.collect()
                samples.append((sys.getallocatedblocks(), rss_kib()))
        assert pool.taken == 4 * 179
    (b0, r0), (b1, r1) = samples
    assert (b1 - b0) / 120 <= BOUND_BLOCKS_PER_RUN, samples
    assert r1 - r0 <= 1024, samples  # one allocator step at most
