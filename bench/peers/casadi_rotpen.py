"""CasADi's generated C for the augmented rotary pendulum of models/rotpen.icm, the peer of
icc-bench's `rotpen.f`, `rotpen.f_jac` and `rotpen.rk4_jac`.

The model is written here from the thesis' Lagrangian (5.2)–(5.4), as a CasADi user would, not
from icc's output: x = [θ, α, θ̇, α̇, m_p, l_p] (the two estimated parameters held as values), u = τ,
the other parameters at their Table 5.1 values. CasADi derives the Euler–Lagrange equations,
their Jacobian and the RK4 step with its exact Jacobian, and writes them as C:

    f(x, u) -> xdot                  (the augmented model (3.77))
    f_jac(x, u) -> (xdot, J)         (J = ∂xdot/∂x, 6×6, column-major)
    rk4_jac(x, u) -> (x1, Phi)       (one RK4 step of h = 1 ms and ∂x1/∂x)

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

gen = ca.CodeGenerator(sys.argv[1], {"with_header": False, "casadi_real": "double", "casadi_int": "long long int"})
for fun in (f, f_jac, rk4_jac):
    gen.add(fun)
gen.generate()
