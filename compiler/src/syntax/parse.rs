//! The pest front end: one `parse_<rule>` function per grammar rule, converting at once to the
//! owned AST. Operator precedence is applied here by an iterative shunting-yard, so no input can
//! exhaust the stack.

use pest::iterators::Pair;
use pest::Parser;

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

/// One pass over the text before pest sees it, outside comments and strings: brackets nest at
/// most [`MAX_NESTING`] deep, and the text is ASCII (names, numbers and operators are; a Greek
/// letter in a name would otherwise be read as an unknown statement).
fn pre_scan(file: u32, text: &str) -> Result<()> {
    let bytes = text.as_bytes();
    let mut depth = 0usize;
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'/' if bytes.get(i + 1) == Some(&b'/') => {
                while i < bytes.len() && bytes[i] != b'\n' {
                    i += 1;
                }
            }
            b'/' if bytes.get(i + 1) == Some(&b'*') => {
                i += 2;
                while i < bytes.len() && !(bytes[i] == b'*' && bytes.get(i + 1) == Some(&b'/')) {
                    i += 1;
                }
                i += 1;
            }
            b'"' => {
                i += 1;
                while i < bytes.len() && bytes[i] != b'"' && bytes[i] != b'\n' {
                    i += 1;
                }
            }
            b'(' | b'[' | b'{' => {
                depth += 1;
                if depth > MAX_NESTING {
                    return Err(Diagnostic::error(
                        Span::new(file, i, i + 1),
                        format!("brackets nested more than {MAX_NESTING} deep"),
                        "this bracket is too deep",
                    )
                    .with_note("split the expression into named constants"));
                }
            }
            b')' | b']' | b'}' => depth = depth.saturating_sub(1),
            b if b >= 0x80 => return Err(non_ascii(file, text, i)),
            _ => {}
        }
        i += 1;
    }
    Ok(())
}

/// The diagnostic for a non-ASCII character at byte `at` (a char boundary: everything before
/// it was ASCII or skipped whole).
fn non_ascii(file: u32, text: &str, at: usize) -> Diagnostic {
    let c = text[at..].chars().next().unwrap_or('?');
    let span = Span::new(file, at, at + c.len_utf8());
    let mut d = Diagnostic::error(
        span,
        format!("`{c}` (U+{:04X}) cannot appear outside a comment", c as u32),
        "not ASCII",
    );
    const GREEK: [(char, &str); 24] = [
        ('α', "alpha"),
        ('β', "beta"),
        ('γ', "gamma"),
        ('δ', "delta"),
        ('ε', "epsilon"),
        ('ζ', "zeta"),
        ('η', "eta"),
        ('θ', "theta"),
        ('ι', "iota"),
        ('κ', "kappa"),
        ('λ', "lambda"),
        ('μ', "mu"),
        ('ν', "nu"),
        ('ξ', "xi"),
        ('π', "pi"),
        ('ρ', "rho"),
        ('σ', "sigma"),
        ('τ', "tau"),
        ('υ', "upsilon"),
        ('φ', "phi"),
        ('χ', "chi"),
        ('ψ', "psi"),
        ('ω', "omega"),
        ('Δ', "Delta"),
    ];
    let note = match GREEK.iter().find(|(g, _)| *g == c) {
        Some((_, word)) => format!("names are ASCII letters, digits and `_`: write `{word}`"),
        None => match c {
            '·' | '×' => "write `*` for a product and `.` between unit atoms".to_string(),
            '−' | '–' => "write `-` for a minus".to_string(),
            '′' | '’' => "write `'` for a velocity".to_string(),
            'Ω' => "write `ohm`".to_string(),
            'µ' => "write `u` (e.g. `us`) for micro".to_string(),
            '\u{a0}' => "a no-break space; use a plain space".to_string(),
            _ => "names, numbers and operators are ASCII; non-ASCII text belongs in comments"
                .to_string(),
        },
    };
    d = d.with_note(note);
    d
}

fn rule_name(rule: &Rule) -> String {
    let s = format!("{rule:?}");
    if let Some(kw) = s.strip_prefix("kw_") {
        return format!("`{kw}`");
    }
    match rule {
        Rule::EOI => "end of file".into(),
        Rule::ident | Rule::ident_list => "a name".into(),
        Rule::expr | Rule::number | Rule::quantity => "an expression".into(),
        Rule::add | Rule::sub | Rule::mul | Rule::div | Rule::pow => "an operator".into(),
        Rule::string => "a quoted path".into(),
        Rule::matrix_name => "`A`, `B`, `C`, `D`, `M` or `K`".into(),
        Rule::set_op => "`=`, `*=` or `+=`".into(),
        Rule::trigger_key => "`threshold`, `min_interval`, `sampling_delay` or `weights`".into(),
        Rule::noise_key => "`input`, `output` or `seed`".into(),
        Rule::axis => "an axis `x`, `y` or `z`".into(),
        Rule::joint_kind => "`revolute`".into(),
        Rule::unit | Rule::unit_atom => "a unit".into(),
        Rule::plant | Rule::controller | Rule::scenario | Rule::import | Rule::unknown_item => {
            "`plant`, `controller`, `scenario` or `import`".into()
        }
        Rule::unknown_stmt => "a statement".into(),
        other => format!("{other:?}").replace('_', " "),
    }
}

fn pest_error(file: u32, text: &str, err: pest::error::Error<Rule>) -> Diagnostic {
    let (start, end) = match err.location {
        pest::error::InputLocation::Pos(p) => (p, p),
        pest::error::InputLocation::Span((s, e)) => (s, e),
    };
    // Point at the whole offending token, or one character.
    let end = if end > start {
        end
    } else {
        text[start..]
            .char_indices()
            .nth(1)
            .map_or(text.len(), |(i, _)| start + i)
    };
    let found = text.get(start..end).unwrap_or("");
    let found = if found.is_empty() {
        "end of file".to_string()
    } else if found == "\n" {
        "end of line".to_string()
    } else {
        format!("`{}`", found.escape_debug())
    };
    let expected = match &err.variant {
        pest::error::ErrorVariant::ParsingError { positives, .. }
            if positives
                .iter()
                .filter(|r| format!("{r:?}").starts_with("kw_"))
                .count()
                >= 5 =>
        {
            "a statement or `}`".to_string()
        }
        pest::error::ErrorVariant::ParsingError { positives, .. } => {
            let mut names: Vec<String> = positives.iter().map(rule_name).collect();
            names.sort();
            names.dedup();
            match names.len() {
                0 => "something else".to_string(),
                1 => names.remove(0),
                _ => {
                    let last = names.pop().unwrap_or_default();
                    format!("{} or {last}", names.join(", "))
                }
            }
        }
        pest::error::ErrorVariant::CustomError { message } => message.clone(),
    };
    if text[start..].starts_with("/*") {
        return Diagnostic::error(
            Span::new(file, start, start + 2),
            "unterminated block comment",
            "this comment is never closed",
        )
        .with_note("close it with `*/`");
    }
    let mut d = Diagnostic::error(
        Span::new(file, start, end),
        format!("syntax error: expected {expected}, found {found}"),
        format!("expected {expected}"),
    );
    if expected.starts_with("a statement") && found == "end of file" {
        d = d.with_note("a block is missing its closing `}`");
    }
    d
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
            Rule::param_stmt => {
                let name = self.ident(next()?);
                let value = self.parse_expr(next()?)?;
                let mut estimate = None;
                let mut bounds = None;
                while let Ok(p) = next() {
                    match p.as_rule() {
                        Rule::estimate_flag => estimate = Some(self.span(&p)),
                        _ => {
                            let b = self.args(p);
                            let mut b = b.into_iter();
                            if let (Some(lo), Some(hi)) = (b.next(), b.next()) {
                                bounds = Some(self.two_exprs(lo, hi)?);
                            }
                        }
                    }
                }
                PlantStmt::Param {
                    name,
                    value,
                    estimate,
                    bounds,
                }
            }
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
                let limit = match (next(), next()) {
                    (Ok(lo), Ok(hi)) => Some(self.two_exprs(lo, hi)?),
                    _ => None,
                };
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
                let _kind = next()?;
                let axis = self.ident(next()?);
                let limit = match (next(), next()) {
                    (Ok(lo), Ok(hi)) => Some(self.two_exprs(lo, hi)?),
                    _ => None,
                };
                PlantStmt::Joint { name, axis, limit }
            }
            Rule::link_stmt => {
                let name = self.ident(next()?);
                PlantStmt::Link {
                    name,
                    props: self.assignments(std::iter::from_fn(|| next().ok()).collect())?,
                }
            }
            Rule::actuated_stmt => PlantStmt::Actuated(self.parse_ident_list(next()?)),
            _ => unreachable_shape()?,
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
                        Rule::estimate_stmt => {
                            let parts = self.args(p);
                            let mut parts = parts.into_iter();
                            let names = parts
                                .next()
                                .map(|p| self.parse_ident_list(p))
                                .unwrap_or_default();
                            EstimatorItem::Estimate {
                                names,
                                reading: parts.next().map(|p| self.ident(p)),
                            }
                        }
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
            _ => unreachable_shape()?,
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
mod tests {
    use super::*;

    fn show(e: &Expr) -> String {
        match &e.kind {
            ExprKind::Number(v) => format!("{v}"),
            ExprKind::Quantity(v, u) => format!("{v}[{u}]"),
            ExprKind::Var(i) => i.name.clone(),
            ExprKind::Velocity(i) => format!("{}'", i.name),
            ExprKind::Neg(a) => format!("(-{})", show(a)),
            ExprKind::Binary(op, a, b) => {
                let o = match op {
                    BinOp::Add => "+",
                    BinOp::Sub => "-",
                    BinOp::Mul => "*",
                    BinOp::Div => "/",
                    BinOp::Pow => "^",
                };
                format!("({} {o} {})", show(a), show(b))
            }
            ExprKind::Call(f, args) => format!(
                "{}({})",
                f.name,
                args.iter()
                    .map(|a| show(&a.value))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            ExprKind::Tuple(v) => {
                format!("({})", v.iter().map(show).collect::<Vec<_>>().join(", "))
            }
            ExprKind::Matrix(rows) => format!(
                "[{}]",
                rows.iter()
                    .map(|r| r.iter().map(show).collect::<Vec<_>>().join(", "))
                    .collect::<Vec<_>>()
                    .join("; ")
            ),
        }
    }

    fn parse_const(src: &str) -> String {
        let text = format!("plant p {{ const c = {src} }}");
        let file = parse_file(0, &text).expect("parses");
        let Item::Plant(b) = &file.items[0] else {
            panic!()
        };
        let PlantStmt::Const { value, .. } = &b.stmts[0].kind else {
            panic!()
        };
        show(value)
    }

    #[test]
    fn precedence_table() {
        for (src, want) in [
            ("1 + 2 * 3", "(1 + (2 * 3))"),
            ("1 - 2 - 3", "((1 - 2) - 3)"),
            ("2 ^ 3 ^ 2", "(2 ^ (3 ^ 2))"),
            ("-a ^ 2", "(-(a ^ 2))"),
            ("a ^ -b", "(a ^ (-b))"),
            ("2 * -3", "(2 * (-3))"),
            ("-a * b", "((-a) * b)"),
            ("a / b / c", "((a / b) / c)"),
            ("1/2*(x)*y'^2", "(((1 / 2) * x) * (y' ^ 2))"),
            ("sin(alpha)^2", "(sin(alpha) ^ 2)"),
            ("5.15 deg", "5.15[deg]"),
            ("0.008 kg.m^2", "0.008[kg.m^2]"),
            ("2 m_p", "2"),
            ("(1, 2 s)", "(1, 2[s])"),
            ("[1, 2; 3, 4]", "[1, 2; 3, 4]"),
            ("diag(1, 1, 0, 0)", "diag(1, 1, 0, 0)"),
        ] {
            assert_eq!(parse_const(src), want, "{src}");
        }
    }

    #[test]
    fn unit_on_next_line_is_not_a_unit() {
        let text = "plant p {\n params s { c = 0.85\n V = 2.9 }\n}";
        let file = parse_file(0, text).expect("parses");
        let Item::Plant(b) = &file.items[0] else {
            panic!()
        };
        let PlantStmt::Params { values, .. } = &b.stmts[0].kind else {
            panic!()
        };
        assert_eq!(values.len(), 2);
    }

    #[test]
    fn deep_inputs_are_diagnostics() {
        let deep = format!(
            "plant p {{ const c = {}1{} }}",
            "(".repeat(100_000),
            ")".repeat(100_000)
        );
        assert!(parse_file(0, &deep).is_err());
        let long_pow = format!("plant p {{ const c = 2{} }}", "^2".repeat(10_000));
        assert!(parse_file(0, &long_pow).is_err());
        let negs = format!("plant p {{ const c = {}1 }}", "-".repeat(10_000));
        assert!(parse_file(0, &negs).is_err());
    }

    /// Every bracket form nested to the documented limit parses at once: no rule re-parses a
    /// bracketed group (two alternatives sharing `"(" ~ expr` once made this 2^depth).
    #[test]
    fn nesting_to_the_limit_is_linear() {
        let d = MAX_NESTING - 4; // the plant's braces and one spare
        let forms = [
            format!("{}q{}", "(".repeat(d), ")".repeat(d)),
            format!("{}q{}", "(".repeat(d), ")^2".repeat(d)),
            format!("{}q{}", "sin(".repeat(d), ")".repeat(d)),
            format!("{}q{}", "[".repeat(d), "]".repeat(d)),
            format!("{}q{}", "(1, ".repeat(d), ")".repeat(d)),
            format!("{}q{}", "[1, ".repeat(d), "]".repeat(d)),
            format!("{}q{}", "f(x = ".repeat(d), ")".repeat(d)),
            format!("{}q{}", "(q + (".repeat(d / 2), "))".repeat(d / 2)),
        ];
        for form in &forms {
            let text = format!("plant p {{ potential = {form} }}");
            let start = std::time::Instant::now();
            assert!(parse_file(0, &text).is_ok(), "{form}");
            // A hang guard, not a speed goal: exponential backtracking takes hours here.
            assert!(start.elapsed().as_secs() < 5, "{form}");
        }
    }
}
