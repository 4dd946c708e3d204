/* One plant step through the FMU's own function pointers: write the inputs, doStep, read the outputs, in one C
 * call (FMI 3.0 or 2.0 co-simulation). The first piece of the rig's step kernel (issue 11); plain C. */
#ifndef HARNESS_PLANT_STEP_H
#define HARNESS_PLANT_STEP_H

#include <stddef.h>
#include <stdint.h>

typedef enum { PLANT_STAGE_SET, PLANT_STAGE_DO_STEP, PLANT_STAGE_GET } PlantStage;

typedef struct {
    int fmi_version;             /* 3 or 2 */
    void *set_values;            /* fmi3SetFloat64 or fmi2SetReal */
    void *do_step;               /* fmi3DoStep or fmi2DoStep */
    void *get_values;            /* fmi3GetFloat64 or fmi2GetReal */
    const uint32_t *input_vrs;
    const double *inputs;
    size_t n_inputs;
    const uint32_t *output_vrs;
    double *outputs;
    size_t n_outputs;
} PlantStep;

/* The FMI status of the step (0 OK, 1 warning, 2 discard, 3 error, 4 fatal) and, when it is above warning, the
 * stage that returned it in *stage. */
int plant_step(const PlantStep *step, void *instance, double t, double h, PlantStage *stage);

#endif
