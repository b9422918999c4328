//! What the parser says about text it cannot read: the pre-scan (nesting, non-ASCII) and
//! pest's errors rendered as diagnostics.

use super::{Result, Rule, MAX_NESTING};
use crate::diag::{Diagnostic, Span};

/// One pass over the text before pest sees it, outside comments and strings: brackets nest at
/// most [`MAX_NESTING`] deep, and the text is ASCII (names, numbers and operators are; a Greek
/// letter in a name would otherwise be read as an unknown statement).
pub(super) fn pre_scan(file: u32, text: &str) -> Result<()> {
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

pub(super) fn pest_error(file: u32, text: &str, err: pest::error::Error<Rule>) -> Diagnostic {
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
