"""Object stiffness from the link's own motion through a contact: a least-squares fit of the contact torque's line
K_c·(q − q_c) to the link-side dynamics of joint 4 over a window of the transition, so that the ringing of the joint
spring that corrupts paper 2's two-level estimate is part of the model instead of an error (docs/decisions/arm.md,
D-arm-18)."""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from contact.stiffness import (DEFAULT_MODEL, StiffnessEstimate, StiffnessModel, link_stiffness, material_class,
                               same_side_probability)


@dataclass(frozen=True)
class FitSettings:
    """When a fit is good enough to report: its relative 1σ error of K_c at most `target_error`, over a window of
    at least `min_periods` of the free link's period 2π√(M_44/K_J4) (a shorter window cannot tell the ringing from
    the contact's line)."""

    target_error: float = 0.05
    min_periods: float = 0.5

    def __post_init__(self):
        if not 0.0 < self.target_error < 1.0:
            raise ValueError(f"FitSettings: target_error = {self.target_error} must be in (0, 1)")
        if not self.min_periods > 0.0:
            raise ValueError(f"FitSettings: min_periods = {self.min_periods} must be positive")


class LinkStiffnessFit:
    """Online fit over one contact of joint `joint`, one sample at a time.

    The link obeys M q̈ = τ_J − τ_g(q) + τ_F, with τ_F = −s·K_c·(s·q_j − x_c) the object pushing back against the
    joint's sense of motion s (the Coriolis terms, under 1e-4 N·m at these speeds, are left out). Integrated twice
    from the window's start t_0, with M frozen at t_0 (the joint turns a few mrad in the window):
        s·M_j·(q(t) − q(t_0)) − ∫∫ s·(τ_J − τ_g)_j = a·t + b·t²/2 − K_c·∫∫ s·(q_j − q_j(t_0)),
    linear in K_c and in a (the link momentum at t_0, all joints) and b (the contact's offset and any sensor bias).
    Only integrals of the readings enter, so the sensors' quantisation is averaged instead of differentiated. The
    window opens at the first sample whose static contact torque (`static_torque`, s-signed: positive pressing)
    reaches τ_low from below, and starts over when it falls two LSB below τ_low. `inertia_row(q)` gives row j of the
    DUT's mass matrix."""

    def __init__(self, inertia_row: Callable[[Sequence[float]], Sequence[float]], joint: int, joint_stiffness: float,
                 model: StiffnessModel = DEFAULT_MODEL, settings: FitSettings = FitSettings(),
                 sample_time: float = 1e-3):
        if not joint_stiffness > 0.0:
            raise ValueError(f"LinkStiffnessFit: joint_stiffness = {joint_stiffness} must be positive")
        self.inertia_row, self.joint, self.joint_stiffness = inertia_row, joint, joint_stiffness
        self.model, self.settings, self.sample_time = model, settings, sample_time
        self.reset()

    def reset(self) -> None:
        """Forget the contact; the next rise through τ_low opens the next window."""
        self.estimate: StiffnessEstimate | None = None
        self.finished = False
        self._armed = False                 # a sample below τ_low has been seen: a rise can open the window
        self._close()

    def _close(self) -> None:
        self._rows: list[tuple[float, float, float, float]] = []
        self._targets: list[float] = []
        self._start: tuple | None = None

    @property
    def window(self) -> int:
        """Samples in the open window (0 when none is open)."""
        return len(self._rows)

    def update(self, t: float, link_angles: Sequence[float], link_torque: float, static_torque: float,
               sense: float, lever: float | None = None) -> StiffnessEstimate | None:
        """One sample: q̂ [rad], the joint's τ_J − τ_g(q̂) [N·m] (the measured torque less gravity, no bias or
        planned inertia removed), the s-signed static contact torque [N·m], the sense s (±1) and the skin's lever
        P_C [m] (None: the model's). Returns the estimate on the sample that makes it good enough, else None."""
        if self.finished or not (math.isfinite(t) and math.isfinite(static_torque) and math.isfinite(link_torque)
                                 and all(map(math.isfinite, link_angles))):
            return None                            # a lost sample: the trapezoids bridge it by its width
        tau_low, lsb = self.model.tau_low, self.model.torque_lsb
        if static_torque < tau_low - 2.0 * lsb or (self._start is None and static_torque < tau_low):
            self._close()
            self._armed = True
            return None
        if not self._armed:
            return None
        if self._start is None:
            self._open(t, link_angles, sense)
            self._static_start = static_torque
        self._take(t, link_angles, link_torque, sense, lever)
        self._static_rise = static_torque - self._static_start
        return self._judge()

    def best(self) -> StiffnessEstimate | None:
        """The estimate from the window so far, good enough or not (None without a resolvable, positive K_c): what
        a caller out of time reports, its confidence saying how far to trust it."""
        fit = self._solve()
        return None if fit is None else self._estimate(*fit)

    def _open(self, t: float, link_angles: Sequence[float], sense: float) -> None:
        row = [float(m) for m in self.inertia_row(link_angles)]
        period = 2.0 * math.pi * math.sqrt(row[self.joint] / self.joint_stiffness)
        self._start = (t, [float(q) for q in link_angles], row, sense, period)
        self._integrals = [0.0, 0.0, 0.0, 0.0]      # ∫ and ∫∫ of the drive, ∫ and ∫∫ of the joint's travel
        self._previous: tuple[float, float, float] | None = None
        self._lever_sum, self._lever_count = 0.0, 0

    def _take(self, t: float, link_angles: Sequence[float], link_torque: float, sense: float,
              lever: float | None) -> None:
        t0, q0, row, s, _ = self._start
        j = self.joint
        drive = s * float(link_torque)
        travel = s * (float(link_angles[j]) - q0[j])
        elapsed = t - t0
        if self._previous is not None:                        # trapezoids; a lost sample is bridged by its width
            t_prev, drive_prev, travel_prev = self._previous
            h = t - t_prev
            first_drive, _, first_travel, _ = self._integrals
            self._integrals[0] += 0.5 * h * (drive + drive_prev)
            self._integrals[1] += 0.5 * h * (first_drive + self._integrals[0])
            self._integrals[2] += 0.5 * h * (travel + travel_prev)
            self._integrals[3] += 0.5 * h * (first_travel + self._integrals[2])
        self._previous = (t, drive, travel)
        momentum = s * sum(m * (float(q) - start) for m, q, start in zip(row, link_angles, q0))
        self._rows.append((elapsed, 0.5 * elapsed * elapsed, -self._integrals[3], 1.0))
        self._targets.append(momentum - self._integrals[1])
        if lever is not None and math.isfinite(lever):
            self._lever_sum += lever
            self._lever_count += 1

    def _solve(self) -> tuple[float, float, int] | None:
        """(K_c, its relative 1σ, samples) by least squares over the window; None while it cannot be resolved."""
        samples = len(self._rows)
        if samples < 8:
            return None
        design, target = np.asarray(self._rows), np.asarray(self._targets)
        scale = np.abs(design).max(axis=0)                    # columns differ by 1e4: solve on unit columns
        scale[scale == 0.0] = 1.0
        solution, _, rank, _ = np.linalg.lstsq(design / scale, target, rcond=None)
        if rank < design.shape[1]:
            return None
        residual = target - (design / scale) @ solution
        normal = (design / scale).T @ (design / scale)
        variance = float(residual @ residual) / (samples - design.shape[1])
        stiffness = solution[2] / scale[2]
        spread = math.sqrt(max(variance * float(np.linalg.inv(normal)[2, 2]), 0.0)) / scale[2]
        if not stiffness > 0.0:
            return None
        return stiffness, spread / stiffness, samples

    def _judge(self) -> StiffnessEstimate | None:
        t0, _, _, _, period = self._start
        elapsed = self._rows[-1][0]
        if elapsed < self.settings.min_periods * period:
            return None
        fit = self._solve()
        if fit is None or fit[1] > self.settings.target_error:
            return None
        self.estimate = self._estimate(*fit)
        self.finished = True
        return self.estimate

    def _estimate(self, rotational: float, relative_error: float, samples: int) -> StiffnessEstimate:
        """The StiffnessEstimate of a fitted K_c [N·m/rad]: k_o = K_c/P_C², k_i the series of k_o and k_r. The call
        is made on k_o, whose error here is the fit's own (no series correction amplifies it)."""
        model = self.model
        lever = self._lever_sum / self._lever_count if self._lever_count else model.lever
        k_r = link_stiffness(model.joint_stiffness, lever)
        k_o = rotational / lever ** 2
        k_i = k_o * k_r / (k_o + k_r)
        material = material_class(k_i, k_r, model)
        rigid = material == "rigid"
        confidence = same_side_probability(k_o, model.safe_threshold, relative_error)
        t0 = self._start[0]
        return StiffnessEstimate(k_i, math.inf if rigid else k_o, k_r, lever,
                                 delta_tau=self._static_rise, delta_theta=self._previous[2], material=material,
                                 dangerous=rigid or k_o >= model.safe_threshold, confidence=confidence,
                                 k_i_error=relative_error * k_r / (k_o + k_r), k_o_error=relative_error,
                                 k_o_confidence=confidence, t_low=t0, t_high=t0 + self._rows[-1][0],
                                 method="link-fit")
