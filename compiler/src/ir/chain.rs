//! Kinematic chains and trees: joints, links and their numbers, as checked.

use super::Expr;

/// A kinematic chain or tree of revolute and prismatic joints.
#[derive(Clone, Debug, PartialEq)]
pub struct Chain {
    /// Gravity vector in the base frame, m/s².
    pub gravity: [f64; 3],
    /// Joints from the base outwards; joint i moves link i. A link's parent comes before it.
    pub joints: Vec<Joint>,
    /// Links, one per joint (each with its parent: a serial chain or a tree).
    pub links: Vec<Link>,
    /// Which joints carry an input, in input order.
    pub actuated: Vec<usize>,
    /// Equilibrium joint angles.
    pub equilibrium: Vec<f64>,
    /// Output i measures joint `output_joints[i]`.
    pub output_joints: Vec<usize>,
}

/// A revolute or prismatic joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// Its name (also the coordinate name).
    pub name: String,
    /// Rotation about, or translation along, its axis.
    pub kind: JointKind,
    /// The axis in the parent link frame: 0 = x, 1 = y, 2 = z.
    pub axis: usize,
    /// Joint limits, rad (revolute) or m (prismatic).
    pub limit: Option<(f64, f64)>,
}

/// What a joint's coordinate measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// An angle, rad; its input is a torque.
    Revolute,
    /// A displacement, m; its input is a force.
    Prismatic,
}

/// A rigid link; its frame sits at its joint, with the link running along +z.
#[derive(Clone, Debug, PartialEq)]
pub struct Link {
    /// Its name.
    pub name: String,
    /// Mass, kg.
    pub mass: Expr,
    /// Length along +z to the next joint, m.
    pub length: Expr,
    /// Centre of mass in the link frame, m.
    pub com: [Expr; 3],
    /// Principal inertia about the CoM (Ixx, Iyy, Izz), kg m².
    pub inertia: [Expr; 3],
    /// The link it hangs from (`None`: the base).
    pub parent: Option<usize>,
    /// Where its joint sits in the parent's frame (the base frame for the first link), m: the
    /// parent's tip (0, 0, length) unless given.
    pub origin: [Expr; 3],
}
