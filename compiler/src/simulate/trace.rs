//! The trace files a runner writes, as one schema: [`Schema::of`] gives the columns the runner
//! writes (its header) and every reader asks for a [`Column`], which a trace read against the
//! schema is sure to have — a column that is not there is an error, never an empty vector.

use std::path::Path;

use crate::ir::{self, Model, Scenario};
use crate::Failure;

/// One column of a trace (indices into the plant's outputs, inputs, states or parameters).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Column {
    /// `t`, s.
    Time,
    /// `ref.<output>`: the reference.
    Reference(usize),
    /// `y.<output>`: the true output (a rig's newest measurement in `icc run`).
    Output(usize),
    /// `ym.<output>`: what the controller was given.
    Measured(usize),
    /// `u.<input>`: the command.
    Input(usize),
    /// `x.<state>`: the true state (simulation only).
    State(usize),
    /// `xhat.<state>`: the state estimate.
    Estimate(usize),
    /// `phat.<param>`: a parameter estimate.
    ParamEstimate(usize),
    /// `p.<param>`: a parameter's true value (simulation only).
    ParamTruth(usize),
    /// `event`: 1 at an event.
    Event,
    /// `open_loop_interval`, s.
    OpenLoopInterval,
    /// `redesign`: 1 when the design was redone.
    Redesign,
    /// `redesign_failed`: 1 when a redesign failed.
    RedesignFailed,
    /// `estimator_status`: 0 corrected, 1 measurement rejected (not finite, or beyond the
    /// innovation gate), 2 covariance repaired, 3 numeric failure (the estimate was kept).
    EstimatorStatus,
    /// `qp`, for a controller with limits: 0 no QP (no event, or its limits inactive), 1
    /// solved, 2 the iteration bound reached, 3 infeasible (the input limits alone were
    /// kept), 4 the QP could not be built for the design in force.
    Qp,
    /// `qp_iterations`: the solve's iterations (0 without one).
    QpIterations,
    /// `compute_ns`: the step's compute time.
    ComputeNs,
}

impl Column {
    /// The column's name in the CSV header.
    pub fn name(self, plant: &ir::Plant) -> String {
        match self {
            Column::Time => "t".into(),
            Column::Reference(i) => format!("ref.{}", plant.outputs[i]),
            Column::Output(i) => format!("y.{}", plant.outputs[i]),
            Column::Measured(i) => format!("ym.{}", plant.outputs[i]),
            Column::Input(i) => format!("u.{}", plant.inputs[i]),
            Column::State(i) => format!("x.{}", plant.states[i]),
            Column::Estimate(i) => format!("xhat.{}", plant.states[i]),
            Column::ParamEstimate(i) => format!("phat.{}", plant.params[i].name),
            Column::ParamTruth(i) => format!("p.{}", plant.params[i].name),
            Column::Event => "event".into(),
            Column::OpenLoopInterval => "open_loop_interval".into(),
            Column::Redesign => "redesign".into(),
            Column::RedesignFailed => "redesign_failed".into(),
            Column::EstimatorStatus => "estimator_status".into(),
            Column::Qp => "qp".into(),
            Column::QpIterations => "qp_iterations".into(),
            Column::ComputeNs => "compute_ns".into(),
        }
    }
}

/// The columns of one controller's trace, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct Schema {
    /// The columns.
    pub columns: Vec<Column>,
    names: Vec<String>,
}

impl Schema {
    /// The trace of controller `c` in scenario `sc`; with `truth`, the true state and
    /// parameters (which only a simulation knows).
    pub fn of(model: &Model, sc: &Scenario, c: &ir::Controller, truth: bool) -> Schema {
        let p = model.plant_of(c);
        let (ny, nu, nx) = (p.outputs.len(), p.inputs.len(), p.states.len());
        let mut columns = vec![Column::Time];
        columns.extend((0..ny).map(Column::Reference));
        columns.extend((0..ny).map(Column::Output));
        columns.extend((0..ny).map(Column::Measured));
        columns.extend((0..nu).map(Column::Input));
        if truth {
            columns.extend((0..nx).map(Column::State));
        }
        columns.extend((0..nx).map(Column::Estimate));
        columns.extend(estimated(c).into_iter().map(Column::ParamEstimate));
        if truth {
            columns.extend(tracked_params(sc, c).into_iter().map(Column::ParamTruth));
        }
        columns.extend([
            Column::Event,
            Column::OpenLoopInterval,
            Column::Redesign,
            Column::RedesignFailed,
            Column::EstimatorStatus,
        ]);
        if c.limits.is_some() {
            columns.extend([Column::Qp, Column::QpIterations]);
        }
        columns.push(Column::ComputeNs);
        let names = columns.iter().map(|col| col.name(p)).collect();
        Schema { columns, names }
    }

    /// The CSV header line.
    pub fn header(&self) -> String {
        self.names.join(",")
    }
}

/// The estimated parameters of `c`.
fn estimated(c: &ir::Controller) -> Vec<usize> {
    c.estimator
        .as_ref()
        .map(|e| e.estimated.clone())
        .unwrap_or_default()
}

/// True parameters written to the trace: the estimated ones and the scheduled ones.
pub(super) fn tracked_params(sc: &Scenario, c: &ir::Controller) -> Vec<usize> {
    let mut v = estimated(c);
    v.extend(sc.changes.iter().map(|ch| ch.param));
    v.sort_unstable();
    v.dedup();
    v
}

/// Reads controller `ci`'s trace of scenario `sc` against its schema (`simulated`: written by
/// `icc sim`, with the true parameters; otherwise by `icc run`).
pub fn read_trace(
    model: &Model,
    sc: &Scenario,
    ci: ir::ControllerId,
    path: &Path,
    simulated: bool,
) -> Result<Trace, Failure> {
    Trace::read(
        path,
        Schema::of(model, sc, &model.controllers[ci], simulated),
    )
}

/// A trace read back against its schema: a row of numbers per sample, a value per column.
pub struct Trace {
    /// The columns, in order.
    pub schema: Schema,
    /// The numbers, column by column (one `Vec` per column of the schema, one entry per row;
    /// a short row reads as NaN in the columns it lacks).
    columns: Vec<Vec<f64>>,
}

impl Trace {
    /// Reads a trace CSV that must have exactly the columns of `schema`.
    pub fn read(path: &Path, schema: Schema) -> Result<Trace, Failure> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut lines = text.lines();
        let header = lines.next().unwrap_or_default();
        if header != schema.header() {
            return Err(Failure::bug(format!(
                "{} has the columns {header} where the runner writes {}",
                path.display(),
                schema.header()
            )));
        }
        let width = schema.columns.len();
        let mut columns = vec![Vec::new(); width];
        for line in lines {
            let mut values = line.split(',');
            for column in &mut columns {
                column.push(
                    values
                        .next()
                        .map_or(f64::NAN, |v| v.parse().unwrap_or(f64::NAN)),
                );
            }
        }
        Ok(Trace { schema, columns })
    }

    /// A column of the schema, or an error naming it.
    pub fn get(&self, column: Column) -> Result<Vec<f64>, Failure> {
        let i = self
            .schema
            .columns
            .iter()
            .position(|&c| c == column)
            .ok_or_else(|| Failure::bug(format!("the trace has no column {column:?}")))?;
        Ok(self.columns.get(i).cloned().unwrap_or_default())
    }

    /// Whether the schema has `column`.
    pub fn has(&self, column: Column) -> bool {
        self.schema.columns.contains(&column)
    }

    /// Output `i`'s true value and its reference.
    pub fn output(&self, i: usize) -> Result<(Vec<f64>, Vec<f64>), Failure> {
        Ok((
            self.get(Column::Output(i))?,
            self.get(Column::Reference(i))?,
        ))
    }
}
