/* Each sensor kind's transform, as kinds.py computes it, operation for operation (so the doubles are the same). */
#include "sensor_chain.h"

#include <math.h>
#include <string.h>

#define S_PER_NS 1e-9

static SensorStatus offset(SensorElement *e, int64_t t_ns, double *value) {
    (void)t_ns;
    *value = *value + e->parameters[0];
    return SENSOR_OK;
}

/* rate, random_walk */
static SensorStatus drift(SensorElement *e, int64_t t_ns, double *value) {
    double rate = e->parameters[0], random_walk = e->parameters[1];
    if (random_walk != 0.0 && e->has_last)
        e->walk += random_stream_gauss(&e->stream, 0.0, random_walk * sqrt((double)(t_ns - e->last_ns) * S_PER_NS));
    e->last_ns = t_ns;
    e->has_last = 1;
    *value = *value + rate * (double)(t_ns - e->start_ns) * S_PER_NS + e->walk;
    return SENSOR_OK;
}

/* fraction, full_scale */
static SensorStatus nonlinearity(SensorElement *e, int64_t t_ns, double *value) {
    (void)t_ns;
    double full_scale = e->parameters[1], x = *value / full_scale;
    *value = *value + e->parameters[0] * full_scale * (3 * sqrt(3) / 2) * x * (x * x - 1);
    return SENSOR_OK;
}

static SensorStatus noise(SensorElement *e, int64_t t_ns, double *value) {
    (void)t_ns;
    *value = *value + random_stream_gauss(&e->stream, 0.0, e->parameters[0]);
    return SENSOR_OK;
}

/* probability, amplitude */
static SensorStatus spikes(SensorElement *e, int64_t t_ns, double *value) {
    (void)t_ns;
    if (random_stream_random(&e->stream) < e->parameters[0]) {
        double amplitude = e->parameters[1];
        *value = *value + (random_stream_random(&e->stream) < 0.5 ? amplitude : -amplitude);
    }
    return SENSOR_OK;
}

/* low, high: min(max(value, low), high) keeps `value` unless the bound is strictly beyond it (NaN passes) */
static SensorStatus saturation(SensorElement *e, int64_t t_ns, double *value) {
    (void)t_ns;
    double low = e->parameters[0], high = e->parameters[1];
    double raised = low > *value ? low : *value;
    *value = high < raised ? high : raised;
    return SENSOR_OK;
}

/* round(value / step) * step: Python's round refuses what has no integer */
static SensorStatus quantise(double step, double *value) {
    double ratio = *value / step;
    if (isnan(ratio)) return SENSOR_NAN_TO_INTEGER;
    if (isinf(ratio)) return SENSOR_INFINITY_TO_INTEGER;
    /* the default rounding mode rounds ties to even, as round(); + 0.0 because round() returns an int, whose
     * zero has no sign */
    *value = (nearbyint(ratio) + 0.0) * step;
    return SENSOR_OK;
}

static int active(const int64_t start_ns, const int64_t end_ns, int64_t t_ns) {
    return t_ns >= start_ns && t_ns < end_ns;
}

/* step (NaN: the channel has no quantiser of its own), then the resolution-loss faults standing in for it */
static SensorStatus resolution(SensorElement *e, int64_t t_ns, double *value) {
    for (size_t i = 0; i < e->n_overrides; i++) {
        if (active(e->overrides[i].start_ns, e->overrides[i].end_ns, t_ns))
            return quantise(e->overrides[i].step, value);
    }
    return isnan(e->parameters[0]) ? SENSOR_OK : quantise(e->parameters[0], value);
}

/* value (NaN: hold the first value of the window) */
static SensorStatus stuck_at(SensorElement *e, int64_t t_ns, double *value) {
    (void)t_ns;
    if (!isnan(e->parameters[0])) {
        *value = e->parameters[0];
        return SENSOR_OK;
    }
    if (!e->has_held) {
        e->held = *value;
        e->has_held = 1;
    }
    *value = e->held;
    return SENSOR_OK;
}

/* samples: the value that many samples ago, the first value repeated before that (a ring of samples + 1) */
static SensorStatus delay(SensorElement *e, int64_t t_ns, double *value) {
    (void)t_ns;
    size_t length = e->history_length;
    if (e->history_count == 0) {
        for (size_t i = 0; i + 1 < length; i++) e->history[i] = *value;
        e->history_next = length - 1;
        e->history_count = length - 1;
    }
    e->history[e->history_next] = *value;
    e->history_next = (e->history_next + 1) % length;
    if (e->history_count < length) e->history_count += 1;
    *value = e->history[e->history_next % length];   /* the oldest of the full ring */
    return SENSOR_OK;
}

/* probability */
static SensorStatus dropout(SensorElement *e, int64_t t_ns, double *value) {
    (void)t_ns;
    double probability = e->parameters[0];
    if (probability >= 1.0 || random_stream_random(&e->stream) < probability) *value = NAN;
    return SENSOR_OK;
}

const SensorKind sensor_kinds[] = {
    {"offset", {"value", NULL}, offset},
    {"drift", {"rate", "random_walk", NULL}, drift},
    {"nonlinearity", {"fraction", "full_scale", NULL}, nonlinearity},
    {"noise", {"sigma", NULL}, noise},
    {"spikes", {"probability", "amplitude", NULL}, spikes},
    {"range", {"low", "high", NULL}, saturation},
    {"resolution", {"step", NULL}, resolution},
    {"stuck_at", {"value", NULL}, stuck_at},
    {"delay", {"samples", NULL}, delay},
    {"dropout", {"probability", NULL}, dropout},
};

size_t sensor_kind_count(void) { return sizeof sensor_kinds / sizeof sensor_kinds[0]; }

const SensorKind *sensor_kind(const char *name) {
    for (size_t i = 0; i < sensor_kind_count(); i++) {
        if (strcmp(sensor_kinds[i].name, name) == 0) return &sensor_kinds[i];
    }
    return NULL;
}

SensorStatus sensor_chain_sample(SensorChannel *channels, size_t count, int64_t t_ns, const double *outputs,
                                 double *measured) {
    for (size_t i = 0; i < count; i++) {
        double value = outputs[channels[i].source];
        for (size_t k = 0; k < channels[i].n_elements; k++) {
            SensorElement *element = &channels[i].elements[k];
            if (!active(element->start_ns, element->end_ns, t_ns)) continue;
            SensorStatus status = element->kind->transform(element, t_ns, &value);
            if (status != SENSOR_OK) return status;
        }
        measured[i] = value;
    }
    return SENSOR_OK;
}
