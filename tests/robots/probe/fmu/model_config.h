/* Probe: a minimal test robot (defined in test data only) — a point mass on an isotropic spring and damper to an
 * anchor at the origin, driven by a force command, with the full rig-facing interface of docs/fmu-interface.md:
 * one contact site (the mass), one pulse, two half-space slots and one sphere slot. */
#ifndef PROBE_MODEL_CONFIG_H
#define PROBE_MODEL_CONFIG_H

#define MODEL_NAME "Probe"
#define MODEL_IDENTIFIER Probe
#define MODEL_TOKEN "{5d0b7c3e-2f41-4a8e-b6d9-0000000b0be1}"
#define MODEL_DESCRIPTION "Probe: point mass on an isotropic spring-damper, Hunt-Crossley contact (a test robot)"

#include "contact.h"
#include "rig_interface.h"

/* Obstacle slots of docs/fmu-interface.md, acting on the one contact site, the mass. */
#define N_OBSTACLES 2
#define N_SPHERES 1

/* The probe's input bounds (rig_interface.h's range rows): wide, it is a test robot. */
#define MODEL_MAX_PULSE_PEAK 1.0e4
#define MODEL_MAX_CONTACT_STIFFNESS 1.0e7

/* RANGE(name, min, max): the declared ranges (FMI min/max, inclusive). */
#define MODEL_RANGES(RANGE) \
    RANGE(m, 0.0, INFINITY) RANGE(k, 0.0, INFINITY) RANGE(c, 0.0, INFINITY) RANGE(substep, 1e-7, INFINITY) \
    CONTACT_LAW_RANGES(RANGE) PULSE_RANGES(RANGE, 1) OBSTACLE_SLOT_RANGES(RANGE)

/* X(name, causality, variability, unit, start, description) */
#define MODEL_VARIABLES(X) \
    X(m, PARAMETER, FIXED, "kg", 0.2, "mass") \
    X(k, PARAMETER, FIXED, "N/m", 400.0, "anchor spring stiffness (isotropic)") \
    X(c, PARAMETER, FIXED, "N.s/m", 2.0, "anchor damping (isotropic)") \
    X(g_x, PARAMETER, FIXED, "m/s2", 0.0, "gravity, x") \
    X(g_y, PARAMETER, FIXED, "m/s2", 0.0, "gravity, y") \
    X(g_z, PARAMETER, FIXED, "m/s2", 0.0, "gravity, z") \
    CONTACT_LAW_VARIABLES(X) \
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
    PULSE_VARIABLES(X, 1) \
    OBSTACLE_SLOT_INPUTS(X) \
    X(pos_x, OUTPUT, CONTINUOUS, "m", 0.0, "position of the mass, x") \
    X(pos_y, OUTPUT, CONTINUOUS, "m", 0.0, "position, y") \
    X(pos_z, OUTPUT, CONTINUOUS, "m", 0.0, "position, z") \
    X(vel_x, OUTPUT, CONTINUOUS, "m/s", 0.0, "velocity of the mass, x") \
    X(vel_y, OUTPUT, CONTINUOUS, "m/s", 0.0, "velocity, y") \
    X(vel_z, OUTPUT, CONTINUOUS, "m/s", 0.0, "velocity, z") \
    X(spring_force_x, OUTPUT, CONTINUOUS, "N", 0.0, "force of the spring on the mass (-k pos), x") \
    X(spring_force_y, OUTPUT, CONTINUOUS, "N", 0.0, "spring force, y") \
    X(spring_force_z, OUTPUT, CONTINUOUS, "N", 0.0, "spring force, z") \
    SITE_VARIABLES(X, 1, 0.0, 0.0, 0.0) \
    OBSTACLE_SLOT_FORCES(X)

/* Continuous state: position, velocity, impulse accumulated over the current step. */
enum { X_POS_X, X_POS_Y, X_POS_Z, X_VEL_X, X_VEL_Y, X_VEL_Z, X_IMPULSE_X, X_IMPULSE_Y, X_IMPULSE_Z, N_STATES };

typedef struct {
    ContactLaw contact_law;   /* from the contact_* and friction_* parameters */
    double step_start;   /* obstacles move from their input pose from here */
    int pulse_on;        /* the segment being integrated lies inside the force pulse */
} ModelData;

#endif
