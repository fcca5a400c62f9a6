/* Each function mirrors the one of components/trajectory/model.py it is named after. */
#include "model.h"

#include <math.h>
#include <stdio.h>

#include "checks.h"
#include "repr.h"

double tr_profile_duration(const TrProfile *p) { return 2.0 * p->t_a + p->t_c; }

/* Profile.make */
TrProfile tr_profile_make(double D, double v_max, double a_max)
{
    TrProfile p;
    if (D * a_max >= v_max * v_max) { /* long enough to reach v_max */
        double t_a = v_max / a_max;
        p = (TrProfile){D, a_max, v_max, t_a, D / v_max - t_a};
        return p;
    }
    double t_a = sqrt(D / a_max);
    p = (TrProfile){D, a_max, a_max * t_a, t_a, 0.0};
    return p;
}

/* Profile.at */
void tr_profile_at(const TrProfile *p, double tau, double out[3])
{
    double a = p->a, t_a = p->t_a;
    if (tau <= 0.0) {
        out[0] = 0.0, out[1] = 0.0, out[2] = 0.0;
        return;
    }
    if (tau < t_a) {
        out[0] = 0.5 * a * tau * tau, out[1] = a * tau, out[2] = a;
        return;
    }
    double t_b = t_a + p->t_c; /* braking starts */
    if (tau < t_b) {
        out[0] = 0.5 * a * t_a * t_a + p->v_peak * (tau - t_a), out[1] = p->v_peak, out[2] = 0.0;
        return;
    }
    double r = tr_profile_duration(p) - tau; /* time left */
    if (r > 0.0) {
        out[0] = p->D - 0.5 * a * r * r, out[1] = a * r, out[2] = -a;
        return;
    }
    out[0] = p->D, out[1] = 0.0, out[2] = 0.0;
}

/* TrajectoryModel.__init__ */
int tr_init(TrajectoryModel *m, double y_low, double y_high, double v_max, double a_max, double t_first,
            double half_period, char *why, size_t why_len)
{
    static const char *const names[] = {"y_low", "y_high", "v_max", "a_max", "t_first", "half_period"};
    const double values[] = {y_low, y_high, v_max, a_max, t_first, half_period};
    if (check_finite(names, values, 6, why, why_len) != 0 || check_sign("v_max", v_max, "", ">", why, why_len) != 0 ||
        check_sign("a_max", a_max, "", ">", why, why_len) != 0 ||
        check_sign("half_period", half_period, "", ">", why, why_len) != 0)
        return -1;
    m->y_low = y_low, m->y_high = y_high;
    m->t_first = t_first, m->half_period = half_period;
    m->profile = tr_profile_make(fabs(m->y_high - m->y_low), v_max, a_max);
    /* a move must end before the next starts, else the wave is not a square wave */
    if (!(tr_profile_duration(&m->profile) < m->half_period)) {
        char r[64];
        repr_double(half_period, r, sizeof r);
        snprintf(why, why_len,
                 "parameter half_period = %s s must exceed the move duration %.6g s (|y_high - y_low| with v_max, a_max)",
                 r, tr_profile_duration(&m->profile));
        return -1;
    }
    return 0;
}

double tr_move_duration(const TrajectoryModel *m) { return tr_profile_duration(&m->profile); }

/* TrajectoryModel.evaluate */
void tr_evaluate(const TrajectoryModel *m, double t, double out[3])
{
    double rel = t - m->t_first;
    if (rel < 0.0) {
        out[0] = m->y_low, out[1] = 0.0, out[2] = 0.0;
        return;
    }
    double k = floor(rel / m->half_period);
    double tau = rel - k * m->half_period;
    /* floor of a rounded quotient can land one period off at a transition start */
    if (tau < 0.0) {
        k -= 1;
        tau += m->half_period;
    } else if (tau >= m->half_period) {
        k += 1;
        tau -= m->half_period;
    }
    int even = fmod(k, 2.0) == 0.0;
    double start, sign;
    if (even) {
        start = m->y_low, sign = m->y_high >= m->y_low ? 1.0 : -1.0;
    } else {
        start = m->y_high, sign = m->y_low >= m->y_high ? 1.0 : -1.0;
    }
    double s[3];
    tr_profile_at(&m->profile, tau, s);
    if (s[0] == m->profile.D) { /* land exactly on the level, not on start + D */
        out[0] = even ? m->y_high : m->y_low, out[1] = 0.0, out[2] = 0.0;
        return;
    }
    out[0] = start + sign * s[0], out[1] = sign * s[1], out[2] = sign * s[2];
}
