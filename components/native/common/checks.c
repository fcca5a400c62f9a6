#include "checks.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "repr.h"

int check_finite(const char *const names[], const double values[], int n, char *why, size_t why_len)
{
    char r[64];
    for (int i = 0; i < n; i++)
        if (!isfinite(values[i])) {
            repr_double(values[i], r, sizeof r);
            snprintf(why, why_len, "parameter %s = %s is not finite", names[i], r);
            return -1;
        }
    return 0;
}

int check_sign(const char *name, double value, const char *unit, const char *rule, char *why, size_t why_len)
{
    int strict = strcmp(rule, ">") == 0;
    if (strict ? value > 0 : value >= 0) return 0;
    char r[64];
    repr_double(value, r, sizeof r);
    snprintf(why, why_len, "parameter %s = %s%s must be %s 0", name, r, unit, rule);
    return -1;
}
