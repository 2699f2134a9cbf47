/* The drag-aware MPC's three float recursions, compiled: (B4)'s rollout and (B7)'s Kalman
 * correction and prediction (docs/model.md). Each is a few dozen multiplications in a fixed order;
 * in Python they cost 4-6 us a sample in interpreter overhead, a third of the controller step.
 *
 * The Python side (rollout.py, kalman.py) owns every array and every constant: it passes them in,
 * and these functions only read and write float64 buffers. Each product is written in the order
 * Python evaluated it (left to right), and setup.py compiles with -ffp-contract=off so that no
 * product and sum are fused: the rollout and the correction give the floats the Python code gave,
 * bit for bit, and the prediction its estimate (tests/unit/test_kernels.py keeps that code as the
 * oracle; its covariance went through BLAS there and agrees to rounding).
 *
 * No state, no allocation, no Python objects kept: a pure function of its arguments, so the core
 * stays pure (no clocks, sockets or threads) with this module in it.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

/* A float64 buffer of exactly `length` items (C-contiguous); writable if asked. */
static int get_vector(PyObject *object, Py_buffer *view, Py_ssize_t length, int writable,
                      const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(object, view, flags) < 0) {
        return -1;
    }
    if (view->itemsize != sizeof(double) || view->format == NULL || strcmp(view->format, "d") != 0) {
        PyErr_Format(PyExc_TypeError, "%s must be a float64 array", name);
        PyBuffer_Release(view);
        return -1;
    }
    if (length >= 0 && view->len != length * (Py_ssize_t)sizeof(double)) {
        PyErr_Format(PyExc_ValueError, "%s must hold %zd floats, not %zd", name, length,
                     view->len / (Py_ssize_t)sizeof(double));
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* One buffer argument of a kernel: its position, its length in floats (-1: any), and whether
 * it is written. */
typedef struct {
    int arg;
    Py_ssize_t length;
    int writable;
    const char *name;
} BufferSpec;

static void release_vectors(Py_buffer *views, int count)
{
    for (int i = 0; i < count; i++) {
        PyBuffer_Release(&views[i]);
    }
}

/* Every buffer of `specs`, or none: on an error those already taken are released. */
static int get_vectors(PyObject *const *args, const BufferSpec *specs, int count, Py_buffer *views)
{
    for (int i = 0; i < count; i++) {
        const BufferSpec *spec = &specs[i];
        if (get_vector(args[spec->arg], &views[i], spec->length, spec->writable, spec->name) < 0) {
            release_vectors(views, i);
            return -1;
        }
    }
    return 0;
}

static int get_floats(PyObject *const *args, Py_ssize_t count, double *out)
{
    for (Py_ssize_t i = 0; i < count; i++) {
        out[i] = PyFloat_AsDouble(args[i]);
        if (out[i] == -1.0 && PyErr_Occurred()) {
            return -1;
        }
    }
    return 0;
}

/* A clamp that is Python's min(max(x, -bound), bound), NaN included. */
static double clamp(double x, double bound)
{
    double low = -bound;
    double kept = (low > x) ? low : x;
    return (bound < kept) ? bound : kept;
}

/* rollout(w0, force, drag_error, mass_error, mass, heave_drag, slope, means, steps, out)
 *
 * (B4): per window i of length steps[i] under the mean total thrust means[i], the linearly
 * implicit Euler step of the heave velocity and the drag remainder at the window's mean velocity,
 * written to out[i]. See DragRollout.__call__ for the formula. */
static PyObject *rollout(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != 10) {
        PyErr_Format(PyExc_TypeError, "rollout takes 10 arguments, not %zd", nargs);
        return NULL;
    }
    double f[7];
    if (get_floats(args, 7, f) < 0) {
        return NULL;
    }
    double w = f[0], force = f[1], drag_error = f[2], mass_error = f[3];
    double mass = f[4], heave_drag = f[5], slope = f[6];
    enum { MEANS, STEPS, OUT, N_BUFFERS };
    static const BufferSpec specs[N_BUFFERS] = {
        {7, -1, 0, "means"}, {8, -1, 0, "steps"}, {9, -1, 1, "out"}};
    Py_buffer views[N_BUFFERS];
    if (get_vectors(args, specs, N_BUFFERS, views) < 0) {
        return NULL;
    }
    Py_ssize_t n = views[MEANS].len / (Py_ssize_t)sizeof(double);
    for (int i = STEPS; i < N_BUFFERS; i++) {
        if (views[i].len != views[MEANS].len) {
            PyErr_Format(PyExc_ValueError, "%s must hold %zd floats, not %zd", specs[i].name, n,
                         views[i].len / (Py_ssize_t)sizeof(double));
            release_vectors(views, N_BUFFERS);
            return NULL;
        }
    }
    const double *mean = views[MEANS].buf, *dt = views[STEPS].buf;
    double *remainder = views[OUT].buf;
    double inertia = mass * (1.0 + mass_error);
    double kappa = heave_drag * (1.0 + drag_error) / inertia;
    double drag_n = kappa * mass;
    double share = mass_error / (1.0 + mass_error);
    for (Py_ssize_t i = 0; i < n; i++) {
        double push = mean[i] + force;
        double damping = kappa * fabs(w);
        double following = w + dt[i] * (push / inertia - damping * w) / (1.0 + 2.0 * dt[i] * damping);
        double mid = 0.5 * (w + following);
        remainder[i] = slope * mid - drag_n * fabs(mid) * mid - share * push;
        w = following;
    }
    release_vectors(views, N_BUFFERS);
    Py_RETURN_NONE;
}

/* correct(estimate, P, y_depth, y_pitch, r_z, g0, g1, g2, bound, out_estimate, out_P)
 *
 * (B7)-(B8)'s correction with the measurement y(k): the heave filter's scalar update of (z, w, d_F, dc, mu) =
 * xi[0, 1, 4, 6, 7] with the gain P[:, 0] / (P[0, 0] + r_z), P - K S K^T, the mass and drag
 * errors kept within +-bound; the pitch (theta, q, d_M) = xi[2, 3, 5] on its steady gain g. */
static PyObject *correct(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != 11) {
        PyErr_Format(PyExc_TypeError, "correct takes 11 arguments, not %zd", nargs);
        return NULL;
    }
    double f[7];
    if (get_floats(args + 2, 7, f) < 0) {
        return NULL;
    }
    double y_depth = f[0], y_pitch = f[1], r_z = f[2], g0 = f[3], g1 = f[4], g2 = f[5];
    double bound = f[6];
    enum { XI_IN, P_IN, XI_OUT, P_OUT, N_BUFFERS };
    static const BufferSpec specs[N_BUFFERS] = {
        {0, 8, 0, "estimate"}, {1, 25, 0, "covariance"},
        {9, 8, 1, "out_estimate"}, {10, 25, 1, "out_covariance"}};
    Py_buffer views[N_BUFFERS];
    if (get_vectors(args, specs, N_BUFFERS, views) < 0) {
        return NULL;
    }
    const double *x = views[XI_IN].buf, *P = views[P_IN].buf;
    double *e = views[XI_OUT].buf, *Q = views[P_OUT].buf;
    double s = P[0] + r_z;
    double gain[5], k[5];
    double innovation = y_depth - x[0];
    for (int i = 0; i < 5; i++) {
        gain[i] = P[5 * i] / s;
        k[i] = gain[i] * innovation;
    }
    double pitch = y_pitch - x[2];
    e[0] = x[0] + k[0];
    e[1] = x[1] + k[1];
    e[2] = x[2] + g0 * pitch;
    e[3] = x[3] + g1 * pitch;
    e[4] = x[4] + k[2];
    e[5] = x[5] + g2 * pitch;
    e[6] = clamp(x[6] + k[3], bound);
    e[7] = clamp(x[7] + k[4], bound);
    double corrected[25]; /* then copied: the outputs may be the inputs' own buffers */
    for (int i = 0; i < 5; i++) {
        for (int j = 0; j < 5; j++) {
            corrected[5 * i + j] = P[5 * i + j] - gain[i] * P[5 * j];
        }
    }
    memcpy(Q, corrected, sizeof corrected);
    release_vectors(views, N_BUFFERS);
    Py_RETURN_NONE;
}

/* predict(params, estimate, P, front, rear, out_estimate, out_P)
 *
 * (B7)-(B8) over one sample with the thrusts (front, rear): xi(k+1|k) and the heave covariance
 * J P J^T + Q with J the Jacobian of (z, w, d_F, dc, mu). params, from DragKalman, is
 * [h, m_z, c, B - W, pitch drag, memory, A_p (2x2), B_p (2x2), E_p (2), diag Q (5)]. J is the
 * identity but for its rows z and w and the two memories on the diagonal; the products are the
 * full 5x5x5 sums in index order. */
enum { PREDICT_PARAMS = 21 };

static PyObject *predict(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != 7) {
        PyErr_Format(PyExc_TypeError, "predict takes 7 arguments, not %zd", nargs);
        return NULL;
    }
    double f[2];
    if (get_floats(args + 3, 2, f) < 0) {
        return NULL;
    }
    double front = f[0], rear = f[1];
    enum { PARAMS, XI_IN, P_IN, XI_OUT, P_OUT, N_BUFFERS };
    static const BufferSpec specs[N_BUFFERS] = {
        {0, PREDICT_PARAMS, 0, "params"}, {1, 8, 0, "estimate"}, {2, 25, 0, "covariance"},
        {5, 8, 1, "out_estimate"}, {6, 25, 1, "out_covariance"}};
    Py_buffer views[N_BUFFERS];
    if (get_vectors(args, specs, N_BUFFERS, views) < 0) {
        return NULL;
    }
    const double *c = views[PARAMS].buf, *x = views[XI_IN].buf, *P = views[P_IN].buf;
    double *e = views[XI_OUT].buf, *Q = views[P_OUT].buf;
    double h = c[0], mass = c[1], heave_drag = c[2], surplus = c[3], pitch_drag = c[4];
    double memory = c[5];
    const double *pa = c + 6, *pb = c + 10, *pe = c + 14, *noise = c + 16;
    double z = x[0], w = x[1], theta = x[2], q = x[3], d_f = x[4], d_m = x[5];
    double drag_error = x[6], mass_error = x[7];

    double thrust = front + rear;
    double inertia = mass * (1.0 + mass_error);
    double drag = heave_drag * (1.0 + drag_error);
    double accel = (thrust - surplus + d_f - drag * fabs(w) * w) / inertia;
    double moment = d_m - pitch_drag * fabs(q) * q;
    e[0] = z + h * w + 0.5 * h * h * accel;
    e[1] = w + h * accel;
    e[2] = pa[0] * theta + pa[1] * q + pb[0] * front + pb[1] * rear + pe[0] * moment;
    e[3] = pa[2] * theta + pa[3] * q + pb[2] * front + pb[3] * rear + pe[1] * moment;
    e[4] = d_f;
    e[5] = d_m;
    e[6] = memory * drag_error;
    e[7] = memory * mass_error;

    /* d accel / d(w, d_F, dc, mu); z' = z + h w + h^2 a / 2, w' = w + h a. */
    double partial[4] = {
        -2.0 * drag * fabs(w) / inertia,
        1.0 / inertia,
        -heave_drag * fabs(w) * w / inertia,
        -accel / (1.0 + mass_error),
    };
    double half = 0.5 * h * h;
    double J[25] = {0.0};
    J[0] = 1.0;
    J[5 * 0 + 1] = h + half * partial[0];
    J[5 * 1 + 1] = 1.0 + h * partial[0];
    for (int j = 2; j < 5; j++) {
        J[5 * 0 + j] = half * partial[j - 1];
        J[5 * 1 + j] = h * partial[j - 1];
    }
    J[5 * 2 + 2] = 1.0;
    J[5 * 3 + 3] = memory;
    J[5 * 4 + 4] = memory;
    double JP[25];
    for (int i = 0; i < 5; i++) {
        for (int j = 0; j < 5; j++) {
            double sum = 0.0;
            for (int l = 0; l < 5; l++) {
                sum += J[5 * i + l] * P[5 * l + j];
            }
            JP[5 * i + j] = sum;
        }
    }
    /* (J P) J^T on and above the diagonal, mirrored below: symmetric by construction, as the
     * correction's P - K S K^T = P - K P[:, 0]^T assumes. */
    for (int i = 0; i < 5; i++) {
        for (int j = i; j < 5; j++) {
            double sum = 0.0;
            for (int l = 0; l < 5; l++) {
                sum += JP[5 * i + l] * J[5 * j + l];
            }
            Q[5 * i + j] = Q[5 * j + i] = sum + (i == j ? noise[i] : 0.0);
        }
    }
    release_vectors(views, N_BUFFERS);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"rollout", (PyCFunction)(void (*)(void))rollout, METH_FASTCALL,
     "(B4): the drag remainder of each window, written to out."},
    {"correct", (PyCFunction)(void (*)(void))correct, METH_FASTCALL,
     "(B9): the Kalman correction with y(k), written to the two outputs."},
    {"predict", (PyCFunction)(void (*)(void))predict, METH_FASTCALL,
     "(B7)-(B8): the Kalman prediction over one sample, written to the two outputs."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "_kernels",
    .m_doc = "The drag-aware MPC's float recursions (rollout.py, kalman.py), compiled.",
    .m_size = -1,
    .m_methods = methods,
};

PyMODINIT_FUNC PyInit__kernels(void)
{
    return PyModule_Create(&module);
}
