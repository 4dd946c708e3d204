/* Tendril physics (MODELS.md §4a): one inextensible constant-curvature section with a tip mass, three tendons
 * at offset R (motor-position or tension actuation), optional distributed rod mass, Hunt–Crossley tip contact
 * with moving half-spaces and spheres, and a scripted tip force pulse. The tip is the one contact site of
 * docs/fmu-interface.md. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "cc_section.h"
#include "contact.h"
#include "model_api.h"
#include "pulse.h"
#include "site.h"

#define PI 3.14159265358979323846
#define N_TENDONS 3

/* The model indexes these groups as VR_<first> + i: the table must keep them contiguous and in order. */
_Static_assert(VR_obstacle_2_nx - VR_obstacle_1_nx == HALF_SPACE_FIELDS && VR_obstacle_1_stiffening - VR_obstacle_1_nx ==
               HALF_SPACE_FIELDS - 1, "obstacle inputs must be contiguous, in half_space_from_inputs' order");
_Static_assert(VR_sphere_2_cx - VR_sphere_1_cx == SPHERE_FIELDS && VR_sphere_1_radius - VR_sphere_1_cx == 3 &&
               VR_sphere_1_stiffening - VR_sphere_1_cx == SPHERE_FIELDS - 1,
               "sphere inputs must be contiguous, in sphere_from_inputs' order");
_Static_assert(VR_friction_v_eps - VR_contact_exponent == CONTACT_LAW_FIELDS - 1, "contact law parameters contiguous");
_Static_assert(VR_u_cmd_3 - VR_u_cmd_1 == 2 && VR_T_cmd_3 - VR_T_cmd_1 == 2, "commands must be contiguous");
_Static_assert(VR_L_3 - VR_L_1 == 2 && VR_dL_3 - VR_dL_1 == 2 && VR_T_3 - VR_T_1 == 2 && VR_u_3 - VR_u_1 == 2,
               "tendon outputs must be contiguous");
_Static_assert(VR_tip_z - VR_tip_x == 2 && VR_tip_vz - VR_tip_vx == 2 && VR_F_contact_z - VR_F_contact_x == 2 &&
               VR_F_external_z - VR_F_external_x == 2 && VR_site_1_unobservable_z - VR_site_1_unobservable_x == 2,
               "vector outputs must be contiguous");
_Static_assert(VR_site_1_impulse_z - VR_site_1_ref_x == SITE_FIELDS - 1, "site outputs contiguous, in site.h's order");
_Static_assert(VR_sphere_2_force - VR_obstacle_1_force == N_OBSTACLES + N_SPHERES - 1,
               "slot forces contiguous, half-spaces then spheres (obstacle_slots_force's order)");
_Static_assert(VR_pulse_1_shape - VR_pulse_1_onset == PULSE_FIELDS - 1, "pulse inputs contiguous, in pulse.h's order");

/* Gauss–Legendre, 4 points on [-1, 1]. */
static const double GAUSS_NODES[4] = {-0.8611363115940526, -0.3399810435848563, 0.3399810435848563,
                                      0.8611363115940526};
static const double GAUSS_WEIGHTS[4] = {0.3478548451374538, 0.6521451548625461, 0.6521451548625461,
                                        0.3478548451374538};

static int reject(char *why, size_t why_size, const char *reason) {
    snprintf(why, why_size, "%s", reason);
    return 1;
}

int model_prepare(ModelData *data, const double *v, char *why, size_t why_size) {
    if (!(v[VR_s] > 0.0)) return reject(why, why_size, "s must be positive");
    if (!(v[VR_m_tip] > 0.0)) return reject(why, why_size, "m_tip must be positive");
    if (!(v[VR_m_rod] >= 0.0)) return reject(why, why_size, "m_rod must not be negative");
    if (!(v[VR_R] > 0.0)) return reject(why, why_size, "R must be positive");
    /* A rod without bending stiffness holds no posture (MODELS.md §4a): EI must be positive. */
    if (!(v[VR_EI] > 0.0)) return reject(why, why_size, "EI must be positive");
    if (!(v[VR_k_t] > 0.0) || !(v[VR_c_t] >= 0.0) || !(v[VR_B] >= 0.0))
        return reject(why, why_size, "c_t and B must not be negative and k_t must be positive");
    if (!(v[VR_T_max] >= 0.0)) return reject(why, why_size, "T_max must not be negative");
    if (!(v[VR_tau_m] > 0.0)) return reject(why, why_size, "tau_m must be positive");
    if (v[VR_actuation] != 0.0 && v[VR_actuation] != 1.0)
        return reject(why, why_size, "actuation must be 0 (motor position) or 1 (tension)");
    if (contact_law_from_parameters(&v[VR_contact_exponent], &data->contact_law, why, why_size)) return 1;
    data->bending_stiffness = v[VR_EI] / v[VR_s];
    for (int i = 0; i < N_TENDONS; i++) {
        double angle = 2.0 * PI * i / N_TENDONS;
        data->tendon_dir[i][0] = cos(angle);
        data->tendon_dir[i][1] = sin(angle);
    }
    for (int j = 0; j < 4; j++) {
        data->rod_xi[j] = 0.5 * (1.0 + GAUSS_NODES[j]);
        data->rod_mass[j] = v[VR_m_rod] * 0.5 * GAUSS_WEIGHTS[j];
    }
    data->step_start = v[VR_time];
    data->pulse_on = 0;
    return 0;
}

void model_start_state(const ModelData *data, const double *v, double *x) {
    (void)data;
    memset(x, 0, N_STATES * sizeof *x);
    x[X_THETA_X] = v[VR_theta_x_start];
    x[X_THETA_Y] = v[VR_theta_y_start];
    x[X_DTHETA_X] = v[VR_dtheta_x_start];
    x[X_DTHETA_Y] = v[VR_dtheta_y_start];
    /* Motors start where they are commanded, so a held posture starts at rest. */
    x[X_MOTOR_1] = v[VR_u_cmd_1];
    x[X_MOTOR_2] = v[VR_u_cmd_2];
    x[X_MOTOR_3] = v[VR_u_cmd_3];
}

void model_begin_step(ModelData *data, const double *v, double t, double *x) {
    (void)v;
    data->step_start = t;
    x[X_IMPULSE_X] = x[X_IMPULSE_Y] = x[X_IMPULSE_Z] = 0.0;
}

double model_begin_segment(ModelData *data, const double *v, double t0, double t1) {
    return pulse_segment_end(&v[VR_pulse_1_onset], t0, t1, &data->pulse_on);
}

/* Obstacles and pulse on the tip at t; `pulse_inside` says whether t lies within the pulse; each slot's normal force
 * goes to normal_forces. */
static void tip_loads(const ModelData *data, const double *v, double t, const double p[3], const double vel[3],
                      int pulse_inside, SiteLoads *tip, double *normal_forces) {
    ObstacleSlots slots = {&v[VR_obstacle_1_nx], N_OBSTACLES, &v[VR_sphere_1_cx], N_SPHERES};
    site_loads(&slots, &data->contact_law, t - data->step_start, &v[VR_pulse_1_onset], pulse_inside, t, p, vel, tip,
               normal_forces);
}

/* Tendon tensions from the state (motor-position mode) or the clamped commands (tension mode). */
static void tendon_tensions(const ModelData *data, const double *v, const double *x, double tension[N_TENDONS]) {
    for (int i = 0; i < N_TENDONS; i++) {
        if (v[VR_actuation] == 1.0) {
            double command = v[VR_T_cmd_1 + i];
            tension[i] = command < 0.0 ? 0.0 : (command > v[VR_T_max] ? v[VR_T_max] : command);
            continue;
        }
        const double *u = data->tendon_dir[i];
        double motor_rate = (v[VR_u_cmd_1 + i] - x[X_MOTOR_1 + i]) / v[VR_tau_m];
        double stretch = -v[VR_R] * (u[0] * x[X_THETA_X] + u[1] * x[X_THETA_Y]) + x[X_MOTOR_1 + i] + v[VR_T0] / v[VR_k_t];
        double stretch_rate = -v[VR_R] * (u[0] * x[X_DTHETA_X] + u[1] * x[X_DTHETA_Y]) + motor_rate;
        double force = v[VR_k_t] * stretch + v[VR_c_t] * stretch_rate;
        tension[i] = (stretch > 0.0 && force > 0.0) ? force : 0.0;
    }
}

/* Accumulate m J^T J into the mass matrix and J^T m (g - h) into the right-hand side. */
static void add_point_mass(double mass, const double jacobian[3][2], const double bias[3], const double gravity[3],
                           double inertia[2][2], double rhs[2]) {
    for (int a = 0; a < 2; a++) {
        for (int b = 0; b < 2; b++) {
            double sum = 0.0;
            for (int r = 0; r < 3; r++) sum += jacobian[r][a] * jacobian[r][b];
            inertia[a][b] += mass * sum;
        }
        for (int r = 0; r < 3; r++) rhs[a] += jacobian[r][a] * mass * (gravity[r] - bias[r]);
    }
}

static void add_rod_mass(const ModelData *data, const double *v, const double theta[2], const double dtheta[2],
                         const double gravity[3], double inertia[2][2], double rhs[2]) {
    for (int j = 0; j < 4; j++) {
        double xi = data->rod_xi[j];
        double point_theta[2] = {xi * theta[0], xi * theta[1]};
        BendFunctions f;
        double jacobian[3][2], bias[3];
        bend_functions(point_theta[0] * point_theta[0] + point_theta[1] * point_theta[1], &f);
        cc_tip_jacobian(v[VR_s], point_theta, &f, jacobian);
        cc_tip_bias(v[VR_s], point_theta, dtheta, &f, bias);
        for (int r = 0; r < 3; r++) {
            jacobian[r][0] *= xi * xi;
            jacobian[r][1] *= xi * xi;
            bias[r] *= xi * xi * xi;
        }
        add_point_mass(data->rod_mass[j], jacobian, bias, gravity, inertia, rhs);
    }
}

void model_derivatives(const ModelData *data, const double *v, double t, const double *x, double *dx) {
    const double theta[2] = {x[X_THETA_X], x[X_THETA_Y]};
    const double dtheta[2] = {x[X_DTHETA_X], x[X_DTHETA_Y]};
    const double gravity[3] = {v[VR_g_x], v[VR_g_y], v[VR_g_z]};
    BendFunctions f;
    double jacobian[3][2], bias[3], p[3], vel[3];
    bend_functions(theta[0] * theta[0] + theta[1] * theta[1], &f);
    cc_tip_position(v[VR_s], theta, &f, p);
    cc_tip_jacobian(v[VR_s], theta, &f, jacobian);
    cc_tip_bias(v[VR_s], theta, dtheta, &f, bias);
    for (int r = 0; r < 3; r++) vel[r] = jacobian[r][0] * dtheta[0] + jacobian[r][1] * dtheta[1];

    SiteLoads tip;
    double normal_forces[N_OBSTACLES + N_SPHERES];
    tip_loads(data, v, t, p, vel, data->pulse_on, &tip, normal_forces);
    double inertia[2][2] = {{0.0, 0.0}, {0.0, 0.0}}, rhs[2] = {0.0, 0.0};
    add_point_mass(v[VR_m_tip], jacobian, bias, gravity, inertia, rhs);
    for (int a = 0; a < 2; a++) {
        for (int r = 0; r < 3; r++) rhs[a] += jacobian[r][a] * tip.force[r];
    }
    if (v[VR_m_rod] > 0.0) add_rod_mass(data, v, theta, dtheta, gravity, inertia, rhs);

    double tension[N_TENDONS];
    tendon_tensions(data, v, x, tension);
    for (int i = 0; i < N_TENDONS; i++) {
        rhs[0] += v[VR_R] * tension[i] * data->tendon_dir[i][0];
        rhs[1] += v[VR_R] * tension[i] * data->tendon_dir[i][1];
    }
    for (int a = 0; a < 2; a++) rhs[a] -= data->bending_stiffness * theta[a] + v[VR_B] * dtheta[a];

    double det = inertia[0][0] * inertia[1][1] - inertia[0][1] * inertia[1][0];
    dx[X_THETA_X] = dtheta[0];
    dx[X_THETA_Y] = dtheta[1];
    dx[X_DTHETA_X] = (inertia[1][1] * rhs[0] - inertia[0][1] * rhs[1]) / det;
    dx[X_DTHETA_Y] = (inertia[0][0] * rhs[1] - inertia[1][0] * rhs[0]) / det;
    for (int i = 0; i < N_TENDONS; i++) {
        dx[X_MOTOR_1 + i] = v[VR_actuation] == 1.0 ? 0.0 : (v[VR_u_cmd_1 + i] - x[X_MOTOR_1 + i]) / v[VR_tau_m];
    }
    for (int r = 0; r < 3; r++) dx[X_IMPULSE_X + r] = tip.force[r];
}

static void tendon_outputs(const ModelData *data, double *v, const double *x) {
    double tension[N_TENDONS];
    tendon_tensions(data, v, x, tension);
    for (int i = 0; i < N_TENDONS; i++) {
        const double *u = data->tendon_dir[i];
        double shortening = v[VR_R] * (u[0] * x[X_THETA_X] + u[1] * x[X_THETA_Y]);
        v[VR_L_1 + i] = v[VR_s] - shortening;
        v[VR_dL_1 + i] = -shortening;
        v[VR_T_1 + i] = tension[i];
        /* Tension mode: the reel-in a position-controlled motor would need for this tension. */
        v[VR_u_1 + i] = v[VR_actuation] == 1.0 ? (tension[i] - v[VR_T0]) / v[VR_k_t] + shortening : x[X_MOTOR_1 + i];
    }
}

void model_outputs(const ModelData *data, double *v, double t, const double *x) {
    const double theta[2] = {x[X_THETA_X], x[X_THETA_Y]};
    const double dtheta[2] = {x[X_DTHETA_X], x[X_DTHETA_Y]};
    BendFunctions f;
    double jacobian[3][2], p[3], vel[3];
    bend_functions(theta[0] * theta[0] + theta[1] * theta[1], &f);
    cc_tip_position(v[VR_s], theta, &f, p);
    cc_tip_jacobian(v[VR_s], theta, &f, jacobian);
    for (int r = 0; r < 3; r++) vel[r] = jacobian[r][0] * dtheta[0] + jacobian[r][1] * dtheta[1];

    SiteLoads tip;
    tip_loads(data, v, t, p, vel, pulse_acts_before(&v[VR_pulse_1_onset], t), &tip, &v[VR_obstacle_1_force]);

    tendon_outputs(data, v, x);
    v[VR_theta_x] = theta[0];
    v[VR_theta_y] = theta[1];
    v[VR_dtheta_x] = dtheta[0];
    v[VR_dtheta_y] = dtheta[1];
    for (int r = 0; r < 3; r++) {
        v[VR_tip_x + r] = p[r];
        v[VR_tip_vx + r] = vel[r];
        v[VR_F_contact_x + r] = tip.obstacle_force[r];
        v[VR_F_external_x + r] = tip.pulse_force[r];
    }
    /* The one contact site, the tip (docs/fmu-interface.md). */
    site_outputs(&v[VR_site_1_ref_x], p, &tip, &x[X_IMPULSE_X]);
    cc_unobservable_direction(jacobian, &v[VR_site_1_unobservable_x]);
}
