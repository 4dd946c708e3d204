/* Tendril plant: the variables table, state layout and derived data (MODELS.md §4a).
 * The table is the single source of both model descriptions, the value-reference enum and the start values. */
#ifndef TENDRIL_MODEL_CONFIG_H
#define TENDRIL_MODEL_CONFIG_H

#define MODEL_NAME "Tendril"
#define MODEL_IDENTIFIER Tendril
#define MODEL_TOKEN "{6b1f2a0e-7d3c-4e51-9a61-tendril00001}"
#define MODEL_DESCRIPTION "Tendril: one inextensible tendon-driven continuum section, tip mass, Hunt-Crossley tip contact"

#include "contact.h"
#include "rig_interface.h"

/* Obstacle slots of docs/fmu-interface.md; they all act on the one contact site, the tip. */
#define N_OBSTACLES 6
#define N_SPHERES 2

/* The Tendril's own input bounds (rig_interface.h's range rows). A tap is a tap: paper 1's are 0.18-0.77 N, and
 * the tendons hold about 2.4 N at the tip at T_max; a 20 N, 10 ms pulse still keeps the bend clear of the model's
 * singularity at |theta| = 2 pi (MODELS.md §2), which stronger or longer pulses reach. The stiffest material of
 * fixtures/materials.toml (aluminium, 1e6 N/m) keeps h*omega < 1 on the 12 g tip at the default substep. */
#define MODEL_MAX_PULSE_PEAK 20.0
#define MODEL_MAX_CONTACT_STIFFNESS 1.0e6

/* RANGE(name, min, max): the declared ranges (FMI min/max, inclusive); strict bounds (s > 0) are model_prepare's. */
#define MODEL_RANGES(RANGE) \
    RANGE(s, 0.0, INFINITY) RANGE(m_tip, 0.0, INFINITY) RANGE(m_rod, 0.0, INFINITY) RANGE(R, 0.0, INFINITY) \
    RANGE(EI, 0.0, INFINITY) RANGE(k_t, 0.0, INFINITY) RANGE(c_t, 0.0, INFINITY) RANGE(T0, 0.0, INFINITY) \
    RANGE(B, 0.0, INFINITY) RANGE(tau_m, 0.0, INFINITY) RANGE(T_max, 0.0, INFINITY) RANGE(actuation, 0.0, 1.0) \
    RANGE(substep, 1e-7, INFINITY) CONTACT_LAW_RANGES(RANGE) PULSE_RANGES(RANGE, 1) OBSTACLE_SLOT_RANGES(RANGE)

/* X(name, causality, variability, unit, start, description) */
#define MODEL_VARIABLES(X) \
    X(s, PARAMETER, FIXED, "m", 0.931, "section length (inextensible)") \
    X(m_tip, PARAMETER, FIXED, "kg", 0.012, "tip mass") \
    X(m_rod, PARAMETER, FIXED, "kg", 0.0, "distributed rod mass (4 Gauss points; the detectors' model-mismatch knob)") \
    X(R, PARAMETER, FIXED, "m", 0.005, "tendon offset from the backbone") \
    X(EI, PARAMETER, FIXED, "N.m2", 0.158, "bending stiffness of the backbone; K_b = EI/s") \
    X(k_t, PARAMETER, FIXED, "N/m", 5000.0, "tendon + drive stiffness") \
    X(c_t, PARAMETER, FIXED, "N.s/m", 2.0, "tendon + drive damping") \
    X(T0, PARAMETER, FIXED, "N", 5.0, "tendon pretension at zero motor position, straight") \
    X(B, PARAMETER, FIXED, "N.m.s/rad", 6.1e-3, "structural bending damping") \
    X(tau_m, PARAMETER, FIXED, "s", 0.01, "motor position lag time constant") \
    X(T_max, PARAMETER, FIXED, "N", 222.0, "largest tension command (tension mode)") \
    X(g_x, PARAMETER, FIXED, "m/s2", 0.0, "gravity in the base frame, x") \
    X(g_y, PARAMETER, FIXED, "m/s2", 0.0, "gravity in the base frame, y") \
    X(g_z, PARAMETER, FIXED, "m/s2", 9.81, "gravity in the base frame, z (+9.81: hanging)") \
    X(actuation, PARAMETER, FIXED, "1", 0.0, "0 = motor position (u_cmd), 1 = tension (T_cmd)") \
    CONTACT_LAW_VARIABLES(X) \
    X(theta_x_start, PARAMETER, FIXED, "rad", 0.0, "initial bend, x") \
    X(theta_y_start, PARAMETER, FIXED, "rad", 0.0, "initial bend, y") \
    X(dtheta_x_start, PARAMETER, FIXED, "rad/s", 0.0, "initial bend rate, x") \
    X(dtheta_y_start, PARAMETER, FIXED, "rad/s", 0.0, "initial bend rate, y") \
    X(substep, PARAMETER, FIXED, "s", 1e-4, "RK4 substep (at most; a step is cut into equal substeps)") \
    X(u_cmd_1, INPUT, CONTINUOUS, "m", 0.0, "motor reel-in command, tendon 1") \
    X(u_cmd_2, INPUT, CONTINUOUS, "m", 0.0, "motor reel-in command, tendon 2") \
    X(u_cmd_3, INPUT, CONTINUOUS, "m", 0.0, "motor reel-in command, tendon 3") \
    X(T_cmd_1, INPUT, CONTINUOUS, "N", 5.0, "tension command, tendon 1 (tension mode)") \
    X(T_cmd_2, INPUT, CONTINUOUS, "N", 5.0, "tension command, tendon 2 (tension mode)") \
    X(T_cmd_3, INPUT, CONTINUOUS, "N", 5.0, "tension command, tendon 3 (tension mode)") \
    PULSE_VARIABLES(X, 1) \
    OBSTACLE_SLOT_INPUTS(X) \
    X(L_1, OUTPUT, CONTINUOUS, "m", 0.931, "tendon length 1 (ideal)") \
    X(L_2, OUTPUT, CONTINUOUS, "m", 0.931, "tendon length 2 (ideal)") \
    X(L_3, OUTPUT, CONTINUOUS, "m", 0.931, "tendon length 3 (ideal)") \
    X(dL_1, OUTPUT, CONTINUOUS, "m", 0.0, "tendon length change L_1 - s (what the base string encoder reads)") \
    X(dL_2, OUTPUT, CONTINUOUS, "m", 0.0, "tendon length change L_2 - s") \
    X(dL_3, OUTPUT, CONTINUOUS, "m", 0.0, "tendon length change L_3 - s") \
    X(T_1, OUTPUT, CONTINUOUS, "N", 5.0, "tendon tension 1 (ideal)") \
    X(T_2, OUTPUT, CONTINUOUS, "N", 5.0, "tendon tension 2 (ideal)") \
    X(T_3, OUTPUT, CONTINUOUS, "N", 5.0, "tendon tension 3 (ideal)") \
    X(u_1, OUTPUT, CONTINUOUS, "m", 0.0, "motor position 1 (reel-in)") \
    X(u_2, OUTPUT, CONTINUOUS, "m", 0.0, "motor position 2 (reel-in)") \
    X(u_3, OUTPUT, CONTINUOUS, "m", 0.0, "motor position 3 (reel-in)") \
    X(theta_x, OUTPUT, CONTINUOUS, "rad", 0.0, "truth: bending-angle vector, x") \
    X(theta_y, OUTPUT, CONTINUOUS, "rad", 0.0, "truth: bending-angle vector, y") \
    X(dtheta_x, OUTPUT, CONTINUOUS, "rad/s", 0.0, "truth: bending-angle rate, x") \
    X(dtheta_y, OUTPUT, CONTINUOUS, "rad/s", 0.0, "truth: bending-angle rate, y") \
    X(tip_x, OUTPUT, CONTINUOUS, "m", 0.0, "truth: tip position, x") \
    X(tip_y, OUTPUT, CONTINUOUS, "m", 0.0, "truth: tip position, y") \
    X(tip_z, OUTPUT, CONTINUOUS, "m", 0.931, "truth: tip position, z") \
    X(tip_vx, OUTPUT, CONTINUOUS, "m/s", 0.0, "truth: tip velocity, x") \
    X(tip_vy, OUTPUT, CONTINUOUS, "m/s", 0.0, "truth: tip velocity, y") \
    X(tip_vz, OUTPUT, CONTINUOUS, "m/s", 0.0, "truth: tip velocity, z") \
    X(F_contact_x, OUTPUT, CONTINUOUS, "N", 0.0, "truth: obstacle (half-space and sphere) force on the tip, x") \
    X(F_contact_y, OUTPUT, CONTINUOUS, "N", 0.0, "truth: obstacle force on the tip, y") \
    X(F_contact_z, OUTPUT, CONTINUOUS, "N", 0.0, "truth: obstacle force on the tip, z") \
    X(F_external_x, OUTPUT, CONTINUOUS, "N", 0.0, "truth: scripted pulse force on the tip, x") \
    X(F_external_y, OUTPUT, CONTINUOUS, "N", 0.0, "truth: scripted pulse force on the tip, y") \
    X(F_external_z, OUTPUT, CONTINUOUS, "N", 0.0, "truth: scripted pulse force on the tip, z") \
    SITE_VARIABLES(X, 1, 0.0, 0.0, 0.931) \
    SITE_UNOBSERVABLE_VARIABLES(X, 1, 0.0, 0.0, 1.0) \
    OBSTACLE_SLOT_FORCES(X)

/* Continuous state: bend, bend rate, motor positions, impulse accumulated over the current step. */
enum {
    X_THETA_X, X_THETA_Y, X_DTHETA_X, X_DTHETA_Y,
    X_MOTOR_1, X_MOTOR_2, X_MOTOR_3,
    X_IMPULSE_X, X_IMPULSE_Y, X_IMPULSE_Z,
    N_STATES
};

/* Quantities derived once from the parameters at the end of initialisation, and the step's start time. */
typedef struct {
    double bending_stiffness;     /* K_b = EI/s */
    double tendon_dir[3][2];      /* u_i = (cos alpha_i, sin alpha_i) */
    double rod_xi[4];             /* Gauss points on [0, 1] */
    double rod_mass[4];           /* m_rod * Gauss weights */
    ContactLaw contact_law;       /* from the contact_* and friction_* parameters */
    double step_start;            /* obstacles move from their input pose from here */
    int pulse_on;                 /* the segment being integrated lies inside the force pulse */
} ModelData;

#endif
