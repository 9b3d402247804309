/*
 * fin_membership.h - the paper's membership controller (baselines.membership.MembershipController) in C99: the
 * observation of fin_pipeline_observe in, the fin command out. No heap, no I/O, fixed-size state.
 *
 * Both laws of the Python controller: cruise (speed, heading, pitch/depth and roll loops; the two-fin tasks) and
 * hover (heave, pitch, roll, surge and yaw loops per fin; the four-fin station keeping), chosen for the vehicle by
 * the generated fin_membership_config.h (FIN_MEMBERSHIP_HOVER), with the gains of baselines/membership_gains.yaml.
 */
#ifndef FIN_MEMBERSHIP_H
#define FIN_MEMBERSHIP_H

#include <stdint.h>

#include "fin_membership_config.h"
#include "fin_pipeline.h"

/* the PID loops, in the order of the generated FIN_MEMBERSHIP_LOOPS_INIT */
enum {
    FIN_LOOP_SPEED,
    FIN_LOOP_HEADING,
    FIN_LOOP_PITCH,
    FIN_LOOP_ROLL,
    FIN_LOOP_DEPTH,
    FIN_LOOP_HEAVE,
    FIN_LOOP_HOVER_PITCH,
    FIN_LOOP_HOVER_ROLL,
    FIN_LOOP_SURGE,
    FIN_LOOP_YAW,
    FIN_N_LOOPS
};

typedef struct {
    fin_real integral[FIN_N_LOOPS]; /* each loop's error integral (error unit x s) */
    uint8_t known;                  /* 0 until the first step after reset (the Python controller's NaN history) */
    fin_real heading_error;         /* the unwrapped heading error of the last step (rad) */
    fin_real yaw_rate;              /* the low-passed compass yaw rate (rad/s) */
    fin_real prev_rates[2];         /* the last step's bias-corrected roll and pitch rates (rad/s) */
    fin_real prev_attitude[2];      /* the last step's observed roll and pitch (rad) */
    fin_real rate_bias[2];          /* the gyro-bias observer's estimate of the p and q bias (rad/s) */
} fin_membership_state;

/* Zero the integrators and forget the history (at every episode start). */
void fin_membership_reset(fin_membership_state *s);

/* One fin cycle: obs (FIN_OBS_DIM floats, the layout of fin_pipeline_observe) in, the action out (FIN_ACT_DIM
 * floats: per fin thrust membership, lift membership, bias; the bias is always 0). */
void fin_membership_step(fin_membership_state *s, const float *obs, float *action);

/* One whole fin cycle on the vehicle: fin_pipeline_observe on this cycle's samples and commands, then
 * fin_membership_step; the fin command for the next cycle into out (FIN_N_FINS commands). Reset both states (the
 * pipeline's with the launch state) at the episode start; the first cycle is the pre-launch one. */
void fin_membership_cycle(fin_pipeline_state *pipeline, fin_membership_state *controller, const fin_samples *samples,
                          const fin_commands *commands, fin_command *out);

#endif /* FIN_MEMBERSHIP_H */
