//! The distributed clock of one ESC (ETG.1000.4, "Distributed clocks"): a local clock that
//! drifts against the host, the system time offset (0x0920) and transmission delay (0x0928)
//! the main device writes, the receive-time latches (a write to 0x0900), the drift
//! compensation (a write of the reference's time to 0x0910, with its system time difference
//! 0x092C), and the SYNC0 unit (activation 0x0981, start time 0x0990, cycle 0x09A0).
//!
//! All times are nanoseconds. `host` times are the emulator's CLOCK_MONOTONIC.

/// Statistics of where cyclic frames arrive relative to SYNC0.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct PhaseStats {
    /// Frames measured.
    pub count: u64,
    /// Smallest signed offset from the nearest SYNC0 pulse (ns).
    pub min_ns: i64,
    /// Largest.
    pub max_ns: i64,
    /// Mean.
    pub mean_ns: f64,
    /// Standard deviation.
    pub std_ns: f64,
    #[serde(skip)]
    sum: f64,
    #[serde(skip)]
    sum_sq: f64,
}

impl PhaseStats {
    fn add(&mut self, x: i64) {
        if self.count == 0 {
            self.min_ns = x;
            self.max_ns = x;
        }
        self.count += 1;
        self.min_ns = self.min_ns.min(x);
        self.max_ns = self.max_ns.max(x);
        self.sum += x as f64;
        self.sum_sq += (x as f64) * (x as f64);
        let n = self.count as f64;
        self.mean_ns = self.sum / n;
        self.std_ns = (self.sum_sq / n - self.mean_ns * self.mean_ns)
            .max(0.0)
            .sqrt();
    }
}

/// One ESC's clock and SYNC0 unit.
#[derive(Debug, Clone)]
pub struct Clock {
    /// The ESC has distributed clocks.
    pub present: bool,
    rate: f64,
    epoch_host: u64,
    local_start: u64,
    /// 0x0920.
    pub offset: u64,
    /// 0x0928.
    pub delay: u32,
    /// The last system time difference measured by a write to 0x0910 (own - reference).
    pub diff_ns: i64,
    /// Drift-compensation writes received.
    pub compensations: u64,
    /// Latched receive time at port 0 (local, low 32 bits) and port 1.
    pub port_times: [u32; 4],
    /// Latched local time at the processing unit (0x0918).
    pub epu_time: u64,
    /// 0x0981 as written.
    pub activation: u8,
    /// 0x0990 as written (system time of the first SYNC0 pulse).
    pub start_time: u64,
    /// 0x09A0.
    pub sync0_cycle: u32,
    /// SYNC0 generation runs (activated with a start time in the future).
    pub sync0_running: bool,
    /// SYNC0 was activated with a start time in the past (a 64-bit ESC then never pulses).
    pub start_in_past: bool,
    /// Pulses already reported in 0x098E.
    pulses_read: u64,
    /// Cyclic frames relative to SYNC0.
    pub phase: PhaseStats,
}

impl Clock {
    /// A clock that starts at local time `local_start` at host time `host` and runs
    /// `drift_ppm` parts per million fast.
    pub fn new(present: bool, drift_ppm: f64, host: u64, local_start: u64) -> Self {
        Self {
            present,
            rate: 1.0 + drift_ppm * 1e-6,
            epoch_host: host,
            local_start,
            offset: 0,
            delay: 0,
            diff_ns: 0,
            compensations: 0,
            port_times: [0; 4],
            epu_time: 0,
            activation: 0,
            start_time: 0,
            sync0_cycle: 0,
            sync0_running: false,
            start_in_past: false,
            pulses_read: 0,
            phase: PhaseStats::default(),
        }
    }

    /// Local time at host time `host`.
    pub fn local(&self, host: u64) -> u64 {
        let dt = host.saturating_sub(self.epoch_host) as f64 * self.rate;
        self.local_start.wrapping_add(dt as u64)
    }

    /// System time (local + offset) at host time `host` (0x0910 read).
    pub fn system(&self, host: u64) -> u64 {
        self.local(host).wrapping_add(self.offset)
    }

    /// A write to 0x0900: latches the local times of a frame that passed port 0 at `port0` and
    /// came back through port 1 at `port1` (host times).
    pub fn latch(&mut self, port0: u64, port1: Option<u64>) {
        self.port_times = [0; 4];
        self.port_times[0] = self.local(port0) as u32;
        if let Some(p1) = port1 {
            self.port_times[1] = self.local(p1) as u32;
        }
        self.epu_time = self.local(port0);
    }

    /// A write of the reference's system time `reference` to 0x0910 arriving at host time
    /// `host`: the difference to the own copy (after the transmission delay) is measured and
    /// corrected by the time control loop (here: half of it per write, the way an ESC's loop
    /// converges over the static drift compensation).
    pub fn compensate(&mut self, reference: u64, host: u64) {
        let target = reference.wrapping_add(u64::from(self.delay));
        let diff = self.system(host).wrapping_sub(target) as i64;
        self.diff_ns = diff;
        self.compensations += 1;
        self.offset = self.offset.wrapping_sub((diff / 2) as u64);
    }

    /// 0x092C: the magnitude of the last difference, bit 31 set when the local copy was smaller.
    pub fn diff_register(&self) -> u32 {
        let mag = self.diff_ns.unsigned_abs().min(0x7FFF_FFFF) as u32;
        if self.diff_ns < 0 {
            mag | 0x8000_0000
        } else {
            mag
        }
    }

    /// A write to 0x0981 at host time `host`.
    pub fn activate(&mut self, value: u8, host: u64) {
        self.activation = value;
        self.sync0_running = false;
        self.start_in_past = false;
        if value & 0x03 == 0x03 && self.sync0_cycle > 0 {
            if self.start_time >= self.system(host) {
                self.sync0_running = true;
                self.pulses_read = 0;
            } else {
                self.start_in_past = true;
            }
        }
    }

    /// SYNC0 pulses so far at host time `host`.
    pub fn pulses(&self, host: u64) -> u64 {
        if !self.sync0_running {
            return 0;
        }
        let now = self.system(host);
        if now < self.start_time {
            0
        } else {
            (now - self.start_time) / u64::from(self.sync0_cycle) + 1
        }
    }

    /// 0x0990 read: the system time of the next SYNC0 pulse.
    pub fn next_pulse(&self, host: u64) -> u64 {
        if !self.sync0_running {
            return self.start_time;
        }
        self.start_time + self.pulses(host) * u64::from(self.sync0_cycle)
    }

    /// 0x098E read: bit 0 set when a pulse happened since the last read.
    pub fn read_sync0_status(&mut self, host: u64) -> u8 {
        let p = self.pulses(host);
        let s = u8::from(p > self.pulses_read);
        self.pulses_read = p;
        s
    }

    /// A cyclic frame passed at host time `host`: its signed offset from the nearest SYNC0
    /// pulse is recorded.
    pub fn record_cyclic_frame(&mut self, host: u64) {
        if !self.sync0_running {
            return;
        }
        let now = self.system(host);
        if now < self.start_time {
            return;
        }
        let c = i64::from(self.sync0_cycle);
        let mut ph = ((now - self.start_time) % u64::from(self.sync0_cycle)) as i64;
        if ph >= c / 2 {
            ph -= c;
        }
        self.phase.add(ph);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drift_offset_and_latches() {
        let mut c = Clock::new(true, 100.0, 1_000, 5_000);
        assert_eq!(c.local(1_000), 5_000);
        // 1 s later at +100 ppm: 1 s + 100 us
        assert_eq!(c.local(1_000_001_000), 5_000 + 1_000_100_000);
        c.offset = 1_000_000;
        assert_eq!(c.system(1_000), 1_005_000);
        c.latch(2_000, Some(2_600));
        assert_eq!(c.port_times[0], 6_000);
        assert_eq!(c.port_times[1], 6_600);
    }

    #[test]
    fn compensation_converges_and_the_register_is_sign_magnitude() {
        let mut c = Clock::new(true, 0.0, 0, 0);
        c.delay = 300;
        // the reference is 1000 ns ahead of the own system time (after the delay)
        c.compensate(700, 0); // own 0, target 1000: diff -1000
        assert_eq!(c.diff_ns, -1000);
        assert_eq!(c.diff_register(), 0x8000_0000 | 1000);
        for _ in 0..20 {
            c.compensate(700, 0);
        }
        assert!(c.diff_ns.abs() <= 1, "{}", c.diff_ns);
        assert!(c.system(0).abs_diff(1000) <= 1, "{}", c.system(0));
    }

    #[test]
    fn sync0_pulses_and_phase() {
        let mut c = Clock::new(true, 0.0, 0, 0);
        c.sync0_cycle = 1_000_000;
        c.start_time = 5_000_000;
        c.activate(0x03, 1_000_000);
        assert!(c.sync0_running);
        assert_eq!(c.pulses(4_999_999), 0);
        assert_eq!(c.pulses(5_000_000), 1);
        assert_eq!(c.pulses(7_500_000), 3);
        assert_eq!(c.next_pulse(7_500_000), 8_000_000);
        assert_eq!(c.read_sync0_status(7_500_000), 1);
        assert_eq!(c.read_sync0_status(7_600_000), 0);
        c.record_cyclic_frame(7_100_000);
        c.record_cyclic_frame(7_900_000);
        assert_eq!((c.phase.min_ns, c.phase.max_ns), (-100_000, 100_000));
        // a start time in the past: never runs
        c.activate(0x03, 9_000_000_000);
        assert!(!c.sync0_running && c.start_in_past);
    }
}
