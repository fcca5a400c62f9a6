/*
 * Make an embedded CPython usable before pythonfmu's library starts.
 *
 * In a Python host (fmpy, our orchestrator) libpython's symbols are already
 * global and nothing is done.  In any other host (a C program, a Modelica or
 * Simulink tool that dlopens the FMU with RTLD_LOCAL) pythonfmu's library
 * fails with "undefined symbol: _Py_NoneStruct", so we:
 *   - dlopen the libpython recorded at build time with RTLD_GLOBAL, so that
 *     pythonfmu and numpy's extension modules resolve against it;
 *   - initialise the interpreter with the recorded home (otherwise it derives
 *     one from the host executable and PATH and may pick up another
 *     installation's standard library), ignoring PYTHON* variables of the
 *     host's environment (a tool's own PYTHONHOME/PYTHONPATH would point at
 *     another interpreter) and without the base installation's site-packages,
 *     then add the recorded site-packages with site.addsitedir: sys.path is
 *     then what the build's (virtual-environment) python has, .pth files
 *     included, and a numpy in the base installation cannot shadow the
 *     build's;
 *   - pin this library (RTLD_NODELETE): glibc runs a shared library's atexit
 *     handlers when it is dlclose'd, and a tool that unloads FMUs one by one
 *     would otherwise finalise the interpreter under the FMUs still loaded;
 *   - finalise it from an atexit handler on the initialising thread: pythonfmu
 *     then sees an initialised interpreter and never finalises it itself (its
 *     worker-thread Py_Finalize segfaults with numpy loaded), and never
 *     finalising was seen to crash at exit inside scipy's bundled libgfortran;
 *   - register that handler again after every FMI call, of any of our FMUs,
 *     that may import extension modules (slfm_python_exit_late): exit handlers
 *     run last-registered first, and C++ extension modules (scipy's _uarray)
 *     register destructors of their static Python references when they are
 *     loaded.  Run after those, Py_Finalize frees objects a second time
 *     (valgrind: invalid reads in _uarray's globals_free); run before them,
 *     as in a plain Python process, it is clean.
 *
 * Which interpreter: the environment named by SLFM_PYTHON if it is usable,
 * else the paths in resources/slfm_python.txt (written by the build, editable
 * on a deployment machine):
 *   line 1: libpython path, line 2: PYTHONHOME, lines 3..: site-packages
 * (see "choosing an interpreter" below and docs/interop.md).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <wchar.h>

typedef int py_int_void(void);
typedef void py_void_void(void);
typedef void py_void_int(int);
typedef wchar_t *py_decode(const char *, size_t *);
typedef void py_sethome(const wchar_t *);
typedef int py_runstr(const char *);
typedef void *py_save(void);
typedef void py_restore(void *);

static void *saved_thread;
static pthread_t init_thread;
static py_restore *p_restore;
static py_void_void *p_finalize;

static int owned;     /* the interpreter is ours to finalise */
static int finalized; /* by the first of the registered handlers to run */

static void finalize_at_exit(void)
{
    if (!owned || finalized) return;
    finalized = 1;
    /* Py_Finalize belongs on the thread that initialised; a host that exits
     * from another thread gets the pre-finalisation behaviour instead */
    if (p_restore && p_finalize && pthread_equal(pthread_self(), init_thread)) {
        p_restore(saved_thread);
        p_finalize();
    }
}

/* Called under the loader's lock after calls that may import modules.  Every
 * FMU's loader has its own copy of this file, and only one of them owns the
 * interpreter, so the handler goes through the first libslfm-pythonfmu-exit.so
 * loaded (global symbols), which all copies share. */
void slfm_python_exit_late(void)
{
    static int shared;
    typedef void set_fn(void (*)(void));
    typedef void late_fn(void);
    if (owned && !shared) {
        set_fn *set = (set_fn *)dlsym(RTLD_DEFAULT, "slfm_exit_hook_set");
        if (set) set(finalize_at_exit);
        shared = 1;
    }
    late_fn *late = (late_fn *)dlsym(RTLD_DEFAULT, "slfm_exit_late");
    if (late) late();
    else if (owned && !finalized) atexit(finalize_at_exit); /* an FMU built without the helper */
}

static void chomp(char *s)
{
    size_t n = strlen(s);
    while (n && (s[n - 1] == '\n' || s[n - 1] == '\r')) s[--n] = '\0';
}

/* -- choosing an interpreter --------------------------------------------------
 *
 * Candidates, tried in this order, the first usable one wins:
 *   1. the environment named by SLFM_PYTHON (a virtual environment or an
 *      installation directory, what sys.prefix is there), so that an FMU
 *      runs on another machine without editing its zip;
 *   2. the paths recorded in resources/slfm_python.txt by the build (or by
 *      whoever edited the file).
 * A candidate is checked on the file system before anything is loaded (the
 * first libpython dlopen'ed with RTLD_GLOBAL stays for the life of the
 * process, so it must be the right one): libpython, the standard library
 * under its home, every site-packages directory, and each package that
 * resources/requirements.txt lists.  Every path looked at goes into the
 * report that fmi2Instantiate logs when no candidate is usable. */

#define MAX_SITES 8
#define MAX_PKGS 16

typedef struct {
    char lib[PATH_MAX];
    char home[PATH_MAX];
    char site[MAX_SITES][PATH_MAX];
    int n_site;
} Candidate;

typedef struct {
    char *buf;
    size_t len, cap;
} Report;

static void say(Report *r, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void say(Report *r, const char *fmt, ...)
{
    if (r->len + 1 >= r->cap) return;
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(r->buf + r->len, r->cap - r->len, fmt, ap);
    va_end(ap);
    if (n > 0) r->len = r->len + (size_t)n < r->cap ? r->len + (size_t)n : r->cap - 1;
}

/* A path into p (PATH_MAX bytes); one too long for it becomes "", which no check finds. */
static void join(char *p, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(p, PATH_MAX, fmt, ap);
    va_end(ap);
    if (n < 0 || n >= PATH_MAX) p[0] = '\0';
}

static int is_file(const char *p)
{
    struct stat st;
    return stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

static int is_dir(const char *p)
{
    struct stat st;
    return stat(p, &st) == 0 && S_ISDIR(st.st_mode);
}

static void add_site(Candidate *c, const char *dir)
{
    for (int i = 0; i < c->n_site; i++)
        if (strcmp(c->site[i], dir) == 0) return;
    if (c->n_site < MAX_SITES) snprintf(c->site[c->n_site++], PATH_MAX, "%s", dir);
}

/* "3.11" from the recorded ".../libpython3.11.so.1.0": the version pythonfmu
 * and the packages were built for, so also what SLFM_PYTHON must provide */
static void python_version(const char *lib, char *ver, size_t n)
{
    const char *b = strrchr(lib, '/');
    b = b ? b + 1 : lib;
    snprintf(ver, n, "3.11");
    if (strncmp(b, "libpython", 9) == 0) {
        size_t k = strspn(b + 9, "0123456789.");
        while (k && b[9 + k - 1] == '.') k--;
        if (k && k < n) snprintf(ver, n, "%.*s", (int)k, b + 9);
    }
}

static int read_recorded(const char *cfg, Candidate *c, Report *r)
{
    memset(c, 0, sizeof *c);
    FILE *f = fopen(cfg, "r");
    if (!f) {
        say(r, "\n    cannot be read");
        return -1;
    }
    char line[PATH_MAX];
    int ok = fgets(c->lib, sizeof c->lib, f) && fgets(c->home, sizeof c->home, f);
    chomp(c->lib);
    chomp(c->home);
    while (ok && fgets(line, sizeof line, f)) {
        chomp(line);
        if (*line) add_site(c, line);
    }
    fclose(f);
    if (!ok || !*c->lib || !*c->home) {
        say(r, "\n    expected libpython on line 1 and the Python home on line 2");
        return -1;
    }
    return 0;
}

/* The paths a python of version `ver` in environment `env` would use.  A
 * virtual environment (pyvenv.cfg) takes libpython and the standard library
 * from the installation its "home" line names. */
static int from_environment(const char *env, const char *ver, Candidate *c, Report *r)
{
    memset(c, 0, sizeof *c);
    char cfg[PATH_MAX], line[PATH_MAX], base[PATH_MAX], p[PATH_MAX];
    if (!is_dir(env)) {
        say(r, "\n    %s: not a directory", env);
        return -1;
    }
    snprintf(base, sizeof base, "%s", env);
    int system_site = 1;
    snprintf(cfg, sizeof cfg, "%s/pyvenv.cfg", env);
    FILE *f = fopen(cfg, "r");
    if (f) {
        int have_home = 0;
        system_site = 0;
        while (fgets(line, sizeof line, f)) {
            chomp(line);
            char *eq = strchr(line, '=');
            if (!eq) continue;
            char *v = eq + 1;
            while (*v == ' ' || *v == '\t') v++;
            *eq = '\0';
            for (char *e = eq - 1; e >= line && (*e == ' ' || *e == '\t'); e--) *e = '\0';
            if (strcmp(line, "home") == 0) {
                /* the directory of the base python executable: <prefix>/bin */
                snprintf(base, sizeof base, "%s", v);
                char *slash = strrchr(base, '/');
                if (slash && strcmp(slash, "/bin") == 0) *slash = '\0';
                have_home = 1;
            } else if (strcmp(line, "include-system-site-packages") == 0) {
                system_site = strcmp(v, "true") == 0;
            }
        }
        fclose(f);
        if (!have_home) {
            say(r, "\n    %s: no \"home = ...\" line", cfg);
            return -1;
        }
    }
    static const char *const libs[] = {"%s/lib/libpython%s.so.1.0", "%s/lib/libpython%s.so",
                                       "%s/lib/x86_64-linux-gnu/libpython%s.so.1.0"};
    for (size_t i = 0; i < sizeof libs / sizeof *libs && !*c->lib; i++) {
        join(p, libs[i], base, ver);
        if (is_file(p)) snprintf(c->lib, sizeof c->lib, "%s", p);
        else say(r, "\n    libpython %s: missing", p);
    }
    if (!*c->lib) return -1;
    snprintf(c->home, sizeof c->home, "%s", base);
    join(p, "%s/lib/python%s/site-packages", env, ver);
    add_site(c, p);
    if (system_site && strcmp(env, base) != 0) {
        join(p, "%s/lib/python%s/site-packages", base, ver);
        add_site(c, p);
    }
    if (system_site) {
        /* where Debian's python3 keeps its packages */
        join(p, "%s/lib/python3/dist-packages", base);
        if (is_dir(p)) add_site(c, p);
    }
    return 0;
}

/* The environment SLFM_PYTHON names: a directory as given (without trailing
 * slashes), or, for an interpreter such as <env>/bin/python, that <env>. */
static void environment_dir(const char *value, char *out)
{
    join(out, "%s", value);
    size_t n = strlen(out);
    while (n > 1 && out[n - 1] == '/') out[--n] = '\0';
    struct stat st; /* lstat: a venv's python is a link into an installation found later */
    if (lstat(out, &st) != 0 || S_ISDIR(st.st_mode)) return;
    char *slash = strrchr(out, '/');
    if (!slash) return;
    *slash = '\0';
    slash = strrchr(out, '/');
    if (slash && strcmp(slash, "/bin") == 0 && slash != out) *slash = '\0';
    else join(out, "%s", value); /* not <env>/bin/<file>: reported as not a directory */
}

/* the import names of the packages in requirements.txt ("numpy==2.4.6" -> numpy) */
static int required_packages(const char *resources, char pkgs[MAX_PKGS][64])
{
    char path[PATH_MAX], line[256];
    snprintf(path, sizeof path, "%s/requirements.txt", resources);
    FILE *f = fopen(path, "r");
    if (!f) return 0;
    int n = 0;
    while (n < MAX_PKGS && fgets(line, sizeof line, f)) {
        size_t k = strspn(line, "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-.");
        if (!k) continue;
        snprintf(pkgs[n], 64, "%.*s", (int)(k < 63 ? k : 63), line);
        for (char *q = pkgs[n]; *q; q++)
            if (*q == '-' || *q == '.') *q = '_';
        n++;
    }
    fclose(f);
    return n;
}

static int check(const Candidate *c, const char *ver, char pkgs[MAX_PKGS][64], int n_pkgs, Report *r)
{
    char p[PATH_MAX];
    int ok = 1;
    int lib = is_file(c->lib);
    say(r, "\n    libpython %s: %s", c->lib, lib ? "found" : "missing");
    ok &= lib;
    join(p, "%s/lib/python%s/os.py", c->home, ver);
    if (!is_file(p)) {
        say(r, "\n    standard library %s (home %s): missing", p, c->home);
        ok = 0;
    }
    if (!c->n_site) {
        say(r, "\n    no site-packages directory listed");
        ok = 0;
    }
    for (int i = 0; i < c->n_site; i++) {
        int there = is_dir(c->site[i]);
        say(r, "\n    site-packages %s: %s", c->site[i], there ? "found" : "missing");
        ok &= there;
    }
    for (int k = 0; ok && k < n_pkgs; k++) {
        int found = 0;
        for (int i = 0; i < c->n_site && !found; i++) {
            join(p, "%s/%s/__init__.py", c->site[i], pkgs[k]);
            found = is_file(p);
            join(p, "%s/%s.py", c->site[i], pkgs[k]);
            found = found || is_file(p);
        }
        if (!found) {
            say(r, "\n    package %s: in none of the site-packages above", pkgs[k]);
            ok = 0;
        }
    }
    return ok ? 0 : -1;
}

/* Brings up the interpreter of candidate c.  0: up; -1: libpython did not
 * load (nothing changed, the next candidate may be tried); -2: up, but adding
 * its site-packages failed. */
static int start(const Candidate *c, Report *r)
{
    void *h = dlopen(c->lib, RTLD_NOW | RTLD_GLOBAL);
    if (!h) {
        say(r, "\n    dlopen %s: %s", c->lib, dlerror());
        return -1;
    }
    py_int_void *is_init = (py_int_void *)dlsym(h, "Py_IsInitialized");
    py_void_int *init_ex = (py_void_int *)dlsym(h, "Py_InitializeEx");
    py_decode *decode = (py_decode *)dlsym(h, "Py_DecodeLocale");
    py_sethome *sethome = (py_sethome *)dlsym(h, "Py_SetPythonHome");
    py_runstr *run = (py_runstr *)dlsym(h, "PyRun_SimpleString");
    py_save *save = (py_save *)dlsym(h, "PyEval_SaveThread");
    p_restore = (py_restore *)dlsym(h, "PyEval_RestoreThread");
    p_finalize = (py_void_void *)dlsym(h, "Py_Finalize");
    if (!is_init || !init_ex || !decode || !sethome || !run || !save || !p_restore || !p_finalize) {
        say(r, "\n    %s lacks part of the CPython API", c->lib);
        return -1;
    }
    if (is_init()) return 0;
    static char code[MAX_SITES * (PATH_MAX + 32) + 32];
    snprintf(code, sizeof code, "import sys, site\n");
    for (int i = 0; i < c->n_site; i++) {
        size_t used = strlen(code);
        /* repr-safe enough: paths we write never contain quotes or backslashes */
        snprintf(code + used, sizeof code - used, "site.addsitedir(r'''%s''')\n", c->site[i]);
    }
    /* the legacy flags, read by Py_InitializeEx: the chosen candidate, not the
     * host's environment, says which interpreter and packages the FMU uses */
    int *no_site = (int *)dlsym(h, "Py_NoSiteFlag");
    int *ignore_env = (int *)dlsym(h, "Py_IgnoreEnvironmentFlag");
    if (no_site) *no_site = 1;
    if (ignore_env) *ignore_env = 1;
    static wchar_t *whome; /* must outlive the interpreter */
    whome = decode(c->home, NULL);
    if (!whome) {
        say(r, "\n    cannot decode Python home %s", c->home);
        return -1;
    }
    sethome(whome);
    init_ex(0);
    int bad_path = run(code) != 0;
    saved_thread = save(); /* release the GIL: pythonfmu takes it per call */
    init_thread = pthread_self();
    Dl_info self;
    if (dladdr((void *)&finalize_at_exit, &self) && self.dli_fname)
        dlopen(self.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE);
    owned = 1;
    atexit(finalize_at_exit);
    if (bad_path) {
        /* the interpreter stays up and owned by us; the next instantiate will not retry */
        say(r, "\n    site.addsitedir failed for one of the site-packages above (traceback on stderr)");
        return -2;
    }
    return 0;
}

int slfm_python_boot(const char *resources, char *why, size_t why_len)
{
    static int booted;
    if (why_len) why[0] = '\0';
    if (booted || dlsym(RTLD_DEFAULT, "Py_IsInitialized")) return 0;

    Report r = {why, 0, why_len};
    char cfg[PATH_MAX], ver[16], pkgs[MAX_PKGS][64];
    snprintf(cfg, sizeof cfg, "%s/slfm_python.txt", resources);
    int n_pkgs = required_packages(resources, pkgs);
    static Candidate recorded, named;
    char unread[PATH_MAX + 128] = "";
    Report rr = {unread, 0, sizeof unread};
    int have_recorded = read_recorded(cfg, &recorded, &rr) == 0;
    say(&r, "not a Python host, and no usable Python for this FMU; tried:");
    python_version(have_recorded ? recorded.lib : "", ver, sizeof ver);

    const char *env = getenv("SLFM_PYTHON");
    int n = 0, env_failed = 0;
    if (env && *env) {
        char dir[PATH_MAX];
        environment_dir(env, dir);
        say(&r, "\n  %d. SLFM_PYTHON=%s (for Python %s):", ++n, env, ver);
        if (strcmp(dir, env) != 0) say(&r, "\n    the environment %s", dir);
        if (from_environment(dir, ver, &named, &r) == 0 && check(&named, ver, pkgs, n_pkgs, &r) == 0) {
            int s = start(&named, &r);
            if (s != -1) {
                booted = 1;
                if (s == -2) return -1;
                why[0] = '\0';
                return 0;
            }
        }
        env_failed = 1;
    } else {
        say(&r, " (SLFM_PYTHON is not set)");
    }
    say(&r, "\n  %d. the paths in %s:%s", ++n, cfg, unread);
    if (have_recorded) {
        if (check(&recorded, ver, pkgs, n_pkgs, &r) == 0) {
            int s = start(&recorded, &r);
            if (s != -1) {
                booted = 1;
                if (s == -2) return -1;
                /* usable, but not what was asked for: the loader logs this as a warning */
                if (env_failed)
                    snprintf(why, why_len, "SLFM_PYTHON=%s is not a usable Python %s environment with the "
                             "packages of %s/requirements.txt; using the paths in %s instead", env, ver,
                             resources, cfg);
                else
                    why[0] = '\0';
                return 0;
            }
        }
    }
    say(&r, "\nFix: set SLFM_PYTHON to a Python %s environment with a shared libpython (a venv or an "
            "installation directory) that has the packages of %s/requirements.txt "
            "(<env>/bin/pip install -r %s/requirements.txt), or write that environment's paths into "
            "%s (see docs/interop.md)", ver, resources, resources, cfg);
    return -1;
}
