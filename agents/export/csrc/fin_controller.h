/*
 * fin_controller.h - the whole on-board controller of a fin-env export: raw sensor samples and commands in, the fin
 * command out, once per fin cycle. C99, no heap, no I/O; its state (the pipeline's and the membership
 * controller's) is file-static: one controller per vehicle.
 *
 * fin_controller_cycle = fin_pipeline_observe (EKF, compass, depth, dead reckoning, error integrals: the
 * observation) -> fin_membership_step (the paper's controller) -> the exported policy: for a residual policy
 * clip(controller + scale * residual, -1, 1), for a plain one its own command. Built with FIN_CONTROLLER_Q8 it calls
 * the int8 policy (fin_policy_q8.h, the microcontroller's), else the float32 one (fin_policy.h); built with
 * FIN_CONTROLLER_MEMBERSHIP it is the membership controller alone (no policy).
 */
#ifndef FIN_CONTROLLER_H
#define FIN_CONTROLLER_H

#include "fin_pipeline.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Start an episode (fin_pipeline_reset's arguments); the next cycle is the pre-launch calibration one. */
void fin_controller_reset(const fin_real launch_ned_m[3], fin_real surge_speed_mps);

/* One fin cycle: the command for the next cycle into out (FIN_N_FINS commands). Returns the policy's status: 0, or
 * 1 when the observation was not finite (the membership controller's command alone was used). */
int fin_controller_cycle(const fin_samples *samples, const fin_commands *commands, fin_command *out);

#ifdef __cplusplus
}
#endif

#endif /* FIN_CONTROLLER_H */
