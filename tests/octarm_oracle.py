"""An independent statement of the OctArm's MODELS.md §4b equations for the physics tests: the forward kinematics by
quadrature of the backbone's tangent (scipy's rotations, not the FMU's bend helpers), the muscle and gas laws
written out from §4b, and numerical derivatives of both. Nothing here is shared with fmus/octarm."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

MUSCLE_ANGLES = np.array([0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0])
MUSCLE_DIRS = np.stack([np.cos(MUSCLE_ANGLES), np.sin(MUSCLE_ANGLES)], axis=1)
GAUSS_X, GAUSS_W = np.polynomial.legendre.leggauss(24)
GAUSS_X, GAUSS_W = 0.5 * (GAUSS_X + 1.0), 0.5 * GAUSS_W


@dataclass
class Params:
    """MODELS.md §4b defaults, as the physics tests read them (independently of the FMU's table)."""
    sections: int = 3
    mass: tuple = (0.8, 0.6, 0.5)
    offset: tuple = (0.033, 0.033, 0.033)
    in_parallel: tuple = (2, 1, 1)
    L0: float = 0.30
    braid_angle: float = math.radians(70.0)
    rest_diameter: float = 0.030
    k_m: float = 1500.0
    c_m: float = 30.0
    tau_p: float = 0.15
    gamma: float = 1.2
    p_max: float = 700e3
    p_atm: float = 101.3e3
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 9.81]))

    @property
    def fiber_length(self) -> float:
        return self.L0 / math.cos(self.braid_angle)

    @property
    def area(self) -> float:
        full = self.rest_diameter / math.sin(self.braid_angle)
        return math.pi * full * full / 4.0


def section_rotation(theta) -> np.ndarray:
    return Rotation.from_rotvec([-theta[1], theta[0], 0.0]).as_matrix()


def section_tip(s: float, theta) -> np.ndarray:
    """p(s, theta) = s * integral_0^1 Rot(xi omega) e_z d xi: the backbone's tangent, integrated."""
    tangents = [Rotation.from_rotvec([-xi * theta[1], xi * theta[0], 0.0]).as_matrix()[:, 2] for xi in GAUSS_X]
    return s * np.tensordot(GAUSS_W, np.array(tangents), axes=1)


def tips(q, sections: int) -> np.ndarray:
    """Every section tip in the base frame (sections x 3)."""
    frame, point, out = np.eye(3), np.zeros(3), []
    for j in range(sections):
        s, tx, ty = q[3 * j: 3 * j + 3]
        point = point + frame @ section_tip(s, (tx, ty))
        frame = frame @ section_rotation((tx, ty))
        out.append(point)
    return np.array(out)


def tip_velocities(q, q_dot, sections: int, eps: float = 1e-6) -> np.ndarray:
    q, q_dot = np.asarray(q, float), np.asarray(q_dot, float)
    return (tips(q + eps * q_dot, sections) - tips(q - eps * q_dot, sections)) / (2.0 * eps)


def muscle_lengths(q, p: Params) -> np.ndarray:
    """L_ij = s_j - R_j u_i . theta_j, section by section (9 values for 3 sections); linear in q, so the same map
    takes q_dot to the muscles' rates."""
    out = []
    for j in range(p.sections):
        s, tx, ty = q[3 * j: 3 * j + 3]
        out.extend(s - p.offset[j] * (MUSCLE_DIRS @ np.array([tx, ty])))
    return np.array(out)


def volume(length, p: Params):
    return p.area * length * (1.0 - (length / p.fiber_length) ** 2)


def volume_slope(length, p: Params):
    return p.area * (1.0 - 3.0 * (length / p.fiber_length) ** 2)


def muscle_force(pressure, length, rate, p: Params, in_parallel: float):
    """Chou & Hannaford extensor with bladder spring and damping, n_par muscles in parallel."""
    return in_parallel * (pressure * volume_slope(length, p) - p.k_m * (length - p.L0) - p.c_m * rate)


def generalized_muscle_force(q, q_dot, pressures, p: Params) -> np.ndarray:
    """J_QL^T f, with J_QL rows [1, -R cos a_i, -R sin a_i]."""
    lengths, rates = muscle_lengths(q, p), muscle_lengths(q_dot, p)
    out = np.zeros(3 * p.sections)
    for j in range(p.sections):
        for i in range(3):
            m = 3 * j + i
            f = muscle_force(pressures[m], lengths[m], rates[m], p, p.in_parallel[j])
            out[3 * j] += f
            out[3 * j + 1: 3 * j + 3] += -p.offset[j] * MUSCLE_DIRS[i] * f
    return out


def pressure_rates(q, q_dot, pressures, commands, p: Params) -> np.ndarray:
    lengths, rates = muscle_lengths(q, p), muscle_lengths(q_dot, p)
    gas = p.gamma * (np.asarray(pressures) + p.p_atm) * volume_slope(lengths, p) / volume(lengths, p) * rates
    return (np.asarray(commands) - np.asarray(pressures)) / p.tau_p - gas


def jacobians(q, sections: int, eps: float = 1e-6) -> np.ndarray:
    """d tip_j / d q by central differences (sections x 3 x 3 sections)."""
    q = np.asarray(q, float)
    out = np.zeros((sections, 3, 3 * sections))
    for c in range(3 * sections):
        step = np.zeros_like(q)
        step[c] = eps
        out[:, :, c] = (tips(q + step, sections) - tips(q - step, sections)) / (2.0 * eps)
    return out


def mass_matrix(q, p: Params) -> np.ndarray:
    J = jacobians(q, p.sections)
    return sum(p.mass[j] * J[j].T @ J[j] for j in range(p.sections))


def energy(q, q_dot, pressures, p: Params) -> float:
    """Kinetic + gravity + bladder springs + gas (p_abs V/(gamma-1) + p_atm V per muscle): conserved when the
    regulators are closed and nothing dissipates."""
    v = tip_velocities(q, q_dot, p.sections)
    x = tips(q, p.sections)
    kinetic = 0.5 * sum(p.mass[j] * v[j] @ v[j] for j in range(p.sections))
    potential = -sum(p.mass[j] * p.gravity @ x[j] for j in range(p.sections))
    lengths = muscle_lengths(q, p)
    stored = 0.0
    for j in range(p.sections):
        for i in range(3):
            m = 3 * j + i
            absolute = pressures[m] + p.p_atm
            vol = volume(lengths[m], p)
            stored += p.in_parallel[j] * (0.5 * p.k_m * (lengths[m] - p.L0) ** 2 + absolute * vol / (p.gamma - 1.0)
                                          + p.p_atm * vol)
    return kinetic + potential + stored


def linearised(q_eq, pressures_eq, commands, p: Params, eps: float = 1e-7) -> np.ndarray:
    """The state matrix of (q, q_dot, p) about a rest point without gravity and contact: M q_dd = Q_muscle (the
    bias term is quadratic in q_dot and drops out), p_dot as §4b."""
    n = 3 * p.sections
    M_inv = np.linalg.inv(mass_matrix(q_eq, p))

    def flow(state):
        q, q_dot, pr = state[:n], state[n:2 * n], state[2 * n:]
        accel = M_inv @ generalized_muscle_force(q, q_dot, pr, p)
        return np.concatenate([q_dot, accel, pressure_rates(q, q_dot, pr, commands, p)])

    rest = np.concatenate([q_eq, np.zeros(n), pressures_eq])
    scale = np.concatenate([np.full(2 * n, 1.0), np.full(len(pressures_eq), 1e4)])
    A = np.zeros((len(rest), len(rest)))
    for c in range(len(rest)):
        step = np.zeros_like(rest)
        step[c] = eps * scale[c]
        A[:, c] = (flow(rest + step) - flow(rest - step)) / (2.0 * step[c])
    return A
