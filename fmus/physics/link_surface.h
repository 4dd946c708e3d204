/* A link's surface as a cylinder of radius h around a segment of its axis: the surface point nearest a half-space
 * or a sphere (where a contact with it acts), so the point-contact law of contact.h applies to a whole link. */
#ifndef LINK_SURFACE_H
#define LINK_SURFACE_H

#include "contact.h"

typedef struct {
    double start[3], end[3];  /* the axis segment in the base frame [m] */
    double radius;            /* h [m] */
} LinkSurface;

/* The surface point deepest into the half-space, and where along the axis it lies (0 at start, 1 at end): the axis
 * end nearer the plane, the segment's midpoint when the axis is parallel to the plane (a line contact, taken at its
 * middle). The plane's motion shifts every point alike, so the answer needs no time. */
void surface_point_facing_plane(const LinkSurface *surface, const HalfSpace *plane, double point[3], double *along);

/* The surface point nearest the sphere's centre at `elapsed`: the axis point nearest the centre, moved by h
 * towards it (an arbitrary radial direction when the centre lies on the axis). */
void surface_point_facing_sphere(const LinkSurface *surface, const Sphere *sphere, double elapsed, double point[3],
                                 double *along);

#endif
