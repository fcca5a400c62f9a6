/*
 * Two-time-scale adaptive robust controller (TTARC), the inner loop of the
 * compliance scheme: components/ttarc/model.py in C, with the same names,
 * equations and discretisation, so that the two controllers agree to
 * rounding.  The derivation, in model.py's words (docs/blocks.md, TTARC):
 *
 * The law, in unscaled time, with the one-mode model of common/onemode.h:
 *
 *     y_G  = theta + Gamma alpha                       (redefined output)
 *     e    = y_G - y_r,   e' = theta' + Gamma alpha' - y_r'
 *     s    = e' + k1 e,   x2eq' = y_r'' - k1 e'
 *     u    = (1/K_u^) (-phi_a^T th_a^ + x2eq' + u_s + u_f)
 *     u_s  = -k_r s - h_s sat(s/eps)
 *     u_f  = -mu_f (K_f1 alpha + K_f2 alpha'),  K_f2 = -2 p_fd/N2,
 *            K_f1 = (p_fd^2 + K_cl)/N2,  N2 = zeta5/K_u^
 *
 * Estimated parameters (PARAM_NAMES) and their regressor phi:
 *
 *     th  = [K_u, c_alpha, c_dtheta, c_dalpha, c_fric, c_fe, d]
 *     phi = [u, alpha, theta', alpha', tanh(lambda_v theta'), f_e, 1]
 *     y_G'' = phi^T th  (+ what the one-mode model misses)
 *
 * Sign of the adaptation: writing K_u u = K_u^ u - (K_u^ - K_u) u and
 * substituting u,
 *
 *     s' = y_G'' - x2eq' = u_s + u_f - phi^T th~ + d~,     th~ = th^ - th.
 *
 * With V = s^2/2 + th~^T G^-1 th~/2 and th~' = th^' (th constant),
 * V' = s (u_s + u_f + d~) - th~^T (phi s - G^-1 th^'), so th^' = +G phi s
 * removes the parameter error from V' (the paper's eq. 9 with its own
 * th~ = th^ - th).  An underestimated d makes s drift positive, and
 * d^' = g_d s > 0 raises the estimate.
 *
 * Discrete form: the controller is evaluated once per communication step.
 * tt_step computes u_k from the inputs of t_k and the estimates th^_k, holds
 * it over [t_k, t_k + h], and then advances the estimates by explicit Euler,
 * th^_{k+1} = clip(th^_k + h G phi_k s_k, lo, hi): clipping after the update
 * is the discrete counterpart of the projection (10) and keeps every estimate
 * inside its bounds at every step, however large h G phi s.
 *
 * The fast feedback u_f enters s' like a disturbance, and a gradient law fed
 * with s learns to cancel it.  With adapt_ignore_fast = 1 the law integrates
 * s - s_f instead, s_f' = -k_s s_f + u_f being the response of s to u_f
 * through the slow loop (k_s = k_r + h_s/eps, the small-signal gain of u_s);
 * the Lyapunov argument holds unchanged for s - s_f.
 *
 * The new default design (issue 16, docs/settling.md), each switch 0 giving
 * the paper's form: fast_in_reference, the fast loop shapes the slow loop's
 * reference y_r + z, z'' + 2w z' + w^2 z = -c eta', c = mu_f K_f2, w = -p_w,
 * eta = alpha - alpha_s, alpha_s = -(N2 y_d'' + n_fe f_q)/K_cl (f_q: f_e
 * through the smooth gate f^3/(f^2 + f_dead^2), f_gate_smooth, or outside the
 * dead zone f_dead), kept as z and v = z' + c eta; f_gate_feedforward, the
 * model compensation c_fe f_e on the gated force; f_adapt, the free arm's
 * model (every estimate but d) adapting at f_adapt^2/(f_e^2 + f_adapt^2) of
 * its rate, so that it does not learn the wall in contact; and
 * friction_on_reference (default 0), the friction compensation and its
 * regressor on tanh(lambda_v y_r').
 */
#ifndef SLFM_TTARC_MODEL_H
#define SLFM_TTARC_MODEL_H

#include <stddef.h>

#include "onemode.h"
#include "physical.h"

/* PARAM_NAMES: K_u, c_alpha, c_dtheta, c_dalpha, c_fric, c_fe, d */
#define TT_N_PARAMS 7
#define IK_U 0
#define ID 6
extern const char *const PARAM_NAMES[TT_N_PARAMS];

/* K_u^ stays on the nominal side of zero and never closer to it than this
 * share of the nominal value: u divides by it */
#define K_U_FLOOR 0.1

/* Gains: the controller parameters, in model.py's order */
typedef struct {
    double Gamma, k1, k_r, h_s, eps, mu_f, p_fd;
    int fast_on, adapt_on;
    double theta_uncertainty, d_max;
    double rates[TT_N_PARAMS]; /* one adaptation rate per PARAM_NAMES entry; 0 freezes it */
    int adapt_ignore_fast;
    int fast_in_reference;
    double p_w, f_dead;
    int friction_on_reference;
    int f_gate_smooth, f_gate_feedforward;
    double f_adapt; /* in contact the estimates but d adapt at f_adapt^2/(f_e^2 + f_adapt^2) of their rate */
} Gains;

/* Output */
typedef struct {
    double u, e, s, u_slow, u_fast, y_G;
    int saturated;
    double s_adapt;
    double z_f, q_f;
    double estimates[TT_N_PARAMS];
} Output;

/* what changes while stepping: an FMU state is these bytes */
typedef struct {
    double theta_hat[TT_N_PARAMS];
    double s_f;
    double z, v; /* reference correction of the fast loop, and z' + c eta */
    Output out;
} TTARCState;

/* TTARCModel */
typedef struct {
    Physical p;
    Gains g;
    OneMode m;
    double gamma_star;
    double nominal[TT_N_PARAMS], lo[TT_N_PARAMS], hi[TT_N_PARAMS], rates[TT_N_PARAMS];
    double zeta5, K_cl, n_fe, k_s;
    TTARCState s;
} TTARCModel;

/* the inputs of evaluate and step, in their order */
typedef struct {
    double y_r, dy_r, ddy_r, theta, dtheta, alpha, dalpha, f_e;
    double ddy_d; /* desired acceleration before the impedance filter */
} TTARCInputs;

/* Gains.check: 0, or -1 with why[] in model.py's words */
int gains_check(const Gains *g, char *why, size_t n);

/* nominal_parameters and parameter_bounds */
void nominal_parameters(const OneMode *m, double gamma, double th[TT_N_PARAMS]);
void parameter_bounds(const OneMode *m, double gamma, double rel, double d_max, double lo[TT_N_PARAMS],
                      double hi[TT_N_PARAMS]);

/* fast_gains: (K_f1, K_f2, N2) placing both poles of the fast subsystem at p_fd */
void fast_gains(double zeta5, double K_u_hat, double K_cl, double p_fd, double *kf1, double *kf2, double *n2);

/* TTARCModel(p, gains): checks p and the gains, then Gamma against the
 * one-mode Gamma*; 0, or -1 with why[] in model.py's words */
int ttarc_init(TTARCModel *m, const Physical *p, const Gains *g, char *why, size_t why_len);

/* the same for a given one-mode model om of p (the tests give it Python's,
 * bit for bit, to compare the laws without the modal model's rounding) */
int ttarc_init_one_mode(TTARCModel *m, const Physical *p, const Gains *g, const OneMode *om, char *why,
                        size_t why_len);

/* TTARCModel.evaluate: the law at one instant; changes nothing */
void ttarc_evaluate(const TTARCModel *m, const TTARCInputs *in, Output *out, double phi[TT_N_PARAMS]);

/* TTARCModel.step: u for [t, t+h] from the inputs at t (in m->s.out), then
 * one Euler step of the projected adaptation; -1 with why[] if h is bad */
int ttarc_step(TTARCModel *m, double h, const TTARCInputs *in, char *why, size_t why_len);

/* TTARCModel.fast_gains at the estimate K_u_hat */
void ttarc_fast_gains(const TTARCModel *m, double K_u_hat, double *kf1, double *kf2, double *n2);

#endif
