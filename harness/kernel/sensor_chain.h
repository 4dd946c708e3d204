/* The sensor chain of harness/sensors (chain.py, kinds.py) in plain C: per channel, its elements in stage order,
 * each a registered kind (a name and a transform) with its parameters, its window and its own random stream.
 * kinds.py stays the readable reference the C is held to; a kind without a row in sensor_kinds[] has no compiled
 * form, and a chain using it runs in Python. */
#ifndef HARNESS_SENSOR_CHAIN_H
#define HARNESS_SENSOR_CHAIN_H

#include <stddef.h>
#include <stdint.h>

#include "random_stream.h"

#define SENSOR_MAX_PARAMETERS 4
#define SENSOR_NO_END INT64_MAX

typedef enum { SENSOR_OK, SENSOR_NAN_TO_INTEGER, SENSOR_INFINITY_TO_INTEGER } SensorStatus;

typedef struct SensorElement SensorElement;

typedef SensorStatus (*SensorTransform)(SensorElement *element, int64_t t_ns, double *value);

typedef struct {
    const char *name;          /* the kind's name in harness.sensors.kinds.SENSOR_KINDS */
    const char *parameters[SENSOR_MAX_PARAMETERS];   /* their order in SensorElement.parameters, NULL-ended */
    SensorTransform transform;
} SensorKind;

typedef struct {
    int64_t start_ns, end_ns;
    double step;
} ResolutionOverride;

struct SensorElement {
    const SensorKind *kind;
    double parameters[SENSOR_MAX_PARAMETERS];
    int64_t start_ns, end_ns;  /* active on [start, end) */
    RandomStream stream;
    /* state, by kind */
    double walk, held;
    int64_t last_ns;
    int has_last, has_held;
    double *history;           /* delay: a ring of samples + 1 values */
    size_t history_length, history_next, history_count;
    ResolutionOverride *overrides;   /* resolution: faults that stand in for the channel's own quantiser */
    size_t n_overrides;
};

typedef struct {
    size_t source;             /* the channel's truth in the plant outputs */
    SensorElement *elements;
    size_t n_elements;
} SensorChannel;

/* The kind registered under `name`, or NULL (no compiled form). */
const SensorKind *sensor_kind(const char *name);

/* The registered kinds: sensor_kinds[0 .. sensor_kind_count() - 1]. */
extern const SensorKind sensor_kinds[];
size_t sensor_kind_count(void);

/* One sample of every channel: measured[i] from outputs[channels[i].source]. A value Python's round() refuses
 * (a NaN or an infinity reaching a quantiser) stops the sample with its status. */
SensorStatus sensor_chain_sample(SensorChannel *channels, size_t count, int64_t t_ns, const double *outputs,
                                 double *measured);

#endif
