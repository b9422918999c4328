//! The pest front end: one `parse_<rule>` function per grammar rule, converting at once to the
//! owned AST. Operator precedence is applied here by an iterative shunting-yard, so no input can
//! exhaust the stack.

use pest::iterators::Pair;
use pest::Parser;

mod errors;

use errors::{pest_error, pre_scan};

use super::ast::*;
use crate::diag::{Diagnostic, Span};

#[derive(pest_derive::Parser)]
#[grammar = "syntax/icm.pest"]
struct IcmParser;

/// Brackets may nest this deep; deeper input is rejected before pest sees it.
pub const MAX_NESTING: usize = 64;
/// Expressions may be this deep after precedence is applied.
const MAX_EXPR_DEPTH: usize = 256;

type Result<T> = std::result::Result<T, Diagnostic>;

/// Parses one file's text. `file` is its index in the source map, used in every span.
pub fn parse_file(file: u32, text: &str) -> std::result::Result<File, Vec<Diagnostic>> {
    pre_scan(file, text).map_err(|d| vec![d])?;
    let mut pairs =
        IcmParser::parse(Rule::file, text).map_err(|e| vec![pest_error(file, text, e)])?;
    let Some(top) = pairs.next() else {
        return Ok(File::default());
    };
    let ctx = Ctx { file };
    let mut items = Vec::new();
    let mut errors = Vec::new();
    for pair in top.into_inner() {
        if pair.as_rule() == Rule::EOI {
            continue;
        }
        match ctx.parse_item(pair) {
            Ok(item) => items.push(item),
            Err(d) => errors.push(d),
        }
    }
    if errors.is_empty() {
        Ok(File { items })
    } else {
        Err(errors)
    }
}

struct Ctx {
    file: u32,
}

fn inner(pair: Pair<'_, Rule>) -> Vec<Pair<'_, Rule>> {
    pair.into_inner().collect()
}

impl Ctx {
    /// Where `pair` was written, without the whitespace an implicit skip before a trailing
    /// optional part (`ident ~ (":" ~ unit)?`) leaves inside a rule's match.
    fn span(&self, pair: &Pair<'_, Rule>) -> Span {
        let s = pair.as_span();
        let trailing = s.as_str().len() - s.as_str().trim_end().len();
        Span::new(self.file, s.start(), s.end() - trailing)
    }

    fn ident(&self, pair: Pair<'_, Rule>) -> Ident {
        Ident {
            name: pair.as_str().to_string(),
            span: self.span(&pair),
        }
    }

    /// `ident_list = { ident ~ ("," ~ ident)* }`
    fn parse_ident_list(&self, pair: Pair<'_, Rule>) -> Vec<Ident> {
        pair.into_inner().map(|p| self.ident(p)).collect()
    }

    /// `decl ~ ("," ~ decl)*` after the statement's keyword.
    fn parse_decls(&self, pair: Pair<'_, Rule>) -> Result<Vec<Decl>> {
        pair.into_inner()
            .filter(|p| p.as_rule() == Rule::decl)
            .map(|p| {
                let mut it = p.into_inner();
                let name = self.ident(it.next().map_or_else(unreachable_shape, Ok)?);
                let unit = it.next().map(|u| (u.as_str().to_string(), self.span(&u)));
                Ok(Decl { name, unit })
            })
            .collect()
    }

    /// `item = _{ import | plant | controller | scenario | unknown_item }`
    fn parse_item(&self, pair: Pair<'_, Rule>) -> Result<Item> {
        let span = self.span(&pair);
        match pair.as_rule() {
            Rule::import => {
                let s = inner(pair)
                    .into_iter()
                    .find(|p| p.as_rule() == Rule::string)
                    .map(|p| p.as_str().trim_matches('"').to_string())
                    .unwrap_or_default();
                Ok(Item::Import(s, span))
            }
            Rule::plant => {
                let block = self.parse_block(pair, Self::parse_plant_stmt)?;
                Ok(Item::Plant(block))
            }
            Rule::controller => Ok(Item::Controller(
                self.parse_block(pair, Self::parse_controller_stmt)?,
            )),
            Rule::scenario => Ok(Item::Scenario(
                self.parse_block(pair, Self::parse_scenario_stmt)?,
            )),
            _ => {
                let first = pair.into_inner().next();
                let ident = first.map_or(
                    Ident {
                        name: String::new(),
                        span,
                    },
                    |p| self.ident(p),
                );
                Ok(Item::Unknown(ident))
            }
        }
    }

    /// `plant | controller | scenario`: keyword, name, optional `for` targets, statements.
    fn parse_block<K>(
        &self,
        pair: Pair<'_, Rule>,
        stmt: fn(&Self, Pair<'_, Rule>) -> Result<K>,
    ) -> Result<Block<K>> {
        let span = self.span(&pair);
        let mut name = None;
        let mut targets = Vec::new();
        let mut stmts = Vec::new();
        for p in pair.into_inner() {
            match p.as_rule() {
                Rule::kw_plant | Rule::kw_controller | Rule::kw_scenario | Rule::kw_for => {}
                Rule::ident if name.is_none() => name = Some(self.ident(p)),
                Rule::ident => targets.push(self.ident(p)),
                Rule::ident_list => targets.extend(self.parse_ident_list(p)),
                _ => {
                    let s = self.span(&p);
                    stmts.push(Stmt {
                        kind: stmt(self, p)?,
                        span: s,
                    });
                }
            }
        }
        let name = name.unwrap_or(Ident {
            name: String::new(),
            span,
        });
        Ok(Block {
            name,
            targets,
            stmts,
            span,
        })
    }

    fn assignments(&self, pairs: Vec<Pair<'_, Rule>>) -> Result<Vec<Assign>> {
        pairs
            .into_iter()
            .filter(|p| p.as_rule() == Rule::assignment)
            .map(|p| self.parse_assignment(p))
            .collect()
    }

    /// `assignment = { ident ~ "=" ~ expr }`
    fn parse_assignment(&self, pair: Pair<'_, Rule>) -> Result<Assign> {
        let mut it = pair.into_inner();
        let (Some(name), Some(value)) = (it.next(), it.next()) else {
            unreachable_shape()?
        };
        Ok(Assign {
            name: self.ident(name),
            value: self.parse_expr(value)?,
        })
    }

    /// Leading keyword pairs are dropped; the rest are returned in order.
    fn args<'i>(&self, pair: Pair<'i, Rule>) -> Vec<Pair<'i, Rule>> {
        pair.into_inner()
            .filter(|p| !format!("{:?}", p.as_rule()).starts_with("kw_"))
            .collect()
    }

    fn two_exprs(&self, a: Pair<'_, Rule>, b: Pair<'_, Rule>) -> Result<(Expr, Expr)> {
        Ok((self.parse_expr(a)?, self.parse_expr(b)?))
    }

    fn unknown(&self, pair: Pair<'_, Rule>) -> Ident {
        let span = self.span(&pair);
        let first = pair.into_inner().next();
        first.map_or(
            Ident {
                name: String::new(),
                span,
            },
            |p| self.ident(p),
        )
    }

    /// `param NAME = VALUE [estimate] [in (LO, HI)]`.
    fn parse_param<'i>(
        &self,
        next: &mut impl FnMut() -> Result<Pair<'i, Rule>>,
    ) -> Result<PlantStmt> {
        let name = self.ident(next()?);
        let value = self.parse_expr(next()?)?;
        let mut estimate = None;
        let mut bounds = None;
        while let Ok(p) = next() {
            match p.as_rule() {
                Rule::estimate_flag => estimate = Some(self.span(&p)),
                _ => {
                    let mut b = self.args(p).into_iter();
                    if let (Some(lo), Some(hi)) = (b.next(), b.next()) {
                        bounds = Some(self.two_exprs(lo, hi)?);
                    }
                }
            }
        }
        Ok(PlantStmt::Param {
            name,
            value,
            estimate,
            bounds,
        })
    }

    /// An optional `(LO, HI)` range: both bounds or none.
    fn optional_range(
        &self,
        lo: Result<Pair<'_, Rule>>,
        hi: Result<Pair<'_, Rule>>,
    ) -> Result<Option<(Expr, Expr)>> {
        match (lo, hi) {
            (Ok(lo), Ok(hi)) => Ok(Some(self.two_exprs(lo, hi)?)),
            _ => Ok(None),
        }
    }

    /// `plant_stmt = _{ param_stmt | const_stmt | ... | unknown_stmt }`
    fn parse_plant_stmt(&self, pair: Pair<'_, Rule>) -> Result<PlantStmt> {
        let rule = pair.as_rule();
        if rule == Rule::unknown_stmt {
            return Ok(PlantStmt::Unknown(self.unknown(pair)));
        }
        if rule == Rule::coord_stmt {
            return Ok(PlantStmt::Coord(self.parse_decls(pair)?));
        }
        if rule == Rule::state_stmt {
            return Ok(PlantStmt::State(self.parse_decls(pair)?));
        }
        let mut a = self.args(pair).into_iter();
        let mut next = || a.next().map_or_else(unreachable_shape, Ok);
        Ok(match rule {
            Rule::param_stmt => self.parse_param(&mut next)?,
            Rule::const_stmt => PlantStmt::Const {
                name: self.ident(next()?),
                value: self.parse_expr(next()?)?,
            },
            Rule::input_stmt => PlantStmt::Input(self.parse_ident_list(next()?)),
            Rule::output_stmt => PlantStmt::Output(self.parse_ident_list(next()?)),
            Rule::kinetic_stmt => PlantStmt::Kinetic(self.parse_expr(next()?)?),
            Rule::potential_stmt => PlantStmt::Potential(self.parse_expr(next()?)?),
            Rule::gravity_stmt => PlantStmt::Gravity(self.parse_expr(next()?)?),
            Rule::force_stmt => PlantStmt::Force {
                coord: self.ident(next()?),
                value: self.parse_expr(next()?)?,
            },
            Rule::equilibrium_stmt => PlantStmt::Equilibrium(
                self.assignments(std::iter::from_fn(|| next().ok()).collect())?,
            ),
            Rule::actuator_stmt => {
                let name = self.ident(next()?);
                let input = self.ident(next()?);
                let value = self.parse_expr(next()?)?;
                let limit = self.optional_range(next(), next())?;
                PlantStmt::Actuator {
                    name,
                    input,
                    value,
                    limit,
                }
            }
            Rule::matrix_stmt => PlantStmt::Matrix {
                name: self.ident(next()?),
                value: self.parse_expr(next()?)?,
            },
            Rule::series_stmt => PlantStmt::Series {
                from: self.ident(next()?),
                to: self.ident(next()?),
            },
            Rule::params_stmt => {
                let name = self.ident(next()?);
                PlantStmt::Params {
                    name,
                    values: self.assignments(std::iter::from_fn(|| next().ok()).collect())?,
                }
            }
            Rule::joint_stmt => {
                let name = self.ident(next()?);
                let kind = self.ident(next()?);
                let axis = self.ident(next()?);
                let limit = self.optional_range(next(), next())?;
                PlantStmt::Joint {
                    name,
                    kind,
                    axis,
                    limit,
                }
            }
            Rule::link_stmt => {
                let name = self.ident(next()?);
                let mut rest: Vec<_> = std::iter::from_fn(|| next().ok()).collect();
                let parent = match rest.first() {
                    Some(p) if p.as_rule() == Rule::ident => Some(self.ident(rest.remove(0))),
                    _ => None,
                };
                PlantStmt::Link {
                    name,
                    parent,
                    props: self.assignments(rest)?,
                }
            }
            Rule::actuated_stmt => PlantStmt::Actuated(self.parse_ident_list(next()?)),
            _ => unreachable_shape()?,
        })
    }

    /// `estimate_stmt = { kw_estimate ~ (estimate_offset | ident_list ~ (kw_as ~ ident)?) }`
    fn parse_estimate(&self, p: Pair<'_, Rule>) -> EstimatorItem {
        let mut parts = self.args(p).into_iter();
        match parts.next() {
            Some(offset) if offset.as_rule() == Rule::estimate_offset => {
                let bias = offset.as_str().starts_with("bias");
                let targets = (self.args(offset).into_iter().next())
                    .map(|l| self.parse_ident_list(l))
                    .unwrap_or_default();
                EstimatorItem::Offset { bias, targets }
            }
            names => EstimatorItem::Estimate {
                names: names.map(|p| self.parse_ident_list(p)).unwrap_or_default(),
                reading: parts.next().map(|p| self.ident(p)),
            },
        }
    }

    /// `integral_stmt = { kw_integral ~ kw_on ~ "(" ~ ident_list ~ ")" ~ (kw_weight ~ expr)? ~
    /// (kw_anti_windup ~ ident)? }`, from its arguments.
    fn parse_integral<'i>(
        &self,
        mut a: impl Iterator<Item = Pair<'i, Rule>>,
    ) -> Result<ControllerStmt> {
        let outputs = a
            .next()
            .map(|p| self.parse_ident_list(p))
            .unwrap_or_default();
        let (mut weight, mut anti_windup) = (None, None);
        for p in a {
            match p.as_rule() {
                Rule::ident => anti_windup = Some(self.ident(p)),
                _ => weight = Some(self.parse_expr(p)?),
            }
        }
        Ok(ControllerStmt::Integral {
            outputs,
            weight,
            anti_windup,
        })
    }

    /// `controller_stmt = _{ sample_stmt | ... | unknown_stmt }`
    fn parse_controller_stmt(&self, pair: Pair<'_, Rule>) -> Result<ControllerStmt> {
        let rule = pair.as_rule();
        if rule == Rule::unknown_stmt {
            return Ok(ControllerStmt::Unknown(self.unknown(pair)));
        }
        if rule == Rule::continuous_stmt {
            return Ok(ControllerStmt::Continuous);
        }
        let args = self.args(pair);
        let mut a = args.into_iter();
        Ok(match rule {
            Rule::sample_stmt => ControllerStmt::Sample(self.expr_arg(&mut a)?),
            Rule::delay_stmt => ControllerStmt::Delay(self.expr_arg(&mut a)?),
            Rule::safe_output_stmt => ControllerStmt::SafeOutput(self.expr_arg(&mut a)?),
            Rule::scalar_stmt => ControllerStmt::Scalar(self.ident_arg(&mut a)?),
            Rule::hold_stmt => ControllerStmt::Hold(self.call_or_ident(&mut a)?),
            Rule::redesign_stmt => ControllerStmt::Redesign(self.ident_arg(&mut a)?),
            Rule::design_model_stmt => ControllerStmt::DesignModel(self.ident_arg(&mut a)?),
            Rule::use_params_stmt => {
                let name = self.ident_arg(&mut a)?;
                ControllerStmt::Params {
                    name,
                    overrides: self.assignments(a.collect())?,
                }
            }
            Rule::lqr_stmt => ControllerStmt::Lqr(self.assignments(a.collect())?),
            Rule::integral_stmt => self.parse_integral(a)?,
            Rule::constrain_stmt => {
                let name = self.ident_arg(&mut a)?;
                let lo = self.expr_arg(&mut a)?;
                let hi = self.expr_arg(&mut a)?;
                let soft = a.next().map(|p| self.parse_expr(p)).transpose()?;
                ControllerStmt::Constrain { name, lo, hi, soft }
            }
            Rule::horizon_stmt => {
                let horizon = self.expr_arg(&mut a)?;
                let grid = a.next().map(|p| self.parse_expr(p)).transpose()?;
                ControllerStmt::Horizon { horizon, grid }
            }
            Rule::trigger_stmt => {
                let kind = self.ident_arg(&mut a)?;
                let mut on = None;
                let mut clauses = Vec::new();
                for clause in a {
                    let parts = self.args(clause);
                    let mut parts = parts.into_iter();
                    match parts.next() {
                        Some(p) if p.as_rule() == Rule::ident_list => {
                            on = Some(self.parse_ident_list(p));
                        }
                        Some(key) => {
                            let key = self.ident(key);
                            clauses.push((key, self.expr_arg(&mut parts)?));
                        }
                        None => {}
                    }
                }
                ControllerStmt::Trigger { kind, on, clauses }
            }
            Rule::estimator_stmt => {
                let kind = self.call_or_ident(&mut a)?;
                let mut items = Vec::new();
                for p in a {
                    let span = self.span(&p);
                    let item = match p.as_rule() {
                        Rule::assignment => EstimatorItem::Assign(self.parse_assignment(p)?),
                        Rule::estimate_stmt => self.parse_estimate(p),
                        _ => EstimatorItem::Unknown(self.unknown(p)),
                    };
                    items.push(Stmt { kind: item, span });
                }
                ControllerStmt::Estimator { kind, items }
            }
            _ => unreachable_shape()?,
        })
    }

    /// `scenario_stmt = _{ duration_stmt | ... | unknown_stmt }`
    fn parse_scenario_stmt(&self, pair: Pair<'_, Rule>) -> Result<ScenarioStmt> {
        let rule = pair.as_rule();
        if rule == Rule::unknown_stmt {
            return Ok(ScenarioStmt::Unknown(self.unknown(pair)));
        }
        let span = self.span(&pair);
        let args = self.args(pair);
        let mut a = args.into_iter();
        Ok(match rule {
            Rule::duration_stmt => ScenarioStmt::Duration(self.expr_arg(&mut a)?),
            Rule::adapt_stmt => ScenarioStmt::Adapt(self.expr_arg(&mut a)?),
            Rule::use_params_stmt => {
                let name = self.ident_arg(&mut a)?;
                ScenarioStmt::Params {
                    name,
                    overrides: self.assignments(a.collect())?,
                }
            }
            Rule::reference_stmt => ScenarioStmt::Reference {
                output: self.ident_arg(&mut a)?,
                value: self.expr_arg(&mut a)?,
            },
            Rule::at_stmt => ScenarioStmt::At {
                time: self.expr_arg(&mut a)?,
                target: self.ident_arg(&mut a)?,
                op: a.next().map(|p| p.as_str().to_string()).unwrap_or_default(),
                value: self.expr_arg(&mut a)?,
            },
            Rule::noise_stmt => {
                let mut items = Vec::new();
                for item in a {
                    let mut parts = item.into_inner();
                    let key = parts.next().map_or_else(unreachable_shape, Ok)?;
                    items.push((self.ident(key), self.expr_arg(&mut parts)?));
                }
                ScenarioStmt::Noise(items)
            }
            Rule::disturbance_stmt => ScenarioStmt::Disturbance {
                input: self.ident_arg(&mut a)?,
                value: self.expr_arg(&mut a)?,
            },
            Rule::pulse_stmt => ScenarioStmt::Pulse {
                input: self.ident_arg(&mut a)?,
                value: self.expr_arg(&mut a)?,
                from: self.expr_arg(&mut a)?,
                duration: self.expr_arg(&mut a)?,
            },
            Rule::pull_stmt => ScenarioStmt::Pull {
                link: self.ident_arg(&mut a)?,
                point: self.expr_arg(&mut a)?,
                force: self.expr_arg(&mut a)?,
                from: self.expr_arg(&mut a)?,
                duration: self.expr_arg(&mut a)?,
            },
            Rule::initial_stmt => ScenarioStmt::Initial(self.assignments(a.collect())?),
            Rule::window_stmt => ScenarioStmt::Window {
                name: self.ident_arg(&mut a)?,
                from: self.expr_arg(&mut a)?,
                to: self.expr_arg(&mut a)?,
            },
            Rule::friction_stmt => ScenarioStmt::Friction {
                joint: self.ident_arg(&mut a)?,
                value: self.expr_arg(&mut a)?,
            },
            Rule::backlash_stmt => ScenarioStmt::Backlash {
                joint: self.ident_arg(&mut a)?,
                value: self.expr_arg(&mut a)?,
            },
            Rule::stop_stmt => self.stop(&mut a, span)?,
            _ => unreachable_shape()?,
        })
    }

    /// `stop_stmt = { kw_stop ~ kw_when ~ (stop_abs | ident) ~ stop_cmp ~ expr }`.
    fn stop<'i>(
        &self,
        a: &mut impl Iterator<Item = Pair<'i, Rule>>,
        span: Span,
    ) -> Result<ScenarioStmt> {
        let subject = a.next().map_or_else(unreachable_shape, Ok)?;
        let abs = subject.as_rule() == Rule::stop_abs;
        let state = if abs {
            self.ident_arg(&mut subject.into_inner())?
        } else {
            self.ident(subject)
        };
        let cmp = a.next().map_or_else(unreachable_shape, Ok)?;
        Ok(ScenarioStmt::Stop {
            state,
            abs,
            above: cmp.as_str() == ">",
            value: self.expr_arg(a)?,
            span,
        })
    }

    fn expr_arg<'i>(&self, it: &mut impl Iterator<Item = Pair<'i, Rule>>) -> Result<Expr> {
        let p = it.next().map_or_else(unreachable_shape, Ok)?;
        self.parse_expr(p)
    }

    fn ident_arg<'i>(&self, it: &mut impl Iterator<Item = Pair<'i, Rule>>) -> Result<Ident> {
        Ok(self.ident(it.next().map_or_else(unreachable_shape, Ok)?))
    }

    fn call_or_ident<'i>(&self, it: &mut impl Iterator<Item = Pair<'i, Rule>>) -> Result<Expr> {
        let p = it.next().map_or_else(unreachable_shape, Ok)?;
        self.parse_primary(p)
    }

    /// `expr = { prefix* ~ primary ~ (infix ~ prefix* ~ primary)* }`, by shunting-yard.
    fn parse_expr(&self, pair: Pair<'_, Rule>) -> Result<Expr> {
        let mut operands: Vec<(Expr, usize)> = Vec::new();
        let mut operators: Vec<(Op, Span)> = Vec::new();
        for p in pair.into_inner() {
            let span = self.span(&p);
            let op = match p.as_rule() {
                Rule::neg => Some(Op::Neg),
                Rule::add => Some(Op::Bin(BinOp::Add)),
                Rule::sub => Some(Op::Bin(BinOp::Sub)),
                Rule::mul => Some(Op::Bin(BinOp::Mul)),
                Rule::div => Some(Op::Bin(BinOp::Div)),
                Rule::pow => Some(Op::Bin(BinOp::Pow)),
                _ => None,
            };
            match op {
                Some(Op::Neg) => operators.push((Op::Neg, span)),
                Some(Op::Bin(b)) => {
                    while let Some(&(top, _)) = operators.last() {
                        let pops = top.precedence() > Op::Bin(b).precedence()
                            || (top.precedence() == Op::Bin(b).precedence() && b != BinOp::Pow);
                        if !pops {
                            break;
                        }
                        self.apply(&mut operands, &mut operators)?;
                    }
                    operators.push((Op::Bin(b), span));
                }
                None => {
                    let e = self.parse_primary(p)?;
                    operands.push((e, 1));
                }
            }
        }
        while !operators.is_empty() {
            self.apply(&mut operands, &mut operators)?;
        }
        match (operands.pop(), operands.is_empty()) {
            (Some((e, _)), true) => Ok(e),
            _ => unreachable_shape(),
        }
    }

    fn apply(
        &self,
        operands: &mut Vec<(Expr, usize)>,
        operators: &mut Vec<(Op, Span)>,
    ) -> Result<()> {
        let Some((op, op_span)) = operators.pop() else {
            return unreachable_shape();
        };
        let (expr, depth) = match op {
            Op::Neg => {
                let (e, d) = operands.pop().map_or_else(unreachable_shape, Ok)?;
                let span = op_span.to(e.span);
                (
                    Expr {
                        kind: ExprKind::Neg(Box::new(e)),
                        span,
                    },
                    d + 1,
                )
            }
            Op::Bin(b) => {
                let (r, dr) = operands.pop().map_or_else(unreachable_shape, Ok)?;
                let (l, dl) = operands.pop().map_or_else(unreachable_shape, Ok)?;
                let span = l.span.to(r.span);
                (
                    Expr {
                        kind: ExprKind::Binary(b, Box::new(l), Box::new(r)),
                        span,
                    },
                    dl.max(dr) + 1,
                )
            }
        };
        if depth > MAX_EXPR_DEPTH {
            return Err(Diagnostic::error(
                expr.span,
                format!("expression nested more than {MAX_EXPR_DEPTH} operators deep"),
                "too deep",
            )
            .with_note("split the expression into named constants"));
        }
        operands.push((expr, depth));
        Ok(())
    }

    /// `primary = _{ quantity | number | call | velocity | ident | tuple | paren | matrix }`
    fn parse_primary(&self, pair: Pair<'_, Rule>) -> Result<Expr> {
        let span = self.span(&pair);
        let kind = match pair.as_rule() {
            Rule::number => ExprKind::Number(self.parse_number(&pair)?),
            Rule::quantity => {
                let mut it = pair.into_inner();
                let (Some(n), Some(u)) = (it.next(), it.next()) else {
                    return unreachable_shape();
                };
                ExprKind::Quantity(self.parse_number(&n)?, u.as_str().to_string())
            }
            Rule::ident => ExprKind::Var(self.ident(pair)),
            Rule::velocity => {
                let id = pair
                    .into_inner()
                    .next()
                    .map_or_else(unreachable_shape, Ok)?;
                ExprKind::Velocity(self.ident(id))
            }
            Rule::group => {
                let mut parts: Vec<Expr> = pair
                    .into_inner()
                    .map(|p| self.parse_expr(p))
                    .collect::<Result<_>>()?;
                if parts.len() == 1 {
                    // A bracketed expression: it spans its brackets.
                    let mut e = parts.pop().map_or_else(unreachable_shape, Ok)?;
                    e.span = span;
                    return Ok(e);
                }
                ExprKind::Tuple(parts)
            }
            Rule::matrix => ExprKind::Matrix(
                pair.into_inner()
                    .map(|row| row.into_inner().map(|p| self.parse_expr(p)).collect())
                    .collect::<Result<_>>()?,
            ),
            Rule::call => {
                let mut it = pair.into_inner();
                let name = self.ident(it.next().map_or_else(unreachable_shape, Ok)?);
                let mut args = Vec::new();
                for arg in it {
                    let parts: Vec<_> = arg.into_inner().collect();
                    let mut parts = parts.into_iter();
                    let arg = match (parts.next(), parts.next()) {
                        (Some(n), Some(v)) => Arg {
                            name: Some(self.ident(n)),
                            value: self.parse_expr(v)?,
                        },
                        (Some(v), None) => Arg {
                            name: None,
                            value: self.parse_expr(v)?,
                        },
                        _ => return unreachable_shape(),
                    };
                    args.push(arg);
                }
                ExprKind::Call(name, args)
            }
            Rule::expr => return self.parse_expr(pair),
            _ => return unreachable_shape(),
        };
        Ok(Expr { kind, span })
    }

    fn parse_number(&self, pair: &Pair<'_, Rule>) -> Result<f64> {
        let text = pair.as_str();
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(Diagnostic::error(
                self.span(pair),
                format!("number `{text}` is out of range"),
                "not a finite 64-bit float",
            )
            .with_note("numbers must lie within ±1.8e308")),
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum Op {
    Neg,
    Bin(BinOp),
}

impl Op {
    fn precedence(self) -> u8 {
        match self {
            Op::Bin(BinOp::Add | BinOp::Sub) => 1,
            Op::Bin(BinOp::Mul | BinOp::Div) => 2,
            Op::Neg => 3,
            Op::Bin(BinOp::Pow) => 4,
        }
    }
}

/// The grammar guarantees the shape of every pair; reaching this is an internal error, reported
/// as a diagnostic rather than a panic.
fn unreachable_shape<T>() -> Result<T> {
    Err(Diagnostic::error(
        Span::default(),
        "internal error: unexpected parse tree shape",
        "here",
    ))
}

#[cfg(test)]
#[path = "tests.rs"]
mod tests;
