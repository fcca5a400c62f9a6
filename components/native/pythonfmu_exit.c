/*
 * binaries/<platform>/libslfm-pythonfmu-exit.so: a replacement for
 * pythonfmu 0.7.0's finalizePythonInterpreter(), loaded with RTLD_GLOBAL by
 * loader.c before pythonfmu's library so that the library's call to it
 * (through its PLT, from an __attribute__((destructor)) run at exit) binds
 * here.
 *
 * The original does `pyState = nullptr` on a static std::shared_ptr that the
 * C++ runtime has already destroyed by then (static destructors run from
 * exit()'s handler list, before the ELF destructors): it decrements a
 * reference count inside freed memory and can release it a second time.
 * valgrind shows the invalid access in every host; it was seen as
 * "corrupted double-linked list" at the exit of a pytest process.
 *
 * Doing nothing loses nothing for our FMUs: pythonfmu only finalises an
 * interpreter it initialised itself, and ours never does (python_boot.c
 * initialises it first, or the host is a Python process).
 */
#include <stdlib.h>

#define EXPORT __attribute__((visibility("default")))

EXPORT void finalizePythonInterpreter(void) {}

/*
 * Its second use: being global, the first copy loaded is the one every FMU's
 * loader finds by name, so it is where the loader that initialised the
 * interpreter leaves its finalisation handler, and where every other FMU's
 * loader re-registers that handler after a call that may have imported
 * modules (python_boot.c says why the registration has to come late).
 */
static void (*exit_hook)(void);

EXPORT void slfm_exit_hook_set(void (*fn)(void))
{
    if (!exit_hook) exit_hook = fn;
}

EXPORT void slfm_exit_late(void)
{
    if (exit_hook) atexit(exit_hook);
}
