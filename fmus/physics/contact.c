/* Hunt–Crossley contact of a point with moving half-spaces and spheres. Both obstacles reduce to the same
 * local problem — a penetration depth, a unit normal into free space and the obstacle's velocity at the contact —
 * so the force law and the friction are written once. */
#include "contact.h"

#include <math.h>
#include <stdio.h>

static double dot3(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

int contact_law_from_parameters(const double *fields, ContactLaw *law, char *why, size_t why_size) {
    const char *problem = NULL;
    if (!(fields[0] >= 1.0)) problem = "contact_exponent must be at least 1";
    else if (!(fields[2] > 0.0)) problem = "friction_v_eps must be positive";
    if (problem) {
        snprintf(why, why_size, "%s", problem);
        return 1;
    }
    law->exponent = fields[0];
    law->friction = fields[1];
    law->slip_velocity = fields[2];
    return 0;
}

int half_space_from_inputs(const double *fields, HalfSpace *plane) {
    double norm = sqrt(fields[0] * fields[0] + fields[1] * fields[1] + fields[2] * fields[2]);
    if (norm < 1e-12) return 0;
    for (int i = 0; i < 3; i++) {
        plane->normal[i] = fields[i] / norm;
        plane->velocity[i] = fields[4 + i];
    }
    plane->offset = fields[3];
    plane->stiffness = fields[7];
    plane->damping = fields[8];
    plane->stiffening = fields[9];
    return 1;
}

int sphere_from_inputs(const double *fields, Sphere *sphere) {
    if (!(fields[3] > 0.0)) return 0;
    for (int i = 0; i < 3; i++) {
        sphere->centre[i] = fields[i];
        sphere->velocity[i] = fields[4 + i];
    }
    sphere->radius = fields[3];
    sphere->stiffness = fields[7];
    sphere->damping = fields[8];
    sphere->stiffening = fields[9];
    return 1;
}

/* The local contact: penetration > 0, unit normal into free space, velocity of the obstacle's surface there. */
typedef struct {
    double penetration;
    double normal[3];
    const double *surface_velocity;
    double stiffness, damping, stiffening;
} Contact;

static void add_friction(const Contact *contact, const ContactLaw *law, double normal_force,
                         const double velocity[3], double force[3]) {
    double relative[3], tangential[3];
    for (int i = 0; i < 3; i++) relative[i] = velocity[i] - contact->surface_velocity[i];
    double normal_speed = dot3(relative, contact->normal);
    for (int i = 0; i < 3; i++) tangential[i] = relative[i] - normal_speed * contact->normal[i];
    double slip = sqrt(dot3(tangential, tangential));
    if (slip <= 0.0) return;
    double magnitude = law->friction * normal_force * tanh(slip / law->slip_velocity);
    for (int i = 0; i < 3; i++) force[i] -= magnitude * tangential[i] / slip;
}

/* F_n = max(0, k_c delta^n (1 + (delta/delta_s)^2) (1 + 1.5 alpha delta_dot)), delta_dot = -n.(v - v_obstacle)
 * (the stiffening factor only when delta_s > 0: MODELS.md §4c's sponge); plus friction. */
static double contact_force(const Contact *contact, const ContactLaw *law, const double velocity[3],
                            double force[3]) {
    double relative[3];
    for (int i = 0; i < 3; i++) relative[i] = contact->surface_velocity[i] - velocity[i];
    double penetration_rate = dot3(contact->normal, relative);
    double delta = contact->penetration;
    double elastic = contact->stiffness * (law->exponent == 1.0 ? delta : pow(delta, law->exponent));
    if (contact->stiffening > 0.0) {
        double ratio = delta / contact->stiffening;
        elastic *= 1.0 + ratio * ratio;
    }
    double normal_force = elastic * (1.0 + 1.5 * contact->damping * penetration_rate);
    if (normal_force <= 0.0) return 0.0;
    for (int i = 0; i < 3; i++) force[i] += normal_force * contact->normal[i];
    if (law->friction > 0.0) add_friction(contact, law, normal_force, velocity, force);
    return normal_force;
}

double half_space_force(const HalfSpace *plane, const ContactLaw *law, double elapsed, const double position[3],
                        const double velocity[3], double force[3]) {
    double offset = plane->offset + dot3(plane->normal, plane->velocity) * elapsed;
    double penetration = offset - dot3(plane->normal, position);
    if (penetration <= 0.0) return 0.0;
    Contact contact = {penetration, {plane->normal[0], plane->normal[1], plane->normal[2]}, plane->velocity,
                       plane->stiffness, plane->damping, plane->stiffening};
    return contact_force(&contact, law, velocity, force);
}

double sphere_force(const Sphere *sphere, const ContactLaw *law, double elapsed, const double position[3],
                    const double velocity[3], double force[3]) {
    double offset[3];
    for (int i = 0; i < 3; i++) offset[i] = position[i] - (sphere->centre[i] + sphere->velocity[i] * elapsed);
    double distance = sqrt(dot3(offset, offset));
    double penetration = sphere->radius - distance;
    if (penetration <= 0.0) return 0.0;
    Contact contact = {penetration, {0.0, 0.0, 1.0}, sphere->velocity, sphere->stiffness, sphere->damping,
                       sphere->stiffening};
    /* At the centre the normal is undefined: a fixed unit vector (+z, arbitrary) keeps the force finite and
     * pushes the point out. Elsewhere the radial direction (distance > 0, so the division is finite). */
    if (distance > 0.0) {
        for (int i = 0; i < 3; i++) contact.normal[i] = offset[i] / distance;
    }
    return contact_force(&contact, law, velocity, force);
}

int obstacle_slots_force(const ObstacleSlots *slots, const ContactLaw *law, double elapsed, const double position[3],
                         const double velocity[3], double force[3], double *normal_forces) {
    int acting = 0;
    for (int k = 0; k < slots->n_half_spaces; k++) {
        HalfSpace plane;
        double *normal_force = &normal_forces[k];
        *normal_force = 0.0;
        if (!half_space_from_inputs(&slots->half_spaces[k * HALF_SPACE_FIELDS], &plane)) continue;
        *normal_force = half_space_force(&plane, law, elapsed, position, velocity, force);
        acting |= *normal_force > 0.0;
    }
    for (int k = 0; k < slots->n_spheres; k++) {
        Sphere sphere;
        double *normal_force = &normal_forces[slots->n_half_spaces + k];
        *normal_force = 0.0;
        if (!sphere_from_inputs(&slots->spheres[k * SPHERE_FIELDS], &sphere)) continue;
        *normal_force = sphere_force(&sphere, law, elapsed, position, velocity, force);
        acting |= *normal_force > 0.0;
    }
    return acting;
}
