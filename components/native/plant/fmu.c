/*
 * The native FlexibleLinkPlant's facade over the shared FMI layer
 * (components/native/fmi2, contract in block.h): it maps the variables of
 * the generated vars.h onto the model, as components/plant/fmu.py does.
 */
#include "block.h"
#include "model.h"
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
        .p = {r[VR_l], r[VR_EI], r[VR_rho_A], r[VR_J_h], r[VR_m_p], r[VR_kappa_1], r[VR_kappa_2], r[VR_b_v],
              r[VR_A_f], r[VR_lambda_v], r[VR_xi], r[VR_u_max]},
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
