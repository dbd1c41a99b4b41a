"""The flexible two-link study re-posed (Mishra 2022 §V; issue 15 item 3): what the arm is before it is run.

* :func:`static_equilibrium` (plant.analysis, where the plant FMUs' ``static_start`` uses it too): the static
  deflection beta_s of the arm held at theta (K beta + g_beta(theta, beta) = 0 by Newton) and the joint
  torques that hold it there;
* :func:`link_frequencies`: locked-joint structural frequencies (plant.analysis.natural_frequencies) at the
  static deflection;
* :func:`tip_sag`: how far the tool point hangs below the rigid arm's tip there;
* :func:`sampled_loop_radius`: the spectral radius of the linearised sampled loop (plant linearised at the
  static equilibrium, controller linearised there by differences of its own ``output``), with the command held
  over each step of length h, or with the controller's derivative gain handed to the plant (the
  ``torque_speed_derivative`` bond: the plant integrates u_k + G (theta_dot - theta_dot_k) within its step,
  Controller.speed_feedback). A radius below 1 means the sampled loop is stable about that point.

The sampled map, one step of h with x the plant state, z the controller's integral (z' = theta_r - theta,
advanced with the measurement held)::

    x' = (A + B G Cv) x + B (u_k - G Cv x_k) over [t_k, t_k + h],   u_k = F x_k + H z_k,
    z_{k+1} = z_k - h Cp x_k

with A, B the plant's Jacobians, F = du/dx and H = du/dz of the law, Cp, Cv the rows picking theta and
theta_dot (G = 0: the command held). Its transition matrix uses the exact exponential (scipy.linalg.expm), so
the radius is that of the sampled loop itself, not of a plant integrator.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg

from controllers.base import Controller, Measurement, Reference
from plant.analysis import linearize, natural_frequencies, static_equilibrium
from plant.dynamics import Dynamics
from plant.kinematics import tip_position

__all__ = ["static_equilibrium", "link_frequencies", "tip_sag", "sampled_loop_radius", "sampled_loop_matrix",
           "desired_tips"]


def link_frequencies(dyn: Dynamics, theta, beta=None) -> np.ndarray:
    """Locked-joint structural frequencies in Hz, ascending (at ``beta``: default the static deflection)."""
    if beta is None:
        beta, _ = static_equilibrium(dyn, theta)
    omega, _ = natural_frequencies(dyn, theta, beta)
    return omega / (2.0 * np.pi)


def tip_sag(dyn: Dynamics, theta) -> float:
    """Distance (m) between the tool point of the arm sagging statically at ``theta`` and the rigid tip."""
    beta, _ = static_equilibrium(dyn, theta)
    theta = np.asarray(theta, dtype=float)
    bent = tip_position(dyn.model, np.concatenate([theta, beta]))
    straight = tip_position(dyn.model, np.concatenate([theta, np.zeros(dyn.nb)]))
    return float(np.linalg.norm(bent - straight))


def _law_jacobians(controller: Controller, x: np.ndarray, z: np.ndarray, nt: int, nb: int, theta_r: np.ndarray,
                   eps: float = 1e-7) -> tuple[np.ndarray, np.ndarray]:
    """(F, H) = (du/dx, du/dz) of the law's output at the measured state x and integral z, reference at rest."""
    r = Reference(theta_r, np.zeros(nt), np.zeros(nt))

    def u(xx, zz):
        return np.asarray(controller.output(0.0, zz, Measurement.from_state(xx, nt, nb), r).u, dtype=float)

    F = np.column_stack([(u(x + e, z) - u(x - e, z)) / (2 * eps) for e in np.eye(x.size) * eps])
    H = np.column_stack([(u(x, z + e) - u(x, z - e)) / (2 * eps) for e in np.eye(z.size) * eps]) \
        if z.size else np.zeros((nt, 0))
    return F, H


def sampled_loop_matrix(dyn: Dynamics, controller: Controller, theta, h: float, handoff: bool) -> np.ndarray:
    """Transition matrix of [x; z] over one step h of the sampled loop linearised at the static equilibrium at
    ``theta`` (module docstring). ``handoff``: the derivative gain integrated by the plant (else held)."""
    nt, nb, nq = dyn.nt, dyn.nb, dyn.nq
    theta = np.asarray(theta, dtype=float)
    beta, tau = static_equilibrium(dyn, theta)
    x = np.concatenate([theta, beta, np.zeros(nq)])
    A, B = linearize(dyn, x, u0=tau, input="torque")
    nz = controller.n_states
    r = Reference(theta, np.zeros(nt), np.zeros(nt))
    m = Measurement.from_state(x, nt, nb)
    # the integral that holds the arm there (the law is affine in z)
    z = np.zeros(nz)
    F, H = _law_jacobians(controller, x, z, nt, nb, theta)
    if nz:
        u0 = np.asarray(controller.output(0.0, z, m, r).u, dtype=float)
        z = np.linalg.lstsq(H, tau - u0, rcond=None)[0]
        F, H = _law_jacobians(controller, x, z, nt, nb, theta)
    Cp = np.zeros((nt, 2 * nq))
    Cp[:, :nt] = np.eye(nt)
    Cv = np.zeros((nt, 2 * nq))
    Cv[:, nq:nq + nt] = np.eye(nt)
    G = np.asarray(controller.speed_feedback(0.0, z, m, r), dtype=float) if handoff else np.zeros((nt, nt))
    Ac = A + B @ G @ Cv
    n = 2 * nq
    aug = np.zeros((n + nt, n + nt))
    aug[:n, :n], aug[:n, n:] = Ac, B
    E = scipy.linalg.expm(aug * h)
    Phi, Gamma = E[:n, :n], E[:n, n:]
    T = np.zeros((n + nz, n + nz))
    T[:n, :n] = Phi + Gamma @ (F - G @ Cv)
    T[:n, n:] = Gamma @ H
    T[n:, :n] = -h * Cp
    T[n:, n:] = np.eye(nz)
    return T


def sampled_loop_radius(dyn: Dynamics, controller: Controller, theta, h: float, handoff: bool) -> float:
    """Spectral radius of :func:`sampled_loop_matrix` (< 1: the linearised sampled loop is stable)."""
    return float(np.max(np.abs(np.linalg.eigvals(sampled_loop_matrix(dyn, controller, theta, h, handoff)))))


def desired_tips(prepared, reference: np.ndarray) -> np.ndarray:
    """The rigid arm's tip at each reference joint vector (rows of ``reference``): the desired eq-28 path of a
    prepared scenario's arm, against which its tip error is measured."""
    from .monolithic import reference_plant

    dyn, _, _ = reference_plant(prepared)
    pad = np.zeros(dyn.nq - reference.shape[1])
    return np.array([tip_position(dyn.model, np.concatenate([r, pad])) for r in reference])
