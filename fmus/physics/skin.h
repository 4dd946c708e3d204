/* A tactile skin of taxels on a cylindrical link: each contact's normal force spread over the taxels by the
 * spatial profile exp(-d^2 / 2 sigma^2) of the surface distance d (MODELS.md §4c). */
#ifndef SKIN_H
#define SKIN_H

#define SKIN_MAX_TAXELS 64

typedef struct {
    int around, along;          /* taxels around the link and along it; taxel k = around_index * along + along_index */
    double pitch_around;        /* arc between neighbours around [m] */
    double pitch_along;         /* distance between neighbours along [m] */
    double first_along;         /* axial position of the first row [m] */
    double radius;              /* h [m] */
    double sigma;               /* sigma_c [m] */
} TactileSkin;

/* Set up the skin; returns 0 unless every size is positive and the taxels fit around the link. */
int skin_setup(TactileSkin *skin, int around, int along, double pitch_around, double pitch_along, double first_along,
               double radius, double sigma);

/* Surface coordinates of taxel k: angle around [rad] (0 midway between the middle two columns) and axial position. */
void skin_taxel_position(const TactileSkin *skin, int k, double *angle, double *axial);

/* Add a contact at (angle, axial) with normal force `normal_force` >= 0: taxel k gains F w_k / W, where W sums
 * the profile over the skin's grid continued without bound, so a contact inside the skin shares out its whole force
 * (MODELS.md's F w / sum w) and one beyond its edge reaches it only as far as the profile does. */
void skin_add_contact(const TactileSkin *skin, double angle, double axial, double normal_force, double *taxels);

#endif
