/* The buscontract._wire.Codec type (codec_type.c). */
#ifndef BUSCONTRACT_CODEC_TYPE_H
#define BUSCONTRACT_CODEC_TYPE_H

#include <Python.h>

int add_codec_type(PyObject *module);

#endif
