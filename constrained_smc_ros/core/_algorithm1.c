/* Algorithm 1 for N channels, compiled: the hot loop of ConstrainedController.step.
 *
 * The reference is the Python code: smc.law_step (eqs. 9, 13, 32-36, with the three typos resolved
 * as docs/theory.md derives) and the loop of controller.py (eq. 66, manifold_offset written out).
 * This file performs the same IEEE-754 double operations in the same order, so its results are bit
 * for bit those of the Python code: it must be compiled without floating-point contraction or
 * reassociation (setup.py passes -ffp-contract=off; never -ffast-math).  test_algorithm1_c.py
 * checks the equality on random inputs in every mode.
 *
 * Units: rad, rad/s, rad/s^2.  No ROS, no I/O, no allocation in the loop.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

/* Per-channel table layout (doubles): margin, eta floor, then SmcParams.law_coefficients. */
enum { T_MARGIN, T_FLOOR, T_A0, T_GM, T_GMAX, T_EPS_B, T_EPS_R, T_KR, T_EPS_C, T_KC0, T_EPS_Q, T_SIZE };

#define MODE_TRACKING 0
#define MODE_C1 1
#define MODE_C2 2

/* smc.law_step: writes (u, mode, sigma_r, sigma_c1, sigma_c2) to out[0..4]. */
static void law(double y, double y_dot, double w, double eta_upper, double eta_lower, double eta_upper_dot,
                double eta_lower_dot, const double *c, double *out)
{
    const double a0 = c[T_A0], gamma_m = c[T_GM], gamma_M = c[T_GMAX], eps_b = c[T_EPS_B], eps_r = c[T_EPS_R];
    const double k_r = c[T_KR], eps_c = c[T_EPS_C], k_c0 = c[T_KC0], eps_q = c[T_EPS_Q];
    double sigma_r = (y_dot - a0 * w) + a0 * y; /* eq. (13) */
    double sigma_c1 = y_dot - eta_upper;        /* eq. (9), s_c1 = +1 */
    double sigma_c2 = -y_dot - eta_lower;       /* eq. (9), s_c2 = -1 */
    double prod = y_dot * sigma_r, den, gamma_b, b_term, sat_r, u_sr;
    /* u_s,r, eq. (32), typo (a) resolved: Gamma_M in the b < 0 branch (eqs. 18-19) */
    if (prod >= 0.0) {
        gamma_b = gamma_m;
        den = prod + eps_b;
    } else {
        gamma_b = gamma_M;
        den = eps_b - prod;
    }
    b_term = den > 0.0 ? ((a0 * (prod / den)) * (y_dot >= 0.0 ? y_dot : -y_dot)) / gamma_b : 0.0;
    den = (sigma_r >= 0.0 ? sigma_r : -sigma_r) + eps_r;
    sat_r = den > 0.0 ? sigma_r / den : 0.0;
    u_sr = -sat_r * (k_r + b_term);
    out[2] = sigma_r;
    out[3] = sigma_c1;
    out[4] = sigma_c2;

    double s, sigma_c, eta_dot;
    if (sigma_c1 > 0.0) {
        s = 1.0;
        sigma_c = sigma_c1;
        eta_dot = eta_upper_dot;
        out[1] = MODE_C1;
    } else if (sigma_c2 > 0.0) {
        s = -1.0;
        sigma_c = sigma_c2;
        eta_dot = eta_lower_dot;
        out[1] = MODE_C2;
    } else {
        out[0] = u_sr;
        out[1] = MODE_TRACKING;
        return;
    }
    double sat_c = sigma_c / (sigma_c + eps_c);
    double p_s = k_c0 + (sat_c * s) * u_sr; /* eq. (36), typo (c): u_s,r */
    double gamma_q, abs_eta_dot, q_s, k_s;
    if (eta_dot <= 0.0) { /* eq. (30): q = -eta_dot >= 0: Gamma_m */
        gamma_q = gamma_m;
        abs_eta_dot = -eta_dot;
    } else {
        gamma_q = gamma_M;
        abs_eta_dot = eta_dot;
    }
    prod = eta_dot * sigma_c;
    den = (prod >= 0.0 ? prod : -prod) + eps_q;
    q_s = den > 0.0 ? prod / den : 0.0;         /* eq. (35) */
    k_s = p_s - (q_s * abs_eta_dot) / gamma_q;  /* eq. (34), typo (b) resolved */
    out[0] = u_sr - (s * k_s) * sat_c;          /* eq. (33) */
}

/* The first n items of a PySequence_Fast result as doubles; -1 with an exception on failure. */
static int items_to_doubles(PyObject *fast, Py_ssize_t n, double *dst)
{
    PyObject **items = PySequence_Fast_ITEMS(fast);
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *o = items[i];
        double v = PyFloat_CheckExact(o) ? PyFloat_AS_DOUBLE(o) : PyFloat_AsDouble(o);
        if (v == -1.0 && PyErr_Occurred())
            return -1;
        dst[i] = v;
    }
    return 0;
}

/* n doubles from a list or tuple (or any sequence) into dst; -1 with an exception on failure. */
static int read_doubles(PyObject *seq, const char *name, Py_ssize_t n, double *dst)
{
    PyObject *fast = PySequence_Fast(seq, name);
    if (fast == NULL)
        return -1;
    int rc = -1;
    if (PySequence_Fast_GET_SIZE(fast) < n)
        PyErr_Format(PyExc_ValueError, "step needs %zd values per argument, got fewer", n);
    else
        rc = items_to_doubles(fast, n, dst);
    Py_DECREF(fast);
    return rc;
}

/* A writable buffer of at least n doubles ('d' format). */
static int get_doubles(PyObject *obj, Py_buffer *view, Py_ssize_t n, int writable, const char *name)
{
    if (PyObject_GetBuffer(obj, view, (writable ? PyBUF_WRITABLE : 0) | PyBUF_FORMAT | PyBUF_C_CONTIGUOUS) < 0)
        return -1;
    if (view->format == NULL || strcmp(view->format, "d") != 0 || view->itemsize != sizeof(double) ||
        view->len < n * (Py_ssize_t)sizeof(double)) {
        PyErr_Format(PyExc_ValueError, "%s must be a buffer of at least %zd doubles", name, n);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

#define MAX_STACK 64

/* 0 if a METH_FASTCALL function got exactly `want` arguments, else -1 with a TypeError. */
static int check_nargs(Py_ssize_t nargs, Py_ssize_t want, const char *name)
{
    if (nargs == want)
        return 0;
    PyErr_Format(PyExc_TypeError, "%s takes %zd arguments, got %zd", name, want, nargs);
    return -1;
}

PyDoc_STRVAR(channels_step_doc,
"channels_step(q, q_dot, w, upper, lower, upper_dot, lower_dot, table, out, eta, nu) -> clamped\n\n"
"The loop of ConstrainedController.step for len(table) / 11 channels: eta = l - margin above the\n"
"floor (eq. 66), then Algorithm 1 per channel.  Writes (u, mode, sigma_r, sigma_c1, sigma_c2) per\n"
"channel to out, (eta upper, eta lower) to eta and u to nu (buffers of doubles); returns whether\n"
"an eta was clamped.  ValueError if an input has fewer values than channels.");

static PyObject *channels_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (check_nargs(nargs, 11, "channels_step") < 0)
        return NULL;
    /* buffers not taken have obj == NULL: `done` releases only those that were */
    Py_buffer tv = {0}, ov = {0}, ev = {0}, nv = {0};
    Py_buffer *const views[4] = {&tv, &ov, &ev, &nv};
    PyObject *result = NULL;
    if (PyObject_GetBuffer(args[7], &tv, PyBUF_FORMAT | PyBUF_C_CONTIGUOUS) < 0)
        return NULL;
    Py_ssize_t n = tv.len / (Py_ssize_t)(T_SIZE * sizeof(double));
    if (tv.format == NULL || strcmp(tv.format, "d") != 0 || n * T_SIZE * (Py_ssize_t)sizeof(double) != tv.len ||
        n < 1 || n > MAX_STACK) {
        PyErr_Format(PyExc_ValueError, "table must hold 11 doubles per channel, 1 to %d channels", MAX_STACK);
        goto done;
    }
    if (get_doubles(args[8], &ov, 5 * n, 1, "out") < 0 || get_doubles(args[9], &ev, 2 * n, 1, "eta") < 0 ||
        get_doubles(args[10], &nv, n, 1, "nu") < 0)
        goto done;
    static const char *names[7] = {"q", "q_dot", "w", "upper", "lower", "upper_dot", "lower_dot"};
    double in[7][MAX_STACK];
    for (int k = 0; k < 7; k++)
        if (read_doubles(args[k], names[k], n, in[k]) < 0)
            goto done;
    {
        const double *table = (const double *)tv.buf;
        double *out = (double *)ov.buf, *eta = (double *)ev.buf, *nu = (double *)nv.buf;
        int clamped = 0;
        for (Py_ssize_t j = 0; j < n; j++) {
            const double *c = table + j * T_SIZE;
            const double m = c[T_MARGIN], f = c[T_FLOOR];
            const double lu = in[3][j], ll = in[4][j];
            double eu = lu - m, el = ll - m; /* eq. (66) */
            if (eu <= f) {
                eu = lu > f ? f : 0.5 * lu;
                clamped = 1;
            }
            if (el <= f) {
                el = ll > f ? f : 0.5 * ll;
                clamped = 1;
            }
            law(in[0][j], in[1][j], in[2][j], eu, el, in[5][j], in[6][j], c, out + 5 * j);
            eta[2 * j] = eu;
            eta[2 * j + 1] = el;
            nu[j] = out[5 * j];
        }
        result = PyBool_FromLong(clamped);
    }
done:
    for (int k = 0; k < 4; k++)
        if (views[k]->obj != NULL)
            PyBuffer_Release(views[k]);
    return result;
}

PyDoc_STRVAR(law_step_doc,
"law_step(y, y_dot, w, eta_upper, eta_lower, eta_upper_dot, eta_lower_dot, coefficients)\n"
"-> (u, mode, sigma_r, sigma_c1, sigma_c2)\n\n"
"smc.law_step compiled (coefficients = SmcParams.law_coefficients), for the equality tests.");

static PyObject *law_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (check_nargs(nargs, 8, "law_step") < 0)
        return NULL;
    double x[7], c[T_SIZE] = {0.0}, out[5];
    for (int k = 0; k < 7; k++) {
        x[k] = PyFloat_AsDouble(args[k]);
        if (x[k] == -1.0 && PyErr_Occurred())
            return NULL;
    }
    if (read_doubles(args[7], "coefficients", T_SIZE - 2, c + 2) < 0)
        return NULL;
    law(x[0], x[1], x[2], x[3], x[4], x[5], x[6], c, out);
    return Py_BuildValue("(diddd)", out[0], (int)out[1], out[2], out[3], out[4]);
}

PyDoc_STRVAR(pack_doubles_doc,
"pack_doubles(dst, *sequences)\n\n"
"Write the values of the sequences one after another into dst, a buffer of exactly as many doubles.");

static PyObject *pack_doubles(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs < 1) {
        PyErr_SetString(PyExc_TypeError, "pack_doubles needs a destination");
        return NULL;
    }
    Py_buffer dv;
    if (PyObject_GetBuffer(args[0], &dv, PyBUF_WRITABLE | PyBUF_FORMAT | PyBUF_C_CONTIGUOUS) < 0)
        return NULL;
    if (dv.format == NULL || strcmp(dv.format, "d") != 0) {
        PyBuffer_Release(&dv);
        PyErr_SetString(PyExc_ValueError, "pack_doubles: dst must be a buffer of doubles");
        return NULL;
    }
    double *dst = (double *)dv.buf;
    Py_ssize_t cap = dv.len / (Py_ssize_t)sizeof(double), pos = 0;
    for (Py_ssize_t k = 1; k < nargs; k++) {
        PyObject *fast = PySequence_Fast(args[k], "pack_doubles: sequences of numbers expected");
        if (fast == NULL)
            goto fail;
        Py_ssize_t m = PySequence_Fast_GET_SIZE(fast);
        if (pos + m > cap) {
            Py_DECREF(fast);
            PyErr_Format(PyExc_ValueError, "pack_doubles: more than %zd values", cap);
            goto fail;
        }
        int rc = items_to_doubles(fast, m, dst + pos);
        Py_DECREF(fast);
        if (rc < 0)
            goto fail;
        pos += m;
    }
    if (pos != cap) {
        PyErr_Format(PyExc_ValueError, "pack_doubles: %zd values for %zd places", pos, cap);
        goto fail;
    }
    PyBuffer_Release(&dv);
    Py_RETURN_NONE;
fail:
    PyBuffer_Release(&dv);
    return NULL;
}

static PyMethodDef methods[] = {
    {"channels_step", (PyCFunction)(void (*)(void))channels_step, METH_FASTCALL, channels_step_doc},
    {"law_step", (PyCFunction)(void (*)(void))law_step, METH_FASTCALL, law_step_doc},
    {"pack_doubles", (PyCFunction)(void (*)(void))pack_doubles, METH_FASTCALL, pack_doubles_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_algorithm1",
    "Algorithm 1 for N channels, compiled (bit for bit the Python reference in smc.py and controller.py).",
    -1, methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__algorithm1(void)
{
    PyObject *m = PyModule_Create(&module);
    if (m != NULL && PyModule_AddIntConstant(m, "TABLE_WIDTH", T_SIZE) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
