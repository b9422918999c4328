//! A controller's estimator and redesign policy: the filter, its noise, the estimated
//! parameters and how they are read.

use std::collections::BTreeMap;

use super::ESTIMATOR_ITEMS;
use crate::check::expr::Scope;
use crate::check::Checker;
use crate::diag::{Diagnostic, Span};
use crate::ir::{self, Mat};
use crate::syntax::ast::{Arg, ControllerStmt, EstimatorItem, Expr, ExprKind, Ident};

impl Checker {
    pub(super) fn redesign(
        &mut self,
        id: &Ident,
        span: Span,
        law: &Option<ir::Law>,
        est: Option<&ir::Estimator>,
    ) -> Option<ir::Redesign> {
        let r = match id.name.as_str() {
            "never" => ir::Redesign::Never,
            "at_events" => ir::Redesign::AtEvents,
            "every_sample" => ir::Redesign::EverySample,
            "spread" => ir::Redesign::Spread,
            _ => {
                self.unknown(
                    "redesign policy",
                    id,
                    &["never", "at_events", "every_sample", "spread"],
                );
                return None;
            }
        };
        let continuous = law.as_ref().is_some_and(|l| !l.is_intermittent());
        if r == ir::Redesign::AtEvents && continuous {
            self.diags.push(Diagnostic::error(
                id.span,
                "a continuous controller has no events to redesign at",
                "use `every_sample`",
            ));
        }
        if r == ir::Redesign::Spread && continuous {
            self.diags.push(Diagnostic::error(
                id.span,
                "a continuous controller has no open-loop interval to spread a redesign over",
                "use `every_sample`",
            ));
        }
        if r == ir::Redesign::EverySample && law.as_ref().is_some_and(|l| l.is_intermittent()) {
            self.diags.push(Diagnostic::error(
                id.span,
                "an intermittent controller redesigns `at_events`",
                "use `at_events`",
            ));
        }
        if r != ir::Redesign::Never && est.is_none_or(|e| e.estimated.is_empty()) {
            self.diags.push(
                Diagnostic::error(span, "redesign needs estimated parameters", "nothing to adapt to")
                    .with_note("add an `ekf` or `ukf` estimator with `estimate PARAM`, or use `redesign never`"),
            );
        }
        Some(r)
    }

    pub(super) fn estimator(
        &mut self,
        stmt: &ControllerStmt,
        span: Span,
        plant: &ir::Plant,
        params: &[f64],
        scope: &Scope,
        mats: &BTreeMap<String, Mat>,
    ) -> Option<ir::Estimator> {
        let ControllerStmt::Estimator { kind, items } = stmt else {
            return None;
        };
        let kind = self.estimator_kind(kind, scope)?;
        let mut offsets = [Vec::new(), Vec::new()];
        let (estimated, reading, assigns) = self.estimator_items(items, plant, &mut offsets)?;
        let [disturbances, biases] = offsets;
        let linear = !kind.is_nonlinear();
        if !linear && !self.differentiable(plant, kind, span) {
            return None;
        }
        let offsets = disturbances.len() + biases.len();
        if linear && (!estimated.is_empty() || offsets > 0) {
            self.diags.push(linear_cannot_augment(span, kind));
            return None;
        }
        let (n, p) = (plant.states.len(), plant.outputs.len());
        let n_aug = n + estimated.len() + offsets;
        let x0_default = default_initial(plant, params, &estimated, reading, offsets);
        self.noise_given(kind, &assigns, span)?;
        // Each covariance is the identity unless given; R must be positive definite.
        let mut cov = |key: &str, size: usize, strict: bool, what: &str| -> Option<Mat> {
            let identity = || {
                (0..size)
                    .map(|i| (0..size).map(|j| f64::from(u8::from(i == j))).collect())
                    .collect()
            };
            match assigns.get(key) {
                Some(e) => self
                    .matrix(e, size, size, scope, mats, what)
                    .filter(|m| self.check_covariance(m, e.span, what, strict)),
                None => Some(identity()),
            }
        };
        let p0 = cov("P0", n_aug, false, "the initial covariance P0");
        let q = cov("Q", n_aug, false, "the process noise Q");
        let r = cov("R", p, true, "the measurement noise R");
        let x0_given = assigns.contains_key("x0");
        let x0 = match assigns.get("x0") {
            Some(e) => self.initial_estimate(e, plant, &estimated, reading, n_aug, scope, mats),
            None => Some(x0_default),
        };
        Some(ir::Estimator {
            kind,
            estimated,
            reading,
            p0: p0?,
            q: q?,
            r: r?,
            x0: x0?,
            x0_given,
            disturbances,
            biases,
        })
    }

    /// A stochastic filter's noise covariances decide what it believes: Q = I (a state that
    /// may jump by a metre each sample) silently made a well-measured lift fall over. They must
    /// be given; a Luenberger observer's Q and R are design weights, I by default.
    fn noise_given(
        &mut self,
        kind: ir::EstimatorKind,
        assigns: &BTreeMap<String, &Expr>,
        span: Span,
    ) -> Option<()> {
        if !kind.is_stochastic() {
            return Some(());
        }
        let missing: Vec<&str> = ["Q", "R"]
            .into_iter()
            .filter(|k| !assigns.contains_key(*k))
            .collect();
        if missing.is_empty() {
            return Some(());
        }
        self.diags.push(
            Diagnostic::error(
                span,
                format!(
                    "this estimator needs its noise covariances: {} not given",
                    missing.join(" and ")
                ),
                "no default would be right",
            )
            .with_note("Q is the process noise per sample (in the states' units squared), R the measurement noise (the outputs' units squared): e.g. `Q = 1e-8 * I; R = 1e-4 * I` for a well-known model and encoders of about 0.01 rad"),
        );
        None
    }

    /// Whether the plant's f is differentiated symbolically, as a nonlinear estimator needs;
    /// a diagnostic at the estimator if not (a chain beyond
    /// [`crate::ir::MAX_SYMBOLIC_JACOBIAN`] joints).
    fn differentiable(&mut self, plant: &ir::Plant, kind: ir::EstimatorKind, span: Span) -> bool {
        let max = crate::ir::MAX_SYMBOLIC_JACOBIAN;
        let Some(c) = plant.chain() else {
            return true;
        };
        if c.joints.len() <= max {
            return true;
        }
        self.diags.push(
            Diagnostic::error(
                span,
                format!(
                    "an {} on chain `{}` of {} joints: its Jacobian is derived for at most {max}",
                    kind.name(),
                    plant.name,
                    c.joints.len()
                ),
                "beyond the limit",
            )
            .with_note("f's symbolic Jacobian grows like N² in code (docs/language.md, Limits); measure the full state, or use `kalman` on the linearisation"),
        );
        false
    }

    pub(super) fn estimator_kind(&mut self, e: &Expr, scope: &Scope) -> Option<ir::EstimatorKind> {
        let (name, args): (&Ident, &[Arg]) = match &e.kind {
            ExprKind::Var(id) => (id, &[]),
            ExprKind::Call(id, args) => (id, args),
            _ => return None,
        };
        let kind = match name.name.as_str() {
            "luenberger" => ir::EstimatorKind::Luenberger,
            "kalman" => ir::EstimatorKind::Kalman,
            "ekf" => ir::EstimatorKind::Ekf,
            "ukf" => {
                let a = self.named_args(args, &["alpha", "beta", "kappa"], "ukf")?;
                let alpha = a
                    .get("alpha")
                    .map_or(Some(1e-3), |v| self.positive(v, scope, "the UKF α", true))?;
                if alpha > 1.0 {
                    let span = a.get("alpha").map_or(e.span, |v| v.span);
                    self.diags.push(Diagnostic::error(
                        span,
                        "the UKF α must lie in (0, 1]",
                        format!("= {alpha}"),
                    ));
                    return None;
                }
                let beta = a
                    .get("beta")
                    .map_or(Some(2.0), |v| self.positive(v, scope, "the UKF β", false))?;
                let kappa = a
                    .get("kappa")
                    .map_or(Some(0.0), |v| self.constant(v, scope))?;
                return Some(ir::EstimatorKind::Ukf { alpha, beta, kappa });
            }
            _ => {
                self.unknown("estimator", name, &["luenberger", "kalman", "ekf", "ukf"]);
                return None;
            }
        };
        if !args.is_empty() {
            self.diags.push(Diagnostic::error(
                e.span,
                format!("`{}` takes no arguments", name.name),
                "remove the arguments",
            ));
            return None;
        }
        Some(kind)
    }

    pub(super) fn estimated_param(&mut self, id: &Ident, plant: &ir::Plant) -> Option<usize> {
        let names: Vec<&str> = plant.params.iter().map(|p| p.name.as_str()).collect();
        let Some(i) = plant.param_index(&id.name) else {
            self.unknown("parameter", id, &names);
            return None;
        };
        let param = &plant.params[i];
        if !param.estimable {
            self.diags.push(
                Diagnostic::error(
                    id.span,
                    format!("parameter `{}` is not marked `estimate`", id.name),
                    "not estimable",
                )
                .with_label(param.span, "declared here")
                .with_note(format!(
                    "write `param {} = ... estimate` in plant `{}`",
                    id.name, plant.name
                )),
            );
            return None;
        }
        if !plant.mentions_param(i) {
            self.diags.push(
                Diagnostic::error(
                    id.span,
                    format!(
                        "parameter `{}` does not appear in the dynamics of `{}`",
                        id.name, plant.name
                    ),
                    "cannot be estimated",
                )
                .with_label(param.span, "declared here")
                .with_note("a parameter the outputs do not depend on is unobservable"),
            );
            return None;
        }
        Some(i)
    }
    /// The items of an estimator block: the estimated parameters, how they are held, and the
    /// assignments (`P0`, `Q`, `R`, `x0`), each at most once.
    #[allow(clippy::type_complexity)]
    fn estimator_items<'e>(
        &mut self,
        items: &'e [crate::syntax::ast::Stmt<EstimatorItem>],
        plant: &ir::Plant,
        offsets: &mut [Vec<usize>; 2],
    ) -> Option<(Vec<usize>, ir::ParamReading, BTreeMap<String, &'e Expr>)> {
        let mut estimated = Vec::new();
        let mut reading = ir::ParamReading::Value;
        let mut assigns: BTreeMap<String, &Expr> = BTreeMap::new();
        for item in items {
            match &item.kind {
                EstimatorItem::Estimate { names, reading: r } => {
                    for id in names {
                        if let Some(i) = self.estimated_param(id, plant) {
                            estimated.push(i);
                        }
                    }
                    match r.as_ref().map(|r| r.name.as_str()) {
                        None | Some("value") => {}
                        Some("factor") => reading = ir::ParamReading::Factor,
                        Some(_) => self.unknown("reading", r.as_ref()?, &["value", "factor"]),
                    }
                }
                EstimatorItem::Assign(a) => {
                    if !["P0", "Q", "R", "x0"].contains(&a.name.name.as_str()) {
                        self.unknown_statement(&a.name, "estimator", ESTIMATOR_ITEMS);
                    } else if assigns.insert(a.name.name.clone(), &a.value).is_some() {
                        self.diags.push(Diagnostic::error(
                            a.name.span,
                            format!("`{}` is given twice", a.name.name),
                            "second time",
                        ));
                    }
                }
                EstimatorItem::Offset { bias, targets } => {
                    let (names, what) = match bias {
                        false => (&plant.inputs, "input"),
                        true => (&plant.outputs, "output"),
                    };
                    let list = &mut offsets[usize::from(*bias)];
                    for id in targets {
                        match names.iter().position(|n| *n == id.name) {
                            Some(i) if list.contains(&i) => self.diags.push(Diagnostic::error(
                                id.span,
                                format!("`{}` is estimated twice", id.name),
                                "second time",
                            )),
                            Some(i) => list.push(i),
                            None => {
                                let candidates: Vec<&str> =
                                    names.iter().map(String::as_str).collect();
                                self.unknown(what, id, &candidates);
                            }
                        }
                    }
                }
                EstimatorItem::Unknown(id) => {
                    self.unknown_statement(id, "estimator", ESTIMATOR_ITEMS)
                }
            }
        }
        Some((estimated, reading, assigns))
    }

    /// `x0 = (...)`: the plant's states, then the estimated parameters (in their units, or
    /// as factors of the design values), then the disturbances and biases: `n_aug` entries.
    #[allow(clippy::too_many_arguments)]
    fn initial_estimate(
        &mut self,
        e: &Expr,
        plant: &ir::Plant,
        estimated: &[usize],
        reading: ir::ParamReading,
        n_aug: usize,
        scope: &Scope,
        mats: &BTreeMap<String, Mat>,
    ) -> Option<Vec<f64>> {
        if let ExprKind::Tuple(items) = &e.kind {
            let dims = self.dims.get(&plant.name).cloned().unwrap_or_default();
            for (k, item) in items.iter().enumerate() {
                let (name, want) = match k.checked_sub(plant.states.len()) {
                    None => (&plant.states[k], dims.states[k]),
                    Some(j) if j < estimated.len() => {
                        let i = estimated[j];
                        let want = match reading {
                            ir::ParamReading::Value => dims.params[i],
                            ir::ParamReading::Factor => Some(crate::check::dims::Dim::NONE),
                        };
                        (&plant.params[i].name, want)
                    }
                    Some(_) => break,
                };
                self.slot(item, want, &format!("the initial estimate of `{name}`"));
            }
        }
        self.vector(e, n_aug, scope, mats, "the initial estimate x0")
    }
}

/// The error for a linear estimator asked to estimate an augmented state.
fn linear_cannot_augment(span: Span, kind: ir::EstimatorKind) -> Diagnostic {
    Diagnostic::error(
        span,
        format!(
            "a {} estimator cannot estimate parameters, disturbances or biases",
            kind.name()
        ),
        "linear estimator",
    )
    .with_note("joint estimation of an augmented state needs `ekf` or `ukf` (3.76)–(3.77)")
}

/// The initial estimate without `x0`: the declared operating point, the estimated parameters'
/// design values (1 for `as factor`), and zero disturbances and biases.
fn default_initial(
    plant: &ir::Plant,
    params: &[f64],
    estimated: &[usize],
    reading: ir::ParamReading,
    offsets: usize,
) -> Vec<f64> {
    let mut x0 = plant.equilibrium_state();
    x0.extend(estimated.iter().map(|&i| match reading {
        ir::ParamReading::Factor => 1.0,
        ir::ParamReading::Value => params[i],
    }));
    x0.extend(std::iter::repeat_n(0.0, offsets));
    x0
}
