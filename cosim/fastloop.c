/* The co-simulation master's stepping loop in C (cosim/fastloop.py builds and loads it).
 *
 * cosim_run() runs communication steps k = k_begin .. k_end - 1 of the exchange that
 * cosim/master.py compiles, exactly as the Python loop of Master._run does:
 *
 *     t = t0 + k h
 *     exchange at t: the Gauss-Seidel list at k = 0 and for Gauss-Seidel runs, else Jacobi's
 *     if k % interval == 0 or k == n_steps: the extra gets, times[row] = t,
 *         rec[row, j] = bus[rec_idx[j]], row += 1
 *     if k == n_steps: stop
 *     fmi2DoStep(t, h) on every FMU in order
 *
 * Values are only copied (double -> double, int -> double, double -> int by truncation as
 * numpy's assignment does), so both loops record bit-identical results. A status above
 * fmi2Warning stops the run at once; the plan then tells which list, which call, the status
 * and the step, and Python raises the FmuError with the FMU's log.
 *
 * No FMI header is needed: the calls are made through the FMI 2.0 signatures
 *   fmi2Status fmi2GetReal(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[])
 *   (likewise Set/Integer/Boolean; fmi2Integer and fmi2Boolean are int)
 *   fmi2Status fmi2DoStep(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean)
 * or, for ops flagged OP_FMI3, the FMI 3.0 ones (whole arrays: nValues is the op's spare field)
 *   fmi3Status fmi3GetFloat64(fmi3Instance, const fmi3ValueReference[], size_t, fmi3Float64[],
 *                             size_t nValues)   (likewise Set/Int32; fmi3Int32 is int32_t)
 *   fmi3Status fmi3DoStep(fmi3Instance, fmi3Float64, fmi3Float64, fmi3Boolean,
 *                         fmi3Boolean*, fmi3Boolean*, fmi3Boolean*, fmi3Float64*)
 * (fmi3Boolean is bool: Boolean buffers are bytes, 0 or 1 on the way in, 0.0 or 1.0 on the bus).
 */
#include <stdbool.h>
#if !defined(_WIN32) && !defined(_POSIX_C_SOURCE)
#define _POSIX_C_SOURCE 199309L /* clock_gettime under -std=c99 */
#endif
#include <stddef.h>
#include <stdint.h>
#ifdef _WIN32
#include <windows.h>
#define COSIM_EXPORT __declspec(dllexport)
#else
#include <time.h>
#define COSIM_EXPORT
#endif

#define COSIM_KERNEL_VERSION 4

typedef void (*any_fn)(void);
typedef int (*xfer_fn)(void*, const unsigned int*, size_t, void*);
typedef int (*step_fn)(void*, double, double, int);
typedef int (*xfer3_fn)(void*, const unsigned int*, size_t, void*, size_t);
typedef int (*step3_fn)(void*, double, double, bool, bool*, bool*, bool*, double*);

#define OP_FMI3 8 /* flag: an FMI 3.0 call (xfer3_fn / step3_fn) */
#define COSIM_TERMINATE 6 /* fmi3DoStep set terminateSimulation: the run stops (not an FMI status) */

enum {
    OP_DIRECT = 0,        /* fn(comp, vr, n, buf): buf is the bus slice itself */
    OP_SET_GATHER = 1,    /* buf[i] = bus[idx[i]] (double), then fn */
    OP_GET_SCATTER = 2,   /* fn, then bus[idx[i]] = buf[i] (double) */
    OP_SET_GATHER_I = 3,  /* buf[i] = (int)bus[idx[i]], then fn */
    OP_GET_SCATTER_I = 4, /* fn, then bus[idx[i]] = (double)buf[i] (int) */
    OP_SET_GATHER_B = 5,  /* buf[i] = bus[idx[i]] != 0 (bool, FMI 3 Booleans), then fn */
    OP_GET_SCATTER_B = 6  /* fn, then bus[idx[i]] = buf[i] ? 1.0 : 0.0 (bool) */
};

typedef struct {
    int64_t code;
    any_fn fn;                /* an xfer_fn, or a step_fn in the doStep list */
    void* comp;
    const unsigned int* vr;
    int64_t n;
    void* buf;
    const intptr_t* idx;
    int64_t spare;            /* OP_FMI3 transfers: nValues */
} cosim_op;

typedef struct {
    const cosim_op* gs;       /* Gauss-Seidel exchange */
    int64_t n_gs;
    const cosim_op* jac;      /* the exchange for k > 0 (== gs for Gauss-Seidel runs) */
    int64_t n_jac;
    const cosim_op* extra;    /* recorded variables read on recording steps only */
    int64_t n_extra;
    const cosim_op* steps;    /* fmi2DoStep: fn, comp */
    int64_t n_steps_ops;
    double* bus;
    const intptr_t* rec_idx;
    int64_t n_rec;
    double* times;            /* [rows] */
    double* rec;              /* [rows][n_rec], C order */
    double t0, h;
    int64_t interval;
    int64_t n_steps;          /* the run's last communication point */
    /* in/out */
    int64_t row;              /* next row to record */
    int64_t k;                /* out: the step being done when it stopped / next step */
    int64_t err_list;         /* out: 0 gs, 1 jac, 2 extra, 3 doStep; -1 none */
    int64_t err_op;           /* out: index in that list */
    int64_t err_status;       /* out: the status */
    int64_t finished;         /* out: 1 once k == n_steps was recorded */
    /* optional profile: if ns != NULL, (nanoseconds, calls) pairs per op are added there,
       laid out as gs, jac, extra, steps, then the record copy */
    int64_t* ns;
} cosim_plan;

static int64_t now_ns(void) {
#ifdef _WIN32
    static LARGE_INTEGER f;
    LARGE_INTEGER c;
    if (!f.QuadPart) QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (int64_t)((double)c.QuadPart * 1e9 / (double)f.QuadPart);
#else
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
#endif
}

static int run_ops(const cosim_op* ops, int64_t n_ops, double* bus, int64_t* err_op,
                   int64_t* ns) {
    int64_t i, j;
    for (i = 0; i < n_ops; i++) {
        const cosim_op* o = &ops[i];
        int st;
        int64_t tic = ns ? now_ns() : 0;
        const int64_t code = o->code & ~(int64_t)OP_FMI3;
        switch (code) {
        case OP_SET_GATHER: {
            double* b = (double*)o->buf;
            const int64_t nb = (o->code & OP_FMI3) ? o->spare : o->n;
            for (j = 0; j < nb; j++) b[j] = bus[o->idx[j]];
            break;
        }
        case OP_SET_GATHER_I: {
            int* b = (int*)o->buf;
            const int64_t nb = (o->code & OP_FMI3) ? o->spare : o->n;
            for (j = 0; j < nb; j++) b[j] = (int)bus[o->idx[j]];
            break;
        }
        case OP_SET_GATHER_B: {
            bool* b = (bool*)o->buf;
            const int64_t nb = (o->code & OP_FMI3) ? o->spare : o->n;
            for (j = 0; j < nb; j++) b[j] = bus[o->idx[j]] != 0.0;
            break;
        }
        default: break;
        }
        /* the buffer holds n values (FMI 2) or nValues = spare (FMI 3 arrays) */
        const int64_t nb = (o->code & OP_FMI3) ? o->spare : o->n;
        if (o->code & OP_FMI3)
            st = ((xfer3_fn)o->fn)(o->comp, o->vr, (size_t)o->n, o->buf, (size_t)o->spare);
        else
            st = ((xfer_fn)o->fn)(o->comp, o->vr, (size_t)o->n, o->buf);
        if (st > 1) { /* Discard, Error, Fatal (Warning is only logged) */
            *err_op = i;
            return st;
        }
        if (code == OP_GET_SCATTER) {
            const double* b = (const double*)o->buf;
            for (j = 0; j < nb; j++) bus[o->idx[j]] = b[j];
        } else if (code == OP_GET_SCATTER_I) {
            const int* b = (const int*)o->buf;
            for (j = 0; j < nb; j++) bus[o->idx[j]] = (double)b[j];
        } else if (code == OP_GET_SCATTER_B) {
            const bool* b = (const bool*)o->buf;
            for (j = 0; j < nb; j++) bus[o->idx[j]] = b[j] ? 1.0 : 0.0;
        }
        if (ns) {
            ns[2 * i] += now_ns() - tic;
            ns[2 * i + 1]++;
        }
    }
    return 0;
}

COSIM_EXPORT int cosim_kernel_version(void) { return COSIM_KERNEL_VERSION; }

/* What a profiled interval adds to the call it times: the mean of back-to-back clock reads
   (nanoseconds), to be subtracted per call. */
COSIM_EXPORT double cosim_clock_ns(int64_t reps) {
    int64_t i, sum = 0;
    for (i = 0; i < reps; i++) {
        int64_t tic = now_ns();
        sum += now_ns() - tic;
    }
    return reps > 0 ? (double)sum / (double)reps : 0.0;
}

COSIM_EXPORT int64_t cosim_plan_size(void) { return (int64_t)sizeof(cosim_plan); }

COSIM_EXPORT int64_t cosim_op_size(void) { return (int64_t)sizeof(cosim_op); }

/* Runs steps k_begin .. k_end - 1 (at most up to n_steps); returns 0 or the failing status. */
COSIM_EXPORT int cosim_run(cosim_plan* p, int64_t k_begin, int64_t k_end) {
    int64_t k, i, j;
    int64_t* ns = p->ns;
    int64_t* ns_gs = ns;
    int64_t* ns_jac = ns ? ns + 2 * p->n_gs : NULL;
    int64_t* ns_extra = ns ? ns_jac + 2 * p->n_jac : NULL;
    int64_t* ns_step = ns ? ns_extra + 2 * p->n_extra : NULL;
    int64_t* ns_rec = ns ? ns_step + 2 * p->n_steps_ops : NULL;
    double* bus = p->bus;
    p->err_list = -1;
    if (k_end > p->n_steps + 1) k_end = p->n_steps + 1;
    for (k = k_begin; k < k_end; k++) {
        const double t = p->t0 + (double)k * p->h;
        int st;
        p->k = k;
        if (k == 0 || p->jac == p->gs) {
            st = run_ops(p->gs, p->n_gs, bus, &p->err_op, ns_gs);
            if (st) { p->err_list = 0; p->err_status = st; return st; }
        } else {
            st = run_ops(p->jac, p->n_jac, bus, &p->err_op, ns_jac);
            if (st) { p->err_list = 1; p->err_status = st; return st; }
        }
        if (k % p->interval == 0 || k == p->n_steps) {
            int64_t tic;
            double* dst;
            st = run_ops(p->extra, p->n_extra, bus, &p->err_op, ns_extra);
            if (st) { p->err_list = 2; p->err_status = st; return st; }
            tic = ns ? now_ns() : 0;
            p->times[p->row] = t;
            dst = p->rec + p->row * p->n_rec;
            for (j = 0; j < p->n_rec; j++) dst[j] = bus[p->rec_idx[j]];
            p->row++;
            if (ns) {
                ns_rec[0] += now_ns() - tic;
                ns_rec[1]++;
            }
        }
        if (k == p->n_steps) {
            p->finished = 1;
            p->k = k;
            return 0;
        }
        for (i = 0; i < p->n_steps_ops; i++) {
            const cosim_op* o = &p->steps[i];
            int64_t tic = ns ? now_ns() : 0;
            if (o->code & OP_FMI3) {
                bool event = false, terminate = false, early = false;
                double last = t;
                st = ((step3_fn)o->fn)(o->comp, t, p->h, true, &event, &terminate, &early, &last);
                if (st <= 1 && terminate) st = COSIM_TERMINATE;
            } else {
                st = ((step_fn)o->fn)(o->comp, t, p->h, 1);
            }
            if (st > 1) {
                p->err_list = 3;
                p->err_op = i;
                p->err_status = st;
                return st;
            }
            if (ns) {
                ns_step[2 * i] += now_ns() - tic;
                ns_step[2 * i + 1]++;
            }
        }
    }
    p->k = k;
    return 0;
}
