"""DC-motor actuators: one motor per actuated joint (report Sec. 3.3, eqs 3.52-3.59).

Per joint j (reference ``models-ch2-4.md`` §2.4; subscripts dropped), with theta the gear-output angle, the
motor angle N theta, u' the armature voltage and v the torque delivered to the manipulator:

* armature circuit (3.52):        L di/dt + R i + K_v N theta_dot = u'
* motor-side torque balance (3.53): N J_m theta_ddot + N D_m theta_dot + N S theta + v / N = K_t i
* reduced form for L = 0 (3.54):   N^2 J_m theta_ddot + N^2 (D_m + K_v K_t / R) theta_dot + N^2 S theta + v
                                   = (K_t N / R) u'
* stacked (3.55-3.56):             J theta_ddot + D theta_dot + K_c theta + v = K_t u', with
                                   J = diag(N^2 J_m), D = diag(N^2 (D_m + K_v K_t / R)), K_c = diag(N^2 S),
                                   K_t = diag(K_t N / R)
* the controller's voltage (3.58-3.59): u = K_t u'  <=>  u' = K_t^-1 u.

Two uses, one set of constants:

1. The report's folded model (3.57-3.59): :class:`MotorBank` gives the diagonals ``J``, ``D``, ``Kc``,
   ``Kt`` of eq 3.56 that the arm adds to Lambda_1 and f_1, and ``voltage_from_torque`` (3.59).
2. The standalone motor model that becomes its own FMU (design §3.4). Its output is the joint-side torque

       tau = N K_t i - N^2 D_m theta_dot - N^2 S theta,

   i.e. eq 3.53 multiplied by N *without* the rotor-inertia term N^2 J_m theta_ddot. The rotor inertia is
   carried by the arm model as reflected inertia on theta (an "armature" term added to Lambda_1, exactly
   eq 3.58's Lambda_1 = Lambda_1' + J). Why: the motor FMU does not know theta_ddot (it would be an algebraic
   loop through the arm's inverse inertia), and the inertia belongs with the other inertias anyway.
   The arm then solves (Lambda_1' + J) theta_ddot + ... = tau, which is eq 3.54 / 3.59 exactly, so the
   split changes no physics.  For L = 0, tau = K_t u' - D theta_dot - K_c theta (eq 3.54 with the
   inertia moved to the arm), and the current is algebraic, i = (u' - K_v N theta_dot) / R.  For L > 0 the
   current is a state of the motor model, driven by eq 3.52.

The electrical damping N^2 K_v K_t / R is large (up to 1.3e5 N m s/rad for the T3-776) and makes a plain
explicit torque/speed exchange unstable (design §3.4), so the motor model also returns the derivative of its
torque with respect to speed (:meth:`MotorBank.torque_speed_derivative`) for a linear torque law.

Note on the data: an ideal, lossless electromechanical conversion has K_t = K_v in SI units, so that the
back-EMF power K_v N theta_dot i equals the converted mechanical power N K_t i theta_dot. The report's
Table 5.3 has K_t != K_v under either reading of its swapped unit labels (ambiguity A4), so these two powers
differ; the model keeps the report's equations as they are and does not enforce K_t = K_v.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from .errors import DescriptionError

# Which constraint each numeric field must satisfy (the report's constants are all physical magnitudes;
# R, K_t and N divide or scale everything, so they must be strictly positive).
_POSITIVE = ("resistance", "torque_constant", "gear_ratio")
_NONNEGATIVE = ("inertia", "damping", "back_emf_constant", "inductance", "shaft_stiffness")


def _real(where: str, value: Any) -> float:
    """``value`` as a finite float, or a DescriptionError naming ``where``."""
    if isinstance(value, (bool, np.bool_)):
        raise DescriptionError(f"{where} must be a real number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise DescriptionError(f"{where} must be a real number, got {value!r}") from None
    if not math.isfinite(x):
        raise DescriptionError(f"{where} must be finite, got {value}")
    return x


@dataclass(frozen=True)
class DCMotor:
    """Constants of one armature-controlled DC motor and its gearbox (eqs 3.52-3.53).

    ``inertia`` J_m (kg m^2) and ``damping`` D_m (N m s/rad) are on the motor side; ``resistance`` R (ohm),
    ``torque_constant`` K_t (N m/A), ``back_emf_constant`` K_v (V s/rad), ``gear_ratio`` N (motor angle =
    N theta), ``inductance`` L (H; 0 is the report's reduced form 3.54), ``shaft_stiffness`` S (N m/rad per
    motor radian, a spring to ground; the report gives none, so 0), ``voltage_limit`` (V, symmetric supply
    limit; None = unlimited). ``name`` only labels error messages.
    """

    inertia: float
    damping: float
    resistance: float
    torque_constant: float
    back_emf_constant: float
    gear_ratio: float
    inductance: float = 0.0
    shaft_stiffness: float = 0.0
    voltage_limit: float | None = None
    name: str = "motor"

    def __post_init__(self) -> None:
        # Coerce to float after checking, so a description read from TOML (ints) serializes back the same.
        for key in _POSITIVE + _NONNEGATIVE:
            where = f"{self.name}.{key}"
            raw = getattr(self, key)
            x = _real(where, raw)
            if key in _POSITIVE and x <= 0:
                raise DescriptionError(f"{where} must be > 0, got {raw}")
            if key in _NONNEGATIVE and x < 0:
                raise DescriptionError(f"{where} must be >= 0, got {raw}")
            object.__setattr__(self, key, x)
        if self.voltage_limit is not None:
            where = f"{self.name}.voltage_limit"
            x = _real(where, self.voltage_limit)
            if x <= 0:
                raise DescriptionError(f"{where} must be > 0 or None, got {self.voltage_limit}")
            object.__setattr__(self, "voltage_limit", x)

    # --- joint-side (reflected) quantities, eq 3.56 -------------------------------------------------------
    @property
    def reflected_inertia(self) -> float:
        """N^2 J_m: the rotor inertia seen at the joint (an entry of J, eq 3.56; the arm's armature)."""
        return self.gear_ratio**2 * self.inertia

    @property
    def electrical_damping(self) -> float:
        """N^2 K_v K_t / R: the back-EMF damping seen at the joint when L = 0 (part of D, eq 3.54)."""
        return self.gear_ratio**2 * self.back_emf_constant * self.torque_constant / self.resistance

    @property
    def reflected_damping(self) -> float:
        """N^2 (D_m + K_v K_t / R): an entry of D (eq 3.56).

        Exact only for L = 0: with inductance the electrical part acts through the current state, with a lag
        L/R, and is not an instantaneous damping (see :meth:`MotorBank.torque_speed_derivative`).
        """
        return self.gear_ratio**2 * self.damping + self.electrical_damping

    @property
    def reflected_stiffness(self) -> float:
        """N^2 S: an entry of K_c (eq 3.56)."""
        return self.gear_ratio**2 * self.shaft_stiffness

    @property
    def voltage_gain(self) -> float:
        """K_t N / R: joint torque per volt at standstill for L = 0 (an entry of the matrix K_t, eq 3.56)."""
        return self.torque_constant * self.gear_ratio / self.resistance

    @property
    def electrical_time_constant(self) -> float:
        """L / R (s); 0 for the reduced form."""
        return self.inductance / self.resistance


def _field_array(motors: tuple[DCMotor, ...], key: str) -> np.ndarray:
    arr = np.array([getattr(m, key) for m in motors], dtype=float)
    arr.setflags(write=False)
    return arr


class MotorBank:
    """The motors of one arm, one per actuated joint, as numpy vectors (eqs 3.52-3.56 stacked).

    Vectors follow the report's names: ``J``, ``D``, ``Kc``, ``Kt`` are the diagonals of eq 3.56. The
    per-motor constants are available under the field names of :class:`DCMotor` (``inertia``,
    ``torque_constant``, ...), so the scalar K_t (``torque_constant``) and the matrix K_t (``Kt``) do not
    clash.

    The standalone model (the motor FMU) takes the voltage u', the joint angle theta and speed theta_dot
    and a state vector holding the armature current of each motor with L > 0, in joint order (``n_states``
    entries; motors with L = 0 have an algebraic current and no state). Every method accepts arrays whose
    last axis is the joint index, so batches of points evaluate in one call.

    ``D`` is eq 3.56's damping, which includes the electrical part N^2 K_v K_t / R; it is exact for L = 0
    motors only (with L > 0 that part acts through the current state; see ``torque_speed_derivative``).
    """

    def __init__(self, motors: Iterable[DCMotor]):
        motors = tuple(motors)
        if not motors:
            raise DescriptionError("a MotorBank needs at least one motor")
        for j, m in enumerate(motors):
            if not isinstance(m, DCMotor):
                raise DescriptionError(f"motors[{j}] must be a DCMotor, got {type(m).__name__}")
        self.motors = motors
        self.inertia = _field_array(motors, "inertia")
        self.damping = _field_array(motors, "damping")
        self.resistance = _field_array(motors, "resistance")
        self.torque_constant = _field_array(motors, "torque_constant")
        self.back_emf_constant = _field_array(motors, "back_emf_constant")
        self.gear_ratio = _field_array(motors, "gear_ratio")
        self.inductance = _field_array(motors, "inductance")
        self.shaft_stiffness = _field_array(motors, "shaft_stiffness")
        limit = np.array([np.inf if m.voltage_limit is None else m.voltage_limit for m in motors])
        limit.setflags(write=False)
        self.voltage_limit = limit
        self._neg_limit = -limit
        self._neg_limit.setflags(write=False)
        self._limited = bool(np.isfinite(limit).any())  # False: clipping is the identity

        n2 = self.gear_ratio**2
        self.J = n2 * self.inertia
        self.D = n2 * (self.damping + self.back_emf_constant * self.torque_constant / self.resistance)
        self.Kc = n2 * self.shaft_stiffness
        self.Kt = self.torque_constant * self.gear_ratio / self.resistance
        # Joint-side gains of the standalone model: back-EMF volts per joint rad/s, joint torque per amp,
        # and the mechanical (non-electrical) damping and stiffness that act on theta directly.
        self._emf_gain = self.back_emf_constant * self.gear_ratio
        self._torque_gain = self.torque_constant * self.gear_ratio
        self._mech_damping = n2 * self.damping
        for arr in (self.J, self.D, self.Kc, self.Kt, self._emf_gain, self._torque_gain, self._mech_damping):
            arr.setflags(write=False)
        self.inductive = np.flatnonzero(self.inductance > 0)
        self.inductive.setflags(write=False)

    # --- sizes ---------------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.motors)

    @property
    def n(self) -> int:
        """Number of motors (actuated joints)."""
        return len(self.motors)

    @property
    def n_states(self) -> int:
        """Number of motor states: one armature current per motor with L > 0."""
        return int(self.inductive.size)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.motors)

    def __repr__(self) -> str:
        return f"MotorBank(n={self.n}, n_states={self.n_states})"

    # --- the folded model, eqs 3.56-3.59 ------------------------------------------------------------------
    def voltage_from_torque(self, u) -> np.ndarray:
        """Armature voltages u' = K_t^-1 u for a generalized joint torque u (eq 3.59); no clipping."""
        return np.asarray(u, dtype=float) / self.Kt

    def torque_from_voltage(self, voltage) -> np.ndarray:
        """Generalized input u = K_t u' of the folded model (eq 3.58); the inverse of ``voltage_from_torque``.

        This is the right-hand side of eq 3.55, not the torque the motor delivers: that is
        u - D theta_dot - K_c theta for L = 0 (:meth:`torque`). No clipping.
        """
        return self.Kt * np.asarray(voltage, dtype=float)

    # --- the standalone motor model ------------------------------------------------------------------------
    def clip_voltage(self, voltage) -> np.ndarray:
        """The voltage the motor actually receives: u' clipped to +-voltage_limit (no-op where unlimited)."""
        voltage = np.asarray(voltage, dtype=float)
        if not self._limited:  # clip to +-inf returns every value (NaN included) unchanged
            return voltage.copy()
        return np.clip(voltage, self._neg_limit, self.voltage_limit)

    def initial_state(self, voltage=None, theta_dot=None) -> np.ndarray:
        """Initial armature currents of the L > 0 motors.

        Zeros by default; given ``voltage`` and ``theta_dot``, the steady current (di/dt = 0 in eq 3.52),
        which starts the motor on the same current as its L = 0 reduction.
        """
        if voltage is None and theta_dot is None:
            return np.zeros(self.n_states)
        voltage = np.zeros(self.n) if voltage is None else voltage
        theta_dot = np.zeros(self.n) if theta_dot is None else theta_dot
        steady = self._emf_drive(voltage, theta_dot) / self.resistance
        return np.array(steady[..., self.inductive], dtype=float)

    def current(self, voltage, theta_dot, state=None) -> np.ndarray:
        """Armature current i of every motor.

        L = 0: algebraic, i = (u' - K_v N theta_dot) / R (eq 3.52 with L = 0); L > 0: the state entry.
        """
        i = self._emf_drive(voltage, theta_dot) / self.resistance
        if self.n_states:
            x = self._check_state(state)
            i = np.array(np.broadcast_to(i, np.broadcast_shapes(i.shape, x.shape[:-1] + (self.n,))))
            i[..., self.inductive] = x
        return i

    def torque(self, voltage, theta, theta_dot, state=None) -> np.ndarray:
        """Joint-side torque delivered to the arm, tau = N K_t i - N^2 D_m theta_dot - N^2 S theta.

        Eq 3.53 times N, without the rotor inertia N^2 J_m theta_ddot: the arm carries that as reflected
        inertia (``J``) on theta, so (Lambda_1' + J) theta_ddot + ... = tau reproduces eq 3.54/3.59 exactly.
        """
        i = self.current(voltage, theta_dot, state)
        return (self._torque_gain * i
                - self._mech_damping * np.asarray(theta_dot, dtype=float)
                - self.Kc * np.asarray(theta, dtype=float))

    def current_and_torque(self, voltage, theta, theta_dot, state=None) -> tuple[np.ndarray, np.ndarray]:
        """(:meth:`current`, :meth:`torque`) from one evaluation of the current (what the motor FMU outputs)."""
        i = self.current(voltage, theta_dot, state)
        return i, (self._torque_gain * i
                   - self._mech_damping * np.asarray(theta_dot, dtype=float)
                   - self.Kc * np.asarray(theta, dtype=float))

    def state_derivative(self, voltage, theta_dot, state=None) -> np.ndarray:
        """di/dt = (u' - R i - K_v N theta_dot) / L for the L > 0 motors (eq 3.52); empty if none."""
        x = self._check_state(state)
        if not self.n_states:
            return x
        k = self.inductive
        drive = self._emf_drive(voltage, theta_dot)[..., k]
        return (drive - self.resistance[k] * x) / self.inductance[k]

    def torque_speed_derivative(self, interval: float = 0.0) -> np.ndarray:
        """d tau / d theta_dot, per joint, for the linear torque law of the motor/arm coupling (design §3.4).

        The model is linear in theta_dot, so the derivative does not depend on the operating point.
        L = 0: -N^2 (D_m + K_v K_t / R) = -D (eq 3.56), the whole electrical damping acts at once.
        L > 0, ``interval`` = 0: -N^2 D_m, the instantaneous value with the current state held.
        L > 0, ``interval`` = h > 0: the sensitivity of the torque at the end of a step of length h to a speed
        held over that step, from the exact solution of eq 3.52,
        -N^2 D_m - N^2 K_v K_t / R (1 - exp(-h R / L)); it tends to the L = 0 value as h R / L grows, which
        is what a plant coupled over a communication step much longer than L/R must see.
        """
        if interval < 0 or not math.isfinite(interval):
            raise ValueError(f"interval must be finite and >= 0, got {interval}")
        electrical = self.D - self._mech_damping
        fraction = np.ones(self.n)
        k = self.inductive
        fraction[k] = -np.expm1(-interval * self.resistance[k] / self.inductance[k])
        return -self._mech_damping - electrical * fraction

    def torque_voltage_derivative(self, voltage, interval: float = 0.0) -> np.ndarray:
        """d tau / d u' per joint at the voltage ``voltage``: N K_t / R (eq 3.52 with L = 0; for L > 0 the
        end-of-step sensitivity over ``interval``, times 1 - exp(-h R / L), as in
        :meth:`torque_speed_derivative`), 0 where the voltage is clipped. It carries a controller's
        d u' / d theta_dot through the motor to the plant (the derivative hand-off, design §3.4)."""
        if interval < 0 or not math.isfinite(interval):
            raise ValueError(f"interval must be finite and >= 0, got {interval}")
        fraction = np.ones(self.n)
        k = self.inductive
        fraction[k] = -np.expm1(-interval * self.resistance[k] / self.inductance[k])
        gain = self._torque_gain / self.resistance * fraction
        if self._limited:
            v = np.asarray(voltage, dtype=float)
            gain = np.where((v >= self.voltage_limit) | (v <= self._neg_limit), 0.0, gain)
        return gain

    def torque_angle_derivative(self) -> np.ndarray:
        """d tau / d theta = -N^2 S = -K_c (eq 3.56)."""
        return -self.Kc

    # --- helpers -------------------------------------------------------------------------------------------
    def _emf_drive(self, voltage, theta_dot) -> np.ndarray:
        """u' - K_v N theta_dot with the clipped voltage: what drives the armature current (eq 3.52)."""
        return self.clip_voltage(voltage) - self._emf_gain * np.asarray(theta_dot, dtype=float)

    def _check_state(self, state) -> np.ndarray:
        if state is None:
            if self.n_states:
                raise ValueError(f"{self!r} has {self.n_states} current state(s); pass state")
            return np.zeros(0)
        x = np.asarray(state, dtype=float)
        if x.ndim == 0 or x.shape[-1] != self.n_states:
            raise ValueError(f"motor state must have {self.n_states} entries on its last axis, got shape {x.shape}")
        return x

