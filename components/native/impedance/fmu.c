/* The native Impedance's facade over the shared FMI layer, as components/impedance/fmu.py. */
#include <math.h>
#include <stdio.h>

#include "block.h"
#include "model.h"
#include "repr.h"
#include "vars.h"

const size_t BLOCK_MODEL_SIZE = sizeof(ImpedanceModel);

static void publish(const ImpedanceModel *m, double *r)
{
    double y[3];
    imp_reference(m, r[VR_y_d], r[VR_dy_d], r[VR_ddy_d], y);
    r[VR_y_r] = y[0], r[VR_dy_r] = y[1], r[VR_ddy_r] = y[2];
    r[VR_e_imp] = imp_e(m);
}

BlockStatus block_setup(void *model, BlockValues v, double t0, char *why, size_t why_len)
{
    double *r = v.r;
    ImpedanceModel *m = model;
    if (imp_init(m, r[VR_M_d], r[VR_B_d], r[VR_K_d], r[VR_l], r[VR_f_gate], why, why_len) != 0) return BLOCK_ERROR;
    if (!isfinite(r[VR_f_e])) {
        char rep[64];
        repr_double(r[VR_f_e], rep, sizeof rep);
        snprintf(why, why_len, "f_e = %s is not finite", rep);
        return BLOCK_ERROR;
    }
    imp_hold(m, r[VR_f_e]); /* so ddy_r at the start time obeys the ODE too */
    publish(m, r);
    return BLOCK_OK;
}

BlockStatus block_step(void *model, BlockValues v, double t, double h, char *why, size_t why_len)
{
    if (imp_step(model, h, v.r[VR_f_e], why, why_len) != 0) return BLOCK_ERROR;
    publish(model, v.r);
    return BLOCK_OK;
}

void block_free(void *model) {}

void *block_state(void *model, size_t *size)
{
    *size = sizeof(ImpState);
    return &((ImpedanceModel *)model)->s;
}
