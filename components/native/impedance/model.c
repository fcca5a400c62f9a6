/* Each function mirrors the one of components/impedance/model.py it is named after. */
#include "model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "checks.h"
#include "forcegate.h"
#include "linalg.h"
#include "repr.h"

/* ImpedanceModel.__init__ */
int imp_init(ImpedanceModel *m, double M_d, double B_d, double K_d, double l, double f_gate, char *why,
             size_t why_len)
{
    static const char *const names[] = {"M_d", "B_d", "K_d", "l", "f_gate"};
    const double values[] = {M_d, B_d, K_d, l, f_gate};
    if (check_finite(names, values, 5, why, why_len) != 0 || check_sign("M_d", M_d, " kg", ">", why, why_len) != 0 ||
        check_sign("B_d", B_d, " N.s/m", ">=", why, why_len) != 0 ||
        check_sign("K_d", K_d, " N/m", ">", why, why_len) != 0 || check_sign("l", l, " m", ">", why, why_len) != 0 ||
        check_sign("f_gate", f_gate, " N", ">=", why, why_len) != 0)
        return -1;
    memset(m, 0, sizeof *m);
    m->M_d = M_d, m->B_d = B_d, m->K_d = K_d, m->l = l;
    m->f_gate = f_gate;
    m->A[0][0] = 0.0, m->A[0][1] = 1.0;
    m->A[1][0] = -K_d / M_d, m->A[1][1] = -B_d / M_d;
    m->b[0] = 0.0, m->b[1] = 1.0 / (M_d * l);
    return 0;
}

/* ImpedanceModel._discrete */
static const ImpDisc *discrete(ImpedanceModel *m, double h)
{
    for (int i = 0; i < m->n_disc; i++)
        if (m->disc[i].h == h) return &m->disc[i];
    double aug[9] = {0}, full[9];
    for (int i = 0; i < 2; i++) {
        for (int j = 0; j < 2; j++) aug[i * 3 + j] = m->A[i][j] * h;
        aug[i * 3 + 2] = m->b[i] * h;
    }
    if (linalg_expm(3, aug, full) != 0) return NULL;
    if (m->n_disc > 16) m->n_disc = 0; /* a master with a wildly varying step must not grow this forever */
    ImpDisc *d = &m->disc[m->n_disc++];
    d->h = h;
    for (int i = 0; i < 2; i++) {
        d->E[i][0] = full[i * 3], d->E[i][1] = full[i * 3 + 1];
        d->g[i] = full[i * 3 + 2];
    }
    return d;
}

/* ImpedanceModel.hold */
void imp_hold(ImpedanceModel *m, double f_e) { m->s.f_e = force_gate(f_e, m->f_gate); }

/* ImpedanceModel.step */
int imp_step(ImpedanceModel *m, double h, double f_e, char *why, size_t why_len)
{
    char r[64];
    if (!(h > 0)) {
        repr_double(h, r, sizeof r);
        snprintf(why, why_len, "step size h = %s must be > 0", r);
        return -1;
    }
    m->s.f_e = force_gate(f_e, m->f_gate);
    if (m->s.f_e == 0.0 && m->s.z[0] == 0.0 && m->s.z[1] == 0.0)
        return 0; /* at rest with no force: stays at rest (keeps e exactly 0.0, never -0.0) */
    const ImpDisc *d = discrete(m, h);
    if (!d) {
        repr_double(h, r, sizeof r);
        snprintf(why, why_len, "matrix exponential failed for step size h = %s", r);
        return -1;
    }
    double z0 = m->s.z[0], z1 = m->s.z[1];
    m->s.z[0] = (d->E[0][0] * z0 + d->E[0][1] * z1) + d->g[0] * m->s.f_e;
    m->s.z[1] = (d->E[1][0] * z0 + d->E[1][1] * z1) + d->g[1] * m->s.f_e;
    return 0;
}

double imp_e(const ImpedanceModel *m) { return m->s.z[0]; }
double imp_de(const ImpedanceModel *m) { return m->s.z[1]; }

/* e'' from the ODE at the current state and the force just applied */
double imp_dde(const ImpedanceModel *m)
{
    return (m->s.f_e / m->l - m->B_d * m->s.z[1] - m->K_d * m->s.z[0]) / m->M_d;
}

void imp_reference(const ImpedanceModel *m, double y_d, double dy_d, double ddy_d, double out[3])
{
    out[0] = y_d + imp_e(m), out[1] = dy_d + imp_de(m), out[2] = ddy_d + imp_dde(m);
}
