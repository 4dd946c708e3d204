/* The co-simulation step: a communication step is cut into equal fixed RK4 substeps (at most `substep` long, at
 * most MAX_SUBSTEPS_PER_STEP of them), further split at the model's input discontinuities; a step the layer cannot
 * take (bad arguments, non-finite parameters or inputs, too many substeps) is refused before anything changes, and
 * a non-finite state ends the run with an error. */
#include "fmu_layer.h"

#include <math.h>

static void axpy(double *out, const double *x, double a, const double *dx) {
    for (int i = 0; i < N_STATES; i++) out[i] = x[i] + a * dx[i];
}

static void rk4(Instance *instance, double t0, double t1) {
    InstanceState *state = &instance->state;
    double h = t1 - t0;
    double (*k)[N_STATES] = instance->stage;
    model_derivatives(&state->data, state->values, t0, state->x, k[0]);
    axpy(instance->trial, state->x, 0.5 * h, k[0]);
    model_derivatives(&state->data, state->values, t0 + 0.5 * h, instance->trial, k[1]);
    axpy(instance->trial, state->x, 0.5 * h, k[1]);
    model_derivatives(&state->data, state->values, t0 + 0.5 * h, instance->trial, k[2]);
    axpy(instance->trial, state->x, h, k[2]);
    model_derivatives(&state->data, state->values, t1, instance->trial, k[3]);
    for (int i = 0; i < N_STATES; i++) {
        state->x[i] += h / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
    }
}

static int first_non_finite(const double *x) {
    for (int i = 0; i < N_STATES; i++) {
        if (!isfinite(x[i])) return i;
    }
    return -1;
}

/* One substep [t0, t1], cut at every breakpoint the model reports inside it. */
static void integrate_substep(Instance *instance, double t0, double t1) {
    const double min_span = 1e-12 * (1.0 + fabs(t1));
    double t = t0;
    while (t1 - t > min_span) {
        double end = model_begin_segment(&instance->state.data, instance->state.values, t, t1);
        if (!(end > t + min_span) || end > t1) end = t1;
        rk4(instance, t, end);
        t = end;
    }
}

#define REFUSE_STEP(instance, ...) \
    (instance_log((instance), STATUS_ERROR, "logStatusError", "DoStep: " __VA_ARGS__), 0L)

/* The number of substeps of the step, or 0 (logged) if the step cannot be taken: bad arguments, parameters or
 * inputs, or more than MAX_SUBSTEPS_PER_STEP substeps. A refused step changes nothing. */
static long plan_step(Instance *instance, double current_time, double step_size) {
    if (!(step_size > 0.0) || !isfinite(step_size))
        return REFUSE_STEP(instance, "step size %g must be positive and finite", step_size);
    double time = instance->state.time;
    if (!(fabs(current_time - time) <= 1e-9 * (1.0 + fabs(time))))
        return REFUSE_STEP(instance, "communication point %.17g differs from the FMU's time %.17g", current_time,
                           time);
    if (!isfinite(current_time + step_size))
        return REFUSE_STEP(instance, "a step of %g s from %.17g ends at a non-finite time", step_size, current_time);
    /* Checked at initialisation, and again here: a state set by SetFMUState is a byte copy. */
    char why[256];
    if (instance_parameters_invalid(&instance->state, why, sizeof why) ||
        instance_inputs_invalid(instance, why, sizeof why))
        return REFUSE_STEP(instance, "%s", why);
    /* In double and compared before converting: a tiny substep or a huge step cannot overflow the count. */
    double substep = instance->state.values[LAYER_VR_SUBSTEP];
    double count = ceil(step_size / substep * (1.0 - 1e-12));
    if (!(count <= MAX_SUBSTEPS_PER_STEP))
        return REFUSE_STEP(instance, "a step of %g s needs %.6g substeps of substep = %g s, more than the %d allowed",
                           step_size, count, substep, MAX_SUBSTEPS_PER_STEP);
    return count < 1.0 ? 1 : (long)count;
}

Status instance_do_step(Instance *instance, double current_time, double step_size) {
    if (instance_refuses(instance, "DoStep", MODE_STEP)) return STATUS_ERROR;
    long n_substeps = plan_step(instance, current_time, step_size);
    if (n_substeps == 0) return STATUS_ERROR;
    InstanceState *state = &instance->state;

    model_begin_step(&state->data, state->values, current_time, state->x);
    for (long i = 0; i < n_substeps; i++) {
        /* Substep ends from the step start, so no rounding accumulates across substeps. */
        double t0 = current_time + step_size * (double)i / (double)n_substeps;
        double t1 = (i + 1 == n_substeps) ? current_time + step_size
                                          : current_time + step_size * (double)(i + 1) / (double)n_substeps;
        integrate_substep(instance, t0, t1);
        int bad = first_non_finite(state->x);
        if (bad >= 0) {
            state->mode = MODE_ERROR;
            instance_log(instance, STATUS_ERROR, "logStatusError", "state %d became non-finite at t = %.9g", bad, t1);
            return STATUS_ERROR;
        }
    }
    state->time = current_time + step_size;
    state->values[VR_time] = state->time;
    model_outputs(&state->data, state->values, state->time, state->x);
    return STATUS_OK;
}
