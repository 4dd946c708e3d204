"""What the generic FMU tests (build, misuse, sanitizers) need to know of each robot's plant FMU: a few of its own
variable names and a motion that exercises its physics. Adding a robot to fmus/ means adding its row here."""
from __future__ import annotations

from dataclasses import dataclass, field

INF, NAN = float("inf"), float("nan")


@dataclass(frozen=True)
class FmuProfile:
    model: str
    state: str                                  # an output that moves with the state
    command: str                                # an input the rig drives
    command_value: float                        # a valid value for it
    fixed: str                                  # a fixed parameter, with two valid values
    fixed_values: tuple[float, float]
    positive: tuple[str, str]                   # a parameter model_prepare refuses at 0, and its reason
    max_pulse_peak: float                       # MODEL_MAX_PULSE_PEAK
    out_of_range_parameters: tuple[tuple[str, float], ...]
    non_finite_parameters: tuple[tuple[str, float], ...]  # values their declared ranges let through
    bounded_parameters: tuple[str, ...]         # parameters with a declared [min, max] both finite
    moving_start: dict[str, float]              # parameters of a start away from rest
    blow_up: dict[str, float]                   # finite parameters whose first step makes the state non-finite
    site_1_start: tuple[float, float, float]    # site 1's reference point at the default start
    swing_parameters: dict[str, float]          # a start away from rest, gravity askew
    swing_inputs: dict[str, float]              # commands, a pulse, a wall and a sphere for a motion with contact
    swing_outputs: tuple[str, ...]
    unbounded_inputs: tuple[str, ...] = field(default=())  # inputs without a declared range
    slots: tuple[int, int] = (6, 2)             # obstacle slots: half-spaces, spheres


PROFILES = {
    "Tendril": FmuProfile(
        model="Tendril", state="theta_x", command="u_cmd_1", command_value=0.001, fixed="EI",
        fixed_values=(0.12, 0.10), positive=("m_tip", "m_tip must be positive"), max_pulse_peak=20.0,
        out_of_range_parameters=(("EI", -1.0), ("T_max", -1e-9), ("actuation", 2.0), ("substep", 1e-8),
                                 ("friction_mu", -0.5)),
        non_finite_parameters=(("g_x", INF), ("substep", INF), ("EI", INF), ("T_max", INF), ("g_z", NAN),
                               ("theta_x_start", -INF), ("theta_y_start", NAN)),
        bounded_parameters=("actuation",),
        moving_start={"theta_x_start": 0.3},
        blow_up={"dtheta_x_start": 1.7e308},
        site_1_start=(0.0, 0.0, 0.931),
        swing_parameters={"theta_x_start": 0.8, "theta_y_start": -0.3, "g_x": 3.0},
        swing_inputs={"u_cmd_1": 0.002, "pulse_1_onset": 0.2, "pulse_1_duration": 0.004, "pulse_1_peak": 0.6,
                      "obstacle_1_nx": -1.0, "obstacle_1_d": -0.35, "sphere_1_cx": 0.0, "sphere_1_cy": 0.45,
                      "sphere_1_cz": 0.6, "sphere_1_radius": 0.2},
        swing_outputs=("theta_x", "theta_y", "tip_x", "tip_y", "tip_z", "T_1", "site_1_impulse_x", "F_contact_x",
                       "sphere_1_force", "site_1_unobservable_x"),
        unbounded_inputs=("u_cmd_1",),
    ),
    "OctArm": FmuProfile(
        model="OctArm", state="theta_x_3", command="p_cmd_1", command_value=300e3, fixed="k_m",
        fixed_values=(1400.0, 1300.0), positive=("m_2", "m_1, m_2 and m_3 must be positive"), max_pulse_peak=50.0,
        out_of_range_parameters=(("k_m", -1.0), ("gamma", 0.5), ("sections", 4.0), ("braid_angle", 2.0),
                                 ("substep", 1e-8), ("friction_mu", -0.5)),
        non_finite_parameters=(("g_x", INF), ("substep", INF), ("k_m", INF), ("p_max", INF), ("g_z", NAN),
                               ("theta_x_start_2", -INF), ("s_start_3", NAN)),
        bounded_parameters=("sections", "braid_angle", "start_in_equilibrium"),
        moving_start={"start_in_equilibrium": 0.0, "theta_x_start_3": 0.3},
        blow_up={"start_in_equilibrium": 0.0, "g_z": 1.7e308},
        site_1_start=(0.0, 0.0, 0.3021),
        swing_parameters={"start_in_equilibrium": 0.0, "theta_x_start_1": 0.5, "theta_y_start_3": -0.4,
                          "s_start_2": 0.33, "g_x": 3.0},
        swing_inputs={"p_cmd_1": 350e3, "p_cmd_5": 250e3, "p_cmd_9": 420e3, "pulse_3_onset": 0.2,
                      "pulse_3_duration": 0.004, "pulse_3_peak": 0.6, "pulse_3_dir_y": 1.0,
                      "obstacle_1_nx": -1.0, "obstacle_1_d": -0.05, "sphere_1_cx": 0.0, "sphere_1_cy": 0.3,
                      "sphere_1_cz": 0.85, "sphere_1_radius": 0.2},
        swing_outputs=("s_1", "theta_x_2", "theta_y_3", "tip_3_x", "tip_3_y", "tip_2_z", "p_5", "dL_9",
                       "site_3_impulse_y", "site_2_force_x", "obstacle_1_force", "sphere_1_force"),
        unbounded_inputs=("p_cmd_1",),
    ),
    "Arm": FmuProfile(
        model="Arm", state="q_1", command="tau_m_1", command_value=1.0, fixed="K_J_1", fixed_values=(290.0, 280.0),
        positive=("m_upper", "m_upper and m_fore must be positive"), max_pulse_peak=100.0,
        out_of_range_parameters=(("K_J_1", -1.0), ("link_radius", -0.01), ("substep", 1e-8), ("friction_mu", -0.5),
                                 ("coulomb_eps", -1.0)),
        non_finite_parameters=(("g_x", INF), ("substep", INF), ("K_J_2", INF), ("m_fore", INF), ("g_z", NAN),
                               ("q_start_3", -INF), ("q_start_1", NAN)),
        bounded_parameters=(),
        moving_start={"q_start_4": 0.5},
        blow_up={"q_start_1": 0.5, "B_m_1": 1e-300},
        site_1_start=(0.15, 0.0, 0.03),
        swing_parameters={"q_start_1": 0.8, "q_start_2": 0.3, "q_start_4": -0.5, "g_z": 3.0},
        swing_inputs={"tau_m_1": 1.0, "tau_m_4": 0.3, "pulse_1_onset": 0.1, "pulse_1_duration": 0.004,
                      "pulse_1_peak": 3.0, "pulse_1_dir_z": 1.0, "pulse_1_dir_x": 0.0, "pulse_2_onset": 0.2,
                      "pulse_2_duration": 0.004, "pulse_2_peak": 5.0, "pulse_2_dir_y": -1.0, "obstacle_1_nx": -1.0,
                      "obstacle_1_d": -0.52, "sphere_1_cx": 0.40, "sphere_1_cy": 0.36, "sphere_1_cz": 0.0,
                      "sphere_1_radius": 0.05},
        swing_outputs=("q_1", "q_2", "q_4", "dq_2", "tau_J_1", "theta_3", "taxel_25", "site_2_impulse_x",
                       "site_1_force_z", "obstacle_1_force", "sphere_1_force", "site_1_unobservable_x"),
        unbounded_inputs=("tau_m_1",),
        slots=(4, 4),
    ),
}

ROBOT_MODELS = tuple(PROFILES)
