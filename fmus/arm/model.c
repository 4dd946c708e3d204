/* The torque-sensing arm (MODELS.md §4c, paper 2): four revolute joints on the Craig DH table of §4c, link-side
 * rigid-body dynamics by RNEA, series-elastic harmonic drives (motor inertia, viscous and Coulomb friction before
 * the joint torque sensor, joint stiffness and damping) with motor brakes, a tactile skin on the forearm, and
 * Hunt–Crossley contact of the two links' cylindrical surfaces — the contact sites of docs/fmu-interface.md. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "contact.h"
#include "linear_solve.h"
#include "link_surface.h"
#include "model_api.h"
#include "pulse.h"
#include "serial_chain.h"
#include "site.h"
#include "skin.h"

#define PI 3.14159265358979323846
#define SLOTS (N_OBSTACLES + N_SPHERES)

/* The model indexes these groups as VR_<first> + i: the table must keep them contiguous and in order. */
_Static_assert(VR_obstacle_2_nx - VR_obstacle_1_nx == HALF_SPACE_FIELDS && VR_obstacle_1_stiffening - VR_obstacle_1_nx ==
               HALF_SPACE_FIELDS - 1, "obstacle inputs must be contiguous, in half_space_from_inputs' order");
_Static_assert(VR_sphere_2_cx - VR_sphere_1_cx == SPHERE_FIELDS && VR_sphere_1_stiffening - VR_sphere_1_cx ==
               SPHERE_FIELDS - 1, "sphere inputs must be contiguous, in sphere_from_inputs' order");
_Static_assert(VR_friction_v_eps - VR_contact_exponent == CONTACT_LAW_FIELDS - 1, "contact law parameters contiguous");
_Static_assert(VR_K_J_2 - VR_K_J_1 == 6 && VR_q_start_1 - VR_K_J_1 == 5, "joint parameter blocks of 6");
_Static_assert(VR_tau_m_4 - VR_tau_m_1 == 3 && VR_brake_4 - VR_brake_1 == 3, "motor inputs contiguous");
_Static_assert(VR_tau_J_2 - VR_tau_J_1 == 2 && VR_theta_1 - VR_tau_J_1 == 1, "joint outputs in pairs");
_Static_assert(VR_taxel_60 - VR_taxel_1 == N_TAXELS - 1, "taxels contiguous");
_Static_assert(VR_q_2 - VR_q_1 == 4 && VR_dtheta_1 - VR_q_1 == 3, "joint truth blocks of 4");
_Static_assert(VR_pulse_2_onset - VR_pulse_1_onset == PULSE_FIELDS && VR_pulse_1_shape - VR_pulse_1_onset ==
               PULSE_FIELDS - 1, "pulse inputs contiguous, in pulse.h's order");
_Static_assert(VR_pulse_2_along - VR_pulse_1_along == 2 && VR_pulse_1_around - VR_pulse_1_along == 1,
               "pulse places in pairs");
_Static_assert(VR_site_1_impulse_z - VR_site_1_ref_x == SITE_FIELDS - 1 && VR_site_2_impulse_z - VR_site_2_ref_x ==
               SITE_FIELDS - 1, "site outputs contiguous, in site.h's order");
_Static_assert(VR_site_1_unobservable_z - VR_site_1_unobservable_x == 2, "unobservable direction contiguous");
_Static_assert(VR_sphere_4_force - VR_obstacle_1_force == SLOTS - 1,
               "slot forces contiguous, half-spaces then spheres (obstacle_slots_force's order)");
_Static_assert(N_JOINTS <= SERIAL_MAX_JOINTS && N_TAXELS <= SKIN_MAX_TAXELS, "the shared physics holds the arm");

enum { JOINT_FIELDS = VR_K_J_2 - VR_K_J_1, TRUTH_FIELDS = VR_q_2 - VR_q_1, SKIN_AROUND = 6, SKIN_ALONG = 10 };
enum { FIELD_K_J, FIELD_D_J, FIELD_B_M, FIELD_D_M, FIELD_TAU_C, FIELD_Q_START };
enum { UPPER_ARM, FOREARM };

static int reject(char *why, size_t why_size, const char *reason) {
    snprintf(why, why_size, "%s", reason);
    return 1;
}

static double joint_parameter(const double *v, int joint, int field) {
    return v[VR_K_J_1 + joint * JOINT_FIELDS + field];
}

/* A uniform solid cylinder of mass m, radius h and length l along y, about its centre of mass. */
static void cylinder_inertia(double mass, double radius, double length, double inertia[3][3]) {
    memset(inertia, 0, 9 * sizeof inertia[0][0]);
    double transverse = mass * (3.0 * radius * radius + length * length) / 12.0;
    inertia[0][0] = inertia[2][2] = transverse;
    inertia[1][1] = 0.5 * mass * radius * radius;
}

/* MODELS.md §4c's DH table: the upper arm rides frame 2 along +y2, frame 3 is the massless elbow housing, the
 * forearm rides frame 4 along -y4. */
static void build_chain(const double *v, SerialChain *chain) {
    const double rows[N_JOINTS][4] = {
        {0.0, 0.0, 0.0, 0.0}, {-0.5 * PI, 0.0, 0.0, -0.5 * PI},
        {-0.5 * PI, 0.0, v[VR_upper_length], -0.5 * PI}, {-0.5 * PI, 0.0, 0.0, 0.0}};
    memset(chain, 0, sizeof *chain);
    chain->joints = N_JOINTS;
    for (int i = 0; i < N_JOINTS; i++) {
        SerialLink *link = &chain->link[i];
        link->alpha = rows[i][0];
        link->a = rows[i][1];
        link->d = rows[i][2];
        link->theta_offset = rows[i][3];
    }
    SerialLink *upper = &chain->link[1], *fore = &chain->link[3];
    upper->mass = v[VR_m_upper];
    upper->com[1] = v[VR_com_upper];
    cylinder_inertia(upper->mass, v[VR_link_radius], v[VR_upper_length], upper->inertia);
    fore->mass = v[VR_m_fore];
    fore->com[1] = -v[VR_com_fore];
    cylinder_inertia(fore->mass, v[VR_link_radius], v[VR_fore_length], fore->inertia);
}

static int check_parameters(const double *v, char *why, size_t why_size) {
    if (!(v[VR_m_upper] > 0.0) || !(v[VR_m_fore] > 0.0)) return reject(why, why_size, "m_upper and m_fore must be positive");
    if (!(v[VR_upper_length] > 0.0) || !(v[VR_fore_length] > 0.0) || !(v[VR_link_radius] > 0.0))
        return reject(why, why_size, "upper_length, fore_length and link_radius must be positive");
    if (!(v[VR_com_upper] >= 0.0 && v[VR_com_upper] <= v[VR_upper_length]) ||
        !(v[VR_com_fore] >= 0.0 && v[VR_com_fore] <= v[VR_fore_length]))
        return reject(why, why_size, "com_upper and com_fore must lie on their links (0 to the link's length)");
    for (int i = 0; i < N_JOINTS; i++) {
        if (!(joint_parameter(v, i, FIELD_K_J) > 0.0) || !(joint_parameter(v, i, FIELD_B_M) > 0.0))
            return reject(why, why_size, "every K_J_i and B_m_i must be positive");
        if (!(joint_parameter(v, i, FIELD_D_J) >= 0.0) || !(joint_parameter(v, i, FIELD_D_M) >= 0.0) ||
            !(joint_parameter(v, i, FIELD_TAU_C) >= 0.0))
            return reject(why, why_size, "D_J_i, D_m_i and tau_C_i must not be negative");
    }
    if (!(v[VR_coulomb_eps] > 0.0)) return reject(why, why_size, "coulomb_eps must be positive");
    return 0;
}

int model_prepare(ModelData *data, const double *v, char *why, size_t why_size) {
    if (check_parameters(v, why, why_size)) return 1;
    memset(data, 0, sizeof *data);
    if (contact_law_from_parameters(&v[VR_contact_exponent], &data->contact_law, why, why_size)) return 1;
    if (!skin_setup(&data->skin, SKIN_AROUND, SKIN_ALONG, v[VR_skin_pitch_around], v[VR_skin_pitch_along],
                    v[VR_skin_first_along], v[VR_link_radius], v[VR_skin_sigma]))
        return reject(why, why_size, "the skin's pitches and sigma must be positive and its 6 columns must fit "
                                     "around the forearm (6 x skin_pitch_around <= 2 pi link_radius)");
    build_chain(v, &data->chain);
    data->link_body[UPPER_ARM] = 1;
    data->link_axis[UPPER_ARM] = 1.0;
    data->link_length[UPPER_ARM] = v[VR_upper_length];
    data->link_body[FOREARM] = 3;
    data->link_axis[FOREARM] = -1.0;
    data->link_length[FOREARM] = v[VR_fore_length];
    data->step_start = v[VR_time];
    /* At rest at q_start the joint springs carry gravity: theta = q + g(q)/K_J. */
    double q[N_JOINTS], rest[N_JOINTS] = {0.0}, gravity_torque[N_JOINTS];
    const double gravity[3] = {v[VR_g_x], v[VR_g_y], v[VR_g_z]};
    for (int i = 0; i < N_JOINTS; i++) q[i] = joint_parameter(v, i, FIELD_Q_START);
    SerialFrames frames;
    serial_frames(&data->chain, q, &frames);
    serial_inverse_dynamics(&data->chain, &frames, rest, rest, gravity, gravity_torque);
    for (int i = 0; i < N_JOINTS; i++) data->start_theta[i] = q[i] + gravity_torque[i] / joint_parameter(v, i, FIELD_K_J);
    return 0;
}

void model_start_state(const ModelData *data, const double *v, double *x) {
    memset(x, 0, N_STATES * sizeof *x);
    for (int i = 0; i < N_JOINTS; i++) {
        x[X_Q + i] = joint_parameter(v, i, FIELD_Q_START);
        x[X_THETA + i] = data->start_theta[i];
    }
}

static int braked(const double *v, int joint) { return v[VR_brake_1 + joint] >= 0.5; }

void model_begin_step(ModelData *data, const double *v, double t, double *x) {
    data->step_start = t;
    for (int i = 0; i < 3 * N_LINKS; i++) x[X_IMPULSE + i] = 0.0;
    /* An engaged brake holds the motor where it is: its rotor stops at once (the brake takes its energy). */
    for (int i = 0; i < N_JOINTS; i++) {
        if (braked(v, i)) x[X_THETA_DOT + i] = 0.0;
    }
}

double model_begin_segment(ModelData *data, const double *v, double t0, double t1) {
    return pulses_segment_end(&v[VR_pulse_1_onset], N_LINKS, t0, t1, data->pulse_on);
}

/* What acts on one link at one instant. */
typedef struct {
    double force[3];                   /* total external force [N] */
    double point[3];                   /* where its largest part acts */
    double largest;
    int in_contact;
    double generalized[N_JOINTS];      /* sum of J_c^T F over its contacts */
} LinkLoads;

/* The arm's pose at one instant. */
typedef struct {
    SerialFrames frames;
    const double *q_dot;
    double slot_forces[SLOTS];         /* each slot's normal force on the robot */
    double *taxels;                    /* the forearm skin (NULL: not wanted) */
} ArmPose;

static void link_surface(const ModelData *data, const ArmPose *pose, int link, LinkSurface *surface) {
    int body = data->link_body[link];
    double end_local[3] = {0.0, data->link_axis[link] * data->link_length[link], 0.0};
    memcpy(surface->start, pose->frames.origin[body], sizeof surface->start);
    serial_point(&pose->frames, body, end_local, surface->end);
    surface->radius = data->skin.radius;
}

/* The taxels' share of a normal force pressing the forearm at `point` (base frame). */
static void press_skin(const ModelData *data, const ArmPose *pose, const double point[3], double normal_force) {
    if (!pose->taxels || !(normal_force > 0.0)) return;
    int body = data->link_body[FOREARM];
    double offset[3], local[3];
    for (int c = 0; c < 3; c++) offset[c] = point[c] - pose->frames.origin[body][c];
    const double (*r)[3] = pose->frames.rotation[body];
    for (int c = 0; c < 3; c++) local[c] = r[0][c] * offset[0] + r[1][c] * offset[1] + r[2][c] * offset[2];
    skin_add_contact(&data->skin, atan2(local[2], local[0]), -local[1], normal_force, pose->taxels);
}

/* A force on the link at `point` (whose Jacobian is `jacobian`): into its total, its J^T F, its largest part, the
 * skin if it is the forearm. */
static void apply_force(const ModelData *data, ArmPose *pose, int link, const double point[3],
                        const double jacobian[3][SERIAL_MAX_JOINTS], const double force[3], double normal_force,
                        LinkLoads *loads) {
    for (int i = 0; i < N_JOINTS; i++) {
        loads->generalized[i] += jacobian[0][i] * force[0] + jacobian[1][i] * force[1] + jacobian[2][i] * force[2];
    }
    double magnitude = sqrt(force[0] * force[0] + force[1] * force[1] + force[2] * force[2]);
    for (int c = 0; c < 3; c++) loads->force[c] += force[c];
    if (magnitude > loads->largest) {
        loads->largest = magnitude;
        memcpy(loads->point, point, sizeof loads->point);
    }
    loads->in_contact = 1;
    if (link == FOREARM) press_skin(data, pose, point, normal_force);
}

/* The velocity J q_dot of the link's material point whose Jacobian is `jacobian`. */
static void point_velocity(const ArmPose *pose, const double jacobian[3][SERIAL_MAX_JOINTS], double velocity[3]) {
    for (int r = 0; r < 3; r++) {
        velocity[r] = 0.0;
        for (int i = 0; i < N_JOINTS; i++) velocity[r] += jacobian[r][i] * pose->q_dot[i];
    }
}

static void obstacle_loads(const ModelData *data, const double *v, double elapsed, ArmPose *pose, int link,
                           LinkLoads *loads) {
    LinkSurface surface;
    link_surface(data, pose, link, &surface);
    int body = data->link_body[link];
    for (int k = 0; k < SLOTS; k++) {
        double point[3], velocity[3], force[3] = {0.0, 0.0, 0.0}, along, normal_force = 0.0;
        double jacobian[3][SERIAL_MAX_JOINTS];
        HalfSpace plane;
        Sphere sphere;
        int is_plane = k < N_OBSTACLES;
        if (is_plane) {
            if (!half_space_from_inputs(&v[VR_obstacle_1_nx + k * HALF_SPACE_FIELDS], &plane)) continue;
            surface_point_facing_plane(&surface, &plane, point, &along);
        } else {
            if (!sphere_from_inputs(&v[VR_sphere_1_cx + (k - N_OBSTACLES) * SPHERE_FIELDS], &sphere)) continue;
            surface_point_facing_sphere(&surface, &sphere, elapsed, point, &along);
        }
        serial_point_jacobian(&data->chain, &pose->frames, body, point, jacobian);
        point_velocity(pose, (const double (*)[SERIAL_MAX_JOINTS])jacobian, velocity);
        normal_force = is_plane ? half_space_force(&plane, &data->contact_law, elapsed, point, velocity, force)
                                : sphere_force(&sphere, &data->contact_law, elapsed, point, velocity, force);
        if (!(normal_force > 0.0)) continue;
        pose->slot_forces[k] += normal_force;
        apply_force(data, pose, link, point, (const double (*)[SERIAL_MAX_JOINTS])jacobian, force, normal_force, loads);
    }
}

/* Pulse j's point on link j's surface: (h cos psi, +-along, h sin psi) in the link's frame. */
static void pulse_point(const ModelData *data, const double *v, const ArmPose *pose, int link, double point[3],
                        double outward[3]) {
    double along = v[VR_pulse_1_along + 2 * link], around = v[VR_pulse_1_around + 2 * link];
    double h = data->skin.radius, axis = data->link_axis[link];
    double local[3] = {h * cos(around), axis * along, h * sin(around)}, radial[3] = {cos(around), 0.0, sin(around)};
    int body = data->link_body[link];
    serial_point(&pose->frames, body, local, point);
    const double (*r)[3] = pose->frames.rotation[body];
    for (int c = 0; c < 3; c++) outward[c] = r[c][0] * radial[0] + r[c][1] * radial[1] + r[c][2] * radial[2];
}

static void pulse_loads(const ModelData *data, const double *v, double t, ArmPose *pose, int link, int inside,
                        LinkLoads *loads) {
    double force[3], point[3], outward[3];
    pulse_force(&v[VR_pulse_1_onset + link * PULSE_FIELDS], inside, t, force);
    if (force[0] == 0.0 && force[1] == 0.0 && force[2] == 0.0) return;
    pulse_point(data, v, pose, link, point, outward);
    double pressing = -(force[0] * outward[0] + force[1] * outward[1] + force[2] * outward[2]);
    double jacobian[3][SERIAL_MAX_JOINTS];
    serial_point_jacobian(&data->chain, &pose->frames, data->link_body[link], point, jacobian);
    apply_force(data, pose, link, point, (const double (*)[SERIAL_MAX_JOINTS])jacobian, force, pressing, loads);
}

/* Every external load at t on both links; `pulse_inside` per link. */
static void arm_loads(const ModelData *data, const double *v, double t, ArmPose *pose, const int *pulse_inside,
                      LinkLoads loads[N_LINKS]) {
    memset(loads, 0, N_LINKS * sizeof loads[0]);
    memset(pose->slot_forces, 0, sizeof pose->slot_forces);
    for (int link = 0; link < N_LINKS; link++) {
        obstacle_loads(data, v, t - data->step_start, pose, link, &loads[link]);
        pulse_loads(data, v, t, pose, link, pulse_inside[link], &loads[link]);
    }
}

/* tau_J = K_J (theta - q) + D_J (theta_dot - q_dot). */
static double joint_torque(const double *v, const double *x, int i) {
    return joint_parameter(v, i, FIELD_K_J) * (x[X_THETA + i] - x[X_Q + i]) +
           joint_parameter(v, i, FIELD_D_J) * (x[X_THETA_DOT + i] - x[X_Q_DOT + i]);
}

/* Link and motor accelerations at t: M q_dd = tau_J + sum J_c^T F - (C q_dot + g); B_m theta_dd = tau_m - D_m
 * theta_dot - tau_C tanh(theta_dot/eps) - tau_J (0 while braked). */
static void arm_accelerations(const ModelData *data, const double *v, double t, const double *x, const int *inside,
                              ArmPose *pose, LinkLoads loads[N_LINKS], double *q_dd, double *theta_dd) {
    const double *q = &x[X_Q], *q_dot = &x[X_Q_DOT];
    const double gravity[3] = {v[VR_g_x], v[VR_g_y], v[VR_g_z]}, rest[N_JOINTS] = {0.0};
    serial_frames(&data->chain, q, &pose->frames);
    pose->q_dot = q_dot;
    arm_loads(data, v, t, pose, inside, loads);
    double bias[N_JOINTS], mass[SERIAL_MAX_JOINTS][SERIAL_MAX_JOINTS];
    serial_inverse_dynamics(&data->chain, &pose->frames, q_dot, rest, gravity, bias);
    serial_mass_matrix(&data->chain, &pose->frames, mass);
    for (int i = 0; i < N_JOINTS; i++) {
        double tau_j = joint_torque(v, x, i);
        q_dd[i] = tau_j + loads[UPPER_ARM].generalized[i] + loads[FOREARM].generalized[i] - bias[i];
        double rate = x[X_THETA_DOT + i];
        double friction = joint_parameter(v, i, FIELD_D_M) * rate +
                          joint_parameter(v, i, FIELD_TAU_C) * tanh(rate / v[VR_coulomb_eps]);
        theta_dd[i] = braked(v, i) ? 0.0 : (v[VR_tau_m_1 + i] - friction - tau_j) / joint_parameter(v, i, FIELD_B_M);
    }
    cholesky_solve(N_JOINTS, &mass[0][0], SERIAL_MAX_JOINTS, q_dd);
}

void model_derivatives(const ModelData *data, const double *v, double t, const double *x, double *dx) {
    ArmPose pose = {.taxels = NULL};
    LinkLoads loads[N_LINKS];
    double q_dd[N_JOINTS], theta_dd[N_JOINTS];
    arm_accelerations(data, v, t, x, data->pulse_on, &pose, loads, q_dd, theta_dd);
    for (int i = 0; i < N_JOINTS; i++) {
        dx[X_Q + i] = x[X_Q_DOT + i];
        dx[X_Q_DOT + i] = q_dd[i];
        dx[X_THETA + i] = braked(v, i) ? 0.0 : x[X_THETA_DOT + i];
        dx[X_THETA_DOT + i] = theta_dd[i];
    }
    for (int j = 0; j < N_LINKS; j++) {
        for (int r = 0; r < 3; r++) dx[X_IMPULSE + 3 * j + r] = loads[j].force[r];
    }
}

/* Site j's outputs: its reference point is pulse j's point; a contact's point is where its largest part acts. */
static void link_site_outputs(const ModelData *data, double *v, const ArmPose *pose, int link, const LinkLoads *loads,
                              const double *x) {
    double *site = &v[VR_site_1_ref_x + link * (VR_site_2_ref_x - VR_site_1_ref_x)];
    double reference[3], outward[3];
    pulse_point(data, v, pose, link, reference, outward);
    for (int r = 0; r < 3; r++) {
        site[SITE_REF + r] = reference[r];
        site[SITE_FORCE + r] = loads->force[r];
        site[SITE_POINT + r] = loads->in_contact ? loads->point[r] : 0.0;
        site[SITE_IMPULSE + r] = x[X_IMPULSE + 3 * link + r];
    }
    site[SITE_CONTACT] = loads->in_contact ? 1.0 : 0.0;
}

void model_outputs(const ModelData *data, double *v, double t, const double *x) {
    int inside[N_LINKS];
    for (int j = 0; j < N_LINKS; j++) inside[j] = pulse_acts_before(&v[VR_pulse_1_onset + j * PULSE_FIELDS], t);
    ArmPose pose = {.taxels = &v[VR_taxel_1]};
    memset(pose.taxels, 0, N_TAXELS * sizeof *pose.taxels);
    LinkLoads loads[N_LINKS];
    double q_dd[N_JOINTS], theta_dd[N_JOINTS];
    arm_accelerations(data, v, t, x, inside, &pose, loads, q_dd, theta_dd);
    for (int i = 0; i < N_JOINTS; i++) {
        v[VR_tau_J_1 + 2 * i] = joint_torque(v, x, i);
        v[VR_theta_1 + 2 * i] = x[X_THETA + i];
        double *truth = &v[VR_q_1 + i * TRUTH_FIELDS];
        truth[0] = x[X_Q + i];
        truth[1] = x[X_Q_DOT + i];
        truth[2] = q_dd[i];
        truth[3] = x[X_THETA_DOT + i];
    }
    for (int link = 0; link < N_LINKS; link++) link_site_outputs(data, v, &pose, link, &loads[link], x);
    /* The upper arm's axis: a force along it moves no joint it rides on (paper 2: F2y is not recovered). */
    for (int r = 0; r < 3; r++) v[VR_site_1_unobservable_x + r] = pose.frames.rotation[1][r][1];
    memcpy(&v[VR_obstacle_1_force], pose.slot_forces, sizeof pose.slot_forces);
}
