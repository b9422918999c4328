//! The design stage: linearisation about the equilibrium with A(φ), B(φ) kept symbolic, the
//! augmented models for joint state–parameter estimation, the checks of every plant and
//! controller at its design point, and the offline design by the runtime's routines. Its value
//! is [`Designed`]: the derived model with each controller's linearisation and design.

mod augment;
mod equations;
pub mod fused;

pub mod limits;
mod linearize;

pub use augment::{augment, Augmented};
pub use equations::{Apart, Equations, Estimation};
pub use linearize::{
    equilibrium, linearizations, linearize, rank, Equilibrium, Linearization, EQUILIBRIUM_TOLERANCE,
};

mod offline;
pub mod sanity;
#[cfg(test)]
mod tests;
pub mod verify;
pub use offline::{
    capacity, delay_samples, design_params, design_states, design_weight, hold_spec, hold_states,
    min_steps, offline, offline_at, DiscreteDesign, Observer, Offline, CAPACITY, MAX_CAPACITY,
};

use std::ops::Deref;

use crate::derive::Derived;
use crate::ir;

/// One controller's design: its design plant linearised at its design parameters, the offline
/// design on it, and every fact of the design that later stages print (codegen asks nothing
/// of the design stage but this).
#[derive(Clone, Debug)]
pub struct Design {
    /// The linearisation at the design point.
    pub linearization: Linearization,
    /// Gains, holds, predictor and estimator constants.
    pub offline: Offline,
    /// States of the design system l: the design plant's, then the integrators'.
    pub states: usize,
    /// Capacity of the runtime's design matrices ([`capacity`]).
    pub capacity: usize,
    /// The delay and the sampling delay in samples ([`delay_samples`]).
    pub delay_samples: (usize, usize),
    /// The minimum open-loop interval Δmin in samples ([`min_steps`]).
    pub min_steps: u32,
    /// The hold's generator ([`hold_spec`]).
    pub hold: ic_runtime::design::HoldSpec,
    /// The LQR state weight with the integrators' ([`design_weight`]).
    pub weight: ir::Mat,
    /// The operating point of the *controlled* plant at the design parameters, whatever model
    /// the design uses (u_eq: the RNEA torques of (4.14) for a chain).
    pub operating_point: Equilibrium,
    /// The limits (`constrain`), affine in the absolute state and input.
    pub limits: Vec<limits::LinearLimit>,
}

impl Design {
    /// The design of `c` from its linearisation and offline design.
    pub(crate) fn new(
        model: &Derived,
        c: &ir::Controller,
        linearization: Linearization,
        offline: Offline,
    ) -> Design {
        let plant = &model.plants[c.plant];
        let operating_point = equilibrium(plant, model.dynamics(c.plant), &c.params);
        let limits = limits::linear(plant, c, &linearization, &operating_point);
        Design {
            limits,
            linearization,
            offline,
            states: design_states(model, c),
            capacity: capacity(model, c),
            delay_samples: delay_samples(c),
            min_steps: min_steps(c),
            hold: hold_spec(&c.law),
            weight: design_weight(c),
            operating_point,
        }
    }
}

/// The design stage's value: a derived model whose every controller was checked and designed
/// once. It dereferences to [`Derived`] (and so to the model).
#[derive(Clone, Debug)]
pub struct Designed {
    derived: Derived,
    designs: Vec<Design>,
    equations: Vec<Equations>,
}

impl Designed {
    /// Puts a derived model, its designs (one per controller, in order) and its plants' printed
    /// equations (one per plant) together.
    pub(crate) fn new(
        derived: Derived,
        designs: Vec<Design>,
        equations: Vec<Equations>,
    ) -> Designed {
        Designed {
            derived,
            designs,
            equations,
        }
    }

    /// Plant `plant`'s printed equations: what codegen, the runner generator and the reports
    /// print of it.
    pub fn equations(&self, plant: ir::PlantId) -> &Equations {
        &self.equations[plant.0]
    }

    /// Every controller computes in `scalar` (`--scalar`, over the `scalar` statements): it
    /// changes what is emitted, not the design, which is always computed in f64.
    pub fn set_scalar(&mut self, scalar: ir::Scalar) {
        self.derived.set_scalar(scalar);
    }

    /// The design of controller `c`.
    pub fn design(&self, c: ir::ControllerId) -> &Design {
        &self.designs[c.0]
    }

    /// Controller `c` at parameter set `set` of its plant and its design there (`icc design
    /// --params`), on the linearisation the design stage made at that set.
    pub fn design_at(
        &self,
        c: ir::ControllerId,
        set: Option<&str>,
    ) -> Result<(ir::Controller, Offline), String> {
        let mut c = self.controllers[c.0].clone();
        c.params = self.plant_of(&c).param_values(set);
        c.param_set = set.map(str::to_string);
        let lin = self
            .equations(c.design_plant)
            .at(&design_params(self, &c))
            .ok_or("internal error: the design plant was not linearised at this parameter set")?;
        let offline = offline_at(self, &c, lin)?;
        Ok((c, offline))
    }
}

impl Deref for Designed {
    type Target = Derived;

    fn deref(&self) -> &Derived {
        &self.derived
    }
}
