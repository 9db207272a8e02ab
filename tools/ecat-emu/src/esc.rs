//! One EtherCAT Slave Controller (ETG.1000.4 data link layer, ETG.1000.6 application layer):
//! its memory (registers and process RAM), the side effects of register access (AL control,
//! SII EEPROM interface, DC), SyncManagers (mailbox and buffered), FMMUs (logical addressing),
//! the AL state machine with its checks and status codes, the SyncManager (process data)
//! watchdog, and the mailbox to the CoE server and the application.

use crate::app::App;
use crate::coe::SdoServer;
use crate::dc::Clock;
use crate::device::{DeviceSpec, Kind};
use crate::od::Od;
use crate::regs::{self, al, al_code};
use crate::sii::{self, SmDefault};
use std::collections::VecDeque;

/// Counters of one ESC.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct EscStats {
    /// AL state changes.
    pub al_changes: u64,
    /// Refused AL transitions.
    pub al_refusals: u64,
    /// Mailbox requests received.
    pub mailbox_requests: u64,
    /// Output (SyncManager) events processed.
    pub pd_events: u64,
    /// Process data watchdog expirations.
    pub watchdog_expirations: u64,
    /// Host time of the last entry into OP (ns; 0: never).
    pub op_since_ns: u64,
    /// Host time of the last watchdog expiration (ns).
    pub watchdog_at_ns: u64,
}

/// One ESC.
#[derive(Debug, Clone)]
pub struct Esc {
    /// What it emulates.
    pub spec: DeviceSpec,
    mem: Vec<u8>,
    sii: Vec<u8>,
    /// The object dictionary (empty without CoE).
    pub od: Od,
    sdo: SdoServer,
    /// The application.
    pub app: App,
    state: u8,
    error: bool,
    code: u16,
    mbx_counter: u8,
    pending: VecDeque<Vec<u8>>,
    wd_armed: bool,
    wd_last: u64,
    wd_ok: bool,
    /// The distributed clock.
    pub clock: Clock,
    sms: Vec<SmDefault>,
    /// A SubDevice is connected behind port 1.
    downstream: bool,
    /// Host time a frame needs from port 1 back to port 1 (through every SubDevice behind).
    pub return_delay_ns: u64,
    /// Counters.
    pub stats: EscStats,
}

fn le16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
fn le32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}
fn le64(b: &[u8], at: usize) -> u64 {
    let mut x = [0u8; 8];
    x.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(x)
}

fn touches(addr: usize, len: usize, reg: u16, reg_len: usize) -> bool {
    let r = usize::from(reg);
    addr < r + reg_len && r < addr + len
}

/// A SyncManager's registers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SmRegs {
    /// Physical start.
    pub start: u16,
    /// Length.
    pub len: u16,
    /// Control byte.
    pub control: u8,
    /// Activate byte.
    pub activate: u8,
}

impl SmRegs {
    fn enabled(&self) -> bool {
        self.activate & 1 != 0 && self.len > 0
    }
    fn range(&self) -> std::ops::Range<usize> {
        usize::from(self.start)..usize::from(self.start) + usize::from(self.len)
    }
}

impl Esc {
    /// An ESC just powered on at host time `now`.
    pub fn new(spec: DeviceSpec, now: u64, local_start: u64) -> Self {
        let sii = sii::image(&spec);
        let od = Od::new(&spec);
        let app = App::new(&spec);
        let sms = sii::sync_managers(&spec);
        let clock = Clock::new(spec.dc, spec.drift_ppm, now, local_start);
        let mut e = Self {
            mem: vec![0; regs::MEMORY_SIZE],
            sii,
            od,
            sdo: SdoServer::default(),
            app,
            state: al::INIT,
            error: false,
            code: 0,
            mbx_counter: 0,
            pending: VecDeque::new(),
            wd_armed: false,
            wd_last: 0,
            wd_ok: true,
            clock,
            sms,
            downstream: false,
            return_delay_ns: 0,
            stats: EscStats::default(),
            spec,
        };
        e.power_on_registers();
        e
    }

    fn power_on_registers(&mut self) {
        self.mem[usize::from(regs::TYPE)] = 0x11;
        self.mem[usize::from(regs::REVISION)] = 0x02;
        self.mem[usize::from(regs::FMMUS_SUPPORTED)] = 8;
        self.mem[usize::from(regs::SMS_SUPPORTED)] = 8;
        self.mem[usize::from(regs::RAM_SIZE)] = 4;
        self.mem[usize::from(regs::PORT_DESCRIPTOR)] = 0x0F;
        let features = if self.spec.dc {
            regs::FEATURE_DC | regs::FEATURE_DC64
        } else {
            0
        };
        self.put16(regs::FEATURES, features);
        // The station alias comes from SII word 4.
        let alias = le16(&self.sii, 8);
        self.put16(regs::STATION_ALIAS, alias);
        self.put16(regs::WATCHDOG_DIVIDER, 2498);
        self.put16(regs::WATCHDOG_TIME_PDI, 1000);
        self.put16(regs::WATCHDOG_TIME_PD, 1000);
        self.put16(regs::SII_CONTROL, 0x0040 | 0x0080);
    }

    fn put16(&mut self, addr: u16, v: u16) {
        let a = usize::from(addr);
        self.mem[a..a + 2].copy_from_slice(&v.to_le_bytes());
    }

    fn put(&mut self, addr: u16, v: &[u8]) {
        let a = usize::from(addr);
        self.mem[a..a + v.len()].copy_from_slice(v);
    }

    /// The configured station address.
    pub fn station(&self) -> u16 {
        le16(&self.mem, usize::from(regs::STATION_ADDRESS))
    }

    /// AL state.
    pub fn al_state(&self) -> u8 {
        self.state
    }

    /// AL error indication and status code.
    pub fn al_error(&self) -> (bool, u16) {
        (self.error, self.code)
    }

    /// Whether a SubDevice is connected behind port 1.
    pub fn set_downstream(&mut self, connected: bool) {
        self.downstream = connected;
    }

    /// SyncManager `i`'s registers.
    pub fn sm(&self, i: usize) -> SmRegs {
        let a = usize::from(regs::sm(i));
        SmRegs {
            start: le16(&self.mem, a),
            len: le16(&self.mem, a + 2),
            control: self.mem[a + 4],
            activate: self.mem[a + 6],
        }
    }

    fn sm_index(&self, usage: u8) -> Option<usize> {
        self.sms.iter().position(|s| s.usage == usage)
    }

    fn set_sm_full(&mut self, i: usize, full: bool) {
        let a = usize::from(regs::sm(i)) + 5;
        if full {
            self.mem[a] |= 0x08;
        } else {
            self.mem[a] &= !0x08;
        }
    }

    fn sm_full(&self, i: usize) -> bool {
        self.mem[usize::from(regs::sm(i)) + 5] & 0x08 != 0
    }

    fn writable(&self, addr: usize) -> bool {
        let ro = [
            (0x0000, 0x0010),
            (0x0110, 0x0112),
            (0x0130, 0x0136),
            (0x0440, 0x0444),
            (0x0918, 0x0920),
            (0x092C, 0x0930),
            (0x098E, 0x0990),
        ];
        if ro.iter().any(|&(a, b)| (a..b).contains(&addr)) {
            return false;
        }
        // SyncManager status bytes
        !((0x0800..0x0880).contains(&addr) && addr % 8 == 5)
    }

    fn dl_status(&self) -> u16 {
        // PDI operational, PDI watchdog ok; port 0: link + communication, loop open;
        // port 1: link + communication when a SubDevice is behind it, else loop closed;
        // ports 2, 3: loop closed.
        let mut s: u16 = 0x0001 | 0x0002 | (1 << 4) | (1 << 9);
        if self.downstream {
            s |= (1 << 5) | (1 << 11);
        } else {
            s |= 1 << 10;
        }
        s | (1 << 12) | (1 << 14)
    }

    fn refresh(&mut self, addr: usize, len: usize, host: u64) {
        if touches(addr, len, regs::DL_STATUS, 2) {
            let v = self.dl_status();
            self.put16(regs::DL_STATUS, v);
        }
        if touches(addr, len, regs::AL_STATUS, 6) {
            let v = u16::from(self.state) | if self.error { al::ERROR } else { 0 };
            self.put16(regs::AL_STATUS, v);
            self.put16(regs::AL_STATUS_CODE, self.code);
        }
        if touches(addr, len, regs::WATCHDOG_STATUS_PD, 3) {
            self.put16(regs::WATCHDOG_STATUS_PD, u16::from(self.wd_ok));
            self.mem[usize::from(regs::WATCHDOG_COUNTER_PD)] =
                self.stats.watchdog_expirations.min(255) as u8;
        }
        if !self.clock.present {
            return;
        }
        if touches(addr, len, regs::DC_RECEIVE_TIME_PORT0, 16) {
            let mut b = [0u8; 16];
            for (i, t) in self.clock.port_times.iter().enumerate() {
                b[4 * i..4 * i + 4].copy_from_slice(&t.to_le_bytes());
            }
            self.put(regs::DC_RECEIVE_TIME_PORT0, &b);
        }
        if touches(addr, len, regs::DC_SYSTEM_TIME, 8) {
            let v = self.clock.system(host);
            self.put(regs::DC_SYSTEM_TIME, &v.to_le_bytes());
        }
        if touches(addr, len, regs::DC_RECEIVE_TIME_EPU, 8) {
            let v = self.clock.epu_time;
            self.put(regs::DC_RECEIVE_TIME_EPU, &v.to_le_bytes());
        }
        if touches(addr, len, regs::DC_SYSTEM_TIME_DIFF, 4) {
            let v = self.clock.diff_register();
            self.put(regs::DC_SYSTEM_TIME_DIFF, &v.to_le_bytes());
        }
        if touches(addr, len, regs::DC_SYNC0_STATUS, 1) {
            let v = self.clock.read_sync0_status(host);
            self.mem[usize::from(regs::DC_SYNC0_STATUS)] = v;
        }
        if touches(addr, len, regs::DC_START_TIME, 8) && self.clock.sync0_running {
            let v = self.clock.next_pulse(host);
            self.put(regs::DC_START_TIME, &v.to_le_bytes());
        }
    }

    /// A physical read of `out.len()` bytes at `addr` by a frame passing at host time `host`.
    pub fn read(&mut self, addr: u16, out: &mut [u8], host: u64) {
        let a = usize::from(addr);
        self.refresh(a, out.len(), host);
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.mem.get(a + i).copied().unwrap_or(0);
        }
        if let Some(i) = self.sm_index(2) {
            let sm = self.sm(i);
            if sm.enabled() && self.sm_full(i) {
                let last = sm.range().end - 1;
                if (a..a + out.len()).contains(&last) {
                    self.set_sm_full(i, false);
                    if let Some(next) = self.pending.pop_front() {
                        self.place_response(next);
                    }
                }
            }
        }
    }

    /// A physical write of `data` at `addr` by a frame passing at host time `host`.
    pub fn write(&mut self, addr: u16, data: &[u8], host: u64) {
        let a = usize::from(addr);
        for (i, &d) in data.iter().enumerate() {
            if a + i < self.mem.len() && self.writable(a + i) {
                self.mem[a + i] = d;
            }
        }
        let n = data.len();
        if touches(a, n, regs::STATION_ADDRESS, 2) || n == 0 {
            // plain register
        }
        if touches(a, n, regs::AL_CONTROL, 2) {
            let v = le16(&self.mem, usize::from(regs::AL_CONTROL));
            self.al_control(v, host);
        }
        if touches(a, n, regs::SII_CONTROL, 2) {
            self.sii_command();
        }
        if self.clock.present {
            if touches(a, n, regs::DC_RECEIVE_TIME_PORT0, 4) {
                let back = self.downstream.then_some(host + self.return_delay_ns);
                self.clock.latch(host, back);
            }
            if touches(a, n, regs::DC_SYSTEM_TIME, 8) {
                let v = le64(&self.mem, usize::from(regs::DC_SYSTEM_TIME));
                self.clock.compensate(v, host);
            }
            if touches(a, n, regs::DC_SYSTEM_TIME_OFFSET, 8) {
                self.clock.offset = le64(&self.mem, usize::from(regs::DC_SYSTEM_TIME_OFFSET));
            }
            if touches(a, n, regs::DC_SYSTEM_TIME_DELAY, 4) {
                self.clock.delay = le32(&self.mem, usize::from(regs::DC_SYSTEM_TIME_DELAY));
            }
            if touches(a, n, regs::DC_START_TIME, 8) {
                self.clock.start_time = le64(&self.mem, usize::from(regs::DC_START_TIME));
            }
            if touches(a, n, regs::DC_SYNC0_CYCLE, 4) {
                self.clock.sync0_cycle = le32(&self.mem, usize::from(regs::DC_SYNC0_CYCLE));
            }
            if touches(a, n, regs::DC_ACTIVATION, 1) {
                let v = self.mem[usize::from(regs::DC_ACTIVATION)];
                self.clock.activate(v, host);
            }
        }
        if let Some(i) = self.sm_index(1) {
            let sm = self.sm(i);
            if sm.enabled() && self.state >= al::PRE_OP && self.state != al::BOOT {
                let last = sm.range().end - 1;
                if (a..a + n).contains(&last) {
                    self.mailbox_received(sm);
                }
            }
        }
        if let Some(i) = self.sm_index(3) {
            let sm = self.sm(i);
            if sm.enabled() && (a..a + n).contains(&(sm.range().end - 1)) {
                self.outputs_written(host);
            }
        }
    }

    /// A logical read/write (LRD 10, LWR 11, LRW 12) of the datagram `data` at logical address
    /// `logical`: returns the working counter increment.
    pub fn logical(&mut self, cmd: u8, logical: u32, data: &mut [u8], host: u64) -> u16 {
        let (mut read_hit, mut write_hit) = (false, false);
        let mut writes: Vec<(u16, Vec<u8>)> = Vec::new();
        let l0 = u64::from(logical);
        let l1 = l0 + data.len() as u64;
        for f in 0..8 {
            let b = usize::from(regs::fmmu(f));
            if self.mem[b + 12] & 1 == 0 {
                continue;
            }
            let lstart = u64::from(le32(&self.mem, b));
            let len = u64::from(le16(&self.mem, b + 4));
            let pstart = u64::from(le16(&self.mem, b + 8));
            let kind = self.mem[b + 11];
            let (s, e) = (lstart.max(l0), (lstart + len).min(l1));
            if s >= e {
                continue;
            }
            let phys = (pstart + (s - lstart)) as u16;
            let dat = (s - l0) as usize..(e - l0) as usize;
            if !self.pd_access_allowed(phys, (e - s) as usize) {
                continue;
            }
            if kind & 1 != 0 && cmd != 11 {
                let mut buf = vec![0u8; dat.len()];
                self.read(phys, &mut buf, host);
                data[dat.clone()].copy_from_slice(&buf);
                read_hit = true;
            }
            if kind & 2 != 0 && cmd != 10 {
                writes.push((phys, data[dat].to_vec()));
                write_hit = true;
            }
        }
        for (phys, d) in writes {
            self.write(phys, &d, host);
        }
        match cmd {
            12 => u16::from(read_hit) + 2 * u16::from(write_hit),
            10 => u16::from(read_hit),
            _ => u16::from(write_hit),
        }
    }

    /// Process data SyncManagers accept access only in SAFE-OP and OP, and only while enabled.
    fn pd_access_allowed(&self, phys: u16, len: usize) -> bool {
        let range = usize::from(phys)..usize::from(phys) + len;
        for usage in [3u8, 4] {
            if let Some(i) = self.sm_index(usage) {
                let sm = self.sm(i);
                let r = sm.range();
                if range.start < r.end.max(r.start + 1) && r.start < range.end {
                    return sm.enabled() && matches!(self.state, al::SAFE_OP | al::OP);
                }
            }
        }
        true
    }

    fn outputs_written(&mut self, host: u64) {
        if !matches!(self.state, al::SAFE_OP | al::OP) {
            return;
        }
        self.stats.pd_events += 1;
        self.wd_armed = true;
        self.wd_last = host;
        self.wd_ok = true;
        let Some(out_sm) = self.sm_index(3).map(|i| self.sm(i)) else {
            return;
        };
        let in_sm = self.sm_index(4).map(|i| self.sm(i));
        let out = self.mem[out_sm.range()].to_vec();
        let in_len = in_sm.map_or(0, |s| usize::from(s.len));
        let inputs = self
            .app
            .outputs(&mut self.od, &out, self.state, host, in_len);
        if let Some(s) = in_sm {
            let r = s.range();
            self.mem[r].copy_from_slice(&inputs[..in_len]);
        }
        self.clock.record_cyclic_frame(host);
    }

    fn watchdog_ns(&self) -> u64 {
        let div = u64::from(le16(&self.mem, usize::from(regs::WATCHDOG_DIVIDER)));
        let t = u64::from(le16(&self.mem, usize::from(regs::WATCHDOG_TIME_PD)));
        t * (div + 2) * 40
    }

    /// Time passes: the process data watchdog.
    pub fn tick(&mut self, host: u64) {
        let enabled = self
            .sm_index(3)
            .map(|i| self.sm(i))
            .is_some_and(|s| s.enabled() && s.control & 0x40 != 0);
        let timeout = self.watchdog_ns();
        if self.wd_armed && enabled && timeout > 0 && host.saturating_sub(self.wd_last) > timeout {
            self.wd_armed = false;
            self.wd_ok = false;
            self.stats.watchdog_expirations += 1;
            self.stats.watchdog_at_ns = host;
            for a in self.app.axes_mut() {
                a.connection_lost();
            }
            if self.state == al::OP {
                self.set_state(al::SAFE_OP, host);
                self.refuse(al_code::SM_WATCHDOG);
            }
        }
    }

    fn refuse(&mut self, code: u16) {
        self.error = true;
        self.code = code;
        self.stats.al_refusals += 1;
    }

    fn set_state(&mut self, s: u8, host: u64) {
        if s != self.state {
            self.stats.al_changes += 1;
        }
        if s == al::OP {
            self.stats.op_since_ns = host;
        }
        if s < al::SAFE_OP || s == al::BOOT {
            self.wd_armed = false;
            self.wd_ok = true;
        }
        if s <= al::INIT {
            self.pending.clear();
            self.sdo = SdoServer::default();
            for i in 0..self.sms.len() {
                self.set_sm_full(i, false);
            }
        }
        if s == al::SAFE_OP && self.state == al::PRE_OP {
            // Valid inputs from the first frame on.
            if let Some(in_sm) = self.sm_index(4).map(|i| self.sm(i)) {
                let len = usize::from(in_sm.len);
                let inputs = self.app.current_inputs(&mut self.od, len);
                let r = in_sm.range();
                self.mem[r].copy_from_slice(&inputs[..len]);
            }
            self.wd_armed = false;
        }
        self.state = s;
    }

    fn al_control(&mut self, v: u16, host: u64) {
        let req = (v & 0x0F) as u8;
        let ack = v & al::ERROR != 0;
        if self.error && !ack {
            return;
        }
        if ack {
            self.error = false;
            self.code = 0;
        }
        let cur = self.state;
        let result = match (cur, req) {
            (_, al::INIT) => Ok(al::INIT),
            (c, r) if c == r => Ok(c),
            (al::INIT, al::PRE_OP) => self.check_mailbox().map(|()| al::PRE_OP),
            (al::PRE_OP, al::SAFE_OP) => self.check_process_data().map(|()| al::SAFE_OP),
            (al::SAFE_OP, al::OP) => Ok(al::OP),
            (al::OP, al::SAFE_OP) => Ok(al::SAFE_OP),
            (al::SAFE_OP | al::OP, al::PRE_OP) => Ok(al::PRE_OP),
            (_, al::BOOT) => Err(al_code::BOOTSTRAP_NOT_SUPPORTED),
            (_, al::PRE_OP | al::SAFE_OP | al::OP) => Err(al_code::INVALID_STATE_CHANGE),
            _ => Err(al_code::UNKNOWN_STATE),
        };
        match result {
            Ok(s) => self.set_state(s, host),
            Err(code) => self.refuse(code),
        }
    }

    fn check_mailbox(&self) -> Result<(), u16> {
        for usage in [1u8, 2] {
            let Some(i) = self.sm_index(usage) else {
                continue;
            };
            let d = self.sms[i];
            let sm = self.sm(i);
            if !(sm.enabled()
                && sm.start == d.start
                && sm.len == d.length
                && sm.control & 0x0F == d.control & 0x0F)
            {
                return Err(al_code::INVALID_MAILBOX_CONFIG);
            }
        }
        Ok(())
    }

    fn check_process_data(&self) -> Result<(), u16> {
        let (out_len, in_len) = match self.spec.kind {
            Kind::Drive => (
                self.od.assigned_bytes(0x1C12),
                self.od.assigned_bytes(0x1C13),
            ),
            Kind::Io => (
                usize::from(self.spec.io_bytes),
                usize::from(self.spec.io_bytes),
            ),
            Kind::Coupler => (0, 0),
        };
        for (usage, len, code) in [
            (3u8, out_len, al_code::INVALID_OUTPUT_CONFIG),
            (4, in_len, al_code::INVALID_INPUT_CONFIG),
        ] {
            let Some(i) = self.sm_index(usage) else {
                continue;
            };
            let d = self.sms[i];
            let sm = self.sm(i);
            let ok = if len == 0 {
                !sm.enabled()
            } else {
                sm.enabled()
                    && usize::from(sm.len) == len
                    && sm.start == d.start
                    && sm.control & 0x0C == d.control & 0x0C
            };
            if !ok {
                return Err(code);
            }
        }
        if self.spec.kind == Kind::Drive {
            let mode = self.od.uint(0x1C32, 1);
            if mode == 2 {
                let c = &self.clock;
                if !(c.present && c.activation & 0x03 == 0x03 && c.sync0_running) {
                    return Err(al_code::INVALID_DC_SYNC_CONFIG);
                }
                if self.od.uint(0x1C32, 2) != c.sync0_cycle {
                    return Err(al_code::INVALID_SYNC_CYCLE_TIME);
                }
            }
        }
        Ok(())
    }

    fn sii_command(&mut self) {
        let ctl = le16(&self.mem, usize::from(regs::SII_CONTROL));
        let addr = le32(&self.mem, usize::from(regs::SII_ADDRESS)) as usize;
        let mut status = 0x0040 | 0x0080; // 8-byte reads, two address bytes
        match (ctl >> 8) & 0x07 {
            0x01 => {
                let mut d = [0u8; 8];
                for (i, b) in d.iter_mut().enumerate() {
                    *b = self.sii.get(2 * addr + i).copied().unwrap_or(0);
                }
                self.put(regs::SII_DATA, &d);
            }
            0x02 => {
                if ctl & 1 != 0 && 2 * addr + 2 <= self.sii.len() {
                    let w = [self.mem[0x0508], self.mem[0x0509]];
                    self.sii[2 * addr..2 * addr + 2].copy_from_slice(&w);
                } else {
                    status |= 1 << 13; // command error
                }
            }
            0x04 => {
                let alias = le16(&self.sii, 8);
                self.put16(regs::STATION_ALIAS, alias);
            }
            _ => {}
        }
        self.put16(regs::SII_CONTROL, status);
    }

    fn mailbox_received(&mut self, sm: SmRegs) {
        self.stats.mailbox_requests += 1;
        let frame = self.mem[sm.range()].to_vec();
        let len = usize::from(le16(&frame, 0)).min(frame.len() - 6);
        let kind = frame[5] & 0x0F;
        let capacity = self
            .sm_index(2)
            .map_or(0, |i| usize::from(self.sms[i].length))
            .saturating_sub(6);
        let response = if kind == 3 {
            self.sdo
                .handle(&mut self.od, self.state, &frame[6..6 + len], capacity)
                .map(|r| (3u8, r))
        } else {
            // Mailbox error reply: service 1 (error), code 2 (unsupported protocol).
            Some((0u8, vec![0x01, 0x00, 0x02, 0x00]))
        };
        if let Some((kind, data)) = response {
            self.mbx_counter = if self.mbx_counter >= 7 {
                1
            } else {
                self.mbx_counter + 1
            };
            let mut m = Vec::with_capacity(6 + data.len());
            m.extend_from_slice(&(data.len() as u16).to_le_bytes());
            m.extend_from_slice(&0u16.to_le_bytes());
            m.push(0);
            m.push(kind | (self.mbx_counter << 4));
            m.extend_from_slice(&data);
            if let Some(i) = self.sm_index(2) {
                if self.sm_full(i) {
                    self.pending.push_back(m);
                } else {
                    self.place_response(m);
                }
            }
        }
    }

    fn place_response(&mut self, m: Vec<u8>) {
        let Some(i) = self.sm_index(2) else {
            return;
        };
        let r = self.sm(i).range();
        let n = m.len().min(r.len());
        self.mem[r.clone()].fill(0);
        self.mem[r.start..r.start + n].copy_from_slice(&m[..n]);
        self.set_sm_full(i, true);
    }
}

#[cfg(test)]
mod tests;
