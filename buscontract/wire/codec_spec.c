/* A signal's layout row from Python (MessageCodec.compiled_rows) as codec.c's SignalSpec. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "codec_spec.h"

int codec_read_spec(PyObject *row, SignalSpec *spec) {
    int conversion;
    if (!PyArg_ParseTuple(row, "ppiippidddd", &spec->big_space, &spec->is_signed, &spec->shift, &spec->length,
                          &spec->is_float, &spec->clamp, &conversion, &spec->scale, &spec->offset, &spec->low,
                          &spec->high))
        return -1;
    if (spec->length < 1 || spec->length > 64 || spec->shift < 0 || conversion < 0 || conversion > 2) {
        PyErr_SetString(PyExc_ValueError, "a signal spec needs 1 <= length <= 64, shift >= 0, conversion 0..2");
        return -1;
    }
    spec->conversion = (Conversion)conversion;
    return 0;
}
