/*
 * components/trajectory/model.py in C: a square wave from y_low whose
 * transitions follow a trapezoidal velocity profile (triangular when too
 * short), evaluated analytically at any time; no state beyond the parameters.
 */
#ifndef SLFM_TRAJECTORY_MODEL_H
#define SLFM_TRAJECTORY_MODEL_H

#include <stddef.h>

/* Profile: one move of length D >= 0, accelerate t_a, coast t_c, brake t_a */
typedef struct {
    double D, a, v_peak, t_a, t_c;
} TrProfile;

typedef struct {
    double y_low, y_high, t_first, half_period;
    TrProfile profile;
} TrajectoryModel;

TrProfile tr_profile_make(double D, double v_max, double a_max);
double tr_profile_duration(const TrProfile *p);
/* distance covered, speed and acceleration tau seconds into the move */
void tr_profile_at(const TrProfile *p, double tau, double out[3]);

/* TrajectoryModel.__init__: 0, or -1 with why[] in the Python words */
int tr_init(TrajectoryModel *m, double y_low, double y_high, double v_max, double a_max, double t_first,
            double half_period, char *why, size_t why_len);
double tr_move_duration(const TrajectoryModel *m);
/* (y_d, dy_d, ddy_d) at time t */
void tr_evaluate(const TrajectoryModel *m, double t, double out[3]);

#endif
