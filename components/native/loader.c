/*
 * The native front of every Python FMU we build: binaries/<platform>/<model>.so.
 *
 * It loads pythonfmu's library (shipped beside it as libpythonfmu-export.so)
 * and forwards every FMI 2.0 call to it, adding two things pythonfmu lacks:
 *
 *  1. A clean fmi2Error.  pythonfmu turns any Python exception into fmi2Fatal
 *     and frees the Python instance, after which fmi2Terminate/FreeInstance
 *     touch freed objects.  Our Python base never raises into pythonfmu; it
 *     logs why and sets a per-instance flag that lives here (claimed through
 *     slfm_claim_error_flag while fmi2Instantiate runs).  The calls below turn
 *     a set flag into fmi2Error, and the instance stays valid for the
 *     terminate/free that follow.
 *
 *  2. Errors that reach the host's logger.  pythonfmu drops every message,
 *     errors included, unless the host turned debug logging on, so a tool
 *     with logging off would see fmi2Error and no reason.  pythonfmu is given
 *     our logger with logging always on; it forwards warnings and errors
 *     always, and the rest as the host's fmi2SetDebugLogging asks.
 *
 *  3. A usable interpreter in hosts that are not Python processes (see
 *     python_boot.c): libpython promoted to global symbols, the interpreter
 *     initialised with its own home and the build's site-packages, and
 *     finalised from atexit on the thread that initialised it.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

int slfm_python_boot(const char *resources_dir, char *why, size_t why_len);
void slfm_python_exit_late(void);

#define MAX_CATEGORIES 16

typedef struct {
    fmi2Component inner;
    int error;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    char *name;
    fmi2CallbackFunctions inner_callbacks; /* what pythonfmu sees; it keeps the pointer */
    int debug_logging;
    size_t n_categories;
    char *categories[MAX_CATEGORIES];
} Instance;

static void *inner_lib;
static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static Instance *pending; /* the instance whose Python object is being built */

__attribute__((visibility("default"))) int *slfm_claim_error_flag(void)
{
    return pending ? &pending->error : NULL;
}

#define INNER(name) static fmi2##name##TYPE *p_##name;
INNER(GetTypesPlatform) INNER(GetVersion) INNER(SetDebugLogging) INNER(Instantiate)
INNER(FreeInstance) INNER(SetupExperiment) INNER(EnterInitializationMode)
INNER(ExitInitializationMode) INNER(Terminate) INNER(Reset) INNER(GetReal)
INNER(GetInteger) INNER(GetBoolean) INNER(GetString) INNER(SetReal) INNER(SetInteger)
INNER(SetBoolean) INNER(SetString) INNER(GetFMUstate) INNER(SetFMUstate)
INNER(FreeFMUstate) INNER(SerializedFMUstateSize) INNER(SerializeFMUstate)
INNER(DeSerializeFMUstate) INNER(GetDirectionalDerivative) INNER(SetRealInputDerivatives)
INNER(GetRealOutputDerivatives) INNER(DoStep) INNER(CancelStep) INNER(GetStatus)
INNER(GetRealStatus) INNER(GetIntegerStatus) INNER(GetBooleanStatus) INNER(GetStringStatus)
#undef INNER

static int load_inner(char *why, size_t why_len)
{
    if (inner_lib) return 0;
    Dl_info info;
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) {
        snprintf(why, why_len, "cannot locate the FMU's own binary");
        return -1;
    }
    char path[PATH_MAX];
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *slash = strrchr(path, '/');
    if (!slash) {
        snprintf(why, why_len, "unexpected binary path %s", info.dli_fname);
        return -1;
    }
    /* first, with global symbols, the replacement for pythonfmu's exit-time
     * finalizePythonInterpreter (see pythonfmu_exit.c); an FMU built
     * without it still loads */
    snprintf(slash + 1, sizeof path - (size_t)(slash + 1 - path), "libslfm-pythonfmu-exit.so");
    dlopen(path, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE);
    snprintf(slash + 1, sizeof path - (size_t)(slash + 1 - path), "libpythonfmu-export.so");
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        snprintf(why, why_len, "cannot load %s: %s", path, dlerror());
        return -1;
    }
#define BIND(name)                                                              \
    p_##name = (fmi2##name##TYPE *)dlsym(h, "fmi2" #name);                      \
    if (!p_##name) {                                                            \
        snprintf(why, why_len, "%s lacks fmi2" #name, path);                    \
        return -1;                                                              \
    }
    BIND(GetTypesPlatform) BIND(GetVersion) BIND(SetDebugLogging) BIND(Instantiate)
    BIND(FreeInstance) BIND(SetupExperiment) BIND(EnterInitializationMode)
    BIND(ExitInitializationMode) BIND(Terminate) BIND(Reset) BIND(GetReal)
    BIND(GetInteger) BIND(GetBoolean) BIND(GetString) BIND(SetReal) BIND(SetInteger)
    BIND(SetBoolean) BIND(SetString) BIND(GetFMUstate) BIND(SetFMUstate)
    BIND(FreeFMUstate) BIND(SerializedFMUstateSize) BIND(SerializeFMUstate)
    BIND(DeSerializeFMUstate) BIND(GetDirectionalDerivative) BIND(SetRealInputDerivatives)
    BIND(GetRealOutputDerivatives) BIND(DoStep) BIND(CancelStep) BIND(GetStatus)
    BIND(GetRealStatus) BIND(GetIntegerStatus) BIND(GetBooleanStatus) BIND(GetStringStatus)
#undef BIND
    inner_lib = h;
    return 0;
}

static int hex(int c)
{
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
}

/* Resource URIs arrive as file:///abs/path, file://localhost/abs/path or
 * file:/abs/path, percent-encoded (RFC 3986; FMI 2.0 section 2.1.7).
 * pythonfmu strips only "file://" and decodes only %20, so it is handed the
 * decoded path itself, which it passes through unchanged. */
static void resources_path(const char *uri, char *out, size_t n)
{
    const char *p = uri ? uri : "";
    if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
    else if (strncmp(p, "file://", 7) == 0) p += 7;
    else if (strncmp(p, "file:", 5) == 0) p += 5;
    size_t len = 0;
    for (; *p && len + 1 < n; p++) {
        if (p[0] == '%' && hex(p[1]) >= 0 && hex(p[2]) >= 0) {
            out[len++] = (char)(hex(p[1]) * 16 + hex(p[2]));
            p += 2;
        } else {
            out[len++] = *p;
        }
    }
    out[len] = '\0';
    while (len > 1 && out[len - 1] == '/') out[--len] = '\0';
}

/* The category of a message that came without one (pythonfmu passes NULL):
 * hosts print it or compare it with strcmp, and a NULL crashes some. */
static const char *category_of(fmi2Status status)
{
    switch (status) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

static void log_status(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name,
                       fmi2Status status, const char *msg)
{
    /* the message is passed as the format: some importers (fmpy) read only the format */
    size_t n = strlen(msg);
    char *safe = malloc(2 * n + 1);
    if (!safe) return;
    size_t j = 0;
    for (size_t i = 0; msg[i]; i++) {
        if (msg[i] == '%') safe[j++] = '%';
        safe[j++] = msg[i];
    }
    safe[j] = '\0';
    if (logger) logger(env, name ? name : "", status, category_of(status), safe);
    else fprintf(stderr, "%s: %s\n", name ? name : "FMU", msg);
    free(safe);
}

static void log_error(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name,
                      const char *msg)
{
    log_status(logger, env, name, fmi2Error, msg);
}

static void clear_categories(Instance *w)
{
    for (size_t i = 0; i < w->n_categories; i++) free(w->categories[i]);
    w->n_categories = 0;
}

static void forward_log(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    Instance *w = env;
    if (!w->logger) return;
    int wanted = status >= fmi2Warning;
    if (!wanted && w->debug_logging) {
        wanted = w->n_categories == 0;
        for (size_t i = 0; !wanted && i < w->n_categories; i++)
            wanted = category && strcmp(category, w->categories[i]) == 0;
    }
    if (!wanted) return;
    /* The text goes out as the format itself: hosts such as fmpy show the
     * format and ignore the arguments.  A '%' is doubled for the hosts that
     * do format it. */
    const char *m = message ? message : "";
    if (!name) name = w->name;
    if (!category) category = category_of(status);
    if (!strchr(m, '%')) {
        w->logger(w->env, name, status, category, m);
        return;
    }
    size_t n = strlen(m);
    char *esc = malloc(2 * n + 1);
    if (!esc) return;
    char *q = esc;
    for (const char *p = m; *p; p++) {
        *q++ = *p;
        if (*p == '%') *q++ = '%';
    }
    *q = '\0';
    w->logger(w->env, name, status, category, esc);
    free(esc);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char why[8192] = ""; /* the boot's report names every path it tried */
    fmi2CallbackLogger logger = functions ? functions->logger : NULL;
    fmi2ComponentEnvironment env = functions ? functions->componentEnvironment : NULL;
    char resources[PATH_MAX];
    resources_path(fmuResourceLocation, resources, sizeof resources);
    /* one lock for boot and instantiate: hosts may instantiate from several threads */
    pthread_mutex_lock(&lock);
    if (slfm_python_boot(resources, why, sizeof why) != 0 || load_inner(why, sizeof why) != 0) {
        pthread_mutex_unlock(&lock);
        log_error(logger, env, instanceName, why);
        return NULL;
    }
    if (*why) log_status(logger, env, instanceName, fmi2Warning, why); /* booted, with a caveat */
    Instance *w = calloc(1, sizeof *w);
    if (!w) {
        pthread_mutex_unlock(&lock);
        return NULL;
    }
    w->logger = logger;
    w->env = env;
    w->name = strdup(instanceName ? instanceName : "");
    w->debug_logging = loggingOn;
    if (functions) w->inner_callbacks = *functions;
    w->inner_callbacks.logger = forward_log;
    w->inner_callbacks.componentEnvironment = w;
    pending = w;
    w->inner = p_Instantiate(instanceName, fmuType, fmuGUID, resources, &w->inner_callbacks, visible,
                             fmi2True);
    pending = NULL;
    slfm_python_exit_late();
    pthread_mutex_unlock(&lock);
    if (!w->inner) {
        free(w->name);
        free(w);
        return NULL;
    }
    return w;
}

#define W ((Instance *)c)
#define CHECKED(call)                                                           \
    do {                                                                        \
        if (W->error) return fmi2Error;                                         \
        fmi2Status s_ = (call);                                                 \
        if (W->error) return fmi2Error;                                         \
        return s_;                                                              \
    } while (0)

void fmi2FreeInstance(fmi2Component c)
{
    if (!c) return;
    p_FreeInstance(W->inner);
    pthread_mutex_lock(&lock);
    slfm_python_exit_late(); /* after the last call: nothing is imported later */
    pthread_mutex_unlock(&lock);
    clear_categories(W);
    free(W->name);
    free(W);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    clear_categories(W);
    W->debug_logging = on;
    for (size_t i = 0; on && cats && i < n && i < MAX_CATEGORIES; i++)
        if (cats[i]) W->categories[W->n_categories++] = strdup(cats[i]);
    return fmi2OK; /* pythonfmu's own logger stays fully on; forward_log filters */
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop)
{
    CHECKED(p_SetupExperiment(W->inner, tolDef, tol, start, stopDef, stop));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { CHECKED(p_EnterInitializationMode(W->inner)); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    if (W->error) return fmi2Error;
    fmi2Status s = p_ExitInitializationMode(W->inner); /* builds the model: imports */
    pthread_mutex_lock(&lock);
    slfm_python_exit_late();
    pthread_mutex_unlock(&lock);
    return W->error ? fmi2Error : s;
}
fmi2Status fmi2Terminate(fmi2Component c) { return p_Terminate(W->inner); }

fmi2Status fmi2Reset(fmi2Component c)
{
    pthread_mutex_lock(&lock);
    pending = W; /* pythonfmu builds a new Python object, which claims the flag again */
    W->error = 0;
    fmi2Status s = p_Reset(W->inner);
    pending = NULL;
    pthread_mutex_unlock(&lock);
    return W->error ? fmi2Error : s;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    return p_GetReal(W->inner, vr, n, v);
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{
    return p_GetInteger(W->inner, vr, n, v);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{
    return p_GetBoolean(W->inner, vr, n, v);
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    return p_GetString(W->inner, vr, n, v);
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    CHECKED(p_SetReal(W->inner, vr, n, v));
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{
    CHECKED(p_SetInteger(W->inner, vr, n, v));
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{
    CHECKED(p_SetBoolean(W->inner, vr, n, v));
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    CHECKED(p_SetString(W->inner, vr, n, v));
}
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return p_GetFMUstate(W->inner, s); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return p_SetFMUstate(W->inner, s); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return p_FreeFMUstate(W->inner, s); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{
    return p_SerializedFMUstateSize(W->inner, s, n);
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{
    return p_SerializeFMUstate(W->inner, s, b, n);
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{
    return p_DeSerializeFMUstate(W->inner, b, n, s);
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[])
{
    return p_GetDirectionalDerivative(W->inner, u, nu, z, nz, dv, dz);
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{
    return p_SetRealInputDerivatives(W->inner, vr, n, order, v);
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{
    return p_GetRealOutputDerivatives(W->inner, vr, n, order, v);
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    CHECKED(p_DoStep(W->inner, t, h, noSetPrior));
}
fmi2Status fmi2CancelStep(fmi2Component c) { return p_CancelStep(W->inner); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
{
    return p_GetStatus(W->inner, k, v);
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    return p_GetRealStatus(W->inner, k, v);
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{
    return p_GetIntegerStatus(W->inner, k, v);
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{
    return p_GetBooleanStatus(W->inner, k, v);
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{
    return p_GetStringStatus(W->inner, k, v);
}
