/* The three FMI calls of a plant step, by function pointer, with the argument conventions of each version. */
#include "plant_step.h"

#include <stdbool.h>

typedef int (*Fmi3Set)(void *, const uint32_t *, size_t, const double *, size_t);
typedef int (*Fmi3Get)(void *, const uint32_t *, size_t, double *, size_t);
typedef int (*Fmi3DoStep)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*Fmi2Set)(void *, const unsigned int *, size_t, const double *);
typedef int (*Fmi2Get)(void *, const unsigned int *, size_t, double *);
typedef int (*Fmi2DoStep)(void *, double, double, int);

static int set_inputs(const PlantStep *step, void *instance) {
    if (step->fmi_version == 3)
        return ((Fmi3Set)step->set_values)(instance, step->input_vrs, step->n_inputs, step->inputs, step->n_inputs);
    return ((Fmi2Set)step->set_values)(instance, (const unsigned int *)step->input_vrs, step->n_inputs, step->inputs);
}

static int get_outputs(const PlantStep *step, void *instance) {
    if (step->fmi_version == 3)
        return ((Fmi3Get)step->get_values)(instance, step->output_vrs, step->n_outputs, step->outputs,
                                           step->n_outputs);
    return ((Fmi2Get)step->get_values)(instance, (const unsigned int *)step->output_vrs, step->n_outputs,
                                       step->outputs);
}

static int do_step(const PlantStep *step, void *instance, double t, double h) {
    if (step->fmi_version == 3) {
        bool event_handling_needed = false, terminate = false, early_return = false;
        double last_successful_time = t;
        return ((Fmi3DoStep)step->do_step)(instance, t, h, true, &event_handling_needed, &terminate, &early_return,
                                           &last_successful_time);
    }
    return ((Fmi2DoStep)step->do_step)(instance, t, h, 1);
}

int plant_step(const PlantStep *step, void *instance, double t, double h, PlantStage *stage) {
    int worst = 0;
    if (step->n_inputs) {
        worst = set_inputs(step, instance);
        if (worst > 1) return *stage = PLANT_STAGE_SET, worst;
    }
    int status = do_step(step, instance, t, h);
    if (status > 1) return *stage = PLANT_STAGE_DO_STEP, status;
    worst = status > worst ? status : worst;
    status = get_outputs(step, instance);
    if (status > 1) return *stage = PLANT_STAGE_GET, status;
    return status > worst ? status : worst;
}
