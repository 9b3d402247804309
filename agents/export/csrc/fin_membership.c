/*
 * fin_membership.c - the membership controller (see fin_membership.h); each block names the method of
 * baselines.membership.MembershipController it mirrors, in the same order of operations.
 */
#include "fin_membership.h"

#include <math.h>

/* observation slots (fin_env.envs.spaces.Obs) */
enum {
    OBS_ROLL = 0,
    OBS_PITCH = 1,
    OBS_SIN_HEADING_ERROR = 2,
    OBS_COS_HEADING_ERROR = 3,
    OBS_ROLL_RATE = 4,
    OBS_PITCH_RATE = 5,
    OBS_YAW_RATE = 6,
    OBS_DEPTH_ERROR = 7,
    OBS_DEPTH_RATE = 8,
    OBS_SPEED_ERROR = 9,
    OBS_SPEED = 10,
    OBS_PITCH_COMMAND = 14,
    OBS_POSITION_ERROR_X = 15,
    OBS_N_USED = 20
};

typedef struct {
    fin_real kp, ki, kd, low, high;
} loop_gains;

static const loop_gains gains[FIN_N_LOOPS] = FIN_MEMBERSHIP_LOOPS_INIT;
static const fin_real side[FIN_N_FINS] = FIN_MEMBERSHIP_SIDE_INIT; /* +1 port (left) fins, -1 starboard */
#if FIN_MEMBERSHIP_HOVER
static const fin_real fore[FIN_N_FINS] = FIN_MEMBERSHIP_FORE_INIT; /* sign of each fin's x position */
#endif

static fin_real clip(fin_real v, fin_real lo, fin_real hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* _Loop.__call__: PID with conditional anti-windup (integrate only while the output would be unsaturated) */
static fin_real run_loop(fin_membership_state *s, int loop, fin_real error, fin_real error_rate, fin_real ff) {
    const loop_gains *g = &gains[loop];
    fin_real base = ff + g->kp * error + g->kd * error_rate;
    fin_real candidate = s->integral[loop] + error * FIN_MEMBERSHIP_CYCLE_S;
    fin_real trial = base + g->ki * candidate;
    if (trial >= g->low && trial <= g->high) {
        s->integral[loop] = candidate;
    }
    return clip(base + g->ki * s->integral[loop], g->low, g->high);
}

/* _unwrapped_heading_error: the heading error carried across the +-pi cut */
static fin_real unwrapped_heading_error(fin_membership_state *s, const fin_real *o) {
    fin_real measured = (fin_real)atan2(o[OBS_SIN_HEADING_ERROR], o[OBS_COS_HEADING_ERROR]), d;
    if (!s->known) {
        s->heading_error = measured;
    } else {
        d = measured - s->heading_error;
        s->heading_error = s->heading_error + (fin_real)atan2(sin(d), cos(d));
    }
    return s->heading_error;
}

/* _compensate_delay: filter the yaw rate, extrapolate the rates to the cycle end and lead the attitude */
static void compensate_delay(fin_membership_state *s, const fin_real *obs, fin_real *out) {
    fin_real prev_r = s->known ? s->yaw_rate : obs[OBS_YAW_RATE];
    fin_real rates[2], prev[2], attitude_rate;
    int i;
    s->yaw_rate = prev_r + FIN_MEMBERSHIP_YAW_RATE_ALPHA * (obs[OBS_YAW_RATE] - prev_r);
    out[OBS_YAW_RATE] = s->yaw_rate;
    if (FIN_MEMBERSHIP_LEAD_S == 0.0) {
        return;
    }
    for (i = 0; i < 2; ++i) {
        rates[i] = out[OBS_ROLL_RATE + i];
        if (FIN_MEMBERSHIP_RATE_BIAS_ALPHA > 0.0) {
            if (s->known) {
                attitude_rate = (obs[OBS_ROLL + i] - s->prev_attitude[i]) / FIN_MEMBERSHIP_CYCLE_S;
                s->rate_bias[i] = s->rate_bias[i] + FIN_MEMBERSHIP_RATE_BIAS_ALPHA *
                                                        (rates[i] - attitude_rate - s->rate_bias[i]);
            } else {
                s->rate_bias[i] = s->rate_bias[i] + FIN_MEMBERSHIP_RATE_BIAS_ALPHA * 0.0;
            }
            s->prev_attitude[i] = obs[OBS_ROLL + i];
            rates[i] = rates[i] - s->rate_bias[i];
        }
        prev[i] = s->known ? s->prev_rates[i] : rates[i];
        s->prev_rates[i] = rates[i];
        out[OBS_ROLL_RATE + i] = 1.5 * rates[i] - 0.5 * prev[i];
    }
    out[OBS_ROLL] += FIN_MEMBERSHIP_LEAD_S * out[OBS_ROLL_RATE];
    out[OBS_PITCH] += FIN_MEMBERSHIP_LEAD_S * out[OBS_PITCH_RATE];
}

/* _attitude_loops: pitch lift (with the gravity feed-forward in cruise) and the roll differential lift */
static void attitude_loops(fin_membership_state *s, const fin_real *o, int pitch_loop, int roll_loop,
                           fin_real *pitch, fin_real *roll) {
    fin_real theta_d = o[OBS_PITCH_COMMAND], ff = 0.0;
#if !FIN_MEMBERSHIP_HOVER
    theta_d = theta_d + run_loop(s, FIN_LOOP_DEPTH, -o[OBS_DEPTH_ERROR], o[OBS_DEPTH_RATE], 0.0);
    ff = FIN_MEMBERSHIP_FEEDFORWARD_PER_SIN * (fin_real)sin(theta_d);
#endif
    *pitch = run_loop(s, pitch_loop, theta_d - o[OBS_PITCH], -o[OBS_PITCH_RATE], ff);
    *roll = run_loop(s, roll_loop, -o[OBS_ROLL], -o[OBS_ROLL_RATE], 0.0);
}

void fin_membership_reset(fin_membership_state *s) {
    int i;
    for (i = 0; i < FIN_N_LOOPS; ++i) {
        s->integral[i] = 0.0;
    }
    s->known = 0;
    s->heading_error = 0.0;
    s->yaw_rate = 0.0;
    for (i = 0; i < 2; ++i) {
        s->prev_rates[i] = 0.0;
        s->prev_attitude[i] = 0.0;
        s->rate_bias[i] = 0.0;
    }
}

void fin_membership_step(fin_membership_state *s, const float *obs, float *action) {
    fin_real raw[OBS_N_USED], o[OBS_N_USED], thrust[FIN_N_FINS], lift[FIN_N_FINS], pitch, roll, e_psi;
    int i, f;
    for (i = 0; i < OBS_N_USED; ++i) {
        raw[i] = (fin_real)obs[i];
        o[i] = raw[i];
    }
    compensate_delay(s, raw, o);
#if FIN_MEMBERSHIP_HOVER
    {
        /* _hover */
        fin_real heave = run_loop(s, FIN_LOOP_HEAVE, -o[OBS_DEPTH_ERROR], o[OBS_DEPTH_RATE], 0.0), surge, yaw;
        attitude_loops(s, o, FIN_LOOP_HOVER_PITCH, FIN_LOOP_HOVER_ROLL, &pitch, &roll);
        surge = run_loop(s, FIN_LOOP_SURGE, o[OBS_POSITION_ERROR_X], -o[OBS_SPEED], 0.0);
        e_psi = unwrapped_heading_error(s, o);
        yaw = run_loop(s, FIN_LOOP_YAW, e_psi, -o[OBS_YAW_RATE], 0.0);
        for (f = 0; f < FIN_N_FINS; ++f) {
            lift[f] = clip(heave + fore[f] * pitch + side[f] * roll, -1.0, 1.0);
            thrust[f] = clip(surge + side[f] * yaw, -1.0, 1.0);
        }
    }
#else
    {
        /* _cruise */
        fin_real mu_t0 = run_loop(s, FIN_LOOP_SPEED, o[OBS_SPEED_ERROR], 0.0, 0.0), delta, top, excess;
        e_psi = unwrapped_heading_error(s, o);
        delta = run_loop(s, FIN_LOOP_HEADING, e_psi, -o[OBS_YAW_RATE], 0.0);
        for (f = 0; f < FIN_N_FINS; ++f) {
            thrust[f] = mu_t0 + side[f] * delta;
        }
        top = thrust[0];
        for (f = 1; f < FIN_N_FINS; ++f) {
            top = thrust[f] > top ? thrust[f] : top;
        }
        excess = top - 1.0 > 0.0 ? top - 1.0 : 0.0; /* yaw has priority over speed */
        for (f = 0; f < FIN_N_FINS; ++f) {
            thrust[f] = thrust[f] - excess;
            thrust[f] = thrust[f] < 0.0 ? FIN_MEMBERSHIP_REVERSE_SCALE * thrust[f] : thrust[f];
            thrust[f] = clip(thrust[f], -1.0, 1.0);
        }
        attitude_loops(s, o, FIN_LOOP_PITCH, FIN_LOOP_ROLL, &pitch, &roll);
        for (f = 0; f < FIN_N_FINS; ++f) {
            lift[f] = clip(pitch + side[f] * roll, -1.0, 1.0);
        }
    }
#endif
    s->known = 1;
    for (f = 0; f < FIN_N_FINS; ++f) {
        action[3 * f] = (float)thrust[f];
        action[3 * f + 1] = (float)lift[f];
        action[3 * f + 2] = 0.0f;
    }
}

void fin_membership_cycle(fin_pipeline_state *pipeline, fin_membership_state *controller, const fin_samples *samples,
                          const fin_commands *commands, fin_command *out) {
    float obs[FIN_OBS_DIM], action[FIN_ACT_DIM];
    int f;
    fin_pipeline_observe(pipeline, samples, commands, obs);
    fin_membership_step(controller, obs, action);
    for (f = 0; f < FIN_N_FINS; ++f) {
        out[f].thrust = (fin_real)action[3 * f];
        out[f].lift = (fin_real)action[3 * f + 1];
        out[f].bias = (fin_real)action[3 * f + 2];
    }
}
