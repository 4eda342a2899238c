//! The TOML plumbing under loading: parsing a source, merging tables, setting
//! a dotted key, and finding the file and line a key came from for an error.

use super::{ConfigError, Source};

/// Line (1-based) of a byte offset.
pub(super) fn line_of_offset(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())]
        .bytes()
        .filter(|b| *b == b'\n')
        .count()
        + 1
}

/// Split `a.b[2].c` into segments `a`, `b`, `[2]`, `c`.
pub(super) fn segments(path: &str) -> Vec<String> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let mut rest = part;
        while let Some(open) = rest.find('[') {
            if open > 0 {
                out.push(rest[..open].to_string());
            }
            let close = rest[open..]
                .find(']')
                .map(|c| c + open)
                .unwrap_or(rest.len() - 1);
            out.push(rest[open..=close].to_string());
            rest = &rest[(close + 1).min(rest.len())..];
        }
        if !rest.is_empty() {
            out.push(rest.to_string());
        }
    }
    out
}

/// The line of the deepest part of `path` present in a TOML text.
pub fn line_of_key(text: &str, path: &str) -> Option<usize> {
    let doc = toml_edit::ImDocument::parse(text).ok()?;
    let mut item = doc.as_item();
    let mut best: Option<usize> = None;
    for seg in segments(path) {
        if let Some(idx) = seg.strip_prefix('[').and_then(|s| s.strip_suffix(']')) {
            let i: usize = idx.parse().ok()?;
            match item.get(i) {
                Some(next) => {
                    if let Some(span) = next.span() {
                        best = Some(span.start);
                    } else if let Some(t) = next.as_table() {
                        best = t.span().map(|s| s.start).or(best);
                    }
                    item = next;
                }
                None => break,
            }
        } else {
            let key_span = item
                .as_table()
                .and_then(|t| t.key(&seg))
                .and_then(|k| k.span())
                .or_else(|| {
                    item.as_inline_table()
                        .and_then(|t| t.key(&seg))
                        .and_then(|k| k.span())
                });
            match item.get(seg.as_str()) {
                Some(next) => {
                    best = key_span
                        .map(|s| s.start)
                        .or(next.span().map(|s| s.start))
                        .or(best);
                    item = next;
                }
                None => break,
            }
        }
    }
    best.map(|o| line_of_offset(text, o))
}

pub(super) fn parse_table(src: &Source) -> Result<toml::Table, ConfigError> {
    src.text.parse::<toml::Table>().map_err(|e| ConfigError {
        file: src.name.clone(),
        line: e.span().map(|s| line_of_offset(&src.text, s.start)),
        key: String::new(),
        message: format!("not valid TOML: {}", e.message()),
    })
}

pub(super) fn merge(into: &mut toml::Table, from: toml::Table) {
    for (k, v) in from {
        match (into.get_mut(&k), v) {
            (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge(a, b),
            (_, v) => {
                into.insert(k, v);
            }
        }
    }
}

/// Set a dotted key to a TOML value in a table; the key must already exist
/// (an override of a misspelt key must not pass silently).
pub(super) fn set_path(
    table: &mut toml::Table,
    key: &str,
    value: toml::Value,
) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    let mut t = table;
    for (i, p) in parts.iter().enumerate() {
        if i + 1 == parts.len() {
            return match t.get_mut(*p) {
                Some(slot) => {
                    *slot = value;
                    Ok(())
                }
                None => Err("no such key".to_string()),
            };
        }
        t = match t.get_mut(*p) {
            Some(toml::Value::Table(next)) => next,
            _ => return Err("no such key".to_string()),
        };
    }
    Err("empty key".to_string())
}

/// Parse a `--set` value as TOML (number, bool, array…), else as a string.
pub(super) fn parse_value(text: &str) -> toml::Value {
    format!("v = {text}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(text.to_string()))
}

pub(super) fn deserialize<T: serde::de::DeserializeOwned>(
    table: toml::Table,
    sources: &[&Source],
    fallback: &str,
    set_keys: &[String],
) -> Result<T, ConfigError> {
    serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
        let path = e.path().to_string();
        let path = if path == "." { String::new() } else { path };
        locate(sources, fallback, &path, e.inner().to_string(), set_keys)
    })
}

/// An error at `key`: blamed on `--set` when a `--set` gave that key (or a
/// table above it), else placed in the first source whose text holds the key.
pub(super) fn locate(
    sources: &[&Source],
    fallback: &str,
    key: &str,
    message: String,
    set_keys: &[String],
) -> ConfigError {
    let from_set = set_keys.iter().any(|sk| {
        key == sk
            || key
                .strip_prefix(sk.as_str())
                .is_some_and(|rest| rest.starts_with('.') || rest.starts_with('['))
    });
    if from_set {
        return ConfigError {
            file: "--set".into(),
            line: None,
            key: key.to_string(),
            message,
        };
    }
    // A relation between keys of one table ("need soft_limit <
    // centring_full_limit ≤ hard_limit") is named by one of them; if the
    // user set another that the message names, that --set is the cause.
    if let Some((table, _)) = key.rsplit_once('.') {
        let named_in_message = |sk: &&String| {
            sk.rsplit_once('.').is_some_and(|(t, leaf)| {
                t == table
                    && message
                        .split(|c: char| !(c.is_alphanumeric() || c == '_'))
                        .any(|w| w == leaf)
            })
        };
        if let Some(sk) = set_keys.iter().find(named_in_message) {
            return ConfigError {
                file: "--set".into(),
                line: None,
                key: sk.clone(),
                message,
            };
        }
    }
    for s in sources {
        if let Some(line) = (!key.is_empty())
            .then(|| line_of_key(&s.text, key))
            .flatten()
        {
            return ConfigError {
                file: s.name.clone(),
                line: Some(line),
                key: key.to_string(),
                message,
            };
        }
    }
    ConfigError {
        file: fallback.to_string(),
        line: None,
        key: key.to_string(),
        message,
    }
}
