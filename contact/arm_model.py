"""The torque-sensing arm as the DUT models it (MODELS.md §4c): the Craig DH chain, points and Jacobians on its
links, gravity torques, the link-side inertia and the momentum observer's Coriolis term, all from its own preset."""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

JOINTS = 4
UPPER_ARM, FOREARM = 1, 3        # the links' frames (0-based): DH frame 2 carries the upper arm, frame 4 the forearm


@dataclass(frozen=True)
class ArmModel:
    """The arm's nominal parameters (contact/presets/arm.toml [model]); lengths in m, masses in kg."""

    m_upper: float
    com_upper: float
    upper_length: float
    m_fore: float
    com_fore: float
    fore_length: float
    link_radius: float
    K_J: tuple[float, float, float, float]          # N·m/rad, joint stiffness (harmonic drive and sensor)
    K_r: float                                      # N·m/rad, joint 4's stiffness seen by its motor encoder
    torque_lsb: tuple[float, float, float, float]   # N·m, the torque sensors' resolution (the force estimate's W)
    g: tuple[float, float, float]                   # m/s², gravity in the base frame (x0 points down)

    @property
    def sections(self) -> int:
        """The arm has no continuum sections (the preset loader's common view of a model)."""
        return 0


def _dh(alpha: float, d: float, theta: float) -> np.ndarray:
    """Craig's modified DH transform Rot_x(α) Trans_z(d) Rot_z(θ) for a row with a = 0."""
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array([[ct, -st, 0.0, 0.0],
                     [st * ca, ct * ca, -sa, -sa * d],
                     [st * sa, ct * sa, ca, ca * d],
                     [0.0, 0.0, 0.0, 1.0]])


class ArmKinematics:
    """Frames, points, Jacobians and the rigid-body terms of the chain at a configuration q (link angles)."""

    def __init__(self, model: ArmModel):
        self.model = model
        half = 0.5 * math.pi
        self._rows = ((0.0, 0.0, 0.0), (-half, 0.0, -half), (-half, model.upper_length, -half), (-half, 0.0, 0.0))
        self._bodies = ((UPPER_ARM, model.m_upper, np.array([0.0, model.com_upper, 0.0]),
                         _cylinder(model.m_upper, model.link_radius, model.upper_length)),
                        (FOREARM, model.m_fore, np.array([0.0, -model.com_fore, 0.0]),
                         _cylinder(model.m_fore, model.link_radius, model.fore_length)))
        self._gravity = np.asarray(model.g, dtype=float)

    def frames(self, q: Sequence[float]) -> list[np.ndarray]:
        """Base transforms (4 × 4) of DH frames 1..4."""
        out, total = [], np.eye(4)
        for (alpha, d, offset), angle in zip(self._rows, q):
            total = total @ _dh(alpha, d, angle + offset)
            out.append(total)
        return out

    def point(self, q: Sequence[float], frame: int, local: Sequence[float]) -> np.ndarray:
        """A point given in frame `frame` (0-based), in the base frame."""
        transform = self.frames(q)[frame]
        return transform[:3, :3] @ np.asarray(local, dtype=float) + transform[:3, 3]

    def point_jacobian(self, q: Sequence[float], frame: int, local: Sequence[float],
                       frames: list[np.ndarray] | None = None) -> np.ndarray:
        """∂p/∂q (3 × 4) of a point fixed in frame `frame`: joint j moves it by z_j × (p − o_j) for j ≤ frame."""
        frames = self.frames(q) if frames is None else frames
        transform = frames[frame]
        point = transform[:3, :3] @ np.asarray(local, dtype=float) + transform[:3, 3]
        jacobian = np.zeros((3, JOINTS))
        for j in range(frame + 1):
            jacobian[:, j] = np.cross(frames[j][:3, 2], point - frames[j][:3, 3])
        return jacobian

    def gravity_torques(self, q: Sequence[float]) -> np.ndarray:
        """τ_g(q) = ∂V/∂q = −Σ m J_comᵀ g⃗: the joint torques that hold the arm still (paper 2 eq. 8, generalised)."""
        frames = self.frames(q)
        torque = np.zeros(JOINTS)
        for frame, mass, com, _ in self._bodies:
            torque -= mass * self.point_jacobian(q, frame, com, frames).T @ self._gravity
        return torque

    def mass_matrix(self, q: Sequence[float]) -> np.ndarray:
        """M(q) = Σ m J_vᵀJ_v + J_ωᵀ (R I Rᵀ) J_ω over the two links (cylinders of radius h)."""
        frames = self.frames(q)
        mass_matrix = np.zeros((JOINTS, JOINTS))
        for frame, mass, com, inertia in self._bodies:
            linear = self.point_jacobian(q, frame, com, frames)
            angular = np.zeros((3, JOINTS))
            for j in range(frame + 1):
                angular[:, j] = frames[j][:3, 2]
            rotation = frames[frame][:3, :3]
            mass_matrix += mass * linear.T @ linear + angular.T @ (rotation @ inertia @ rotation.T) @ angular
        return mass_matrix

    def coriolis_transpose_times_rate(self, q: Sequence[float], rate: Sequence[float], step: float = 1e-6) -> np.ndarray:
        """(Cᵀ(q, q̇) q̇)_k = ½ q̇ᵀ (∂M/∂q_k) q̇ = ∂T/∂q_k, by central differences of M (MODELS.md §6)."""
        q, rate = np.asarray(q, dtype=float), np.asarray(rate, dtype=float)
        out = np.zeros(JOINTS)
        for k in range(JOINTS):
            shift = np.zeros(JOINTS)
            shift[k] = step
            change = self.mass_matrix(q + shift) - self.mass_matrix(q - shift)
            out[k] = 0.5 * rate @ change @ rate / (2.0 * step)
        return out


def _cylinder(mass: float, radius: float, length: float) -> np.ndarray:
    """Inertia of a solid cylinder about its centre, axis along the frame's y (both links lie along ±y)."""
    transverse = mass * (3.0 * radius ** 2 + length ** 2) / 12.0
    return np.diag([transverse, 0.5 * mass * radius ** 2, transverse])
