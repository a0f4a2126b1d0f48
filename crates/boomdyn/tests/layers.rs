//! The crate's layers read top to bottom: every `crate::` path in the code of a top-level module
//! names that module itself or one below it, never one above (so no two modules import each
//! other). The order is the one `lib.rs` documents.
//!
//! Run on its own with `cargo test -p boomdyn --test layers`.

use std::path::{Path, PathBuf};

/// The layers from the bottom up, as `lib.rs` lists them.
const LAYERS: [&str; 8] = [
    "model",
    "dynamics",
    "solve",
    "control",
    "simulation",
    "analysis",
    "study",
    "io",
];

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The top-level modules that the code (not the comments) of `text` names as `crate::NAME`,
/// also inside a `crate::{...}` group that spans lines.
fn crate_paths(text: &str) -> Vec<String> {
    // Comments out, line by line (a `//` inside a string literal cuts the line short, which
    // can only hide a path, never invent one), then the code as one text.
    let code: String = text
        .lines()
        .map(|line| line.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n");
    let mut found = Vec::new();
    let mut rest = code.as_str();
    while let Some(i) = rest.find("crate::") {
        let after = &rest[i + "crate::".len()..];
        if let Some(group) = after.strip_prefix('{') {
            // `crate::{a::X, b}`: the first segment of every path in the group.
            let inner = group.split('}').next().unwrap_or("");
            for path in inner.split(',') {
                let name = path.trim().split("::").next().unwrap_or("").to_string();
                if !name.is_empty() {
                    found.push(name);
                }
            }
        } else {
            let name: String = after
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            found.push(name);
        }
        rest = after;
    }
    found
}

/// `use super::...` from a top-level file (not inside a folder module) would name the crate
/// root and so any layer: it is refused too.
fn uses_root_through_super(path: &Path, src: &Path, text: &str) -> bool {
    path.parent() == Some(src)
        && text
            .lines()
            .any(|l| l.trim_start().starts_with("use super::") && !l.contains("use super::*"))
}

#[test]
fn layers_use_only_the_layers_below_them() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut violations = Vec::new();
    let mut checked = 0;
    for path in &files {
        let relative = path.strip_prefix(&src).unwrap();
        let top = relative
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy()
            .trim_end_matches(".rs")
            .to_string();
        // The crate root, and the crate's own tests across the layers (src/tests/).
        if top == "lib" || top == "tests" {
            continue;
        }
        let rank = LAYERS
            .iter()
            .position(|l| *l == top)
            .unwrap_or_else(|| panic!("{}: module {top} is in no layer", relative.display()));
        let text = std::fs::read_to_string(path).unwrap();
        if uses_root_through_super(path, &src, &text) {
            violations.push(format!("{}: use super:: at the top", relative.display()));
        }
        for name in crate_paths(&text) {
            checked += 1;
            match LAYERS.iter().position(|l| *l == name) {
                Some(r) if r <= rank => {}
                Some(_) => violations.push(format!(
                    "{} ({top}) uses crate::{name}, a layer above it",
                    relative.display()
                )),
                // Re-exports at the crate root would hide the layer they come from.
                None => violations.push(format!(
                    "{} uses crate::{name}: name the layer, not a re-export at the root",
                    relative.display()
                )),
            }
        }
    }
    assert!(
        checked > 50,
        "only {checked} crate:: paths found: is the parser broken?"
    );
    assert!(violations.is_empty(), "{}", violations.join("\n"));
}

/// The parser finds paths in code and skips comments (so a doc link to a higher layer is
/// allowed, while any use is not).
#[test]
fn the_path_parser_reads_code_and_skips_comments() {
    let text = "use crate::model::{Arm, Model};\n/// see [`crate::io`]\nlet x = crate::dynamics::f(crate::solve::g()); // crate::study\nuse crate::{control::Reference, simulation};\nuse crate::{\n    analysis::X,\n    study::Y,\n};\n";
    assert_eq!(
        crate_paths(text),
        [
            "model",
            "dynamics",
            "solve",
            "control",
            "simulation",
            "analysis",
            "study"
        ]
    );
}

/// The README's layout section lists every layer's folder, in the order of [`LAYERS`], and
/// every folder it lists exists.
#[test]
fn the_readme_layout_matches_the_code() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("../../README.md")).unwrap();
    let layout = readme
        .split("## Layout")
        .nth(1)
        .and_then(|s| s.split("```").nth(1))
        .expect("a code block under ## Layout");
    let mut listed = Vec::new();
    for line in layout.lines() {
        if let Some(path) = line.trim_start().strip_prefix("src/") {
            let dir = path
                .split_whitespace()
                .next()
                .unwrap()
                .trim_end_matches('/');
            assert!(
                root.join("src").join(dir).exists(),
                "README lists src/{dir}, which is gone"
            );
            listed.push(dir.to_string());
        }
    }
    let layers: Vec<&String> = listed
        .iter()
        .filter(|d| LAYERS.contains(&d.as_str()))
        .collect();
    assert_eq!(layers, LAYERS.to_vec(), "the README's layers, in order");
}
