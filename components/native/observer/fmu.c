/*
 * The native ForceObserver's facade over the shared FMI layer
 * (components/native/fmi2, contract in block.h), as components/observer/fmu.py:
 * u and the two sensor readings in, ObModel, the estimates at t + h out.
 */
#include <math.h>
#include <stdio.h>

#include "block.h"
#include "model.h"
#include "repr.h"
#include "vars.h"

const size_t BLOCK_MODEL_SIZE = sizeof(ObModel);

static void publish(const ObModel *m, double *r)
{
    const double *x = m->s.x;
    r[VR_dtheta_hat] = x[0];
    r[VR_theta_hat] = x[1];
    r[VR_dalpha_hat] = x[2];
    r[VR_alpha_hat] = x[3];
    r[VR_f_e_hat] = x[4];
    r[VR_contact] = m->s.contact ? 1.0 : 0.0;
    r[VR_y_e_hat] = m->s.y_e_hat;
    r[VR_K_e_hat] = m->s.K_e_hat;
    r[VR_f_e_std] = ob_f_e_std(m);
    r[VR_y_hat] = r[VR_theta_hat] + r[VR_alpha_hat];
}

BlockStatus block_setup(void *model, BlockValues v, double t0, char *why, size_t why_len)
{
    const double *r = v.r;
    const int *iv = v.i;
    char num[64];
    if (iv[VR_static_correction] != 0 && iv[VR_static_correction] != 1) {
        snprintf(why, why_len, "parameter static_correction = %d must be 0 or 1", iv[VR_static_correction]);
        return BLOCK_ERROR;
    }
    const int readings[2] = {VR_theta_meas, VR_alpha_meas};
    for (int k = 0; k < 2; k++)
        if (!isfinite(r[readings[k]])) {
            repr_double(r[readings[k]], num, sizeof num);
            snprintf(why, why_len, "%s = %s is not finite", k == 0 ? "theta_meas" : "alpha_meas", num);
            return BLOCK_ERROR;
        }
    /* the filter starts at rest at the first readings */
    ObParams p = {
        .p = PHYSICAL_OF(r),
        .static_correction = iv[VR_static_correction],
        .q_f = r[VR_q_f],
        .sigma_ddtheta = r[VR_sigma_ddtheta],
        .sigma_ddalpha = r[VR_sigma_ddalpha],
        .r_theta = r[VR_r_theta],
        .r_alpha = r[VR_r_alpha],
        .f_threshold = r[VR_f_threshold],
        .f_threshold_off = r[VR_f_threshold_off],
        .env_estimator = iv[VR_env_estimator],
        .forgetting = r[VR_forgetting],
        .max_substep = r[VR_max_substep],
        .theta_0 = r[VR_theta_meas],
        .alpha_0 = r[VR_alpha_meas],
        .leave_speed = r[VR_leave_speed],
        .t_release = r[VR_t_release],
        .rls_lag = r[VR_rls_lag],
    };
    if (ob_init(model, &p, why, why_len) != 0) return BLOCK_ERROR;
    publish(model, v.r);
    return BLOCK_OK;
}

BlockStatus block_step(void *model, BlockValues v, double t, double h, char *why, size_t why_len)
{
    const double *r = v.r;
    if (ob_step(model, h, r[VR_u], r[VR_theta_meas], r[VR_alpha_meas], why, why_len) != 0) return BLOCK_ERROR;
    publish(model, v.r);
    return BLOCK_OK;
}

void block_free(void *model) { (void)model; /* the model owns no memory beyond its struct */ }

void *block_state(void *model, size_t *size)
{
    *size = sizeof(ObState);
    return ob_state(model);
}
