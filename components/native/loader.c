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
 *
 *  4. The FMI rules pythonfmu does not check (docs/fmi-rules.md): the GUID
 *     and the FMU type at fmi2Instantiate, NULL instances and arrays, the
 *     size of a serialisation buffer.  The Python base checks the rest and
 *     reports through the flag, whose bits are: FAILED (sticky: the instance
 *     is in FMI's error state until a rollback or fmi2Reset), REFUSED (this
 *     call broke a rule and changed nothing) and INTERRUPTED (Ctrl-C in the
 *     block's code: the call returns fmi2Error and the interrupt is posted
 *     back to the Python host, which then raises KeyboardInterrupt as it
 *     would after any native call).  A fmi2Fatal from pythonfmu means it
 *     has dropped its Python object: the instance is "lost", every later
 *     call returns fmi2Error without reaching pythonfmu, and fmi2FreeInstance
 *     frees only our part (freeing pythonfmu's would release those objects
 *     a second time).
 *
 *  5. A shorter way for the calls of every communication step: fmi2GetReal,
 *     fmi2SetReal and fmi2DoStep call the block's Python object directly
 *     (py_calls.c), which registers itself through slfm_register_instance
 *     while fmi2Instantiate or fmi2Reset builds it.  pythonfmu still creates,
 *     resets and frees that object and carries every other call.  fmi2DoStep
 *     keeps pythonfmu's results (fmi2Discard when the block declines the
 *     step), so fmi2GetRealStatus(fmi2LastSuccessfulTime) and
 *     fmi2GetBooleanStatus(fmi2Terminated) are answered here for an instance
 *     stepped this way.  An exception that escapes the block on this path
 *     (the base never lets one) fails the instance with fmi2Error and a log
 *     line, where pythonfmu would have returned fmi2Fatal and lost it.
 *     SLFM_PYTHONFMU_CALLS=1 in the environment keeps every call on
 *     pythonfmu's way (benchmarks/paper_speed.py compares the two).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "interrupt_guard.h"
#include "py_calls.h"

int slfm_python_boot(const char *resources_dir, char *why, size_t why_len);
void slfm_python_exit_late(void);

#define MAX_CATEGORIES 16

/* the bits of Instance.error; components/fmi/base.py sets them */
#define FLAG_FAILED 1
#define FLAG_REFUSED 2
#define FLAG_INTERRUPTED 4

typedef struct {
    fmi2Component inner;
    int error;
    int lost; /* pythonfmu returned fmi2Fatal: never call it again for this instance */
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    char *name;
    fmi2CallbackFunctions inner_callbacks; /* what pythonfmu sees; it keeps the pointer */
    int debug_logging;
    size_t n_categories;
    char *categories[MAX_CATEGORIES];
    void *py, *py_log_queue; /* the block's object and its log queue, borrowed from pythonfmu; or NULL */
    double last_time;        /* for the status inquiries, as pythonfmu keeps them */
    int stop_wanted;
} Instance;

static void *inner_lib;
static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static Instance *pending; /* the instance whose Python object is being built */

__attribute__((visibility("default"))) int *slfm_claim_error_flag(void)
{
    return pending ? &pending->error : NULL;
}

/* called by the block's object while it is built (components/fmi/base.py): the per-step calls go to it */
__attribute__((visibility("default"))) void slfm_register_instance(void *self, void *log_queue)
{
    const char *off = getenv("SLFM_PYTHONFMU_CALLS"); /* "1": every call through pythonfmu, as before */
    if (off && strcmp(off, "1") == 0) return;
    if (pending && self && log_queue && slfm_py_available()) {
        pending->py = self;
        pending->py_log_queue = log_queue;
    }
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
    int wanted = status >= fmi2Warning;
    if (!wanted && w->debug_logging) {
        wanted = w->n_categories == 0;
        for (size_t i = 0; !wanted && i < w->n_categories; i++)
            wanted = category && strcmp(category, w->categories[i]) == 0;
    }
    if (status == fmi2Fatal && message && strstr(message, "KeyboardInterrupt")) {
        /* Ctrl-C before the block's code could catch it (at a method's entry) */
        w->error |= FLAG_INTERRUPTED;
        status = fmi2Error;
        message = "interrupted (KeyboardInterrupt) on the way into the block's code; the instance is lost";
        wanted = 1;
    }
    if (!wanted || !w->logger) return;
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

/* The GUID of the FMU this binary belongs to: the root element's guid
 * attribute in <resources>/../modelDescription.xml (FMI 2.0 section 2.2.1).
 * A quote cannot occur inside an attribute value, so the first ` guid="` in
 * the root's start tag is the attribute. */
static int model_guid(const char *resources, char *out, size_t n)
{
    char path[PATH_MAX + 32], buf[16384];
    snprintf(path, sizeof path, "%s/../modelDescription.xml", resources);
    FILE *f = fopen(path, "rb");
    if (!f) return -1;
    size_t len = fread(buf, 1, sizeof buf - 1, f);
    fclose(f);
    buf[len] = '\0';
    char *root = strstr(buf, "<fmiModelDescription");
    char *end_tag = root ? strchr(root, '>') : NULL;
    if (!end_tag) return -1;
    *end_tag = '\0';
    char *g = NULL;
    for (char *p = root; (p = strstr(p, "guid=\"")) != NULL; p++)
        if (p > root && (p[-1] == ' ' || p[-1] == '\n' || p[-1] == '\t' || p[-1] == '\r')) {
            g = p + 6;
            break;
        }
    char *q = g ? strchr(g, '"') : NULL;
    if (!q || (size_t)(q - g) >= n) return -1;
    memcpy(out, g, (size_t)(q - g));
    out[q - g] = '\0';
    return 0;
}

static int instantiate_refused(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                               const fmi2CallbackFunctions *functions, const char *resources, char *why,
                               size_t n)
{
    char expected[256];
    if (!functions)
        snprintf(why, n, "fmi2Instantiate: no callback functions (NULL)");
    else if (!name || !name[strspn(name, " \t\r\n")])
        snprintf(why, n, "fmi2Instantiate: instanceName is %s; FMI 2.0 wants a non-empty name",
                 name ? "empty" : "NULL");
    else if (type != fmi2CoSimulation)
        snprintf(why, n, "fmi2Instantiate: fmuType %d: this FMU is co-simulation only (fmi2CoSimulation = %d)",
                 (int)type, (int)fmi2CoSimulation);
    else if (!location || !*location)
        snprintf(why, n, "fmi2Instantiate: fmuResourceLocation is %s; this FMU needs its resources",
                 location ? "empty" : "NULL");
    else if (model_guid(resources, expected, sizeof expected) != 0)
        snprintf(why, n, "fmi2Instantiate: cannot read the GUID from %s/../modelDescription.xml "
                 "(fmuResourceLocation %s)", resources, location);
    else if (!guid || strcmp(guid, expected) != 0)
        snprintf(why, n, "fmi2Instantiate: GUID %s is not this FMU's GUID %s", guid ? guid : "(NULL)", expected);
    else
        return 0;
    return 1;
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
    if (instantiate_refused(instanceName, fmuType, fmuGUID, fmuResourceLocation, functions, resources, why,
                            sizeof why)) {
        log_error(logger, env, instanceName, why);
        return NULL;
    }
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
    w->last_time = 0.0 / 0.0; /* pythonfmu's NaN before the first step */
    if (functions) w->inner_callbacks = *functions;
    w->inner_callbacks.logger = forward_log;
    w->inner_callbacks.componentEnvironment = w;
    pending = w;
    slfm_guard guard;
    slfm_guard_enter(&guard);
    w->inner = p_Instantiate(instanceName, fmuType, fmuGUID, resources, &w->inner_callbacks, visible,
                             fmi2True);
    slfm_guard_leave(&guard);
    pending = NULL;
    slfm_python_exit_late();
    pthread_mutex_unlock(&lock);
    if (!w->inner) {
        if (w->error & FLAG_INTERRUPTED) slfm_post_interrupt();
        free(w->name);
        free(w);
        return NULL;
    }
    return w;
}

#define W ((Instance *)c)

/* Before a call: NULL instance, lost instance, and (sticky calls) FMI's error state. */
static int refuse_before(fmi2Component c, const char *call, int sticky)
{
    if (!c) {
        fprintf(stderr, "FMU: %s called with a NULL instance\n", call);
        return 1;
    }
    if (W->lost) {
        char msg[256];
        snprintf(msg, sizeof msg, "%s: the instance was lost after a fatal error; only fmi2FreeInstance is possible",
                 call);
        log_error(W->logger, W->env, W->name, msg);
        return 1;
    }
    return sticky && (W->error & FLAG_FAILED);
}

/* After a call: what the Python side flagged turns into fmi2Error (FAILED: for a
 * sticky call always, for the others if this call failed the instance). */
static fmi2Status finish(fmi2Component c, fmi2Status s, int sticky, int was_failed)
{
    if (s == fmi2Fatal) W->lost = 1;
    int e = W->error;
    W->error &= FLAG_FAILED;
    if (e & FLAG_INTERRUPTED) slfm_post_interrupt();
    int failed = (e & FLAG_FAILED) && (sticky || !was_failed);
    if ((e & (FLAG_REFUSED | FLAG_INTERRUPTED)) || failed || s == fmi2Fatal) return fmi2Error;
    return s;
}
#define FAILED_NOW (W->error & FLAG_FAILED)

static int null_array(fmi2Component c, const char *call, size_t n, const void *a, const void *b)
{
    if (n == 0 || (a && b)) return 0;
    char msg[256];
    snprintf(msg, sizeof msg, "%s: %zu values but a NULL array", call, n);
    log_error(W->logger, W->env, W->name, msg);
    return 1;
}

/* every call into pythonfmu runs under the interrupt guard (interrupt_guard.c) */
#define GUARDED(var, call)                                                      \
    do {                                                                        \
        slfm_guard g_;                                                          \
        slfm_guard_enter(&g_);                                                  \
        var = (call);                                                           \
        slfm_guard_leave(&g_);                                                  \
    } while (0)
/* sticky: refused in FMI's error state; fmi2Get*, fmi2Terminate and the like are not */
#define FORWARD(sticky, call)                                                   \
    do {                                                                        \
        if (refuse_before(c, __func__, sticky)) return fmi2Error;               \
        int was_ = FAILED_NOW;                                                  \
        fmi2Status s_;                                                          \
        GUARDED(s_, call);                                                      \
        return finish(c, s_, sticky, was_);                                     \
    } while (0)
#define CHECKED(call) FORWARD(1, call)
#define UNCHECKED(call) FORWARD(0, call)
#define ARRAYS(n, a, b)                                                         \
    do {                                                                        \
        if (c && null_array(c, __func__, n, a, b)) return fmi2Error;            \
    } while (0)

void fmi2FreeInstance(fmi2Component c)
{
    if (!c) return;
    if (!W->lost) {
        slfm_guard g;
        slfm_guard_enter(&g);
        p_FreeInstance(W->inner);
        slfm_guard_leave(&g);
    }
    pthread_mutex_lock(&lock);
    slfm_python_exit_late(); /* after the last call: nothing is imported later */
    pthread_mutex_unlock(&lock);
    clear_categories(W);
    free(W->name);
    free(W);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    if (refuse_before(c, __func__, 0)) return fmi2Error;
    ARRAYS(on ? n : 0, cats, cats);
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
    if (refuse_before(c, __func__, 1)) return fmi2Error;
    fmi2Status s;
    GUARDED(s, p_ExitInitializationMode(W->inner)); /* builds the model: imports */
    pthread_mutex_lock(&lock);
    slfm_python_exit_late();
    pthread_mutex_unlock(&lock);
    return finish(c, s, 1, 1);
}
fmi2Status fmi2Terminate(fmi2Component c) { UNCHECKED(p_Terminate(W->inner)); }

fmi2Status fmi2Reset(fmi2Component c)
{
    if (refuse_before(c, __func__, 0)) return fmi2Error;
    pthread_mutex_lock(&lock);
    pending = W; /* pythonfmu builds a new Python object, which claims the flag again */
    W->error = 0;
    W->py = W->py_log_queue = NULL; /* the old object goes; the new one registers */
    W->last_time = 0.0 / 0.0;       /* the status inquiries of a new instance, not of the last run */
    W->stop_wanted = 0;
    fmi2Status s;
    GUARDED(s, p_Reset(W->inner));
    pending = NULL;
    pthread_mutex_unlock(&lock);
    return finish(c, s, 1, 1);
}

/* the per-step calls straight into the block's object (point 5 above, py_calls.c) */
static void py_log(void *ctx, int status, const char *category, const char *message)
{
    Instance *w = ctx;
    forward_log(w, w->name, (fmi2Status)status, category, message);
}

static fmi2Status py_failed(fmi2Component c, const char *why)
{
    W->error |= FLAG_FAILED;
    log_error(W->logger, W->env, W->name, why);
    return fmi2Error;
}

static fmi2Status py_get_real(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    char why[512];
    if (slfm_py_get_real(W->py, W->py_log_queue, vr, n, v, py_log, W, why, sizeof why)) return py_failed(c, why);
    return fmi2OK;
}

static fmi2Status py_set_real(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    char why[512];
    if (slfm_py_set_real(W->py, W->py_log_queue, vr, n, v, py_log, W, why, sizeof why)) return py_failed(c, why);
    return fmi2OK;
}

static fmi2Status py_do_step(fmi2Component c, fmi2Real t, fmi2Real h)
{
    char why[512];
    int ok = 0;
    if (slfm_py_do_step(W->py, W->py_log_queue, t, h, &ok, py_log, W, why, sizeof why)) return py_failed(c, why);
    if (ok) {
        W->last_time = t + h;
        return fmi2OK;
    }
    W->last_time = t; /* what pythonfmu answers after a declined step */
    W->stop_wanted = 1;
    return fmi2Discard;
}

/* The direct path of a host that runs in the block's own interpreter (orchestrator/
 * direct_calls.py, docs/orchestrator.md): the block's object (borrowed) when this
 * instance's per-step calls go to it (point 5), it is neither lost nor failed and the
 * host's debug logging is off (the host then needs no category filter), and the caller
 * holds the GIL of that interpreter (py_calls.c); else NULL.  The host then calls the
 * object's methods itself, and keeps what fmi2DoStep records here for the status
 * inquiries: *last_time, *stop_wanted. */
__attribute__((visibility("default"))) void *slfm_py_direct(fmi2Component c, const void *host_gil_ensure,
                                                            double **last_time, int **stop_wanted)
{
    if (!c || W->lost || !W->py || !W->py_log_queue || W->debug_logging || (W->error & FLAG_FAILED)) return NULL;
    if (last_time) *last_time = &W->last_time;
    if (stop_wanted) *stop_wanted = &W->stop_wanted;
    return slfm_py_for_host(W->py, host_gil_ensure);
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    ARRAYS(n, vr, v);
    UNCHECKED(W->py ? py_get_real(c, vr, n, v) : p_GetReal(W->inner, vr, n, v));
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{
    ARRAYS(n, vr, v);
    UNCHECKED(p_GetInteger(W->inner, vr, n, v));
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{
    ARRAYS(n, vr, v);
    UNCHECKED(p_GetBoolean(W->inner, vr, n, v));
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    ARRAYS(n, vr, v);
    UNCHECKED(p_GetString(W->inner, vr, n, v));
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    ARRAYS(n, vr, v);
    CHECKED(W->py ? py_set_real(c, vr, n, v) : p_SetReal(W->inner, vr, n, v));
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{
    ARRAYS(n, vr, v);
    CHECKED(p_SetInteger(W->inner, vr, n, v));
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{
    ARRAYS(n, vr, v);
    CHECKED(p_SetBoolean(W->inner, vr, n, v));
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    ARRAYS(n, vr, v);
    for (size_t i = 0; v && i < n; i++)
        if (!v[i]) return null_array(c, __func__, 1, NULL, NULL), fmi2Error;
    CHECKED(p_SetString(W->inner, vr, n, v));
}

/* A state refused on the Python side is None there: freed here, never handed out. */
static fmi2Status state_out(fmi2Component c, fmi2Status s, fmi2FMUstate *state, int was_failed)
{
    fmi2Status r = finish(c, s, 0, was_failed);
    if (r > fmi2Warning && *state) {
        if (!W->lost) GUARDED(s, p_FreeFMUstate(W->inner, state));
        *state = NULL;
    }
    return r;
}

static int null_state(fmi2Component c, const char *call, const void *p)
{
    if (p) return 0;
    char msg[256];
    snprintf(msg, sizeof msg, "%s: the FMU state is NULL", call);
    log_error(W->logger, W->env, W->name, msg);
    return 1;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    if (refuse_before(c, __func__, 0) || null_state(c, __func__, s)) return fmi2Error;
    *s = NULL;
    int was = FAILED_NOW;
    fmi2Status r;
    GUARDED(r, p_GetFMUstate(W->inner, s));
    return state_out(c, r, s, was);
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    if (refuse_before(c, __func__, 0) || null_state(c, __func__, s)) return fmi2Error;
    int was = FAILED_NOW;
    fmi2Status r;
    GUARDED(r, p_SetFMUstate(W->inner, s));
    return finish(c, r, 0, was);
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    if (refuse_before(c, __func__, 0) || null_state(c, __func__, s)) return fmi2Error;
    if (!*s) return fmi2OK;
    int was = FAILED_NOW;
    fmi2Status r;
    GUARDED(r, p_FreeFMUstate(W->inner, s));
    return finish(c, r, 0, was);
}

/* pythonfmu converts states on the class, not the instance: ``pending`` names
 * the instance for the Python side while it does (base._caller_refuses) */
static fmi2Status state_bytes_size(fmi2Component c, fmi2FMUstate s, size_t *n)
{
    pthread_mutex_lock(&lock);
    pending = W;
    fmi2Status r;
    GUARDED(r, p_SerializedFMUstateSize(W->inner, s, n));
    pending = NULL;
    pthread_mutex_unlock(&lock);
    return r;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{
    if (refuse_before(c, __func__, 0) || null_state(c, __func__, s) || null_state(c, __func__, n))
        return fmi2Error;
    int was = FAILED_NOW;
    return finish(c, state_bytes_size(c, s, n), 0, was);
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{
    if (refuse_before(c, __func__, 0) || null_state(c, __func__, s)) return fmi2Error;
    ARRAYS(n, b, b);
    size_t need = 0;
    int was = FAILED_NOW;
    fmi2Status r = finish(c, state_bytes_size(c, s, &need), 0, was);
    if (r > fmi2Warning) return r;
    if (n != need) {
        /* pythonfmu would copy n bytes from a buffer of need */
        char msg[256];
        snprintf(msg, sizeof msg, "fmi2SerializeFMUstate: a buffer of %zu bytes for a state of %zu "
                 "(fmi2SerializedFMUstateSize)", n, need);
        log_error(W->logger, W->env, W->name, msg);
        return fmi2Error;
    }
    pthread_mutex_lock(&lock);
    pending = W;
    GUARDED(r, p_SerializeFMUstate(W->inner, s, b, n));
    pending = NULL;
    pthread_mutex_unlock(&lock);
    return finish(c, r, 0, was);
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{
    if (refuse_before(c, __func__, 0) || null_state(c, __func__, s)) return fmi2Error;
    ARRAYS(n, b, b);
    *s = NULL;
    int was = FAILED_NOW;
    pthread_mutex_lock(&lock);
    pending = W;
    fmi2Status r;
    GUARDED(r, p_DeSerializeFMUstate(W->inner, b ? b : "", n, s));
    pending = NULL;
    pthread_mutex_unlock(&lock);
    return state_out(c, r, s, was);
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[])
{
    UNCHECKED(p_GetDirectionalDerivative(W->inner, u, nu, z, nz, dv, dz));
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{
    CHECKED(p_SetRealInputDerivatives(W->inner, vr, n, order, v));
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{
    UNCHECKED(p_GetRealOutputDerivatives(W->inner, vr, n, order, v));
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    CHECKED(W->py ? py_do_step(c, t, h) : p_DoStep(W->inner, t, h, noSetPrior));
}
fmi2Status fmi2CancelStep(fmi2Component c) { UNCHECKED(p_CancelStep(W->inner)); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
{
    ARRAYS(1, v, v);
    UNCHECKED(p_GetStatus(W->inner, k, v));
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    ARRAYS(1, v, v);
    if (c && !W->lost && W->py && k == fmi2LastSuccessfulTime) {
        *v = W->last_time;
        return fmi2OK;
    }
    UNCHECKED(p_GetRealStatus(W->inner, k, v));
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{
    ARRAYS(1, v, v);
    UNCHECKED(p_GetIntegerStatus(W->inner, k, v));
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{
    ARRAYS(1, v, v);
    if (c && !W->lost && W->py && k == fmi2Terminated) {
        *v = W->stop_wanted ? fmi2True : fmi2False;
        return fmi2OK;
    }
    UNCHECKED(p_GetBooleanStatus(W->inner, k, v));
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{
    ARRAYS(1, v, v);
    UNCHECKED(p_GetStringStatus(W->inner, k, v));
}
