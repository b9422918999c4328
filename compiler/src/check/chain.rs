//! Checking kinematic-chain plants: joints, links with mass, CoM, length and inertia.

use std::collections::BTreeMap;

use super::expr::Scope;
use super::plant::{mechanical_states, Decls, Parts};
use super::Checker;
use crate::diag::{Diagnostic, Span};
use crate::ir::{self, PlantKind};
use crate::syntax::ast::{self, Expr, ExprKind, Ident, PlantStmt};

/// Most joints (and links) a chain may have: derivation and generation stay within seconds and
/// a few hundred MB up to here (docs/language.md, Limits).
pub const MAX_CHAIN_LINKS: usize = 128;

impl Checker {
    pub(super) fn chain(
        &mut self,
        block: &ast::Block<PlantStmt>,
        d: &Decls<'_>,
        scope: &mut Scope,
    ) -> Option<Parts> {
        let joints = self.joints(block, d, scope)?;
        let coords: Vec<String> = joints.iter().map(|j| j.name.clone()).collect();
        let mut links: Vec<ir::Link> = Vec::new();
        let all: Vec<&str> = d.links.iter().map(|l| l.0.name.as_str()).collect();
        for &(name, parent, props, span) in &d.links {
            if name.name == "base" {
                self.diags.push(
                    Diagnostic::error(name.span, "a link cannot be named `base`", "reserved")
                        .with_note("`parent base` names the fixed base a tree hangs from"),
                );
                return None;
            }
            if links.iter().any(|l| l.name == name.name) {
                self.diags.push(
                    Diagnostic::error(
                        name.span,
                        format!("link `{}` is declared twice", name.name),
                        "a second link of this name",
                    )
                    .with_note("parents and pulls name links: each name must be unique"),
                );
                return None;
            }
            let parent = self.parent(name, parent, &links, &all)?;
            links.push(self.link(name, props, span, scope, (parent, &links))?);
        }
        let gravity = match d.gravity {
            Some((e, _)) => {
                let v = self.vector(e, 3, scope, &BTreeMap::new(), "gravity")?;
                [v[0], v[1], v[2]]
            }
            None => [0.0, 0.0, -9.81],
        };
        let (actuated, inputs) = self.actuation(d, &coords)?;
        let equilibrium = self.equilibrium(d, &coords, scope);
        let (outputs, output_joints) = self.outputs_as(
            d,
            block,
            &mechanical_states(&coords),
            "joint or joint velocity",
        );
        let states = mechanical_states(&coords);
        Some(Parts {
            states,
            inputs,
            outputs,
            kind: PlantKind::Chain(ir::Chain {
                gravity,
                joints,
                links,
                actuated,
                equilibrium,
                output_joints,
            }),
            actuator: None,
        })
    }

    /// The joints, at most [`MAX_CHAIN_LINKS`] of them, with one link each.
    fn joints(
        &mut self,
        block: &ast::Block<PlantStmt>,
        d: &Decls<'_>,
        scope: &Scope,
    ) -> Option<Vec<ir::Joint>> {
        let mut joints = Vec::new();
        for (name, kind, axis, limit) in &d.joints {
            let kind = match kind.name.as_str() {
                "prismatic" => ir::JointKind::Prismatic,
                _ => ir::JointKind::Revolute,
            };
            let axis = match axis.name.as_str() {
                "x" => 0,
                "y" => 1,
                _ => 2,
            };
            let what = format!("limits of joint `{}`", name.name);
            let limit = limit.and_then(|(lo, hi)| self.interval((lo, hi), scope, &what));
            joints.push(ir::Joint {
                name: name.name.clone(),
                kind,
                axis,
                limit,
            });
        }
        if joints.len() > MAX_CHAIN_LINKS {
            self.diags.push(
                Diagnostic::error(
                    d.joints[MAX_CHAIN_LINKS].0.span,
                    format!(
                        "chain `{}` has {} joints; at most {MAX_CHAIN_LINKS} are supported",
                        block.name.name,
                        joints.len()
                    ),
                    "beyond the limit",
                )
                .with_note(
                    "the limit bounds derivation time and memory (docs/language.md, Limits)",
                ),
            );
            return None;
        }
        if d.links.len() != joints.len() {
            let span = d.links.last().map_or(block.name.span, |l| l.3);
            self.diags.push(
                Diagnostic::error(
                    span,
                    format!(
                        "chain `{}` has {} joints but {} links",
                        block.name.name,
                        joints.len(),
                        d.links.len()
                    ),
                    "one link per joint",
                )
                .with_note("each `joint` moves the `link` declared after it"),
            );
            return None;
        }
        Some(joints)
    }

    /// The actuated joints (all unless `actuated` names them) and their inputs (unless
    /// declared: `tau_JOINT` for a revolute joint, `F_JOINT` for a prismatic one), one per
    /// actuated joint.
    fn actuation(&mut self, d: &Decls<'_>, coords: &[String]) -> Option<(Vec<usize>, Vec<String>)> {
        let candidates: Vec<&str> = coords.iter().map(String::as_str).collect();
        let mut actuated = Vec::new();
        if let Some((ids, _)) = &d.actuated {
            for id in ids {
                match coords.iter().position(|c| *c == id.name) {
                    Some(i) => actuated.push(i),
                    None => self.unknown("joint", id, &candidates),
                }
            }
        } else {
            actuated = (0..coords.len()).collect();
        }
        let inputs: Vec<String> = if d.inputs.is_empty() {
            actuated
                .iter()
                .map(|&i| {
                    // A prismatic joint is pushed by a force, a revolute one by a torque.
                    let prismatic = d.joints.get(i).is_some_and(|j| j.1.name == "prismatic");
                    format!("{}_{}", if prismatic { "F" } else { "tau" }, coords[i])
                })
                .collect()
        } else {
            d.inputs.iter().map(|i| i.name.clone()).collect()
        };
        if inputs.len() != actuated.len() {
            self.diags.push(Diagnostic::error(
                d.inputs[0].span,
                format!(
                    "{} inputs declared for {} actuated joints",
                    inputs.len(),
                    actuated.len()
                ),
                "one input per actuated joint",
            ));
            return None;
        }
        Some((actuated, inputs))
    }

    /// The link `name` hangs from: `parent NAME` (declared before it; `base` is the base), or
    /// else the link declared before it (the base for the first).
    fn parent(
        &mut self,
        name: &Ident,
        parent: Option<&Ident>,
        earlier: &[ir::Link],
        all: &[&str],
    ) -> Option<Option<usize>> {
        let Some(p) = parent else {
            return Some(earlier.len().checked_sub(1));
        };
        if p.name == "base" {
            return Some(None);
        }
        if let Some(i) = earlier.iter().position(|l| l.name == p.name) {
            return Some(Some(i));
        }
        if p.name == name.name {
            self.diags.push(Diagnostic::error(
                p.span,
                format!("link `{}` cannot hang from itself", name.name),
                "its own parent",
            ));
        } else if all.contains(&p.name.as_str()) {
            self.diags.push(
                Diagnostic::error(
                    p.span,
                    format!(
                        "link `{}` hangs from `{}`, which is declared after it",
                        name.name, p.name
                    ),
                    "declared later",
                )
                .with_note("declare a parent (its joint and link) before its children; closed chains cannot be written"),
            );
        } else {
            let mut candidates: Vec<&str> = earlier.iter().map(|l| l.name.as_str()).collect();
            candidates.push("base");
            self.unknown("link (declared before this one)", p, &candidates);
        }
        None
    }

    /// A link's numbers; `tree` is its parent and the links before it (for the default origin,
    /// the parent's tip).
    fn link(
        &mut self,
        name: &Ident,
        props: &[ast::Assign],
        span: Span,
        scope: &Scope,
        tree: (Option<usize>, &[ir::Link]),
    ) -> Option<ir::Link> {
        const PROPERTIES: [&str; 5] = ["mass", "length", "com", "inertia", "origin"];
        let get = |key: &str| props.iter().find(|a| a.name.name == key);
        for a in props {
            if !PROPERTIES.contains(&a.name.name.as_str()) {
                self.unknown("link property", &a.name, &PROPERTIES);
            }
        }
        let need = |this: &mut Self, key: &str| {
            this.diags.push(Diagnostic::error(
                span,
                format!("link `{}` has no `{key}`", name.name),
                format!("`{key}` missing"),
            ));
        };
        let Some(mass) = get("mass") else {
            need(self, "mass");
            return None;
        };
        let mass = self.lower(&mass.value, scope)?;
        let length = match get("length") {
            Some(a) => self.lower(&a.value, scope)?,
            None => {
                need(self, "length");
                return None;
            }
        };
        let com = match get("com") {
            Some(a) => self.expr_triple(&a.value, scope, "com")?,
            None => [
                ir::Expr::Num(0.0),
                ir::Expr::Num(0.0),
                mul_num(&length, 0.5),
            ],
        };
        let inertia = self.inertia(get("inertia"), &mass, &length, scope)?;
        self.physical(
            name,
            (get("mass"), get("inertia")),
            (&mass, &inertia),
            scope,
        )?;
        let (parent, earlier) = tree;
        let origin = match get("origin") {
            Some(a) => self.expr_triple(&a.value, scope, "origin")?,
            None => [
                ir::Expr::Num(0.0),
                ir::Expr::Num(0.0),
                parent.map_or(ir::Expr::Num(0.0), |p| earlier[p].length.clone()),
            ],
        };
        Some(ir::Link {
            name: name.name.clone(),
            mass,
            length,
            com,
            inertia,
            parent,
            origin,
        })
    }

    /// A link's mass is not negative and its principal moments of inertia are those of a body:
    /// none negative, each at most the sum of the other two (the triangle inequality every
    /// mass distribution satisfies), at the parameters' nominal values.
    fn physical(
        &mut self,
        name: &Ident,
        (mass_at, inertia_at): (Option<&ast::Assign>, Option<&ast::Assign>),
        (mass, inertia): (&ir::Expr, &[ir::Expr; 3]),
        scope: &Scope,
    ) -> Option<()> {
        let env = ir::Env {
            params: &scope.param_values,
            ..ir::Env::default()
        };
        let m = mass.eval(&env);
        let i = inertia.each_ref().map(|e| e.eval(&env));
        const BODY: &str = "principal moments of a body are non-negative and each is at most \
                            the sum of the other two";
        let problem = if m < 0.0 {
            let what = format!("link `{}` has a negative mass", name.name);
            Some((
                mass_at,
                what,
                format!("= {m} kg"),
                "a link's mass is positive, or zero",
            ))
        } else if let Some(k) = (0..3).find(|&k| i[k] < 0.0) {
            let axis = ["x", "y", "z"][k];
            let what = format!(
                "link `{}` has a negative moment of inertia about {axis}",
                name.name
            );
            Some((
                inertia_at,
                what,
                format!("I{axis}{axis} = {} kg·m²", i[k]),
                BODY,
            ))
        } else {
            let slack = 1e-12 * (i[0] + i[1] + i[2]);
            (0..3)
                .find(|&k| i[k] > i[(k + 1) % 3] + i[(k + 2) % 3] + slack)
                .map(|k| {
                    let axes = ["xx", "yy", "zz"];
                    let (a, b) = ((k + 1) % 3, (k + 2) % 3);
                    let what = format!("the inertia of link `{}` is not that of a body", name.name);
                    let label = format!(
                        "I{} = {} exceeds I{} + I{} = {}",
                        axes[k],
                        i[k],
                        axes[a],
                        axes[b],
                        i[a] + i[b]
                    );
                    (inertia_at, what, label, BODY)
                })
        };
        let Some((at, message, label, note)) = problem else {
            return Some(());
        };
        let span = at.map_or(name.span, |a| a.value.span);
        self.diags
            .push(Diagnostic::error(span, message, label).with_note(note));
        None
    }

    /// `inertia = rod` (a slender rod about its centre, m L²/12 across), `(Ixx, Iyy, Izz)` or
    /// one number for all three; none: a point mass.
    fn inertia(
        &mut self,
        inertia: Option<&ast::Assign>,
        mass: &ir::Expr,
        length: &ir::Expr,
        scope: &Scope,
    ) -> Option<[ir::Expr; 3]> {
        Some(match inertia {
            Some(a) if matches!(&a.value.kind, ExprKind::Var(v) if v.name == "rod") => {
                let rod = ir::Expr::Div(
                    Box::new(ir::Expr::Mul(
                        Box::new(mass.clone()),
                        Box::new(ir::Expr::Pow(
                            Box::new(length.clone()),
                            Box::new(ir::Expr::Num(2.0)),
                        )),
                    )),
                    Box::new(ir::Expr::Num(12.0)),
                );
                [rod.clone(), rod, ir::Expr::Num(0.0)]
            }
            Some(a) if matches!(a.value.kind, ExprKind::Tuple(_)) => {
                self.expr_triple(&a.value, scope, "inertia")?
            }
            Some(a) => {
                let s = self.lower(&a.value, scope)?;
                [s.clone(), s.clone(), s]
            }
            None => [ir::Expr::Num(0.0), ir::Expr::Num(0.0), ir::Expr::Num(0.0)],
        })
    }

    fn expr_triple(&mut self, e: &Expr, scope: &Scope, what: &str) -> Option<[ir::Expr; 3]> {
        match &e.kind {
            ExprKind::Tuple(items) if items.len() == 3 => {
                let (a, b, c) = (
                    self.lower(&items[0], scope),
                    self.lower(&items[1], scope),
                    self.lower(&items[2], scope),
                );
                Some([a?, b?, c?])
            }
            _ => {
                self.diags.push(Diagnostic::error(
                    e.span,
                    format!("`{what}` must be a triple (x, y, z)"),
                    "expected (x, y, z)",
                ));
                None
            }
        }
    }
}

fn mul_num(e: &ir::Expr, k: f64) -> ir::Expr {
    ir::Expr::Mul(Box::new(ir::Expr::Num(k)), Box::new(e.clone()))
}
