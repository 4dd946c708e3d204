/* contact._arm_chain: the arm's chain (arm_chain.c) as a Python type for contact/arm_model.py. Chain(rows, bodies,
 * gravity) holds the model; its methods take q and the like as sequences of floats and return tuples. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "arm_chain.h"

typedef struct {
    PyObject_HEAD
    ArmChain chain;
} ChainObject;

/* `count` floats from a sequence of exactly that length, into out; 0 with a TypeError/ValueError naming `what`. */
static int read_doubles(PyObject *sequence, Py_ssize_t count, double *out, const char *what) {
    PyObject *fast = PySequence_Fast(sequence, what);
    if (!fast) return 0;
    if (PySequence_Fast_GET_SIZE(fast) != count) {
        PyErr_Format(PyExc_ValueError, "%s: %zd values expected", what, count);
        Py_DECREF(fast);
        return 0;
    }
    PyObject **items = PySequence_Fast_ITEMS(fast);
    for (Py_ssize_t k = 0; k < count; k++) {
        out[k] = PyFloat_AsDouble(items[k]);
        if (out[k] == -1.0 && PyErr_Occurred()) {
            Py_DECREF(fast);
            return 0;
        }
    }
    Py_DECREF(fast);
    return 1;
}

static PyObject *tuple_of(const double *values, Py_ssize_t count) {
    PyObject *tuple = PyTuple_New(count);
    if (!tuple) return NULL;
    for (Py_ssize_t k = 0; k < count; k++) {
        PyObject *value = PyFloat_FromDouble(values[k]);
        if (!value) {
            Py_DECREF(tuple);
            return NULL;
        }
        PyTuple_SET_ITEM(tuple, k, value);
    }
    return tuple;
}

static int read_body(PyObject *item, ChainBody *body) {
    PyObject *com, *inertia;
    if (!PyArg_ParseTuple(item, "idOO", &body->frame, &body->mass, &com, &inertia)) return 0;
    if (body->frame < 0 || body->frame >= ARM_JOINTS) {
        PyErr_Format(PyExc_ValueError, "Chain: a body's frame %d is not one of 0..%d", body->frame, ARM_JOINTS - 1);
        return 0;
    }
    return read_doubles(com, 3, body->com, "Chain: a body's centre of mass") &&
           read_doubles(inertia, 3, body->inertia, "Chain: a body's inertia diagonal");
}

/* Chain(rows, bodies, gravity): rows ((cos α, sin α, d, offset) × 4), bodies ((frame, mass, com, inertia), ...). */
static int chain_init(ChainObject *self, PyObject *args, PyObject *kwargs) {
    (void)kwargs;
    PyObject *rows, *bodies, *gravity;
    if (!PyArg_ParseTuple(args, "OOO", &rows, &bodies, &gravity)) return -1;
    PyObject *fast_rows = PySequence_Fast(rows, "Chain: rows must be a sequence");
    if (!fast_rows) return -1;
    int ok = PySequence_Fast_GET_SIZE(fast_rows) == ARM_JOINTS;
    if (!ok) PyErr_Format(PyExc_ValueError, "Chain: %d DH rows expected", ARM_JOINTS);
    for (Py_ssize_t j = 0; ok && j < ARM_JOINTS; j++) {
        double row[4];
        ok = read_doubles(PySequence_Fast_GET_ITEM(fast_rows, j), 4, row, "Chain: a DH row");
        DhRow dh = {row[0], row[1], row[2], row[3]};
        self->chain.rows[j] = dh;
    }
    Py_DECREF(fast_rows);
    if (!ok) return -1;
    PyObject *fast_bodies = PySequence_Fast(bodies, "Chain: bodies must be a sequence");
    if (!fast_bodies) return -1;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(fast_bodies);
    ok = n <= ARM_MAX_BODIES;
    if (!ok) PyErr_Format(PyExc_ValueError, "Chain: at most %d bodies", ARM_MAX_BODIES);
    for (Py_ssize_t b = 0; ok && b < n; b++) ok = read_body(PySequence_Fast_GET_ITEM(fast_bodies, b), &self->chain.bodies[b]);
    Py_DECREF(fast_bodies);
    if (!ok) return -1;
    self->chain.n_bodies = (int)n;
    return read_doubles(gravity, 3, self->chain.gravity, "Chain: gravity") ? 0 : -1;
}

static int read_joints(PyObject *const *args, Py_ssize_t nargs, Py_ssize_t wanted, const char *usage,
                       double *first, double *second) {
    if (nargs != wanted) {
        PyErr_SetString(PyExc_TypeError, usage);
        return 0;
    }
    return read_doubles(args[0], ARM_JOINTS, first, "q") &&
           (second == NULL || read_doubles(args[1], ARM_JOINTS, second, usage));
}

static PyObject *chain_gravity_torques(ChainObject *self, PyObject *const *args, Py_ssize_t nargs) {
    double q[ARM_JOINTS], torque[ARM_JOINTS];
    if (!read_joints(args, nargs, 1, "gravity_torques(q)", q, NULL)) return NULL;
    arm_gravity_torques(&self->chain, q, torque);
    return tuple_of(torque, ARM_JOINTS);
}

static PyObject *chain_mass_times(ChainObject *self, PyObject *const *args, Py_ssize_t nargs) {
    double q[ARM_JOINTS], vector[ARM_JOINTS], out[ARM_JOINTS];
    if (!read_joints(args, nargs, 2, "mass_times(q, vector)", q, vector)) return NULL;
    arm_mass_times(&self->chain, q, vector, out);
    return tuple_of(out, ARM_JOINTS);
}

static PyObject *chain_momentum_terms(ChainObject *self, PyObject *const *args, Py_ssize_t nargs) {
    double q[ARM_JOINTS], rate[ARM_JOINTS], momentum[ARM_JOINTS], coriolis[ARM_JOINTS], gravity[ARM_JOINTS];
    if (!read_joints(args, nargs, 2, "momentum_terms(q, rate)", q, rate)) return NULL;
    arm_momentum_terms(&self->chain, q, rate, momentum, coriolis, gravity);
    PyObject *p = tuple_of(momentum, ARM_JOINTS), *c = tuple_of(coriolis, ARM_JOINTS), *g = tuple_of(gravity, ARM_JOINTS);
    PyObject *out = (p && c && g) ? PyTuple_Pack(3, p, c, g) : NULL;
    Py_XDECREF(p);
    Py_XDECREF(c);
    Py_XDECREF(g);
    return out;
}

static PyObject *chain_point_jacobian(ChainObject *self, PyObject *const *args, Py_ssize_t nargs) {
    double q[ARM_JOINTS], local[3], jacobian[3 * ARM_JOINTS];
    if (nargs != 3) {
        PyErr_SetString(PyExc_TypeError, "point_jacobian(q, frame, local)");
        return NULL;
    }
    long frame = PyLong_AsLong(args[1]);
    if (frame == -1 && PyErr_Occurred()) return NULL;
    if (frame < 0 || frame >= ARM_JOINTS) {
        PyErr_Format(PyExc_ValueError, "point_jacobian: frame %ld is not one of 0..%d", frame, ARM_JOINTS - 1);
        return NULL;
    }
    if (!read_doubles(args[0], ARM_JOINTS, q, "q") || !read_doubles(args[2], 3, local, "local")) return NULL;
    arm_point_jacobian(&self->chain, q, (int)frame, local, jacobian);
    return tuple_of(jacobian, 3 * ARM_JOINTS);
}

static PyMethodDef chain_methods[] = {
    {"gravity_torques", (PyCFunction)(void (*)(void))chain_gravity_torques, METH_FASTCALL,
     "gravity_torques(q) -> the torques that hold the arm still [N m]"},
    {"mass_times", (PyCFunction)(void (*)(void))chain_mass_times, METH_FASTCALL, "mass_times(q, x) -> M(q) x"},
    {"momentum_terms", (PyCFunction)(void (*)(void))chain_momentum_terms, METH_FASTCALL,
     "momentum_terms(q, rate) -> (M q_dot, C^T q_dot, g)"},
    {"point_jacobian", (PyCFunction)(void (*)(void))chain_point_jacobian, METH_FASTCALL,
     "point_jacobian(q, frame, local) -> the 3 x 4 Jacobian, row-major"},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject ChainType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "contact._arm_chain.Chain",
    .tp_basicsize = sizeof(ChainObject),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Chain(rows, bodies, gravity): the arm's DH chain in C",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)chain_init,
    .tp_methods = chain_methods,
};

static struct PyModuleDef arm_chain_module = {
    PyModuleDef_HEAD_INIT, "contact._arm_chain", "The arm's DH chain in C (contact/arm_model.py's float path).", -1,
    NULL, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__arm_chain(void) {
    if (PyType_Ready(&ChainType) < 0) return NULL;
    PyObject *module = PyModule_Create(&arm_chain_module);
    if (!module) return NULL;
    if (PyModule_AddObjectRef(module, "Chain", (PyObject *)&ChainType) < 0) {
        Py_DECREF(module);
        return NULL;
    }
    return module;
}
