//! Property tests (proptest) of launch-file parsing ([`Launch::parse`]): random mutations of
//! the shipped `config/launch/sim.toml` and `target.toml` (values replaced by garbage, keys
//! renamed to unknown ones, lines deleted or duplicated, text cut), and launch files generated
//! from scratch (random stage names, duplicates, empty commands).
//!
//! Properties: never a panic; every error starts with the file and names a key (the mutated
//! one where there is one), or says `(syntax)` and the line; whatever is accepted is runnable:
//! at least one stage, unique non-empty names, non-empty commands, a power timeout longer than
//! its refresh.
//!
//! Case count: proptest's default (256 per property) unless `PROPTEST_CASES` is set; the long
//! run is `PROPTEST_CASES=100000 cargo test --release -p touchplan-supervisor --test fuzz_launch`
//! (docs/testing.md).

use proptest::prelude::*;
use std::collections::HashSet;
use std::path::Path;
use touchplan_supervisor::launch::{Launch, LaunchError};

const SIM: &str = include_str!("../../../config/launch/sim.toml");
const TARGET: &str = include_str!("../../../config/launch/target.toml");
const FILE: &str = "fuzz/launch.toml";

#[derive(Clone, Debug)]
enum Mutation {
    /// Replace the value of the n-th `key = value` line.
    Value(usize, String),
    /// Rename the key of the n-th `key = value` line.
    RenameKey(usize, String),
    /// Delete line n.
    DeleteLine(usize),
    /// Duplicate line n (a duplicate key, or a second `[[stage]]`/`[power]` header).
    DuplicateLine(usize),
    /// Cut the text.
    Truncate(f64),
}

fn garbage() -> impl Strategy<Value = String> {
    prop_oneof![
        prop::sample::select(vec![
            "nan",
            "inf",
            "-inf",
            "-1",
            "0",
            "-1.0",
            "0.0",
            "1e309",
            "\"\"",
            "\" \"",
            "\"x\"",
            "[]",
            "[1, 2]",
            "[\"a\", 1]",
            "{}",
            "{ fifo_priority = 100 }",
            "{ bogus = 1 }",
            "true",
            "\"sim\"",
            "\"planner\"",
            "\"maybe\"",
            "18446744073709551616",
            "99999999999",
            "\"a b\"",
            "\"../../x\"",
            "",
            "[",
            "\"unterminated",
        ])
        .prop_map(str::to_string),
        any::<f64>().prop_map(|x| format!("{x:?}")),
        any::<i64>().prop_map(|x| x.to_string()),
        "\"[ -~&&[^\"\\\\]]{0,40}\"",
    ]
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let idx = || any::<prop::sample::Index>().prop_map(|i| i.index(1 << 16));
    prop_oneof![
        5 => (idx(), garbage()).prop_map(|(i, v)| Mutation::Value(i, v)),
        2 => (idx(), "[a-z_]{1,14}").prop_map(|(i, k)| Mutation::RenameKey(i, k)),
        1 => idx().prop_map(Mutation::DeleteLine),
        1 => idx().prop_map(Mutation::DuplicateLine),
        1 => (0.0f64..1.0).prop_map(Mutation::Truncate),
    ]
}

fn is_kv(line: &str) -> bool {
    let t = line.trim_start();
    !t.starts_with('#') && !t.starts_with('[') && t.contains('=')
}

/// Applies `m`; returns the text and the key it touched (if a value or key was changed).
fn apply(text: &str, m: &Mutation) -> (String, Option<String>) {
    let mut out: Vec<String> = text.lines().map(str::to_string).collect();
    let kv: Vec<usize> = (0..out.len()).filter(|&i| is_kv(&out[i])).collect();
    let mut key = None;
    match m {
        Mutation::Value(n, v) if !kv.is_empty() => {
            let i = kv[n % kv.len()];
            let k = out[i].split('=').next().unwrap_or("").trim().to_string();
            out[i] = format!("{k} = {v}");
            key = Some(k);
        }
        Mutation::RenameKey(n, k) if !kv.is_empty() => {
            let i = kv[n % kv.len()];
            let rest = out[i]
                .split_once('=')
                .map(|(_, r)| r.to_string())
                .unwrap_or_default();
            out[i] = format!("{k} ={rest}");
            key = Some(k.clone());
        }
        Mutation::DeleteLine(n) if !out.is_empty() => {
            out.remove(n % out.len());
        }
        Mutation::DuplicateLine(n) if !out.is_empty() => {
            let i = n % out.len();
            let l = out[i].clone();
            out.insert(i, l);
        }
        Mutation::Truncate(f) => {
            let j = out.join("\n");
            let mut cut = (j.len() as f64 * f) as usize;
            while !j.is_char_boundary(cut) {
                cut -= 1;
            }
            return (j[..cut].to_string(), None);
        }
        _ => {}
    }
    (out.join("\n"), key)
}

/// What every accepted launch file must satisfy.
fn check_runnable(l: &Launch) -> Result<(), TestCaseError> {
    prop_assert!(!l.stages.is_empty());
    let mut names = HashSet::new();
    for s in &l.stages {
        prop_assert!(!s.name.is_empty(), "empty stage name accepted");
        prop_assert!(
            names.insert(s.name.clone()),
            "duplicate stage {} accepted",
            s.name
        );
        prop_assert!(
            !s.command.trim().is_empty(),
            "stage {} without command accepted",
            s.name
        );
    }
    prop_assert!(l.power.refresh_ms > 0 && l.power.timeout_ms > l.power.refresh_ms);
    Ok(())
}

fn check_error(e: &LaunchError, touched: Option<&str>) -> Result<(), TestCaseError> {
    let msg = e.to_string();
    prop_assert!(msg.starts_with(&format!("{FILE}: ")), "no file in {msg:?}");
    match e {
        LaunchError::Invalid { key, reason, .. } => {
            prop_assert!(!key.is_empty() && !reason.is_empty(), "{msg}");
            if key == "(syntax)" {
                prop_assert!(
                    reason.contains("line"),
                    "syntax error without a line: {msg}"
                );
            } else if let Some(k) = touched {
                // The error names the touched key; the only cross-key checks are power
                // timeout vs refresh and stage names (uniqueness).
                let related = key.contains(k)
                    || (k == "refresh_ms" && key == "power.timeout_ms")
                    || (k == "name" && key.ends_with(".name"))
                    || key.starts_with("stage[") && !k.is_empty() && reason.contains(k);
                prop_assert!(related, "touched `{k}`, error names `{key}`: {msg}");
            }
        }
        LaunchError::Read { .. } => prop_assert!(false, "parse reported a read error: {msg}"),
        #[allow(unreachable_patterns)]
        _ => {}
    }
    Ok(())
}

proptest! {
    /// One mutation of a shipped launch file: the error names the file and the key touched.
    #[test]
    fn one_mutation(m in mutation(), target in any::<bool>()) {
        let (text, touched) = apply(if target { TARGET } else { SIM }, &m);
        match Launch::parse(&text, Path::new(FILE)) {
            Ok(l) => check_runnable(&l)?,
            Err(e) => check_error(&e, touched.as_deref())?,
        }
    }

    /// Several mutations: no panic, errors name the file, accepted files are runnable.
    #[test]
    fn stacked_mutations(ms in prop::collection::vec(mutation(), 2..6), target in any::<bool>()) {
        let mut text = (if target { TARGET } else { SIM }).to_string();
        for m in &ms {
            text = apply(&text, m).0;
        }
        match Launch::parse(&text, Path::new(FILE)) {
            Ok(l) => check_runnable(&l)?,
            Err(e) => check_error(&e, None)?,
        }
    }

    /// Launch files from scratch: any names (duplicates, empty, odd characters), commands
    /// (empty, blank) and power numbers; accepted only if runnable.
    #[test]
    fn generated_files(
        stages in prop::collection::vec(
            (
                prop_oneof![
                    prop::sample::select(vec!["sim", "ethercat", "planner", "", " ", "a-b_c"]).prop_map(str::to_string),
                    "[ -~&&[^\"\\\\]]{0,40}",
                ],
                prop_oneof![
                    prop::sample::select(vec!["touchplan-sim", "/bin/true", "", "   "]).prop_map(str::to_string),
                    "[ -~&&[^\"\\\\]]{0,20}",
                ],
                prop::option::of(-2.0f64..20.0),
            ),
            0..6,
        ),
        power in prop::option::of((0u64..100, 0u64..100)),
    ) {
        let mut text = String::new();
        if let Some((t, r)) = power {
            text.push_str(&format!("[power]\ntimeout_ms = {t}\nrefresh_ms = {r}\n\n"));
        }
        for (name, command, timeout) in &stages {
            text.push_str(&format!("[[stage]]\nname = \"{name}\"\ncommand = \"{command}\"\n"));
            if let Some(t) = timeout {
                text.push_str(&format!("start_timeout_s = {t:?}\n"));
            }
        }
        match Launch::parse(&text, Path::new(FILE)) {
            Ok(l) => {
                check_runnable(&l)?;
                prop_assert_eq!(l.stages.len(), stages.len());
            }
            Err(e) => check_error(&e, None)?,
        }
    }
}

/// The cases of the brief, with the words the message must carry.
#[test]
fn named_errors() {
    let cases: &[(&str, &[&str])] = &[
        (
            "[[stage]]\nname = \"a\"\ncommand = \"x\"\nbogus = 1\n",
            &["stage[0]", "bogus"],
        ),
        ("[[stage]]\nname = \"a\"\n", &["stage[0]", "command"]),
        (
            "[[stage]]\nname = \"a\"\ncommand = \"x\"\n[[stage]]\nname = \"a\"\ncommand = \"y\"\n",
            &["stage[1].name", "unique"],
        ),
        ("[power]\ntimeout_ms = 50\n", &["stage"]),
        (
            "[[stage]]\nname = \"a\"\ncommand = \"x\"\n[power]\ntimeout_ms = 10\nrefresh_ms = 10\n",
            &["power.timeout_ms"],
        ),
        (
            "[[stage]]\nname = \"a\"\ncommand = \"x\"\nstart_timeout_s = nan\n",
            &["stage[0].start_timeout_s"],
        ),
        ("[[stage]\nname = \"a\"\n", &["(syntax)", "line 1"]),
        (
            "speed = 3\n[[stage]]\nname = \"a\"\ncommand = \"x\"\n",
            &["speed"],
        ),
    ];
    for (text, want) in cases {
        let e = Launch::parse(text, Path::new(FILE)).expect_err(text);
        let msg = e.to_string();
        assert!(msg.starts_with(FILE), "{msg}");
        for w in *want {
            assert!(msg.contains(w), "{text:?}: {msg:?} lacks {w:?}");
        }
    }
    let e = Launch::load(Path::new("/nonexistent/launch.toml")).expect_err("missing file");
    let msg = e.to_string();
    assert!(
        msg.contains("/nonexistent/launch.toml") && msg.contains("No such file"),
        "{msg}"
    );
}
