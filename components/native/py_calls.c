/*
 * The per-step FMI calls (fmi2GetReal, fmi2SetReal, fmi2DoStep) made by the
 * loader straight into the block's Python object, instead of through
 * pythonfmu (used by loader.c once the object has registered itself).
 *
 * They call the same methods of the object with the same arguments that
 * pythonfmu passes (lists of ints and floats; two floats), and read the result
 * the same way, so what a block computes and returns does not change.  What
 * goes away is pythonfmu's cost around each call: a method looked up by name
 * and arguments built from a format string every time, and three strings
 * built to empty its log queue even when the queue is empty.  The block's
 * queued messages (pythonfmu's LogMsg objects) are handed to the loader here,
 * after the call, as pythonfmu would hand them to the host's logger.
 *
 * libpython is not linked: its functions are looked up in the process (the
 * host's interpreter, or the one python_boot.c loaded with global symbols),
 * as interrupt_guard.c does.  Without all of them this path is not used.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <string.h>
#include <sys/types.h>

#include "py_calls.h"

typedef void PyObj;

static struct {
    int state; /* 0 unresolved, 1 usable, -1 not usable */
    int (*is_initialized)(void);
    int (*gil_ensure)(void);
    void (*gil_release)(int);
    PyObj *(*list_new)(ssize_t);
    int (*list_setitem)(PyObj *, ssize_t, PyObj *);
    PyObj *(*list_getitem)(PyObj *, ssize_t);
    ssize_t (*list_size)(PyObj *);
    int (*list_setslice)(PyObj *, ssize_t, ssize_t, PyObj *);
    PyObj *(*long_from_long)(long);
    long (*long_as_long)(PyObj *);
    PyObj *(*float_from_double)(double);
    double (*float_as_double)(PyObj *);
    PyObj *(*call_method)(PyObj *, PyObj *const *, size_t, PyObj *);
    int (*is_true)(PyObj *);
    PyObj *(*getattr)(PyObj *, const char *);
    const char *(*as_utf8)(PyObj *);
    PyObj *(*intern)(const char *);
    void (*decref)(PyObj *);
    PyObj *(*err_occurred)(void);
    void (*err_fetch)(PyObj **, PyObj **, PyObj **);
    void (*err_clear)(void);
    PyObj *(*repr)(PyObj *);
    int (*gil_check)(void);
    PyObj *none;
    PyObj *get_real, *set_real, *do_step;
} py;

#define SYM(field, name) *(void **)&py.field = dlsym(RTLD_DEFAULT, name)

static int resolve(void)
{
    if (py.state) return py.state > 0;
    SYM(is_initialized, "Py_IsInitialized");
    SYM(gil_ensure, "PyGILState_Ensure");
    SYM(gil_release, "PyGILState_Release");
    SYM(list_new, "PyList_New");
    SYM(list_setitem, "PyList_SetItem");
    SYM(list_getitem, "PyList_GetItem");
    SYM(list_size, "PyList_Size");
    SYM(list_setslice, "PyList_SetSlice");
    SYM(long_from_long, "PyLong_FromLong");
    SYM(long_as_long, "PyLong_AsLong");
    SYM(float_from_double, "PyFloat_FromDouble");
    SYM(float_as_double, "PyFloat_AsDouble");
    SYM(call_method, "PyObject_VectorcallMethod");
    SYM(is_true, "PyObject_IsTrue");
    SYM(getattr, "PyObject_GetAttrString");
    SYM(as_utf8, "PyUnicode_AsUTF8");
    SYM(intern, "PyUnicode_InternFromString");
    SYM(decref, "Py_DecRef");
    SYM(err_occurred, "PyErr_Occurred");
    SYM(err_fetch, "PyErr_Fetch");
    SYM(err_clear, "PyErr_Clear");
    SYM(repr, "PyObject_Repr");
    SYM(gil_check, "PyGILState_Check");
    SYM(none, "_Py_NoneStruct");
    void **all = (void **)&py.is_initialized;
    for (void **p = all; p <= (void **)&py.none; p++)
        if (!*p) {
            py.state = -1;
            return 0;
        }
    if (!py.is_initialized()) return 0; /* not yet: try again at the next registration */
    int g = py.gil_ensure();
    py.get_real = py.intern("get_real");
    py.set_real = py.intern("set_real");
    py.do_step = py.intern("do_step");
    if (!py.get_real || !py.set_real || !py.do_step) py.err_clear();
    py.gil_release(g);
    py.state = py.get_real && py.set_real && py.do_step ? 1 : -1;
    return py.state > 0;
}

int slfm_py_available(void) { return resolve(); }

/* The block's object for a host that calls it itself (loader.c, slfm_py_direct): only
 * for a caller of the interpreter these calls use (its PyGILState_Ensure is ours) that
 * holds the GIL on this thread, so the object is never handed to another interpreter,
 * and the caller takes its own reference before it lets the GIL go. */
void *slfm_py_for_host(void *self, const void *host_gil_ensure)
{
    if (!self || !resolve() || host_gil_ensure != (const void *)py.gil_ensure || !py.gil_check()) return NULL;
    return self;
}

static void drop(PyObj *o)
{
    if (o) py.decref(o);
}

/* the pending exception as text, then cleared */
static int failed(const char *what, char *why, size_t why_len)
{
    PyObj *t = NULL, *v = NULL, *tb = NULL;
    py.err_fetch(&t, &v, &tb);
    PyObj *r = (v || t) ? py.repr(v ? v : t) : NULL;
    const char *text = r ? py.as_utf8(r) : NULL;
    snprintf(why, why_len, "%s: the block raised %s", what, text ? text : "an exception");
    drop(r);
    drop(t);
    drop(v);
    drop(tb);
    py.err_clear();
    return -1;
}

/* the block's queued messages, in order, then the queue emptied (pythonfmu's clearLogBuffer) */
static void drain(PyObj *queue, slfm_py_log *log, void *ctx)
{
    ssize_t n = py.list_size(queue);
    if (n <= 0) {
        if (n < 0) py.err_clear();
        return;
    }
    for (ssize_t i = 0; i < n; i++) {
        PyObj *m = py.list_getitem(queue, i);
        PyObj *text = m ? py.getattr(m, "msg") : NULL;
        PyObj *cat = m ? py.getattr(m, "category") : NULL;
        PyObj *st = m ? py.getattr(m, "status") : NULL;
        const char *t = text ? py.as_utf8(text) : NULL;
        const char *c = cat && cat != py.none ? py.as_utf8(cat) : NULL;
        int status = st ? (int)py.long_as_long(st) : 3;
        if (c && !*c) c = NULL; /* pythonfmu passes no category rather than an empty one */
        if (t) log(ctx, status, c, t);
        py.err_clear();
        drop(text);
        drop(cat);
        drop(st);
    }
    if (py.list_setslice(queue, 0, n, NULL) < 0) py.err_clear();
}

/* value references as pythonfmu passes them: Python ints of the C int */
static PyObj *vr_list(const unsigned int *vr, size_t n)
{
    PyObj *list = py.list_new((ssize_t)n);
    for (size_t i = 0; list && i < n; i++) {
        PyObj *x = py.long_from_long((long)(int)vr[i]);
        if (!x) {
            py.decref(list);
            return NULL;
        }
        py.list_setitem(list, (ssize_t)i, x); /* steals x */
    }
    return list;
}

int slfm_py_get_real(void *self, void *queue, const unsigned int *vr, size_t n, double *v, slfm_py_log *log,
                     void *ctx, char *why, size_t why_len)
{
    int g = py.gil_ensure(), rc = 0;
    PyObj *vrs = vr_list(vr, n), *res = NULL;
    if (vrs) {
        PyObj *args[2] = {self, vrs};
        res = py.call_method(py.get_real, args, 2, NULL);
    }
    if (!res) {
        rc = failed("fmi2GetReal", why, why_len);
    } else if (py.list_size(res) != (ssize_t)n) {
        py.err_clear();
        snprintf(why, why_len, "fmi2GetReal: get_real did not return a list of %zu values", n);
        rc = -1;
    } else {
        for (size_t i = 0; i < n && rc == 0; i++) {
            double x = py.float_as_double(py.list_getitem(res, (ssize_t)i));
            if (x == -1.0 && py.err_occurred()) rc = failed("fmi2GetReal", why, why_len);
            else v[i] = x;
        }
    }
    drop(res);
    drop(vrs);
    if (rc == 0) drain(queue, log, ctx);
    py.gil_release(g);
    return rc;
}

int slfm_py_set_real(void *self, void *queue, const unsigned int *vr, size_t n, const double *v,
                     slfm_py_log *log, void *ctx, char *why, size_t why_len)
{
    int g = py.gil_ensure(), rc = 0;
    PyObj *vrs = vr_list(vr, n), *vals = py.list_new((ssize_t)n), *res = NULL;
    for (size_t i = 0; vals && i < n; i++) {
        PyObj *x = py.float_from_double(v[i]);
        if (!x) {
            py.decref(vals);
            vals = NULL;
            break;
        }
        py.list_setitem(vals, (ssize_t)i, x);
    }
    if (vrs && vals) {
        PyObj *args[3] = {self, vrs, vals};
        res = py.call_method(py.set_real, args, 3, NULL);
    }
    if (!res) rc = failed("fmi2SetReal", why, why_len);
    drop(res);
    drop(vrs);
    drop(vals);
    if (rc == 0) drain(queue, log, ctx);
    py.gil_release(g);
    return rc;
}

int slfm_py_do_step(void *self, void *queue, double t, double h, int *ok, slfm_py_log *log, void *ctx,
                    char *why, size_t why_len)
{
    int g = py.gil_ensure(), rc = 0;
    PyObj *pt = py.float_from_double(t), *ph = py.float_from_double(h), *res = NULL;
    if (pt && ph) {
        PyObj *args[3] = {self, pt, ph};
        res = py.call_method(py.do_step, args, 3, NULL);
    }
    if (!res) {
        rc = failed("fmi2DoStep", why, why_len);
    } else {
        int truth = py.is_true(res);
        if (truth < 0) rc = failed("fmi2DoStep", why, why_len);
        else *ok = truth;
    }
    drop(res);
    drop(pt);
    drop(ph);
    if (rc == 0) drain(queue, log, ctx);
    py.gil_release(g);
    return rc;
}
