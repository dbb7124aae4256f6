//! Errors of configuration files, and where in a file a field is.
//!
//! Every error names the file, the field (a dotted key path such as `limits.temperature_warn_c`, or
//! `servo_bus.servo_ids[3]`) and, where the text is at hand, the line and column, so an operator can
//! go straight to the mistake.

use std::fmt;
use std::path::PathBuf;

/// A line and column in a text file, both counted from 1 (columns in characters).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LineCol {
    /// Line, from 1.
    pub line: usize,
    /// Column, from 1.
    pub column: usize,
}

impl LineCol {
    /// The line and column of byte offset `offset` in `text` (clamped to the end of the text).
    #[must_use]
    pub fn of_offset(text: &str, offset: usize) -> Self {
        let mut offset = offset.min(text.len());
        while !text.is_char_boundary(offset) {
            offset -= 1;
        }
        let before = &text[..offset];
        let line = before.matches('\n').count() + 1;
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        let column = before[line_start..].chars().count() + 1;
        Self { line, column }
    }
}

impl fmt::Display for LineCol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.line, self.column)
    }
}

/// One thing wrong with one field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldProblem {
    /// The field's path, e.g. `limits.temperature_warn_c`; empty for the document as a whole.
    pub field: String,
    /// Where the field is in the file, when known.
    pub at: Option<LineCol>,
    /// What is wrong and what was expected.
    pub message: String,
}

impl FieldProblem {
    /// A problem with `field` whose position is not (yet) known.
    #[must_use]
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            at: None,
            message: message.into(),
        }
    }
}

/// Formats `file[:line:col]: field: message`.
pub(crate) struct Located<'a> {
    pub(crate) file: &'a std::path::Path,
    pub(crate) problem: &'a FieldProblem,
}

impl fmt::Display for Located<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(at) = self.problem.at {
            write!(f, ":{at}")?;
        }
        if self.problem.field.is_empty() {
            write!(f, ": {}", self.problem.message)
        } else {
            write!(
                f,
                ": field `{}`: {}",
                self.problem.field, self.problem.message
            )
        }
    }
}

/// Formats a list of problems, one per line, each with the file.
pub(crate) fn located_list(file: &std::path::Path, problems: &[FieldProblem]) -> String {
    problems
        .iter()
        .map(|problem| Located { file, problem }.to_string())
        .collect::<Vec<_>>()
        .join("\n")
}

/// Why a configuration file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read (missing, permissions, not UTF-8).
    #[error("{}: cannot read the configuration file: {source}", file.display())]
    Read {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid TOML, or a field has the wrong type, an unknown name, is missing or has
    /// a value its type cannot hold.
    #[error("{}", Located { file, problem })]
    Parse {
        /// The file.
        file: PathBuf,
        /// The field, where it is and what was expected.
        problem: FieldProblem,
    },
    /// The file parsed, but values are out of range or inconsistent with each other.
    #[error("{}", located_list(file, problems))]
    Invalid {
        /// The file.
        file: PathBuf,
        /// Every problem found (at least one).
        problems: Vec<FieldProblem>,
    },
}

impl ConfigError {
    /// The problems this error reports (empty for [`ConfigError::Read`]).
    #[must_use]
    pub fn problems(&self) -> &[FieldProblem] {
        match self {
            Self::Read { .. } => &[],
            Self::Parse { problem, .. } => std::slice::from_ref(problem),
            Self::Invalid { problems, .. } => problems,
        }
    }
}

/// Formats a serde_path_to_error path the way the config's errors name fields: `a.b[3].c`.
pub(crate) fn format_path(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut out = String::new();
    for segment in path.iter() {
        match segment {
            Segment::Seq { index } => out.push_str(&format!("[{index}]")),
            Segment::Map { key } | Segment::Enum { variant: key } => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(key);
            }
            Segment::Unknown => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push('?');
            }
        }
    }
    out
}

/// For a serde "missing field `x`" message at `path`, the path of the missing field itself, so the
/// error names the field that is missing rather than its parent.
pub(crate) fn missing_field_path(path: &str, message: &str) -> Option<String> {
    let rest = message.strip_prefix("missing field `")?;
    let name = &rest[..rest.find('`')?];
    Some(if path.is_empty() {
        name.to_owned()
    } else {
        format!("{path}.{name}")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_and_column_count_characters_from_one() {
        let text = "a = 1\nbé = 2\n";
        assert_eq!(LineCol::of_offset(text, 0), LineCol { line: 1, column: 1 });
        assert_eq!(LineCol::of_offset(text, 6), LineCol { line: 2, column: 1 });
        // 'é' is two bytes: the '=' after "bé " is column 4.
        assert_eq!(LineCol::of_offset(text, 10), LineCol { line: 2, column: 4 });
        // Inside a multi-byte character and past the end: clamped, no panic.
        assert_eq!(LineCol::of_offset(text, 8).line, 2);
        assert_eq!(LineCol::of_offset(text, 1000).line, 3);
    }

    #[test]
    fn missing_field_paths_name_the_field() {
        assert_eq!(
            missing_field_path("limits", "missing field `tilt_limit_deg`").as_deref(),
            Some("limits.tilt_limit_deg")
        );
        assert_eq!(
            missing_field_path("", "missing field `imu`").as_deref(),
            Some("imu")
        );
        assert_eq!(missing_field_path("x", "invalid type"), None);
    }
}
