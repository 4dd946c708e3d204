/* A serial chain of revolute joints on Craig's (modified) DH convention: the frames, the Jacobian of a point fixed
 * to a link, and the recursive Newton–Euler inverse dynamics of rigid link bodies (MODELS.md §4c). */
#ifndef SERIAL_CHAIN_H
#define SERIAL_CHAIN_H

#define SERIAL_MAX_JOINTS 6

/* Row i of the DH table and the rigid body frame i carries. */
typedef struct {
    double alpha;          /* alpha_{i-1} [rad] */
    double a;              /* a_{i-1} [m] */
    double d;              /* d_i [m] */
    double theta_offset;   /* theta_i = q_i + theta_offset [rad] */
    double mass;           /* [kg]; 0 for a massless frame (a joint housing; its inertia is ignored) */
    double com[3];         /* centre of mass in frame i [m] */
    double inertia[3][3];  /* inertia about the centre of mass, in frame i [kg m^2] */
} SerialLink;

typedef struct {
    int joints;
    SerialLink link[SERIAL_MAX_JOINTS];
} SerialChain;

/* Frame i (1-based in the DH table, index i - 1 here) at one q: in the base (rotation base_R_i and origin), and
 * relative to frame i - 1 ((i-1)_R_i and (i-1)_P_i, what the recursions step through). */
typedef struct {
    double rotation[SERIAL_MAX_JOINTS][3][3];
    double origin[SERIAL_MAX_JOINTS][3];
    double local_rotation[SERIAL_MAX_JOINTS][3][3];
    double local_offset[SERIAL_MAX_JOINTS][3];
} SerialFrames;

void serial_frames(const SerialChain *chain, const double *q, SerialFrames *frames);

/* A point given in frame `body`'s coordinates, in the base. */
void serial_point(const SerialFrames *frames, int body, const double local[3], double point[3]);

/* The 3 x joints Jacobian of a base point fixed to frame `body`: column i = z_i x (point - o_i) for the joints up
 * to and including body, 0 after. */
void serial_point_jacobian(const SerialChain *chain, const SerialFrames *frames, int body, const double point[3],
                           double jacobian[3][SERIAL_MAX_JOINTS]);

/* tau = M(q) q_dd + C(q, q_d) q_d + g(q), for gravity `gravity` in the base frame (RNEA), at the q of `frames`. */
void serial_inverse_dynamics(const SerialChain *chain, const SerialFrames *frames, const double *q_d,
                             const double *q_dd, const double gravity[3], double *tau);

/* M(q) at the q of `frames`, column by column: the inverse dynamics of a unit acceleration, at rest, no gravity. */
void serial_mass_matrix(const SerialChain *chain, const SerialFrames *frames,
                        double mass[SERIAL_MAX_JOINTS][SERIAL_MAX_JOINTS]);

#endif
