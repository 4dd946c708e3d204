/* Kinematics of one constant-curvature section in the bending-angle parameterisation q = (s, theta_x, theta_y)
 * (MODELS.md §2): the even analytic helpers, tip position, Jacobian and bias acceleration, free of 1/k. */
#ifndef CC_SECTION_H
#define CC_SECTION_H

/* d1 = (1 - s1)/T^2 = (T - sin T)/T^3 is the third coefficient of SO(3)'s left Jacobian (for chained sections). */
typedef struct {
    double c1, s1, c2, s2, c3, s3, d1;
} BendFunctions;

/* The helpers of MODELS.md §2 at bending angle T = |theta|, given as T^2 (series below T = 0.5). */
void bend_functions(double bend_angle_squared, BendFunctions *f);

/* Tip position p = s [theta_x c1, theta_y c1, s1]. */
void cc_tip_position(double s, const double theta[2], const BendFunctions *f, double p[3]);

/* J_theta = dp/dtheta (3x2, row major). */
void cc_tip_jacobian(double s, const double theta[2], const BendFunctions *f, double jacobian[3][2]);

/* Bias acceleration h: a_tip = J_theta theta_dd + h. */
void cc_tip_bias(double s, const double theta[2], const double dtheta[2], const BendFunctions *f, double h[3]);

/* n_c = J_theta_x x J_theta_y / |.| (MODELS.md §2): the tip-force direction an inextensible section cannot feel;
 * the 0 vector where J_theta loses rank (T = 2 pi), where no single direction is the unobservable one. */
void cc_unobservable_direction(const double jacobian[3][2], double n[3]);

#endif
