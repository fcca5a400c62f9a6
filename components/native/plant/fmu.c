/*
 * The native FlexibleLinkPlant's facade over the shared FMI layer
 * (components/native/fmi2, contract in block.h): it maps the variables of
 * the generated vars.h onto the model, as components/plant/fmu.py does.
 */
#include <stdio.h>

#include "block.h"
#include "model.h"
#include "repr.h"
#include "vars.h"

const size_t BLOCK_MODEL_SIZE = sizeof(PmModel);

static void publish(const PmModel *m, double *r)
{
    r[VR_theta] = pm_theta(m);
    r[VR_dtheta] = pm_dtheta(m);
    r[VR_alpha] = pm_alpha(m);
    r[VR_dalpha] = pm_dalpha(m);
    r[VR_y] = r[VR_theta] + r[VR_alpha];
    r[VR_f_e] = pm_f_e(m);
    r[VR_theta_meas] = m->s.theta_meas;
    r[VR_alpha_meas] = m->s.alpha_meas;
    r[VR_u_applied] = m->s.u_applied;
    r[VR_energy] = pm_energy(m);
}

BlockStatus block_setup(void *model, BlockValues v, double t0, char *why, size_t why_len)
{
    const double *r = v.r;
    const int *iv = v.i;
    PmParams p = {
        .p = PHYSICAL_OF(r),
        .n_modes = iv[VR_n_modes],
        .theta_0 = r[VR_theta_0],
        .env_dir = iv[VR_env_dir],
        .seed = iv[VR_seed],
        .theta_resolution = r[VR_theta_resolution],
        .theta_noise = r[VR_theta_noise],
        .alpha_noise = r[VR_alpha_noise],
        .max_substep = r[VR_max_substep],
    };
    if (pm_init(model, &p, why, why_len) != 0) return BLOCK_ERROR;
    publish(model, v.r);
    return BLOCK_OK;
}

BlockStatus block_step(void *model, BlockValues v, double t, double h, char *why, size_t why_len)
{
    if (pm_step(model, h, v.r[VR_u], v.r[VR_env_K_e], v.r[VR_env_y_e], why, why_len) != 0) return BLOCK_ERROR;
    publish(model, v.r);
    return BLOCK_OK;
}

void block_free(void *model) { pm_free(model); }

void *block_state(void *model, size_t *size)
{
    *size = sizeof(PmState);
    return &((PmModel *)model)->s;
}

/* ---- Model Exchange: x_1..x_6 are theta, q_1..q_5, x_7..x_12 their rates,
 * whatever n_modes is; the model's x holds theta, q_1..q_N, then the rates ---- */
#if BLOCK_NX != 2 * PM_MAX_N
#error "the plant's Model Exchange declares one state per coordinate and rate of the most modes"
#endif
#define HALF (BLOCK_NX / 2)

void block_me_get_states(const void *model, double x[])
{
    const PmModel *m = model;
    for (int k = 0; k < BLOCK_NX; k++) x[k] = 0.0;
    for (int i = 0; i < m->n; i++) {
        x[i] = m->s.x[i];
        x[HALF + i] = m->s.x[m->n + i];
    }
}

void block_me_set_states(void *model, const double x[])
{
    PmModel *m = model;
    for (int i = 0; i < m->n; i++) {
        m->s.x[i] = x[i];
        m->s.x[m->n + i] = x[HALF + i];
    }
}

BlockStatus block_me_eval(void *model, BlockValues v, double t, double dx[], double z[], char *why, size_t why_len)
{
    PmModel *m = model;
    double d[PM_MAX_DIM], ind[PM_NZ];
    if (pm_inputs(m, v.r[VR_u], v.r[VR_env_K_e], v.r[VR_env_y_e], why, why_len) != 0) return BLOCK_ERROR;
    pm_derivatives(m, d);
    pm_indicators(m, ind);
    pm_measure_clean(m);
    publish(m, v.r);
    double x[BLOCK_NX], fx[BLOCK_NX] = {0.0};
    block_me_get_states(m, x);
    for (int i = 0; i < m->n; i++) {
        fx[i] = d[i];
        fx[HALF + i] = d[m->n + i];
    }
    for (int k = 0; k < BLOCK_NX; k++) {
        v.r[VR_x_1 + k] = x[k];
        v.r[VR_der_x_1 + k] = fx[k];
    }
    v.r[VR_event_1] = ind[0];
    v.r[VR_event_2] = ind[1];
    if (dx)
        for (int k = 0; k < BLOCK_NX; k++) dx[k] = fx[k];
    if (z)
        for (int k = 0; k < PM_NZ; k++) z[k] = ind[k];
    return BLOCK_OK;
}

BlockStatus block_me_setup(void *model, BlockValues v, double t0, char *why, size_t why_len)
{
    PmModel *m = model;
    BlockStatus st = block_me_eval(model, v, t0, NULL, NULL, why, why_len);
    if (st != BLOCK_OK) return st;
    if (m->prm.theta_noise > 0 || m->prm.alpha_noise > 0) {
        char a[64], b[64];
        repr_double(m->prm.theta_noise, a, sizeof a);
        repr_double(m->prm.alpha_noise, b, sizeof b);
        snprintf(why, why_len,
                 "parameters theta_noise = %s, alpha_noise = %s: under Model Exchange theta_meas and alpha_meas "
                 "carry no noise (it is drawn once per communication step, which Model Exchange has not)", a, b);
        return BLOCK_WARNING;
    }
    return BLOCK_OK;
}
