/* The rig-facing FMU interface (docs/fmu-interface.md) as rows of a model's MODEL_VARIABLES table, shared by every
 * plant: X(name, causality, variability, unit, start, description), as in model_api.h. A model's model_config.h
 * includes this header, defines its slot counts N_OBSTACLES and N_SPHERES (integer literals, at most 16) and lists
 * the groups in its table; the rows keep each group contiguous, in the order the shared physics reads and writes
 * them (contact.h's HALF_SPACE_FIELDS and SPHERE_FIELDS, pulse.h's PULSE_FIELDS, site.h's SITE_FIELDS), which the
 * model's _Static_asserts check. */
#ifndef RIG_INTERFACE_H
#define RIG_INTERFACE_H

#include <math.h> /* INFINITY, in the range tables */

/* Half-space slot k: {n.x < d} moving with velocity v; n = 0 leaves the slot unused. */
#define OBSTACLE_VARIABLES(X, k) \
    X(obstacle_##k##_nx, INPUT, CONTINUOUS, "1", 0.0, "obstacle " #k " unit normal into free space, x (0 vector = slot unused)") \
    X(obstacle_##k##_ny, INPUT, CONTINUOUS, "1", 0.0, "obstacle " #k " unit normal, y") \
    X(obstacle_##k##_nz, INPUT, CONTINUOUS, "1", 0.0, "obstacle " #k " unit normal, z") \
    X(obstacle_##k##_d, INPUT, CONTINUOUS, "m", 0.0, "obstacle " #k " plane offset at the step start (free space: n.x > d)") \
    X(obstacle_##k##_vx, INPUT, CONTINUOUS, "m/s", 0.0, "obstacle " #k " plane velocity, x") \
    X(obstacle_##k##_vy, INPUT, CONTINUOUS, "m/s", 0.0, "obstacle " #k " plane velocity, y") \
    X(obstacle_##k##_vz, INPUT, CONTINUOUS, "m/s", 0.0, "obstacle " #k " plane velocity, z") \
    X(obstacle_##k##_stiffness, INPUT, CONTINUOUS, "N/m", 2000.0, "obstacle " #k " Hunt-Crossley stiffness k_c") \
    X(obstacle_##k##_damping, INPUT, CONTINUOUS, "s/m", 0.3, "obstacle " #k " Hunt-Crossley damping alpha_HC") \
    X(obstacle_##k##_stiffening, INPUT, CONTINUOUS, "m", 0.0, \
      "obstacle " #k " stiffening depth: k_c delta^n (1 + (delta/depth)^2), a sponge's (0 = none)")

/* Sphere slot k: {|x - c| < r} whose centre moves with velocity v; r = 0 leaves the slot unused. */
#define SPHERE_VARIABLES(X, k) \
    X(sphere_##k##_cx, INPUT, CONTINUOUS, "m", 0.0, "sphere " #k " centre at the step start, x") \
    X(sphere_##k##_cy, INPUT, CONTINUOUS, "m", 0.0, "sphere " #k " centre at the step start, y") \
    X(sphere_##k##_cz, INPUT, CONTINUOUS, "m", 0.0, "sphere " #k " centre at the step start, z") \
    X(sphere_##k##_radius, INPUT, CONTINUOUS, "m", 0.0, "sphere " #k " radius (0 = slot unused)") \
    X(sphere_##k##_vx, INPUT, CONTINUOUS, "m/s", 0.0, "sphere " #k " centre velocity, x") \
    X(sphere_##k##_vy, INPUT, CONTINUOUS, "m/s", 0.0, "sphere " #k " centre velocity, y") \
    X(sphere_##k##_vz, INPUT, CONTINUOUS, "m/s", 0.0, "sphere " #k " centre velocity, z") \
    X(sphere_##k##_stiffness, INPUT, CONTINUOUS, "N/m", 2000.0, "sphere " #k " Hunt-Crossley stiffness k_c") \
    X(sphere_##k##_damping, INPUT, CONTINUOUS, "s/m", 0.3, "sphere " #k " Hunt-Crossley damping alpha_HC") \
    X(sphere_##k##_stiffening, INPUT, CONTINUOUS, "m", 0.0, "sphere " #k " stiffening depth (0 = none)")

/* The scripted force pulse at contact site j. */
#define PULSE_VARIABLES(X, j) \
    X(pulse_##j##_onset, INPUT, CONTINUOUS, "s", 0.0, "scripted force pulse at site " #j ": start time") \
    X(pulse_##j##_duration, INPUT, CONTINUOUS, "s", 0.0, "pulse " #j " duration (0 = no pulse)") \
    X(pulse_##j##_peak, INPUT, CONTINUOUS, "N", 0.0, "pulse " #j " peak force") \
    X(pulse_##j##_dir_x, INPUT, CONTINUOUS, "1", 1.0, "pulse " #j " direction, x (normalised by the FMU)") \
    X(pulse_##j##_dir_y, INPUT, CONTINUOUS, "1", 0.0, "pulse " #j " direction, y") \
    X(pulse_##j##_dir_z, INPUT, CONTINUOUS, "1", 0.0, "pulse " #j " direction, z") \
    X(pulse_##j##_shape, INPUT, CONTINUOUS, "1", 0.0, "pulse " #j " shape: 0 = half-sine, 1 = rectangle")

/* The truth of contact site j; (ref_x, ref_y, ref_z) are the reference point's start values (the model's start
 * pose). */
#define SITE_VARIABLES(X, j, ref_x, ref_y, ref_z) \
    X(site_##j##_ref_x, OUTPUT, CONTINUOUS, "m", ref_x, "truth: site " #j " reference point (where obstacles and pulses act), x") \
    X(site_##j##_ref_y, OUTPUT, CONTINUOUS, "m", ref_y, "truth: site " #j " reference point, y") \
    X(site_##j##_ref_z, OUTPUT, CONTINUOUS, "m", ref_z, "truth: site " #j " reference point, z") \
    X(site_##j##_contact, OUTPUT, CONTINUOUS, "1", 0.0, "truth: 1 while any obstacle or pulse force acts on site " #j ", else 0") \
    X(site_##j##_force_x, OUTPUT, CONTINUOUS, "N", 0.0, "truth: total external force on site " #j " (obstacles + pulse), x") \
    X(site_##j##_force_y, OUTPUT, CONTINUOUS, "N", 0.0, "truth: total external force on site " #j ", y") \
    X(site_##j##_force_z, OUTPUT, CONTINUOUS, "N", 0.0, "truth: total external force on site " #j ", z") \
    X(site_##j##_point_x, OUTPUT, CONTINUOUS, "m", 0.0, "truth: where that force acts while site_" #j "_contact is 1 (else 0), x") \
    X(site_##j##_point_y, OUTPUT, CONTINUOUS, "m", 0.0, "truth: contact point of site " #j ", y") \
    X(site_##j##_point_z, OUTPUT, CONTINUOUS, "m", 0.0, "truth: contact point of site " #j ", z") \
    X(site_##j##_impulse_x, OUTPUT, CONTINUOUS, "N.s", 0.0, "truth: impulse of site_" #j "_force over the last step, x") \
    X(site_##j##_impulse_y, OUTPUT, CONTINUOUS, "N.s", 0.0, "truth: impulse of site_" #j "_force over the last step, y") \
    X(site_##j##_impulse_z, OUTPUT, CONTINUOUS, "N.s", 0.0, "truth: impulse of site_" #j "_force over the last step, z")

/* Optional, right after SITE_VARIABLES(X, j, ...): the unit direction a force at site j cannot move (0 vector where
 * every direction is observable); (x, y, z) are its start values. */
#define SITE_UNOBSERVABLE_VARIABLES(X, j, x, y, z) \
    X(site_##j##_unobservable_x, OUTPUT, CONTINUOUS, "1", x, "truth: unit direction a force at site " #j " cannot move, x") \
    X(site_##j##_unobservable_y, OUTPUT, CONTINUOUS, "1", y, "truth: unobservable direction at site " #j ", y") \
    X(site_##j##_unobservable_z, OUTPUT, CONTINUOUS, "1", z, "truth: unobservable direction at site " #j ", z")

/* The normal force of one slot on the robot (all sites) at the step end. */
#define OBSTACLE_FORCE_VARIABLE(X, k) \
    X(obstacle_##k##_force, OUTPUT, CONTINUOUS, "N", 0.0, "truth: normal force of obstacle " #k " on the robot")
#define SPHERE_FORCE_VARIABLE(X, k) \
    X(sphere_##k##_force, OUTPUT, CONTINUOUS, "N", 0.0, "truth: normal force of sphere " #k " on the robot")

/* Every slot of the model: the inputs of slots 1..N_OBSTACLES, then of spheres 1..N_SPHERES (ObstacleSlots' two
 * blocks); and their force outputs in the same order (obstacle_slots_force's normal_forces). */
#define OBSTACLE_SLOT_INPUTS(X) \
    RIG_REPEAT(N_OBSTACLES, OBSTACLE_VARIABLES, X) RIG_REPEAT(N_SPHERES, SPHERE_VARIABLES, X)
#define OBSTACLE_SLOT_FORCES(X) \
    RIG_REPEAT(N_OBSTACLES, OBSTACLE_FORCE_VARIABLE, X) RIG_REPEAT(N_SPHERES, SPHERE_FORCE_VARIABLE, X)

/* The parameters of the shared Hunt-Crossley contact law (contact.h's CONTACT_LAW_FIELDS, in this order). */
#define CONTACT_LAW_VARIABLES(X) \
    X(contact_exponent, PARAMETER, FIXED, "1", 1.0, "Hunt-Crossley exponent n") \
    X(friction_mu, PARAMETER, FIXED, "1", 0.0, "Coulomb friction coefficient at the contact sites (0 = frictionless)") \
    X(friction_v_eps, PARAMETER, FIXED, "m/s", 1e-3, "friction regularisation velocity")

/* Declared ranges, RANGE(name, min, max), inclusive, of the interface inputs that have one (FMI min/max: the layer
 * refuses a value outside, the rig refuses a plan that scripts one). The bounds that are a model's own it defines
 * before including this header: MODEL_MAX_PULSE_PEAK [N] and MODEL_MAX_CONTACT_STIFFNESS [N/m]. */
#define PULSE_RANGES(RANGE, j) \
    RANGE(pulse_##j##_duration, 0.0, INFINITY) RANGE(pulse_##j##_peak, 0.0, MODEL_MAX_PULSE_PEAK) \
    RANGE(pulse_##j##_shape, 0.0, 1.0)
#define OBSTACLE_RANGES(RANGE, k) \
    RANGE(obstacle_##k##_stiffness, 0.0, MODEL_MAX_CONTACT_STIFFNESS) RANGE(obstacle_##k##_damping, 0.0, INFINITY) \
    RANGE(obstacle_##k##_stiffening, 0.0, INFINITY)
#define SPHERE_RANGES(RANGE, k) \
    RANGE(sphere_##k##_radius, 0.0, INFINITY) RANGE(sphere_##k##_stiffness, 0.0, MODEL_MAX_CONTACT_STIFFNESS) \
    RANGE(sphere_##k##_damping, 0.0, INFINITY) RANGE(sphere_##k##_stiffening, 0.0, INFINITY)
#define OBSTACLE_SLOT_RANGES(RANGE) \
    RIG_REPEAT(N_OBSTACLES, OBSTACLE_RANGES, RANGE) RIG_REPEAT(N_SPHERES, SPHERE_RANGES, RANGE)
/* The shared contact law's parameter ranges. */
#define CONTACT_LAW_RANGES(RANGE) \
    RANGE(contact_exponent, 1.0, INFINITY) RANGE(friction_mu, 0.0, INFINITY) RANGE(friction_v_eps, 0.0, INFINITY)

/* RIG_REPEAT(n, M, X): M(X, 1) M(X, 2) ... M(X, n), for an integer literal n (or a macro for one) from 0 to 16. */
#define RIG_REPEAT(n, M, X) RIG_REPEAT_(n, M, X)
#define RIG_REPEAT_(n, M, X) RIG_REPEAT_##n(M, X)
#define RIG_REPEAT_0(M, X)
#define RIG_REPEAT_1(M, X) M(X, 1)
#define RIG_REPEAT_2(M, X) RIG_REPEAT_1(M, X) M(X, 2)
#define RIG_REPEAT_3(M, X) RIG_REPEAT_2(M, X) M(X, 3)
#define RIG_REPEAT_4(M, X) RIG_REPEAT_3(M, X) M(X, 4)
#define RIG_REPEAT_5(M, X) RIG_REPEAT_4(M, X) M(X, 5)
#define RIG_REPEAT_6(M, X) RIG_REPEAT_5(M, X) M(X, 6)
#define RIG_REPEAT_7(M, X) RIG_REPEAT_6(M, X) M(X, 7)
#define RIG_REPEAT_8(M, X) RIG_REPEAT_7(M, X) M(X, 8)
#define RIG_REPEAT_9(M, X) RIG_REPEAT_8(M, X) M(X, 9)
#define RIG_REPEAT_10(M, X) RIG_REPEAT_9(M, X) M(X, 10)
#define RIG_REPEAT_11(M, X) RIG_REPEAT_10(M, X) M(X, 11)
#define RIG_REPEAT_12(M, X) RIG_REPEAT_11(M, X) M(X, 12)
#define RIG_REPEAT_13(M, X) RIG_REPEAT_12(M, X) M(X, 13)
#define RIG_REPEAT_14(M, X) RIG_REPEAT_13(M, X) M(X, 14)
#define RIG_REPEAT_15(M, X) RIG_REPEAT_14(M, X) M(X, 15)
#define RIG_REPEAT_16(M, X) RIG_REPEAT_15(M, X) M(X, 16)

#endif
