/*
 * fin_pipeline.h - the on-board pipeline of a fin-env controller: raw sensor samples and commands in, the policy's
 * observation out.
 *
 * C99, no heap, no I/O, fixed-size state. One call of fin_pipeline_observe per fin cycle does what the Python env
 * does between the sensor samples of that cycle and the observation (fin_env.sensing.suite's cycle aggregates, the
 * cycle-mode attitude EKF of fin_env.sensing.attitude_batch, the compass heading, depth and depth rate, the fin-model
 * speed and dead reckoning of fin_env.sensing.navigation, the leaky error integrals and fin_env.envs.rows'
 * observation layout).
 *
 * Every vehicle, sensor, EKF and dead-reckoning constant is in the generated header fin_pipeline_config.h
 * (agents/export/pipeline_c.py writes it for one vehicle and sensor configuration).
 *
 * Arithmetic: fin_real is double unless FIN_REAL_FLOAT is defined (the AVR build; avr-gcc's double is 32-bit).
 */
#ifndef FIN_PIPELINE_H
#define FIN_PIPELINE_H

#include <stdint.h>

#include "fin_pipeline_config.h"

#ifdef FIN_REAL_FLOAT
typedef float fin_real;
#else
typedef double fin_real;
#endif

/* One fin's command, in the action's units: each in [-1, 1]. */
typedef struct {
    fin_real thrust; /* signed thrust membership: > 0 max-thrust set, < 0 reverse set (-) */
    fin_real lift;   /* signed lift membership: > 0 up-lift set, < 0 down-lift set (-) */
    fin_real bias;   /* fin rotation bias as a fraction of FIN_BIAS_LIMIT_RAD (-); the bias is bias * limit (rad) */
} fin_command;

/* The raw sensor samples of one fin cycle, as the microcontroller reads them. */
typedef struct {
    /* accelerometer ADC counts per sample, body x, y, z; specific force = FIN_ACCEL_LSB_M_S2 * count (m/s^2) */
    int16_t accel_counts[FIN_N_SAMPLES][3];
    /* gyro counts per sample, roll p and pitch q, signed from the zero-rate count; the square-law conversion is
     * rate = FIN_GYRO_K_RAD_S * n * |n| (rad/s) */
    int16_t gyro_counts[FIN_N_SAMPLES][2];
    /* depth ADC count per sample; depth = FIN_DEPTH_LSB_M * (count - FIN_DEPTH_ZERO_COUNT) (m, down positive) */
    uint16_t depth_counts[FIN_N_SAMPLES];
    /* heading of each compass update of the cycle, in [-pi, pi) (rad), in time order (FIN_N_COMPASS per cycle; a
     * compass reporting tenths of a degree: heading = tenths * pi / 1800, wrapped into [-pi, pi)) */
    fin_real compass_rad[FIN_N_COMPASS];
    /* 1 when an external horizontal position fix arrived at the end of this cycle, else 0 */
    uint8_t has_fix;
    fin_real fix_north_m; /* the fix's north position (m), read when has_fix */
    fin_real fix_east_m;  /* the fix's east position (m), read when has_fix */
} fin_samples;

/* What the task asks for this cycle and what the vehicle commanded over the cycle that just ended. */
typedef struct {
    fin_real speed_mps;    /* commanded forward speed u_d (m/s) */
    fin_real heading_rad;  /* commanded heading psi_d (rad) */
    fin_real pitch_rad;    /* commanded pitch theta_d (rad) */
    uint8_t has_depth;     /* 1 when the task holds a depth, else 0 (the depth-error slot is then 0) */
    fin_real depth_m;      /* commanded depth d_d (m, down positive), read when has_depth */
    uint8_t has_target;    /* 1 when the task holds a target position, else 0 (the position-error slots are 0) */
    fin_real target_ned_m[3]; /* target position, north, east, down (m), read when has_target */
    /* the fin command applied over the cycle that just ended (the clipped action; all zero at the pre-launch
     * cycle): the observation's previous-action slots */
    fin_command previous[FIN_N_FINS];
    /* the fin command the fins ran over that cycle, the input of the fin-model speed estimate: the same as
     * previous on the vehicle; the simulator's stuck fins and actuator delay make them differ (the Python env's
     * speed model integrates what the fins ran) */
    fin_command actuated[FIN_N_FINS];
} fin_commands;

/* Everything the pipeline carries from one cycle to the next. */
typedef struct {
    int32_t cycles;           /* cycles observed since reset; 0: the next one is the pre-launch cycle */
    fin_real x[2];            /* attitude EKF state [phi, theta] (rad), mid-cycle with FIN_EKF_MID_CYCLE */
    fin_real p[2][2];         /* its covariance (rad^2) */
    fin_real prev_half[2];    /* second-half mean gyro rate [p, q] of the previous cycle (rad/s) */
    fin_real attitude[2];     /* cycle-end attitude estimate [phi, theta] (rad) */
    fin_real compass_last;    /* last compass heading of the previous cycle (rad) */
    uint8_t compass_has;      /* 1 once a compass heading has been seen */
    fin_real speed_mps;       /* fin-model surge speed at the end of the last cycle (m/s) */
    fin_real position[3];     /* dead-reckoned position, north, east, down (m) */
    fin_real variance_m2;     /* horizontal variance of the position (m^2) */
    fin_real depth_prev_m;    /* last cycle's mean depth (m) */
    fin_real integrals[2];    /* leaky integrals of the heading error (rad s) and the speed error (m) */
} fin_pipeline_state;

/*
 * Start an episode. launch_ned_m: the launch position, north, east, down (m); surge_speed_mps: the forward speed
 * at launch (m/s, 0 from hover). The next fin_pipeline_observe call must be the pre-launch calibration cycle: one
 * cycle of samples taken with the vehicle held at its launch state (it initialises the EKF from the
 * accelerometer; the observation it returns is the episode's first).
 */
void fin_pipeline_reset(fin_pipeline_state *s, const fin_real launch_ned_m[3], fin_real surge_speed_mps);

/*
 * One fin cycle: the cycle's samples and the commands in, the observation out (FIN_OBS_DIM floats, the slots of
 * fin_env.envs.spaces.Obs, then the previous command per fin: thrust, lift, bias).
 */
void fin_pipeline_observe(fin_pipeline_state *s, const fin_samples *samples, const fin_commands *commands, float *obs);

#endif /* FIN_PIPELINE_H */
