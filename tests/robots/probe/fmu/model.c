/* Probe physics: m a = -k x - c v + m g + F_cmd + F_obstacles + F_pulse, the mass being the one contact site. */
#include <stdio.h>
#include <string.h>

#include "contact.h"
#include "model_api.h"
#include "pulse.h"

/* The model indexes these groups as VR_<first> + i: the table must keep them contiguous and in order. */
_Static_assert(VR_obstacle_2_nx - VR_obstacle_1_nx == HALF_SPACE_FIELDS && VR_sphere_1_damping - VR_sphere_1_cx ==
               SPHERE_FIELDS - 1, "obstacle inputs contiguous, in contact.h's order");
_Static_assert(VR_pulse_1_shape - VR_pulse_1_onset == PULSE_FIELDS - 1, "pulse inputs contiguous, in pulse.h's order");
_Static_assert(VR_F_cmd_z - VR_F_cmd_x == 2 && VR_pos_z - VR_pos_x == 2 && VR_vel_z - VR_vel_x == 2 &&
               VR_spring_force_z - VR_spring_force_x == 2 && VR_site_1_ref_z - VR_site_1_ref_x == 2 &&
               VR_site_1_force_z - VR_site_1_force_x == 2 && VR_site_1_point_z - VR_site_1_point_x == 2 &&
               VR_site_1_impulse_z - VR_site_1_impulse_x == 2 && VR_pos_x_start + 3 == VR_vel_x_start &&
               VR_g_z - VR_g_x == 2, "vectors contiguous");
_Static_assert(VR_sphere_1_force - VR_obstacle_1_force == N_OBSTACLES + N_SPHERES - 1,
               "slot forces contiguous, half-spaces then spheres (obstacle_slots_force's order)");

/* Obstacle and pulse loads on the mass at one instant. */
typedef struct {
    double force[3];                                /* obstacles + pulse */
    double normal_force[N_OBSTACLES + N_SPHERES];   /* per slot: half-spaces, then spheres */
    int in_contact;                                 /* any obstacle or pulse force acts */
} SiteLoads;

static int reject(char *why, size_t why_size, const char *reason) {
    snprintf(why, why_size, "%s", reason);
    return 1;
}

int model_prepare(ModelData *data, const double *v, char *why, size_t why_size) {
    if (!(v[VR_m] > 0.0)) return reject(why, why_size, "m must be positive");
    if (!(v[VR_k] >= 0.0) || !(v[VR_c] >= 0.0)) return reject(why, why_size, "k and c must not be negative");
    if (!(v[VR_contact_exponent] >= 1.0)) return reject(why, why_size, "contact_exponent must be at least 1");
    if (!(v[VR_friction_v_eps] > 0.0)) return reject(why, why_size, "friction_v_eps must be positive");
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

static void site_loads(const ModelData *data, const double *v, double t, const double *x, int pulse_inside,
                       SiteLoads *site) {
    ContactLaw law = {v[VR_contact_exponent], v[VR_friction_mu], v[VR_friction_v_eps]};
    ObstacleSlots slots = {&v[VR_obstacle_1_nx], N_OBSTACLES, &v[VR_sphere_1_cx], N_SPHERES};
    double pulse[3];
    site->force[0] = site->force[1] = site->force[2] = 0.0;
    site->in_contact = obstacle_slots_force(&slots, &law, t - data->step_start, &x[X_POS_X], &x[X_VEL_X],
                                            site->force, site->normal_force);
    pulse_force(&v[VR_pulse_1_onset], pulse_inside, t, pulse);
    for (int r = 0; r < 3; r++) {
        site->force[r] += pulse[r];
        site->in_contact |= pulse[r] != 0.0;
    }
}

void model_derivatives(const ModelData *data, const double *v, double t, const double *x, double *dx) {
    SiteLoads site;
    site_loads(data, v, t, x, data->pulse_on, &site);
    for (int r = 0; r < 3; r++) {
        double spring = -v[VR_k] * x[X_POS_X + r] - v[VR_c] * x[X_VEL_X + r];
        double applied = v[VR_m] * v[VR_g_x + r] + v[VR_F_cmd_x + r] + site.force[r];
        dx[X_POS_X + r] = x[X_VEL_X + r];
        dx[X_VEL_X + r] = (spring + applied) / v[VR_m];
        dx[X_IMPULSE_X + r] = site.force[r];
    }
}

void model_outputs(const ModelData *data, double *v, double t, const double *x) {
    SiteLoads site;
    site_loads(data, v, t, x, pulse_acts_before(&v[VR_pulse_1_onset], t), &site);
    for (int r = 0; r < 3; r++) {
        v[VR_pos_x + r] = x[X_POS_X + r];
        v[VR_vel_x + r] = x[X_VEL_X + r];
        v[VR_spring_force_x + r] = -v[VR_k] * x[X_POS_X + r];
        v[VR_site_1_ref_x + r] = x[X_POS_X + r];
        v[VR_site_1_force_x + r] = site.force[r];
        v[VR_site_1_point_x + r] = site.in_contact ? x[X_POS_X + r] : 0.0;
        v[VR_site_1_impulse_x + r] = x[X_IMPULSE_X + r];
    }
    v[VR_site_1_contact] = site.in_contact ? 1.0 : 0.0;
    for (int k = 0; k < N_OBSTACLES + N_SPHERES; k++) v[VR_obstacle_1_force + k] = site.normal_force[k];
}
