/*
 * Two models in one C program, through one static library (`icc build --c-abi
 * models/rotpen.icm models/tank.icm -o DIR`: libicc_capi.a carries Rust's `core` once).
 *
 * The tank (models/tank.icm) is integrated here in closed form: with the inflow q held over a
 * sample, h(t + T) = q/k + (h(t) − q/k)·exp(−k T / area). Its continuous controller `cc` (a
 * static instance) and its event-driven `smh` (in a context this program provides) each regulate
 * the level from 0.44 m to the operating point 0.4 m (a 4 V reading at 10 V/m) for 60 s; the
 * inflow that holds it is q = k·h = 0.004 m³/s. The rotary pendulum's `rt_smh_ekf`, in the
 * same program, is stepped at its operating point, where every command is its u_eq.
 *
 * Prints one summary line; exits 0 when the continuous loop's level is within 0.1 mm of 0.4 m
 * and its inflow within 1e-6 m³/s of 0.004, the event-driven loop's level within its 2 mm
 * trigger threshold and its inflow within 1e-5 m³/s (between events its hold runs open loop and
 * the tank's 50 s time constant is slow), and the pendulum's commands equal u_eq; 1 otherwise; 2
 * on an API error.
 *
 * Build: cc -std=c99 -O2 -IDIR/include two_models.c libicc_capi.a -lm
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "icc_gen_rotpen.h"
#include "icc_gen_tank.h"

static const double area = 0.5, k = 0.01, gain = 10.0;

static void check(int32_t code, const char *what) {
    if (code != ICC_OK) {
        printf("error %d in %s\n", (int)code, what);
        exit(2);
    }
}

/* 60 s of the tank under `step` from 0.44 m; the final level and inflow. */
typedef int32_t (*tank_step)(void *ctx, double t, const double *y, const double *w, double *u,
                             icc_tank_report *report);

static int32_t static_cc(void *ctx, double t, const double *y, const double *w, double *u,
                         icc_tank_report *report) {
    (void)ctx;
    return icc_tank_cc_step(t, y, w, u, report);
}

static void tank_loop(tank_step step, void *ctx, double *level, double *inflow, int *events) {
    const double T = ICC_TANK_CC_SAMPLE, w = 4.0;
    double h = 0.44, q = 0.0;
    icc_tank_report report;
    *events = 0;
    for (int i = 0; i < 6000; i++) {
        double y = gain * h;
        check(step(ctx, i * T, &y, &w, &q, &report), "tank step");
        *events += report.event;
        h = q / k + (h - q / k) * exp(-k * T / area);
    }
    *level = h;
    *inflow = q;
}

int main(void) {
    check(icc_tank_cc_init(), "icc_tank_cc_init");
    double cc_level, cc_inflow, smh_level, smh_inflow;
    int cc_events, smh_events;
    tank_loop(static_cc, NULL, &cc_level, &cc_inflow, &cc_events);

    size_t size = icc_tank_smh_context_size(), align = icc_tank_smh_context_align();
    void *raw = malloc(size + align);
    if (raw == NULL) return 2;
    void *ctx = (void *)(((uintptr_t)raw + align - 1) / align * align);
    check(icc_tank_smh_init_in(ctx), "icc_tank_smh_init_in");
    tank_loop(icc_tank_smh_step_in, ctx, &smh_level, &smh_inflow, &smh_events);
    free(raw);

    check(icc_rotpen_rt_smh_ekf_init(), "icc_rotpen_rt_smh_ekf_init");
    double x[ICC_ROTPEN_N_STATES], u_eq[ICC_ROTPEN_N_INPUTS], y_eq[ICC_ROTPEN_N_OUTPUTS];
    check(icc_rotpen_rt_smh_ekf_operating_point(x, u_eq, y_eq), "operating_point");
    int pendulum_equal = 0;
    for (int i = 0; i < 1000; i++) {
        double u[ICC_ROTPEN_N_INPUTS];
        check(icc_rotpen_rt_smh_ekf_step(i * ICC_ROTPEN_RT_SMH_EKF_SAMPLE, y_eq, y_eq, u, NULL),
              "rotpen step");
        int equal = 1;
        for (int j = 0; j < ICC_ROTPEN_N_INPUTS; j++) equal &= fabs(u[j] - u_eq[j]) < 1e-12;
        pendulum_equal += equal;
    }

    printf("cc_level %.9f cc_inflow %.9f cc_events %d smh_level %.9f smh_inflow %.9f "
           "smh_events %d pendulum_at_u_eq %d\n",
           cc_level, cc_inflow, cc_events, smh_level, smh_inflow, smh_events, pendulum_equal);
    int ok = fabs(cc_level - 0.4) < 1e-4 && fabs(smh_level - 0.4) < 2e-3 &&
             fabs(cc_inflow - 0.004) < 1e-6 && fabs(smh_inflow - 0.004) < 1e-5 &&
             pendulum_equal == 1000;
    return ok ? 0 : 1;
}
