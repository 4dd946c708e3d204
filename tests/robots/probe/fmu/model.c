/* Probe physics: m a = -k x - c v + m g + F_cmd + F_obstacles + F_pulse, the mass being the one contact site. */
#include <stdio.h>
#include <string.h>

#include "contact.h"
#include "model_api.h"
#include "pulse.h"
#include "site.h"

/* The model indexes these groups as VR_<first> + i: the table must keep them contiguous and in order. */
_Static_assert(VR_obstacle_2_nx - VR_obstacle_1_nx == HALF_SPACE_FIELDS && VR_sphere_1_stiffening - VR_sphere_1_cx ==
               SPHERE_FIELDS - 1, "obstacle inputs contiguous, in contact.h's order");
_Static_assert(VR_friction_v_eps - VR_contact_exponent == CONTACT_LAW_FIELDS - 1, "contact law parameters contiguous");
_Static_assert(VR_pulse_1_shape - VR_pulse_1_onset == PULSE_FIELDS - 1, "pulse inputs contiguous, in pulse.h's order");
_Static_assert(VR_F_cmd_z - VR_F_cmd_x == 2 && VR_pos_z - VR_pos_x == 2 && VR_vel_z - VR_vel_x == 2 &&
               VR_spring_force_z - VR_spring_force_x == 2 && VR_pos_x_start + 3 == VR_vel_x_start &&
               VR_g_z - VR_g_x == 2, "vectors contiguous");
_Static_assert(VR_site_1_impulse_z - VR_site_1_ref_x == SITE_FIELDS - 1, "site outputs contiguous, in site.h's order");
_Static_assert(VR_sphere_1_force - VR_obstacle_1_force == N_OBSTACLES + N_SPHERES - 1,
               "slot forces contiguous, half-spaces then spheres (obstacle_slots_force's order)");

static int reject(char *why, size_t why_size, const char *reason) {
    snprintf(why, why_size, "%s", reason);
    return 1;
}

int model_prepare(ModelData *data, const double *v, char *why, size_t why_size) {
    if (!(v[VR_m] > 0.0)) return reject(why, why_size, "m must be positive");
    if (!(v[VR_k] >= 0.0) || !(v[VR_c] >= 0.0)) return reject(why, why_size, "k and c must not be negative");
    if (contact_law_from_parameters(&v[VR_contact_exponent], &data->contact_law, why, why_size)) return 1;
    data->step_start = v[VR_time];
    data->pulse_on = 0;
    return 0;
}

void model_start_state(const ModelData *data, const double *v, double *x) {
    (void)data;
    memset(x, 0, N_STATES * sizeof *x);
    for (int r = 0; r < 3; r++) {
        x[X_POS_X + r] = v[VR_pos_x_start + r];
        x[X_VEL_X + r] = v[VR_vel_x_start + r];
    }
}

void model_begin_step(ModelData *data, const double *v, double t, double *x) {
    (void)v;
    data->step_start = t;
    x[X_IMPULSE_X] = x[X_IMPULSE_Y] = x[X_IMPULSE_Z] = 0.0;
}

double model_begin_segment(ModelData *data, const double *v, double t0, double t1) {
    return pulse_segment_end(&v[VR_pulse_1_onset], t0, t1, &data->pulse_on);
}

/* Obstacles and pulse on the mass at t; `pulse_inside` says whether t lies within the pulse; each slot's normal
 * force goes to normal_forces. */
static void mass_loads(const ModelData *data, const double *v, double t, const double *x, int pulse_inside,
                       SiteLoads *mass, double *normal_forces) {
    ObstacleSlots slots = {&v[VR_obstacle_1_nx], N_OBSTACLES, &v[VR_sphere_1_cx], N_SPHERES};
    site_loads(&slots, &data->contact_law, t - data->step_start, &v[VR_pulse_1_onset], pulse_inside, t,
               &x[X_POS_X], &x[X_VEL_X], mass, normal_forces);
}

void model_derivatives(const ModelData *data, const double *v, double t, const double *x, double *dx) {
    SiteLoads mass;
    double normal_forces[N_OBSTACLES + N_SPHERES];
    mass_loads(data, v, t, x, data->pulse_on, &mass, normal_forces);
    for (int r = 0; r < 3; r++) {
        double spring = -v[VR_k] * x[X_POS_X + r] - v[VR_c] * x[X_VEL_X + r];
        double applied = v[VR_m] * v[VR_g_x + r] + v[VR_F_cmd_x + r] + mass.force[r];
        dx[X_POS_X + r] = x[X_VEL_X + r];
        dx[X_VEL_X + r] = (spring + applied) / v[VR_m];
        dx[X_IMPULSE_X + r] = mass.force[r];
    }
}

void model_outputs(const ModelData *data, double *v, double t, const double *x) {
    SiteLoads mass;
    mass_loads(data, v, t, x, pulse_acts_before(&v[VR_pulse_1_onset], t), &mass, &v[VR_obstacle_1_force]);
    for (int r = 0; r < 3; r++) {
        v[VR_pos_x + r] = x[X_POS_X + r];
        v[VR_vel_x + r] = x[X_VEL_X + r];
        v[VR_spring_force_x + r] = -v[VR_k] * x[X_POS_X + r];
    }
    site_outputs(&v[VR_site_1_ref_x], &x[X_POS_X], &mass, &x[X_IMPULSE_X]);
}
