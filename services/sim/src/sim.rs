//! [`Sim`]: one exchange of process data = one 1 ms physics step of drives, robot, band and
//! tactile module. No clock of its own: the same seed and the same requests give the same
//! bits.

use nalgebra::{Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use touchplan_ipc::{
    CanFrame, DriveGuard, DriveOutputs, MAX_JOINTS, PowerCommand, ProcessDataIn, ProcessDataOut,
    RelayState, SimControl,
};
use touchplan_kinematics::{Chain, JointVector, LinkRef};
use touchplan_tactile::{Load, SensorModel, WireFormat};

use crate::band::{Band, BandContact};
use crate::config::SimConfig;
use crate::drive::{Drive, DriveParams};
use crate::relay::Relay;

/// Physics step per exchange (s).
pub const DT: f64 = 1e-3;

/// Errors of [`Sim::new`] and [`Sim::control`].
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SimError {
    /// A drive's joint is not in the chain.
    #[error("drive {0}: joint not in the chain")]
    UnknownJoint(usize),
    /// The SimControl operation code is unknown.
    #[error("unknown SimControl op {0}")]
    UnknownOp(u32),
    /// A SimControl target does not exist.
    #[error("SimControl op {op}: target {target} does not exist")]
    BadTarget {
        /// The op.
        op: u32,
        /// The target.
        target: u32,
    },
    /// A SimControl value is not finite or out of range.
    #[error("SimControl op {0}: value not finite or out of range")]
    BadValue(u32),
}

/// Most CAN frames of one exchange: two per tactile module.
pub const MAX_BURST: usize = 2 * touchplan_ipc::MAX_CONTACTS;

/// The CAN frames of one exchange: none, or each module's two frames minus dropped ones, module
/// by module.
#[derive(Clone, Copy, Debug, Default)]
pub struct CanBurst {
    frames: [CanFrame; MAX_BURST],
    len: usize,
    /// Both frames of the first module's reading were produced and none was dropped.
    complete: bool,
}

impl CanBurst {
    /// The frames to send, in order.
    pub fn frames(&self) -> &[CanFrame] {
        &self.frames[..self.len]
    }

    /// No frame this exchange.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Both frames of the first module's reading (none dropped), frame A first.
    pub fn pair(&self) -> Option<[CanFrame; 2]> {
        self.complete.then_some([self.frames[0], self.frames[1]])
    }

    fn push(&mut self, f: CanFrame) {
        if self.len < MAX_BURST {
            self.frames[self.len] = f;
            self.len += 1;
        }
    }
}

/// Counters of the simulated CAN side.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CanStats {
    /// Readings synthesized.
    pub readings: u64,
    /// Frames sent.
    pub sent: u64,
    /// Frames dropped by fault injection.
    pub dropped: u64,
    /// Frames corrupted by fault injection.
    pub corrupted: u64,
    /// Readings not produced because the stall was on.
    pub stalled: u64,
    /// Readings that failed to synthesize or encode (non-finite pose or load).
    pub errors: u64,
}

/// An external force on the cover set by SimControl COVER_FORCE (module frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoverForce {
    /// Force (N).
    pub force: Vector3<f64>,
    /// Point of application (m).
    pub point: Vector3<f64>,
}

/// One tactile module of the scene: its cover, its band, what it measures.
#[derive(Clone, Debug)]
struct ModuleSim {
    cover: LinkRef,
    band: Band,
    cover_force: Option<CoverForce>,
    load: Load,
    orientation: Rotation3<f64>,
    sensor: SensorModel,
    wire: WireFormat,
    counter: u8,
}

/// The simulator: drives, robot, bands, tactile modules, relay, fault injection.
#[derive(Clone, Debug)]
pub struct Sim {
    chain: Chain,
    drives: [Drive; MAX_JOINTS],
    joint_of: [usize; MAX_JOINTS],
    count: usize,
    q: JointVector,
    relay: Relay,
    modules: Vec<ModuleSim>,
    tactile_enabled: bool,
    tactile_period: u64,
    noise_rng: ChaCha8Rng,
    fault_rng: ChaCha8Rng,
    can_drop: f64,
    can_corrupt: f64,
    can_stall: bool,
    exchanges: u64,
    last_exchange_ns: Option<u64>,
    // the relay's clock, when it is not the exchanges' (lockstep)
    relay_now_ns: Option<u64>,
    can_stats: CanStats,
    /// Exchanges still to lose (`SimControl::EXCHANGE_STALL`).
    exchange_stall: u64,
    /// The outputs the drives hold: the last request that arrived.
    last_out: ProcessDataOut,
    guard: DriveGuard,
    /// Per drive, the CSP target of the previous request while the drive was enabled.
    prev_target: [Option<i32>; MAX_JOINTS],
}

impl Sim {
    /// A simulator from a loaded configuration; `seed` seeds every random draw
    /// (`ChaCha8Rng::seed_from_u64(seed)` for the sensor noise, stream 1 of the same seed for
    /// CAN faults).
    pub fn new(config: &SimConfig, seed: u64) -> Result<Self, SimError> {
        let chain = config.chain.clone();
        let q0 = match &config.file.initial_q {
            Some(q) => {
                let mut v = JointVector::zeros();
                for (i, &x) in q.iter().enumerate().take(MAX_JOINTS) {
                    v[i] = x;
                }
                v
            }
            None => chain.mid_configuration(),
        };
        let dynamics = config.file.drive;
        let mut joint_of = [0usize; MAX_JOINTS];
        let placeholder = DriveParams {
            counts_per_unit: 1.0,
            sign: 1.0,
            offset: 0.0,
            tau_s: 0.0,
            lower: 0.0,
            upper: 0.0,
            max_velocity: 0.0,
            quick_stop_decel: 1.0,
            watchdog_ns: 0,
            velocity_window: 0.0,
            position_window: 0.0,
        };
        let mut drives = [Drive::new(placeholder, 0.0, DT); MAX_JOINTS];
        for (i, d) in config.drives.iter().enumerate().take(MAX_JOINTS) {
            let j = chain
                .joint_index(&d.joint)
                .ok_or(SimError::UnknownJoint(i))?;
            let joint = &chain.joints()[j];
            joint_of[i] = j;
            let params = DriveParams {
                counts_per_unit: d.counts_per_unit,
                sign: f64::from(d.sign),
                offset: d.offset,
                tau_s: dynamics.tau_ms * 1e-3,
                lower: joint.lower,
                upper: joint.upper,
                max_velocity: joint.max_velocity,
                quick_stop_decel: dynamics.quick_stop_decel,
                watchdog_ns: (d.sm_watchdog_ms * 1e6) as u64,
                velocity_window: dynamics.velocity_window,
                position_window: dynamics.position_window,
            };
            drives[i] = Drive::new(params, q0[j], DT);
        }
        let count = config.drives.len().min(MAX_JOINTS);
        for &i in &config.file.faults.drive_fault {
            if i < count {
                drives[i].inject_fault();
            }
        }
        let mut modules = Vec::with_capacity(1 + config.scene.contacts.len());
        let pairs = std::iter::once((&config.module, &config.scene.band, &config.scene.cover))
            .chain(
                config
                    .extra_modules
                    .iter()
                    .zip(&config.scene.contacts)
                    .map(|(m, c)| (m, &c.band, &c.cover)),
            );
        for (module, band, shape) in pairs {
            let cover = chain
                .link(&shape.link)
                .ok_or(SimError::UnknownJoint(usize::MAX))?;
            let mut sensor = SensorModel::new(module);
            if let Some(n) = config.file.tactile.noise_std_n {
                sensor = sensor.with_noise_std(n);
            }
            modules.push(ModuleSim {
                cover,
                band: Band::new(band, shape),
                cover_force: None,
                load: Load::none(),
                orientation: Rotation3::identity(),
                sensor,
                wire: module.wire_format(),
                counter: 0,
            });
        }
        let mut fault_rng = ChaCha8Rng::seed_from_u64(seed);
        fault_rng.set_stream(1);
        let mut sim = Self {
            drives,
            joint_of,
            count,
            q: q0,
            relay: Relay::new(&config.file.power),
            modules,
            tactile_enabled: config.file.tactile.enabled,
            tactile_period: u64::from(config.file.tactile.period_exchanges),
            noise_rng: ChaCha8Rng::seed_from_u64(seed),
            fault_rng,
            can_drop: config.file.faults.can_drop,
            can_corrupt: config.file.faults.can_corrupt,
            can_stall: config.file.faults.can_stall,
            exchanges: 0,
            last_exchange_ns: None,
            relay_now_ns: None,
            can_stats: CanStats::default(),
            exchange_stall: 0,
            last_out: ProcessDataOut::default(),
            guard: DriveGuard::default(),
            prev_target: [None; MAX_JOINTS],
            chain,
        };
        sim.guard.count = count as u32;
        for (m, d) in sim.guard.max_velocity.iter_mut().zip(&sim.drives[..count]) {
            *m = d.params().max_velocity;
        }
        for (d, &j) in sim.drives[..count].iter().zip(&joint_of) {
            sim.q[j] = d.position();
        }
        sim.update_scene();
        Ok(sim)
    }

    /// Number of drives.
    pub fn drive_count(&self) -> usize {
        self.count
    }

    /// Drive `i` (bus order).
    pub fn drive(&self, i: usize) -> Option<&Drive> {
        self.drives[..self.count].get(i)
    }

    /// The robot model.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The true joint positions in chain order (not quantized).
    pub fn joint_positions(&self) -> &JointVector {
        &self.q
    }

    /// The band's force on the cover in the world frame (N); zero without contact.
    pub fn contact_force(&self) -> Vector3<f64> {
        self.modules[0].band.contact().force_world
    }

    /// The band's contact of the last step.
    pub fn band_contact(&self) -> &BandContact {
        self.modules[0].band.contact()
    }

    /// The whole external load on the cover (band + COVER_FORCE), module frame, as given to
    /// the sensor model.
    pub fn cover_load(&self) -> &Load {
        &self.modules[0].load
    }

    /// The module frame's orientation (module -> world) of the last step.
    pub fn module_orientation(&self) -> &Rotation3<f64> {
        &self.modules[0].orientation
    }

    /// Number of tactile modules (covers with their bands).
    pub fn module_count(&self) -> usize {
        self.modules.len()
    }

    /// The contact of module `module`'s band in the last step (`None`: no such module).
    pub fn band_contact_of(&self, module: usize) -> Option<&BandContact> {
        self.modules.get(module).map(|m| m.band.contact())
    }

    /// The whole external load on module `module`'s cover, module frame.
    pub fn cover_load_of(&self, module: usize) -> Option<&Load> {
        self.modules.get(module).map(|m| &m.load)
    }

    /// The whole external force on module `module`'s cover (band + COVER_FORCE), world frame
    /// (N); zero for a module that does not exist.
    pub fn cover_force_world(&self, module: usize) -> Vector3<f64> {
        self.modules
            .get(module)
            .map_or(Vector3::zeros(), |m| m.orientation * m.load.force)
    }

    /// CAN counters.
    pub fn can_stats(&self) -> &CanStats {
        &self.can_stats
    }

    /// Exchanges done.
    pub fn exchanges(&self) -> u64 {
        self.exchanges
    }

    /// The relay is energized.
    pub fn powered(&self) -> bool {
        self.relay.energized()
    }

    /// A power command received at `now_ns`; true if the relay changed.
    pub fn power_command(&mut self, cmd: &PowerCommand, now_ns: u64) -> bool {
        self.relay.command(cmd, now_ns)
    }

    /// The relay's dead-man check at `now_ns` (call it on a timer too); true if it dropped.
    pub fn poll_relay(&mut self, now_ns: u64) -> bool {
        self.relay.check(now_ns)
    }

    /// The relay's state (header left to the publisher).
    pub fn relay_state(&self) -> RelayState {
        self.relay.state()
    }

    /// Applies a SimControl command. Bad commands change nothing.
    pub fn control(&mut self, c: &SimControl) -> Result<(), SimError> {
        let finite = c.value.iter().all(|v| v.is_finite());
        match c.op {
            SimControl::COVER_FORCE => {
                if c.target as usize >= self.modules.len() {
                    return Err(SimError::BadTarget {
                        op: c.op,
                        target: c.target,
                    });
                }
                if !finite {
                    return Err(SimError::BadValue(c.op));
                }
                self.modules[c.target as usize].cover_force = Some(CoverForce {
                    force: Vector3::new(c.value[0], c.value[1], c.value[2]),
                    point: Vector3::new(c.value[3], c.value[4], c.value[5]),
                });
            }
            SimControl::CLEAR_COVER_FORCE => {
                for m in &mut self.modules {
                    m.cover_force = None;
                }
            }
            SimControl::CAN_DROP | SimControl::CAN_CORRUPT => {
                let p = c.value[0];
                if !(0.0..=1.0).contains(&p) {
                    return Err(SimError::BadValue(c.op));
                }
                if c.op == SimControl::CAN_DROP {
                    self.can_drop = p;
                } else {
                    self.can_corrupt = p;
                }
            }
            SimControl::CAN_STALL => self.can_stall = c.value[0] != 0.0,
            SimControl::DRIVE_FAULT => {
                let i = c.target as usize;
                if i >= self.count {
                    return Err(SimError::BadTarget {
                        op: c.op,
                        target: c.target,
                    });
                }
                self.drives[i].inject_fault();
            }
            SimControl::CLEAR_FAULTS => {
                self.can_drop = 0.0;
                self.can_corrupt = 0.0;
                self.can_stall = false;
                self.exchange_stall = 0;
                for d in &mut self.drives[..self.count] {
                    d.clear_fault();
                    d.set_encoder_offset(0.0);
                }
            }
            SimControl::EXCHANGE_STALL => {
                let n = c.value[0];
                if !(n.is_finite() && (1.0..=60_000.0).contains(&n) && n.fract() == 0.0) {
                    return Err(SimError::BadValue(c.op));
                }
                self.exchange_stall = n as u64;
            }
            SimControl::ENCODER_OFFSET => {
                let i = c.target as usize;
                if i >= self.count {
                    return Err(SimError::BadTarget {
                        op: c.op,
                        target: c.target,
                    });
                }
                if !c.value[0].is_finite() {
                    return Err(SimError::BadValue(c.op));
                }
                self.drives[i].set_encoder_offset(c.value[0]);
            }
            SimControl::OBSTACLE => {
                // target: the module whose band; past the last module: every band
                let on = c.value[0] != 0.0;
                match self.modules.get_mut(c.target as usize) {
                    Some(m) => m.band.set_enabled(on),
                    None => {
                        for m in &mut self.modules {
                            m.band.set_enabled(on);
                        }
                    }
                }
            }
            op => return Err(SimError::UnknownOp(op)),
        }
        Ok(())
    }

    /// One exchange at `now_ns` (CLOCK_MONOTONIC, used only for the watchdog and the relay):
    /// the drives take `out`, the world advances [`DT`], and the answer is returned with the
    /// module's frames when a reading falls due. Allocates nothing.
    pub fn step(&mut self, out: &ProcessDataOut, now_ns: u64) -> (ProcessDataIn, CanBurst) {
        self.advance(out, now_ns, true)
    }

    /// One exchange as the bus delivers it: normally [`Sim::step`]; while an
    /// `EXCHANGE_STALL` lasts the request is lost (`None`): the drives keep the outputs of the
    /// last request that arrived, their process-data watchdog runs on, the world still advances
    /// [`DT`] and the tactile module (on CAN, not EtherCAT) still sends. Allocates nothing.
    pub fn exchange(
        &mut self,
        out: &ProcessDataOut,
        now_ns: u64,
    ) -> (Option<ProcessDataIn>, CanBurst) {
        if self.exchange_stall > 0 {
            self.exchange_stall -= 1;
            self.guard.lost += 1;
            let held = self.last_out;
            let (_, burst) = self.advance(&held, now_ns, false);
            return (None, burst);
        }
        let (pd, burst) = self.advance(out, now_ns, true);
        (Some(pd), burst)
    }

    /// The drive guard: the drive-side check of every request taken (see [`DriveGuard`]).
    pub fn guard(&self) -> &DriveGuard {
        &self.guard
    }

    /// Checks one arrived request as a drive would see it (the counts of [`DriveGuard`]).
    fn check(&mut self, out: &ProcessDataOut, powered: bool) {
        let requested = (out.count as usize).min(self.count);
        for i in 0..requested {
            let o = &out.drives[i];
            let p = *self.drives[i].params();
            // One count of rounding on either side is the scaling's, not a violation.
            let v = p.velocity_of(f64::from(o.target_velocity)).abs();
            let count = 1.0 / p.counts_per_unit;
            if v > p.max_velocity * (1.0 + 1e-9) + count {
                self.guard.over_velocity += 1;
            }
            if powered {
                self.guard.peak_velocity[i] = self.guard.peak_velocity[i].max(v);
            }
            let enabled = self.drives[i].state() == crate::drive::State::OperationEnabled;
            if o.mode == crate::drive::mode::CSP && enabled {
                let x = p.position_of(f64::from(o.target_position));
                if x < p.lower - count || x > p.upper + count {
                    self.guard.outside_range += 1;
                }
                if let Some(prev) = self.prev_target[i] {
                    let dx = (f64::from(o.target_position) - f64::from(prev)).abs() * count;
                    if dx > p.max_velocity * DT + 2.0 * count {
                        self.guard.position_jumps += 1;
                    }
                }
                self.prev_target[i] = Some(o.target_position);
            } else {
                self.prev_target[i] = None;
            }
        }
    }

    /// The power relay's dead-man runs on `now_ns` (the host's clock) in the exchanges that
    /// follow, instead of their own time: in lockstep an exchange's time is the tick's virtual
    /// time, while the supervisor's refreshes are stamped on the host's clock.
    pub fn set_relay_time(&mut self, now_ns: u64) {
        self.relay_now_ns = Some(now_ns);
    }

    fn advance(
        &mut self,
        out: &ProcessDataOut,
        now_ns: u64,
        arrived: bool,
    ) -> (ProcessDataIn, CanBurst) {
        self.relay.check(self.relay_now_ns.unwrap_or(now_ns));
        let powered = self.relay.energized();
        if let Some(last) = self.last_exchange_ns {
            let gap = now_ns.saturating_sub(last);
            for d in &mut self.drives[..self.count] {
                let wd = d.params().watchdog_ns;
                if wd > 0 && gap > wd {
                    d.watchdog_expired();
                }
            }
        }
        self.guard.exchanges += 1;
        self.guard.header.cycle = out.header.cycle;
        if arrived {
            self.last_exchange_ns = Some(now_ns);
            self.check(out, powered);
            self.last_out = *out;
        }

        let mut pd = ProcessDataIn {
            count: self.count as u32,
            working_counter: (3 * self.count) as u16,
            flags: if powered { ProcessDataIn::POWERED } else { 0 },
            ..ProcessDataIn::default()
        };
        pd.header.cycle = out.header.cycle;
        pd.header.t_cycle_ns = out.header.t_cycle_ns;
        let requested = (out.count as usize).min(MAX_JOINTS);
        for i in 0..self.count {
            // A drive without outputs in this request sees controlword 0 (disable voltage).
            let o = if i < requested {
                out.drives[i]
            } else {
                DriveOutputs::default()
            };
            pd.drives[i] = self.drives[i].step(&o, powered);
            self.q[self.joint_of[i]] = self.drives[i].position();
        }
        self.update_scene();

        let mut burst = CanBurst::default();
        if self.tactile_enabled && self.exchanges.is_multiple_of(self.tactile_period) {
            self.tactile(out, &mut burst);
        }
        self.exchanges += 1;
        (pd, burst)
    }

    /// Kinematics and the bands at the current q.
    fn update_scene(&mut self) {
        let frames = self.chain.forward(&self.q);
        for m in &mut self.modules {
            let pose = frames.isometry(&m.cover);
            m.orientation = pose.rotation.to_rotation_matrix();
            let c = *m.band.step(&pose, DT);
            let mut force = Vector3::zeros();
            let mut couple = Vector3::zeros();
            if c.active {
                force += c.force_module;
                couple += c.point_module.cross(&c.force_module);
            }
            if let Some(f) = m.cover_force {
                force += f.force;
                couple += f.point.cross(&f.force);
            }
            m.load = Load {
                force,
                point: Vector3::zeros(),
                couple,
            };
        }
    }

    /// One reading of every module.
    fn tactile(&mut self, out: &ProcessDataOut, burst: &mut CanBurst) {
        for i in 0..self.modules.len() {
            self.module_reading(i, out, burst);
        }
    }

    /// One reading of module `i`: synthesize, encode, inject CAN faults.
    fn module_reading(&mut self, i: usize, out: &ProcessDataOut, burst: &mut CanBurst) {
        let m = &mut self.modules[i];
        let counter = m.counter;
        m.counter = m.counter.wrapping_add(1);
        if self.can_stall {
            self.can_stats.stalled += 1;
            return;
        }
        let frames = match m
            .sensor
            .synthesize(&m.load, &m.orientation, counter, &mut self.noise_rng)
            .ok()
            .and_then(|r| m.wire.encode_reading(&r).ok())
        {
            Some(f) => f,
            None => {
                self.can_stats.errors += 1;
                return;
            }
        };
        self.can_stats.readings += 1;
        let mut complete = true;
        for raw in &frames {
            if self.can_drop > 0.0 && self.fault_rng.random::<f64>() < self.can_drop {
                self.can_stats.dropped += 1;
                complete = false;
                continue;
            }
            let mut f = CanFrame {
                id: raw.id,
                flags: if raw.extended { CanFrame::EXTENDED } else { 0 },
                len: raw.len,
                ..CanFrame::default()
            };
            f.header.cycle = out.header.cycle;
            f.header.t_cycle_ns = out.header.t_cycle_ns;
            let n = usize::from(raw.len).min(f.data.len());
            f.data[..n].copy_from_slice(&raw.data[..n]);
            if n > 0 && self.can_corrupt > 0.0 && self.fault_rng.random::<f64>() < self.can_corrupt
            {
                let at = self.fault_rng.random_range(0..n);
                let flip = self.fault_rng.random_range(1..=255u8);
                f.data[at] ^= flip;
                self.can_stats.corrupted += 1;
            }
            burst.push(f);
            self.can_stats.sent += 1;
        }
        if i == 0 {
            burst.complete = complete;
        }
    }
}
