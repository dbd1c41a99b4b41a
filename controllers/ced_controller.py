"""The coupled-error-dynamics (CED) modal controller of Mishra (2022), paper §III, as a Controller.

Seed ``000_ea01299f2bb72db6.txt``; reference note ``ced-modal-2link.md`` sections 3-6. Gains come from
:mod:`controllers.ced` (eqs 10-25, 31); this module only applies them:

    u = tau = Kv theta_e' + Kp theta_e  [+ KI z]  [+ feed-forward],   theta_e = theta_d - theta (eq 2, 8),
    z' = theta_e                                                         (PID variant, K_I of eq 31)

Kp and Kv are the full 2 x 2 CED matrices (Kp_12 = G_e12, Kv from Rayleigh damping, eq 25), computed from
the robot and the trajectory at a representative point: by default the mid-trajectory state t_f / 2 (the
point eq 30 was evaluated at) and the error bound theta_2e (Table 3: 0 or 0.1 rad).

Readings chosen:

* **Feed-forward.** Eq 6b defines tau_d = IF_d + N_d + G_d, the torque of the desired motion (inverse
  dynamics along the trajectory), and eq 7 writes tau_d - tau = M_e theta_e'' - C_e theta_e' - G_e theta_e.
  Eq 8 sets tau = Kv theta_e' + Kp theta_e *alone*, and eq 9 keeps tau_d as the forcing on the right-hand
  side (M_e theta_e'' + (Kv - C_e) theta_e' + (Kp - G_e) theta_e = tau_d; eq 19 projects it on the modes).
  Fig. 6's "model-based portion" is the manipulator itself. So the paper applies **no** feed-forward:
  ``feedforward="none"`` (default) reproduces it, and with PD gains the arm then lags by roughly
  (Kp - G_e)^-1 tau_d (gravity mostly, ~0.3 deg on joint 1), which the PID variant removes.
  ``"inverse_dynamics"`` adds tau_d computed exactly from the controller's (rigid) model at
  (theta_d, theta_d', theta_d''), which makes eq 9 homogeneous (eq 6b's IF_d keeps only the constant part of
  M, an inconsistency with eq 4b; the exact inverse dynamics is used instead); ``"gravity"`` adds G(theta_d).
* **Convention** of the frozen coefficients: ``"paper"`` = G_e without the factor g and the printed Coriolis
  Jacobian (reproduces Table 3); ``"physical"`` = G_e with g and the Coriolis terms of the same mass model
  (Christoffel symbols), consistent with the plant. ``coriolis=`` overrides the Coriolis choice alone.
* **Parameters** L1, L2, m1, m2, mh2, Ih1, Ih2, Mp, g are read from the assumed description
  (:func:`twolink_params_from_description`): point masses at the link ends (eq 1a), hub inertias as rotor
  inertias, assumed-mode links lumped at their tips as eq 1a lumps m1, m2 (the paper designs the flexible arm
  with Table-1 parameters). ``params=`` overrides them.
* With motors the output is the voltage K_t^-1 u (the twolink presets have ideal motors, K_t = 1).
"""
from __future__ import annotations

import numpy as np

from plant.description import RobotDescription

from .base import Controller, ControlOutput, Measurement, Parameter, Reference
from .ced import CEDDesign, ced_gains, ced_matrices_twolink, twolink_params
from .ctc import make_dynamics, model_gravity, motor_mode, rigid_part
from .pid import desc_kt
from .trajectory import Quintic, table_trajectory

__all__ = ["CEDController", "twolink_params_from_description"]

_FEEDFORWARD = ("none", "inverse_dynamics", "gravity")
_CONVENTIONS = {"paper": (False, "paper"), "physical": (True, "standard")}


def _close(a, b, tol=1e-12) -> bool:
    return bool(np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), atol=tol, rtol=0.0))


def twolink_params_from_description(desc: RobotDescription) -> dict[str, float]:
    """The eq-1a parameters (L1, L2, m1, m2, Ih1, Ih2, Mp, mh2, g) of a planar 2R description.

    Accepted structure (the ``twolink-rigid`` / ``twolink-flexible`` presets): two revolute joints about z,
    joint 2 placed at (L1, 0, 0) without rotation, gravity along -y (or zero); each link's mass is a point
    at its distal end (CoM (L, 0, 0)) or, for link 2, at its origin (the hub mass mh2), with no rotational
    body inertia; hub inertias are the motors' reflected inertias; the payload a point mass at the tip; an
    assumed-mode link counts with its whole mass at its tip. m1 and mh2 enter eq 1a only as m1 + mh2, so a
    point mass at joint 2 carried by link 1 is reported in m1. Anything else raises ValueError naming it.
    """
    where = f"CED two-link parameters of {desc.name!r}"
    if desc.n_theta != 2:
        raise ValueError(f"{where}: needs 2 joints (paper eq 1), got {desc.n_theta}")
    l1, l2 = desc.links
    for j, link in enumerate(desc.links):
        if link.joint_type != "R" or not _close(link.axis, (0, 0, 1)):
            raise ValueError(f"{where}: links[{j}] must be a revolute joint about z")
        if not _close(link.placement_rotation, np.eye(3)):
            raise ValueError(f"{where}: links[{j}].placement_rotation must be the identity (planar arm)")
        if link.joint_spring is not None or link.springs:
            raise ValueError(f"{where}: links[{j}] has lumped springs; eq 1a has none")
        if np.any(np.asarray(link.body.inertia)):
            raise ValueError(f"{where}: links[{j}].body.inertia must be 0 (eq 1a: point masses; hub inertias "
                             f"as motor rotor inertia, preset option hub_inertia='armature')")
    if not _close(l1.placement_translation, (0, 0, 0)):
        raise ValueError(f"{where}: links[0].placement_translation must be 0")
    pt = np.asarray(l2.placement_translation, dtype=float)
    if not (pt[0] > 0 and _close(pt[1:], (0, 0))):
        raise ValueError(f"{where}: links[1].placement_translation must be (L1, 0, 0)")
    L1 = float(pt[0])
    L2 = float(l2.flexible.length if l2.flexible is not None else l2.tip[0])
    if l2.flexible is None and not _close(l2.tip, (L2, 0, 0)):
        raise ValueError(f"{where}: links[1].tip must be (L2, 0, 0)")

    def point_mass(link, j, L, origin_ok):
        b = link.body
        if b.mass == 0.0:
            return 0.0, 0.0
        if _close(b.com, (L, 0, 0)):
            return b.mass, 0.0
        if origin_ok and _close(b.com, (0, 0, 0)):
            return 0.0, b.mass
        raise ValueError(f"{where}: links[{j}].body must be a point mass at (L, 0, 0)"
                         f"{' or at the joint' if origin_ok else ''} (eq 1a), CoM is {b.com}")

    m1_tip, _ = point_mass(l1, 0, L1, False)
    m2_tip, mh2 = point_mass(l2, 1, L2, True)
    if l1.flexible is not None:
        if not _close(l1.flexible.length, L1):
            raise ValueError(f"{where}: links[0].flexible.length must equal L1 = {L1}")
        m1_tip += l1.flexible.mass_per_length * l1.flexible.length
    if l2.flexible is not None:
        m2_tip += l2.flexible.mass_per_length * l2.flexible.length
    Mp = 0.0
    if desc.payload is not None:
        if not _close(desc.payload.com, (0, 0, 0)) or np.any(np.asarray(desc.payload.inertia)):
            raise ValueError(f"{where}: the payload must be a point mass at the tip (eq 1a)")
        Mp = float(desc.payload.mass)
    g = np.asarray(desc.gravity, dtype=float)
    if not (_close(g[[0, 2]], (0, 0)) and g[1] <= 0):
        raise ValueError(f"{where}: gravity must point along -y (vertical X-Y plane), got {desc.gravity}")
    if desc.has_actuators and desc.rotor_inertia:
        Ih1, Ih2 = (float(m.reflected_inertia) for m in desc.motors)
    else:
        Ih1 = Ih2 = 0.0
    return twolink_params(L1=L1, L2=L2, m1=m1_tip, m2=m2_tip, Ih1=Ih1, Ih2=Ih2, Mp=Mp, mh2=mh2, g=-float(g[1]))


class CEDController(Controller):
    """CED modal PD/PID control u = Kv theta_e' + Kp theta_e (+ KI z) (+ feed-forward), paper eq 8, 31.

    ``desc``: the assumed two-link robot (source of the eq-1a parameters unless ``params`` is given, and of
    the model for the feed-forward). ``trajectory``: the :class:`Quintic` of the task (default: the paper's
    Table 2); ``t_design``: design time on it (default t_final / 2); ``design_point``: explicit
    (theta_d, theta_d_dot) in rad, rad/s instead. ``Kp_diag``: chosen diagonal of Kp (Table 3: 289, 121;
    Table 4: 324, 144). ``theta_2e``: error bound (rad). ``convention``: ``"paper"`` or ``"physical"``;
    ``coriolis``: override (``"paper"``/``"standard"``). ``pid``: add K_I (eq 31, ``ki_mode`` of
    :func:`controllers.design.integral_gains_eq31`). ``offdiag``: ``"22a"`` (eq 25, default) or ``"22b"``.
    ``feedforward``: ``"none"`` (paper), ``"inverse_dynamics"`` or ``"gravity"``.

    The design result is kept in ``self.design`` (:class:`controllers.ced.CEDDesign`), the frozen
    coefficients in ``self.M_e, self.C_e, self.G_e``. Continuous state (PID): z = int theta_e dt.
    """

    name = "ced"

    def __init__(self, desc: RobotDescription, trajectory: Quintic | None = None, Kp_diag=(289.0, 121.0),
                 theta_2e: float = 0.0, convention: str = "paper", coriolis: str | None = None,
                 t_design: float | None = None, design_point=None, pid: bool = False,
                 ki_mode: str = "diagonal", offdiag: str = "22a", feedforward: str = "none",
                 params: dict | None = None, motors: str | None = None, voltage_limit=None,
                 backend: str | None = None):
        if convention not in _CONVENTIONS:
            raise ValueError(f"convention: expected 'paper' or 'physical', got {convention!r}")
        if feedforward not in _FEEDFORWARD:
            raise ValueError(f"feedforward: expected one of {_FEEDFORWARD}, got {feedforward!r}")
        include_g, default_coriolis = _CONVENTIONS[convention]
        coriolis = default_coriolis if coriolis is None else coriolis
        self.description = desc
        self.params = twolink_params(params) if params is not None else twolink_params_from_description(desc)
        if design_point is not None:
            theta_d, theta_d_dot = (np.asarray(x, dtype=float) for x in design_point)
            self.t_design = None
        else:
            if trajectory is None:
                trajectory, _ = table_trajectory("twolink")
            if not isinstance(trajectory, Quintic):
                raise ValueError("trajectory: expected a controllers.trajectory.Quintic")
            self.t_design = 0.5 * trajectory.t_final if t_design is None else float(t_design)
            theta_d, theta_d_dot, _ = trajectory.evaluate(self.t_design)
        self.theta_design = np.asarray(theta_d, dtype=float)
        self.theta_dot_design = np.asarray(theta_d_dot, dtype=float)
        self.theta_2e = float(theta_2e)
        self.convention, self.coriolis = convention, coriolis
        self.M_e, self.C_e, self.G_e = ced_matrices_twolink(
            self.params, self.theta_design, self.theta_dot_design, self.theta_2e,
            include_g=include_g, coriolis=coriolis)
        self.design: CEDDesign = ced_gains(self.M_e, self.C_e, self.G_e, Kp_diag, offdiag=offdiag,
                                           pid=pid, ki_mode=ki_mode)
        self.Kp = self.design.Kp.copy()
        self.Kv = self.design.Kv.copy()
        self.KI = None if self.design.KI is None else self.design.KI.copy()
        self.feedforward = feedforward
        self._backend = backend
        self.motors = motor_mode(desc, motors)
        self.dyn = make_dynamics(rigid_part(desc), backend) if feedforward != "none" else None
        Kt = desc_kt(desc) if self.motors == "folded" else None
        super().__init__(desc.n_theta, desc.n_beta, Kt=Kt, voltage_limit=voltage_limit)
        self.parameters = {
            "Kp": Parameter(self.Kp.copy(), "N.m/rad", "CED proportional gain matrix (eqs 12-13)"),
            "Kv": Parameter(self.Kv.copy(), "N.m.s/rad", "CED derivative gain matrix (eqs 24-25)"),
            "KI": Parameter(None if self.KI is None else self.KI.copy(), "N.m/(rad.s)",
                            "integral gain (eq 31), None for PD"),
            "theta_2e": Parameter(self.theta_2e, "rad", "error bound the gains were designed for"),
            "t_design": Parameter(self.t_design, "s", "representative trajectory time of the design"),
            "convention": Parameter(convention, "", "'paper': G_e without g (Table 3); 'physical': with g"),
            "coriolis": Parameter(coriolis, "", "Coriolis Jacobian of C_e: 'paper' or 'standard'"),
            "feedforward": Parameter(feedforward, "", "'none' (paper eqs 8-9), 'inverse_dynamics', 'gravity'"),
            "voltage_limit": Parameter(voltage_limit, "V", "armature voltage clip (None: off)"),
        }

    @property
    def n_states(self) -> int:
        return 0 if getattr(self, "KI", None) is None else self.n_theta

    def derivative(self, t, xc, m: Measurement, r: Reference) -> np.ndarray:
        if self.KI is None:
            return np.zeros(0)
        return np.asarray(r.theta, dtype=float) - np.asarray(m.theta, dtype=float)

    def speed_feedback(self, t, xc, m: Measurement, r: Reference) -> np.ndarray:
        """d u / d theta_dot = -Kv, the full CED derivative matrix (eq 8; Controller.speed_feedback)."""
        return -self.Kv

    def desired_torque(self, r: Reference) -> np.ndarray:
        """tau_d of eq 6b from the controller's model: inverse dynamics at the reference (exact form)."""
        dyn = self.dyn if self.dyn is not None else make_dynamics(rigid_part(self.description), self._backend)
        th, thd, thdd = (np.asarray(x, dtype=float) for x in (r.theta, r.theta_dot, r.theta_ddot))
        return dyn.inverse_dynamics(th, thd, thdd, motors=self.motors == "folded")

    def output(self, t, xc, m: Measurement, r: Reference) -> ControlOutput:
        e = np.asarray(r.theta, dtype=float) - np.asarray(m.theta, dtype=float)
        e_dot = np.asarray(r.theta_dot, dtype=float) - np.asarray(m.theta_dot, dtype=float)
        u = self.Kv @ e_dot + self.Kp @ e  # eq 8
        if self.KI is not None:
            u = u + self.KI @ xc
        if self.feedforward == "inverse_dynamics":
            u = u + self.desired_torque(r)
        elif self.feedforward == "gravity":
            th = np.asarray(r.theta, dtype=float)
            u = u + model_gravity(self.dyn, th)
            if self.motors == "folded":
                u = u + self.dyn.model.Kc * th
        return self.finish(u)
