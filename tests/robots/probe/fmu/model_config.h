/* Probe: a minimal test robot (defined in test data only) — a point mass on an isotropic spring and damper to an
 * anchor at the origin, driven by a force command, with the full rig-facing interface of docs/fmu-interface.md:
 * one contact site (the mass), one pulse, two half-space slots and one sphere slot. */
#ifndef PROBE_MODEL_CONFIG_H
#define PROBE_MODEL_CONFIG_H

#define MODEL_NAME "Probe"
#define MODEL_IDENTIFIER Probe
#define MODEL_TOKEN "{5d0b7c3e-2f41-4a8e-b6d9-0000000b0be1}"
#define MODEL_DESCRIPTION "Probe: point mass on an isotropic spring-damper, Hunt-Crossley contact (a test robot)"

#define N_OBSTACLES 2
#define N_SPHERES 1

#define OBSTACLE_VARIABLES(X, i) \
    X(obstacle_##i##_nx, INPUT, CONTINUOUS, "1", 0.0, "obstacle " #i " unit normal into free space, x (0 = unused)") \
    X(obstacle_##i##_ny, INPUT, CONTINUOUS, "1", 0.0, "obstacle " #i " unit normal, y") \
    X(obstacle_##i##_nz, INPUT, CONTINUOUS, "1", 0.0, "obstacle " #i " unit normal, z") \
    X(obstacle_##i##_d, INPUT, CONTINUOUS, "m", 0.0, "obstacle " #i " plane offset at the step start (free: n.x > d)") \
    X(obstacle_##i##_vx, INPUT, CONTINUOUS, "m/s", 0.0, "obstacle " #i " velocity, x") \
    X(obstacle_##i##_vy, INPUT, CONTINUOUS, "m/s", 0.0, "obstacle " #i " velocity, y") \
    X(obstacle_##i##_vz, INPUT, CONTINUOUS, "m/s", 0.0, "obstacle " #i " velocity, z") \
    X(obstacle_##i##_stiffness, INPUT, CONTINUOUS, "N/m", 2000.0, "obstacle " #i " Hunt-Crossley stiffness k_c") \
    X(obstacle_##i##_damping, INPUT, CONTINUOUS, "s/m", 0.3, "obstacle " #i " Hunt-Crossley damping alpha_HC")

#define SPHERE_VARIABLES(X, i) \
    X(sphere_##i##_cx, INPUT, CONTINUOUS, "m", 0.0, "sphere " #i " centre at the step start, x") \
    X(sphere_##i##_cy, INPUT, CONTINUOUS, "m", 0.0, "sphere " #i " centre at the step start, y") \
    X(sphere_##i##_cz, INPUT, CONTINUOUS, "m", 0.0, "sphere " #i " centre at the step start, z") \
    X(sphere_##i##_radius, INPUT, CONTINUOUS, "m", 0.0, "sphere " #i " radius (0 = no sphere)") \
    X(sphere_##i##_vx, INPUT, CONTINUOUS, "m/s", 0.0, "sphere " #i " centre velocity, x") \
    X(sphere_##i##_vy, INPUT, CONTINUOUS, "m/s", 0.0, "sphere " #i " centre velocity, y") \
    X(sphere_##i##_vz, INPUT, CONTINUOUS, "m/s", 0.0, "sphere " #i " centre velocity, z") \
    X(sphere_##i##_stiffness, INPUT, CONTINUOUS, "N/m", 2000.0, "sphere " #i " Hunt-Crossley stiffness k_c") \
    X(sphere_##i##_damping, INPUT, CONTINUOUS, "s/m", 0.3, "sphere " #i " Hunt-Crossley damping alpha_HC")

/* X(name, causality, variability, unit, start, description) */
#define MODEL_VARIABLES(X) \
    X(m, PARAMETER, FIXED, "kg", 0.2, "mass") \
    X(k, PARAMETER, FIXED, "N/m", 400.0, "anchor spring stiffness (isotropic)") \
    X(c, PARAMETER, FIXED, "N.s/m", 2.0, "anchor damping (isotropic)") \
    X(g_x, PARAMETER, FIXED, "m/s2", 0.0, "gravity, x") \
    X(g_y, PARAMETER, FIXED, "m/s2", 0.0, "gravity, y") \
    X(g_z, PARAMETER, FIXED, "m/s2", 0.0, "gravity, z") \
    X(contact_exponent, PARAMETER, FIXED, "1", 1.0, "Hunt-Crossley exponent n") \
    X(friction_mu, PARAMETER, FIXED, "1", 0.0, "Coulomb friction coefficient (0 = frictionless)") \
    X(friction_v_eps, PARAMETER, FIXED, "m/s", 1e-3, "friction regularisation velocity") \
    X(pos_x_start, PARAMETER, FIXED, "m", 0.0, "initial position, x") \
    X(pos_y_start, PARAMETER, FIXED, "m", 0.0, "initial position, y") \
    X(pos_z_start, PARAMETER, FIXED, "m", 0.0, "initial position, z") \
    X(vel_x_start, PARAMETER, FIXED, "m/s", 0.0, "initial velocity, x") \
    X(vel_y_start, PARAMETER, FIXED, "m/s", 0.0, "initial velocity, y") \
    X(vel_z_start, PARAMETER, FIXED, "m/s", 0.0, "initial velocity, z") \
    X(substep, PARAMETER, FIXED, "s", 1e-4, "RK4 substep (at most; a step is cut into equal substeps)") \
    X(F_cmd_x, INPUT, CONTINUOUS, "N", 0.0, "force command on the mass, x") \
    X(F_cmd_y, INPUT, CONTINUOUS, "N", 0.0, "force command on the mass, y") \
    X(F_cmd_z, INPUT, CONTINUOUS, "N", 0.0, "force command on the mass, z") \
    X(pulse_1_onset, INPUT, CONTINUOUS, "s", 0.0, "scripted force pulse at site 1 (the mass): start time") \
    X(pulse_1_duration, INPUT, CONTINUOUS, "s", 0.0, "pulse duration (0 = none)") \
    X(pulse_1_peak, INPUT, CONTINUOUS, "N", 0.0, "pulse peak force") \
    X(pulse_1_dir_x, INPUT, CONTINUOUS, "1", 1.0, "pulse direction, x (normalised)") \
    X(pulse_1_dir_y, INPUT, CONTINUOUS, "1", 0.0, "pulse direction, y") \
    X(pulse_1_dir_z, INPUT, CONTINUOUS, "1", 0.0, "pulse direction, z") \
    X(pulse_1_shape, INPUT, CONTINUOUS, "1", 0.0, "pulse shape: 0 = half-sine, 1 = rectangle") \
    OBSTACLE_VARIABLES(X, 1) OBSTACLE_VARIABLES(X, 2) SPHERE_VARIABLES(X, 1) \
    X(pos_x, OUTPUT, CONTINUOUS, "m", 0.0, "position of the mass, x") \
    X(pos_y, OUTPUT, CONTINUOUS, "m", 0.0, "position, y") \
    X(pos_z, OUTPUT, CONTINUOUS, "m", 0.0, "position, z") \
    X(vel_x, OUTPUT, CONTINUOUS, "m/s", 0.0, "velocity of the mass, x") \
    X(vel_y, OUTPUT, CONTINUOUS, "m/s", 0.0, "velocity, y") \
    X(vel_z, OUTPUT, CONTINUOUS, "m/s", 0.0, "velocity, z") \
    X(spring_force_x, OUTPUT, CONTINUOUS, "N", 0.0, "force of the spring on the mass (-k pos), x") \
    X(spring_force_y, OUTPUT, CONTINUOUS, "N", 0.0, "spring force, y") \
    X(spring_force_z, OUTPUT, CONTINUOUS, "N", 0.0, "spring force, z") \
    X(site_1_ref_x, OUTPUT, CONTINUOUS, "m", 0.0, "truth: site 1 (the mass) reference point, x") \
    X(site_1_ref_y, OUTPUT, CONTINUOUS, "m", 0.0, "truth: site 1 reference point, y") \
    X(site_1_ref_z, OUTPUT, CONTINUOUS, "m", 0.0, "truth: site 1 reference point, z") \
    X(site_1_contact, OUTPUT, CONTINUOUS, "1", 0.0, "truth: 1 while any obstacle or pulse force acts on the mass") \
    X(site_1_force_x, OUTPUT, CONTINUOUS, "N", 0.0, "truth: obstacle + pulse force on the mass, x") \
    X(site_1_force_y, OUTPUT, CONTINUOUS, "N", 0.0, "truth: obstacle + pulse force, y") \
    X(site_1_force_z, OUTPUT, CONTINUOUS, "N", 0.0, "truth: obstacle + pulse force, z") \
    X(site_1_point_x, OUTPUT, CONTINUOUS, "m", 0.0, "truth: contact point, x (the mass while in contact, else 0)") \
    X(site_1_point_y, OUTPUT, CONTINUOUS, "m", 0.0, "truth: contact point, y") \
    X(site_1_point_z, OUTPUT, CONTINUOUS, "m", 0.0, "truth: contact point, z") \
    X(site_1_impulse_x, OUTPUT, CONTINUOUS, "N.s", 0.0, "truth: impulse of site_1_force over the last step, x") \
    X(site_1_impulse_y, OUTPUT, CONTINUOUS, "N.s", 0.0, "truth: impulse over the last step, y") \
    X(site_1_impulse_z, OUTPUT, CONTINUOUS, "N.s", 0.0, "truth: impulse over the last step, z") \
    X(obstacle_1_force, OUTPUT, CONTINUOUS, "N", 0.0, "truth: normal force of obstacle 1 on the mass") \
    X(obstacle_2_force, OUTPUT, CONTINUOUS, "N", 0.0, "truth: normal force of obstacle 2 on the mass") \
    X(sphere_1_force, OUTPUT, CONTINUOUS, "N", 0.0, "truth: normal force of sphere 1 on the mass")

/* Continuous state: position, velocity, impulse accumulated over the current step. */
enum { X_POS_X, X_POS_Y, X_POS_Z, X_VEL_X, X_VEL_Y, X_VEL_Z, X_IMPULSE_X, X_IMPULSE_Y, X_IMPULSE_Z, N_STATES };

typedef struct {
    double step_start;   /* obstacles move from their input pose from here */
    int pulse_on;        /* the segment being integrated lies inside the force pulse */
} ModelData;

#endif
