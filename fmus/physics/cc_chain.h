/* A chain of extensible constant-curvature sections, q_j = (s_j, theta_x_j, theta_y_j) from base to tip (MODELS.md
 * §2, §4b): every section tip's position, velocity, Jacobian and bias acceleration, free of 1/k. */
#ifndef CC_CHAIN_H
#define CC_CHAIN_H

#define CC_CHAIN_MAX_SECTIONS 3
#define CC_CHAIN_MAX_DOF (3 * CC_CHAIN_MAX_SECTIONS)

typedef struct {
    int n_sections;
    double position[CC_CHAIN_MAX_SECTIONS][3];  /* section tips, base frame */
    double velocity[CC_CHAIN_MAX_SECTIONS][3];  /* J q_dot */
    double bias[CC_CHAIN_MAX_SECTIONS][3];      /* J_dot q_dot: the tip acceleration is J q_dd + bias */
    double rotation[CC_CHAIN_MAX_SECTIONS][3][3];
    /* d tip_j / d q, row major over the 3 n_sections coordinates; the columns of sections beyond j are 0. */
    double jacobian[CC_CHAIN_MAX_SECTIONS][3][CC_CHAIN_MAX_DOF];
} ChainKinematics;

/* The kinematics of the first n_sections (1..CC_CHAIN_MAX_SECTIONS) sections at q, moving at q_dot (3 n_sections
 * values each). Positions, frames and bias come from forward-mode second-order Taylor arithmetic along q_dot
 * (bias = d^2 x(q + e q_dot)/de^2 at e = 0); the Jacobian columns from the chained frames, with SO(3)'s left
 * Jacobian for the rotation of the sections beyond. */
void cc_chain_kinematics(int n_sections, const double *q, const double *q_dot, ChainKinematics *chain);

#endif
