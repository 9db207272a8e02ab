//! Beyond the paper: the online stiffness estimate (Sec. IV-C: "c ... can be estimated online")
//! as the planner published it in each run (`planner/status` `stiffness`, `stiffness_valid`),
//! read back from the recordings for the report.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use touchplan_report::Run;

/// Errors reading the estimate from a recording.
#[derive(Debug, thiserror::Error)]
pub enum StiffnessError {
    /// The file could not be read or parsed.
    #[error("{path}: {reason}")]
    Read {
        /// The recording.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

/// The estimate of contact 0 over one run.
#[derive(Debug, Clone, PartialEq)]
pub struct StiffnessTrace {
    /// The controller.
    pub label: String,
    /// (seconds since the run's time zero, the estimate if its valid bit is set).
    pub samples: Vec<(f64, Option<f64>)>,
}

impl StiffnessTrace {
    /// The first time the estimate is valid.
    pub fn first_valid(&self) -> Option<f64> {
        self.samples
            .iter()
            .find(|(_, c)| c.is_some())
            .map(|(t, _)| *t)
    }

    /// The last valid estimate at or before `t`.
    pub fn at(&self, t: f64) -> Option<f64> {
        self.samples
            .iter()
            .take_while(|(s, _)| *s <= t)
            .filter_map(|(_, c)| *c)
            .last()
    }
}

/// Reads contact 0's estimate from the `planner/status` messages of `run`'s recording.
pub fn read(run: &Run) -> Result<StiffnessTrace, StiffnessError> {
    let err = |reason: String| StiffnessError::Read {
        path: run.path.clone(),
        reason,
    };
    let bytes = std::fs::read(&run.path).map_err(|e| err(e.to_string()))?;
    let mut samples = Vec::new();
    for msg in mcap::MessageStream::new(&bytes).map_err(|e| err(e.to_string()))? {
        let msg = msg.map_err(|e| err(e.to_string()))?;
        if !msg.channel.topic.ends_with("planner/status") {
            continue;
        }
        let v: serde_json::Value =
            serde_json::from_slice(&msg.data).map_err(|e| err(e.to_string()))?;
        let (Some(t_ns), Some(valid)) = (
            v["header"]["t_produced_ns"].as_u64(),
            v["stiffness_valid"].as_u64(),
        ) else {
            continue;
        };
        let t = (t_ns as i128 - run.t0_ns as i128) as f64 * 1e-9;
        let c = v["stiffness"][0].as_f64().filter(|_| valid & 1 != 0);
        samples.push((t, c));
    }
    samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(StiffnessTrace {
        label: run.label.clone(),
        samples,
    })
}

/// One cell of the section's table: a trace and its run's first contact.
type Cell<'a> = dyn Fn(&StiffnessTrace, Option<f64>) -> String + 'a;

/// The report's section: per run, when the estimate became valid after the first contact
/// (`contacts`: the first force above the threshold, s), its value 1 s after that contact and
/// at the end; `c_p` is the scene's band stiffness (N/m).
pub fn section(
    traces: &[StiffnessTrace],
    contacts: &[Option<f64>],
    c_p: f64,
    scene: &Path,
) -> String {
    let o = |v: Option<f64>, d: usize| v.map_or_else(|| "-".to_string(), |v| format!("{v:.d$}"));
    let mut s = String::from("| |");
    for t in traces {
        let _ = write!(s, " {} |", t.label);
    }
    s.push_str("\n|---|");
    for _ in traces {
        s.push_str("---:|");
    }
    s.push('\n');
    let rows: [(&str, Box<Cell<'_>>); 3] = [
        (
            "valid after the first contact (s)",
            Box::new(|t, c| o(c.zip(t.first_valid()).map(|(c, v)| v - c), 3)),
        ),
        (
            "estimate 1 s after the first contact (N/m)",
            Box::new(|t, c| o(c.and_then(|c| t.at(c + 1.0)), 1)),
        ),
        (
            "estimate at the end (N/m)",
            Box::new(|t, _| o(t.samples.last().and_then(|(_, c)| *c), 1)),
        ),
    ];
    for (name, cell) in &rows {
        let _ = write!(s, "| {name} |");
        for (t, c) in traces.iter().zip(contacts) {
            let _ = write!(s, " {} |", cell(t, *c));
        }
        s.push('\n');
    }
    format!(
        "## Beyond the paper: the online stiffness estimate\n\n\
         The contact stiffness c of eq. (28) estimated online by the planner (recursive least \
         squares with forgetting on the filtered force and the displacement of the contact point, \
         `planner/status` `stiffness`, valid with enough excitation); the band's c_p is \
         {c_p} N/m (`{}`). -: not valid (no contact excited it).\n\n{s}",
        scene.display()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_valid_value_at_and_the_section() {
        let t = StiffnessTrace {
            label: "x".into(),
            samples: vec![
                (0.0, None),
                (1.0, None),
                (1.5, Some(58.0)),
                (2.5, Some(61.0)),
                (3.0, Some(60.0)),
            ],
        };
        assert_eq!(t.first_valid(), Some(1.5));
        assert_eq!(t.at(2.6), Some(61.0));
        assert_eq!(t.at(1.2), None);
        let s = section(&[t], &[Some(1.2)], 60.0, Path::new("scene.toml"));
        assert!(
            s.contains("| valid after the first contact (s) | 0.300 |"),
            "{s}"
        );
        assert!(
            s.contains("| estimate 1 s after the first contact (N/m) | 58.0 |"),
            "{s}"
        );
        assert!(s.contains("| estimate at the end (N/m) | 60.0 |"), "{s}");
    }
}
