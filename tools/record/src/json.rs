//! Samples as JSON objects, and their JSON schemas.
//!
//! One JSON object per sample with the field names of `ipc/src/types.rs` (explicit padding
//! included, so the object is lossless). Arrays with a count in the same type are trimmed to it
//! (`JointState.position[..count]`, `ContactForce.contacts[..count]`, `TaskGoal.waypoints[..count]`,
//! `ProcessData*.drives[..count]`, `CanFrame.data[..len]`); every other array is written whole.
//! `Heartbeat.stage` is written as its string. Non-finite floats are written as `null` (JSON has
//! no NaN).
//!
//! The schema of each type is derived from the JSON of a sample with every array at capacity,
//! so schema and messages cannot disagree.

use crate::channel::Channel;
use serde_json::{Map, Value, json};
use touchplan_ipc::*;

/// A copied sample of any recorded channel.
#[derive(Debug, Clone, Copy)]
pub enum Payload {
    /// [`Channel::JointState`].
    JointState(JointState),
    /// [`Channel::Tactile`].
    Tactile(TactileSample),
    /// [`Channel::ContactForce`].
    ContactForce(ContactForce),
    /// [`Channel::JointCommand`].
    JointCommand(JointCommand),
    /// [`Channel::PlannerStatus`].
    PlannerStatus(PlannerStatus),
    /// [`Channel::TaskGoal`].
    TaskGoal(TaskGoal),
    /// [`Channel::Heartbeat`].
    Heartbeat(Heartbeat),
    /// [`Channel::PowerCommand`].
    PowerCommand(PowerCommand),
    /// [`Channel::RelayState`].
    RelayState(RelayState),
    /// [`Channel::ProcessDataOut`].
    ProcessDataOut(ProcessDataOut),
    /// [`Channel::ProcessDataIn`].
    ProcessDataIn(ProcessDataIn),
    /// [`Channel::CanBus`].
    CanBus(CanFrame),
    /// [`Channel::SimControl`].
    SimControl(SimControl),
}

impl Payload {
    /// The channel the sample belongs to.
    pub fn channel(&self) -> Channel {
        match self {
            Payload::JointState(_) => Channel::JointState,
            Payload::Tactile(_) => Channel::Tactile,
            Payload::ContactForce(_) => Channel::ContactForce,
            Payload::JointCommand(_) => Channel::JointCommand,
            Payload::PlannerStatus(_) => Channel::PlannerStatus,
            Payload::TaskGoal(_) => Channel::TaskGoal,
            Payload::Heartbeat(_) => Channel::Heartbeat,
            Payload::PowerCommand(_) => Channel::PowerCommand,
            Payload::RelayState(_) => Channel::RelayState,
            Payload::ProcessDataOut(_) => Channel::ProcessDataOut,
            Payload::ProcessDataIn(_) => Channel::ProcessDataIn,
            Payload::CanBus(_) => Channel::CanBus,
            Payload::SimControl(_) => Channel::SimControl,
        }
    }

    /// The sample's header.
    pub fn header(&self) -> &Header {
        match self {
            Payload::JointState(v) => &v.header,
            Payload::Tactile(v) => &v.header,
            Payload::ContactForce(v) => &v.header,
            Payload::JointCommand(v) => &v.header,
            Payload::PlannerStatus(v) => &v.header,
            Payload::TaskGoal(v) => &v.header,
            Payload::Heartbeat(v) => &v.header,
            Payload::PowerCommand(v) => &v.header,
            Payload::RelayState(v) => &v.header,
            Payload::ProcessDataOut(v) => &v.header,
            Payload::ProcessDataIn(v) => &v.header,
            Payload::CanBus(v) => &v.header,
            Payload::SimControl(v) => &v.header,
        }
    }

    /// The sample as a JSON object.
    pub fn to_json(&self) -> Value {
        match self {
            Payload::JointState(v) => joint_state(v),
            Payload::Tactile(v) => tactile(v),
            Payload::ContactForce(v) => contact_force(v),
            Payload::JointCommand(v) => joint_command(v),
            Payload::PlannerStatus(v) => planner_status(v),
            Payload::TaskGoal(v) => task_goal(v),
            Payload::Heartbeat(v) => heartbeat(v),
            Payload::PowerCommand(v) => power_command(v),
            Payload::RelayState(v) => relay_state(v),
            Payload::ProcessDataOut(v) => process_data_out(v),
            Payload::ProcessDataIn(v) => process_data_in(v),
            Payload::CanBus(v) => can_frame(v),
            Payload::SimControl(v) => sim_control(v),
        }
    }

    /// A sample of `channel` with every trimmed array at capacity (for the schema).
    pub fn at_capacity(channel: Channel) -> Self {
        let n = MAX_JOINTS as u32;
        match channel {
            Channel::JointState => Payload::JointState(JointState {
                count: n,
                ..Default::default()
            }),
            Channel::Tactile => Payload::Tactile(TactileSample::default()),
            Channel::ContactForce => Payload::ContactForce(ContactForce {
                count: MAX_CONTACTS as u32,
                ..Default::default()
            }),
            Channel::JointCommand => Payload::JointCommand(JointCommand {
                count: n,
                ..Default::default()
            }),
            Channel::PlannerStatus => Payload::PlannerStatus(PlannerStatus::default()),
            Channel::TaskGoal => Payload::TaskGoal(TaskGoal {
                count: MAX_WAYPOINTS as u32,
                ..Default::default()
            }),
            Channel::Heartbeat => Payload::Heartbeat(Heartbeat::default()),
            Channel::PowerCommand => Payload::PowerCommand(PowerCommand::default()),
            Channel::RelayState => Payload::RelayState(RelayState::default()),
            Channel::ProcessDataOut => Payload::ProcessDataOut(ProcessDataOut {
                count: n,
                ..Default::default()
            }),
            Channel::ProcessDataIn => Payload::ProcessDataIn(ProcessDataIn {
                count: n,
                ..Default::default()
            }),
            Channel::CanBus => Payload::CanBus(CanFrame {
                len: CAN_MAX_DATA as u8,
                ..Default::default()
            }),
            Channel::SimControl => Payload::SimControl(SimControl::default()),
        }
    }
}

/// The JSON schema (draft 2020-12) of a channel's messages.
pub fn schema(channel: Channel) -> Value {
    let mut s = schema_of(&Payload::at_capacity(channel).to_json());
    if let Value::Object(m) = &mut s {
        m.insert(
            "$schema".into(),
            json!("https://json-schema.org/draft/2020-12/schema"),
        );
        m.insert("title".into(), json!(channel.type_name()));
        m.insert(
            "description".into(),
            json!(format!(
                "touchplan {} ({}): fields as in ipc/src/types.rs; arrays with a count are trimmed to it; non-finite floats are null",
                channel.type_name(),
                channel.topic()
            )),
        );
    }
    s
}

fn schema_of(v: &Value) -> Value {
    match v {
        Value::Null => json!({}),
        Value::Bool(_) => json!({"type": "boolean"}),
        Value::Number(n) if n.is_f64() => json!({"type": "number"}),
        Value::Number(_) => json!({"type": "integer"}),
        Value::String(_) => json!({"type": "string"}),
        Value::Array(a) => {
            let items = a.first().map(schema_of).unwrap_or_else(|| json!({}));
            json!({"type": "array", "items": items, "maxItems": a.len()})
        }
        Value::Object(m) => {
            let props: Map<String, Value> =
                m.iter().map(|(k, v)| (k.clone(), schema_of(v))).collect();
            let required: Vec<&String> = m.keys().collect();
            json!({"type": "object", "properties": props, "required": required})
        }
    }
}

fn trim<T>(a: &[T], n: usize) -> &[T] {
    &a[..n.min(a.len())]
}

fn header(h: &Header) -> Value {
    json!({
        "seq": h.seq,
        "cycle": h.cycle,
        "t_cycle_ns": h.t_cycle_ns,
        "t_produced_ns": h.t_produced_ns,
    })
}

fn joint_state(v: &JointState) -> Value {
    let n = v.count as usize;
    json!({
        "header": header(&v.header),
        "count": v.count,
        "flags": v.flags,
        "position": trim(&v.position, n),
        "velocity": trim(&v.velocity, n),
        "statusword": trim(&v.statusword, n),
        "cmd_cycle": v.cmd_cycle,
        "cmd_t_produced_ns": v.cmd_t_produced_ns,
        "deadline_misses": v.deadline_misses,
        "consecutive_misses": v.consecutive_misses,
        "pad": v.pad,
    })
}

fn tactile(v: &TactileSample) -> Value {
    json!({
        "header": header(&v.header),
        "module": v.module,
        "flags": v.flags,
        "reading_counter": v.reading_counter,
        "saturated_mask": v.saturated_mask,
        "bad_frames": v.bad_frames,
        "sensor_forces": v.sensor_forces,
        "force": v.force,
        "torque": v.torque,
        "line_point": v.line_point,
        "contact_point": v.contact_point,
        "force_world": v.force_world,
        "orientation": v.orientation,
    })
}

fn contact(c: &Contact) -> Value {
    json!({
        "module": c.module,
        "flags": c.flags,
        "source_seq": c.source_seq,
        "source_t_ns": c.source_t_ns,
        "force_sen": c.force_sen,
        "force_p": c.force_p,
        "contact_point": c.contact_point,
    })
}

fn contact_force(v: &ContactForce) -> Value {
    let contacts: Vec<Value> = trim(&v.contacts, v.count as usize)
        .iter()
        .map(contact)
        .collect();
    json!({
        "header": header(&v.header),
        "count": v.count,
        "pad": v.pad,
        "contacts": contacts,
    })
}

fn joint_command(v: &JointCommand) -> Value {
    let n = v.count as usize;
    json!({
        "header": header(&v.header),
        "count": v.count,
        "mode": v.mode,
        "velocity": trim(&v.velocity, n),
        "position": trim(&v.position, n),
    })
}

fn planner_status(v: &PlannerStatus) -> Value {
    json!({
        "header": header(&v.header),
        "controller": v.controller,
        "flags": v.flags,
        "active_contacts": v.active_contacts,
        "goal_state": v.goal_state,
        "task_error": v.task_error,
        "w": v.w,
        "w_d": v.w_d,
        "k_n": v.k_n,
        "u_n": v.u_n,
        "force": v.force,
        "t_t": v.t_t,
        "q_dot_sq": v.q_dot_sq,
        "compute_ns": v.compute_ns,
        "goal_id": v.goal_id,
        "goal_reached": v.goal_reached,
        "refusal": v.refusal,
        "goal_progress": v.goal_progress,
        "refused_goal_id": v.refused_goal_id,
        "refused_goals": v.refused_goals,
        "stiffness": v.stiffness,
        "stiffness_valid": v.stiffness_valid,
        "pad": v.pad,
        "contact_cycle": v.contact_cycle,
        "contact_age_ns": v.contact_age_ns,
    })
}

fn task_goal(v: &TaskGoal) -> Value {
    let n = v.count as usize;
    json!({
        "header": header(&v.header),
        "goal_id": v.goal_id,
        "count": v.count,
        "flags": v.flags,
        "max_speed": v.max_speed,
        "waypoints": trim(&v.waypoints, n),
        "durations": trim(&v.durations, n),
    })
}

fn heartbeat(v: &Heartbeat) -> Value {
    json!({
        "header": header(&v.header),
        "stage": v.stage_name(),
        "pid": v.pid,
        "state": v.state,
        "error_code": v.error_code,
        "pad": v.pad,
        "cycles": v.cycles,
        "deadline_misses": v.deadline_misses,
        "last_compute_ns": v.last_compute_ns,
        "worst_compute_ns": v.worst_compute_ns,
    })
}

fn power_command(v: &PowerCommand) -> Value {
    json!({
        "header": header(&v.header),
        "energize": v.energize,
        "pad": v.pad,
        "timeout_ns": v.timeout_ns,
    })
}

fn relay_state(v: &RelayState) -> Value {
    json!({
        "header": header(&v.header),
        "energized": v.energized,
        "reason": v.reason,
        "last_refresh_ns": v.last_refresh_ns,
    })
}

fn drive_outputs(d: &DriveOutputs) -> Value {
    json!({
        "controlword": d.controlword,
        "mode": d.mode,
        "pad": d.pad,
        "target_position": d.target_position,
        "target_velocity": d.target_velocity,
    })
}

fn drive_inputs(d: &DriveInputs) -> Value {
    json!({
        "statusword": d.statusword,
        "mode_display": d.mode_display,
        "pad": d.pad,
        "position_actual": d.position_actual,
        "velocity_actual": d.velocity_actual,
        "error_code": d.error_code,
        "pad2": d.pad2,
    })
}

fn process_data_out(v: &ProcessDataOut) -> Value {
    let drives: Vec<Value> = trim(&v.drives, v.count as usize)
        .iter()
        .map(drive_outputs)
        .collect();
    json!({
        "header": header(&v.header),
        "count": v.count,
        "pad": v.pad,
        "drives": drives,
    })
}

fn process_data_in(v: &ProcessDataIn) -> Value {
    let drives: Vec<Value> = trim(&v.drives, v.count as usize)
        .iter()
        .map(drive_inputs)
        .collect();
    json!({
        "header": header(&v.header),
        "count": v.count,
        "working_counter": v.working_counter,
        "flags": v.flags,
        "drives": drives,
    })
}

fn can_frame(v: &CanFrame) -> Value {
    json!({
        "header": header(&v.header),
        "id": v.id,
        "flags": v.flags,
        "len": v.len,
        "pad": v.pad,
        "data": v.payload(),
    })
}

fn sim_control(v: &SimControl) -> Value {
    json!({
        "header": header(&v.header),
        "op": v.op,
        "target": v.target,
        "value": v.value,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fields(c: Channel) -> Vec<&'static str> {
        let f = match c {
            Channel::JointState => JointState::fields(),
            Channel::Tactile => TactileSample::fields(),
            Channel::ContactForce => ContactForce::fields(),
            Channel::JointCommand => JointCommand::fields(),
            Channel::PlannerStatus => PlannerStatus::fields(),
            Channel::TaskGoal => TaskGoal::fields(),
            Channel::Heartbeat => Heartbeat::fields(),
            Channel::PowerCommand => PowerCommand::fields(),
            Channel::RelayState => RelayState::fields(),
            Channel::ProcessDataOut => ProcessDataOut::fields(),
            Channel::ProcessDataIn => ProcessDataIn::fields(),
            Channel::CanBus => CanFrame::fields(),
            Channel::SimControl => SimControl::fields(),
        };
        let mut v: Vec<&str> = f.iter().map(|f| f.name).collect();
        v.sort_unstable();
        v
    }

    #[test]
    fn every_field_of_the_contract_is_written_and_no_other() {
        for c in Channel::ALL {
            let v = Payload::at_capacity(c).to_json();
            let mut keys: Vec<&str> = v
                .as_object()
                .expect("object")
                .keys()
                .map(String::as_str)
                .collect();
            keys.sort_unstable();
            assert_eq!(keys, fields(c), "{c}");
            let h: Vec<&str> = v["header"]
                .as_object()
                .expect("header")
                .keys()
                .map(String::as_str)
                .collect();
            let mut hf: Vec<&str> = Header::fields().iter().map(|f| f.name).collect();
            hf.sort_unstable();
            let mut h = h;
            h.sort_unstable();
            assert_eq!(h, hf);
        }
        let nested = Payload::at_capacity(Channel::ContactForce).to_json();
        let mut ck: Vec<&str> = nested["contacts"][0]
            .as_object()
            .expect("contact")
            .keys()
            .map(String::as_str)
            .collect();
        ck.sort_unstable();
        let mut cf: Vec<&str> = Contact::fields().iter().map(|f| f.name).collect();
        cf.sort_unstable();
        assert_eq!(ck, cf);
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
        let v = Payload::JointState(js).to_json();
        assert_eq!(v["position"].as_array().expect("array").len(), 9);
        assert_eq!(v["position"][8], json!(1.25));
        assert_eq!(v["velocity"].as_array().expect("array").len(), 9);
        assert_eq!(v["header"]["seq"], json!(42));
        // A count past the capacity is clamped, not a panic.
        let js = JointState {
            count: 1000,
            ..Default::default()
        };
        let v = Payload::JointState(js).to_json();
        assert_eq!(v["position"].as_array().expect("array").len(), MAX_JOINTS);
        // CAN payload trimmed to len.
        let mut f = CanFrame {
            len: 3,
            ..Default::default()
        };
        f.data[2] = 0xAB;
        let v = Payload::CanBus(f).to_json();
        assert_eq!(v["data"], json!([0, 0, 0xAB]));
        // Stage name as a string.
        let mut hb = Heartbeat::default();
        write_name(&mut hb.stage, "planner");
        assert_eq!(Payload::Heartbeat(hb).to_json()["stage"], json!("planner"));
    }

    #[test]
    fn non_finite_floats_become_null() {
        let s = PlannerStatus {
            q_dot_sq: f64::NAN,
            ..Default::default()
        };
        assert!(Payload::PlannerStatus(s).to_json()["q_dot_sq"].is_null());
    }

    #[test]
    fn schemas_describe_the_messages() {
        for c in Channel::ALL {
            let s = schema(c);
            assert_eq!(s["title"], json!(c.type_name()));
            assert_eq!(s["type"], json!("object"));
            let v = Payload::at_capacity(c).to_json();
            for k in v.as_object().expect("object").keys() {
                assert!(s["properties"].get(k).is_some(), "{c}: {k} missing");
            }
        }
        let s = schema(Channel::JointState);
        assert_eq!(s["properties"]["position"]["type"], json!("array"));
        assert_eq!(
            s["properties"]["position"]["items"]["type"],
            json!("number")
        );
        assert_eq!(s["properties"]["position"]["maxItems"], json!(MAX_JOINTS));
        assert_eq!(s["properties"]["count"]["type"], json!("integer"));
        let s = schema(Channel::ProcessDataIn);
        assert_eq!(
            s["properties"]["drives"]["items"]["properties"]["mode_display"]["type"],
            json!("integer")
        );
    }
}
