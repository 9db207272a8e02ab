//! The JSON form of the contract types: names for flags and codes, no padding, arrays trimmed
//! to their count, text as strings, null for non-finite floats; schemas that describe the
//! messages (with units); strict reading.

use serde_json::{Value, json};
use touchplan_ipc::json::JsonForm;
use touchplan_ipc::registry::{self, RawSample};
use touchplan_ipc::*;

mod erased {
    /// A contract value as JSON, behind a trait object (one assertion for several types).
    pub trait Json {
        fn json(&self) -> serde_json::Value;
    }
    impl<T: serde::Serialize> Json for T {
        fn json(&self) -> serde_json::Value {
            serde_json::to_value(self).expect("json")
        }
    }
}

fn keys(v: &Value) -> Vec<String> {
    let mut k: Vec<String> = v.as_object().expect("object").keys().cloned().collect();
    k.sort();
    k
}

fn expected_keys(fields: &[FieldLayout]) -> Vec<String> {
    let mut k: Vec<String> = fields
        .iter()
        .filter(|f| f.json != JsonKind::Skip)
        .map(|f| f.name.to_string())
        .collect();
    k.sort();
    k
}

#[test]
fn every_field_but_padding_is_written_for_every_type() {
    for t in registry::TOPICS {
        let v = t
            .sample_from_json(&json!({}))
            .expect("empty object")
            .to_json();
        let layout = t.layout();
        assert_eq!(keys(&v), expected_keys(layout.fields), "{}", t.key);
        assert_eq!(
            keys(&v["header"]),
            ["cycle", "seq", "t_cycle_ns", "t_produced_ns"]
        );
        assert!(v.get("pad").is_none(), "{}: pad written", t.key);
    }
    let cf = ContactForce {
        count: 1,
        ..Default::default()
    };
    let v = serde_json::to_value(cf).expect("json");
    assert_eq!(keys(&v["contacts"][0]), expected_keys(Contact::fields()));
}

#[test]
fn flags_and_codes_are_names() {
    let js = JointState {
        flags: JointState::POWERED | JointState::INPUTS_STALE,
        ..Default::default()
    };
    assert_eq!(
        serde_json::to_value(js).expect("json")["flags"],
        json!(["powered", "inputs_stale"])
    );
    let mut hb = Heartbeat {
        state: StageState::Running as u32,
        ..Default::default()
    };
    write_name(&mut hb.stage, "planner");
    let v = serde_json::to_value(hb).expect("json");
    assert_eq!(v["state"], json!("running"));
    assert_eq!(v["stage"], json!("planner"));
    let ps = PlannerStatus {
        controller: 2,
        goal_state: GoalState::Done as u32,
        refusal: GoalRefusal::OutOfReach as u32,
        flags: PlannerStatus::CONTACT_STALE,
        ..Default::default()
    };
    let v = serde_json::to_value(ps).expect("json");
    assert_eq!(v["controller"], json!("nullspace"));
    assert_eq!(v["goal_state"], json!("done"));
    assert_eq!(v["refusal"], json!("out_of_reach"));
    assert_eq!(v["flags"], json!(["contact_stale"]));
    let name = |v: Value, field: &str| v[field].clone();
    let sc = SimControl {
        op: SimControl::EXCHANGE_STALL,
        ..Default::default()
    };
    let d = DriveOutputs {
        mode: 9,
        ..Default::default()
    };
    let r = RelayState {
        reason: RelayState::CUT_TIMEOUT,
        ..Default::default()
    };
    let to = |v: &dyn erased::Json| v.json();
    assert_eq!(name(to(&sc), "op"), json!("exchange_stall"));
    assert_eq!(name(to(&d), "mode"), json!("csv"));
    assert_eq!(name(to(&r), "reason"), json!("cut_timeout"));
    // A code without a name stays visible as its integer, an unknown bit as bitN.
    let ps = PlannerStatus {
        controller: 77,
        flags: 1 << 20,
        ..Default::default()
    };
    let v = serde_json::to_value(ps).expect("json");
    assert_eq!(v["controller"], json!(77));
    assert_eq!(v["flags"], json!(["bit20"]));
}

#[test]
fn arrays_are_trimmed_to_their_count_and_values_kept() {
    let mut js = JointState {
        count: 9,
        ..Default::default()
    };
    js.position[8] = 1.25;
    js.velocity[9] = 7.0; // past count: not written
    js.header.seq = 42;
    let v = serde_json::to_value(js).expect("json");
    assert_eq!(v["position"].as_array().expect("array").len(), 9);
    assert_eq!(v["position"][8], json!(1.25));
    assert_eq!(v["velocity"].as_array().expect("array").len(), 9);
    assert_eq!(v["statusword"].as_array().expect("array").len(), 9);
    assert_eq!(v["header"]["seq"], json!(42));
    // A count past the capacity is clamped, not a panic.
    let js = JointState {
        count: 1000,
        ..Default::default()
    };
    let v = serde_json::to_value(js).expect("json");
    assert_eq!(v["position"].as_array().expect("array").len(), MAX_JOINTS);
    let mut f = CanFrame {
        len: 3,
        ..Default::default()
    };
    f.data[2] = 0xAB;
    assert_eq!(
        serde_json::to_value(f).expect("json")["data"],
        json!([0, 0, 0xAB])
    );
    // Arrays without a count are written whole.
    let v = serde_json::to_value(PlannerStatus::default()).expect("json");
    assert_eq!(v["k_n"].as_array().expect("array").len(), MAX_CONTACTS);
}

#[test]
fn non_finite_floats_become_null() {
    let s = PlannerStatus {
        q_dot_sq: f64::NAN,
        task_error: f64::INFINITY,
        ..Default::default()
    };
    let v = serde_json::to_value(s).expect("json");
    assert!(v["q_dot_sq"].is_null());
    assert!(v["task_error"].is_null());
}

#[test]
fn schemas_describe_the_messages_with_units() {
    for t in registry::TOPICS {
        let s = t.schema();
        assert_eq!(s["title"], json!(t.type_name));
        assert_eq!(s["type"], json!("object"));
        assert_eq!(s["additionalProperties"], json!(false));
        let v = t.sample_from_json(&json!({})).expect("empty").to_json();
        for k in keys(&v) {
            let p = &s["properties"][&k];
            assert!(p.is_object(), "{}: {k} missing", t.key);
            assert!(
                p["description"].as_str().is_some_and(|d| !d.is_empty()),
                "{}: {k} undocumented",
                t.key
            );
        }
        assert!(s["properties"].get("pad").is_none());
    }
    let s = registry::find("joint_state").expect("topic").schema();
    let pos = &s["properties"]["position"];
    assert_eq!(pos["type"], json!("array"));
    assert_eq!(pos["maxItems"], json!(MAX_JOINTS));
    assert!(
        pos["description"]
            .as_str()
            .expect("doc")
            .contains("(m or rad)")
    );
    assert_eq!(s["properties"]["count"]["type"], json!("integer"));
    assert!(
        s["properties"]["flags"]["items"]["anyOf"][0]["enum"]
            .as_array()
            .expect("names")
            .contains(&json!("powered"))
    );
    let s = registry::find("heartbeat").expect("topic").schema();
    assert_eq!(s["properties"]["stage"]["type"], json!("string"));
    assert!(
        s["properties"]["state"]["anyOf"][0]["enum"]
            .as_array()
            .expect("names")
            .contains(&json!("running"))
    );
}

#[test]
fn json_reads_back_what_it_wrote() {
    let mut g = TaskGoal {
        goal_id: 7,
        count: 2,
        max_speed: 0.1,
        ..Default::default()
    };
    g.waypoints[0] = [0.5, 0.1, 1.0];
    g.waypoints[1] = [0.6, -0.1, 1.1];
    g.durations[1] = 2.5;
    g.header.seq = 3;
    let v = serde_json::to_value(g).expect("json");
    assert_eq!(TaskGoal::from_json(&v).expect("read back"), g);
    let mut hb = Heartbeat {
        state: 3,
        pid: 12,
        cycles: 1 << 40,
        ..Default::default()
    };
    write_name(&mut hb.stage, "filter");
    let back: Heartbeat =
        serde_json::from_value(serde_json::to_value(hb).expect("json")).expect("deserialize");
    assert_eq!(back, hb);
    let mut ps = PlannerStatus {
        controller: 5,
        flags: PlannerStatus::LIMITER_ACTIVE | PlannerStatus::GOAL_RESUMED,
        refusal: 9,
        ..Default::default()
    };
    ps.k_n[3] = -2.0;
    assert_eq!(
        PlannerStatus::from_json(&serde_json::to_value(ps).expect("json")).expect("back"),
        ps
    );
    // Through the registry's type-erased sample.
    let topic = registry::find("planner_status").expect("topic");
    let raw = RawSample::new(topic, &ps).expect("sample");
    assert_eq!(raw.to_json(), serde_json::to_value(ps).expect("json"));
    let mut buf = Vec::new();
    raw.write_json(&mut buf).expect("write");
    assert_eq!(
        serde_json::from_slice::<Value>(&buf).expect("parse"),
        raw.to_json()
    );
    assert_eq!(raw.get::<PlannerStatus>(), Some(ps));
    assert_eq!(raw.get::<JointState>(), None);
    assert!(RawSample::new(topic, &JointState::default()).is_none());
}

#[test]
fn a_count_left_out_is_the_arrays_length() {
    let g = TaskGoal::from_json(&json!({
        "goal_id": 1,
        "waypoints": [[0.5, 0.0, 1.0], [0.6, 0.0, 1.0], [0.7, 0.0, 1.0]],
    }))
    .expect("goal");
    assert_eq!(g.count, 3);
    assert_eq!(g.waypoints[2], [0.7, 0.0, 1.0]);
    assert_eq!(g.durations, [0.0; MAX_WAYPOINTS]);
    let sc = SimControl::from_json(&json!({
        "op": "cover_force", "target": 0, "value": [0, 0, -5, 0, 0, 0.01]
    }))
    .expect("sim control");
    assert_eq!(sc.op, SimControl::COVER_FORCE);
    assert_eq!(sc.value[2], -5.0);
}

fn refused(v: Value) -> String {
    let e = TaskGoal::from_json(&v).expect_err("must be refused");
    e.to_string()
}

#[test]
fn bad_json_is_refused_with_the_path() {
    assert!(refused(json!({"goal": 1})).contains("unknown field \"goal\""));
    assert!(refused(json!({"pad": 0})).contains("unknown field"));
    assert!(refused(json!([1, 2])).contains("expected an object"));
    assert!(refused(json!({"goal_id": -1})).contains("goal_id: -1 is out of range"));
    assert!(refused(json!({"goal_id": 1.5})).contains("goal_id: expected an integer"));
    assert!(refused(json!({"max_speed": null})).contains("max_speed: expected a number"));
    assert!(refused(json!({"max_speed": "fast"})).contains("expected a number"));
    let e = refused(json!({"waypoints": [[0.0, 0.0, 1.0], [0.0, "x", 1.0]]}));
    assert!(e.starts_with("waypoints[1][1]: expected a number"), "{e}");
    let e = refused(json!({"waypoints": [[0.0, 0.0]]}));
    assert!(
        e.contains("waypoints[0]: expected an array of 3 values"),
        "{e}"
    );
    let e = refused(json!({"count": 2, "waypoints": [[0.0, 0.0, 1.0]]}));
    assert!(e.contains("waypoints: 1 values, but count is 2"), "{e}");
    let e = refused(json!({
        "waypoints": [[0.0, 0.0, 1.0]],
        "durations": [1.0, 2.0],
    }));
    assert!(e.contains("durations: 2 values, but count is 1"), "{e}");
    let many: Vec<[f64; 3]> = vec![[0.0, 0.0, 1.0]; MAX_WAYPOINTS + 1];
    assert!(refused(json!({ "waypoints": many })).contains("at most 16 fit"));
    // JSON has no NaN: serde_json refuses the literal.
    assert!(serde_json::from_str::<Value>(r#"{"max_speed": NaN}"#).is_err());
    let e = SimControl::from_json(&json!({"op": "explode"})).expect_err("unknown op");
    assert!(
        e.to_string().contains("op: expected one of cover_force"),
        "{e}"
    );
    let e = SimControl::from_json(&json!({"value": [1.0]})).expect_err("short");
    assert!(
        e.to_string().contains("expected an array of 6 values"),
        "{e}"
    );
    let e = Heartbeat::from_json(&json!({"stage": "x".repeat(40)})).expect_err("long");
    assert!(
        e.to_string().contains("stage: 40 bytes, at most 32 fit"),
        "{e}"
    );
    let e = JointState::from_json(&json!({"flags": ["powered", "flying"]})).expect_err("flag");
    assert!(e.to_string().contains("flags[1]: unknown flag"), "{e}");
    let e = CanFrame::from_json(&json!({"data": [256]})).expect_err("byte");
    assert!(
        e.to_string()
            .contains("data[0]: 256 is out of range for u8"),
        "{e}"
    );
}
