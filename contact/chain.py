"""Kinematics of a chain of extensible constant-curvature sections, q_j = (s_j, θx_j, θy_j) from base to tip
(MODELS.md §2, §4b), in plain floats per sample: each tip's frame and position, the chained Jacobian (through the
section frames, with SO(3)'s left Jacobian for the turn a bend gives everything beyond) and its time derivative."""
from __future__ import annotations

import math
from collections.abc import Sequence

from contact.kinematics import SERIES_LIMIT, section_helpers

Matrix3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
Vector3 = tuple[float, float, float]
IDENTITY: Matrix3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

# d1 = (1 − s1)/T² = (T − sin T)/T³, the third coefficient of SO(3)'s left Jacobian: series through T¹⁰ below 0.5.
_D1 = (1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800, -1 / 6227020800)


def _d1(T2: float, s1: float) -> float:
    if T2 < SERIES_LIMIT * SERIES_LIMIT:
        c = _D1
        return c[0] + T2 * (c[1] + T2 * (c[2] + T2 * (c[3] + T2 * (c[4] + T2 * c[5]))))
    return (1.0 - s1) / T2


def _rotate(R: Matrix3, v: Sequence[float]) -> Vector3:
    (a, b, c), (d, e, f), (g, h, i) = R
    x, y, z = v
    return a * x + b * y + c * z, d * x + e * y + f * z, g * x + h * y + i * z


def _compose(A: Matrix3, B: Matrix3) -> Matrix3:
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = B
    return tuple((a0 * b00 + a1 * b10 + a2 * b20, a0 * b01 + a1 * b11 + a2 * b21, a0 * b02 + a1 * b12 + a2 * b22)
                 for a0, a1, a2 in A)  # type: ignore[return-value]


class SectionTerms:
    """One section's local quantities at (s, θ): frame (Rodrigues, ω = (−θy, θx, 0)), tip, and the local columns
    of its Jacobian: ∂p/∂s = p/s, ∂p/∂θ = J_θ, and the turns w_a = J_l(ω) ∂ω/∂θ_a."""

    __slots__ = ("rotation", "tip", "extension", "bend", "turn")

    def __init__(self, s: float, tx: float, ty: float):
        T2 = tx * tx + ty * ty
        c1, s1, c2, s2 = section_helpers(T2)
        d1 = _d1(T2, s1)
        cross = c1 * tx * ty
        self.rotation: Matrix3 = ((1.0 - c1 * tx * tx, -cross, s1 * tx),
                                  (-cross, 1.0 - c1 * ty * ty, s1 * ty),
                                  (-s1 * tx, -s1 * ty, 1.0 - c1 * T2))
        self.extension: Vector3 = (tx * c1, ty * c1, s1)
        self.tip: Vector3 = (s * tx * c1, s * ty * c1, s * s1)
        off = s * tx * ty * c2
        self.bend = ((s * (c1 + tx * tx * c2), off, s * tx * s2), (off, s * (c1 + ty * ty * c2), s * ty * s2))
        self.turn = ((-d1 * tx * ty, 1.0 - d1 * ty * ty, -c1 * ty), (-1.0 + d1 * tx * tx, d1 * tx * ty, c1 * tx))


class ChainKinematics:
    """The chain at q (3 values per section): `positions[j]`, `rotations[j]` (tip frames), and `jacobians[j]`, the
    3 × 3n Jacobian of tip j as three rows (columns of sections beyond j are 0)."""

    __slots__ = ("sections", "positions", "rotations", "jacobians")

    def __init__(self, q: Sequence[float]):
        n = len(q) // 3
        self.sections = n
        frame, point = IDENTITY, (0.0, 0.0, 0.0)
        bases, terms, positions, rotations = [], [], [], []
        for j in range(n):
            local = SectionTerms(q[3 * j], q[3 * j + 1], q[3 * j + 2])
            bases.append(frame)
            terms.append(local)
            mx, my, mz = _rotate(frame, local.tip)
            point = (point[0] + mx, point[1] + my, point[2] + mz)
            frame = _compose(frame, local.rotation)
            positions.append(point)
            rotations.append(frame)
        self.positions, self.rotations = positions, rotations
        rows = [[[0.0] * (3 * n) for _ in range(3)] for _ in range(n)]
        for k in range(n):
            base, local = bases[k], terms[k]
            ex, ey, ez = _rotate(base, local.extension)
            bx, by, bz = _rotate(base, local.bend[0])
            cx, cy, cz = _rotate(base, local.bend[1])
            ux, uy, uz = _rotate(base, local.turn[0])
            wx, wy, wz = _rotate(base, local.turn[1])
            kx, ky, kz = positions[k]
            c = 3 * k
            for j in range(k, n):
                px, py, pz = positions[j]
                lx, ly, lz = px - kx, py - ky, pz - kz
                row_x, row_y, row_z = rows[j]
                row_x[c], row_y[c], row_z[c] = ex, ey, ez
                row_x[c + 1] = bx + uy * lz - uz * ly
                row_y[c + 1] = by + uz * lx - ux * lz
                row_z[c + 1] = bz + ux * ly - uy * lx
                row_x[c + 2] = cx + wy * lz - wz * ly
                row_y[c + 2] = cy + wz * lx - wx * lz
                row_z[c + 2] = cz + wx * ly - wy * lx
        self.jacobians = rows

    def velocity(self, j: int, q_dot: Sequence[float]) -> Vector3:
        """J_j q̇: the velocity of tip j."""
        rows = self.jacobians[j]
        return tuple(sum(a * b for a, b in zip(row, q_dot)) for row in rows)  # type: ignore[return-value]

    def transpose_times(self, j: int, force: Sequence[float]) -> list[float]:
        """J_jᵀ F: the generalized force of a force F at tip j."""
        rows = self.jacobians[j]
        return [rows[0][c] * force[0] + rows[1][c] * force[1] + rows[2][c] * force[2] for c in range(len(rows[0]))]


def jacobian_rates(q: Sequence[float], q_dot: Sequence[float], step: float = 1e-6) -> list[list[list[float]]]:
    """J̇_j = dJ_j/dt along q̇, by a central difference of the chain at q ± h q̇ (h = step/|q̇|; exact to O(h²))."""
    speed = math.sqrt(sum(v * v for v in q_dot))
    n = len(q) // 3
    if speed == 0.0:
        return [[[0.0] * (3 * n) for _ in range(3)] for _ in range(n)]
    h = step / speed
    ahead = ChainKinematics([a + h * b for a, b in zip(q, q_dot)]).jacobians
    behind = ChainKinematics([a - h * b for a, b in zip(q, q_dot)]).jacobians
    return [[[(x - y) / (2.0 * h) for x, y in zip(row_a, row_b)] for row_a, row_b in zip(tip_a, tip_b)]
            for tip_a, tip_b in zip(ahead, behind)]
