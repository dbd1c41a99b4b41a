"""Rigid-tree dynamics in the report's Lagrange form from influence coefficients (eqs 2.27, 2.49, 3.42-3.46).

For generalized coordinates q (actual joints and pseudo-joints alike; report §3.2: "all of Chapter 2
applies with theta -> q"):

    I*(q) = sum_j m_j TG_j' TG_j + RG_j' Ig_j RG_j                                   (2.27 / 3.43)
    f(q, qd) = sum_j m_j TG_j'(qd' TH_j qd) + RG_j'[w_j x Ig_j w_j] + RG_j' Ig_j (qd' RH_j qd)
               - sum_j m_j TG_j' g                                                  (2.49 / 3.46)

with Ig_j = T_j I_j T_j' and g the gravitational acceleration (the report's g_hat = -g; Z up). These are
the tree terms only: springs, structural damping, motor damping and rotor inertia are added by
:mod:`plant.dynamics`. The Coriolis matrix of models-ch2-4.md §1.5 (the factorisation that makes
dI*/dt - 2C skew-symmetric) is :func:`coriolis_matrix`.
"""
from __future__ import annotations

import numpy as np

from .kinematics import _skews, bias_accelerations, kinematics
from .model import Data, Model


def _world_inertia(model: Model, data: Data) -> np.ndarray:
    R = data.body_R
    return R @ model.body_inertia @ R.transpose(0, 2, 1)


def mass_matrix(model: Model, data: Data, q: np.ndarray) -> np.ndarray:
    """I*(q) of the tree (no rotor inertia), eq 2.27."""
    kinematics(model, data, q)
    return _mass_matrix(model, data)


def _mass_matrix(model: Model, data: Data) -> np.ndarray:
    TG, RG = data.TG, data.RG
    data.Ig = Ig = _world_inertia(model, data)
    nq = TG.shape[2]
    # sum_b m_b TG_b' TG_b and sum_b RG_b' Ig_b RG_b as two stacked (3B x n) products
    TG2 = TG.reshape(-1, nq)
    RG2 = RG.reshape(-1, nq)
    mTG = TG * model.body_mass[:, None, None]
    M = np.dot(mTG.reshape(-1, nq).T, TG2)  # 2-D products by np.dot: less fixed cost than @
    data.IgRG = IgRG = Ig @ RG  # kept for the nonlinear effects at the same configuration
    M += np.dot(RG2.T, IgRG.reshape(-1, nq))
    data.TG2, data.RG2 = TG2, RG2
    return M


def nonlinear_effects(model: Model, data: Data, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Velocity coupling plus gravity, f = c(q, qd) + g(q) of eq 2.49 (the tree part of [f1'; f2])."""
    kinematics(model, data, q)
    data.Ig = Ig = _world_inertia(model, data)
    data.IgRG = Ig @ data.RG
    nq = model.nq
    data.TG2, data.RG2 = data.TG.reshape(-1, nq), data.RG.reshape(-1, nq)
    return _nonlinear_effects(model, data, np.asarray(qd, dtype=float))


def _nonlinear_effects(model: Model, data: Data, qd: np.ndarray) -> np.ndarray:
    """Needs data.Ig, data.IgRG = Ig RG and the (3B x nq) forms data.TG2, data.RG2 of this configuration."""
    RG, Ig, m = data.RG, data.Ig, model.body_mass
    aT, aR = bias_accelerations(model, data, qd)
    w = np.dot(data.RG2, qd).reshape(-1, 3)  # RG qd per body (RG, Ig RG are C-contiguous (b, 3, nq))
    Iw = np.dot(data.IgRG.reshape(-1, RG.shape[2]), qd).reshape(-1, 3, 1)  # Ig w
    torque = (Ig @ aR[:, :, None] + _skews(w) @ Iw)[:, :, 0]  # Ig aR + w x Ig w
    aT -= model.gravity
    aT *= m[:, None]  # force m (a - g)
    return np.dot(aT.reshape(-1), data.TG2) + np.dot(torque.reshape(-1), data.RG2)


def mass_and_nle(model: Model, data: Data, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both at one kinematics pass (what forward dynamics needs), sharing Ig RG."""
    kinematics(model, data, q)
    M = _mass_matrix(model, data)
    return M, _nonlinear_effects(model, data, np.asarray(qd, dtype=float))


def coriolis_matrix(model: Model, data: Data, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """C(q, qd) with c = C qd and dI*/dt - 2C skew-symmetric (models-ch2-4.md §1.5, [D]).

    C = sum_j m_j TG_j' dTG_j + RG_j' ([w_j]x Ig_j RG_j + Ig_j dRG_j), with (dG)_{:,i} = sum_k qd_k H_{ki}.
    """
    from .kinematics import h_functions

    kinematics(model, data, q)
    Ig = _world_inertia(model, data)
    TH, RH = h_functions(model, data)
    qd = np.asarray(qd, dtype=float)
    dTG = np.einsum("bjki,k->bji", TH, qd)
    dRG = np.einsum("bjki,k->bji", RH, qd)
    TG, RG, m = data.TG, data.RG, model.body_mass
    w = np.einsum("bic,c->bi", RG, qd)
    wx = np.zeros((len(m), 3, 3))
    wx[:, 0, 1], wx[:, 0, 2], wx[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    wx[:, 1, 0], wx[:, 2, 0], wx[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    C = np.einsum("b,bic,bid->cd", m, TG, dTG)
    C += np.einsum("bic,bij,bjk,bkd->cd", RG, wx, Ig, RG, optimize=True)
    C += np.einsum("bic,bij,bjd->cd", RG, Ig, dRG, optimize=True)
    return C


def gravity_potential(model: Model, data: Data, q: np.ndarray) -> float:
    """PE of gravity, sum_j m_j P_j . g_hat (eq 2.46) with g_hat = -gravity."""
    from .kinematics import forward_kinematics

    forward_kinematics(model, data, q)
    return float(-np.sum(model.body_mass * (data.body_x @ model.gravity)))
