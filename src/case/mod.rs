//! Case files: schema, loading, validation and the resolved setup a run starts from.
//!
//! Loading happens in two passes: serde turns the TOML into [`Case`] (unknown keys and
//! wrong types are refused there, with toml's line and column), then [`validate`] checks
//! every value against its allowed range and builds the [`Setup`] — or collects every
//! problem it finds, each naming the key, its line, the value, the unit and what is allowed.

pub mod demo;
mod powder;
pub mod reference;
mod schema;
mod validate;

pub use schema::*;
pub use validate::{fmt_num, validate, validate_in, LaserSetup, Setup, HALO, MAX_CELLS, TABLE_T_MAX};

use std::fmt;
use std::path::{Path, PathBuf};

/// One rejected value.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// Dotted key path, e.g. `domain.cell` or `laser.path[1].speed`.
    pub key: String,
    /// 1-based line of the key in the case file, when known.
    pub line: Option<usize>,
    /// The value as given (empty when the key is missing).
    pub value: String,
    /// What is wrong and what is allowed.
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.key)?;
        if !self.value.is_empty() {
            write!(f, " = {}", self.value)?;
        }
        if let Some(l) = self.line {
            write!(f, " (line {l})")?;
        }
        write!(f, ": {}", self.message)
    }
}

/// Why a case cannot run.
#[derive(Debug, thiserror::Error)]
pub enum CaseError {
    #[error("cannot read case file {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{0}")]
    Syntax(String),
    #[error("{}", format_problems(.0))]
    Invalid(Vec<Problem>),
}

fn format_problems(p: &[Problem]) -> String {
    let mut s = format!("the case has {} problem{}:", p.len(), if p.len() == 1 { "" } else { "s" });
    for q in p {
        s.push_str("\n  - ");
        s.push_str(&q.to_string());
    }
    s
}

/// Parses case-file text (no validation beyond types and unknown keys).
pub fn parse(text: &str, origin: &str) -> Result<Case, CaseError> {
    toml::from_str::<Case>(text).map_err(|e| CaseError::Syntax(format!("{origin}: {e}")))
}

/// Reads, parses and validates a case file (files it names are relative to its folder).
pub fn load(path: &Path) -> Result<Setup, CaseError> {
    let text = std::fs::read_to_string(path).map_err(|source| CaseError::Io { path: path.to_path_buf(), source })?;
    let case = parse(&text, &path.display().to_string())?;
    validate_in(case, Some(&text), Some(path.parent().unwrap_or(Path::new("."))))
}

/// Parses and validates case-file text whose files are relative to `dir`; `origin` names
/// it in messages.
pub fn load_str_in(text: &str, origin: &str, dir: &Path) -> Result<Setup, CaseError> {
    let case = parse(text, origin)?;
    validate_in(case, Some(text), Some(dir))
}

/// Parses and validates case-file text; `origin` names it in messages.
pub fn load_str(text: &str, origin: &str) -> Result<Setup, CaseError> {
    let case = parse(text, origin)?;
    validate(case, Some(text))
}

/// Finds the 1-based line of a key path (`["laser", "path", "1", "speed"]`) in TOML text;
/// when the full path is absent, the line of its longest present prefix.
pub fn line_of(text: &str, path: &[&str]) -> Option<usize> {
    enum Node<'a> {
        Item(&'a toml_edit::Item),
        Table(&'a toml_edit::Table),
    }
    let doc = toml_edit::ImDocument::parse(text).ok()?;
    let mut node = Node::Table(doc.as_table());
    let mut span = None;
    for key in path {
        let next = match node {
            Node::Table(t) => t.get_key_value(key).map(|(k, v)| {
                span = k.span().or_else(|| v.span()).or(span.clone());
                Node::Item(v)
            }),
            Node::Item(item) => match (key.parse::<usize>(), item) {
                (Ok(i), toml_edit::Item::ArrayOfTables(a)) => a.get(i).map(|t| {
                    span = t.span().or(span.clone());
                    Node::Table(t)
                }),
                (Ok(_), _) => None,
                (Err(_), _) => item.as_table_like().and_then(|t| t.get_key_value(key)).map(|(k, v)| {
                    span = k.span().or_else(|| v.span()).or(span.clone());
                    Node::Item(v)
                }),
            },
        };
        match next {
            Some(n) => node = n,
            None => break,
        }
    }
    span.map(|s| line_at(text, s))
}

fn line_at(text: &str, span: std::ops::Range<usize>) -> usize {
    text[..span.start.min(text.len())].bytes().filter(|&b| b == b'\n').count() + 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_of_nested_keys_and_path_segments() {
        let text = "title = \"x\"\n[domain]\nsize = [1, 2, 3]\ncell = 5e-6\n\n[laser]\npower = 10.0\n[[laser.path]]\nfrom = [0, 0]\n[[laser.path]]\nfrom = [1, 1]\nspeed = 2.0\n";
        assert_eq!(line_of(text, &["domain", "cell"]), Some(4));
        assert_eq!(line_of(text, &["laser", "power"]), Some(7));
        assert_eq!(line_of(text, &["laser", "path", "1", "speed"]), Some(12));
        assert_eq!(line_of(text, &["laser", "path", "0", "from"]), Some(9));
    }
}
