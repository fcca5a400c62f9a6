/*
 * The contract between the shared FMI 2.0 co-simulation layer
 * (components/native/fmi2/) and one block's native facade
 * (components/native/<block>/fmu.c), in the spirit of the Modelica
 * Reference-FMUs: the layer owns the entry points, the instance life cycle,
 * the error latch, logging, the FMI call-sequence rules and the FMU state;
 * a block owns only its mathematics (model.c/model.h, no FMI) and a thin
 * facade that maps value references to the model (fmu.c, like fmu.py).
 *
 * Each FMU is compiled from the layer, one block's fmu.c and model.c, and the
 * block's generated vars.h (components/fmi/build.py, from the Python facade's
 * modelDescription): VR_<name> for every variable, NV, VAR_NAME, VAR_TYPE
 * ('R' Real, 'I' Integer, 'B' Boolean), VAR_CAUS ('p' parameter, 'i' input,
 * 'o' output), VAR_START, MODEL_IDENTIFIER and MODEL_GUID.
 */
#ifndef SLFM_BLOCK_H
#define SLFM_BLOCK_H

#include <stddef.h>

typedef enum { BLOCK_OK = 0, BLOCK_WARNING = 1, BLOCK_ERROR = 2 } BlockStatus;

/* An instance's variable values, indexed by value reference: Reals in r,
 * Integers and Booleans (0/1) in i.  Both arrays have NV entries. */
typedef struct {
    double *r;
    int *i;
} BlockValues;

/* Defined by each block (its fmu.c). */

/* sizeof the block's model struct; the layer allocates it zeroed */
extern const size_t BLOCK_MODEL_SIZE;

/* At fmi2ExitInitializationMode: build the model from the parameters and the
 * inputs' start values in v, and write the outputs at the start time into v.
 * On BLOCK_WARNING or BLOCK_ERROR, why holds one sentence naming the variable
 * and its value, in the Python facade's words. */
BlockStatus block_setup(void *model, BlockValues v, double t0, char *why, size_t why_len);

/* One communication step from t to t + h (h > 0, checked by the layer; the
 * inputs are finite, checked by the layer): read the inputs from v, advance,
 * write the outputs at t + h into v. */
BlockStatus block_step(void *model, BlockValues v, double t, double h, char *why, size_t why_len);

/* Release what block_setup allocated; called also on a zeroed model. */
void block_free(void *model);

/* The part of the model that changes while stepping (integrator states,
 * estimates, random generators): plain data without pointers, so that an FMU
 * state is the variables plus a copy of these bytes. */
void *block_state(void *model, size_t *size);

#endif
