/* The CPython extension face of prps_rhs.c: a callable type, so that one right-hand-side
   evaluation from Python costs one C call (about 0.1 us) instead of a ctypes call (about 2 us).

   Compiled by prps/fastrhs.py after prps_rhs.c in one translation unit, which it opens with
   Python.h and NumPy's arrayobject.h (defining PRPS_PYTHON). Without the Python headers the
   bridge loads prps_rhs.c alone through ctypes.

   Rhs(P, F, atm, wind, threads, fallback, failed, kind, rep, chart, t_stretch)
       P, F, atm, wind : the packed arrays of prps.parameters (kept alive by the object).
       threads  : threads that share a large batch (attribute, settable).
       fallback : fallback(t, x) is returned for an x that is not a C-contiguous float64 array of
                  shape (..., 24) (lists, other dtypes, views); it converts and calls back.
       failed   : failed(status) is called with the per-state codes when a state is singular;
                  it may raise (the call then raises) or return (the NaN rows are returned).
       kind, rep, chart, t_stretch : the mode (prps.fastrhs.mode_args): which loads and mass
                  kernels, which chart combination, when the lines stretched.
   Rhs(t, x) -> dx, a new array shaped like x. The GIL is released for batches of 64 or more.

   lanes(rhs, m, t, h, t1, x, k, x1, k1, dg, pre, post, threads): a study's lanes
       (prps_rhs_lanes), lane i in the context and mode of the Rhs rhs[i] (a list): m[i] (int64)
       RK4 steps from (t, x, k) (n,), (n, 24), step s by h[s] to t1[s] (steps, n), into x1[s],
       k1[s] (steps, n, 24), dg[s] (steps, n, 8), pre[s], post[s] (steps, n) int32; or, with
       m, t, h, k, pre None, k1 = f(t1, x1) alone. All C-contiguous, written in place.
*/
#include <structmember.h>

typedef struct {
    PyObject_HEAD
    prps_ctx *ctx;
    PyObject *arrays; /* tuple: P, F, atm, wind (their buffers are ctx's pointers) */
    PyObject *fallback;
    PyObject *failed;
    int threads;
    int kind, rep, chart;
    double t_stretch;
} RhsObject;

static const double *buffer_of(PyObject *a, int typenum, const char *what)
{
    if (!PyArray_Check(a) || PyArray_TYPE((PyArrayObject *)a) != typenum ||
        !PyArray_ISCARRAY_RO((PyArrayObject *)a)) {
        PyErr_Format(PyExc_TypeError, "Rhs: %s must be a C-contiguous array of the packed type",
                     what);
        return NULL;
    }
    return (const double *)PyArray_DATA((PyArrayObject *)a);
}

static int Rhs_init(RhsObject *self, PyObject *args, PyObject *kw)
{
    PyObject *P, *F, *atm, *wind, *fallback, *failed;
    int threads, kind, rep, chart;
    double t_stretch;
    if (kw && PyDict_Size(kw)) {
        PyErr_SetString(PyExc_TypeError, "Rhs takes positional arguments only");
        return -1;
    }
    if (!PyArg_ParseTuple(args, "OOOOiOOiiid:Rhs", &P, &F, &atm, &wind, &threads, &fallback,
                          &failed, &kind, &rep, &chart, &t_stretch))
        return -1;
    const double *p = buffer_of(P, NPY_DOUBLE, "P"), *a = buffer_of(atm, NPY_DOUBLE, "atm"),
                 *w = buffer_of(wind, NPY_DOUBLE, "wind");
    const long *f = (const long *)buffer_of(F, NPY_LONG, "F");
    if (!p || !a || !w || !f) return -1;
    if (PyArray_SIZE((PyArrayObject *)P) != PRPS_N_PARAMS ||
        PyArray_SIZE((PyArrayObject *)F) != PRPS_N_FLAGS) {
        PyErr_SetString(PyExc_ValueError, "Rhs: P or F has the wrong length (stale library?)");
        return -1;
    }
    if (chart < 0 || chart >= PRPS_N_CHART_COMBINATIONS || kind < 0 || kind > 2 || rep < 0 ||
        rep > 2) {
        PyErr_SetString(PyExc_ValueError, "Rhs: no such mode");
        return -1;
    }
    if (!PyCallable_Check(fallback) || !PyCallable_Check(failed)) {
        PyErr_SetString(PyExc_TypeError, "Rhs: fallback and failed must be callable");
        return -1;
    }
    prps_ctx *c = prps_rhs_new(p, f, a, w);
    if (!c) {
        PyErr_NoMemory();
        return -1;
    }
    PyObject *arrays = PyTuple_Pack(4, P, F, atm, wind);
    if (!arrays) {
        prps_rhs_free(c);
        return -1;
    }
    if (self->ctx) prps_rhs_free(self->ctx);
    Py_XSETREF(self->arrays, arrays);
    Py_INCREF(fallback);
    Py_XSETREF(self->fallback, fallback);
    Py_INCREF(failed);
    Py_XSETREF(self->failed, failed);
    self->ctx = c;
    self->threads = threads;
    self->kind = kind, self->rep = rep, self->chart = chart, self->t_stretch = t_stretch;
    return 0;
}

static int Rhs_traverse(RhsObject *self, visitproc visit, void *arg)
{
    Py_VISIT(self->arrays);
    Py_VISIT(self->fallback);
    Py_VISIT(self->failed);
    return 0;
}

static int Rhs_clear(RhsObject *self) /* the callbacks may refer back to us (bound methods) */
{
    Py_CLEAR(self->fallback);
    Py_CLEAR(self->failed);
    return 0;
}

static void Rhs_dealloc(RhsObject *self)
{
    PyObject_GC_UnTrack(self);
    Rhs_clear(self);
    Py_CLEAR(self->arrays);
    if (self->ctx) prps_rhs_free(self->ctx);
    self->ctx = NULL;
    Py_TYPE(self)->tp_free((PyObject *)self);
}

#define PRPS_GIL_BATCH 64 /* states from which the GIL is released */

static PyObject *Rhs_call(RhsObject *self, PyObject *args, PyObject *kw)
{
    PyObject *tobj, *xobj;
    if (!self->ctx || !self->fallback || !self->failed) {
        PyErr_SetString(PyExc_RuntimeError, "Rhs: not initialised");
        return NULL;
    }
    if (kw && PyDict_Size(kw)) {
        PyErr_SetString(PyExc_TypeError, "Rhs(t, x) takes positional arguments only");
        return NULL;
    }
    if (!PyArg_UnpackTuple(args, "Rhs", 2, 2, &tobj, &xobj)) return NULL;
    PyArrayObject *x = (PyArrayObject *)xobj;
    if (!PyArray_CheckExact(xobj) || PyArray_TYPE(x) != NPY_DOUBLE || !PyArray_ISCARRAY_RO(x) ||
        PyArray_NDIM(x) < 1 || PyArray_DIM(x, PyArray_NDIM(x) - 1) != NX)
        return PyObject_CallFunctionObjArgs(self->fallback, tobj, xobj, NULL);
    double t = PyFloat_AsDouble(tobj);
    if (t == -1.0 && PyErr_Occurred()) return NULL;
    npy_intp n = PyArray_SIZE(x) / NX;
    PyArrayObject *out =
        (PyArrayObject *)PyArray_SimpleNew(PyArray_NDIM(x), PyArray_DIMS(x), NPY_DOUBLE);
    if (!out) return NULL;
    if (n == 0) return (PyObject *)out;
    int one, *status = n == 1 ? &one : (int *)malloc(sizeof(int) * (size_t)n);
    if (!status) {
        Py_DECREF(out);
        return PyErr_NoMemory();
    }
    const double *xd = (const double *)PyArray_DATA(x);
    double *dx = (double *)PyArray_DATA(out);
    long bad;
    if (n >= PRPS_GIL_BATCH) {
        Py_BEGIN_ALLOW_THREADS
        bad = prps_rhs_eval(self->ctx, self->kind, self->rep, self->chart, self->t_stretch,
                            (long)n, t, xd, dx, status, self->threads);
        Py_END_ALLOW_THREADS
    } else { /* too small for threads anyway (prps_rhs_eval's PRPS_MIN_CHUNK) */
        bad = prps_rhs_eval(self->ctx, self->kind, self->rep, self->chart, self->t_stretch,
                            (long)n, t, xd, dx, status, self->threads);
    }
    if (bad) {
        npy_intp dims[1] = {n};
        PyArrayObject *st = (PyArrayObject *)PyArray_SimpleNew(1, dims, NPY_INT);
        PyObject *r = NULL;
        if (st) {
            int *sd = (int *)PyArray_DATA(st);
            for (npy_intp i = 0; i < n; ++i) sd[i] = status[i];
            r = PyObject_CallOneArg(self->failed, (PyObject *)st);
            Py_DECREF(st);
        }
        if (status != &one) free(status);
        if (!r) {
            Py_DECREF(out);
            return NULL;
        }
        Py_DECREF(r);
        return (PyObject *)out;
    }
    if (status != &one) free(status);
    return (PyObject *)out;
}

static PyMemberDef Rhs_members[] = {
    {"threads", T_INT, offsetof(RhsObject, threads), 0, "threads that share a large batch"},
    {NULL, 0, 0, 0, NULL}};

static PyTypeObject RhsType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "_prps_rhs.Rhs",
    .tp_basicsize = sizeof(RhsObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_traverse = (traverseproc)Rhs_traverse,
    .tp_clear = (inquiry)Rhs_clear,
    .tp_doc = "Rhs(P, F, atm, wind, threads, fallback, failed, kind, rep, chart, t_stretch): "
              "dx = rhs(t, x)",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Rhs_init,
    .tp_dealloc = (destructor)Rhs_dealloc,
    .tp_call = (ternaryfunc)Rhs_call,
    .tp_members = Rhs_members,
};

static PyObject *mod_abi(PyObject *self, PyObject *unused)
{
    return Py_BuildValue("sii", PRPS_TABLE_SHA256, PRPS_N_PARAMS, PRPS_N_FLAGS);
}

static int lane_array(PyObject *a, int typenum, npy_intp n, npy_intp cols, int write)
{
    PyArrayObject *x = (PyArrayObject *)a;
    if (!PyArray_CheckExact(a) || PyArray_TYPE(x) != typenum || !PyArray_ISCARRAY(x) ||
        PyArray_SIZE(x) != n * cols || (write && !PyArray_ISWRITEABLE(x))) {
        PyErr_Format(PyExc_TypeError, "lanes: an array is not C-contiguous of %ld x %ld",
                     (long)n, (long)cols);
        return 0;
    }
    return 1;
}

#define LANE_DATA(a) ((a) == Py_None ? NULL : (double *)PyArray_DATA((PyArrayObject *)(a)))

/* lanes(rhs, m, t, h, t1, x, k, x1, k1, dg, pre, post, threads): prps_rhs_lanes on the Rhs list
   rhs; m, t, h, k, pre None: evaluate only (k1 = f(t1, x1)); dg None: no diagnostics. */
static PyObject *mod_lanes(PyObject *self, PyObject *args)
{
    PyObject *list, *m, *t, *h, *t1, *x, *k, *x1, *k1, *dg, *pre, *post;
    int threads;
    if (!PyArg_ParseTuple(args, "O!OOOOOOOOOOOi:lanes", &PyList_Type, &list, &m, &t, &h, &t1, &x,
                          &k, &x1, &k1, &dg, &pre, &post, &threads))
        return NULL;
    npy_intp n = PyList_GET_SIZE(list), ns = 1;
    int step = h != Py_None;
    if (step && (!PyArray_CheckExact(h) || PyArray_NDIM((PyArrayObject *)h) != 2)) {
        PyErr_SetString(PyExc_TypeError, "lanes: h must be an array of (steps, lanes)");
        return NULL;
    }
    if (step) ns = PyArray_DIM((PyArrayObject *)h, 0);
    npy_intp sn = ns * n; /* the rows of (steps, n, ...) */
    if (!lane_array(t1, NPY_DOUBLE, sn, 1, 0) || !lane_array(k1, NPY_DOUBLE, sn, NX, 1) ||
        !lane_array(post, NPY_INT, sn, 1, 1) || !lane_array(x1, NPY_DOUBLE, sn, NX, step) ||
        (dg != Py_None && !lane_array(dg, NPY_DOUBLE, sn, PRPS_NDIAG, 1)) ||
        (step && (!lane_array(t, NPY_DOUBLE, n, 1, 0) || !lane_array(h, NPY_DOUBLE, sn, 1, 0) ||
                  !lane_array(x, NPY_DOUBLE, n, NX, 0) || !lane_array(k, NPY_DOUBLE, n, NX, 0) ||
                  !lane_array(pre, NPY_INT, sn, 1, 1) || !lane_array(m, NPY_LONG, n, 1, 0) ||
                  dg == Py_None)))
        return NULL;
    if (step)
        for (npy_intp i = 0; i < n; ++i) {
            long mi = ((const long *)PyArray_DATA((PyArrayObject *)m))[i];
            if (mi < 0 || mi > ns) {
                PyErr_Format(PyExc_ValueError, "lanes: m[%ld] = %ld is not in 0..%ld", (long)i, mi,
                             (long)ns);
                return NULL;
            }
        }
    const prps_ctx **c = (const prps_ctx **)malloc(sizeof(prps_ctx *) * (size_t)(n + 1));
    prps_mode *md = (prps_mode *)malloc(sizeof(prps_mode) * (size_t)(n + 1));
    if (!c || !md) {
        free(c), free(md);
        return PyErr_NoMemory();
    }
    for (npy_intp i = 0; i < n; ++i) {
        PyObject *r = PyList_GET_ITEM(list, i);
        if (Py_TYPE(r) != &RhsType || !((RhsObject *)r)->ctx) {
            free(c), free(md);
            PyErr_SetString(PyExc_TypeError, "lanes: rhs must be a list of initialised Rhs");
            return NULL;
        }
        RhsObject *o = (RhsObject *)r;
        c[i] = o->ctx;
        md[i] = (prps_mode){o->kind, o->rep, o->chart, o->t_stretch};
    }
    Py_BEGIN_ALLOW_THREADS
    prps_rhs_lanes(c, md, (long)n, (long)ns,
                   step ? (const long *)PyArray_DATA((PyArrayObject *)m) : NULL,
                   step ? LANE_DATA(t) : NULL, step ? LANE_DATA(h) : NULL,
                   LANE_DATA(t1), step ? LANE_DATA(x) : NULL, step ? LANE_DATA(k) : NULL,
                   LANE_DATA(x1), LANE_DATA(k1), LANE_DATA(dg),
                   step ? (int *)PyArray_DATA((PyArrayObject *)pre) : NULL,
                   (int *)PyArray_DATA((PyArrayObject *)post), threads);
    Py_END_ALLOW_THREADS
    free(c), free(md);
    Py_RETURN_NONE;
}

static PyMethodDef mod_methods[] = {
    {"lanes", mod_lanes, METH_VARARGS,
     "lanes(rhs, m, t, h, t1, x, k, x1, k1, dg, pre, post, threads): a study's lanes"},
    {"abi", mod_abi, METH_NOARGS, "(the parameter table's sha256, packed doubles, flags)"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef prps_module = {PyModuleDef_HEAD_INIT, "_prps_rhs",
                                         "prps's right-hand side in C (see prps.fastrhs)", -1,
                                         mod_methods};

PyMODINIT_FUNC PyInit__prps_rhs(void)
{
    import_array();
    if (PyType_Ready(&RhsType) < 0) return NULL;
    PyObject *m = PyModule_Create(&prps_module);
    if (!m) return NULL;
    Py_INCREF(&RhsType);
    if (PyModule_AddObject(m, "Rhs", (PyObject *)&RhsType) < 0) {
        Py_DECREF(&RhsType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
