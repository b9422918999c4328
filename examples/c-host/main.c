/*
 * A C host stepping a generated controller: the §5.4 adaptive SMH controller `rt_smh_ekf` of
 * models/rotpen.icm (through its C ABI, `icc build --c-abi`) against the rotary pendulum
 * integrated here, in C, from its equations of motion written out by hand (thesis (5.1)–(5.4),
 * independent of icc's derivation), with the real-time parameter set of §5.4 and the SRV02's
 * ±10 V voltage limit (5.13).
 *
 * Protocol: 10 s at 1 kHz, the pendulum released at α = 12°, the arm reference a ±10° square
 * wave of period 10 s. Prints one summary line and exits 0 when the pendulum stayed up
 * (|α| < 20° throughout, < 3° over the last second), 1 otherwise, 2 on an API error.
 *
 * Build (see README.md): cc -std=c99 -O2 -I<crate>/include main.c <lib>.a -lm
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "icc_gen_rotpen.h"

/* §5.4 real-time parameters (Table 5.1 with m_p, l_p, J_p of the rig) and Table 5.2. */
static const double m_p = 0.127, l_p = 0.160, L_r = 0.216, J_p = 0.001, J_r = 0.001;
static const double D_r = 0.0024, D_p = 0.0024, g = 9.81;
static const double eta_g = 0.90, eta_m = 0.69, K_g = 70.0, k_t = 0.0077, k_m = 0.0077, R_m = 2.6;

/*
 * ẋ for x = (θ, α, θ̇, α̇) and arm torque τ. From T = ½(J_r + m L_r² + m l² sin²α) θ̇²
 * − m L_r l cos α θ̇ α̇ + ½(J_p + m l²) α̇² and V = m g l cos α, the Euler–Lagrange equations are
 *   a θ̈ − b cos α α̈ = τ − D_r θ̇ − a' α̇ θ̇ − b sin α α̇²
 *  −b cos α θ̈ + c α̈ = −D_p α̇ + ½ a' θ̇² + m g l sin α
 * with a = J_r + m L_r² + m l² sin²α, a' = da/dα = 2 m l² sin α cos α, b = m L_r l, c = J_p + m l².
 */
static void pendulum(const double x[4], double tau, double dx[4]) {
    double s = sin(x[1]), c = cos(x[1]);
    double a = J_r + m_p * L_r * L_r + m_p * l_p * l_p * s * s;
    double da = 2.0 * m_p * l_p * l_p * s * c;
    double b = m_p * L_r * l_p, cc = J_p + m_p * l_p * l_p;
    double r1 = tau - D_r * x[2] - da * x[3] * x[2] - b * s * x[3] * x[3];
    double r2 = -D_p * x[3] + 0.5 * da * x[2] * x[2] + m_p * g * l_p * s;
    double m12 = -b * c, det = a * cc - m12 * m12;
    dx[0] = x[2];
    dx[1] = x[3];
    dx[2] = (cc * r1 - m12 * r2) / det;
    dx[3] = (a * r2 - m12 * r1) / det;
}

/* The torque the motor delivers for commanded torque tau: voltage (5.13) limited to ±10 V. */
static double motor(double tau, double theta_dot) {
    double gain = eta_g * eta_m * K_g * k_t / R_m;
    double v = tau / gain + K_g * k_m * theta_dot;
    if (v > 10.0) v = 10.0;
    if (v < -10.0) v = -10.0;
    return gain * (v - K_g * k_m * theta_dot);
}

/* One sample of RK4 with 10 sub-steps, the torque held. */
static void integrate(double x[4], double tau, double h) {
    const int n = 10;
    double dt = h / n, k1[4], k2[4], k3[4], k4[4], t[4];
    for (int s = 0; s < n; s++) {
        pendulum(x, tau, k1);
        for (int i = 0; i < 4; i++) t[i] = x[i] + 0.5 * dt * k1[i];
        pendulum(t, tau, k2);
        for (int i = 0; i < 4; i++) t[i] = x[i] + 0.5 * dt * k2[i];
        pendulum(t, tau, k3);
        for (int i = 0; i < 4; i++) t[i] = x[i] + dt * k3[i];
        pendulum(t, tau, k4);
        for (int i = 0; i < 4; i++) x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

int main(void) {
    const double pi = 3.14159265358979323846, deg = pi / 180.0;
    const double h = ICC_ROTPEN_RT_SMH_EKF_SAMPLE;
    double x[ICC_ROTPEN_N_STATES] = {0.0, 12.0 * deg, 0.0, 0.0};
    int32_t rc = icc_rotpen_rt_smh_ekf_init();
    if (rc != ICC_OK) {
        fprintf(stderr, "init failed: %d\n", (int)rc);
        return 2;
    }
    /* A reset puts the controller back to its start-up state. */
    rc = icc_rotpen_rt_smh_ekf_reset();
    if (rc != ICC_OK) {
        fprintf(stderr, "reset failed: %d\n", (int)rc);
        return 2;
    }
    /* The pointer contract: a NULL array is refused, not dereferenced. */
    if (icc_rotpen_rt_smh_ekf_step(0.0, NULL, NULL, NULL, NULL) != ICC_E_NULL) {
        fprintf(stderr, "a NULL argument was not refused\n");
        return 2;
    }
    double max_alpha = 0.0, max_alpha_late = 0.0, u[ICC_ROTPEN_N_INPUTS] = {0.0};
    long events = 0, redesigns = 0, samples = (long)(10.0 / h + 0.5);
    for (long k = 0; k < samples; k++) {
        double t = k * h;
        double y[ICC_ROTPEN_N_OUTPUTS] = {x[0], x[1]};
        double w[ICC_ROTPEN_N_OUTPUTS] = {fmod(t, 10.0) < 5.0 ? -10.0 * deg : 10.0 * deg, 0.0};
        icc_rotpen_report report;
        rc = icc_rotpen_rt_smh_ekf_step(t, y, w, u, &report);
        if (rc != ICC_OK) {
            fprintf(stderr, "step failed at t = %.3f s: %d\n", t, (int)rc);
            return 2;
        }
        events += report.event;
        redesigns += report.redesigned;
        integrate(x, motor(u[0], x[2]), h);
        double a = fabs(x[1]);
        if (a > max_alpha) max_alpha = a;
        if (t >= 9.0 && a > max_alpha_late) max_alpha_late = a;
    }
    double theta_hat[ICC_ROTPEN_RT_SMH_EKF_N_PARAMETERS + 1];
    int32_t n = icc_rotpen_rt_smh_ekf_parameters(theta_hat, ICC_ROTPEN_RT_SMH_EKF_N_PARAMETERS);
    if (n != ICC_ROTPEN_RT_SMH_EKF_N_PARAMETERS) {
        fprintf(stderr, "parameters: %d\n", (int)n);
        return 2;
    }
    /* The context API: two instances in the caller's memory and the static one, stepped in
       lockstep on the same measurements, give the same commands (nothing is shared between
       instances), and a never-initialised context is refused. */
    if (icc_rotpen_rt_smh_ekf_context_align() > 16) {
        fprintf(stderr, "context alignment %zu\n", icc_rotpen_rt_smh_ekf_context_align());
        return 2;
    }
    size_t bytes = icc_rotpen_rt_smh_ekf_context_size();
    void *a_mem = calloc(1, bytes + 16), *b = calloc(1, bytes + 16);
    if (a_mem == NULL || b == NULL) return 2;
    void *a = (void *)(((uintptr_t)a_mem + 15) & ~(uintptr_t)15);
    void *b16 = (void *)(((uintptr_t)b + 15) & ~(uintptr_t)15);
    double y0[ICC_ROTPEN_N_OUTPUTS] = {0.0, 0.1}, w0[ICC_ROTPEN_N_OUTPUTS] = {0.0, 0.0};
    double ua[ICC_ROTPEN_N_INPUTS], ub[ICC_ROTPEN_N_INPUTS];
    if (icc_rotpen_rt_smh_ekf_step_in(b16, 0.0, y0, w0, ub, NULL) != ICC_E_NOT_INITIALISED) {
        fprintf(stderr, "a context never initialised was used\n");
        return 2;
    }
    if (icc_rotpen_rt_smh_ekf_init_in(a) != ICC_OK || icc_rotpen_rt_smh_ekf_init_in(b16) != ICC_OK) {
        fprintf(stderr, "init_in failed\n");
        return 2;
    }
    double us[ICC_ROTPEN_N_INPUTS];
    if (icc_rotpen_rt_smh_ekf_reset() != ICC_OK) return 2;
    long same = 0;
    for (long k = 0; k < 500; k++) {
        double y[ICC_ROTPEN_N_OUTPUTS] = {0.01 * sin(0.01 * k), 0.1 * cos(0.02 * k)};
        if (icc_rotpen_rt_smh_ekf_step_in(a, k * h, y, w0, ua, NULL) != ICC_OK) return 2;
        if (icc_rotpen_rt_smh_ekf_step_in(b16, k * h, y, w0, ub, NULL) != ICC_OK) return 2;
        if (icc_rotpen_rt_smh_ekf_step(k * h, y, w0, us, NULL) != ICC_OK) return 2;
        same += ua[0] == ub[0] && ua[0] == us[0];
    }
    free(a_mem);
    free(b);
    printf("samples %ld events %ld redesigns %ld max_alpha_deg %.3f late_alpha_deg %.3f theta %.6f m_p_factor %.4f contexts_agree %ld\n",
           samples, events, redesigns, max_alpha / deg, max_alpha_late / deg, x[0], theta_hat[0], same);
    return (max_alpha < 20.0 * deg && max_alpha_late < 3.0 * deg) ? 0 : 1;
}
