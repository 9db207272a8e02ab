//! The tactile stage's logic, without processes: [`TactileStage`] implements [`CycleStep`] for
//! one module. A step with a frame decodes it and, when it completes a reading, gives the
//! [`TactileSample`] (the wrench on the cover, eqs. (1)-(5), gravity-compensated with the
//! module link's orientation from the newest joint state); a step without a frame is the
//! runner's periodic look at the age of the newest reading: a STALE sample when it is older
//! than the module's `max_age` (then again every `max_age`), and the health changes to log.
//!
//! The binary (`services/tactile/src/main.rs`) feeds it every frame of a wake, then one step
//! without a frame ([`crate::ports`]); the in-process runs feed it the sim's frames.
//!
//! Bad frames are counted by the decoder and dropped: they never become a force. A joint state
//! older than the stage's `js_max_age_ns` (by its `t_produced_ns`) is not used: the sample is
//! ORIENTATION_STALE (identity orientation, no gravity compensation).

use crate::{Decoder, Module, RawFrame, WrenchEstimator};
use nalgebra::{Rotation3, UnitQuaternion};
use touchplan_ipc::{CanFrame, JointState, TactileSample};
use touchplan_kinematics::{Chain, JointVector, LinkRef};
use touchplan_runtime::cycle::{CycleStep, CycleTime};

/// The [`RawFrame`] of a frame from the sim bus (a `CanFrame` sample).
pub fn raw_frame(f: &CanFrame) -> RawFrame {
    let mut raw = RawFrame::data_frame(f.id, &[]);
    raw.len = f.len.min(64);
    raw.data = f.data;
    raw.extended = f.flags & CanFrame::EXTENDED != 0;
    raw.remote = f.flags & CanFrame::RTR != 0;
    raw.error = f.flags & CanFrame::ERROR != 0;
    raw.fd = f.flags & CanFrame::FD != 0;
    raw
}

/// What one tactile step reads.
#[derive(Clone, Copy, Debug, Default)]
pub struct TactileInputs {
    /// A joint state that came since the last step (the newest is kept for the orientation).
    pub joint_state: Option<JointState>,
    /// A frame of the module; `None`: the staleness check.
    pub frame: Option<RawFrame>,
}

/// A change of the data's health (for the runner to log and to set the stage's state).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Health {
    /// No complete reading for longer than `max_age`: the newest is this old (ns).
    Stale {
        /// Age of the newest reading, ns.
        age_ns: u64,
    },
    /// Readings arrive (the first, or again after [`Health::Stale`]).
    Fresh {
        /// It was stale before.
        was_stale: bool,
    },
}

/// What one tactile step writes.
#[derive(Clone, Copy, Debug, Default)]
pub struct TactileOutputs {
    /// The sample of a reading the frame completed (header `cycle`/`t_cycle_ns` of the joint
    /// state used; `seq`/`t_produced_ns` are the publisher's).
    pub sample: Option<TactileSample>,
    /// A STALE sample (no wrench, only the flag and the bad-frame count).
    pub stale: Option<TactileSample>,
    /// The health changed.
    pub health: Option<Health>,
}

/// One module's decoding, wrench and staleness.
pub struct TactileStage {
    decoder: Decoder,
    estimator: WrenchEstimator,
    chain: Chain,
    link: LinkRef,
    q: JointVector,
    module_id: u32,
    js_max_age_ns: u64,
    max_age_ns: u64,
    last_js: Option<JointState>,
    last_reading_ns: u64,
    stale_reported: bool,
    next_stale_ns: u64,
    running: bool,
}

impl TactileStage {
    /// The stage of `module` (id `module_id` in the samples) on link `link` of `chain`, started
    /// at `start_ns` (the age of "no reading yet" counts from there); a joint state older than
    /// `js_max_age_ns` is not used for gravity compensation.
    pub fn new(
        module: &Module,
        module_id: u32,
        chain: Chain,
        link: LinkRef,
        js_max_age_ns: u64,
        start_ns: u64,
    ) -> Self {
        Self {
            decoder: Decoder::new(module.wire_format()),
            estimator: WrenchEstimator::new(module),
            chain,
            link,
            q: JointVector::zeros(),
            module_id,
            js_max_age_ns,
            max_age_ns: module.max_age().as_nanos() as u64,
            last_js: None,
            last_reading_ns: start_ns,
            stale_reported: false,
            next_stale_ns: 0,
            running: false,
        }
    }

    /// The decoder (its counters).
    pub fn decoder(&self) -> &Decoder {
        &self.decoder
    }

    /// When the runner should look again without a frame (the staleness check), ns.
    pub fn deadline(&self) -> u64 {
        if self.stale_reported {
            self.next_stale_ns
        } else {
            self.last_reading_ns + self.max_age_ns
        }
    }

    /// One frame at `now_ns`: a sample when it completes a good reading.
    fn on_frame(&mut self, raw: &RawFrame, now_ns: u64) -> Option<TactileSample> {
        let reading = self.decoder.push(raw).ok().flatten()?;
        let mut s = TactileSample {
            module: self.module_id,
            reading_counter: u32::from(reading.counter),
            ..Default::default()
        };
        let (orientation, fresh) = match &self.last_js {
            Some(js) if now_ns.saturating_sub(js.header.t_produced_ns) <= self.js_max_age_ns => {
                let n = (js.count as usize).min(self.chain.dof());
                for i in 0..n {
                    self.q[i] = js.position[i];
                }
                s.header.cycle = js.header.cycle;
                s.header.t_cycle_ns = js.header.t_cycle_ns;
                (
                    self.chain.forward(&self.q).isometry(&self.link).rotation,
                    true,
                )
            }
            _ => (UnitQuaternion::identity(), false),
        };
        let rot: Rotation3<f64> = orientation.to_rotation_matrix();
        let w = self.estimator.estimate(&reading, &rot).ok()?;
        s.flags = TactileSample::VALID
            | if fresh {
                TactileSample::GRAVITY_COMPENSATED
            } else {
                TactileSample::ORIENTATION_STALE
            };
        let sat = u32::from(w.saturated_high | w.saturated_low);
        if sat != 0 {
            s.flags |= TactileSample::SATURATED;
        }
        if w.contact_point_resolved {
            s.flags |= TactileSample::CONTACT_POINT_VALID;
        }
        s.saturated_mask = sat;
        s.bad_frames = self.decoder.stats().dropped();
        s.sensor_forces = w.sensor_forces;
        s.force = w.force.into();
        s.torque = w.torque.into();
        s.line_point = w.line_point.map_or([0.0; 3], Into::into);
        s.contact_point = w.contact_point.into();
        s.force_world = (orientation * w.force).into();
        s.orientation = [orientation.i, orientation.j, orientation.k, orientation.w];
        self.last_reading_ns = now_ns;
        Some(s)
    }

    /// The staleness check at `now_ns`.
    fn check_age(&mut self, now_ns: u64, out: &mut TactileOutputs) {
        let age_ns = now_ns.saturating_sub(self.last_reading_ns);
        if age_ns > self.max_age_ns {
            if !self.stale_reported {
                self.stale_reported = true;
                self.running = false;
                out.health = Some(Health::Stale { age_ns });
            }
            if now_ns >= self.next_stale_ns {
                out.stale = Some(TactileSample {
                    module: self.module_id,
                    flags: TactileSample::STALE,
                    bad_frames: self.decoder.stats().dropped(),
                    ..Default::default()
                });
                self.next_stale_ns = now_ns + self.max_age_ns;
            }
        } else if self.decoder.stats().readings > 0 && !self.running {
            out.health = Some(Health::Fresh {
                was_stale: self.stale_reported,
            });
            self.stale_reported = false;
            self.running = true;
        }
    }
}

impl CycleStep for TactileStage {
    type Inputs = TactileInputs;
    type Outputs = TactileOutputs;

    fn step(&mut self, now: CycleTime, inputs: &TactileInputs, out: &mut TactileOutputs) {
        out.sample = None;
        out.stale = None;
        out.health = None;
        if let Some(js) = inputs.joint_state {
            self.last_js = Some(js);
        }
        match &inputs.frame {
            Some(raw) => out.sample = self.on_frame(raw, now.t_ns),
            None => self.check_age(now.t_ns, out),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Load, SensorModel};
    use rand::SeedableRng;
    use std::path::Path;

    const MS: u64 = 1_000_000;

    fn setup() -> (Module, TactileStage) {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let module = Module::load(&root.join("config/tactile/link4.toml")).expect("module");
        let chain =
            Chain::from_urdf_file(&root.join("config/robot/crops9.urdf"), "base_link", "tool0")
                .expect("model");
        let link = chain.link(&module.config().frame).expect("frame");
        let stage = TactileStage::new(&module, 2, chain, link, 20 * MS, 0);
        (module, stage)
    }

    /// The two frames of a reading of `load` with the module level (identity orientation).
    fn frames(module: &Module, load: &Load, counter: u8) -> [RawFrame; 2] {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(u64::from(counter));
        let reading = SensorModel::new(module)
            .synthesize(load, &Rotation3::identity(), counter, &mut rng)
            .expect("reading");
        module
            .wire_format()
            .encode_reading(&reading)
            .expect("frames")
    }

    fn step(
        s: &mut TactileStage,
        t: u64,
        js: Option<JointState>,
        f: Option<RawFrame>,
    ) -> TactileOutputs {
        let mut out = TactileOutputs::default();
        let inputs = TactileInputs {
            joint_state: js,
            frame: f,
        };
        s.step(CycleTime::new(0, t), &inputs, &mut out);
        out
    }

    #[test]
    fn a_reading_without_a_joint_state_is_orientation_stale_and_the_load_is_recovered() {
        let (module, mut s) = setup();
        let load = Load::force_at([0.0, -4.0, 0.0].into(), [0.03, 0.05, 0.0].into());
        let [a, b] = frames(&module, &load, 0);
        assert!(
            step(&mut s, MS, None, Some(a)).sample.is_none(),
            "half a reading"
        );
        let out = step(&mut s, MS, None, Some(b));
        let sample = out.sample.expect("a sample");
        assert_eq!(sample.module, 2);
        assert_ne!(sample.flags & TactileSample::VALID, 0);
        assert_ne!(sample.flags & TactileSample::ORIENTATION_STALE, 0);
        assert_eq!(sample.flags & TactileSample::GRAVITY_COMPENSATED, 0);
        // identity orientation: the force in the module frame is the load's (the SensorModel
        // is the independent direction: load -> sensor forces -> counts)
        let f = nalgebra::Vector3::from(sample.force);
        assert!((f - load.force).norm() < 0.2, "{f:?}");
        assert_eq!(sample.orientation, [0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn a_fresh_joint_state_gives_its_cycle_and_gravity_compensation_an_old_one_does_not() {
        let (module, mut s) = setup();
        let load = Load::force_at([0.0, -4.0, 0.0].into(), [0.03, 0.05, 0.0].into());
        let mut js = JointState {
            count: 9,
            ..Default::default()
        };
        js.header.cycle = 42;
        js.header.t_cycle_ns = 42 * MS;
        js.header.t_produced_ns = 42 * MS;
        let [a, b] = frames(&module, &load, 0);
        step(&mut s, 43 * MS, Some(js), Some(a));
        let sample = step(&mut s, 43 * MS, None, Some(b)).sample.expect("sample");
        assert_eq!(sample.header.cycle, 42);
        assert_eq!(sample.header.t_cycle_ns, 42 * MS);
        assert_ne!(sample.flags & TactileSample::GRAVITY_COMPENSATED, 0);
        // 30 ms later the same joint state is too old (20 ms)
        let [a, b] = frames(&module, &load, 1);
        step(&mut s, 72 * MS, None, Some(a));
        let sample = step(&mut s, 72 * MS, None, Some(b)).sample.expect("sample");
        assert_ne!(sample.flags & TactileSample::ORIENTATION_STALE, 0);
        assert_eq!(sample.header.cycle, 0);
    }

    #[test]
    fn stale_after_max_age_then_every_max_age_and_fresh_again() {
        let (module, mut s) = setup();
        let max_age = module.max_age().as_nanos() as u64;
        let load = Load::force_at([0.0, -1.0, 0.0].into(), [0.03, 0.05, 0.0].into());
        let [a, b] = frames(&module, &load, 0);
        step(&mut s, MS, None, Some(a));
        step(&mut s, MS, None, Some(b));
        let out = step(&mut s, 2 * MS, None, None);
        assert_eq!(out.health, Some(Health::Fresh { was_stale: false }));
        assert!(out.stale.is_none());
        assert!(step(&mut s, 3 * MS, None, None).health.is_none(), "once");
        assert_eq!(s.deadline(), MS + max_age);
        // no reading for longer than max_age
        let t = MS + max_age + 1;
        let out = step(&mut s, t, None, None);
        assert_eq!(
            out.health,
            Some(Health::Stale {
                age_ns: max_age + 1
            })
        );
        let stale = out.stale.expect("a STALE sample");
        assert_eq!(stale.flags, TactileSample::STALE);
        assert_eq!(stale.module, 2);
        assert_eq!(stale.force, [0.0; 3], "no wrench");
        assert!(
            step(&mut s, t + 1, None, None).stale.is_none(),
            "not before max_age again"
        );
        assert_eq!(s.deadline(), t + max_age);
        let out = step(&mut s, t + max_age, None, None);
        assert!(out.stale.is_some() && out.health.is_none());
        // readings again
        let [a, b] = frames(&module, &load, 1);
        step(&mut s, t + max_age + 1, None, Some(a));
        assert!(
            step(&mut s, t + max_age + 1, None, Some(b))
                .sample
                .is_some()
        );
        let out = step(&mut s, t + max_age + 2, None, None);
        assert_eq!(out.health, Some(Health::Fresh { was_stale: true }));
    }

    #[test]
    fn a_corrupted_frame_is_dropped_and_counted() {
        let (module, mut s) = setup();
        let load = Load::force_at([0.0, -4.0, 0.0].into(), [0.03, 0.05, 0.0].into());
        let [a, mut b] = frames(&module, &load, 0);
        b.data[1] ^= 0x40;
        step(&mut s, MS, None, Some(a));
        assert!(step(&mut s, MS, None, Some(b)).sample.is_none());
        assert!(s.decoder().stats().dropped() > 0);
    }

    #[test]
    fn sim_bus_frames_keep_their_flags() {
        let f = CanFrame {
            id: 0x123,
            len: 8,
            flags: CanFrame::EXTENDED | CanFrame::FD,
            ..Default::default()
        };
        let r = raw_frame(&f);
        assert_eq!(
            (r.id, r.len, r.extended, r.fd, r.remote, r.error),
            (0x123, 8, true, true, false, false)
        );
    }
}
