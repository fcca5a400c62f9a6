/*
 * slfm's container FMU (FMI 2.0 co-simulation): member FMUs stepped in a
 * fixed order with the master's Gauss-Seidel semantics inside (see
 * orchestrator/export_fmu.py and docs/interop.md):
 *  - fmi2ExitInitializationMode exits the members in order; before member i
 *    exits, every inside connection into i from a member that has already
 *    exited is copied (others keep their destination's start value), as our
 *    master initialises;
 *  - fmi2DoStep steps the members in order; before member i steps, every
 *    connection into i is copied, so a connection from an earlier member is
 *    immediate and one from a later member (or i itself) is one step late.
 * resources/container.txt, written by slfm export-fmu, describes it; it is
 * read as data only (numbers and names, every index bounded).
 *
 *   members N                     then N lines:  member NAME MODEL_IDENTIFIER GUID
 *   vars M                        then M lines:  var TYPE MEMBER VR START  (container vr = line number;
 *                                 START a number, or - for none: set on the member at instantiation
 *                                 and after fmi2Reset, the container's start values being the FMU's)
 *   links L                       then L lines:  link TYPE SRC_MEMBER SRC_VR DST_MEMBER DST_VR
 * TYPE is R (Real), I (Integer) or B (Boolean).  Container value reference 0 is time.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_MEMBERS 32
#define MAX_NAME 256

typedef struct {
    char name[MAX_NAME], id[MAX_NAME], guid[MAX_NAME];
    void *lib;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2GetRealTYPE *get_real;
    fmi2SetRealTYPE *set_real;
    fmi2GetIntegerTYPE *get_int;
    fmi2SetIntegerTYPE *set_int;
    fmi2GetBooleanTYPE *get_bool;
    fmi2SetBooleanTYPE *set_bool;
    fmi2DoStepTYPE *do_step;
} Member;

typedef struct {
    char type;
    int member;
    fmi2ValueReference vr;
    int has_start;
    double start;
} Var;

typedef struct {
    char type;
    int src, dst;
    fmi2ValueReference src_vr, dst_vr;
} Link;

typedef struct {
    char *name;
    fmi2CallbackFunctions cb;
    int n_members, n_vars, n_links;
    Member m[MAX_MEMBERS];
    Var *vars;
    Link *links;
    double time;
} Container;

static void say(const fmi2CallbackFunctions *cb, const char *name, fmi2Status st, const char *fmt, ...)
{
    char msg[1024], esc[2048], *q = esc;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    for (const char *p = msg; *p; p++) { /* hosts treat the message as a format */
        *q++ = *p;
        if (*p == '%') *q++ = '%';
    }
    *q = '\0';
    if (cb && cb->logger) cb->logger(cb->componentEnvironment, name ? name : "", st, "logStatusError", esc);
    else fprintf(stderr, "%s\n", msg);
}

static void free_container(Container *k)
{
    for (int i = 0; i < k->n_members; i++) {
        if (k->m[i].c && k->m[i].free_instance) k->m[i].free_instance(k->m[i].c);
        if (k->m[i].lib) dlclose(k->m[i].lib);
    }
    free(k->vars);
    free(k->links);
    free(k->name);
    free(k);
}

static int valid_type(char t) { return t == 'R' || t == 'I' || t == 'B'; }

/* resources directory from a file:// URI */
static int resource_dir(const char *uri, char *dir, size_t n)
{
    if (!uri) return -1;
    const char *p = uri;
    if (strncmp(p, "file:///", 8) == 0) p += 7;
    else if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
    else if (strncmp(p, "file:/", 6) == 0) p += 5;
    size_t len = strlen(p);
    while (len > 1 && p[len - 1] == '/') len--;
    if (len + 1 > n) return -1;
    memcpy(dir, p, len);
    dir[len] = '\0';
    return 0;
}

/* member names and model identifiers become paths: letters, digits and '_' only */
static int plain(const char *s)
{
    if (!*s) return 0;
    for (; *s; s++)
        if (!((*s >= 'a' && *s <= 'z') || (*s >= 'A' && *s <= 'Z') || (*s >= '0' && *s <= '9') || *s == '_')) return 0;
    return 1;
}

static int read_config(Container *k, const char *dir, char *why, size_t wn)
{
    char path[4200];
    snprintf(path, sizeof path, "%s/container.txt", dir);
    FILE *f = fopen(path, "r");
    if (!f) {
        snprintf(why, wn, "cannot read %s", path);
        return -1;
    }
    int ok = fscanf(f, " members %d", &k->n_members) == 1 && k->n_members > 0 && k->n_members <= MAX_MEMBERS;
    for (int i = 0; ok && i < k->n_members; i++)
        ok = fscanf(f, " member %255s %255s %255s", k->m[i].name, k->m[i].id, k->m[i].guid) == 3 &&
             plain(k->m[i].name) && plain(k->m[i].id);
    ok = ok && fscanf(f, " vars %d", &k->n_vars) == 1 && k->n_vars >= 0 && k->n_vars < 100000;
    if (ok) k->vars = calloc((size_t)k->n_vars + 1, sizeof *k->vars);
    for (int i = 0; ok && k->vars && i < k->n_vars; i++) {
        Var *v = &k->vars[i];
        unsigned vr;
        char start[64], *end = NULL;
        ok = fscanf(f, " var %c %d %u %63s", &v->type, &v->member, &vr, start) == 4 && valid_type(v->type) &&
             v->member >= 0 && v->member < k->n_members;
        v->vr = vr;
        v->has_start = ok && strcmp(start, "-") != 0;
        if (v->has_start) {
            v->start = strtod(start, &end);
            ok = end && *end == '\0';
        }
    }
    ok = ok && k->vars && fscanf(f, " links %d", &k->n_links) == 1 && k->n_links >= 0 && k->n_links < 100000;
    if (ok) k->links = calloc((size_t)k->n_links + 1, sizeof *k->links);
    for (int i = 0; ok && k->links && i < k->n_links; i++) {
        Link *l = &k->links[i];
        unsigned a, b;
        ok = fscanf(f, " link %c %d %u %d %u", &l->type, &l->src, &a, &l->dst, &b) == 5 && valid_type(l->type) &&
             l->src >= 0 && l->src < k->n_members && l->dst >= 0 && l->dst < k->n_members;
        l->src_vr = a, l->dst_vr = b;
    }
    fclose(f);
    if (!ok || !k->vars || !k->links) {
        snprintf(why, wn, "%s is not a container description", path);
        return -1;
    }
    return 0;
}

#define BIND(m, field, sym)                                                                                       \
    do {                                                                                                          \
        *(void **)(&(m)->field) = dlsym((m)->lib, sym);                                                          \
        if (!(m)->field) {                                                                                        \
            snprintf(why, wn, "member %s: its library has no %s", (m)->name, sym);                               \
            return -1;                                                                                            \
        }                                                                                                         \
    } while (0)

static int load_member(Container *k, Member *m, const char *dir, fmi2Boolean visible, char *why, size_t wn)
{
    char lib[4700], uri[4700];
    snprintf(lib, sizeof lib, "%s/%s/binaries/linux64/%s.so", dir, m->name, m->id);
    m->lib = dlopen(lib, RTLD_NOW | RTLD_LOCAL);
    if (!m->lib) {
        snprintf(why, wn, "member %s: cannot load %s: %s", m->name, lib, dlerror());
        return -1;
    }
    BIND(m, instantiate, "fmi2Instantiate");
    BIND(m, free_instance, "fmi2FreeInstance");
    BIND(m, setup, "fmi2SetupExperiment");
    BIND(m, enter_init, "fmi2EnterInitializationMode");
    BIND(m, exit_init, "fmi2ExitInitializationMode");
    BIND(m, terminate, "fmi2Terminate");
    BIND(m, reset, "fmi2Reset");
    BIND(m, get_real, "fmi2GetReal");
    BIND(m, set_real, "fmi2SetReal");
    BIND(m, get_int, "fmi2GetInteger");
    BIND(m, set_int, "fmi2SetInteger");
    BIND(m, get_bool, "fmi2GetBoolean");
    BIND(m, set_bool, "fmi2SetBoolean");
    BIND(m, do_step, "fmi2DoStep");
    snprintf(uri, sizeof uri, "file://%s/%s/resources", dir, m->name);
    /* under the container's instance name, so that the host files the members' messages with it */
    m->c = m->instantiate(k->name, fmi2CoSimulation, m->guid, uri, &k->cb, visible, fmi2False);
    if (!m->c) {
        snprintf(why, wn, "member %s: fmi2Instantiate failed", m->name);
        return -1;
    }
    return 0;
}

/* the container's start values onto the members */
static fmi2Status apply_starts(Container *k)
{
    for (int i = 0; i < k->n_vars; i++) {
        const Var *v = &k->vars[i];
        if (!v->has_start) continue;
        Member *m = &k->m[v->member];
        fmi2Status st;
        if (v->type == 'R') st = m->set_real(m->c, &v->vr, 1, &v->start);
        else {
            fmi2Integer x = (fmi2Integer)v->start;
            st = v->type == 'I' ? m->set_int(m->c, &v->vr, 1, &x) : m->set_bool(m->c, &v->vr, 1, &x);
        }
        if (st > fmi2Warning) return st;
    }
    return fmi2OK;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging)
{
    char dir[4096], why[5000] = "";
    if (type != fmi2CoSimulation) {
        say(cb, name, fmi2Error, "container '%s': only co-simulation is supported", name ? name : "");
        return NULL;
    }
    if (!cb || !cb->logger || resource_dir(resources, dir, sizeof dir) != 0) {
        say(cb, name, fmi2Error, "container '%s': no resource location", name ? name : "");
        return NULL;
    }
    Container *k = calloc(1, sizeof *k);
    if (!k) return NULL;
    k->cb = *cb;
    k->name = strdup(name ? name : "");
    if (!k->name || read_config(k, dir, why, sizeof why) != 0) goto fail;
    for (int i = 0; i < k->n_members; i++)
        if (load_member(k, &k->m[i], dir, visible, why, sizeof why) != 0) goto fail;
    if (apply_starts(k) > fmi2Warning) {
        snprintf(why, sizeof why, "a member refused a start value (its message says which)");
        goto fail;
    }
    return k;
fail:
    say(cb, name, fmi2Error, "container '%s': %s", name ? name : "", why[0] ? why : "out of memory");
    free_container(k);
    return NULL;
}

#define K ((Container *)c)
#define NEED(c)                                                                                                   \
    do {                                                                                                          \
        if (!(c)) return fmi2Error;                                                                               \
    } while (0)

/* fmi2Error from a member: the member has logged why */
#define EACH(call)                                                                                                \
    do {                                                                                                          \
        fmi2Status worst = fmi2OK;                                                                                \
        for (int i = 0; i < K->n_members; i++) {                                                                  \
            Member *m = &K->m[i];                                                                                 \
            fmi2Status st = call;                                                                                 \
            if (st > worst) worst = st;                                                                           \
            if (st > fmi2Warning) return st;                                                                      \
        }                                                                                                         \
        return worst;                                                                                             \
    } while (0)

void fmi2FreeInstance(fmi2Component c)
{
    if (c) free_container(K);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    NEED(c);
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop)
{
    NEED(c);
    K->time = start;
    EACH(m->setup(m->c, tolDef, tol, start, stopDef, stop));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    NEED(c);
    EACH(m->enter_init(m->c));
}

/* copy the inside connections into member i (from members < limit only, when limit >= 0) */
static fmi2Status pull(Container *k, int i, int limit)
{
    for (int j = 0; j < k->n_links; j++) {
        const Link *l = &k->links[j];
        if (l->dst != i || (limit >= 0 && l->src >= limit)) continue;
        Member *s = &k->m[l->src], *d = &k->m[l->dst];
        fmi2Status st;
        if (l->type == 'R') {
            fmi2Real v;
            st = s->get_real(s->c, &l->src_vr, 1, &v);
            if (st <= fmi2Warning) st = d->set_real(d->c, &l->dst_vr, 1, &v);
        } else if (l->type == 'I') {
            fmi2Integer v;
            st = s->get_int(s->c, &l->src_vr, 1, &v);
            if (st <= fmi2Warning) st = d->set_int(d->c, &l->dst_vr, 1, &v);
        } else {
            fmi2Boolean v;
            st = s->get_bool(s->c, &l->src_vr, 1, &v);
            if (st <= fmi2Warning) st = d->set_bool(d->c, &l->dst_vr, 1, &v);
        }
        if (st > fmi2Warning) return st;
    }
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    NEED(c);
    for (int i = 0; i < K->n_members; i++) {
        fmi2Status st = pull(K, i, i);
        if (st <= fmi2Warning) st = K->m[i].exit_init(K->m[i].c);
        if (st > fmi2Warning) return st;
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    NEED(c);
    for (int i = 0; i < K->n_members; i++) {
        fmi2Status st = pull(K, i, -1);
        if (st <= fmi2Warning) st = K->m[i].do_step(K->m[i].c, t, h, noSetPrior);
        if (st > fmi2Warning) return st;
    }
    K->time = t + h;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    NEED(c);
    EACH(m->terminate(m->c));
}

fmi2Status fmi2Reset(fmi2Component c)
{
    NEED(c);
    K->time = 0.0;
    for (int i = 0; i < K->n_members; i++) {
        fmi2Status st = K->m[i].reset(K->m[i].c);
        if (st > fmi2Warning) return st;
    }
    return apply_starts(K);
}

/* container value reference vr (1..n_vars) -> its member variable; 0 is time */
static const Var *lookup(Container *k, fmi2ValueReference vr, char type, const char *call)
{
    if (vr >= 1 && vr <= (fmi2ValueReference)k->n_vars && k->vars[vr - 1].type == type) return &k->vars[vr - 1];
    say(&k->cb, k->name, fmi2Error, "container '%s' in %s: value reference %u is not a%s variable", k->name, call,
        (unsigned)vr, type == 'R' ? " Real" : type == 'I' ? "n Integer" : " Boolean");
    return NULL;
}

#define ACCESS(Name, T, code, field, getset, CONST)                                                               \
    fmi2Status fmi2##getset##Name(fmi2Component c, const fmi2ValueReference vr[], size_t n, CONST T v[])          \
    {                                                                                                             \
        NEED(c);                                                                                                  \
        if (n > 0 && (!vr || !v)) return fmi2Error;                                                               \
        for (size_t i = 0; i < n; i++) {                                                                          \
            if (code == 'R' && vr[i] == 0 && #getset[0] == 'G') {                                                 \
                ((fmi2Real *)v)[i] = K->time;                                                                     \
                continue;                                                                                         \
            }                                                                                                     \
            const Var *x = lookup(K, vr[i], code, "fmi2" #getset #Name);                                          \
            if (!x) return fmi2Error;                                                                             \
            Member *m = &K->m[x->member];                                                                         \
            fmi2Status st = m->field(m->c, &x->vr, 1, &v[i]);                                                     \
            if (st > fmi2Warning) return st;                                                                      \
        }                                                                                                         \
        return fmi2OK;                                                                                            \
    }
ACCESS(Real, fmi2Real, 'R', get_real, Get, )
ACCESS(Integer, fmi2Integer, 'I', get_int, Get, )
ACCESS(Boolean, fmi2Boolean, 'B', get_bool, Get, )
ACCESS(Real, fmi2Real, 'R', set_real, Set, const)
ACCESS(Integer, fmi2Integer, 'I', set_int, Set, const)
ACCESS(Boolean, fmi2Boolean, 'B', set_bool, Set, const)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    NEED(c);
    return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    NEED(c);
    return n == 0 ? fmi2OK : fmi2Error;
}

/* not offered (the modelDescription does not claim them); the rest: ../fmi2/not_provided.c */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{
    return fmi2Error;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[])
{
    return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{
    return fmi2Error;
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
{
    NEED(c);
    if (s != fmi2LastSuccessfulTime || !v) return fmi2Discard;
    *v = K->time;
    return fmi2OK;
}
