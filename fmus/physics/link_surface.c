/* Nearest surface points of a cylindrical link to the obstacle slots. */
#include "link_surface.h"

#include <math.h>

static double dot3(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static void axis_point(const LinkSurface *surface, double along, double point[3]) {
    for (int c = 0; c < 3; c++) point[c] = surface->start[c] + along * (surface->end[c] - surface->start[c]);
}

void surface_point_facing_plane(const LinkSurface *surface, const HalfSpace *plane, double point[3], double *along) {
    double axis[3];
    for (int c = 0; c < 3; c++) axis[c] = surface->end[c] - surface->start[c];
    double slope = dot3(plane->normal, axis);
    /* The plane's own motion shifts every axis point alike, so the deepest point does not depend on elapsed. */
    *along = fabs(slope) < 1e-12 * sqrt(dot3(axis, axis)) ? 0.5 : (slope > 0.0 ? 0.0 : 1.0);
    axis_point(surface, *along, point);
    for (int c = 0; c < 3; c++) point[c] -= surface->radius * plane->normal[c];
}

void surface_point_facing_sphere(const LinkSurface *surface, const Sphere *sphere, double elapsed, double point[3],
                                 double *along) {
    double axis[3], centre[3], offset[3];
    for (int c = 0; c < 3; c++) {
        axis[c] = surface->end[c] - surface->start[c];
        centre[c] = sphere->centre[c] + sphere->velocity[c] * elapsed;
        offset[c] = centre[c] - surface->start[c];
    }
    double length2 = dot3(axis, axis);
    double t = length2 > 0.0 ? dot3(offset, axis) / length2 : 0.0;
    *along = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
    axis_point(surface, *along, point);
    double radial[3];
    for (int c = 0; c < 3; c++) radial[c] = centre[c] - point[c];
    double distance = sqrt(dot3(radial, radial));
    if (!(distance > 0.0)) {
        /* On the axis: any direction normal to it; the axis's least component picks a stable one. */
        double pick[3] = {0.0, 0.0, 0.0};
        int least = fabs(axis[0]) <= fabs(axis[1]) ? (fabs(axis[0]) <= fabs(axis[2]) ? 0 : 2)
                                                   : (fabs(axis[1]) <= fabs(axis[2]) ? 1 : 2);
        pick[least] = 1.0;
        double scale = length2 > 0.0 ? dot3(pick, axis) / length2 : 0.0;
        for (int c = 0; c < 3; c++) radial[c] = pick[c] - scale * axis[c];
        distance = sqrt(dot3(radial, radial));
    }
    for (int c = 0; c < 3; c++) point[c] += surface->radius * radial[c] / distance;
}
