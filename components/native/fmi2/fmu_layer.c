/*
 * The FMI 2.0 co-simulation entry points, written once for every native
 * block (block.h is the contract with a block's facade).
 *
 * The behaviour at the interface is the Python FMUs' (docs/fmi-rules.md), in
 * the same words: a call that breaks an FMI rule is *refused* (fmi2Error, one
 * log line, the instance unchanged and usable); a block that cannot do what a
 * valid call asked *fails* the instance (FMI's error state: fmi2DoStep,
 * fmi2Set* and the mode changes return fmi2Error until fmi2Reset or a rollback
 * with fmi2SetFMUstate, while fmi2Get*, fmi2Terminate, the FMU-state calls and
 * fmi2FreeInstance keep working).  The host's logger never receives a NULL
 * string, and a '%' in a message reaches it doubled (hosts such as fmpy treat
 * the message as a format).
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "block.h"
#include "fmi2Functions.h"
#define VARS_TABLES /* this file reads the variable tables, the facades only VR_* */
#include "vars.h"

#include "repr.h"
#include "state_format.h"

/* FMI 2.0's co-simulation states, as bits so that a call names where it is allowed */
enum { M_INSTANTIATED = 1, M_INIT = 2, M_STEP = 4, M_TERMINATED = 8 };

/* everything an FMU state restores */
typedef struct {
    int failed;     /* FMI's error state: a block failure, until fmi2Reset or a rollback */
    int have_model; /* block_setup succeeded since the last reset */
    int mode;       /* M_* */
    double r[NV];
    int i[NV];
} Vars;

typedef struct {
    char *name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    int me;      /* a Model Exchange instance (BLOCK_ME): modes as co-simulation's, no fmi2DoStep */
    double time; /* Model Exchange: fmi2SetTime's */
    Vars v;
    void *model; /* BLOCK_MODEL_SIZE bytes, zeroed or set up by block_setup */
    double start_time, last_time;
} Instance;

/* an fmi2FMUstate: the variables and a copy of the block's state bytes; tag is
 * &SNAPSHOT_TAG of this library, so that a state of another FMU is refused */
static const char SNAPSHOT_TAG = 0;

typedef struct {
    const void *tag;
    Vars v;
    size_t state_size;
    unsigned char state[];
} Snapshot;

static const char *category(fmi2Status st)
{
    switch (st) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

static void log_message(Instance *in, fmi2Status st, const char *fmt, ...)
{
    char msg[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    const char *name = in && in->name ? in->name : "";
    if (in && in->logger) {
        char esc[2 * sizeof msg + 1], *q = esc;
        for (const char *p = msg; *p; p++) {
            *q++ = *p;
            if (*p == '%') *q++ = '%';
        }
        *q = '\0';
        in->logger(in->env, name, st, category(st), esc);
    } else {
        fprintf(stderr, "%s: %s\n", name, msg);
    }
}

/* "<Model> '<instance>' <where>: <why>", the Python facade's form (base._say) */
static void say(Instance *in, fmi2Status st, const char *where, const char *why)
{
    log_message(in, st, "%s '%s' %s: %s", MODEL_IDENTIFIER, in->name ? in->name : "", where, why);
}

/* The call breaks a rule: fmi2Error for it, nothing changed (base._refuse). */
static fmi2Status refuse(Instance *in, const char *where, const char *why)
{
    say(in, fmi2Error, where, why);
    return fmi2Error;
}

/* The block could not do what a valid call asked: the instance is failed (base._fail). */
static fmi2Status fail(Instance *in, const char *where, const char *why)
{
    in->v.failed = 1;
    say(in, fmi2Error, where, why);
    return fmi2Error;
}

static fmi2Status from_block(Instance *in, BlockStatus bs, const char *where, const char *why)
{
    if (bs == BLOCK_OK) return fmi2OK;
    if (bs == BLOCK_WARNING) {
        say(in, fmi2Warning, where, why[0] ? why : "warning");
        return fmi2Warning;
    }
    return fail(in, where, why[0] ? why : "failed");
}

static BlockValues values(Instance *in) { return (BlockValues){in->v.r, in->v.i}; }

static void drop_model(Instance *in)
{
    block_free(in->model);
    memset(in->model, 0, BLOCK_MODEL_SIZE);
    in->v.have_model = 0;
}

static void defaults(Instance *in)
{
    drop_model(in);
    memset(&in->v, 0, sizeof in->v);
    for (int k = 0; k < NV; k++) {
        if (VAR_TYPE[k] == 'R') in->v.r[k] = VAR_START[k];
        else in->v.i[k] = (int)VAR_START[k];
    }
    in->start_time = in->last_time = 0.0;
    in->v.mode = M_INSTANTIATED;
}

/* the Python base's names of the modes (base.INSTANTIATED ...) */
static const char *mode_name(int mode)
{
    switch (mode) {
    case M_INSTANTIATED: return "instantiated";
    case M_INIT: return "initialization mode";
    case M_STEP: return "step mode";
    default: return "terminated";
    }
}

/* The FMI 2.0 call sequence: a call that comes in a mode not in `modes` is
 * refused, with `allowed` saying where it belongs.  A failed instance refuses
 * these calls without a line (it said why when it failed), as the Python FMUs'
 * loader does. */
static int out_of_sequence(Instance *in, const char *call, int modes, const char *allowed)
{
    if (in->v.failed) return 1;
    if (in->v.mode & modes) return 0;
    char why[200];
    snprintf(why, sizeof why, "not allowed in %s; allowed %s", mode_name(in->v.mode), allowed);
    refuse(in, call, why);
    return 1;
}

#define IN ((Instance *)c)
/* a NULL instance: fmi2Error and a line on stderr (there is no logger to tell) */
#define NEED_INSTANCE(c)                                                                                          \
    do {                                                                                                          \
        if (!(c)) {                                                                                               \
            fprintf(stderr, "%s: %s called with a NULL instance\n", MODEL_IDENTIFIER, __func__);                \
            return fmi2Error;                                                                                     \
        }                                                                                                         \
    } while (0)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance probe = {.name = (char *)(instanceName ? instanceName : ""),
                      .logger = functions ? functions->logger : NULL,
                      .env = functions ? functions->componentEnvironment : NULL};
    /* the loader's checks and words (loader.c, instantiate_refused), but for the
     * resource location: a native block reads no resources */
    if (!functions) {
        log_message(&probe, fmi2Error, "%s '%s' fmi2Instantiate: no callback functions (NULL)", MODEL_IDENTIFIER,
                    probe.name);
        return NULL;
    }
    if (!instanceName || !instanceName[strspn(instanceName, " \t\r\n")]) {
        log_message(&probe, fmi2Error, "%s '%s' fmi2Instantiate: instanceName is %s; FMI 2.0 wants a non-empty name",
                    MODEL_IDENTIFIER, probe.name, instanceName ? "empty" : "NULL");
        return NULL;
    }
#ifdef BLOCK_ME
    int me_ok = fmuType == fmi2ModelExchange;
#else
    int me_ok = 0;
#endif
    if (fmuType != fmi2CoSimulation && !me_ok) {
        log_message(&probe, fmi2Error,
                    "%s '%s' fmi2Instantiate: fmuType %d: this FMU is co-simulation only (fmi2CoSimulation = %d)",
                    MODEL_IDENTIFIER, probe.name, (int)fmuType, (int)fmi2CoSimulation);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_message(&probe, fmi2Error, "%s '%s' fmi2Instantiate: GUID %s is not this FMU's GUID %s",
                    MODEL_IDENTIFIER, probe.name, fmuGUID ? fmuGUID : "(NULL)", MODEL_GUID);
        return NULL;
    }
    Instance *in = calloc(1, sizeof *in);
    void *model = calloc(1, BLOCK_MODEL_SIZE ? BLOCK_MODEL_SIZE : 1);
    char *name = malloc(strlen(probe.name) + 1);
    if (!in || !model || !name) {
        free(in);
        free(model);
        free(name);
        log_message(&probe, fmi2Error, "%s '%s': out of memory", MODEL_IDENTIFIER, probe.name);
        return NULL;
    }
    strcpy(name, probe.name);
    in->name = name;
    in->logger = probe.logger;
    in->env = probe.env;
    in->model = model;
    in->me = me_ok;
    defaults(in);
    return in;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (!c) return;
    block_free(IN->model);
    free(IN->model);
    free(IN->name);
    free(IN);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    NEED_INSTANCE(c);
    return fmi2OK; /* only warnings and errors are ever logged, and always */
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop)
{
    NEED_INSTANCE(c);
    const char *call = "fmi2SetupExperiment";
    if (out_of_sequence(IN, call, M_INSTANTIATED, "only before fmi2EnterInitializationMode")) return fmi2Error;
    char why[200], a[64], b[64];
    repr_double(start, a, sizeof a);
    if (!isfinite(start)) {
        snprintf(why, sizeof why, "startTime = %s is not finite", a);
        return refuse(IN, call, why);
    }
    if (stopDef && !(isfinite(stop) && stop >= start)) {
        repr_double(stop, b, sizeof b);
        snprintf(why, sizeof why, "stopTime = %s is not a finite time at or after startTime = %s", b, a);
        return refuse(IN, call, why);
    }
    if (tolDef && !(isfinite(tol) && tol > 0.0)) {
        repr_double(tol, b, sizeof b);
        snprintf(why, sizeof why, "tolerance = %s is not positive and finite", b);
        return refuse(IN, call, why);
    }
    IN->start_time = IN->last_time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    NEED_INSTANCE(c);
    if (out_of_sequence(IN, "fmi2EnterInitializationMode", M_INSTANTIATED, "once, after fmi2Instantiate"))
        return fmi2Error;
    IN->v.mode = M_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    NEED_INSTANCE(c);
    Instance *in = IN;
    if (out_of_sequence(in, "fmi2ExitInitializationMode", M_INIT, "only in initialization mode")) return fmi2Error;
    char why[512] = "";
    drop_model(in);
    BlockStatus bs = block_setup(in->model, values(in), in->start_time, why, sizeof why);
    if (bs == BLOCK_ERROR) {
        drop_model(in);
        return from_block(in, bs, "at fmi2ExitInitializationMode", why);
    }
    in->v.have_model = 1;
    in->v.mode = M_STEP;
#ifdef BLOCK_ME
    if (in->me && bs == BLOCK_OK) {
        in->time = in->start_time;
        bs = block_me_setup(in->model, values(in), in->time, why, sizeof why);
        if (bs == BLOCK_ERROR) drop_model(in);
    }
#endif
    return from_block(in, bs, "at fmi2ExitInitializationMode", why);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    NEED_INSTANCE(c);
    /* allowed in initialization mode too and, to wind up, after a failure
     * (FMI 2.0 asks for step mode only): a host can always end the same way */
    if (!IN->v.failed &&
        out_of_sequence(IN, "fmi2Terminate", M_INIT | M_STEP, "after fmi2EnterInitializationMode"))
        return fmi2Error;
    IN->v.mode = M_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    NEED_INSTANCE(c);
    defaults(IN);
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    NEED_INSTANCE(c);
    Instance *in = IN;
    if (out_of_sequence(in, "fmi2DoStep", M_STEP, "only after fmi2ExitInitializationMode")) return fmi2Error;
    if (in->me) return refuse(in, "fmi2DoStep", "this instance was instantiated for Model Exchange");
    char where[64], why[512] = "", rep[64];
    if (!(h > 0) || !isfinite(h)) {
        repr_double(h, rep, sizeof rep);
        snprintf(why, sizeof why, "communication step size h = %s: it must be positive and finite", rep);
        return refuse(in, "fmi2DoStep", why);
    }
    if (!isfinite(t)) {
        repr_double(t, rep, sizeof rep);
        snprintf(why, sizeof why, "currentCommunicationPoint = %s is not finite", rep);
        return refuse(in, "fmi2DoStep", why);
    }
    snprintf(where, sizeof where, "at t = %.6g s", t + h);
    for (int k = 0; k < NV; k++)
        if (VAR_CAUS[k] == 'i' && VAR_TYPE[k] == 'R' && !isfinite(in->v.r[k])) {
            repr_double(in->v.r[k], rep, sizeof rep);
            snprintf(why, sizeof why, "input %s = %s is not finite", VAR_NAME[k], rep);
            return fail(in, where, why);
        }
    BlockStatus bs = block_step(in->model, values(in), t, h, why, sizeof why);
    if (bs != BLOCK_ERROR) in->last_time = t + h;
    return from_block(in, bs, where, why);
}

/* fmi2DoStep never returns fmi2Pending: there is no step to cancel */
fmi2Status fmi2CancelStep(fmi2Component c)
{
    NEED_INSTANCE(c);
    return refuse(IN, "fmi2CancelStep", "not supported: this FMU steps synchronously");
}

/* ---- variables by value reference ---- */
static const char *type_name(char type)
{
    return type == 'R' ? "Real" : type == 'I' ? "Integer" : type == 'B' ? "Boolean" : "String";
}

/* "no Integer variable with value reference 8 (y_r is a Real)": base._unknown */
static int bad_vr(Instance *in, fmi2ValueReference vr, char type, const char *call)
{
    if (vr < NV && VAR_TYPE[vr] == type) return 0;
    char why[256];
    int n = snprintf(why, sizeof why, "no %s variable with value reference %u", type_name(type), (unsigned)vr);
    if (vr < NV && n > 0 && (size_t)n < sizeof why)
        snprintf(why + n, sizeof why - (size_t)n, " (%s is %s %s)", VAR_NAME[vr], VAR_TYPE[vr] == 'I' ? "an" : "a",
                 type_name(VAR_TYPE[vr]));
    refuse(in, call, why);
    return 1;
}

/* FMI 2.0's rules on what may be set when (base._refuse_set): never an output,
 * a calculated parameter, a local or a constant; a fixed parameter only before
 * fmi2ExitInitializationMode; in step mode only inputs and tunable parameters;
 * nothing after fmi2Terminate.  A refusal, not a failure. */
static int not_settable(Instance *in, fmi2ValueReference vr, char type, const char *call)
{
    if (bad_vr(in, vr, type, call)) return 1;
    char c = VAR_CAUS[vr], v = VAR_VARI[vr];
    const char *why = NULL;
    if (c == 'o')
        why = "is an output: the FMU computes it, a host cannot set it";
    else if (c == 'c')
        why = "is a calculated parameter: the FMU computes it, a host cannot set it";
    else if (v == 'n')
        why = "is a constant";
    else if (c != 'p' && c != 'i')
        why = "is not an input or a parameter";
    else if (in->v.mode == M_TERMINATED)
        why = "cannot be set after fmi2Terminate";
    else if (in->v.mode == M_STEP && c == 'p' && v != 't')
        why = "is a fixed parameter: settable only before fmi2ExitInitializationMode, not in step mode";
    if (!why) return 0;
    char msg[256];
    snprintf(msg, sizeof msg, "%s (value reference %u) %s", VAR_NAME[vr], (unsigned)vr, why);
    refuse(in, call, msg);
    return 1;
}

/* NULL arrays are allowed only with n == 0 */
#define NEED_ARRAYS(c, vr, v, n, call)                                                                            \
    do {                                                                                                          \
        NEED_INSTANCE(c);                                                                                         \
        if ((n) > 0 && (!(vr) || !(v))) {                                                                         \
            char why_[96];                                                                                        \
            snprintf(why_, sizeof why_, "%lu values but a NULL array", (unsigned long)(n));                      \
            return refuse(IN, call, why_);                                                                        \
        }                                                                                                         \
    } while (0)

/* Model Exchange: the outputs follow the states, time and inputs last set (a no-op otherwise) */
static fmi2Status me_refresh(Instance *in);

/* fmi2Get<Type>/fmi2Set<Type>: one body each, over the store the type lives
 * in (Reals in r, Integers and Booleans in i).  Both are all or nothing: a
 * refused reference and no value is read or written.  A failed instance
 * answers gets but refuses sets, without a line. */
#define GETTER(Name, T, code, store, convert)                                                                     \
    fmi2Status fmi2Get##Name(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[])                     \
    {                                                                                                             \
        NEED_ARRAYS(c, vr, v, n, "fmi2Get" #Name);                                                                \
        if (me_refresh(IN) != fmi2OK) return fmi2Error;                                                           \
        for (size_t k = 0; k < n; k++)                                                                            \
            if (bad_vr(IN, vr[k], code, "fmi2Get" #Name)) return fmi2Error;                                       \
        for (size_t k = 0; k < n; k++) v[k] = convert(IN->v.store[vr[k]]);                                       \
        return fmi2OK;                                                                                            \
    }
#define SETTER(Name, T, code, store, convert)                                                                     \
    fmi2Status fmi2Set##Name(fmi2Component c, const fmi2ValueReference vr[], size_t n, const T v[])               \
    {                                                                                                             \
        NEED_ARRAYS(c, vr, v, n, "fmi2Set" #Name);                                                                \
        if (IN->v.failed) return fmi2Error;                                                                       \
        for (size_t k = 0; k < n; k++)                                                                            \
            if (not_settable(IN, vr[k], code, "fmi2Set" #Name)) return fmi2Error;                                \
        for (size_t k = 0; k < n; k++) IN->v.store[vr[k]] = convert(v[k]);                                       \
        return fmi2OK;                                                                                            \
    }
#define AS_IS(x) (x)
#define AS_BOOL(x) ((x) ? 1 : 0)

GETTER(Real, fmi2Real, 'R', r, AS_IS)
GETTER(Integer, fmi2Integer, 'I', i, AS_IS)
GETTER(Boolean, fmi2Boolean, 'B', i, AS_BOOL)
SETTER(Real, fmi2Real, 'R', r, AS_IS)
SETTER(Integer, fmi2Integer, 'I', i, AS_IS)
SETTER(Boolean, fmi2Boolean, 'B', i, AS_BOOL)

/* no String variables: every value reference is unknown */
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    NEED_ARRAYS(c, vr, v, n, "fmi2GetString");
    for (size_t k = 0; k < n; k++)
        if (bad_vr(IN, vr[k], 'S', "fmi2GetString")) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    NEED_ARRAYS(c, vr, v, n, "fmi2SetString");
    if (IN->v.failed) return fmi2Error;
    for (size_t k = 0; k < n; k++)
        if (bad_vr(IN, vr[k], 'S', "fmi2SetString")) return fmi2Error;
    return fmi2OK;
}

/* ---- FMU state: the variables, the mode, the failed flag and the block's state bytes ---- */
static int foreign(const void *state) { return ((const Snapshot *)state)->tag != &SNAPSHOT_TAG; }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    NEED_INSTANCE(c);
    if (!state) return refuse(IN, "fmi2GetFMUstate", "the FMU state is NULL");
    if (*state && foreign(*state)) return refuse(IN, "fmi2GetFMUstate", "not an FMU state of this FMU");
    size_t size = 0;
    const void *bytes = block_state(IN->model, &size);
    Snapshot *s = realloc(*state, sizeof *s + size); /* FMI: a given state is reused */
    if (!s) return refuse(IN, "fmi2GetFMUstate", "out of memory");
    s->tag = &SNAPSHOT_TAG;
    s->v = IN->v;
    s->state_size = size;
    memcpy(s->state, bytes, size);
    *state = s;
    return fmi2OK;
}

/* A rollback: values, mode and failed flag as they were (a failure after the
 * state was taken is undone).  What block_setup derived from the parameters
 * stays, as in the Python FMUs: a state brings back values and stepping
 * state, not a rebuild; so a state taken before initialisation does not fit
 * an initialised instance, nor the other way round (base._layout_mismatch). */
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    NEED_INSTANCE(c);
    const char *call = "fmi2SetFMUstate";
    if (!state) return refuse(IN, call, "the FMU state is NULL");
    const Snapshot *s = state;
    if (foreign(s)) return refuse(IN, call, "not an FMU state of this FMU");
    size_t size = 0;
    void *bytes = block_state(IN->model, &size);
    if (s->state_size != size) return refuse(IN, call, "state of another model");
    if (s->v.have_model != IN->v.have_model)
        return refuse(IN, call, s->v.have_model ? "a state saved after initialisation, this instance is not initialised"
                                                : "a state saved before initialisation, this instance is initialised");
    IN->v = s->v;
    if (IN->v.have_model) memcpy(bytes, s->state, size);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    NEED_INSTANCE(c);
    if (!state) return refuse(IN, "fmi2FreeFMUstate", "the FMU state is NULL");
    if (*state && foreign(*state)) return refuse(IN, "fmi2FreeFMUstate", "not an FMU state of this FMU");
    free(*state);
    *state = NULL;
    return fmi2OK;
}

/* payload: failed, have_model, NV, state size, mode (u32 each), the Reals
 * (f64), the Integers and Booleans (i32), the block's state bytes */
#define PAYLOAD_HEAD 20u
static size_t payload_size(size_t state_size) { return PAYLOAD_HEAD + 12 * (size_t)NV + state_size; }

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    NEED_INSTANCE(c);
    const char *call = "fmi2SerializedFMUstateSize";
    if (!state || !size) return refuse(IN, call, state ? "the size pointer is NULL" : "the FMU state is NULL");
    if (foreign(state)) return refuse(IN, call, "not an FMU state of this FMU");
    *size = sf_size(payload_size(((const Snapshot *)state)->state_size));
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    NEED_INSTANCE(c);
    const char *call = "fmi2SerializeFMUstate";
    if (!state || !bytes) return refuse(IN, call, state ? "the buffer is NULL" : "the FMU state is NULL");
    const Snapshot *s = state;
    if (foreign(s)) return refuse(IN, call, "not an FMU state of this FMU");
    size_t n = payload_size(s->state_size);
    if (size != sf_size(n)) {
        /* exactly the size, as the Python FMUs' loader wants it: a host that
         * passes another size has not asked fmi2SerializedFMUstateSize */
        char why[160];
        snprintf(why, sizeof why, "a buffer of %lu bytes for a state of %lu (fmi2SerializedFMUstateSize)",
                 (unsigned long)size, (unsigned long)sf_size(n));
        return refuse(IN, call, why);
    }
    unsigned char *p = (unsigned char *)bytes + SF_HEADER;
    sf_put_u32(p, (uint32_t)s->v.failed);
    sf_put_u32(p + 4, (uint32_t)s->v.have_model);
    sf_put_u32(p + 8, (uint32_t)NV);
    sf_put_u32(p + 12, (uint32_t)s->state_size);
    sf_put_u32(p + 16, (uint32_t)s->v.mode);
    p += PAYLOAD_HEAD;
    for (int k = 0; k < NV; k++, p += 8) sf_put_f64(p, s->v.r[k]);
    for (int k = 0; k < NV; k++, p += 4) sf_put_u32(p, (uint32_t)s->v.i[k]);
    memcpy(p, s->state, s->state_size);
    sf_seal((unsigned char *)bytes, MODEL_GUID, n);
    return fmi2OK;
}

/* the payload of a sealed state into s; -1 with why[] if it is not this block's */
static int unpack(const unsigned char *p, size_t n, Snapshot *s, char *why, size_t why_len)
{
    if (n < PAYLOAD_HEAD || sf_get_u32(p + 8) != (uint32_t)NV || sf_get_u32(p + 12) != (uint32_t)s->state_size ||
        n != payload_size(s->state_size)) {
        snprintf(why, why_len, "state payload of %lu bytes does not fit this model (%lu expected)",
                 (unsigned long)n, (unsigned long)payload_size(s->state_size));
        return -1;
    }
    uint32_t failed = sf_get_u32(p), have_model = sf_get_u32(p + 4), mode = sf_get_u32(p + 16);
    if (failed > 1 || have_model > 1) {
        snprintf(why, why_len, "state flags %u, %u are not 0 or 1", (unsigned)failed, (unsigned)have_model);
        return -1;
    }
    if (mode != M_INSTANTIATED && mode != M_INIT && mode != M_STEP && mode != M_TERMINATED) {
        snprintf(why, why_len, "state mode %u is not an FMI 2.0 co-simulation mode", (unsigned)mode);
        return -1;
    }
    s->v.failed = (int)failed;
    s->v.have_model = (int)have_model;
    s->v.mode = (int)mode;
    p += PAYLOAD_HEAD;
    for (int k = 0; k < NV; k++, p += 8) s->v.r[k] = sf_get_f64(p);
    for (int k = 0; k < NV; k++, p += 4) {
        s->v.i[k] = (int)(int32_t)sf_get_u32(p);
        if (VAR_TYPE[k] == 'B' && (uint32_t)s->v.i[k] > 1) {
            snprintf(why, why_len, "variable %s = %d is not a Boolean", VAR_NAME[k], s->v.i[k]);
            return -1;
        }
    }
    memcpy(s->state, p, s->state_size);
    return 0;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state)
{
    NEED_INSTANCE(c);
    const char *call = "fmi2DeSerializeFMUstate";
    if (!state) return refuse(IN, call, "the FMU state is NULL");
    if (!bytes && size > 0) return refuse(IN, call, "the bytes are NULL");
    if (*state && foreign(*state)) return refuse(IN, call, "not an FMU state of this FMU");
    size_t state_size = 0;
    block_state(IN->model, &state_size);
    Snapshot *s = calloc(1, sizeof *s + state_size);
    if (!s) return refuse(IN, call, "out of memory");
    s->tag = &SNAPSHOT_TAG;
    s->state_size = state_size;
    char why[256] = "";
    const unsigned char *payload;
    size_t n;
    if (sf_open(bytes ? (const unsigned char *)bytes : (const unsigned char *)"", size, MODEL_GUID, &payload, &n,
                why, sizeof why) != 0 ||
        unpack(payload, n, s, why, sizeof why) != 0) {
        free(s);
        char msg[320];
        snprintf(msg, sizeof msg, "%lu bytes refused: %s", (unsigned long)size, why);
        return refuse(IN, call, msg);
    }
    free(*state); /* FMI: a given state is replaced */
    *state = s;
    return fmi2OK;
}

/* ---- not provided (the modelDescription does not claim them): refused, as pythonfmu does; the
 * status queries no block answers are in not_provided.c, shared with the container ---- */
static fmi2Status not_supported(fmi2Component c, const char *call)
{
    if (!c) {
        fprintf(stderr, "%s: %s called with a NULL instance\n", MODEL_IDENTIFIER, call);
        return fmi2Error;
    }
    return refuse(IN, call, "not supported by this FMU (its modelDescription does not claim it)");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[])
{
    return not_supported(c, "fmi2GetDirectionalDerivative");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{
    return not_supported(c, "fmi2SetRealInputDerivatives");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{
    return not_supported(c, "fmi2GetRealOutputDerivatives");
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    NEED_INSTANCE(c);
    if (k != fmi2LastSuccessfulTime || !v) return fmi2Discard;
    *v = IN->last_time;
    return fmi2OK;
}

/* ---- Model Exchange (a block that declares it: BLOCK_ME in config.h) ----
 * The instance's modes are co-simulation's: fmi2ExitInitializationMode leads
 * to the step mode, which here stands for event and continuous-time mode
 * alike (the blocks have no discrete states: an event needs no iteration).
 * States and inputs are checked finite before the block sees them. */
#ifdef BLOCK_ME
static fmi2Status me_eval(Instance *in, double dx[], double z[], const char *call)
{
    char where[64], why[512] = "", rep[64];
    snprintf(where, sizeof where, "in %s at t = %.6g s", call, in->time);
    for (int k = 0; k < NV; k++)
        if (VAR_CAUS[k] == 'i' && VAR_TYPE[k] == 'R' && !isfinite(in->v.r[k])) {
            repr_double(in->v.r[k], rep, sizeof rep);
            snprintf(why, sizeof why, "input %s = %s is not finite", VAR_NAME[k], rep);
            return fail(in, where, why);
        }
    BlockStatus bs = block_me_eval(in->model, values(in), in->time, dx, z, why, sizeof why);
    return from_block(in, bs, where, why);
}

static fmi2Status me_refresh(Instance *in)
{
    if (!in->me || !in->v.have_model || in->v.failed || in->v.mode != M_STEP) return fmi2OK;
    return me_eval(in, NULL, NULL, "fmi2GetReal") > fmi2Warning ? fmi2Error : fmi2OK;
}

/* the instance is stepping (event or continuous-time mode) and n is what the FMU declares */
static int me_refused(Instance *in, const char *call, size_t n, size_t want, const void *array)
{
    if (!in->me) {
        char why[128];
        snprintf(why, sizeof why, "%s: this instance was instantiated for co-simulation", call);
        refuse(in, "in the call sequence", why);
        return 1;
    }
    if (out_of_sequence(in, call, M_STEP, "only after fmi2ExitInitializationMode")) return 1;
    if (n != want || (n > 0 && !array)) {
        char why[160];
        snprintf(why, sizeof why, "%lu values given, the FMU has %lu%s", (unsigned long)n, (unsigned long)want,
                 n > 0 && !array ? " (NULL array)" : "");
        refuse(in, call, why);
        return 1;
    }
    return 0;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t)
{
    NEED_INSTANCE(c);
    if (me_refused(IN, "fmi2SetTime", 0, 0, NULL)) return fmi2Error;
    if (!isfinite(t)) return refuse(IN, "fmi2SetTime", "time is not finite");
    IN->time = t;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    NEED_INSTANCE(c);
    if (me_refused(IN, "fmi2SetContinuousStates", nx, BLOCK_NX, x)) return fmi2Error;
    for (size_t k = 0; k < nx; k++)
        if (!isfinite(x[k])) {
            char why[128], rep[64];
            repr_double(x[k], rep, sizeof rep);
            snprintf(why, sizeof why, "state x_%lu = %s is not finite", (unsigned long)(k + 1), rep);
            return refuse(IN, "fmi2SetContinuousStates", why);
        }
    block_me_set_states(IN->model, x);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    NEED_INSTANCE(c);
    if (me_refused(IN, "fmi2GetContinuousStates", nx, BLOCK_NX, x)) return fmi2Error;
    block_me_get_states(IN->model, x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx)
{
    NEED_INSTANCE(c);
    if (me_refused(IN, "fmi2GetDerivatives", nx, BLOCK_NX, dx)) return fmi2Error;
    return me_eval(IN, dx, NULL, "fmi2GetDerivatives");
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz)
{
    NEED_INSTANCE(c);
    if (me_refused(IN, "fmi2GetEventIndicators", nz, BLOCK_NZ, z)) return fmi2Error;
    return me_eval(IN, NULL, z, "fmi2GetEventIndicators");
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    NEED_INSTANCE(c);
    if (me_refused(IN, "fmi2GetNominalsOfContinuousStates", nx, BLOCK_NX, x)) return fmi2Error;
    for (size_t k = 0; k < nx; k++) x[k] = 1.0;
    return fmi2OK;
}

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    NEED_INSTANCE(c);
    return me_refused(IN, "fmi2EnterEventMode", 0, 0, NULL) ? fmi2Error : fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    NEED_INSTANCE(c);
    if (me_refused(IN, "fmi2NewDiscreteStates", 0, 0, NULL)) return fmi2Error;
    if (!info) return refuse(IN, "fmi2NewDiscreteStates", "NULL event info");
    /* no discrete states, no time events: an event changes nothing but the solver's restart */
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    NEED_INSTANCE(c);
    return me_refused(IN, "fmi2EnterContinuousTimeMode", 0, 0, NULL) ? fmi2Error : fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetPrior, fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminate)
{
    NEED_INSTANCE(c);
    if (me_refused(IN, "fmi2CompletedIntegratorStep", 0, 0, NULL)) return fmi2Error;
    if (enterEventMode) *enterEventMode = fmi2False;
    if (terminate) *terminate = fmi2False;
    return fmi2OK;
}
#else
static fmi2Status me_refresh(Instance *in) { return fmi2OK; }
#endif
