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
 * The recorded paths live in resources/slfm_python.txt (written by the build,
 * overridable by editing it on a deployment machine):
 *   line 1: libpython path, line 2: PYTHONHOME, lines 3..: extra sys.path entries
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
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

int slfm_python_boot(const char *resources, char *why, size_t why_len)
{
    static int booted;
    if (booted || dlsym(RTLD_DEFAULT, "Py_IsInitialized")) return 0;

    char cfg[PATH_MAX];
    snprintf(cfg, sizeof cfg, "%s/slfm_python.txt", resources);
    FILE *f = fopen(cfg, "r");
    if (!f) {
        snprintf(why, why_len, "not a Python host and no %s to find libpython", cfg);
        return -1;
    }
    char lib[PATH_MAX] = "", home[PATH_MAX] = "", line[PATH_MAX];
    char code[16 * PATH_MAX] = "import sys, site\n";
    if (!fgets(lib, sizeof lib, f) || !fgets(home, sizeof home, f)) {
        fclose(f);
        snprintf(why, why_len, "%s: expected libpython path and home on its first two lines", cfg);
        return -1;
    }
    chomp(lib);
    chomp(home);
    while (fgets(line, sizeof line, f)) {
        chomp(line);
        if (!*line) continue;
        size_t used = strlen(code);
        /* repr-safe enough: paths we write never contain quotes or backslashes */
        snprintf(code + used, sizeof code - used, "site.addsitedir(r'''%s''')\n", line);
    }
    fclose(f);

    void *h = dlopen(lib, RTLD_NOW | RTLD_GLOBAL);
    if (!h) {
        snprintf(why, why_len, "cannot load libpython %s: %s", lib, dlerror());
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
        snprintf(why, why_len, "%s lacks part of the CPython API", lib);
        return -1;
    }
    if (!is_init()) {
        /* the legacy flags, read by Py_InitializeEx: the FMU's file, not the
         * host's environment, says which interpreter and packages it uses */
        int *no_site = (int *)dlsym(h, "Py_NoSiteFlag");
        int *ignore_env = (int *)dlsym(h, "Py_IgnoreEnvironmentFlag");
        if (no_site) *no_site = 1;
        if (ignore_env) *ignore_env = 1;
        static wchar_t *whome; /* must outlive the interpreter */
        whome = decode(home, NULL);
        if (!whome) {
            snprintf(why, why_len, "cannot decode Python home %s", home);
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
            snprintf(why, why_len, "cannot add the site-packages listed in %s (traceback on stderr)", cfg);
            booted = 1;
            return -1;
        }
    }
    booted = 1;
    return 0;
}
