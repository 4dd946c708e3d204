/* The harness._kernel.Bus type (bus_type.c). */
#ifndef HARNESS_KERNEL_BUS_TYPE_H
#define HARNESS_KERNEL_BUS_TYPE_H

#include <Python.h>

int add_bus_type(PyObject *module);

#endif
