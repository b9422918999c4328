//! Diagnostics as data: labelled spans and notes, rendered with miette for people and as plain
//! text for snapshot tests.

use std::fmt;
use std::path::{Path, PathBuf};

/// A byte range in one source file of a [`SourceMap`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct Span {
    /// Index of the file in the [`SourceMap`].
    pub file: u32,
    /// First byte.
    pub start: u32,
    /// One past the last byte.
    pub end: u32,
}

impl Span {
    /// A span covering `start..end` of `file`.
    pub fn new(file: u32, start: usize, end: usize) -> Span {
        Span {
            file,
            start: start as u32,
            end: end as u32,
        }
    }

    /// The smallest span covering both (same file assumed).
    pub fn to(self, other: Span) -> Span {
        Span {
            file: self.file,
            start: self.start.min(other.start),
            end: self.end.max(other.end),
        }
    }
}

/// One loaded source file.
#[derive(Clone, Debug)]
pub struct SourceFile {
    /// The path as the user gave it (relative paths stay relative, for stable output).
    pub path: PathBuf,
    /// The whole text.
    pub text: String,
}

/// Every file read while checking a model, addressed by [`Span::file`].
#[derive(Clone, Debug, Default)]
pub struct SourceMap {
    /// The files, in the order they were loaded.
    pub files: Vec<SourceFile>,
}

impl SourceMap {
    /// Adds a file and returns its index.
    pub fn add(&mut self, path: &Path, text: String) -> u32 {
        self.files.push(SourceFile {
            path: path.to_path_buf(),
            text,
        });
        (self.files.len() - 1) as u32
    }

    /// The text a span covers (empty if the span is out of range).
    pub fn snippet(&self, span: Span) -> &str {
        self.files
            .get(span.file as usize)
            .and_then(|f| f.text.get(span.start as usize..span.end as usize))
            .unwrap_or("")
    }

    /// `path:line:col` of the span start.
    pub fn place(&self, span: Span) -> String {
        let (line, col) = self.line_col(span);
        let path = self
            .files
            .get(span.file as usize)
            .map_or("<unknown>".into(), |f| f.path.display().to_string());
        format!("{path}:{line}:{col}")
    }

    /// 1-based line and column (in characters) of the span start.
    pub fn line_col(&self, span: Span) -> (usize, usize) {
        let Some(file) = self.files.get(span.file as usize) else {
            return (1, 1);
        };
        let start = (span.start as usize).min(file.text.len());
        let before = &file.text.as_bytes()[..start];
        let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
        let line_start = before
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |p| p + 1);
        let col = String::from_utf8_lossy(&before[line_start..])
            .chars()
            .count()
            + 1;
        (line, col)
    }
}

/// How serious a diagnostic is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Level {
    /// The model is refused.
    #[default]
    Error,
    /// The model is accepted, but probably not what was meant (`--deny-warnings` refuses it).
    Warning,
}

/// A problem found in a model, with the places it concerns.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    /// Error or warning.
    pub level: Level,
    /// One sentence saying what is wrong.
    pub message: String,
    /// The primary place first, then any related places.
    pub labels: Vec<(Span, String)>,
    /// Extra explanation or a suggested fix.
    pub notes: Vec<String>,
}

impl Diagnostic {
    /// A diagnostic with one labelled span.
    pub fn error(span: Span, message: impl Into<String>, label: impl Into<String>) -> Diagnostic {
        Diagnostic {
            level: Level::Error,
            message: message.into(),
            labels: vec![(span, label.into())],
            notes: Vec::new(),
        }
    }

    /// A warning with one labelled span.
    pub fn warning(span: Span, message: impl Into<String>, label: impl Into<String>) -> Diagnostic {
        Diagnostic {
            level: Level::Warning,
            ..Diagnostic::error(span, message, label)
        }
    }

    /// The same diagnostic as an error (for `--deny-warnings`).
    pub fn denied(self) -> Diagnostic {
        Diagnostic {
            level: Level::Error,
            ..self
        }
        .with_note("this is a warning, refused because of --deny-warnings")
    }

    /// Whether this is a warning.
    pub fn is_warning(&self) -> bool {
        self.level == Level::Warning
    }

    /// Adds a secondary label.
    pub fn with_label(mut self, span: Span, label: impl Into<String>) -> Diagnostic {
        self.labels.push((span, label.into()));
        self
    }

    /// Adds a note.
    pub fn with_note(mut self, note: impl Into<String>) -> Diagnostic {
        self.notes.push(note.into());
        self
    }

    /// The primary span.
    pub fn span(&self) -> Span {
        self.labels.first().map(|l| l.0).unwrap_or_default()
    }
}

/// A miette view of one diagnostic (all labels must be in the primary file to be shown together;
/// labels in other files are turned into notes).
struct MietteView<'a> {
    diag: &'a Diagnostic,
    source: Excerpt,
    labels: Vec<miette::LabeledSpan>,
    help: Option<String>,
}

impl fmt::Debug for MietteView<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.diag.message)
    }
}
impl fmt::Display for MietteView<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&shorten(&self.diag.message))
    }
}
impl std::error::Error for MietteView<'_> {}
impl miette::Diagnostic for MietteView<'_> {
    fn source_code(&self) -> Option<&dyn miette::SourceCode> {
        Some(&self.source)
    }
    fn labels(&self) -> Option<Box<dyn Iterator<Item = miette::LabeledSpan> + '_>> {
        Some(Box::new(self.labels.iter().cloned()))
    }
    fn severity(&self) -> Option<miette::Severity> {
        Some(match self.diag.level {
            Level::Error => miette::Severity::Error,
            Level::Warning => miette::Severity::Warning,
        })
    }
    fn help<'b>(&'b self) -> Option<Box<dyn fmt::Display + 'b>> {
        self.help
            .as_ref()
            .map(|h| Box::new(h.clone()) as Box<dyn fmt::Display>)
    }
}

/// The text miette draws from: the whole file, or a window of one long line, whose line numbers
/// start at `first_line`. Its name carries the location, counted in characters by
/// [`SourceMap::line_col`] (miette counts bytes, which disagrees after non-ASCII text).
struct Excerpt {
    name: String,
    text: String,
    first_line: usize,
}

impl miette::SourceCode for Excerpt {
    fn read_span<'a>(
        &'a self,
        span: &miette::SourceSpan,
        before: usize,
        after: usize,
    ) -> Result<Box<dyn miette::SpanContents<'a> + 'a>, miette::MietteError> {
        let inner = self.text.read_span(span, before, after)?;
        Ok(Box::new(miette::MietteSpanContents::new_named(
            self.name.clone(),
            inner.data(),
            *inner.span(),
            inner.line() + self.first_line,
            inner.column(),
            inner.line_count(),
        )))
    }
}

/// Runs of name characters longer than this are shown by their ends in messages.
const MAX_WORD: usize = 48;

/// `text` with every run of name characters longer than [`MAX_WORD`] cut to its first and last
/// 16 characters around `…` (a 100,000-character identifier stays one line).
fn shorten(text: &str) -> String {
    let mut out = String::with_capacity(text.len().min(1024));
    let mut word: Vec<char> = Vec::new();
    let flush = |word: &mut Vec<char>, out: &mut String| {
        if word.len() > MAX_WORD {
            out.extend(&word[..16]);
            out.push('…');
            out.extend(&word[word.len() - 16..]);
        } else {
            out.extend(word.iter());
        }
        word.clear();
    };
    for c in text.chars() {
        if c.is_alphanumeric() || c == '_' {
            word.push(c);
        } else {
            flush(&mut word, &mut out);
            out.push(c);
        }
    }
    flush(&mut word, &mut out);
    out
}

/// Lines longer than this many bytes are shown as a window around the primary label.
pub const MAX_SNIPPET_LINE: usize = 200;
/// Characters of context either side of the primary label in such a window.
const WINDOW_CONTEXT: usize = 40;

/// The byte range of the line holding `at`.
fn line_bounds(text: &str, at: usize) -> (usize, usize) {
    let bytes = text.as_bytes();
    let start = bytes[..at]
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |p| p + 1);
    let end = bytes[at..]
        .iter()
        .position(|&b| b == b'\n')
        .map_or(text.len(), |p| at + p);
    (start, end)
}

/// The nearest char boundary at or below `i`.
fn floor_boundary(text: &str, mut i: usize) -> usize {
    i = i.min(text.len());
    while !text.is_char_boundary(i) {
        i -= 1;
    }
    i
}

fn miette_view<'a>(map: &SourceMap, diag: &'a Diagnostic) -> MietteView<'a> {
    let primary = diag.span();
    let (line, col) = map.line_col(primary);
    let (path, text) = map.files.get(primary.file as usize).map_or_else(
        || ("<unknown>".to_string(), ""),
        |f| (f.path.display().to_string(), f.text.as_str()),
    );
    let name = format!("{path}:{line}:{col}");
    let clamp = |span: &Span| {
        let start = floor_boundary(text, span.start as usize);
        let end = floor_boundary(text, (span.end as usize).max(start));
        (start, end)
    };
    let long_line = diag.labels.iter().any(|(span, _)| {
        span.file == primary.file && {
            let (a, b) = line_bounds(text, clamp(span).0);
            b - a > MAX_SNIPPET_LINE
        }
    });
    let mut notes = diag.notes.clone();
    let mut labels = Vec::new();
    let source = if long_line {
        // One window of the primary line; every other label becomes a note with its place.
        let (s, e) = clamp(&primary);
        let (ls, le) = line_bounds(text, s);
        let ws = floor_boundary(text, s.saturating_sub(WINDOW_CONTEXT).max(ls));
        let e = e.min(s + MAX_SNIPPET_LINE / 2).min(le);
        let we = floor_boundary(text, (e + WINDOW_CONTEXT).min(le));
        let lead = if ws > ls { "…" } else { "" };
        let tail = if we < le { "…" } else { "" };
        let window = format!("{lead}{}{tail}", &text[ws..we]);
        if let Some((_, label)) = diag.labels.first() {
            let at = lead.len() + (s - ws);
            labels.push(miette::LabeledSpan::new(
                Some(shorten(label)),
                at,
                e.saturating_sub(s).min(window.len() - at),
            ));
        }
        for (span, label) in diag.labels.iter().skip(1) {
            notes.push(format!("{label} ({})", map.place(*span)));
        }
        Excerpt {
            name,
            text: window,
            first_line: line - 1,
        }
    } else {
        for (span, label) in &diag.labels {
            if span.file == primary.file {
                let (start, end) = clamp(span);
                labels.push(miette::LabeledSpan::new(
                    Some(shorten(label)),
                    start,
                    end - start,
                ));
            } else {
                notes.push(format!("{label} ({})", map.place(*span)));
            }
        }
        Excerpt {
            name,
            text: text.to_string(),
            first_line: 0,
        }
    };
    MietteView {
        diag,
        source,
        labels,
        help: (!notes.is_empty()).then(|| shorten(&notes.join("\n"))),
    }
}

/// At most this many diagnostics are rendered; the rest are counted.
pub const MAX_RENDERED: usize = 50;

/// Renders diagnostics for a terminal or a snapshot, each once: `error: message`, then the
/// snippet under a `file:line:col` header (columns in characters) with a caret. With
/// `color = false` the output is plain text and stable across machines.
pub fn render(map: &SourceMap, diags: &[Diagnostic], color: bool) -> String {
    let mut theme = if color {
        miette::GraphicalTheme::unicode()
    } else {
        miette::GraphicalTheme::unicode_nocolor()
    };
    theme.characters.error = "error:".into();
    theme.characters.warning = "warning:".into();
    let handler = miette::GraphicalReportHandler::new_themed(theme)
        .with_width(100)
        .with_context_lines(1)
        .without_primary_span_start();
    let mut out = String::new();
    for diag in diags.iter().take(MAX_RENDERED) {
        let view = miette_view(map, diag);
        if handler.render_report(&mut out, &view).is_err() {
            out.push_str(&format!(
                "{}: {}: {}\n  (could not render the snippet)\n",
                if diag.is_warning() {
                    "warning"
                } else {
                    "error"
                },
                map.place(diag.span()),
                diag.message
            ));
        }
    }
    if diags.len() > MAX_RENDERED {
        out.push_str(&format!(
            "... and {} more diagnostics\n",
            diags.len() - MAX_RENDERED
        ));
    }
    out
}

/// The closest candidate to `name` by edit distance, if it is close enough to be a likely typo.
///
/// Bounded: names longer than [`MAX_SUGGEST_CHARS`] get no suggestion, and a candidate whose
/// length differs by more than the allowed distance is skipped before any distance is computed,
/// so the search costs at most `MAX_SUGGEST_CHARS`² per candidate.
pub fn suggest<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let len = name.chars().count();
    if len > MAX_SUGGEST_CHARS {
        return None;
    }
    let limit = (len / 3).max(1);
    candidates
        .into_iter()
        .filter(|c| c.chars().count().abs_diff(len) <= limit)
        .map(|c| (edit_distance(name, c), c))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, c)| (*d, *c))
        .map(|(_, c)| c)
}

/// Names longer than this get no "did you mean" suggestion.
pub const MAX_SUGGEST_CHARS: usize = 64;

/// Levenshtein distance over chars.
pub fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_table() {
        for (a, b, d) in [
            ("", "", 0),
            ("l_p", "l_p", 0),
            ("lp", "l_p", 1),
            ("kitten", "sitting", 3),
        ] {
            assert_eq!(edit_distance(a, b), d, "{a} vs {b}");
        }
    }

    #[test]
    fn suggestion_picks_near_miss_only() {
        assert_eq!(suggest("l_pp", ["l_p", "m_p", "L_r"]), Some("l_p"));
        assert_eq!(suggest("zzz", ["l_p", "m_p"]), None);
    }

    #[test]
    fn line_col_is_one_based() {
        let mut map = SourceMap::default();
        map.add(Path::new("a.icm"), "ab\ncd".into());
        assert_eq!(map.line_col(Span::new(0, 0, 1)), (1, 1));
        assert_eq!(map.line_col(Span::new(0, 4, 5)), (2, 2));
    }

    /// A diagnostic far along one long line renders a bounded window with the right column,
    /// and a huge name in the message is shortened (miette once panicked past column 65,535).
    #[test]
    fn long_lines_and_names_render_bounded() {
        let name = "a".repeat(100_000);
        let text = format!("/* é */ x = 1+{}+{name} ", "1+".repeat(40_000));
        let at = text.find(&name).unwrap();
        let mut map = SourceMap::default();
        map.add(Path::new("long.icm"), text.clone());
        let d = Diagnostic::error(
            Span::new(0, at, at + name.len()),
            format!("unknown name `{name}`"),
            "not declared",
        )
        .with_label(Span::new(0, 8, 9), "first");
        let out = render(&map, &[d], false);
        let col = text[..at].chars().count() + 1;
        assert!(out.contains(&format!("long.icm:1:{col}")), "{out}");
        assert!(out.len() < 4_000, "{} bytes", out.len());
        assert!(out.contains("aaaaaaaaaaaaaaaa…aaaaaaaaaaaaaaaa"), "{out}");
        assert!(out.contains("first (long.icm:1:8)"), "{out}");
    }

    #[test]
    fn suggestion_search_is_bounded() {
        let long = "b".repeat(100_000);
        let near = format!("{long}c");
        assert_eq!(suggest(&long, [near.as_str(), "b"]), None);
        assert_eq!(suggest("lenght", ["length", &long]), Some("length"));
    }
}
