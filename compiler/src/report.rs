//! Human-readable and JSON reports of derived results (`icc linearize`).

use serde_json::{json, Value};

use crate::design::{Designed, Linearization};
use crate::ir::{self, Mat};
use crate::mechanics::Dynamics;
use crate::sym::Var;

/// Everything `icc linearize` prints for one plant.
pub struct LinearReport {
    /// The plant's name.
    pub plant: String,
    /// Names.
    pub states: Vec<String>,
    /// Input names.
    pub inputs: Vec<String>,
    /// Output names.
    pub outputs: Vec<String>,
    /// The linearisation at the nominal parameters.
    pub lin: Linearization,
    /// Rank of the controllability matrix.
    pub controllable_rank: usize,
    /// Rank of the observability matrix.
    pub observable_rank: usize,
    /// Open-loop eigenvalues (re, im).
    pub eigenvalues: Vec<(f64, f64)>,
    /// Symbolic A(φ) and B(φ) entries that are not zero, rendered.
    pub symbolic: Vec<String>,
}

/// The report of plant `plant` of `model` linearised at its nominal parameters (or parameter set
/// `set`), as the design stage linearised it there; `None` if `set` is not one of the plant's.
pub fn linear_report(
    model: &Designed,
    plant: ir::PlantId,
    set: Option<&str>,
) -> Option<LinearReport> {
    let equations = model.equations(plant);
    let dynamics = &equations.dynamics;
    let plant = &model.plants[plant];
    let lin = equations.at(&plant.param_values(set))?.clone();
    // Empty when they cannot be computed (the report says so).
    let eigenvalues = lin.eigenvalues().unwrap_or_default();
    let symbolic = symbolic_entries(plant, dynamics, &lin);
    Some(LinearReport {
        plant: plant.name.clone(),
        states: plant.states.clone(),
        inputs: plant.inputs.clone(),
        outputs: plant.outputs.clone(),
        controllable_rank: lin.controllable_rank(),
        observable_rank: lin.observable_rank(),
        eigenvalues,
        symbolic,
        lin,
    })
}

fn symbolic_entries(plant: &ir::Plant, d: &Dynamics, lin: &Linearization) -> Vec<String> {
    let name = |v: Var| match v {
        Var::Param(i) => plant
            .params
            .get(i as usize)
            .map_or("?".into(), |p| p.name.clone()),
        other => format!("{other:?}"),
    };
    // Entries are named by their row's state and their column's state or input (no index base
    // to confuse with the JSON's 0-based arrays); an expression too long to read is elided.
    let mut out = Vec::new();
    let mut elided = 0;
    for (label, mat, cols) in [
        ("A", &lin.a_sym, &plant.states),
        ("B", &lin.b_sym, &plant.inputs),
    ] {
        let Some(mat) = mat else { continue };
        for (i, row) in mat.iter().enumerate() {
            for (j, &e) in row.iter().enumerate() {
                if d.graph.is_num(e, 0.0) {
                    continue;
                }
                let text = d.graph.display(e, &name);
                let (r, c) = (&plant.states[i], cols.get(j).map_or("?", String::as_str));
                if text.chars().count() > MAX_SHOWN {
                    elided += 1;
                    out.push(format!("{label}[{r}, {c}] = … ({} characters)", text.len()));
                } else {
                    out.push(format!("{label}[{r}, {c}] = {text}"));
                }
            }
        }
    }
    if elided > 0 {
        out.push(format!(
            "({elided} entries longer than {MAX_SHOWN} characters are elided; their values at the operating point are in the matrices above)"
        ));
    }
    out
}

/// The longest symbolic entry `icc linearize` prints in full.
const MAX_SHOWN: usize = 160;

fn fmt_matrix(name: &str, m: &Mat, rows: &[String], cols: &[String]) -> String {
    let mut s = format!(
        "{name} (rows {}, columns {}):\n",
        rows.join(", "),
        cols.join(", ")
    );
    for row in m {
        let cells: Vec<String> = row.iter().map(|v| format!("{v:>12.6}")).collect();
        s.push_str(&format!("  [{}]\n", cells.join(" ")));
    }
    s
}

impl LinearReport {
    /// The human format.
    pub fn text(&self) -> String {
        let n = self.states.len();
        let mut s = format!(
            "plant {} linearised about x = {:?}, u = {:?} (outputs y = {:?})\n\n",
            self.plant, self.lin.equilibrium.x, self.lin.equilibrium.u, self.lin.equilibrium.y
        );
        s.push_str(&fmt_matrix("A", &self.lin.a, &self.states, &self.states));
        s.push_str(&fmt_matrix("B", &self.lin.b, &self.states, &self.inputs));
        s.push_str(&fmt_matrix("C", &self.lin.c, &self.outputs, &self.states));
        s.push_str(&fmt_matrix("D", &self.lin.d, &self.outputs, &self.inputs));
        let eig: Vec<String> = self
            .eigenvalues
            .iter()
            .map(|(re, im)| {
                if *im == 0.0 {
                    format!("{re:.4}")
                } else {
                    format!("{re:.4}{im:+.4}i")
                }
            })
            .collect();
        s.push_str(&format!("\nopen-loop eigenvalues: {}\n", eig.join(", ")));
        let verdict = |r: usize| {
            if r == n {
                "full rank"
            } else {
                "rank deficient"
            }
        };
        s.push_str(&format!(
            "controllability rank {} of {n} ({})\n",
            self.controllable_rank,
            verdict(self.controllable_rank)
        ));
        s.push_str(&format!(
            "observability rank {} of {n} ({})\n",
            self.observable_rank,
            verdict(self.observable_rank)
        ));
        if !self.symbolic.is_empty() {
            s.push_str("\nA(φ), B(φ) at the equilibrium (non-zero entries):\n");
            for e in &self.symbolic {
                s.push_str(&format!("  {e}\n"));
            }
        }
        s
    }

    /// The JSON contract: matrices as arrays of rows plus the names in order.
    pub fn json(&self) -> Value {
        json!({
            "plant": self.plant,
            "states": self.states,
            "inputs": self.inputs,
            "outputs": self.outputs,
            "A": self.lin.a,
            "B": self.lin.b,
            "C": self.lin.c,
            "D": self.lin.d,
            "x_eq": self.lin.equilibrium.x,
            "u_eq": self.lin.equilibrium.u,
            "y_eq": self.lin.equilibrium.y,
            "eigenvalues": self.eigenvalues.iter().map(|(r, i)| [r, i]).collect::<Vec<_>>(),
            "controllable": self.controllable_rank == self.states.len(),
            "observable": self.observable_rank == self.states.len(),
        })
    }
}
