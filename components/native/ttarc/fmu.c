/*
 * The native TTARC's facade over the shared FMI layer (components/native/fmi2,
 * contract in block.h): the variables of the generated vars.h onto the model,
 * as components/ttarc/fmu.py does.
 *
 * Timing: at fmi2DoStep(t, h) the law is evaluated on the inputs as they are
 * at that call, u is published for the plant to hold over [t, t+h], and the
 * estimates then advance by one Euler step.
 */
#include <stdio.h>

#include "block.h"
#include "model.h"
#include "repr.h"
#include "vars.h"
#include "zeros.h"

const size_t BLOCK_MODEL_SIZE = sizeof(TTARCModel);

static TTARCInputs read_inputs(const double *r)
{
    return (TTARCInputs){r[VR_y_r], r[VR_dy_r], r[VR_ddy_r], r[VR_theta], r[VR_dtheta], r[VR_alpha], r[VR_dalpha],
                         r[VR_f_e], r[VR_ddy_d]};
}

static void publish(const TTARCModel *m, const Output *o, BlockValues v)
{
    double *r = v.r;
    r[VR_u] = o->u;
    r[VR_e_r] = o->e;
    r[VR_s_r] = o->s;
    r[VR_u_slow] = o->u_slow;
    r[VR_u_fast] = o->u_fast;
    r[VR_y_G] = o->y_G;
    r[VR_s_adapt] = o->s_adapt;
    r[VR_z_f] = o->z_f;
    v.i[VR_saturated] = o->saturated;
    r[VR_K_u_hat] = o->estimates[0];
    r[VR_c_alpha_hat] = o->estimates[1];
    r[VR_c_dtheta_hat] = o->estimates[2];
    r[VR_c_dalpha_hat] = o->estimates[3];
    r[VR_c_fric_hat] = o->estimates[4];
    r[VR_c_fe_hat] = o->estimates[5];
    r[VR_d_hat] = o->estimates[6];
    double n2;
    ttarc_fast_gains(m, o->estimates[IK_U], &r[VR_K_f1], &r[VR_K_f2], &n2);
}

/* The one-mode Gamma* overstates the limit: with the beam's second mode a
 * zero pair of u -> y_G crosses into the right half plane earlier (0.72
 * against 0.88 for the default link).  A Gamma between the two is accepted,
 * as the paper's model allows it, with a warning. */
static BlockStatus check_n_mode_zeros(const TTARCModel *m, BlockValues v, char *why, size_t why_len)
{
    int n = v.i[VR_n_modes_check];
    if (n < 0 || n > 5) {
        snprintf(why, why_len, "parameter n_modes_check = %d must be in 0..5 (0: no check)", n);
        return BLOCK_ERROR;
    }
    if (n == 0) {
        v.r[VR_Gamma_star_N] = 0.0;
        return BLOCK_OK;
    }
    double hi = 1.2 * m->gamma_star, gs;
    int rc = zeros_gamma_star(&m->p, n, hi, 49, &gs);
    if (rc != 0) {
        char r[64];
        repr_double(hi, r, sizeof r);
        if (rc == -1)
            snprintf(why, why_len, "no zero crosses into the right half plane for Gamma in [0, %s]", r);
        else
            snprintf(why, why_len, "the zeros of the nominal %d-mode beam could not be computed", n);
        return BLOCK_ERROR;
    }
    v.r[VR_Gamma_star_N] = gs;
    if (m->g.Gamma >= gs) {
        char r[64];
        repr_double(m->g.Gamma, r, sizeof r);
        snprintf(why, why_len,
                 "Gamma = %s is at or beyond the critical value %.4f of the nominal %d-mode beam (one-mode Gamma* = "
                 "%.4f): a zero of u -> y_G is in the right half plane, the zero dynamics are unstable",
                 r, gs, n, m->gamma_star);
        return BLOCK_WARNING;
    }
    return BLOCK_OK;
}

BlockStatus block_setup(void *model, BlockValues v, double t0, char *why, size_t why_len)
{
    TTARCModel *m = model;
    const double *r = v.r;
    const int *iv = v.i;
    Physical p = PHYSICAL_OF(r);
    Gains g = {
        .Gamma = r[VR_Gamma],
        .k1 = r[VR_k1],
        .k_r = r[VR_k_r],
        .h_s = r[VR_h_s],
        .eps = r[VR_eps],
        .mu_f = r[VR_mu_f],
        .p_fd = r[VR_p_fd],
        .fast_on = iv[VR_fast_on],
        .adapt_on = iv[VR_adapt_on],
        .theta_uncertainty = r[VR_theta_uncertainty],
        .d_max = r[VR_d_max],
        .rates = {r[VR_gamma_K_u], r[VR_gamma_c_alpha], r[VR_gamma_c_dtheta], r[VR_gamma_c_dalpha],
                  r[VR_gamma_c_fric], r[VR_gamma_c_fe], r[VR_gamma_d]},
        .adapt_ignore_fast = iv[VR_adapt_ignore_fast],
        .fast_in_reference = iv[VR_fast_in_reference],
        .p_w = r[VR_p_w],
        .f_dead = r[VR_f_dead],
        .friction_on_reference = iv[VR_friction_on_reference],
        .f_gate_smooth = iv[VR_f_gate_smooth],
        .f_gate_feedforward = iv[VR_f_gate_feedforward],
        .f_adapt = r[VR_f_adapt],
    };
    if (ttarc_init(m, &p, &g, why, why_len) != 0) return BLOCK_ERROR;
    v.r[VR_Gamma_star] = m->gamma_star;
    BlockStatus st = check_n_mode_zeros(m, v, why, why_len);
    if (st == BLOCK_ERROR) return st;
    /* u at the start, from the initial inputs; the estimates do not move yet */
    TTARCInputs in = read_inputs(v.r);
    Output o;
    double phi[TT_N_PARAMS];
    ttarc_evaluate(m, &in, &o, phi);
    publish(m, &o, v);
    return st;
}

BlockStatus block_step(void *model, BlockValues v, double t, double h, char *why, size_t why_len)
{
    TTARCModel *m = model;
    TTARCInputs in = read_inputs(v.r);
    if (ttarc_step(m, h, &in, why, why_len) != 0) return BLOCK_ERROR;
    publish(m, &m->s.out, v);
    return BLOCK_OK;
}

void block_free(void *model) { (void)model; /* nothing allocated */ }

void *block_state(void *model, size_t *size)
{
    *size = sizeof(TTARCState);
    return &((TTARCModel *)model)->s;
}
