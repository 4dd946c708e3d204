/* Point contact against moving obstacles — half-spaces and spheres: Hunt–Crossley normal force with optional
 * regularised Coulomb friction (MODELS.md §4, docs/fmu-interface.md; shared by all plants). */
#ifndef CONTACT_H
#define CONTACT_H

#include <stddef.h>

typedef struct {
    double normal[3];     /* unit normal into free space; free space is normal.x > offset */
    double offset;        /* plane offset at the reference time */
    double velocity[3];   /* plane velocity (translation) */
    double stiffness;     /* k_c [N/m^n] */
    double damping;       /* alpha_HC [s/m] */
    double stiffening;    /* delta_s [m]: k_c delta^n (1 + (delta/delta_s)^2), a sponge's; 0 = none */
} HalfSpace;

typedef struct {
    double centre[3];     /* centre at the reference time */
    double radius;        /* free space is |x - c| > radius */
    double velocity[3];   /* centre velocity (translation, no spin) */
    double stiffness;     /* k_c [N/m^n] */
    double damping;       /* alpha_HC [s/m] */
    double stiffening;    /* delta_s [m], as for a half-space */
} Sphere;

typedef struct {
    double exponent;      /* Hunt–Crossley n */
    double friction;      /* mu */
    double slip_velocity; /* v_eps of the tanh regularisation */
} ContactLaw;

/* Number of the contact law's parameters: contact_exponent, friction_mu, friction_v_eps, back to back in this order
 * (rig_interface.h's CONTACT_LAW_VARIABLES). */
#define CONTACT_LAW_FIELDS 3

/* The law from those parameters (for model_prepare): returns 0, or non-zero with a one-line reason in `why` (an
 * exponent below 1 or a slip velocity that is not positive). */
int contact_law_from_parameters(const double *fields, ContactLaw *law, char *why, size_t why_size);

/* Number of inputs per obstacle slot, in the FMU's input layout (see the *_from_inputs functions). */
#define HALF_SPACE_FIELDS 10
#define SPHERE_FIELDS 10

/* fields: nx, ny, nz, d, vx, vy, vz, stiffness, damping, stiffening. A possibly unnormalised normal is normalised;
 * returns 0 (inactive) for a zero normal. */
int half_space_from_inputs(const double *fields, HalfSpace *plane);

/* fields: cx, cy, cz, radius, vx, vy, vz, stiffness, damping, stiffening. Returns 0 (inactive) unless radius > 0. */
int sphere_from_inputs(const double *fields, Sphere *sphere);

/* Force of the obstacle on a point at `position` moving at `velocity`, `elapsed` seconds after the obstacle's
 * reference time (the obstacle moves with its velocity meanwhile). Adds it to `force` and returns the normal
 * force (0 when apart or separating). */
double half_space_force(const HalfSpace *plane, const ContactLaw *law, double elapsed, const double position[3],
                        const double velocity[3], double force[3]);
double sphere_force(const Sphere *sphere, const ContactLaw *law, double elapsed, const double position[3],
                    const double velocity[3], double force[3]);

/* A plant's obstacle slots: the inputs of n_half_spaces half-spaces and of n_spheres spheres, each group back to
 * back in the layouts above. */
typedef struct {
    const double *half_spaces;
    int n_half_spaces;
    const double *spheres;
    int n_spheres;
} ObstacleSlots;

/* Every active slot's force on one point (as half_space_force / sphere_force), added to `force`; each slot's
 * normal force goes to normal_forces (half-spaces first, then spheres; 0 for an unused slot). Returns 1 when
 * any force acts. */
int obstacle_slots_force(const ObstacleSlots *slots, const ContactLaw *law, double elapsed, const double position[3],
                         const double velocity[3], double force[3], double *normal_forces);

#endif
