//! The derive stage: a checked [`ir::Model`] together with its plants' equations of motion,
//! derived once ([`mechanics::derive`]) and handed on to every later stage — the operating-point
//! and control checks, the offline design, code generation, the simulation runner and the
//! reports. No later stage derives again; a stage that adds expressions (Jacobians, an augmented
//! model) works on a [`Derived::graph_of`] copy of the plant's graph.

use std::ops::Deref;

use crate::ir;
use crate::mechanics::{self, Dynamics};

/// A checked model and, for each of its plants (by index into `model.plants`), its [`Dynamics`].
///
/// It dereferences to the model, so `derived.plants`, `derived.controller(name)` and the other
/// [`ir::Model`] accessors read through.
#[derive(Clone, Debug)]
pub struct Derived {
    model: ir::Model,
    dynamics: Vec<Dynamics>,
}

/// Derives every plant of `model` once.
pub fn derive(model: ir::Model) -> Derived {
    let dynamics = model.plants.iter().map(mechanics::derive).collect();
    Derived { model, dynamics }
}

impl Derived {
    /// See [`crate::Designed::set_scalar`].
    pub(crate) fn set_scalar(&mut self, scalar: ir::Scalar) {
        for c in &mut self.model.controllers {
            c.scalar = Some(scalar);
        }
    }

    /// The equations of plant `plant`.
    pub fn dynamics(&self, plant: ir::PlantId) -> &Dynamics {
        &self.dynamics[plant.0]
    }

    /// A copy of plant `plant`'s equations for a stage that extends its graph (a linearisation's
    /// Jacobians, an augmented model); the derivation itself is not repeated.
    pub fn graph_of(&self, plant: ir::PlantId) -> Dynamics {
        self.dynamics[plant.0].clone()
    }

    /// Replaces the model's warnings (the operating-point checks add theirs after derivation).
    pub(crate) fn set_warnings(&mut self, warnings: Vec<crate::diag::Diagnostic>) {
        self.model.warnings = warnings;
    }
}

impl Deref for Derived {
    type Target = ir::Model;

    fn deref(&self) -> &ir::Model {
        &self.model
    }
}
