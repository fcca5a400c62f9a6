/*
 * The FMI 2.0 co-simulation entry points, written once for every native
 * block (block.h is the contract with a block's facade).
 *
 * The behaviour at the interface is the Python FMUs' as seen through our
 * loader: an error is logged and returned as fmi2Error, and the instance then
 * refuses to step (fmi2Error) until fmi2Reset, while fmi2Get*, fmi2Terminate
 * and fmi2FreeInstance keep working.  The host's logger never receives a NULL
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

typedef struct {
    int failed;     /* the error latch */
    int have_model; /* block_setup succeeded since the last reset */
    double r[NV];
    int i[NV];
} Vars;

/* FMI 2.0's co-simulation states, as bits so that a call names where it is allowed */
enum { M_INSTANTIATED = 1, M_INIT = 2, M_STEP = 4, M_TERMINATED = 8 };

typedef struct {
    char *name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    int mode;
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

/* "<Model> '<instance>' <where>: <why>", the Python facade's form */
static fmi2Status report(Instance *in, fmi2Status st, const char *where, const char *why)
{
    if (st >= fmi2Error) in->v.failed = 1;
    log_message(in, st, "%s '%s' %s: %s", MODEL_IDENTIFIER, in->name ? in->name : "", where, why);
    return st;
}

/* a refused FMU state or its bytes: logged, fmi2Error, the instance as it was (not latched) */
static fmi2Status refuse_state(Instance *in, const char *call, const char *why)
{
    log_message(in, fmi2Error, "%s '%s' in %s: %s", MODEL_IDENTIFIER, in->name ? in->name : "", call, why);
    return fmi2Error;
}

static fmi2Status from_block(Instance *in, BlockStatus bs, const char *where, const char *why)
{
    if (bs == BLOCK_OK) return fmi2OK;
    return report(in, bs == BLOCK_WARNING ? fmi2Warning : fmi2Error, where, why[0] ? why : "failed");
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
    in->mode = M_INSTANTIATED;
}

static const char *mode_name(int mode)
{
    switch (mode) {
    case M_INSTANTIATED: return "instantiated";
    case M_INIT: return "initialisation";
    case M_STEP: return "step";
    default: return "terminated";
    }
}

/* The FMI 2.0 call sequence: fmi2Error and a log line (latching the error)
 * when `call` comes in a state not in `modes`.  A latched instance refuses
 * everything but fmi2Get*, the FMU state, fmi2Terminate, fmi2Reset and fmi2FreeInstance. */
static int refused(Instance *in, const char *call, int modes)
{
    if (in->v.failed) return 1;
    if (in->mode & modes) return 0;
    char why[160];
    snprintf(why, sizeof why, "%s is not allowed in %s mode (FMI 2.0 co-simulation call sequence)", call,
             mode_name(in->mode));
    report(in, fmi2Error, "in the call sequence", why);
    return 1;
}

#define IN ((Instance *)c)
#define NEED_INSTANCE(c)                                                                                          \
    do {                                                                                                          \
        if (!(c)) return fmi2Error;                                                                               \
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
#ifdef BLOCK_ME
    int me_ok = fmuType == fmi2ModelExchange;
#else
    int me_ok = 0;
#endif
    if (fmuType != fmi2CoSimulation && !me_ok) {
        log_message(&probe, fmi2Error, "%s '%s': only co-simulation is supported", MODEL_IDENTIFIER, probe.name);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_message(&probe, fmi2Error, "%s '%s': GUID %s does not match this binary's %s", MODEL_IDENTIFIER,
                    probe.name, fmuGUID ? fmuGUID : "(none)", MODEL_GUID);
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
    if (refused(IN, "fmi2SetupExperiment", M_INSTANTIATED)) return fmi2Error;
    if (!isfinite(start)) {
        char why[96], rep[64];
        repr_double(start, rep, sizeof rep);
        snprintf(why, sizeof why, "start time %s is not finite", rep);
        return report(IN, fmi2Error, "in fmi2SetupExperiment", why);
    }
    IN->start_time = IN->last_time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    NEED_INSTANCE(c);
    if (refused(IN, "fmi2EnterInitializationMode", M_INSTANTIATED)) return fmi2Error;
    IN->mode = M_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    NEED_INSTANCE(c);
    Instance *in = IN;
    if (refused(in, "fmi2ExitInitializationMode", M_INIT)) return fmi2Error;
    char why[512] = "";
    drop_model(in);
    BlockStatus bs = block_setup(in->model, values(in), in->start_time, why, sizeof why);
    if (bs == BLOCK_ERROR) {
        drop_model(in);
        return from_block(in, bs, "at fmi2ExitInitializationMode", why);
    }
    in->v.have_model = 1;
    in->mode = M_STEP;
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
    /* allowed after stepping and, to wind up, after an error */
    if (!IN->v.failed && refused(IN, "fmi2Terminate", M_STEP)) return fmi2Error;
    IN->mode = M_TERMINATED;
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
    if (in->v.failed) return fmi2Error;
    if (!in->v.have_model && in->mode != M_TERMINATED)
        return report(in, fmi2Error, "in the call sequence", "fmi2DoStep before fmi2ExitInitializationMode");
    if (refused(in, "fmi2DoStep", M_STEP)) return fmi2Error;
    if (in->me) return report(in, fmi2Error, "in fmi2DoStep", "this instance was instantiated for Model Exchange");
    char where[64], why[512] = "", rep[64], rep2[64];
    if (!isfinite(t) || !(h > 0) || !isfinite(h)) {
        repr_double(t, rep, sizeof rep);
        repr_double(h, rep2, sizeof rep2);
        snprintf(why, sizeof why, "communication step from t = %s s of size %s s: the size must be finite and > 0%s",
                 rep, rep2, isfinite(t) ? "" : ", the time finite");
        return report(in, fmi2Error, "in fmi2DoStep", why);
    }
    snprintf(where, sizeof where, "at t = %.6g s", t + h);
    for (int k = 0; k < NV; k++)
        if (VAR_CAUS[k] == 'i' && VAR_TYPE[k] == 'R' && !isfinite(in->v.r[k])) {
            repr_double(in->v.r[k], rep, sizeof rep);
            snprintf(why, sizeof why, "input %s = %s is not finite", VAR_NAME[k], rep);
            return report(in, fmi2Error, where, why);
        }
    BlockStatus bs = block_step(in->model, values(in), t, h, why, sizeof why);
    if (bs != BLOCK_ERROR) in->last_time = t + h;
    return from_block(in, bs, where, why);
}

fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }

/* ---- variables by value reference ---- */
static int bad_vr(Instance *in, fmi2ValueReference vr, char type, const char *call);

/* FMI 2.0's rules on what may be set when: never an output, a calculated
 * parameter, a local or a constant; a fixed parameter only before
 * fmi2ExitInitializationMode; in step mode only inputs and tunable
 * parameters; nothing after fmi2Terminate.  fmi2Error (latched) otherwise. */
static int not_settable(Instance *in, fmi2ValueReference vr, char type, const char *call)
{
    if (bad_vr(in, vr, type, call)) return 1;
    char c = VAR_CAUS[vr], v = VAR_VARI[vr];
    const char *why = NULL;
    if (c == 'o' || c == 'c' || c == 'l' || c == 'x' || v == 'n')
        why = c == 'o' ? "is an output" : c == 'c' ? "is a calculated parameter" : v == 'n' ? "is a constant"
                                                                                    : "is not an input or a parameter";
    else if (in->mode == M_TERMINATED)
        why = "cannot be set after fmi2Terminate";
    else if (in->mode == M_STEP && c == 'p' && v != 't')
        why = "is a fixed parameter: it cannot be set after fmi2ExitInitializationMode (fmi2Reset, then set it)";
    if (!why) return 0;
    char where[64], msg[256];
    snprintf(where, sizeof where, "in %s", call);
    snprintf(msg, sizeof msg, "variable %s %s", VAR_NAME[vr], why);
    report(in, fmi2Error, where, msg);
    return 1;
}

static int bad_vr(Instance *in, fmi2ValueReference vr, char type, const char *call)
{
    if (vr < NV && VAR_TYPE[vr] == type) return 0;
    char why[128];
    snprintf(why, sizeof why, "value reference %u is not a%s variable", (unsigned)vr,
             type == 'R' ? " Real" : type == 'I' ? "n Integer" : type == 'B' ? " Boolean" : " String");
    log_message(in, fmi2Error, "%s '%s' in %s: %s", MODEL_IDENTIFIER, in->name, call, why);
    return 1;
}

/* NULL arrays are allowed only with n == 0 */
#define NEED_ARRAYS(c, vr, v, n, call)                                                                            \
    do {                                                                                                          \
        NEED_INSTANCE(c);                                                                                         \
        if ((n) > 0 && (!(vr) || !(v))) {                                                                         \
            log_message(IN, fmi2Error, "%s '%s' in %s: NULL array for %lu values", MODEL_IDENTIFIER, IN->name,   \
                        call, (unsigned long)(n));                                                                \
            return fmi2Error;                                                                                     \
        }                                                                                                         \
    } while (0)

/* Model Exchange: the outputs follow the states, time and inputs last set (a no-op otherwise) */
static fmi2Status me_refresh(Instance *in);

/* fmi2Get<Type>/fmi2Set<Type>: one body each, over the store the type lives
 * in (Reals in r, Integers and Booleans in i); a bad value reference in a set
 * latches the error, as in the Python FMUs. */
#define GETTER(Name, T, code, store, convert)                                                                     \
    fmi2Status fmi2Get##Name(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[])                     \
    {                                                                                                             \
        NEED_ARRAYS(c, vr, v, n, "fmi2Get" #Name);                                                                \
        if (me_refresh(IN) != fmi2OK) return fmi2Error;                                                           \
        for (size_t k = 0; k < n; k++) {                                                                          \
            if (bad_vr(IN, vr[k], code, "fmi2Get" #Name)) return fmi2Error;                                       \
            v[k] = convert(IN->v.store[vr[k]]);                                                                   \
        }                                                                                                         \
        return fmi2OK;                                                                                            \
    }
#define SETTER(Name, T, code, store, convert)                                                                     \
    fmi2Status fmi2Set##Name(fmi2Component c, const fmi2ValueReference vr[], size_t n, const T v[])               \
    {                                                                                                             \
        NEED_ARRAYS(c, vr, v, n, "fmi2Set" #Name);                                                                \
        if (IN->v.failed) return fmi2Error;                                                                       \
        for (size_t k = 0; k < n; k++) /* all or nothing */                                                       \
            if (not_settable(IN, vr[k], code, "fmi2Set" #Name)) {                                                 \
                IN->v.failed = 1;                                                                                 \
                return fmi2Error;                                                                                 \
            }                                                                                                     \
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
        if (bad_vr(IN, vr[k], 'S', "fmi2SetString")) {
            IN->v.failed = 1;
            return fmi2Error;
        }
    return fmi2OK;
}

/* ---- FMU state: the variables, the error latch and the block's state bytes ---- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    NEED_INSTANCE(c);
    if (!state) return fmi2Error;
    size_t size = 0;
    const void *bytes = block_state(IN->model, &size);
    Snapshot *s = realloc(*state, sizeof *s + size); /* FMI: a given state is reused */
    if (!s) return report(IN, fmi2Error, "in fmi2GetFMUstate", "out of memory");
    s->tag = &SNAPSHOT_TAG;
    s->v = IN->v;
    s->state_size = size;
    memcpy(s->state, bytes, size);
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    NEED_INSTANCE(c);
    if (!state) return refuse_state(IN, "fmi2SetFMUstate", "NULL state");
    const Snapshot *s = state;
    if (s->tag != &SNAPSHOT_TAG) return refuse_state(IN, "fmi2SetFMUstate", "not an FMU state of this FMU");
    size_t size = 0;
    void *bytes = block_state(IN->model, &size);
    if (s->state_size != size) return refuse_state(IN, "fmi2SetFMUstate", "state of another model");
    int had_model = IN->v.have_model;
    IN->v = s->v;
    /* what block_setup derived from the parameters stays: like the Python
     * FMUs, a restored state brings back values and stepping state, not a rebuild */
    IN->v.have_model = had_model && s->v.have_model;
    if (IN->v.have_model) memcpy(bytes, s->state, size);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    if (state) {
        free(*state);
        *state = NULL;
    }
    return fmi2OK;
}

/* payload: failed, have_model, NV, state size (u32 each), the Reals (f64),
 * the Integers and Booleans (i32), the block's state bytes */
static size_t payload_size(size_t state_size) { return 16 + 12 * (size_t)NV + state_size; }

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    NEED_INSTANCE(c);
    if (!state || !size) return refuse_state(IN, "fmi2SerializedFMUstateSize", "NULL argument");
    if (((const Snapshot *)state)->tag != &SNAPSHOT_TAG)
        return refuse_state(IN, "fmi2SerializedFMUstateSize", "not an FMU state of this FMU");
    *size = sf_size(payload_size(((const Snapshot *)state)->state_size));
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    NEED_INSTANCE(c);
    if (!state || !bytes) return refuse_state(IN, "fmi2SerializeFMUstate", "NULL argument");
    const Snapshot *s = state;
    if (s->tag != &SNAPSHOT_TAG) return refuse_state(IN, "fmi2SerializeFMUstate", "not an FMU state of this FMU");
    size_t n = payload_size(s->state_size);
    if (size < sf_size(n))
        return refuse_state(IN, "fmi2SerializeFMUstate", "buffer smaller than fmi2SerializedFMUstateSize");
    unsigned char *p = (unsigned char *)bytes + SF_HEADER;
    sf_put_u32(p, (uint32_t)s->v.failed);
    sf_put_u32(p + 4, (uint32_t)s->v.have_model);
    sf_put_u32(p + 8, (uint32_t)NV);
    sf_put_u32(p + 12, (uint32_t)s->state_size);
    p += 16;
    for (int k = 0; k < NV; k++, p += 8) sf_put_f64(p, s->v.r[k]);
    for (int k = 0; k < NV; k++, p += 4) sf_put_u32(p, (uint32_t)s->v.i[k]);
    memcpy(p, s->state, s->state_size);
    sf_seal((unsigned char *)bytes, MODEL_GUID, n);
    return fmi2OK;
}

/* the payload of a sealed state into s; -1 with why[] if it is not this block's */
static int unpack(const unsigned char *p, size_t n, Snapshot *s, char *why, size_t why_len)
{
    if (n < 16 || sf_get_u32(p + 8) != (uint32_t)NV || sf_get_u32(p + 12) != (uint32_t)s->state_size ||
        n != payload_size(s->state_size)) {
        snprintf(why, why_len, "state payload of %lu bytes does not fit this model (%lu expected)",
                 (unsigned long)n, (unsigned long)payload_size(s->state_size));
        return -1;
    }
    uint32_t failed = sf_get_u32(p), have_model = sf_get_u32(p + 4);
    if (failed > 1 || have_model > 1) {
        snprintf(why, why_len, "state flags %u, %u are not 0 or 1", (unsigned)failed, (unsigned)have_model);
        return -1;
    }
    s->v.failed = (int)failed;
    s->v.have_model = (int)have_model;
    p += 16;
    for (int k = 0; k < NV; k++, p += 8) s->v.r[k] = sf_get_f64(p);
    for (int k = 0; k < NV; k++, p += 4) s->v.i[k] = (int)(int32_t)sf_get_u32(p);
    memcpy(s->state, p, s->state_size);
    return 0;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state)
{
    NEED_INSTANCE(c);
    if (!bytes || !state) return refuse_state(IN, "fmi2DeSerializeFMUstate", "NULL argument");
    size_t state_size = 0;
    block_state(IN->model, &state_size);
    Snapshot *s = calloc(1, sizeof *s + state_size);
    if (!s) return refuse_state(IN, "fmi2DeSerializeFMUstate", "out of memory");
    s->tag = &SNAPSHOT_TAG;
    s->state_size = state_size;
    char why[256] = "";
    const unsigned char *payload;
    size_t n;
    if (sf_open((const unsigned char *)bytes, size, MODEL_GUID, &payload, &n, why, sizeof why) != 0 ||
        unpack(payload, n, s, why, sizeof why) != 0) {
        free(s);
        /* refused bytes are no fault of the instance: it stays as it was, not latched */
        return refuse_state(IN, "fmi2DeSerializeFMUstate", why);
    }
    free(*state); /* FMI: a given state is replaced */
    *state = s;
    return fmi2OK;
}

/* ---- not provided (the modelDescription does not claim them) ---- */
/* the others no block provides are in not_provided.c; this one reports the last step */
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
            return report(in, fmi2Error, where, why);
        }
    BlockStatus bs = block_me_eval(in->model, values(in), in->time, dx, z, why, sizeof why);
    return from_block(in, bs, where, why);
}

static fmi2Status me_refresh(Instance *in)
{
    if (!in->me || !in->v.have_model || in->v.failed || in->mode != M_STEP) return fmi2OK;
    return me_eval(in, NULL, NULL, "fmi2GetReal") > fmi2Warning ? fmi2Error : fmi2OK;
}

/* the instance is stepping (event or continuous-time mode) and n is what the FMU declares */
static int me_refused(Instance *in, const char *call, size_t n, size_t want, const void *array)
{
    if (!in->me) {
        char why[128];
        snprintf(why, sizeof why, "%s: this instance was instantiated for co-simulation", call);
        report(in, fmi2Error, "in the call sequence", why);
        return 1;
    }
    if (refused(in, call, M_STEP)) return 1;
    if (n != want || (n > 0 && !array)) {
        char why[160];
        snprintf(why, sizeof why, "%lu values given, the FMU has %lu%s", (unsigned long)n, (unsigned long)want,
                 n > 0 && !array ? " (NULL array)" : "");
        char where[64];
        snprintf(where, sizeof where, "in %s", call);
        report(in, fmi2Error, where, why);
        return 1;
    }
    return 0;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t)
{
    NEED_INSTANCE(c);
    if (me_refused(IN, "fmi2SetTime", 0, 0, NULL)) return fmi2Error;
    if (!isfinite(t)) return report(IN, fmi2Error, "in fmi2SetTime", "time is not finite");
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
            return report(IN, fmi2Error, "in fmi2SetContinuousStates", why);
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
    if (!info) return report(IN, fmi2Error, "in fmi2NewDiscreteStates", "NULL event info");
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
