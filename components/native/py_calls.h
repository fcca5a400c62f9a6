/* The per-step FMI calls made straight into the block's Python object: see py_calls.c. */
#ifndef SLFM_PY_CALLS_H
#define SLFM_PY_CALLS_H

#include <stddef.h>

/* one queued message of the block (pythonfmu's LogMsg): category NULL when it has none */
typedef void slfm_py_log(void *ctx, int status, const char *category, const char *message);

/* The calls return 0 when the method returned normally (what it flagged is the
 * loader's business), -1 when it raised or returned something unusable: then
 * ``why`` says what, and no value was written. */
int slfm_py_available(void);
/* ``self`` (borrowed) for a caller that holds the GIL of this interpreter (its
 * PyGILState_Ensure at ``host_gil_ensure``), else NULL */
void *slfm_py_for_host(void *self, const void *host_gil_ensure);
int slfm_py_get_real(void *self, void *log_queue, const unsigned int *vr, size_t n, double *v, slfm_py_log *log,
                     void *ctx, char *why, size_t why_len);
int slfm_py_set_real(void *self, void *log_queue, const unsigned int *vr, size_t n, const double *v,
                     slfm_py_log *log, void *ctx, char *why, size_t why_len);
/* *ok: what do_step returned (true: the step was taken) */
int slfm_py_do_step(void *self, void *log_queue, double t, double h, int *ok, slfm_py_log *log, void *ctx,
                    char *why, size_t why_len);

#endif
