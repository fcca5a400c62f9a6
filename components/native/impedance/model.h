/*
 * components/impedance/model.py in C: the Cartesian impedance filter
 * M_d l e'' + B_d l e' + K_d l e = f_e on the deviation e = y_r - y_d, its
 * state [e, e'] propagated exactly under a zero-order-hold f_e.
 */
#ifndef SLFM_IMPEDANCE_MODEL_H
#define SLFM_IMPEDANCE_MODEL_H

#include <stddef.h>

#define IMP_MAX_DISC 17 /* the Python model clears its cache beyond 16 step sizes */

/* what changes while stepping: z = [e, e'] and the force just applied */
typedef struct {
    double z[2];
    double f_e;
} ImpState;

/* the discretisation for one step size h: z <- E z + g f_e */
typedef struct {
    double h;
    double E[2][2], g[2];
} ImpDisc;

typedef struct {
    double M_d, B_d, K_d, l;
    double f_gate; /* the filter sees f^3/(f^2 + f_gate^2) (common/forcegate.h); 0: f_e itself */
    double A[2][2], b[2]; /* z' = A z + b f_e */
    ImpDisc disc[IMP_MAX_DISC];
    int n_disc;
    ImpState s;
} ImpedanceModel;

/* ImpedanceModel.__init__: 0, or -1 with why[] in the Python words */
int imp_init(ImpedanceModel *m, double M_d, double B_d, double K_d, double l, double f_gate, char *why,
             size_t why_len);
/* ImpedanceModel.hold: the (gated) force held over the next step, without stepping */
void imp_hold(ImpedanceModel *m, double f_e);
/* ImpedanceModel.step: advance [e, e'] by h > 0 with f_e (gated) held; -1 with why[] on failure */
int imp_step(ImpedanceModel *m, double h, double f_e, char *why, size_t why_len);
double imp_e(const ImpedanceModel *m);
double imp_de(const ImpedanceModel *m);
double imp_dde(const ImpedanceModel *m);
/* (y_r, dy_r, ddy_r) */
void imp_reference(const ImpedanceModel *m, double y_d, double dy_d, double ddy_d, double out[3]);

#endif
