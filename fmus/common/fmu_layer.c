/* Instance lifecycle, the FMI state machine, variable access rules, snapshots and logging (FMI-version independent). */
#include "fmu_layer.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define SNAPSHOT_MAGIC 0x54534e53u  /* "SNST" */

typedef struct {
    unsigned magic;
    unsigned size;
    InstanceState state;
} Snapshot;

static const char *mode_name(Mode mode) {
    switch (mode) {
    case MODE_INSTANTIATED: return "instantiated";
    case MODE_INITIALIZATION: return "initialization mode";
    case MODE_STEP: return "step mode";
    case MODE_TERMINATED: return "terminated";
    default: return "error";
    }
}

static void load_start_values(InstanceState *state) {
    for (size_t vr = 0; vr < N_VARIABLES; vr++) {
        state->values[vr] = model_variables[vr].start;
    }
    memset(state->x, 0, sizeof state->x);
    memset(&state->data, 0, sizeof state->data);
    state->time = 0.0;
    state->mode = MODE_INSTANTIATED;
}

/* The value reference of the variable called `name`, or 0 (time) if there is none. */
static unsigned find_variable(const char *name) {
    for (unsigned vr = 1; vr < N_VARIABLES; vr++) {
        if (strcmp(model_variables[vr].name, name) == 0) return vr;
    }
    return 0;
}

/* The pulse_<j>_shape inputs of the rig-facing interface (rig_interface.h's PULSE_VARIABLES), by name, so every
 * model listing a pulse has its shape checked without code of its own. */
static void find_pulses(Instance *instance) {
    instance->n_pulses = 0;
    for (unsigned vr = 1; vr < N_VARIABLES && instance->n_pulses < MAX_PULSES; vr++) {
        const VariableInfo *info = &model_variables[vr];
        const char *name = info->name;
        if (info->causality != CAUSALITY_INPUT || strncmp(name, "pulse_", 6) != 0) continue;
        size_t digits = strspn(name + 6, "0123456789");
        if (digits == 0 || digits > 8 || strcmp(name + 6 + digits, "_shape") != 0) continue;
        char duration[32];
        snprintf(duration, sizeof duration, "pulse_%.*s_duration", (int)digits, name + 6);
        instance->pulse_shape_vr[instance->n_pulses] = vr;
        instance->pulse_duration_vr[instance->n_pulses] = find_variable(duration);
        instance->n_pulses++;
    }
}

Instance *instance_create(const char *name, LogSink *log_sink, void *log_env, int logging_on) {
    Instance *instance = calloc(1, sizeof *instance);
    if (!instance) return NULL;
    const char *safe_name = name ? name : "instance";
    instance->name = malloc(strlen(safe_name) + 1);
    if (!instance->name) {
        free(instance);
        return NULL;
    }
    strcpy(instance->name, safe_name);
    instance->log_sink = log_sink;
    instance->log_env = log_env;
    instance->logging_on = logging_on;
    find_pulses(instance);
    load_start_values(&instance->state);
    instance->outputs_stale = 1;
    return instance;
}

void instance_free(Instance *instance) {
    if (!instance) return;
    free(instance->name);
    free(instance);
}

void instance_log(Instance *instance, Status status, const char *category, const char *format, ...) {
    if (!instance->log_sink || (status == STATUS_OK && !instance->logging_on)) return;
    char message[512];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    /* FMI 2.0 loggers treat the message as a printf format: no stray conversions may reach them. */
    for (char *c = message; *c; c++) {
        if (*c == '%') *c = ' ';
    }
    instance->log_sink(instance->log_env, instance->name, status, category, message);
}

int instance_refuses(Instance *instance, const char *function, int allowed_modes) {
    if (!instance) return 1;
    if (instance->state.mode & allowed_modes) return 0;
    instance_log(instance, STATUS_ERROR, "logStatusError", "%s is not allowed in %s", function,
                 mode_name(instance->state.mode));
    return 1;
}

Status instance_unsupported(Instance *instance, const char *function) {
    if (instance) instance_log(instance, STATUS_ERROR, "logStatusError", "%s is not supported by this FMU", function);
    return STATUS_ERROR;
}

static Status fail(Instance *instance, const char *reason_format, const char *detail) {
    instance_log(instance, STATUS_ERROR, "logStatusError", reason_format, detail);
    return STATUS_ERROR;
}

int instance_parameters_invalid(const InstanceState *state, char *why, size_t why_size) {
    for (unsigned vr = 1; vr < N_VARIABLES; vr++) {
        if (model_variables[vr].causality != CAUSALITY_PARAMETER || isfinite(state->values[vr])) continue;
        snprintf(why, why_size, "%s = %g is not finite", model_variables[vr].name, state->values[vr]);
        return 1;
    }
    double substep = state->values[LAYER_VR_SUBSTEP];
    if (!(substep >= SUBSTEP_MIN)) {
        snprintf(why, why_size, "substep = %g s is below the smallest substep, %g s", substep, SUBSTEP_MIN);
        return 1;
    }
    return 0;
}

int instance_inputs_invalid(const Instance *instance, char *why, size_t why_size) {
    const double *values = instance->state.values;
    for (unsigned vr = 1; vr < N_VARIABLES; vr++) {
        const VariableInfo *info = &model_variables[vr];
        int settable = info->causality == CAUSALITY_INPUT ||
                       (info->causality == CAUSALITY_PARAMETER && info->variability == VARIABILITY_TUNABLE);
        if (!settable || isfinite(values[vr])) continue;
        snprintf(why, why_size, "%s %s = %g is not finite",
                 info->causality == CAUSALITY_INPUT ? "input" : "tunable parameter", info->name, values[vr]);
        return 1;
    }
    for (int j = 0; j < instance->n_pulses; j++) {
        unsigned shape = instance->pulse_shape_vr[j], duration = instance->pulse_duration_vr[j];
        if (values[shape] == 0.0 || values[shape] == 1.0 || (duration && !(values[duration] > 0.0))) continue;
        snprintf(why, why_size, "input %s = %g must be 0 (half-sine) or 1 (rectangle)%s%s%s",
                 model_variables[shape].name, values[shape], duration ? " while " : "",
                 duration ? model_variables[duration].name : "", duration ? " > 0" : "");
        return 1;
    }
    return 0;
}

/* Derive model data and the initial state; outputs follow. The layer's parameter rules come before the model's. */
static Status prepare(Instance *instance) {
    InstanceState *state = &instance->state;
    char why[256] = "";
    if (instance_parameters_invalid(state, why, sizeof why) ||
        model_prepare(&state->data, state->values, why, sizeof why) != 0) {
        return fail(instance, "invalid parameters: %s", why);
    }
    model_start_state(&state->data, state->values, state->x);
    model_outputs(&state->data, state->values, state->time, state->x);
    instance->outputs_stale = 0;
    return STATUS_OK;
}

Status instance_enter_initialization(Instance *instance, double start_time) {
    if (instance_refuses(instance, "EnterInitializationMode", MODE_INSTANTIATED)) return STATUS_ERROR;
    instance->state.time = start_time;
    instance->state.values[VR_time] = start_time;
    instance->state.mode = MODE_INITIALIZATION;
    instance->outputs_stale = 1;
    return STATUS_OK;
}

Status instance_exit_initialization(Instance *instance) {
    if (instance_refuses(instance, "ExitInitializationMode", MODE_INITIALIZATION)) return STATUS_ERROR;
    Status status = prepare(instance);
    if (status != STATUS_OK) return status;
    instance->state.mode = MODE_STEP;
    return STATUS_OK;
}

Status instance_terminate(Instance *instance) {
    if (instance_refuses(instance, "Terminate", MODE_STEP | MODE_INITIALIZATION | MODE_ERROR)) return STATUS_ERROR;
    instance->state.mode = MODE_TERMINATED;
    return STATUS_OK;
}

Status instance_reset(Instance *instance) {
    if (instance_refuses(instance, "Reset", MODES_ANY)) return STATUS_ERROR;
    load_start_values(&instance->state);
    instance->outputs_stale = 1;
    return STATUS_OK;
}

/* Why a variable may not be set now, or NULL if it may. */
static const char *set_refusal(const Instance *instance, unsigned vr) {
    const VariableInfo *info = &model_variables[vr];
    Mode mode = instance->state.mode;
    switch (info->causality) {
    case CAUSALITY_INDEPENDENT: return "the independent variable cannot be set";
    case CAUSALITY_OUTPUT: return "outputs cannot be set";
    case CAUSALITY_PARAMETER:
        if (mode & (MODE_INSTANTIATED | MODE_INITIALIZATION)) return NULL;
        if (info->variability == VARIABILITY_TUNABLE && mode == MODE_STEP) return NULL;
        return "fixed parameters can only be set before initialisation ends";
    case CAUSALITY_INPUT:
        return (mode & (MODE_INSTANTIATED | MODE_INITIALIZATION | MODE_STEP)) ? NULL : "inputs cannot be set now";
    }
    return "unknown causality";
}

Status instance_set_float64(Instance *instance, const unsigned *vrs, size_t n, const double *values) {
    if (instance_refuses(instance, "SetFloat64", MODE_INSTANTIATED | MODE_INITIALIZATION | MODE_STEP))
        return STATUS_ERROR;
    if (n > 0 && (!vrs || !values)) return fail(instance, "SetFloat64: %s", "null value-reference or value array");
    for (size_t i = 0; i < n; i++) {
        if (vrs[i] >= N_VARIABLES) {
            instance_log(instance, STATUS_ERROR, "logStatusError", "SetFloat64: unknown value reference %u", vrs[i]);
            return STATUS_ERROR;
        }
        const char *refusal = set_refusal(instance, vrs[i]);
        if (refusal) {
            instance_log(instance, STATUS_ERROR, "logStatusError", "SetFloat64 %s: %s",
                         model_variables[vrs[i]].name, refusal);
            return STATUS_ERROR;
        }
        const VariableRange *range = &model_ranges[vrs[i]];
        if (range->declared && !(values[i] >= range->min && values[i] <= range->max)) {
            instance_log(instance, STATUS_ERROR, "logStatusError", "SetFloat64 %s = %g: outside its declared range "
                         "[%g, %g]", model_variables[vrs[i]].name, values[i], range->min, range->max);
            return STATUS_ERROR;
        }
    }
    for (size_t i = 0; i < n; i++) instance->state.values[vrs[i]] = values[i];
    if (instance->state.mode & (MODE_INSTANTIATED | MODE_INITIALIZATION)) instance->outputs_stale = 1;
    return STATUS_OK;
}

Status instance_get_float64(Instance *instance, const unsigned *vrs, size_t n, double *values) {
    if (instance_refuses(instance, "GetFloat64", MODES_ANY)) return STATUS_ERROR;
    if (n > 0 && (!vrs || !values)) return fail(instance, "GetFloat64: %s", "null value-reference or value array");
    for (size_t i = 0; i < n; i++) {
        if (vrs[i] >= N_VARIABLES) {
            instance_log(instance, STATUS_ERROR, "logStatusError", "GetFloat64: unknown value reference %u", vrs[i]);
            return STATUS_ERROR;
        }
    }
    if (instance->outputs_stale && instance->state.mode == MODE_INITIALIZATION) {
        Status status = prepare(instance);
        if (status != STATUS_OK) return status;
    }
    for (size_t i = 0; i < n; i++) values[i] = instance->state.values[vrs[i]];
    return STATUS_OK;
}

Status instance_get_state(Instance *instance, void **snapshot) {
    if (instance_refuses(instance, "GetFMUState", MODES_ANY & ~MODE_ERROR)) return STATUS_ERROR;
    if (!snapshot) return fail(instance, "GetFMUState: %s", "null state pointer");
    Snapshot *copy = *snapshot ? (Snapshot *)*snapshot : malloc(sizeof *copy);
    if (!copy) return fail(instance, "GetFMUState: %s", "out of memory");
    copy->magic = SNAPSHOT_MAGIC;
    copy->size = sizeof *copy;
    copy->state = instance->state;
    *snapshot = copy;
    return STATUS_OK;
}

static int snapshot_valid(const Snapshot *snapshot) {
    return snapshot && snapshot->magic == SNAPSHOT_MAGIC && snapshot->size == sizeof *snapshot;
}

Status instance_set_state(Instance *instance, const void *snapshot) {
    if (instance_refuses(instance, "SetFMUState", MODES_ANY & ~MODE_ERROR)) return STATUS_ERROR;
    if (!snapshot_valid(snapshot)) return fail(instance, "SetFMUState: %s", "not a state of this FMU");
    instance->state = ((const Snapshot *)snapshot)->state;
    instance->outputs_stale = 0;
    return STATUS_OK;
}

Status instance_free_state(Instance *instance, void **snapshot) {
    if (!instance) return STATUS_ERROR;
    if (snapshot) {
        free(*snapshot);
        *snapshot = NULL;
    }
    return STATUS_OK;
}

size_t instance_serialized_size(void) { return sizeof(Snapshot); }

Status instance_serialize(Instance *instance, const void *snapshot, unsigned char *bytes, size_t size) {
    if (!instance) return STATUS_ERROR;
    if (!snapshot_valid(snapshot)) return fail(instance, "SerializeFMUState: %s", "not a state of this FMU");
    if (!bytes || size < sizeof(Snapshot)) return fail(instance, "SerializeFMUState: %s", "buffer too small");
    memcpy(bytes, snapshot, sizeof(Snapshot));
    return STATUS_OK;
}

Status instance_deserialize(Instance *instance, const unsigned char *bytes, size_t size, void **snapshot) {
    if (!instance) return STATUS_ERROR;
    if (!bytes || size != sizeof(Snapshot) || !snapshot)
        return fail(instance, "DeserializeFMUState: %s", "wrong size for a state of this FMU");
    Snapshot *copy = malloc(sizeof *copy);
    if (!copy) return fail(instance, "DeserializeFMUState: %s", "out of memory");
    memcpy(copy, bytes, sizeof *copy);
    if (!snapshot_valid(copy)) {
        free(copy);
        return fail(instance, "DeserializeFMUState: %s", "not a state of this FMU");
    }
    *snapshot = copy;
    return STATUS_OK;
}
