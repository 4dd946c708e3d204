/* A point contact site: obstacle slots and the scripted pulse at one point, and the site's outputs. */
#include "site.h"

#include "pulse.h"

void site_loads(const ObstacleSlots *slots, const ContactLaw *law, double elapsed, const double *pulse, int pulse_inside,
                double t, const double position[3], const double velocity[3], SiteLoads *loads, double *normal_forces) {
    loads->obstacle_force[0] = loads->obstacle_force[1] = loads->obstacle_force[2] = 0.0;
    loads->in_contact = obstacle_slots_force(slots, law, elapsed, position, velocity, loads->obstacle_force,
                                             normal_forces);
    pulse_force(pulse, pulse_inside, t, loads->pulse_force);
    for (int r = 0; r < 3; r++) {
        loads->force[r] = loads->obstacle_force[r] + loads->pulse_force[r];
        loads->in_contact |= loads->pulse_force[r] != 0.0;
    }
}

void site_outputs(double *site, const double position[3], const SiteLoads *loads, const double impulse[3]) {
    for (int r = 0; r < 3; r++) {
        site[SITE_REF + r] = position[r];
        site[SITE_FORCE + r] = loads->force[r];
        site[SITE_POINT + r] = loads->in_contact ? position[r] : 0.0;
        site[SITE_IMPULSE + r] = impulse[r];
    }
    site[SITE_CONTACT] = loads->in_contact ? 1.0 : 0.0;
}
