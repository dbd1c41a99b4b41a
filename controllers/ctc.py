"""Computed-torque control (CTC): the paper's comparison controller (Mishra 2022, eqs 26-27, 31).

Seed ``000_ea01299f2bb72db6.txt``; reference note ``ced-modal-2link.md`` section 5. With the joint error
e = theta_r - theta (the paper's sign, eq 2) the law is

    u = M(theta) (theta_r'' + Kv e' + Kp e + KI z) + n(theta, theta') [+ D theta' + Kc theta],
    z' = e                                                        (integral state, only with KI)

and, when the controller's model equals the plant, every joint obeys the decoupled linear error equation

    e'' + Kv e' + Kp e + KI z = 0                                  (eq 26 without disturbance)

Gains: Kp diagonal, Kv = 2 sqrt(Kp) per joint by default (eq 27, critical damping: e(t) = (e0 + (e0' +
w e0) t) exp(-w t), w = sqrt(Kp)), optional K_I (eq 31 gives K_I = Kp Kv per joint).

Readings chosen (each a constructor argument):

* **Motors.** The report folds the DC motors into the arm (eqs 3.57-3.59): the joint sees K_t u' - D theta'
  - K_c theta and carries the rotor inertia J. ``Dynamics.mass_matrix`` already includes J (Lambda1 =
  Lambda1' + J), so with ``motors="folded"`` (the default when the robot has motors) the law adds D theta'
  + K_c theta, i.e. it inverts the whole of eq 3.59's f1 = f1' + D theta' + K_c theta, and the output is the
  voltage u' = K_t^-1 u (clipped if a limit is set). This is also right for the split arm/motor FMUs
  (design §3.4): the motor FMU turns u' into K_t u' - D theta' - K_c theta, the same joint torque.
  ``motors="none"``: the plant takes joint torque directly; no motor terms, no voltage.
* **Compliant plants.** A computed-torque law needs one actuator per coordinate (report §5.1), so for a
  compliant description the controller's model is its rigid part (:func:`rigid_part`: every spring
  removed, assumed-mode links replaced by rigid uniform rods of the same mass) evaluated at the measured
  theta, theta'; beta is not fed back. That is the paper's CTC on the flexible arm (Sec. V: the flexible
  torque components act as a disturbance). Pass a rigid description of your own to configure another model.
* **Integral action at acceleration level** (inside M): the error polynomial is s^3 + Kv s^2 + Kp s + KI.
  Note that eq 31's K_I = Kp Kv makes it (s + Kv)(s^2 + Kp): *marginally* stable (undamped oscillation at
  w = sqrt(Kp)); :meth:`CTCController.error_poles` shows it. The paper's PID-CTC results (Fig. 5, "transients
  which decay") therefore cannot come from this loop exactly; use a smaller K_I for a stable PID-CTC.

The controller never sees the true plant: it builds its own :class:`plant.dynamics.Dynamics` from the
*assumed* description passed in.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from plant.description import Body, RobotDescription
from plant.dynamics import Dynamics

from .base import Controller, ControlOutput, Measurement, Parameter, Reference
from .parameters import diag_vector

__all__ = ["CTCController", "rigid_part", "motor_mode", "model_gravity", "make_dynamics"]


# ------------------------------------------------------------------------------------- shared helpers
def motor_mode(desc: RobotDescription, motors: str | None) -> str:
    """Resolve ``motors`` (None: "folded" when the robot has motors, else "none")."""
    if motors is None:
        return "folded" if desc.has_actuators else "none"
    if motors not in ("folded", "none"):
        raise ValueError(f"motors: expected 'folded' or 'none', got {motors!r}")
    if motors == "folded" and not desc.has_actuators:
        raise ValueError(f"motors: 'folded' needs actuators, robot {desc.name!r} has none")
    return motors


def _rod(mass: float, length: float) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, CoM, centroidal inertia) of a slender uniform rod along x from 0 to length."""
    i = mass * length**2 / 12.0
    return mass, np.array([0.5 * length, 0.0, 0.0]), np.diag([0.0, i, i])


def rigid_part(desc: RobotDescription) -> RobotDescription:
    """The rigid arm a computed-torque model uses for a compliant description.

    Lumped springs are removed (:meth:`RobotDescription.rigid`: the pseudo-joints locked at beta = 0).
    ``RobotDescription.rigid`` also drops assumed-mode links *with their distributed mass*; here each one
    is replaced by a rigid uniform rod of the same mass (CoM at L/2, inertia m L^2/12 about y and z),
    combined with the link's own body, which is the rigid-body limit of the assumed-mode link (EI -> inf).
    """
    if desc.n_beta == 0:
        return desc
    links = []
    for link in desc.links:
        body = link.body
        flex = link.flexible
        if flex is not None:
            parts = [_rod(flex.mass_per_length * flex.length, flex.length)]
            if body.mass > 0.0 or np.any(np.asarray(body.inertia)):
                parts.append((body.mass, np.asarray(body.com, dtype=float), np.asarray(body.inertia, dtype=float)))
            m = sum(p[0] for p in parts)
            c = sum(p[0] * p[1] for p in parts) / m
            inertia = np.zeros((3, 3))
            for mi, ci, Ii in parts:
                d = ci - c
                inertia += Ii + mi * (float(d @ d) * np.eye(3) - np.outer(d, d))
            body = Body(mass=float(m), com=tuple(float(x) for x in c),
                        inertia=tuple(tuple(float(x) for x in row) for row in inertia))
        links.append(replace(link, body=body, joint_spring=None, springs=(), flexible=None))
    return replace(desc, links=tuple(links), name=f"{desc.name}-rigid")


def make_dynamics(desc: RobotDescription, backend: str | None = None) -> Dynamics:
    """The controller's own model; ``backend=None`` takes :class:`Dynamics`' default kernel."""
    return Dynamics(desc) if backend is None else Dynamics(desc, backend=backend)


def model_gravity(dyn: Dynamics, theta: np.ndarray) -> np.ndarray:
    """Static joint load g(theta) of a rigid model (its nonlinear effects at zero speed)."""
    return dyn.nonlinear_effects(theta, np.zeros_like(theta))


# ------------------------------------------------------------------------------------------- the law
class CTCController(Controller):
    """Computed torque u = M(theta)(theta_r'' + Kv e' + Kp e + KI z) + n(theta, theta') (+ motor terms).

    ``desc``: the controller's *assumed* robot (its rigid part is used, see the module docstring).
    ``Kp``: diagonal (vector, scalar or diagonal matrix), > 0. ``Kv``: default 2 sqrt(Kp) (eq 27).
    ``KI``: None (PD, no state), ``"eq31"`` (Kp Kv per joint) or a diagonal. ``motors``: ``"folded"``
    or ``"none"`` (default from the description). ``voltage_limit``: clip the armature voltages.
    ``backend``: the dynamics kernel of the controller's model (None: the plant package's default).

    Continuous state (only with KI): z = int (theta_r - theta) dt.
    """

    name = "ctc"

    def __init__(self, desc: RobotDescription, Kp, Kv=None, KI=None, motors: str | None = None,
                 voltage_limit=None, backend: str | None = None):
        self.description = desc
        self.model_description = rigid_part(desc)
        nt = desc.n_theta
        self.kp = diag_vector(Kp, "Kp", nt, positive=True, allow_zero=False)
        self.kv = 2.0 * np.sqrt(self.kp) if Kv is None else diag_vector(Kv, "Kv", nt, positive=True)
        if KI is None:
            self.ki = None
        elif isinstance(KI, str):
            if KI != "eq31":
                raise ValueError(f"KI: expected None, 'eq31' or gains, got {KI!r}")
            self.ki = self.kp * self.kv
        else:
            self.ki = diag_vector(KI, "KI", nt, positive=True)
        self.motors = motor_mode(desc, motors)
        self.dyn = make_dynamics(self.model_description, backend)
        Kt = self.dyn.model.Kt.copy() if self.motors == "folded" else None
        super().__init__(nt, desc.n_beta, Kt=Kt, voltage_limit=voltage_limit)
        self.parameters = {
            "Kp": Parameter(self.kp.copy(), "1/s2", "proportional gain per joint (eq 26)"),
            "Kv": Parameter(self.kv.copy(), "1/s", "derivative gain per joint (eq 27 default 2 sqrt(Kp))"),
            "KI": Parameter(None if self.ki is None else self.ki.copy(), "1/s3",
                            "integral gain per joint (eq 31: Kp Kv), None for PD"),
            "motors": Parameter(self.motors, "", "'folded': compensate D theta' + Kc theta, output K_t^-1 u"),
            "model": Parameter(self.model_description.name, "", "the controller's (rigid) model"),
            "voltage_limit": Parameter(voltage_limit, "V", "armature voltage clip (None: off)"),
        }

    @property
    def n_states(self) -> int:
        return 0 if getattr(self, "ki", None) is None else self.n_theta

    def derivative(self, t, xc, m: Measurement, r: Reference) -> np.ndarray:
        if self.ki is None:
            return np.zeros(0)
        return np.asarray(r.theta, dtype=float) - np.asarray(m.theta, dtype=float)

    def error_poles(self) -> np.ndarray:
        """Roots of the designed error polynomial per joint, shape (n_theta, 2 or 3)."""
        rows = []
        for j in range(self.n_theta):
            coeffs = [1.0, self.kv[j], self.kp[j]] + ([self.ki[j]] if self.ki is not None else [])
            rows.append(np.roots(coeffs))
        return np.array(rows)

    def speed_feedback(self, t, xc, m: Measurement, r: Reference) -> np.ndarray:
        """d u / d theta_dot of the derivative feedback, -M(theta) Kv at the sample (Controller.speed_feedback;
        a full matrix through M). The Coriolis part of n(theta, theta') and the motor terms stay in the held
        command: they are not the stiff feedback."""
        return -self.dyn.mass_matrix(np.asarray(m.theta, dtype=float)) * self.kv[None, :]

    def output(self, t, xc, m: Measurement, r: Reference) -> ControlOutput:
        theta = np.asarray(m.theta, dtype=float)
        theta_dot = np.asarray(m.theta_dot, dtype=float)
        e = np.asarray(r.theta, dtype=float) - theta
        e_dot = np.asarray(r.theta_dot, dtype=float) - theta_dot
        acc = np.asarray(r.theta_ddot, dtype=float) + self.kv * e_dot + self.kp * e
        if self.ki is not None:
            acc = acc + self.ki * xc
        M = self.dyn.mass_matrix(theta)  # includes the reflected rotor inertia J (eq 3.58)
        n = self.dyn.nonlinear_effects(theta, theta_dot)
        u = M @ acc + n
        if self.motors == "folded":
            # eq 3.59: f1 = f1' + D theta' + Kc theta must be supplied by the input too.
            u = u + self.dyn.passive_forces(theta, theta_dot, motors=True)
        return self.finish(u, acceleration_command=acc)
