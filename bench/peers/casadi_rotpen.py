"""CasADi's generated C for the augmented rotary pendulum of models/rotpen.icm, the peer of
icc-bench's `rotpen.f`, `rotpen.f_jac` and `rotpen.rk4_jac`.

The model is written here from the thesis' Lagrangian (5.2)–(5.4), as a CasADi user would, not
from icc's output: x = [θ, α, θ̇, α̇, m_p, l_p] (the two estimated parameters held as values), u = τ,
the other parameters at their Table 5.1 values. CasADi derives the Euler–Lagrange equations,
their Jacobian and the RK4 step with its exact Jacobian, and writes them as C:

    f(x, u) -> xdot                  (the augmented model (3.77))
    f_jac(x, u) -> (xdot, J)         (J = ∂xdot/∂x, 6×6, column-major)
    rk4_jac(x, u) -> (x1, Phi)       (one RK4 step of h = 1 ms and ∂x1/∂x)
    ekf_step(x, P, u, y, Q, R) -> (x+, P+)
                                     (the EKF step (3.78)–(3.84): the RK4 prediction with its
                                     exact Jacobian F, P- = F P F' + Q, y = [θ, α], and the
                                     Joseph-form update, P, Q and R dense 6×6, 6×6, 2×2)

Usage: python casadi_rotpen.py OUT.c
"""
import sys

import casadi as ca

J_r, L_r, J_p, D_r, D_p, g = 0.001, 0.216, 0.008, 0.0024, 0.0024, 9.81
H = 0.001

x = ca.SX.sym("x", 6)
u = ca.SX.sym("u", 1)
q, qd, m_p, l_p = x[0:2], x[2:4], x[4], x[5]
theta, alpha = q[0], q[1]
thetad, alphad = qd[0], qd[1]

T = (
    0.5 * (J_r + m_p * L_r**2 + m_p * l_p**2 * ca.sin(alpha) ** 2) * thetad**2
    - m_p * L_r * l_p * ca.cos(alpha) * thetad * alphad
    + 0.5 * (J_p + m_p * l_p**2) * alphad**2
)
V = m_p * g * l_p * ca.cos(alpha)
Q = ca.vertcat(u[0] - D_r * thetad, -D_p * alphad)

# d/dt ∂T/∂q̇ − ∂T/∂q + ∂V/∂q = Q, i.e. M q̈ = Q + ∂T/∂q − ∂V/∂q − (∂(∂T/∂q̇)/∂q) q̇.
dT_dqd = ca.gradient(T, qd)
M = ca.jacobian(dT_dqd, qd)
rhs = Q + ca.gradient(T, q) - ca.gradient(V, q) - ca.mtimes(ca.jacobian(dT_dqd, q), qd)
qdd = ca.solve(M, rhs)
xdot = ca.vertcat(qd, qdd, 0, 0)

f = ca.Function("f", [x, u], [xdot])
J = ca.jacobian(xdot, x)
f_jac = ca.Function("f_jac", [x, u], [xdot, J])

k1 = f(x, u)
k2 = f(x + H / 2 * k1, u)
k3 = f(x + H / 2 * k2, u)
k4 = f(x + H * k3, u)
x1 = x + H / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
rk4_jac = ca.Function("rk4_jac", [x, u], [x1, ca.jacobian(x1, x)])

# The EKF step as a CasADi user writes it: one symbolic expression, so CasADi's code generator
# sees (and shares) everything from the RK4 stages to the update.
P = ca.SX.sym("P", 6, 6)
y = ca.SX.sym("y", 2)
Qn = ca.SX.sym("Q", 6, 6)
Rn = ca.SX.sym("R", 2, 2)
F = ca.jacobian(x1, x)
P_pred = ca.mtimes([F, P, F.T]) + Qn
Hm = ca.SX.zeros(2, 6)
Hm[0, 0] = 1
Hm[1, 1] = 1
S = ca.mtimes([Hm, P_pred, Hm.T]) + Rn
K = ca.mtimes(ca.mtimes(P_pred, Hm.T), ca.inv(S))
x_upd = x1 + ca.mtimes(K, y - ca.mtimes(Hm, x1))
IKH = ca.SX.eye(6) - ca.mtimes(K, Hm)
P_upd = ca.mtimes([IKH, P_pred, IKH.T]) + ca.mtimes([K, Rn, K.T])
ekf_step = ca.Function("ekf_step", [x, P, u, y, Qn, Rn], [x_upd, P_upd])

gen = ca.CodeGenerator(sys.argv[1], {"with_header": False, "casadi_real": "double", "casadi_int": "long long int"})
for fun in (f, f_jac, rk4_jac, ekf_step):
    gen.add(fun)
gen.generate()
