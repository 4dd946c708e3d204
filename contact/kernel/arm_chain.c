/* The arm's chain in doubles, operation for operation as contact/arm_model.py's float path. */
#include "arm_chain.h"

#include <math.h>

typedef struct {
    double x, y, z;
} Vec;

static Vec vec(double x, double y, double z) {
    Vec v = {x, y, z};
    return v;
}

static Vec add(Vec a, Vec b) { return vec(a.x + b.x, a.y + b.y, a.z + b.z); }
static Vec sub(Vec a, Vec b) { return vec(a.x - b.x, a.y - b.y, a.z - b.z); }
static Vec scale(Vec a, double k) { return vec(a.x * k, a.y * k, a.z * k); }
static double dot(Vec a, Vec b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static Vec cross(Vec a, Vec b) { return vec(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x); }
static Vec mul(const double diagonal[3], Vec a) { return vec(diagonal[0] * a.x, diagonal[1] * a.y, diagonal[2] * a.z); }

static Vec rotate(const double r[9], Vec a) {
    return vec(r[0] * a.x + r[1] * a.y + r[2] * a.z, r[3] * a.x + r[4] * a.y + r[5] * a.z,
               r[6] * a.x + r[7] * a.y + r[8] * a.z);
}

static Vec rotate_back(const double r[9], Vec a) {
    return vec(r[0] * a.x + r[3] * a.y + r[6] * a.z, r[1] * a.x + r[4] * a.y + r[7] * a.z,
               r[2] * a.x + r[5] * a.y + r[8] * a.z);
}

static Vec transform(const ChainFrame *frame, const double local[3]) {
    const double *r = frame->rotation, *o = frame->origin;
    return vec(o[0] + r[0] * local[0] + r[1] * local[1] + r[2] * local[2],
               o[1] + r[3] * local[0] + r[4] * local[1] + r[5] * local[2],
               o[2] + r[6] * local[0] + r[7] * local[1] + r[8] * local[2]);
}

static Vec axis_of(const ChainFrame *frame) { return vec(frame->rotation[2], frame->rotation[5], frame->rotation[8]); }
static Vec origin_of(const ChainFrame *frame) { return vec(frame->origin[0], frame->origin[1], frame->origin[2]); }

void arm_chain_frames(const ArmChain *chain, const double q[ARM_JOINTS], ChainFrame frames[ARM_JOINTS]) {
    double r[9] = {1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0}, o[3] = {0.0, 0.0, 0.0};
    for (int j = 0; j < ARM_JOINTS; j++) {
        const DhRow *row = &chain->rows[j];
        double ca = row->cos_alpha, sa = row->sin_alpha;
        double ct = cos(q[j] + row->offset), st = sin(q[j] + row->offset);
        double a0 = ct, a1 = st * ca, a2 = st * sa, b0 = -st, b1 = ct * ca, b2 = ct * sa;
        double next[9] = {r[0] * a0 + r[1] * a1 + r[2] * a2, r[0] * b0 + r[1] * b1 + r[2] * b2, -r[1] * sa + r[2] * ca,
                          r[3] * a0 + r[4] * a1 + r[5] * a2, r[3] * b0 + r[4] * b1 + r[5] * b2, -r[4] * sa + r[5] * ca,
                          r[6] * a0 + r[7] * a1 + r[8] * a2, r[6] * b0 + r[7] * b1 + r[8] * b2, -r[7] * sa + r[8] * ca};
        if (row->d != 0.0) {   /* the row's translation (0, -sa d, ca d) in the previous frame */
            o[0] = o[0] + row->d * (-r[1] * sa + r[2] * ca);
            o[1] = o[1] + row->d * (-r[4] * sa + r[5] * ca);
            o[2] = o[2] + row->d * (-r[7] * sa + r[8] * ca);
        }
        for (int k = 0; k < 9; k++) r[k] = frames[j].rotation[k] = next[k];
        for (int k = 0; k < 3; k++) frames[j].origin[k] = o[k];
    }
}

static void gravity_from(const ArmChain *chain, const ChainFrame frames[ARM_JOINTS], double torque[ARM_JOINTS]) {
    for (int j = 0; j < ARM_JOINTS; j++) torque[j] = 0.0;
    Vec g = vec(chain->gravity[0], chain->gravity[1], chain->gravity[2]);
    for (int b = 0; b < chain->n_bodies; b++) {
        const ChainBody *body = &chain->bodies[b];
        Vec p = transform(&frames[body->frame], body->com);
        for (int j = 0; j <= body->frame; j++) {
            Vec lever = cross(axis_of(&frames[j]), sub(p, origin_of(&frames[j])));
            torque[j] -= body->mass * (g.x * lever.x + g.y * lever.y + g.z * lever.z);
        }
    }
}

void arm_gravity_torques(const ArmChain *chain, const double q[ARM_JOINTS], double torque[ARM_JOINTS]) {
    ChainFrame frames[ARM_JOINTS];
    arm_chain_frames(chain, q, frames);
    gravity_from(chain, frames, torque);
}

void arm_point_jacobian(const ArmChain *chain, const double q[ARM_JOINTS], int frame, const double local[3],
                        double jacobian[3 * ARM_JOINTS]) {
    ChainFrame frames[ARM_JOINTS];
    arm_chain_frames(chain, q, frames);
    Vec point = transform(&frames[frame], local);
    for (int k = 0; k < 3 * ARM_JOINTS; k++) jacobian[k] = 0.0;
    for (int j = 0; j <= frame; j++) {
        Vec column = cross(axis_of(&frames[j]), sub(point, origin_of(&frames[j])));
        jacobian[j] = column.x;
        jacobian[ARM_JOINTS + j] = column.y;
        jacobian[2 * ARM_JOINTS + j] = column.z;
    }
}

void arm_mass_times(const ArmChain *chain, const double q[ARM_JOINTS], const double vector[ARM_JOINTS],
                    double out[ARM_JOINTS]) {
    ChainFrame frames[ARM_JOINTS];
    arm_chain_frames(chain, q, frames);
    for (int j = 0; j < ARM_JOINTS; j++) out[j] = 0.0;
    for (int b = 0; b < chain->n_bodies; b++) {
        const ChainBody *body = &chain->bodies[b];
        const ChainFrame *own = &frames[body->frame];
        Vec centre = transform(own, body->com), levers[ARM_JOINTS];
        Vec linear = vec(0.0, 0.0, 0.0), spin = vec(0.0, 0.0, 0.0);
        for (int j = 0; j <= body->frame; j++) {
            levers[j] = cross(axis_of(&frames[j]), sub(centre, origin_of(&frames[j])));
            linear = add(linear, scale(levers[j], vector[j]));
        }
        for (int j = 0; j <= body->frame; j++) spin = add(spin, scale(axis_of(&frames[j]), vector[j]));
        Vec angular = rotate(own->rotation, mul(body->inertia, rotate_back(own->rotation, spin)));
        for (int k = 0; k <= body->frame; k++) out[k] += body->mass * dot(linear, levers[k]) + dot(angular, axis_of(&frames[k]));
    }
}

void arm_momentum_terms(const ArmChain *chain, const double q[ARM_JOINTS], const double rate[ARM_JOINTS],
                        double momentum[ARM_JOINTS], double coriolis[ARM_JOINTS], double gravity[ARM_JOINTS]) {
    ChainFrame frames[ARM_JOINTS];
    arm_chain_frames(chain, q, frames);
    for (int j = 0; j < ARM_JOINTS; j++) momentum[j] = coriolis[j] = 0.0;
    for (int b = 0; b < chain->n_bodies; b++) {
        const ChainBody *body = &chain->bodies[b];
        const ChainFrame *own = &frames[body->frame];
        Vec centre = transform(own, body->com), levers[ARM_JOINTS];
        Vec velocity = vec(0.0, 0.0, 0.0), spin = vec(0.0, 0.0, 0.0);
        for (int j = 0; j <= body->frame; j++) levers[j] = cross(axis_of(&frames[j]), sub(centre, origin_of(&frames[j])));
        for (int j = 0; j <= body->frame; j++) velocity = add(velocity, scale(levers[j], rate[j]));
        for (int j = 0; j <= body->frame; j++) spin = add(spin, scale(axis_of(&frames[j]), rate[j]));
        Vec angular = rotate(own->rotation, mul(body->inertia, rotate_back(own->rotation, spin)));
        Vec partial_spin = vec(0.0, 0.0, 0.0), partial_velocity = vec(0.0, 0.0, 0.0);
        for (int k = 0; k <= body->frame; k++) {
            Vec axis = axis_of(&frames[k]);
            momentum[k] += body->mass * dot(velocity, levers[k]) + dot(angular, axis);
            partial_spin = add(partial_spin, scale(axis, rate[k]));
            partial_velocity = add(partial_velocity, scale(levers[k], rate[k]));
            Vec lever = sub(centre, origin_of(&frames[k]));
            Vec d_velocity = add(cross(partial_spin, cross(axis, lever)), cross(axis, sub(velocity, partial_velocity)));
            Vec d_spin = cross(axis, sub(spin, partial_spin));
            coriolis[k] += body->mass * dot(velocity, d_velocity) + dot(angular, d_spin) + dot(angular, cross(spin, axis));
        }
    }
    gravity_from(chain, frames, gravity);
}
