/* OctArm plant: the variables table, state layout and derived data (MODELS.md §4b).
 * The table is the single source of both model descriptions, the value-reference enum and the start values. */
#ifndef OCTARM_MODEL_CONFIG_H
#define OCTARM_MODEL_CONFIG_H

#define MODEL_NAME "OctArm"
#define MODEL_IDENTIFIER OctArm
#define MODEL_TOKEN "{3c8e51d2-94a7-4f0b-b6e2-octarm000001}"
#define MODEL_DESCRIPTION \
    "OctArm: three extensible pneumatic constant-curvature sections (McKibben extensors, regulated pressures with " \
    "gas compression), point masses at the section tips, Hunt-Crossley contact at each section tip"

#include "cc_chain.h"
#include "contact.h"
#include "rig_interface.h"

#define N_SECTIONS 3
#define N_MUSCLES 9 /* three muscle groups per section */
#define N_DOF (3 * N_SECTIONS)

/* Obstacle slots of docs/fmu-interface.md; each acts on every section tip (the three contact sites). */
#define N_OBSTACLES 6
#define N_SPHERES 2

/* The OctArm's own input bounds (rig_interface.h's range rows). Paper 1's taps are under 1 N; a 50 N, 10 ms tap
 * on the distal tip keeps every muscle inside its braid (0 < L < b). The stiffest material of
 * fixtures/materials.toml (aluminium, 1e6 N/m) keeps h*omega below 0.3 at the default substep. */
#define MODEL_MAX_PULSE_PEAK 50.0
#define MODEL_MAX_CONTACT_STIFFNESS 1.0e6

#define OCTARM_RANGES(RANGE) \
    RANGE(sections, 1.0, 3.0) RANGE(m_1, 0.0, INFINITY) RANGE(m_2, 0.0, INFINITY) RANGE(m_3, 0.0, INFINITY) \
    RANGE(R_1, 0.0, INFINITY) RANGE(R_2, 0.0, INFINITY) RANGE(R_3, 0.0, INFINITY) \
    RANGE(n_par_1, 1.0, INFINITY) RANGE(n_par_2, 1.0, INFINITY) RANGE(n_par_3, 1.0, INFINITY) \
    RANGE(L0, 0.0, INFINITY) RANGE(braid_angle, 0.0, 1.5707963267948966) RANGE(rest_diameter, 0.0, INFINITY) \
    RANGE(k_m, 0.0, INFINITY) RANGE(c_m, 0.0, INFINITY) RANGE(tau_p, 0.0, INFINITY) RANGE(gamma, 1.0, INFINITY) \
    RANGE(p_max, 0.0, INFINITY) RANGE(p_atm, 0.0, INFINITY) RANGE(B_axial, 0.0, INFINITY) \
    RANGE(B_bend, 0.0, INFINITY) RANGE(start_in_equilibrium, 0.0, 1.0) RANGE(substep, 1e-7, INFINITY)

/* RANGE(name, min, max): the declared ranges (FMI min/max, inclusive); strict bounds (m > 0) are model_prepare's. */
#define MODEL_RANGES(RANGE) \
    OCTARM_RANGES(RANGE) CONTACT_LAW_RANGES(RANGE) PULSE_RANGES(RANGE, 1) PULSE_RANGES(RANGE, 2) \
    PULSE_RANGES(RANGE, 3) OBSTACLE_SLOT_RANGES(RANGE)

#define SECTION_START_PARAMETERS(X, j) \
    X(s_start_##j, PARAMETER, FIXED, "m", 0.30, "initial length of section " #j " (when start_in_equilibrium = 0)") \
    X(theta_x_start_##j, PARAMETER, FIXED, "rad", 0.0, "initial bend of section " #j ", x") \
    X(theta_y_start_##j, PARAMETER, FIXED, "rad", 0.0, "initial bend of section " #j ", y")

#define PRESSURE_COMMAND(X, i) \
    X(p_cmd_##i, INPUT, CONTINUOUS, "Pa", 0.0, "gauge pressure command, muscle group " #i \
      ": section ceil(i/3), at alpha = 120 deg x ((i-1) mod 3); the regulator holds it inside [0, p_max]")
#define MUSCLE_OUTPUTS(X, i) \
    X(dL_##i, OUTPUT, CONTINUOUS, "m", 0.0, "length change L - L0 of muscle group " #i " (its string encoder)")
#define PRESSURE_OUTPUT(X, i) \
    X(p_##i, OUTPUT, CONTINUOUS, "Pa", 0.0, "gauge pressure of muscle group " #i " (ideal)")
#define SECTION_TRUTH(X, j) \
    X(s_##j, OUTPUT, CONTINUOUS, "m", 0.30, "truth: length of section " #j) \
    X(theta_x_##j, OUTPUT, CONTINUOUS, "rad", 0.0, "truth: bending-angle vector of section " #j ", x") \
    X(theta_y_##j, OUTPUT, CONTINUOUS, "rad", 0.0, "truth: bending-angle vector of section " #j ", y") \
    X(ds_##j, OUTPUT, CONTINUOUS, "m/s", 0.0, "truth: extension rate of section " #j) \
    X(dtheta_x_##j, OUTPUT, CONTINUOUS, "rad/s", 0.0, "truth: bending-angle rate of section " #j ", x") \
    X(dtheta_y_##j, OUTPUT, CONTINUOUS, "rad/s", 0.0, "truth: bending-angle rate of section " #j ", y") \
    X(tip_##j##_x, OUTPUT, CONTINUOUS, "m", 0.0, "truth: tip of section " #j ", x") \
    X(tip_##j##_y, OUTPUT, CONTINUOUS, "m", 0.0, "truth: tip of section " #j ", y") \
    X(tip_##j##_z, OUTPUT, CONTINUOUS, "m", 0.30 * j, "truth: tip of section " #j ", z") \
    X(tip_##j##_vx, OUTPUT, CONTINUOUS, "m/s", 0.0, "truth: tip velocity of section " #j ", x") \
    X(tip_##j##_vy, OUTPUT, CONTINUOUS, "m/s", 0.0, "truth: tip velocity of section " #j ", y") \
    X(tip_##j##_vz, OUTPUT, CONTINUOUS, "m/s", 0.0, "truth: tip velocity of section " #j ", z")

/* X(name, causality, variability, unit, start, description) */
#define MODEL_VARIABLES(X) \
    X(sections, PARAMETER, FIXED, "1", 3.0, "sections simulated, from the base (1..3; the others are absent and read 0)") \
    X(m_1, PARAMETER, FIXED, "kg", 0.8, "point mass at the tip of section 1 (base)") \
    X(m_2, PARAMETER, FIXED, "kg", 0.6, "point mass at the tip of section 2") \
    X(m_3, PARAMETER, FIXED, "kg", 0.5, "point mass at the tip of section 3 (distal; paper 1 Table I)") \
    X(R_1, PARAMETER, FIXED, "m", 0.033, "muscle offset from the backbone, section 1 (paper 1 Table I)") \
    X(R_2, PARAMETER, FIXED, "m", 0.033, "muscle offset, section 2") \
    X(R_3, PARAMETER, FIXED, "m", 0.033, "muscle offset, section 3") \
    X(n_par_1, PARAMETER, FIXED, "1", 2.0, "muscles in parallel per group, section 1 (\"three sets of two\")") \
    X(n_par_2, PARAMETER, FIXED, "1", 1.0, "muscles in parallel per group, section 2") \
    X(n_par_3, PARAMETER, FIXED, "1", 1.0, "muscles in parallel per group, section 3") \
    X(L0, PARAMETER, FIXED, "m", 0.30, "muscle rest length (no pressure, no load)") \
    X(braid_angle, PARAMETER, FIXED, "rad", 1.2217304763960306, "braid angle at rest, beta0 (70 deg); b = L0/cos(beta0)") \
    X(rest_diameter, PARAMETER, FIXED, "m", 0.030, "muscle diameter at rest; D0 = rest_diameter/sin(beta0)") \
    X(k_m, PARAMETER, FIXED, "N/m", 1500.0, "bladder spring per muscle") \
    X(c_m, PARAMETER, FIXED, "N.s/m", 30.0, "bladder damping per muscle") \
    X(tau_p, PARAMETER, FIXED, "s", 0.15, "pressure regulator time constant (a huge value closes the valves)") \
    X(gamma, PARAMETER, FIXED, "1", 1.2, "polytropic exponent of the gas compression") \
    X(p_max, PARAMETER, FIXED, "Pa", 700e3, "highest gauge pressure (supply)") \
    X(p_atm, PARAMETER, FIXED, "Pa", 101.3e3, "atmospheric pressure") \
    X(B_axial, PARAMETER, FIXED, "N.s/m", 0.0, "structural damping of each section's extension (beyond the muscles' c_m)") \
    X(B_bend, PARAMETER, FIXED, "N.m.s/rad", 0.0, "structural damping of each section's bend (beyond the muscles' c_m)") \
    X(g_x, PARAMETER, FIXED, "m/s2", 0.0, "gravity in the base frame, x") \
    X(g_y, PARAMETER, FIXED, "m/s2", 0.0, "gravity in the base frame, y") \
    X(g_z, PARAMETER, FIXED, "m/s2", 9.81, "gravity in the base frame, z (+9.81: hanging)") \
    CONTACT_LAW_VARIABLES(X) \
    X(start_in_equilibrium, PARAMETER, FIXED, "1", 1.0, \
      "1 = start at rest in the static equilibrium of the start pressure commands; 0 = at the *_start pose") \
    RIG_REPEAT(N_SECTIONS, SECTION_START_PARAMETERS, X) \
    X(substep, PARAMETER, FIXED, "s", 1e-4, "RK4 substep (at most; a step is cut into equal substeps)") \
    RIG_REPEAT(N_MUSCLES, PRESSURE_COMMAND, X) \
    PULSE_VARIABLES(X, 1) PULSE_VARIABLES(X, 2) PULSE_VARIABLES(X, 3) \
    OBSTACLE_SLOT_INPUTS(X) \
    RIG_REPEAT(N_MUSCLES, MUSCLE_OUTPUTS, X) \
    RIG_REPEAT(N_MUSCLES, PRESSURE_OUTPUT, X) \
    RIG_REPEAT(N_SECTIONS, SECTION_TRUTH, X) \
    SITE_VARIABLES(X, 1, 0.0, 0.0, 0.30) SITE_VARIABLES(X, 2, 0.0, 0.0, 0.60) SITE_VARIABLES(X, 3, 0.0, 0.0, 0.90) \
    OBSTACLE_SLOT_FORCES(X)

/* Continuous state: configuration, its rate, the group pressures, and each site's impulse over the current step. */
enum {
    X_Q = 0,
    X_Q_DOT = X_Q + N_DOF,
    X_PRESSURE = X_Q_DOT + N_DOF,
    X_IMPULSE = X_PRESSURE + N_MUSCLES, /* 3 per site */
    N_STATES = X_IMPULSE + 3 * N_SECTIONS
};

/* Quantities derived once from the parameters (and the start commands) at the end of initialisation. */
typedef struct {
    int n_sections;
    double mass[N_SECTIONS], offset[N_SECTIONS], in_parallel[N_SECTIONS];
    double muscle_dir[3][2];      /* u_i = (cos alpha_i, sin alpha_i) */
    double fiber_length;          /* b */
    double area;                  /* A0 = pi D0^2 / 4 */
    ContactLaw contact_law;
    double start_q[N_DOF];        /* the start pose (the equilibrium, or the *_start parameters) */
    double step_start;
    int pulse_on[N_SECTIONS];
} ModelData;

#endif
