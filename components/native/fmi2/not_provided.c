/*
 * The FMI 2.0 status queries that no native FMU answers: one definition for
 * the layer and for the container (components/native/container), each
 * returning the status the standard gives for "not available".  The layer
 * refuses the other unclaimed calls with a log line (fmu_layer.c).
 */
#include "fmi2Functions.h"

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) { return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) { return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) { return fmi2Discard; }
