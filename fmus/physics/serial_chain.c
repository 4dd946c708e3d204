/* Craig-DH serial chains: frames, point Jacobians, RNEA (Craig, Introduction to Robotics, ch. 6: outward velocities
 * and accelerations, inward forces and moments), the mass matrix from it, and a small SPD solve. */
#include "serial_chain.h"

#include <math.h>
#include <string.h>

static void cross3(const double a[3], const double b[3], double out[3]) {
    double x = a[1] * b[2] - a[2] * b[1], y = a[2] * b[0] - a[0] * b[2], z = a[0] * b[1] - a[1] * b[0];
    out[0] = x;
    out[1] = y;
    out[2] = z;
}

/* out = R v and out = R^T v. */
static void rotate(const double r[3][3], const double v[3], double out[3]) {
    for (int i = 0; i < 3; i++) out[i] = r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2];
}
static void rotate_back(const double r[3][3], const double v[3], double out[3]) {
    for (int i = 0; i < 3; i++) out[i] = r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2];
}

/* (i-1)_R_i = Rot_x(alpha) Rot_z(theta) and (i-1)_P_i = (a, -sin(alpha) d, cos(alpha) d). */
static void link_transform(const SerialLink *link, double q, double r[3][3], double p[3]) {
    double ct = cos(q + link->theta_offset), st = sin(q + link->theta_offset);
    double ca = cos(link->alpha), sa = sin(link->alpha);
    double rows[3][3] = {{ct, -st, 0.0}, {st * ca, ct * ca, -sa}, {st * sa, ct * sa, ca}};
    memcpy(r, rows, sizeof rows);
    p[0] = link->a;
    p[1] = -sa * link->d;
    p[2] = ca * link->d;
}

void serial_frames(const SerialChain *chain, const double *q, SerialFrames *frames) {
    double rotation[3][3] = {{1.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, {0.0, 0.0, 1.0}}, origin[3] = {0.0, 0.0, 0.0};
    for (int i = 0; i < chain->joints; i++) {
        double (*r)[3] = frames->local_rotation[i], *p = frames->local_offset[i], moved[3];
        link_transform(&chain->link[i], q[i], r, p);
        rotate(rotation, p, moved);
        for (int c = 0; c < 3; c++) origin[c] += moved[c];
        double next[3][3];
        for (int a = 0; a < 3; a++) {
            for (int b = 0; b < 3; b++) next[a][b] = rotation[a][0] * r[0][b] + rotation[a][1] * r[1][b] +
                                                     rotation[a][2] * r[2][b];
        }
        memcpy(rotation, next, sizeof next);
        memcpy(frames->rotation[i], rotation, sizeof rotation);
        memcpy(frames->origin[i], origin, sizeof origin);
    }
}

void serial_point(const SerialFrames *frames, int body, const double local[3], double point[3]) {
    rotate(frames->rotation[body], local, point);
    for (int c = 0; c < 3; c++) point[c] += frames->origin[body][c];
}

void serial_point_jacobian(const SerialChain *chain, const SerialFrames *frames, int body, const double point[3],
                           double jacobian[3][SERIAL_MAX_JOINTS]) {
    memset(jacobian, 0, 3 * SERIAL_MAX_JOINTS * sizeof jacobian[0][0]);
    for (int i = 0; i <= body && i < chain->joints; i++) {
        double axis[3] = {frames->rotation[i][0][2], frames->rotation[i][1][2], frames->rotation[i][2][2]};
        double arm[3] = {point[0] - frames->origin[i][0], point[1] - frames->origin[i][1],
                         point[2] - frames->origin[i][2]};
        double column[3];
        cross3(axis, arm, column);
        for (int r = 0; r < 3; r++) jacobian[r][i] = column[r];
    }
}

/* The body's force F = m a_c and moment N = I w_d + w x I w at its centre of mass, in its frame. */
static void body_wrench(const SerialLink *link, const double w[3], const double w_d[3], const double v_d[3],
                        double force[3], double moment[3]) {
    if (link->mass == 0.0) {   /* a massless frame (a joint housing): no body, no wrench */
        force[0] = force[1] = force[2] = moment[0] = moment[1] = moment[2] = 0.0;
        return;
    }
    double t1[3], t2[3], a_c[3], iw[3], iw_d[3];
    cross3(w_d, link->com, t1);
    cross3(w, link->com, t2);
    cross3(w, t2, a_c);
    for (int c = 0; c < 3; c++) force[c] = link->mass * (t1[c] + a_c[c] + v_d[c]);
    rotate(link->inertia, w, iw);
    rotate(link->inertia, w_d, iw_d);
    cross3(w, iw, t1);
    for (int c = 0; c < 3; c++) moment[c] = iw_d[c] + t1[c];
}

void serial_inverse_dynamics(const SerialChain *chain, const SerialFrames *frames, const double *q_d,
                             const double *q_dd, const double gravity[3], double *tau) {
    int n = chain->joints;
    double force[SERIAL_MAX_JOINTS][3], moment[SERIAL_MAX_JOINTS][3];
    /* Outward: angular velocity and acceleration and the origin's linear acceleration of each frame, in that
     * frame; the base accelerates at -g, which puts gravity on every body. */
    double w[3] = {0.0, 0.0, 0.0}, w_d[3] = {0.0, 0.0, 0.0};
    double v_d[3] = {-gravity[0], -gravity[1], -gravity[2]};
    for (int i = 0; i < n; i++) {
        const double (*r)[3] = frames->local_rotation[i], *p = frames->local_offset[i];
        double t1[3], t2[3], t3[3], lin[3];
        cross3(w_d, p, t1);
        cross3(w, p, t2);
        cross3(w, t2, t3);
        for (int c = 0; c < 3; c++) lin[c] = t1[c] + t3[c] + v_d[c];
        double w_in[3], w_d_in[3], spin[3];
        rotate_back(r, w, w_in);
        rotate_back(r, w_d, w_d_in);
        double z_rate[3] = {0.0, 0.0, q_d[i]};
        cross3(w_in, z_rate, spin);
        for (int c = 0; c < 3; c++) {
            w[c] = w_in[c] + z_rate[c];
            w_d[c] = w_d_in[c] + spin[c];
        }
        w_d[2] += q_dd[i];
        rotate_back(r, lin, v_d);
        body_wrench(&chain->link[i], w, w_d, v_d, force[i], moment[i]);
    }
    /* Inward: f_i = R f_{i+1} + F_i; n_i = N_i + R n_{i+1} + P_c x F_i + P_{i+1} x R f_{i+1}; tau_i = n_i . z. */
    double f[3] = {0.0, 0.0, 0.0}, m[3] = {0.0, 0.0, 0.0};
    for (int i = n - 1; i >= 0; i--) {
        double f_out[3] = {0.0, 0.0, 0.0}, m_out[3] = {0.0, 0.0, 0.0}, lever[3] = {0.0, 0.0, 0.0};
        if (i + 1 < n) {
            rotate(frames->local_rotation[i + 1], f, f_out);
            rotate(frames->local_rotation[i + 1], m, m_out);
            cross3(frames->local_offset[i + 1], f_out, lever);
        }
        double com_moment[3];
        cross3(chain->link[i].com, force[i], com_moment);
        for (int c = 0; c < 3; c++) {
            f[c] = f_out[c] + force[i][c];
            m[c] = moment[i][c] + m_out[c] + com_moment[c] + lever[c];
        }
        tau[i] = m[2];
    }
}

void serial_mass_matrix(const SerialChain *chain, const SerialFrames *frames,
                        double mass[SERIAL_MAX_JOINTS][SERIAL_MAX_JOINTS]) {
    int n = chain->joints;
    double rest[SERIAL_MAX_JOINTS] = {0.0}, no_gravity[3] = {0.0, 0.0, 0.0};
    for (int j = 0; j < n; j++) {
        double unit[SERIAL_MAX_JOINTS] = {0.0}, column[SERIAL_MAX_JOINTS];
        unit[j] = 1.0;
        serial_inverse_dynamics(chain, frames, rest, unit, no_gravity, column);
        for (int i = 0; i < n; i++) mass[i][j] = column[i];
    }
}
