/* Reading MessageCodec.compiled_rows into codec.c's SignalSpec: shared by the Codec type and the step kernel. */
#ifndef BUSCONTRACT_CODEC_SPEC_H
#define BUSCONTRACT_CODEC_SPEC_H

#include <Python.h>

#include "codec.h"

/* One row (big_space, is_signed, shift, length, is_float, clamp, conversion, scale, offset, low, high) into
 * *spec; -1 with an exception set for a malformed row. */
int codec_read_spec(PyObject *row, SignalSpec *spec);

#endif
