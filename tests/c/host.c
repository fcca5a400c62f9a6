/*
 * A minimal FMI 2.0 co-simulation master in C, standing in for a Modelica or
 * Simulink tool: each FMU's binary is dlopen'ed with RTLD_LOCAL, nothing is
 * preloaded and nothing is read from the environment.
 *
 * It reads a script (one command per line, '#' starts a comment):
 *
 *   fmu NAME DIR MODEL_ID GUID     load DIR/binaries/linux64/MODEL_ID.so (built for Windows:
 *                                  DIR/binaries/win64/MODEL_ID.dll), instantiate,
 *                                  fmi2SetupExperiment(t0 = 0), fmi2EnterInitializationMode
 *   real NAME VR VALUE             fmi2SetReal in initialization mode
 *   int NAME VR VALUE              fmi2SetInteger in initialization mode
 *   pd NAME VR_THETA VR_DTHETA VR_U KP KD REF
 *                                  the controller: before every step,
 *                                  u = -KP*(theta - REF) - KD*dtheta from NAME's outputs
 *   wave NAME VR BASE AMP PERIOD   before every step, NAME.VR = BASE + AMP * tri(t / PERIOD),
 *                                  tri a triangle wave 0 -> 1 -> 0 (no libm: the same
 *                                  inputs on every platform)
 *   link SRC VR_OUT DST VR_IN      before every step, DST.VR_IN = SRC.VR_OUT
 *   record NAME VR                 a CSV column, sampled after every step
 *   unload each|last               how to shut down after the run: "last" (default)
 *                                  terminates and frees every instance, then unloads every
 *                                  library; "each" unloads each library right after its
 *                                  instance is freed, as tools that manage FMUs one by one do
 *   run H N CSV                    fmi2ExitInitializationMode for all, N steps of H,
 *                                  then fmi2Terminate, fmi2FreeInstance, dlclose for all
 *
 * Every FMI status is printed to stdout as "status <call> <name> <code>", so a
 * test can check for fmi2Error (3).  The exit status is 0 whenever the host
 * got through freeing every instance; a non-zero status means the host itself
 * failed (bad script, missing binary).
 */
#define _GNU_SOURCE
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifdef _WIN32
#define WIN32_LEAN_AND_MEAN /* no winsock: its bind() */
#include <windows.h>
#define PLATFORM "win64"
#define LIB_SUFFIX ".dll"
#define URI_PREFIX "file:///" /* DIR is C:/... */
static void *lib_open(const char *path) { return (void *)LoadLibraryA(path); }
static void *lib_sym(void *lib, const char *sym) { return (void *)GetProcAddress((HMODULE)lib, sym); }
static void lib_close(void *lib) { FreeLibrary((HMODULE)lib); }
static const char *lib_error(void)
{
    static char text[64];
    snprintf(text, sizeof text, "Windows error %lu", (unsigned long)GetLastError());
    return text;
}
#else
#include <dlfcn.h>
#define PLATFORM "linux64"
#define LIB_SUFFIX ".so"
#define URI_PREFIX "file://"
static void *lib_open(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *lib_sym(void *lib, const char *sym) { return dlsym(lib, sym); }
static void lib_close(void *lib) { dlclose(lib); }
static const char *lib_error(void) { return dlerror(); }
#endif

#define MAX_FMUS 8
#define MAX_COLS 128
#define MAX_LINKS 64

typedef struct {
    char name[64];
    void *lib;
    fmi2Component c;
    int ok; /* every call so far returned fmi2OK/fmi2Warning */
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2GetRealTYPE *GetReal;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2DoStepTYPE *DoStep;
    fmi2InstantiateTYPE *Instantiate;
} Fmu;

static Fmu fmus[MAX_FMUS];
static int n_fmus;
static struct { int fmu; fmi2ValueReference vr; } cols[MAX_COLS];
static int n_cols;
static struct { int src, dst; fmi2ValueReference out, in; } links[MAX_LINKS];
static int n_links;
static int unload_each;
static struct { int on, fmu; fmi2ValueReference th, dth, u; double kp, kd, ref; } pd;
#define MAX_WAVES 64
static struct { int fmu; fmi2ValueReference vr; double base, amp, period; } waves[MAX_WAVES];
static int n_waves;

static double triangle(double x)
{
    double f = x - (double)(long)x; /* x >= 0 */
    return f < 0.5 ? 2.0 * f : 2.0 - 2.0 * f;
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status s, fmi2String cat,
                   fmi2String msg, ...)
{
    va_list ap;
    va_start(ap, msg);
    /* a NULL is shown, not dereferenced: tests check that no FMU sends one */
    fprintf(stderr, "[%s %d %s] ", name ? name : "<NULL>", (int)s, cat ? cat : "<NULL>");
    vfprintf(stderr, msg ? msg : "<NULL>", ap);
    fputc('\n', stderr);
    va_end(ap);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static int find(const char *name)
{
    for (int i = 0; i < n_fmus; i++)
        if (strcmp(fmus[i].name, name) == 0) return i;
    fprintf(stderr, "host: unknown FMU %s\n", name);
    exit(2);
}

static void status(const char *call, Fmu *f, fmi2Status s)
{
    printf("status %s %s %d\n", call, f->name, (int)s);
    if (s > fmi2Warning) f->ok = 0;
}

static void *bind(void *lib, const char *sym)
{
    void *p = lib_sym(lib, sym);
    if (!p) {
        fprintf(stderr, "host: %s missing\n", sym);
        exit(2);
    }
    return p;
}

static void load(const char *name, const char *dir, const char *id, const char *guid)
{
    if (n_fmus == MAX_FMUS) exit(2);
    Fmu *f = &fmus[n_fmus++];
    snprintf(f->name, sizeof f->name, "%s", name);
    char path[4096], uri[4096];
    snprintf(path, sizeof path, "%s/binaries/" PLATFORM "/%s" LIB_SUFFIX, dir, id);
    f->lib = lib_open(path);
    if (!f->lib) {
        fprintf(stderr, "host: loading %s: %s\n", path, lib_error());
        exit(2);
    }
#define B(fn) f->fn = (fmi2##fn##TYPE *)bind(f->lib, "fmi2" #fn);
    B(Instantiate) B(FreeInstance) B(SetupExperiment) B(EnterInitializationMode)
    B(ExitInitializationMode) B(Terminate) B(GetReal) B(SetReal) B(SetInteger) B(DoStep)
#undef B
    snprintf(uri, sizeof uri, URI_PREFIX "%s/resources", dir);
    f->ok = 1;
    f->c = f->Instantiate(name, fmi2CoSimulation, guid, uri, &callbacks, fmi2False, fmi2False);
    printf("status instantiate %s %d\n", name, f->c ? 0 : 4);
    if (!f->c) {
        f->ok = 0;
        return;
    }
    status("setup", f, f->SetupExperiment(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    status("enter_init", f, f->EnterInitializationMode(f->c));
}

static double get(int i, fmi2ValueReference vr)
{
    double v = 0.0;
    if (fmus[i].GetReal(fmus[i].c, &vr, 1, &v) > fmi2Warning) {
        printf("status get %s 3\n", fmus[i].name);
        fmus[i].ok = 0;
    }
    return v;
}

static void set(int i, fmi2ValueReference vr, double v)
{
    fmi2Status s = fmus[i].SetReal(fmus[i].c, &vr, 1, &v);
    if (s > fmi2Warning) status("set", &fmus[i], s);
}

static void run(double h, long n, const char *csv)
{
    int ok = 1;
    for (int i = 0; i < n_fmus; i++) {
        if (!fmus[i].c) { ok = 0; continue; }
        if (fmus[i].ok) status("exit_init", &fmus[i], fmus[i].ExitInitializationMode(fmus[i].c));
        ok = ok && fmus[i].ok;
    }
    FILE *out = fopen(csv, "w");
    if (!out) exit(2);
    for (long k = 0; ok && k < n; k++) {
        /* communication points t_k = k*h, never accumulated */
        double t = (double)k * h;
        if (pd.on) {
            double th = get(pd.fmu, pd.th), dth = get(pd.fmu, pd.dth);
            set(pd.fmu, pd.u, -pd.kp * (th - pd.ref) - pd.kd * dth);
        }
        for (int j = 0; j < n_waves; j++)
            set(waves[j].fmu, waves[j].vr, waves[j].base + waves[j].amp * triangle(t / waves[j].period));
        /* all links read before any is written: every FMU sees outputs at t_k */
        double vals[MAX_LINKS];
        for (int j = 0; j < n_links; j++) vals[j] = get(links[j].src, links[j].out);
        for (int j = 0; j < n_links; j++) set(links[j].dst, links[j].in, vals[j]);
        for (int i = 0; i < n_fmus; i++) {
            fmi2Status s = fmus[i].DoStep(fmus[i].c, t, h, fmi2True);
            if (s > fmi2Warning) {
                status("do_step", &fmus[i], s);
                ok = 0;
            }
        }
        if (!ok) break;
        fprintf(out, "%.17g", (double)(k + 1) * h);
        for (int j = 0; j < n_cols; j++) fprintf(out, ",%.17g", get(cols[j].fmu, cols[j].vr));
        fputc('\n', out);
        for (int i = 0; i < n_fmus; i++) ok = ok && fmus[i].ok;
    }
    fclose(out);
    for (int i = 0; i < n_fmus; i++) {
        if (!fmus[i].c) continue;
        status("terminate", &fmus[i], fmus[i].Terminate(fmus[i].c));
        fmus[i].FreeInstance(fmus[i].c);
        printf("status free %s 0\n", fmus[i].name);
        fmus[i].c = NULL;
        if (unload_each) {
            lib_close(fmus[i].lib);
            fmus[i].lib = NULL;
        }
    }
    /* a tool unloads the FMUs before it exits, and so do we */
    for (int i = 0; i < n_fmus; i++) {
        if (fmus[i].lib) lib_close(fmus[i].lib);
        fmus[i].lib = NULL;
    }
    fflush(stdout);
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: %s SCRIPT\n", argv[0]);
        return 2;
    }
    FILE *f = fopen(argv[1], "r");
    if (!f) return 2;
    char line[8192];
    while (fgets(line, sizeof line, f)) {
        char a[4096], b[4096], c[4096], d[4096];
        char *hash = strchr(line, '#');
        if (hash) *hash = '\0';
        char cmd[32] = "";
        if (sscanf(line, "%31s", cmd) != 1) continue;
        const char *rest = line + strspn(line, " \t") + strlen(cmd);
        unsigned vr, vr2, vr3;
        double x, y, z;
        int iv;
        if (!strcmp(cmd, "fmu") && sscanf(rest, "%63s %4095s %4095s %4095s", a, b, c, d) == 4) {
            load(a, b, c, d);
        } else if (!strcmp(cmd, "real") && sscanf(rest, "%63s %u %lf", a, &vr, &x) == 3) {
            int i = find(a);
            fmi2ValueReference r = vr;
            if (fmus[i].c) status("set_real", &fmus[i], fmus[i].SetReal(fmus[i].c, &r, 1, &x));
        } else if (!strcmp(cmd, "int") && sscanf(rest, "%63s %u %d", a, &vr, &iv) == 3) {
            int i = find(a);
            fmi2ValueReference r = vr;
            fmi2Integer v = iv;
            if (fmus[i].c) status("set_int", &fmus[i], fmus[i].SetInteger(fmus[i].c, &r, 1, &v));
        } else if (!strcmp(cmd, "pd") &&
                   sscanf(rest, "%63s %u %u %u %lf %lf %lf", a, &vr, &vr2, &vr3, &x, &y, &z) == 7) {
            pd.on = 1;
            pd.fmu = find(a);
            pd.th = vr, pd.dth = vr2, pd.u = vr3;
            pd.kp = x, pd.kd = y, pd.ref = z;
        } else if (!strcmp(cmd, "wave") &&
                   sscanf(rest, "%63s %u %lf %lf %lf", a, &vr, &x, &y, &z) == 5 && z > 0.0) {
            if (n_waves == MAX_WAVES) return 2;
            waves[n_waves].fmu = find(a), waves[n_waves].vr = vr;
            waves[n_waves].base = x, waves[n_waves].amp = y, waves[n_waves].period = z;
            n_waves++;
        } else if (!strcmp(cmd, "link") && sscanf(rest, "%63s %u %63s %u", a, &vr, b, &vr2) == 4) {
            if (n_links == MAX_LINKS) return 2;
            links[n_links].src = find(a), links[n_links].out = vr;
            links[n_links].dst = find(b), links[n_links].in = vr2;
            n_links++;
        } else if (!strcmp(cmd, "record") && sscanf(rest, "%63s %u", a, &vr) == 2) {
            if (n_cols == MAX_COLS) return 2;
            cols[n_cols].fmu = find(a), cols[n_cols].vr = vr;
            n_cols++;
        } else if (!strcmp(cmd, "unload") && sscanf(rest, "%63s", a) == 1) {
            unload_each = !strcmp(a, "each");
        } else if (!strcmp(cmd, "run") && sscanf(rest, "%lf %u %4095s", &x, &vr, a) == 3) {
            run(x, (long)vr, a);
        } else {
            fprintf(stderr, "host: bad line: %s", line);
            return 2;
        }
    }
    fclose(f);
    return 0;
}
