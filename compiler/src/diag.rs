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

    /// 1-based line and column of the span start.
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

/// A problem found in a model, with the places it concerns.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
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
            message: message.into(),
            labels: vec![(span, label.into())],
            notes: Vec::new(),
        }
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
    source: miette::NamedSource<String>,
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
        f.write_str(&self.diag.message)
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
    fn help<'b>(&'b self) -> Option<Box<dyn fmt::Display + 'b>> {
        self.help
            .as_ref()
            .map(|h| Box::new(h.clone()) as Box<dyn fmt::Display>)
    }
}

fn miette_view<'a>(map: &SourceMap, diag: &'a Diagnostic) -> MietteView<'a> {
    let primary = diag.span();
    let file = map.files.get(primary.file as usize);
    let (name, text) = file.map_or_else(
        || ("<unknown>".to_string(), String::new()),
        |f| (f.path.display().to_string(), f.text.clone()),
    );
    let mut notes = diag.notes.clone();
    let mut labels = Vec::new();
    for (span, label) in &diag.labels {
        if span.file == primary.file {
            let start = (span.start as usize).min(text.len());
            let len = (span.end.saturating_sub(span.start) as usize).min(text.len() - start);
            labels.push(miette::LabeledSpan::new(Some(label.clone()), start, len));
        } else {
            let (line, col) = map.line_col(*span);
            let path = map
                .files
                .get(span.file as usize)
                .map_or("<unknown>".into(), |f| f.path.display().to_string());
            notes.push(format!("{label} ({path}:{line}:{col})"));
        }
    }
    MietteView {
        diag,
        source: miette::NamedSource::new(name, text),
        labels,
        help: (!notes.is_empty()).then(|| notes.join("\n")),
    }
}

/// At most this many diagnostics are rendered; the rest are counted.
pub const MAX_RENDERED: usize = 50;

/// Renders diagnostics for a terminal or a snapshot: `file:line:col`, the snippet and a caret.
/// With `color = false` the output is plain text and stable across machines.
pub fn render(map: &SourceMap, diags: &[Diagnostic], color: bool) -> String {
    let theme = if color {
        miette::GraphicalTheme::unicode()
    } else {
        miette::GraphicalTheme::unicode_nocolor()
    };
    let handler = miette::GraphicalReportHandler::new_themed(theme)
        .with_width(100)
        .with_context_lines(1);
    let mut out = String::new();
    for diag in diags.iter().take(MAX_RENDERED) {
        let (line, col) = map.line_col(diag.span());
        let path = map
            .files
            .get(diag.span().file as usize)
            .map_or("<unknown>".into(), |f| f.path.display().to_string());
        out.push_str(&format!("error: {path}:{line}:{col}: {}\n", diag.message));
        let view = miette_view(map, diag);
        if handler.render_report(&mut out, &view).is_err() {
            out.push_str("  (could not render the snippet)\n");
        }
    }
    if diags.len() > MAX_RENDERED {
        out.push_str(&format!(
            "... and {} more errors\n",
            diags.len() - MAX_RENDERED
        ));
    }
    out
}

/// The closest candidate to `name` by edit distance, if it is close enough to be a likely typo.
pub fn suggest<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let limit = (name.chars().count() / 3).max(1);
    candidates
        .into_iter()
        .map(|c| (edit_distance(name, c), c))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, c)| (*d, *c))
        .map(|(_, c)| c)
}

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
}
