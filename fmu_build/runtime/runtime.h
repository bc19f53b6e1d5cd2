/* FMI-version-neutral core of the runtime: instance data, evaluation of the generated
 * functions, the CS integrator, FMU-state (de)serialization.  fmi2.c adds the FMI 2.0 API
 * (state machine, argument checks, callbacks) on top; an FMI 3 layer would do the same. */
#ifndef SIP_RUNTIME_H
#define SIP_RUNTIME_H

#include <stddef.h>
#include "model.h"

/* Status codes, numerically equal to fmi2Status. */
enum { RT_OK = 0, RT_WARNING = 1, RT_DISCARD = 2, RT_ERROR = 3, RT_FATAL = 4 };

/* Modes of the FMI state machine, as bits so that each API function has a mask. */
enum {
    M_INSTANTIATED = 1 << 0,
    M_INIT = 1 << 1,
    M_EVENT = 1 << 2,
    M_CONT = 1 << 3,
    M_STEP_COMPLETE = 1 << 4,
    M_TERMINATED = 1 << 5,
    M_ERROR = 1 << 6,
    M_FATAL = 1 << 7
};

/* Log categories (bits), declared in modelDescription.xml in this order. */
enum {
    LOG_EVENTS = 1 << 0,
    LOG_WARNING = 1 << 1,
    LOG_DISCARD = 1 << 2,
    LOG_ERROR = 1 << 3,
    LOG_FATAL = 1 << 4,
    LOG_ALL = 1 << 5
};
#define RT_N_CATEGORIES 6
extern const char* const rt_category_names[RT_N_CATEGORIES];

/* Work caps and step range (issue 14), stated to importers in the README ("What the FMUs
 * promise an importer"). A call that would exceed a cap is refused before any work starts.
 * At the smallest step, the project's 1 ms communication step is exactly at the cap. */
#define RT_MAX_SUBSTEPS 1000000 /* RK4 substeps per DoStep (continuous models) */
#define RT_MAX_SAMPLES 1000000  /* samples per DoStep (discrete models) */
#define RT_MIN_STEP 1e-9        /* smallest h_int or Ts in s */

/* rt_var_kind (what a value reference refers to) is declared in model.h. */

typedef struct rt_instance rt_instance;

struct rt_instance {
    const rt_model* m;
    /* importer services, wrapped by the FMI layer */
    void* (*alloc)(rt_instance* S, size_t nobj, size_t size);
    void (*dealloc)(rt_instance* S, void* p);
    void (*log)(rt_instance* S, int status, const char* category, const char* message);
    const void* fmi_callbacks; /* owned by the FMI layer */
    char* name;
    int is_cs;
    int mode;
    unsigned log_mask;

    /* the FMU state proper (what GetFMUstate saves) */
    double t;
    double h;        /* h_int (continuous) or Ts (discrete) */
    double* x;       /* nx */
    double* u;       /* nu */
    double* p;       /* np */
    int x0_pending;  /* in init mode: x must be recomputed from p before use */

    /* caches and scratch */
    double *xdot, *y, *c;
    int xdot_ok, y_ok;
    double *k1, *k2, *k3, *k4, *xt, *dx, *du, *ddx, *ddy;
    double* data; /* n_data, RT_DISCRETE only */
    double* x_good; /* nx: the state at the start of a step, restored if the step fails */
    void* states;   /* FMU states allocated for this instance (a list, freed with it) */

    /* CasADi work arrays, sized at instantiation from the generated *_work functions */
    const double** arg;
    double** res;
    rt_int* iw;
    double* w;

    /* directional derivatives (RT_CONTINUOUS with m->jac): the Jacobian and the (t, x, u, p)
     * it was computed at; recomputed when any of them differs */
    double* jac;     /* (nx+ny) * (nx+nu), column-major */
    double* jac_key; /* 1 + nx + nu + np */
    int jac_ok;
};

/* Lookups in the model's variable table (model.h); no value-reference arithmetic. */
int rt_n_der(const rt_model* m);
unsigned rt_n_vr(const rt_model* m);
rt_var_kind rt_classify(const rt_model* m, unsigned vr, int* index); /* V_UNKNOWN: no such vr */
const char* rt_var_name(const rt_model* m, unsigned vr);             /* "?" for an unknown vr */
int rt_var_type(const rt_model* m, unsigned vr);                     /* RT_REAL..., -1 unknown */
const char* rt_type_name(int type);                                  /* "Real", "Integer", ... */
/* The row of the index-th variable of a kind (NULL if none), and its name ("?" if none). */
const rt_variable* rt_find_kind(const rt_model* m, rt_var_kind kind, int index);
const char* rt_kind_var_name(const rt_model* m, rt_var_kind kind, int index);
const char* rt_mode_name(int mode);

void rt_log(rt_instance* S, int status, unsigned category, const char* fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

/* Allocates all arrays of a fresh instance (S->m, hooks, name must be set) and loads
 * the data table. Returns RT_OK or logs and returns RT_ERROR (call rt_free_arrays then). */
int rt_alloc_arrays(rt_instance* S, const char* resource_location);
void rt_free_arrays(rt_instance* S);
void rt_set_defaults(rt_instance* S);

void rt_invalidate(rt_instance* S);
int rt_ensure_x0(rt_instance* S);        /* in init mode, x = x0(p) */
int rt_check_parameters(rt_instance* S); /* logs the failed check and its value */
int rt_check_step(rt_instance* S, double h); /* range of h_int / Ts, logs the value */
/* Logs that the value of variable vr is not finite; returns the status to report: RT_DISCARD
 * for Model Exchange (the standard's "function outside its domain: retry with a smaller
 * step"), RT_ERROR for Co-Simulation (whose getters must not return Discard). */
int rt_report_non_finite(rt_instance* S, unsigned vr, double value);
int rt_derivatives(rt_instance* S);       /* fills S->xdot; non-finite: see rt_report_non_finite */
int rt_outputs(rt_instance* S);           /* fills S->y; non-finite: see rt_report_non_finite */
int rt_get_real(rt_instance* S, unsigned vr, double* value);
/* On failure the state and time are those before the call (the last successful time). */
int rt_do_step(rt_instance* S, double t0, double H);
/* seeds dx (nx), du (nu) -> dxdot (nx), dy (ny), for continuous models */
int rt_directional(rt_instance* S, const double* dx, const double* du, double* dxdot, double* dy);

/* FMU states are allocated and owned by the instance; rt_free_arrays frees those still
 * outstanding. rt_state_owned tells whether a pointer is one of this instance's states. */
void* rt_state_alloc(rt_instance* S); /* NULL if out of memory */
int rt_state_owned(rt_instance* S, const void* state);
void rt_state_free(rt_instance* S, void* state); /* state must be owned */
size_t rt_state_size(const rt_instance* S);
void rt_state_write(const rt_instance* S, void* buffer);
/* Header and payload ranges (t, h, mode for the interface type, x0 flag, finite values); the
 * buffer may be unaligned. Logs what is wrong. */
int rt_state_check(rt_instance* S, const void* buffer, size_t size);
void rt_state_read(rt_instance* S, const void* buffer);

#endif
