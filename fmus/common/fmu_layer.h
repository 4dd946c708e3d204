/* The shared, version-independent core of the FMI layer: one instance, its state machine, variable access,
 * FMU-state snapshots, logging and the RK4 step loop. fmi3_api.c and fmi2_api.c are thin adapters over it. */
#ifndef FMU_LAYER_H
#define FMU_LAYER_H

#include <stddef.h>
#include "model_api.h"

/* Same numbering as fmi2Status and fmi3Status (OK .. Fatal). */
typedef enum { STATUS_OK, STATUS_WARNING, STATUS_DISCARD, STATUS_ERROR, STATUS_FATAL } Status;

typedef enum {
    MODE_INSTANTIATED = 1 << 0,
    MODE_INITIALIZATION = 1 << 1,
    MODE_STEP = 1 << 2,
    MODE_TERMINATED = 1 << 3,
    MODE_ERROR = 1 << 4
} Mode;

#define MODES_ANY (MODE_INSTANTIATED | MODE_INITIALIZATION | MODE_STEP | MODE_TERMINATED | MODE_ERROR)

/* The step loop's bounds: a `substep` below SUBSTEP_MIN refuses initialisation, and a doStep that would need more
 * than MAX_SUBSTEPS_PER_STEP substeps is an Error (the count is computed and compared in double, so nothing
 * overflows). */
#define SUBSTEP_MIN 1e-7
#define MAX_SUBSTEPS_PER_STEP 100000

/* At most this many pulse_<j>_shape inputs are checked (rig_interface.h's RIG_REPEAT goes to 16). */
#define MAX_PULSES 16

typedef void LogSink(void *env, const char *instance_name, Status status, const char *category, const char *message);

typedef struct {
    Mode mode;
    double time;
    double values[N_VARIABLES];
    double x[N_STATES];
    ModelData data;
} InstanceState;

typedef struct {
    char *name;
    int logging_on;
    LogSink *log_sink;
    void *log_env;
    InstanceState state;
    int outputs_stale;                /* initialisation mode: outputs follow the parameters on the next get */
    double stage[4][N_STATES];        /* RK4 stage derivatives */
    double trial[N_STATES];           /* RK4 intermediate state */
    int n_pulses;                     /* the model's pulse_<j>_shape inputs (rig_interface.h), found by name */
    unsigned pulse_shape_vr[MAX_PULSES];
    unsigned pulse_duration_vr[MAX_PULSES];  /* its pulse_<j>_duration, or 0 if the model has none */
} Instance;

Instance *instance_create(const char *name, LogSink *log_sink, void *log_env, int logging_on);
void instance_free(Instance *instance);

void instance_log(Instance *instance, Status status, const char *category, const char *format, ...)
    __attribute__((format(printf, 4, 5)));

/* Refuse a call outside the modes it is allowed in (logs why). */
int instance_refuses(Instance *instance, const char *function, int allowed_modes);
Status instance_unsupported(Instance *instance, const char *function);

Status instance_enter_initialization(Instance *instance, double start_time);
Status instance_exit_initialization(Instance *instance);
Status instance_terminate(Instance *instance);
Status instance_reset(Instance *instance);

Status instance_set_float64(Instance *instance, const unsigned *vrs, size_t n, const double *values);
Status instance_get_float64(Instance *instance, const unsigned *vrs, size_t n, double *values);

/* Why the parameters cannot be used — a non-finite value, `substep` below SUBSTEP_MIN — written into `why`; 0 if
 * they can (the layer's rules, checked before model_prepare's). */
int instance_parameters_invalid(const InstanceState *state, char *why, size_t why_size);

/* Why the inputs (and tunable parameters) cannot be integrated — a non-finite value, a pulse_<j>_shape other than
 * 0 or 1 while pulse_<j>_duration > 0 — written into `why`; 0 if they can. */
int instance_inputs_invalid(const Instance *instance, char *why, size_t why_size);

Status instance_do_step(Instance *instance, double current_time, double step_size);

Status instance_get_state(Instance *instance, void **snapshot);
Status instance_set_state(Instance *instance, const void *snapshot);
Status instance_free_state(Instance *instance, void **snapshot);
size_t instance_serialized_size(void);
Status instance_serialize(Instance *instance, const void *snapshot, unsigned char *bytes, size_t size);
Status instance_deserialize(Instance *instance, const unsigned char *bytes, size_t size, void **snapshot);

#endif
