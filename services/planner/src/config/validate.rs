//! [`PlannerConfig::validate`]: the range checks of every table.

use super::*;

impl PlannerConfig {
    /// Range checks; `Err((dotted key, reason))` for the first violation.
    pub fn validate(&self) -> Result<(), (String, String)> {
        fn positive(key: &str, v: f64) -> Result<(), (String, String)> {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err((key.into(), format!("must be positive and finite, got {v}")))
            }
        }
        fn non_negative(key: &str, v: f64) -> Result<(), (String, String)> {
            if v >= 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err((key.into(), format!("must be >= 0 and finite, got {v}")))
            }
        }
        let r = &self.rmrc;
        non_negative("rmrc.beta", r.beta)?;
        non_negative("rmrc.alpha", r.alpha)?;
        for (name, w) in &r.weights {
            positive(&format!("rmrc.weights.{name}"), *w)?;
        }
        non_negative("rmrc.damping_threshold", r.damping_threshold)?;
        non_negative("rmrc.damping_max", r.damping_max)?;
        if r.damping_threshold > 0.0 && r.damping_max == 0.0 {
            return Err((
                "rmrc.damping_max".into(),
                "must be > 0 when damping_threshold > 0".into(),
            ));
        }
        let c = &self.contact;
        positive("contact.stiffness", c.stiffness)?;
        positive("contact.time_constant", c.time_constant)?;
        non_negative("contact.damping", c.damping)?;
        non_negative("contact.epsilon_e", c.epsilon_e)?;
        non_negative("contact.k_min", c.k_min)?;
        let t = &self.transition;
        positive("transition.d_t", t.d_t)?;
        positive("transition.t_t_max", t.t_t_max)?;
        positive("transition.t_t_min", t.t_t_min)?;
        positive("transition.t_t_fixed", t.t_t_fixed)?;
        if t.t_t_min > t.t_t_max {
            return Err((
                "transition.t_t_min".into(),
                format!("must be <= t_t_max ({})", t.t_t_max),
            ));
        }
        positive("limiter.prismatic", self.limiter.prismatic)?;
        positive("limiter.revolute", self.limiter.revolute)?;
        let m = &self.combined;
        if self.controller == ControllerKind::Combined && self.rmrc.beta <= 0.0 {
            return Err((
                "rmrc.beta".into(),
                "must be > 0 with controller = \"combined\" (the drift compensation bounds the path deviation and brings the end effector back)".into(),
            ));
        }
        non_negative("combined.force_limit", m.force_limit)?;
        positive("combined.time_constant", m.time_constant)?;
        non_negative("combined.onset_force", m.onset_force)?;
        non_negative("combined.max_deviation", m.max_deviation)?;
        let e = &self.stiffness;
        if !(e.forgetting > 0.0 && e.forgetting <= 1.0) {
            return Err((
                "stiffness.forgetting".into(),
                format!("must be in (0, 1], got {}", e.forgetting),
            ));
        }
        non_negative("stiffness.min_force", e.min_force)?;
        non_negative("stiffness.min_excitation", e.min_excitation)?;
        positive("stiffness.max_relative_std", e.max_relative_std)?;
        positive("stiffness.c_min", e.c_min)?;
        positive("stiffness.c_max", e.c_max)?;
        if e.c_min > e.c_max {
            return Err((
                "stiffness.c_min".into(),
                format!("must be <= c_max ({})", e.c_max),
            ));
        }
        non_negative("stiffness.reset_gap_s", e.reset_gap_s)?;
        non_negative("stiffness.min_speed", e.min_speed)?;
        non_negative("stiffness.settle_s", e.settle_s)?;
        if let Err(err) = e.filter_spec().validate() {
            return Err((
                format!("stiffness.filter_{}", err.parameter())
                    .replace("filter_sample_rate_hz", "filter"),
                err.to_string(),
            ));
        }
        let k = &self.costs;
        non_negative("costs.epsilon_lim", k.epsilon_lim)?;
        non_negative("costs.epsilon_coll", k.epsilon_coll)?;
        positive("costs.activation_distance", k.activation_distance)?;
        if k.bodies.len() > crate::costs::MAX_BODIES {
            return Err((
                "costs.bodies".into(),
                format!("at most {} bodies", crate::costs::MAX_BODIES),
            ));
        }
        for (i, b) in k.bodies.iter().enumerate() {
            non_negative(&format!("costs.bodies[{i}].radius"), b.radius)?;
            finite3(&format!("costs.bodies[{i}].a"), &b.a)?;
            if let Some(p) = &b.b {
                finite3(&format!("costs.bodies[{i}].b"), p)?;
            }
        }
        let s = &self.scene;
        if s.spheres.len() + s.capsules.len() > crate::costs::MAX_BODIES {
            return Err((
                "scene".into(),
                format!("at most {} obstacles in all", crate::costs::MAX_BODIES),
            ));
        }
        for (i, o) in s.spheres.iter().enumerate() {
            non_negative(&format!("scene.spheres[{i}].radius"), o.radius)?;
            finite3(&format!("scene.spheres[{i}].center"), &o.center)?;
        }
        for (i, o) in s.capsules.iter().enumerate() {
            non_negative(&format!("scene.capsules[{i}].radius"), o.radius)?;
            finite3(&format!("scene.capsules[{i}].a"), &o.a)?;
            finite3(&format!("scene.capsules[{i}].b"), &o.b)?;
        }
        let g = &self.goal;
        non_negative("goal.clearance", g.clearance)?;
        if let Some(p) = &g.workspace_min {
            finite3("goal.workspace_min", p)?;
        }
        if let Some(p) = &g.workspace_max {
            finite3("goal.workspace_max", p)?;
        }
        if let (Some(lo), Some(hi)) = (&g.workspace_min, &g.workspace_max)
            && (0..3).any(|i| lo[i] >= hi[i])
        {
            return Err((
                "goal.workspace_max".into(),
                format!("must be above workspace_min {lo:?} on every axis, got {hi:?}"),
            ));
        }
        let tr = &self.trajectory;
        positive("trajectory.max_speed", tr.max_speed)?;
        positive("trajectory.max_accel", tr.max_accel)?;
        if tr.waypoints.len() > crate::trajectory::MAX_SEGMENTS {
            return Err((
                "trajectory.waypoints".into(),
                format!("at most {} waypoints", crate::trajectory::MAX_SEGMENTS),
            ));
        }
        for (i, w) in tr.waypoints.iter().enumerate() {
            finite3(&format!("trajectory.waypoints[{i}]"), w)?;
        }
        if !tr.durations.is_empty() && tr.durations.len() != tr.waypoints.len() {
            return Err((
                "trajectory.durations".into(),
                format!(
                    "{} durations for {} waypoints",
                    tr.durations.len(),
                    tr.waypoints.len()
                ),
            ));
        }
        for (i, d) in tr.durations.iter().enumerate() {
            positive(&format!("trajectory.durations[{i}]"), *d)?;
        }
        if self.contacts.len() > crate::MAX_CONTACTS {
            return Err((
                "contacts".into(),
                format!("at most {} contact slots", crate::MAX_CONTACTS),
            ));
        }
        for (i, c) in self.contacts.iter().enumerate() {
            finite3(&format!("contacts[{i}].point"), &c.point)?;
        }
        positive("safety.max_dt", self.safety.max_dt)?;
        Ok(())
    }
}

fn finite3(key: &str, v: &[f64; 3]) -> Result<(), (String, String)> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err((key.into(), format!("must be finite, got {v:?}")))
    }
}
