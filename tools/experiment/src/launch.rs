//! A run's launch file: the experiment's launch template with the planner stage's and the sim
//! stage's `--config` pointed at the controller's planner configuration and the experiment's
//! sim configuration. Everything else of the template is kept.

use crate::config::ConfigError;
use std::path::Path;
use toml::{Table, Value};

/// Sets `--config <value>` in a stage's `args` (replacing `--config X` or `--config=X`, else
/// appending it).
fn set_config(args: &mut Vec<Value>, value: &str) {
    for i in 0..args.len() {
        match args[i].as_str() {
            Some("--config") if i + 1 < args.len() => {
                args[i + 1] = Value::String(value.to_string());
                return;
            }
            Some(s) if s.starts_with("--config=") => {
                args[i] = Value::String(format!("--config={value}"));
                return;
            }
            _ => {}
        }
    }
    args.push(Value::String("--config".into()));
    args.push(Value::String(value.into()));
}

/// The launch file of one run, as TOML text.
///
/// `template_path` names the template in errors, and its directory resolves the template's
/// `root` (relative paths of a launch file are relative to it): the run's file gets that root
/// as an absolute path, so it runs the same stages with the same files wherever it is written.
/// Where the template has a `[logs]` table, its `dir` is set to `log_dir` (the run's own
/// directory) so that file logs stay with the run.
pub fn generate(
    template: &str,
    template_path: &Path,
    planner_config: &Path,
    sim_config: &Path,
    log_dir: Option<&Path>,
    comment: &str,
    lockstep_observers: Option<&[&str]>,
) -> Result<String, ConfigError> {
    let mut table: Table = template
        .parse()
        .map_err(|e: toml::de::Error| ConfigError::Parse {
            path: template_path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
    let invalid = |key: &str, reason: &str| ConfigError::Invalid {
        path: template_path.to_path_buf(),
        key: key.to_string(),
        reason: reason.to_string(),
    };
    let base = template_path.parent().unwrap_or(Path::new("."));
    let root = base.join(table.get("root").and_then(Value::as_str).unwrap_or("."));
    let root = std::path::absolute(&root).unwrap_or(root);
    table.insert(
        "root".into(),
        Value::String(root.to_string_lossy().into_owned()),
    );
    if let (Some(dir), Some(logs)) = (log_dir, table.get_mut("logs").and_then(Value::as_table_mut))
    {
        logs.insert(
            "dir".into(),
            Value::String(dir.to_string_lossy().into_owned()),
        );
    }
    if let Some(observers) = lockstep_observers {
        // The lockstep clock, waiting for this experiment's observers after every cycle.
        let mut clock = match table.remove("clock") {
            Some(Value::Table(t)) => t,
            _ => Table::new(),
        };
        clock.insert("mode".into(), Value::String("lockstep".into()));
        clock.insert(
            "observers".into(),
            Value::Array(
                observers
                    .iter()
                    .map(|o| Value::String(o.to_string()))
                    .collect(),
            ),
        );
        table.insert("clock".into(), Value::Table(clock));
    }
    let stages = table
        .get_mut("stage")
        .and_then(Value::as_array_mut)
        .ok_or_else(|| invalid("stage", "no [[stage]] array"))?;
    let (mut planner, mut sim) = (false, false);
    for (i, stage) in stages.iter_mut().enumerate() {
        let Some(t) = stage.as_table_mut() else {
            return Err(invalid(&format!("stage[{i}]"), "not a table"));
        };
        let name = t
            .get("name")
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_string();
        let value = match name.as_str() {
            "planner" => {
                planner = true;
                planner_config
            }
            "sim" => {
                sim = true;
                sim_config
            }
            _ => continue,
        };
        let args = t
            .entry("args")
            .or_insert_with(|| Value::Array(Vec::new()))
            .as_array_mut()
            .ok_or_else(|| invalid(&format!("stage[{i}].args"), "not an array"))?;
        set_config(args, &value.to_string_lossy());
    }
    if !planner {
        return Err(invalid("stage", "no stage named \"planner\""));
    }
    if !sim {
        return Err(invalid("stage", "no stage named \"sim\""));
    }
    let body = toml::to_string(&table).map_err(|e| invalid("stage", &e.to_string()))?;
    let mut out = String::new();
    for line in comment.lines() {
        out.push_str("# ");
        out.push_str(line);
        out.push('\n');
    }
    out.push('\n');
    out.push_str(&body);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: &str = r#"
[power]
timeout_ms = 50
[logs]
mode = "file"
dir = "log"
[[stage]]
name = "sim"
command = "touchplan-sim"
args = ["--config", "config/sim/default.toml"]
critical = true
[[stage]]
name = "tactile"
command = "touchplan-tactile"
args = ["--source", "sim", "--config", "config/tactile/link4.toml"]
[[stage]]
name = "planner"
command = "touchplan-planner"
args = ["--config=config/planner/default.toml", "--tip", "tool0"]
"#;

    fn args(t: &Table, name: &str) -> Vec<String> {
        t["stage"]
            .as_array()
            .expect("stages")
            .iter()
            .find(|s| s["name"].as_str() == Some(name))
            .expect("stage")["args"]
            .as_array()
            .expect("args")
            .iter()
            .map(|v| v.as_str().expect("str").to_string())
            .collect()
    }

    #[test]
    fn planner_and_sim_configs_are_replaced_and_the_rest_kept() {
        let out = generate(
            T,
            Path::new("t.toml"),
            Path::new("p/feedback.toml"),
            Path::new("p/sim.toml"),
            Some(Path::new("/out/feedback/logs")),
            "generated\nfor feedback",
            None,
        )
        .expect("generate");
        assert!(out.starts_with("# generated\n# for feedback\n"));
        let t: Table = out.parse().expect("valid TOML");
        assert_eq!(args(&t, "sim"), ["--config", "p/sim.toml"]);
        assert_eq!(
            args(&t, "planner"),
            ["--config=p/feedback.toml", "--tip", "tool0"]
        );
        assert_eq!(
            args(&t, "tactile"),
            ["--source", "sim", "--config", "config/tactile/link4.toml"]
        );
        assert_eq!(t["power"]["timeout_ms"].as_integer(), Some(50));
        assert_eq!(t["logs"]["dir"].as_str(), Some("/out/feedback/logs"));
        assert_eq!(t["logs"]["mode"].as_str(), Some("file"));
        assert_eq!(t["stage"][0]["critical"].as_bool(), Some(true));
    }

    #[test]
    fn a_missing_config_flag_is_appended_and_a_missing_stage_refused() {
        let t = T.replace("args = [\"--config\", \"config/sim/default.toml\"]", "");
        let out = generate(
            &t,
            Path::new("t.toml"),
            Path::new("p.toml"),
            Path::new("s.toml"),
            None,
            "",
            None,
        )
        .expect("generate");
        let tt: Table = out.parse().expect("toml");
        assert_eq!(args(&tt, "sim"), ["--config", "s.toml"]);
        let no_planner = T.replace("name = \"planner\"", "name = \"other\"");
        let e = generate(
            &no_planner,
            Path::new("t.toml"),
            Path::new("p"),
            Path::new("s"),
            None,
            "",
            None,
        )
        .expect_err("an error")
        .to_string();
        assert!(e.contains("t.toml") && e.contains("planner"), "{e}");
    }

    #[test]
    fn the_default_launch_file_is_a_valid_template() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let p = root.join("config/launch/sim.toml");
        let text = std::fs::read_to_string(&p).expect("config/launch/sim.toml");
        generate(
            &text,
            &p,
            Path::new("a.toml"),
            Path::new("b.toml"),
            None,
            "x",
            Some(&["experiment", "recorder"]),
        )
        .expect("template");
    }
}
