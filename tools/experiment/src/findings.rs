//! The paper's findings of the elastic-band experiment (Sec. V, Fig. 6 and 7) as checks over
//! the report's metrics of the baseline, gradient and feedback runs, whichever clock ran them:
//!
//! - the baseline (eq. (8)) pushes into the band: peak force above 20 N;
//! - the gradient approach (eq. (14)) and the nullspace feedback controller (eq. (31)) keep it
//!   below 15 N, keep the contact (force at the end above 0.5 N) and the end effector on its
//!   line (deviation below 5 mm);
//! - the feedback controller brings the force below 10 N sooner after contact than the
//!   gradient approach, at higher joint speed (peak q_dot^T q_dot).

use touchplan_report::Metrics;

/// One finding: whether it held, and what it says with the measured numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// It held.
    pub ok: bool,
    /// The finding with its numbers.
    pub what: String,
}

/// The findings over `metrics` (which must hold the runs labelled `baseline`, `gradient` and
/// `feedback`; `None` if one is missing).
pub fn check(metrics: &[Metrics]) -> Option<Vec<Finding>> {
    let by = |name: &str| metrics.iter().find(|m| m.label == name);
    let (base, grad, fb) = (by("baseline")?, by("gradient")?, by("feedback")?);
    let mut out = Vec::new();
    let mut check = |ok: bool, what: String| out.push(Finding { ok, what });
    check(
        base.peak_force > 20.0,
        format!("baseline peak force {:.2} N > 20 N", base.peak_force),
    );
    for m in [grad, fb] {
        check(
            m.peak_force < 15.0,
            format!("{} peak force {:.2} N < 15 N", m.label, m.peak_force),
        );
        check(
            m.force_end > 0.5,
            format!(
                "{} force at the end {:.2} N > 0.5 N (contact not removed)",
                m.label, m.force_end
            ),
        );
        check(
            m.max_deviation < 0.005,
            format!(
                "{} end-effector deviation {:.4} m < 0.005 m",
                m.label, m.max_deviation
            ),
        );
    }
    let sooner = match (fb.release_time, grad.release_time) {
        (Some(f), Some(g)) => f < g,
        (Some(_), None) => true,
        _ => false,
    };
    check(
        sooner,
        format!(
            "feedback below 10 N sooner after contact ({:?} s) than gradient ({:?} s)",
            fb.release_time, grad.release_time
        ),
    );
    check(
        fb.peak_q_dot_sq > grad.peak_q_dot_sq,
        format!(
            "feedback peak q_dot^T q_dot {:.4} > gradient's {:.4} (peak joint speed {:.3} vs {:.3} rad/s)",
            fb.peak_q_dot_sq, grad.peak_q_dot_sq, fb.peak_joint_speed, grad.peak_joint_speed
        ),
    );
    Some(out)
}
