/* fmu_calls.c for FMI 3.0: times fmi3GetContinuousStateDerivatives,
 * fmi3GetDirectionalDerivative (one dense seed, and the whole Jacobian seed by seed), the
 * forward-difference Jacobian and a 1 ms fmi3DoStep, without Python in the loop.
 * Usage: fmu_calls3 <binary.so> <instantiation token> <resource path> <vr-file>
 * vr-file: "nx nu n_state_vars n_input_vars n_der_vars", then for the state, input and
 * derivative variables a line of value references and a line of element counts (FMI 3 array
 * variables). The Jacobian is requested seed by seed as an FMI 3 importer must: one known
 * variable (the array holding the element) with a unit seed over its elements.
 * Prints one JSON object with the keys of fmu_calls. */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi3Functions.h"

static void logger(fmi3InstanceEnvironment e, fmi3Status s, fmi3String c, fmi3String m) {
    (void)e; (void)s; (void)c; (void)m;
}

static double now_us(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec * 1e6 + t.tv_nsec * 1e-3;
}

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); if (!name) { fprintf(stderr, "missing " #name "\n"); return 1; }

int main(int argc, char **argv) {
    if (argc < 5) { fprintf(stderr, "usage: fmu_calls3 lib token resource-path vr-file\n"); return 2; }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    FILE *vf = fopen(argv[4], "r");
    int nx = 0, nu = 0, nsv = 0, niv = 0, ndv = 0;
    if (!vf || fscanf(vf, "%d %d %d %d %d", &nx, &nu, &nsv, &niv, &ndv) != 5) { fprintf(stderr, "bad vr file\n"); return 2; }
    int nkv = nsv + niv;
    fmi3ValueReference *kvr = calloc(nkv, sizeof *kvr), *dvr = calloc(ndv, sizeof *dvr);
    int *kn = calloc(nkv, sizeof(int)), *dn = calloc(ndv, sizeof(int));
    for (int i = 0; i < nsv; i++) if (fscanf(vf, "%u", &kvr[i]) != 1) return 2;
    for (int i = 0; i < nsv; i++) if (fscanf(vf, "%d", &kn[i]) != 1) return 2;
    for (int i = 0; i < niv; i++) if (fscanf(vf, "%u", &kvr[nsv + i]) != 1) return 2;
    for (int i = 0; i < niv; i++) if (fscanf(vf, "%d", &kn[nsv + i]) != 1) return 2;
    for (int i = 0; i < ndv; i++) if (fscanf(vf, "%u", &dvr[i]) != 1) return 2;
    for (int i = 0; i < ndv; i++) if (fscanf(vf, "%d", &dn[i]) != 1) return 2;
    fclose(vf);
    /* element e of the knowns lies in known variable var_of[e], at offset first[var_of[e]] */
    int *var_of = calloc(nx + nu, sizeof(int)), *first = calloc(nkv, sizeof(int));
    for (int v = 0, e = 0; v < nkv; v++) { first[v] = e; for (int j = 0; j < kn[v]; j++) var_of[e++] = v; }
    LOAD(fmi3InstantiateModelExchange) LOAD(fmi3InstantiateCoSimulation) LOAD(fmi3EnterInitializationMode)
    LOAD(fmi3ExitInitializationMode) LOAD(fmi3EnterContinuousTimeMode) LOAD(fmi3SetContinuousStates)
    LOAD(fmi3GetContinuousStateDerivatives) LOAD(fmi3GetDirectionalDerivative) LOAD(fmi3FreeInstance)
    LOAD(fmi3DoStep) LOAD(fmi3GetContinuousStates) LOAD(fmi3SetFloat64)
    fmi3Instance me = fmi3InstantiateModelExchange("me", argv[2], argv[3], fmi3False, fmi3False, NULL, logger);
    fmi3Instance cs = fmi3InstantiateCoSimulation("cs", argv[2], argv[3], fmi3False, fmi3False, fmi3False,
                                                  fmi3False, NULL, 0, NULL, logger, NULL);
    if (!me || !cs) { fprintf(stderr, "instantiate failed\n"); return 1; }
    if (fmi3EnterInitializationMode(me, fmi3False, 0, 0, fmi3False, 0) != fmi3OK || fmi3ExitInitializationMode(me) != fmi3OK
        || fmi3EnterContinuousTimeMode(me) != fmi3OK) { fprintf(stderr, "ME initialization failed\n"); return 1; }
    if (fmi3EnterInitializationMode(cs, fmi3False, 0, 0, fmi3False, 0) != fmi3OK || fmi3ExitInitializationMode(cs) != fmi3OK)
        { fprintf(stderr, "CS initialization failed\n"); return 1; }
    double *x = calloc(nx, sizeof(double)), *dx = calloc(nx, sizeof(double)), *seed = calloc(nx + nu, sizeof(double));
    double *dd = calloc(nx, sizeof(double)), *u = calloc(nu + 1, sizeof(double));
    double *unit = calloc(nx + nu, sizeof(double));
    for (int i = 0; i < nx + nu; i++) seed[i] = 1.0 / (1 + i);
    fmi3GetContinuousStates(me, x, nx);
    enum { R = 10 }; /* fastest of R interleaved rounds, as in fmu_calls.c */
    int N = 10000, ND = N / 4, J = N / 40;
    double acc = 0, t_der = 1e300, t_dir = 1e300, t_jac = 1e300, t_fd = 1e300, t0, t;
    for (int r = 0; r < R; r++) {
        t0 = now_us();
        for (int k = 0; k < N; k++) { x[0] += 1e-12; fmi3SetContinuousStates(me, x, nx); fmi3GetContinuousStateDerivatives(me, dx, nx); acc += dx[nx - 1]; }
        t = (now_us() - t0) / N;
        if (t < t_der) t_der = t;
        t0 = now_us();
        for (int k = 0; k < ND; k++) { x[0] += 1e-12; fmi3SetContinuousStates(me, x, nx); fmi3GetDirectionalDerivative(me, dvr, ndv, kvr, nkv, seed, nx + nu, dd, nx); acc += dd[0]; }
        t = (now_us() - t0) / ND;
        if (t < t_dir) t_dir = t;
        t0 = now_us();
        for (int k = 0; k < J; k++) {
            x[0] += 1e-12;
            fmi3SetContinuousStates(me, x, nx);
            for (int j = 0; j < nx + nu; j++) {
                int v = var_of[j];
                unit[j] = 1.0;
                fmi3GetDirectionalDerivative(me, dvr, ndv, &kvr[v], 1, &unit[first[v]], kn[v], dd, nx);
                unit[j] = 0.0;
                acc += dd[nx - 1];
            }
        }
        t = (now_us() - t0) / J;
        if (t < t_jac) t_jac = t;
        t0 = now_us();
        for (int k = 0; k < J; k++) {
            x[0] += 1e-12;
            fmi3SetContinuousStates(me, x, nx);
            fmi3GetContinuousStateDerivatives(me, dx, nx);
            for (int j = 0; j < nx; j++) {
                x[j] += 1e-7;
                fmi3SetContinuousStates(me, x, nx);
                fmi3GetContinuousStateDerivatives(me, dd, nx);
                acc += dd[nx - 1] - dx[nx - 1];
                x[j] -= 1e-7;
            }
            for (int j = 0; j < nu; j++) { /* an input element: set its whole array */
                int v = var_of[nx + j], o = first[v] - nx;
                u[j] = 1e-7;
                fmi3SetFloat64(me, &kvr[v], 1, &u[o], kn[v]);
                fmi3GetContinuousStateDerivatives(me, dd, nx);
                acc += dd[nx - 1] - dx[nx - 1];
                u[j] = 0.0;
                fmi3SetFloat64(me, &kvr[v], 1, &u[o], kn[v]);
            }
        }
        t = (now_us() - t0) / J;
        if (t < t_fd) t_fd = t;
    }
    int M = 2000;
    fmi3Boolean ev, term, early;
    fmi3Float64 last;
    t0 = now_us();
    for (int k = 0; k < M; k++) fmi3DoStep(cs, k * 1e-3, 1e-3, fmi3True, &ev, &term, &early, &last);
    double t_step = (now_us() - t0) / M;
    printf("{\"derivatives_us\": %.4f, \"directional_derivative_us\": %.4f, \"jacobian_seed_by_seed_us\": %.3f, "
           "\"finite_difference_jacobian_us\": %.3f, \"cs_step_1ms_us\": %.3f, \"checksum\": %g}\n",
           t_der, t_dir, t_jac, t_fd, t_step, acc);
    fmi3FreeInstance(me); fmi3FreeInstance(cs);
    return 0;
}
