"""The fixed-step master (harness/engine/execution.py) against hand computations on exact test FMUs.

The test FMUs (tests/harness/fmu_sources) do one multiply-add per step with dyadic coefficients, so
every expected value below is computed by redoing that arithmetic and compared with ==.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.engine import (Execution, Manipulator, Overrides, Recorder, SetAt, SimulationError, TimeSeries, TransferHook, simulate)

from harness.runs.update_modes import apply_update_mode
from harness.engine.system import ConfigError, System

H = 1e-3


def first_order(sys: System, name: str, fmus, *, a=0.5, b=1.0, x0=0.0, u=None, m=1):
    starts = {} if u is None else {"u": u}
    return sys.add(name, fmus["first_order"], parameters={"a": a, "b": b, "x0": x0}, start_values=starts,
                   step_multiplier=m)


# ------------------------------------------------------------------------------------------------
# time
# ------------------------------------------------------------------------------------------------
def test_1000_steps_of_1ms_end_exactly_at_1(fmus):
    s = System("time", base_step=H)
    first_order(s, "ramp", fmus, a=1.0, b=1.0, u=1.0)
    r = simulate(s, 1.0)
    assert r.ok, r.message
    assert r.steps == 1000
    assert r.t_end == 1.0
    expected = np.array([k * 1e-3 for k in range(1001)])
    assert r.series.times[-1] == 1.0
    assert np.array_equal(r.series.times, expected)  # exact, element by element
    # what the FMU was told: its last doStep started at 999*h, with step size h
    assert r.series["ramp.t_start"][-1] == 999 * 1e-3
    assert r.series["ramp.h_last"][-1] == 1e-3
    assert r.series["ramp.steps"][-1] == 1000.0
    assert r.series["ramp.y"][-1] == 1000.0
    # the accumulating alternative this guards against would not end at 1.0
    t = 0.0
    for _ in range(1000):
        t += 1e-3
    assert t != 1.0


def test_recording_interval_is_a_multiple_of_the_base_step(fmus):
    s = System("rec", base_step=H)
    first_order(s, "ramp", fmus, a=1.0, b=1.0, u=1.0)
    r = simulate(s, 0.1, record=["ramp.y"], record_interval=0.01)
    assert np.array_equal(r.series.times, np.array([k * 1e-3 for k in range(0, 101, 10)]))
    assert np.array_equal(r.series["ramp.y"], np.arange(0, 101, 10, dtype=float))
    with pytest.raises(ConfigError, match="recording interval"):
        simulate(s, 0.1, record=["ramp.y"], record_interval=0.0015)
    with pytest.raises(ConfigError, match="ramp.nope"):
        simulate(s, 0.1, record=["ramp.nope"])


# ------------------------------------------------------------------------------------------------
# orderings
# ------------------------------------------------------------------------------------------------
A1, B1, A2, B2 = 0.5, 1.0, 0.5, -0.5


def loop_system(fmus, algorithm, order=None) -> System:
    s = System("loop", base_step=H, algorithm=algorithm, order=order)
    first_order(s, "a", fmus, a=A1, b=B1, x0=1.0)
    first_order(s, "b", fmus, a=A2, b=B2, x0=0.0)
    s.connect("a.y", "b.u")
    s.connect("b.y", "a.u")
    return s


def hand_loop(n, scheme):
    xa, xb = [1.0], [0.0]
    for _ in range(n):
        a, b = xa[-1], xb[-1]
        if scheme == "jacobi":  # both from the values at t_k
            xa.append(A1 * a + B1 * b)
            xb.append(A2 * b + B2 * a)
        elif scheme == "gs-ab":  # a first; b sees a's new output
            xa.append(A1 * a + B1 * b)
            xb.append(A2 * b + B2 * xa[-1])
        else:  # "gs-ba"
            xb.append(A2 * b + B2 * a)
            xa.append(A1 * a + B1 * xb[-1])
    return np.array(xa), np.array(xb)


def test_gauss_seidel_and_jacobi_differ_as_documented(fmus):
    n = 40
    gs = simulate(loop_system(fmus, "gauss-seidel"), n * H, record=["a.y", "b.y"])
    jac = simulate(loop_system(fmus, "jacobi"), n * H, record=["a.y", "b.y"])
    ba = simulate(loop_system(fmus, "gauss-seidel", order=["b", "a"]), n * H, record=["a.y", "b.y"])
    # by hand, first steps: GS (a first) a: 1, .5, 0, -.125  b: 0, -.25, -.125, 0
    assert list(gs.series["a.y"][:4]) == [1.0, 0.5, 0.0, -0.125]
    assert list(gs.series["b.y"][:4]) == [0.0, -0.25, -0.125, 0.0]
    # Jacobi a: 1, .5, -.25, -.625  b: 0, -.5, -.5, -.125
    assert list(jac.series["a.y"][:4]) == [1.0, 0.5, -0.25, -0.625]
    assert list(jac.series["b.y"][:4]) == [0.0, -0.5, -0.5, -0.125]
    for result, scheme in ((gs, "gs-ab"), (jac, "jacobi"), (ba, "gs-ba")):
        xa, xb = hand_loop(n, scheme)
        assert np.array_equal(result.series["a.y"], xa), scheme
        assert np.array_equal(result.series["b.y"], xb), scheme
    assert not np.array_equal(gs.series["b.y"], jac.series["b.y"])


def test_default_gauss_seidel_order_is_topological_then_add_order(fmus):
    s = System("order", base_step=H)
    first_order(s, "plant", fmus)
    first_order(s, "ctrl", fmus)
    first_order(s, "traj", fmus)
    s.connect("traj.y", "ctrl.u")
    s.connect("ctrl.y", "plant.u")
    assert s.gauss_seidel_order() == ["traj", "ctrl", "plant"]  # sources first
    s2 = loop_system(fmus, "gauss-seidel")
    assert s2.gauss_seidel_order() == ["a", "b"]  # a loop: the one added first
    s2.set_delay(s2.connections[0], 1)  # a.y -> b.u delayed: only b -> a orders
    assert s2.gauss_seidel_order() == ["b", "a"]
    s2.order = ["a", "b"]
    assert s2.gauss_seidel_order() == ["a", "b"]  # explicit order wins


def test_feedthrough_chain_settles_at_initialization(fmus):
    s = System("chain", base_step=H)
    first_order(s, "src", fmus, a=1.0, b=0.0, x0=3.0)
    s.add("g", fmus["gain"], parameters={"k": 2.0})
    first_order(s, "dst", fmus, a=0.0, b=1.0)
    s.connect("src.y", "g.u")
    s.connect("g.y", "dst.u")
    r = simulate(s, 3 * H, record=["g.y", "dst.y", "dst.u"])
    assert r.series["g.y"][0] == 6.0  # read after g's input was set at t_0
    assert r.series["dst.u"][0] == 6.0
    assert list(r.series["dst.y"]) == [0.0, 6.0, 6.0, 6.0]


# ------------------------------------------------------------------------------------------------
# multi-rate
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_multiplier_10_holds_output_for_10_base_steps(fmus, algorithm):
    s = System("rates", base_step=H, algorithm=algorithm)
    first_order(s, "ramp", fmus, a=1.0, b=1.0, u=1.0)  # ramp.y at t_k = k
    first_order(s, "slow", fmus, a=0.0, b=1.0, m=10)  # samples its input, every 10 base steps
    s.connect("ramp.y", "slow.u")
    r = simulate(s, 30 * H, record=["slow.y", "slow.steps", "slow.t_start", "slow.h_last", "ramp.y"])
    assert np.array_equal(r.series["ramp.y"], np.arange(31, dtype=float))
    # by hand: slow steps at k = 0, 10, 20 and holds its output over the next 10 base steps.
    # Gauss-Seidel steps ramp first (source), so slow sees ramp's value at t_(k+1) = k+1;
    # Jacobi gives it ramp's value at t_k = k.
    seen = {"gauss-seidel": lambda k: k + 1.0, "jacobi": lambda k: float(k)}[algorithm]
    expected = [0.0] + [seen(10 * ((j - 1) // 10)) for j in range(1, 31)]
    assert list(r.series["slow.y"]) == expected
    assert list(r.series["slow.steps"]) == [float(-(-j // 10)) for j in range(31)]
    assert r.series["slow.h_last"][-1] == 10 * 1e-3
    assert list(r.series["slow.t_start"][11:21]) == [10 * 1e-3] * 10
    for j0 in (1, 11, 21):  # constant over each hold
        assert len(set(r.series["slow.y"][j0:j0 + 10])) == 1


# ------------------------------------------------------------------------------------------------
# update modes
# ------------------------------------------------------------------------------------------------
M = 5
T = M * H
GAIN, KP = -0.5, 0.25


def open_loop(fmus, mode):
    s = System("open", base_step=H)
    first_order(s, "ramp", fmus, a=1.0, b=1.0, u=1.0)
    first_order(s, "plant", fmus, a=1.0, b=KP, x0=0.0)
    first_order(s, "ctrl", fmus, a=0.0, b=GAIN)  # y = GAIN * u, sampled and held
    s.connect("ramp.y", "ctrl.u")
    s.connect("ctrl.y", "plant.u")
    apply_update_mode(s, "ctrl", mode, T)
    return s


def test_apply_update_mode_configures_multiplier_delay_and_order(fmus):
    b, c = open_loop(fmus, "B"), open_loop(fmus, "C")
    assert b.instances["ctrl"].step_multiplier == M == c.instances["ctrl"].step_multiplier
    assert [x.delay for x in b.connections_from("ctrl")] == [0]
    assert [x.delay for x in c.connections_from("ctrl")] == [1]
    assert [x.delay for x in c.connections_to("ctrl")] == [0]
    assert b.gauss_seidel_order() == ["ramp", "ctrl", "plant"]
    assert c.update_modes == {"ctrl": {"mode": "C", "update_interval": T}}
    with pytest.raises(ConfigError, match="model_update_interval"):
        open_loop(fmus, "A")  # FirstOrder declares no such parameter
    with pytest.raises(ConfigError, match="whole number of base steps"):
        apply_update_mode(open_loop(fmus, "B"), "ctrl", "B", 2.5e-3 + 1e-4)


def test_mode_c_is_mode_b_delayed_by_one_interval(fmus):
    n = 30
    rb = simulate(open_loop(fmus, "B"), n * H, record=["plant.u", "plant.y", "ctrl.y"])
    rc = simulate(open_loop(fmus, "C"), n * H, record=["plant.u", "plant.y", "ctrl.y"])
    # by hand: ctrl steps at k = 0, 5, ... after ramp (ramp.y = k+1 then), so its command is
    # GAIN*(k+1). B applies it over [t_k, t_(k+5)); C over [t_(k+5), t_(k+10)), 0 before.
    cmd = lambda k: GAIN * (M * (k // M) + 1)  # noqa: E731 - command computed at the last sample <= k
    ub = [cmd(k) for k in range(n)]
    uc = [0.0] * M + ub[:-M]
    xb, xc = [0.0], [0.0]
    for k in range(n):
        xb.append(xb[-1] + KP * ub[k])
        xc.append(xc[-1] + KP * uc[k])
    # plant.u recorded at t_j is the input it held over the step ending at t_j
    assert list(rb.series["plant.u"][1:]) == ub
    assert list(rc.series["plant.u"][1:]) == uc
    assert list(rb.series["plant.y"]) == xb
    assert list(rc.series["plant.y"]) == xc
    assert np.array_equal(rc.series["plant.u"][1 + M:], rb.series["plant.u"][1:-M])  # C = B shifted by T
    assert np.array_equal(rb.series["ctrl.y"], rc.series["ctrl.y"])  # same commands, later applied


def closed_loop(fmus, mode, controller="first_order"):
    s = System("closed", base_step=H)
    first_order(s, "plant", fmus, a=1.0, b=KP, x0=1.0)
    if controller == "first_order":
        first_order(s, "ctrl", fmus, a=0.0, b=GAIN)
    else:
        s.add("ctrl", fmus["hold_controller"], parameters={"gain": 0.5, "kz": 0.25})
    s.connect("plant.y", "ctrl.u")
    s.connect("ctrl.y", "plant.u")
    apply_update_mode(s, "ctrl", mode, T)
    return s


def test_closed_loop_modes_b_and_c_against_hand_computation(fmus):
    n = 40
    out = {m: simulate(closed_loop(fmus, m), n * H, record=["plant.y"]).series["plant.y"] for m in "BC"}
    for mode in "BC":
        x, held, pending = [1.0], 0.0, 0.0
        for k in range(n):
            if k % M == 0:  # ctrl stepped first (apply_update_mode put it before the plant)
                new = GAIN * x[-1]
                if mode == "B":
                    held = new
                else:
                    held, pending = pending, new
            x.append(x[-1] + KP * held)
        assert list(out[mode]) == x, mode
    assert not np.array_equal(out["B"], out["C"])


def test_mode_a_parameter_hold(fmus):
    s = closed_loop(fmus, "A", controller="hold")
    assert s.instances["ctrl"].step_multiplier == 1
    assert s.instances["ctrl"].parameters["model_update_interval"] == T
    n = 23
    r = simulate(s, n * H, record=["plant.y", "ctrl.z"])
    x, z = [1.0], 0.0
    for k in range(n):  # the controller steps every h on fresh u; z refreshed every M of its steps
        u = x[-1]
        if k % M == 0:
            z = u
        y = -0.5 * u - 0.25 * z
        x.append(x[-1] + KP * y)
    assert list(r.series["plant.y"]) == x


def test_controller_initial_command_uses_the_plants_initial_state(fmus):
    """The plant leaves initialization mode first (its outputs are not "calculated"), so the controller's
    initial command, which mode C applies over the first interval, comes from the plant's x0 (2.0), not
    from the controller's input start value (0.0)."""
    s = System("init", base_step=H)
    s.add("ctrl", fmus["hold_controller"], parameters={"gain": 0.5, "kz": 0.25})  # added first on purpose
    first_order(s, "plant", fmus, a=1.0, b=KP, x0=2.0)
    s.connect("plant.y", "ctrl.u")
    s.connect("ctrl.y", "plant.u")
    assert s.initialization_order() == ["plant", "ctrl"]
    apply_update_mode(s, "ctrl", "C", T)
    n = 3 * M
    r = simulate(s, n * H, record=["plant.y", "plant.u", "ctrl.y"])
    assert r.series["ctrl.y"][0] == -0.75 * 2.0
    x, held, pending = [2.0], -0.75 * 2.0, None
    for k in range(n):  # the controller (every = 1 of its steps) outputs -0.75 u
        if k % M == 0:
            new = -0.75 * x[-1]
            if pending is not None:
                held = pending
            pending = new
        x.append(x[-1] + KP * held)
    assert list(r.series["plant.y"]) == x
    # the first command also serves the first interval (the reference's convention for mode C)
    assert list(r.series["plant.u"][1:2 * M + 1]) == [-1.5] * (2 * M)


# ------------------------------------------------------------------------------------------------
# failures
# ------------------------------------------------------------------------------------------------
def faulty_system(fmus, t_fail=0.0105):
    s = System("faulty", base_step=H)
    first_order(s, "src", fmus, a=1.0, b=1.0, u=1.0)
    s.add("bad", fmus["faulty"], parameters={"t_fail": t_fail})
    s.connect("src.y", "bad.u")
    return s


def test_fmu_failure_stops_the_run_and_keeps_the_data(fmus, tmp_path):
    csv = tmp_path / "results.csv"
    r = simulate(faulty_system(fmus), 0.1, csv=csv)
    assert r.status == "error"
    assert "'bad'" in r.message and "fmi2DoStep" in r.message and "t=0.011" in r.message
    assert "injected failure" in r.message  # the FMU's own log, passed on
    assert r.steps == 11  # the step from t_11 = 0.011 >= t_fail failed
    assert np.array_equal(r.series.times, np.array([k * 1e-3 for k in range(12)]))
    assert list(r.series["src.y"]) == [float(k) for k in range(12)]
    back = TimeSeries.from_csv(csv)
    assert back.names == r.series.names
    assert np.array_equal(back.times, r.series.times) and np.array_equal(back.data, r.series.data)
    err = r.error
    assert isinstance(err, SimulationError)
    assert (err.instance, err.time, err.step, err.status) == ("bad", 11 * 1e-3, 11, "fmi2Discard")
    assert err.call.startswith("fmi2DoStep")
    # the FMUs were terminated and freed: the same FMUs run again in this process
    again = simulate(faulty_system(fmus, t_fail=1.0), 0.02)
    assert again.ok, again.message


def test_raise_on_error_carries_the_partial_result(fmus):
    with pytest.raises(SimulationError, match=r"'bad'.*fmi2DoStep.*t=0\.003") as info:
        simulate(faulty_system(fmus, t_fail=0.0025), 0.01, raise_on_error=True)
    assert len(info.value.result.series) == 4


def test_initialization_failure_names_instance_and_call(fmus):
    s = System("badinit", base_step=H)
    s.add("ctrl", fmus["hold_controller"], parameters={"model_update_interval": -1.0})
    r = simulate(s, 0.01)
    assert r.status == "error"
    assert "'ctrl'" in r.message and "fmi2ExitInitializationMode" in r.message
    assert "model_update_interval" in r.message
    assert r.steps == 0


# ------------------------------------------------------------------------------------------------
# manipulators, life cycle
# ------------------------------------------------------------------------------------------------
def test_manipulators_override_and_alter_values_in_transit(fmus):
    s = System("manip", base_step=H)
    first_order(s, "ramp", fmus, a=1.0, b=1.0, u=1.0)
    first_order(s, "copy", fmus, a=0.0, b=1.0)
    first_order(s, "other", fmus, a=0.0, b=1.0)
    s.connect("ramp.y", "copy.u")
    s.connect("ramp.y", "other.u")
    drop = TransferHook(lambda c, k, t, v: 0.0 if t >= 5 * 1e-3 else v, connections=["ramp.y -> copy.u"])
    r = simulate(s, 10 * H, record=["copy.y", "other.y", "ramp.y"],
                 manipulators=[Overrides({"ramp.b": 2.0}), drop])
    assert list(r.series["ramp.y"]) == [2.0 * k for k in range(11)]
    assert list(r.series["other.y"]) == [0.0] + [2.0 * k for k in range(1, 11)]
    assert list(r.series["copy.y"]) == [0.0] + [2.0 * k for k in range(1, 6)] + [0.0] * 5


def test_set_at_changes_a_tunable_parameter_at_a_step(fmus):
    s = System("setat", base_step=H)
    first_order(s, "ramp", fmus, a=1.0, b=1.0, u=1.0)
    r = simulate(s, 10 * H, record=["ramp.y"], manipulators=[SetAt(5 * H, "ramp.b", 2.0)])
    assert list(r.series["ramp.y"]) == [0.0, 1, 2, 3, 4, 5, 7, 9, 11, 13, 15]


def test_a_failing_manipulator_stops_the_run_and_keeps_the_data(fmus):
    class Boom(Manipulator):
        def step_starting(self, execution, step, time):
            if step == 4:
                raise ValueError("boom")

    s = System("boom", base_step=H)
    first_order(s, "ramp", fmus, a=1.0, b=1.0, u=1.0)
    r = simulate(s, 10 * H, manipulators=[Boom()])
    assert r.status == "error" and "boom" in r.message and "t=0.004" in r.message
    assert len(r.series) == 5


def test_life_cycle_is_enforced_and_terminate_is_idempotent(fmus):
    ex = Execution(base_step=H)
    ex.add_simulator("a", fmus["first_order"])
    rec = ex.add_observer(Recorder(["a.y"]))
    with ex:
        with pytest.raises(RuntimeError, match="building"):
            ex.step()
        ex.setup(n_steps=5)
        with pytest.raises(RuntimeError, match="setup"):
            ex.add_simulator("b", fmus["first_order"])
        ex.initialize()
        ex.step(3)
        assert ex.time == 3 * 1e-3
        ex.simulate_until(5 * 1e-3)
        assert ex.step_count == 5
    assert ex.phase == "terminated"
    assert ex.terminate() == []
    assert len(rec.series) == 6


def test_fmu_state_save_and_restore_through_the_simulator(fmus):
    ex = Execution(base_step=H)
    ex.add_simulator("a", fmus["first_order"], parameters={"a": 1.0}, start_values={"u": 1.0})
    with ex:
        ex.setup(n_steps=10)
        ex.initialize()
        ex.step(3)
        sim = ex.simulators["a"]
        state = sim.get_state()
        ex.step(2)
        assert sim.get_real(["y"]) == [5.0]
        sim.set_state(state)
        assert sim.get_real(["y", "steps"]) == [3.0, 3.0]
        sim.free_state(state)


def test_validation_runs_before_any_fmu_is_loaded(fmus):
    s = loop_system(fmus, "gauss-seidel")
    s.connect("a.y", "b.nope")
    with pytest.raises(ConfigError, match=r"b\.nope"):
        simulate(s, 0.01)


def test_master_overhead_benchmark_runs(fmus):
    from harness.studies.bench_master import master_overhead

    res = master_overhead(fmus["first_order"], n_steps=200, n_fmus=2, repeat=1)
    assert res["hand_us_per_step"] > 0 and res["master_us_per_step"] > 0
    assert math.isfinite(res["overhead_us_per_step"])
