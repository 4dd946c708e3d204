/* harness._blf: blf.c's BLF writer for Python, a drop-in for python-can 4.6.1's can.io.BLFWriter that writes the
   same bytes. A frame is read from a can.Message as on_message_received reads it (the same attributes, the same
   truthiness, the same channel numbering: None -> the writer's channel, an int or a string's trailing digits
   -> that + 1), or given as (timestamp, arbitration_id, flags, dlc, data[, channel]). */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h> /* T_OBJECT_EX: a __slots__ member */

#include <errno.h>

#include "blf.h"

enum { ATTR_CHANNEL, ATTR_ID, ATTR_EXTENDED, ATTR_REMOTE, ATTR_RX, ATTR_DATA, ATTR_ERROR, ATTR_FD, ATTR_BRS,
       ATTR_ESI, ATTR_DLC, ATTR_TIMESTAMP, ATTR_COUNT };

static const char *const ATTR_NAMES[ATTR_COUNT] = {
    "channel", "arbitration_id", "is_extended_id", "is_remote_frame", "is_rx", "data", "is_error_frame", "is_fd",
    "bitrate_switch", "error_state_indicator", "dlc", "timestamp"};

typedef struct {
    PyObject *writer_type;
    PyObject *struct_error; /* struct.error: what python-can's struct.pack raises for a field out of range */
    PyObject *time_time;    /* time.time: a message without timestamp and no earlier one gets the wall clock */
    PyObject *attr[ATTR_COUNT];
} ModuleState;

/* Where a message type keeps each attribute, when all are plain __slots__ members (can.Message): read there
   instead of through PyObject_GetAttr (a third of write_message's time). Valid while the type's version tag is
   the one seen: any change to the class or a base (PyType_Modified) gives it a new tag. */
typedef struct {
    PyTypeObject *type; /* a strong reference: the pointer cannot be reused while cached */
    unsigned int version;
    Py_ssize_t offset[ATTR_COUNT];
} SlotCache;

typedef struct {
    PyObject_HEAD
    BlfWriter writer;
    SlotCache slots;
    ModuleState *state;
    PyObject *path;         /* os.fspath of the path given, named in every OSError */
    int64_t channel;        /* the default BLF channel (python-can's `channel` argument, used as is) */
    int open;
    PyObject *last_channel; /* the last str channel seen and its number: the hub repeats a few names */
    int64_t last_number;
} WriterObject;

/* --- errors ------------------------------------------------------------------------------------------------- */
static PyObject *raise_status(WriterObject *self, BlfStatus status) {
    switch (status) {
    case BLF_OK:
        return NULL;
    case BLF_EIO:
        if (!errno) errno = EIO;
        return PyErr_SetFromErrnoWithFilenameObject(PyExc_OSError, self->path);
    case BLF_ENOMEM:
        return PyErr_NoMemory();
    case BLF_EZLIB:
        return PyErr_Format(PyExc_ValueError, "%R: zlib refused compression level %d", self->path,
                            self->writer.compression_level);
    case BLF_EFIELD:
        PyErr_SetString(self->state->struct_error, "a frame field is out of the range of its BLF field");
        return NULL;
    case BLF_ENAN:
        return PyErr_Format(PyExc_ValueError, "cannot convert float NaN to integer");
    case BLF_EINF:
        return PyErr_Format(PyExc_OverflowError, "cannot convert float infinity to integer");
    case BLF_ETIME_T:
        return PyErr_Format(PyExc_OverflowError, "timestamp out of range for platform time_t");
    case BLF_EOVERFLOW:
        errno = EOVERFLOW;
        return PyErr_SetFromErrno(PyExc_OSError);
    case BLF_EYEAR:
        return PyErr_Format(PyExc_ValueError, "%R: a timestamp's year is out of range (1..9999)", self->path);
    case BLF_ECLOSED:
        return PyErr_Format(PyExc_ValueError, "%R: I/O operation on a closed BLF writer", self->path);
    }
    return PyErr_Format(PyExc_SystemError, "unknown BLF status %d", (int)status);
}

/* --- reading a frame's fields -------------------------------------------------------------------------------- */

/* An integer field: an int (or __index__) clamped to int64 (blf.c refuses what does not fit its field, as struct
   does); not an integer: struct.error, as struct.pack says. */
static int to_field(WriterObject *self, PyObject *object, int64_t *out) {
    PyObject *number = PyLong_CheckExact(object) ? Py_NewRef(object) : PyNumber_Index(object);
    if (!number) {
        if (!PyErr_ExceptionMatches(PyExc_TypeError)) return -1;
        PyErr_SetString(self->state->struct_error, "required argument is not an integer");
        return -1;
    }
    int overflow;
    long long value = PyLong_AsLongLongAndOverflow(number, &overflow);
    Py_DECREF(number);
    if (value == -1 && PyErr_Occurred()) return -1;
    *out = overflow > 0 ? INT64_MAX : overflow < 0 ? INT64_MIN : (int64_t)value;
    return 0;
}

/* channel2int for a str: the trailing decimal digits (any Unicode Nd, as re's \d) of a string with no newline
   except one at its very end (re.match(r".*?(\d+)$")); -1 when none, *found 0. */
static int string_channel(WriterObject *self, PyObject *text, int64_t *out, int *found) {
#if PY_VERSION_HEX < 0x030C0000
    if (PyUnicode_READY(text) < 0) return -1; /* a no-op, deprecated, from 3.12 */
#endif
    int kind = PyUnicode_KIND(text);
    const void *data = PyUnicode_DATA(text);
    Py_ssize_t end = PyUnicode_GET_LENGTH(text);
    if (end > 0 && PyUnicode_READ(kind, data, end - 1) == '\n') end--;
    Py_ssize_t begin = end;
    while (begin > 0 && Py_UNICODE_ISDECIMAL(PyUnicode_READ(kind, data, begin - 1))) begin--;
    *found = 0;
    if (begin == end) return 0;
    for (Py_ssize_t i = 0; i < begin; i++)
        if (PyUnicode_READ(kind, data, i) == '\n') return 0;
    PyObject *digits = PyUnicode_Substring(text, begin, end);
    PyObject *number = digits ? PyLong_FromUnicodeObject(digits, 10) : NULL; /* int(): its digit limit too */
    Py_XDECREF(digits);
    if (!number) return -1;
    int status = to_field(self, number, out);
    Py_DECREF(number);
    *found = status == 0;
    return status;
}

/* The BLF channel of a message channel: None (or anything not int or str) -> the writer's, else number + 1. */
static int resolve_channel(WriterObject *self, PyObject *channel, int64_t *out) {
    int64_t number = 0;
    int found = 1;
    if (PyLong_Check(channel)) {
        if (to_field(self, channel, &number) < 0) return -1;
    } else if (PyUnicode_Check(channel)) {
        if (channel == self->last_channel) {
            *out = self->last_number;
            return 0;
        }
        if (string_channel(self, channel, &number, &found) < 0) return -1;
    } else {
        found = 0;
    }
    *out = !found ? self->channel : number == INT64_MAX ? number : number + 1;
    if (PyUnicode_CheckExact(channel)) {
        Py_XSETREF(self->last_channel, Py_NewRef(channel));
        self->last_number = *out;
    }
    return 0;
}

/* The timestamp as _add_object takes it: None -> the last frame's, or time.time() when there is none (or it is
   0.0: python-can writes `self.stop_timestamp or time.time()`). */
static int resolve_timestamp(WriterObject *self, PyObject *timestamp, double *out) {
    if (PyFloat_CheckExact(timestamp)) {
        *out = PyFloat_AS_DOUBLE(timestamp);
        return 0;
    }
    if (timestamp == Py_None) {
        if (self->writer.has_stop && self->writer.stop != 0.0) {
            *out = self->writer.stop;
            return 0;
        }
        PyObject *now = PyObject_CallNoArgs(self->state->time_time);
        if (!now) return -1;
        *out = PyFloat_AsDouble(now);
        Py_DECREF(now);
        return *out == -1.0 && PyErr_Occurred() ? -1 : 0;
    }
    *out = PyFloat_AsDouble(timestamp);
    return *out == -1.0 && PyErr_Occurred() ? -1 : 0;
}

/* bytes(data) without a copy for bytes and bytearray; *owned holds what must be released after the write. */
static int resolve_data(PyObject *data, BlfFrame *frame, PyObject **owned) {
    *owned = NULL;
    if (PyByteArray_CheckExact(data)) {
        frame->data = (const uint8_t *)PyByteArray_AS_STRING(data);
        frame->length = (size_t)PyByteArray_GET_SIZE(data);
        return 0;
    }
    if (!PyBytes_CheckExact(data)) {
        data = *owned = PyObject_CallOneArg((PyObject *)&PyBytes_Type, data);
        if (!data) return -1;
    }
    frame->data = (const uint8_t *)PyBytes_AS_STRING(data);
    frame->length = (size_t)PyBytes_GET_SIZE(data);
    return 0;
}

static int write_frame(WriterObject *self, BlfFrame *frame) {
    if (!self->open) {
        raise_status(self, BLF_ECLOSED);
        return -1;
    }
    errno = 0;
    BlfStatus status = blf_write(&self->writer, frame);
    if (status == BLF_OK) return 0;
    raise_status(self, status);
    return -1;
}

/* --- frames from messages ------------------------------------------------------------------------------------ */
static int slot_offset(PyTypeObject *type, PyObject *name, Py_ssize_t *offset) {
    PyObject *descriptor = _PyType_Lookup(type, name); /* borrowed */
    if (!descriptor || !Py_IS_TYPE(descriptor, &PyMemberDescr_Type)) return 0;
    PyMemberDef *member = ((PyMemberDescrObject *)descriptor)->d_member;
    if (member->type != T_OBJECT_EX || (member->flags & READ_RESTRICTED)) return 0;
    *offset = member->offset;
    return 1;
}

/* Whether `type`'s attributes can be read at cached slot offsets (filling the cache for a new type). */
static int slots_known(WriterObject *self, PyTypeObject *type) {
    SlotCache *cache = &self->slots;
    if (cache->type == type && (type->tp_flags & Py_TPFLAGS_VALID_VERSION_TAG) && type->tp_version_tag == cache->version)
        return 1;
    if (type->tp_getattro != PyObject_GenericGetAttr) return 0;
    Py_ssize_t offset[ATTR_COUNT];
    for (int i = 0; i < ATTR_COUNT; i++)
        if (!slot_offset(type, self->state->attr[i], &offset[i])) return 0;
    if (!(type->tp_flags & Py_TPFLAGS_VALID_VERSION_TAG)) return 0; /* the lookups assign one when they can */
    Py_XSETREF(cache->type, (PyTypeObject *)Py_NewRef(type));
    cache->version = type->tp_version_tag;
    memcpy(cache->offset, offset, sizeof offset);
    return 1;
}

/* A new reference to message.<attr>: from its slot when `fast`, else (and for an unset slot, to raise the
   AttributeError) by PyObject_GetAttr. */
static PyObject *attribute(WriterObject *self, PyObject *message, int attr, int fast) {
    if (fast) {
        PyObject *value = *(PyObject **)((char *)message + self->slots.offset[attr]);
        if (value) return Py_NewRef(value);
    }
    return PyObject_GetAttr(message, self->state->attr[attr]);
}

static int message_flag(WriterObject *self, PyObject *message, int fast, int attr, unsigned bit, unsigned *flags) {
    PyObject *value = attribute(self, message, attr, fast);
    if (!value) return -1;
    int truth = PyObject_IsTrue(value);
    Py_DECREF(value);
    if (truth < 0) return -1;
    if (truth) *flags |= bit;
    return 0;
}

static int message_number(WriterObject *self, PyObject *message, int fast, int attr, int64_t *out) {
    PyObject *value = attribute(self, message, attr, fast);
    if (!value) return -1;
    int status = to_field(self, value, out);
    Py_DECREF(value);
    return status;
}

/* arbitration_id, with python-can's `arb_id |= CAN_MSG_EXT` done by Python when it is not an int (a float: the
   TypeError python-can raises); blf.c sets the bit of an int itself. */
static int message_id(WriterObject *self, PyObject *message, int fast, int extended, int64_t *out) {
    PyObject *value = attribute(self, message, ATTR_ID, fast);
    if (!value) return -1;
    if (extended && !PyLong_CheckExact(value)) {
        PyObject *bit = PyLong_FromUnsignedLong(0x80000000ul);
        PyObject *marked = bit ? PyNumber_Or(value, bit) : NULL;
        Py_XDECREF(bit);
        Py_SETREF(value, marked);
        if (!value) return -1;
    }
    int status = to_field(self, value, out);
    Py_DECREF(value);
    return status;
}

/* The fields of a message that are not its payload, read in the order python-can reads them. */
static int message_fields(WriterObject *self, PyObject *message, int fast, BlfFrame *frame) {
    PyObject *channel = attribute(self, message, ATTR_CHANNEL, fast);
    if (!channel) return -1;
    int status = resolve_channel(self, channel, &frame->channel);
    Py_DECREF(channel);
    unsigned flags = 0, rx = 0;
    if (status < 0 || message_flag(self, message, fast, ATTR_EXTENDED, BLF_EXTENDED, &flags) < 0 ||
        message_id(self, message, fast, flags & BLF_EXTENDED, &frame->arbitration_id) < 0 ||
        message_flag(self, message, fast, ATTR_REMOTE, BLF_REMOTE, &flags) < 0 ||
        message_flag(self, message, fast, ATTR_RX, 1, &rx) < 0 ||
        message_flag(self, message, fast, ATTR_ERROR, BLF_ERROR, &flags) < 0)
        return -1;
    if (!rx) flags |= BLF_TX;
    if (!(flags & BLF_ERROR)) {
        if (message_flag(self, message, fast, ATTR_FD, BLF_FD, &flags) < 0) return -1;
        if ((flags & BLF_FD) && (message_flag(self, message, fast, ATTR_BRS, BLF_BRS, &flags) < 0 ||
                                 message_flag(self, message, fast, ATTR_ESI, BLF_ESI, &flags) < 0))
            return -1;
    }
    frame->flags = flags;
    return message_number(self, message, fast, ATTR_DLC, &frame->dlc);
}

static int write_one_message(WriterObject *self, PyObject *message) {
    BlfFrame frame;
    int fast = slots_known(self, Py_TYPE(message));
    if (message_fields(self, message, fast, &frame) < 0) return -1;
    PyObject *timestamp = attribute(self, message, ATTR_TIMESTAMP, fast);
    if (!timestamp) return -1;
    int status = resolve_timestamp(self, timestamp, &frame.timestamp);
    Py_DECREF(timestamp);
    PyObject *data = status < 0 ? NULL : attribute(self, message, ATTR_DATA, fast), *owned = NULL;
    if (!data) return -1;
    /* the payload last: no Python code runs between taking its pointer and the write */
    status = resolve_data(data, &frame, &owned);
    if (status == 0) status = write_frame(self, &frame);
    Py_XDECREF(owned);
    Py_DECREF(data);
    return status;
}

static PyObject *writer_write_message(PyObject *op, PyObject *message) {
    return write_one_message((WriterObject *)op, message) < 0 ? NULL : Py_NewRef(Py_None);
}

/* --- frames from fields --------------------------------------------------------------------------------------- */
#define ALL_FLAGS (BLF_EXTENDED | BLF_REMOTE | BLF_TX | BLF_FD | BLF_BRS | BLF_ESI | BLF_ERROR)

/* (timestamp, arbitration_id, flags, dlc, data[, channel]) */
static int write_fields(WriterObject *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 5 && nargs != 6) {
        PyErr_Format(PyExc_TypeError, "a frame is (timestamp, arbitration_id, flags, dlc, data[, channel]), "
                                      "not %zd values", nargs);
        return -1;
    }
    BlfFrame frame;
    int64_t flags;
    if (resolve_timestamp(self, args[0], &frame.timestamp) < 0 || to_field(self, args[1], &frame.arbitration_id) < 0 ||
        to_field(self, args[2], &flags) < 0 || to_field(self, args[3], &frame.dlc) < 0 ||
        resolve_channel(self, nargs == 6 ? args[5] : Py_None, &frame.channel) < 0)
        return -1;
    if (flags < 0 || flags & ~(int64_t)ALL_FLAGS) {
        PyErr_Format(PyExc_ValueError, "flags 0x%llX: only EXTENDED, REMOTE, TX, FD, BRS, ESI, ERROR (0x%X)",
                     (long long)flags, ALL_FLAGS);
        return -1;
    }
    frame.flags = (unsigned)flags;
    PyObject *owned;
    if (resolve_data(args[4], &frame, &owned) < 0) return -1;
    int status = write_frame(self, &frame);
    Py_XDECREF(owned);
    return status;
}

static PyObject *writer_write(PyObject *op, PyObject *const *args, Py_ssize_t nargs) {
    return write_fields((WriterObject *)op, args, nargs) < 0 ? NULL : Py_NewRef(Py_None);
}

static PyObject *writer_write_many(PyObject *op, PyObject *frames) {
    WriterObject *self = (WriterObject *)op;
    PyObject *iterator = PyObject_GetIter(frames), *item;
    if (!iterator) return NULL;
    Py_ssize_t written = 0;
    while ((item = PyIter_Next(iterator))) {
        int status = -1;
        if (PyTuple_Check(item))
            status = write_fields(self, &PyTuple_GET_ITEM(item, 0), PyTuple_GET_SIZE(item));
        else
            PyErr_Format(PyExc_TypeError, "write_many takes tuples, not %.100s", Py_TYPE(item)->tp_name);
        Py_DECREF(item);
        if (status < 0) break;
        written++;
    }
    Py_DECREF(iterator);
    return PyErr_Occurred() ? NULL : PyLong_FromSsize_t(written);
}

/* --- lifetime ------------------------------------------------------------------------------------------------- */
static PyObject *writer_close(PyObject *op, PyObject *unused) {
    (void)unused;
    WriterObject *self = (WriterObject *)op;
    if (!self->open) Py_RETURN_NONE;
    self->open = 0;
    errno = 0;
    BlfStatus status = blf_close(&self->writer);
    return status == BLF_OK ? Py_NewRef(Py_None) : raise_status(self, status);
}

static PyObject *writer_enter(PyObject *op, PyObject *unused) {
    (void)unused;
    return Py_NewRef(op);
}

static PyObject *writer_exit(PyObject *op, PyObject *const *args, Py_ssize_t nargs) {
    (void)args, (void)nargs;
    return writer_close(op, NULL);
}

static PyObject *writer_new(PyTypeObject *type, PyObject *args, PyObject *kwargs) {
    static char *keywords[] = {"path", "channel", "compression_level", "max_container_size", NULL};
    PyObject *path;
    long long channel = 1;
    int level = BLF_DEFAULT_COMPRESSION;
    Py_ssize_t max_container = BLF_MAX_CONTAINER_SIZE;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "O|Lin:BlfWriter", keywords, &path, &channel, &level,
                                     &max_container))
        return NULL;
    if (level < -1 || level > 9) return PyErr_Format(PyExc_ValueError, "compression_level %d: -1..9", level);
    if (max_container <= 0) return PyErr_Format(PyExc_ValueError, "max_container_size %zd: > 0", max_container);
    PyObject *encoded = NULL, *fspath = PyOS_FSPath(path);
    if (!fspath || !PyUnicode_FSConverter(fspath, &encoded)) {
        Py_XDECREF(fspath);
        return NULL;
    }
    WriterObject *self = (WriterObject *)type->tp_alloc(type, 0);
    if (!self) {
        Py_DECREF(fspath), Py_DECREF(encoded);
        return NULL;
    }
    self->state = PyType_GetModuleState(type);
    self->path = fspath;
    self->channel = channel;
    errno = 0;
    BlfStatus status = blf_open(&self->writer, PyBytes_AS_STRING(encoded), level, (size_t)max_container);
    Py_DECREF(encoded);
    if (status != BLF_OK) {
        raise_status(self, status);
        Py_DECREF(self);
        return NULL;
    }
    self->open = 1;
    return (PyObject *)self;
}

/* Finalizes an unclosed writer (flush and header, readable), unlike python-can, whose unstopped writer loses its
   buffer; a failure then is reported as unraisable. */
static void writer_dealloc(PyObject *op) {
    WriterObject *self = (WriterObject *)op;
    PyTypeObject *type = Py_TYPE(op);
    if (self->open) {
#if PY_VERSION_HEX >= 0x030C0000
        PyObject *raised = PyErr_GetRaisedException();
#else
        PyObject *type_, *value, *traceback;
        PyErr_Fetch(&type_, &value, &traceback);
#endif
        PyObject *result = writer_close(op, NULL);
        if (result) Py_DECREF(result);
        else PyErr_WriteUnraisable(op);
#if PY_VERSION_HEX >= 0x030C0000
        PyErr_SetRaisedException(raised);
#else
        PyErr_Restore(type_, value, traceback);
#endif
    }
    blf_discard(&self->writer);
    Py_XDECREF(self->path);
    Py_XDECREF(self->last_channel);
    Py_XDECREF(self->slots.type);
    type->tp_free(op);
    Py_DECREF(type);
}

/* --- attributes ------------------------------------------------------------------------------------------------ */
static PyObject *get_path(PyObject *op, void *unused) {
    (void)unused;
    return Py_NewRef(((WriterObject *)op)->path);
}

static PyObject *get_closed(PyObject *op, void *unused) {
    (void)unused;
    return PyBool_FromLong(!((WriterObject *)op)->open);
}

static PyObject *get_object_count(PyObject *op, void *unused) {
    (void)unused;
    return PyLong_FromUnsignedLongLong(((WriterObject *)op)->writer.object_count);
}

static PyObject *get_channel(PyObject *op, void *unused) {
    (void)unused;
    return PyLong_FromLongLong(((WriterObject *)op)->channel);
}

static PyGetSetDef writer_getset[] = {
    {"path", get_path, NULL, "the path written (os.fspath of the one given)", NULL},
    {"closed", get_closed, NULL, "whether close() ran", NULL},
    {"object_count", get_object_count, NULL, "objects written (the header's count)", NULL},
    {"channel", get_channel, NULL, "the BLF channel of frames whose channel is None", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

/* The writer's C struct for the compiled lockstep bus (harness._kernel.Bus.record_to), which writes its frames
 * into the same file in the same order; the capsule holds no reference: the caller keeps the writer alive. */
static PyObject *writer_capsule(PyObject *op, PyObject *unused) {
    (void)unused;
    WriterObject *self = (WriterObject *)op;
    return PyCapsule_New(&self->writer, "harness._blf.BlfWriter", NULL);
}

static PyMethodDef writer_methods[] = {
    {"capsule", writer_capsule, METH_NOARGS, "capsule() -> the C writer, for harness._kernel.Bus.record_to"},
    {"write", (PyCFunction)(void (*)(void))writer_write, METH_FASTCALL,
     "write(timestamp, arbitration_id, flags, dlc, data, channel=None): one frame; flags of EXTENDED, REMOTE, TX, "
     "FD, BRS, ESI, ERROR; dlc as can.Message.dlc (the byte count for FD); channel as can.Message.channel"},
    {"write_message", writer_write_message, METH_O, "write_message(msg): one can.Message, as BLFWriter would"},
    {"on_message_received", writer_write_message, METH_O, "the can.Listener name of write_message"},
    {"write_many", writer_write_many, METH_O, "write_many(frames): write() for each tuple; returns the count"},
    {"close", writer_close, METH_NOARGS, "flush, rewrite the header with the statistics, close (idempotent)"},
    {"stop", writer_close, METH_NOARGS, "the can.Listener name of close"},
    {"__enter__", writer_enter, METH_NOARGS, NULL},
    {"__exit__", (PyCFunction)(void (*)(void))writer_exit, METH_FASTCALL, NULL},
    {NULL, NULL, 0, NULL},
};

static PyType_Slot writer_slots[] = {
    {Py_tp_new, writer_new},
    {Py_tp_dealloc, writer_dealloc},
    {Py_tp_methods, writer_methods},
    {Py_tp_getset, writer_getset},
    {Py_tp_doc, "BlfWriter(path, channel=1, compression_level=-1, max_container_size=131072): writes the BLF file "
                "python-can 4.6.1's can.io.BLFWriter writes for the same frames, byte for byte. OSError naming the "
                "path when it cannot be opened or written."},
    {0, NULL},
};

static PyType_Spec writer_spec = {"harness._blf.BlfWriter", sizeof(WriterObject), 0,
                                  Py_TPFLAGS_DEFAULT | Py_TPFLAGS_IMMUTABLETYPE, writer_slots};

/* --- the module ------------------------------------------------------------------------------------------------ */
static PyObject *imported(const char *module, const char *name) {
    PyObject *imported_module = PyImport_ImportModule(module);
    if (!imported_module) return NULL;
    PyObject *attribute = PyObject_GetAttrString(imported_module, name);
    Py_DECREF(imported_module);
    return attribute;
}

static int module_exec(PyObject *module) {
    ModuleState *state = PyModule_GetState(module);
    state->struct_error = imported("struct", "error");
    state->time_time = imported("time", "time");
    if (!state->struct_error || !state->time_time) return -1;
    for (int i = 0; i < ATTR_COUNT; i++)
        if (!(state->attr[i] = PyUnicode_InternFromString(ATTR_NAMES[i]))) return -1;
    state->writer_type = PyType_FromModuleAndSpec(module, &writer_spec, NULL);
    if (!state->writer_type || PyModule_AddObjectRef(module, "BlfWriter", state->writer_type) < 0) return -1;
    static const struct { const char *name; long value; } constants[] = {
        {"EXTENDED", BLF_EXTENDED}, {"REMOTE", BLF_REMOTE}, {"TX", BLF_TX}, {"FD", BLF_FD}, {"BRS", BLF_BRS},
        {"ESI", BLF_ESI}, {"ERROR", BLF_ERROR}, {"MAX_CONTAINER_SIZE", BLF_MAX_CONTAINER_SIZE}};
    for (size_t i = 0; i < sizeof constants / sizeof constants[0]; i++)
        if (PyModule_AddIntConstant(module, constants[i].name, constants[i].value) < 0) return -1;
    return 0;
}

static int module_traverse(PyObject *module, visitproc visit, void *arg) {
    ModuleState *state = PyModule_GetState(module);
    Py_VISIT(state->writer_type);
    Py_VISIT(state->struct_error);
    Py_VISIT(state->time_time);
    return 0;
}

static int module_clear(PyObject *module) {
    ModuleState *state = PyModule_GetState(module);
    Py_CLEAR(state->writer_type);
    Py_CLEAR(state->struct_error);
    Py_CLEAR(state->time_time);
    for (int i = 0; i < ATTR_COUNT; i++) Py_CLEAR(state->attr[i]);
    return 0;
}

static void module_free(void *module) { module_clear(module); }

static PyModuleDef_Slot module_slots[] = {{Py_mod_exec, module_exec}, {0, NULL}};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, "harness._blf",
    "A compiled BLF writer, byte-identical to python-can 4.6.1's can.io.BLFWriter (blf.c).", sizeof(ModuleState),
    NULL, module_slots, module_traverse, module_clear, module_free};

PyMODINIT_FUNC PyInit__blf(void) { return PyModuleDef_Init(&module_def); }
