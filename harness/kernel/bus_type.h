/* The harness._kernel.Bus type (bus_type.c). */
#ifndef HARNESS_KERNEL_BUS_TYPE_H
#define HARNESS_KERNEL_BUS_TYPE_H

#include <Python.h>

#include "bus.h"

int add_bus_type(PyObject *module);

/* The C bus inside a harness._kernel.Bus (a TypeError set and NULL for anything else); the object owns it. */
Bus *bus_of(PyObject *object);

/* Queue a frame on a harness._kernel.Bus as its submit() does (through the sender faults where they target it):
 * 1 queued, 0 refused, -1 with an exception set. */
int bus_offer(PyObject *bus, size_t node, const BusFrame *frame);

#endif
