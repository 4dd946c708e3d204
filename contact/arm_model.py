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


class ArmKinematics:
    """Frames, points, Jacobians and the rigid-body terms of the chain at a configuration q (link angles). The hot
    terms (gravity torques, point Jacobians, M x and the momentum observer's) run in C (`contact._arm_chain`, the
    same operations in the same order: the same doubles); `compiled=False` runs this module's Python, their
    reference (tests/test_contact_arm_chain.py holds one to the other)."""

    def __init__(self, model: ArmModel, compiled: bool = True):
        self.model = model
        half = 0.5 * math.pi
        rows = ((0.0, 0.0, 0.0), (-half, 0.0, -half), (-half, model.upper_length, -half), (-half, 0.0, 0.0))
        self._rows = tuple((math.cos(alpha), math.sin(alpha), d, offset) for alpha, d, offset in rows)
        self._bodies = ((UPPER_ARM, model.m_upper, np.array([0.0, model.com_upper, 0.0]),
                         _cylinder(model.m_upper, model.link_radius, model.upper_length)),
                        (FOREARM, model.m_fore, np.array([0.0, -model.com_fore, 0.0]),
                         _cylinder(model.m_fore, model.link_radius, model.fore_length)))
        self._gravity = np.asarray(model.g, dtype=float)
        # per link: its frame, m, the centre of mass in that frame (the gravity torques run every sample: floats)
        self._weights = tuple((frame, mass, tuple(float(c) for c in com)) for frame, mass, com, _ in self._bodies)
        self._float_bodies = tuple((frame, mass, tuple(float(c) for c in com), tuple(float(x) for x in inertia.diagonal()))
                                   for frame, mass, com, inertia in self._bodies)
        self._compiled = _compiled_chain(self._rows, self._float_bodies, model.g) if compiled else None

    def chain(self, q: Sequence[float]) -> list[tuple[tuple[float, ...], tuple[float, float, float]]]:
        """(rotation as a row-major 9-tuple, origin) of DH frames 1..4 in the base, in plain floats: the hot
        path's form (a 4 × 4 numpy product per joint costs ten times as much)."""
        rotation, origin = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0)
        out = []
        for (ca, sa, d, offset), angle in zip(self._rows, q):
            ct, st = math.cos(angle + offset), math.sin(angle + offset)
            r0, r1, r2, r3, r4, r5, r6, r7, r8 = rotation
            # the row's Rot_x(α) Rot_z(θ): columns (ct, st ca, st sa), (−st, ct ca, ct sa), (0, −sa, ca)
            a0, a1, a2, b0, b1, b2 = ct, st * ca, st * sa, -st, ct * ca, ct * sa
            rotation = (r0 * a0 + r1 * a1 + r2 * a2, r0 * b0 + r1 * b1 + r2 * b2, -r1 * sa + r2 * ca,
                        r3 * a0 + r4 * a1 + r5 * a2, r3 * b0 + r4 * b1 + r5 * b2, -r4 * sa + r5 * ca,
                        r6 * a0 + r7 * a1 + r8 * a2, r6 * b0 + r7 * b1 + r8 * b2, -r7 * sa + r8 * ca)
            if d:   # the row's translation (0, −sa d, ca d), in the previous frame
                origin = (origin[0] + d * (-r1 * sa + r2 * ca), origin[1] + d * (-r4 * sa + r5 * ca),
                          origin[2] + d * (-r7 * sa + r8 * ca))
            out.append((rotation, origin))
        return out

    def frames(self, q: Sequence[float]) -> list[np.ndarray]:
        """Base transforms (4 × 4) of DH frames 1..4."""
        out = []
        for rotation, origin in self.chain(q):
            transform = np.eye(4)
            transform[:3, :3] = np.reshape(rotation, (3, 3))
            transform[:3, 3] = origin
            out.append(transform)
        return out

    def point(self, q: Sequence[float], frame: int, local: Sequence[float]) -> np.ndarray:
        """A point given in frame `frame` (0-based), in the base frame."""
        transform = self.frames(q)[frame]
        return transform[:3, :3] @ np.asarray(local, dtype=float) + transform[:3, 3]

    def point_jacobian(self, q: Sequence[float], frame: int, local: Sequence[float],
                       frames: list[np.ndarray] | None = None) -> np.ndarray:
        """∂p/∂q (3 × 4) of a point fixed in frame `frame`: joint j moves it by z_j × (p − o_j) for j ≤ frame."""
        if frames is None and self._compiled is not None:
            return np.reshape(self._compiled.point_jacobian(q, frame, local), (3, JOINTS))
        if frames is None:              # the floats' chain: np.cross on 3-vectors costs ten times as much
            chain = self.chain(q)
            point = _transform(*chain[frame], tuple(float(c) for c in local))
            columns = [_cross((rotation[2], rotation[5], rotation[8]), _sub(point, origin))
                       for rotation, origin in chain[:frame + 1]]
            jacobian = np.zeros((3, JOINTS))
            jacobian[:, :frame + 1] = np.array(columns).T
            return jacobian
        transform = frames[frame]
        point = transform[:3, :3] @ np.asarray(local, dtype=float) + transform[:3, 3]
        jacobian = np.zeros((3, JOINTS))
        for j in range(frame + 1):
            jacobian[:, j] = np.cross(frames[j][:3, 2], point - frames[j][:3, 3])
        return jacobian

    def gravity_floats(self, q: Sequence[float]) -> Sequence[float]:
        """τ_g(q) as plain floats: the node's every-sample form of `gravity_torques` (a numpy array costs more to
        build than the C takes to compute it)."""
        if self._compiled is not None:
            return self._compiled.gravity_torques(q)
        return tuple(self.gravity_torques(q))

    def gravity_torques(self, q: Sequence[float]) -> np.ndarray:
        """τ_g(q) = ∂V/∂q = −Σ m J_comᵀ g⃗: the joint torques that hold the arm still (paper 2 eq. 8, generalised).
        Joint j's share of a link's weight m g⃗ at c is −m g⃗ · (z_j × (c − o_j))."""
        if self._compiled is not None:
            return np.array(self._compiled.gravity_torques(q))
        chain = self.chain(q)
        gx, gy, gz = self.model.g
        torque = [0.0] * JOINTS
        for frame, mass, com in self._weights:
            px, py, pz = _transform(*chain[frame], com)
            for j in range(frame + 1):
                rotation, (jx, jy, jz) = chain[j]
                zx, zy, zz = rotation[2], rotation[5], rotation[8]
                dx, dy, dz = px - jx, py - jy, pz - jz
                lever = (zy * dz - zz * dy, zz * dx - zx * dz, zx * dy - zy * dx)      # z_j × (c − o_j)
                torque[j] -= mass * (gx * lever[0] + gy * lever[1] + gz * lever[2])
        return np.array(torque)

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

    def momentum_terms(self, q: Sequence[float], rate: Sequence[float]
                       ) -> tuple[list[float], list[float], list[float]]:
        """The momentum observer's terms at (q, q̇) in floats: p = M q̇, Cᵀq̇ = ∂T/∂q and g = τ_g, without forming M
        or differencing it. Joint k turns everything beyond it about z_k through o_k, so with r = c − o_k, the link
        velocity v and rate ω, w_k = Σ_{j≤k} q̇_j z_j and u_k = Σ_{j≤k} q̇_j z_j × (c − o_j):
        ∂v/∂q_k = w_k × (z_k × r) + z_k × (v − u_k), ∂ω/∂q_k = z_k × (ω − w_k), and the world inertia turns too,
        adding (I ω)·(ω × z_k)."""
        if self._compiled is not None:
            return self._compiled.momentum_terms(q, rate)
        chain = self.chain(q)
        axes = [(rotation[2], rotation[5], rotation[8]) for rotation, _ in chain]
        origins = [origin for _, origin in chain]
        momentum, coriolis = [0.0] * JOINTS, [0.0] * JOINTS
        for frame, mass, com, inertia in self._float_bodies:
            rotation, origin = chain[frame]
            centre = _transform(rotation, origin, com)
            levers = [_cross(axes[j], _sub(centre, origins[j])) for j in range(frame + 1)]
            velocity = _sum(_scale(levers[j], rate[j]) for j in range(frame + 1))
            spin = _sum(_scale(axes[j], rate[j]) for j in range(frame + 1))
            angular = _rotate(rotation, _mul(inertia, _rotate_back(rotation, spin)))     # I_world ω
            partial_spin, partial_velocity = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
            for k in range(frame + 1):
                momentum[k] += mass * _dot(velocity, levers[k]) + _dot(angular, axes[k])
                partial_spin = _add(partial_spin, _scale(axes[k], rate[k]))           # w_k
                partial_velocity = _add(partial_velocity, _scale(levers[k], rate[k]))  # u_k
                lever = _sub(centre, origins[k])
                d_velocity = _add(_cross(partial_spin, _cross(axes[k], lever)),
                                  _cross(axes[k], _sub(velocity, partial_velocity)))
                d_spin = _cross(axes[k], _sub(spin, partial_spin))
                coriolis[k] += mass * _dot(velocity, d_velocity) + _dot(angular, d_spin) \
                    + _dot(angular, _cross(spin, axes[k]))
        return momentum, coriolis, list(self.gravity_torques(q))

    def mass_times(self, q: Sequence[float], vector: Sequence[float]) -> list[float]:
        """M(q) x in floats without forming M: Σ m J_vᵀ(J_v x) + J_ωᵀ I_world (J_ω x) (a planned acceleration's
        inertial torques, every sample of a move)."""
        if self._compiled is not None:
            return list(self._compiled.mass_times(q, vector))
        chain = self.chain(q)
        axes = [(rotation[2], rotation[5], rotation[8]) for rotation, _ in chain]
        out = [0.0] * JOINTS
        for frame, mass, com, inertia in self._float_bodies:
            rotation, origin = chain[frame]
            centre = _transform(rotation, origin, com)
            levers = [_cross(axes[j], _sub(centre, chain[j][1])) for j in range(frame + 1)]
            linear = _sum(_scale(levers[j], vector[j]) for j in range(frame + 1))
            angular = _rotate(rotation, _mul(inertia, _rotate_back(rotation, _sum(
                _scale(axes[j], vector[j]) for j in range(frame + 1)))))
            for k in range(frame + 1):
                out[k] += mass * _dot(linear, levers[k]) + _dot(angular, axes[k])
        return out


def _compiled_chain(rows, bodies, gravity):
    """The C chain of these rows and bodies; an ImportError saying how to build it when it is not built."""
    try:
        from contact._arm_chain import Chain
    except ImportError as error:
        raise ImportError("contact._arm_chain is not built: run ./dev (or pip install -e .), which compiles it, or "
                          "build ArmKinematics(model, compiled=False)") from error
    return Chain(rows, bodies, tuple(float(g) for g in gravity))


def _transform(rotation: tuple[float, ...], origin: tuple[float, float, float],
               local: tuple[float, float, float]) -> tuple[float, float, float]:
    """R local + o, in floats (R row-major)."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = rotation
    x, y, z = local
    return (origin[0] + r0 * x + r1 * y + r2 * z, origin[1] + r3 * x + r4 * y + r5 * z,
            origin[2] + r6 * x + r7 * y + r8 * z)


def _cross(a, b) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _add(a, b) -> tuple[float, float, float]:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _sub(a, b) -> tuple[float, float, float]:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _scale(a, factor: float) -> tuple[float, float, float]:
    return (a[0] * factor, a[1] * factor, a[2] * factor)


def _sum(vectors) -> tuple[float, float, float]:
    total = (0.0, 0.0, 0.0)
    for vector in vectors:
        total = _add(total, vector)
    return total


def _mul(diagonal, a) -> tuple[float, float, float]:
    """A diagonal inertia (its diagonal) times a vector."""
    return (diagonal[0] * a[0], diagonal[1] * a[1], diagonal[2] * a[2])


def _rotate(rotation, a) -> tuple[float, float, float]:
    """R a (R row-major)."""
    return (rotation[0] * a[0] + rotation[1] * a[1] + rotation[2] * a[2],
            rotation[3] * a[0] + rotation[4] * a[1] + rotation[5] * a[2],
            rotation[6] * a[0] + rotation[7] * a[1] + rotation[8] * a[2])


def _rotate_back(rotation, a) -> tuple[float, float, float]:
    """Rᵀ a."""
    return (rotation[0] * a[0] + rotation[3] * a[1] + rotation[6] * a[2],
            rotation[1] * a[0] + rotation[4] * a[1] + rotation[7] * a[2],
            rotation[2] * a[0] + rotation[5] * a[1] + rotation[8] * a[2])


def _cylinder(mass: float, radius: float, length: float) -> np.ndarray:
    """Inertia of a solid cylinder about its centre, axis along the frame's y (both links lie along ±y)."""
    transverse = mass * (3.0 * radius ** 2 + length ** 2) / 12.0
    return np.diag([transverse, 0.5 * mass * radius ** 2, transverse])
