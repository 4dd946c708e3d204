/* The variables table of the model and its declared ranges, expanded from its MODEL_VARIABLES and MODEL_RANGES
 * X-macros (shared by the FMI layer and the model-description generator). */
#include "model_api.h"

#define PARAMETER CAUSALITY_PARAMETER
#define INPUT CAUSALITY_INPUT
#define OUTPUT CAUSALITY_OUTPUT
#define FIXED VARIABILITY_FIXED
#define TUNABLE VARIABILITY_TUNABLE
#define CONTINUOUS VARIABILITY_CONTINUOUS
#define MODEL_TABLE_ENTRY(name, causality, variability, unit, start, description) \
    { #name, causality, variability, unit, start, description },

const VariableInfo model_variables[N_VARIABLES] = {
    { "time", CAUSALITY_INDEPENDENT, VARIABILITY_CONTINUOUS, "s", 0.0, "simulation time" },
    MODEL_VARIABLES(MODEL_TABLE_ENTRY)
};

/* Designated by value reference: a name the table lacks does not compile, one named twice is -Woverride-init. */
#define MODEL_RANGE_ENTRY(name, min, max) [VR_##name] = {1, min, max},

const VariableRange model_ranges[N_VARIABLES] = {
    MODEL_RANGES(MODEL_RANGE_ENTRY)
};
