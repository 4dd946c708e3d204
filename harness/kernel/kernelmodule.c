/* harness._kernel: the compiled pieces of the rig's step (issue 11) for Python. So far: PlantStep, one plant step
 * (inputs written, doStep, outputs read) through the FMU's function pointers in one call, and Bus, the fault-free
 * lockstep bus (bus_type.c), and PlantSide, the plant side of a step: sensor chain, sensor frames, SYNC and the
 * trace row (plant_side_type.c). */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "bus_type.h"
#include "plant_side_type.h"
#include "plant_step.h"

typedef struct {
    PyObject_HEAD
    PlantStep step;
    PyObject *keep;   /* the Python objects owning the buffers and the library, kept alive with the step */
} PlantStepObject;

static void plant_step_dealloc(PlantStepObject *self) {
    Py_XDECREF(self->keep);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* PlantStep(fmi_version, set, do_step, get, input_vrs, inputs, n_inputs, output_vrs, outputs, n_outputs, keep):
 * addresses as ints (ctypes.addressof / ctypes.cast(..., c_void_p).value); `keep` holds their owners. */
static int plant_step_init(PlantStepObject *self, PyObject *args, PyObject *kwargs) {
    (void)kwargs;
    unsigned long long set, step_fn, get, in_vrs, inputs, out_vrs, outputs;
    Py_ssize_t n_in, n_out;
    PyObject *keep;
    if (!PyArg_ParseTuple(args, "iKKKKKnKKnO", &self->step.fmi_version, &set, &step_fn, &get, &in_vrs, &inputs,
                          &n_in, &out_vrs, &outputs, &n_out, &keep))
        return -1;
    if ((self->step.fmi_version != 2 && self->step.fmi_version != 3) || !set || !step_fn || !get || n_in < 0
        || n_out < 0 || (n_in && (!in_vrs || !inputs)) || (n_out && (!out_vrs || !outputs))) {
        PyErr_SetString(PyExc_ValueError, "PlantStep: FMI version 2 or 3, the three functions and every buffer");
        return -1;
    }
    self->step.set_values = (void *)(uintptr_t)set;
    self->step.do_step = (void *)(uintptr_t)step_fn;
    self->step.get_values = (void *)(uintptr_t)get;
    self->step.input_vrs = (const uint32_t *)(uintptr_t)in_vrs;
    self->step.inputs = (const double *)(uintptr_t)inputs;
    self->step.n_inputs = (size_t)n_in;
    self->step.output_vrs = (const uint32_t *)(uintptr_t)out_vrs;
    self->step.outputs = (double *)(uintptr_t)outputs;
    self->step.n_outputs = (size_t)n_out;
    Py_XSETREF(self->keep, Py_NewRef(keep));
    return 0;
}

/* step(instance, t, h) -> (status, stage): stage 0 set, 1 doStep, 2 get (meaningful when status > 1). */
static PyObject *plant_step_call(PlantStepObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 3) {
        PyErr_SetString(PyExc_TypeError, "step(instance, t, h)");
        return NULL;
    }
    unsigned long long instance = PyLong_AsUnsignedLongLong(args[0]);
    double t = PyFloat_AsDouble(args[1]), h = PyFloat_AsDouble(args[2]);
    if (PyErr_Occurred()) return NULL;
    PlantStage stage = PLANT_STAGE_SET;
    int status = plant_step(&self->step, (void *)(uintptr_t)instance, t, h, &stage);
    return Py_BuildValue("(ii)", status, (int)stage);
}

static PyMethodDef plant_step_methods[] = {
    {"step", (PyCFunction)(void (*)(void))plant_step_call, METH_FASTCALL,
     "step(instance, t, h) -> (FMI status, failing stage 0 set | 1 doStep | 2 get)"},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject PlantStepType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "harness._kernel.PlantStep",
    .tp_doc = "One plant step (set inputs, doStep, get outputs) through the FMU's function pointers.",
    .tp_basicsize = sizeof(PlantStepObject),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)plant_step_init,
    .tp_dealloc = (destructor)plant_step_dealloc,
    .tp_methods = plant_step_methods,
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "harness._kernel",
                                    "The compiled pieces of the rig's step (issue 11).", -1, NULL,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__kernel(void) {
    PyObject *created = PyModule_Create(&module);
    if (!created) return NULL;
    if (PyModule_AddType(created, &PlantStepType) < 0 || add_bus_type(created) < 0
        || add_plant_side_type(created) < 0) {
        Py_DECREF(created);
        return NULL;
    }
    return created;
}
