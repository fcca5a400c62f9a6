/* The native Trajectory's facade over the shared FMI layer, as components/trajectory/fmu.py. */
#include "block.h"
#include "model.h"
#include "vars.h"

const size_t BLOCK_MODEL_SIZE = sizeof(TrajectoryModel);

static void publish(const TrajectoryModel *m, double *r, double t)
{
    double y[3];
    tr_evaluate(m, t, y);
    r[VR_y_d] = y[0], r[VR_dy_d] = y[1], r[VR_ddy_d] = y[2];
}

BlockStatus block_setup(void *model, BlockValues v, double t0, char *why, size_t why_len)
{
    double *r = v.r;
    if (tr_init(model, r[VR_y_low], r[VR_y_high], r[VR_v_max], r[VR_a_max], r[VR_t_first], r[VR_half_period], why,
                why_len) != 0)
        return BLOCK_ERROR;
    r[VR_move_duration] = tr_move_duration(model);
    publish(model, r, t0); /* the outputs at fmi2ExitInitializationMode belong to the start time */
    return BLOCK_OK;
}

BlockStatus block_step(void *model, BlockValues v, double t, double h, char *why, size_t why_len)
{
    publish(model, v.r, t + h);
    return BLOCK_OK;
}

void block_free(void *model) {}

/* outputs are a pure function of time and parameters: nothing changes while stepping */
void *block_state(void *model, size_t *size)
{
    *size = 0;
    return model;
}
