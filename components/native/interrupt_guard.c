/*
 * Ctrl-C around a call into an FMU's Python code (used by loader.c).
 *
 * In a Python host, SIGINT makes the interpreter raise KeyboardInterrupt at
 * the next bytecode it runs on the main thread, which during an FMI call is
 * the block's code, or pythonfmu's: raised at a method's entry it escapes
 * into pythonfmu, which frees the instance and returns fmi2Fatal; raised
 * during an import in fmi2Instantiate, pythonfmu swallows it.  So on the main
 * thread (the only one Python raises KeyboardInterrupt on) the call runs whole
 * and the interrupt is handed back to the host once it returns:
 *
 *  - before the call, an interrupt the interpreter has noted but not yet
 *    raised (SIGINT arrived in the host's own bytecode just before the call)
 *    is taken out with PyErr_CheckSignals and posted again afterwards with
 *    PyErr_SetInterrupt (PyErr_CheckSignals runs every pending Python signal
 *    handler; an exception other than KeyboardInterrupt from one of them
 *    cannot be carried across the call and is printed as unraisable);
 *  - during the call SIGINT goes to a handler of ours that only notes it, and
 *    afterwards the host's own handler gets it (raise), Python's or not.
 *
 * A Python host then raises KeyboardInterrupt right after the call, exactly
 * as after a call into a native FMU; a C host's SIGINT disposition applies
 * one call later.  Cost: two sigaction calls per FMI call on the main thread.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <signal.h>
#include <string.h>
#include <sys/syscall.h>
#include <unistd.h>

#include "interrupt_guard.h"

typedef int py_int_void(void);
typedef int py_int_obj(void *);
typedef void py_void_void(void);
typedef void py_void_int(int);

static struct {
    int resolved;
    py_int_void *is_initialized, *check_signals, *gil_ensure;
    py_void_int *gil_release;
    py_int_obj *exception_matches;
    py_void_void *clear, *set_interrupt;
    void (*write_unraisable)(void *);
    void **keyboard_interrupt;
} py;

static volatile sig_atomic_t noted;

/* whether this thread is the process's main thread: asked once per thread (a
 * system call), and again in a forked child, whose only thread is its main one */
static __thread int main_thread = -1;

static void forget_thread(void) { main_thread = -1; }

static void register_fork_handler(void) { pthread_atfork(NULL, NULL, forget_thread); }

static void note(int sig)
{
    (void)sig;
    noted = 1;
}

static void resolve(void)
{
    if (py.resolved) return;
    py.is_initialized = (py_int_void *)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    py.check_signals = (py_int_void *)dlsym(RTLD_DEFAULT, "PyErr_CheckSignals");
    py.gil_ensure = (py_int_void *)dlsym(RTLD_DEFAULT, "PyGILState_Ensure");
    py.gil_release = (py_void_int *)dlsym(RTLD_DEFAULT, "PyGILState_Release");
    py.exception_matches = (py_int_obj *)dlsym(RTLD_DEFAULT, "PyErr_ExceptionMatches");
    py.clear = (py_void_void *)dlsym(RTLD_DEFAULT, "PyErr_Clear");
    py.set_interrupt = (py_void_void *)dlsym(RTLD_DEFAULT, "PyErr_SetInterrupt");
    py.keyboard_interrupt = (void **)dlsym(RTLD_DEFAULT, "PyExc_KeyboardInterrupt");
    *(void **)&py.write_unraisable = dlsym(RTLD_DEFAULT, "PyErr_WriteUnraisable");
    /* before the interpreter is there (a C host's first fmi2Instantiate), try again next time */
    py.resolved = py.is_initialized && py.check_signals && py.gil_ensure && py.gil_release &&
                  py.exception_matches && py.clear && py.set_interrupt && py.keyboard_interrupt && py.write_unraisable;
}

void slfm_post_interrupt(void)
{
    resolve();
    if (py.set_interrupt) py.set_interrupt(); /* ignored unless Python handles SIGINT */
}

void slfm_guard_enter(slfm_guard *g)
{
    memset(g, 0, sizeof *g);
    if (main_thread < 0) {
        static pthread_once_t once = PTHREAD_ONCE_INIT;
        pthread_once(&once, register_fork_handler);
        main_thread = syscall(SYS_gettid) == getpid();
    }
    if (!main_thread) return;
    g->active = 1;
    /* our handler first: from here on SIGINT only gets noted, so once the check
     * below has taken out what Python noted before, nothing is left to raise */
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = note;
    sa.sa_flags = SA_RESTART;
    sigemptyset(&sa.sa_mask);
    noted = 0;
    g->installed = sigaction(SIGINT, &sa, &g->old) == 0;
    resolve();
    if (py.resolved && py.is_initialized()) {
        /* held through the call (pythonfmu's own PyGILState_Ensure nests): one
         * acquisition per call, as without the guard */
        g->gil = py.gil_ensure();
        g->holds_gil = 1;
        if (py.check_signals() < 0) {
            g->python_interrupt = py.exception_matches(*py.keyboard_interrupt);
            /* another handler's exception cannot cross the call: printed, not lost silently */
            if (g->python_interrupt) py.clear();
            else py.write_unraisable(NULL);
        }
    }
}

int slfm_guard_leave(slfm_guard *g)
{
    if (!g->active) return 0;
    int got = g->python_interrupt;
    if (g->installed) {
        sigaction(SIGINT, &g->old, NULL);
        if (noted) {
            noted = 0;
            got = 1;
            raise(SIGINT); /* to the host's handler, now back in place */
        }
    }
    if (g->holds_gil) py.gil_release(g->gil);
    if (g->python_interrupt) slfm_post_interrupt();
    return got;
}
