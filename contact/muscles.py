"""The DUT's model of a pneumatic continuum arm (MODELS.md §3, §4b, §6): muscle lengths and forces, the per-sample
estimate of every section from its string encoders, inverse statics into pressures, and the OctArm's own
detectors (finding lost pressures, its momentum observer). Every number comes from the DUT's preset, none from
the plant."""
from __future__ import annotations

import math
from collections.abc import Sequence

from contact.chain import ChainKinematics
from contact.detectors import NAN, NAN3, Detector, ResidualFilter, register_detector
from contact.estimation import LowPassTrack, SampleClock, SampledEstimator
from contact.kinematics import COS_ALPHA, SIN_ALPHA, section_from_lengths
from contact.presets import OctArmModel, Preset

MUSCLES = 3                                   # groups per section, at α = 0, 2π/3, 4π/3
DIRECTIONS = tuple(zip(COS_ALPHA, SIN_ALPHA))


def muscle_lengths(model: OctArmModel, q: Sequence[float]) -> list[float]:
    """L_ij = s_j − R_j u_i·θ_j, section by section (MODELS.md §3, D2); linear in q, so the same map takes q̇ to
    the muscles' rates (`muscle_rates`)."""
    out = []
    for j, R in enumerate(model.R):
        s, tx, ty = q[3 * j], q[3 * j + 1], q[3 * j + 2]
        out.extend(s - R * (ux * tx + uy * ty) for ux, uy in DIRECTIONS)
    return out


def muscle_rates(model: OctArmModel, q_dot: Sequence[float]) -> list[float]:
    return muscle_lengths(model, q_dot)


def volume_slope(model: OctArmModel, length: float) -> float:
    """V′(L) = A0 (1 − 3L²/b²): the force per unit pressure of a muscle (Chou & Hannaford)."""
    ratio = length / model.fiber_length
    return model.area * (1.0 - 3.0 * ratio * ratio)


def generalized_muscle_force(model: OctArmModel, q: Sequence[float], q_dot: Sequence[float],
                             pressures: Sequence[float]) -> list[float]:
    """Σ_j J_QL,jᵀ f_j with f_ij = n_par [p A0 (1 − 3L²/b²) − k_m (L − L0) − c_m L̇] and J_QL rows
    [1, −R cos α_i, −R sin α_i]: the muscles' generalized force, elastic and damping terms included."""
    lengths, rates = muscle_lengths(model, q), muscle_rates(model, q_dot)
    out = [0.0] * len(q)
    for j, (R, n_par) in enumerate(zip(model.R, model.n_par)):
        for i, (ux, uy) in enumerate(DIRECTIONS):
            m = MUSCLES * j + i
            L = lengths[m]
            force = n_par * (pressures[m] * volume_slope(model, L) - model.k_m * (L - model.L0) - model.c_m * rates[m])
            out[3 * j] += force
            out[3 * j + 1] -= R * ux * force
            out[3 * j + 2] -= R * uy * force
    return out


def gravity_force(model: OctArmModel, chain: ChainKinematics) -> list[float]:
    """G(q) = Σ_j m_j J_jᵀ g⃗: the generalized force of gravity on the tip masses."""
    out = [0.0] * (3 * chain.sections)
    for j, mass in enumerate(model.mass):
        weight = (mass * model.g[0], mass * model.g[1], mass * model.g[2])
        for c, value in enumerate(chain.transpose_times(j, weight)):
            out[c] += value
    return out


def _solve3(a: list[list[float]], b: list[float]) -> list[float]:
    """Cramer's rule for a 3 × 3 system."""
    def det(m):
        return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))
    whole = det(a)
    out = []
    for c in range(3):
        replaced = [[b[r] if k == c else a[r][k] for k in range(3)] for r in range(3)]
        out.append(det(replaced) / whole)
    return out


class MuscleStatics:
    """Pressures that hold a pose against the muscles' springs and gravity (MODELS.md §4b statics): per section,
    Σ_i a_i n_par V′(L_i) p_i = −G_j(q) + Σ_i a_i n_par k_m (L_i − L0) with a_i = (1, −R cos α_i, −R sin α_i), a
    3 × 3 linear system. A section whose length the goal leaves open gets the length at which its mean pressure is
    the preset's `p_nominal`."""

    def __init__(self, model: OctArmModel):
        self.model = model

    def pressures(self, q: Sequence[float]) -> list[float]:
        model = self.model
        gravity = gravity_force(model, ChainKinematics(q))
        lengths = muscle_lengths(model, q)
        out: list[float] = []
        for j, (R, n_par) in enumerate(zip(model.R, model.n_par)):
            rows = [[0.0] * 3 for _ in range(3)]
            rhs = [-gravity[3 * j], -gravity[3 * j + 1], -gravity[3 * j + 2]]
            for i, (ux, uy) in enumerate(DIRECTIONS):
                L = lengths[MUSCLES * j + i]
                a = (1.0, -R * ux, -R * uy)
                slope, spring = n_par * volume_slope(model, L), n_par * model.k_m * (L - model.L0)
                for r in range(3):
                    rows[r][i] = a[r] * slope
                    rhs[r] += a[r] * spring
            out.extend(_solve3(rows, rhs))
        return out

    def pose(self, bends: Sequence[float], lengths: Sequence[float]) -> list[float]:
        q = []
        for j, s in enumerate(lengths):
            q.extend((s, bends[2 * j], bends[2 * j + 1]))
        return q

    def nominal_lengths(self, bends: Sequence[float], iterations: int = 20) -> list[float]:
        """The section lengths at which every section's mean pressure is p_nominal at these bends: secant steps on
        all sections at once from the straight section's axial balance; a section stops once its step is below
        1e-9 m (or its mean no longer changes with its length)."""
        model = self.model
        target = model.p_nominal
        lengths = [self._axial_root(target) for _ in model.mass]
        means = self._means(bends, lengths)
        steps = [1e-3] * len(lengths)
        for _ in range(iterations):
            if all(step == 0.0 for step in steps):
                break
            trial = [s + d for s, d in zip(lengths, steps)]
            trial_means = self._means(bends, trial)
            for j, step in enumerate(steps):
                change = trial_means[j] - means[j]
                if step == 0.0 or change == 0.0:
                    steps[j] = 0.0
                    continue
                following = (target - trial_means[j]) * step / change
                steps[j] = following if abs(following) >= 1e-9 else 0.0
            lengths, means = trial, trial_means
        return lengths

    def _means(self, bends: Sequence[float], lengths: Sequence[float]) -> list[float]:
        pressures = self.pressures(self.pose(bends, lengths))
        return [sum(pressures[MUSCLES * j: MUSCLES * j + MUSCLES]) / MUSCLES for j in range(len(lengths))]

    def _axial_root(self, pressure: float) -> float:
        """The straight, unloaded muscle's length at this pressure: p A0 (1 − 3L²/b²) = k_m (L − L0)."""
        m = self.model
        a = 3.0 * pressure * m.area / (m.fiber_length * m.fiber_length)
        return (-m.k_m + math.sqrt(m.k_m * m.k_m + 4.0 * a * (pressure * m.area + m.k_m * m.L0))) / (2.0 * a)


class MuscleSampleState:
    """What the OctArm's detectors see of one sample (SI units): every section's q (raw and filtered), the filtered
    rates, the distal section's muscle lengths, the pressures, the chain at the filtered q, and the pressures the
    node commanded before this sample (`targets`)."""

    __slots__ = ("t", "n", "valid", "run", "settled", "q", "q_f", "dq_f", "lengths", "lengths_f", "length_rate",
                 "length_rate_f", "chain", "jacobian_rates", "pressures_valid", "pressures_settled", "pressures",
                 "pressures_f", "targets")

    def __init__(self, sections: int) -> None:
        nan = [NAN] * (3 * sections)
        self.t, self.n = NAN, -1
        self.valid, self.run, self.settled = False, 0, False
        self.q = self.q_f = self.dq_f = nan
        self.lengths = self.lengths_f = self.length_rate = self.length_rate_f = NAN3
        self.chain: ChainKinematics | None = None
        self.jacobian_rates: list | None = None   # J̇_j by backward difference of the chain (None without one)
        self.pressures_valid = self.pressures_settled = False
        self.pressures = self.pressures_f = [NAN] * (MUSCLES * sections)
        self.targets: list[float] | None = None

    @property
    def bends(self) -> list[float]:
        """The pose a goal tracker works in: each section's filtered bend (θx, θy), base to tip."""
        return [value for j in range(0, len(self.q_f), 3) for value in self.q_f[j + 1: j + 3]]

    @property
    def section_lengths(self) -> list[float]:
        return list(self.q_f[0::3])

    @property
    def dim_rates(self) -> list[float]:
        """The distal section's filtered (ṡ, θ̇x, θ̇y)."""
        return self.dq_f[-3:]

    def dim_velocity(self, change: Sequence[float]) -> tuple[float, float, float]:
        """The distal tip's velocity of a change of the distal section's rates, through its own Jacobian (the
        distal columns of the chain's: its local J in the base frame)."""
        rows = self.chain.jacobians[-1]
        first = len(rows[0]) - 3
        return tuple(row[first] * change[0] + row[first + 1] * change[1] + row[first + 2] * change[2]
                     for row in rows)  # type: ignore[return-value]


class MuscleEstimator(SampledEstimator):
    """Turns each sample (time, dL_1..9, p_1..9) into a MuscleSampleState: q_j from each section's three lengths
    (s = mean L, θ from the differences, MODELS.md §3), the cascaded low-pass and backward-difference rates of
    contact.estimation, the chain at the filtered q."""

    def __init__(self, preset: Preset):
        settings, model = preset.settings, preset.model
        self.model = model
        a, stages, bridge = settings.filter_coefficient, settings.filter_stages, settings.bridge
        self.sample_time = settings.sample_time
        self.warmup = settings.warmup
        self.dof = 3 * model.sections
        self.lengths = LowPassTrack(self.dof + MUSCLES, a, stages, bridge)   # q, then the distal dL
        self.pressures = LowPassTrack(MUSCLES * model.sections, a, stages, bridge)
        self.state = MuscleSampleState(model.sections)
        self._clock = SampleClock(self.sample_time)
        self._previous: tuple[int, ChainKinematics] | None = None

    def tip_position(self) -> tuple[float, float, float]:
        """The distal tip at the filtered q (NaN while the lengths are not valid)."""
        if not self.state.valid or self.state.chain is None:
            return NAN3
        return tuple(self.state.chain.positions[-1])  # type: ignore[return-value]

    def commanded(self, values: Sequence[float]) -> None:
        """The pressures the node just commanded: the LP compares the next sample's pressures with them."""
        self.state.targets = list(values)

    def _sections(self, changes: Sequence[float]) -> list[float] | None:
        if len(changes) != MUSCLES * self.model.sections or not math.isfinite(sum(changes)):
            return None
        q = []
        for j, R in enumerate(self.model.R):
            L0 = self.model.L0
            q.extend(section_from_lengths(R, *(L0 + changes[MUSCLES * j + i] for i in range(MUSCLES))))
        return q + list(changes[-MUSCLES:])

    def _update_lengths(self, state: MuscleSampleState, n: int, changes: Sequence[float] | None) -> None:
        track = self.lengths
        state.valid = track.update(n, None if changes is None else self._sections(changes))
        if not state.valid:
            return
        Ts, dof = self.sample_time, self.dof
        raw, f, pr, pf = track.raw, track.filtered, track.previous_raw, track.previous_filtered
        state.run = track.run
        state.settled = track.age >= self.warmup
        state.q, state.q_f = raw[:dof], f[:dof]
        state.dq_f = [(a - b) / Ts for a, b in zip(f[:dof], pf[:dof])]
        state.lengths, state.lengths_f = tuple(raw[dof:]), tuple(f[dof:])
        state.length_rate = tuple((a - b) / Ts for a, b in zip(raw[dof:], pr[dof:]))
        state.length_rate_f = tuple((a - b) / Ts for a, b in zip(f[dof:], pf[dof:]))
        chain = ChainKinematics(state.q_f)
        previous = self._previous
        if previous is not None and previous[0] == n - 1 and track.run >= 1:
            state.jacobian_rates = [[[(a - b) / Ts for a, b in zip(row, old_row)] for row, old_row in zip(tip, old)]
                                    for tip, old in zip(chain.jacobians, previous[1].jacobians)]
        else:
            state.jacobian_rates = None
        state.chain = chain
        self._previous = (n, chain)

    def _update_efforts(self, state: MuscleSampleState, n: int, pressures: Sequence[float] | None) -> None:
        track = self.pressures
        values = None
        if pressures is not None and math.isfinite(sum(pressures)):
            values = list(pressures)
        state.pressures_valid = track.update(n, values)
        if state.pressures_valid:
            state.pressures_settled = track.age >= self.warmup
            state.pressures, state.pressures_f = track.raw, track.filtered


# --- the OctArm's own detectors ------------------------------------------------------------------------------------
@register_detector("lp", robots=("octarm",))
class LostPressures(Detector):
    """Finding lost pressures (paper 1 §II-B, MODELS.md §3): ‖p_meas − p_cmd‖ over the distal section's muscle
    groups [Pa], the filtered measured pressures against the commands the node sent before the sample."""

    unit = "Pa"

    def _evaluate(self, state: MuscleSampleState) -> float:
        if not (state.pressures_valid and state.pressures_settled and state.targets is not None):
            return NAN
        measured, target = state.pressures_f[-MUSCLES:], state.targets[-MUSCLES:]
        return math.sqrt(sum((m - t) * (m - t) for m, t in zip(measured, target)))


class MuscleObserverTerms:
    """The momentum observer's model terms for the chain of tip masses (MODELS.md §6): p = M(q)q̇ = Σ m_j J_jᵀ v_j
    and τ + β, with τ = Σ_j J_QL,jᵀ f_j(p_meas, L, L̇) − B q̇ (f holds the muscles' elastic and damping terms) and
    β = Cᵀq̇ + G(q) = Σ m_j J̇_jᵀ v_j + Σ m_j J_jᵀ g⃗ (gravity only here)."""

    def __init__(self, model: OctArmModel):
        self.model = model

    def evaluate(self, state: MuscleSampleState) -> tuple[list[float], list[float]]:
        model, chain, q_dot = self.model, state.chain, state.dq_f
        dof = len(q_dot)
        momentum, rest = [0.0] * dof, generalized_muscle_force(model, state.q_f, q_dot, state.pressures_f)
        gravity = gravity_force(model, chain)
        for c in range(dof):
            rest[c] += gravity[c] - (model.B_axial if c % 3 == 0 else model.B_bend) * q_dot[c]
        for j, mass in enumerate(model.mass):
            velocity = chain.velocity(j, q_dot)
            rows, rates = chain.jacobians[j], state.jacobian_rates[j]
            for c in range(dof):
                momentum[c] += mass * (rows[0][c] * velocity[0] + rows[1][c] * velocity[1] + rows[2][c] * velocity[2])
                rest[c] += mass * (rates[0][c] * velocity[0] + rates[1][c] * velocity[1] + rates[2][c] * velocity[2])
        return momentum, rest


@register_detector("mo", robots=("octarm",))
class MuscleMomentumObserver(Detector):
    """The generalized-momentum observer of the chain (MODELS.md §6), r_n = (1 − K_O T_s) r_{n−1} + K_O (p_n −
    p_{n−1} − T_s (τ_n + β_n)) over all 3n coordinates, reported as the force at the distal tip that residual
    implies, ‖(J Jᵀ)⁻¹ J r‖ [N] with J the distal tip's Jacobian (the residual mixes N and N·m; a force is what a
    threshold can be set in), r after the preset's residual filter. `.residual` is r. After any invalid sample it
    re-anchors, as the Tendril's."""

    unit = "N"

    def __init__(self, preset: Preset, threshold: float | None = None):
        super().__init__(preset, threshold)
        self.terms = MuscleObserverTerms(preset.model)
        self.gain = preset.settings.mo_gain
        self.sample_time = preset.settings.sample_time
        self._decay = 1.0 - self.gain * self.sample_time
        self._output_filter = ResidualFilter(3 * preset.model.sections, preset.settings.mo_filter_coefficient)
        self.residual = [0.0] * (3 * preset.model.sections)
        self._momentum: list[float] | None = None
        self._last_n: int | None = None

    def _evaluate(self, state: MuscleSampleState) -> float:
        if not (state.valid and state.settled and state.pressures_valid and state.pressures_settled
                and state.jacobian_rates is not None):
            self._last_n = None
            return NAN
        momentum, rest = self.terms.evaluate(state)
        if self._last_n == state.n - 1:
            K, Ts, decay = self.gain, self.sample_time, self._decay
            self.residual = [K * ((p - old) - Ts * f) + decay * r
                             for p, old, f, r in zip(momentum, self._momentum, rest, self.residual)]
        self._momentum = momentum
        self._last_n = state.n
        return _tip_force_norm(state.chain.jacobians[-1], self._output_filter(self.residual))


def _tip_force_norm(rows: list[list[float]], residual: Sequence[float]) -> float:
    """‖F‖ of the least-squares tip force with Jᵀ F = r: F = (J Jᵀ)⁻¹ J r."""
    projected = [sum(a * b for a, b in zip(row, residual)) for row in rows]
    gram = [[sum(a * b for a, b in zip(rows[r], rows[c])) for c in range(3)] for r in range(3)]
    force = _solve3(gram, projected)
    return math.sqrt(force[0] * force[0] + force[1] * force[1] + force[2] * force[2])
