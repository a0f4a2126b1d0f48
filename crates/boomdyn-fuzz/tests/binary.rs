//! The fuzzer as CI runs it: the binary itself. Being an integration test, it also makes
//! `cargo test --workspace --release` build the binary with the workspace's features, so that
//! CI runs it from there instead of rebuilding boomdyn for `cargo run -p boomdyn-fuzz`.

use std::process::Command;

fn fuzzer(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_boomdyn-fuzz"))
        .args(args)
        .output()
        .expect("the fuzzer starts")
}

#[test]
fn a_short_run_counts_its_cases_and_finds_nothing() {
    let findings = std::env::temp_dir().join(format!("boomdyn-fuzz-test-{}", std::process::id()));
    let o = fuzzer(&[
        "--cases",
        "25",
        "--seed",
        "7",
        "--findings",
        findings.to_str().unwrap(),
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{out}{err}");
    assert!(out.starts_with("25 mutated scenarios in "), "{out}");
    assert!(
        out.contains("(seed 7)") && out.trim_end().ends_with("; 0 findings"),
        "{out}"
    );
    // The counts add up to the cases.
    let count = |what: &str| -> u64 {
        let before = out.split(what).next().unwrap();
        before
            .rsplit([' ', ':', ','])
            .find(|w| !w.is_empty())
            .unwrap()
            .parse()
            .unwrap()
    };
    let total = count(" not a scenario")
        + count(" refused with a typed error")
        + count(" ran,")
        + count(" stopped by the solver")
        + count(" stopped by the 2 s wall-time limit");
    assert_eq!(total, 25, "{out}");
    assert!(!findings.exists(), "nothing saved without findings");
}

#[test]
fn a_bad_argument_is_refused_with_exit_code_2() {
    let o = fuzzer(&["--cases"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--cases needs a value"));
    let o = fuzzer(&["--frobnicate"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown argument --frobnicate"));
}
