/* The contract between a plant model (physics only) and the shared FMI layer.
 * A model folder provides model_config.h (MODEL_VARIABLES table, N_STATES, ModelData) and model.c (the functions below). */
#ifndef MODEL_API_H
#define MODEL_API_H

#include <stddef.h>
#include "model_config.h"

typedef enum { CAUSALITY_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT, CAUSALITY_INDEPENDENT } Causality;
typedef enum { VARIABILITY_FIXED, VARIABILITY_TUNABLE, VARIABILITY_CONTINUOUS } Variability;

typedef struct {
    const char *name;
    Causality causality;
    Variability variability;
    const char *unit;          /* "1" = dimensionless */
    double start;
    const char *description;
} VariableInfo;

/* Every value reference in one enum: VR_<name>, in table order; 0 is the independent variable time. */
#define MODEL_VR_ENTRY(name, causality, variability, unit, start, description) VR_##name,
typedef enum { VR_time = 0, MODEL_VARIABLES(MODEL_VR_ENTRY) N_VARIABLES } ValueReference;
#undef MODEL_VR_ENTRY

extern const VariableInfo model_variables[N_VARIABLES];

/* A variable's declared range (the model's MODEL_RANGES rows; FMI min/max, inclusive); `declared` is 0 for the rest. */
typedef struct {
    int declared;
    double min, max;
} VariableRange;

extern const VariableRange model_ranges[N_VARIABLES];

/* Every model has a `substep` parameter: the layer's RK4 step loop reads it. */
enum { LAYER_VR_SUBSTEP = VR_substep };

/* Physics written by the model author. `v` holds every variable by value reference; `x` is the state vector.
 * ModelData must hold no pointers (FMU states are copied byte for byte). */

/* Derive ModelData from the parameters; return 0, or non-zero with a one-line reason in `why`. */
int model_prepare(ModelData *data, const double *v, char *why, size_t why_size);

/* Initial state from parameters and inputs (end of initialisation). */
void model_start_state(const ModelData *data, const double *v, double *x);

/* At the start of each communication step [t, t + h]: reset per-step accumulators in x, note the step start. */
void model_begin_step(ModelData *data, const double *v, double t, double *x);

/* Start a smooth segment at t0: return its end, the first time in (t0, t1] where the inputs are discontinuous
 * (a pulse edge), else t1, and note the segment in data. The step loop integrates segment by segment, so the
 * derivatives see one side of each discontinuity and rectangular pulses are integrated exactly. */
double model_begin_segment(ModelData *data, const double *v, double t0, double t1);

/* dx/dt at time t. */
void model_derivatives(const ModelData *data, const double *v, double t, const double *x, double *dx);

/* Write the outputs into v from the state at time t (after initialisation and after each step). */
void model_outputs(const ModelData *data, double *v, double t, const double *x);

#endif
