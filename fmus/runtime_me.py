"""What the FMI 3.0 Model Exchange slaves share at run time (carried inside every ME FMU as
``fmus_me/runtime_me.py``), parallel to fmus/runtime.py for the co-simulation slaves: :class:`MeController`,
the one adapter that turns any controllers.base.Controller into a Model Exchange model.

The controller contract already has the Model Exchange shape (controllers/base.py)::

    xc' = derivative(t, xc, m, r)      -> the FMU's continuous states ``xc`` (integral actions, estimator
                                          states, the Ch. 6 Z0/U integrals, the Ch. 5 e3)
    y   = output(t, xc, m, r)          -> the outputs ``voltage``, ``torque`` and the law's diagnostics,
                                          with direct feedthrough from every input
    xc  = on_sample(t, xc, m, r)       -> time events at the controller's own update instants

Nothing is held: the law is evaluated at every call the master makes (the report's "controller updated
continuously", the paper's continuous PD/PID). The discrete events are treated exactly as the continuous
reference treats them (harness/reference/continuous.py): when the law has an ``on_sample`` (or
``event_interval`` > 0 is given) the first one fires at the start time, in the first event iteration after
initialization, then every T_s at t0 + k T_s (``t0 + T_s * k``, the reference's grid arithmetic); T_s is
``event_interval`` when > 0, else the law's own ``model_update_interval`` (the §6.5 parameter hold), else its
termination rule's check interval (§6.6); a termination rule with no instant at all (checked "at every sample"
of a continuous controller) is refused, naming the parameter. The master integrates up to each event instant,
the FMU applies ``on_sample`` to the states it reached and reports them changed, and the integration restarts
from the new states.

An FMU's number of continuous states is fixed in its model description, while a law's may depend on a
parameter (KI = 0: PD, no integral state). The FMU declares the largest a kind can have (the kind's
``integral_switch``, fmus/kinds.py); states the law in use does not have stay 0 with zero derivative.
"""
from __future__ import annotations

import numpy as np
from pythonfmu3 import DefaultExperiment

from controllers.base import event_interval, has_events  # the rule the continuous reference shares
from controllers.constructors import controller_from_parameters
from plant.parameters import robot_info

from .catalog import ROBOT_PREFIX
from .fmi3 import MeModel
from .fmi3.declarations import ALL_INPUTS, ALL_STATES
from .glue import CONTROLLER_STATE, controller_state, controller_state_defaults, restore_controller, robot_of
from .kinds import (LawParameters, declare_command_outputs, declare_controller_inputs, declare_derivative_handoff,
                    declare_voltage_limit)

__all__ = ["MeController", "event_interval", "has_events", "me_description"]


def me_description(info, kind: str, what: str) -> str:
    return f"{ROBOT_PREFIX[info.name]}{kind}ME: {what} (FMI 3.0 Model Exchange)"


class MeController(LawParameters, MeModel):
    """Shared mechanics of the controller ME FMUs (``fmus/slaves_me/{ctc,pid,ced,lyapunov,adaptive}.py``);
    a slave adds its law's parameters (the fmus.kinds mixin its co-simulation twin uses too)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        info = robot_info(robot_of(self))
        self.add_constant("_info", info)
        kind = self.model_kind()
        self.description = me_description(info, kind, f"{kind} controller for preset {info.name}, "
                                                      "evaluated continuously")
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, tolerance=1e-6)
        declare_controller_inputs(self, info)
        self.declare_parameters()
        declare_voltage_limit(self, info)
        declare_derivative_handoff(self)
        self.add_parameter("event_interval", unit="s", start=0.0, min=0.0,
                           description="interval of the law's discrete events (on_sample: the parameter hold, "
                                       "the estimation termination); 0: the law's own update interval")
        declare_command_outputs(self, info, depends_on="inputs")
        before = set(self._groups)
        self.declare_diagnostics()
        for name in set(self._groups) - before:  # the diagnostics come from the same evaluation of the law
            self._groups[name].depends_on = (ALL_INPUTS, ALL_STATES)
        n = self._largest_state()
        self.add_constant("_n_declared", n)
        if n:
            self.add_continuous_state("xc", size=n, unit="1", derivative_unit="1/s",
                                      description=[f"controller state {k + 1} (controllers: {type(self).__name__})"
                                                   for k in range(n)])
        self.add_constant("_ctrl", None)  # rebuilt from the parameters at initialization
        self.add_constant("_n", 0)  # the states of the law in use
        self.add_constant("_T", 0.0)  # its event interval (0: only the first event)
        self.add_constant("_events", False)
        for key, value in controller_state_defaults().items():
            if key != "xc":
                self.add_state(f"_c_{key}", value)
        self.add_state("_t0", 0.0)  # the first event's time: the others fall on t0 + k T
        self.add_state("_k", 0)  # the index of the last event handled

    def _largest_state(self) -> int:
        values = self.parameter_values()
        for name, value in self.integral_switch.items():
            values[name] = np.full_like(values[name], value) if isinstance(values[name], np.ndarray) else value
        return controller_from_parameters(self.model_kind(), self._info.name, values).n_states

    # ------------------------------------------------------------------ initialization
    def validate_parameters(self):
        self.check_parameters()
        ctrl = self.make_controller()
        if ctrl.n_states > self._n_declared:  # pragma: no cover - a kind whose integral_switch is wrong
            raise ValueError(f"the law has {ctrl.n_states} states, the FMU declares {self._n_declared}")
        self._T = event_interval(ctrl, float(self.event_interval))
        self._events = has_events(ctrl) or float(self.event_interval) > 0
        self._ctrl, self._n = ctrl, ctrl.n_states

    def initialize(self):
        ctrl = self._ctrl
        ctrl.reset()
        if self._n_declared:
            self.xc[:] = 0.0
            self.xc[:self._n] = ctrl.xc

    # ------------------------------------------------------------------ the law
    def derivatives(self):
        n = self._n
        if not self._n_declared:
            return None
        der = self.der_xc
        der[n:] = 0.0
        if n:
            m, r = self.measurement()
            der[:n] = self._ctrl.derivative(self.time, self.xc[:n], m, r)
        return None

    def outputs(self):
        m, r = self.measurement()
        ctrl = self._ctrl
        xc = self.xc[:self._n] if self._n_declared else np.zeros(0)
        out = ctrl.output(self.time, xc, m, r)
        self.torque = out.u
        if self._info.has_motors:
            self.voltage = out.voltage
        ctrl.xc = xc.copy()  # what the diagnostics read (the estimator state of this evaluation)
        self.set_diagnostics(ctrl)

    # ------------------------------------------------------------------ events (on_sample)
    def next_event_time(self, t, at_start):
        if not self._events:
            return None
        if at_start:
            self._t0, self._k = float(t), -1
            return float(t)
        if self._T > 0:
            return self._t0 + self._T * (self._k + 1)  # t0 + k T_s, as the reference's grid
        return None

    def on_time_event(self, t):
        self._k += 1
        m, r = self.measurement()
        n = self._n
        if not n:
            self._ctrl.on_sample(t, np.zeros(0), m, r)
            return False
        self.xc[:n] = self._ctrl.on_sample(t, self.xc[:n].copy(), m, r)
        return True

    # ------------------------------------------------------------------ FMU state
    def capture_extra(self):
        if self._ctrl is None:
            return
        state = controller_state(self._ctrl)
        for key in CONTROLLER_STATE:
            if key != "xc":
                setattr(self, f"_c_{key}", state[key])

    def restored(self):
        if self._ctrl is None:
            return
        state = {key: getattr(self, f"_c_{key}") for key in CONTROLLER_STATE if key != "xc"}
        state["xc"] = self.xc[:self._n].copy() if self._n_declared else np.zeros(0)
        restore_controller(self._ctrl, state)
