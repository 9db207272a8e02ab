//! Unit tests of the cycle against a perfect fake drive bus.

use super::*;
use touchplan_drive::cia402::controlword;
use touchplan_drive::table::TorqueLoop;

const DT: f64 = 0.001;
const SW_ENABLED: u16 = 0x0237;

fn config(n: usize, mode: OperatingMode) -> CycleConfig {
    CycleConfig {
        mode,
        dt: DT,
        miss_limit: 3,
        bus_lost_ns: 100_000_000,
        hold_ramp_s: 0.1,
        fault_reset_retries: 3,
        limits: (0..n)
            .map(|_| JointLimits {
                lower: -1.0,
                upper: 1.0,
                max_velocity: 2.0,
            })
            .collect(),
        scaling: (0..n)
            .map(|i| Scaling::new(1e5, if i % 2 == 0 { 1 } else { -1 }, 0.0))
            .collect(),
        torque: (0..n)
            .map(|_| {
                Some(TorqueLoop {
                    gain: 100.0,
                    max_permille: 500,
                })
            })
            .collect(),
    }
}

/// A perfect drive: follows the controlword, integrates the target velocity (CSV) or takes
/// the target position (CSP).
struct FakeBus {
    inputs: [AxisInputs; MAX_JOINTS],
    mode: OperatingMode,
}

impl FakeBus {
    fn new(mode: OperatingMode) -> Self {
        let mut inputs = [AxisInputs::default(); MAX_JOINTS];
        for d in &mut inputs {
            d.statusword = 0x0250; // switch on disabled
        }
        Self { inputs, mode }
    }
    fn exchange(&mut self, out: &[AxisOutputs]) {
        for (d, o) in self.inputs.iter_mut().zip(out) {
            let state = DriveState::from_statusword(d.statusword);
            d.statusword = match (state, o.controlword) {
                (DriveState::Fault, cw) if cw & controlword::FAULT_RESET == 0 => d.statusword,
                (DriveState::Fault, _) => 0x0250,
                (_, controlword::DISABLE_VOLTAGE) => 0x0250,
                (DriveState::SwitchOnDisabled, controlword::SHUTDOWN) => 0x0231,
                (DriveState::ReadyToSwitchOn, controlword::SWITCH_ON) => 0x0233,
                (DriveState::SwitchedOn, controlword::ENABLE_OPERATION) => SW_ENABLED,
                (DriveState::OperationEnabled, controlword::ENABLE_OPERATION) => SW_ENABLED,
                _ => d.statusword,
            };
            if DriveState::from_statusword(d.statusword) == DriveState::OperationEnabled {
                match self.mode {
                    OperatingMode::Csv => {
                        d.velocity_actual = o.target_velocity;
                        d.position_actual += (f64::from(o.target_velocity) * DT).round() as i32;
                    }
                    OperatingMode::Csp => {
                        d.velocity_actual =
                            ((f64::from(o.target_position - d.position_actual)) / DT) as i32;
                        d.position_actual = o.target_position;
                    }
                    OperatingMode::Cst => {
                        // acceleration 1e5 counts/s^2 per 0.1 % of torque
                        d.velocity_actual += (f64::from(o.target_torque) * 1e5 * DT) as i32;
                        d.position_actual += (f64::from(d.velocity_actual) * DT).round() as i32;
                    }
                }
            } else {
                d.velocity_actual = 0;
            }
        }
    }
}

struct Rig {
    cycle: Cycle,
    bus: FakeBus,
    out: [AxisOutputs; MAX_JOINTS],
    k: u64,
    last: JointState,
}

impl Rig {
    fn new(n: usize, mode: OperatingMode) -> Self {
        Self {
            cycle: Cycle::new(&config(n, mode)).expect("cycle"),
            bus: FakeBus::new(mode),
            out: [AxisOutputs::default(); MAX_JOINTS],
            k: 0,
            last: JointState::default(),
        }
    }
    fn tick(&mut self, cmd: Option<&JointCommand>) -> JointState {
        self.k += 1;
        self.cycle.prepare(self.k, cmd, &mut self.out);
        self.bus.exchange(&self.out[..self.cycle.len()]);
        let inputs = self.bus.inputs;
        self.last = self.cycle.finish(
            self.k,
            self.k * 1_000_000,
            &inputs[..self.cycle.len()],
            ExchangeStatus {
                working_counter_ok: true,
                powered: true,
            },
        );
        self.last
    }
    fn command(&self, v: f64) -> JointCommand {
        let mut c = JointCommand {
            count: self.cycle.len() as u32,
            mode: JointCommand::VELOCITY,
            ..Default::default()
        };
        c.header.cycle = self.k; // computed from JointState k, applied at k+1
        for x in &mut c.velocity[..self.cycle.len()] {
            *x = v;
        }
        c
    }
    fn enable(&mut self) {
        for _ in 0..10 {
            self.tick(None);
        }
        assert!(self.cycle.all_enabled());
        assert_ne!(self.last.flags & JointState::ENABLED, 0);
    }
    /// One cycle with a fresh command whose exchange fails (no answer).
    fn bad_exchange(&mut self) {
        let c = self.command(0.1);
        self.k += 1;
        self.cycle.prepare(self.k, Some(&c), &mut self.out);
        self.last = self
            .cycle
            .finish(self.k, self.k * 1_000_000, &[], ExchangeStatus::default());
    }
    fn follow(&mut self, v: f64, cycles: usize) {
        for _ in 0..cycles {
            let c = self.command(v);
            self.tick(Some(&c));
        }
    }
}

#[test]
fn enables_drives_then_waits_ready_and_holding_without_misses() {
    let mut r = Rig::new(3, OperatingMode::Csv);
    r.enable();
    assert_eq!(r.cycle.stage_state(), StageState::Ready);
    assert_ne!(r.last.flags & JointState::HOLDING, 0);
    assert_eq!(r.cycle.counters().deadline_misses, 0);
    assert!(
        r.out[..3]
            .iter()
            .all(|o| o.target_velocity == 0 && o.mode == 9)
    );
}

#[test]
fn fresh_commands_are_applied_and_scaled() {
    let mut r = Rig::new(3, OperatingMode::Csv);
    r.enable();
    r.follow(0.5, 5);
    assert_eq!(r.cycle.stage_state(), StageState::Running);
    assert_eq!(r.out[0].target_velocity, 50_000);
    assert_eq!(r.out[1].target_velocity, -50_000); // sign -1
    assert!((r.last.velocity[1] - 0.5).abs() < 1e-9);
    assert_eq!(r.last.cmd_cycle, r.k - 1);
    assert_eq!(
        r.last.flags & (JointState::HOLDING | JointState::CLAMPED),
        0
    );
    assert!(r.last.position[0] > 0.0);
}

#[test]
fn late_or_missing_commands_hold_then_ramp_to_zero_linearly() {
    let mut r = Rig::new(2, OperatingMode::Csv);
    r.enable();
    r.follow(1.0, 10);
    // a late command (cycle k-2) counts as a miss
    let mut late = r.command(1.0);
    late.header.cycle -= 1;
    r.tick(Some(&late));
    assert_eq!(r.cycle.following(), Following::Missing);
    assert_eq!(r.cycle.applied_velocity()[0], 1.0, "zero-order hold");
    r.tick(None);
    assert_eq!(r.last.consecutive_misses, 2);
    assert_eq!(r.last.flags & JointState::HOLDING, 0);
    let s = r.tick(None); // third miss: hold
    assert_ne!(s.flags & JointState::HOLDING, 0);
    assert_eq!(r.cycle.stage_state(), StageState::Degraded);
    let mut v = vec![r.cycle.applied_velocity()[0]];
    for _ in 0..150 {
        r.tick(None);
        v.push(r.cycle.applied_velocity()[0]);
    }
    // linear: 1.0 -> 0 in 0.1 s = 100 cycles, step 0.01
    assert!((v[0] - 0.99).abs() < 1e-12, "{}", v[0]);
    for w in v.windows(2) {
        assert!(w[1] <= w[0] && w[0] - w[1] <= 0.01 + 1e-12);
    }
    let zero_at = v.iter().position(|x| *x == 0.0).expect("reaches zero");
    assert!((98..=100).contains(&zero_at), "{zero_at}");
    assert_eq!(r.out[0].target_velocity, 0);
    assert_eq!(r.cycle.counters().holds, 1);
    assert_eq!(r.cycle.counters().deadline_misses, 153);
}

#[test]
fn recovery_after_hold_is_rate_limited() {
    let mut r = Rig::new(1, OperatingMode::Csv);
    r.enable();
    r.follow(0.0, 2);
    for _ in 0..5 {
        r.tick(None);
    }
    assert_eq!(r.cycle.following(), Following::Holding);
    r.follow(1.5, 1);
    assert_eq!(r.cycle.stage_state(), StageState::Running);
    // a = 2.0 / 0.1 = 20 rad/s^2 -> 0.02 per cycle
    assert!((r.cycle.applied_velocity()[0] - 0.02).abs() < 1e-12);
    r.follow(1.5, 80);
    assert!((r.cycle.applied_velocity()[0] - 1.5).abs() < 1e-12);
    r.follow(0.3, 1);
    assert_eq!(
        r.cycle.applied_velocity()[0],
        0.3,
        "direct after catching up"
    );
}

#[test]
fn non_finite_commands_never_reach_the_drive() {
    let mut r = Rig::new(3, OperatingMode::Csv);
    r.enable();
    r.follow(0.4, 3);
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut c = r.command(0.4);
        c.velocity[1] = bad;
        let s = r.tick(Some(&c));
        assert_ne!(s.flags & JointState::CLAMPED, 0);
        assert!(r.cycle.rejected_last());
        // the whole command is dropped: zero-order hold (then the hold ramp at the 3rd)
        assert!((39_600..=40_000).contains(&r.out[0].target_velocity));
        assert_eq!(r.out[1].target_velocity, -r.out[0].target_velocity);
        assert_eq!(s.cmd_cycle, 0);
    }
    assert_eq!(r.cycle.counters().rejected, 3);
    assert_eq!(r.cycle.following(), Following::Holding);
    let mut c = r.command(0.4);
    c.count = 2;
    r.tick(Some(&c));
    assert!(r.cycle.rejected_last(), "wrong count");
    let mut c = r.command(0.4);
    c.mode = 7;
    r.tick(Some(&c));
    assert!(r.cycle.rejected_last(), "unknown mode");
}

#[test]
fn velocity_and_position_limits_are_enforced() {
    let mut r = Rig::new(2, OperatingMode::Csv);
    r.enable();
    r.follow(5.0, 1);
    assert_eq!(r.cycle.applied_velocity()[0], 2.0);
    assert_ne!(r.last.flags & JointState::CLAMPED, 0);
    let clamped = r.cycle.counters().clamped_cycles;
    // drive up to the upper limit and stay inside
    r.follow(2.0, 800);
    for s in &r.last.position[..2] {
        assert!(*s <= 1.0 + 1e-5, "{s}");
        assert!(*s > 0.99);
    }
    assert!(r.cycle.counters().clamped_cycles > clamped);
    assert!(r.out[0].target_velocity.abs() <= 1);
    // moving back in is allowed
    r.follow(-1.0, 1);
    assert_eq!(r.cycle.applied_velocity()[0], -1.0);
    assert_eq!(r.last.flags & JointState::CLAMPED, 0);
}

#[test]
fn csp_integrates_and_follows_position_commands() {
    let mut r = Rig::new(2, OperatingMode::Csp);
    r.enable();
    assert!(r.out[..2].iter().all(|o| o.mode == 8));
    r.follow(0.5, 100);
    // 0.5 rad/s for 0.1 s
    assert!(
        (r.last.position[0] - 0.05).abs() < 1e-4,
        "{}",
        r.last.position[0]
    );
    assert_eq!(r.out[0].target_position, 5_000);
    assert_eq!(r.out[1].target_position, -5_000);
    // a position command: a jump is limited to max_velocity * dt
    let mut c = r.command(0.0);
    c.mode = JointCommand::POSITION;
    c.position[0] = 0.9;
    c.position[1] = 0.05;
    r.tick(Some(&c));
    assert_eq!(r.out[0].target_position, 5_000 + 200);
    assert_eq!(r.out[1].target_position, -5_000);
    assert_ne!(r.last.flags & JointState::CLAMPED, 0);
    // a NaN position is rejected in CSP
    let mut c = r.command(0.0);
    c.mode = JointCommand::POSITION;
    c.position[0] = f64::NAN;
    r.tick(Some(&c));
    assert!(r.cycle.rejected_last());
}

#[test]
fn bad_exchanges_keep_the_last_inputs_and_are_flagged() {
    let mut r = Rig::new(2, OperatingMode::Csv);
    r.enable();
    r.follow(0.5, 3);
    let before = r.last;
    r.k += 1;
    r.cycle.prepare(r.k, None, &mut r.out);
    let garbage = [AxisInputs {
        statusword: 0x0008,
        position_actual: 12345,
        ..Default::default()
    }; 2];
    let s = r.cycle.finish(r.k, 0, &garbage, ExchangeStatus::default());
    assert_ne!(s.flags & INPUTS_STALE, 0);
    assert_eq!(s.position[..2], before.position[..2]);
    assert_eq!(s.flags & (JointState::POWERED | JointState::FAULT), 0);
    assert_eq!(r.cycle.counters().bus_misses, 1);
}

#[test]
fn a_bus_lost_past_the_watchdog_is_a_fault() {
    let mut r = Rig::new(2, OperatingMode::Csv);
    r.enable();
    r.follow(0.1, 10);
    assert_eq!(r.cycle.stage_state(), StageState::Running);
    for k in 0..100 {
        r.bad_exchange();
        let expect = if k + 1 < 3 {
            StageState::Running
        } else if k + 1 < 100 {
            StageState::Degraded
        } else {
            StageState::Fault
        };
        assert_eq!(
            r.cycle.stage_state(),
            expect,
            "after {} bad exchanges",
            k + 1
        );
    }
    assert!(r.cycle.bus_lost());
    assert_ne!(r.last.flags & BUS_LOST, 0);
    assert_eq!(r.last.statusword[0], 0, "unknown while lost");
    assert_eq!(
        r.last.flags & (JointState::ENABLED | JointState::POWERED),
        0
    );
    assert_eq!(r.cycle.drive_state(0), DriveState::Unknown);
    assert_eq!(r.cycle.counters().bus_lost, 1);
    // One good exchange: the bus is back (the drives' own state decides from here).
    r.follow(0.1, 1);
    assert!(!r.cycle.bus_lost());
}

#[test]
fn after_a_bus_loss_the_drives_stay_disabled_until_permitted() {
    let mut r = Rig::new(2, OperatingMode::Csv);
    r.enable();
    r.follow(0.1, 10);
    for _ in 0..100 {
        r.bad_exchange();
    }
    assert!(r.cycle.bus_lost() && r.cycle.enable_inhibited());
    // the bus is back: the drives are taken to Switch on disabled and kept there
    for _ in 0..200 {
        let c = r.command(0.1);
        let s = r.tick(Some(&c));
        assert_eq!(s.flags & JointState::ENABLED, 0);
    }
    assert_ne!(r.last.flags & ENABLE_INHIBITED, 0);
    assert_eq!(r.cycle.drive_state(0), DriveState::SwitchOnDisabled);
    assert_eq!(r.cycle.stage_state(), StageState::Degraded);
    // a drive that faulted meanwhile: still Degraded (the power-on resets it), flagged
    r.bus.inputs[1].statusword = 0x0218;
    let s = r.tick(None);
    assert_ne!(s.flags & JointState::FAULT, 0);
    assert_eq!(r.cycle.stage_state(), StageState::Degraded);
    r.bus.inputs[1].statusword = 0x0250;
    r.tick(None);
    assert!(
        r.out[..2]
            .iter()
            .all(|o| o.controlword == controlword::DISABLE_VOLTAGE && o.target_velocity == 0)
    );
    r.cycle.permit_enable();
    r.follow(0.1, 10);
    assert_ne!(r.last.flags & JointState::ENABLED, 0);
    assert_eq!(r.last.flags & ENABLE_INHIBITED, 0);
    assert_eq!(r.cycle.stage_state(), StageState::Running);
}

#[test]
fn bus_lost_is_a_time_not_a_count() {
    let mut c = config(1, OperatingMode::Csv);
    c.bus_lost_ns = 50_000_000;
    let mut cycle = Cycle::new(&c).expect("cycle");
    let mut out = [AxisOutputs::default(); 1];
    cycle.prepare(1, None, &mut out);
    cycle.finish(
        1,
        1_000_000_000,
        &[AxisInputs::default()],
        ExchangeStatus::good(true),
    );
    // two bad exchanges 49 ms and 50 ms later
    cycle.prepare(2, None, &mut out);
    cycle.finish(2, 1_049_000_000, &[], ExchangeStatus::default());
    assert!(!cycle.bus_lost());
    cycle.prepare(3, None, &mut out);
    cycle.finish(3, 1_050_000_000, &[], ExchangeStatus::default());
    assert!(cycle.bus_lost());
}

#[test]
fn cst_closes_the_velocity_loop_with_a_torque() {
    let mut r = Rig::new(1, OperatingMode::Cst);
    r.enable();
    assert_eq!(r.out[0].mode, 10);
    r.follow(0.2, 1);
    // v = 0: torque = gain 100 * 0.2 = 20 (0.1 %)
    assert_eq!(r.out[0].target_torque, 20);
    r.follow(0.2, 300);
    let v = r.last.velocity[0];
    assert!((v - 0.2).abs() < 0.02, "{v}");
    r.follow(100.0, 1);
    assert!(r.out[0].target_torque <= 500, "clamped to max_permille");
    // a cst cycle without a torque loop is refused
    let mut c = config(2, OperatingMode::Cst);
    c.torque[1] = None;
    assert!(Cycle::new(&c).is_err());
}

#[test]
fn a_faulted_drive_reports_fault_and_gets_zero_velocity() {
    let mut r = Rig::new(2, OperatingMode::Csv);
    r.enable();
    r.follow(0.5, 3);
    r.bus.inputs[1].statusword = 0x0218; // fault
    let c = r.command(0.5);
    r.tick(Some(&c));
    let c = r.command(0.5);
    let s = r.tick(Some(&c));
    assert_ne!(s.flags & JointState::FAULT, 0);
    assert_eq!(s.flags & JointState::ENABLED, 0);
    assert_eq!(r.cycle.stage_state(), StageState::Fault);
    assert_eq!(r.out[1].target_velocity, 0);
    assert_eq!(r.out[1].controlword, controlword::DISABLE_VOLTAGE);
    assert_eq!(r.out[0].target_velocity, 50_000);
}

#[test]
fn rejects_bad_parameters() {
    let mut c = config(2, OperatingMode::Csv);
    c.scaling.pop();
    assert!(Cycle::new(&c).is_err());
    let mut c = config(2, OperatingMode::Csv);
    c.limits[0].max_velocity = f64::NAN;
    assert!(Cycle::new(&c).is_err());
    assert!(Cycle::new(&config(0, OperatingMode::Csv)).is_err());
    assert!(Cycle::new(&config(17, OperatingMode::Csv)).is_err());
}
