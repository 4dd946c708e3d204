/* OctArm physics (MODELS.md §4b): up to three extensible constant-curvature sections, base to tip, each bent and
 * stretched by three McKibben extensor groups (Chou & Hannaford, with bladder spring and damping) fed by pressure
 * regulators whose pressure also follows the gas compression of the muscle volume; point masses at the section
 * tips, which are the three contact sites of docs/fmu-interface.md (obstacles and one scripted pulse each). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "cc_chain.h"
#include "contact.h"
#include "linear_solve.h"
#include "model_api.h"
#include "pulse.h"
#include "site.h"

#define PI 3.14159265358979323846
#define MUSCLES_PER_SECTION 3
#define EQUILIBRIUM_ITERATIONS 60

/* The model indexes these groups as VR_<first> + i: the table must keep them contiguous and in order. */
_Static_assert(VR_obstacle_2_nx - VR_obstacle_1_nx == HALF_SPACE_FIELDS && VR_obstacle_1_stiffening - VR_obstacle_1_nx ==
               HALF_SPACE_FIELDS - 1, "obstacle inputs must be contiguous, in half_space_from_inputs' order");
_Static_assert(VR_sphere_2_cx - VR_sphere_1_cx == SPHERE_FIELDS && VR_sphere_1_stiffening - VR_sphere_1_cx ==
               SPHERE_FIELDS - 1, "sphere inputs must be contiguous, in sphere_from_inputs' order");
_Static_assert(VR_friction_v_eps - VR_contact_exponent == CONTACT_LAW_FIELDS - 1, "contact law parameters contiguous");
_Static_assert(VR_m_3 - VR_m_1 == 2 && VR_R_3 - VR_R_1 == 2 && VR_n_par_3 - VR_n_par_1 == 2,
               "section parameters contiguous");
_Static_assert(VR_s_start_2 - VR_s_start_1 == 3 && VR_theta_y_start_1 - VR_s_start_1 == 2,
               "start pose in q's order, section by section");
_Static_assert(VR_p_cmd_9 - VR_p_cmd_1 == 8 && VR_dL_9 - VR_dL_1 == 8 && VR_p_9 - VR_p_1 == 8,
               "muscle inputs and outputs contiguous");
_Static_assert(VR_s_2 - VR_s_1 == 12 && VR_tip_1_vz - VR_s_1 == 11 && VR_dtheta_y_1 - VR_s_1 == 5,
               "section truth blocks of 12, in SECTION_TRUTH's order");
_Static_assert(VR_pulse_2_onset - VR_pulse_1_onset == PULSE_FIELDS && VR_pulse_1_shape - VR_pulse_1_onset ==
               PULSE_FIELDS - 1, "pulse inputs contiguous, in pulse.h's order");
_Static_assert(VR_site_2_ref_x - VR_site_1_ref_x == SITE_FIELDS && VR_site_1_impulse_z - VR_site_1_ref_x ==
               SITE_FIELDS - 1, "site outputs contiguous, in site.h's order");
_Static_assert(VR_sphere_2_force - VR_obstacle_1_force == N_OBSTACLES + N_SPHERES - 1,
               "slot forces contiguous, half-spaces then spheres (obstacle_slots_force's order)");
_Static_assert(N_SECTIONS <= CC_CHAIN_MAX_SECTIONS, "the chain kinematics hold every section");

enum { SECTION_TRUTH_FIELDS = VR_s_2 - VR_s_1 };

static int reject(char *why, size_t why_size, const char *reason) {
    snprintf(why, why_size, "%s", reason);
    return 1;
}

static double clamp(double value, double low, double high) { return value < low ? low : (value > high ? high : value); }

/* The regulator's target: a command outside [0, p_max] is held at the nearest bound. */
static double pressure_target(const double *v, int muscle) { return clamp(v[VR_p_cmd_1 + muscle], 0.0, v[VR_p_max]); }

/* Muscle length and rate: L = s - R u.theta (MODELS.md §3, D2). */
static void muscle_length(const ModelData *data, int section, int i, const double *q, const double *q_dot,
                          double *length, double *rate) {
    const double *u = data->muscle_dir[i], *qj = &q[3 * section], *rj = &q_dot[3 * section];
    double offset = data->offset[section];
    *length = qj[0] - offset * (u[0] * qj[1] + u[1] * qj[2]);
    *rate = rj[0] - offset * (u[0] * rj[1] + u[1] * rj[2]);
}

/* V(L) = A0 L (1 - L^2/b^2) and V'(L) = A0 (1 - 3 L^2/b^2): the muscle's volume and p dV/dL per unit pressure. */
static double muscle_volume(const ModelData *data, double length) {
    double ratio = length / data->fiber_length;
    return data->area * length * (1.0 - ratio * ratio);
}
static double muscle_volume_slope(const ModelData *data, double length) {
    double ratio = length / data->fiber_length;
    return data->area * (1.0 - 3.0 * ratio * ratio);
}

/* Whether every muscle of the simulated sections lies inside its braid, 0 < L < b, where V > 0. */
static int muscles_in_domain(const ModelData *data, const double *q) {
    double zero[N_DOF] = {0.0};
    for (int j = 0; j < data->n_sections; j++) {
        for (int i = 0; i < MUSCLES_PER_SECTION; i++) {
            double length, rate;
            muscle_length(data, j, i, q, zero, &length, &rate);
            if (!(length > 0.0 && length < data->fiber_length)) return 0;
        }
    }
    return 1;
}

/* Generalized muscle forces J_QL^T f (f_ij = n_par [p A0 (1 - 3L^2/b^2) - k_m (L - L0) - c_m L_dot]), and, when
 * pressure_rate is given, the pressure derivatives (regulator lag plus gas compression). */
static void muscle_forces(const ModelData *data, const double *v, const double *q, const double *q_dot,
                          const double *pressure, double *generalized, double *pressure_rate) {
    for (int j = 0; j < data->n_sections; j++) {
        double offset = data->offset[j];
        for (int i = 0; i < MUSCLES_PER_SECTION; i++) {
            int muscle = MUSCLES_PER_SECTION * j + i;
            const double *u = data->muscle_dir[i];
            double length, rate;
            muscle_length(data, j, i, q, q_dot, &length, &rate);
            double p = clamp(pressure[muscle], 0.0, v[VR_p_max]);
            double slope = muscle_volume_slope(data, length);
            double force = data->in_parallel[j] * (p * slope - v[VR_k_m] * (length - v[VR_L0]) - v[VR_c_m] * rate);
            generalized[3 * j] += force;
            generalized[3 * j + 1] -= offset * u[0] * force;
            generalized[3 * j + 2] -= offset * u[1] * force;
            if (!pressure_rate) continue;
            double gas = v[VR_gamma] * (p + v[VR_p_atm]) * slope / muscle_volume(data, length) * rate;
            double dp = (pressure_target(v, muscle) - pressure[muscle]) / v[VR_tau_p] - gas;
            /* The clamp: a pressure at a bound stays there while the flow would take it beyond. */
            if ((pressure[muscle] <= 0.0 && dp < 0.0) || (pressure[muscle] >= v[VR_p_max] && dp > 0.0)) dp = 0.0;
            pressure_rate[muscle] = dp;
        }
    }
}

/* Sum_j J_j^T m_j (g - bias_j) + J_j^T F_j into rhs, and M = Sum_j m_j J_j^T J_j. */
static void add_tip_masses(const ModelData *data, const ChainKinematics *chain, const double gravity[3],
                           const double (*forces)[3], double inertia[N_DOF][N_DOF], double *rhs) {
    for (int j = 0; j < data->n_sections; j++) {
        int columns = 3 * (j + 1);
        const double (*jacobian)[CC_CHAIN_MAX_DOF] = chain->jacobian[j];
        double load[3];
        for (int r = 0; r < 3; r++) {
            load[r] = data->mass[j] * (gravity[r] - chain->bias[j][r]) + (forces ? forces[j][r] : 0.0);
        }
        for (int a = 0; a < columns; a++) {
            rhs[a] += jacobian[0][a] * load[0] + jacobian[1][a] * load[1] + jacobian[2][a] * load[2];
            if (!inertia) continue;
            for (int b = 0; b <= a; b++) {
                double sum = jacobian[0][a] * jacobian[0][b] + jacobian[1][a] * jacobian[1][b] +
                             jacobian[2][a] * jacobian[2][b];
                inertia[a][b] += data->mass[j] * sum;
            }
        }
    }
}

/* The static generalized force at rest (gravity and muscles): zero at an equilibrium. */
static void static_residual(const ModelData *data, const double *v, const double *q, const double *pressure,
                            double *residual) {
    double zero[N_DOF] = {0.0};
    const double gravity[3] = {v[VR_g_x], v[VR_g_y], v[VR_g_z]};
    ChainKinematics chain;
    memset(residual, 0, N_DOF * sizeof *residual);
    cc_chain_kinematics(data->n_sections, q, zero, &chain);
    add_tip_masses(data, &chain, gravity, NULL, NULL, residual);
    muscle_forces(data, v, q, zero, pressure, residual, NULL);
}

/* Gaussian elimination with partial pivoting: solve a x = b in place (b becomes x); 0 if a is singular. */
static int solve_linear(int n, double a[N_DOF][N_DOF], double *b) {
    for (int c = 0; c < n; c++) {
        int pivot = c;
        for (int r = c + 1; r < n; r++) {
            if (fabs(a[r][c]) > fabs(a[pivot][c])) pivot = r;
        }
        if (!(fabs(a[pivot][c]) > 0.0)) return 0;
        for (int k = 0; k < n; k++) {
            double swap = a[c][k];
            a[c][k] = a[pivot][k];
            a[pivot][k] = swap;
        }
        double swap = b[c];
        b[c] = b[pivot];
        b[pivot] = swap;
        for (int r = c + 1; r < n; r++) {
            double factor = a[r][c] / a[c][c];
            for (int k = c; k < n; k++) a[r][k] -= factor * a[c][k];
            b[r] -= factor * b[c];
        }
    }
    for (int r = n - 1; r >= 0; r--) {
        for (int k = r + 1; k < n; k++) b[r] -= a[r][k] * b[k];
        b[r] /= a[r][r];
    }
    return 1;
}

/* Newton's method on the static residual from the straight arm at rest length, with the stiffness matrix by
 * central differences; returns 1 when a step below 1e-12 (m or rad) is reached inside the muscles' domain. */
static int find_equilibrium(const ModelData *data, const double *v, const double *pressure, double *q) {
    int n = 3 * data->n_sections;
    for (int j = 0; j < data->n_sections; j++) {
        q[3 * j] = v[VR_L0];
        q[3 * j + 1] = q[3 * j + 2] = 0.0;
    }
    for (int iteration = 0; iteration < EQUILIBRIUM_ITERATIONS; iteration++) {
        double residual[N_DOF], stiffness[N_DOF][N_DOF], step[N_DOF];
        static_residual(data, v, q, pressure, residual);
        for (int c = 0; c < n; c++) {
            double plus[N_DOF], minus[N_DOF], h = 1e-7;
            double q_plus[N_DOF], q_minus[N_DOF];
            memcpy(q_plus, q, sizeof q_plus);
            memcpy(q_minus, q, sizeof q_minus);
            q_plus[c] += h;
            q_minus[c] -= h;
            static_residual(data, v, q_plus, pressure, plus);
            static_residual(data, v, q_minus, pressure, minus);
            for (int r = 0; r < n; r++) stiffness[r][c] = (plus[r] - minus[r]) / (2.0 * h);
        }
        for (int r = 0; r < n; r++) step[r] = -residual[r];
        if (!solve_linear(n, stiffness, step)) return 0;
        double largest = 0.0;
        for (int r = 0; r < n; r++) {
            q[r] += step[r];
            largest = fmax(largest, fabs(step[r]));
        }
        if (!isfinite(largest) || !muscles_in_domain(data, q)) return 0;
        if (largest < 1e-12) return 1;
    }
    return 0;
}

static int check_parameters(const double *v, char *why, size_t why_size) {
    double sections = v[VR_sections];
    if (sections != 1.0 && sections != 2.0 && sections != 3.0) return reject(why, why_size, "sections must be 1, 2 or 3");
    for (int j = 0; j < N_SECTIONS; j++) {
        if (!(v[VR_m_1 + j] > 0.0)) return reject(why, why_size, "m_1, m_2 and m_3 must be positive");
        if (!(v[VR_R_1 + j] > 0.0)) return reject(why, why_size, "R_1, R_2 and R_3 must be positive");
        double in_parallel = v[VR_n_par_1 + j];
        if (!(in_parallel >= 1.0) || in_parallel != floor(in_parallel))
            return reject(why, why_size, "n_par_1, n_par_2 and n_par_3 must be whole numbers of muscles, at least 1");
    }
    if (!(v[VR_L0] > 0.0)) return reject(why, why_size, "L0 must be positive");
    if (!(v[VR_braid_angle] > 0.0 && v[VR_braid_angle] < 0.5 * PI))
        return reject(why, why_size, "braid_angle must lie strictly between 0 and pi/2");
    if (!(v[VR_rest_diameter] > 0.0)) return reject(why, why_size, "rest_diameter must be positive");
    if (!(v[VR_k_m] >= 0.0) || !(v[VR_c_m] >= 0.0) || !(v[VR_B_axial] >= 0.0) || !(v[VR_B_bend] >= 0.0))
        return reject(why, why_size, "k_m, c_m, B_axial and B_bend must not be negative");
    if (!(v[VR_tau_p] > 0.0)) return reject(why, why_size, "tau_p must be positive");
    if (!(v[VR_gamma] >= 1.0)) return reject(why, why_size, "gamma must be at least 1");
    if (!(v[VR_p_max] > 0.0) || !(v[VR_p_atm] > 0.0)) return reject(why, why_size, "p_max and p_atm must be positive");
    if (v[VR_start_in_equilibrium] != 0.0 && v[VR_start_in_equilibrium] != 1.0)
        return reject(why, why_size, "start_in_equilibrium must be 0 or 1");
    return 0;
}

int model_prepare(ModelData *data, const double *v, char *why, size_t why_size) {
    if (check_parameters(v, why, why_size)) return 1;
    memset(data, 0, sizeof *data);
    if (contact_law_from_parameters(&v[VR_contact_exponent], &data->contact_law, why, why_size)) return 1;
    data->n_sections = (int)v[VR_sections];
    for (int j = 0; j < N_SECTIONS; j++) {
        data->mass[j] = v[VR_m_1 + j];
        data->offset[j] = v[VR_R_1 + j];
        data->in_parallel[j] = v[VR_n_par_1 + j];
    }
    for (int i = 0; i < MUSCLES_PER_SECTION; i++) {
        double angle = 2.0 * PI * i / MUSCLES_PER_SECTION;
        data->muscle_dir[i][0] = cos(angle);
        data->muscle_dir[i][1] = sin(angle);
    }
    data->fiber_length = v[VR_L0] / cos(v[VR_braid_angle]);
    double full_diameter = v[VR_rest_diameter] / sin(v[VR_braid_angle]);
    data->area = 0.25 * PI * full_diameter * full_diameter;
    data->step_start = v[VR_time];

    double pressure[N_MUSCLES];
    for (int m = 0; m < N_MUSCLES; m++) pressure[m] = pressure_target(v, m);
    if (v[VR_start_in_equilibrium] == 1.0) {
        if (!find_equilibrium(data, v, pressure, data->start_q))
            return reject(why, why_size, "no static equilibrium found for the start pressure commands "
                                         "(set start_in_equilibrium = 0 and a start pose)");
        return 0;
    }
    memcpy(data->start_q, &v[VR_s_start_1], sizeof data->start_q);
    if (!muscles_in_domain(data, data->start_q))
        return reject(why, why_size, "the start pose puts a muscle outside 0 < L < L0/cos(braid_angle)");
    return 0;
}

void model_start_state(const ModelData *data, const double *v, double *x) {
    memset(x, 0, N_STATES * sizeof *x);
    memcpy(&x[X_Q], data->start_q, sizeof data->start_q);
    /* Regulators start where they are commanded, so a held posture starts at rest. */
    for (int m = 0; m < N_MUSCLES; m++) x[X_PRESSURE + m] = pressure_target(v, m);
}

void model_begin_step(ModelData *data, const double *v, double t, double *x) {
    (void)v;
    data->step_start = t;
    for (int i = 0; i < 3 * N_SECTIONS; i++) x[X_IMPULSE + i] = 0.0;
}

double model_begin_segment(ModelData *data, const double *v, double t0, double t1) {
    return pulses_segment_end(&v[VR_pulse_1_onset], N_SECTIONS, t0, t1, data->pulse_on);
}

/* Obstacles and pulses on every simulated section tip at t; `pulse_inside` per site; the slots' normal forces are
 * summed over the sites into normal_forces when it is given. */
static void tip_loads(const ModelData *data, const double *v, double t, const ChainKinematics *chain,
                      const int *pulse_inside, SiteLoads *tips, double *normal_forces) {
    ObstacleSlots slots = {&v[VR_obstacle_1_nx], N_OBSTACLES, &v[VR_sphere_1_cx], N_SPHERES};
    if (normal_forces) memset(normal_forces, 0, (N_OBSTACLES + N_SPHERES) * sizeof *normal_forces);
    for (int j = 0; j < data->n_sections; j++) {
        double site_normal[N_OBSTACLES + N_SPHERES];
        site_loads(&slots, &data->contact_law, t - data->step_start, &v[VR_pulse_1_onset + j * PULSE_FIELDS],
                   pulse_inside[j], t, chain->position[j], chain->velocity[j], &tips[j], site_normal);
        if (!normal_forces) continue;
        for (int k = 0; k < N_OBSTACLES + N_SPHERES; k++) normal_forces[k] += site_normal[k];
    }
}

void model_derivatives(const ModelData *data, const double *v, double t, const double *x, double *dx) {
    const double *q = &x[X_Q], *q_dot = &x[X_Q_DOT];
    const double gravity[3] = {v[VR_g_x], v[VR_g_y], v[VR_g_z]};
    int n = 3 * data->n_sections;
    memset(dx, 0, N_STATES * sizeof *dx);
    if (!muscles_in_domain(data, q)) {
        /* A muscle pushed beyond its braid (or to zero length) leaves the model: the step loop ends the run. */
        for (int i = 0; i < N_STATES; i++) dx[i] = NAN;
        return;
    }
    ChainKinematics chain;
    cc_chain_kinematics(data->n_sections, q, q_dot, &chain);
    SiteLoads tips[N_SECTIONS];
    double forces[N_SECTIONS][3];
    tip_loads(data, v, t, &chain, data->pulse_on, tips, NULL);
    for (int j = 0; j < data->n_sections; j++) memcpy(forces[j], tips[j].force, sizeof forces[j]);

    double inertia[N_DOF][N_DOF] = {{0.0}}, rhs[N_DOF] = {0.0};
    add_tip_masses(data, &chain, gravity, (const double (*)[3])forces, inertia, rhs);
    muscle_forces(data, v, q, q_dot, &x[X_PRESSURE], rhs, &dx[X_PRESSURE]);
    for (int a = 0; a < n; a++) rhs[a] -= (a % 3 == 0 ? v[VR_B_axial] : v[VR_B_bend]) * q_dot[a];
    cholesky_solve(n, &inertia[0][0], N_DOF, rhs);
    for (int a = 0; a < n; a++) {
        dx[X_Q + a] = q_dot[a];
        dx[X_Q_DOT + a] = rhs[a];
    }
    for (int j = 0; j < data->n_sections; j++) {
        for (int r = 0; r < 3; r++) dx[X_IMPULSE + 3 * j + r] = forces[j][r];
    }
}

static void muscle_outputs(const ModelData *data, double *v, const double *x) {
    for (int j = 0; j < data->n_sections; j++) {
        for (int i = 0; i < MUSCLES_PER_SECTION; i++) {
            int muscle = MUSCLES_PER_SECTION * j + i;
            double length, rate;
            muscle_length(data, j, i, &x[X_Q], &x[X_Q_DOT], &length, &rate);
            v[VR_dL_1 + muscle] = length - v[VR_L0];
            v[VR_p_1 + muscle] = clamp(x[X_PRESSURE + muscle], 0.0, v[VR_p_max]);
        }
    }
}

void model_outputs(const ModelData *data, double *v, double t, const double *x) {
    ChainKinematics chain;
    SiteLoads tips[N_SECTIONS];
    int pulse_inside[N_SECTIONS];
    /* Absent sections read 0. */
    for (int m = 0; m < N_MUSCLES; m++) v[VR_dL_1 + m] = v[VR_p_1 + m] = 0.0;
    for (int i = VR_s_1; i < VR_s_1 + N_SECTIONS * SECTION_TRUTH_FIELDS; i++) v[i] = 0.0;
    for (int i = VR_site_1_ref_x; i < VR_site_1_ref_x + N_SECTIONS * SITE_FIELDS; i++) v[i] = 0.0;

    cc_chain_kinematics(data->n_sections, &x[X_Q], &x[X_Q_DOT], &chain);
    for (int j = 0; j < N_SECTIONS; j++) {
        pulse_inside[j] = pulse_acts_before(&v[VR_pulse_1_onset + j * PULSE_FIELDS], t);
    }
    tip_loads(data, v, t, &chain, pulse_inside, tips, &v[VR_obstacle_1_force]);
    muscle_outputs(data, v, x);
    for (int j = 0; j < data->n_sections; j++) {
        double *truth = &v[VR_s_1 + j * SECTION_TRUTH_FIELDS];
        for (int c = 0; c < 3; c++) {
            truth[c] = x[X_Q + 3 * j + c];
            truth[3 + c] = x[X_Q_DOT + 3 * j + c];
            truth[6 + c] = chain.position[j][c];
            truth[9 + c] = chain.velocity[j][c];
        }
        site_outputs(&v[VR_site_1_ref_x + j * SITE_FIELDS], chain.position[j], &tips[j], &x[X_IMPULSE + 3 * j]);
    }
}
