/* Constant-curvature section kinematics (MODELS.md §2): series through T^10 below T = 0.5, closed forms above. */
#include "cc_section.h"

#include <math.h>

#define SERIES_LIMIT 0.5

/* Coefficients of T^0, T^2, ..., T^10. */
static const double C1_SERIES[6] = {1.0 / 2, -1.0 / 24, 1.0 / 720, -1.0 / 40320, 1.0 / 3628800, -1.0 / 479001600};
static const double S1_SERIES[6] = {1.0, -1.0 / 6, 1.0 / 120, -1.0 / 5040, 1.0 / 362880, -1.0 / 39916800};
static const double C2_SERIES[6] = {-1.0 / 12, 1.0 / 180, -1.0 / 6720, 1.0 / 453600, -1.0 / 47900160,
                                    1.0 / 7264857600};
static const double S2_SERIES[6] = {-1.0 / 3, 1.0 / 30, -1.0 / 840, 1.0 / 45360, -1.0 / 3991680, 1.0 / 518918400};
static const double C3_SERIES[6] = {1.0 / 90, -1.0 / 1680, 1.0 / 75600, -1.0 / 5987520, 1.0 / 726485760,
                                    -1.0 / 124540416000};
static const double S3_SERIES[6] = {1.0 / 15, -1.0 / 210, 1.0 / 7560, -1.0 / 498960, 1.0 / 51891840,
                                    -1.0 / 7783776000};

static const double D1_SERIES[6] = {1.0 / 6, -1.0 / 120, 1.0 / 5040, -1.0 / 362880, 1.0 / 39916800,
                                    -1.0 / 6227020800};

static double even_series(const double coefficients[6], double t2) {
    double sum = coefficients[5];
    for (int i = 4; i >= 0; i--) sum = sum * t2 + coefficients[i];
    return sum;
}

void bend_functions(double t2, BendFunctions *f) {
    if (t2 < SERIES_LIMIT * SERIES_LIMIT) {
        f->c1 = even_series(C1_SERIES, t2);
        f->s1 = even_series(S1_SERIES, t2);
        f->c2 = even_series(C2_SERIES, t2);
        f->s2 = even_series(S2_SERIES, t2);
        f->c3 = even_series(C3_SERIES, t2);
        f->s3 = even_series(S3_SERIES, t2);
        f->d1 = even_series(D1_SERIES, t2);
        return;
    }
    double t = sqrt(t2), sin_t = sin(t), cos_t = cos(t);
    double t3 = t2 * t, t4 = t2 * t2;
    f->c1 = (1.0 - cos_t) / t2;
    f->s1 = sin_t / t;
    f->c2 = (t * sin_t + 2.0 * cos_t - 2.0) / t4;
    f->s2 = (t * cos_t - sin_t) / t3;
    f->c3 = (t2 * cos_t - 5.0 * t * sin_t - 8.0 * cos_t + 8.0) / (t4 * t2);
    f->s3 = (-t2 * sin_t - 3.0 * t * cos_t + 3.0 * sin_t) / (t4 * t);
    f->d1 = (1.0 - f->s1) / t2;
}

void cc_tip_position(double s, const double theta[2], const BendFunctions *f, double p[3]) {
    p[0] = s * theta[0] * f->c1;
    p[1] = s * theta[1] * f->c1;
    p[2] = s * f->s1;
}

void cc_tip_jacobian(double s, const double theta[2], const BendFunctions *f, double jacobian[3][2]) {
    double cross = theta[0] * theta[1] * f->c2;
    jacobian[0][0] = s * (f->c1 + theta[0] * theta[0] * f->c2);
    jacobian[0][1] = s * cross;
    jacobian[1][0] = s * cross;
    jacobian[1][1] = s * (f->c1 + theta[1] * theta[1] * f->c2);
    jacobian[2][0] = s * theta[0] * f->s2;
    jacobian[2][1] = s * theta[1] * f->s2;
}

void cc_tip_bias(double s, const double theta[2], const double dtheta[2], const BendFunctions *f, double h[3]) {
    double rate_squared = dtheta[0] * dtheta[0] + dtheta[1] * dtheta[1];
    double rho = theta[0] * dtheta[0] + theta[1] * dtheta[1];
    for (int axis = 0; axis < 2; axis++) {
        h[axis] = s * (f->c2 * (theta[axis] * rate_squared + 2.0 * dtheta[axis] * rho) + f->c3 * theta[axis] * rho * rho);
    }
    h[2] = s * (f->s2 * rate_squared + f->s3 * rho * rho);
}

static double column_norm(const double jacobian[3][2], int column) {
    return sqrt(jacobian[0][column] * jacobian[0][column] + jacobian[1][column] * jacobian[1][column] +
                jacobian[2][column] * jacobian[2][column]);
}

void cc_unobservable_direction(const double jacobian[3][2], double n[3]) {
    double cross[3] = {jacobian[1][0] * jacobian[2][1] - jacobian[2][0] * jacobian[1][1],
                       jacobian[2][0] * jacobian[0][1] - jacobian[0][0] * jacobian[2][1],
                       jacobian[0][0] * jacobian[1][1] - jacobian[1][0] * jacobian[0][1]};
    double norm = sqrt(cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2]);
    /* Relative to the columns, so that the round-off left where the rank is lost is not blown up into a
     * direction. */
    int full_rank = norm > 1e-12 * column_norm(jacobian, 0) * column_norm(jacobian, 1);
    for (int i = 0; i < 3; i++) n[i] = full_rank ? cross[i] / norm : 0.0;
}
