"""What the flexarm slaves share at run time (carried inside every catalog FMU as ``fmus/runtime.py``).

The slaves in ``fmus/slaves/`` declare variables and call one function per step; this module supplies the
pieces between the FMI declarations and plant/ or controllers/, none of which is physics (that is
plant.parameters: the description from the parameter values, plant.coupling: the arm and motor steps, and
controllers.constructors: each controller from its parameter values):

* :func:`robot_of`, :func:`declare_payload`, :func:`require_psd`, :func:`code`: the glue the FMI 3.0 Model
  Exchange twins share (fmus/glue.py, re-exported here); each kind's parameters: fmus/kinds.py;
* :class:`ControllerSlave`: the shared mechanics of every controller FMU (inputs, outputs, sample and
  hold, output delay, exact save/restore of the controller's internal state); a controller slave declares
  its parameters and names its constructor.

Enumerated choices (integrator, backend, output delay...) are Real parameters holding an integer code,
because :class:`fmus.fmi.FlexarmSlave` declares Real variables only; each description lists the codes.

Error statuses of every catalog FMU (docs/pythonfmu-quirks.md Q1): pythonfmu cannot return fmi2Error, so
**fmi2Discard is our error status**: a NaN or infinite input, a failed integration or an exception in a
law makes ``doStep`` log a message naming the variable (or the reason) and the time and return
fmi2Discard; the host keeps running. A refused input leaves the state as it was; after a failure inside the
model the state is as the failed step left it (FMI 2.0 4.2.3: a host that retries restores a state it saved
with fmi2GetFMUstate, bitwise here; the build setting ``rollback_on_discard`` makes the FMU roll itself
back, docs/pythonfmu-quirks.md Q1). An invalid parameter fails ``exitInitializationMode`` (fmi2Fatal) with a
message naming the parameter.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from plant.parameters import robot_info

from .catalog import ROBOT_PREFIX, kinds_of
from .fmi import FlexarmSlave
from .fmi.errors import ParameterError
from .kinds import (LawParameters, declare_command_outputs, declare_controller_inputs, declare_derivative_handoff,
                    declare_voltage_limit)
from .glue import (CONTROLLER_STATE as _CTRL_STATE, code, codes_text, controller_state, controller_state_defaults,
                   declare_payload, require_psd, restore_controller,
                   robot_of)

__all__ = ["robot_of", "code", "codes_text", "require_psd", "declare_payload", "ControllerSlave",
           "DEFAULT_INTERNAL_STEP", "controller_state", "restore_controller", "OUTPUT_DELAYS",
           "REGRESSION_QUADRATURES", "has_regression", "declare_regression_integrals", "regression_integrand",
           "publish_regression_integrals", "declare_regression_inputs", "regression_units", "regression_names"]

DEFAULT_INTERNAL_STEP = {
    # RK4 is stable for h |lambda| < 2.79: the folded T3-776 motors reach |lambda| = 6140 1/s (case 1/2),
    # 3480 (case 3), the Ch. 6 six-link 3200, the three-link 971 (plant.analysis.linearize at q0); the
    # report integrated Ch. 5 at 0.1 ms and Ch. 6 at 1 ms.
    "t3776-case1": 1e-4, "t3776-case2": 1e-4, "t3776-case3": 1e-4,
    "ch6-3link": 1e-3, "ch6-6link": 5e-4,
    # twolink-flexible: a controller's derivative gain handed to the plant (derivative_to_plant) acts on the
    # hub inertia inside the step, |lambda| up to 1.1e5 1/s for the CED Kv of Table 4 (6.5e4 CTC;
    # harness.reference.flexible: 1.1e5 1/s undeflected, 4.9e4 at the static sag), so RK4 needs h < 2.4e-5 s;
    # the flexible scenarios select the L-stable sdirk2 at 1 ms instead (docs/flexible-twolink.md): the open
    # arm's free-hub modes, which no controller damps, need the small RK4 step
    "twolink-rigid": 1e-3, "twolink-flexible": 2e-5,
}
"""Default internal RK4 step of each plant FMU (s)."""

OUTPUT_DELAYS = ("none", "one sample")
"""Codes of a controller FMU's ``output_delay`` parameter (samples between a command and its output)."""

_CTRL_ATTRS = tuple(f"_c_{k}" for k in _CTRL_STATE)


# ------------------------------------------------------------------------ the Ch. 6 regression integrals
# A sampled adaptive controller needs running integrals of plant quantities (Z0 and U of eqs 6.40-6.41,
# 6.84-6.85). Advanced inside the controller with the measurement held over each sample, they are a
# left-endpoint rule against forces the plant applies continuously (with the Ch. 6 motor damping D up to
# 1.3e5 N m s/rad, a bias ~(h/2) D theta_dot per 1 ms sample). The plant FMU of an arm with an Adaptive kind
# therefore integrates the state part of the integrands (controllers.regressor.IntegratedRegressor
# .state_integrand) as extra components of its own integration, and the controller uses their values at its
# samples (fmus/slaves/adaptive.py). The integrands are those of the controller's known arm: the preset
# without payload (controllers.constructors.adaptive), evaluated along the plant's trajectory.
REGRESSION_QUADRATURES = ("plant integrals", "held samples")
"""Codes of the Adaptive FMUs' ``regression_quadrature``: Z0 and U from the plant's running integrals
(``regression_*`` inputs), or integrated by the controller with the measurement held over its sample."""


def has_regression(info) -> bool:
    """Whether the robot's plant FMU declares the regression integrals (its catalog has an Adaptive kind)."""
    return "Adaptive" in kinds_of(info.name)


def regression_units(info) -> tuple[list[str], list[str]]:
    """Units of Xi (nq x 10, row-major: generalized momentum of coordinate i per unit of parameter j) and xi."""
    per_param = {"rad": {"kg": "m2/s", "kg.m": "m/s", "kg.m2": "1/s"},
                 "m": {"kg": "m/s", "kg.m": "1/s", "kg.m2": "1/(m.s)"}}
    from .kinds import A_UNITS

    coords = list(info.theta_units) + list(info.beta_units)
    Xi = [per_param[c][a] for c in coords for a in A_UNITS]
    xi = ["N.m.s" if c == "rad" else "N.s" for c in coords]
    return Xi, xi


def regression_names(info) -> tuple[list[str], list[str]]:
    from .kinds import A_NAMES

    coords = [info.joint(k) for k in range(info.n_theta)] + list(info.beta_labels)
    return [f"{c}, {a}" for c in coords for a in A_NAMES], coords


def declare_regression_integrals(slave, info) -> None:
    """The plant's switch, outputs and state of the regression integrals (arms with an Adaptive kind)."""
    if not has_regression(info):
        return
    from controllers.regressor import N_PARAMS

    nq = info.nq
    uXi, uxi = regression_units(info)
    nXi, nxi = regression_names(info)
    slave.add_parameter("regression_integrals", unit="1", start=1.0, min=0.0, max=1.0,
                        description="1: integrate the Ch. 6 regression integrands of the known arm (the preset "
                                    "without payload) with the state, outputs regression_*; 0: do not")
    slave.add_output("regression_Xi", size=nq * N_PARAMS, unit=uXi, initial="calculated",
                     description=[f"running integral of dPE_i/dq - dKE_i/dq ({n}; eq 6.40)" for n in nXi])
    slave.add_output("regression_xi", size=nq, unit=uxi, initial="calculated",
                     description=[f"running integral of Mdot qd - f - passive of the known arm on {c} (eq 6.41)"
                                  for c in nxi])
    slave.add_output("regression_time", unit="s", initial="calculated",
                     description="running integral of 1 (time since the start: the integrals are connected)")
    # the integrand costs several times the arm's own dynamics: integrated only while a controller estimates
    slave.add_input("regression_needed", unit="1", start=1.0,
                    description="1: advance the regression integrals over the step; 0: hold them (the "
                                "controller reading them has stopped estimating)")
    slave.add_state("_I", np.zeros(nq * N_PARAMS + nq + 1))


def regression_integrand(slave, info):
    """The plant's regression integrand x -> vector (None when the robot has none or it is switched off)."""
    if not has_regression(info) or not int(slave.regression_integrals):
        return None
    from controllers.regressor import IntegratedRegressor
    from plant.presets import preset

    return IntegratedRegressor(preset(info.name, payload="none")).state_integrand


def publish_regression_integrals(slave, I: np.ndarray) -> None:
    k = slave.regression_Xi.size
    slave.regression_Xi[:] = I[:k]
    slave.regression_xi[:] = I[k:-1]
    slave.regression_time = float(I[-1])


def declare_regression_inputs(slave, info) -> None:
    """The Adaptive FMU's switch and inputs of the plant's regression integrals."""
    from controllers.regressor import N_PARAMS

    nq = info.nq
    uXi, uxi = regression_units(info)
    nXi, nxi = regression_names(info)
    slave.add_parameter("regression_quadrature", unit="1", start=0.0, min=0.0, max=1.0,
                        description="Z0 and U of the regression: " + codes_text(REGRESSION_QUADRATURES)
                                    + " (1: the left-endpoint rule of a controller alone)")
    slave.add_input("regression_Xi", size=nq * N_PARAMS, unit=uXi,
                    description=[f"plant's running integral of dPE_i/dq - dKE_i/dq ({n})" for n in nXi])
    slave.add_input("regression_xi", size=nq, unit=uxi,
                    description=[f"plant's running integral of Mdot qd - f - passive on {c}" for c in nxi])
    # start -1: a value no plant clock has, so an unconnected input shows at the first sample (the controller
    # then integrates Z0 and U itself, the held-sample rule); connected, it reads the plant's 0 at its start
    slave.add_input("regression_time", unit="s", start=-1.0,
                    description="plant's running integral of 1 (start -1: not connected, the held-sample rule)")
    slave.add_output("regression_needed", unit="1", initial="calculated", variability="discrete",
                     description="1 while the plant's regression integrals are read (estimating), 0 after: the "
                                 "plant then stops integrating them")


class ControllerSlave(LawParameters, FlexarmSlave):
    """Shared mechanics of the controller FMUs (``fmus/slaves/{ctc,pid,ced,lyapunov,adaptive}.py``).

    Inputs: ``theta``, ``theta_dot``, ``beta``, ``beta_dot`` (when the robot has vibratory coordinates),
    ``theta_ref``, ``theta_ref_dot``, ``theta_ref_ddot``. Outputs: ``voltage`` (armature voltages
    u' = K_t^-1 u, clipped to ``voltage_limit``) and ``torque`` (the generalized joint-side u the law asks
    for), both without direct feedthrough: ``do_step(t, h)`` runs ``Controller.step(t, h, m, r)`` on the
    inputs at t (fires the discrete events at t, takes the output at t, advances the controller's states
    over the step with the inputs held) and the outputs hold that command until the next sample. A master
    that steps the controller before the plant at t applies the command computed from the samples at t
    (design §3.5 mode B); the parameters below give the other modes inside the FMU:

    * ``sample_interval`` T > 0: its own sample and hold: samples only at t0 + k T (the first doStep at or
      after each), the states advanced over T at each sample, the command held in between, so the FMU may
      be stepped at the plant rate and still behave as a controller stepped at T (mode B);
    * ``output_delay`` 1: the command computed at sample k is output from sample k + 1 on (mode C; the first
      command also serves the first interval);
    * mode A (parameter hold: fresh state feedback, model terms refreshed every interval) is the controller's
      own ``model_update_interval`` where the law supports it (Adaptive, NonAdaptive).

    Subclasses implement ``declare_parameters`` (gains, payload assumption...), ``check_parameters`` (raise
    ParameterError naming a parameter when its value is invalid) and, optionally,
    ``declare_diagnostics``/``set_diagnostics`` for extra outputs (declared ``derived``: computed from the
    controller's state when read, not at every step). The controller itself comes from the parameter values
    through controllers.constructors (the constructor the monolithic reference uses).

    The controller object holds its state between steps; the declared ``_c_*`` states are its copy for an FMU
    state (taken when a state is saved or a rollback snapshot is taken, pushed back into the controller at
    the next step or read after a restore), so a step copies nothing it does not need.
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        info = robot_info(robot_of(self))
        self.add_constant("_info", info)
        nt = info.n_theta
        kind = self.model_kind()
        self.description = f"{ROBOT_PREFIX[info.name]}{kind}: {kind} controller for preset {info.name}"
        from pythonfmu import DefaultExperiment

        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, step_size=1e-3)
        declare_controller_inputs(self, info)
        self.declare_parameters()
        declare_voltage_limit(self, info)
        self.add_parameter("sample_interval", unit="s", start=0.0, min=0.0,
                           description="sample interval of the command (0: every doStep; > 0: samples at "
                                       "t0 + k T only, states advanced over T, command held in between)")
        self.add_parameter("output_delay", unit="1", start=0.0, min=0.0, max=1.0,
                           description="samples between a command and its output: " + codes_text(OUTPUT_DELAYS)
                                       + " (command of the previous sample, design mode C)")
        declare_derivative_handoff(self)
        declare_command_outputs(self, info)
        # the derivative hand-off (derivative_to_plant): d u'/d theta_dot to the motors, or d u/d theta_dot to
        # a plant without motors, row-major nt x nt; zero while the switch is off
        tu = list(info.theta_units)
        if info.has_motors:
            self.add_output("voltage_speed_derivative", size=nt * nt, unit=[f"V.s/{a}" for _ in range(nt) for a in tu],
                            initial="calculated", description=[
                                f"d voltage of motor {i + 1} / d theta_dot of joint {j + 1} (derivative_to_plant)"
                                for i in range(nt) for j in range(nt)])
        else:
            self.add_output("handed_speed_derivative", size=nt * nt,
                            unit=[f"{u}.s/{a}" for u in info.force_units for a in tu], initial="calculated",
                            description=[f"d u at {info.joint(i)} / d theta_dot of {info.joint(j)} "
                                         f"(derivative_to_plant)" for i in range(nt) for j in range(nt)])
        self.declare_diagnostics()
        self.add_constant("_ctrl", None)  # rebuilt from the parameters at initialization
        for key, value in controller_state_defaults().items():
            self.add_state(f"_c_{key}", value)
        self.add_state("_c_dirty", False)  # the _c_* states were restored: push them into the controller
        self.add_state("_samples", 0)  # samples taken since initialization
        self.add_state("_t0", 0.0)  # start time: samples fall on t0 + k sample_interval
        self.add_state("_cmd", np.zeros(2 * nt))  # [u; u'] held on the outputs
        self.add_state("_pending", np.zeros(2 * nt))  # output_delay 1: the command of the last sample
        self.add_state("_handed", np.zeros(nt * nt))  # the derivative gain handed over with the command

    # ------------------------------------------------------------------ the law's parameters (fmus.kinds)
    def parameter_values(self) -> dict[str, Any]:
        """Every parameter's value by its declared name (vectors as copies), as controllers.constructors
        takes them."""
        return {name: (np.array(v, dtype=float) if isinstance(v, np.ndarray) else float(v))
                for name in self._names("parameter") for v in (getattr(self, name),)}

    # ------------------------------------------------------------------ hooks
    def validate_parameters(self):
        code(self.output_delay, "output_delay", OUTPUT_DELAYS)
        self.check_parameters()
        if code(self.derivative_to_plant, "derivative_to_plant", ("off", "on")) == "on" and (
                self.sample_interval > 0.0 or int(self.output_delay) == 1):
            # the plant linearises about the state at its own step start: the gain must come with a fresh
            # command at every exchange (between samples the held command would restart the derivative part)
            raise ParameterError("derivative_to_plant", float(self.derivative_to_plant),
                                 "needs the command sampled at every doStep (sample_interval 0, output_delay 0)")
        self._ctrl = self.make_controller()

    def initialize(self):
        ctrl = self._ctrl
        ctrl.reset()
        self._pull(ctrl)
        self._samples = 0
        self._t0 = float(self._current_time)
        self._c_dirty = False
        # Outputs at t0 (for masters that read before the first step): what the first sample will
        # output, computed on a copy of the state, so that the first doStep starts from the same state.
        t0 = self._current_time
        m, r = self.measurement()
        saved = controller_state(ctrl)
        try:
            xc = ctrl.on_sample(t0, ctrl.xc, m, r)
            out = ctrl.output(t0, xc, m, r)
            self._set_command(out)
            self.set_diagnostics(ctrl)
        finally:
            restore_controller(ctrl, saved)
        self._pending[:] = self._cmd

    def _restore(self, state):
        super()._restore(state)
        self._c_dirty = True

    def _capture(self):
        self._pull_if_current()
        return super()._capture()

    def _snapshot(self, hot):
        self._pull_if_current()
        return super()._snapshot(hot)

    def _pull_if_current(self) -> None:
        """Copy the controller's state into the _c_* states unless those hold a restored state that is
        still to be pushed into the controller."""
        if self._ctrl is not None and not self._c_dirty:
            self._pull(self._ctrl)

    def _push_if_restored(self, ctrl) -> None:
        if self._c_dirty:
            restore_controller(ctrl, {k: getattr(self, f"_c_{k}") for k in _CTRL_STATE})
            self._c_dirty = False

    def update_derived_outputs(self):
        ctrl = self._ctrl
        self._push_if_restored(ctrl)
        self.set_diagnostics(ctrl)

    def _checked_after_step(self):
        # The controller's own state may hold NaN markers (the adaptive controller's "not yet" times);
        # what must be finite is what leaves the FMU (derived outputs: when they are computed).
        return [n for n in self._names("output", "local") if not self._groups[n].derived]

    def _set_command(self, out) -> None:
        nt = self._info.n_theta
        self._cmd[:nt] = out.u
        if out.voltage is not None:
            self._cmd[nt:] = out.voltage
        self._publish()

    def _publish(self) -> None:
        nt = self._info.n_theta
        self.torque[:] = self._cmd[:nt]
        if self._info.has_motors:
            self.voltage[:] = self._cmd[nt:]
            self.voltage_speed_derivative[:] = self._handed
        else:
            self.handed_speed_derivative[:] = self._handed

    def _pull(self, ctrl) -> None:
        state = controller_state(ctrl)
        self.__dict__.update(zip(_CTRL_ATTRS, map(state.__getitem__, _CTRL_STATE)))

    def step(self, t, h):
        ctrl = self._ctrl
        if self._c_dirty:
            self._push_if_restored(ctrl)
        T = float(self.sample_interval)
        if T > 0.0:
            t_sample = self._t0 + self._samples * T
            if t < t_sample - 1e-9 * T:
                return True  # between samples: hold
            span = T
        else:
            span = h
        m, r = self.measurement()
        out = ctrl.step(t, span, m, r)
        self._samples += 1
        nt = self._info.n_theta
        cmd = self._cmd
        if int(self.output_delay) == 1:
            # the command of the last sample goes out now (at the first sample there is nothing older)
            new = self._pending
            if self._samples > 1:
                cmd[:] = new
        else:
            new = cmd
        new[:nt] = out.u
        new[nt:] = 0.0 if out.voltage is None else out.voltage
        if new is not cmd and self._samples == 1:
            cmd[:] = new
        if out.speed_gain is not None:
            self._handed[:] = np.ravel(out.speed_gain if out.voltage_speed_gain is None else out.voltage_speed_gain)
        self._publish()
        return True

