/* The torque-sensing arm's plant: the variables table, state layout and derived data (MODELS.md §4c, paper 2).
 * The table is the single source of both model descriptions, the value-reference enum and the start values. */
#ifndef ARM_MODEL_CONFIG_H
#define ARM_MODEL_CONFIG_H

#define MODEL_NAME "Arm"
#define MODEL_IDENTIFIER Arm
#define MODEL_TOKEN "{7d2f0a64-1c3e-4b8a-9e57-arm000000001}"
#define MODEL_DESCRIPTION \
    "Paper 2's four-joint arm: Craig-DH links with rigid-body dynamics (RNEA), series-elastic harmonic drives " \
    "(motor inertia, viscous and Coulomb friction before the joint torque sensor, joint stiffness and damping), " \
    "motor brakes, a 6 x 10 tactile skin on the forearm, Hunt-Crossley contact of both links' surfaces"

#include "contact.h"
#include "rig_interface.h"
#include "serial_chain.h"
#include "skin.h"

#define N_JOINTS 4
#define N_LINKS 2     /* the contact sites: the upper arm (site 1) and the forearm (site 2) */
#define N_TAXELS 60   /* 6 around x 10 along the forearm */

/* Object slots of docs/fmu-interface.md (paper 2's objects: a plane or a sphere each); each can touch either link. */
#define N_OBSTACLES 4
#define N_SPHERES 4

/* The arm's own input bounds (rig_interface.h's range rows): a 100 N pulse holds every joint torque inside a few
 * times the sensors' ranges; aluminium (1e6 N/m) keeps h*omega ~ 0.12 at the default substep (MODELS.md §4). */
#define MODEL_MAX_PULSE_PEAK 100.0
#define MODEL_MAX_CONTACT_STIFFNESS 1.0e6

#define JOINT_RANGES(RANGE, i) \
    RANGE(K_J_##i, 0.0, INFINITY) RANGE(D_J_##i, 0.0, INFINITY) RANGE(B_m_##i, 0.0, INFINITY) \
    RANGE(D_m_##i, 0.0, INFINITY) RANGE(tau_C_##i, 0.0, INFINITY) RANGE(brake_##i, 0.0, 1.0)
#define ARM_RANGES(RANGE) \
    RANGE(m_upper, 0.0, INFINITY) RANGE(m_fore, 0.0, INFINITY) RANGE(upper_length, 0.0, INFINITY) \
    RANGE(fore_length, 0.0, INFINITY) RANGE(link_radius, 0.0, INFINITY) RANGE(coulomb_eps, 0.0, INFINITY) \
    RANGE(skin_pitch_around, 0.0, INFINITY) RANGE(skin_pitch_along, 0.0, INFINITY) \
    RANGE(skin_first_along, 0.0, INFINITY) RANGE(skin_sigma, 0.0, INFINITY) RANGE(substep, 1e-7, INFINITY) \
    RANGE(pulse_1_along, 0.0, INFINITY) RANGE(pulse_2_along, 0.0, INFINITY)

/* RANGE(name, min, max): the declared ranges (FMI min/max, inclusive); strict bounds (m > 0) are model_prepare's. */
#define MODEL_RANGES(RANGE) \
    ARM_RANGES(RANGE) RIG_REPEAT(N_JOINTS, JOINT_RANGES, RANGE) CONTACT_LAW_RANGES(RANGE) PULSE_RANGES(RANGE, 1) \
    PULSE_RANGES(RANGE, 2) OBSTACLE_SLOT_RANGES(RANGE)

#define JOINT_PARAMETERS(X, i) \
    X(K_J_##i, PARAMETER, FIXED, "N.m/rad", (i == 1 ? 295.0 : i == 2 ? 248.0 : 106.0), \
      "joint " #i " stiffness K_J (harmonic drive and torque sensor; K_J4 = k_r P_C^2 of paper 2)") \
    X(D_J_##i, PARAMETER, FIXED, "N.m.s/rad", 0.15, "joint " #i " damping D_J") \
    X(B_m_##i, PARAMETER, FIXED, "kg.m2", (i <= 2 ? 0.02 : 0.01), "joint " #i " motor inertia B_m, link-referred") \
    X(D_m_##i, PARAMETER, FIXED, "N.m.s/rad", 0.05, "joint " #i " motor viscous friction D_m (before the sensor)") \
    X(tau_C_##i, PARAMETER, FIXED, "N.m", 0.1, "joint " #i " motor Coulomb friction tau_C (before the sensor)") \
    X(q_start_##i, PARAMETER, FIXED, "rad", 0.0, "initial link angle q_" #i " (at rest, the joint spring holding gravity)")

#define MOTOR_INPUTS(X, i) \
    X(tau_m_##i, INPUT, CONTINUOUS, "N.m", 0.0, "motor torque of joint " #i ", link-referred")
#define BRAKE_INPUTS(X, i) \
    X(brake_##i, INPUT, CONTINUOUS, "1", 0.0, "motor brake of joint " #i ": 1 locks the motor side (safe state)")
#define JOINT_OUTPUTS(X, i) \
    X(tau_J_##i, OUTPUT, CONTINUOUS, "N.m", 0.0, "elastic joint torque of joint " #i " (its torque sensor, ideal)") \
    X(theta_##i, OUTPUT, CONTINUOUS, "rad", 0.0, "motor-side angle of joint " #i ", link-referred (its encoder)")
#define TAXEL_OUTPUT(X, k) \
    X(taxel_##k, OUTPUT, CONTINUOUS, "N", 0.0, "forearm skin taxel " #k ": its share of a normal contact force")
#define JOINT_TRUTH(X, i) \
    X(q_##i, OUTPUT, CONTINUOUS, "rad", 0.0, "truth: link angle q_" #i) \
    X(dq_##i, OUTPUT, CONTINUOUS, "rad/s", 0.0, "truth: link rate of joint " #i) \
    X(ddq_##i, OUTPUT, CONTINUOUS, "rad/s2", 0.0, "truth: link acceleration of joint " #i) \
    X(dtheta_##i, OUTPUT, CONTINUOUS, "rad/s", 0.0, "truth: motor-side rate of joint " #i)
#define PULSE_PLACE(X, j, along) \
    X(pulse_##j##_along, INPUT, CONTINUOUS, "m", along, "pulse " #j ": distance along link " #j "'s axis from its joint") \
    X(pulse_##j##_around, INPUT, CONTINUOUS, "rad", 0.0, "pulse " #j ": angle around link " #j "'s axis from its x axis")

/* The skin's taxels, 1..60, in this table (RIG_REPEAT stops at 16). */
#define TAXEL_OUTPUTS(X) \
    RIG_REPEAT(16, TAXEL_OUTPUT, X) TAXELS_17_32(X) TAXELS_33_48(X) TAXELS_49_60(X)
#define TAXELS_17_32(X) TAXEL_OUTPUT(X, 17) TAXEL_OUTPUT(X, 18) TAXEL_OUTPUT(X, 19) TAXEL_OUTPUT(X, 20) \
    TAXEL_OUTPUT(X, 21) TAXEL_OUTPUT(X, 22) TAXEL_OUTPUT(X, 23) TAXEL_OUTPUT(X, 24) TAXEL_OUTPUT(X, 25) \
    TAXEL_OUTPUT(X, 26) TAXEL_OUTPUT(X, 27) TAXEL_OUTPUT(X, 28) TAXEL_OUTPUT(X, 29) TAXEL_OUTPUT(X, 30) \
    TAXEL_OUTPUT(X, 31) TAXEL_OUTPUT(X, 32)
#define TAXELS_33_48(X) TAXEL_OUTPUT(X, 33) TAXEL_OUTPUT(X, 34) TAXEL_OUTPUT(X, 35) TAXEL_OUTPUT(X, 36) \
    TAXEL_OUTPUT(X, 37) TAXEL_OUTPUT(X, 38) TAXEL_OUTPUT(X, 39) TAXEL_OUTPUT(X, 40) TAXEL_OUTPUT(X, 41) \
    TAXEL_OUTPUT(X, 42) TAXEL_OUTPUT(X, 43) TAXEL_OUTPUT(X, 44) TAXEL_OUTPUT(X, 45) TAXEL_OUTPUT(X, 46) \
    TAXEL_OUTPUT(X, 47) TAXEL_OUTPUT(X, 48)
#define TAXELS_49_60(X) TAXEL_OUTPUT(X, 49) TAXEL_OUTPUT(X, 50) TAXEL_OUTPUT(X, 51) TAXEL_OUTPUT(X, 52) \
    TAXEL_OUTPUT(X, 53) TAXEL_OUTPUT(X, 54) TAXEL_OUTPUT(X, 55) TAXEL_OUTPUT(X, 56) TAXEL_OUTPUT(X, 57) \
    TAXEL_OUTPUT(X, 58) TAXEL_OUTPUT(X, 59) TAXEL_OUTPUT(X, 60)

/* X(name, causality, variability, unit, start, description) */
#define MODEL_VARIABLES(X) \
    X(m_upper, PARAMETER, FIXED, "kg", 1.5, "upper arm mass (paper 2 eq. 8's m1)") \
    X(com_upper, PARAMETER, FIXED, "m", 0.15, "upper arm centre of mass along its axis from the shoulder, L_M2") \
    X(upper_length, PARAMETER, FIXED, "m", 0.30, "upper arm length L2, shoulder to elbow") \
    X(m_fore, PARAMETER, FIXED, "kg", 1.0, "forearm mass (paper 2 eq. 8's m2)") \
    X(com_fore, PARAMETER, FIXED, "m", 0.12, "forearm centre of mass along its axis from the elbow, L_M4") \
    X(fore_length, PARAMETER, FIXED, "m", 0.30, "forearm length from the elbow") \
    X(link_radius, PARAMETER, FIXED, "m", 0.03, "both links' radius h (cylinders; paper 2: forearm h = 0.03 m)") \
    RIG_REPEAT(N_JOINTS, JOINT_PARAMETERS, X) \
    X(coulomb_eps, PARAMETER, FIXED, "rad/s", 0.01, "motor rate at which Coulomb friction reaches tanh(1) of tau_C") \
    X(g_x, PARAMETER, FIXED, "m/s2", 9.81, "gravity in the base frame, x (+9.81: x0 points down)") \
    X(g_y, PARAMETER, FIXED, "m/s2", 0.0, "gravity in the base frame, y") \
    X(g_z, PARAMETER, FIXED, "m/s2", 0.0, "gravity in the base frame, z (joint 1's axis)") \
    X(skin_pitch_around, PARAMETER, FIXED, "m", 0.0215, "taxel pitch around the forearm (arc)") \
    X(skin_pitch_along, PARAMETER, FIXED, "m", 0.022, "taxel pitch along the forearm") \
    X(skin_first_along, PARAMETER, FIXED, "m", 0.05, "first taxel row's distance from the elbow, y0") \
    X(skin_sigma, PARAMETER, FIXED, "m", 0.010, "taxel spatial profile sigma_c: exp(-d^2 / 2 sigma_c^2)") \
    CONTACT_LAW_VARIABLES(X) \
    X(substep, PARAMETER, FIXED, "s", 1e-4, "RK4 substep (at most; a step is cut into equal substeps)") \
    RIG_REPEAT(N_JOINTS, MOTOR_INPUTS, X) \
    RIG_REPEAT(N_JOINTS, BRAKE_INPUTS, X) \
    PULSE_VARIABLES(X, 1) PULSE_VARIABLES(X, 2) \
    PULSE_PLACE(X, 1, 0.15) PULSE_PLACE(X, 2, 0.175) \
    OBSTACLE_SLOT_INPUTS(X) \
    RIG_REPEAT(N_JOINTS, JOINT_OUTPUTS, X) \
    TAXEL_OUTPUTS(X) \
    RIG_REPEAT(N_JOINTS, JOINT_TRUTH, X) \
    SITE_VARIABLES(X, 1, 0.0, 0.0, 0.0) SITE_UNOBSERVABLE_VARIABLES(X, 1, 0.0, 0.0, 0.0) \
    SITE_VARIABLES(X, 2, 0.0, 0.0, 0.0) \
    OBSTACLE_SLOT_FORCES(X)

/* Continuous state: link angles and rates, motor angles and rates, and each site's impulse over the current step. */
enum {
    X_Q = 0,
    X_Q_DOT = X_Q + N_JOINTS,
    X_THETA = X_Q_DOT + N_JOINTS,
    X_THETA_DOT = X_THETA + N_JOINTS,
    X_IMPULSE = X_THETA_DOT + N_JOINTS, /* 3 per site */
    N_STATES = X_IMPULSE + 3 * N_LINKS
};

/* Quantities derived once from the parameters at the end of initialisation. */
typedef struct {
    SerialChain chain;
    int link_body[N_LINKS];        /* the frame (0-based) each contact site's link is attached to */
    double link_axis[N_LINKS];     /* +1: the link lies along +y of its frame; -1: along -y */
    double link_length[N_LINKS];
    TactileSkin skin;
    ContactLaw contact_law;
    double start_theta[N_JOINTS];  /* motor angles at which the joint springs hold gravity at q_start */
    double step_start;
    int pulse_on[N_LINKS];
} ModelData;

#endif
