/*
 * fin_pipeline.c - the on-board pipeline (see fin_pipeline.h). Each block names the Python function it mirrors; the
 * expressions keep that function's order of operations, so the host build (fin_real = double) reproduces the
 * Python env's observation to rounding.
 */
#include "fin_pipeline.h"

#include <math.h>

#if defined(__AVR__)
#include <avr/pgmspace.h>
#define FIN_ROM PROGMEM
#define FIN_ROM_REAL(v) ((fin_real)pgm_read_float(&(v)))
#define FIN_ROM_U8(v) pgm_read_byte(&(v))
#else
#define FIN_ROM
#define FIN_ROM_REAL(v) ((fin_real)(v))
#define FIN_ROM_U8(v) (v)
#endif

#define FIN_PI 3.14159265358979323846
#define FIN_N_SETS 5
#define FIN_ERROR_INTEGRAL_LIMIT 10.0
#define FIN_OBS_BOUND 1.0e3
#define FIN_N_SLOTS 20

/* library order of the kinematics sets (fin_env.dynamics.fins.SET_*) */
enum { SET_MAX_THRUST, SET_UP_LIFT, SET_DOWN_LIFT, SET_REVERSE, SET_IDLE };

/* per sample, the index into [previous heading, update 1, ...] of the compass heading it holds */
static const uint8_t compass_hold[FIN_N_SAMPLES] FIN_ROM = FIN_COMPASS_HOLD_INIT;
/* the fin-model speed estimate: inflow-speed grid (m/s) and each set's cycle-mean body x and z force (N) on it */
#if defined(__AVR__)
static const float speed_grid[FIN_SPEED_N_GRID] FIN_ROM = FIN_SPEED_GRID_INIT;
static const float set_x0[FIN_N_SETS][FIN_SPEED_N_GRID] FIN_ROM = FIN_SET_X0_INIT;
static const float set_z0[FIN_N_SETS][FIN_SPEED_N_GRID] FIN_ROM = FIN_SET_Z0_INIT;
#else
static const fin_real speed_grid[FIN_SPEED_N_GRID] = FIN_SPEED_GRID_INIT;
static const fin_real set_x0[FIN_N_SETS][FIN_SPEED_N_GRID] = FIN_SET_X0_INIT;
static const fin_real set_z0[FIN_N_SETS][FIN_SPEED_N_GRID] = FIN_SET_Z0_INIT;
#endif

/* ------------------------------------------------------------------------------------------------------------------
 * angles */

/* Python's float x % y (the result takes the sign of y) */
static fin_real py_mod(fin_real x, fin_real y) {
    fin_real m = (fin_real)fmod(x, y);
    if (m != 0.0 && ((m < 0.0) != (y < 0.0))) {
        m += y;
    }
    return m;
}

/* fin_env.sensing.suite._wrap: into [-pi, pi) as (angle + pi) mod 2 pi - pi */
static fin_real wrap_compass(fin_real angle) {
    const fin_real turn = 2.0 * FIN_PI;
    fin_real x = angle + FIN_PI;
    if (0.0 <= x && x < turn) {
        return x - FIN_PI;
    }
    if (turn <= x && x < 2.0 * turn) {
        return (x - turn) - FIN_PI;
    }
    if (-turn <= x && x < 0.0) {
        return (x + turn) - FIN_PI;
    }
    return py_mod(x, turn) - FIN_PI;
}

/* fin_env.envs.rows.wrap: into (-pi, pi] */
static fin_real wrap_half_open(fin_real angle) {
    const fin_real turn = 2.0 * FIN_PI;
    fin_real r;
    if (-FIN_PI < angle && angle <= FIN_PI) {
        return angle;
    }
    if (!isfinite(angle)) {
        return (fin_real)NAN;
    }
    r = py_mod(angle, turn);
    return r > FIN_PI ? r - turn : r;
}

static fin_real clip(fin_real v, fin_real lo, fin_real hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* ------------------------------------------------------------------------------------------------------------------
 * the cycle aggregates (fin_env.sensing.suite._sense_truth, hardware sensors) */

typedef struct {
    fin_real accel[3];     /* cycle mean specific force (m/s^2) */
    fin_real rate[2];      /* cycle mean gyro rate [p, q] (rad/s) */
    fin_real half0[2];     /* mean over the first half of the cycle (rad/s) */
    fin_real half1[2];     /* mean over the second half (rad/s) */
    fin_real yaw_rate;     /* compass-derivative yaw rate over the cycle (rad/s) */
    fin_real heading_last; /* last held compass heading (rad) */
    fin_real heading_mean; /* circular mean of the held headings (rad) */
    fin_real depth_last;   /* last depth sample (m) */
    fin_real depth_mean;   /* mean depth (m) */
} aggregates;

static void compass_aggregates(fin_pipeline_state *s, const fin_samples *in, aggregates *a) {
    fin_real h[FIN_N_COMPASS + 1];
    fin_real sin_sum = 0.0, cos_sum = 0.0, total;
    int first_block = !s->compass_has, i, j, n_intervals;
    for (i = 0; i < FIN_N_COMPASS; ++i) {
        h[i + 1] = in->compass_rad[i];
    }
    h[0] = first_block ? h[1] : s->compass_last;
    for (j = 0; j < FIN_N_SAMPLES; ++j) {
        i = FIN_ROM_U8(compass_hold[j]);
        sin_sum += (fin_real)sin(h[i]);
        cos_sum += (fin_real)cos(h[i]);
    }
    n_intervals = first_block ? FIN_N_COMPASS - 1 : FIN_N_COMPASS;
    total = wrap_compass(h[FIN_N_COMPASS] - h[0]);
    s->compass_last = h[FIN_N_COMPASS];
    s->compass_has = 1;
    a->yaw_rate = n_intervals > 0 ? total / ((fin_real)n_intervals * FIN_COMPASS_UPDATE_DT_S) : 0.0;
    a->heading_mean = (fin_real)atan2(sin_sum, cos_sum);
    a->heading_last = h[FIN_ROM_U8(compass_hold[FIN_N_SAMPLES - 1])];
}

static void cycle_aggregates(fin_pipeline_state *s, const fin_samples *in, aggregates *a) {
    int c, j;
    fin_real total, first, second, count;
    for (c = 0; c < 3; ++c) {
        total = 0.0;
        for (j = 0; j < FIN_N_SAMPLES; ++j) {
            total += FIN_ACCEL_LSB_M_S2 * (fin_real)in->accel_counts[j][c];
        }
        a->accel[c] = total / FIN_N_SAMPLES;
    }
    for (c = 0; c < 2; ++c) {
        first = 0.0;
        second = 0.0;
        for (j = 0; j < FIN_N_SAMPLES; ++j) {
            count = (fin_real)in->gyro_counts[j][c];
            if (j < FIN_N_HALF) {
                first += FIN_GYRO_K_RAD_S * count * (fin_real)fabs(count);
            } else {
                second += FIN_GYRO_K_RAD_S * count * (fin_real)fabs(count);
            }
        }
        a->rate[c] = (first + second) / FIN_N_SAMPLES;
        a->half0[c] = first / FIN_N_HALF;
        a->half1[c] = second / (FIN_N_SAMPLES - FIN_N_HALF);
    }
    total = 0.0;
    for (j = 0; j < FIN_N_SAMPLES; ++j) {
        count = clip((fin_real)in->depth_counts[j], 0.0, FIN_DEPTH_MAX_COUNT);
        a->depth_last = FIN_DEPTH_LSB_M * (count - FIN_DEPTH_ZERO_COUNT);
        total += a->depth_last;
    }
    a->depth_mean = total / FIN_N_SAMPLES;
    compass_aggregates(s, in, a);
}

/* ------------------------------------------------------------------------------------------------------------------
 * the attitude EKF, cycle mode (fin_env.sensing.attitude_batch._attitude_cycle and its helpers) */

static void rate_input_var(fin_real rp, fin_real rq, int n_avg, fin_real yaw_interval, fin_real var[3]) {
    var[0] = FIN_EKF_RATE_VAR / n_avg;
    var[1] = var[0];
    var[2] = 2.0 * FIN_EKF_HEADING_VAR / (yaw_interval * yaw_interval);
#if FIN_EKF_HONEST
    var[0] += FIN_EKF_RATE_FLOOR_VAR;
    var[1] += FIN_EKF_RATE_FLOOR_VAR;
    var[2] += FIN_EKF_RATE_FLOOR_VAR;
#if FIN_EKF_HARDWARE_GYRO
    {
        const fin_real k = FIN_EKF_SQUARE_LAW_K;
        fin_real t = k * (2.0 * (fin_real)sqrt(fabs(rp) / k) + 1.0);
        var[0] += t * t / 12.0;
        t = k * (2.0 * (fin_real)sqrt(fabs(rq) / k) + 1.0);
        var[1] += t * t / 12.0;
    }
#endif
#endif
    (void)rp;
    (void)rq;
}

/* Q = (q00, q01, q11) of NoisePolicy.process_cov at [phi, theta] */
static void process_cov(fin_real phi, fin_real theta, fin_real rp, fin_real rq, fin_real dt, int n_avg,
                        fin_real yaw_interval, fin_real q[3]) {
    fin_real v[3], s, c, t, dt2, model;
    rate_input_var(rp, rq, n_avg, yaw_interval, v);
    s = (fin_real)sin(phi);
    c = (fin_real)cos(phi);
    t = (fin_real)tan(theta);
    dt2 = dt * dt;
    model = FIN_EKF_MODEL_VAR * dt / FIN_EKF_MODEL_INTERVAL_S;
    q[0] = dt2 * (v[0] + t * t * (s * s * v[1] + c * c * v[2])) + model;
    q[1] = dt2 * s * c * t * (v[1] - v[2]);
    q[2] = dt2 * (c * c * v[1] + s * s * v[2]) + model;
}

/* the Euler step x + dt f(x, u) (fin_env.sensing.ekf.process_model) */
static void euler_step(fin_real phi, fin_real theta, fin_real p, fin_real q, fin_real r, fin_real dt, fin_real out[2]) {
    fin_real s = (fin_real)sin(phi), c = (fin_real)cos(phi), t = (fin_real)tan(theta);
    out[0] = phi + dt * (p + q * s * t + r * c * t);
    out[1] = theta + dt * (q * c - r * s);
}

/* P <- Phi P Phi^T + Q with Phi = I + dt df/dx at [phi, theta] */
static void covariance_step(fin_real phi, fin_real theta, fin_real q, fin_real r, fin_real dt, const fin_real qn[3],
                            const fin_real p[2][2], fin_real out[2][2]) {
    fin_real s = (fin_real)sin(phi), c = (fin_real)cos(phi), t = (fin_real)tan(theta);
    fin_real cth = (fin_real)cos(theta), sec2 = 1.0 / (cth * cth);
    fin_real f00 = 1.0 + dt * ((q * c - r * s) * t), f01 = dt * ((q * s + r * c) * sec2);
    fin_real f10 = dt * (-q * s - r * c), f11 = 1.0;
    fin_real a00 = f00 * p[0][0] + f01 * p[1][0], a01 = f00 * p[0][1] + f01 * p[1][1];
    fin_real a10 = f10 * p[0][0] + f11 * p[1][0], a11 = f10 * p[0][1] + f11 * p[1][1];
    out[0][0] = a00 * f00 + a01 * f01 + qn[0];
    out[0][1] = a00 * f10 + a01 * f11 + qn[1];
    out[1][0] = a10 * f00 + a11 * f01 + qn[1];
    out[1][1] = a10 * f10 + a11 * f11 + qn[2];
}

static void measurement_var(const fin_real z[3], fin_real r[3]) {
    const fin_real floor_var = 1e-4 * 1e-4;
    static const fin_real accel_var[3] = FIN_EKF_ACCEL_VAR_INIT;
    int i;
    for (i = 0; i < 3; ++i) {
        r[i] = accel_var[i] / FIN_N_SAMPLES + floor_var;
    }
#if FIN_EKF_HONEST
    {
        fin_real dev = (fin_real)sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2]) - FIN_GRAVITY_M_S2;
        for (i = 0; i < 3; ++i) {
            r[i] = r[i] + FIN_EKF_ACCEL_QUANT_VAR + FIN_EKF_DYNAMIC_VAR;
            r[i] = r[i] + FIN_EKF_NORM_GAIN * (dev * dev);
        }
    }
#endif
    (void)z;
}

/* the Joseph-form update of (x, P) with z = the cycle-mean specific force (attitude_batch._joseph_update) */
static void joseph_update(fin_real x[2], fin_real p[2][2], const fin_real z[3], const fin_real r[3]) {
    const fin_real g = FIN_GRAVITY_M_S2;
    fin_real sp = (fin_real)sin(x[0]), cp = (fin_real)cos(x[0]), st = (fin_real)sin(x[1]), ct = (fin_real)cos(x[1]);
    fin_real h[3][2], y[3], b[2][3], sm[3][3], cf[3][3], inv_det, k[2][3], m[2][2], a[2][2], kr[2][3], pn[2][2];
    int i, j;
    h[0][0] = 0.0;
    h[0][1] = g * ct;
    h[1][0] = -g * cp * ct;
    h[1][1] = g * sp * st;
    h[2][0] = g * sp * ct;
    h[2][1] = g * cp * st;
    y[0] = z[0] - g * st;
    y[1] = z[1] - (-g * ct * sp);
    y[2] = z[2] - (-g * ct * cp);
    for (i = 0; i < 2; ++i) {
        for (j = 0; j < 3; ++j) {
            b[i][j] = p[i][0] * h[j][0] + p[i][1] * h[j][1];
        }
    }
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            sm[i][j] = h[i][0] * b[0][j] + h[i][1] * b[1][j] + (i == j ? r[i] : 0.0);
        }
    }
    cf[0][0] = sm[1][1] * sm[2][2] - sm[1][2] * sm[2][1];
    cf[0][1] = sm[0][2] * sm[2][1] - sm[0][1] * sm[2][2];
    cf[0][2] = sm[0][1] * sm[1][2] - sm[0][2] * sm[1][1];
    cf[1][0] = sm[1][2] * sm[2][0] - sm[1][0] * sm[2][2];
    cf[1][1] = sm[0][0] * sm[2][2] - sm[0][2] * sm[2][0];
    cf[1][2] = sm[0][2] * sm[1][0] - sm[0][0] * sm[1][2];
    cf[2][0] = sm[1][0] * sm[2][1] - sm[1][1] * sm[2][0];
    cf[2][1] = sm[0][1] * sm[2][0] - sm[0][0] * sm[2][1];
    cf[2][2] = sm[0][0] * sm[1][1] - sm[0][1] * sm[1][0];
    inv_det = 1.0 / (sm[0][0] * cf[0][0] + sm[0][1] * cf[1][0] + sm[0][2] * cf[2][0]);
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            cf[i][j] *= inv_det;
        }
    }
    for (i = 0; i < 2; ++i) {
        for (j = 0; j < 3; ++j) {
            k[i][j] = b[i][0] * cf[0][j] + b[i][1] * cf[1][j] + b[i][2] * cf[2][j];
        }
    }
    x[0] = x[0] + (k[0][0] * y[0] + k[0][1] * y[1] + k[0][2] * y[2]);
    x[1] = x[1] + (k[1][0] * y[0] + k[1][1] * y[1] + k[1][2] * y[2]);
    for (i = 0; i < 2; ++i) {
        for (j = 0; j < 2; ++j) {
            m[i][j] = (i == j ? 1.0 : 0.0) - (k[i][0] * h[0][j] + k[i][1] * h[1][j] + k[i][2] * h[2][j]);
        }
    }
    for (i = 0; i < 2; ++i) {
        for (j = 0; j < 2; ++j) {
            a[i][j] = m[i][0] * p[0][j] + m[i][1] * p[1][j];
        }
        for (j = 0; j < 3; ++j) {
            kr[i][j] = k[i][j] * r[j];
        }
    }
    for (i = 0; i < 2; ++i) {
        for (j = 0; j < 2; ++j) {
            pn[i][j] = (a[i][0] * m[j][0] + a[i][1] * m[j][1]) + (kr[i][0] * k[j][0] + kr[i][1] * k[j][1] + kr[i][2] * k[j][2]);
        }
    }
    for (i = 0; i < 2; ++i) {
        for (j = 0; j < 2; ++j) {
            p[i][j] = pn[i][j];
        }
    }
}

static void attitude_cycle(fin_pipeline_state *s, const aggregates *a, int first) {
    fin_real up, uq, qn[3], xp[2], pn[2][2], rv[3];
    int i, j;
    if (first) {
        s->x[0] = (fin_real)atan2(-a->accel[1], -a->accel[2]);
        s->x[1] = (fin_real)atan2(a->accel[0], sqrt(a->accel[1] * a->accel[1] + a->accel[2] * a->accel[2]));
        s->p[0][0] = FIN_EKF_P0_VAR;
        s->p[0][1] = 0.0;
        s->p[1][0] = 0.0;
        s->p[1][1] = FIN_EKF_P0_VAR;
    } else {
#if FIN_EKF_MID_CYCLE
        up = 0.5 * (s->prev_half[0] + a->half0[0]);
        uq = 0.5 * (s->prev_half[1] + a->half0[1]);
#else
        up = a->rate[0];
        uq = a->rate[1];
#endif
        process_cov(s->x[0], s->x[1], up, uq, FIN_CYCLE_S, FIN_N_SAMPLES, FIN_CYCLE_S, qn);
        covariance_step(s->x[0], s->x[1], uq, a->yaw_rate, FIN_CYCLE_S, qn, (const fin_real(*)[2])s->p, pn);
        euler_step(s->x[0], s->x[1], up, uq, a->yaw_rate, FIN_CYCLE_S, xp);
        s->x[0] = xp[0];
        s->x[1] = xp[1];
        for (i = 0; i < 2; ++i) {
            for (j = 0; j < 2; ++j) {
                s->p[i][j] = pn[i][j];
            }
        }
        measurement_var(a->accel, rv);
        joseph_update(s->x, s->p, a->accel, rv);
    }
#if FIN_EKF_MID_CYCLE
    s->prev_half[0] = a->half1[0];
    s->prev_half[1] = a->half1[1];
    /* the cycle-end output: the posterior carried half a cycle ahead on the second-half rates, not fed back
     * (attitude_batch._extrapolate; its covariance is not part of the observation) */
    euler_step(s->x[0], s->x[1], a->half1[0], a->half1[1], a->yaw_rate, 0.5 * FIN_CYCLE_S, s->attitude);
#else
    s->attitude[0] = s->x[0];
    s->attitude[1] = s->x[1];
#endif
}

/* ------------------------------------------------------------------------------------------------------------------
 * the fin-model speed (fin_env.sensing.navigation.fin_model_speed_row and _surge_cycle) */

/* fin_env.dynamics.fins.compose_weights */
static void compose_weights(fin_real thrust, fin_real lift, fin_real w[FIN_N_SETS]) {
    fin_real w_t = (fin_real)fabs(thrust), w_l = (fin_real)fabs(lift), total;
    w_t = w_t < 1.0 ? w_t : 1.0;
    w_l = w_l < 1.0 ? w_l : 1.0;
    if (w_t + w_l > 1.0) {
#if FIN_COMPOSITION_NORMALIZE
        total = w_t + w_l;
        w_t /= total;
        w_l /= total;
#else
        w_t = 1.0 - w_l;
#endif
    }
    w[SET_MAX_THRUST] = thrust > 0.0 ? w_t : 0.0;
    w[SET_REVERSE] = thrust < 0.0 ? w_t : 0.0;
    w[SET_UP_LIFT] = lift > 0.0 ? w_l : 0.0;
    w[SET_DOWN_LIFT] = lift < 0.0 ? w_l : 0.0;
    total = 1.0 - w_t - w_l;
    w[SET_IDLE] = total > 0.0 ? total : 0.0;
}

/* navigation._interp: numpy.interp of one point, held beyond the ends */
static fin_real interp(fin_real x, const fin_real values[FIN_SPEED_N_GRID]) {
    int j = 0;
    fin_real g0, g1, slope;
    if (x < FIN_ROM_REAL(speed_grid[0])) {
        return values[0];
    }
    if (x >= FIN_ROM_REAL(speed_grid[FIN_SPEED_N_GRID - 1])) {
        return values[FIN_SPEED_N_GRID - 1];
    }
    while (FIN_ROM_REAL(speed_grid[j + 1]) <= x) {
        ++j;
    }
    g0 = FIN_ROM_REAL(speed_grid[j]);
    g1 = FIN_ROM_REAL(speed_grid[j + 1]);
    if (g0 == x) {
        return values[j];
    }
    slope = (values[j + 1] - values[j]) / (g1 - g0);
    return slope * (x - g0) + values[j];
}

/* one cycle of the surge equation driven by the command applied over it; returns the cycle-mean speed */
static fin_real fin_model_speed(fin_pipeline_state *s, const fin_command *cmd) {
    fin_real total_x[FIN_SPEED_N_GRID], w[FIN_N_SETS], c, sn, x0, z0, u, total, drag;
    const fin_real dt = FIN_CYCLE_S / FIN_SPEED_SUBSTEPS;
    int f, i, j;
    for (i = 0; i < FIN_SPEED_N_GRID; ++i) {
        total_x[i] = 0.0;
    }
    for (f = 0; f < FIN_N_FINS; ++f) {
        compose_weights(cmd[f].thrust, cmd[f].lift, w);
        c = (fin_real)cos(cmd[f].bias * FIN_BIAS_LIMIT_RAD);
        sn = (fin_real)sin(cmd[f].bias * FIN_BIAS_LIMIT_RAD);
        for (i = 0; i < FIN_SPEED_N_GRID; ++i) {
            x0 = 0.0;
            z0 = 0.0;
            for (j = 0; j < FIN_N_SETS; ++j) {
                x0 += w[j] * FIN_ROM_REAL(set_x0[j][i]);
                z0 += w[j] * FIN_ROM_REAL(set_z0[j][i]);
            }
            total_x[i] += 1.0 * (c * x0 + sn * z0);
        }
    }
    u = s->speed_mps;
    total = 0.5 * u;
    for (i = 0; i < FIN_SPEED_SUBSTEPS; ++i) {
        drag = FIN_X_U * u + FIN_X_UU * u * (fin_real)fabs(u);
        u += dt * (interp(u, total_x) + drag) / FIN_SURGE_MASS_KG;
        total += i < FIN_SPEED_SUBSTEPS - 1 ? u : 0.5 * u;
    }
    s->speed_mps = u;
    return total / FIN_SPEED_SUBSTEPS;
}

/* ------------------------------------------------------------------------------------------------------------------
 * the observation (fin_env.envs.rows.fill_observation_into) */

static void body_position_error(const fin_real att[2], fin_real heading, const fin_real d[3], fin_real out[3]) {
    fin_real cr = (fin_real)cos(0.5 * att[0]), sr = (fin_real)sin(0.5 * att[0]);
    fin_real cp = (fin_real)cos(0.5 * att[1]), sp = (fin_real)sin(0.5 * att[1]);
    fin_real cy = (fin_real)cos(0.5 * heading), sy = (fin_real)sin(0.5 * heading);
    fin_real q0 = cr * cp * cy + sr * sp * sy, q1 = sr * cp * cy - cr * sp * sy;
    fin_real q2 = cr * sp * cy + sr * cp * sy, q3 = cr * cp * sy - sr * sp * cy;
    /* R(q)^T d = rotate_body_to_ned(q0, -q1, -q2, -q3, d) */
    q1 = -q1;
    q2 = -q2;
    q3 = -q3;
    out[0] = (1.0 - 2.0 * (q2 * q2 + q3 * q3)) * d[0] + 2.0 * (q1 * q2 - q0 * q3) * d[1] + 2.0 * (q1 * q3 + q0 * q2) * d[2];
    out[1] = 2.0 * (q1 * q2 + q0 * q3) * d[0] + (1.0 - 2.0 * (q1 * q1 + q3 * q3)) * d[1] + 2.0 * (q2 * q3 - q0 * q1) * d[2];
    out[2] = 2.0 * (q1 * q3 - q0 * q2) * d[0] + 2.0 * (q2 * q3 + q0 * q1) * d[1] + (1.0 - 2.0 * (q1 * q1 + q2 * q2)) * d[2];
}

/* ------------------------------------------------------------------------------------------------------------------
 * the API */

void fin_pipeline_reset(fin_pipeline_state *s, const fin_real launch_ned_m[3], fin_real surge_speed_mps) {
    int i;
    s->cycles = 0;
    for (i = 0; i < 2; ++i) {
        s->x[i] = 0.0;
        s->prev_half[i] = 0.0;
        s->attitude[i] = 0.0;
        s->integrals[i] = 0.0;
        s->p[i][0] = 0.0;
        s->p[i][1] = 0.0;
    }
    s->compass_last = 0.0;
    s->compass_has = 0;
    s->speed_mps = surge_speed_mps;
    for (i = 0; i < 3; ++i) {
        s->position[i] = launch_ned_m[i];
    }
    s->variance_m2 = 0.0;
    s->depth_prev_m = 0.0;
}

void fin_pipeline_observe(fin_pipeline_state *s, const fin_samples *samples, const fin_commands *commands, float *obs) {
    aggregates a;
    fin_real buf[FIN_OBS_DIM], speed, horizontal, depth_rate, heading, error, gain, fix[2], delta[3];
    int first = s->cycles == 0, finite = 1, i, f;

    cycle_aggregates(s, samples, &a);
    attitude_cycle(s, &a, first);
    /* fin_env.sensing.navigation.navigation_row */
    if (first) {
        speed = s->speed_mps;
        depth_rate = 0.0;
    } else {
        speed = fin_model_speed(s, commands->actuated);
        horizontal = speed * FIN_CYCLE_S * (fin_real)cos(s->attitude[1]);
        s->position[0] += horizontal * (fin_real)cos(a.heading_mean);
        s->position[1] += horizontal * (fin_real)sin(a.heading_mean);
        s->position[2] = a.depth_last;
        s->variance_m2 += (FIN_DR_SPEED_STD_MPS * FIN_CYCLE_S) * (FIN_DR_SPEED_STD_MPS * FIN_CYCLE_S) +
                          (horizontal * FIN_DR_HEADING_STD_RAD) * (horizontal * FIN_DR_HEADING_STD_RAD);
        if (samples->has_fix) {
            gain = s->variance_m2 / (s->variance_m2 + FIN_DR_FIX_STD_M * FIN_DR_FIX_STD_M);
            fix[0] = samples->fix_north_m;
            fix[1] = samples->fix_east_m;
            for (i = 0; i < 2; ++i) {
                s->position[i] += gain * (fix[i] - s->position[i]);
            }
            s->variance_m2 *= 1.0 - gain;
        }
        depth_rate = (a.depth_mean - s->depth_prev_m) / FIN_CYCLE_S;
    }
    s->depth_prev_m = a.depth_mean;
    heading = a.heading_last <= -FIN_PI ? FIN_PI : a.heading_last;
    /* fin_env.envs.rows.integrate_errors (not at the pre-launch cycle) */
    if (!first) {
        error = wrap_half_open(commands->heading_rad - heading);
        s->integrals[0] = clip(FIN_ERROR_DECAY * s->integrals[0] + FIN_CYCLE_S * error, -FIN_ERROR_INTEGRAL_LIMIT,
                               FIN_ERROR_INTEGRAL_LIMIT);
        error = commands->speed_mps - speed;
        s->integrals[1] = clip(FIN_ERROR_DECAY * s->integrals[1] + FIN_CYCLE_S * error, -FIN_ERROR_INTEGRAL_LIMIT,
                               FIN_ERROR_INTEGRAL_LIMIT);
    }
    /* fin_env.envs.rows.fill_observation_into */
    error = commands->heading_rad - heading;
    buf[0] = s->attitude[0];
    buf[1] = s->attitude[1];
    buf[2] = (fin_real)sin(error);
    buf[3] = (fin_real)cos(error);
    buf[4] = a.rate[0];
    buf[5] = a.rate[1];
    buf[6] = a.yaw_rate;
    buf[7] = commands->has_depth ? commands->depth_m - a.depth_last : 0.0;
    buf[8] = depth_rate;
    buf[9] = commands->speed_mps - speed;
    buf[10] = speed;
    for (i = 0; i < 3; ++i) {
        buf[11 + i] = a.accel[i];
    }
    buf[14] = commands->pitch_rad;
    if (commands->has_target) {
        for (i = 0; i < 3; ++i) {
            delta[i] = commands->target_ned_m[i] - s->position[i];
        }
        body_position_error(s->attitude, heading, delta, &buf[15]);
    } else {
        buf[15] = 0.0;
        buf[16] = 0.0;
        buf[17] = 0.0;
    }
    buf[18] = s->integrals[0];
    buf[19] = s->integrals[1];
    for (f = 0; f < FIN_N_FINS; ++f) {
        buf[FIN_N_SLOTS + 3 * f] = commands->previous[f].thrust;
        buf[FIN_N_SLOTS + 3 * f + 1] = commands->previous[f].lift;
        buf[FIN_N_SLOTS + 3 * f + 2] = commands->previous[f].bias;
    }
    for (i = 0; i < FIN_OBS_DIM; ++i) {
        if (!isfinite(buf[i])) {
            finite = 0;
        }
    }
    for (i = 0; i < FIN_OBS_DIM; ++i) {
        obs[i] = finite ? (float)clip(buf[i], -FIN_OBS_BOUND, FIN_OBS_BOUND) : 0.0f;
    }
    s->cycles += 1;
}
