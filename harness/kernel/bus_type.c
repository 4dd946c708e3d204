/* harness._kernel.Bus: the fault-free lockstep bus of bus.c for Python (harness.bus.network in compiled mode). */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "bus.h"
#include "bus_type.h"

typedef struct {
    long node;            /* -1: any node */
    long long id;         /* -1: any id */
} FaultTarget;

typedef struct {
    PyObject_HEAD
    Bus bus;
    int ready;
    PyObject *recorder;   /* the harness._blf.BlfWriter the bus logs into, kept alive */
    FaultTarget *targets; /* the frames the sender faults act on go to `on_faulted` instead of the queue */
    size_t n_targets;
    PyObject *on_faulted; /* (node, id, flags, dlc, data) -> queued: the faults, in Python, then submit_at */
} BusObject;

static int bus_traverse(BusObject *self, visitproc visit, void *arg) {
    Py_VISIT(self->recorder);
    Py_VISIT(self->on_faulted);
    return 0;
}

/* Breaks the cycle a sender fault's callback makes (the network holds this bus, the callback the network). */
static int bus_clear(BusObject *self) {
    Py_CLEAR(self->on_faulted);
    self->n_targets = 0;
    return 0;                 /* the recorder stays: frames still in flight are logged into it */
}

static void bus_dealloc(BusObject *self) {
    PyObject_GC_UnTrack(self);
    if (self->ready) bus_free(&self->bus);
    Py_XDECREF(self->recorder);
    Py_XDECREF(self->on_faulted);
    PyMem_Free(self->targets);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* Bus(bitrate, data_bitrate, window_ns, channel) */
static int bus_object_init(BusObject *self, PyObject *args, PyObject *kwargs) {
    (void)kwargs;
    double bitrate, data_bitrate;
    long long window_ns;
    int channel;
    if (!PyArg_ParseTuple(args, "ddLi", &bitrate, &data_bitrate, &window_ns, &channel)) return -1;
    if (!(bitrate > 0) || !(data_bitrate > 0) || window_ns <= 0) {
        PyErr_SetString(PyExc_ValueError, "Bus: bitrates and the load window must be positive");
        return -1;
    }
    if (self->ready) {   /* a PlantSide may hold this bus's C state: it is made once */
        PyErr_SetString(PyExc_RuntimeError, "Bus is initialised once");
        return -1;
    }
    bus_init(&self->bus, bitrate, data_bitrate, window_ns, channel);
    self->ready = 1;
    return 0;
}

static int node_index(BusObject *self, PyObject *object, size_t *index) {
    Py_ssize_t value = PyLong_AsSsize_t(object);
    if (value == -1 && PyErr_Occurred()) return 0;
    if (value < 0 || (size_t)value >= self->bus.n_nodes) {
        PyErr_Format(PyExc_IndexError, "no node %zd on this bus", value);
        return 0;
    }
    *index = (size_t)value;
    return 1;
}

static PyObject *bus_add_node_method(BusObject *self, PyObject *receive_own) {
    int own = PyObject_IsTrue(receive_own);
    if (own < 0) return NULL;
    long index = bus_add_node(&self->bus, own);
    return index < 0 ? PyErr_NoMemory() : PyLong_FromLong(index);
}

static PyObject *bus_detach_method(BusObject *self, PyObject *node) {
    size_t index;
    if (!node_index(self, node, &index)) return NULL;
    bus_detach(&self->bus, index);
    Py_RETURN_NONE;
}

/* (node, arbitration_id, flags, dlc, data) from Python into a node index and a frame; 0 with an exception set. */
static int frame_arguments(BusObject *self, PyObject *const *args, size_t *index, BusFrame *frame) {
    if (!node_index(self, args[0], index)) return 0;
    unsigned long id = PyLong_AsUnsignedLong(args[1]);
    if (PyErr_Occurred()) return 0;
    unsigned long flags = PyLong_AsUnsignedLong(args[2]);
    if (PyErr_Occurred()) return 0;
    long dlc = PyLong_AsLong(args[3]);
    if (PyErr_Occurred()) return 0;
    frame->id = (uint32_t)id;
    frame->flags = (unsigned)flags;
    Py_buffer data;
    if (PyObject_GetBuffer(args[4], &data, PyBUF_SIMPLE) < 0) return 0;
    int fits = data.len <= 64 && dlc >= 0 && dlc <= 64;
    if (fits) {
        frame->length = (uint8_t)data.len;
        frame->dlc = (uint8_t)dlc;
        memcpy(frame->data, data.buf, (size_t)data.len);
    }
    PyBuffer_Release(&data);
    if (!fits) PyErr_SetString(PyExc_ValueError, "a frame carries at most 64 bytes");
    return fits;
}

static int targeted(const BusObject *self, size_t node, uint32_t id) {
    for (size_t i = 0; i < self->n_targets; i++) {
        const FaultTarget *target = &self->targets[i];
        if ((target->node < 0 || (size_t)target->node == node) && (target->id < 0 || (uint32_t)target->id == id))
            return 1;
    }
    return 0;
}

static int faulted_submit(BusObject *self, size_t node, const BusFrame *frame) {
    PyObject *result = PyObject_CallFunction(self->on_faulted, "nkIiy#", (Py_ssize_t)node, (unsigned long)frame->id,
                                             frame->flags, (int)frame->dlc, (const char *)frame->data,
                                             (Py_ssize_t)frame->length);
    if (!result) return -1;
    int queued = PyObject_IsTrue(result);
    Py_DECREF(result);
    return queued;
}

int bus_offer(PyObject *object, size_t node, const BusFrame *frame) {
    BusObject *self = (BusObject *)object;
    if (self->n_targets && targeted(self, node, frame->id)) return faulted_submit(self, node, frame);
    int queued = bus_submit(&self->bus, node, frame);
    if (queued < 0) PyErr_NoMemory();
    return queued;
}

/* submit(node, arbitration_id, flags, dlc, data) -> queued (False: the controller is full); a frame a sender fault
 * targets goes through the faults first */
static PyObject *bus_submit_method(BusObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 5) return PyErr_SetString(PyExc_TypeError, "submit(node, arbitration_id, flags, dlc, data)"), NULL;
    size_t index;
    BusFrame frame;
    if (!frame_arguments(self, args, &index, &frame)) return NULL;
    int queued = bus_offer((PyObject *)self, index, &frame);
    return queued < 0 ? NULL : PyBool_FromLong(queued);
}

/* submit_at(node, arbitration_id, flags, dlc, data, ready_ns) -> queued: past the faults, ready from ready_ns */
static PyObject *bus_submit_at_method(BusObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 6)
        return PyErr_SetString(PyExc_TypeError, "submit_at(node, arbitration_id, flags, dlc, data, ready_ns)"), NULL;
    size_t index;
    BusFrame frame;
    if (!frame_arguments(self, args, &index, &frame)) return NULL;
    long long ready_ns = PyLong_AsLongLong(args[5]);
    if (ready_ns == -1 && PyErr_Occurred()) return NULL;
    int queued = bus_submit_at(&self->bus, index, &frame, ready_ns);
    if (queued < 0) return PyErr_NoMemory();
    return PyBool_FromLong(queued);
}

/* send_faults(targets, on_faulted): the (node or -1, id or -1) pairs the sender faults act on, and the callable
 * that takes their frames ((node, id, flags, dlc, data) -> queued) */
static PyObject *bus_send_faults_method(BusObject *self, PyObject *args) {
    PyObject *targets, *on_faulted;
    if (!PyArg_ParseTuple(args, "O!O", &PyTuple_Type, &targets, &on_faulted)) return NULL;
    size_t count = (size_t)PyTuple_GET_SIZE(targets);
    FaultTarget *table = PyMem_Calloc(count + 1, sizeof(FaultTarget));
    if (!table) return PyErr_NoMemory();
    for (size_t i = 0; i < count; i++) {
        if (!PyArg_ParseTuple(PyTuple_GET_ITEM(targets, i), "lL", &table[i].node, &table[i].id)) {
            PyMem_Free(table);
            return NULL;
        }
    }
    PyMem_Free(self->targets);
    self->targets = table;
    self->n_targets = count;
    Py_XSETREF(self->on_faulted, Py_NewRef(on_faulted));
    Py_RETURN_NONE;
}

static PyObject *bus_advance_method(BusObject *self, PyObject *until) {
    long long until_ns = PyLong_AsLongLong(until);
    if (until_ns == -1 && PyErr_Occurred()) return NULL;
    switch (bus_advance(&self->bus, until_ns)) {
    case BUS_OK: Py_RETURN_NONE;
    case BUS_ENOMEM: return PyErr_NoMemory();
    case BUS_EFRAME: PyErr_SetString(PyExc_ValueError, "a queued frame has no length on the wire"); return NULL;
    case BUS_ELOG: PyErr_SetString(PyExc_OSError, "the CAN log refused a frame (closed, or the disk)"); return NULL;
    }
    Py_RETURN_NONE;
}

static PyObject *delivery_tuple(const Delivery *delivery) {
    const BusFrame *f = &delivery->frame;
    return Py_BuildValue("(LkIIy#)", (long long)delivery->end_ns, (unsigned long)f->id, f->flags, (unsigned)f->dlc,
                         (const char *)f->data, (Py_ssize_t)f->length);
}

/* drain(node) -> [(end_ns, arbitration_id, flags, dlc, data), ...], oldest first */
/* Every delivery of a node's inbox, oldest first, each made into a Python object by `item_of`. */
static PyObject *drain_with(BusObject *self, PyObject *node, PyObject *(*item_of)(const Delivery *)) {
    size_t index;
    if (!node_index(self, node, &index)) return NULL;
    PyObject *list = PyList_New(0);
    const Delivery *delivery;
    while (list && (delivery = bus_next(&self->bus, index))) {
        PyObject *item = item_of(delivery);
        if (!item || PyList_Append(list, item) < 0) Py_CLEAR(list);
        Py_XDECREF(item);
    }
    return list;
}

static PyObject *frame_tuple(const Delivery *delivery) {
    const BusFrame *f = &delivery->frame;
    return Py_BuildValue("(kIy#)", (unsigned long)f->id, f->flags, (const char *)f->data, (Py_ssize_t)f->length);
}

static PyObject *bus_drain_method(BusObject *self, PyObject *node) { return drain_with(self, node, delivery_tuple); }

/* drain_frames(node) -> [(arbitration_id, flags, data), ...], oldest first: the frame-level API's drain */
static PyObject *bus_drain_frames_method(BusObject *self, PyObject *node) {
    return drain_with(self, node, frame_tuple);
}

/* pop(node) -> the oldest delivery, or None */
static PyObject *bus_pop_method(BusObject *self, PyObject *node) {
    size_t index;
    if (!node_index(self, node, &index)) return NULL;
    const Delivery *delivery = bus_next(&self->bus, index);
    if (!delivery) Py_RETURN_NONE;
    return delivery_tuple(delivery);
}

/* record_to(writer): every delivered frame also goes to this harness._blf.BlfWriter, in delivery order. */
static PyObject *bus_record_to_method(BusObject *self, PyObject *writer) {
    PyObject *capsule = PyObject_CallMethod(writer, "capsule", NULL);
    if (!capsule) return NULL;
    BlfWriter *c_writer = PyCapsule_GetPointer(capsule, "harness._blf.BlfWriter");
    Py_DECREF(capsule);
    if (!c_writer) return NULL;
    Py_XSETREF(self->recorder, Py_NewRef(writer));
    self->bus.recorder = c_writer;
    Py_RETURN_NONE;
}

/* statistics() -> (frames, last_end_ns, [(window, busy_ns), ...], [(id, latency_ns), ...]) */
static PyObject *bus_statistics_method(BusObject *self, PyObject *unused) {
    (void)unused;
    const Bus *bus = &self->bus;
    PyObject *busy = PyList_New(0), *latencies = PyList_New((Py_ssize_t)bus->n_latencies);
    for (size_t w = 0; busy && w < bus->n_busy; w++) {
        if (!bus->busy[w]) continue;
        PyObject *item = Py_BuildValue("(nL)", (Py_ssize_t)w, (long long)bus->busy[w]);
        if (!item || PyList_Append(busy, item) < 0) Py_CLEAR(busy);
        Py_XDECREF(item);
    }
    for (size_t i = 0; latencies && i < bus->n_latencies; i++) {
        PyObject *item = Py_BuildValue("(kL)", (unsigned long)bus->latencies[i].id,
                                       (long long)bus->latencies[i].latency_ns);
        if (!item) {
            Py_CLEAR(latencies);
            break;
        }
        PyList_SET_ITEM(latencies, (Py_ssize_t)i, item);
    }
    if (!busy || !latencies) {
        Py_XDECREF(busy);
        Py_XDECREF(latencies);
        return NULL;
    }
    return Py_BuildValue("(lLNN)", bus->frames, (long long)bus->last_end_ns, busy, latencies);
}

static PyObject *bus_get_now(BusObject *self, void *closure) {
    (void)closure;
    return PyLong_FromLongLong(self->bus.now_ns);
}

static PyObject *bus_get_free(BusObject *self, void *closure) {
    (void)closure;
    return PyLong_FromLongLong(self->bus.bus_free_ns);
}

static PyObject *bus_exact_ratio(PyObject *module, PyObject *args) {
    (void)module;
    long long numerator, divisor;
    if (!PyArg_ParseTuple(args, "LL", &numerator, &divisor)) return NULL;
    return PyFloat_FromDouble(exact_ratio(numerator, divisor));
}

static PyMethodDef bus_methods[] = {
    {"add_node", (PyCFunction)bus_add_node_method, METH_O, "add_node(receive_own) -> node index"},
    {"detach", (PyCFunction)bus_detach_method, METH_O, "detach(node): it leaves the bus"},
    {"submit", (PyCFunction)(void (*)(void))bus_submit_method, METH_FASTCALL,
     "submit(node, arbitration_id, flags, dlc, data) -> queued"},
    {"submit_at", (PyCFunction)(void (*)(void))bus_submit_at_method, METH_FASTCALL,
     "submit_at(node, arbitration_id, flags, dlc, data, ready_ns) -> queued (past the sender faults)"},
    {"send_faults", (PyCFunction)bus_send_faults_method, METH_VARARGS,
     "send_faults(targets, on_faulted): frames of these (node, id) pairs (-1: any) go to on_faulted"},
    {"advance", (PyCFunction)bus_advance_method, METH_O, "advance(until_ns)"},
    {"drain", (PyCFunction)bus_drain_method, METH_O, "drain(node) -> deliveries, oldest first"},
    {"pop", (PyCFunction)bus_pop_method, METH_O, "pop(node) -> the oldest delivery or None"},
    {"drain_frames", (PyCFunction)bus_drain_frames_method, METH_O,
     "drain_frames(node) -> [(arbitration_id, flags, data), ...], oldest first"},
    {"record_to", (PyCFunction)bus_record_to_method, METH_O, "record_to(harness._blf.BlfWriter)"},
    {"statistics", (PyCFunction)bus_statistics_method, METH_NOARGS,
     "statistics() -> (frames, last_end_ns, busy windows, latencies)"},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef bus_getset[] = {
    {"now_ns", (getter)bus_get_now, NULL, "the bus's virtual time", NULL},
    {"bus_free_ns", (getter)bus_get_free, NULL, "when the wire is next free", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject BusType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "harness._kernel.Bus",
    .tp_doc = "The fault-free lockstep CAN bus (bus.c).",
    .tp_basicsize = sizeof(BusObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)bus_object_init,
    .tp_dealloc = (destructor)bus_dealloc,
    .tp_traverse = (traverseproc)bus_traverse,
    .tp_clear = (inquiry)bus_clear,
    .tp_methods = bus_methods,
    .tp_getset = bus_getset,
};

static PyMethodDef module_functions[] = {
    {"exact_ratio", bus_exact_ratio, METH_VARARGS,
     "exact_ratio(n, d) -> n / d rounded once to a double, as Python's int / int (the log's timestamps)"},
    {NULL, NULL, 0, NULL},
};

Bus *bus_of(PyObject *object) {
    if (!PyObject_TypeCheck(object, &BusType)) {
        PyErr_SetString(PyExc_TypeError, "expected a harness._kernel.Bus");
        return NULL;
    }
    return &((BusObject *)object)->bus;
}

int add_bus_type(PyObject *module) {
    return PyModule_AddFunctions(module, module_functions) < 0 ? -1 : PyModule_AddType(module, &BusType);
}
