"""An independent statement of the arm's MODELS.md §4c equations for the physics tests: the Craig DH table as sympy
transforms, the link bodies as solid cylinders, and the Lagrangian dynamics derived from them (M from the bodies'
kinetic energy, C q̇ from M's Christoffel symbols, g from the potential), lambdified. Nothing here is shared with
fmus/arm; the FMU computes the same quantities by recursive Newton–Euler."""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import sympy as sp


@dataclass(frozen=True)
class Params:
    """MODELS.md §4c defaults, as the physics tests read them (independently of the FMU's table)."""
    m_upper: float = 1.5
    com_upper: float = 0.15
    upper_length: float = 0.30
    m_fore: float = 1.0
    com_fore: float = 0.12
    fore_length: float = 0.30
    radius: float = 0.03
    K_J: tuple = (295.0, 248.0, 106.0, 106.0)
    gravity: tuple = (9.81, 0.0, 0.0)


Q = sp.symbols("q1:5", real=True)
QD = sp.symbols("qd1:5", real=True)


def _dh(alpha, a, d, theta) -> sp.Matrix:
    """Craig's modified DH: Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d)."""
    ca, sa, ct, st = sp.cos(alpha), sp.sin(alpha), sp.cos(theta), sp.sin(theta)
    rot_x = sp.Matrix([[1, 0, 0, 0], [0, ca, -sa, 0], [0, sa, ca, 0], [0, 0, 0, 1]])
    trans_x = sp.Matrix([[1, 0, 0, a], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    rot_z = sp.Matrix([[ct, -st, 0, 0], [st, ct, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    trans_z = sp.Matrix([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, d], [0, 0, 0, 1]])
    return rot_x * trans_x * rot_z * trans_z


def frames(p: Params) -> list[sp.Matrix]:
    """Base transforms of frames 1..4 (MODELS.md §4c's table)."""
    half = sp.pi / 2
    rows = [(0, 0, 0, Q[0]), (-half, 0, 0, Q[1] - half), (-half, 0, sp.Float(p.upper_length), Q[2] - half),
            (-half, 0, 0, Q[3])]
    out, total = [], sp.eye(4)
    for row in rows:
        total = total * _dh(*row)
        out.append(total)
    return out


def _cylinder(mass: float, radius: float, length: float) -> sp.Matrix:
    transverse = mass * (3 * radius ** 2 + length ** 2) / 12
    return sp.diag(transverse, mass * radius ** 2 / 2, transverse)


def _bodies(p: Params):
    """(frame index, mass, centre of mass in the frame, inertia about it in the frame) of the two links."""
    return [(1, p.m_upper, sp.Matrix([0, p.com_upper, 0]), _cylinder(p.m_upper, p.radius, p.upper_length)),
            (3, p.m_fore, sp.Matrix([0, -p.com_fore, 0]), _cylinder(p.m_fore, p.radius, p.fore_length))]


def _angular_jacobian(rotation: sp.Matrix) -> sp.Matrix:
    """J_w with w = J_w q̇, from [w]x = (dR/dt) R^T."""
    columns = []
    for q in Q:
        skew = rotation.diff(q) * rotation.T
        columns.append(sp.Matrix([skew[2, 1], skew[0, 2], skew[1, 0]]))
    return sp.Matrix.hstack(*columns)


@functools.lru_cache(maxsize=None)
def dynamics(p: Params = Params()):
    """Numerical M(q), C(q, q̇) q̇, g(q) and the point map p(q, body, local) of the Lagrangian model."""
    T = frames(p)
    mass = sp.zeros(4, 4)
    potential = sp.Integer(0)
    gravity = sp.Matrix(p.gravity)
    for frame, m, com, inertia in _bodies(p):
        rotation, origin = T[frame][:3, :3], T[frame][:3, 3]
        position = origin + rotation * com
        J_v = position.jacobian(Q)
        J_w = _angular_jacobian(rotation)
        mass += m * J_v.T * J_v + J_w.T * (rotation * inertia * rotation.T) * J_w
        potential += -m * (gravity.T * position)[0]
    g = sp.Matrix([potential.diff(q) for q in Q])
    qd = sp.Matrix(QD)
    kinetic = (qd.T * mass * qd)[0] / 2
    # Lagrange: d/dt(∂T/∂q̇) − ∂T/∂q = M q̈ + C q̇, so C q̇ = (∂(M q̇)/∂q) q̇ − ∂T/∂q
    momentum = mass * qd
    coriolis = momentum.jacobian(Q) * qd - sp.Matrix([kinetic.diff(q) for q in Q])
    def compiled(args, expression):
        return sp.lambdify(args, expression, "numpy", cse=True)
    return (compiled([Q], mass), compiled([Q, QD], coriolis), compiled([Q], g), compiled([Q], potential),
            compiled([Q, QD], kinetic))


@functools.lru_cache(maxsize=None)
def _frame_functions(p: Params = Params()):
    return [sp.lambdify([Q], T, "numpy") for T in frames(p)]


def point(q, frame: int, local, p: Params = Params()) -> np.ndarray:
    """A point given in frame `frame` (0-based: 1 = the upper arm's frame 2, 3 = the forearm's frame 4), in the base."""
    T = np.array(_frame_functions(p)[frame](list(q)), dtype=float)
    return T[:3, :3] @ np.asarray(local, float) + T[:3, 3]


def point_jacobian(q, frame: int, local, p: Params = Params(), step: float = 1e-6) -> np.ndarray:
    """∂point/∂q by central differences of the sympy transforms (3 × 4)."""
    q = np.asarray(q, float)
    columns = []
    for i in range(4):
        dq = np.zeros(4)
        dq[i] = step
        columns.append((point(q + dq, frame, local, p) - point(q - dq, frame, local, p)) / (2 * step))
    return np.column_stack(columns)


def paper2_gravity(q, p: Params = Params()) -> tuple[float, float]:
    """Paper 2 eq. 8 (q2 = q3 = 0): (tau_g1, tau_g4)."""
    g = p.gravity[0]
    tau1 = p.m_fore * g * (p.com_fore * math.sin(q[0] + q[3]) + p.upper_length * math.sin(q[0])) + \
        p.m_upper * g * p.com_upper * math.sin(q[0])
    return tau1, p.m_fore * g * p.com_fore * math.sin(q[0] + q[3])
