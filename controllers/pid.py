"""Independent-joint PD / PID control (Mishra 2022, eq 31; the baseline of the step-load study, Fig. 5).

Seed ``000_ea01299f2bb72db6.txt``; reference note ``ced-modal-2link.md`` sections 4-6. Per joint, with the
paper's error sign e = theta_r - theta (eq 2):

    u = Kp e + Kv e' + KI z  [+ g(theta) + Kc theta],        z' = e

* K_I = Kp Kv per joint by default (eq 31, ``KI="eq31"``); ``KI=None`` gives the PD law (:class:`PDController`).
* Gravity feed-forward is off by default. ``gravity_feedforward="measured"`` adds the static load g(theta) of
  the controller's rigid model at the measured angles (with folded motors also the shaft springs K_c theta,
  zero in every preset): then at rest Kp e = -tau_load exactly, so a constant load tau_load leaves the PD
  error theta - theta_r = Kp^-1 tau_load. ``"desired"`` evaluates g at theta_r instead.
* With a robot that has motors the output is the voltage u' = K_t^-1 u (eq 3.59), clipped if a limit is set;
  the law does not compensate the motor damping D (it only adds to Kv).

Stability on one joint of inertia m: m s^3 + Kv s^2 + Kp s + KI is Hurwitz iff Kv Kp > m KI, i.e. with eq 31
iff m < 1 (kg m^2); the paper's arm (M ~ 0.06-0.23) satisfies it, the T3-776 (tens of kg m^2) does not.
"""
from __future__ import annotations

import numpy as np

from plant.description import RobotDescription

from .base import Controller, ControlOutput, Measurement, Parameter, Reference
from .ctc import make_dynamics, model_gravity, motor_mode, rigid_part
from .parameters import diag_vector

__all__ = ["PIDController", "PDController"]

_FF = ("off", "measured", "desired")


class PIDController(Controller):
    """u = Kp e + Kv e' + KI int(e) (+ gravity feed-forward), e = theta_r - theta, gains per joint.

    ``Kp``, ``Kv``: diagonal gains (vector, scalar or diagonal matrix; N m/rad, N m s/rad).
    ``KI``: ``"eq31"`` (default, Kp Kv per joint), a diagonal, or None (PD, no state).
    ``gravity_feedforward``: ``"off"`` (default; False accepted), ``"measured"`` (True accepted) or
    ``"desired"``. ``desc`` is only needed for its size, motors and (with feed-forward) its rigid model.
    Continuous state (with KI): z = int (theta_r - theta) dt.
    """

    name = "pid"

    def __init__(self, desc: RobotDescription, Kp, Kv, KI="eq31", gravity_feedforward="off",
                 motors: str | None = None, voltage_limit=None, backend: str | None = None):
        nt = desc.n_theta
        self.description = desc
        self.kp = diag_vector(Kp, "Kp", nt, positive=True)
        self.kv = diag_vector(Kv, "Kv", nt, positive=True)
        if KI is None:
            self.ki = None
        elif isinstance(KI, str):
            if KI != "eq31":
                raise ValueError(f"KI: expected None, 'eq31' or gains, got {KI!r}")
            self.ki = self.kp * self.kv  # eq 31, per joint
        else:
            self.ki = diag_vector(KI, "KI", nt, positive=True)
        if gravity_feedforward is True:
            gravity_feedforward = "measured"
        elif gravity_feedforward is False or gravity_feedforward is None:
            gravity_feedforward = "off"
        if gravity_feedforward not in _FF:
            raise ValueError(f"gravity_feedforward: expected one of {_FF}, got {gravity_feedforward!r}")
        self.gravity_feedforward = gravity_feedforward
        self.motors = motor_mode(desc, motors)
        self.dyn = make_dynamics(rigid_part(desc), backend) if gravity_feedforward != "off" else None
        Kt = desc_kt(desc) if self.motors == "folded" else None
        super().__init__(nt, desc.n_beta, Kt=Kt, voltage_limit=voltage_limit)
        self.parameters = {
            "Kp": Parameter(self.kp.copy(), "N.m/rad", "proportional gain per joint"),
            "Kv": Parameter(self.kv.copy(), "N.m.s/rad", "derivative gain per joint"),
            "KI": Parameter(None if self.ki is None else self.ki.copy(), "N.m/(rad.s)",
                            "integral gain per joint (eq 31: Kp Kv), None for PD"),
            "gravity_feedforward": Parameter(self.gravity_feedforward, "", "static load feed-forward"),
            "voltage_limit": Parameter(voltage_limit, "V", "armature voltage clip (None: off)"),
        }

    @property
    def n_states(self) -> int:
        return 0 if getattr(self, "ki", None) is None else self.n_theta

    def derivative(self, t, xc, m: Measurement, r: Reference) -> np.ndarray:
        if self.ki is None:
            return np.zeros(0)
        return np.asarray(r.theta, dtype=float) - np.asarray(m.theta, dtype=float)

    def output(self, t, xc, m: Measurement, r: Reference) -> ControlOutput:
        theta = np.asarray(m.theta, dtype=float)
        e = np.asarray(r.theta, dtype=float) - theta
        e_dot = np.asarray(r.theta_dot, dtype=float) - np.asarray(m.theta_dot, dtype=float)
        u = self.kp * e + self.kv * e_dot
        if self.ki is not None:
            u = u + self.ki * xc
        if self.gravity_feedforward != "off":
            at = theta if self.gravity_feedforward == "measured" else np.asarray(r.theta, dtype=float)
            u = u + model_gravity(self.dyn, at)
            if self.motors == "folded":
                u = u + self.dyn.model.Kc * at
        return self.finish(u)


class PDController(PIDController):
    """The PD law (no integral state): u = Kp e + Kv e' (+ gravity feed-forward)."""

    name = "pd"

    def __init__(self, desc: RobotDescription, Kp, Kv, gravity_feedforward="off", motors: str | None = None,
                 voltage_limit=None, backend: str | None = None):
        super().__init__(desc, Kp, Kv, KI=None, gravity_feedforward=gravity_feedforward, motors=motors,
                         voltage_limit=voltage_limit, backend=backend)


def desc_kt(desc: RobotDescription) -> np.ndarray:
    """Diagonal of the report's K_t matrix (K_t N / R per motor, eq 3.56)."""
    return np.array([m.voltage_gain for m in desc.motors], dtype=float)
