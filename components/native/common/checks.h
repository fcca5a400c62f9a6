/* Parameter checks with the Python models' messages ("parameter v_max = 0.0
 * must be > 0"), shared by the native blocks' model.c. */
#ifndef SLFM_CHECKS_H
#define SLFM_CHECKS_H

#include <stddef.h>

/* the first of n values that is not finite: -1 and why[] "parameter <name> = <v> is not finite" */
int check_finite(const char *const names[], const double values[], int n, char *why, size_t why_len);

/* -1 and why[] "parameter <name> = <v><unit> must be <rule>" unless the value keeps the
 * rule: ">" 0 or ">=" 0; unit is "" or " kg" and the like, as the Python message has it */
int check_sign(const char *name, double value, const char *unit, const char *rule, char *why, size_t why_len);

#endif
