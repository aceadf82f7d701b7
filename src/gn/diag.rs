//! Source positions and diagnostics: every error names a line, a column and what was
//! expected, and renders as `FILE:LINE:COL: error: MESSAGE` with the line and a caret.

use std::fmt::Write as _;

/// A half-open byte range `start..end` in the script text.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Span {
    pub start: usize,
    pub end: usize,
}

impl Span {
    pub fn new(start: usize, end: usize) -> Span {
        Span { start, end }
    }

    /// The smallest span covering both.
    pub fn to(self, other: Span) -> Span {
        Span::new(self.start.min(other.start), self.end.max(other.end))
    }
}

/// One problem in a script.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    pub span: Span,
    pub message: String,
    /// A hint that helps fix it ("did you mean `reflect`?"), if there is one.
    pub help: Option<String>,
    /// Set when the problem is a configured limit being exceeded (so a service can
    /// report which limit, and its value, apart from mistakes in the script).
    pub limit: Option<LimitExceeded>,
}

/// Which limit a script exceeded, and its configured value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LimitExceeded {
    /// The `scene::Limits` field: `max_patches`, `max_surfaces`, ...
    pub name: &'static str,
    pub value: u64,
}

impl Diagnostic {
    pub fn new(span: Span, message: impl Into<String>) -> Diagnostic {
        Diagnostic { span, message: message.into(), help: None, limit: None }
    }

    pub fn with_limit(mut self, name: &'static str, value: u64) -> Diagnostic {
        self.limit = Some(LimitExceeded { name, value });
        self
    }

    pub fn with_help(mut self, help: impl Into<String>) -> Diagnostic {
        self.help = Some(help.into());
        self
    }
}

/// A 1-based line and column (the column counts characters, not bytes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LineCol {
    pub line: usize,
    pub column: usize,
}

/// Maps byte offsets to lines and columns.
pub struct LineIndex<'a> {
    src: &'a str,
    /// Byte offset of the first character of each line.
    line_starts: Vec<usize>,
}

impl<'a> LineIndex<'a> {
    pub fn new(src: &'a str) -> LineIndex<'a> {
        let mut line_starts = vec![0];
        line_starts.extend(src.match_indices('\n').map(|(i, _)| i + 1));
        LineIndex { src, line_starts }
    }

    pub fn line_col(&self, offset: usize) -> LineCol {
        let offset = self.floor_char_boundary(offset.min(self.src.len()));
        let line = self.line_starts.partition_point(|&s| s <= offset) - 1;
        let column = self.src[self.line_starts[line]..offset].chars().count() + 1;
        LineCol { line: line + 1, column }
    }

    /// The text of 1-based line `line`, without its line ending.
    pub fn line_text(&self, line: usize) -> &'a str {
        let start = self.line_starts[line - 1];
        let end = self.line_starts.get(line).map_or(self.src.len(), |&e| e - 1);
        self.src[start..end].trim_end_matches('\r')
    }

    fn floor_char_boundary(&self, mut offset: usize) -> usize {
        while !self.src.is_char_boundary(offset) {
            offset -= 1;
        }
        offset
    }

    /// Renders one diagnostic as `FILE:LINE:COL: error: MESSAGE`, the source line, a caret
    /// line under the offending word, and the help if any.
    pub fn render(&self, file: &str, d: &Diagnostic) -> String {
        let at = self.line_col(d.span.start);
        let mut out = format!("{file}:{}:{}: error: {}\n", at.line, at.column, d.message);
        let text = self.line_text(at.line);
        let gutter = at.line.to_string().len();
        // The caret covers the span's part on its first line, at least one character.
        let end = self.line_col(d.span.end.max(d.span.start));
        let width = if end.line == at.line { end.column.saturating_sub(at.column).max(1) } else { 1 };
        let pad: String = text.chars().take(at.column - 1).map(|c| if c == '\t' { '\t' } else { ' ' }).collect();
        let _ = writeln!(out, "{:gutter$} |", "");
        let _ = writeln!(out, "{} | {}", at.line, text);
        let _ = writeln!(out, "{:gutter$} | {pad}{}", "", "^".repeat(width));
        if let Some(help) = &d.help {
            let _ = writeln!(out, "{:gutter$} = help: {help}", "");
        }
        out
    }
}

/// The known name nearest to `word`, if it is close enough to be a plausible typo.
pub fn nearest<'n>(word: &str, known: &[&'n str]) -> Option<&'n str> {
    let word = word.to_ascii_lowercase();
    known
        .iter()
        .map(|k| (edit_distance(&word, k), *k))
        .filter(|(d, k)| *d <= (k.len() / 3).max(1) + 1)
        .min_by_key(|(d, _)| *d)
        .map(|(_, k)| k)
}

/// Levenshtein distance over characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != *cb)).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_characters_from_one() {
        let src = "ab\nçd e\n";
        let idx = LineIndex::new(src);
        assert_eq!(idx.line_col(0), LineCol { line: 1, column: 1 });
        assert_eq!(idx.line_col(3), LineCol { line: 2, column: 1 });
        let e = src.find('e').unwrap();
        assert_eq!(idx.line_col(e), LineCol { line: 2, column: 4 });
        assert_eq!(idx.line_text(2), "çd e");
    }

    #[test]
    fn render_has_position_line_and_caret() {
        let src = "gn_material m radiosity reflct 1 1 1\n";
        let idx = LineIndex::new(src);
        let d = Diagnostic::new(Span::new(24, 30), "unknown option `reflct`").with_help("did you mean `reflect`?");
        let text = idx.render("a.gn", &d);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "a.gn:1:25: error: unknown option `reflct`");
        assert_eq!(lines[2], "1 | gn_material m radiosity reflct 1 1 1");
        assert_eq!(lines[3], format!("  | {}^^^^^^", " ".repeat(24)));
        assert!(lines[4].contains("did you mean `reflect`?"));
    }

    #[test]
    fn nearest_suggests_typos_only() {
        let known = ["reflect", "emission", "shade"];
        assert_eq!(nearest("reflct", &known), Some("reflect"));
        assert_eq!(nearest("emision", &known), Some("emission"));
        assert_eq!(nearest("zzzzzzzz", &known), None);
    }
}
