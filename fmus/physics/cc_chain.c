/* Chained constant-curvature sections: frames by Rodrigues (no twist), tip j at x_j = x_{j-1} + R_{j-1} p(s_j,
 * theta_j). The bend helpers enter only as functions of u = T^2, whose derivatives are the next helpers
 * (dc1/du = c2/2, d2c1/du2 = c3/4, likewise s1), so the Taylor arithmetic stays finite when a section is straight. */
#include "cc_chain.h"

#include <string.h>

#include "cc_section.h"

/* A value with its first and second derivative along q_dot. */
typedef struct {
    double v, d, dd;
} Taylor;

static Taylor t_const(double v) { return (Taylor){v, 0.0, 0.0}; }
static Taylor t_add(Taylor a, Taylor b) { return (Taylor){a.v + b.v, a.d + b.d, a.dd + b.dd}; }
static Taylor t_sub(Taylor a, Taylor b) { return (Taylor){a.v - b.v, a.d - b.d, a.dd - b.dd}; }
static Taylor t_mul(Taylor a, Taylor b) {
    return (Taylor){a.v * b.v, a.d * b.v + a.v * b.d, a.dd * b.v + 2.0 * a.d * b.d + a.v * b.dd};
}
/* f(u) from f and its first two derivatives at u.v. */
static Taylor t_apply(Taylor u, double f, double df, double ddf) {
    return (Taylor){f, df * u.d, ddf * u.d * u.d + df * u.dd};
}

/* One section's local frame (Rodrigues with omega = (-theta_y, theta_x, 0)) and tip position, as Taylor values. */
static void section_local(Taylor s, Taylor theta_x, Taylor theta_y, const BendFunctions *f, Taylor rotation[3][3],
                          Taylor tip[3]) {
    Taylor u = t_add(t_mul(theta_x, theta_x), t_mul(theta_y, theta_y));
    Taylor c1 = t_apply(u, f->c1, 0.5 * f->c2, 0.25 * f->c3);
    Taylor s1 = t_apply(u, f->s1, 0.5 * f->s2, 0.25 * f->s3);
    Taylor one = t_const(1.0), cross = t_mul(c1, t_mul(theta_x, theta_y));
    rotation[0][0] = t_sub(one, t_mul(c1, t_mul(theta_x, theta_x)));
    rotation[0][1] = t_sub(t_const(0.0), cross);
    rotation[0][2] = t_mul(s1, theta_x);
    rotation[1][0] = rotation[0][1];
    rotation[1][1] = t_sub(one, t_mul(c1, t_mul(theta_y, theta_y)));
    rotation[1][2] = t_mul(s1, theta_y);
    rotation[2][0] = t_sub(t_const(0.0), rotation[0][2]);
    rotation[2][1] = t_sub(t_const(0.0), rotation[1][2]);
    rotation[2][2] = t_sub(one, t_mul(c1, u));
    tip[0] = t_mul(s, t_mul(theta_x, c1));
    tip[1] = t_mul(s, t_mul(theta_y, c1));
    tip[2] = t_mul(s, s1);
}

static void rotate(const double rotation[3][3], const double vector[3], double out[3]) {
    for (int r = 0; r < 3; r++) {
        out[r] = rotation[r][0] * vector[0] + rotation[r][1] * vector[1] + rotation[r][2] * vector[2];
    }
}

static void cross3(const double a[3], const double b[3], double out[3]) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

/* Section k's three Jacobian columns for every tip j >= k: the extension moves its own tip along p/s; a bend
 * moves its tip by J_theta and turns everything beyond about w_a = R_{k-1} J_l(omega) d omega / d theta_a. */
static void section_columns(ChainKinematics *chain, int k, const double base_rotation[3][3], const double theta[2],
                            double s, const BendFunctions *f) {
    double local_extension[3] = {theta[0] * f->c1, theta[1] * f->c1, f->s1};
    double local_bend[3][2], extension[3], bend[2][3], turn[2][3];
    double local_turn[2][3] = {
        {-f->d1 * theta[0] * theta[1], 1.0 - f->d1 * theta[1] * theta[1], -f->c1 * theta[1]},
        {-1.0 + f->d1 * theta[0] * theta[0], f->d1 * theta[0] * theta[1], f->c1 * theta[0]},
    };
    cc_tip_jacobian(s, theta, f, local_bend);
    rotate(base_rotation, local_extension, extension);
    for (int a = 0; a < 2; a++) {
        double column[3] = {local_bend[0][a], local_bend[1][a], local_bend[2][a]};
        rotate(base_rotation, column, bend[a]);
        rotate(base_rotation, local_turn[a], turn[a]);
    }
    for (int j = k; j < chain->n_sections; j++) {
        double lever[3], moved[3];
        for (int r = 0; r < 3; r++) lever[r] = chain->position[j][r] - chain->position[k][r];
        for (int r = 0; r < 3; r++) chain->jacobian[j][r][3 * k] = extension[r];
        for (int a = 0; a < 2; a++) {
            cross3(turn[a], lever, moved);
            for (int r = 0; r < 3; r++) chain->jacobian[j][r][3 * k + 1 + a] = bend[a][r] + moved[r];
        }
    }
}

static void velocities(ChainKinematics *chain, const double *q_dot) {
    int n_dof = 3 * chain->n_sections;
    for (int j = 0; j < chain->n_sections; j++) {
        for (int r = 0; r < 3; r++) {
            double sum = 0.0;
            for (int c = 0; c < n_dof; c++) sum += chain->jacobian[j][r][c] * q_dot[c];
            chain->velocity[j][r] = sum;
        }
    }
}

void cc_chain_kinematics(int n_sections, const double *q, const double *q_dot, ChainKinematics *chain) {
    Taylor frame[3][3], tip[3];
    BendFunctions bends[CC_CHAIN_MAX_SECTIONS];
    double base_rotations[CC_CHAIN_MAX_SECTIONS][3][3];
    memset(chain, 0, sizeof *chain);
    chain->n_sections = n_sections;
    for (int r = 0; r < 3; r++) {
        tip[r] = t_const(0.0);
        for (int c = 0; c < 3; c++) frame[r][c] = t_const(r == c ? 1.0 : 0.0);
    }
    for (int j = 0; j < n_sections; j++) {
        const double *qj = &q[3 * j], *rate = &q_dot[3 * j];
        Taylor local_rotation[3][3], local_tip[3], next_frame[3][3];
        bend_functions(qj[1] * qj[1] + qj[2] * qj[2], &bends[j]);
        section_local((Taylor){qj[0], rate[0], 0.0}, (Taylor){qj[1], rate[1], 0.0}, (Taylor){qj[2], rate[2], 0.0},
                      &bends[j], local_rotation, local_tip);
        for (int r = 0; r < 3; r++) {
            for (int c = 0; c < 3; c++) {
                base_rotations[j][r][c] = frame[r][c].v;
                Taylor sum = t_const(0.0);
                for (int m = 0; m < 3; m++) sum = t_add(sum, t_mul(frame[r][m], local_rotation[m][c]));
                next_frame[r][c] = sum;
            }
            for (int m = 0; m < 3; m++) tip[r] = t_add(tip[r], t_mul(frame[r][m], local_tip[m]));
        }
        memcpy(frame, next_frame, sizeof frame);
        for (int r = 0; r < 3; r++) {
            chain->position[j][r] = tip[r].v;
            chain->bias[j][r] = tip[r].dd;
            for (int c = 0; c < 3; c++) chain->rotation[j][r][c] = frame[r][c].v;
        }
    }
    for (int k = 0; k < n_sections; k++) {
        section_columns(chain, k, base_rotations[k], &q[3 * k + 1], q[3 * k], &bends[k]);
    }
    velocities(chain, q_dot);
}
