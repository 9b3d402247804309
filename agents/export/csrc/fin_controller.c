/* fin_controller.c - pipeline -> membership controller -> exported policy; see fin_controller.h. */
#include "fin_controller.h"

#include "fin_membership.h"

#if defined(FIN_CONTROLLER_MEMBERSHIP) /* the paper's controller alone: no policy */
#define FIN_CTL_POLICY_OBS_DIM FIN_OBS_DIM
#define FIN_CTL_POLICY_ACT_DIM (3 * FIN_N_FINS)
#define FIN_CTL_RESIDUAL 0
#elif defined(FIN_CONTROLLER_Q8)
#include "fin_policy_q8.h"
#define FIN_CTL_POLICY_OBS_DIM FIN_POLICY_Q8_OBS_DIM
#define FIN_CTL_POLICY_ACT_DIM FIN_POLICY_Q8_ACT_DIM
#define FIN_CTL_RESIDUAL FIN_POLICY_Q8_RESIDUAL
#define FIN_CTL_STEP fin_policy_q8_step
#define FIN_CTL_RESIDUAL_STEP fin_policy_q8_residual
#else
#include "fin_policy.h"
#define FIN_CTL_POLICY_OBS_DIM FIN_POLICY_OBS_DIM
#define FIN_CTL_POLICY_ACT_DIM FIN_POLICY_ACT_DIM
#define FIN_CTL_RESIDUAL FIN_POLICY_RESIDUAL
#define FIN_CTL_STEP fin_policy_step
#define FIN_CTL_RESIDUAL_STEP fin_policy_residual
#endif

/* the policy was exported for this pipeline's observation and this vehicle's command */
typedef char fin_controller_obs_dim_check[(FIN_CTL_POLICY_OBS_DIM == FIN_OBS_DIM) ? 1 : -1];
typedef char fin_controller_act_dim_check[(FIN_CTL_POLICY_ACT_DIM == 3 * FIN_N_FINS) ? 1 : -1];

static fin_pipeline_state fin_ctl_pipeline;
static fin_membership_state fin_ctl_membership;

void fin_controller_reset(const fin_real launch_ned_m[3], fin_real surge_speed_mps) {
    fin_pipeline_reset(&fin_ctl_pipeline, launch_ned_m, surge_speed_mps);
    fin_membership_reset(&fin_ctl_membership);
}

int fin_controller_cycle(const fin_samples *samples, const fin_commands *commands, fin_command *out) {
    float obs[FIN_OBS_DIM];
    float action[3 * FIN_N_FINS];
    int status;
    int f;
    fin_pipeline_observe(&fin_ctl_pipeline, samples, commands, obs);
#if FIN_CTL_RESIDUAL
    {
        float base[3 * FIN_N_FINS];
        fin_membership_step(&fin_ctl_membership, obs, base);
        status = FIN_CTL_RESIDUAL_STEP(obs, base, action);
    }
#elif defined(FIN_CONTROLLER_MEMBERSHIP)
    fin_membership_step(&fin_ctl_membership, obs, action);
    status = 0;
#else
    status = FIN_CTL_STEP(obs, action);
#endif
    for (f = 0; f < FIN_N_FINS; ++f) {
        out[f].thrust = (fin_real)action[3 * f];
        out[f].lift = (fin_real)action[3 * f + 1];
        out[f].bias = (fin_real)action[3 * f + 2];
    }
    return status;
}
