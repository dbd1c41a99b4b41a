"""What the flexarm slaves share at run time (carried inside every catalog FMU as ``fmus/runtime.py``).

The slaves in ``fmus/slaves/`` declare variables and call one function per step; this module supplies the
pieces between the FMI declarations and plant/ or controllers/, none of which is physics (that is
plant.parameters: the description from the parameter values, plant.coupling: the arm and motor steps, and
controllers.constructors: each controller from its parameter values):

* :func:`robot_of`: the preset a generic slave was built for (``settings["robot"]``);
* :func:`declare_payload`, :func:`require_psd`, :func:`code`: payload parameters, their checks, and the
  integer codes of enumerated parameters;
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

import functools
import math
from typing import Any, ClassVar

import numpy as np

from controllers.constructors import controller_from_parameters
from controllers.parameters import choice as code
from plant.description import Body, triangle_problem
from plant.parameters import INERTIA_ORDER, RobotInfo, inertia_matrix, inertia_six, payload_defaults, robot_info
from plant.presets import PRESETS

from .fmi import FlexarmSlave, ParameterError
from .catalog import ROBOT_PREFIX

__all__ = ["robot_of", "code", "codes_text", "require_psd", "declare_payload", "ControllerSlave",
           "DEFAULT_INTERNAL_STEP", "controller_state", "restore_controller"]

DEFAULT_INTERNAL_STEP = {
    # RK4 is stable for h |lambda| < 2.79: the folded T3-776 motors reach |lambda| = 6140 1/s (case 1/2),
    # 3480 (case 3), the Ch. 6 six-link 3200, the three-link 971 (plant.analysis.linearize at q0); the
    # report integrated Ch. 5 at 0.1 ms and Ch. 6 at 1 ms.
    "t3776-case1": 1e-4, "t3776-case2": 1e-4, "t3776-case3": 1e-4,
    "ch6-3link": 1e-3, "ch6-6link": 5e-4,
    "twolink-rigid": 1e-3, "twolink-flexible": 1e-3,
}
"""Default internal RK4 step of each plant FMU (s)."""

def codes_text(choices: tuple[str, ...]) -> str:
    return ", ".join(f"{k} = {c}" for k, c in enumerate(choices))


def require_psd(slave: FlexarmSlave, name: str) -> None:
    """ParameterError naming an inertia parameter (6-vector) that is not positive semidefinite."""
    six = getattr(slave, name)
    eig = np.linalg.eigvalsh(inertia_matrix(six))
    if eig[0] < -1e-12 * max(1.0, abs(eig[-1])):
        raise ParameterError(name, [float(v) for v in six],
                             f"is not a positive semidefinite inertia (eigenvalues {[round(float(e), 6) for e in eig]})")


def require_rigid_body_inertia(slave: FlexarmSlave, name: str, preset_payload: Body | None) -> None:
    """ParameterError naming a payload inertia (6-vector) no rigid body has: not positive semidefinite, or
    principal moments breaking the triangle inequality I1 <= I2 + I3 (plant/description.py, the rule every
    description file gets). Waived, as the preset waives it, when the preset's own payload breaks it: the
    Table 6.11 payload of the Ch. 6 arms is such a source reading (adaptive-ch6.md §9 D3), and a plant FMU
    of those arms must accept it and its neighbours."""
    require_psd(slave, name)
    if preset_payload is not None and triangle_problem("payload", preset_payload.inertia) is not None:
        return
    six = getattr(slave, name)
    problem = triangle_problem(name, tuple(map(tuple, inertia_matrix(six))))
    if problem:
        raise ParameterError(name, [float(v) for v in six], "is not the inertia of a rigid body, it breaks "
                             + problem.split(" violates ", 1)[-1].split("; set allow_nonphysical", 1)[0])


# ---------------------------------------------------------------------------------------- robots
def robot_of(slave: FlexarmSlave) -> str:
    """The preset a generic slave was built for (``settings["robot"]`` of its build manifest)."""
    name = slave.settings.get("robot")
    if name is None:
        raise ValueError(f"{type(slave).__name__} is a generic slave: build it with settings={{'robot': ...}} "
                         f"(fmus/catalog.py); presets: {sorted(PRESETS)}")
    if name not in ROBOT_PREFIX:
        raise ValueError(f"settings['robot'] = {name!r} is not one of {sorted(ROBOT_PREFIX)}")
    return name


def declare_payload(slave: FlexarmSlave, info: RobotInfo, prefix: str, what: str, mass: float | None = None,
                    body: Body | None = None) -> None:
    """Declare ``<prefix>_mass``, ``<prefix>_com[1..3]`` and ``<prefix>_inertia[1..6]`` parameters."""
    m, c, i6 = payload_defaults(info)
    if body is not None:
        m, c, i6 = float(body.mass), [float(x) for x in body.com], inertia_six(body.inertia)
    if mass is not None:
        m = mass
    frame = f"{info.desc.links[-1].name or 'last link'} axes"
    slave.add_parameter(f"{prefix}_mass", unit="kg", start=m, min=0.0, description=f"{what} mass")
    slave.add_parameter(f"{prefix}_com", size=3, unit="m", start=c,
                        description=[f"{what} centre of mass {ax} from the tool point ({frame})" for ax in "xyz"])
    slave.add_parameter(f"{prefix}_inertia", size=6, unit="kg.m2", start=i6,
                        description=[f"{what} inertia I{ax} about its centre of mass ({frame})"
                                     for ax in INERTIA_ORDER])


# ---------------------------------------------------------------------------------------- controllers
OUTPUT_DELAYS = ("none", "one sample")
"""Codes of a controller FMU's ``output_delay`` parameter (samples between a command and its output)."""

_CTRL_STATE = ("xc", "t_last", "guard_count", "hold_valid", "hold_t", "hold_q", "hold_qd", "hold_Z0",
               "hold_U")


_CTRL_ATTRS = tuple(f"_c_{k}" for k in _CTRL_STATE)


@functools.lru_cache(maxsize=None)
def _measurement_types():
    from controllers.base import Measurement, Reference

    return Measurement, Reference


def controller_state(ctrl) -> dict[str, Any]:
    """Every part of a controller's internal state as numbers and numeric arrays (bitwise restorable)."""
    t_last = ctrl._t_last_sample
    state = {"xc": np.array(ctrl.xc, dtype=float), "t_last": math.nan if t_last is None else float(t_last),
             "guard_count": int(getattr(ctrl, "guard_count", 0)), "hold_valid": False, "hold_t": math.nan,
             "hold_q": np.zeros(0), "hold_qd": np.zeros(0), "hold_Z0": np.zeros((0, 0)), "hold_U": np.zeros(0)}
    hold = getattr(ctrl, "_hold", None)  # the adaptive controller's parameter hold (report §6.5)
    if hold is not None:
        state.update(hold_valid=True, hold_t=float(hold.t), hold_q=hold.terms.q.copy(),
                     hold_qd=hold.terms.qd.copy(), hold_Z0=np.array(hold.Z0, dtype=float),
                     hold_U=np.array(hold.U, dtype=float))
    return state


def restore_controller(ctrl, state: dict[str, Any]) -> None:
    """Inverse of :func:`controller_state`. The adaptive hold is rebuilt from the state it was sampled at
    (its model terms are a deterministic function of q, qd, so the rebuilt hold is bitwise the old one)."""
    t_last = state["t_last"]
    full = {"xc": np.array(state["xc"], dtype=float), "t_last_sample": None if math.isnan(t_last) else t_last}
    if hasattr(ctrl, "guard_count"):
        full["guard_count"] = int(state["guard_count"])
    if hasattr(ctrl, "_hold"):
        hold = None
        if state["hold_valid"]:
            from controllers.adaptive import _Hold

            terms = ctrl.ireg.terms(state["hold_q"], state["hold_qd"])
            hold = _Hold(float(state["hold_t"]), terms, np.array(state["hold_Z0"]), np.array(state["hold_U"]))
        full["hold"] = hold
    ctrl.set_state(full)


class ControllerSlave(FlexarmSlave):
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

    kind: ClassVar[str] = "controller"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        info = robot_info(robot_of(self))
        self.add_constant("_info", info)
        nt, nb = info.n_theta, info.n_beta
        kind = self.model_kind()
        self.description = f"{ROBOT_PREFIX[info.name]}{kind}: {kind} controller for preset {info.name}"
        from pythonfmu import DefaultExperiment

        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, step_size=1e-3)
        tu, bu = list(info.theta_units), list(info.beta_units)
        joints = [info.joint(j) for j in range(nt)]
        self.add_input("theta", size=nt, unit=tu, start=info.q0[:nt],
                       description=[f"measured angle of {j}" for j in joints])
        self.add_input("theta_dot", size=nt, unit=info.rate_units(tu), start=0.0,
                       description=[f"measured speed of {j}" for j in joints])
        if nb:
            self.add_input("beta", size=nb, unit=bu, start=info.q0[nt:],
                           description=[f"measured deflection: {lab}" for lab in info.beta_labels])
            self.add_input("beta_dot", size=nb, unit=info.rate_units(bu), start=0.0,
                           description=[f"measured deflection rate: {lab}" for lab in info.beta_labels])
        self.add_input("theta_ref", size=nt, unit=tu, start=info.theta_ref0,
                       description=[f"reference angle of {j}" for j in joints])
        self.add_input("theta_ref_dot", size=nt, unit=info.rate_units(tu), start=0.0,
                       description=[f"reference speed of {j}" for j in joints])
        self.add_input("theta_ref_ddot", size=nt, unit=[u + "/s2" for u in tu], start=0.0,
                       description=[f"reference acceleration of {j}" for j in joints])
        self.declare_parameters()
        if info.has_motors:
            self.add_parameter("voltage_limit", unit="V", start=0.0, min=0.0,
                               description="symmetric armature voltage limit (0: none)")
        self.add_parameter("sample_interval", unit="s", start=0.0, min=0.0,
                           description="sample interval of the command (0: every doStep; > 0: samples at "
                                       "t0 + k T only, states advanced over T, command held in between)")
        self.add_parameter("output_delay", unit="1", start=0.0, min=0.0, max=1.0,
                           description="samples between a command and its output: " + codes_text(OUTPUT_DELAYS)
                                       + " (command of the previous sample, design mode C)")
        if info.has_motors:
            self.add_output("voltage", size=nt, unit="V", initial="calculated",
                            description=[f"armature voltage of motor {j + 1} (clipped)" for j in range(nt)])
        self.add_output("torque", size=nt, unit=info.force_units, initial="calculated",
                        description=[f"generalized input u asked for at {j} (u = K_t u')" for j in joints])
        self.declare_diagnostics()
        self.add_constant("_ctrl", None)  # rebuilt from the parameters at initialization
        for key, value in controller_state_defaults().items():
            self.add_state(f"_c_{key}", value)
        self.add_state("_c_dirty", False)  # the _c_* states were restored: push them into the controller
        self.add_state("_samples", 0)  # samples taken since initialization
        self.add_state("_t0", 0.0)  # start time: samples fall on t0 + k sample_interval
        self.add_state("_cmd", np.zeros(2 * nt))  # [u; u'] held on the outputs
        self.add_state("_pending", np.zeros(2 * nt))  # output_delay 1: the command of the last sample

    # ------------------------------------------------------------------ to implement
    def model_kind(self) -> str:
        """The catalog kind (``CTC``, ``Lyapunov``...), for descriptions."""
        return self.kind

    def declare_parameters(self) -> None:
        raise NotImplementedError

    def check_parameters(self) -> None:
        """Raise ParameterError naming a parameter whose value the law cannot take."""

    def parameter_values(self) -> dict[str, Any]:
        """Every parameter's value by its declared name (vectors as copies), as controllers.constructors
        takes them."""
        return {name: (np.array(v, dtype=float) if isinstance(v, np.ndarray) else float(v))
                for name in self._names("parameter") for v in (getattr(self, name),)}

    def make_controller(self):
        """The Controller the parameter values describe (controllers.constructors)."""
        return controller_from_parameters(self.model_kind(), self._info.name, self.parameter_values())

    def declare_diagnostics(self) -> None:
        """Declare extra outputs (guard counters, estimates...), with ``derived=True``."""

    def set_diagnostics(self, ctrl) -> None:
        """Set the extra outputs from the controller's state (when read after a step, and at initialization)."""

    # ------------------------------------------------------------------ helpers
    def measurement(self):
        """The measurement and reference the inputs hold now: slices of one copy of the inputs (the
        controller may keep them, e.g. in its parameter hold; the next setReal does not touch them)."""
        Measurement, Reference = _measurement_types()
        nt, nb = self._info.n_theta, self._info.n_beta
        hot = self.__dict__.get("_hot")  # (built at the first step; not yet in initialization mode)
        # theta, theta_dot, [beta, beta_dot,] theta_ref, theta_ref_dot, theta_ref_ddot: the inputs in order
        x = hot.inputs.copy() if hot is not None else np.concatenate([getattr(self, n) for n in self._names("input")])
        a = 2 * nt
        if nb:
            beta, beta_dot = x[a:a + nb], x[a + nb:a + 2 * nb]
            a += 2 * nb
        else:
            beta = beta_dot = x[a:a]
        m = Measurement(x[:nt], x[nt:2 * nt], beta, beta_dot)
        r = Reference(x[a:a + nt], x[a + nt:a + 2 * nt], x[a + 2 * nt:a + 3 * nt])
        return m, r

    # ------------------------------------------------------------------ hooks
    def validate_parameters(self):
        code(self.output_delay, "output_delay", OUTPUT_DELAYS)
        self.check_parameters()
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
        self._publish()
        return True


def controller_state_defaults() -> dict[str, Any]:
    return {"xc": np.zeros(0), "t_last": math.nan, "guard_count": 0, "hold_valid": False, "hold_t": math.nan,
            "hold_q": np.zeros(0), "hold_qd": np.zeros(0), "hold_Z0": np.zeros((0, 0)), "hold_U": np.zeros(0)}
