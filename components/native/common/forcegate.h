/*
 * components/forcegate.py in C: the smooth force gate f^3/(f^2 + f_0^2) of the
 * controllers (docs/settling.md, "The force gate"), f itself when f_0 is 0.
 * The same operations in the same order, so that it rounds as the Python does.
 */
#ifndef SLFM_FORCEGATE_H
#define SLFM_FORCEGATE_H

static inline double force_gate(double f, double f_0)
{
    if (f_0 == 0.0) return f;
    double f2 = f * f;
    return f * f2 / (f2 + f_0 * f_0);
}

#endif
