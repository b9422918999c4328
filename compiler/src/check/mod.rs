//! Source → typed model: loads a file and its imports, resolves names, converts units to SI and
//! checks shapes and properties. Every problem becomes a [`Diagnostic`]; all are collected.

mod chain;
mod controller;
pub mod dims;
mod expr;
mod plant;
pub mod plant_dims;
mod scalar;
pub mod scenario;
mod series;
mod stop;
pub mod units;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::diag::{suggest, Diagnostic, SourceMap, Span};
use crate::ir::{Mat, Model};
use crate::names;
use crate::syntax::{self, ast};

pub use expr::{Binding, Scope};
pub use scalar::{scalar_refusal, F32_MIN_UKF_ALPHA};

/// Largest source file accepted, bytes (documented in docs/language.md).
pub const MAX_FILE_BYTES: usize = 16 << 20;

/// Reads a model source: only a regular file (never a device, FIFO or directory, which could
/// block or never end), and never more than [`MAX_FILE_BYTES`] + 1 bytes, so an oversized file is
/// reported without being held in memory whole.
pub fn read_source(path: &Path) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        let kind = if meta.is_dir() {
            "a directory"
        } else {
            "not a regular file"
        };
        return Err(format!(
            "it is {kind}; icc reads model text from regular files only"
        ));
    }
    if meta.len() > MAX_FILE_BYTES as u64 {
        return Err(format!(
            "it has {} bytes, more than the limit of {} MiB",
            meta.len(),
            MAX_FILE_BYTES >> 20
        ));
    }
    let file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut bytes = Vec::new();
    file.take(MAX_FILE_BYTES as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| e.to_string())?;
    if bytes.len() > MAX_FILE_BYTES {
        return Err(format!("it is larger than {} MiB", MAX_FILE_BYTES >> 20));
    }
    Ok(bytes)
}

/// Why a model could not be checked.
#[derive(Debug)]
pub enum CheckError {
    /// The root file could not be read at all.
    Io(String),
    /// The model has problems; every one is listed.
    Invalid(Vec<Diagnostic>),
    /// icc failed its own invariant (a bug to report, not the user's input).
    Bug(String),
}

impl CheckError {
    /// The exit code of the contract: 1 for the user's input or environment, 2 for a bug in icc.
    pub fn exit_code(&self) -> u8 {
        match self {
            CheckError::Io(_) | CheckError::Invalid(_) => 1,
            CheckError::Bug(_) => 2,
        }
    }
}

/// Loads `path` (and everything it imports) into `map` and checks it.
pub fn check_file(map: &mut SourceMap, path: &Path) -> Result<Model, CheckError> {
    let bytes = read_source(path)
        .map_err(|e| CheckError::Io(format!("cannot read {}: {e}", path.display())))?;
    check_bytes(map, path, bytes)
}

/// Checks source given in memory, as if it had been read from `path` (imports resolve relative
/// to `path`).
pub fn check_bytes(map: &mut SourceMap, path: &Path, bytes: Vec<u8>) -> Result<Model, CheckError> {
    check_bytes_with(map, path, bytes, true)
}

/// [`check_bytes`], optionally without the dimensional analysis (for tests of the symbolic
/// layer, whose energies are arbitrary expressions).
pub(crate) fn check_bytes_with(
    map: &mut SourceMap,
    path: &Path,
    bytes: Vec<u8>,
    dimensions: bool,
) -> Result<Model, CheckError> {
    let mut loader = Loader {
        map,
        seen: BTreeSet::new(),
        diags: Vec::new(),
        items: Vec::new(),
    };
    loader.load(path, bytes, None);
    let Loader {
        mut diags, items, ..
    } = loader;
    if diags.is_empty() && items.is_empty() {
        diags.push(
            Diagnostic::error(
                Span::new(0, 0, 0),
                "the file defines no plant, controller or scenario",
                "empty model",
            )
            .with_note("start with `plant NAME { ... }`; see docs/language.md"),
        );
    }
    if !diags.is_empty() {
        return Err(CheckError::Invalid(diags));
    }
    let mut checker = Checker {
        skip_dims: !dimensions,
        ..Checker::default()
    };
    checker.check_items(&items);
    if checker.diags.is_empty() {
        Ok(checker.model)
    } else {
        checker.diags.sort_by_key(|d| d.span());
        Err(CheckError::Invalid(checker.diags))
    }
}

struct Loader<'a> {
    map: &'a mut SourceMap,
    seen: BTreeSet<PathBuf>,
    diags: Vec<Diagnostic>,
    items: Vec<ast::Item>,
}

impl Loader<'_> {
    fn load(&mut self, path: &Path, bytes: Vec<u8>, from: Option<Span>) {
        let key = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        if !self.seen.insert(key) {
            return;
        }
        // A UTF-8 byte-order mark (written by some Windows editors) is not part of the text.
        let bytes = match bytes.strip_prefix(b"\xEF\xBB\xBF") {
            Some(rest) => rest.to_vec(),
            None => bytes,
        };
        let (text, bad) = match String::from_utf8(bytes) {
            Ok(t) => (t, None),
            Err(e) => {
                let at = e.utf8_error().valid_up_to();
                let text = String::from_utf8_lossy(e.as_bytes()).into_owned();
                (text, Some(at))
            }
        };
        let too_big = text.len() > MAX_FILE_BYTES;
        let file = self
            .map
            .add(path, if too_big { String::new() } else { text });
        if too_big {
            let span = from.unwrap_or(Span::new(file, 0, 0));
            self.diags.push(Diagnostic::error(
                span,
                format!(
                    "{} is larger than {} MiB",
                    path.display(),
                    MAX_FILE_BYTES >> 20
                ),
                "too large",
            ));
            return;
        }
        if let Some(at) = bad {
            // Lossy decoding keeps the prefix byte-identical, so `at` is a valid offset.
            let end = (at + 1).min(self.map.files[file as usize].text.len());
            self.diags.push(
                Diagnostic::error(
                    Span::new(file, at, end),
                    "the file is not valid UTF-8 text",
                    "invalid byte here",
                )
                .with_note(".icm files are UTF-8 text"),
            );
            return;
        }
        let text = self.map.files[file as usize].text.clone();
        let parsed = match syntax::parse_file(file, &text) {
            Ok(f) => f,
            Err(d) => {
                self.diags.extend(d);
                return;
            }
        };
        for item in parsed.items {
            if let ast::Item::Import(rel, span) = &item {
                let target = path.parent().unwrap_or(Path::new("")).join(rel);
                match read_source(&target) {
                    Ok(bytes) => self.load(&target, bytes, Some(*span)),
                    Err(e) => self.diags.push(Diagnostic::error(
                        *span,
                        format!("cannot import `{rel}`: {e}"),
                        "imported here",
                    )),
                }
            } else {
                self.items.push(item);
            }
        }
    }
}

/// Accumulates the model and the diagnostics.
#[derive(Default)]
pub(crate) struct Checker {
    pub(crate) diags: Vec<Diagnostic>,
    pub(crate) model: Model,
    /// Names of blocks that failed to check: references to them are not reported again.
    pub(crate) failed: BTreeSet<String>,
    /// What the dimensional analysis found per plant, by name.
    pub(crate) dims: std::collections::BTreeMap<String, plant_dims::PlantDims>,
    /// Diagnostics before the statement the dimensional analysis is in: one mismatch per
    /// statement is reported, not its consequences.
    pub(crate) dim_mark: usize,
    /// The plant the controller being checked controls (its trigger and estimator compare that
    /// plant's states, whatever model the design uses).
    pub(crate) controlled: String,
    /// Skip the dimensional analysis ([`check_bytes_with`]).
    pub(crate) skip_dims: bool,
    /// The first `scalar` statement: the crate has one scalar, so every other must agree.
    pub(crate) scalar: Option<(crate::ir::Scalar, String, Span)>,
}

impl Checker {
    /// Every item's name is defined once per kind and can be emitted; an unknown item is
    /// reported.
    fn item_names(&mut self, items: &[ast::Item]) {
        let mut names: Vec<(String, Span, &'static str)> = Vec::new();
        for item in items {
            let (name, kind) = match item {
                ast::Item::Plant(b) => (&b.name, "plant"),
                ast::Item::Controller(b) => (&b.name, "controller"),
                ast::Item::Scenario(b) => (&b.name, "scenario"),
                ast::Item::Unknown(id) => {
                    let mut d = Diagnostic::error(
                        id.span,
                        format!(
                            "expected `plant`, `controller`, `scenario` or `import`, found `{}`",
                            id.name
                        ),
                        "not an item",
                    );
                    if let Some(s) =
                        suggest(&id.name, ["plant", "controller", "scenario", "import"])
                    {
                        d = d.with_note(format!("did you mean `{s}`?"));
                    }
                    self.diags.push(d);
                    continue;
                }
                ast::Item::Import(..) => continue,
            };
            if let Some((_, first, k)) =
                names.iter().find(|(n, _, k)| n == &name.name && *k == kind)
            {
                self.diags.push(
                    Diagnostic::error(
                        name.span,
                        format!("{k} `{}` is defined twice", name.name),
                        "second definition",
                    )
                    .with_label(*first, "first defined here"),
                );
                continue;
            }
            names.push((name.name.clone(), name.span, kind));
            let role = if kind == "controller" {
                names::Role::Controller
            } else {
                names::Role::Other
            };
            self.emittable(name, role);
        }
    }

    fn check_items(&mut self, items: &[ast::Item]) {
        self.item_names(items);
        for item in items {
            if let ast::Item::Plant(b) = item {
                if self.model.plant(&b.name.name).is_some() {
                    continue;
                }
                if let Some(p) = self.check_plant(b) {
                    self.model.plants.push(p);
                } else {
                    self.failed.insert(b.name.name.clone());
                }
            }
        }
        for item in items {
            if let ast::Item::Controller(b) = item {
                if self.model.controller(&b.name.name).is_some() {
                    continue;
                }
                if let Some(c) = self.check_controller(b) {
                    self.model.controllers.push(c);
                } else {
                    self.failed.insert(b.name.name.clone());
                }
            }
        }
        self.c_symbols_distinct();
        let scalar = self.model.scalar();
        self.diags
            .extend(scalar::scalar_refusal(&self.model, scalar));
        for item in items {
            if let ast::Item::Scenario(b) = item {
                if self.model.scenario(&b.name.name).is_some() {
                    continue;
                }
                if let Some(s) = self.check_scenario(b) {
                    self.model.scenarios.push(s);
                }
            }
        }
    }

    /// Reports a name that the generated crate cannot carry in `role` (see `codegen::names`).
    /// Two controllers of one plant whose C ABI symbols collide ([`names::c_symbols`]) are
    /// refused: the C ABI would not link, or one controller would silently shadow the other.
    fn c_symbols_distinct(&mut self) {
        let mut seen: std::collections::BTreeMap<String, usize> = Default::default();
        for (i, c) in self.model.controllers.iter().enumerate() {
            let plant = &self.model.plants[c.plant].name;
            let clash = names::c_symbols(plant, &c.name)
                .into_iter()
                .find_map(|sym| match seen.get(&sym) {
                    Some(&j) => Some((sym, j)),
                    None => {
                        seen.insert(sym, i);
                        None
                    }
                });
            if let Some((sym, j)) = clash {
                let other = &self.model.controllers[j];
                self.diags.push(
                    Diagnostic::error(
                        c.span,
                        format!(
                            "controllers `{}` and `{}` of plant `{plant}` would both define `{sym}` in the C ABI",
                            other.name, c.name
                        ),
                        "choose another name",
                    )
                    .with_label(other.span, "the other controller")
                    .with_note("C names are built as icc_<plant>_<controller>_<function> and ICC_<PLANT>_<CONTROLLER>_<MACRO>: controller names must stay distinct there, ignoring case"),
                );
            }
        }
    }

    pub(crate) fn emittable(&mut self, id: &ast::Ident, role: names::Role) {
        if let Some(why) = names::refusal(&id.name, role) {
            self.diags.push(
                Diagnostic::error(
                    id.span,
                    format!("`{}` cannot be used as a name here", id.name),
                    "choose another name",
                )
                .with_note(why),
            );
        }
    }

    /// Reports `name` as unknown among `candidates`, with a near-miss suggestion.
    pub(crate) fn unknown(&mut self, what: &str, id: &ast::Ident, candidates: &[&str]) {
        if (what == "plant" || what == "controller") && self.failed.contains(&id.name) {
            return; // already reported where it is defined
        }
        let mut d = Diagnostic::error(
            id.span,
            format!("unknown {what} `{}`", id.name),
            format!("no such {what}"),
        );
        if let Some(s) = suggest(&id.name, candidates.iter().copied()) {
            d = d.with_note(format!("did you mean `{s}`?"));
        } else if !candidates.is_empty() && candidates.len() <= 12 {
            d = d.with_note(format!("expected one of: {}", candidates.join(", ")));
        }
        self.diags.push(d);
    }

    /// Reports a statement word that is not a statement of this block.
    pub(crate) fn unknown_statement(
        &mut self,
        id: &ast::Ident,
        block: &str,
        known: &[(&str, &str)],
    ) {
        if let Some((_, usage)) = known.iter().find(|(k, _)| *k == id.name) {
            self.diags.push(
                Diagnostic::error(
                    id.span,
                    format!("malformed `{}` statement", id.name),
                    "cannot read this statement",
                )
                .with_note(format!("expected: {usage}")),
            );
            return;
        }
        let mut d = Diagnostic::error(
            id.span,
            format!("unknown statement `{}` in a {block}", id.name),
            "not a statement here",
        );
        let words: Vec<&str> = known.iter().map(|(k, _)| *k).collect();
        if let Some(s) = suggest(&id.name, words.iter().copied()) {
            d = d.with_note(format!("did you mean `{s}`?"));
        } else {
            d = d.with_note(format!("{block} statements are: {}", words.join(", ")));
        }
        self.diags.push(d);
    }

    /// Reports a statement that may appear only once.
    pub(crate) fn once<T>(
        &mut self,
        slot: &mut Option<(T, Span)>,
        value: T,
        span: Span,
        what: &str,
    ) {
        if let Some((_, first)) = slot {
            self.diags.push(
                Diagnostic::error(span, format!("{what} is given twice"), "second time")
                    .with_label(*first, "first given here"),
            );
        } else {
            *slot = Some((value, span));
        }
    }

    /// Checks that a matrix is symmetric and positive semi-definite (or definite if `strict`).
    pub(crate) fn check_covariance(
        &mut self,
        m: &Mat,
        span: Span,
        what: &str,
        strict: bool,
    ) -> bool {
        let n = m.len();
        let norm = m
            .iter()
            .flatten()
            .fold(0.0f64, |a, x| a.max(x.abs()))
            .max(1e-300);
        for i in 0..n {
            for j in 0..i {
                if (m[i][j] - m[j][i]).abs() > 1e-9 * norm {
                    self.diags.push(Diagnostic::error(
                        span,
                        format!("{what} must be symmetric"),
                        format!("entry ({},{}) ≠ ({},{})", i + 1, j + 1, j + 1, i + 1),
                    ));
                    return false;
                }
            }
        }
        let dm = nalgebra::DMatrix::from_fn(n, n, |i, j| m[i][j]);
        // NaN when the eigenvalues cannot be computed, which fails both tests below.
        let min = crate::linalg::symmetric_eigen(&dm).map_or(f64::NAN, |e| {
            e.eigenvalues.iter().fold(f64::INFINITY, |a, &x| a.min(x))
        });
        let tol = 1e-12 * norm;
        let bad = min.is_nan() || if strict { min <= tol } else { min < -tol };
        if bad {
            let need = if strict {
                "positive definite"
            } else {
                "positive semi-definite"
            };
            let mut d = Diagnostic::error(
                span,
                format!("{what} must be {need}"),
                format!("smallest eigenvalue is {min:.3e}"),
            );
            if !strict && what.contains("LQR weight") {
                d = d.with_note(format!(
                    "with its smallest eigenvalue at {min:.3e} this is not a cost to minimise; the Riccati equation may still have a stabilising solution, but an LQR design needs Q ⪰ 0 (a tiny negative eigenvalue from rounding: symmetrise Q or clip it at 0)"
                ));
            }
            self.diags.push(d);
            return false;
        }
        true
    }
}
