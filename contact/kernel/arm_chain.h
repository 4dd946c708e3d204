/* The torque-sensing arm's chain as the DUT models it (contact/arm_model.py's float path, in C for the node's
 * 1 kHz sample): Craig DH frames, gravity torques, point Jacobians, M(q) x and the momentum observer's terms. Every
 * function repeats the Python reference's operations in its order, so both give the same doubles. */
#ifndef CONTACT_ARM_CHAIN_H
#define CONTACT_ARM_CHAIN_H

enum { ARM_JOINTS = 4, ARM_MAX_BODIES = 4 };

typedef struct {
    double cos_alpha, sin_alpha, d, offset;   /* one DH row: Rot_x(alpha) Trans_x... as arm_model.py's _rows */
} DhRow;

typedef struct {
    int frame;                 /* 0-based DH frame the body rides */
    double mass;               /* kg */
    double com[3];             /* centre of mass in that frame [m] */
    double inertia[3];         /* principal inertia about the centre, along the frame's axes [kg m^2] */
} ChainBody;

typedef struct {
    DhRow rows[ARM_JOINTS];
    ChainBody bodies[ARM_MAX_BODIES];
    int n_bodies;
    double gravity[3];         /* m/s^2 in the base frame */
} ArmChain;

typedef struct {
    double rotation[9];        /* row-major, frame to base */
    double origin[3];
} ChainFrame;

void arm_chain_frames(const ArmChain *chain, const double q[ARM_JOINTS], ChainFrame frames[ARM_JOINTS]);
void arm_gravity_torques(const ArmChain *chain, const double q[ARM_JOINTS], double torque[ARM_JOINTS]);
/* d point / dq (3 x 4, row-major) of a point fixed in `frame`; columns beyond the frame are zero. */
void arm_point_jacobian(const ArmChain *chain, const double q[ARM_JOINTS], int frame, const double local[3],
                        double jacobian[3 * ARM_JOINTS]);
void arm_mass_times(const ArmChain *chain, const double q[ARM_JOINTS], const double vector[ARM_JOINTS],
                    double out[ARM_JOINTS]);
/* p = M q_dot, C^T q_dot (= dT/dq) and the gravity torques at (q, q_dot). */
void arm_momentum_terms(const ArmChain *chain, const double q[ARM_JOINTS], const double rate[ARM_JOINTS],
                        double momentum[ARM_JOINTS], double coriolis[ARM_JOINTS], double gravity[ARM_JOINTS]);

#endif
