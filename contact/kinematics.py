"""Constant-curvature section kinematics in θ for a section (s, R) (MODELS.md §2, §3): even helpers, p, J_θ, h, M,
n_c and the closed-form length inverse; plain floats per sample, `*_array` twins with the same arithmetic offline."""
from __future__ import annotations

import math

import numpy as np

SERIES_LIMIT = 0.5                      # bending angle T below which the helpers use their series
_SERIES_LIMIT_SQUARED = SERIES_LIMIT * SERIES_LIMIT
_HALF_SQRT3 = math.sqrt(3.0) / 2.0
COS_ALPHA = (1.0, -0.5, -0.5)           # tendon directions u_i = (cos α_i, sin α_i), α = (0, 2π/3, 4π/3)
SIN_ALPHA = (0.0, _HALF_SQRT3, -_HALF_SQRT3)

Number = float | np.ndarray          # the pure-arithmetic functions take floats or arrays alike
Jacobian = tuple[Number, Number, Number, Number, Number, Number]   # row-major 3×2: J11, J12, J21, J22, J31, J32
Vector3 = tuple[Number, Number, Number]

# Series coefficients of T^0, T^2, …, T^10 (MODELS.md §2), evaluated in T² by Horner's rule.
_C1 = (1 / 2, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800, -1 / 479001600)
_S1 = (1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880, -1 / 39916800)
_C2 = (-1 / 12, 1 / 180, -1 / 6720, 1 / 453600, -1 / 47900160, 1 / 7264857600)
_S2 = (-1 / 3, 1 / 30, -1 / 840, 1 / 45360, -1 / 3991680, 1 / 518918400)
_C3 = (1 / 90, -1 / 1680, 1 / 75600, -1 / 5987520, 1 / 726485760, -1 / 124540416000)
_S3 = (1 / 15, -1 / 210, 1 / 7560, -1 / 498960, 1 / 51891840, -1 / 7783776000)


def _poly(c: tuple[float, ...], x):
    return c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * (c[4] + x * c[5]))))


# Closed forms of (T², T, sin T, cos T, sin²(T/2)); 1 − cos T is written 2 sin²(T/2) to keep the cancellation small.
def _c1_closed(T2, T, sin_t, cos_t, hh):
    return 2.0 * hh / T2


def _s1_closed(T2, T, sin_t, cos_t, hh):
    return sin_t / T


def _c2_closed(T2, T, sin_t, cos_t, hh):
    return (T * sin_t - 4.0 * hh) / (T2 * T2)


def _s2_closed(T2, T, sin_t, cos_t, hh):
    return (T * cos_t - sin_t) / (T2 * T)


def _c3_closed(T2, T, sin_t, cos_t, hh):
    return (T2 * cos_t - 5.0 * T * sin_t + 16.0 * hh) / (T2 * T2 * T2)


def _s3_closed(T2, T, sin_t, cos_t, hh):
    return (3.0 * sin_t - T2 * sin_t - 3.0 * T * cos_t) / (T2 * T2 * T)


_HELPERS = {"c1": (_C1, _c1_closed), "s1": (_S1, _s1_closed), "c2": (_C2, _c2_closed),
            "s2": (_S2, _s2_closed), "c3": (_C3, _c3_closed), "s3": (_S3, _s3_closed)}
HELPER_NAMES = tuple(_HELPERS)
_JACOBIAN_HELPERS = ("c1", "c2", "s2")


def _trig(T2: float) -> tuple[float, float, float, float, float]:
    T = math.sqrt(T2)
    sin_half = math.sin(0.5 * T)
    return T2, T, math.sin(T), math.cos(T), sin_half * sin_half


def helpers(T2: float, names: tuple[str, ...] = HELPER_NAMES) -> tuple[float, ...]:
    """The named helpers at T² = |θ|²: series through T¹⁰ below T = 0.5, closed form above."""
    if T2 < _SERIES_LIMIT_SQUARED:
        return tuple(_poly(_HELPERS[name][0], T2) for name in names)
    args = _trig(T2)
    return tuple(_HELPERS[name][1](*args) for name in names)


def helpers_array(T2: np.ndarray, names: tuple[str, ...] = HELPER_NAMES) -> tuple[np.ndarray, ...]:
    """`helpers` over an array of T² values (the same arithmetic; numpy trigonometry)."""
    T2 = np.asarray(T2, dtype=float)
    out = tuple(np.asarray(_poly(_HELPERS[name][0], T2), dtype=float) for name in names)
    far = T2 >= _SERIES_LIMIT_SQUARED
    if np.any(far):
        T2f = T2[far]
        T = np.sqrt(T2f)
        sin_half = np.sin(0.5 * T)
        args = (T2f, T, np.sin(T), np.cos(T), sin_half * sin_half)
        for name, target in zip(names, out):
            target[far] = _HELPERS[name][1](*args)
    return out


def _jacobian_helpers(T2: float) -> tuple[float, float, float]:
    """(c1, c2, s2), unrolled for the per-sample path."""
    if T2 < _SERIES_LIMIT_SQUARED:
        return _poly(_C1, T2), _poly(_C2, T2), _poly(_S2, T2)
    args = _trig(T2)
    return _c1_closed(*args), _c2_closed(*args), _s2_closed(*args)


def section_helpers(T2: float) -> tuple[float, float, float, float]:
    """(c1, s1, c2, s2), unrolled for the per-sample path of an extensible section's frame and Jacobian."""
    if T2 < _SERIES_LIMIT_SQUARED:
        return _poly(_C1, T2), _poly(_S1, T2), _poly(_C2, T2), _poly(_S2, T2)
    args = _trig(T2)
    return _c1_closed(*args), _s1_closed(*args), _c2_closed(*args), _s2_closed(*args)


def _rate_helpers(T2: float) -> tuple[float, float, float, float]:
    """(c2, s2, c3, s3), unrolled for the per-sample path."""
    if T2 < _SERIES_LIMIT_SQUARED:
        return _poly(_C2, T2), _poly(_S2, T2), _poly(_C3, T2), _poly(_S3, T2)
    args = _trig(T2)
    return _c2_closed(*args), _s2_closed(*args), _c3_closed(*args), _s3_closed(*args)


def c1(T2: float) -> float:
    """(1 − cos T)/T²."""
    return helpers(T2, ("c1",))[0]


def s1(T2: float) -> float:
    """sin T/T."""
    return helpers(T2, ("s1",))[0]


def c2(T2: float) -> float:
    """c1′/T = (T sin T + 2 cos T − 2)/T⁴."""
    return helpers(T2, ("c2",))[0]


def s2(T2: float) -> float:
    """s1′/T = (T cos T − sin T)/T³."""
    return helpers(T2, ("s2",))[0]


def c3(T2: float) -> float:
    """c2′/T = (T² cos T − 5T sin T − 8 cos T + 8)/T⁶."""
    return helpers(T2, ("c3",))[0]


def s3(T2: float) -> float:
    """s2′/T = (−T² sin T − 3T cos T + 3 sin T)/T⁵."""
    return helpers(T2, ("s3",))[0]


# --- tip position, Jacobian, bias acceleration, inertia, unobservable direction -----------------------------------
def _position(s, tx, ty, c1_, s1_) -> Vector3:
    return s * tx * c1_, s * ty * c1_, s * s1_


def _jacobian(s, tx, ty, c1_, c2_, s2_) -> Jacobian:
    off = s * tx * ty * c2_
    return (s * (c1_ + tx * tx * c2_), off,
            off, s * (c1_ + ty * ty * c2_),
            s * tx * s2_, s * ty * s2_)


def _bias(s, tx, ty, dtx, dty, c2_, s2_, c3_, s3_) -> Vector3:
    w2 = dtx * dtx + dty * dty
    rho = tx * dtx + ty * dty
    rho2 = rho * rho
    return (s * (c2_ * (tx * w2 + 2.0 * dtx * rho) + c3_ * tx * rho2),
            s * (c2_ * (ty * w2 + 2.0 * dty * rho) + c3_ * ty * rho2),
            s * (s2_ * w2 + s3_ * rho2))


def tip_position(s: float, tx: float, ty: float) -> Vector3:
    """p(θ) = s·[θx c1, θy c1, s1] in the base frame (base tangent +z)."""
    return _position(s, tx, ty, *helpers(tx * tx + ty * ty, ("c1", "s1")))


def tip_position_array(s: float, tx: np.ndarray, ty: np.ndarray) -> Vector3:
    """`tip_position` over arrays of θ."""
    return _position(s, tx, ty, *helpers_array(tx * tx + ty * ty, ("c1", "s1")))


def jacobian(s: float, tx: float, ty: float) -> Jacobian:
    """J_θ = ∂p/∂θ (3×2, row-major)."""
    return _jacobian(s, tx, ty, *_jacobian_helpers(tx * tx + ty * ty))


def jacobian_array(s: float, tx: np.ndarray, ty: np.ndarray) -> Jacobian:
    """`jacobian` over arrays of θ."""
    return _jacobian(s, tx, ty, *helpers_array(tx * tx + ty * ty, _JACOBIAN_HELPERS))


def bias_acceleration(s: float, tx: float, ty: float, dtx: float, dty: float) -> Vector3:
    """h(θ, θ̇) with a_tip = J_θ θ̈ + h."""
    return _bias(s, tx, ty, dtx, dty, *helpers(tx * tx + ty * ty, ("c2", "s2", "c3", "s3")))


def _jacobian_rates(s, tx, ty, dtx, dty, c2_, s2_, c3_, s3_) -> tuple[Vector3, Vector3]:
    rho = tx * dtx + ty * dty
    cross = s * (c2_ * (ty * dtx + tx * dty) + c3_ * tx * ty * rho)
    along_x = (s * (c2_ * (2.0 * tx * dtx + rho) + c3_ * tx * tx * rho), cross, s * (s2_ * dtx + s3_ * tx * rho))
    along_y = (cross, s * (c2_ * (2.0 * ty * dty + rho) + c3_ * ty * ty * rho), s * (s2_ * dty + s3_ * ty * rho))
    return along_x, along_y


_RATE_HELPERS = ("c2", "s2", "c3", "s3")


def jacobian_rates(s: float, tx: float, ty: float, dtx: float, dty: float) -> tuple[Vector3, Vector3]:
    """((∂J_θ/∂θx) θ̇, (∂J_θ/∂θy) θ̇): how the tip velocity J_θ θ̇ changes with each bend component.
    Their θ̇-weighted sum is the bias acceleration h; m (J_θ θ̇)·each is ∂T/∂θ of T = ½ m |J_θ θ̇|²."""
    return _jacobian_rates(s, tx, ty, dtx, dty, *_rate_helpers(tx * tx + ty * ty))


def jacobian_rates_array(s: float, tx: np.ndarray, ty: np.ndarray, dtx: np.ndarray,
                         dty: np.ndarray) -> tuple[Vector3, Vector3]:
    """`jacobian_rates` over arrays."""
    return _jacobian_rates(s, tx, ty, dtx, dty, *helpers_array(tx * tx + ty * ty, _RATE_HELPERS))


def jacobian_times(J: Jacobian, x: Number, y: Number) -> Vector3:
    """J·(x, y): e.g. the tip velocity for x, y = θ̇."""
    return J[0] * x + J[1] * y, J[2] * x + J[3] * y, J[4] * x + J[5] * y


def jacobian_transpose_times(J: Jacobian, fx: Number, fy: Number, fz: Number) -> tuple[Number, Number]:
    """Jᵀ·f: the generalized force of a tip force f."""
    return J[0] * fx + J[2] * fy + J[4] * fz, J[1] * fx + J[3] * fy + J[5] * fz


def inertia(m: float, s: float, tx: float, ty: float) -> tuple[float, float, float]:
    """M(θ) = m J_θᵀJ_θ as (M11, M12, M22)."""
    J11, J12, J21, J22, J31, J32 = jacobian(s, tx, ty)
    return (m * (J11 * J11 + J21 * J21 + J31 * J31),
            m * (J11 * J12 + J21 * J22 + J31 * J32),
            m * (J12 * J12 + J22 * J22 + J32 * J32))


def unobservable_direction(s: float, tx: float, ty: float) -> Vector3:
    """n_c = J_θx × J_θy / |·|: the tip direction the inextensible section cannot move along."""
    J11, J12, J21, J22, J31, J32 = jacobian(s, tx, ty)
    nx, ny, nz = J21 * J32 - J31 * J22, J31 * J12 - J11 * J32, J11 * J22 - J21 * J12
    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
    return nx / norm, ny / norm, nz / norm


# --- tendon lengths (MODELS.md §3, D2) ------------------------------------------------------------------------------
def theta_from_length_changes(R: float, dL1: Number, dL2: Number, dL3: Number) -> tuple[Number, Number]:
    """θ from the length changes dL_i = L_i − s: θ = −(2/(3R)) Σ dL_i u_i (exact; floats or arrays)."""
    k = -2.0 / (3.0 * R)
    return k * (dL1 - 0.5 * (dL2 + dL3)), k * (_HALF_SQRT3 * (dL2 - dL3))


def length_changes_from_theta(R: float, tx: Number, ty: Number) -> Vector3:
    """dL_i = −R u_iᵀθ."""
    return (-R * tx,
            -R * (-0.5 * tx + _HALF_SQRT3 * ty),
            -R * (-0.5 * tx - _HALF_SQRT3 * ty))


def section_from_lengths(R: float, L1: Number, L2: Number, L3: Number) -> Vector3:
    """(s, θx, θy) of an extensible section from its three tendon/muscle lengths: s = mean L."""
    s = (L1 + L2 + L3) / 3.0
    tx, ty = theta_from_length_changes(R, L1 - s, L2 - s, L3 - s)
    return s, tx, ty


def lengths_from_section(s: float, R: float, tx: Number, ty: Number) -> Vector3:
    """L_i = s − R u_iᵀθ."""
    d1, d2, d3 = length_changes_from_theta(R, tx, ty)
    return s + d1, s + d2, s + d3


def tendon_moment(R: float, T1: Number, T2: Number, T3: Number) -> tuple[Number, Number]:
    """The generalized force of the tendon tensions, R Σ T_i u_i = R Uᵀ T [N·m] (floats or arrays)."""
    return R * (T1 - 0.5 * (T2 + T3)), R * (_HALF_SQRT3 * (T2 - T3))
