#include "onemode.h"

#include <math.h>

#include "beam.h"

int one_mode(const Physical *p, OneMode *m)
{
    BeamModes md;
    if (beam_modal_model(p, 1, &md) != 0) return -1;
    double a0 = md.a0, a1 = md.a[0], phi1e = md.phi_e[0], w1 = md.omega[0];
    double l = p->l, pb = phi1e / l, D = a0 - pow(a1, 2), kv = p->kappa_2 + p->b_v;
    double *z = m->zeta;
    z[0] = 0.0;
    z[1] = p->kappa_1 / D;
    z[2] = a1 * pow(w1, 2) / (pb * D);
    z[3] = -kv / D;
    z[4] = 2 * a1 * p->xi * w1 / (pb * D);
    z[5] = -a1 * p->kappa_1 * pb / D;
    z[6] = -a0 * pow(w1, 2) / D;
    z[7] = a1 * pb * kv / D;
    z[8] = -2 * a0 * p->xi * w1 / D;
    z[9] = -p->A_f / D;
    z[10] = a1 * pb * p->A_f / D;
    z[11] = (l - a1 * phi1e) / D;
    z[12] = pb * (a0 * phi1e - a1 * l) / D;
    m->a0 = a0;
    m->a1 = a1;
    m->phi1e = phi1e;
    m->omega1 = w1;
    m->l = l;
    m->lambda_v = p->lambda_v;
    return 0;
}

double one_mode_pb(const OneMode *m) { return m->phi1e / m->l; }

double one_mode_gamma_star(const OneMode *m) { return m->l / (m->a1 * m->phi1e); }

double one_mode_K_u(const OneMode *m, double gamma) { return m->zeta[1] + gamma * m->zeta[5]; }

double one_mode_K_cl(const OneMode *m, double gamma)
{
    return -pow(m->omega1, 2) / (1.0 - gamma * m->a1 * one_mode_pb(m));
}
