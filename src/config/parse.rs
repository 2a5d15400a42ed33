//! TOML text → [`RunConfig`]: types and unknown keys checked (values are [`resolve`]'s), each
//! error located at its dotted key and line.
//!
//! [`resolve`]: crate::config::resolve

use std::path::Path;

use crate::config::tables::{ConfigError, RunConfig};

/// Line (1-based) of a byte offset.
fn line_of(text: &str, offset: usize) -> usize {
    text[..char_floor(text, offset)].matches('\n').count() + 1
}

/// The largest char boundary of `text` at or before `offset`.
fn char_floor(text: &str, offset: usize) -> usize {
    let mut o = offset.min(text.len());
    while !text.is_char_boundary(o) {
        o -= 1;
    }
    o
}

/// The dotted key a TOML parse error points at, reconstructed from the source text.
fn key_at(text: &str, offset: usize) -> String {
    let mut table = String::new();
    let upto = &text[..char_floor(text, offset)];
    for line in upto.lines() {
        let l = line.trim();
        if l.starts_with('[') && l.ends_with(']') {
            table = l.trim_matches(|c| c == '[' || c == ']').trim().to_string();
        }
    }
    let line_start = upto.rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("");
    let key = line.split('=').next().unwrap_or("").trim();
    let key = if key.starts_with('[') || line.find('=').is_none() {
        ""
    } else {
        key
    };
    match (table.is_empty(), key.is_empty()) {
        (true, true) => "(top level)".to_string(),
        (true, false) => key.to_string(),
        (false, true) => table,
        (false, false) => format!("{table}.{key}"),
    }
}

impl RunConfig {
    /// Parse TOML text (types and unknown keys checked, values not yet); `file` names the
    /// source in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, ConfigError> {
        let cfg: RunConfig = toml::from_str(text).map_err(|e| {
            let (key, line) = match e.span() {
                Some(span) => (key_at(text, span.start), line_of(text, span.start)),
                None => ("(top level)".to_string(), 0),
            };
            let msg = e.message().replace('\n', " ");
            ConfigError {
                file: file.to_string(),
                key,
                message: if line > 0 {
                    format!("line {line}: {msg}")
                } else {
                    msg
                },
            }
        })?;
        Ok(cfg)
    }

    /// [`RunConfig::parse`], then the checks a run makes ([`RunConfig::resolve`]): a complete
    /// file, valid as it stands.
    pub fn from_toml(text: &str, file: &str) -> Result<Self, ConfigError> {
        Ok(Self::parse(text, file)?.resolve(file)?.cfg)
    }

    /// Read a config file (parsed, not yet validated: see [`crate::config::resolve`]).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.display().to_string(),
            key: "(file)".into(),
            message: format!("cannot read: {e}"),
        })?;
        Self::parse(&text, &path.display().to_string())
    }
}

/// The TOML table of the file `path`; errors name it (key `(file)`).
pub(super) fn read_table(path: &Path) -> Result<toml::Table, ConfigError> {
    let bad = |message: String| ConfigError {
        file: path.display().to_string(),
        key: "(file)".into(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    toml::from_str(&text).map_err(|e| bad(e.message().replace('\n', " ")))
}
