//! Mutation fuzzer of the whole path from scenario text to a short run.
//!
//! Why not cargo-fuzz: libFuzzer needs a nightly toolchain, and CI has the stable one. The inputs
//! that matter are structured (TOML scenarios), so a mutator that knows numbers, lines and tables
//! finds more than byte flips would, and it runs on stable.
//!
//! Each case takes a preset's TOML text (the corpus: every preset), applies one to three
//! mutations (a number replaced by 0, -0, +-1e308, NaN, +-inf, a huge or a negative integer, a
//! tiny or a large value; a line deleted or repeated; a table repeated; an array given an extra
//! entry; the text truncated), then parses, validates and runs it through
//! `boomdyn::study::run::run` with `solver.max_wall_time` = 2 s. Every case must end in a
//! result or a typed error: a panic (caught per case), a case that takes longer than the hang
//! limit (a worker thread under a watchdog) or an abort (the process dies, which CI sees) is a
//! finding, saved to the findings folder with its text. Every 20th case that runs is run again
//! and must give the same bits.
//!
//! Usage: `boomdyn-fuzz [--seconds S] [--cases N] [--seed K] [--hang S] [--findings DIR]`
//! (default: 60 s, seed 1, hang limit 30 s, findings in `target/fuzz-findings`). Exit code 0
//! when nothing was found, 1 otherwise.

use boomdyn::solve::SolveError;
use boomdyn::study::run::{quiet, run};
use boomdyn::study::{preset, Overrides, Scenario, PRESETS};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What one case ended in.
#[derive(Debug, Clone, PartialEq)]
enum Outcome {
    /// Not TOML or not a scenario (serde's message).
    Parse,
    /// Refused by validation or set-up, with a typed error.
    Refused,
    /// Ran to the end.
    Ran(u64),
    /// Ran and stopped early with a solver error (samples kept).
    Stopped(u64),
    /// Stopped by the wall-time limit: where depends on the machine's speed, so its bits are
    /// not compared.
    OutOfTime,
    /// Panicked: the message.
    Panic(String),
}

/// Replacement numbers: the boundaries a user or a typo reaches.
const NUMBERS: [&str; 14] = [
    "0",
    "-0.0",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "-inf",
    "9223372036854775807",
    "4294967296",
    "-1",
    "1e-300",
    "1e9",
    "0.5",
    "100000000",
];

/// Byte ranges of the number literals of `text` outside strings.
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let bytes = text.as_bytes();
    let mut spans = Vec::new();
    let (mut i, mut in_string, mut in_comment) = (0, false, false);
    while i < bytes.len() {
        let c = bytes[i];
        if in_comment {
            in_comment = c != b'\n';
        } else if c == b'"' {
            in_string = !in_string;
        } else if !in_string && c == b'#' {
            in_comment = true;
        } else if !in_string {
            let starts = c.is_ascii_digit()
                || ((c == b'-' || c == b'+') && bytes.get(i + 1).is_some_and(u8::is_ascii_digit));
            let after_delimiter = i == 0 || b" =,[{\t".contains(&bytes[i - 1]);
            if starts && after_delimiter {
                let start = i;
                i += 1;
                while i < bytes.len()
                    && (bytes[i].is_ascii_alphanumeric() || b"._+-".contains(&bytes[i]))
                {
                    i += 1;
                }
                spans.push((start, i));
                continue;
            }
        }
        i += 1;
    }
    spans
}

/// One random mutation of `text`.
fn mutate(text: &str, rng: &mut Xoshiro256PlusPlus) -> String {
    let lines: Vec<&str> = text.lines().collect();
    match rng.random_range(0..10) {
        // Numbers are the most common mistakes: half the mutations.
        0..=4 => {
            let spans = numbers(text);
            if spans.is_empty() {
                return text.to_string();
            }
            let (a, b) = spans[rng.random_range(0..spans.len())];
            let with = NUMBERS[rng.random_range(0..NUMBERS.len())];
            format!("{}{}{}", &text[..a], with, &text[b..])
        }
        5 => {
            let k = rng.random_range(0..lines.len().max(1));
            lines
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != k)
                .map(|(_, l)| *l)
                .collect::<Vec<_>>()
                .join("\n")
        }
        6 => {
            let k = rng.random_range(0..lines.len().max(1));
            let mut out: Vec<&str> = lines.clone();
            if let Some(l) = lines.get(k) {
                out.insert(k, l);
            }
            out.join("\n")
        }
        7 => {
            // Repeat a table (header and its lines) at the end.
            let heads: Vec<usize> = lines
                .iter()
                .enumerate()
                .filter(|(_, l)| l.starts_with('['))
                .map(|(i, _)| i)
                .collect();
            if heads.is_empty() {
                return text.to_string();
            }
            let start = heads[rng.random_range(0..heads.len())];
            let end = heads
                .iter()
                .copied()
                .find(|&h| h > start)
                .unwrap_or(lines.len());
            let mut out = text.to_string();
            out.push('\n');
            out.push_str(&lines[start..end].join("\n"));
            out
        }
        8 => {
            // An extra array entry.
            let closes: Vec<usize> = text.match_indices(']').map(|(i, _)| i).collect();
            if closes.is_empty() {
                return text.to_string();
            }
            let at = closes[rng.random_range(0..closes.len())];
            format!("{}, 1.0{}", &text[..at], &text[at..])
        }
        _ => {
            let mut cut = rng.random_range(0..text.len().max(1));
            while !text.is_char_boundary(cut) {
                cut -= 1;
            }
            text[..cut].to_string()
        }
    }
}

/// A hash of every sample's bits: the same scenario must give the same one.
fn fingerprint(r: &boomdyn::simulation::RunResult) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    let mut eat = |v: &[f64]| {
        for x in v {
            h ^= x.to_bits();
            h = h.wrapping_mul(0x100000001b3);
        }
    };
    eat(&r.results.time);
    eat(&r.results.platform.x);
    eat(&r.results.platform.y);
    for c in &r.results.cylinders {
        eat(&c.force);
    }
    h
}

/// Parse, validate and run `text`.
fn case(text: &str) -> Outcome {
    let scenario = match Scenario::from_toml_str(text) {
        Ok(s) => s,
        Err(_) => return Outcome::Parse,
    };
    let limits = Overrides {
        max_wall_time: Some(2.0),
        ..Overrides::default()
    };
    let scenario = scenario.with(&limits);
    match run(&scenario, "fuzz", &mut quiet) {
        Err(_) => Outcome::Refused,
        Ok(outcome) => match outcome.run.failure {
            None => Outcome::Ran(fingerprint(&outcome.run)),
            Some(SolveError::WallTime { .. }) => Outcome::OutOfTime,
            Some(_) => Outcome::Stopped(fingerprint(&outcome.run)),
        },
    }
}

/// `f`'s outcome, or the panic it raised with the message the hook left in `last_panic`.
fn guarded(f: impl FnOnce() -> Outcome, last_panic: &Mutex<String>) -> Outcome {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(o) => o,
        Err(_) => Outcome::Panic(last_panic.lock().unwrap_or_else(|p| p.into_inner()).clone()),
    }
}

struct Options {
    seconds: f64,
    cases: Option<u64>,
    seed: u64,
    hang: f64,
    findings: PathBuf,
}

fn options() -> Result<Options, String> {
    let mut o = Options {
        seconds: 60.0,
        cases: None,
        seed: 1,
        hang: 30.0,
        findings: PathBuf::from("target/fuzz-findings"),
    };
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || args.next().ok_or(format!("{flag} needs a value"));
        let number = |v: String| v.parse::<f64>().map_err(|e| format!("{flag} = {v}: {e}"));
        match flag.as_str() {
            "--seconds" => o.seconds = number(value()?)?,
            "--cases" => o.cases = Some(number(value()?)? as u64),
            "--seed" => o.seed = number(value()?)? as u64,
            "--hang" => o.hang = number(value()?)?,
            "--findings" => o.findings = PathBuf::from(value()?),
            other => return Err(format!("unknown argument {other}: expected --seconds S, --cases N, --seed K, --hang S or --findings DIR")),
        }
    }
    Ok(o)
}

fn main() {
    let o = match options() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    };
    let corpus: Vec<String> = PRESETS
        .iter()
        .map(|(name, _)| {
            preset(name)
                .and_then(|s| s.to_toml())
                .expect("every preset prints")
        })
        .collect();
    // Panics are caught and counted; their message is kept for the report instead of printed.
    let last_panic = Arc::new(Mutex::new(String::new()));
    {
        let last = Arc::clone(&last_panic);
        std::panic::set_hook(Box::new(move |info| {
            *last.lock().unwrap_or_else(|p| p.into_inner()) = info.to_string();
        }));
    }
    // One worker runs the cases; the main thread is the watchdog.
    let (to_worker, cases) = mpsc::channel::<String>();
    let (to_main, outcomes) = mpsc::channel::<Outcome>();
    let worker_panic = Arc::clone(&last_panic);
    std::thread::spawn(move || {
        for text in cases {
            let outcome = guarded(|| case(&text), &worker_panic);
            if to_main.send(outcome).is_err() {
                break;
            }
        }
    });
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(o.seed);
    let start = Instant::now();
    let (mut n, mut parse, mut refused, mut ran, mut stopped, mut repeated) = (0u64, 0, 0, 0, 0, 0);
    let mut out_of_time = 0;
    let mut findings: Vec<(String, String)> = Vec::new();
    let mut slowest = (0.0f64, String::new());
    let hang = Duration::from_secs_f64(o.hang);
    loop {
        let done = match o.cases {
            Some(c) => n >= c,
            None => start.elapsed().as_secs_f64() >= o.seconds,
        };
        if done {
            break;
        }
        let base = &corpus[rng.random_range(0..corpus.len())];
        let mut text = base.clone();
        for _ in 0..rng.random_range(1..=3) {
            text = mutate(&text, &mut rng);
        }
        let began = Instant::now();
        to_worker.send(text.clone()).expect("the worker is alive");
        let outcome = match outcomes.recv_timeout(hang) {
            Ok(outcome) => outcome,
            Err(_) => stop_on_hang(&o, n + 1, findings, text),
        };
        let took = began.elapsed().as_secs_f64();
        if took > slowest.0 {
            slowest = (took, text.clone());
        }
        n += 1;
        match outcome {
            Outcome::Parse => parse += 1,
            Outcome::Refused => refused += 1,
            Outcome::OutOfTime => out_of_time += 1,
            Outcome::Ran(bits) | Outcome::Stopped(bits) => {
                if matches!(outcome, Outcome::Ran(_)) {
                    ran += 1
                } else {
                    stopped += 1
                }
                if (ran + stopped) % 20 == 1 {
                    repeated += 1;
                    to_worker.send(text.clone()).expect("the worker is alive");
                    match outcomes.recv_timeout(hang) {
                        Ok(Outcome::Ran(again) | Outcome::Stopped(again)) if again == bits => {}
                        // Stopped by the wall-time limit the second time (a loaded machine):
                        // where it stops is not reproducible, so there is nothing to compare.
                        Ok(Outcome::OutOfTime) => {}
                        Err(_) => stop_on_hang(&o, n, findings, text),
                        other => findings.push((
                            format!("not the same bits on a second run: {other:?}"),
                            text,
                        )),
                    }
                }
            }
            Outcome::Panic(message) => findings.push((format!("panic: {message}"), text)),
        }
    }
    println!(
        "{n} mutated scenarios in {:.0} s (seed {}): {parse} not a scenario, {refused} refused with a typed error, {ran} ran, {stopped} stopped by the solver with samples kept, {out_of_time} stopped by the 2 s wall-time limit; {repeated} run twice; slowest {:.2} s; {} findings",
        start.elapsed().as_secs_f64(),
        o.seed,
        slowest.0,
        findings.len()
    );
    report(&o, n, &findings);
    if !findings.is_empty() {
        std::process::exit(1);
    }
}

/// A case gave no result within the hang limit: the worker is still busy with it, so no later
/// result could be matched to its input. Report everything found and stop.
fn stop_on_hang(o: &Options, cases: u64, mut findings: Vec<(String, String)>, text: String) -> ! {
    findings.push((format!("hang: no result after {} s", o.hang), text));
    report(o, cases, &findings);
    std::process::exit(1);
}

/// Print and save the findings.
fn report(o: &Options, cases: u64, findings: &[(String, String)]) {
    if findings.is_empty() {
        return;
    }
    let _ = std::fs::create_dir_all(&o.findings);
    for (i, (what, text)) in findings.iter().enumerate() {
        let file = o.findings.join(format!("finding-{}.toml", i + 1));
        let _ = std::fs::write(&file, text);
        eprintln!(
            "finding {} (of {cases} cases): {what}\n  input saved to {}",
            i + 1,
            file.display()
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_found_outside_strings_and_comments() {
        let text = "a = 1.5 # 7\nb = \"x2\"\nc = [-3, 4e-2]\nd = { e = 5 }\nf9 = 6";
        let found: Vec<&str> = numbers(text).iter().map(|&(a, b)| &text[a..b]).collect();
        assert_eq!(found, ["1.5", "-3", "4e-2", "5", "6"]);
    }

    #[test]
    fn every_mutation_changes_some_preset_and_the_generator_is_seeded() {
        let text = preset("hold").unwrap().to_toml().unwrap();
        let run = |seed| {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
            (0..50).map(|_| mutate(&text, &mut rng)).collect::<Vec<_>>()
        };
        let a = run(3);
        assert_eq!(a, run(3), "the same seed gives the same cases");
        assert!(
            a.iter().filter(|m| **m != text).count() >= 45,
            "mutations change the text"
        );
    }

    #[test]
    fn a_panic_in_a_case_is_caught_with_its_message() {
        let last = Arc::new(Mutex::new(String::new()));
        let hook_last = Arc::clone(&last);
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            *hook_last.lock().unwrap() = info.to_string();
        }));
        let outcome = guarded(|| panic!("capacity overflow"), &last);
        std::panic::set_hook(previous);
        match outcome {
            Outcome::Panic(m) => assert!(m.contains("capacity overflow"), "{m}"),
            other => panic!("not caught: {other:?}"),
        }
        assert_eq!(guarded(|| Outcome::Refused, &last), Outcome::Refused);
    }

    #[test]
    fn a_preset_runs_and_a_broken_one_is_refused_or_not_parsed() {
        let text = preset("hold").unwrap().to_toml().unwrap();
        let short = text.replace("t_end = 5.0", "t_end = 0.01");
        assert!(
            matches!(case(&short), Outcome::Ran(_)),
            "{:?}",
            case(&short)
        );
        assert_eq!(case(&short), case(&short), "the same bits twice");
        assert_eq!(case("t_end = "), Outcome::Parse);
        let bad = short.replace("length = 7.5", "length = -1");
        assert_eq!(case(&bad), Outcome::Refused);
    }
}
