/* Scripted force pulse: edges as segment breakpoints, half-sine or rectangular profile. */
#include "pulse.h"

#include <math.h>

#define PI 3.14159265358979323846

enum { ONSET, DURATION, PEAK, DIR_X, DIR_Y, DIR_Z, SHAPE };

double pulse_segment_end(const double *pulse, double t0, double t1, int *inside) {
    double onset = pulse[ONSET], end = onset + pulse[DURATION];
    /* Edges closer than this to t0 belong to the previous segment (no zero-length segments). */
    double tiny = 1e-12 * (1.0 + fabs(t1));
    double segment_end = t1;
    if (onset > t0 + tiny && onset < segment_end) segment_end = onset;
    if (end > t0 + tiny && end < segment_end) segment_end = end;
    *inside = pulse[DURATION] > 0.0 && t0 >= onset - tiny && segment_end <= end + tiny;
    return segment_end;
}

double pulses_segment_end(const double *pulses, int count, double t0, double t1, int *inside) {
    double end = t1;
    for (int j = 0; j < count; j++) {
        double pulse_end = pulse_segment_end(&pulses[j * PULSE_FIELDS], t0, t1, &inside[j]);
        if (pulse_end < end) end = pulse_end;
    }
    return end;
}

int pulse_acts_before(const double *pulse, double t) {
    return pulse[DURATION] > 0.0 && t > pulse[ONSET] && t <= pulse[ONSET] + pulse[DURATION];
}

void pulse_force(const double *pulse, int inside, double t, double force[3]) {
    force[0] = force[1] = force[2] = 0.0;
    if (!inside) return;
    const double *direction = &pulse[DIR_X];
    double norm = sqrt(direction[0] * direction[0] + direction[1] * direction[1] + direction[2] * direction[2]);
    if (norm < 1e-12) return;
    double magnitude = pulse[PEAK];
    if (pulse[SHAPE] == 0.0) {
        /* Clamped: a segment may start up to `tiny` before the onset or end after the end (pulse_segment_end). */
        double phase = (t - pulse[ONSET]) / pulse[DURATION];
        if (phase < 0.0) phase = 0.0;
        if (phase > 1.0) phase = 1.0;
        magnitude *= sin(PI * phase);
    }
    for (int i = 0; i < 3; i++) force[i] = magnitude * direction[i] / norm;
}
