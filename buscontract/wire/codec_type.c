/* buscontract._wire.Codec: one DBC message's compiled encode/decode (codec.c) with its E2E counter and checksum,
 * for Python. Whatever codec.c defers (errors, values it cannot take exactly) goes to the message's reference
 * functions, the generated Python of buscontract/codec.py, so results and errors are the reference's own. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "codec.h"
#include "codec_spec.h"
#include "codec_type.h"

#define MAX_PAYLOAD 64
#define MAX_SIGNALS 512 /* 64 bytes hold at most 512 one-bit signals */

typedef struct {
    PyObject_HEAD
    Py_ssize_t length, count;
    SignalSpec *signals;
    PyObject *reference[4];  /* encode, encode_raw, decode, decode_raw */
    int counter_index, crc_index, crc_byte;
    uint8_t data_id_register;
} Codec;

enum { REF_ENCODE, REF_ENCODE_RAW, REF_DECODE, REF_DECODE_RAW };

static void codec_dealloc(Codec *self) {
    PyMem_Free(self->signals);
    for (int i = 0; i < 4; i++) Py_XDECREF(self->reference[i]);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* Codec(length, signals, reference, counter_index, crc_index, crc_byte, data_id_register) */
static int codec_init(Codec *self, PyObject *args, PyObject *kwargs) {
    (void)kwargs;
    PyObject *rows, *reference;
    int data_id_register;
    if (!PyArg_ParseTuple(args, "nO!O!iiii", &self->length, &PyTuple_Type, &rows, &PyTuple_Type, &reference,
                          &self->counter_index, &self->crc_index, &self->crc_byte, &data_id_register))
        return -1;
    self->count = PyTuple_GET_SIZE(rows);
    if (self->length < 0 || self->length > MAX_PAYLOAD || self->count > MAX_SIGNALS || PyTuple_GET_SIZE(reference) != 4
        || self->crc_byte >= self->length || data_id_register < 0 || data_id_register > 255) {
        PyErr_SetString(PyExc_ValueError, "Codec: a payload of 0..64 bytes, 4 reference functions, a crc byte inside");
        return -1;
    }
    self->data_id_register = (uint8_t)data_id_register;
    self->signals = PyMem_Calloc((size_t)self->count + 1, sizeof(SignalSpec));
    if (!self->signals) return PyErr_NoMemory(), -1;
    for (Py_ssize_t i = 0; i < self->count; i++) {
        if (codec_read_spec(PyTuple_GET_ITEM(rows, i), &self->signals[i]) < 0) return -1;
    }
    for (int i = 0; i < 4; i++) {
        self->reference[i] = PyTuple_GET_ITEM(reference, i);
        Py_INCREF(self->reference[i]);
    }
    return 0;
}

/* A Python number as the double the reference would compute with: floats as they are, ints exact to 2^53;
 * `integer_only` (a raw value of an integer signal) refuses floats. 0 means: leave it to the reference. */
static int exact_double(PyObject *item, int integer_only, double *out) {
    if (PyFloat_Check(item) && !integer_only) {
        *out = PyFloat_AS_DOUBLE(item);
        return 1;
    }
    if (!PyLong_Check(item)) return 0;
    int overflow;
    long long value = PyLong_AsLongLongAndOverflow(item, &overflow);
    if (overflow || (value == -1 && PyErr_Occurred()) || llabs(value) > (long long)EXACT_INTEGERS) {
        PyErr_Clear();
        return 0;
    }
    *out = (double)value;
    return 1;
}

/* The values (a sequence of `count` numbers) as doubles; 0 to defer. */
static int read_values(Codec *self, PyObject *values, int raw, double *out) {
    PyObject *fast = PySequence_Fast(values, "");
    if (!fast) {
        PyErr_Clear();
        return 0;
    }
    int ok = PySequence_Fast_GET_SIZE(fast) == self->count;
    for (Py_ssize_t i = 0; ok && i < self->count; i++) {
        ok = exact_double(PySequence_Fast_GET_ITEM(fast, i), raw && !self->signals[i].is_float, &out[i]);
    }
    Py_DECREF(fast);
    return ok;
}

static PyObject *defer(Codec *self, int which, PyObject *argument) {
    return PyObject_CallOneArg(self->reference[which], argument);
}

static PyObject *encode_with(Codec *self, PyObject *values, int raw) {
    double numbers[MAX_SIGNALS];
    uint8_t payload[MAX_PAYLOAD];
    if (!read_values(self, values, raw, numbers)) return defer(self, raw ? REF_ENCODE_RAW : REF_ENCODE, values);
    CodecOutcome outcome = raw ? codec_encode_raw(self->signals, (size_t)self->count, (size_t)self->length, numbers,
                                                  payload)
                               : codec_encode(self->signals, (size_t)self->count, (size_t)self->length, numbers,
                                              payload);
    if (outcome != CODEC_OK) return defer(self, raw ? REF_ENCODE_RAW : REF_ENCODE, values);
    return PyBytes_FromStringAndSize((const char *)payload, self->length);
}

static PyObject *codec_encode_method(Codec *self, PyObject *values) { return encode_with(self, values, 0); }

static PyObject *codec_encode_raw_method(Codec *self, PyObject *values) { return encode_with(self, values, 1); }

/* The decoded value of one signal as the reference's Python type: int for integer signals without a float
 * scale, float otherwise; NULL with no exception set to defer. */
static PyObject *decoded_value(const SignalSpec *s, const uint8_t *payload, size_t length, int physical) {
    DecodedValue value;
    if (codec_decode_value(s, payload, length, physical, &value) != CODEC_OK) return NULL;
    switch (value.kind) {
    case DECODED_SIGNED: return PyLong_FromLongLong(value.signed_value);
    case DECODED_UNSIGNED: return PyLong_FromUnsignedLongLong(value.unsigned_value);
    case DECODED_DOUBLE: break;
    }
    return PyFloat_FromDouble(value.double_value);
}

static PyObject *decode_with(Codec *self, PyObject *data, int physical) {
    Py_buffer view;
    if (PyObject_GetBuffer(data, &view, PyBUF_SIMPLE) < 0) {
        PyErr_Clear();
        return defer(self, physical ? REF_DECODE : REF_DECODE_RAW, data);
    }
    PyObject *values = NULL;
    if (view.len == self->length) {
        values = PyTuple_New(self->count);
        for (Py_ssize_t i = 0; values && i < self->count; i++) {
            PyObject *value = decoded_value(&self->signals[i], view.buf, (size_t)view.len, physical);
            if (!value) {
                Py_CLEAR(values);
                break;
            }
            PyTuple_SET_ITEM(values, i, value);
        }
    }
    PyBuffer_Release(&view);
    if (values || PyErr_Occurred()) return values;
    return defer(self, physical ? REF_DECODE : REF_DECODE_RAW, data);
}

static PyObject *codec_decode_method(Codec *self, PyObject *data) { return decode_with(self, data, 1); }

static PyObject *codec_decode_raw_method(Codec *self, PyObject *data) { return decode_with(self, data, 0); }

/* The data values with the counter and a checksum placeholder put where the codec expects them. */
static PyObject *with_managed(Codec *self, PyObject *values, long counter) {
    PyObject *full = PySequence_List(values);
    if (!full) return NULL;
    int first = self->counter_index, second = self->crc_index;
    if (first > second) {
        int swap = first;
        first = second;
        second = swap;
    }
    for (int pass = 0; pass < 2; pass++) {
        int index = pass == 0 ? first : second;
        if (index < 0) continue;
        PyObject *value = PyLong_FromLong(index == self->counter_index ? counter : 0);
        if (!value || PyList_Insert(full, index, value) < 0) {
            Py_XDECREF(value);
            Py_DECREF(full);
            return NULL;
        }
        Py_DECREF(value);
    }
    return full;
}

/* protected_encode(values, counter, raw) -> the frame's payload with counter and checksum. */
static PyObject *codec_protected_encode(Codec *self, PyObject *args) {
    PyObject *values;
    long counter;
    int raw;
    if (!PyArg_ParseTuple(args, "Olp", &values, &counter, &raw)) return NULL;
    PyObject *full = with_managed(self, values, counter);
    if (!full) return NULL;
    PyObject *encoded = encode_with(self, full, raw);
    Py_DECREF(full);
    if (!encoded || self->crc_byte < 0) return encoded;
    if (PyBytes_GET_SIZE(encoded) != self->length) return encoded; /* the reference's business, not the checksum's */
    uint8_t *payload = (uint8_t *)PyBytes_AS_STRING(encoded);
    payload[self->crc_byte] = e2e_checksum(self->data_id_register, payload, (size_t)self->length,
                                           (size_t)self->crc_byte);
    return encoded;
}

/* check(data) -> (status, counter): status 0 ok, 1 corrupted, 2 wrong length; counter -1 without one. */
static PyObject *codec_check(Codec *self, PyObject *data) {
    Py_buffer view;
    if (PyObject_GetBuffer(data, &view, PyBUF_SIMPLE) < 0) return NULL;
    long counter;
    E2EStatus status = e2e_check(self->signals, self->counter_index, self->crc_byte, self->data_id_register,
                                 (size_t)self->length, view.buf, (size_t)view.len, &counter);
    PyBuffer_Release(&view);
    return Py_BuildValue("(ll)", (long)status, counter);   /* E2EStatus: 0 ok, 1 corrupted, 2 wrong length */
}

static PyMethodDef codec_methods[] = {
    {"encode", (PyCFunction)codec_encode_method, METH_O, "encode(values) -> payload (physical values)"},
    {"encode_raw", (PyCFunction)codec_encode_raw_method, METH_O, "encode_raw(raws) -> payload (raw values)"},
    {"decode", (PyCFunction)codec_decode_method, METH_O, "decode(data) -> physical values"},
    {"decode_raw", (PyCFunction)codec_decode_raw_method, METH_O, "decode_raw(data) -> raw values"},
    {"protected_encode", (PyCFunction)codec_protected_encode, METH_VARARGS,
     "protected_encode(data_values, counter, raw) -> payload with the E2E counter and checksum"},
    {"check", (PyCFunction)codec_check, METH_O, "check(data) -> (0 ok | 1 corrupted | 2 wrong length, counter)"},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject CodecType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "buscontract._wire.Codec",
    .tp_doc = "One DBC message's compiled codec and E2E protection (codec.c); defers to its reference functions.",
    .tp_basicsize = sizeof(Codec),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)codec_init,
    .tp_dealloc = (destructor)codec_dealloc,
    .tp_methods = codec_methods,
};

int add_codec_type(PyObject *module) { return PyModule_AddType(module, &CodecType); }
