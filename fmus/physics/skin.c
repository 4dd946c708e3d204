/* The taxel profile of a tactile skin on a cylinder. */
#include "skin.h"

#include <math.h>

#define PI 3.14159265358979323846

static double wrapped(double angle) { return angle - 2.0 * PI * floor((angle + PI) / (2.0 * PI)); }

int skin_setup(TactileSkin *skin, int around, int along, double pitch_around, double pitch_along, double first_along,
               double radius, double sigma) {
    if (around < 1 || along < 1 || around * along > SKIN_MAX_TAXELS) return 0;
    if (!(pitch_around > 0.0 && pitch_along > 0.0 && radius > 0.0 && sigma > 0.0 && first_along >= 0.0)) return 0;
    if (around * pitch_around > 2.0 * PI * radius * (1.0 + 1e-12)) return 0;
    skin->around = around;
    skin->along = along;
    skin->pitch_around = pitch_around;
    skin->pitch_along = pitch_along;
    skin->first_along = first_along;
    skin->radius = radius;
    skin->sigma = sigma;
    return 1;
}

void skin_taxel_position(const TactileSkin *skin, int k, double *angle, double *axial) {
    int column = k / skin->along, row = k % skin->along;
    *angle = (column - 0.5 * (skin->around - 1)) * skin->pitch_around / skin->radius;
    *axial = skin->first_along + row * skin->pitch_along;
}

/* The profile summed over an unbounded row of taxels at `pitch` with one at `first`, seen from `at`. */
static double row_weight(double at, double first, double pitch, double sigma) {
    double nearest = floor((at - first) / pitch + 0.5), sum = 0.0;
    int reach = (int)ceil(6.0 * sigma / pitch) + 1;   /* beyond 6 sigma the profile adds below 1e-8 */
    for (int k = -reach; k <= reach; k++) {
        double gap = (at - first - (nearest + k) * pitch) / sigma;
        sum += exp(-0.5 * gap * gap);
    }
    return sum;
}

void skin_add_contact(const TactileSkin *skin, double angle, double axial, double normal_force, double *taxels) {
    if (!(normal_force > 0.0)) return;
    double two_sigma2 = 2.0 * skin->sigma * skin->sigma;
    double first_arc = -0.5 * (skin->around - 1) * skin->pitch_around, arc = skin->radius * wrapped(angle);
    double total = row_weight(arc, first_arc, skin->pitch_around, skin->sigma) *
                   row_weight(axial, skin->first_along, skin->pitch_along, skin->sigma);
    for (int k = 0; k < skin->around * skin->along; k++) {
        double taxel_angle, taxel_axial;
        skin_taxel_position(skin, k, &taxel_angle, &taxel_axial);
        double arc_gap = skin->radius * wrapped(angle - taxel_angle), gap = axial - taxel_axial;
        taxels[k] += normal_force * exp(-(arc_gap * arc_gap + gap * gap) / two_sigma2) / total;
    }
}
