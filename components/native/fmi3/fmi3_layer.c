/*
 * The FMI 3.0 entry points of every native block, as an adapter over the
 * FMI 2.0 layer (../fmi2/fmu_layer.c) compiled into the same library.
 *
 * Why an adapter rather than a second layer: the FMI 2.0 layer owns the
 * instance life cycle, the call-sequence rules, the error latch, the checks
 * of every value and the FMU state format.  Written once, they cannot drift
 * apart between the two versions; this file only translates calling
 * conventions (Float64/Int32/Boolean arrays with an element count, the
 * logger's signature, fmi3DoStep's extra results, the independent variable
 * "time") and names FMI 3.0 functions in the messages.
 *
 * The FMI 3.0 modelDescription (components/fmi/md3.py) lists the same
 * variables with the same value references, plus "time" at value reference
 * NV.  Scalars only: every variable has one element.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "config.h" /* BLOCK_ME: the block has Model Exchange */
#include "fmi2Functions.h"
#include "fmi3Functions.h"
#define VARS_TABLES
#include "vars.h"

#define VR_TIME ((fmi3ValueReference)NV)

typedef struct {
    fmi2Component c;
    fmi3LogMessageCallback log;
    fmi3InstanceEnvironment env;
    double time;
} Wrap;

#define W ((Wrap *)instance)
#define NEED(instance)                                                                                            \
    do {                                                                                                          \
        if (!(instance)) return fmi3Error;                                                                        \
    } while (0)

/* FMI 2.0 function names in the layer's messages, as FMI 3.0 calls them */
static const char *const RENAME[][2] = {
    {"fmi2SetReal", "fmi3SetFloat64"},
    {"fmi2GetReal", "fmi3GetFloat64"},
    {"fmi2SetInteger", "fmi3SetInt32"},
    {"fmi2GetInteger", "fmi3GetInt32"},
    {"fmi2SerializedFMUstateSize", "fmi3SerializedFMUStateSize"},
    {"fmi2SerializeFMUstate", "fmi3SerializeFMUState"},
    {"fmi2DeSerializeFMUstate", "fmi3DeserializeFMUState"},
    {"fmi2GetFMUstate", "fmi3GetFMUState"},
    {"fmi2SetFMUstate", "fmi3SetFMUState"},
    {"fmi2SetupExperiment", "fmi3EnterInitializationMode"},
    {"fmi2GetDerivatives", "fmi3GetContinuousStateDerivatives"},
    {"fmi2NewDiscreteStates", "fmi3UpdateDiscreteStates"},
    {"fmi2Instantiate", "fmi3Instantiate"},
    {"GUID", "instantiation token"},
    {"FMI 2.0", "FMI 3.0"},
    {"fmi2", "fmi3"},
};

/* The FMI 2.0 layer doubles '%' for hosts that treat a message as a format;
 * an FMI 3.0 message is plain text, so the doubling is undone here. */
static void bridge(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String category,
                   fmi2String message, ...)
{
    const Wrap *w = env;
    if (!w || !w->log) return;
    char out[2048];
    size_t o = 0;
    const char *p = message ? message : "";
    while (*p && o + 1 < sizeof out) {
        if (p[0] == '%' && p[1] == '%') {
            out[o++] = '%';
            p += 2;
            continue;
        }
        size_t k = 0;
        for (; k < sizeof RENAME / sizeof RENAME[0]; k++) {
            size_t n = strlen(RENAME[k][0]);
            if (strncmp(p, RENAME[k][0], n) == 0) {
                size_t m = strlen(RENAME[k][1]);
                if (o + m + 1 >= sizeof out) break;
                memcpy(out + o, RENAME[k][1], m);
                o += m;
                p += n;
                break;
            }
        }
        if (k == sizeof RENAME / sizeof RENAME[0]) out[o++] = *p++;
    }
    out[o] = '\0';
    w->log(w->env, (fmi3Status)st, category ? category : "logAll", out);
}

static void say(fmi3String name, fmi3LogMessageCallback log, fmi3InstanceEnvironment env, const char *fmt,
                const char *a, const char *b)
{
    char msg[512];
    snprintf(msg, sizeof msg, fmt, MODEL_IDENTIFIER, name ? name : "", a, b);
    if (log) log(env, fmi3Error, "logStatusError", msg);
    else fprintf(stderr, "%s\n", msg);
}

static fmi3Status refuse(Wrap *w, const char *call, const char *why)
{
    if (w && w->log) {
        char msg[512];
        snprintf(msg, sizeof msg, "%s in %s: %s", MODEL_IDENTIFIER, call, why);
        w->log(w->env, fmi3Error, "logStatusError", msg);
    }
    return fmi3Error;
}

static void *alloc_zeroed(size_t n, size_t size) { return calloc(n, size); }

static fmi3Instance instantiate(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                fmi3Boolean logging, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                fmi2Type type)
{
    Wrap *w = calloc(1, sizeof *w);
    if (!w) {
        say(name, log, env, "%s '%s': out of memory%s%s", "", "");
        return NULL;
    }
    w->log = log;
    w->env = env;
    fmi2CallbackFunctions cb = {bridge, alloc_zeroed, free, NULL, w};
    w->c = fmi2Instantiate(name, type, token, resources, &cb, visible, logging);
    if (!w->c) {
        free(w);
        return NULL;
    }
    return w;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n, const fmi3String categories[])
{
    NEED(instance);
    return (fmi3Status)fmi2SetDebugLogging(W->c, on, n, categories);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources,
                                         fmi3Boolean visible, fmi3Boolean logging, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference required[],
                                         size_t nRequired, fmi3InstanceEnvironment env,
                                         fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback update)
{
    if (eventModeUsed) {
        say(name, log, env, "%s '%s': %s%s", "hasEventMode is false: the co-simulation interface has no event mode",
            "");
        return NULL;
    }
    return instantiate(name, token, resources, visible, logging, env, log, fmi2CoSimulation);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resources,
                                          fmi3Boolean visible, fmi3Boolean logging, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback log)
{
    return instantiate(name, token, resources, visible, logging, env, log, fmi2ModelExchange);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String resources,
                                               fmi3Boolean visible, fmi3Boolean logging,
                                               fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                               fmi3ClockUpdateCallback clock, fmi3LockPreemptionCallback lock,
                                               fmi3UnlockPreemptionCallback unlock)
{
    say(name, log, env, "%s '%s': %s%s", "scheduled execution is not supported", "");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    if (!instance) return;
    fmi2FreeInstance(W->c);
    free(W);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean tolDef, fmi3Float64 tol,
                                       fmi3Float64 start, fmi3Boolean stopDef, fmi3Float64 stop)
{
    NEED(instance);
    fmi2Status st = fmi2SetupExperiment(W->c, tolDef, tol, start, stopDef, stop);
    if (st > fmi2Warning) return (fmi3Status)st;
    W->time = start;
    fmi2Status st2 = fmi2EnterInitializationMode(W->c);
    return (fmi3Status)(st2 > st ? st2 : st);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    NEED(instance);
    return (fmi3Status)fmi2ExitInitializationMode(W->c);
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    NEED(instance);
    return (fmi3Status)fmi2Terminate(W->c);
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    NEED(instance);
    W->time = 0.0;
    return (fmi3Status)fmi2Reset(W->c);
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    NEED(instance);
    fmi2Status st = fmi2DoStep(W->c, t, h, noSetPrior);
    if (st <= fmi2Warning) W->time = t + h;
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = W->time;
    return (fmi3Status)st;
}

/* ---- values: FMI 3.0 passes an element count; every variable is a scalar ---- */
static fmi3Status counts(Wrap *w, const char *call, size_t nvr, size_t nv)
{
    if (nvr == nv) return fmi3OK;
    char why[128];
    snprintf(why, sizeof why, "%lu values for %lu value references (every variable is a scalar)", (unsigned long)nv,
             (unsigned long)nvr);
    return refuse(w, call, why);
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 v[],
                          size_t nv)
{
    NEED(instance);
    if (counts(W, "fmi3GetFloat64", nvr, nv) != fmi3OK) return fmi3Error;
    if (nvr == 1 && vr && v && vr[0] == VR_TIME) { /* the independent variable, which FMI 2.0 had not */
        v[0] = W->time;
        return fmi3OK;
    }
    for (size_t k = 0; vr && v && k < nvr; k++)
        if (vr[k] == VR_TIME) { /* time among others: one value at a time */
            for (size_t j = 0; j < nvr; j++) {
                fmi3Status st = fmi3GetFloat64(instance, vr + j, 1, v + j, 1);
                if (st > fmi3Warning) return st;
            }
            return fmi3OK;
        }
    return (fmi3Status)fmi2GetReal(W->c, vr, nvr, v);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 v[],
                          size_t nv)
{
    NEED(instance);
    if (counts(W, "fmi3SetFloat64", nvr, nv) != fmi3OK) return fmi3Error;
    for (size_t k = 0; vr && k < nvr; k++)
        if (vr[k] == VR_TIME) return refuse(W, "fmi3SetFloat64", "time is the independent variable; it cannot be set");
    return (fmi3Status)fmi2SetReal(W->c, vr, nvr, v);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 v[], size_t nv)
{
    NEED(instance);
    if (counts(W, "fmi3GetInt32", nvr, nv) != fmi3OK) return fmi3Error;
    return (fmi3Status)fmi2GetInteger(W->c, vr, nvr, (fmi2Integer *)v);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 v[],
                        size_t nv)
{
    NEED(instance);
    if (counts(W, "fmi3SetInt32", nvr, nv) != fmi3OK) return fmi3Error;
    return (fmi3Status)fmi2SetInteger(W->c, vr, nvr, (const fmi2Integer *)v);
}

/* fmi3Boolean is one byte, fmi2Boolean an int: converted in blocks, before a
   set (from ``set``) or after a get (into ``get``); the other one is NULL */
#define BOOL_BLOCK 64
static fmi3Status booleans(Wrap *w, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean get[],
                           const fmi3Boolean set[])
{
    fmi2Boolean buf[BOOL_BLOCK];
    for (size_t k = 0; k < nvr; k += BOOL_BLOCK) {
        size_t m = nvr - k < BOOL_BLOCK ? nvr - k : BOOL_BLOCK;
        const fmi3ValueReference *at = vr ? vr + k : NULL;
        if (set)
            for (size_t j = 0; j < m; j++) buf[j] = set[k + j] ? fmi2True : fmi2False;
        fmi2Status st = set ? fmi2SetBoolean(w->c, at, m, buf) : fmi2GetBoolean(w->c, at, m, buf);
        if (st > fmi2Warning) return (fmi3Status)st;
        if (get)
            for (size_t j = 0; j < m; j++) get[k + j] = buf[j] ? fmi3True : fmi3False;
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean v[],
                          size_t nv)
{
    NEED(instance);
    if (counts(W, "fmi3GetBoolean", nvr, nv) != fmi3OK) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (!v) return (fmi3Status)fmi2GetBoolean(W->c, vr, nvr, NULL);
    return booleans(W, vr, nvr, v, NULL);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean v[],
                          size_t nv)
{
    NEED(instance);
    if (counts(W, "fmi3SetBoolean", nvr, nv) != fmi3OK) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (!v) return (fmi3Status)fmi2SetBoolean(W->c, vr, nvr, NULL);
    return booleans(W, vr, nvr, NULL, v);
}

/* types no native block has: any value reference is unknown (an empty call is fine) */
#define NO_SUCH_TYPE(Name, T)                                                                                     \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, T v[], size_t nv)  \
    {                                                                                                             \
        NEED(instance);                                                                                           \
        return nvr == 0 ? fmi3OK : refuse(W, "fmi3Get" #Name, "no variable has type " #Name);                     \
    }                                                                                                             \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const T v[],       \
                             size_t nv)                                                                           \
    {                                                                                                             \
        NEED(instance);                                                                                           \
        return nvr == 0 ? fmi3OK : refuse(W, "fmi3Set" #Name, "no variable has type " #Name);                     \
    }
NO_SUCH_TYPE(Float32, fmi3Float32)
NO_SUCH_TYPE(Int8, fmi3Int8)
NO_SUCH_TYPE(UInt8, fmi3UInt8)
NO_SUCH_TYPE(Int16, fmi3Int16)
NO_SUCH_TYPE(UInt16, fmi3UInt16)
NO_SUCH_TYPE(UInt32, fmi3UInt32)
NO_SUCH_TYPE(Int64, fmi3Int64)
NO_SUCH_TYPE(UInt64, fmi3UInt64)
NO_SUCH_TYPE(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t sizes[],
                         fmi3Binary v[], size_t nv)
{
    NEED(instance);
    return nvr == 0 ? fmi3OK : refuse(W, "fmi3GetBinary", "no variable has type Binary");
}
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t sizes[],
                         const fmi3Binary v[], size_t nv)
{
    NEED(instance);
    return nvr == 0 ? fmi3OK : refuse(W, "fmi3SetBinary", "no variable has type Binary");
}
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock v[])
{
    NEED(instance);
    return nvr == 0 ? fmi3OK : refuse(W, "fmi3GetClock", "no variable is a clock");
}
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock v[])
{
    NEED(instance);
    return nvr == 0 ? fmi3OK : refuse(W, "fmi3SetClock", "no variable is a clock");
}

/* ---- FMU state: the FMI 2.0 layer's, format and checks included ---- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    NEED(instance);
    return (fmi3Status)fmi2GetFMUstate(W->c, (fmi2FMUstate *)state);
}
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state)
{
    NEED(instance);
    return (fmi3Status)fmi2SetFMUstate(W->c, (fmi2FMUstate)state);
}
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    NEED(instance);
    return (fmi3Status)fmi2FreeFMUstate(W->c, (fmi2FMUstate *)state);
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state, size_t *size)
{
    NEED(instance);
    return (fmi3Status)fmi2SerializedFMUstateSize(W->c, (fmi2FMUstate)state, size);
}
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state, fmi3Byte bytes[], size_t size)
{
    NEED(instance);
    return (fmi3Status)fmi2SerializeFMUstate(W->c, (fmi2FMUstate)state, (fmi2Byte *)bytes, size);
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte bytes[], size_t size, fmi3FMUState *state)
{
    NEED(instance);
    return (fmi3Status)fmi2DeSerializeFMUstate(W->c, (const fmi2Byte *)bytes, size, (fmi2FMUstate *)state);
}

/* ---- what the modelDescription does not claim ---- */
#define NOT_PROVIDED(call) return instance ? refuse(W, call, "not provided by this FMU") : fmi3Error

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference vr, size_t *n)
{
    NOT_PROVIDED("fmi3GetNumberOfVariableDependencies");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t ed[],
                                       fmi3ValueReference independents[], size_t ei[], fmi3DependencyKind kinds[],
                                       size_t n)
{
    NOT_PROVIDED("fmi3GetVariableDependencies");
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference u[], size_t nu,
                                        const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[],
                                        size_t ns, fmi3Float64 sens[], size_t nsens)
{
    NOT_PROVIDED("fmi3GetDirectionalDerivative");
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference u[], size_t nu,
                                    const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns,
                                    fmi3Float64 sens[], size_t nsens)
{
    NOT_PROVIDED("fmi3GetAdjointDerivative");
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { NOT_PROVIDED("fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { NOT_PROVIDED("fmi3ExitConfigurationMode"); }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Float64 iv[],
                                  fmi3IntervalQualifier q[])
{
    NOT_PROVIDED("fmi3GetIntervalDecimal");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3UInt64 c[],
                                   fmi3UInt64 r[], fmi3IntervalQualifier q[])
{
    NOT_PROVIDED("fmi3GetIntervalFraction");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Float64 s[])
{
    NOT_PROVIDED("fmi3GetShiftDecimal");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3UInt64 c[],
                                fmi3UInt64 r[])
{
    NOT_PROVIDED("fmi3GetShiftFraction");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                  const fmi3Float64 iv[])
{
    NOT_PROVIDED("fmi3SetIntervalDecimal");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                   const fmi3UInt64 c[], const fmi3UInt64 r[])
{
    NOT_PROVIDED("fmi3SetIntervalFraction");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Float64 s[])
{
    NOT_PROVIDED("fmi3SetShiftDecimal");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                const fmi3UInt64 c[], const fmi3UInt64 r[])
{
    NOT_PROVIDED("fmi3SetShiftFraction");
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { NOT_PROVIDED("fmi3EvaluateDiscreteStates"); }
fmi3Status fmi3EnterStepMode(fmi3Instance instance) { NOT_PROVIDED("fmi3EnterStepMode"); }
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 v[], size_t nv)
{
    NOT_PROVIDED("fmi3GetOutputDerivatives");
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clock, fmi3Float64 t)
{
    NOT_PROVIDED("fmi3ActivateModelPartition");
}
/* ---- Model Exchange, for a block that has it (BLOCK_ME): the FMI 2.0 layer's ---- */
#ifdef BLOCK_ME
fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    NEED(instance);
    return (fmi3Status)fmi2EnterEventMode(W->c);
}
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *needUpdate, fmi3Boolean *terminate,
                                    fmi3Boolean *nominalsChanged, fmi3Boolean *valuesChanged,
                                    fmi3Boolean *nextDefined, fmi3Float64 *next)
{
    NEED(instance);
    fmi2EventInfo info;
    fmi2Status st = fmi2NewDiscreteStates(W->c, &info);
    if (st > fmi2Warning) return (fmi3Status)st;
    if (needUpdate) *needUpdate = info.newDiscreteStatesNeeded != 0;
    if (terminate) *terminate = info.terminateSimulation != 0;
    if (nominalsChanged) *nominalsChanged = info.nominalsOfContinuousStatesChanged != 0;
    if (valuesChanged) *valuesChanged = info.valuesOfContinuousStatesChanged != 0;
    if (nextDefined) *nextDefined = info.nextEventTimeDefined != 0;
    if (next) *next = info.nextEventTime;
    return (fmi3Status)st;
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    NEED(instance);
    return (fmi3Status)fmi2EnterContinuousTimeMode(W->c);
}
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetPrior, fmi3Boolean *enterEvent,
                                       fmi3Boolean *terminate)
{
    NEED(instance);
    fmi2Boolean e = fmi2False, t = fmi2False;
    fmi2Status st = fmi2CompletedIntegratorStep(W->c, noSetPrior, &e, &t);
    if (enterEvent) *enterEvent = e != 0;
    if (terminate) *terminate = t != 0;
    return (fmi3Status)st;
}
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    NEED(instance);
    fmi2Status st = fmi2SetTime(W->c, time);
    if (st <= fmi2Warning) W->time = time;
    return (fmi3Status)st;
}
/* the state-vector calls: the same arguments in both versions */
#define FORWARD_VECTOR(name3, name2, T)                                                                           \
    fmi3Status name3(fmi3Instance instance, T x[], size_t n)                                                      \
    {                                                                                                             \
        NEED(instance);                                                                                           \
        return (fmi3Status)name2(W->c, x, n);                                                                     \
    }
FORWARD_VECTOR(fmi3SetContinuousStates, fmi2SetContinuousStates, const fmi3Float64)
FORWARD_VECTOR(fmi3GetContinuousStateDerivatives, fmi2GetDerivatives, fmi3Float64)
FORWARD_VECTOR(fmi3GetEventIndicators, fmi2GetEventIndicators, fmi3Float64)
FORWARD_VECTOR(fmi3GetContinuousStates, fmi2GetContinuousStates, fmi3Float64)
FORWARD_VECTOR(fmi3GetNominalsOfContinuousStates, fmi2GetNominalsOfContinuousStates, fmi3Float64)

static fmi3Status count(fmi3Instance instance, const char *call, size_t *n, size_t value)
{
    NEED(instance);
    if (!n) return refuse(W, call, "NULL argument");
    *n = value;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n)
{
    return count(instance, "fmi3GetNumberOfEventIndicators", n, BLOCK_NZ);
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n)
{
    return count(instance, "fmi3GetNumberOfContinuousStates", n, BLOCK_NX);
}
#else
fmi3Status fmi3EnterEventMode(fmi3Instance instance) { NOT_PROVIDED("fmi3EnterEventMode"); }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *needUpdate, fmi3Boolean *terminate,
                                    fmi3Boolean *nominalsChanged, fmi3Boolean *valuesChanged,
                                    fmi3Boolean *nextDefined, fmi3Float64 *next)
{
    NOT_PROVIDED("fmi3UpdateDiscreteStates");
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { NOT_PROVIDED("fmi3EnterContinuousTimeMode"); }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetPrior, fmi3Boolean *enterEvent,
                                       fmi3Boolean *terminate)
{
    NOT_PROVIDED("fmi3CompletedIntegratorStep");
}
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) { NOT_PROVIDED("fmi3SetTime"); }
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t n)
{
    NOT_PROVIDED("fmi3SetContinuousStates");
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t n)
{
    NOT_PROVIDED("fmi3GetContinuousStateDerivatives");
}
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t n)
{
    NOT_PROVIDED("fmi3GetEventIndicators");
}
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t n)
{
    NOT_PROVIDED("fmi3GetContinuousStates");
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t n)
{
    NOT_PROVIDED("fmi3GetNominalsOfContinuousStates");
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n)
{
    NOT_PROVIDED("fmi3GetNumberOfEventIndicators");
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n)
{
    NOT_PROVIDED("fmi3GetNumberOfContinuousStates");
}
#endif
