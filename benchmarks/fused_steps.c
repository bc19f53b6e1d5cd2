/* Steps an FMI 2.0 Co-Simulation FMU (the fused loop of `cosim export SCENARIO --fmu`) in C,
 * with no importer around it: the FMU's own compute per step, the floor under any sweep run
 * (docs/sweeps.md, "The limit"). Usage:
 *   fused_steps <binary.so> <model-identifier> <guid> <resource-uri> <steps> <step-size> [vr ...]
 * Instantiates, initializes at t = 0, calls fmi2DoStep <steps> times, then reads the given
 * Real value references. Prints one JSON object: init_us (instantiate to exitInitializationMode),
 * loop_us (the doStep loop alone), us_per_step, and final: the values read at the end ("%.17g",
 * so that a caller can compare them bit for bit with another importer's run). */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)c;
    if (s > fmi2Warning) fprintf(stderr, "FMU: %s\n", m);
}

static double now_us(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec * 1e6 + t.tv_nsec * 1e-3;
}

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); \
    if (!name) { fprintf(stderr, "missing " #name "\n"); return 1; }
#define CHECK(call) if ((call) > fmi2Warning) { fprintf(stderr, "failed: " #call "\n"); return 1; }

int main(int argc, char **argv) {
    if (argc < 7) {
        fprintf(stderr, "usage: fused_steps lib model-identifier guid resource-uri steps step-size [vr ...]\n");
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2DoStep) LOAD(fmi2GetReal) LOAD(fmi2Terminate)
    LOAD(fmi2FreeInstance)
    long steps = strtol(argv[5], NULL, 10);
    double h = strtod(argv[6], NULL);
    int nvr = argc - 7;
    if (steps < 1 || !(h > 0)) { fprintf(stderr, "steps >= 1 and step-size > 0\n"); return 2; }
    fmi2ValueReference *vr = calloc((size_t)nvr + 1, sizeof *vr);
    double *val = calloc((size_t)nvr + 1, sizeof *val);
    if (!vr || !val) { fprintf(stderr, "out of memory\n"); return 1; }
    for (int i = 0; i < nvr; i++) vr[i] = (fmi2ValueReference)strtoul(argv[7 + i], NULL, 10);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    double t0 = now_us();
    fmi2Component c = fmi2Instantiate(argv[2], fmi2CoSimulation, argv[3], argv[4], &cb, fmi2False, fmi2False);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 1; }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0))
    CHECK(fmi2EnterInitializationMode(c))
    CHECK(fmi2ExitInitializationMode(c))
    double t1 = now_us();
    for (long k = 0; k < steps; k++)  /* t = k h, as the master computes it (no accumulated sum) */
        CHECK(fmi2DoStep(c, k * h, h, fmi2True))
    double t2 = now_us();
    if (nvr) CHECK(fmi2GetReal(c, vr, (size_t)nvr, val))
    printf("{\"steps\": %ld, \"init_us\": %.3f, \"loop_us\": %.3f, \"us_per_step\": %.4f, \"final\": [",
           steps, t1 - t0, t2 - t1, (t2 - t1) / steps);
    for (int i = 0; i < nvr; i++) printf("%s%.17g", i ? ", " : "", val[i]);
    printf("]}\n");
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    free(vr);
    free(val);
    return 0;
}
