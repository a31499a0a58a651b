"""
Friction in the actuators (doc/model.md §10): its parameters, its law, its regressor columns.

Each actuator i loses, on the motor side and against the motor's rotation,

    tau_f,i = F_c,i tanh(w_i / w_s) + F_v,i w_i,    w_i = G qd_i [rad/s],

F_c [N m] the Coulomb level, F_v [N m s/rad] the viscous coefficient, w_s
[rad/s] a fixed smoothing speed (configured, not identified). This module is
the only one that knows the friction's shape: its eight standard parameters
(``NAMES``, in the regressor's order), the law (``torques``), the regressor
columns (``columns``, ``regressor``), the consistency rule
(``consistency_block``: no coefficient below zero) and the robot YAML's
``actuator.friction`` node (``Friction.yaml_node``). Components are floats
(one state) or arrays.
"""

from dataclasses import dataclass, field
import math

import numpy as np

from .consistency import NonNegative

#: Actuators, each with its own Coulomb level and viscous coefficient.
ACTUATORS = 4
#: The friction's standard parameters, in the regressor's order (doc/interface.md).
NAMES = tuple(f'friction.coulomb{i}' for i in range(ACTUATORS)) + tuple(
    f'friction.viscous{i}' for i in range(ACTUATORS))
#: Default smoothing speed w_s of the Coulomb term [rad/s] (``actuator.friction.smoothing``).
DEFAULT_SMOOTHING = 1.0


def _zeros():
    arr = np.zeros(ACTUATORS)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Friction:
    """The actuators' friction: ``coulomb`` (4,) [N m], ``viscous`` (4,) [N m s/rad], w_s."""

    coulomb: np.ndarray = field(default_factory=_zeros)
    viscous: np.ndarray = field(default_factory=_zeros)
    smoothing: float = DEFAULT_SMOOTHING    # w_s [rad/s]

    @classmethod
    def from_values(cls, values, smoothing=DEFAULT_SMOOTHING):
        """Return the friction of standard parameters ``values`` (8,), in ``NAMES``' order."""
        values = np.asarray(values, dtype=float)
        coulomb, viscous = values[:ACTUATORS].copy(), values[ACTUATORS:].copy()
        coulomb.setflags(write=False)
        viscous.setflags(write=False)
        return cls(coulomb, viscous, float(smoothing))

    def __eq__(self, other):
        """Equal coefficients and smoothing speed."""
        if not isinstance(other, Friction):
            return NotImplemented
        return bool(np.array_equal(self.values(), other.values())
                    and self.smoothing == other.smoothing)

    __hash__ = None

    @property
    def present(self):
        """Whether any actuator has friction (a non-zero F_c or F_v)."""
        return bool(np.any(self.coulomb) or np.any(self.viscous))

    def values(self):
        """Return the standard parameters (8,), in ``NAMES``' order."""
        return np.concatenate([self.coulomb, self.viscous])

    def constants(self):
        """Return (F_c (4), F_v (4), 1 / w_s) as floats for ``torques``; None without friction."""
        if not self.present:
            return None
        return (tuple(map(float, self.coulomb)), tuple(map(float, self.viscous)),
                1.0 / self.smoothing)

    def yaml_node(self):
        """Return the robot YAML's ``actuator.friction`` mapping of this friction."""
        return {'coulomb': [float(v) for v in self.coulomb],
                'viscous': [float(v) for v in self.viscous],
                'smoothing': float(self.smoothing)}


def torques(constants, transmission, qd):
    """
    Friction torques [N m] of the four actuators at rates ``qd`` [m/s] (floats or arrays).

    ``constants`` = ``Friction.constants()`` (not None), ``transmission`` G [rad/m].
    """
    coulomb, viscous, inv_smoothing = constants
    tanh = math.tanh if type(qd[1]) is float else np.tanh
    out = []
    for fc, fv, rate in zip(coulomb, viscous, qd):
        speed = transmission * rate
        out.append(fc * tanh(speed * inv_smoothing) + fv * speed)
    return tuple(out)


def columns(speed, inv_smoothing):
    """Return the (Coulomb, viscous) columns of one actuator at motor speed ``speed``."""
    tanh = math.tanh if type(speed) is float else np.tanh
    return tanh(speed * inv_smoothing), speed


def regressor(speed, smoothing):
    """
    Return the friction block of Y (..., 4, 8): tau_f = block @ ``Friction.values()``.

    ``speed`` (..., 4) the motor speeds G qd [rad/s], ``smoothing`` w_s [rad/s];
    actuator i has its two columns (i and 4 + i), the rest of its row zero.
    """
    speed = np.asarray(speed, dtype=float)
    block = np.zeros(speed.shape + (len(NAMES),))
    for i in range(ACTUATORS):
        block[..., i, i], block[..., i, ACTUATORS + i] = columns(speed[..., i], 1.0 / smoothing)
    return block


def consistency_block():
    """Return the friction's block of the standard parameters (``consistency``): >= 0."""
    return NonNegative(len(NAMES))


def typical_magnitude(name, torque_rms, smoothing):
    """
    Return the magnitude of a parameter ``name`` whose nominal value is zero [SI].

    A friction of 0.1 % of the largest actuator's RMS torque ``torque_rms``
    [N m]: a Coulomb level, or (any other parameter) a coefficient times the
    smoothing speed w_s. The scale at which its column counts as excited
    (``least_squares.EXCITATION``).
    """
    return 1e-3 * torque_rms / (1.0 if name in NAMES[:ACTUATORS] else smoothing)
