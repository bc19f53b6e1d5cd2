/* Sanitizer fuzz harness of the FMI 3.0 layer (fmu_build/runtime/fmi3.c), compiled with an FMI 3
 * FMU's shipped sources under AddressSanitizer and UndefinedBehaviorSanitizer (see
 * sanitizer_build.py). The version-neutral core is fuzzed through fmi2_harness.c; this harness
 * drives the FMI 3 entry points with seeded random call sequences: calls in every state,
 * NULL pointers, wrong counts, unknown value references, extreme and non-finite values, FMU
 * states corrupted, truncated, foreign or freed.
 *
 *   harness <resource dir/> fuzz <seed> <n>   run n sequences from seed
 *
 * Checked per call: the status is fmi3OK..fmi3Error; fmi3Error comes with a logged error
 * message; values returned with fmi3OK are finite. A violation prints the sequence's seed and
 * the call and exits 1; any sanitizer report ends the process (exit 86/87/88). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model.h"

static unsigned long long rng_state;

static unsigned rnd(unsigned n) { /* xorshift64*, uniform enough for choosing calls */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return n ? (unsigned)((rng_state * 2685821657736338717ULL) >> 33) % n : 0;
}

static double any_value(void) {
    static const double special[] = {0.0, -0.0, 1.0, -1.0, 1e-3, 0.5, 1e308, -1e308, 1e-320,
                                     1e9, -1e9, 1e-12};
    switch (rnd(8)) {
    case 0: return NAN;
    case 1: return rnd(2) ? INFINITY : -INFINITY;
    case 2:
    case 3: return special[rnd(sizeof special / sizeof special[0])];
    default: return ((double)rnd(2000001) - 1000000.0) * 1e-4;
    }
}

/* ---------------------------------------------------------------- log */

static int n_errors_logged;
static int bad_status_logged;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    (void)env;
    if (status == fmi3Error) n_errors_logged++;
    if ((int)status < 0 || status > fmi3Fatal || !category || !message || !message[0])
        bad_status_logged = 1;
}

/* ---------------------------------------------------------------- checks */

static unsigned long long seq_seed;
static const char* call_name;
static int errors_muted;
static unsigned long n_calls_total, n_ok_total, n_ok_step, n_ok_deserialize, n_ok_get; /* fmi3SetDebugLogging(loggingOn = false) may switch error logs off */

static void violation(const char* what) {
    printf("VIOLATION seed=%llu call=%s: %s\n", seq_seed, call_name, what);
    exit(1);
}

static void check(fmi3Status st, int errors_before) {
    if ((int)st < 0 || st > fmi3Error) violation("status outside fmi3OK..fmi3Error");
    if (st == fmi3Error && n_errors_logged == errors_before && !errors_muted)
        violation("fmi3Error without a logged error message");
    if (bad_status_logged) violation("log message with a bad status, no category or no text");
}

#define CALL(NAME, EXPR)                       \
    do {                                       \
        int before_ = n_errors_logged;         \
        fmi3Status st_;                        \
        call_name = NAME;                      \
        st_ = (EXPR);                          \
        check(st_, before_);                   \
        last = st_;                            \
        n_calls_total++;                       \
        if (st_ == fmi3OK) n_ok_total++;       \
    } while (0)

/* ---------------------------------------------------------------- one sequence */

#define MAXN 8
#define MAXSTATES 4

static unsigned n_vr(void) {
    const rt_model* m = &rt_model_info;
    return (unsigned)(1 + m->nx + (m->kind == RT_CONTINUOUS ? m->nx : 0) + m->nu + m->ny + m->np + 1);
}

static unsigned any_vr(void) { return rnd(8) == 0 ? n_vr() + rnd(1000) : rnd(n_vr()); }

static void sequence(const char* resources, unsigned long long seed) {
    const rt_model* m = &rt_model_info;
    int is_cs = m->kind != RT_CONTINUOUS || rnd(2);
    fmi3Instance c;
    fmi3FMUState states[MAXSTATES] = {0};
    unsigned char* blob = NULL;
    size_t blob_size = 0;
    fmi3Status last = fmi3OK;
    double t = 0.0;
    int k, n_calls = 5 + (int)rnd(80);
    seq_seed = seed;
    call_name = "instantiate";
    if (is_cs)
        c = fmi3InstantiateCoSimulation("fuzz", rnd(30) ? m->guid : "{bad}", resources, 0,
                                        rnd(4) == 0, 0, 0, NULL, 0, NULL, logger, NULL);
    else
        c = fmi3InstantiateModelExchange("fuzz", rnd(30) ? m->guid : "{bad}", resources, 0,
                                         rnd(4) == 0, NULL, logger);
    if (!c) {
        if (!n_errors_logged) violation("instantiation refused without a message");
        return;
    }
    if (rnd(4)) { /* mostly start from a valid initialization, to reach step mode */
        CALL("fmi3EnterInitializationMode", fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0));
        CALL("fmi3ExitInitializationMode", fmi3ExitInitializationMode(c));
    }
    for (k = 0; k < n_calls; k++) {
        fmi3ValueReference vr[MAXN];
        double v[MAXN + 1];
        size_t n = rnd(MAXN + 1), nv = rnd(6) ? n : rnd(MAXN + 1), i;
        int s = (int)rnd(MAXSTATES);
        for (i = 0; i < n; i++) vr[i] = any_vr();
        for (i = 0; i <= MAXN; i++) v[i] = any_value();
        switch (rnd(29)) {
        case 0:
            CALL("fmi3EnterInitializationMode",
                 fmi3EnterInitializationMode(c, rnd(2), 1e-6, rnd(4) ? 0.0 : any_value(), rnd(2),
                                             rnd(2) ? 10.0 : any_value()));
            if (last == fmi3OK) t = 0.0;
            break;
        case 1: CALL("fmi3ExitInitializationMode", fmi3ExitInitializationMode(c)); break;
        case 2:
        case 3:
            CALL("fmi3GetFloat64", fmi3GetFloat64(c, rnd(10) ? vr : NULL, n, rnd(10) ? v : NULL, nv));
            if (last == fmi3OK && n > 0) n_ok_get++;
            if (last == fmi3OK)
                for (i = 0; i < n; i++)
                    if (!isfinite(v[i])) violation("non-finite value returned with fmi3OK");
            break;
        case 4:
        case 5: {
            /* mostly inputs and parameters, the settable ones */
            for (i = 0; i < n; i++)
                if (rnd(2)) vr[i] = (fmi3ValueReference)(n_vr() - 1 - rnd((unsigned)(m->nu + m->np + 1)));
            CALL("fmi3SetFloat64", fmi3SetFloat64(c, rnd(10) ? vr : NULL, n, rnd(10) ? v : NULL, nv));
            break;
        }
        case 6:
        case 7:
        case 23: {
            double h = rnd(3) ? 1e-3 : any_value();
            double t0 = rnd(5) ? t : any_value();
            fmi3Boolean ev, term, early;
            fmi3Float64 last_t;
            CALL("fmi3DoStep", fmi3DoStep(c, t0, h, rnd(2), &ev, &term, rnd(20) ? &early : NULL,
                                          &last_t));
            if (last == fmi3OK) t = last_t, n_ok_step++;
            break;
        }
        case 8: CALL("fmi3GetFMUState", fmi3GetFMUState(c, rnd(20) ? &states[s] : NULL)); break;
        case 9:
            CALL("fmi3SetFMUState",
                 fmi3SetFMUState(c, rnd(10) ? states[s] : (fmi3FMUState)&blob_size));
            break;
        case 10: CALL("fmi3FreeFMUState", fmi3FreeFMUState(c, &states[s])); break;
        case 11: {
            size_t size = 0;
            CALL("fmi3SerializedFMUStateSize", fmi3SerializedFMUStateSize(c, states[s], &size));
            if (last == fmi3OK && size > 0 && size < (1u << 24)) {
                free(blob);
                blob_size = size;
                blob = (unsigned char*)malloc(size);
                CALL("fmi3SerializeFMUState",
                     fmi3SerializeFMUState(c, states[s], blob, rnd(10) ? size : size / 2));
            }
            break;
        }
        case 12:
            if (blob) {
                size_t size = rnd(5) ? blob_size : rnd((unsigned)blob_size + 1);
                if (rnd(4) == 0) blob[rnd((unsigned)blob_size)] ^= (unsigned char)(1 + rnd(255));
                CALL("fmi3DeserializeFMUState", fmi3DeserializeFMUState(c, blob, size, &states[s]));
                if (last == fmi3OK) n_ok_deserialize++;
            }
            break;
        case 13: {
            double out[MAXN + 1];
            size_t nk = rnd(MAXN + 1);
            fmi3ValueReference kvr[MAXN];
            for (i = 0; i < nk; i++) kvr[i] = any_vr();
            CALL("fmi3GetDirectionalDerivative",
                 fmi3GetDirectionalDerivative(c, vr, n, kvr, nk, v, rnd(6) ? nk : rnd(MAXN + 1),
                                              out, rnd(6) ? n : nv));
            if (last == fmi3OK)
                for (i = 0; i < n; i++)
                    if (!isfinite(out[i])) violation("non-finite derivative returned with fmi3OK");
            break;
        }
        case 14: CALL("fmi3EnterContinuousTimeMode", fmi3EnterContinuousTimeMode(c)); break;
        case 15: CALL("fmi3EnterEventMode", fmi3EnterEventMode(c)); break;
        case 16: {
            fmi3Boolean a, b, d, e, f;
            fmi3Float64 g;
            CALL("fmi3UpdateDiscreteStates",
                 fmi3UpdateDiscreteStates(c, &a, &b, &d, rnd(20) ? &e : NULL, &f, &g));
            break;
        }
        case 17: {
            size_t nx = rnd(4) ? (size_t)m->nx : rnd(40);
            double* x = (double*)calloc(nx + 1, sizeof(double));
            for (i = 0; i < nx; i++) x[i] = rnd(8) ? 0.01 * (double)i : any_value();
            switch (rnd(4)) {
            case 0: CALL("fmi3SetContinuousStates", fmi3SetContinuousStates(c, x, nx)); break;
            case 1:
                CALL("fmi3GetContinuousStateDerivatives", fmi3GetContinuousStateDerivatives(c, x, nx));
                if (last == fmi3OK)
                    for (i = 0; i < nx; i++)
                        if (!isfinite(x[i])) violation("non-finite derivative returned with fmi3OK");
                break;
            case 2: CALL("fmi3GetContinuousStates", fmi3GetContinuousStates(c, x, nx)); break;
            default: CALL("fmi3GetNominalsOfContinuousStates", fmi3GetNominalsOfContinuousStates(c, x, nx));
            }
            free(x);
            break;
        }
        case 18: {
            fmi3Boolean a, b;
            if (rnd(2)) CALL("fmi3SetTime", fmi3SetTime(c, rnd(3) ? t + 1e-3 : any_value()));
            else CALL("fmi3CompletedIntegratorStep", fmi3CompletedIntegratorStep(c, 1, &a, rnd(20) ? &b : NULL));
            break;
        }
        case 19: CALL("fmi3Terminate", fmi3Terminate(c)); break;
        case 20:
        case 24: /* often: an error leaves the instance usable only after a reset */
        case 25:
        case 26:
            CALL("fmi3Reset", fmi3Reset(c));
            t = 0.0;
            if (rnd(2)) {
                CALL("fmi3EnterInitializationMode", fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0));
                CALL("fmi3ExitInitializationMode", fmi3ExitInitializationMode(c));
            }
            break;
        case 21: {
            fmi3Boolean b[MAXN];
            fmi3Int32 iv[MAXN];
            memset(b, 0, sizeof b);
            memset(iv, 0, sizeof iv);
            switch (rnd(4)) {
            case 0: CALL("fmi3GetBoolean", fmi3GetBoolean(c, vr, n, b, nv)); break;
            case 1: CALL("fmi3SetInt32", fmi3SetInt32(c, vr, n, iv, nv)); break;
            case 2: CALL("fmi3GetIntervalDecimal", fmi3GetIntervalDecimal(c, vr, n, v, NULL)); break;
            default: CALL("fmi3GetAdjointDerivative", fmi3GetAdjointDerivative(c, vr, n, vr, n, v, n, v, n));
            }
            break;
        }
        case 22: {
            const char* cats[3] = {"logEvents", rnd(3) ? "logStatusError" : "noSuchCategory", NULL};
            size_t nc = rnd(3);
            fmi3Boolean on = rnd(2);
            CALL("fmi3SetDebugLogging", fmi3SetDebugLogging(c, on, nc, rnd(10) ? cats : NULL));
            if (last == fmi3OK && !on) errors_muted = 1;
            break;
        }
        default: {
            size_t cnt; /* 27, 28 */
            if (rnd(2)) CALL("fmi3GetNumberOfContinuousStates", fmi3GetNumberOfContinuousStates(c, rnd(20) ? &cnt : NULL));
            else CALL("fmi3GetNumberOfEventIndicators", fmi3GetNumberOfEventIndicators(c, &cnt));
        }
        }
    }
    call_name = "fmi3FreeInstance";
    fmi3FreeInstance(c); /* frees the FMU states still held (LeakSanitizer checks) */
    free(blob);
}

int main(int argc, char** argv) {
    unsigned long long seed, n, i;
    if (argc != 5 || strcmp(argv[2], "fuzz") != 0) {
        fprintf(stderr, "usage: %s <resource dir/> fuzz <seed> <n>\n", argv[0]);
        return 2;
    }
    seed = strtoull(argv[3], NULL, 10);
    n = strtoull(argv[4], NULL, 10);
    for (i = 0; i < n; i++) {
        rng_state = (seed + i) * 0x9E3779B97F4A7C15ULL + 1;
        n_errors_logged = 0;
        errors_muted = 0;
        sequence(argv[1], seed + i);
    }
    printf("ok: %llu sequences from seed %llu\n", n, seed);
    printf("{\"calls\": %lu, \"ok\": %lu, \"ok_doStep\": %lu, \"ok_deserialize\": %lu, "
           "\"ok_getFloat64\": %lu}\n", n_calls_total, n_ok_total, n_ok_step, n_ok_deserialize,
           n_ok_get);
    return 0;
}
