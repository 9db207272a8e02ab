//! The per-field comparison of replayed outputs with recorded ones.
//!
//! Samples are paired by their cycle (`header.cycle`); each is flattened into its fields as the
//! JSON form names them (`velocity[2]`, `header.t_cycle_ns`, `contacts[0].force_p[1]`). A
//! numeric field's difference is the absolute difference (a missing array entry counts as 0,
//! the contract's default; `null`, a non-finite value, against a number is an infinite
//! difference); a field of names (flags, codes) differs or not (difference 1 or 0). Left out:
//! the transport's stamps (`header.seq`, `header.t_produced_ns`) and the host's measurements
//! (`compute_ns`), which no stage logic produces.

use serde_json::Value;
use std::collections::{BTreeMap, HashMap};
use std::fmt;

/// Fields that are not the stage's output but the transport's or the host's.
pub const IGNORED: &[&str] = &["header.seq", "header.t_produced_ns", "compute_ns"];

/// One field over every compared cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldDiff {
    /// The field (`velocity[2]`).
    pub field: String,
    /// Largest absolute difference (0: identical).
    pub max_abs: f64,
    /// The first cycle where it differs.
    pub first_cycle: Option<u64>,
    /// The cycle of the largest difference.
    pub max_cycle: Option<u64>,
    /// Cycles where it differs.
    pub differing: u64,
    /// A field of names (flags, codes): the difference is 1 where they differ.
    pub labels: bool,
}

/// One output topic.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicDiff {
    /// The topic (`planner/joint_command`).
    pub topic: String,
    /// Samples recorded.
    pub recorded: usize,
    /// Samples replayed.
    pub replayed: usize,
    /// Cycles with both.
    pub compared: usize,
    /// Recorded cycles without a replayed sample: how many and the first.
    pub missing: (usize, Option<u64>),
    /// Replayed cycles without a recorded sample: how many and the first.
    pub extra: (usize, Option<u64>),
    /// Per field, in the order of the JSON form.
    pub fields: Vec<FieldDiff>,
}

impl TopicDiff {
    /// Nothing differs and every cycle was there on both sides.
    pub fn identical(&self) -> bool {
        self.missing.0 == 0 && self.extra.0 == 0 && self.fields.iter().all(|f| f.differing == 0)
    }

    /// The field that differs first (smallest first differing cycle), if any.
    pub fn first_difference(&self) -> Option<&FieldDiff> {
        self.fields
            .iter()
            .filter(|f| f.differing > 0)
            .min_by_key(|f| f.first_cycle)
    }

    /// A field by name.
    pub fn field(&self, name: &str) -> Option<&FieldDiff> {
        self.fields.iter().find(|f| f.field == name)
    }
}

/// The comparison of every output topic.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// Per output topic.
    pub topics: Vec<TopicDiff>,
}

impl Comparison {
    /// Every topic identical.
    pub fn identical(&self) -> bool {
        self.topics.iter().all(TopicDiff::identical)
    }

    /// A topic by name.
    pub fn topic(&self, name: &str) -> Option<&TopicDiff> {
        self.topics.iter().find(|t| t.topic == name)
    }
}

enum Leaf {
    Number(f64),
    Label(String),
}

fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, Leaf)>) {
    match v {
        Value::Object(m) => {
            for (k, v) in m {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&p, v, out);
            }
        }
        // A list of names (flags) is one field.
        Value::Array(a) if !a.is_empty() && a.iter().all(Value::is_string) => {
            let names: Vec<&str> = a.iter().filter_map(Value::as_str).collect();
            out.push((prefix.to_string(), Leaf::Label(names.join("|"))));
        }
        Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                flatten(&format!("{prefix}[{i}]"), v, out);
            }
        }
        Value::Number(n) => out.push((prefix.to_string(), Leaf::Number(n.as_f64().unwrap_or(0.0)))),
        Value::Null => out.push((prefix.to_string(), Leaf::Number(f64::NAN))),
        Value::Bool(b) => out.push((prefix.to_string(), Leaf::Number(f64::from(u8::from(*b))))),
        Value::String(s) => out.push((prefix.to_string(), Leaf::Label(s.clone()))),
    }
}

fn leaves(v: &Value) -> Vec<(String, Leaf)> {
    let mut out = Vec::new();
    flatten("", v, &mut out);
    out.retain(|(k, _)| !IGNORED.contains(&k.as_str()));
    out
}

fn diff(a: Option<&Leaf>, b: Option<&Leaf>) -> (f64, bool) {
    let num = |l: Option<&Leaf>| match l {
        Some(Leaf::Number(x)) => Some(*x),
        None => Some(0.0),
        Some(Leaf::Label(_)) => None,
    };
    match (a, b) {
        (Some(Leaf::Label(x)), Some(Leaf::Label(y))) => (f64::from(u8::from(x != y)), true),
        (Some(Leaf::Label(x)), None) | (None, Some(Leaf::Label(x))) => {
            (f64::from(u8::from(!x.is_empty())), true)
        }
        _ => match (num(a), num(b)) {
            (Some(x), Some(y)) if x.is_nan() && y.is_nan() => (0.0, false),
            (Some(x), Some(y)) if x.is_nan() || y.is_nan() => (f64::INFINITY, false),
            (Some(x), Some(y)) => ((x - y).abs(), false),
            // a number against a name: a different kind of value
            _ => (f64::INFINITY, true),
        },
    }
}

/// Compares `replayed` with `recorded` (samples as JSON, keyed by cycle; a cycle seen twice
/// keeps its last sample).
pub fn compare(topic: &str, recorded: &[(u64, Value)], replayed: &[(u64, Value)]) -> TopicDiff {
    let rec: BTreeMap<u64, &Value> = recorded.iter().map(|(k, v)| (*k, v)).collect();
    let rep: BTreeMap<u64, &Value> = replayed.iter().map(|(k, v)| (*k, v)).collect();
    let side = |a: &BTreeMap<u64, &Value>, b: &BTreeMap<u64, &Value>| {
        let mut it = a.keys().filter(|k| !b.contains_key(k));
        let first = it.next().copied();
        (first.map_or(0, |_| 1 + it.count()), first)
    };
    let mut fields: Vec<FieldDiff> = Vec::new();
    let mut index: HashMap<String, usize> = HashMap::new();
    let mut compared = 0;
    for (k, a) in &rec {
        let Some(b) = rep.get(k) else {
            continue;
        };
        compared += 1;
        let la = leaves(a);
        let lb: HashMap<String, Leaf> = leaves(b).into_iter().collect();
        let mut seen: Vec<&str> = Vec::with_capacity(la.len());
        let mut note = |name: &str, d: f64, labels: bool, fields: &mut Vec<FieldDiff>| {
            let i = *index.entry(name.to_string()).or_insert_with(|| {
                fields.push(FieldDiff {
                    field: name.to_string(),
                    max_abs: 0.0,
                    first_cycle: None,
                    max_cycle: None,
                    differing: 0,
                    labels,
                });
                fields.len() - 1
            });
            let f = &mut fields[i];
            if d > 0.0 {
                f.differing += 1;
                f.first_cycle.get_or_insert(*k);
                if d > f.max_abs {
                    f.max_abs = d;
                    f.max_cycle = Some(*k);
                }
            }
        };
        for (name, leaf) in &la {
            let (d, labels) = diff(Some(leaf), lb.get(name));
            note(name, d, labels, &mut fields);
            seen.push(name);
        }
        for (name, leaf) in &lb {
            if !seen.contains(&name.as_str()) {
                let (d, labels) = diff(None, Some(leaf));
                note(name, d, labels, &mut fields);
            }
        }
    }
    TopicDiff {
        topic: topic.to_string(),
        recorded: recorded.len(),
        replayed: replayed.len(),
        compared,
        missing: side(&rec, &rep),
        extra: side(&rep, &rec),
        fields,
    }
}

impl fmt::Display for TopicDiff {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{}: {} recorded, {} replayed, {} cycles compared{}",
            self.topic,
            self.recorded,
            self.replayed,
            self.compared,
            if self.identical() { ": identical" } else { "" }
        )?;
        if let (n, Some(k)) = self.missing {
            writeln!(
                f,
                "  {n} recorded cycles have no replayed sample (first: cycle {k})"
            )?;
        }
        if let (n, Some(k)) = self.extra {
            writeln!(
                f,
                "  {n} replayed cycles have no recorded sample (first: cycle {k})"
            )?;
        }
        if self.compared == 0 {
            return Ok(());
        }
        let w = self
            .fields
            .iter()
            .map(|x| x.field.len())
            .max()
            .unwrap_or(5)
            .max(5);
        writeln!(
            f,
            "  {:<w$}  {:>12}  {:>14}  {:>9}",
            "field", "max |diff|", "first differs", "cycles"
        )?;
        for d in &self.fields {
            if d.differing == 0 {
                writeln!(f, "  {:<w$}  {:>12}", d.field, "identical")?;
            } else {
                let max = if d.labels {
                    "differs".to_string()
                } else {
                    format!("{:.6e}", d.max_abs)
                };
                writeln!(
                    f,
                    "  {:<w$}  {:>12}  {:>14}  {:>9}",
                    d.field,
                    max,
                    d.first_cycle
                        .map_or(String::new(), |k| format!("cycle {k}")),
                    d.differing
                )?;
            }
        }
        Ok(())
    }
}

impl fmt::Display for Comparison {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for t in &self.topics {
            write!(f, "{t}")?;
        }
        if self.identical() {
            writeln!(f, "replay: every output identical")
        } else {
            let firsts: Vec<String> = self
                .topics
                .iter()
                .filter_map(|t| {
                    let d = t.first_difference()?;
                    Some(format!(
                        "{} {} from cycle {}",
                        t.topic,
                        d.field,
                        d.first_cycle.unwrap_or(0)
                    ))
                })
                .collect();
            writeln!(
                f,
                "replay: outputs differ{}{}",
                if firsts.is_empty() { "" } else { ": " },
                firsts.join("; ")
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn per_field_max_difference_and_first_cycle() {
        let rec = vec![
            (
                1,
                json!({"header": {"seq": 0, "cycle": 1}, "velocity": [0.0, 1.0], "flags": ["A"]}),
            ),
            (
                2,
                json!({"header": {"seq": 1, "cycle": 2}, "velocity": [0.0, 1.0], "flags": ["A"]}),
            ),
            (
                3,
                json!({"header": {"seq": 2, "cycle": 3}, "velocity": [0.5, 1.0], "flags": ["A"]}),
            ),
        ];
        let rep = vec![
            (
                1,
                json!({"header": {"seq": 9, "cycle": 1}, "velocity": [0.0, 1.0], "flags": ["A"]}),
            ),
            (
                2,
                json!({"header": {"seq": 9, "cycle": 2}, "velocity": [0.25, 1.0], "flags": ["B"]}),
            ),
            (
                3,
                json!({"header": {"seq": 9, "cycle": 3}, "velocity": [0.0, 1.0], "flags": ["A"]}),
            ),
            (
                4,
                json!({"header": {"seq": 9, "cycle": 4}, "velocity": [0.0, 1.0], "flags": ["A"]}),
            ),
        ];
        let d = compare("t", &rec, &rep);
        assert_eq!((d.recorded, d.replayed, d.compared), (3, 4, 3));
        assert_eq!(d.extra, (1, Some(4)));
        assert_eq!(d.missing, (0, None));
        assert!(
            d.field("header.seq").is_none(),
            "the transport's stamp is left out"
        );
        let v0 = d.field("velocity[0]").expect("velocity[0]");
        assert_eq!(
            (v0.max_abs, v0.first_cycle, v0.max_cycle, v0.differing),
            (0.5, Some(2), Some(3), 2)
        );
        assert_eq!(d.field("velocity[1]").expect("v1").differing, 0);
        let flags = d.field("flags").expect("flags");
        assert!(flags.labels && flags.differing == 1 && flags.first_cycle == Some(2));
        assert!(!d.identical());
        assert_eq!(d.first_difference().map(|f| f.first_cycle), Some(Some(2)));
        let same = compare("t", &rec, &rec);
        assert!(same.identical(), "{same}");
        assert!(same.to_string().contains("identical"));
    }

    #[test]
    fn a_trimmed_array_counts_missing_entries_as_zero_and_null_as_infinite() {
        let rec = vec![(1, json!({"position": [1.0, 0.0], "x": null}))];
        let rep = vec![(1, json!({"position": [1.0], "x": 2.0}))];
        let d = compare("t", &rec, &rep);
        assert_eq!(d.field("position[1]").expect("p1").differing, 0);
        assert_eq!(d.field("x").expect("x").max_abs, f64::INFINITY);
    }
}
