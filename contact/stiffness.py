"""Object stiffness from one contact transition (paper 2 §4.2, MODELS.md §4c and §5): the total stiffness k_i
between the samples nearest τ_low and τ_high, the object's k_o behind the link's k_r, and how safe it is to touch."""
from __future__ import annotations

import math
from dataclasses import dataclass

# The bus contract's value table for the material class uses this order.
MATERIAL_CLASSES = ("sponge", "rubber_sponge", "rubber", "wood", "aluminium", "rigid", "unknown")
TABLE_2_MATERIALS = (("sponge", 282.0), ("rubber_sponge", 1326.0), ("rubber", 7224.0), ("wood", 8563.0),
                     ("aluminium", 1.0e6))


@dataclass(frozen=True)
class StiffnessModel:
    """The parameters of the estimate. `joint_stiffness` is K_r [N·m/rad], the whole compliance of joint 4 seen by
    its motor-side encoder; it is stored as K_r, never as k_r, so that k_r = K_r/P_C² always pairs it with the lever
    measured in the same contact (MODELS.md §5). `lever` [m] is the P_C used when the tactile skin reports none.
    Levels in N·m, LSBs in N·m and rad, `safe_threshold` and the material stiffnesses (paper 2 Table 2, the ground
    truth) in N/m. A total stiffness of at least `rigid_fraction`·k_r leaves nothing measurable for the object."""

    joint_stiffness: float = 106.2
    lever: float = 0.175
    tau_low: float = 0.02
    tau_high: float = 0.05
    torque_lsb: float = 4.31e-3
    angle_lsb: float = 2.0 * math.pi / 2**17
    safe_threshold: float = 3.1e3
    rigid_fraction: float = 0.95
    materials: tuple[tuple[str, float], ...] = TABLE_2_MATERIALS

    def __post_init__(self):
        positive = ("joint_stiffness", "lever", "tau_low", "torque_lsb", "angle_lsb", "safe_threshold")
        for name in positive:
            if not getattr(self, name) > 0.0:
                raise ValueError(f"StiffnessModel: {name} = {getattr(self, name)} must be positive")
        if not self.tau_high > self.tau_low:
            raise ValueError(f"StiffnessModel: tau_high = {self.tau_high} must exceed tau_low = {self.tau_low}")
        if not 0.0 < self.rigid_fraction <= 1.0:
            raise ValueError(f"StiffnessModel: rigid_fraction = {self.rigid_fraction} must be in (0, 1]")
        unnamed = [name for name, _ in self.materials if name not in MATERIAL_CLASSES[:-2]]
        if unnamed or not self.materials:
            raise ValueError(f"StiffnessModel: materials must be named from {MATERIAL_CLASSES[:-2]}, got {unnamed}")


DEFAULT_MODEL = StiffnessModel()


@dataclass(frozen=True)
class StiffnessEstimate:
    """One contact's estimate. Stiffnesses in N/m: `k_i` the total (eq. 11), `k_r` the link's at this lever,
    `k_o` the object's (eq. 13; math.inf when the object is rigid). `lever` is the P_C used [m]; `delta_tau` [N·m]
    and `delta_theta` [rad] lie between the samples nearest the two levels, taken at times `t_low` and `t_high` [s].
    `dangerous` is decided on k_i; `confidence` is the probability that this decision is right, `k_i_error` and
    `k_o_error` are 1σ relative errors, and `k_o_confidence` is the same probability read from k_o alone (0.5 when
    rigid: k_o's error is then unbounded). `method` is "two-level" for paper 2's estimate; "link-fit" for
    contact.stiffness_fit's, where Δτ is the static contact torque's rise and Δθ the link's (not the motor's) travel
    over the fitted window [t_low, t_high], and `dangerous` is decided on k_o."""

    k_i: float
    k_o: float
    k_r: float
    lever: float
    delta_tau: float
    delta_theta: float
    material: str
    dangerous: bool
    confidence: float
    k_i_error: float
    k_o_error: float
    k_o_confidence: float
    t_low: float = math.nan
    t_high: float = math.nan
    method: str = "two-level"


def total_stiffness(delta_tau: float, delta_theta: float, lever: float) -> float:
    """Eq. 11, k_i = Δτ/(P_C²·Δθ) [N/m]: the paper's r·cos φ equals P_C, so the link's thickness h cancels."""
    return delta_tau / (_checked_lever(lever) ** 2 * delta_theta)


def link_stiffness(joint_stiffness: float, lever: float) -> float:
    """k_r = K_r/P_C² [N/m]: the joint's rotational stiffness seen at the contact point."""
    return joint_stiffness / _checked_lever(lever) ** 2


def object_stiffness(k_i: float, k_r: float) -> float:
    """Eq. 13, k_o = k_r·k_i/(k_r − k_i) [N/m]: the object in series with the link; infinite once k_i ≥ k_r."""
    return k_r * k_i / (k_r - k_i) if k_i < k_r else math.inf


def safe_total_stiffness(safe_threshold: float, k_r: float) -> float:
    """k_i* = k_r·k*/(k_r + k*): the total stiffness that an object-stiffness threshold k* means at this link."""
    return k_r * safe_threshold / (k_r + safe_threshold)


def conditioning(k_i: float, k_r: float) -> float:
    """(dk_o/k_o)/(dk_i/k_i) = k_r/(k_r − k_i): how much eq. 13 amplifies a relative error of k_i."""
    return k_r / (k_r - k_i) if k_i < k_r else math.inf


def resolution_error(delta_tau: float, delta_theta: float, torque_lsb: float, angle_lsb: float) -> float:
    """σ(k_i)/k_i from the sensors' resolution: each reading errs by its uniform quantisation (variance LSB²/12)
    plus a sub-LSB dither of the same size, so each difference of two readings has variance 2·LSB²/6; the torque
    and angle errors are independent and add in quadrature."""
    torque = torque_lsb / (math.sqrt(6.0) * delta_tau)
    angle = angle_lsb / (math.sqrt(6.0) * delta_theta)
    return math.sqrt(2.0 * torque**2 + 2.0 * angle**2)


def same_side_probability(value: float, threshold: float, relative_error: float) -> float:
    """The probability that the true stiffness lies on the same side of `threshold` as `value`, with the truth
    Gaussian in log k around log(value) and σ = relative_error (first order)."""
    if math.isinf(relative_error) or value == threshold:
        return 0.5
    if relative_error == 0.0:
        return 1.0
    z = abs(math.log(value / threshold)) / relative_error
    return 0.5 * math.erfc(-z / math.sqrt(2.0))


def material_class(k_i: float, k_r: float, model: StiffnessModel = DEFAULT_MODEL) -> str:
    """"rigid" when k_i ≥ rigid_fraction·k_r, "unknown" without a usable k_i, else the material nearest in log k_o
    (so the boundaries are the geometric means). With the defaults an aluminium contact reads "rigid": its k_o
    lies beyond the resolution of a link this compliant."""
    if not (math.isfinite(k_i) and k_i > 0.0):
        return "unknown"
    if k_i >= model.rigid_fraction * k_r:
        return "rigid"
    log_k_o = math.log(object_stiffness(k_i, k_r))
    return min(model.materials, key=lambda material: abs(math.log(material[1]) - log_k_o))[0]


def estimate_stiffness(delta_tau: float, delta_theta: float, lever: float | None = None,
                       model: StiffnessModel = DEFAULT_MODEL, t_low: float = math.nan,
                       t_high: float = math.nan) -> StiffnessEstimate:
    """The estimate from one transition's Δτ [N·m] and Δθ [rad] at lever P_C [m] (None: the model's).

    Safe/dangerous is decided on k_i against k_i*, the k_i equivalent of the k_o threshold at this lever: k_i
    carries only the sensors' resolution error, while k_o multiplies it by k_r/(k_r − k_i) (3.4× for wood), so
    the same call made on k_o would be far worse conditioned (MODELS.md §4c)."""
    if not (delta_tau > 0.0 and delta_theta > 0.0):
        raise ValueError(f"estimate_stiffness: delta_tau = {delta_tau} and delta_theta = {delta_theta} "
                         "must both be positive")
    lever = model.lever if lever is None else lever
    k_i = total_stiffness(delta_tau, delta_theta, lever)
    k_r = link_stiffness(model.joint_stiffness, lever)
    material = material_class(k_i, k_r, model)
    rigid = material == "rigid"
    k_o = math.inf if rigid else object_stiffness(k_i, k_r)
    threshold = safe_total_stiffness(model.safe_threshold, k_r)
    k_i_error = resolution_error(delta_tau, delta_theta, model.torque_lsb, model.angle_lsb)
    k_o_error = math.inf if rigid else k_i_error * conditioning(k_i, k_r)
    k_o_confidence = 0.5 if rigid else same_side_probability(k_o, model.safe_threshold, k_o_error)
    return StiffnessEstimate(k_i, k_o, k_r, lever, delta_tau, delta_theta, material,
                             dangerous=rigid or k_i >= threshold,
                             confidence=same_side_probability(k_i, threshold, k_i_error),
                             k_i_error=k_i_error, k_o_error=k_o_error, k_o_confidence=k_o_confidence,
                             t_low=t_low, t_high=t_high)


def _checked_lever(lever: float) -> float:
    """The lever P_C [m] if it is a positive finite distance; a ValueError naming it otherwise."""
    if not (math.isfinite(lever) and lever > 0.0):
        raise ValueError(f"lever P_C = {lever} m must be a positive finite distance")
    return lever


class _NearestSample:
    """The samples nearest one torque level; exact ties (a quantised torque holding for several samples) are
    averaged, since the middle of such a run marks the level better than either end."""

    __slots__ = ("level", "distance", "theta_sum", "t_sum", "tau", "count")

    def __init__(self, level: float):
        self.level = level
        self.distance = math.inf
        self.theta_sum = self.t_sum = self.tau = 0.0
        self.count = 0

    def offer(self, t: float, tau: float, theta: float) -> None:
        distance = abs(tau - self.level)
        if distance < self.distance:
            self.distance, self.tau, self.theta_sum, self.t_sum, self.count = distance, tau, theta, t, 1
        elif distance == self.distance:
            self.theta_sum += theta
            self.t_sum += t
            self.count += 1

    @property
    def theta(self) -> float:
        return self.theta_sum / self.count

    @property
    def t(self) -> float:
        return self.t_sum / self.count


class StiffnessEstimator:
    """Online estimate over one contact transition of joint 4, fed one sample at a time (time [s], τ_ext =
    τ_g(q̂) − τ_meas [N·m], motor-side θ [rad], lever P_C [m] from the tactile skin).

    A rise starts at a sample below τ_low and starts over at any sample more than two LSB below τ_low (which
    quantisation and dither cannot make of a torque at τ_low). The τ_low pick is the nearest sample before the
    first one above τ_high. The τ_high pick, and with it the estimate, is final at the first sample more than one
    LSB farther above τ_high than the best pick is from it (a rising torque can no longer read nearer), or when
    the torque falls back. There is one outcome per contact until `reset()`: an estimate, or None with `reason`
    set: a jump from below τ_low to above τ_high with no sample between (an impact too fast to resolve, which the
    torque rate detects instead), or Δτ ≤ 0 or Δθ ≤ 0 between the picks. A NaN time, torque or angle is a lost
    frame and is skipped; a lever of None or NaN means the skin gave none for this sample. The estimate uses the
    mean of the levers given during the rise (the model's lever when there were none)."""

    def __init__(self, model: StiffnessModel = DEFAULT_MODEL):
        self.model = model
        self.reset()

    def reset(self) -> None:
        """Forget the last contact; the next rise from below τ_low gives the next estimate."""
        self.estimate: StiffnessEstimate | None = None
        self.reason: str | None = None
        self.finished = False
        self._rising = False
        self._restart()

    @property
    def material(self) -> str:
        """The material class of the estimate, "unknown" while there is none."""
        return "unknown" if self.estimate is None else self.estimate.material

    def update(self, t: float, tau_ext: float, theta: float, lever: float | None = None
               ) -> StiffnessEstimate | None:
        """One sample; returns the estimate on the sample that completes it, else None."""
        if lever is not None and not math.isnan(lever):
            _checked_lever(lever)
        if self.finished or not (math.isfinite(t) and math.isfinite(tau_ext) and math.isfinite(theta)):
            return None
        model = self.model
        if tau_ext < model.tau_low - 2.0 * model.torque_lsb or (not self._rising and tau_ext < model.tau_low):
            if self._crossed:
                return self._finish()
            self._restart()
            self._rising = True
        if not self._rising:
            return None
        self._take(t, tau_ext, theta, lever)
        if not self._crossed and tau_ext > model.tau_high:
            self._crossed = True
            if not self._bracketed:
                return self._refuse(f"τ_ext jumped from below τ_low = {model.tau_low} to {tau_ext:.4g} N·m, above "
                                    f"τ_high = {model.tau_high}, in one sample: an impact too fast to resolve")
        if self._crossed and tau_ext > model.tau_high + self._high.distance + model.torque_lsb:
            return self._finish()
        return None

    def _restart(self) -> None:
        self._low = _NearestSample(self.model.tau_low)
        self._high = _NearestSample(self.model.tau_high)
        self._crossed = False
        self._bracketed = False         # a sample between the levels: the rise was resolved
        self._lever_sum, self._lever_count = 0.0, 0

    def _take(self, t: float, tau_ext: float, theta: float, lever: float | None) -> None:
        if not self._crossed:
            self._low.offer(t, tau_ext, theta)
            self._bracketed |= self.model.tau_low <= tau_ext <= self.model.tau_high
        self._high.offer(t, tau_ext, theta)
        if lever is not None and not math.isnan(lever):
            self._lever_sum += lever
            self._lever_count += 1

    def _finish(self) -> StiffnessEstimate | None:
        delta_tau = self._high.tau - self._low.tau
        delta_theta = self._high.theta - self._low.theta
        if delta_tau <= 0.0:
            return self._refuse(f"Δτ = {delta_tau:.4g} N·m ≤ 0 between the samples nearest the levels: "
                                "too few samples between τ_low and τ_high")
        if delta_theta <= 0.0:
            return self._refuse(f"Δθ = {delta_theta:.4g} rad ≤ 0 between the levels: the joint did not advance "
                                "into the object")
        lever = self._lever_sum / self._lever_count if self._lever_count else None
        self.estimate = estimate_stiffness(delta_tau, delta_theta, lever, self.model, self._low.t, self._high.t)
        self.finished = True
        return self.estimate

    def _refuse(self, reason: str) -> None:
        self.reason = reason
        self.finished = True
        return None
