"""The Ch. 5 (T3-776) readings stated, not hidden: the checks behind the regulariser delta of eq 5.60.

Report eq 5.60 (seed L2538-L2542): u3 = -(mu / eta'eta) eta, "where eta is assumed to be nonzero"; §5.8
(L2558-L2580) argues qualitatively that a P with a large nominal/vibratory ratio keeps eta away from zero.
The report gives no rule for eta = 0 (controllers-ch5.md §14 A14). The controller parameter ``eta_damping``
(delta) of :class:`controllers.lyapunov.LyapunovModifiedController` is the regularised law

    u3 = -(mu / (eta'eta + delta)) eta,        delta = 0: eq 5.60 exactly,

which is eq 5.60 wherever eta'eta >> delta and bounded (|u3| <= |mu| / (2 sqrt(delta))) where eta passes
through zero. This module holds what decides delta:

* :func:`u3_zero_linearisation`: the closed loop with u3 switched off (what a large delta does), linearised
  about a pose at rest without gravity (an equilibrium; with gravity the beta integral winds up, see
  :func:`integral_windup_rate`): Cases 1 and 2 have unstable slow modes, Case 3 none.
* :func:`routh_hurwitz_bound` and :func:`inertia_ratio`: why. With u3 = 0 and a stiff spring, each joint's
  slow loop is (1 + L/J) s^3 - Kv s^2 - Kp s + KI (L: link inertia on the joint, J: reflected rotor inertia),
  stable iff L/J < Kp Kv / KI - 1 (Routh-Hurwitz); :func:`slow_loop_roots` gives its roots.
* :func:`lyapunov_quadrature`: the running integral of e'Qe as a quadrature of the continuous reference,
  for the identity V(t) = V(0) - int_0^t e'Qe dt of claim C10 (model = plant, delta = 0, eta != 0).

Imports: numpy, plant, controllers and this room's continuous reference (harness.reference.continuous).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.base import Measurement, Reference
from controllers.lyapunov import T3776_CASE_DESIGNS, LyapunovModifiedController, t3776_case_controller
from controllers.trajectory import table_trajectory
from plant.dynamics import Dynamics
from plant.presets import preset

from .continuous import ClosedLoop

__all__ = ["HoldReference", "routh_hurwitz_bound", "slow_loop_roots", "inertia_ratio", "Linearisation",
           "u3_zero_linearisation", "integral_windup_rate", "lyapunov_quadrature", "lyapunov_value"]

U3_OFF = 1e300
"""An eta_threshold that every eta'eta stays below: the guard is always on, u3 = 0."""


class HoldReference:
    """A constant reference theta_r (zero rates): the trajectory of a loop held at a pose."""

    def __init__(self, theta):
        self.theta = np.asarray(theta, dtype=float)
        self._zero = np.zeros_like(self.theta)

    def evaluate(self, t):
        return self.theta, self._zero, self._zero


def routh_hurwitz_bound(kp: float, kv: float, ki: float) -> float:
    """The largest L/J for which (1 + L/J) s^3 - kv s^2 - kp s + ki is Hurwitz (report signs: kp, kv < 0,
    ki > 0): a3 = 1 + L/J, a2 = -kv, a1 = -kp, a0 = ki, stable iff a2 a1 > a3 a0, i.e. L/J < kp kv / ki - 1."""
    return kp * kv / ki - 1.0


def slow_loop_roots(kp: float, kv: float, ki: float, ratio: float) -> np.ndarray:
    """Roots of (1 + L/J) s^3 - kv s^2 - kp s + ki: one joint with u3 = 0 and a rigid spring.

    With u = f1 + A1^-1 u1 (C* = 0) or f1 + J (u1 - u2) (Case 1) and the spring quasi-static, the motor side
    sees its target acceleration u1 applied through J while the link's inertia L moves with it, so the
    realised acceleration is u1 / (1 + L/J)."""
    return np.roots([1.0 + ratio, -kv, -kp, ki])


def inertia_ratio(desc, q=None) -> np.ndarray:
    """L/J per joint at q (default: the preset's start pose): L the joint's diagonal of the arm's inertia
    (Lambda1', rotor excluded; for a joint spring the link side it drives), J = N^2 J_m (reflected rotor)."""
    dyn = Dynamics(desc)
    mdl = dyn.model
    nt = dyn.nt
    if q is None:
        q = np.zeros(dyn.nq)
    M = dyn.mass_matrix(q)
    J = np.asarray(mdl.armature, dtype=float)
    L = np.diag(M)[:nt] - J
    with np.errstate(divide="ignore"):
        return L / J


@dataclass
class Linearisation:
    """Eigenvalues of the closed loop's Jacobian at a pose at rest (1/s), and the slow/unstable ones."""

    case: int
    pose: np.ndarray
    eigenvalues: np.ndarray
    gravity: float

    @property
    def unstable(self) -> np.ndarray:
        ev = self.eigenvalues
        return ev[ev.real > 1e-9]

    @property
    def max_real(self) -> float:
        return float(np.max(self.eigenvalues.real))

    def slow(self, radius: float = 10.0) -> np.ndarray:
        ev = self.eigenvalues
        return np.sort_complex(ev[np.abs(ev) < radius])


def _jacobian(f, z0: np.ndarray, rel: float = 1e-6) -> np.ndarray:
    """Central differences, step rel * max(1, |z_j|) per column."""
    n = z0.size
    Jm = np.empty((n, n))
    for j in range(n):
        h = rel * max(1.0, abs(z0[j]))
        zp, zm = z0.copy(), z0.copy()
        zp[j] += h
        zm[j] -= h
        Jm[:, j] = (f(zp) - f(zm)) / (2 * h)
    return Jm


def u3_zero_linearisation(case: int, pose: str = "final", assumed_payload: float = 68.0,
                          payload: float = 91.0, improper_p: bool = False, u3: bool = False,
                          eta_damping: float = 0.0) -> Linearisation:
    """Eigenvalues of the Case ``case`` closed loop with u3 switched off (``u3=True``: on, with
    ``eta_damping``), linearised at rest at the Table 5.4 ``pose`` ("start": theta_r(0), "final":
    theta_r(t_f)) without gravity, where e = 0 is an equilibrium (beta = 0, e3 = 0). Plant: the preset with
    ``payload`` kg; controller model: ``assumed_payload`` kg (the report's 91 / 68)."""
    traj, _ = table_trajectory("t3776")
    theta = traj.evaluate(0.0 if pose == "start" else float(np.max(traj.tf)))[0]
    desc = preset(f"t3776-case{case}", payload_mass=payload, gravity=0.0)
    dyn = Dynamics(desc)
    ctrl = t3776_case_controller(case, assumed_payload=assumed_payload, improper_p=improper_p,
                                 eta_threshold=1e-12 if u3 else U3_OFF, eta_damping=eta_damping, gravity=0.0)
    loop = ClosedLoop(dyn, ctrl, HoldReference(theta))
    z0 = np.concatenate([theta, np.zeros(dyn.nb), np.zeros(dyn.nq), np.zeros(ctrl.n_states)])
    f0 = loop.rhs(0.0, z0)
    if np.max(np.abs(f0)) > 1e-9:
        raise RuntimeError(f"case {case}: the pose is not an equilibrium of the loop (|F| = {np.max(np.abs(f0)):.3g})")
    Jm = _jacobian(lambda z: loop.rhs(0.0, z), z0)
    return Linearisation(case, theta, np.linalg.eigvals(Jm), 0.0)


def integral_windup_rate(beta_static: np.ndarray) -> np.ndarray:
    """d e3_beta / dt at a static deflection: e3' = -e1 with e1_beta = beta - beta_r = beta (beta_r = 0,
    eq 5.21), so the vibratory integral states ramp at -beta_s for as long as gravity holds the springs
    deflected: no equilibrium of the full error system exists under gravity (the report's "static
    deflection values", L2704, are reached with e3_beta growing without bound)."""
    return -np.asarray(beta_static, dtype=float)


def lyapunov_value(controller: LyapunovModifiedController, t: float, x: np.ndarray, xc: np.ndarray,
                   ref: Reference) -> float:
    """V = e'Pe (eq 5.29) at a state."""
    m = Measurement.from_state(x, controller.n_theta, controller.n_beta)
    return controller.lyapunov_value(controller.error_vector(xc, m, ref))


def lyapunov_quadrature(controller: LyapunovModifiedController):
    """(quadrature, n) for :func:`harness.reference.continuous.simulate_continuous`: w' = [e'Qe] with e the
    controller's error vector at every right-hand-side call, so w(t) = int_0^t e'Qe dt to the solver's
    tolerance (claim C10: V(t) = V(0) - w(t) when the model is the plant, delta = 0 and eta != 0)."""

    def quad(t, x, xc, m, r, cmd):
        e = controller.error_vector(xc, m, r)
        return np.array([-controller.ideal_rate(e)])

    return quad, 1


def case_design(case: int) -> dict:
    """The report's design of Case ``case`` (poles, Q; controllers.lyapunov.T3776_CASE_DESIGNS)."""
    return T3776_CASE_DESIGNS[case]
