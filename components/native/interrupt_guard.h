/* Ctrl-C around a call into an FMU's Python code: see interrupt_guard.c. */
#ifndef SLFM_INTERRUPT_GUARD_H
#define SLFM_INTERRUPT_GUARD_H

#include <signal.h>

typedef struct {
    int active;           /* on the main thread */
    int installed;        /* our SIGINT handler is in place */
    int python_interrupt; /* Python had an interrupt pending at entry */
    int holds_gil, gil;   /* the GIL, taken at entry (PyGILState_STATE) */
    struct sigaction old;
} slfm_guard;

void slfm_guard_enter(slfm_guard *g);
/* restores the host's handler and hands it what arrived; nonzero if anything did */
int slfm_guard_leave(slfm_guard *g);
/* as if SIGINT had arrived, for the Python host */
void slfm_post_interrupt(void);

#endif
