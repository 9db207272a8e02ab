//! The stage's cycle phase-locked to the distributed clock: each cycle frame brings back the
//! reference clock's system time when it passed the reference (FRMW 0x0910); its phase in the
//! SYNC0 grid (`(t - base) mod period`) is held at a target by a PI controller that moves the
//! stage's next tick. The integral absorbs the drift between the host clock and the reference.

/// The controller.
#[derive(Debug, Clone, Copy)]
pub struct PhaseLock {
    period: i64,
    base: u64,
    target: i64,
    integral: f64,
    /// The last phase error (ns).
    pub last_error_ns: i64,
    /// Largest |error| since the lock held (ns).
    pub worst_locked_error_ns: i64,
    locked_cycles: u64,
}

/// Proportional gain.
const KP: f64 = 0.1;
/// Integral gain.
const KI: f64 = 0.005;

impl PhaseLock {
    /// Frames should pass the reference at `target_ns` after each SYNC0 pulse of the grid
    /// starting at `base_ns` (system time) with `period_ns`.
    pub fn new(period_ns: u64, base_ns: u64, target_ns: u64) -> Self {
        Self {
            period: period_ns.max(1) as i64,
            base: base_ns,
            target: target_ns as i64,
            integral: 0.0,
            last_error_ns: 0,
            worst_locked_error_ns: 0,
            locked_cycles: 0,
        }
    }

    /// The signed phase error of a frame that passed the reference at system time `t`.
    pub fn error(&self, t: u64) -> i64 {
        let p = self.period;
        let phase = (t.wrapping_sub(self.base) % p as u64) as i64;
        let mut e = phase - self.target;
        e = e.rem_euclid(p);
        if e >= p / 2 {
            e -= p;
        }
        e
    }

    /// One measurement: the correction of the next tick (ns, negative = earlier), at most a
    /// 50th of the period.
    pub fn update(&mut self, t: u64) -> i64 {
        let e = self.error(t);
        self.last_error_ns = e;
        let max = (self.period / 50) as f64;
        self.integral = (self.integral + KI * e as f64).clamp(-max, max);
        let c = -(KP * e as f64 + self.integral);
        if e.abs() < self.period / 20 {
            self.locked_cycles += 1;
            if self.locked_cycles > 1000 {
                self.worst_locked_error_ns = self.worst_locked_error_ns.max(e.abs());
            }
        } else {
            self.locked_cycles = 0;
        }
        c.clamp(-max, max) as i64
    }

    /// Cycles in a row within a 20th of the period of the target.
    pub fn locked_cycles(&self) -> u64 {
        self.locked_cycles
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A host clock and a reference 80 ppm fast, the frame passing the reference 30 us after
    /// the host's tick: the lock pulls the phase to the target and holds it.
    #[test]
    fn locks_against_drift() {
        let period = 1_000_000u64;
        let mut lock = PhaseLock::new(period, 5_000_000, 200_000);
        let mut host_tick = 0i64; // host ns of the next tick
        let rate = 1.0 + 80e-6;
        let offset = 5_000_000.0 + 777_000.0; // reference time at host 0
        let mut errors = vec![];
        for _ in 0..20_000 {
            let arrive = host_tick + 30_000;
            let t = (offset + arrive as f64 * rate) as u64;
            let c = lock.update(t);
            errors.push(lock.last_error_ns);
            host_tick += period as i64 + c;
        }
        let tail = &errors[15_000..];
        let worst = tail.iter().map(|e| e.abs()).max().unwrap_or(0);
        assert!(worst < 200, "held within {worst} ns");
        assert!(lock.locked_cycles() > 1000);
        assert_eq!(lock.error(5_000_000 + 200_000), 0);
        assert_eq!(lock.error(5_000_000 + 100_000), -100_000);
        assert_eq!(
            lock.error(5_000_000 + 900_000),
            -300_000,
            "wraps to the nearer side"
        );
    }
}
