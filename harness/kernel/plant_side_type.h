/* The harness._kernel.PlantSide type and the compiled sensor kinds' names (plant_side_type.c). */
#ifndef HARNESS_KERNEL_PLANT_SIDE_TYPE_H
#define HARNESS_KERNEL_PLANT_SIDE_TYPE_H

#include <Python.h>

int add_plant_side_type(PyObject *module);

#endif
