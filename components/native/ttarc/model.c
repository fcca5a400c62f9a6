/*
 * The TTARC law of components/ttarc/model.py, statement for statement where
 * the order of rounding matters (the build turns off fused multiply-adds):
 * given the same one-mode model the two controllers agree to the last bit
 * (tests/test_native_ttarc.py), and the one-mode models differ only by the
 * rounding of the root finding and the quadrature (docs/native.md, TTARC).
 */
#include "model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "forcegate.h"
#include "repr.h"

const char *const PARAM_NAMES[TT_N_PARAMS] = {"K_u", "c_alpha", "c_dtheta", "c_dalpha", "c_fric", "c_fe", "d"};

static double clip(double x, double lo, double hi) { return fmin(fmax(x, lo), hi); }

/* Python's min(1.0, max(-1.0, x)) and friends, NaN aside */
static double sat(double x) { return fmin(1.0, fmax(-1.0, x)); }

/* 0 if ok; else -1 and why[] = "parameter <name> = <v> <rule>", model.py's form */
static int require(int ok, const char *name, double v, const char *rule, char *why, size_t n)
{
    if (ok) return 0;
    char r[64];
    repr_double(v, r, sizeof r);
    snprintf(why, n, "parameter %s = %s %s", name, r, rule);
    return -1;
}

int gains_check(const Gains *g, char *why, size_t n)
{
    /* the Real fields in their order; the Integer ones are finite by type */
    const char *names[] = {"Gamma", "k1", "k_r", "h_s", "eps", "mu_f", "p_fd", "p_w", "f_dead",
                           "theta_uncertainty", "d_max", "f_adapt"};
    const double vals[] = {g->Gamma, g->k1, g->k_r, g->h_s, g->eps, g->mu_f, g->p_fd, g->p_w, g->f_dead,
                           g->theta_uncertainty, g->d_max, g->f_adapt};
    for (int i = 0; i < 12; i++)
        if (require(isfinite(vals[i]), names[i], vals[i], "is not finite", why, n)) return -1;
    for (int i = 0; i < TT_N_PARAMS; i++)
        if (!isfinite(g->rates[i])) {
            /* model.py names the whole tuple: "(1000.0, nan, ...)" */
            char t[TT_N_PARAMS * 32] = "(", r[64];
            for (int k = 0; k < TT_N_PARAMS; k++) {
                repr_double(g->rates[k], r, sizeof r);
                strncat(t, r, sizeof t - strlen(t) - 1);
                strncat(t, k + 1 < TT_N_PARAMS ? ", " : ")", sizeof t - strlen(t) - 1);
            }
            snprintf(why, n, "parameter rates = %s is not finite", t);
            return -1;
        }
    if (require(g->k1 > 0, "k1", g->k1, "must be > 0", why, n) ||
        require(g->k_r > 0, "k_r", g->k_r, "must be > 0", why, n) ||
        require(g->h_s >= 0, "h_s", g->h_s, "must be >= 0", why, n) ||
        require(g->eps > 0, "eps", g->eps, "must be > 0", why, n) ||
        require(g->mu_f >= 0, "mu_f", g->mu_f, "must be >= 0", why, n) ||
        require(g->p_fd < 0, "p_fd", g->p_fd, "must be < 0 (a stable fast pole)", why, n) ||
        require(g->f_adapt >= 0, "f_adapt", g->f_adapt, "must be >= 0", why, n) ||
        require(g->f_dead >= 0, "f_dead", g->f_dead, "must be >= 0", why, n) ||
        require(g->p_w < 0, "p_w", g->p_w, "must be < 0 (a stable washout pole)", why, n))
        return -1;
    const char *flags[] = {"fast_on",           "adapt_on",          "adapt_ignore_fast", "fast_in_reference",
                           "friction_on_reference", "f_gate_smooth", "f_gate_feedforward"};
    const int fv[] = {g->fast_on,           g->adapt_on,      g->adapt_ignore_fast, g->fast_in_reference,
                      g->friction_on_reference, g->f_gate_smooth, g->f_gate_feedforward};
    for (int i = 0; i < 7; i++)
        if (fv[i] != 0 && fv[i] != 1) {
            snprintf(why, n, "parameter %s = %d must be 0 or 1", flags[i], fv[i]);
            return -1;
        }
    if (require(g->theta_uncertainty >= 0, "theta_uncertainty", g->theta_uncertainty, "must be >= 0", why, n) ||
        require(g->d_max >= 0, "d_max", g->d_max, "must be >= 0", why, n))
        return -1;
    for (int i = 0; i < TT_N_PARAMS; i++) {
        char name[32];
        snprintf(name, sizeof name, "gamma_%s", PARAM_NAMES[i]);
        if (require(g->rates[i] >= 0, name, g->rates[i], "must be >= 0", why, n)) return -1;
    }
    return 0;
}

void nominal_parameters(const OneMode *m, double gamma, double th[TT_N_PARAMS])
{
    const double *z = m->zeta;
    th[0] = z[1] + gamma * z[5];
    th[1] = z[2] + gamma * z[6];
    th[2] = z[3] + gamma * z[7];
    th[3] = z[4] + gamma * z[8];
    th[4] = z[9] + gamma * z[10];
    th[5] = z[11] + gamma * z[12];
    th[6] = 0.0;
}

/* Known bounds of th (the paper's Omega, eq. 8) from the nominal model.  Each
 * zeta_k is uncertain by rel |zeta_k|, so a combined coefficient
 * zeta_a + Gamma zeta_b lies within rel (|zeta_a| + Gamma |zeta_b|) of its
 * nominal value (a bound on its own magnitude would be wrong where the two
 * nearly cancel, as zeta_2 + Gamma zeta_6 does).  K_u is bounded by
 * rel |K_u| and kept on its nominal side of zero, at least K_U_FLOOR |K_u|
 * away, because u divides by K_u^; d has nominal 0 and the bound d_max. */
void parameter_bounds(const OneMode *m, double gamma, double rel, double d_max, double lo[TT_N_PARAMS],
                      double hi[TT_N_PARAMS])
{
    double z[13], nominal[TT_N_PARAMS];
    for (int k = 0; k < 13; k++) z[k] = fabs(m->zeta[k]);
    nominal_parameters(m, gamma, nominal);
    const double spread[TT_N_PARAMS] = {fabs(nominal[IK_U]), z[2] + gamma * z[6], z[3] + gamma * z[7],
                                        z[4] + gamma * z[8], z[9] + gamma * z[10], z[11] + gamma * z[12], 0.0};
    for (int i = 0; i < TT_N_PARAMS; i++) {
        double half = rel * spread[i];
        lo[i] = nominal[i] - half;
        hi[i] = nominal[i] + half;
    }
    lo[ID] = -d_max;
    hi[ID] = d_max;
    double k = nominal[IK_U], floor = K_U_FLOOR * fabs(k);
    if (k > 0) lo[IK_U] = fmax(lo[IK_U], floor);
    else hi[IK_U] = fmin(hi[IK_U], -floor);
}

void fast_gains(double zeta5, double K_u_hat, double K_cl, double p_fd, double *kf1, double *kf2, double *n2)
{
    *n2 = zeta5 / K_u_hat;
    *kf1 = (pow(p_fd, 2) + K_cl) / *n2;
    *kf2 = -2.0 * p_fd / *n2;
}

int ttarc_init(TTARCModel *m, const Physical *p, const Gains *g, char *why, size_t why_len)
{
    OneMode om;
    if (physical_check(p, why, why_len) != 0 || gains_check(g, why, why_len) != 0) return -1;
    if (one_mode(p, &om) != 0) {
        snprintf(why, why_len, "the nominal link has no first mode (no root of the frequency equation)");
        return -1;
    }
    return ttarc_init_one_mode(m, p, g, &om, why, why_len);
}

int ttarc_init_one_mode(TTARCModel *m, const Physical *p, const Gains *g, const OneMode *om, char *why,
                        size_t why_len)
{
    memset(m, 0, sizeof *m);
    if (physical_check(p, why, why_len) != 0 || gains_check(g, why, why_len) != 0) return -1;
    m->p = *p;
    m->g = *g;
    m->m = *om;
    m->gamma_star = one_mode_gamma_star(&m->m);
    if (!(0.0 <= g->Gamma && g->Gamma < m->gamma_star)) {
        char r[64];
        repr_double(g->Gamma, r, sizeof r);
        snprintf(why, why_len,
                 "parameter Gamma = %s is outside [0, Gamma*) with Gamma* = %.6g (one-mode l/(a1 phi_1e) of the "
                 "nominal model): the zero dynamics of y_G would be unstable",
                 r, m->gamma_star);
        return -1;
    }
    nominal_parameters(&m->m, g->Gamma, m->nominal);
    parameter_bounds(&m->m, g->Gamma, g->theta_uncertainty, g->d_max, m->lo, m->hi);
    for (int i = 0; i < TT_N_PARAMS; i++) m->rates[i] = g->rates[i] * g->adapt_on;
    m->zeta5 = m->m.zeta[5];
    m->K_cl = one_mode_K_cl(&m->m, g->Gamma);
    /* alpha'' = K_cl alpha + N2 y_G'' + n_fe f_e on the one-mode model with u eliminated */
    m->n_fe = m->m.zeta[12] - m->zeta5 / m->nominal[IK_U] * m->nominal[5];
    memcpy(m->s.theta_hat, m->nominal, sizeof m->nominal);
    m->s.s_f = 0.0;
    m->s.z = 0.0;
    m->s.v = 0.0;
    /* the small-signal gain of u_s (inside the boundary layer) */
    m->k_s = g->k_r + g->h_s / g->eps;
    memcpy(m->s.out.estimates, m->s.theta_hat, sizeof m->s.theta_hat);
    return 0;
}

void ttarc_fast_gains(const TTARCModel *m, double K_u_hat, double *kf1, double *kf2, double *n2)
{
    fast_gains(m->zeta5, K_u_hat, m->K_cl, m->g.p_fd, kf1, kf2, n2);
}

void ttarc_evaluate(const TTARCModel *m, const TTARCInputs *in, Output *out, double phi[TT_N_PARAMS])
{
    const Gains *g = &m->g;
    const double *th = m->s.theta_hat;
    double k_u = th[IK_U];
    int fast = g->fast_on && g->mu_f > 0;
    double kf1, kf2, n2;
    fast_gains(m->zeta5, k_u, m->K_cl, g->p_fd, &kf1, &kf2, &n2);
    /* the smooth gate of the force, once for its two users: alpha_s and the compensation */
    double f_gated = force_gate(in->f_e, g->f_dead);
    double q_f = 0.0, ddz, ref, dref, ddref, u_f;
    if (g->fast_in_reference) {
        /* the slow loop tracks y_r + z: see model.h and docs/settling.md */
        double w = -g->p_w;
        double c = fast ? g->mu_f * kf2 : 0.0;
        /* the force through a gate: in free motion f_e_hat is noise */
        double f_q = g->f_gate_smooth ? f_gated : copysign(fmax(0.0, fabs(in->f_e) - g->f_dead), in->f_e);
        q_f = c * (in->alpha + (n2 * in->ddy_d + m->n_fe * f_q) / m->K_cl);
        double dz = m->s.v - q_f;
        ddz = -2.0 * w * m->s.v + 2.0 * w * q_f - w * w * m->s.z - c * in->dalpha;
        ref = in->y_r + m->s.z;
        dref = in->dy_r + dz;
        ddref = in->ddy_r + ddz;
        u_f = 0.0;
    } else {
        ddz = 0.0;
        ref = in->y_r;
        dref = in->dy_r;
        ddref = in->ddy_r;
        u_f = fast ? -g->mu_f * (kf1 * in->alpha + kf2 * in->dalpha) : 0.0;
    }
    double y_G = in->theta + g->Gamma * in->alpha;
    double e = y_G - ref;
    double de = in->dtheta + g->Gamma * in->dalpha - dref;
    double s = de + g->k1 * e;
    double dx2eq = ddref - g->k1 * de;
    /* desired compensation: at rest the reference velocity is 0 */
    double fric = tanh(m->p.lambda_v * (g->friction_on_reference ? in->dy_r : in->dtheta));
    double f_c = g->f_gate_feedforward ? f_gated : in->f_e;
    double comp = th[1] * in->alpha + th[2] * in->dtheta + th[3] * in->dalpha + th[4] * fric + th[5] * f_c + th[6];
    double u_s = -g->k_r * s - g->h_s * sat(s / g->eps);
    double u_slow = (-comp + dx2eq - ddz + u_s) / k_u;
    double u_fast = (u_f + ddz) / k_u;
    double u_req = u_slow + u_fast;
    double umax = m->p.u_max;
    double u = fmin(umax, fmax(-umax, u_req));
    out->u = u;
    out->e = y_G - in->y_r;
    out->s = s;
    out->u_slow = u_slow;
    out->u_fast = u_fast;
    out->y_G = y_G;
    out->saturated = u != u_req;
    out->s_adapt = g->adapt_ignore_fast ? s - m->s.s_f : s;
    out->z_f = m->s.z;
    out->q_f = q_f;
    memcpy(out->estimates, th, sizeof out->estimates);
    const double regressor[TT_N_PARAMS] = {u, in->alpha, in->dtheta, in->dalpha, fric, f_c, 1.0};
    memcpy(phi, regressor, sizeof regressor);
}

/* TTARCModel._advance_reference: z' = v - q, v' = -2w v - w^2 z + 2w q over
 * [t, t+h] with q held, exact (closed-form exponential of the double pole);
 * the coefficients are those of TTARCModel._reference_map, which Python makes
 * once per step size (the same operations: the same values) */
static void advance_reference(TTARCModel *m, double h, double q)
{
    double w = -m->g.p_w;
    double E = exp(-w * h);
    double wh = w * h;
    double g1 = (1.0 - E * (1.0 + wh)) / (w * w);
    double i1 = (1.0 - E) / w + w * g1;
    double a_z = 1.0 + wh, b_q = g1 * 2.0 * w, c_z = -w * wh;
    double c_v = 1.0 - wh, d_q = w * w * g1, e_q = h * E * 2.0 * w;
    double z = m->s.z, v = m->s.v;
    m->s.z = E * (a_z * z + h * v) - i1 * q + b_q * q;
    m->s.v = E * (c_z * z + c_v * v) + d_q * q + e_q * q;
}

/* TTARCModel.contact_weight: f_adapt^2/(f_e^2 + f_adapt^2), 1 when f_adapt is 0 */
static double contact_weight(const TTARCModel *m, double f_e)
{
    double fa = m->g.f_adapt;
    if (fa == 0.0) return 1.0;
    double fa2 = fa * fa;
    return fa2 / (f_e * f_e + fa2);
}

/* TTARCModel.adapt; the offset d keeps its rate at any weight */
static void adapt(TTARCModel *m, double h, const double phi[TT_N_PARAMS], double s, double weight)
{
    for (int i = 0; i < TT_N_PARAMS; i++) {
        double c = i == ID ? 1.0 : weight; /* times 1.0: exact */
        m->s.theta_hat[i] = clip(m->s.theta_hat[i] + h * (m->rates[i] * c) * phi[i] * s, m->lo[i], m->hi[i]);
    }
}

int ttarc_step(TTARCModel *m, double h, const TTARCInputs *in, char *why, size_t why_len)
{
    if (!(h > 0 && isfinite(h))) {
        char r[64];
        repr_double(h, r, sizeof r);
        snprintf(why, why_len, "step size h = %s must be > 0", r);
        return -1;
    }
    Output out;
    double phi[TT_N_PARAMS];
    ttarc_evaluate(m, in, &out, phi);
    /* While the voltage saturates, s grows for want of authority, not from
     * parameter error: adapting then would only wind the estimates up. */
    if (!out.saturated) adapt(m, h, phi, out.s_adapt, contact_weight(m, in->f_e));
    if (m->g.fast_in_reference) {
        advance_reference(m, h, out.q_f);
    } else {
        /* s_f' = -k_s s_f + u_f, exact for u_f held over the step: the part of s
         * the fast loop causes through the slow loop */
        double k_s = m->k_s;
        double decay = exp(-k_s * h);
        m->s.s_f = decay * m->s.s_f + (1.0 - decay) / k_s * out.u_fast * out.estimates[IK_U];
    }
    m->s.out = out;
    return 0;
}
