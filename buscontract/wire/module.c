/* buscontract._wire: the compiled frame lengths of wire.c (the lockstep bus's exact frame timing) and the Codec
 * type of codec_type.c, for Python. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "codec_type.h"
#include "wire.h"

/* An "O&" converter: a non-negative int (OverflowError when negative, TypeError when not an int). */
static int read_id(PyObject *object, void *out) {
    unsigned long value = PyLong_AsUnsignedLong(object);
    if (value == (unsigned long)-1 && PyErr_Occurred()) return 0;
    *(unsigned long *)out = value;
    return 1;
}

static PyObject *wire_failed(WireError error, unsigned long can_id) {
    char text[160];
    snprintf(text, sizeof text, "id 0x%lX: %s", can_id, error); /* the id first, as frame_bits says it */
    PyErr_SetString(PyExc_ValueError, text);
    return NULL;
}

static PyObject *classic_frame_bits(PyObject *self, PyObject *args) {
    (void)self;
    unsigned long can_id;
    Py_buffer data;
    int extended;
    if (!PyArg_ParseTuple(args, "O&y*p", read_id, &can_id, &data, &extended)) return NULL;
    long bits = 0;
    WireError error = can_id > UINT32_MAX ? "id does not fit 32 bits"
                      : wire_classic_frame_bits((uint32_t)can_id, data.buf, (size_t)data.len, extended, &bits);
    PyBuffer_Release(&data);
    return error ? wire_failed(error, can_id) : PyLong_FromLong(bits);
}

static PyObject *fd_frame_bits(PyObject *self, PyObject *args) {
    (void)self;
    unsigned long can_id;
    Py_buffer data;
    int extended, brs;
    if (!PyArg_ParseTuple(args, "O&y*pp", read_id, &can_id, &data, &extended, &brs)) return NULL;
    long nominal = 0, data_phase = 0;
    WireError error = can_id > UINT32_MAX ? "id does not fit 32 bits"
                      : wire_fd_frame_bits((uint32_t)can_id, data.buf, (size_t)data.len, extended, brs, &nominal,
                                           &data_phase);
    PyBuffer_Release(&data);
    return error ? wire_failed(error, can_id) : Py_BuildValue("(ll)", nominal, data_phase);
}

static PyMethodDef methods[] = {
    {"classic_frame_bits", classic_frame_bits, METH_VARARGS,
     "classic_frame_bits(can_id, data, extended) -> bits on the wire, stuff bits and intermission included"},
    {"fd_frame_bits", fd_frame_bits, METH_VARARGS,
     "fd_frame_bits(can_id, data, extended, brs) -> (bits at the nominal rate, bits in the data phase)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "buscontract._wire",
                                    "Exact CAN frame lengths (wire.c) and message codecs with E2E (codec.c), compiled.", -1, methods,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__wire(void) {
    wire_init();
    PyObject *created = PyModule_Create(&module);
    if (created && add_codec_type(created) < 0) Py_CLEAR(created);
    return created;
}
