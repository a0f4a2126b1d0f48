//! The field table (`boomdyn::study::fields`) against the serde structs, the validation and the
//! README: it covers every field the presets write, its defaults are what omitting a field
//! gives, its ranges are what `prepare` refuses with, and the README's table is generated from it.

use boomdyn::study::fields::{self, Allowed, Omitted, FIELDS};
use boomdyn::study::{preset, Scenario, PRESETS};
use std::collections::BTreeSet;
use toml::Value;

/// One step from a value to a part of it.
#[derive(Clone, Debug)]
enum Step {
    Key(String),
    Index(usize),
}

/// A field occurring in a serialized scenario.
struct Occurrence {
    /// As in messages: `booms[2].length` (indices from 1).
    path: String,
    /// As in the table: `booms[].length`.
    doc: String,
    /// Where it sits.
    steps: Vec<Step>,
}

/// Every field of `v` (arrays of tables as `[]`, other arrays as values), depth first.
fn walk(v: &Value, path: &str, doc: &str, steps: &[Step], out: &mut Vec<Occurrence>) {
    let Value::Table(t) = v else { return };
    for (k, v) in t {
        let join = |base: &str| {
            if base.is_empty() {
                k.clone()
            } else {
                format!("{base}.{k}")
            }
        };
        let (path, doc) = (join(path), join(doc));
        let mut steps = steps.to_vec();
        steps.push(Step::Key(k.clone()));
        out.push(Occurrence {
            path: path.clone(),
            doc: doc.clone(),
            steps: steps.clone(),
        });
        match v {
            Value::Table(_) => walk(v, &path, &doc, &steps, out),
            Value::Array(items) if items.iter().all(Value::is_table) => {
                for (i, item) in items.iter().enumerate() {
                    let mut s = steps.clone();
                    s.push(Step::Index(i));
                    walk(
                        item,
                        &format!("{path}[{}]", i + 1),
                        &format!("{doc}[]"),
                        &s,
                        out,
                    );
                }
            }
            _ => {}
        }
    }
}

fn occurrences(v: &Value) -> Vec<Occurrence> {
    let mut out = Vec::new();
    walk(v, "", "", &[], &mut out);
    out
}

fn presets() -> Vec<(&'static str, Value)> {
    PRESETS
        .iter()
        .map(|(name, _)| (*name, Value::try_from(preset(name).unwrap()).unwrap()))
        .collect()
}

/// The parent of the value at `steps` and the last step.
fn parent<'a>(v: &'a mut Value, steps: &[Step]) -> (&'a mut Value, Step) {
    let (last, init) = steps.split_last().unwrap();
    let mut v = v;
    for s in init {
        v = match s {
            Step::Key(k) => v.get_mut(k.as_str()).unwrap(),
            Step::Index(i) => v.get_mut(*i).unwrap(),
        };
    }
    (v, last.clone())
}

fn set(v: &mut Value, steps: &[Step], new: Option<Value>) {
    let (p, last) = parent(v, steps);
    let Step::Key(k) = last else { unreachable!() };
    let t = p.as_table_mut().unwrap();
    match new {
        Some(x) => {
            t.insert(k, x);
        }
        None => {
            t.remove(&k);
        }
    }
}

fn get<'a>(v: &'a Value, steps: &[Step]) -> &'a Value {
    steps.iter().fold(v, |v, s| match s {
        Step::Key(k) => &v[k.as_str()],
        Step::Index(i) => &v[*i],
    })
}

fn literal(text: &str) -> Value {
    let t: toml::Table = toml::from_str(&format!("v = {text}")).unwrap();
    t["v"].clone()
}

#[test]
fn paths_are_unique_and_their_tables_are_documented() {
    let mut seen = BTreeSet::new();
    for f in FIELDS {
        assert!(seen.insert(f.path), "{} twice in FIELDS", f.path);
        let parent = f.parent().trim_end_matches("[]");
        assert!(
            parent.is_empty() || FIELDS.iter().any(|g| g.path == parent),
            "{}: its table {parent} is not in FIELDS",
            f.path
        );
    }
}

#[test]
fn every_field_of_every_preset_is_in_the_table_and_every_required_one_in_a_preset() {
    let mut written = BTreeSet::new();
    for (name, v) in presets() {
        for o in occurrences(&v) {
            assert!(
                fields::lookup(&o.path).is_some(),
                "preset {name} writes {} ({}), which is not in study::fields::FIELDS",
                o.path,
                o.doc
            );
            written.insert(o.doc);
        }
    }
    for f in FIELDS {
        assert!(
            !f.required()
                || written.contains(f.path)
                || !written.contains(f.parent().trim_end_matches("[]")),
            "{} is marked required but no preset writes it (though its table): mark it optional or remove it",
            f.path
        );
    }
}

#[test]
fn omitting_a_field_gives_its_documented_default_or_is_refused_when_required() {
    for (name, v) in presets() {
        for o in occurrences(&v) {
            let f = fields::lookup(&o.path).unwrap();
            let mut without = v.clone();
            set(&mut without, &o.steps, None);
            let omitted = without.clone().try_into::<Scenario>();
            match f.default {
                Omitted::Required => assert!(
                    omitted.is_err(),
                    "{name}: {} is marked required but can be omitted",
                    o.path
                ),
                Omitted::Value(text) => {
                    let mut with = without;
                    set(&mut with, &o.steps, Some(literal(text)));
                    let given: Scenario = with.try_into().unwrap();
                    let omitted = omitted.unwrap_or_else(|e| {
                        panic!("{name}: {} is marked optional but is needed: {e}", o.path)
                    });
                    assert_eq!(
                        omitted, given,
                        "{name}: the default of {} is not {text}",
                        o.path
                    );
                }
                Omitted::Text(_) => {}
            }
        }
    }
}

#[test]
fn a_value_out_of_range_is_refused_with_the_tables_expected_text() {
    let mut checked = BTreeSet::new();
    for (name, v) in presets() {
        for o in occurrences(&v) {
            let f = fields::lookup(&o.path).unwrap();
            let bad = match f.allowed {
                Allowed::Positive | Allowed::NonNegative => -1.0,
                Allowed::Finite => f64::INFINITY,
                _ => continue,
            };
            // The first number of the value (the first entry of a list).
            let mut steps = o.steps.clone();
            let mut path = o.path.clone();
            while let Value::Array(_) = get(&v, &steps) {
                steps.push(Step::Index(0));
                path.push_str("[1]");
            }
            if !get(&v, &steps).is_float() {
                continue;
            }
            let mut edited = v.clone();
            match parent(&mut edited, &steps) {
                (p, Step::Key(k)) => {
                    p.as_table_mut().unwrap().insert(k, Value::Float(bad));
                }
                (p, Step::Index(i)) => p.as_array_mut().unwrap()[i] = Value::Float(bad),
            }
            let scenario: Scenario = edited.try_into().unwrap();
            let message = match scenario.validate(name) {
                Ok(_) => panic!("{name}: {path} = {bad} accepted"),
                Err(e) => e.to_string(),
            };
            let expected = format!("{path} = {bad}: expected {}", f.allowed.expected());
            assert!(
                message.contains(&expected),
                "{name}: {message:?} does not say {expected:?}"
            );
            checked.insert(f.path);
        }
    }
    assert!(checked.len() > 30, "only {} ranges checked", checked.len());
}

#[test]
fn solver_settings_out_of_range_are_settings_errors_with_the_tables_text() {
    let mut s = preset("hold").unwrap();
    s.solver.rtol = 1.0;
    let e = s.validate("hold").unwrap_err();
    assert!(
        matches!(
            &e,
            boomdyn::study::ScenarioError::Settings {
                source: boomdyn::study::scenario::SettingsError::Tolerance {
                    field: "solver.rtol",
                    ..
                },
                ..
            }
        ),
        "{e:?}"
    );
    assert!(
        e.to_string().contains(fields::expected("solver.rtol")),
        "{e}"
    );
    let mut s = preset("hold").unwrap();
    s.solver.max_steps = 0;
    let e = s.validate("hold").unwrap_err().to_string();
    assert!(
        e.contains("solver.max_steps = 0: expected an integer >= 1"),
        "{e}"
    );
    let mut s = preset("hold").unwrap();
    s.time.dt_out = s.time.t_end * 2.0;
    let e = s.validate("hold").unwrap_err().to_string();
    assert!(e.contains(fields::expected("time.dt_out")), "{e}");
}

#[test]
fn every_field_of_every_preset_has_its_comment_in_the_printed_file() {
    for (name, _) in PRESETS {
        let text = preset(name).unwrap().to_commented_toml();
        let v = Value::try_from(preset(name).unwrap()).unwrap();
        for o in occurrences(&v) {
            let f = fields::lookup(&o.path).unwrap();
            // Fields inside inline values are documented by their parent's comment.
            let inline_parent = FIELDS.iter().any(|g| {
                g.layout == fields::Layout::Value && o.doc.starts_with(&format!("{}.", g.path))
            });
            if !inline_parent {
                let first_words = f.doc.split(' ').take(3).collect::<Vec<_>>().join(" ");
                assert!(
                    text.contains(&first_words),
                    "{name}: no comment for {}",
                    o.path
                );
            }
        }
    }
}

const BEGIN: &str = "<!-- fields:begin (generated by study::fields::markdown_table; BOOMDYN_UPDATE_README=1 cargo test -p boomdyn --test fields rewrites it) -->\n";
const END: &str = "<!-- fields:end -->";

#[test]
fn the_readme_field_table_is_current() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../README.md");
    let readme = std::fs::read_to_string(path).unwrap();
    let start = readme
        .find(BEGIN)
        .unwrap_or_else(|| panic!("README.md lacks the marker {BEGIN:?}"))
        + BEGIN.len();
    let end = start
        + readme[start..]
            .find(END)
            .unwrap_or_else(|| panic!("README.md lacks the marker {END:?}"));
    let table = fields::markdown_table();
    if readme[start..end] == table {
        return;
    }
    if std::env::var_os("BOOMDYN_UPDATE_README").is_some() {
        let updated = format!("{}{table}{}", &readme[..start], &readme[end..]);
        std::fs::write(path, updated).unwrap();
        return;
    }
    panic!(
        "the field table in README.md is not the one study::fields::FIELDS gives; regenerate it with\n  BOOMDYN_UPDATE_README=1 cargo test -p boomdyn --test fields the_readme_field_table_is_current"
    );
}

#[test]
fn defaults_and_choices_no_preset_writes_are_those_of_the_code() {
    // No preset gives locked_stiffness, so the omission test cannot see its default.
    let f = fields::lookup("cylinders[1].locked_stiffness").unwrap();
    let Omitted::Value(text) = f.default else {
        panic!("locked_stiffness has a numeric default")
    };
    assert_eq!(
        literal(text).as_float(),
        Some(boomdyn::model::DEFAULT_LOCKED_STIFFNESS)
    );
    // Every method the solver knows is named in the allowed text.
    let allowed = fields::expected("solver.method");
    for m in boomdyn::solve::Method::ALL
        .into_iter()
        .chain([boomdyn::solve::Method::Auto])
    {
        assert!(
            allowed.contains(&format!("\"{}\"", m.name())),
            "{allowed} lacks {}",
            m.name()
        );
    }
}
