/* harness._kernel.PlantSide: the rig's plant side of one step in one call (harness/plant_side.py builds it from
 * the run's actuator receiver, sensor chain, publisher, SYNC and traces): the command frames delivered so far
 * checked and applied to the plant's inputs (and the command-timeout watch), the sensor chain on the plant's
 * outputs, the sensor frames due, SYNC, all queued on the compiled bus; and the step's trace row. Whatever the C
 * defers, and every rare event (a rejected frame, a counter gap, the safe state), goes to the Python reference's
 * own code. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdarg.h>
#include <string.h>

#include "bus_type.h"
#include "codec_spec.h"
#include "plant_side_type.h"
#include "publisher.h"
#include "receiver.h"
#include "sensor_chain.h"

#define COUNTER_MODULO 16
#define SYNC_SIGNALS 2      /* SyncCounter, SyncTime (buscontract.sync checks the message) */

typedef struct {
    PyObject_HEAD
    PyObject *bus_object;            /* the harness._kernel.Bus frames are queued on */
    Bus *bus;
    size_t plant_node, sync_node;
    const double *outputs;           /* the plant binding's output buffer */
    size_t n_outputs;
    SensorChannel *channels;
    size_t n_channels;
    double *measured;
    PublishedMessage *messages;
    size_t n_messages;
    PublishedMessage sync;           /* its sources unused: SYNC carries counter and time */
    PyObject *defer_message;         /* (index, physical values, counter) -> payload: the Python reference */
    PyObject *defer_sync;            /* (counter, time_ns) -> payload */
    PyObject *before_sync;           /* (t_ns): the rig's other senders (the operator), between sensors and SYNC */
    Py_buffer trace_time, trace_truth, trace_measured, trace_diag;
    int has_traces;
    Py_ssize_t rows, n_diag;
    PyObject *on_refused;            /* (node, id): raises as the node's endpoint does when its queue is full */
    int configured;                  /* __init__ ran to its end: step() and record_row() may run */
    AcceptedMessage *accepted;       /* the command messages the receiver takes */
    size_t n_accepted;
    double *inputs;                  /* the plant binding's input buffer */
    size_t n_inputs;
    int64_t timeout_ns, last_valid_ns;
    int has_last_valid, in_safe_state;
    PyObject *receiver;              /* its reference (ActuatorReceiver): note_rejected, note_lost, deferred_apply,
                                      * enter_safe_state */
    PyObject *keep;                  /* the owners of the output buffer */
} PlantSideObject;

static void free_channels(PlantSideObject *self) {
    for (size_t i = 0; self->channels && i < self->n_channels; i++) {
        for (size_t k = 0; k < self->channels[i].n_elements; k++) {
            PyMem_Free(self->channels[i].elements[k].history);
            PyMem_Free(self->channels[i].elements[k].overrides);
        }
        PyMem_Free(self->channels[i].elements);
    }
    PyMem_Free(self->channels);
}

static void free_message(PublishedMessage *message) {
    PyMem_Free(message->sources);
    PyMem_Free(message->signals);
}

static void free_accepted(PlantSideObject *self) {
    for (size_t i = 0; self->accepted && i < self->n_accepted; i++) {
        PyMem_Free(self->accepted[i].signals);
        PyMem_Free(self->accepted[i].targets);
        PyMem_Free(self->accepted[i].positions);
    }
    PyMem_Free(self->accepted);
}

static int plant_side_traverse(PlantSideObject *self, visitproc visit, void *arg) {
    Py_VISIT(self->bus_object);
    Py_VISIT(self->defer_message);
    Py_VISIT(self->defer_sync);
    Py_VISIT(self->before_sync);
    Py_VISIT(self->on_refused);
    Py_VISIT(self->receiver);
    Py_VISIT(self->keep);
    return 0;
}

static int plant_side_clear(PlantSideObject *self) {
    Py_CLEAR(self->bus_object);     /* first: a cleared PlantSide is no longer configured, step() refuses */
    Py_CLEAR(self->defer_message);
    Py_CLEAR(self->defer_sync);
    Py_CLEAR(self->before_sync);
    Py_CLEAR(self->on_refused);
    Py_CLEAR(self->receiver);
    Py_CLEAR(self->keep);
    return 0;
}

static void plant_side_dealloc(PlantSideObject *self) {
    PyObject_GC_UnTrack(self);
    plant_side_clear(self);
    free_channels(self);
    free_accepted(self);
    for (size_t i = 0; self->messages && i < self->n_messages; i++) free_message(&self->messages[i]);
    PyMem_Free(self->messages);
    free_message(&self->sync);
    PyMem_Free(self->measured);
    if (self->has_traces) {
        PyBuffer_Release(&self->trace_time);
        PyBuffer_Release(&self->trace_truth);
        PyBuffer_Release(&self->trace_measured);
        PyBuffer_Release(&self->trace_diag);
    }
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* --- configuration ---------------------------------------------------------------------------------------- */

static int64_t end_of(long long end_ns) { return end_ns < 0 ? SENSOR_NO_END : (int64_t)end_ns; }

/* random.Random.getstate(): (version, 624 words + index, gauss_next) */
static int read_stream(PyObject *state, RandomStream *stream) {
    PyObject *words, *gauss_next;
    int version;
    if (!PyArg_ParseTuple(state, "iO!O", &version, &PyTuple_Type, &words, &gauss_next)) return -1;
    if (PyTuple_GET_SIZE(words) != MT_WORDS + 1) {
        PyErr_SetString(PyExc_ValueError, "a random stream's state has 624 words and an index");
        return -1;
    }
    for (int i = 0; i < MT_WORDS; i++) stream->state[i] = (uint32_t)PyLong_AsUnsignedLong(PyTuple_GET_ITEM(words, i));
    long index = PyLong_AsLong(PyTuple_GET_ITEM(words, MT_WORDS));
    if (index < 0 || index > MT_WORDS) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "a random stream's index is 0..624");
        return -1;
    }
    stream->index = (int)index;
    stream->has_gauss_next = gauss_next != Py_None;
    stream->gauss_next = stream->has_gauss_next ? PyFloat_AsDouble(gauss_next) : 0.0;
    return PyErr_Occurred() ? -1 : 0;
}

static int read_overrides(PyObject *rows, SensorElement *element) {
    element->n_overrides = (size_t)PyTuple_GET_SIZE(rows);
    element->overrides = PyMem_Calloc(element->n_overrides + 1, sizeof(ResolutionOverride));
    if (!element->overrides) return PyErr_NoMemory(), -1;
    for (size_t i = 0; i < element->n_overrides; i++) {
        long long start, end;
        if (!PyArg_ParseTuple(PyTuple_GET_ITEM(rows, i), "LLd", &start, &end, &element->overrides[i].step)) return -1;
        element->overrides[i].start_ns = start;
        element->overrides[i].end_ns = end_of(end);
    }
    return 0;
}

static int prepare_history(SensorElement *element) {
    double samples = element->parameters[0];
    if (!(samples >= 1 && samples <= 1e6)) {
        PyErr_SetString(PyExc_ValueError, "delay: samples must be 1..1e6");
        return -1;
    }
    element->history_length = (size_t)samples + 1;
    element->history = PyMem_Calloc(element->history_length, sizeof(double));
    return element->history ? 0 : (PyErr_NoMemory(), -1);
}

/* (kind, parameters, start_ns, end_ns or -1, random state, resolution overrides) */
static int read_element(PyObject *row, SensorElement *element) {
    const char *kind;
    PyObject *parameters, *state, *overrides;
    long long start, end;
    if (!PyArg_ParseTuple(row, "sO!LLOO!", &kind, &PyTuple_Type, &parameters, &start, &end, &state, &PyTuple_Type,
                          &overrides))
        return -1;
    element->kind = sensor_kind(kind);
    if (!element->kind) return PyErr_Format(PyExc_ValueError, "sensor kind %s has no compiled form", kind), -1;
    Py_ssize_t n = PyTuple_GET_SIZE(parameters);
    if (n > SENSOR_MAX_PARAMETERS) return PyErr_Format(PyExc_ValueError, "%s: too many parameters", kind), -1;
    for (Py_ssize_t i = 0; i < n; i++) element->parameters[i] = PyFloat_AsDouble(PyTuple_GET_ITEM(parameters, i));
    if (PyErr_Occurred()) return -1;
    element->start_ns = start;
    element->end_ns = end_of(end);
    if (read_stream(state, &element->stream) < 0 || read_overrides(overrides, element) < 0) return -1;
    return strcmp(kind, "delay") == 0 ? prepare_history(element) : 0;
}

/* (source output index, elements) per channel */
static int read_channels(PlantSideObject *self, PyObject *rows) {
    size_t count = (size_t)PyTuple_GET_SIZE(rows);
    self->channels = PyMem_Calloc(count + 1, sizeof(SensorChannel));
    self->measured = PyMem_Calloc(count + 1, sizeof(double));
    if (!self->channels || !self->measured) return PyErr_NoMemory(), -1;
    self->n_channels = count;
    for (size_t i = 0; i < self->n_channels; i++) {
        SensorChannel *channel = &self->channels[i];
        PyObject *elements;
        if (!PyArg_ParseTuple(PyTuple_GET_ITEM(rows, i), "nO!", &channel->source, &PyTuple_Type, &elements)) return -1;
        if (channel->source >= self->n_outputs) return PyErr_SetString(PyExc_IndexError, "a channel's source"), -1;
        channel->elements = PyMem_Calloc((size_t)PyTuple_GET_SIZE(elements) + 1, sizeof(SensorElement));
        if (!channel->elements) return PyErr_NoMemory(), -1;
        for (Py_ssize_t k = 0; k < PyTuple_GET_SIZE(elements); k++) {
            channel->n_elements += 1;   /* counted first: a half-read element's buffers are freed with it */
            if (read_element(PyTuple_GET_ITEM(elements, k), &channel->elements[k]) < 0) return -1;
        }
    }
    return 0;
}

/* A message's signal rows into *signals (its owner frees them, a half-read table too) and *count. */
static int read_signals(PyObject *rows, SignalSpec **signals, size_t *count) {
    size_t n = (size_t)PyTuple_GET_SIZE(rows);
    if (n > PUBLISHER_MAX_SIGNALS) return PyErr_SetString(PyExc_ValueError, "a message has at most 512 signals"), -1;
    *signals = PyMem_Calloc(n + 1, sizeof(SignalSpec));
    if (!*signals) return PyErr_NoMemory(), -1;
    *count = n;
    for (size_t i = 0; i < n; i++) {
        if (codec_read_spec(PyTuple_GET_ITEM(rows, i), &(*signals)[i]) < 0) return -1;
    }
    return 0;
}

/* (id, flags, length, cycle_ns, offset_ns, sources, signal rows, counter_index, crc_index, crc_byte,
 *  data_id_register, counter) */
static int read_message(PlantSideObject *self, PyObject *row, PublishedMessage *message) {
    PyObject *sources, *signals;
    unsigned long id;
    int length, data_id_register;
    long long cycle, offset;
    if (!PyArg_ParseTuple(row, "kIiLLO!O!iiiiI", &id, &message->flags, &length, &cycle, &offset, &PyTuple_Type,
                          &sources, &PyTuple_Type, &signals, &message->counter_index, &message->crc_index,
                          &message->crc_byte, &data_id_register, &message->counter))
        return -1;
    message->id = (uint32_t)id;
    message->length = (uint8_t)length;
    message->cycle_ns = cycle;
    message->offset_ns = offset;
    message->data_id_register = (uint8_t)data_id_register;
    if (length < 0 || length > 64 || cycle <= 0 || message->crc_byte >= length)
        return PyErr_SetString(PyExc_ValueError, "a message of 0..64 bytes, a positive cycle, its crc inside"), -1;
    if (read_signals(signals, &message->signals, &message->n_signals) < 0) return -1;
    message->n_sources = (size_t)PyTuple_GET_SIZE(sources);
    message->sources = PyMem_Calloc(message->n_sources + 1, sizeof(size_t));
    if (!message->sources) return PyErr_NoMemory(), -1;
    for (size_t i = 0; i < message->n_sources; i++) {
        message->sources[i] = PyLong_AsSize_t(PyTuple_GET_ITEM(sources, i));
        if (PyErr_Occurred() || message->sources[i] >= self->n_channels)
            return PyErr_SetString(PyExc_IndexError, "a message's source is not a measured channel"), -1;
    }
    size_t managed = (message->counter_index >= 0) + (message->crc_index >= 0);
    if (message->n_sources + managed != message->n_signals || message->counter_index >= (int)message->n_signals
        || message->crc_index >= (int)message->n_signals
        || (message->counter_index >= 0 && message->counter_index == message->crc_index))
        return PyErr_SetString(PyExc_ValueError, "a message's sources, counter and checksum do not fit its signals"), -1;
    return 0;
}

static int read_messages(PlantSideObject *self, PyObject *rows) {
    size_t count = (size_t)PyTuple_GET_SIZE(rows);
    self->messages = PyMem_Calloc(count + 1, sizeof(PublishedMessage));
    if (!self->messages) return PyErr_NoMemory(), -1;
    self->n_messages = count;
    for (size_t i = 0; i < count; i++) {
        if (read_message(self, PyTuple_GET_ITEM(rows, i), &self->messages[i]) < 0) return -1;
    }
    return 0;
}

/* (id, flags, length, signal rows, counter) */
static int read_sync(PlantSideObject *self, PyObject *row) {
    PyObject *signals;
    unsigned long id;
    int length;
    if (!PyArg_ParseTuple(row, "kIiO!I", &id, &self->sync.flags, &length, &PyTuple_Type, &signals,
                          &self->sync.counter))
        return -1;
    self->sync.id = (uint32_t)id;
    self->sync.length = (uint8_t)length;
    if (length < 0 || length > 64 || PyTuple_GET_SIZE(signals) != SYNC_SIGNALS)
        return PyErr_SetString(PyExc_ValueError, "SYNC: 0..64 bytes, two signals"), -1;
    return read_signals(signals, &self->sync.signals, &self->sync.n_signals);
}

static int read_indices(PyObject *rows, size_t **indices, size_t bound, const char *what) {
    size_t count = (size_t)PyTuple_GET_SIZE(rows);
    *indices = PyMem_Calloc(count + 1, sizeof(size_t));
    if (!*indices) return PyErr_NoMemory(), -1;
    for (size_t i = 0; i < count; i++) {
        (*indices)[i] = PyLong_AsSize_t(PyTuple_GET_ITEM(rows, i));
        if (PyErr_Occurred() || (*indices)[i] >= bound)
            return PyErr_Format(PyExc_IndexError, "%s: an index out of range", what), -1;
    }
    return 0;
}

/* (id, length, signal rows, counter_index, crc_byte, data_id_register, last counter or -1, targets, positions) */
static int read_accepted(PlantSideObject *self, PyObject *row, AcceptedMessage *message) {
    PyObject *signals, *targets, *positions;
    unsigned long id;
    int length, data_id_register, last_counter;
    if (!PyArg_ParseTuple(row, "kiO!iiiiO!O!", &id, &length, &PyTuple_Type, &signals, &message->counter_index,
                          &message->crc_byte, &data_id_register, &last_counter, &PyTuple_Type, &targets,
                          &PyTuple_Type, &positions))
        return -1;
    message->id = (uint32_t)id;
    message->length = (uint8_t)length;
    message->data_id_register = (uint8_t)data_id_register;
    message->has_last = last_counter >= 0;
    message->last_counter = last_counter >= 0 ? (unsigned)last_counter : 0;
    if (length < 0 || length > 64 || message->crc_byte >= length || PyTuple_GET_SIZE(targets) != PyTuple_GET_SIZE(positions))
        return PyErr_SetString(PyExc_ValueError, "a command message of 0..64 bytes, one position per target"), -1;
    if (read_signals(signals, &message->signals, &message->n_signals) < 0) return -1;
    if (message->counter_index >= (int)message->n_signals)
        return PyErr_SetString(PyExc_IndexError, "a command message's counter is not one of its signals"), -1;
    message->n_targets = (size_t)PyTuple_GET_SIZE(targets);
    if (read_indices(targets, &message->targets, self->n_inputs, "a command's plant input") < 0) return -1;
    return read_indices(positions, &message->positions, message->n_signals, "a command's signal");
}

/* (inputs_address, n_inputs, accepted rows, timeout_ns, the ActuatorReceiver) */
static int read_receiver(PlantSideObject *self, PyObject *row) {
    PyObject *accepted, *receiver;
    unsigned long long inputs;
    long long timeout_ns;
    Py_ssize_t n_inputs;
    if (!PyArg_ParseTuple(row, "KnO!LO", &inputs, &n_inputs, &PyTuple_Type, &accepted, &timeout_ns, &receiver))
        return -1;
    if (!inputs || n_inputs < 0 || timeout_ns <= 0)
        return PyErr_SetString(PyExc_ValueError, "the receiver: the input buffer and a positive timeout"), -1;
    self->n_inputs = (size_t)n_inputs;
    self->inputs = (double *)(uintptr_t)inputs;
    self->timeout_ns = timeout_ns;
    self->receiver = Py_NewRef(receiver);
    size_t count = (size_t)PyTuple_GET_SIZE(accepted);
    self->accepted = PyMem_Calloc(count + 1, sizeof(AcceptedMessage));
    if (!self->accepted) return PyErr_NoMemory(), -1;
    self->n_accepted = count;
    for (size_t i = 0; i < count; i++) {
        if (read_accepted(self, PyTuple_GET_ITEM(accepted, i), &self->accepted[i]) < 0) return -1;
    }
    return 0;
}

static int writable_rows(PyObject *array, Py_buffer *view, Py_ssize_t rows, Py_ssize_t columns) {
    if (PyObject_GetBuffer(array, view, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE | PyBUF_FORMAT) < 0) return -1;
    if (strcmp(view->format, "d") != 0 || view->len != rows * columns * (Py_ssize_t)sizeof(double)) {
        PyBuffer_Release(view);
        PyErr_SetString(PyExc_ValueError, "a trace array: C-contiguous float64 of rows x columns");
        return -1;
    }
    return 0;
}

/* (time, truth, measured, diag, n_rows, n_diag): the TraceRecorder's arrays */
static int read_traces(PlantSideObject *self, PyObject *row) {
    PyObject *time, *truth, *measured, *diag;
    Py_ssize_t rows;
    if (!PyArg_ParseTuple(row, "OOOOnn", &time, &truth, &measured, &diag, &rows, &self->n_diag)) return -1;
    if (writable_rows(time, &self->trace_time, rows, 1) < 0) return -1;
    if (writable_rows(truth, &self->trace_truth, rows, (Py_ssize_t)self->n_outputs) < 0) goto no_truth;
    if (writable_rows(measured, &self->trace_measured, rows, (Py_ssize_t)self->n_channels) < 0) goto no_measured;
    if (writable_rows(diag, &self->trace_diag, rows, self->n_diag) < 0) goto no_diag;
    self->has_traces = 1;
    return 0;
no_diag:
    PyBuffer_Release(&self->trace_measured);
no_measured:
    PyBuffer_Release(&self->trace_truth);
no_truth:
    PyBuffer_Release(&self->trace_time);
    return -1;
}

/* PlantSide(bus, plant_node, sync_node, outputs_address, n_outputs, receiver or None, channels, messages, sync,
 *           defer_message, defer_sync, before_sync, on_refused, traces, keep) */
static int plant_side_init(PlantSideObject *self, PyObject *args, PyObject *kwargs) {
    (void)kwargs;
    PyObject *bus, *receiver, *channels, *messages, *sync, *defer_message, *defer_sync, *before_sync, *on_refused;
    PyObject *traces, *keep;
    unsigned long long outputs;
    Py_ssize_t plant_node, sync_node, n_outputs;
    if (self->bus_object) return PyErr_SetString(PyExc_RuntimeError, "PlantSide is configured once"), -1;
    if (!PyArg_ParseTuple(args, "OnnKnOO!O!O!OOOOOO", &bus, &plant_node, &sync_node, &outputs, &n_outputs, &receiver,
                          &PyTuple_Type, &channels, &PyTuple_Type, &messages, &PyTuple_Type, &sync, &defer_message,
                          &defer_sync, &before_sync, &on_refused, &traces, &keep))
        return -1;
    self->bus = bus_of(bus);
    if (!self->bus) return -1;
    if (plant_node < 0 || sync_node < 0 || (size_t)plant_node >= self->bus->n_nodes
        || (size_t)sync_node >= self->bus->n_nodes || !outputs || n_outputs < 0)
        return PyErr_SetString(PyExc_ValueError, "PlantSide: two nodes of the bus and the output buffer"), -1;
    self->plant_node = (size_t)plant_node;
    self->sync_node = (size_t)sync_node;
    self->n_outputs = (size_t)n_outputs;
    self->bus_object = Py_NewRef(bus);
    self->outputs = (const double *)(uintptr_t)outputs;
    self->defer_message = Py_NewRef(defer_message);
    self->defer_sync = Py_NewRef(defer_sync);
    self->before_sync = Py_NewRef(before_sync);
    self->on_refused = Py_NewRef(on_refused);
    self->keep = Py_NewRef(keep);
    if (read_channels(self, channels) < 0 || read_messages(self, messages) < 0 || read_sync(self, sync) < 0)
        return -1;
    if (receiver != Py_None && read_receiver(self, receiver) < 0) return -1;
    if (traces != Py_None && read_traces(self, traces) < 0) return -1;
    self->configured = 1;
    return 0;
}

/* --- the step --------------------------------------------------------------------------------------------- */

static int sensor_error(SensorStatus status) {
    if (status == SENSOR_NAN_TO_INTEGER) PyErr_SetString(PyExc_ValueError, "cannot convert float NaN to integer");
    else PyErr_SetString(PyExc_OverflowError, "cannot convert float infinity to integer");
    return -1;
}

/* A payload from the Python reference into the frame. */
static int deferred_payload(PyObject *payload, BusFrame *frame) {
    if (!payload) return -1;
    char *data;
    Py_ssize_t length;
    if (PyBytes_AsStringAndSize(payload, &data, &length) < 0 || length > 64) {
        Py_DECREF(payload);
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "a deferred frame carries at most 64 bytes");
        return -1;
    }
    memcpy(frame->data, data, (size_t)length);
    frame->length = frame->dlc = (uint8_t)length;
    Py_DECREF(payload);
    return 0;
}

static PyObject *float_tuple(const double *values, const size_t *indices, size_t count) {
    PyObject *tuple = PyTuple_New((Py_ssize_t)count);
    for (size_t i = 0; tuple && i < count; i++) {
        PyObject *value = PyFloat_FromDouble(values[indices ? indices[i] : i]);
        if (!value) Py_CLEAR(tuple);
        else PyTuple_SET_ITEM(tuple, (Py_ssize_t)i, value);
    }
    return tuple;
}

static PyObject *physical_values(const PlantSideObject *self, const PublishedMessage *message) {
    return float_tuple(self->measured, message->sources, message->n_sources);
}

static int defer_message(PlantSideObject *self, size_t index, BusFrame *frame) {
    PublishedMessage *message = &self->messages[index];
    frame->id = message->id;
    frame->flags = message->flags;
    PyObject *values = physical_values(self, message);
    if (!values) return -1;
    PyObject *payload = PyObject_CallFunction(self->defer_message, "nOI", (Py_ssize_t)index, values, message->counter);
    Py_DECREF(values);
    return deferred_payload(payload, frame);
}

/* Queue a frame as the node's endpoint does (through the sender faults that target it); a full queue raises what
 * the endpoint raises. */
static int submit(PlantSideObject *self, size_t node, const BusFrame *frame) {
    int queued = bus_offer(self->bus_object, node, frame);
    if (queued != 0) return queued < 0 ? -1 : 0;
    PyObject *result = PyObject_CallFunction(self->on_refused, "nk", (Py_ssize_t)node, (unsigned long)frame->id);
    if (result) {
        Py_DECREF(result);
        PyErr_SetString(PyExc_RuntimeError, "on_refused returned: a refused frame must raise");
    }
    return -1;
}

static int publish(PlantSideObject *self, int64_t now_ns) {
    for (size_t i = 0; i < self->n_messages; i++) {
        PublishedMessage *message = &self->messages[i];
        if (!published_due(message, now_ns)) continue;
        BusFrame frame;
        if (published_encode(message, self->measured, &frame) != PUBLISH_OK && defer_message(self, i, &frame) < 0)
            return -1;
        message->counter = (message->counter + 1) % COUNTER_MODULO;
        if (submit(self, self->plant_node, &frame) < 0) return -1;
    }
    return 0;
}

static int send_sync(PlantSideObject *self, int64_t now_ns) {
    PublishedMessage *sync = &self->sync;
    double raws[SYNC_SIGNALS] = {(double)sync->counter, (double)now_ns};
    BusFrame frame;
    if (now_ns > (INT64_C(1) << 53) || raw_frame(sync->id, sync->flags, sync->signals, sync->n_signals,
                                                     sync->length, raws, &frame) != PUBLISH_OK) {
        frame.id = sync->id;
        frame.flags = sync->flags;
        if (deferred_payload(PyObject_CallFunction(self->defer_sync, "IL", sync->counter, (long long)now_ns), &frame) < 0)
            return -1;
    }
    sync->counter = (sync->counter + 1) % COUNTER_MODULO;
    return submit(self, self->sync_node, &frame);
}

static const char *const check_names[] = {"ok", "lost", "frozen", "corrupted", "wrong_length"};

static int call_receiver(PlantSideObject *self, const char *method, const char *format, ...) {
    va_list arguments;
    va_start(arguments, format);
    PyObject *args = Py_VaBuildValue(format, arguments);
    va_end(arguments);
    if (!args) return -1;
    PyObject *function = PyObject_GetAttrString(self->receiver, method);
    PyObject *result = function ? PyObject_Call(function, args, NULL) : NULL;
    Py_XDECREF(function);
    Py_DECREF(args);
    Py_XDECREF(result);
    return result ? 0 : -1;
}

static AcceptedMessage *accepted_of(PlantSideObject *self, uint32_t id, size_t *index) {
    for (size_t i = 0; i < self->n_accepted; i++) {
        if (self->accepted[i].id == id) return *index = i, &self->accepted[i];
    }
    return NULL;
}

/* One delivered frame, as ActuatorReceiver._apply takes it. */
static int take_command(PlantSideObject *self, const BusFrame *frame, int64_t now_ns) {
    size_t index;
    AcceptedMessage *message = accepted_of(self, frame->id, &index);
    if (!message || frame->flags & (FRAME_REMOTE | FRAME_ERROR)) return 0;
    unsigned lost;
    CheckStatus status = accepted_check(message, frame->data, frame->length, &lost);
    if (status >= CHECK_FROZEN) return call_receiver(self, "note_rejected", "(nsL)", (Py_ssize_t)index,
                                                     check_names[status], (long long)now_ns);
    if (status == CHECK_LOST && call_receiver(self, "note_lost", "(nI)", (Py_ssize_t)index, lost) < 0) return -1;
    if (accepted_apply(message, frame->data, self->inputs) != CODEC_OK
        && call_receiver(self, "deferred_apply", "(ny#)", (Py_ssize_t)index, (const char *)frame->data,
                         (Py_ssize_t)frame->length) < 0)
        return -1;
    self->has_last_valid = 1;
    self->last_valid_ns = now_ns;
    self->in_safe_state = 0;
    return 0;
}

/* The command frames delivered so far, then the command-timeout watch (ActuatorReceiver.step). */
static int receive_commands(PlantSideObject *self, int64_t now_ns) {
    if (!self->receiver) return 0;
    const Delivery *delivery;
    while ((delivery = bus_next(self->bus, self->plant_node))) {
        BusFrame frame = delivery->frame;    /* a copy: the callbacks may run Python */
        if (take_command(self, &frame, now_ns) < 0) return -1;
    }
    int64_t reference = self->has_last_valid ? self->last_valid_ns : 0;
    if (now_ns - reference < self->timeout_ns || self->in_safe_state) return 0;
    self->in_safe_state = 1;
    return call_receiver(self, "enter_safe_state", "(L)", (long long)now_ns);
}

static int call_before_sync(PlantSideObject *self, PyObject *now) {
    if (self->before_sync == Py_None) return 0;
    PyObject *result = PyObject_CallOneArg(self->before_sync, now);
    Py_XDECREF(result);
    return result ? 0 : -1;
}

/* step(t_ns) -> the SYNC counter sent: the commands delivered, sensor chain, the sensor frames due,
 * before_sync(t_ns), SYNC, all queued at the bus's time */
static int configured(const PlantSideObject *self) {
    if (self->configured && self->bus_object) return 1;
    PyErr_SetString(PyExc_RuntimeError, "PlantSide is not configured (its __init__ did not run or failed)");
    return 0;
}

static PyObject *plant_side_step(PlantSideObject *self, PyObject *argument) {
    if (!configured(self)) return NULL;
    long long now_ns = PyLong_AsLongLong(argument);
    if (now_ns == -1 && PyErr_Occurred()) return NULL;
    if (receive_commands(self, now_ns) < 0) return NULL;
    SensorStatus status = sensor_chain_sample(self->channels, self->n_channels, now_ns, self->outputs, self->measured);
    if (status != SENSOR_OK) return sensor_error(status), NULL;
    unsigned counter = self->sync.counter;
    if (publish(self, now_ns) < 0 || call_before_sync(self, argument) < 0 || send_sync(self, now_ns) < 0) return NULL;
    return PyLong_FromUnsignedLong(counter);
}

static int copy_diag(PlantSideObject *self, double *row, PyObject *diag) {
    PyObject *fast = PySequence_Fast(diag, "the diag row is a sequence");
    if (!fast) return -1;
    int ok = PySequence_Fast_GET_SIZE(fast) == self->n_diag;
    for (Py_ssize_t i = 0; ok && i < self->n_diag; i++) {
        row[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(fast, i));
        ok = !(row[i] == -1.0 && PyErr_Occurred());
    }
    Py_DECREF(fast);
    if (!ok && !PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "the diag row has one value per diag column");
    return ok ? 0 : -1;
}

/* record_row(n, t_s, diag or None): row n of the traces, as TraceRecorder.record writes it */
static PyObject *plant_side_record_row(PlantSideObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 3) return PyErr_SetString(PyExc_TypeError, "record_row(n, t_s, diag)"), NULL;
    if (!configured(self)) return NULL;
    Py_ssize_t n = PyLong_AsSsize_t(args[0]);
    if (n == -1 && PyErr_Occurred()) return NULL;
    double t_s = PyFloat_AsDouble(args[1]);
    if (t_s == -1.0 && PyErr_Occurred()) return NULL;
    if (!self->has_traces || n < 0 || n >= self->trace_time.len / (Py_ssize_t)sizeof(double))
        return PyErr_SetString(PyExc_IndexError, "no such trace row"), NULL;
    ((double *)self->trace_time.buf)[n] = t_s;
    memcpy((double *)self->trace_truth.buf + n * (Py_ssize_t)self->n_outputs, self->outputs,
           self->n_outputs * sizeof(double));
    memcpy((double *)self->trace_measured.buf + n * (Py_ssize_t)self->n_channels, self->measured,
           self->n_channels * sizeof(double));
    if (args[2] != Py_None && copy_diag(self, (double *)self->trace_diag.buf + n * self->n_diag, args[2]) < 0)
        return NULL;
    if (n + 1 > self->rows) self->rows = n + 1;
    Py_RETURN_NONE;
}

static PyObject *plant_side_measured(PlantSideObject *self, void *closure) {
    (void)closure;
    if (!configured(self)) return NULL;
    return float_tuple(self->measured, NULL, self->n_channels);
}

static PyObject *plant_side_rows(PlantSideObject *self, void *closure) {
    (void)closure;
    return PyLong_FromSsize_t(self->rows);
}

static PyMethodDef plant_side_methods[] = {
    {"step", (PyCFunction)plant_side_step, METH_O,
     "step(t_ns) -> SYNC counter: the commands delivered, the sensor chain, the sensor frames due, before_sync(t_ns), "
     "SYNC"},
    {"record_row", (PyCFunction)(void (*)(void))plant_side_record_row, METH_FASTCALL,
     "record_row(n, t_s, diag or None): the step's trace row"},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef plant_side_getset[] = {
    {"measured", (getter)plant_side_measured, NULL, "the last sample of every channel", NULL},
    {"rows", (getter)plant_side_rows, NULL, "trace rows written (the highest row + 1)", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject PlantSideType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "harness._kernel.PlantSide",
    .tp_doc = "The plant side of one step in one call: sensor chain, sensor frames, SYNC; and its trace row.",
    .tp_basicsize = sizeof(PlantSideObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)plant_side_init,
    .tp_dealloc = (destructor)plant_side_dealloc,
    .tp_traverse = (traverseproc)plant_side_traverse,
    .tp_clear = (inquiry)plant_side_clear,
    .tp_methods = plant_side_methods,
    .tp_getset = plant_side_getset,
};

static PyObject *sensor_kind_names(void) {
    PyObject *names = PyTuple_New((Py_ssize_t)sensor_kind_count());
    for (size_t i = 0; names && i < sensor_kind_count(); i++)
        PyTuple_SET_ITEM(names, (Py_ssize_t)i, PyUnicode_FromString(sensor_kinds[i].name));
    return names;
}

/* A kind's parameter names in the order the compiled form takes them. */
static PyObject *sensor_kind_parameters(PyObject *module, PyObject *name) {
    (void)module;
    const char *text = PyUnicode_AsUTF8(name);
    if (!text) return NULL;
    const SensorKind *kind = sensor_kind(text);
    if (!kind) return PyErr_Format(PyExc_KeyError, "%s", text), NULL;
    PyObject *names = PyList_New(0);
    for (int i = 0; names && i < SENSOR_MAX_PARAMETERS && kind->parameters[i]; i++) {
        PyObject *item = PyUnicode_FromString(kind->parameters[i]);
        if (!item || PyList_Append(names, item) < 0) Py_CLEAR(names);
        Py_XDECREF(item);
    }
    return names;
}

static PyMethodDef module_functions[] = {
    {"sensor_kind_parameters", sensor_kind_parameters, METH_O,
     "sensor_kind_parameters(kind) -> its parameter names, in the compiled form's order"},
    {NULL, NULL, 0, NULL},
};

int add_plant_side_type(PyObject *module) {
    if (PyModule_AddFunctions(module, module_functions) < 0) return -1;
    PyObject *kinds = sensor_kind_names();
    int added = kinds ? PyModule_AddObjectRef(module, "SENSOR_KINDS", kinds) : -1;
    Py_XDECREF(kinds);
    return added < 0 ? -1 : PyModule_AddType(module, &PlantSideType);
}
