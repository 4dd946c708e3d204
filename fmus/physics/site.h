/* A point contact site of docs/fmu-interface.md: the loads of the obstacle slots and of the site's scripted pulse on
 * it at one instant, and its truth outputs (site_<j>_*). Shared by all plants. */
#ifndef SITE_H
#define SITE_H

#include "contact.h"
#include "rig_interface.h"

/* Offsets in a site's output block, taken from the rows of rig_interface.h's SITE_VARIABLES themselves. */
#define SITE_OFFSET_ENTRY(name, causality, variability, unit, start, description) SITE_OFFSET_##name,
enum { SITE_VARIABLES(SITE_OFFSET_ENTRY, , 0.0, 0.0, 0.0) SITE_FIELDS };
#undef SITE_OFFSET_ENTRY
enum {
    SITE_REF = SITE_OFFSET_site__ref_x,         /* x, y, z */
    SITE_CONTACT = SITE_OFFSET_site__contact,
    SITE_FORCE = SITE_OFFSET_site__force_x,     /* x, y, z */
    SITE_POINT = SITE_OFFSET_site__point_x,     /* x, y, z */
    SITE_IMPULSE = SITE_OFFSET_site__impulse_x  /* x, y, z */
};

/* What acts on the site at one instant. */
typedef struct {
    double obstacle_force[3];   /* every obstacle slot */
    double pulse_force[3];      /* the site's scripted pulse */
    double force[3];            /* their sum: the site's total external force */
    int in_contact;             /* any obstacle or pulse force acts */
} SiteLoads;

/* The loads on the site at `position`, moving at `velocity`, at time t, `elapsed` seconds after the step start (the
 * obstacles' reference time): every slot of `slots` under `law` (each slot's normal force to normal_forces, as
 * obstacle_slots_force), and the pulse whose inputs are at `pulse` (pulse.h), acting if `pulse_inside` (what
 * pulse_segment_end or pulse_acts_before said). */
void site_loads(const ObstacleSlots *slots, const ContactLaw *law, double elapsed, const double *pulse, int pulse_inside,
                double t, const double position[3], const double velocity[3], SiteLoads *loads, double *normal_forces);

/* The site's outputs into its block `site` (SITE_FIELDS values from site_<j>_ref_x): its reference point
 * `position`, the loads (acting at the reference point while in contact) and `impulse`, the integral of the force
 * over the step. */
void site_outputs(double *site, const double position[3], const SiteLoads *loads, const double impulse[3]);

#endif
