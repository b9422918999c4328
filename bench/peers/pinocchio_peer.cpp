// The benchmark's Pinocchio peer: a chain or tree described by plain arrays (the same numbers
// icc reads from the .icm file) built as a pinocchio::Model, and its ABA and RNEA behind a C
// ABI that `icc-bench --peers` loads with dlopen. Built by bench/peers/setup.
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/rnea.hpp>

namespace pin = pinocchio;

struct Peer {
    pin::Model model;
    pin::Data data;
    Eigen::VectorXd q, v, x;
    explicit Peer(pin::Model m) : model(std::move(m)), data(model), q(model.nq), v(model.nv), x(model.nv) {}
};

extern "C" {

// Joint i: kind 0 revolute, 1 prismatic; axis 0/1/2 = x/y/z; parent -1 for the base;
// origin (3 per joint) in the parent's frame; mass, CoM (3) and principal inertia about the
// CoM (3) of the body it moves; gravity (3) in the base frame.
void *pin_new(int n, const int *parent, const int *kind, const int *axis, const double *origin,
              const double *mass, const double *com, const double *inertia, const double *gravity) {
    pin::Model model;
    for (int i = 0; i < n; ++i) {
        pin::SE3 placement(Eigen::Matrix3d::Identity(),
                           Eigen::Vector3d(origin[3 * i], origin[3 * i + 1], origin[3 * i + 2]));
        pin::JointIndex p = parent[i] < 0 ? 0 : pin::JointIndex(parent[i] + 1);
        std::string name = "j" + std::to_string(i);
        pin::JointIndex id;
        if (kind[i] == 0) {
            if (axis[i] == 0) id = model.addJoint(p, pin::JointModelRX(), placement, name);
            else if (axis[i] == 1) id = model.addJoint(p, pin::JointModelRY(), placement, name);
            else id = model.addJoint(p, pin::JointModelRZ(), placement, name);
        } else {
            if (axis[i] == 0) id = model.addJoint(p, pin::JointModelPX(), placement, name);
            else if (axis[i] == 1) id = model.addJoint(p, pin::JointModelPY(), placement, name);
            else id = model.addJoint(p, pin::JointModelPZ(), placement, name);
        }
        Eigen::Matrix3d ic = Eigen::Vector3d(inertia[3 * i], inertia[3 * i + 1], inertia[3 * i + 2]).asDiagonal();
        pin::Inertia body(mass[i], Eigen::Vector3d(com[3 * i], com[3 * i + 1], com[3 * i + 2]), ic);
        model.appendBodyToJoint(id, body, pin::SE3::Identity());
    }
    model.gravity.linear(Eigen::Vector3d(gravity[0], gravity[1], gravity[2]));
    return new Peer(std::move(model));
}

void pin_free(void *peer) { delete static_cast<Peer *>(peer); }

// q̈ = ABA(q, v, τ).
void pin_aba(void *handle, const double *q, const double *v, const double *tau, double *qdd) {
    Peer &p = *static_cast<Peer *>(handle);
    const int n = p.model.nv;
    for (int i = 0; i < n; ++i) { p.q[i] = q[i]; p.v[i] = v[i]; p.x[i] = tau[i]; }
    pin::aba(p.model, p.data, p.q, p.v, p.x);
    for (int i = 0; i < n; ++i) qdd[i] = p.data.ddq[i];
}

// τ = RNEA(q, v, a).
void pin_rnea(void *handle, const double *q, const double *v, const double *a, double *tau) {
    Peer &p = *static_cast<Peer *>(handle);
    const int n = p.model.nv;
    for (int i = 0; i < n; ++i) { p.q[i] = q[i]; p.v[i] = v[i]; p.x[i] = a[i]; }
    pin::rnea(p.model, p.data, p.q, p.v, p.x);
    for (int i = 0; i < n; ++i) tau[i] = p.data.tau[i];
}
}
