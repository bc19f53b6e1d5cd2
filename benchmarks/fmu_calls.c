/* Times fmi2GetDerivatives, fmi2GetDirectionalDerivative and fmi2DoStep of an FMU binary
 * without any Python in the loop. Usage: fmu_calls <binary.so> <guid> <resource-uri> <vr-file>
 * vr-file: "nx nu" then nx state, nx derivative and nu input value references.
 * Prints one JSON object (microseconds per call; jacobian_seed_by_seed_us: per whole Jacobian,
 * one fmi2GetDirectionalDerivative per unit seed after each state change;
 * finite_difference_jacobian_us: the same Jacobian by forward differences, one extra
 * fmi2GetDerivatives per state and input, for comparison). */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c; (void)m;
}

static double now_us(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec * 1e6 + t.tv_nsec * 1e-3;
}

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); if (!name) { fprintf(stderr, "missing " #name "\n"); return 1; }

int main(int argc, char **argv) {
    if (argc < 5) { fprintf(stderr, "usage: fmu_calls lib guid uri vr-file\n"); return 2; }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    FILE *vf = fopen(argv[4], "r");
    int nx = 0, nu = 0;
    if (!vf || fscanf(vf, "%d %d", &nx, &nu) != 2) { fprintf(stderr, "bad vr file\n"); return 2; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2EnterContinuousTimeMode) LOAD(fmi2SetContinuousStates)
    LOAD(fmi2GetDerivatives) LOAD(fmi2GetDirectionalDerivative) LOAD(fmi2FreeInstance) LOAD(fmi2DoStep)
    LOAD(fmi2GetContinuousStates) LOAD(fmi2SetReal)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component me = fmi2Instantiate("me", fmi2ModelExchange, argv[2], argv[3], &cb, fmi2False, fmi2False);
    fmi2Component cs = fmi2Instantiate("cs", fmi2CoSimulation, argv[2], argv[3], &cb, fmi2False, fmi2False);
    if (!me || !cs) { fprintf(stderr, "instantiate failed\n"); return 1; }
    fmi2SetupExperiment(me, fmi2False, 0, 0, fmi2False, 0);
    fmi2EnterInitializationMode(me); fmi2ExitInitializationMode(me); fmi2EnterContinuousTimeMode(me);
    fmi2SetupExperiment(cs, fmi2False, 0, 0, fmi2False, 0);
    fmi2EnterInitializationMode(cs); fmi2ExitInitializationMode(cs);
    double *x = calloc(nx, sizeof(double)), *dx = calloc(nx, sizeof(double)), *seed = calloc(nx + nu, sizeof(double));
    double *dd = calloc(nx, sizeof(double));
    fmi2ValueReference *vr_unknown = calloc(nx, sizeof(fmi2ValueReference)), *vr_known = calloc(nx + nu, sizeof(fmi2ValueReference));
    for (int i = 0; i < nx; i++) if (fscanf(vf, "%u", &vr_known[i]) != 1) return 2;
    for (int i = 0; i < nx; i++) if (fscanf(vf, "%u", &vr_unknown[i]) != 1) return 2;
    for (int i = 0; i < nu; i++) if (fscanf(vf, "%u", &vr_known[nx + i]) != 1) return 2;
    fclose(vf);
    for (int i = 0; i < nx + nu; i++) seed[i] = 1.0 / (1 + i);
    fmi2GetContinuousStates(me, x, nx);
    /* The machine may be shared: every figure is the fastest of R interleaved rounds, so that
     * derivative and Jacobian timings see the same load. */
    enum { R = 10 };
    int N = 10000, ND = N / 4, J = N / 40;
    double acc = 0, one = 1.0, t_der = 1e300, t_dir = 1e300, t_jac = 1e300, t_fd = 1e300, t0;
    double *u = calloc(nu + 1, sizeof(double));
    for (int r = 0; r < R; r++) {
        t0 = now_us();
        for (int k = 0; k < N; k++) { x[0] += 1e-12; fmi2SetContinuousStates(me, x, nx); fmi2GetDerivatives(me, dx, nx); acc += dx[nx - 1]; }
        double t = (now_us() - t0) / N;
        if (t < t_der) t_der = t;
        /* one dense seed right after a state change */
        t0 = now_us();
        for (int k = 0; k < ND; k++) { x[0] += 1e-12; fmi2SetContinuousStates(me, x, nx); fmi2GetDirectionalDerivative(me, vr_unknown, nx, vr_known, nx + nu, seed, dd); acc += dd[0]; }
        t = (now_us() - t0) / ND;
        if (t < t_dir) t_dir = t;
        /* the whole nx x (nx+nu) Jacobian as CVODE-type importers request it: after each state
         * change, one call per unit seed (column) */
        t0 = now_us();
        for (int k = 0; k < J; k++) {
            x[0] += 1e-12;
            fmi2SetContinuousStates(me, x, nx);
            for (int j = 0; j < nx + nu; j++) {
                fmi2GetDirectionalDerivative(me, vr_unknown, nx, &vr_known[j], 1, &one, dd);
                acc += dd[nx - 1];
            }
        }
        t = (now_us() - t0) / J;
        if (t < t_jac) t_jac = t;
        /* forward differences: the derivatives at the state, then one evaluation per
         * perturbed state and input (inputs start at 0) */
        t0 = now_us();
        for (int k = 0; k < J; k++) {
            x[0] += 1e-12;
            fmi2SetContinuousStates(me, x, nx);
            fmi2GetDerivatives(me, dx, nx);
            for (int j = 0; j < nx; j++) {
                x[j] += 1e-7;
                fmi2SetContinuousStates(me, x, nx);
                fmi2GetDerivatives(me, dd, nx);
                acc += dd[nx - 1] - dx[nx - 1];
                x[j] -= 1e-7;
            }
            for (int j = 0; j < nu; j++) {
                u[j] = 1e-7;
                fmi2SetReal(me, &vr_known[nx + j], 1, &u[j]);
                fmi2GetDerivatives(me, dd, nx);
                acc += dd[nx - 1] - dx[nx - 1];
                u[j] = 0.0;
                fmi2SetReal(me, &vr_known[nx + j], 1, &u[j]);
            }
        }
        t = (now_us() - t0) / J;
        if (t < t_fd) t_fd = t;
    }
    int M = 2000;
    t0 = now_us();
    for (int k = 0; k < M; k++) fmi2DoStep(cs, k * 1e-3, 1e-3, fmi2True);
    double t_step = (now_us() - t0) / M;
    printf("{\"derivatives_us\": %.4f, \"directional_derivative_us\": %.4f, \"jacobian_seed_by_seed_us\": %.3f, "
           "\"finite_difference_jacobian_us\": %.3f, \"cs_step_1ms_us\": %.3f, \"checksum\": %g}\n",
           t_der, t_dir, t_jac, t_fd, t_step, acc);
    fmi2FreeInstance(me); fmi2FreeInstance(cs);
    return 0;
}
