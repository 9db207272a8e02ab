//! The filter stage's cycle, without processes: the newest tactile sample of every module
//! (zero-order hold) through its [`ContactFilter`] into the [`ContactForce`] of cycle k.
//!
//! Stale or missing tactile data gives a contact flagged STALE with zero forces (never an old
//! force as a new one) and resets that module's filter, which warm-starts again on the next
//! fresh sample (no start-up transient, also after a restart of the tactile stage).
//!
//! [`ContactStage`] is the filter stage's [`CycleStep`]: the binary wires its ports to it
//! ([`crate::ports`]), the in-process runs call the same step.

use crate::{ContactFilter, ContactFilterConfig, ValidationError};
use nalgebra::Vector3;
use touchplan_ipc::{Contact, ContactForce, JointState, MAX_CONTACTS, TactileSample};
use touchplan_runtime::cycle::{CycleStep, CycleTime};

struct Module {
    filter: ContactFilter,
    newest: Option<TactileSample>,
    primed: bool,
}

/// Per-module filters with a zero-order hold of their newest samples.
pub struct ContactStage {
    modules: [Option<Module>; MAX_CONTACTS],
    count: usize,
    stale_ns: u64,
    threshold_n: f64,
    apply_threshold: bool,
}

impl ContactStage {
    /// `modules` contact modules (ids `0..modules`, at most [`MAX_CONTACTS`]); a sample older
    /// than `stale_ns` is stale.
    pub fn new(
        config: &ContactFilterConfig,
        modules: usize,
        stale_ns: u64,
    ) -> Result<Self, ValidationError> {
        let count = modules.clamp(1, MAX_CONTACTS);
        let mut slots: [Option<Module>; MAX_CONTACTS] = Default::default();
        for slot in slots.iter_mut().take(count) {
            *slot = Some(Module {
                filter: ContactFilter::new(config)?,
                newest: None,
                primed: false,
            });
        }
        Ok(Self {
            modules: slots,
            count,
            stale_ns,
            threshold_n: config.threshold_n,
            apply_threshold: config.apply_threshold,
        })
    }

    /// Holds `sample` as its module's newest (samples of unknown modules are ignored).
    pub fn hold(&mut self, sample: &TactileSample) {
        if let Some(Some(m)) = self.modules.get_mut(sample.module as usize) {
            m.newest = Some(*sample);
        }
    }

    /// The contact forces of the cycle of `js` at time `now_ns`; `true` in the second value
    /// when a module had no fresh data. Allocates nothing.
    pub fn cycle(&mut self, js: &JointState, now_ns: u64) -> (ContactForce, bool) {
        let mut msg = ContactForce {
            count: self.count as u32,
            ..Default::default()
        };
        msg.header.cycle = js.header.cycle;
        msg.header.t_cycle_ns = js.header.t_cycle_ns;
        let mut any_stale = false;
        for (i, slot) in self.modules.iter_mut().enumerate().take(self.count) {
            let Some(m) = slot else { continue };
            let c = &mut msg.contacts[i];
            c.module = i as u32;
            let stale_ns = self.stale_ns;
            // A wrench without a fresh link orientation (the tactile stage had no joint state
            // yet, or an old one) is not gravity-compensated and its world direction is the
            // sensor's: no force to act on, as stale as no sample.
            let fresh = m.newest.filter(|s| {
                s.flags & TactileSample::VALID != 0
                    && s.flags & TactileSample::ORIENTATION_STALE == 0
                    && now_ns.saturating_sub(s.header.t_produced_ns) <= stale_ns
            });
            let Some(s) = fresh else {
                c.flags = Contact::STALE;
                if m.primed {
                    m.filter.reset();
                    m.primed = false;
                }
                any_stale = true;
                continue;
            };
            let f = m.filter.step(Vector3::from(s.force_world));
            m.primed = true;
            c.source_seq = s.header.seq;
            c.source_t_ns = s.header.t_produced_ns;
            c.force_sen = f.f_sen.into();
            c.force_p = f.f_p.into();
            c.contact_point = s.contact_point;
            c.flags = Contact::VALID;
            if self.apply_threshold {
                c.flags |= Contact::THRESHOLD_APPLIED;
            }
            if f.f_sen.norm() > self.threshold_n {
                c.flags |= Contact::IN_CONTACT;
            }
            if s.flags & TactileSample::SATURATED != 0 {
                c.flags |= Contact::SATURATED;
            }
        }
        (msg, any_stale)
    }
}

/// What one filter step reads: the joint state of cycle k and the newest tactile sample of
/// every module that came since the last step (by module id; `None`: nothing new, the held
/// one stays).
#[derive(Clone, Copy, Debug, Default)]
pub struct FilterInputs {
    /// The joint state of cycle k (its cycle and times go into the message).
    pub joint_state: JointState,
    /// New samples, at their module's index.
    pub samples: [Option<TactileSample>; MAX_CONTACTS],
}

impl FilterInputs {
    /// Puts `sample` at its module's index (newer replaces older; unknown modules ignored).
    pub fn put(&mut self, sample: &TactileSample) {
        if let Some(slot) = self.samples.get_mut(sample.module as usize) {
            *slot = Some(*sample);
        }
    }
}

/// What one filter step writes.
#[derive(Clone, Copy, Debug, Default)]
pub struct FilterOutputs {
    /// The contact forces of cycle k (sent every cycle, then the planner notified).
    pub contact_force: ContactForce,
    /// A module had no fresh data (the stage is Degraded).
    pub any_stale: bool,
}

impl CycleStep for ContactStage {
    type Inputs = FilterInputs;
    type Outputs = FilterOutputs;

    /// [`ContactStage::hold`] of every new sample, then [`ContactStage::cycle`] at `now`.
    fn step(&mut self, now: CycleTime, inputs: &FilterInputs, out: &mut FilterOutputs) {
        for s in inputs.samples.iter().flatten() {
            self.hold(s);
        }
        let (msg, any_stale) = self.cycle(&inputs.joint_state, now.t_ns);
        out.contact_force = msg;
        out.any_stale = any_stale;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(f: [f64; 3], t: u64) -> TactileSample {
        let mut s = TactileSample {
            flags: TactileSample::VALID,
            force_world: f,
            ..Default::default()
        };
        s.header.t_produced_ns = t;
        s
    }

    #[test]
    fn holds_the_newest_sample_and_warm_starts() {
        let mut st =
            ContactStage::new(&ContactFilterConfig::default(), 1, 12_000_000).expect("stage");
        let mut js = JointState::default();
        st.hold(&sample([0.0, 5.0, 0.0], 0));
        for k in 0..10 {
            js.header.cycle = k;
            let (c, stale) = st.cycle(&js, k * 1_000_000);
            assert!(!stale);
            assert_eq!(c.header.cycle, k);
            // warm start: the steady state at once, no transient
            assert!((c.contacts[0].force_sen[1] - 5.0).abs() < 1e-9);
            assert!(
                (c.contacts[0].force_p[1] - 3.0).abs() < 1e-9,
                "eq. (35): 5 N - 2 N"
            );
        }
    }

    #[test]
    fn a_wrench_without_a_fresh_orientation_is_no_force() {
        let mut st =
            ContactStage::new(&ContactFilterConfig::default(), 1, 12_000_000).expect("stage");
        let js = JointState::default();
        let mut s = sample([0.0, 9.0, 0.0], 0);
        s.flags |= TactileSample::ORIENTATION_STALE;
        st.hold(&s);
        let (c, stale) = st.cycle(&js, 1_000_000);
        assert!(stale);
        assert_eq!(c.contacts[0].flags, Contact::STALE);
        assert_eq!(c.contacts[0].force_p, [0.0; 3]);
        // The first compensated one is taken (and warm-starts at its value).
        let mut s = sample([0.0, 4.0, 0.0], 2_000_000);
        s.flags |= TactileSample::GRAVITY_COMPENSATED;
        st.hold(&s);
        let (c, stale) = st.cycle(&js, 2_500_000);
        assert!(!stale);
        assert!((c.contacts[0].force_sen[1] - 4.0).abs() < 1e-9);
    }

    #[test]
    fn stale_data_is_no_contact_never_an_old_force() {
        let mut st =
            ContactStage::new(&ContactFilterConfig::default(), 2, 12_000_000).expect("stage");
        let js = JointState::default();
        st.hold(&sample([0.0, 9.0, 0.0], 0));
        let (_, _) = st.cycle(&js, 1_000_000);
        let (c, stale) = st.cycle(&js, 13_000_001);
        assert!(stale);
        assert_eq!(c.contacts[0].flags, Contact::STALE);
        assert_eq!(c.contacts[0].force_p, [0.0; 3]);
        assert_eq!(
            c.contacts[1].flags,
            Contact::STALE,
            "a module never heard of is stale"
        );
        // A fresh sample after the gap: warm start again at its value.
        st.hold(&sample([0.0, 4.0, 0.0], 20_000_000));
        let (c, _) = st.cycle(&js, 20_500_000);
        assert!((c.contacts[0].force_sen[1] - 4.0).abs() < 1e-9);
    }

    #[test]
    fn a_step_holds_the_new_samples_and_filters_at_the_given_time() {
        let mut st =
            ContactStage::new(&ContactFilterConfig::default(), 2, 12_000_000).expect("stage");
        let mut inputs = FilterInputs::default();
        inputs.joint_state.header.cycle = 5;
        inputs.joint_state.header.t_cycle_ns = 5_000_000;
        let mut s1 = sample([0.0, 0.0, 7.0], 5_000_000);
        s1.module = 1;
        inputs.put(&sample([0.0, 1.0, 0.0], 4_000_000));
        inputs.put(&sample([0.0, 6.0, 0.0], 4_500_000)); // newer of module 0 replaces
        inputs.put(&s1);
        let mut far = s1;
        far.module = 99;
        inputs.put(&far); // unknown module: ignored
        let mut out = FilterOutputs::default();
        st.step(CycleTime::new(5, 5_000_000), &inputs, &mut out);
        let c = &out.contact_force;
        assert!(!out.any_stale);
        assert_eq!(
            (c.header.cycle, c.header.t_cycle_ns, c.count),
            (5, 5_000_000, 2)
        );
        assert!((c.contacts[0].force_sen[1] - 6.0).abs() < 1e-9);
        assert!(
            (c.contacts[0].force_p[1] - 4.0).abs() < 1e-9,
            "eq. (35): 6 N - 2 N"
        );
        assert!((c.contacts[1].force_p[2] - 5.0).abs() < 1e-9);
        // the held samples stay without new ones, until they are older than 12 ms (module 0's
        // newest is from 4.5 ms, module 1's from 5 ms)
        st.step(
            CycleTime::new(6, 6_000_000),
            &FilterInputs::default(),
            &mut out,
        );
        assert!(!out.any_stale);
        st.step(
            CycleTime::new(17, 16_600_000),
            &FilterInputs::default(),
            &mut out,
        );
        assert!(out.any_stale);
        assert_eq!(out.contact_force.contacts[0].flags, Contact::STALE);
        assert_eq!(
            out.contact_force.contacts[1].flags & Contact::VALID,
            Contact::VALID
        );
    }
}
