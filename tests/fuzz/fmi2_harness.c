/* Sanitizer harness for the project's FMI 2.0 FMUs (issue 14).
 *
 * Compiled by tests/fuzz/test_fuzz_fmi2.py together with ONE FMU's shipped sources (fmi2.c,
 * runtime.c, model.c and the generated CasADi C), with
 * -fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=all, so that any
 * memory error, undefined behaviour or leak ends the process with a report.
 *
 *   harness RESOURCE_URI case N         one of the numbered cases (1..9)
 *   harness RESOURCE_URI fuzz SEED N    N seeded random call sequences, SEED, SEED+1, ...
 *   harness RESOURCE_URI trace SEED     one sequence, printing every call
 *
 * Exit 0: every promise held.  Exit 1: a promise was broken (the message says which).
 * Exit 3: a call did more model evaluations than allowed (a work cap not kept, or work done
 * before a refusal).  Exit 77: the case does not apply to this FMU.  Anything else, or a
 * "runtime error"/"Sanitizer" report on stderr: a sanitizer finding.
 *
 * Work is counted, not timed: the generated functions are wrapped with the linker's --wrap
 * (the test passes -DFN_ODE=<name> etc. for the functions the model has), so "answered before
 * the work starts" and "at most N substeps" are exact, deterministic checks.
 *
 * The layout of a serialized FMU state (cases 2 and 9) is runtime.c's: a 32-byte header
 * (magic[8], version, guid_hash, n_real, mode, is_cs, x0_pending as 4-byte ints), then
 * t, h, x[nx], u[nu], p[np] as doubles. */
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"
#include "runtime.h"

#if defined(__has_include)
#if __has_include(<sanitizer/common_interface_defs.h>)
#include <sanitizer/common_interface_defs.h>
#define HAVE_DEATH_CALLBACK 1
#endif
#endif

/* The caps the runtime states (runtime.h); the fallbacks let the harness build against an
 * older runtime, so that the cases can be shown to fail there. */
#ifndef RT_MAX_SUBSTEPS
#define RT_MAX_SUBSTEPS 1000000
#endif
#ifndef RT_MAX_SAMPLES
#define RT_MAX_SAMPLES 1000000
#endif
#define EVALS_PER_SUBSTEP 4 /* RK4 */

static const rt_model* M = &rt_model_info;

/* ------------------------------------------------------------------ work counting */

static long long evals_in_call, evals_total;
static long long eval_budget = -1; /* per call; < 0: the stated caps */
static const char* current_call = "(none)";

static long long cap_budget(void) {
    /* a DoStep may do the capped number of substeps/samples plus a few out/x0/checks calls */
    long long n = M->kind == RT_CONTINUOUS ? (long long)RT_MAX_SUBSTEPS * EVALS_PER_SUBSTEP
                                           : (long long)RT_MAX_SAMPLES;
    return n + 16;
}

static void count_eval(void) {
    long long budget = eval_budget >= 0 ? eval_budget : cap_budget();
    evals_in_call++;
    evals_total++;
    if (evals_in_call > budget) {
        fprintf(stderr,
                "HARNESS: work budget exceeded: more than %lld model evaluations in one call of %s\n",
                budget, current_call);
        fflush(stderr);
        _exit(3);
    }
}

typedef int eval_fn(const double** arg, double** res, rt_int* iw, double* w, int mem);
#define PASTE2(a, b) a##b
#define PASTE(a, b) PASTE2(a, b)
#define WRAP(F)                                                                      \
    eval_fn PASTE(__real_, F);                                                       \
    int PASTE(__wrap_, F)(const double** arg, double** res, rt_int* iw, double* w,  \
                          int mem);                                                  \
    int PASTE(__wrap_, F)(const double** arg, double** res, rt_int* iw, double* w,  \
                          int mem) {                                                 \
        count_eval();                                                                \
        return PASTE(__real_, F)(arg, res, iw, w, mem);                              \
    }
#ifdef FN_ODE
WRAP(FN_ODE)
#endif
#ifdef FN_OUT
WRAP(FN_OUT)
#endif
#ifdef FN_X0
WRAP(FN_X0)
#endif
#ifdef FN_CHECKS
WRAP(FN_CHECKS)
#endif
#ifdef FN_FWD
WRAP(FN_FWD)
#endif
#ifdef FN_UPDATE
WRAP(FN_UPDATE)
#endif

/* Without wrapped functions (a fused FMU, cosim export --fmu: its components' functions are
 * not counted) evals_in_call stays 0, so a failed step is checked for its roll-back always. */
#if defined(FN_ODE) || defined(FN_OUT) || defined(FN_X0) || defined(FN_CHECKS) || \
    defined(FN_FWD) || defined(FN_UPDATE)
#define COUNTED 1
#else
#define COUNTED 0
#endif

/* ------------------------------------------------------------------ callbacks */

static long long outstanding_allocs;
static char last_log[4096];
static int verbose;

static void* cb_alloc(size_t nobj, size_t size) {
    void* p = calloc(nobj ? nobj : 1, size ? size : 1);
    if (p) outstanding_allocs++;
    return p;
}

static void cb_free(void* p) {
    if (p) outstanding_allocs--;
    free(p);
}

static void cb_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                      fmi2String category, fmi2String message, ...) {
    char buf[2048];
    size_t n = strlen(last_log);
    va_list ap;
    (void)env;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message ? message : "(null)", ap);
    va_end(ap);
    if (n + strlen(buf) + 2 >= sizeof last_log) n = 0; /* keep the latest messages */
    snprintf(last_log + n, sizeof last_log - n, "%s\n", buf);
    if (verbose)
        fprintf(stderr, "      log [%s] %d %s: %s\n", name ? name : "?", (int)status,
                category ? category : "?", buf);
}

static const fmi2CallbackFunctions CALLBACKS = {cb_logger, cb_alloc, cb_free, NULL, NULL};

/* ------------------------------------------------------------------ value references */

static int n_der(void) { return M->kind == RT_CONTINUOUS ? M->nx : 0; }
static unsigned n_vr(void) { return (unsigned)(1 + M->nx + n_der() + M->nu + M->ny + M->np + 1); }
static unsigned vr_x(int i) { return (unsigned)(1 + i); }
static unsigned vr_u(int i) { return (unsigned)(1 + M->nx + n_der() + i); }
static unsigned vr_y(int i) { return (unsigned)(1 + M->nx + n_der() + M->nu + i); }
static unsigned vr_step(void) { return n_vr() - 1; }

/* ------------------------------------------------------------------ checks */

static int failures;

static void fail(const char* fmt, ...) {
    va_list ap;
    fprintf(stderr, "HARNESS FAILURE (%s): ", M->model_identifier);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fprintf(stderr, "\n  last log messages:\n%s", last_log[0] ? last_log : "  (none)\n");
    failures++;
}

#define BEGIN_CALL(NAME) (current_call = (NAME), evals_in_call = 0, last_log[0] = 0)

static fmi2Component instantiate(fmi2Type type, const char* uri) {
    fmi2Component c;
    BEGIN_CALL("fmi2Instantiate");
    c = fmi2Instantiate("harness", type, M->guid, uri, &CALLBACKS, fmi2False, fmi2False);
    if (!c) fail("fmi2Instantiate returned NULL for a legal call");
    return c;
}

static fmi2Status start(fmi2Component c, double t0) {
    fmi2Status s;
    BEGIN_CALL("fmi2SetupExperiment");
    s = fmi2SetupExperiment(c, fmi2False, 0.0, t0, fmi2False, 0.0);
    if (s != fmi2OK) return s;
    BEGIN_CALL("fmi2EnterInitializationMode");
    return fmi2EnterInitializationMode(c);
}

static fmi2Status finish_init(fmi2Component c) {
    BEGIN_CALL("fmi2ExitInitializationMode");
    return fmi2ExitInitializationMode(c);
}

/* The type of a value reference from the model's generated variable table (Real if unknown):
 * flags are Booleans, counts Integers, and each is read and written with its own function. */
static int vr_type(unsigned vr) {
    return vr < M->n_variables && M->variables[vr].vr == vr ? (int)M->variables[vr].type : RT_REAL;
}

static fmi2Status set1(fmi2Component c, unsigned vr, double v) {
    int t = vr_type(vr);
    if (t == RT_BOOLEAN) {
        fmi2Boolean b = v != 0.0 ? fmi2True : fmi2False;
        BEGIN_CALL("fmi2SetBoolean");
        return fmi2SetBoolean(c, &vr, 1, &b);
    }
    if (t == RT_INTEGER) {
        fmi2Integer k = (fmi2Integer)(v > 1e9 ? 1e9 : v < -1e9 ? -1e9 : v);
        BEGIN_CALL("fmi2SetInteger");
        return fmi2SetInteger(c, &vr, 1, &k);
    }
    BEGIN_CALL("fmi2SetReal");
    return fmi2SetReal(c, &vr, 1, &v);
}

/* fmi2GetReal of all vr at once when they are Reals, else each with its type's getter. */
static fmi2Status get(fmi2Component c, const unsigned* vr, size_t n, double* v) {
    size_t i;
    int all_real = 1;
    for (i = 0; i < n; i++)
        if (vr_type(vr[i]) != RT_REAL) all_real = 0;
    if (all_real) {
        BEGIN_CALL("fmi2GetReal");
        return fmi2GetReal(c, vr, n, v);
    }
    for (i = 0; i < n; i++) {
        fmi2Status s;
        int t = vr_type(vr[i]);
        if (t == RT_BOOLEAN) {
            fmi2Boolean b = fmi2False;
            BEGIN_CALL("fmi2GetBoolean");
            s = fmi2GetBoolean(c, &vr[i], 1, &b);
            v[i] = b ? 1.0 : 0.0;
        } else if (t == RT_INTEGER) {
            fmi2Integer k = 0;
            BEGIN_CALL("fmi2GetInteger");
            s = fmi2GetInteger(c, &vr[i], 1, &k);
            v[i] = (double)k;
        } else {
            BEGIN_CALL("fmi2GetReal");
            s = fmi2GetReal(c, &vr[i], 1, &v[i]);
        }
        if (s != fmi2OK) return s;
    }
    return fmi2OK;
}

static fmi2Status do_step(fmi2Component c, double t0, double H) {
    BEGIN_CALL("fmi2DoStep");
    return fmi2DoStep(c, t0, H, fmi2True);
}

/* A call that must be refused before any model evaluation, with a message containing `word`. */
#define EXPECT_REFUSED(EXPR, WHAT, WORD)                                                  \
    do {                                                                                  \
        fmi2Status s_;                                                                    \
        eval_budget = 0;                                                                  \
        s_ = (EXPR);                                                                      \
        eval_budget = -1;                                                                 \
        if (s_ != fmi2Error && s_ != fmi2Discard)                                         \
            fail("%s returned status %d, expected fmi2Error or fmi2Discard", WHAT, (int)s_); \
        else if (!strstr(last_log, WORD))                                                 \
            fail("%s was refused, but the log does not name '%s'", WHAT, WORD);           \
    } while (0)

static void free_instance(fmi2Component c) {
    BEGIN_CALL("fmi2FreeInstance");
    fmi2FreeInstance(c);
}

static void check_no_leak(const char* when) {
    if (outstanding_allocs != 0)
        fail("%lld allocations are still outstanding %s", outstanding_allocs, when);
}

/* All outputs must be finite whenever fmi2GetReal says fmi2OK. */
static void check_outputs(fmi2Component c, const char* when) {
    int i;
    for (i = 0; i < M->ny; i++) {
        unsigned vr = vr_y(i);
        double y = 0.0;
        fmi2Status s = get(c, &vr, 1, &y);
        if (s == fmi2OK && !isfinite(y))
            fail("%s: fmi2GetReal(%s) returned fmi2OK with the value %g", when, M->variables[vr].name, y);
        if (s == fmi2Error) return; /* the instance is now in the error state */
    }
}

/* ------------------------------------------------------------------ the cases */

static int is_discrete(void) { return M->kind == RT_DISCRETE; }

/* 1: samples per fmi2DoStep are capped, the cap is answered before the work, Ts is range-checked
 * where it is set. */
static int case1(const char* uri) {
    fmi2Component c;
    double t = 0.0;
    unsigned vt = 0;
    char cap[32];
    if (!is_discrete()) return 77;
    snprintf(cap, sizeof cap, "%d", RT_MAX_SAMPLES);
    c = instantiate(fmi2CoSimulation, uri);
    start(c, 0.0);
    finish_init(c);
    EXPECT_REFUSED(do_step(c, 0.0, 1e6), "fmi2DoStep(0, 1e6)", cap);
    BEGIN_CALL("fmi2Reset");
    fmi2Reset(c);
    start(c, 0.0);
    finish_init(c);
    EXPECT_REFUSED(do_step(c, 0.0, 1e15), "fmi2DoStep(0, 1e15)", cap);
    BEGIN_CALL("fmi2Reset");
    fmi2Reset(c);
    start(c, 0.0);
    EXPECT_REFUSED(set1(c, vr_step(), 1e-12), "fmi2SetReal(Ts = 1e-12)", M->variables[vr_step()].name);
    BEGIN_CALL("fmi2Reset");
    fmi2Reset(c);
    start(c, 0.0);
    finish_init(c);
    /* a legal step does exactly one sample: one update (if the model has states) */
    if (do_step(c, 0.0, 1e-3) != fmi2OK) fail("the legal fmi2DoStep(0, 1 ms) failed");
    if (evals_in_call != (M->nx > 0 ? 1 : 0))
        fail("fmi2DoStep(0, 1 ms) did %lld evaluations, expected one sample", evals_in_call);
    if (get(c, &vt, 1, &t) != fmi2OK || t != 1e-3) fail("time after one step is %g", t);
    free_instance(c);
    check_no_leak("after fmi2FreeInstance");
    return failures ? 1 : 0;
}

/* Serialize the state of c, overwrite bytes at `offset`, try to deserialize: must be refused. */
static void corrupt_and_restore(fmi2Component c, size_t offset, const void* bytes, size_t n,
                                const char* what) {
    fmi2FMUstate st = NULL, back = NULL;
    size_t size = 0;
    fmi2Byte* buf;
    fmi2Status s;
    BEGIN_CALL("fmi2GetFMUstate");
    if (fmi2GetFMUstate(c, &st) != fmi2OK) {
        fail("fmi2GetFMUstate failed");
        return;
    }
    fmi2SerializedFMUstateSize(c, st, &size);
    buf = (fmi2Byte*)malloc(size);
    fmi2SerializeFMUstate(c, st, buf, size);
    memcpy(buf + offset, bytes, n);
    BEGIN_CALL("fmi2DeSerializeFMUstate");
    eval_budget = 0;
    s = fmi2DeSerializeFMUstate(c, buf, size, &back);
    if (s == fmi2OK) {
        BEGIN_CALL("fmi2SetFMUstate");
        s = fmi2SetFMUstate(c, back);
    }
    eval_budget = -1;
    if (s == fmi2OK) fail("a serialized state with %s was restored with fmi2OK", what);
    free(buf);
    BEGIN_CALL("fmi2FreeFMUstate");
    fmi2FreeFMUstate(c, &st);
    if (back) fmi2FreeFMUstate(c, &back);
}

#define HEADER_BYTES 32
#define OFF_MODE 20
#define OFF_X0_PENDING 28
#define OFF_T HEADER_BYTES
#define OFF_H (HEADER_BYTES + 8)
#define OFF_X (HEADER_BYTES + 16)

static fmi2Component ready_instance(const char* uri) {
    fmi2Component c = instantiate(fmi2CoSimulation, uri);
    start(c, 0.0);
    if (finish_init(c) != fmi2OK) fail("fmi2ExitInitializationMode failed with default parameters");
    return c;
}

static fmi2Status reset_ready(fmi2Component c) {
    BEGIN_CALL("fmi2Reset");
    fmi2Reset(c);
    start(c, 0.0);
    return finish_init(c);
}

/* 2: every float-to-integer conversion is range-checked (the sanitizer catches the rest). */
static int case2(const char* uri) {
    fmi2Component c = ready_instance(uri);
    double h;
    if (is_discrete()) {
        EXPECT_REFUSED(do_step(c, 0.0, 1e308), "fmi2DoStep(0, 1e308)", "samples");
        if (strstr(last_log, "not a multiple")) fail("1e308 s was reported as 'not a multiple'");
        BEGIN_CALL("fmi2Reset");
        fmi2Reset(c);
        start(c, 0.0);
        EXPECT_REFUSED(set1(c, vr_step(), 1e-300), "fmi2SetReal(Ts = 1e-300)", M->variables[vr_step()].name);
        /* should the FMU have accepted it: the 1 ms step must not convert 1e297 to an integer */
        finish_init(c);
        do_step(c, 0.0, 1e-3);
    } else {
        EXPECT_REFUSED(do_step(c, 0.0, 1e308), "fmi2DoStep(0, 1e308)", "substeps");
    }
    /* a restored h that is negative or tiny must not reach ceil(H / h) -> long long */
    reset_ready(c);
    h = -1e-300;
    corrupt_and_restore(c, OFF_H, &h, sizeof h, "h = -1e-300");
    reset_ready(c);
    do_step(c, 0.0, 1e-3); /* had the state been restored, this converts -1e297 */
    reset_ready(c);
    h = 1e-300;
    corrupt_and_restore(c, OFF_H, &h, sizeof h, "h = 1e-300");
    reset_ready(c);
    do_step(c, 0.0, 1e-3);
    free_instance(c);
    check_no_leak("after fmi2FreeInstance");
    return failures ? 1 : 0;
}

/* 3: the data-table row index of a zero or tiny Ts (data_at). */
static int case3(const char* uri) {
    fmi2Component c;
    double zero = 0.0;
    unsigned vr;
    double y;
    if (!is_discrete() || M->data_row <= 0) return 77;
    c = instantiate(fmi2CoSimulation, uri);
    start(c, 0.0);
    EXPECT_REFUSED(set1(c, vr_step(), zero), "fmi2SetReal(Ts = 0) in initialization mode",
                   M->variables[vr_step()].name);
    vr = vr_y(0);
    get(c, &vr, 1, &y); /* the old runtime converted NaN = 0 / 0 to long long here */
    BEGIN_CALL("fmi2Reset");
    fmi2Reset(c);
    start(c, 1e300);
    finish_init(c);
    get(c, &vr, 1, &y); /* t / Ts = 1e303 rows: clamped, no conversion of an out-of-range value */
    free_instance(c);
    check_no_leak("after fmi2FreeInstance");
    return failures ? 1 : 0;
}

/* 4: outputs are finite whenever fmi2OK is returned, with extreme (finite) inputs. */
static int case4(const char* uri) {
    static const double extremes[] = {-1e308, 1e308, -DBL_MAX, DBL_MAX};
    size_t e;
    int i;
    fmi2Component c;
    if (M->ny == 0) return 77;
    c = ready_instance(uri);
    for (e = 0; e < sizeof extremes / sizeof extremes[0]; e++) {
        char when[96];
        reset_ready(c);
        for (i = 0; i < M->nu; i++) set1(c, vr_u(i), extremes[e]);
        snprintf(when, sizeof when, "inputs at %g, before the step", extremes[e]);
        check_outputs(c, when);
        reset_ready(c);
        for (i = 0; i < M->nu; i++) set1(c, vr_u(i), extremes[e]);
        if (do_step(c, 0.0, 1e-3) == fmi2OK) {
            snprintf(when, sizeof when, "inputs at %g, after fmi2DoStep returned fmi2OK", extremes[e]);
            check_outputs(c, when);
        }
    }
    free_instance(c);
    check_no_leak("after fmi2FreeInstance");
    return failures ? 1 : 0;
}

/* 5: a failed step leaves the last good state and time (rollback). */
static int case5(const char* uri) {
    static const double extremes[] = {1e308, -1e308};
    fmi2Component c = ready_instance(uri);
    unsigned* vr = (unsigned*)calloc((size_t)M->nx + 1, sizeof(unsigned));
    double* before = (double*)calloc((size_t)M->nx + 1, sizeof(double));
    double* after = (double*)calloc((size_t)M->nx + 1, sizeof(double));
    int i, failed_steps = 0;
    size_t e;
    vr[0] = 0;
    for (i = 0; i < M->nx; i++) vr[i + 1] = vr_x(i);
    for (e = 0; e < sizeof extremes / sizeof extremes[0]; e++) {
        int k;
        reset_ready(c);
        for (k = 0; k < 3; k++) do_step(c, k * 1e-3, 1e-3); /* a few good steps first */
        get(c, vr, (size_t)M->nx + 1, before);
        for (i = 0; i < M->nu; i++) set1(c, vr_u(i), extremes[e]);
        for (k = 3; k < 50; k++) {
            fmi2Real last = -1.0;
            if (do_step(c, before[0], 1e-3) == fmi2OK) {
                get(c, vr, (size_t)M->nx + 1, before);
                continue;
            }
            failed_steps++;
            BEGIN_CALL("fmi2GetRealStatus");
            if (fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &last) != fmi2OK)
                fail("fmi2GetRealStatus(fmi2LastSuccessfulTime) failed after a failed step");
            else if (last != before[0])
                fail("after a failed step from t = %.17g, fmi2LastSuccessfulTime = %.17g",
                     before[0], last);
            if (get(c, vr, (size_t)M->nx + 1, after) != fmi2OK)
                fail("fmi2GetReal of time and states failed after a failed step");
            else if (memcmp(before, after, ((size_t)M->nx + 1) * sizeof(double)) != 0)
                fail("a failed step changed the state (first state %.17g -> %.17g, time %.17g -> %.17g)",
                     M->nx ? before[1] : 0.0, M->nx ? after[1] : 0.0, before[0], after[0]);
            break;
        }
    }
    free(vr);
    free(before);
    free(after);
    free_instance(c);
    check_no_leak("after fmi2FreeInstance");
    if (!failed_steps) return failures ? 1 : 77; /* no step of this FMU fails: not applicable */
    return failures ? 1 : 0;
}

/* 6: time overflow is refused. */
static int case6(const char* uri) {
    fmi2Component c = instantiate(fmi2CoSimulation, uri);
    unsigned vt = 0;
    double t = 0.0;
    fmi2Status s;
    start(c, 1.7e308);
    if (is_discrete()) set1(c, vr_step(), 1e308);
    else set1(c, vr_step(), 1e308); /* one RK4 substep of 1e308 s */
    finish_init(c);
    s = do_step(c, 1.7e308, 1e308);
    if (s != fmi2OK && !strstr(last_log, "time"))
        fail("the refused step's message does not mention the time");
    get(c, &vt, 1, &t);
    if (s == fmi2OK) fail("fmi2DoStep(1.7e308, 1e308) returned fmi2OK (time = %g)", t);
    if (!isfinite(t)) fail("time is %g after fmi2DoStep(1.7e308, 1e308)", t);
    /* a step below the resolution of the time does not advance it: refused as well */
    BEGIN_CALL("fmi2Reset");
    fmi2Reset(c);
    start(c, 1e17);
    finish_init(c);
    s = do_step(c, 1e17, 1e-3);
    if (s == fmi2OK) fail("fmi2DoStep(1e17, 1e-3) returned fmi2OK, but the time cannot advance");
    free_instance(c);
    check_no_leak("after fmi2FreeInstance");
    return failures ? 1 : 0;
}

/* 7: the RK4 substeps per fmi2DoStep are capped, answered before the work starts. */
static int case7(const char* uri) {
    fmi2Component c;
    char cap[32], what[64];
    double H;
    if (is_discrete()) return 77;
    c = ready_instance(uri);
    snprintf(cap, sizeof cap, "%d", RT_MAX_SUBSTEPS);
    /* the 1000 s (10^7 substeps of the elastic plant), or twice the cap at h_int */
    H = fmax(1000.0, 2.0 * RT_MAX_SUBSTEPS * M->step_start);
    snprintf(what, sizeof what, "fmi2DoStep(0, %g) at the default h_int", H);
    EXPECT_REFUSED(do_step(c, 0.0, H), what, cap);
    reset_ready(c);
    if (do_step(c, 0.0, 1e-3) != fmi2OK) fail("the legal fmi2DoStep(0, 1 ms) failed");
    free_instance(c);
    check_no_leak("after fmi2FreeInstance");
    return failures ? 1 : 0;
}

/* 8: fmi2FreeInstance frees outstanding FMU states. */
static int case8(const char* uri) {
    fmi2Component c = ready_instance(uri);
    fmi2FMUstate a = NULL, b = NULL, d = NULL, e = NULL;
    size_t size = 0;
    fmi2Byte* buf;
    fmi2GetFMUstate(c, &a);
    fmi2GetFMUstate(c, &b);
    fmi2GetFMUstate(c, &d);
    fmi2FreeFMUstate(c, &b);
    fmi2SerializedFMUstateSize(c, a, &size);
    buf = (fmi2Byte*)malloc(size);
    fmi2SerializeFMUstate(c, a, buf, size);
    fmi2DeSerializeFMUstate(c, buf, size, &e);
    free(buf);
    if (!a || !d || !e) fail("fmi2GetFMUstate/fmi2DeSerializeFMUstate did not return states");
    free_instance(c); /* a, d and e are still outstanding */
    check_no_leak("after fmi2FreeInstance with three FMU states outstanding");
    return failures ? 1 : 0;
}

/* 9: restored payloads are range-checked. */
static int case9(const char* uri) {
    fmi2Component c = ready_instance(uri);
    double nan = NAN, zero = 0.0, neg = -1e-3;
    int cont = 1 << 3, pending = 1, junk = 7;
    corrupt_and_restore(c, OFF_H, &zero, sizeof zero, "h = 0");
    reset_ready(c);
    corrupt_and_restore(c, OFF_H, &nan, sizeof nan, "h = NaN");
    reset_ready(c);
    corrupt_and_restore(c, OFF_H, &neg, sizeof neg, "h = -1e-3");
    reset_ready(c);
    corrupt_and_restore(c, OFF_T, &nan, sizeof nan, "t = NaN");
    reset_ready(c);
    corrupt_and_restore(c, OFF_MODE, &cont, sizeof cont, "a Co-Simulation instance in continuousTimeMode");
    reset_ready(c);
    corrupt_and_restore(c, OFF_X0_PENDING, &pending, sizeof pending, "a pending x0 flag in stepComplete");
    reset_ready(c);
    corrupt_and_restore(c, OFF_X0_PENDING, &junk, sizeof junk, "x0 flag = 7");
    if (M->nx > 0) {
        reset_ready(c);
        corrupt_and_restore(c, OFF_X, &nan, sizeof nan, "x[0] = NaN");
    }
    free_instance(c);
    check_no_leak("after fmi2FreeInstance");
    return failures ? 1 : 0;
}

/* ------------------------------------------------------------------ random call sequences */

static uint64_t rng_state;

static uint64_t rnd(void) { /* splitmix64 */
    uint64_t z = (rng_state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static int rint_below(int n) { return (int)(rnd() % (uint64_t)n); }
static double runit(void) { return (double)(rnd() >> 11) * (1.0 / 9007199254740992.0); }
static int chance(double p) { return runit() < p; }

/* Values an importer may pass: ordinary ones most of the time, extremes and non-finite ones
 * (which must be refused) some of the time. */
static double any_value(double start) {
    static const double odd[] = {0.0, -0.0, 1e308, -1e308, DBL_MAX, -DBL_MAX, 1e-308, -1e-308,
                                 4.9e-324, 1e15, -1e15, 1e6, NAN, INFINITY, -INFINITY};
    switch (rint_below(8)) {
    case 0: case 1: case 2: return start;
    case 3: case 4: return start + (runit() - 0.5) * (fabs(start) + 1.0);
    case 5: return (runit() - 0.5) * 20.0;
    case 6: return odd[rint_below((int)(sizeof odd / sizeof odd[0]))];
    default: {
        uint64_t bits = rnd();
        double d;
        memcpy(&d, &bits, sizeof d);
        return d;
    }
    }
}

/* Step parameter values: legal ones whose 1 ms step stays cheap, and illegal ones. */
static double step_value(void) {
    static const double v[] = {1e-3, 1e-3, 5e-4, 2e-4, 1e-4, 0.0, -1e-3, 1e-12, 1e-300,
                               1e308, 0.5, NAN, INFINITY, -INFINITY, 1e-10};
    return v[rint_below((int)(sizeof v / sizeof v[0]))];
}

/* Communication steps: mostly 1 ms; some that must be refused cheaply (beyond the cap, not a
 * multiple, not positive, not finite). Legal steps that would be long (1 s to the cap) are left
 * out: they are correct, only slow under the sanitizers. */
static double comm_step(void) {
    static const double v[] = {2e-3, 5e-3, 1e-2, 5e-4, 1e-4, 1e-9, 0.0, -1e-3, 1e6, 1e15,
                               1e308, DBL_MAX, NAN, INFINITY, -INFINITY, 4.9e-324, 3.3e-3};
    if (chance(0.75)) return 1e-3;
    return v[rint_below((int)(sizeof v / sizeof v[0]))];
}

#define N_STATES 4
typedef enum { F_INSTANTIATED, F_INIT, F_STEP, F_EVENT, F_CONT, F_TERMINATED, F_ERROR } fmode;

typedef struct {
    fmi2Component c;
    int is_cs;
    fmode mode; /* the harness's guess, to steer towards deep sequences; never trusted */
    fmi2FMUstate states[N_STATES];
    fmode state_mode[N_STATES];
    double t;
    int logs_errors; /* 0 once the importer may have switched the error log off */
    long long calls, ok_steps, failed_steps, discards, errors;
} seq;

static long long n_calls, n_ok_steps, n_failed_steps, n_discards, n_errors, n_sequences;
static long long n_me_sequences, n_restores;

/* The FMI 2.0 standard (2.1.3) allows fmi2Discard only from these functions. */
static int may_discard(const char* f) {
    static const char* const allowed[] = {
        "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString",
        "fmi2SetContinuousStates", "fmi2GetReal", "fmi2GetDerivatives",
        "fmi2GetContinuousStates", "fmi2GetEventIndicators", "fmi2DoStep", "fmi2GetStatus",
        "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus",
        "fmi2GetStringStatus", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives",
        "fmi2CancelStep"};
    size_t i;
    for (i = 0; i < sizeof allowed / sizeof allowed[0]; i++)
        if (strcmp(f, allowed[i]) == 0) return 1;
    return 0;
}

static void status_seen(seq* q, fmi2Status s) {
    q->calls++;
    if (verbose) fprintf(stderr, "    %s -> %d (%lld evaluations)\n", current_call, (int)s, evals_in_call);
    if ((int)s < 0 || (int)s > 3) {
        fail("%s returned status %d (only fmi2OK..fmi2Error are expected)", current_call, (int)s);
        return;
    }
    if (s == fmi2Discard) {
        q->discards++;
        if (!may_discard(current_call))
            fail("%s returned fmi2Discard, which FMI 2.0 does not allow for it", current_call);
    }
    if (s == fmi2Error) {
        q->errors++;
        q->mode = F_ERROR;
    }
    if (s >= fmi2Discard && q->logs_errors && !last_log[0])
        fail("%s returned status %d without a log message", current_call, (int)s);
}

#define TRACE(...) (verbose ? fprintf(stderr, __VA_ARGS__) : 0)

static unsigned random_vr(void) {
    if (chance(0.03)) return n_vr() + (unsigned)rint_below(5); /* unknown */
    return (unsigned)rint_below((int)n_vr());
}

static double start_of(unsigned vr) {
    int base_u = (int)vr_u(0), base_p = (int)vr_y(0) + M->ny;
    if ((int)vr >= base_u && (int)vr < base_u + M->nu) return M->u_start[vr - base_u];
    if ((int)vr >= base_p && (int)vr < base_p + M->np) return M->p_start[vr - base_p];
    if (vr == vr_step()) return M->step_start;
    return 0.0;
}

/* A Boolean or Integer input or parameter set with its own function: mostly a valid value,
 * sometimes a Boolean that is neither fmi2True nor fmi2False (refused). Returns 0 if the
 * model has none. */
static int op_set_typed(seq* q) {
    unsigned cand[64], vr;
    int n = 0, k;
    fmi2Status s;
    for (k = (int)vr_u(0); k < (int)n_vr() && n < 64; k++)
        if (vr_type((unsigned)k) != RT_REAL &&
            !((unsigned)k >= vr_y(0) && (unsigned)k < vr_y(0) + (unsigned)M->ny)) /* not outputs */
            cand[n++] = (unsigned)k;
    if (n == 0) return 0;
    vr = cand[rint_below(n)];
    if (vr_type(vr) == RT_BOOLEAN) {
        fmi2Boolean b = chance(0.1) ? 2 + rint_below(5) : rint_below(2);
        TRACE("  fmi2SetBoolean(vr %u = %d)\n", vr, (int)b);
        BEGIN_CALL("fmi2SetBoolean");
        s = fmi2SetBoolean(q->c, &vr, 1, &b);
    } else {
        const rt_variable* var = &M->variables[vr];
        double start = var->kind == V_P ? M->p_start[var->index] : M->u_start[var->index];
        fmi2Integer v = chance(0.1) ? -rint_below(100) : (fmi2Integer)start;
        TRACE("  fmi2SetInteger(vr %u = %d)\n", vr, (int)v);
        BEGIN_CALL("fmi2SetInteger");
        s = fmi2SetInteger(q->c, &vr, 1, &v);
    }
    status_seen(q, s);
    return 1;
}

static void op_set_real(seq* q) {
    unsigned vr[8];
    double v[8];
    int i, n = 1 + rint_below(8), odd = chance(0.2); /* mostly calls an importer would make */
    fmi2Status s;
    if (chance(0.15) && op_set_typed(q)) return;
    for (i = 0; i < n; i++) {
        int tries = 0;
        do {
            if (chance(0.6) && M->nu > 0) vr[i] = vr_u(rint_below(M->nu));
            else if (chance(0.3)) vr[i] = vr_step();
            else vr[i] = odd ? random_vr() : vr_u(0) + (unsigned)rint_below((int)(n_vr() - vr_u(0)));
        } while (!odd && vr_type(vr[i]) != RT_REAL && ++tries < 50); /* flags: op_set_typed */
        if (!odd && vr_type(vr[i]) != RT_REAL) vr[i] = vr_step();
        if (vr[i] == vr_step()) v[i] = odd ? step_value() : chance(0.5) ? M->step_start : 5e-4;
        else if (odd) v[i] = any_value(start_of(vr[i]));
        else v[i] = start_of(vr[i]) * (1.0 + 0.1 * (runit() - 0.5)) + 0.1 * (runit() - 0.5);
    }
    TRACE("  fmi2SetReal(%d values, first vr %u = %g)\n", n, vr[0], v[0]);
    BEGIN_CALL("fmi2SetReal");
    s = fmi2SetReal(q->c, vr, (size_t)n, v);
    status_seen(q, s);
}

static void op_get_real(seq* q) {
    unsigned vr[16];
    double v[16];
    int i, n = 1 + rint_below(16);
    fmi2Status s;
    for (i = 0; i < n; i++) vr[i] = chance(0.5) && M->ny ? vr_y(rint_below(M->ny)) : random_vr();
    TRACE("  fmi2GetReal(%d values, first vr %u)\n", n, vr[0]);
    s = get(q->c, vr, (size_t)n, v); /* typed where a variable is a flag or a count */
    status_seen(q, s);
    if (s == fmi2OK)
        for (i = 0; i < n; i++)
            if (!isfinite(v[i]))
                fail("fmi2GetReal returned fmi2OK with %s = %g", M->variables[vr[i]].name, v[i]);
}

/* Reads time and states (only when the instance is believed readable). */
static int read_state(seq* q, double* out) {
    unsigned vr[64];
    int i, n = M->nx + 1 < 64 ? M->nx + 1 : 64;
    fmi2Status s;
    vr[0] = 0;
    for (i = 1; i < n; i++) vr[i] = vr_x(i - 1);
    s = get(q->c, vr, (size_t)n, out);
    status_seen(q, s);
    return s == fmi2OK ? n : 0;
}

static void op_do_step(seq* q) {
    double before[64], after[64];
    double t0 = chance(0.95) ? q->t : any_value(q->t), H = comm_step();
    int n = q->mode == F_STEP ? read_state(q, before) : 0;
    fmi2Status s;
    TRACE("  fmi2DoStep(%.17g, %g)\n", t0, H);
    BEGIN_CALL("fmi2DoStep");
    s = fmi2DoStep(q->c, t0, H, chance(0.5) ? fmi2True : fmi2False);
    status_seen(q, s);
    if (s == fmi2OK) {
        q->ok_steps++;
        q->t = t0 + H;
        if (n && read_state(q, after) && after[0] != t0 + H)
            fail("after fmi2DoStep(%.17g, %.17g) returned fmi2OK the time is %.17g", t0, H, after[0]);
        if (!isfinite(q->t)) fail("fmi2DoStep returned fmi2OK with time %g", q->t);
    } else {
        fmi2Real last = 0.0;
        q->failed_steps++;
        if (n && (evals_in_call > 0 || !COUNTED)) { /* started: it must have been rolled back */
            BEGIN_CALL("fmi2GetRealStatus");
            s = fmi2GetRealStatus(q->c, fmi2LastSuccessfulTime, &last);
            status_seen(q, s);
            if (s == fmi2OK && last != before[0])
                fail("after a failed step from %.17g fmi2LastSuccessfulTime = %.17g", before[0], last);
            if (read_state(q, after) == n && memcmp(before, after, (size_t)n * sizeof(double)) != 0)
                fail("a failed fmi2DoStep(%.17g, %g) changed time or states", t0, H);
        }
    }
}

/* A longer stretch of 1 ms steps, as a master would do, with slowly changing inputs. */
static void op_run(seq* q) {
    int k, n = 20 + rint_below(300), i;
    for (k = 0; k < n && q->mode == F_STEP; k++) {
        fmi2Status s;
        if (M->nu > 0 && chance(0.2)) {
            unsigned vr = vr_u(rint_below(M->nu));
            double v = start_of(vr) + 0.05 * (runit() - 0.5);
            BEGIN_CALL("fmi2SetReal");
            status_seen(q, fmi2SetReal(q->c, &vr, 1, &v));
        }
        TRACE("  fmi2DoStep(%.17g, 1e-3) [run %d/%d]\n", q->t, k, n);
        BEGIN_CALL("fmi2DoStep");
        s = fmi2DoStep(q->c, q->t, 1e-3, fmi2True);
        status_seen(q, s);
        if (s != fmi2OK) break;
        q->ok_steps++;
        q->t += 1e-3;
        if (M->ny > 0 && chance(0.3)) op_get_real(q);
    }
    (void)i;
}

static int free_slot(seq* q) {
    int i;
    for (i = 0; i < N_STATES; i++)
        if (!q->states[i]) return i;
    return -1;
}

static void op_state(seq* q) {
    int k = rint_below(N_STATES);
    fmi2Status s;
    switch (rint_below(6)) {
    case 0:
    case 1: { /* get (new or overwrite) */
        TRACE("  fmi2GetFMUstate(slot %d)\n", k);
        BEGIN_CALL("fmi2GetFMUstate");
        s = fmi2GetFMUstate(q->c, &q->states[k]);
        status_seen(q, s);
        if (s == fmi2OK) q->state_mode[k] = q->mode;
        break;
    }
    case 2:
        if (!q->states[k]) break;
        TRACE("  fmi2SetFMUstate(slot %d)\n", k);
        BEGIN_CALL("fmi2SetFMUstate");
        s = fmi2SetFMUstate(q->c, q->states[k]);
        status_seen(q, s);
        if (s == fmi2OK) {
            q->mode = q->state_mode[k];
            q->t = NAN; /* unknown: read it back */
            n_restores++;
            {
                unsigned v0 = 0;
                double t;
                BEGIN_CALL("fmi2GetReal");
                s = fmi2GetReal(q->c, &v0, 1, &t);
                status_seen(q, s);
                if (s == fmi2OK) q->t = t;
            }
        }
        break;
    case 3:
        if (!q->states[k]) break;
        TRACE("  fmi2FreeFMUstate(slot %d)\n", k);
        BEGIN_CALL("fmi2FreeFMUstate");
        s = fmi2FreeFMUstate(q->c, &q->states[k]);
        status_seen(q, s);
        break;
    default: { /* serialize, maybe corrupt, deserialize into a new or an existing state */
        size_t size = 0;
        fmi2Byte* buf;
        int into;
        if (!q->states[k]) break;
        BEGIN_CALL("fmi2SerializedFMUstateSize");
        s = fmi2SerializedFMUstateSize(q->c, q->states[k], &size);
        status_seen(q, s);
        if (s != fmi2OK || size == 0 || size > (1u << 20)) break;
        buf = (fmi2Byte*)malloc(size);
        BEGIN_CALL("fmi2SerializeFMUstate");
        s = fmi2SerializeFMUstate(q->c, q->states[k], buf, size);
        status_seen(q, s);
        if (s == fmi2OK && chance(0.5)) {
            int j, nflip = 1 + rint_below(4);
            for (j = 0; j < nflip; j++) {
                size_t at = (size_t)rint_below((int)size);
                if (chance(0.5) && size >= HEADER_BYTES + 8) { /* a whole double in the payload */
                    double d = any_value(1.0);
                    at = HEADER_BYTES + 8 * (size_t)rint_below((int)((size - HEADER_BYTES) / 8));
                    memcpy(buf + at, &d, 8);
                } else {
                    buf[at] = (fmi2Byte)rnd();
                }
            }
        }
        into = chance(0.5) ? free_slot(q) : k;
        if (into >= 0) {
            size_t len = chance(0.9) ? size : (size_t)rint_below((int)size + 16);
            fmi2Byte* copy = (fmi2Byte*)malloc(len ? len : 1);
            memcpy(copy, buf, len < size ? len : size);
            if (len > size) memset(copy + size, 0, len - size);
            TRACE("  fmi2DeSerializeFMUstate(%lu bytes into slot %d)\n", (unsigned long)len, into);
            BEGIN_CALL("fmi2DeSerializeFMUstate");
            s = fmi2DeSerializeFMUstate(q->c, copy, len, &q->states[into]);
            status_seen(q, s);
            if (s == fmi2OK) q->state_mode[into] = q->mode; /* a guess */
            free(copy);
        }
        free(buf);
    }
    }
}

static void op_me(seq* q) {
    double x[64], dx[64];
    int n = M->nx < 64 ? M->nx : 64, i;
    fmi2Status s;
    switch (rint_below(9)) {
    case 0: {
        fmi2EventInfo info;
        BEGIN_CALL("fmi2NewDiscreteStates");
        s = fmi2NewDiscreteStates(q->c, &info);
        status_seen(q, s);
        break;
    }
    case 1:
        BEGIN_CALL("fmi2EnterContinuousTimeMode");
        s = fmi2EnterContinuousTimeMode(q->c);
        status_seen(q, s);
        if (s == fmi2OK) q->mode = F_CONT;
        break;
    case 2:
        BEGIN_CALL("fmi2SetTime");
        s = fmi2SetTime(q->c, chance(0.9) ? q->t + 1e-3 : any_value(0.0));
        status_seen(q, s);
        if (s == fmi2OK) q->t += 1e-3;
        break;
    case 3:
        BEGIN_CALL("fmi2GetContinuousStates");
        s = fmi2GetContinuousStates(q->c, x, (size_t)n);
        status_seen(q, s);
        if (s == fmi2OK)
            for (i = 0; i < n; i++)
                if (!isfinite(x[i])) fail("fmi2GetContinuousStates returned fmi2OK with %g", x[i]);
        for (i = 0; i < n; i++) x[i] = chance(0.9) ? x[i] + 1e-3 * (runit() - 0.5) : any_value(0.0);
        BEGIN_CALL("fmi2SetContinuousStates");
        s = fmi2SetContinuousStates(q->c, x, (size_t)n);
        status_seen(q, s);
        break;
    case 4:
    case 5:
        BEGIN_CALL("fmi2GetDerivatives");
        s = fmi2GetDerivatives(q->c, dx, (size_t)n);
        status_seen(q, s);
        if (s == fmi2OK)
            for (i = 0; i < n; i++)
                if (!isfinite(dx[i]))
                    fail("fmi2GetDerivatives returned fmi2OK with der(%s) = %g", M->variables[vr_x(i)].name, dx[i]);
        break;
    case 6: {
        fmi2Boolean enter = 0, term = 0;
        BEGIN_CALL("fmi2CompletedIntegratorStep");
        s = fmi2CompletedIntegratorStep(q->c, fmi2True, &enter, &term);
        status_seen(q, s);
        break;
    }
    case 7: {
        unsigned known[2], unknown[4];
        double seed[2], out[4];
        known[0] = vr_x(rint_below(M->nx));
        known[1] = M->nu ? vr_u(rint_below(M->nu)) : vr_x(0);
        seed[0] = chance(0.9) ? 1.0 : any_value(1.0);
        seed[1] = chance(0.9) ? 0.5 : any_value(1.0);
        for (i = 0; i < 4; i++) unknown[i] = chance(0.5) ? vr_x(rint_below(M->nx)) + (unsigned)M->nx : random_vr();
        BEGIN_CALL("fmi2GetDirectionalDerivative");
        s = fmi2GetDirectionalDerivative(q->c, unknown, 4, known, 2, seed, out);
        status_seen(q, s);
        break;
    }
    default:
        BEGIN_CALL("fmi2EnterEventMode");
        s = fmi2EnterEventMode(q->c);
        status_seen(q, s);
        if (s == fmi2OK) q->mode = F_EVENT;
    }
}

/* One call, steered by the guessed mode: mostly one that is legal there, sometimes any. */
static void one_call(seq* q) {
    fmi2Status s;
    int pick = rint_below(100), any = chance(0.05);
    fmode m = any ? (fmode)rint_below(7) : q->mode;
    switch (m) {
    case F_INSTANTIATED:
        if (pick < 30) {
            double t0 = chance(0.9) ? 0.0 : any_value(0.0);
            TRACE("  fmi2SetupExperiment(%g)\n", t0);
            BEGIN_CALL("fmi2SetupExperiment");
            s = fmi2SetupExperiment(q->c, chance(0.5), 1e-6, t0, chance(0.2), t0 + 10.0);
            status_seen(q, s);
            if (s == fmi2OK) q->t = t0;
        } else if (pick < 45) {
            op_set_real(q);
        } else if (pick < 50) {
            const char* cats[] = {"logEvents", "logStatusError", "logAll", "nonsense"};
            fmi2Boolean on = chance(0.5);
            size_t n = (size_t)rint_below(3);
            BEGIN_CALL("fmi2SetDebugLogging");
            s = fmi2SetDebugLogging(q->c, on, n, cats + rint_below(2));
            status_seen(q, s);
            if (s == fmi2OK && !on) q->logs_errors = 0;
            if (s == fmi2OK && on && n == 0) q->logs_errors = 1;
        } else {
            BEGIN_CALL("fmi2EnterInitializationMode");
            s = fmi2EnterInitializationMode(q->c);
            status_seen(q, s);
            if (s == fmi2OK) q->mode = F_INIT;
        }
        break;
    case F_INIT:
        if (pick < 35) {
            op_set_real(q);
        } else if (pick < 55) {
            op_get_real(q);
        } else {
            BEGIN_CALL("fmi2ExitInitializationMode");
            s = fmi2ExitInitializationMode(q->c);
            status_seen(q, s);
            if (s == fmi2OK) q->mode = q->is_cs ? F_STEP : F_EVENT;
        }
        break;
    case F_STEP:
        if (pick < 45) {
            if (chance(0.01)) op_run(q);
            else op_do_step(q);
        }
        else if (pick < 60) op_set_real(q);
        else if (pick < 72) op_get_real(q);
        else if (pick < 88) op_state(q);
        else if (pick < 92) {
            fmi2Real v = 0.0;
            fmi2StatusKind k = (fmi2StatusKind)rint_below(4);
            BEGIN_CALL("fmi2GetRealStatus");
            s = fmi2GetRealStatus(q->c, k, &v);
            status_seen(q, s);
        } else if (pick < 95) {
            BEGIN_CALL("fmi2Terminate");
            s = fmi2Terminate(q->c);
            status_seen(q, s);
            if (s == fmi2OK) q->mode = F_TERMINATED;
        } else {
            BEGIN_CALL("fmi2Reset");
            s = fmi2Reset(q->c);
            status_seen(q, s);
            if (s == fmi2OK) q->mode = F_INSTANTIATED, q->t = 0.0;
        }
        break;
    case F_EVENT:
    case F_CONT:
        if (M->kind != RT_CONTINUOUS || q->is_cs) {
            op_do_step(q);
        } else if (pick < 60) {
            op_me(q);
        } else if (pick < 72) {
            op_set_real(q);
        } else if (pick < 82) {
            op_get_real(q);
        } else if (pick < 95) {
            op_state(q);
        } else {
            BEGIN_CALL("fmi2Terminate");
            s = fmi2Terminate(q->c);
            status_seen(q, s);
            if (s == fmi2OK) q->mode = F_TERMINATED;
        }
        break;
    case F_TERMINATED:
    case F_ERROR:
        if (pick < 40) {
            BEGIN_CALL("fmi2Reset");
            s = fmi2Reset(q->c);
            status_seen(q, s);
            if (s == fmi2OK) q->mode = F_INSTANTIATED, q->t = 0.0;
        } else if (pick < 70) {
            op_state(q);
        } else {
            op_get_real(q);
        }
        break;
    }
}

/* Instantiating an FMU with a data table reads and checks its resource file (tens of ms under
 * the sanitizers): most of its sequences start from a kept instance instead, brought back to
 * the state of a fresh one by fmi2Reset and the default log categories. */
static fmi2Component kept;
static long long kept_allocs;

static fmi2Component fresh_or_kept(const char* uri, int is_cs, int logging_on, int* fresh) {
    static const fmi2String defaults[] = {"logStatusWarning", "logStatusDiscard",
                                          "logStatusError", "logStatusFatal"};
    *fresh = M->n_data == 0 || !kept || chance(0.01);
    if (!*fresh) {
        BEGIN_CALL("fmi2Reset (kept instance)");
        if (fmi2Reset(kept) != fmi2OK || fmi2SetDebugLogging(kept, fmi2False, 0, NULL) != fmi2OK ||
            fmi2SetDebugLogging(kept, fmi2True, logging_on ? 0 : 4, defaults) != fmi2OK)
            fail("the kept instance could not be reset");
        if (outstanding_allocs != kept_allocs)
            fail("%lld allocations outstanding after the previous sequence",
                 outstanding_allocs - kept_allocs);
        return kept;
    }
    if (kept) {
        BEGIN_CALL("fmi2FreeInstance (kept instance)");
        fmi2FreeInstance(kept);
        kept = NULL;
        if (outstanding_allocs != 0)
            fail("%lld allocations outstanding after fmi2FreeInstance", outstanding_allocs);
    }
    BEGIN_CALL("fmi2Instantiate");
    return fmi2Instantiate("fuzz", is_cs ? fmi2CoSimulation : fmi2ModelExchange, M->guid, uri,
                           &CALLBACKS, fmi2False, logging_on ? fmi2True : fmi2False);
}

static void run_sequence(const char* uri, uint64_t seed) {
    seq q;
    int i, n, fresh, logging_on;
    memset(&q, 0, sizeof q);
    q.logs_errors = 1;
    rng_state = seed * 0x2545F4914F6CDD1Dull + 1;
    q.is_cs = M->kind == RT_DISCRETE || chance(0.6);
    q.mode = F_INSTANTIATED;
    TRACE("sequence %llu: %s\n", (unsigned long long)seed, q.is_cs ? "Co-Simulation" : "Model Exchange");
    if (chance(0.02)) { /* instantiation errors: wrong GUID, wrong type, missing resources */
        fmi2Component bad;
        BEGIN_CALL("fmi2Instantiate");
        switch (rint_below(3)) {
        case 0: bad = fmi2Instantiate("h", fmi2CoSimulation, "{wrong}", uri, &CALLBACKS, 0, 0); break;
        case 1: bad = fmi2Instantiate("", fmi2CoSimulation, M->guid, uri, &CALLBACKS, 0, 0); break;
        default: bad = fmi2Instantiate("h", (fmi2Type)7, M->guid, uri, &CALLBACKS, 0, 0);
        }
        if (bad) fail("fmi2Instantiate accepted an illegal call");
    }
    logging_on = chance(0.1);
    q.c = fresh_or_kept(uri, q.is_cs, logging_on, &fresh);
    if (!q.c) {
        fail("fmi2Instantiate returned NULL for a legal call");
        return;
    }
    n = 2 + rint_below(150);
    for (i = 0; i < n && !failures; i++) one_call(&q);
    if (M->n_data > 0 && chance(0.99)) { /* keep the instance: free its states explicitly */
        for (i = 0; i < N_STATES; i++)
            if (q.states[i]) fmi2FreeFMUstate(q.c, &q.states[i]);
        if (fresh) kept_allocs = outstanding_allocs; /* the instance, its arrays and table */
        else if (outstanding_allocs != kept_allocs)
            fail("sequence %llu: %lld allocations more than the instance's own after freeing "
                 "its FMU states", (unsigned long long)seed, outstanding_allocs - kept_allocs);
        kept = q.c;
    } else {
        if (chance(0.5)) /* free some states, leave the others to fmi2FreeInstance */
            for (i = 0; i < N_STATES; i++)
                if (q.states[i] && chance(0.5)) fmi2FreeFMUstate(q.c, &q.states[i]);
        BEGIN_CALL("fmi2FreeInstance");
        fmi2FreeInstance(q.c);
        kept = NULL; /* q.c was the only live instance */
        if (outstanding_allocs != 0)
            fail("sequence %llu: %lld allocations outstanding after fmi2FreeInstance",
                 (unsigned long long)seed, outstanding_allocs);
    }
    n_sequences++;
    n_me_sequences += !q.is_cs;
    n_calls += q.calls;
    n_ok_steps += q.ok_steps;
    n_failed_steps += q.failed_steps;
    n_discards += q.discards;
    n_errors += q.errors;
}

static uint64_t current_seed;

#ifdef HAVE_DEATH_CALLBACK
static void on_death(void) {
    fprintf(stderr, "HARNESS: sanitizer report during sequence %llu, last call %s; "
            "replay with: harness URI trace %llu\n",
            (unsigned long long)current_seed, current_call, (unsigned long long)current_seed);
}
#endif

int main(int argc, char** argv) {
    const char* uri;
#ifdef HAVE_DEATH_CALLBACK
    __sanitizer_set_death_callback(on_death);
#endif
    if (argc < 3) {
        fprintf(stderr, "usage: %s RESOURCE_URI case N | fuzz SEED N | trace SEED\n", argv[0]);
        return 2;
    }
    uri = argv[1];
    if (strcmp(argv[2], "case") == 0 && argc == 4) {
        switch (atoi(argv[3])) {
        case 1: return case1(uri);
        case 2: return case2(uri);
        case 3: return case3(uri);
        case 4: return case4(uri);
        case 5: return case5(uri);
        case 6: return case6(uri);
        case 7: return case7(uri);
        case 8: return case8(uri);
        case 9: return case9(uri);
        default: fprintf(stderr, "unknown case %s\n", argv[3]); return 2;
        }
    }
    if ((strcmp(argv[2], "fuzz") == 0 && argc == 5) || (strcmp(argv[2], "trace") == 0 && argc == 4)) {
        uint64_t seed = strtoull(argv[3], NULL, 10);
        long long i, n = argc == 5 ? atoll(argv[4]) : 1;
        verbose = strcmp(argv[2], "trace") == 0;
        for (i = 0; i < n && !failures; i++) {
            current_seed = seed + (uint64_t)i;
            run_sequence(uri, current_seed);
            if (failures)
                fprintf(stderr, "HARNESS: failing sequence %llu; replay with: harness URI trace %llu\n",
                        (unsigned long long)current_seed, (unsigned long long)current_seed);
        }
        if (kept) {
            BEGIN_CALL("fmi2FreeInstance (kept instance)");
            fmi2FreeInstance(kept);
            if (outstanding_allocs != 0)
                fail("%lld allocations outstanding after fmi2FreeInstance", outstanding_allocs);
        }
        printf("{\"model\": \"%s\", \"sequences\": %lld, \"me_sequences\": %lld, \"calls\": %lld, "
               "\"ok_steps\": %lld, \"failed_steps\": %lld, \"discards\": %lld, \"errors\": %lld, "
               "\"restores\": %lld, \"evaluations\": %lld}\n",
               M->model_identifier, n_sequences, n_me_sequences, n_calls, n_ok_steps,
               n_failed_steps, n_discards, n_errors, n_restores, evals_total);
        return failures ? 1 : 0;
    }
    fprintf(stderr, "usage: %s RESOURCE_URI case N | fuzz SEED N | trace SEED\n", argv[0]);
    return 2;
}
