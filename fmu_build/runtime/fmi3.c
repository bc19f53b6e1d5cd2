/* FMI 3.0 API (Model Exchange and Co-Simulation) on top of the same version-neutral core as
 * fmi2.c (runtime.c / runtime.h), the way the Modelica Reference-FMUs keep fmi2Functions.c and
 * fmi3Functions.c over one model. Every variable of the models is a Float64 (the core's Real);
 * the other types, clocks, Scheduled Execution, configuration mode and adjoint derivatives are
 * answered with fmi3Error and a log message. State machine and argument checks follow FMI 3.0.2;
 * a violation returns fmi3Error, logs why and moves the instance to the error state. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "runtime.h"

typedef struct {
    rt_instance S; /* first, so that rt_instance* and Fmi3Instance* convert */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logMessage;
} Fmi3Instance;

/* M_STEP_COMPLETE is FMI 3's Step Mode. */
#define ALIVE (M_INSTANTIATED | M_INIT | M_EVENT | M_CONT | M_STEP_COMPLETE | M_TERMINATED | M_ERROR)
#define READABLE (M_INIT | M_EVENT | M_CONT | M_STEP_COMPLETE | M_TERMINATED | M_ERROR)
#define WRITABLE (M_INSTANTIATED | M_INIT | M_EVENT | M_CONT | M_STEP_COMPLETE)
#define ME_READABLE (M_INIT | M_EVENT | M_CONT | M_TERMINATED | M_ERROR)

enum { ANY_TYPE = -1, ME_ONLY = 0, CS_ONLY = 1 };

/* ---------------------------------------------------------------- callbacks */

/* FMI 3 has no memory callbacks: the FMU uses the C library's allocator. */
static void* std_alloc(rt_instance* S, size_t nobj, size_t size) {
    (void)S;
    return calloc(nobj, size);
}

static void std_free(rt_instance* S, void* p) {
    (void)S;
    free(p);
}

/* FMI 3's logMessage is not printf-like: the message is passed verbatim. */
static void call_logger(fmi3LogMessageCallback cb, fmi3InstanceEnvironment env, int status,
                        const char* category, const char* message) {
    if (cb) cb(env, (fmi3Status)status, category, message);
}

static void cb_log(rt_instance* S, int status, const char* category, const char* message) {
    Fmi3Instance* I = (Fmi3Instance*)S;
    call_logger(I->logMessage, I->env, status, category, message);
}

/* ---------------------------------------------------------------- helpers */

/* The core's mode names, with FMI 3's name of the Co-Simulation step state. */
static const char* mode_name(int mode) {
    return mode == M_STEP_COMPLETE ? "stepMode" : rt_mode_name(mode);
}

static fmi3Status fail(rt_instance* S) {
    if (S->mode != M_FATAL) S->mode = M_ERROR;
    return fmi3Error;
}

#define ERR(S, ...) (rt_log((S), RT_ERROR, LOG_ERROR, __VA_ARGS__), fail(S))

static int allowed(rt_instance* S, const char* f, int mask, int type) {
    if (type != ANY_TYPE && S->is_cs != type) {
        ERR(S, "%s: this function is only for %s, but the instance is %s", f,
            type == CS_ONLY ? "Co-Simulation" : "Model Exchange",
            S->is_cs ? "Co-Simulation" : "Model Exchange");
        return 0;
    }
    if (!(S->mode & mask)) {
        ERR(S, "%s must not be called in state %s", f, mode_name(S->mode));
        return 0;
    }
    return 1;
}

#define BEGIN(F, MASK, TYPE)                                  \
    rt_instance* S = (rt_instance*)instance;                  \
    if (!S) return fmi3Error;                                 \
    if (!allowed(S, #F, (MASK), (TYPE))) return fmi3Error;

#define NOT_NULL(P, F)                                                  \
    if (!(P)) return ERR(S, "%s: argument %s must not be NULL", F, #P);

static fmi3Status set_mode(rt_instance* S, int mode) {
    rt_log(S, RT_OK, LOG_EVENTS, "%s -> %s", mode_name(S->mode), mode_name(mode));
    S->mode = mode;
    return fmi3OK;
}

static const char* kind_name(rt_var_kind k) {
    switch (k) {
    case V_TIME: return "the independent variable";
    case V_X: return "a state";
    case V_DX: return "a state derivative";
    case V_Y: return "an output";
    default: return "not settable";
    }
}

/* Every variable is a scalar: one value per value reference. */
static fmi3Status check_values(rt_instance* S, const char* f, size_t nvr, size_t nValues) {
    if (nvr != nValues)
        return ERR(S, "%s: nValues = %lu must equal nValueReferences = %lu (all variables are "
                   "scalars)", f, (unsigned long)nValues, (unsigned long)nvr);
    return fmi3OK;
}

/* A runtime status as the FMI 3.0 status (numerically equal): RT_DISCARD leaves the instance
 * usable, anything else but RT_OK moves it to the error state. */
static fmi3Status status_of(rt_instance* S, int status) {
    if (status == RT_OK) return fmi3OK;
    if (status == RT_DISCARD) return fmi3Discard;
    return fail(S);
}

/* ---------------------------------------------------------------- common functions */

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    size_t i;
    int j;
    unsigned mask = 0;
    BEGIN(fmi3SetDebugLogging, ALIVE, ANY_TYPE)
    if (nCategories == 0) {
        S->log_mask = loggingOn ? ~0u : 0u;
        return fmi3OK;
    }
    NOT_NULL(categories, "fmi3SetDebugLogging")
    for (i = 0; i < nCategories; i++) {
        unsigned bit = 0;
        for (j = 0; j < RT_N_CATEGORIES && categories[i]; j++)
            if (strcmp(categories[i], rt_category_names[j]) == 0) bit = 1u << j;
        if (!bit)
            return ERR(S, "fmi3SetDebugLogging: unknown log category '%s'",
                       categories[i] ? categories[i] : "(null)");
        mask |= bit;
    }
    if (loggingOn) S->log_mask |= mask;
    else S->log_mask &= ~mask;
    return fmi3OK;
}

/* FMI 3 passes resourcePath as a native path (FMI 2: a file URI, which the core reads):
 * "file://" + the path, with '%' escaped so that the core's URI decoding gives it back.
 * NULL for NULL or out of memory. */
static char* path_to_uri(const char* path) {
    size_t n = 8, k;
    const char* s;
    char* out;
    if (!path) return NULL;
    for (s = path; *s; s++) n += *s == '%' ? 3 : 1;
    out = (char*)malloc(n);
    if (!out) return NULL;
    memcpy(out, "file://", 7);
    k = 7;
    for (s = path; *s; s++) {
        if (*s == '%') {
            memcpy(out + k, "%25", 3);
            k += 3;
        } else {
            out[k++] = *s;
        }
    }
    out[k] = 0;
    return out;
}

static fmi3Instance instantiate(const char* f, int is_cs, fmi3String instanceName,
                                fmi3String instantiationToken, fmi3String resourcePath,
                                fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                fmi3LogMessageCallback logMessage) {
    const rt_model* m = &rt_model_info;
    Fmi3Instance* I;
    rt_instance* S;
    char msg[512];
    char* uri;
    size_t n;
    int st;
    if (!instanceName || !instanceName[0]) {
        snprintf(msg, sizeof msg, "%s: instanceName must be a non-empty string", f);
        call_logger(logMessage, env, fmi3Error, "logStatusError", msg);
        return NULL;
    }
    if (!instantiationToken || strcmp(instantiationToken, m->guid) != 0) {
        snprintf(msg, sizeof msg, "%s: instantiationToken %s does not match %s of %s", f,
                 instantiationToken ? instantiationToken : "(null)", m->guid,
                 m->model_identifier);
        call_logger(logMessage, env, fmi3Error, "logStatusError", msg);
        return NULL;
    }
    if (!is_cs && m->kind != RT_CONTINUOUS) {
        snprintf(msg, sizeof msg, "%s: %s is a sampled controller and supports only "
                 "Co-Simulation", f, m->model_identifier);
        call_logger(logMessage, env, fmi3Error, "logStatusError", msg);
        return NULL;
    }
    I = (Fmi3Instance*)calloc(1, sizeof(Fmi3Instance));
    n = strlen(instanceName) + 1;
    if (I) I->S.name = (char*)malloc(n);
    if (!I || !I->S.name) {
        free(I);
        snprintf(msg, sizeof msg, "%s: out of memory", f);
        call_logger(logMessage, env, fmi3Error, "logStatusError", msg);
        return NULL;
    }
    I->env = env;
    I->logMessage = logMessage;
    S = &I->S;
    memcpy(S->name, instanceName, n);
    S->m = m;
    S->alloc = std_alloc;
    S->dealloc = std_free;
    S->log = cb_log;
    S->fmi_callbacks = NULL;
    S->is_cs = is_cs;
    S->mode = M_INSTANTIATED;
    S->log_mask = LOG_WARNING | LOG_DISCARD | LOG_ERROR | LOG_FATAL;
    if (loggingOn) S->log_mask = ~0u;
    uri = path_to_uri(resourcePath);
    if (resourcePath && !uri) {
        free(S->name);
        free(I);
        snprintf(msg, sizeof msg, "%s: out of memory", f);
        call_logger(logMessage, env, fmi3Error, "logStatusError", msg);
        return NULL;
    }
    st = rt_alloc_arrays(S, uri);
    free(uri);
    if (st != RT_OK) {
        rt_free_arrays(S);
        free(S->name);
        free(I);
        return NULL;
    }
    rt_set_defaults(S);
    rt_log(S, RT_OK, LOG_EVENTS, "instantiated %s (%s, FMI 3.0)", m->model_identifier,
           S->is_cs ? "Co-Simulation" : "Model Exchange");
    return (fmi3Instance)I;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)visible;
    return instantiate("fmi3InstantiateModelExchange", 0, instanceName, instantiationToken,
                       resourcePath, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)visible;
    (void)earlyReturnAllowed; /* fmi3DoStep never returns early */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate; /* providesIntermediateUpdate="false" */
    if (eventModeUsed) {
        call_logger(logMessage, instanceEnvironment, fmi3Error, "logStatusError",
                    "fmi3InstantiateCoSimulation: eventModeUsed must be false "
                    "(hasEventMode=\"false\": the FMU has no events)");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        call_logger(logMessage, instanceEnvironment, fmi3Error, "logStatusError",
                    "fmi3InstantiateCoSimulation: intermediate variables are not provided "
                    "(providesIntermediateUpdate=\"false\")");
        return NULL;
    }
    return instantiate("fmi3InstantiateCoSimulation", 1, instanceName, instantiationToken,
                       resourcePath, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible;
    (void)loggingOn, (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    call_logger(logMessage, instanceEnvironment, fmi3Error, "logStatusError",
                "fmi3InstantiateScheduledExecution: the FMU supports only Model Exchange "
                "and Co-Simulation");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Fmi3Instance* I = (Fmi3Instance*)instance;
    if (!I) return;
    rt_free_arrays(&I->S);
    free(I->S.name);
    free(I);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    BEGIN(fmi3EnterInitializationMode, M_INSTANTIATED, ANY_TYPE)
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime))
        return ERR(S, "fmi3EnterInitializationMode: startTime = %g is not finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return ERR(S, "fmi3EnterInitializationMode: stopTime = %g is before startTime = %g",
                   stopTime, startTime);
    S->t = startTime;
    S->x0_pending = 1;
    rt_invalidate(S);
    return set_mode(S, M_INIT);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    BEGIN(fmi3ExitInitializationMode, M_INIT, ANY_TYPE)
    if (rt_check_parameters(S) != RT_OK) return fail(S);
    S->x0_pending = 1;
    if (rt_ensure_x0(S) != RT_OK) return fail(S); /* also checks that x0 is finite */
    return set_mode(S, S->is_cs ? M_STEP_COMPLETE : M_EVENT);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    BEGIN(fmi3EnterEventMode, M_EVENT | M_CONT, ME_ONLY)
    return set_mode(S, M_EVENT);
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN(fmi3Terminate, M_EVENT | M_CONT | M_STEP_COMPLETE, ANY_TYPE)
    return set_mode(S, M_TERMINATED);
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN(fmi3Reset, ALIVE, ANY_TYPE)
    rt_set_defaults(S);
    return set_mode(S, M_INSTANTIATED);
}

/* ---------------------------------------------------------------- get / set */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    size_t k;
    int i, st;
    BEGIN(fmi3GetFloat64, READABLE, ANY_TYPE)
    if (check_values(S, "fmi3GetFloat64", nvr, nValues) != fmi3OK) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    NOT_NULL(vr, "fmi3GetFloat64")
    NOT_NULL(values, "fmi3GetFloat64")
    for (k = 0; k < nvr; k++) {
        if (rt_classify(S->m, vr[k], &i) == V_UNKNOWN)
            return ERR(S, "fmi3GetFloat64: unknown value reference %u", (unsigned)vr[k]);
        st = rt_get_real(S, vr[k], &values[k]);
        if (st != RT_OK) return status_of(S, st);
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    size_t k;
    int i;
    BEGIN(fmi3SetFloat64, WRITABLE, ANY_TYPE)
    if (check_values(S, "fmi3SetFloat64", nvr, nValues) != fmi3OK) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    NOT_NULL(vr, "fmi3SetFloat64")
    NOT_NULL(values, "fmi3SetFloat64")
    /* check everything first so that a rejected call changes nothing */
    for (k = 0; k < nvr; k++) {
        rt_var_kind kind = rt_classify(S->m, vr[k], &i);
        const char* name = rt_var_name(S->m, vr[k]);
        if (kind == V_UNKNOWN)
            return ERR(S, "fmi3SetFloat64: unknown value reference %u", (unsigned)vr[k]);
        if (kind != V_U && kind != V_P && kind != V_STEP)
            return ERR(S, "fmi3SetFloat64: %s (vr %u) is %s and cannot be set", name,
                       (unsigned)vr[k], kind_name(kind));
        if (!isfinite(values[k]))
            return ERR(S, "fmi3SetFloat64: %s = %g (vr %u) is not finite", name, values[k],
                       (unsigned)vr[k]);
        if (kind != V_U && !(S->mode & (M_INSTANTIATED | M_INIT)))
            return ERR(S, "fmi3SetFloat64: parameter %s (vr %u) is fixed and cannot be set in %s",
                       name, (unsigned)vr[k], mode_name(S->mode));
        if (kind == V_STEP && rt_check_step(S, values[k]) != RT_OK) return fail(S);
    }
    for (k = 0; k < nvr; k++) {
        switch (rt_classify(S->m, vr[k], &i)) {
        case V_U: S->u[i] = values[k]; break;
        case V_P:
            S->p[i] = values[k];
            S->x0_pending = 1;
            break;
        case V_STEP: S->h = values[k]; break;
        default: break;
        }
    }
    rt_invalidate(S);
    return fmi3OK;
}

/* The models have only Float64 variables: any value reference of another type is unknown. */
#define NO_VARIABLES(F, MASK)                                                            \
    BEGIN(F, MASK, ANY_TYPE)                                                             \
    (void)values;                                                                        \
    (void)nValues;                                                                       \
    if (nvr == 0) return fmi3OK;                                                         \
    NOT_NULL(vr, #F)                                                                     \
    return ERR(S, "%s: unknown value reference %u (the model has no variables of this type)", \
               #F, (unsigned)vr[0]);

#define NO_GET(F, T, MASK)                                                               \
    fmi3Status F(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,       \
                 T values[], size_t nValues) {                                            \
        NO_VARIABLES(F, MASK)                                                            \
    }
#define NO_SET(F, T, MASK)                                                               \
    fmi3Status F(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,       \
                 const T values[], size_t nValues) {                                      \
        NO_VARIABLES(F, MASK)                                                            \
    }

NO_GET(fmi3GetFloat32, fmi3Float32, READABLE)
NO_GET(fmi3GetInt8, fmi3Int8, READABLE)
NO_GET(fmi3GetUInt8, fmi3UInt8, READABLE)
NO_GET(fmi3GetInt16, fmi3Int16, READABLE)
NO_GET(fmi3GetUInt16, fmi3UInt16, READABLE)
NO_GET(fmi3GetInt32, fmi3Int32, READABLE)
NO_GET(fmi3GetUInt32, fmi3UInt32, READABLE)
NO_GET(fmi3GetInt64, fmi3Int64, READABLE)
NO_GET(fmi3GetUInt64, fmi3UInt64, READABLE)
NO_GET(fmi3GetBoolean, fmi3Boolean, READABLE)
NO_GET(fmi3GetString, fmi3String, READABLE)
NO_SET(fmi3SetFloat32, fmi3Float32, WRITABLE)
NO_SET(fmi3SetInt8, fmi3Int8, WRITABLE)
NO_SET(fmi3SetUInt8, fmi3UInt8, WRITABLE)
NO_SET(fmi3SetInt16, fmi3Int16, WRITABLE)
NO_SET(fmi3SetUInt16, fmi3UInt16, WRITABLE)
NO_SET(fmi3SetInt32, fmi3Int32, WRITABLE)
NO_SET(fmi3SetUInt32, fmi3UInt32, WRITABLE)
NO_SET(fmi3SetInt64, fmi3Int64, WRITABLE)
NO_SET(fmi3SetUInt64, fmi3UInt64, WRITABLE)
NO_SET(fmi3SetBoolean, fmi3Boolean, WRITABLE)
NO_SET(fmi3SetString, fmi3String, WRITABLE)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueSizes;
    {
        NO_VARIABLES(fmi3GetBinary, READABLE)
    }
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueSizes;
    {
        NO_VARIABLES(fmi3SetBinary, WRITABLE)
    }
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    size_t nValues = nvr;
    NO_VARIABLES(fmi3GetClock, READABLE)
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    size_t nValues = nvr;
    NO_VARIABLES(fmi3SetClock, WRITABLE)
}

/* ---------------------------------------------------------------- variable dependencies */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t* nDependencies) {
    BEGIN(fmi3GetNumberOfVariableDependencies, ALIVE, ANY_TYPE)
    (void)valueReference;
    (void)nDependencies;
    return ERR(S, "fmi3GetNumberOfVariableDependencies: not provided (the dependencies are in "
               "the ModelStructure of modelDescription.xml)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    BEGIN(fmi3GetVariableDependencies, ALIVE, ANY_TYPE)
    (void)dependent, (void)elementIndicesOfDependent, (void)independents;
    (void)elementIndicesOfIndependents, (void)dependencyKinds, (void)nDependencies;
    return ERR(S, "fmi3GetVariableDependencies: not provided (the dependencies are in the "
               "ModelStructure of modelDescription.xml)");
}

/* ---------------------------------------------------------------- FMU state */

#define OWNED_STATE(P, F)                                                                  \
    if (!rt_state_owned(S, (P)))                                                           \
        return ERR(S, "%s: the FMU state %p was not created by this instance (or was freed)", \
                   F, (const void*)(P));

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    void* buf;
    BEGIN(fmi3GetFMUState, ALIVE, ANY_TYPE)
    NOT_NULL(FMUState, "fmi3GetFMUState")
    buf = *FMUState;
    if (buf) {
        OWNED_STATE(buf, "fmi3GetFMUState")
        if (rt_state_check(S, buf, rt_state_size(S)) != RT_OK)
            return ERR(S, "fmi3GetFMUState: *FMUState is not a state of this FMU");
    } else {
        buf = rt_state_alloc(S);
        if (!buf) return ERR(S, "fmi3GetFMUState: out of memory");
    }
    rt_state_write(S, buf);
    *FMUState = buf;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    BEGIN(fmi3SetFMUState, ALIVE, ANY_TYPE)
    NOT_NULL(FMUState, "fmi3SetFMUState")
    OWNED_STATE(FMUState, "fmi3SetFMUState")
    if (rt_state_check(S, FMUState, rt_state_size(S)) != RT_OK) return fail(S);
    rt_state_read(S, FMUState);
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    BEGIN(fmi3FreeFMUState, ALIVE, ANY_TYPE)
    NOT_NULL(FMUState, "fmi3FreeFMUState")
    if (!*FMUState) return fmi3OK; /* the standard: a null pointer is ignored */
    OWNED_STATE(*FMUState, "fmi3FreeFMUState")
    rt_state_free(S, *FMUState);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t* size) {
    BEGIN(fmi3SerializedFMUStateSize, ALIVE, ANY_TYPE)
    NOT_NULL(FMUState, "fmi3SerializedFMUStateSize")
    NOT_NULL(size, "fmi3SerializedFMUStateSize")
    OWNED_STATE(FMUState, "fmi3SerializedFMUStateSize")
    *size = rt_state_size(S);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    BEGIN(fmi3SerializeFMUState, ALIVE, ANY_TYPE)
    NOT_NULL(FMUState, "fmi3SerializeFMUState")
    NOT_NULL(serializedState, "fmi3SerializeFMUState")
    if (size < rt_state_size(S))
        return ERR(S, "fmi3SerializeFMUState: buffer of %lu bytes is too small, need %lu",
                   (unsigned long)size, (unsigned long)rt_state_size(S));
    OWNED_STATE(FMUState, "fmi3SerializeFMUState")
    if (rt_state_check(S, FMUState, rt_state_size(S)) != RT_OK) return fail(S);
    memcpy(serializedState, FMUState, rt_state_size(S));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState* FMUState) {
    void* buf;
    BEGIN(fmi3DeserializeFMUState, ALIVE, ANY_TYPE)
    NOT_NULL(serializedState, "fmi3DeserializeFMUState")
    NOT_NULL(FMUState, "fmi3DeserializeFMUState")
    if (rt_state_check(S, serializedState, size) != RT_OK) return fail(S);
    buf = *FMUState;
    if (buf) {
        OWNED_STATE(buf, "fmi3DeserializeFMUState")
    } else {
        buf = rt_state_alloc(S);
        if (!buf) return ERR(S, "fmi3DeserializeFMUState: out of memory");
    }
    memcpy(buf, serializedState, rt_state_size(S));
    *FMUState = buf;
    return fmi3OK;
}

/* ---------------------------------------------------------------- partial derivatives */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance,
                                        const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    const char* F = "fmi3GetDirectionalDerivative";
    size_t k;
    int i;
    BEGIN(fmi3GetDirectionalDerivative, READABLE, ANY_TYPE)
    if (!S->m->fwd.eval) return ERR(S, "%s: not provided by %s", F, S->m->model_identifier);
    if (nSeed != nKnowns || nSensitivity != nUnknowns)
        return ERR(S, "%s: nSeed = %lu and nSensitivity = %lu must equal nKnowns = %lu and "
                   "nUnknowns = %lu (all variables are scalars)", F, (unsigned long)nSeed,
                   (unsigned long)nSensitivity, (unsigned long)nKnowns,
                   (unsigned long)nUnknowns);
    if (nUnknowns == 0) return fmi3OK;
    NOT_NULL(unknowns, F)
    NOT_NULL(sensitivity, F)
    if (nKnowns > 0) {
        NOT_NULL(knowns, F)
        NOT_NULL(seed, F)
    }
    for (i = 0; i < S->m->nx; i++) S->dx[i] = 0.0;
    for (i = 0; i < S->m->nu; i++) S->du[i] = 0.0;
    for (k = 0; k < nKnowns; k++) {
        rt_var_kind kind = rt_classify(S->m, knowns[k], &i);
        if (!isfinite(seed[k]))
            return ERR(S, "%s: seed %g for %s is not finite", F, seed[k],
                       rt_var_name(S->m, knowns[k]));
        if (kind == V_X) S->dx[i] += seed[k];
        else if (kind == V_U) S->du[i] += seed[k];
        else if (kind == V_UNKNOWN)
            return ERR(S, "%s: unknown value reference %u", F, (unsigned)knowns[k]);
        else
            return ERR(S, "%s: known %s (vr %u) must be a state or an input", F,
                       rt_var_name(S->m, knowns[k]), (unsigned)knowns[k]);
    }
    for (k = 0; k < nUnknowns; k++) {
        rt_var_kind kind = rt_classify(S->m, unknowns[k], &i);
        if (kind == V_UNKNOWN)
            return ERR(S, "%s: unknown value reference %u", F, (unsigned)unknowns[k]);
        if (kind != V_DX && kind != V_Y && kind != V_X)
            return ERR(S, "%s: unknown %s (vr %u) must be a derivative or an output", F,
                       rt_var_name(S->m, unknowns[k]), (unsigned)unknowns[k]);
    }
    if (rt_directional(S, S->dx, S->du, S->ddx, S->ddy) != RT_OK) return fail(S);
    for (k = 0; k < nUnknowns; k++) {
        rt_var_kind kind = rt_classify(S->m, unknowns[k], &i);
        sensitivity[k] = kind == V_DX ? S->ddx[i] : kind == V_Y ? S->ddy[i] : S->dx[i];
        if (!isfinite(sensitivity[k]))
            return ERR(S, "%s: the derivative of %s is not finite (value = %g)", F,
                       rt_var_name(S->m, unknowns[k]), sensitivity[k]);
    }
    return fmi3OK;
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    BEGIN(fmi3GetAdjointDerivative, ALIVE, ANY_TYPE)
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed;
    (void)sensitivity, (void)nSensitivity;
    return ERR(S, "fmi3GetAdjointDerivative: not provided (providesAdjointDerivatives=\"false\")");
}

/* ---------------------------------------------------------------- configuration, clocks */

#define NOT_PROVIDED(F, WHY)                                 \
    BEGIN(F, ALIVE, ANY_TYPE)                                \
    return ERR(S, "%s: not provided (%s)", #F, WHY);

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    NOT_PROVIDED(fmi3EnterConfigurationMode, "the FMU has no structural parameters")
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    NOT_PROVIDED(fmi3ExitConfigurationMode, "the FMU has no structural parameters")
}

#define NO_CLOCKS "the FMU has no clocks"

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)nvr, (void)intervals, (void)qualifiers;
    {
        NOT_PROVIDED(fmi3GetIntervalDecimal, NO_CLOCKS)
    }
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions, (void)qualifiers;
    {
        NOT_PROVIDED(fmi3GetIntervalFraction, NO_CLOCKS)
    }
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    (void)vr, (void)nvr, (void)shifts;
    {
        NOT_PROVIDED(fmi3GetShiftDecimal, NO_CLOCKS)
    }
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    {
        NOT_PROVIDED(fmi3GetShiftFraction, NO_CLOCKS)
    }
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, const fmi3Float64 intervals[]) {
    (void)vr, (void)nvr, (void)intervals;
    {
        NOT_PROVIDED(fmi3SetIntervalDecimal, NO_CLOCKS)
    }
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    {
        NOT_PROVIDED(fmi3SetIntervalFraction, NO_CLOCKS)
    }
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr, (void)nvr, (void)shifts;
    {
        NOT_PROVIDED(fmi3SetShiftDecimal, NO_CLOCKS)
    }
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    {
        NOT_PROVIDED(fmi3SetShiftFraction, NO_CLOCKS)
    }
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    NOT_PROVIDED(fmi3EvaluateDiscreteStates, "providesEvaluateDiscreteStates=\"false\"")
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate,
                                    fmi3Boolean* terminateSimulation,
                                    fmi3Boolean* nominalsOfContinuousStatesChanged,
                                    fmi3Boolean* valuesOfContinuousStatesChanged,
                                    fmi3Boolean* nextEventTimeDefined,
                                    fmi3Float64* nextEventTime) {
    const char* F = "fmi3UpdateDiscreteStates";
    BEGIN(fmi3UpdateDiscreteStates, M_EVENT, ME_ONLY)
    NOT_NULL(discreteStatesNeedUpdate, F)
    NOT_NULL(terminateSimulation, F)
    NOT_NULL(nominalsOfContinuousStatesChanged, F)
    NOT_NULL(valuesOfContinuousStatesChanged, F)
    NOT_NULL(nextEventTimeDefined, F)
    NOT_NULL(nextEventTime, F)
    /* the plants have no events */
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

/* ---------------------------------------------------------------- Model Exchange */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    BEGIN(fmi3EnterContinuousTimeMode, M_EVENT, ME_ONLY)
    return set_mode(S, M_CONT);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean* enterEventMode,
                                       fmi3Boolean* terminateSimulation) {
    BEGIN(fmi3CompletedIntegratorStep, M_CONT, ME_ONLY)
    (void)noSetFMUStatePriorToCurrentPoint;
    NOT_NULL(enterEventMode, "fmi3CompletedIntegratorStep")
    NOT_NULL(terminateSimulation, "fmi3CompletedIntegratorStep")
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    BEGIN(fmi3SetTime, M_EVENT | M_CONT, ME_ONLY)
    if (!isfinite(time)) return ERR(S, "fmi3SetTime: time = %g is not finite", time);
    S->t = time; /* the plants are time-invariant: caches stay valid */
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    size_t k;
    BEGIN(fmi3SetContinuousStates, M_CONT, ME_ONLY)
    if (nx != (size_t)S->m->nx)
        return ERR(S, "fmi3SetContinuousStates: nContinuousStates = %lu, but the model has %d "
                   "states", (unsigned long)nx, S->m->nx);
    if (nx == 0) return fmi3OK;
    NOT_NULL(x, "fmi3SetContinuousStates")
    for (k = 0; k < nx; k++)
        if (!isfinite(x[k]))
            return ERR(S, "fmi3SetContinuousStates: %s = %g is not finite", rt_kind_var_name(S->m, V_X, (int)k),
                       x[k]);
    memcpy(S->x, x, nx * sizeof(double));
    rt_invalidate(S);
    return fmi3OK;
}

static fmi3Status check_n(rt_instance* S, const char* f, const void* p, size_t n, size_t want,
                          const char* what) {
    if (n != want)
        return ERR(S, "%s: %s = %lu, but the model has %lu", f, what, (unsigned long)n,
                   (unsigned long)want);
    if (n > 0 && !p) return ERR(S, "%s: the array argument must not be NULL", f);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nx) {
    int st;
    BEGIN(fmi3GetContinuousStateDerivatives, ME_READABLE, ME_ONLY)
    if (check_n(S, "fmi3GetContinuousStateDerivatives", derivatives, nx, (size_t)S->m->nx,
                "nContinuousStates"))
        return fmi3Error;
    st = rt_derivatives(S);
    if (st != RT_OK) return status_of(S, st);
    if (nx) memcpy(derivatives, S->xdot, nx * sizeof(double));
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t ni) {
    BEGIN(fmi3GetEventIndicators, ME_READABLE, ME_ONLY)
    return check_n(S, "fmi3GetEventIndicators", eventIndicators, ni, 0, "nEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    BEGIN(fmi3GetContinuousStates, ME_READABLE, ME_ONLY)
    if (check_n(S, "fmi3GetContinuousStates", x, nx, (size_t)S->m->nx, "nContinuousStates"))
        return fmi3Error;
    if (rt_ensure_x0(S) != RT_OK) return fail(S);
    if (nx) memcpy(x, S->x, nx * sizeof(double));
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nx) {
    size_t k;
    BEGIN(fmi3GetNominalsOfContinuousStates, ME_READABLE | M_INSTANTIATED, ME_ONLY)
    if (check_n(S, "fmi3GetNominalsOfContinuousStates", nominals, nx, (size_t)S->m->nx,
                "nContinuousStates"))
        return fmi3Error;
    for (k = 0; k < nx; k++) nominals[k] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) {
    BEGIN(fmi3GetNumberOfEventIndicators, ALIVE, ME_ONLY)
    NOT_NULL(nEventIndicators, "fmi3GetNumberOfEventIndicators")
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) {
    BEGIN(fmi3GetNumberOfContinuousStates, ALIVE, ME_ONLY)
    NOT_NULL(nContinuousStates, "fmi3GetNumberOfContinuousStates")
    *nContinuousStates = (size_t)S->m->nx;
    return fmi3OK;
}

/* ---------------------------------------------------------------- Co-Simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    BEGIN(fmi3EnterStepMode, M_EVENT, CS_ONLY) /* unreachable: eventModeUsed is refused */
    return set_mode(S, M_STEP_COMPLETE);
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    BEGIN(fmi3GetOutputDerivatives, ALIVE, CS_ONLY)
    (void)vr, (void)nvr, (void)orders, (void)values, (void)nValues;
    return ERR(S, "fmi3GetOutputDerivatives: not supported (maxOutputDerivativeOrder=0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation,
                      fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime) {
    double t0 = currentCommunicationPoint, H = communicationStepSize;
    fmi3Status st = fmi3OK;
    BEGIN(fmi3DoStep, M_STEP_COMPLETE, CS_ONLY)
    (void)noSetFMUStatePriorToCurrentPoint;
    NOT_NULL(eventHandlingNeeded, "fmi3DoStep")
    NOT_NULL(terminateSimulation, "fmi3DoStep")
    NOT_NULL(earlyReturn, "fmi3DoStep")
    NOT_NULL(lastSuccessfulTime, "fmi3DoStep")
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    if (!(H > 0.0) || !isfinite(H))
        st = ERR(S, "fmi3DoStep: communicationStepSize = %g must be positive and finite", H);
    else if (!isfinite(t0) || fabs(t0 - S->t) > 1e-9 * (1.0 + fabs(S->t)))
        st = ERR(S, "fmi3DoStep: currentCommunicationPoint = %.17g differs from the FMU time "
                 "%.17g", t0, S->t);
    else if (rt_do_step(S, t0, H) != RT_OK) /* the core's caps and checks, as in fmi2DoStep */
        st = fail(S);
    *lastSuccessfulTime = S->t; /* on failure: the time before the call */
    return st;
}

/* ---------------------------------------------------------------- Scheduled Execution */

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference, (void)activationTime;
    {
        NOT_PROVIDED(fmi3ActivateModelPartition, "Scheduled Execution is not supported")
    }
}
