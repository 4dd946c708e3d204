/* A scripted force pulse at a contact site (docs/fmu-interface.md, pulse_<j>_*): half-sine or rectangle. Its edges
 * cut the step loop's segments, so the derivatives see one side of each edge and the pulse integrates exactly. */
#ifndef PULSE_H
#define PULSE_H

/* The pulse inputs, back to back in this order: onset, duration, peak, dir_x, dir_y, dir_z, shape. */
#define PULSE_FIELDS 7

/* End of the smooth segment from t0: the first pulse edge in (t0, t1], else t1. *inside says whether the segment
 * lies within the pulse (for model_begin_segment). */
double pulse_segment_end(const double *pulse, double t0, double t1, int *inside);

/* The same for `count` pulses back to back from `pulses` (a model with a pulse per site): the first edge of any in
 * (t0, t1], else t1; inside[j] for each. */
double pulses_segment_end(const double *pulses, int count, double t0, double t1, int *inside);

/* Whether the pulse acts just before t: how a step's end reports it (the end of the step's last segment). */
int pulse_acts_before(const double *pulse, double t);

/* The pulse force at t, 0 unless `inside`; the direction is normalised (a zero direction gives no force). */
void pulse_force(const double *pulse, int inside, double t, double force[3]);

#endif
