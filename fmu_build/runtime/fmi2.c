/* FMI 2.0 API (Model Exchange and Co-Simulation) on top of the generic runtime.
 * State machine and argument checks follow the FMI 2.0.4 standard; every violation returns
 * fmi2Error with a log message and moves the instance to the error state, nothing aborts. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "runtime.h"

typedef struct {
    rt_instance S; /* first, so that rt_instance* and Fmi2Instance* convert */
    fmi2CallbackFunctions cb;
} Fmi2Instance;

#define ALIVE (M_INSTANTIATED | M_INIT | M_EVENT | M_CONT | M_STEP_COMPLETE | M_TERMINATED | M_ERROR)
#define READABLE (M_INIT | M_EVENT | M_CONT | M_STEP_COMPLETE | M_TERMINATED | M_ERROR)
#define WRITABLE (M_INSTANTIATED | M_INIT | M_EVENT | M_CONT | M_STEP_COMPLETE)
#define ME_READABLE (M_INIT | M_EVENT | M_CONT | M_TERMINATED | M_ERROR)

enum { ANY_TYPE = -1, ME_ONLY = 0, CS_ONLY = 1 };

/* ---------------------------------------------------------------- callbacks */

static void* cb_alloc(rt_instance* S, size_t nobj, size_t size) {
    return ((Fmi2Instance*)S)->cb.allocateMemory(nobj, size);
}

static void cb_free(rt_instance* S, void* p) { ((Fmi2Instance*)S)->cb.freeMemory(p); }

/* The logger is printf-like: escape '%' so that the message is printed verbatim. */
static void call_logger(const fmi2CallbackFunctions* cb, const char* name, int status,
                        const char* category, const char* message) {
    char buf[2048];
    size_t k = 0;
    if (!cb || !cb->logger) return;
    for (; *message && k + 2 < sizeof buf; message++) {
        if (*message == '%') buf[k++] = '%';
        buf[k++] = *message;
    }
    buf[k] = 0;
    cb->logger(cb->componentEnvironment, name ? name : "?", (fmi2Status)status, category, buf);
}

static void cb_log(rt_instance* S, int status, const char* category, const char* message) {
    call_logger(&((Fmi2Instance*)S)->cb, S->name, status, category, message);
}

/* ---------------------------------------------------------------- helpers */

static fmi2Status fail(rt_instance* S) {
    if (S->mode != M_FATAL) S->mode = M_ERROR;
    return fmi2Error;
}

#define ERR(S, ...) (rt_log((S), RT_ERROR, LOG_ERROR, __VA_ARGS__), fail(S))

/* Common entry check: non-NULL instance, allowed mode, right interface type. */
static int allowed(rt_instance* S, const char* f, int mask, int type) {
    if (!S) return 0;
    if (type != ANY_TYPE && S->is_cs != type) {
        ERR(S, "%s: this function is only for %s, but the instance is %s", f,
            type == CS_ONLY ? "Co-Simulation" : "Model Exchange",
            S->is_cs ? "Co-Simulation" : "Model Exchange");
        return 0;
    }
    if (!(S->mode & mask)) {
        ERR(S, "%s must not be called in state %s", f, rt_mode_name(S->mode));
        return 0;
    }
    return 1;
}

#define BEGIN(F, MASK, TYPE)                                  \
    rt_instance* S = (rt_instance*)c;                         \
    if (!S) return fmi2Error;                                 \
    if (!allowed(S, #F, (MASK), (TYPE))) return fmi2Error;

#define NOT_NULL(P, F)                                                  \
    if (!(P)) return ERR(S, "%s: argument %s must not be NULL", F, #P);

static fmi2Status set_mode(rt_instance* S, int mode) {
    rt_log(S, RT_OK, LOG_EVENTS, "%s -> %s", rt_mode_name(S->mode), rt_mode_name(mode));
    S->mode = mode;
    return fmi2OK;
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

/* ---------------------------------------------------------------- common functions */

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    size_t i;
    int j;
    unsigned mask = 0;
    BEGIN(fmi2SetDebugLogging, ALIVE, ANY_TYPE)
    if (nCategories == 0) {
        S->log_mask = loggingOn ? ~0u : 0u;
        return fmi2OK;
    }
    NOT_NULL(categories, "fmi2SetDebugLogging")
    for (i = 0; i < nCategories; i++) {
        unsigned bit = 0;
        for (j = 0; j < RT_N_CATEGORIES && categories[i]; j++)
            if (strcmp(categories[i], rt_category_names[j]) == 0) bit = 1u << j;
        if (!bit)
            return ERR(S, "fmi2SetDebugLogging: unknown log category '%s'",
                       categories[i] ? categories[i] : "(null)");
        mask |= bit;
    }
    if (loggingOn) S->log_mask |= mask;
    else S->log_mask &= ~mask;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions* functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    const rt_model* m = &rt_model_info;
    Fmi2Instance* I;
    rt_instance* S;
    char msg[512];
    size_t n;
    (void)visible;
    if (!functions) return NULL;
    if (!functions->allocateMemory || !functions->freeMemory) {
        call_logger(functions, instanceName, fmi2Error, "logStatusError",
                    "fmi2Instantiate: allocateMemory and freeMemory callbacks are required");
        return NULL;
    }
    if (!instanceName || !instanceName[0]) {
        call_logger(functions, instanceName, fmi2Error, "logStatusError",
                    "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, m->guid) != 0) {
        snprintf(msg, sizeof msg, "fmi2Instantiate: GUID %s does not match %s of %s",
                 fmuGUID ? fmuGUID : "(null)", m->guid, m->model_identifier);
        call_logger(functions, instanceName, fmi2Error, "logStatusError", msg);
        return NULL;
    }
    if ((fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) ||
        (fmuType == fmi2ModelExchange && m->kind != RT_CONTINUOUS)) {
        snprintf(msg, sizeof msg, "fmi2Instantiate: %s does not support interface type %d",
                 m->model_identifier, (int)fmuType);
        call_logger(functions, instanceName, fmi2Error, "logStatusError", msg);
        return NULL;
    }
    I = (Fmi2Instance*)functions->allocateMemory(1, sizeof(Fmi2Instance));
    if (!I) {
        call_logger(functions, instanceName, fmi2Error, "logStatusError",
                    "fmi2Instantiate: out of memory");
        return NULL;
    }
    memset(I, 0, sizeof *I);
    I->cb = *functions;
    S = &I->S;
    S->m = m;
    S->alloc = cb_alloc;
    S->dealloc = cb_free;
    S->log = cb_log;
    S->fmi_callbacks = &I->cb;
    S->is_cs = fmuType == fmi2CoSimulation;
    S->mode = M_INSTANTIATED;
    S->log_mask = LOG_WARNING | LOG_DISCARD | LOG_ERROR | LOG_FATAL;
    if (loggingOn) S->log_mask = ~0u;
    n = strlen(instanceName) + 1;
    S->name = (char*)functions->allocateMemory(n, 1);
    if (!S->name) {
        functions->freeMemory(I);
        call_logger(functions, instanceName, fmi2Error, "logStatusError",
                    "fmi2Instantiate: out of memory");
        return NULL;
    }
    memcpy(S->name, instanceName, n);
    if (rt_alloc_arrays(S, fmuResourceLocation) != RT_OK) {
        rt_free_arrays(S);
        functions->freeMemory(S->name);
        functions->freeMemory(I);
        return NULL;
    }
    rt_set_defaults(S);
    rt_log(S, RT_OK, LOG_EVENTS, "instantiated %s (%s)", m->model_identifier,
           S->is_cs ? "Co-Simulation" : "Model Exchange");
    return (fmi2Component)I;
}

void fmi2FreeInstance(fmi2Component c) {
    Fmi2Instance* I = (Fmi2Instance*)c;
    fmi2CallbackFreeMemory freeMemory;
    if (!I) return;
    freeMemory = I->cb.freeMemory;
    rt_free_arrays(&I->S);
    freeMemory(I->S.name);
    freeMemory(I);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN(fmi2SetupExperiment, M_INSTANTIATED, ANY_TYPE)
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime))
        return ERR(S, "fmi2SetupExperiment: startTime = %g is not finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return ERR(S, "fmi2SetupExperiment: stopTime = %g is before startTime = %g", stopTime,
                   startTime);
    S->t = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN(fmi2EnterInitializationMode, M_INSTANTIATED, ANY_TYPE)
    S->x0_pending = 1;
    rt_invalidate(S);
    return set_mode(S, M_INIT);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BEGIN(fmi2ExitInitializationMode, M_INIT, ANY_TYPE)
    if (rt_check_parameters(S) != RT_OK) return fail(S);
    S->x0_pending = 1;
    if (rt_ensure_x0(S) != RT_OK) return fail(S); /* also checks that x0 is finite */
    return set_mode(S, S->is_cs ? M_STEP_COMPLETE : M_EVENT);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN(fmi2Terminate, M_EVENT | M_CONT | M_STEP_COMPLETE, ANY_TYPE)
    return set_mode(S, M_TERMINATED);
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN(fmi2Reset, ALIVE, ANY_TYPE)
    rt_set_defaults(S);
    return set_mode(S, M_INSTANTIATED);
}

/* ---------------------------------------------------------------- get / set */

/* A runtime status as the FMI 2.0 status: RT_DISCARD (a non-finite result in Model Exchange)
 * leaves the instance usable, anything else but RT_OK moves it to the error state. */
static fmi2Status status_of(rt_instance* S, int status) {
    if (status == RT_OK) return fmi2OK;
    if (status == RT_DISCARD) return fmi2Discard;
    return fail(S);
}

/* The value of element k of a typed value array as the double the instance stores (Booleans
 * 0.0 / 1.0, Integers whole numbers). */
static double value_at(const void* values, int type, size_t k) {
    if (type == RT_BOOLEAN) return ((const fmi2Boolean*)values)[k] ? 1.0 : 0.0;
    if (type == RT_INTEGER) return (double)((const fmi2Integer*)values)[k];
    return ((const fmi2Real*)values)[k];
}

/* Every value reference of a get/set call must be a variable of the function's type (the
 * type column of the model's variable table). */
static int check_type(rt_instance* S, const char* fname, fmi2ValueReference vr, int type) {
    int i, have = rt_var_type(S->m, vr);
    if (rt_classify(S->m, vr, &i) == V_UNKNOWN) {
        rt_log(S, RT_ERROR, LOG_ERROR, "%s: unknown value reference %u", fname, (unsigned)vr);
        return RT_ERROR;
    }
    if (have != type) {
        rt_log(S, RT_ERROR, LOG_ERROR, "%s: %s (vr %u) is a%s %s variable, not %s", fname,
               rt_var_name(S->m, vr), (unsigned)vr, have == RT_INTEGER ? "n" : "",
               rt_type_name(have), rt_type_name(type));
        return RT_ERROR;
    }
    return RT_OK;
}

/* fmi2GetReal/Integer/Boolean: the stored double of each variable, converted to the type. */
static fmi2Status get_values(rt_instance* S, const char* fname, const fmi2ValueReference vr[],
                             size_t nvr, void* value, int type) {
    size_t k;
    int st;
    double d;
    for (k = 0; k < nvr; k++) {
        if (check_type(S, fname, vr[k], type) != RT_OK) return fail(S);
        st = rt_get_real(S, vr[k], &d);
        if (st != RT_OK) return status_of(S, st);
        if (type == RT_REAL) {
            ((fmi2Real*)value)[k] = d;
        } else if (type == RT_BOOLEAN) {
            ((fmi2Boolean*)value)[k] = d != 0.0 ? fmi2True : fmi2False;
        } else {
            if (!(d >= -2147483648.0 && d <= 2147483647.0) || d != floor(d))
                return ERR(S, "%s: %s (vr %u) = %g is not a 32-bit integer", fname,
                           rt_var_name(S->m, vr[k]), (unsigned)vr[k], d);
            ((fmi2Integer*)value)[k] = (fmi2Integer)d;
        }
    }
    return fmi2OK;
}

/* fmi2SetReal/Integer/Boolean: everything is checked first so that a rejected call changes
 * nothing; then the values are stored as doubles. */
static fmi2Status set_values(rt_instance* S, const char* fname, const fmi2ValueReference vr[],
                             size_t nvr, const void* value, int type) {
    size_t k;
    int i;
    for (k = 0; k < nvr; k++) {
        rt_var_kind kind = rt_classify(S->m, vr[k], &i);
        const char* name = rt_var_name(S->m, vr[k]);
        double v;
        if (check_type(S, fname, vr[k], type) != RT_OK) return fail(S);
        if (kind != V_U && kind != V_P && kind != V_STEP)
            return ERR(S, "%s: %s (vr %u) is %s and cannot be set", fname, name,
                       (unsigned)vr[k], kind_name(kind));
        if (type == RT_BOOLEAN) {
            fmi2Boolean b = ((const fmi2Boolean*)value)[k];
            if (b != fmi2True && b != fmi2False)
                return ERR(S, "%s: %s = %d (vr %u) is neither fmi2True (1) nor fmi2False (0)",
                           fname, name, (int)b, (unsigned)vr[k]);
        }
        v = value_at(value, type, k);
        if (!isfinite(v))
            return ERR(S, "%s: %s = %g (vr %u) is not finite", fname, name, v, (unsigned)vr[k]);
        if (kind != V_U && !(S->mode & (M_INSTANTIATED | M_INIT)))
            return ERR(S, "%s: parameter %s (vr %u) is fixed and cannot be set in %s", fname,
                       name, (unsigned)vr[k], rt_mode_name(S->mode));
        if (kind == V_STEP && rt_check_step(S, v) != RT_OK) return fail(S);
    }
    for (k = 0; k < nvr; k++) {
        double v = value_at(value, type, k);
        switch (rt_classify(S->m, vr[k], &i)) {
        case V_U: S->u[i] = v; break;
        case V_P:
            S->p[i] = v;
            S->x0_pending = 1;
            break;
        case V_STEP: S->h = v; break;
        default: break;
        }
    }
    rt_invalidate(S);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    BEGIN(fmi2GetReal, READABLE, ANY_TYPE)
    if (nvr == 0) return fmi2OK;
    NOT_NULL(vr, "fmi2GetReal")
    NOT_NULL(value, "fmi2GetReal")
    return get_values(S, "fmi2GetReal", vr, nvr, value, RT_REAL);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    BEGIN(fmi2SetReal, WRITABLE, ANY_TYPE)
    if (nvr == 0) return fmi2OK;
    NOT_NULL(vr, "fmi2SetReal")
    NOT_NULL(value, "fmi2SetReal")
    return set_values(S, "fmi2SetReal", vr, nvr, value, RT_REAL);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    BEGIN(fmi2GetInteger, READABLE, ANY_TYPE)
    if (nvr == 0) return fmi2OK;
    NOT_NULL(vr, "fmi2GetInteger")
    NOT_NULL(value, "fmi2GetInteger")
    return get_values(S, "fmi2GetInteger", vr, nvr, value, RT_INTEGER);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    BEGIN(fmi2GetBoolean, READABLE, ANY_TYPE)
    if (nvr == 0) return fmi2OK;
    NOT_NULL(vr, "fmi2GetBoolean")
    NOT_NULL(value, "fmi2GetBoolean")
    return get_values(S, "fmi2GetBoolean", vr, nvr, value, RT_BOOLEAN);
}

/* No String variables: any value reference is unknown. */
#define NO_VARIABLES(F, MASK)                                                            \
    BEGIN(F, MASK, ANY_TYPE)                                                             \
    if (nvr == 0) return fmi2OK;                                                         \
    NOT_NULL(vr, #F)                                                                     \
    NOT_NULL(value, #F)                                                                  \
    return ERR(S, "%s: unknown value reference %u (the model has no variables of this type)", \
               #F, (unsigned)vr[0]);

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    NO_VARIABLES(fmi2GetString, READABLE)
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    BEGIN(fmi2SetInteger, WRITABLE, ANY_TYPE)
    if (nvr == 0) return fmi2OK;
    NOT_NULL(vr, "fmi2SetInteger")
    NOT_NULL(value, "fmi2SetInteger")
    return set_values(S, "fmi2SetInteger", vr, nvr, value, RT_INTEGER);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    BEGIN(fmi2SetBoolean, WRITABLE, ANY_TYPE)
    if (nvr == 0) return fmi2OK;
    NOT_NULL(vr, "fmi2SetBoolean")
    NOT_NULL(value, "fmi2SetBoolean")
    return set_values(S, "fmi2SetBoolean", vr, nvr, value, RT_BOOLEAN);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    NO_VARIABLES(fmi2SetString, WRITABLE)
}

/* ---------------------------------------------------------------- FMU state */

/* FMU states are the instance's own allocations (freed with it); any other pointer is refused
 * without being read. */
#define OWNED_STATE(P, F)                                                                  \
    if (!rt_state_owned(S, (P)))                                                           \
        return ERR(S, "%s: the FMU state %p was not created by this instance (or was freed)", \
                   F, (const void*)(P));

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
    void* buf;
    BEGIN(fmi2GetFMUstate, ALIVE, ANY_TYPE)
    NOT_NULL(FMUstate, "fmi2GetFMUstate")
    buf = *FMUstate;
    if (buf) {
        OWNED_STATE(buf, "fmi2GetFMUstate")
        if (rt_state_check(S, buf, rt_state_size(S)) != RT_OK)
            return ERR(S, "fmi2GetFMUstate: *FMUstate is not a state of this FMU");
    } else {
        buf = rt_state_alloc(S);
        if (!buf) return ERR(S, "fmi2GetFMUstate: out of memory");
    }
    rt_state_write(S, buf);
    *FMUstate = buf;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    BEGIN(fmi2SetFMUstate, ALIVE, ANY_TYPE)
    NOT_NULL(FMUstate, "fmi2SetFMUstate")
    OWNED_STATE(FMUstate, "fmi2SetFMUstate")
    if (rt_state_check(S, FMUstate, rt_state_size(S)) != RT_OK) return fail(S);
    rt_state_read(S, FMUstate);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
    BEGIN(fmi2FreeFMUstate, ALIVE, ANY_TYPE)
    NOT_NULL(FMUstate, "fmi2FreeFMUstate")
    if (!*FMUstate) return fmi2OK; /* the standard: a null pointer is ignored */
    OWNED_STATE(*FMUstate, "fmi2FreeFMUstate")
    rt_state_free(S, *FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t* size) {
    BEGIN(fmi2SerializedFMUstateSize, ALIVE, ANY_TYPE)
    NOT_NULL(FMUstate, "fmi2SerializedFMUstateSize")
    NOT_NULL(size, "fmi2SerializedFMUstateSize")
    OWNED_STATE(FMUstate, "fmi2SerializedFMUstateSize")
    *size = rt_state_size(S);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    BEGIN(fmi2SerializeFMUstate, ALIVE, ANY_TYPE)
    NOT_NULL(FMUstate, "fmi2SerializeFMUstate")
    NOT_NULL(serializedState, "fmi2SerializeFMUstate")
    if (size < rt_state_size(S))
        return ERR(S, "fmi2SerializeFMUstate: buffer of %lu bytes is too small, need %lu",
                   (unsigned long)size, (unsigned long)rt_state_size(S));
    OWNED_STATE(FMUstate, "fmi2SerializeFMUstate")
    if (rt_state_check(S, FMUstate, rt_state_size(S)) != RT_OK) return fail(S);
    memcpy(serializedState, FMUstate, rt_state_size(S));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate* FMUstate) {
    void* buf;
    BEGIN(fmi2DeSerializeFMUstate, ALIVE, ANY_TYPE)
    NOT_NULL(serializedState, "fmi2DeSerializeFMUstate")
    NOT_NULL(FMUstate, "fmi2DeSerializeFMUstate")
    if (rt_state_check(S, serializedState, size) != RT_OK) return fail(S);
    buf = *FMUstate;
    if (buf) {
        OWNED_STATE(buf, "fmi2DeSerializeFMUstate")
    } else {
        buf = rt_state_alloc(S);
        if (!buf) return ERR(S, "fmi2DeSerializeFMUstate: out of memory");
    }
    memcpy(buf, serializedState, rt_state_size(S));
    *FMUstate = buf;
    return fmi2OK;
}

/* ---------------------------------------------------------------- directional derivatives */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    const char* F = "fmi2GetDirectionalDerivative";
    size_t k;
    int i;
    BEGIN(fmi2GetDirectionalDerivative, READABLE, ANY_TYPE)
    if (!S->m->fwd.eval) return ERR(S, "%s: not provided by %s", F, S->m->model_identifier);
    if (nUnknown == 0) return fmi2OK;
    NOT_NULL(vUnknown_ref, F)
    NOT_NULL(dvUnknown, F)
    if (nKnown > 0) {
        NOT_NULL(vKnown_ref, F)
        NOT_NULL(dvKnown, F)
    }
    for (i = 0; i < S->m->nx; i++) S->dx[i] = 0.0;
    for (i = 0; i < S->m->nu; i++) S->du[i] = 0.0;
    for (k = 0; k < nKnown; k++) {
        rt_var_kind kind = rt_classify(S->m, vKnown_ref[k], &i);
        if (!isfinite(dvKnown[k]))
            return ERR(S, "%s: seed %g for %s is not finite", F, dvKnown[k],
                       rt_var_name(S->m, vKnown_ref[k]));
        if (kind == V_X) S->dx[i] += dvKnown[k];
        else if (kind == V_U) S->du[i] += dvKnown[k];
        else if (kind == V_UNKNOWN)
            return ERR(S, "%s: unknown value reference %u", F, (unsigned)vKnown_ref[k]);
        else
            return ERR(S, "%s: known %s (vr %u) must be a state or an input", F,
                       rt_var_name(S->m, vKnown_ref[k]), (unsigned)vKnown_ref[k]);
    }
    for (k = 0; k < nUnknown; k++) {
        rt_var_kind kind = rt_classify(S->m, vUnknown_ref[k], &i);
        if (kind == V_UNKNOWN)
            return ERR(S, "%s: unknown value reference %u", F, (unsigned)vUnknown_ref[k]);
        if (kind != V_DX && kind != V_Y && kind != V_X)
            return ERR(S, "%s: unknown %s (vr %u) must be a derivative or an output", F,
                       rt_var_name(S->m, vUnknown_ref[k]), (unsigned)vUnknown_ref[k]);
    }
    if (rt_directional(S, S->dx, S->du, S->ddx, S->ddy) != RT_OK) return fail(S);
    for (k = 0; k < nUnknown; k++) {
        rt_var_kind kind = rt_classify(S->m, vUnknown_ref[k], &i);
        dvUnknown[k] = kind == V_DX ? S->ddx[i] : kind == V_Y ? S->ddy[i] : S->dx[i];
        if (!isfinite(dvUnknown[k])) /* FMI 2.0 allows no fmi2Discard here */
            return ERR(S, "%s: the derivative of %s is not finite (value = %g)", F,
                       rt_var_name(S->m, vUnknown_ref[k]), dvUnknown[k]);
    }
    return fmi2OK;
}

/* ---------------------------------------------------------------- Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    BEGIN(fmi2EnterEventMode, M_EVENT | M_CONT, ME_ONLY)
    return set_mode(S, M_EVENT);
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* eventInfo) {
    BEGIN(fmi2NewDiscreteStates, M_EVENT, ME_ONLY)
    NOT_NULL(eventInfo, "fmi2NewDiscreteStates")
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    BEGIN(fmi2EnterContinuousTimeMode, M_EVENT, ME_ONLY)
    return set_mode(S, M_CONT);
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean* enterEventMode,
                                       fmi2Boolean* terminateSimulation) {
    BEGIN(fmi2CompletedIntegratorStep, M_CONT, ME_ONLY)
    (void)noSetFMUStatePriorToCurrentPoint;
    NOT_NULL(enterEventMode, "fmi2CompletedIntegratorStep")
    NOT_NULL(terminateSimulation, "fmi2CompletedIntegratorStep")
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    BEGIN(fmi2SetTime, M_EVENT | M_CONT, ME_ONLY)
    if (!isfinite(time)) return ERR(S, "fmi2SetTime: time = %g is not finite", time);
    S->t = time; /* the plants are time-invariant: caches stay valid */
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    size_t k;
    BEGIN(fmi2SetContinuousStates, M_CONT, ME_ONLY)
    if (nx != (size_t)S->m->nx)
        return ERR(S, "fmi2SetContinuousStates: nx = %lu, but the model has %d states",
                   (unsigned long)nx, S->m->nx);
    if (nx == 0) return fmi2OK;
    NOT_NULL(x, "fmi2SetContinuousStates")
    for (k = 0; k < nx; k++)
        if (!isfinite(x[k]))
            return ERR(S, "fmi2SetContinuousStates: %s = %g is not finite", rt_kind_var_name(S->m, V_X, (int)k),
                       x[k]);
    memcpy(S->x, x, nx * sizeof(double));
    rt_invalidate(S);
    return fmi2OK;
}

static fmi2Status check_n(rt_instance* S, const char* f, const void* p, size_t n, size_t want,
                          const char* what) {
    if (n != want)
        return ERR(S, "%s: %s = %lu, but the model has %lu", f, what, (unsigned long)n,
                   (unsigned long)want);
    if (n > 0 && !p) return ERR(S, "%s: the array argument must not be NULL", f);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    int st;
    BEGIN(fmi2GetDerivatives, ME_READABLE, ME_ONLY)
    if (check_n(S, "fmi2GetDerivatives", derivatives, nx, (size_t)S->m->nx, "nx")) return fmi2Error;
    st = rt_derivatives(S);
    if (st != RT_OK) return status_of(S, st);
    if (nx) memcpy(derivatives, S->xdot, nx * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    BEGIN(fmi2GetEventIndicators, ME_READABLE, ME_ONLY)
    return check_n(S, "fmi2GetEventIndicators", eventIndicators, ni, 0, "ni");
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    BEGIN(fmi2GetContinuousStates, ME_READABLE, ME_ONLY)
    if (check_n(S, "fmi2GetContinuousStates", x, nx, (size_t)S->m->nx, "nx")) return fmi2Error;
    if (rt_ensure_x0(S) != RT_OK) return fail(S);
    if (nx) memcpy(x, S->x, nx * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    size_t k;
    BEGIN(fmi2GetNominalsOfContinuousStates, ME_READABLE | M_INSTANTIATED, ME_ONLY)
    if (check_n(S, "fmi2GetNominalsOfContinuousStates", x_nominal, nx, (size_t)S->m->nx, "nx"))
        return fmi2Error;
    for (k = 0; k < nx; k++) x_nominal[k] = 1.0;
    return fmi2OK;
}

/* ---------------------------------------------------------------- Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    BEGIN(fmi2SetRealInputDerivatives, ALIVE, CS_ONLY)
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return ERR(S, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs=false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    BEGIN(fmi2GetRealOutputDerivatives, ALIVE, CS_ONLY)
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return ERR(S, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder=0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    double t0 = currentCommunicationPoint, H = communicationStepSize;
    BEGIN(fmi2DoStep, M_STEP_COMPLETE, CS_ONLY)
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!(H > 0.0) || !isfinite(H))
        return ERR(S, "fmi2DoStep: communicationStepSize = %g must be positive and finite", H);
    if (!isfinite(t0) || fabs(t0 - S->t) > 1e-9 * (1.0 + fabs(S->t)))
        return ERR(S, "fmi2DoStep: currentCommunicationPoint = %.17g differs from the FMU time %.17g",
                   t0, S->t);
    if (rt_do_step(S, t0, H) != RT_OK) return fail(S);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    BEGIN(fmi2CancelStep, ALIVE, CS_ONLY)
    return ERR(S, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending, nothing to cancel");
}

#define STATUS_MASK (M_STEP_COMPLETE | M_TERMINATED | M_ERROR)

/* The standard's answer for status information the FMU cannot give, with the reason logged. */
static fmi2Status no_status(rt_instance* S, const char* f, int kind) {
    rt_log(S, RT_DISCARD, LOG_DISCARD,
           "%s: status kind %d is not available (fmi2DoStep is synchronous: only "
           "fmi2DoStepStatus, fmi2LastSuccessfulTime and fmi2Terminated are answered)", f, kind);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value) {
    BEGIN(fmi2GetStatus, STATUS_MASK, CS_ONLY)
    NOT_NULL(value, "fmi2GetStatus")
    if (s != fmi2DoStepStatus) return no_status(S, "fmi2GetStatus", (int)s);
    *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value) {
    BEGIN(fmi2GetRealStatus, STATUS_MASK, CS_ONLY)
    NOT_NULL(value, "fmi2GetRealStatus")
    if (s != fmi2LastSuccessfulTime) return no_status(S, "fmi2GetRealStatus", (int)s);
    *value = S->t;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* value) {
    BEGIN(fmi2GetIntegerStatus, STATUS_MASK, CS_ONLY)
    (void)value;
    return no_status(S, "fmi2GetIntegerStatus", (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value) {
    BEGIN(fmi2GetBooleanStatus, STATUS_MASK, CS_ONLY)
    NOT_NULL(value, "fmi2GetBooleanStatus")
    if (s != fmi2Terminated) return no_status(S, "fmi2GetBooleanStatus", (int)s);
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* value) {
    BEGIN(fmi2GetStringStatus, STATUS_MASK, CS_ONLY)
    (void)value;
    return no_status(S, "fmi2GetStringStatus", (int)s);
}
