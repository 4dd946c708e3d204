"""The contact force vector from the joint torques (MODELS.md §4c, paper 2 eqs. 1–6 generalised): the weighted least
squares F̂ = (J_c W J_cᵀ)⁻¹ J_c W τ_ext over all four joints, on the subspace the torques observe."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

RELIABLE_CONDITION = 100.0      # MODELS.md §4c: flag any cond(J_c) above this
RANK_TOLERANCE = 1e-9           # singular values below this fraction of the largest are not observed


@dataclass(frozen=True)
class ForceEstimate:
    """A force on the robot in the base frame [N]: only its observed part when `unobservable` names an axis the
    torques cannot see (then the component along it is unknown, never a number)."""

    force: tuple[float, float, float]
    condition: float                                  # σ_max/σ_min of the weighted Jacobian on the solved subspace
    unobservable: tuple[float, float, float] | None   # unit axis the estimate says nothing about

    @property
    def reliable(self) -> bool:
        return self.condition <= RELIABLE_CONDITION

    @property
    def magnitude(self) -> float:
        return float(np.linalg.norm(self.force))


def estimate_force(jacobian: np.ndarray, external_torque: Sequence[float], weights: Sequence[float],
                   blind: Sequence[float] | None = None) -> ForceEstimate:
    """F̂ minimising Σ w_i (τ_ext,i − (J_cᵀF)_i)², with J_c the 3 × 4 point Jacobian of the contact point and
    τ_ext = τ_g(q̂) − τ_meas = J_cᵀF (MODELS.md's sign). `blind` is an axis the caller knows the torques cannot
    resolve (the upper arm's: a force along it has no lever, paper 2's F2y): the force is solved in the plane
    normal to it. Without one, a direction the torques do not see at all is found and reported the same way."""
    root = np.sqrt(np.asarray(weights, dtype=float))
    weighted = root[:, None] * np.asarray(jacobian, dtype=float).T         # W^½ J_cᵀ, 4 × 3
    torque = root * np.asarray(external_torque, dtype=float)
    basis = np.eye(3) if blind is None else _plane_normal_to(blind)
    u, sigma, vt = np.linalg.svd(weighted @ basis, full_matrices=False)
    kept = sigma > RANK_TOLERANCE * sigma[0] if sigma[0] > 0.0 else np.zeros_like(sigma, dtype=bool)
    if not kept.any():
        return ForceEstimate((0.0, 0.0, 0.0), float("inf"), _unit(blind) if blind is not None else None)
    solution = vt[kept].T @ ((u[:, kept].T @ torque) / sigma[kept])
    force = basis @ solution
    condition = float(sigma[kept][0] / sigma[kept][-1])
    unobservable = _unit(blind) if blind is not None else None
    dropped = np.flatnonzero(~kept)
    if dropped.size:
        if unobservable is not None or dropped.size > 1:
            condition = float("inf")                 # more than one direction unseen: no usable estimate
        unobservable = unobservable or tuple(float(c) for c in basis @ vt[dropped[-1]])
    return ForceEstimate(tuple(float(c) for c in force), condition, unobservable)


def _plane_normal_to(axis: Sequence[float]) -> np.ndarray:
    """An orthonormal basis (3 × 2) of the plane normal to `axis`."""
    normal = np.asarray(_unit(axis))
    helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
    first = np.cross(normal, helper)
    first /= np.linalg.norm(first)
    return np.column_stack([first, np.cross(normal, first)])


def _unit(axis: Sequence[float]) -> tuple[float, float, float]:
    vector = np.asarray(axis, dtype=float)
    norm = np.linalg.norm(vector)
    if not norm > 0.0:
        raise ValueError("estimate_force: the blind axis must not be the zero vector")
    return tuple(float(c) for c in vector / norm)
