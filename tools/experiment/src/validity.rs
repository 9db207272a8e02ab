//! Whether a real-time run is valid: its numbers depend on how busy the host was, so every run
//! says how it went, against stated limits, in `report.md` and on the command's output, and
//! the command fails (unless told otherwise) when one was not.
//!
//! Per run, from its recording and the recorder's counts:
//!
//! - **deadline misses**: cycles the ethercat stage counted late (`ethercat/joint_state`
//!   `deadline_misses`, last minus first) per cycle recorded; at most [`MAX_MISS_RATIO`];
//! - **lost samples** per topic: samples the recording does not hold (gaps in the publishers'
//!   sequence numbers, writer drops) per sample written; at most [`MAX_LOST_RATIO`] on each of
//!   the topics the report reads (joint state, tactile sample, contact force, planner status,
//!   joint command);
//! - **stale tactile cycles**: planner cycles with `CONTACT_STALE` (no fresh contact force:
//!   the tactile data or the filter were late) per planner cycle; at most [`MAX_STALE_RATIO`].
//!
//! A lockstep run (`--clock lockstep`) has none of these: its clock waits for the stages.

use std::path::Path;
use touchplan_ipc::PlannerStatus;
use touchplan_record::Summary;

// The limits: where the tables stop being the controllers' alone. Measured on the 2-core VM
// of development without real-time priorities: a quiet run misses ~2 % of its deadlines, has
// ~1.4 % stale tactile cycles and loses ~0.1 % of the recorded samples, with tables equal to
// the lockstep run's within 0.05 N; a run beside `stress-ng` on both cores goes far past them.

/// Deadline misses per cycle a valid run may have.
pub const MAX_MISS_RATIO: f64 = 0.05;
/// Lost samples per sample written, per topic the report reads.
pub const MAX_LOST_RATIO: f64 = 0.01;
/// Planner cycles without a fresh contact force, per planner cycle.
pub const MAX_STALE_RATIO: f64 = 0.05;

/// The topics (registry suffixes) whose losses invalidate a run.
const READ_TOPICS: [&str; 5] = [
    "ethercat/joint_state",
    "tactile/sample",
    "filter/contact_force",
    "planner/status",
    "planner/joint_command",
];

/// One check against its limit.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    /// What was measured (with its counts).
    pub what: String,
    /// The measured ratio.
    pub ratio: f64,
    /// Its limit.
    pub limit: f64,
}

impl Check {
    /// Within the limit.
    pub fn ok(&self) -> bool {
        self.ratio <= self.limit
    }
}

/// How one real-time run went.
#[derive(Debug, Clone, PartialEq)]
pub struct Validity {
    /// The controller.
    pub controller: String,
    /// Joint states recorded (cycles).
    pub cycles: u64,
    /// The checks.
    pub checks: Vec<Check>,
}

impl Validity {
    /// Every check within its limit.
    pub fn valid(&self) -> bool {
        self.checks.iter().all(Check::ok)
    }

    /// The checks that failed, in words.
    pub fn reasons(&self) -> Vec<String> {
        self.checks
            .iter()
            .filter(|c| !c.ok())
            .map(|c| {
                format!(
                    "{}: {} (limit {:.3} %)",
                    self.controller,
                    c.what,
                    c.limit * 100.0
                )
            })
            .collect()
    }
}

/// Errors reading a recording.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct ValidityError {
    /// The recording.
    pub path: String,
    /// Why.
    pub reason: String,
}

/// The validity of the run `controller` recorded in `mcap` with the recorder's `summary`.
pub fn of(controller: &str, mcap: &Path, summary: &Summary) -> Result<Validity, ValidityError> {
    let err = |reason: String| ValidityError {
        path: mcap.display().to_string(),
        reason,
    };
    let bytes = std::fs::read(mcap).map_err(|e| err(e.to_string()))?;
    let (mut cycles, mut misses) = (0u64, (None::<u64>, 0u64));
    let (mut planner_cycles, mut stale) = (0u64, 0u64);
    for msg in mcap::MessageStream::new(&bytes).map_err(|e| err(e.to_string()))? {
        let msg = msg.map_err(|e| err(e.to_string()))?;
        let topic = msg.channel.topic.as_str();
        if topic.ends_with("ethercat/joint_state") {
            let v: serde_json::Value =
                serde_json::from_slice(&msg.data).map_err(|e| err(e.to_string()))?;
            cycles += 1;
            if let Some(m) = v["deadline_misses"].as_u64() {
                misses.0.get_or_insert(m);
                misses.1 = m;
            }
        } else if topic.ends_with("planner/status") {
            let v: serde_json::Value =
                serde_json::from_slice(&msg.data).map_err(|e| err(e.to_string()))?;
            planner_cycles += 1;
            if flag_set(&v["flags"], PlannerStatus::CONTACT_STALE, "contact_stale") {
                stale += 1;
            }
        }
    }
    let missed = misses.1.saturating_sub(misses.0.unwrap_or(misses.1));
    let ratio = |n: u64, d: u64| if d == 0 { 0.0 } else { n as f64 / d as f64 };
    let mut checks = vec![Check {
        what: format!("{missed} deadline misses in {cycles} cycles"),
        ratio: ratio(missed, cycles),
        limit: MAX_MISS_RATIO,
    }];
    for c in &summary.channels {
        if !READ_TOPICS.contains(&c.topic.suffix) {
            continue;
        }
        let lost = c.gaps + c.dropped;
        checks.push(Check {
            what: format!(
                "{} samples of {} lost ({} written)",
                lost, c.topic.suffix, c.written
            ),
            ratio: ratio(lost, c.written + lost),
            limit: MAX_LOST_RATIO,
        });
    }
    checks.push(Check {
        what: format!("{stale} stale tactile cycles in {planner_cycles} planner cycles"),
        ratio: ratio(stale, planner_cycles),
        limit: MAX_STALE_RATIO,
    });
    Ok(Validity {
        controller: controller.to_string(),
        cycles,
        checks,
    })
}

/// The validity of a run of the stage processes on the lockstep clock: the real-time checks
/// with no loss allowed (the clock waits for the recorder: a lost sample is a defect), and no
/// cycle whose phase wait ended at its bound (`JointState` flag `lockstep_late`: a stage or an
/// observer did not acknowledge in time, and the run depends on the host from there on).
pub fn of_lockstep(
    controller: &str,
    mcap: &Path,
    summary: &Summary,
) -> Result<Validity, ValidityError> {
    let mut v = of(controller, mcap, summary)?;
    for c in &mut v.checks {
        if c.what.contains(" lost (") {
            c.limit = 0.0;
        }
    }
    let err = |reason: String| ValidityError {
        path: mcap.display().to_string(),
        reason,
    };
    let bytes = std::fs::read(mcap).map_err(|e| err(e.to_string()))?;
    let mut late = 0u64;
    for msg in mcap::MessageStream::new(&bytes).map_err(|e| err(e.to_string()))? {
        let msg = msg.map_err(|e| err(e.to_string()))?;
        if !msg.channel.topic.ends_with("ethercat/joint_state") {
            continue;
        }
        let js: serde_json::Value =
            serde_json::from_slice(&msg.data).map_err(|e| err(e.to_string()))?;
        if flag_set(
            &js["flags"],
            touchplan_ipc::JointState::LOCKSTEP_LATE,
            "lockstep_late",
        ) {
            late += 1;
        }
    }
    v.checks.push(Check {
        what: format!(
            "{late} cycles with a lockstep phase not acknowledged in time, in {} cycles",
            v.cycles
        ),
        ratio: if v.cycles == 0 {
            0.0
        } else {
            late as f64 / v.cycles as f64
        },
        limit: 0.0,
    });
    Ok(v)
}

/// A flags field as the registry writes it: a number, or a list of flag names.
fn flag_set(v: &serde_json::Value, bit: u32, name: &str) -> bool {
    match v {
        serde_json::Value::Number(n) => n.as_u64().is_some_and(|f| f & u64::from(bit) != 0),
        serde_json::Value::Array(a) => a.iter().any(|x| x.as_str() == Some(name)),
        serde_json::Value::String(s) => s.split(['|', ',', ' ']).any(|x| x == name),
        _ => false,
    }
}

/// The report's section: per run every check with its figure and limit, and the verdict.
pub fn section(runs: &[Validity]) -> String {
    section_with(
        runs,
        "## Run validity (real time)\n\nThe numbers of a real-time run depend on the host: \
         these are its deadline misses, lost samples and stale tactile cycles against the \
         stated limits. Use `--clock lockstep` for numbers that do not.\n\n",
    )
}

/// The section of a lockstep run of the stage processes ([`of_lockstep`]).
pub fn section_lockstep(runs: &[Validity]) -> String {
    section_with(
        runs,
        "## Run validity (lockstep, the stage processes)\n\nThe clock waits for every stage \
         and for the recorder: no sample may be lost and every cycle must be acknowledged in \
         time by every stage on its path (else the run depends on the host again).\n\n",
    )
}

fn section_with(runs: &[Validity], head: &str) -> String {
    let mut s = String::from(head);
    s.push_str("| controller | check | measured | limit | |\n|---|---|---:|---:|---|\n");
    for v in runs {
        for c in &v.checks {
            s.push_str(&format!(
                "| {} | {} | {:.3} % | {:.3} % | {} |\n",
                v.controller,
                c.what,
                c.ratio * 100.0,
                c.limit * 100.0,
                if c.ok() { "ok" } else { "**exceeded**" }
            ));
        }
    }
    let invalid: Vec<&str> = runs
        .iter()
        .filter(|v| !v.valid())
        .map(|v| v.controller.as_str())
        .collect();
    if invalid.is_empty() {
        s.push_str("\nEvery run valid.\n");
    } else {
        s.push_str(&format!(
            "\n**Not valid: {}** (the host could not keep up; the tables above are not the \
             controllers' alone).\n",
            invalid.join(", ")
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_are_read_as_numbers_or_names() {
        let bit = PlannerStatus::CONTACT_STALE;
        assert!(flag_set(&serde_json::json!(bit | 8), bit, "contact_stale"));
        assert!(!flag_set(&serde_json::json!(8), bit, "contact_stale"));
        assert!(flag_set(
            &serde_json::json!(["trajectory_done", "contact_stale"]),
            bit,
            "contact_stale"
        ));
        assert!(!flag_set(
            &serde_json::json!(["trajectory_done"]),
            bit,
            "contact_stale"
        ));
    }

    #[test]
    fn a_check_past_its_limit_makes_the_run_invalid_with_its_reason() {
        let v = Validity {
            controller: "feedback".into(),
            cycles: 1000,
            checks: vec![
                Check {
                    what: "0 deadline misses in 1000 cycles".into(),
                    ratio: 0.0,
                    limit: MAX_MISS_RATIO,
                },
                Check {
                    what: "120 stale tactile cycles in 1000 planner cycles".into(),
                    ratio: 0.12,
                    limit: MAX_STALE_RATIO,
                },
            ],
        };
        assert!(!v.valid());
        let r = v.reasons();
        assert_eq!(r.len(), 1);
        assert!(
            r[0].contains("feedback") && r[0].contains("120 stale"),
            "{r:?}"
        );
        let md = section(&[v]);
        assert!(
            md.contains("**exceeded**") && md.contains("Not valid: feedback"),
            "{md}"
        );
    }
}
