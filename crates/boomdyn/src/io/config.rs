//! `boomdyn config`: a scenario as a complete TOML file with a comment on every field.
//!
//! The structure and the names come from the serde structs (the scenario serialized to a
//! [`toml::Value`]); the comments, the layout (headers or inline) and the commented-out hints
//! of absent optional fields from the field table [`crate::study::fields::FIELDS`].

use crate::study::fields::{self, Allowed, FieldDoc, Layout};
use crate::study::scenario::Scenario;
use std::collections::HashSet;
use toml::Value;

/// Column of the trailing comments.
const COMMENT_COLUMN: usize = 32;
/// Width of the comment text.
const COMMENT_WIDTH: usize = 68;

/// A float as TOML reads it back to the same bits (shortest round-trip digits, always with a
/// decimal point or an exponent).
fn float(x: f64) -> String {
    if x.is_nan() {
        return "nan".into();
    }
    if x.is_infinite() {
        return if x > 0.0 { "inf" } else { "-inf" }.into();
    }
    let s = format!("{x:?}");
    if s.contains(['.', 'e', 'E']) {
        s
    } else {
        format!("{s}.0")
    }
}

/// A value written inline; `doc` is its path in the field table, which orders the keys of
/// inline tables as in the file's documentation.
fn inline(v: &Value, doc: &str) -> String {
    match v {
        Value::Float(x) => float(*x),
        Value::Array(a) => {
            let parts: Vec<String> = a.iter().map(|x| inline(x, doc)).collect();
            format!("[{}]", parts.join(", "))
        }
        Value::Table(t) => {
            let parts: Vec<String> = ordered_keys(t, doc)
                .into_iter()
                .filter_map(|(k, _)| {
                    let path = format!("{doc}.{k}");
                    t.get(k).map(|v| format!("{k} = {}", inline(v, &path)))
                })
                .collect();
            format!("{{ {} }}", parts.join(", "))
        }
        other => other.to_string(),
    }
}

/// The documented keys of the table at `doc` in the table's order, then the others in `t`.
fn ordered_keys<'a>(t: &'a toml::Table, doc: &str) -> Vec<(&'a str, Option<&'static FieldDoc>)> {
    let children: Vec<&'static FieldDoc> = fields::FIELDS
        .iter()
        .filter(|f| f.parent() == doc)
        .collect();
    let mut keys: Vec<(&str, Option<&'static FieldDoc>)> =
        children.iter().map(|f| (f.key(), Some(*f))).collect();
    keys.extend(
        t.keys()
            .filter(|k| !children.iter().any(|f| f.key() == k.as_str()))
            .map(|k| (k.as_str(), None)),
    );
    keys
}

/// The comment of a field: meaning, unit, allowed values, default.
fn comment(f: &FieldDoc) -> String {
    let mut c = f.doc.to_string();
    if !f.unit.is_empty() {
        c.push_str(&format!(" ({})", f.unit));
    }
    match f.allowed {
        Allowed::Any | Allowed::Finite => {}
        Allowed::Positive => c.push_str(", > 0"),
        Allowed::NonNegative => c.push_str(", >= 0"),
        Allowed::Text(t) => c.push_str(&format!("; {t}")),
    }
    match f.default {
        fields::Omitted::Required => {}
        fields::Omitted::Value(v) => c.push_str(&format!("; optional, default {v}")),
        fields::Omitted::Text(t) => c.push_str(&format!("; if omitted: {t}")),
    }
    c
}

/// `text` in lines of at most `width` characters (words kept whole).
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for word in text.split(' ') {
        let line = lines.last_mut().expect("one line");
        if !line.is_empty() && line.len() + 1 + word.len() > width {
            lines.push(word.to_string());
        } else {
            if !line.is_empty() {
                line.push(' ');
            }
            line.push_str(word);
        }
    }
    lines
}

/// `line` with `text` as a trailing comment, continued on comment lines at the same column.
fn with_comment(out: &mut String, line: &str, text: &str) {
    for (i, part) in wrap(text, COMMENT_WIDTH).iter().enumerate() {
        let head = if i == 0 { line } else { "" };
        let pad = COMMENT_COLUMN.saturating_sub(head.len()).max(1);
        out.push_str(&format!("{head}{:pad$}# {part}\n", ""));
    }
}

/// A section's comment, on lines of its own above the header.
fn comment_lines(out: &mut String, text: &str) {
    for part in wrap(text, COMMENT_WIDTH + COMMENT_COLUMN - 2) {
        out.push_str(&format!("# {part}\n"));
    }
}

/// Writes a table's fields: the values with their comments, then the sub-tables.
struct Printer {
    out: String,
    /// Documented paths already commented (each field is commented at its first occurrence).
    seen: HashSet<&'static str>,
}

impl Printer {
    fn layout(v: &Value, doc: Option<&FieldDoc>) -> Layout {
        match (doc.map(|d| d.layout), v) {
            (Some(Layout::Table), Value::Table(_)) => Layout::Table,
            (Some(Layout::Array), Value::Array(a)) if !a.is_empty() => Layout::Array,
            _ => Layout::Value,
        }
    }

    /// The table `t` at documentation path `doc` (`booms[]`), TOML header `header` (`booms`).
    fn table(&mut self, t: &toml::Table, doc: &str, header: &str) {
        let keys = ordered_keys(t, doc);
        let first = keys
            .iter()
            .filter_map(|(_, d)| *d)
            .all(|d| !self.seen.contains(d.path));
        for &(key, doc) in &keys {
            match t.get(key) {
                Some(v) if Self::layout(v, doc) == Layout::Value => {
                    let line = format!("{key} = {}", inline(v, doc.map_or("", |d| d.path)));
                    match doc {
                        Some(d) if self.seen.insert(d.path) => {
                            with_comment(&mut self.out, &line, &comment(d))
                        }
                        _ => self.out.push_str(&format!("{line}\n")),
                    }
                }
                Some(_) => {}
                None => {
                    let hint = doc
                        .filter(|d| first && d.layout == Layout::Value)
                        .and_then(|d| {
                            d.example.or(match d.default {
                                fields::Omitted::Value(v) => Some(v),
                                _ => None,
                            })
                        });
                    if let (Some(d), Some(value)) = (doc, hint) {
                        self.seen.insert(d.path);
                        with_comment(&mut self.out, &format!("# {key} = {value}"), &comment(d));
                    }
                }
            }
        }
        for &(key, doc) in &keys {
            let Some(v) = t.get(key) else { continue };
            let path = if doc.is_some() {
                doc.map(|d| d.path.to_string())
            } else {
                None
            };
            let header = if header.is_empty() {
                key.to_string()
            } else {
                format!("{header}.{key}")
            };
            let section_comment = |p: &mut Printer| {
                if let Some(d) = doc {
                    if p.seen.insert(d.path) {
                        comment_lines(&mut p.out, d.doc);
                    }
                }
            };
            match (Self::layout(v, doc), v, path) {
                (Layout::Table, Value::Table(sub), Some(path)) => {
                    self.out.push('\n');
                    section_comment(self);
                    self.out.push_str(&format!("[{header}]\n"));
                    self.table(sub, &path, &header);
                }
                (Layout::Array, Value::Array(items), Some(path)) => {
                    for item in items {
                        self.out.push('\n');
                        section_comment(self);
                        self.out.push_str(&format!("[[{header}]]\n"));
                        if let Value::Table(sub) = item {
                            self.table(sub, &format!("{path}[]"), &header);
                        }
                    }
                }
                _ => {}
            }
        }
    }
}

impl Scenario {
    /// The scenario as a complete TOML file with a comment on every field, ready to copy and edit.
    pub fn to_commented_toml(&self) -> String {
        let mut p = Printer {
            out: String::from(
                "# boomdyn scenario. SI units throughout: m, kg, s, N, rad.\n\
                 # Every field below is required unless marked optional.\n\n",
            ),
            seen: HashSet::new(),
        };
        match Value::try_from(self) {
            Ok(Value::Table(t)) => p.table(&t, "", ""),
            // A scenario always serializes to a table; say so in the file if it ever does not.
            Ok(_) => p
                .out
                .push_str("# (the scenario did not serialize to a table)\n"),
            Err(e) => p
                .out
                .push_str(&format!("# (the scenario did not serialize: {e})\n")),
        }
        p.out
    }
}

#[cfg(test)]
mod tests {
    use crate::study::presets::{preset, PRESETS};
    use crate::study::scenario::Scenario;

    #[test]
    fn every_preset_prints_as_toml_that_parses_back_to_itself() {
        for (name, _) in PRESETS {
            let scenario = preset(name).unwrap();
            let text = scenario.to_commented_toml();
            let parsed =
                Scenario::from_toml(&text, name).unwrap_or_else(|e| panic!("{name}: {e}\n{text}"));
            assert_eq!(parsed, scenario, "{name}");
            scenario.prepare(name).unwrap();
        }
    }
}
