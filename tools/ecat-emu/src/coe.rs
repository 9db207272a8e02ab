//! The CoE SDO server (ETG.1000.6 "CANopen over EtherCAT", the SDO protocol of CiA 301):
//! expedited, normal and segmented download and upload, and aborts.
//!
//! A request arrives as one mailbox frame (6-byte mailbox header, 2-byte CoE header, the SDO);
//! [`SdoServer::handle`] returns the response frame (without the mailbox header, which the ESC
//! adds). Command specifiers (byte 8 of a mailbox frame, bits 5..7):
//!
//! | request | ccs | response |
//! |---|---|---|
//! | download initiate (expedited `e = 1`, or normal with the size and the first data) | 1 | 0x60 |
//! | download segment (toggle bit 4, last bit 0, `nnn` unused bytes of a 7-byte segment) | 0 | 0x20 / 0x30 |
//! | upload initiate | 2 | 0x43..0x4F expedited (`nn` unused), 0x41 normal with the size |
//! | upload segment (toggle) | 3 | segment: toggle, `nnn`, last |
//! | abort | 4 | none |

use crate::od::{Od, abort};

/// CoE service: SDO request.
pub const SERVICE_SDO_REQUEST: u16 = 2;
/// CoE service: SDO response.
pub const SERVICE_SDO_RESPONSE: u16 = 3;

#[derive(Debug, Clone)]
struct Upload {
    data: Vec<u8>,
    at: usize,
    toggle: bool,
}

#[derive(Debug, Clone)]
struct Download {
    index: u16,
    sub: u8,
    size: usize,
    data: Vec<u8>,
    toggle: bool,
}

/// Counters of the server.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SdoStats {
    /// Requests handled.
    pub requests: u64,
    /// Aborts sent.
    pub aborts: u64,
    /// Segments sent or received.
    pub segments: u64,
}

/// One SDO server (per SubDevice).
#[derive(Debug, Clone, Default)]
pub struct SdoServer {
    upload: Option<Upload>,
    download: Option<Download>,
    /// Counters.
    pub stats: SdoStats,
}

fn response(cmd: u8, index: u16, sub: u8, tail: &[u8]) -> Vec<u8> {
    let mut r = Vec::with_capacity(10 + tail.len());
    r.extend_from_slice(&(SERVICE_SDO_RESPONSE << 12).to_le_bytes());
    r.push(cmd);
    r.extend_from_slice(&index.to_le_bytes());
    r.push(sub);
    r.extend_from_slice(tail);
    r
}

fn abort_frame(index: u16, sub: u8, code: u32) -> Vec<u8> {
    let mut r = Vec::with_capacity(10);
    r.extend_from_slice(&(SERVICE_SDO_REQUEST << 12).to_le_bytes());
    r.push(0x80);
    r.extend_from_slice(&index.to_le_bytes());
    r.push(sub);
    r.extend_from_slice(&code.to_le_bytes());
    r
}

impl SdoServer {
    /// Handles the CoE part `coe` of a mailbox frame (CoE header first) in AL state `state`;
    /// `capacity` is the mailbox's data capacity (its size minus the 6-byte header). Returns
    /// the CoE part of the response, if any.
    pub fn handle(
        &mut self,
        od: &mut Od,
        state: u8,
        coe: &[u8],
        capacity: usize,
    ) -> Option<Vec<u8>> {
        if coe.len() < 3 {
            return None;
        }
        let service = u16::from_le_bytes([coe[0], coe[1]]) >> 12;
        if service != SERVICE_SDO_REQUEST {
            return None;
        }
        self.stats.requests += 1;
        let cmd = coe[2];
        let field = |a: usize, b: usize| coe.get(a..b);
        let index = field(3, 5).map_or(0, |b| u16::from_le_bytes([b[0], b[1]]));
        let sub = coe.get(5).copied().unwrap_or(0);
        let r = match cmd >> 5 {
            1 => self.download_initiate(od, state, cmd, index, sub, coe),
            0 => self.download_segment(od, state, cmd, coe),
            2 => self.upload_initiate(od, index, sub, cmd, capacity),
            3 => self.upload_segment(cmd, capacity),
            4 => {
                self.upload = None;
                self.download = None;
                return None;
            }
            _ => Err((index, sub, abort::COMMAND)),
        };
        Some(r.unwrap_or_else(|(i, s, code)| {
            self.stats.aborts += 1;
            self.upload = None;
            self.download = None;
            abort_frame(i, s, code)
        }))
    }

    fn download_initiate(
        &mut self,
        od: &mut Od,
        state: u8,
        cmd: u8,
        index: u16,
        sub: u8,
        coe: &[u8],
    ) -> Result<Vec<u8>, (u16, u8, u32)> {
        self.download = None;
        let fail = |code| (index, sub, code);
        if cmd & 0x10 != 0 {
            return Err(fail(abort::UNSUPPORTED_ACCESS)); // complete access
        }
        let expedited = cmd & 0x02 != 0;
        let sized = cmd & 0x01 != 0;
        if expedited {
            let len = if sized {
                4 - usize::from((cmd >> 2) & 0x03)
            } else {
                4
            };
            let data = coe.get(6..6 + len).ok_or(fail(abort::LENGTH))?;
            od.write(index, sub, data, state).map_err(fail)?;
            return Ok(response(0x60, index, sub, &[0; 4]));
        }
        let size = coe
            .get(6..10)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
            .ok_or(fail(abort::LENGTH))?;
        let first = coe.get(10..).unwrap_or(&[]);
        if first.len() >= size {
            od.write(index, sub, &first[..size], state).map_err(fail)?;
        } else {
            // Check that the object exists and may be written before taking segments.
            od.read(index, sub).map_err(fail)?;
            self.download = Some(Download {
                index,
                sub,
                size,
                data: first.to_vec(),
                toggle: false,
            });
        }
        Ok(response(0x60, index, sub, &[0; 4]))
    }

    fn download_segment(
        &mut self,
        od: &mut Od,
        state: u8,
        cmd: u8,
        coe: &[u8],
    ) -> Result<Vec<u8>, (u16, u8, u32)> {
        let Some(mut d) = self.download.take() else {
            return Err((0, 0, abort::COMMAND));
        };
        let fail = |code| (d.index, d.sub, code);
        let toggle = cmd & 0x10 != 0;
        if toggle != d.toggle {
            return Err(fail(abort::TOGGLE));
        }
        let mut data = coe.get(3..).unwrap_or(&[]);
        if data.len() == 7 {
            data = &data[..7 - usize::from((cmd >> 1) & 0x07)];
        }
        d.data.extend_from_slice(data);
        self.stats.segments += 1;
        let last = cmd & 0x01 != 0;
        let mut r = Vec::with_capacity(10);
        r.extend_from_slice(&(SERVICE_SDO_RESPONSE << 12).to_le_bytes());
        r.push(0x20 | if toggle { 0x10 } else { 0 });
        r.extend_from_slice(&[0; 7]);
        if last {
            if d.data.len() != d.size {
                return Err(fail(abort::LENGTH));
            }
            od.write(d.index, d.sub, &d.data, state).map_err(fail)?;
        } else {
            d.toggle = !d.toggle;
            self.download = Some(d);
        }
        Ok(r)
    }

    fn upload_initiate(
        &mut self,
        od: &Od,
        index: u16,
        sub: u8,
        cmd: u8,
        capacity: usize,
    ) -> Result<Vec<u8>, (u16, u8, u32)> {
        self.upload = None;
        if cmd & 0x10 != 0 {
            return Err((index, sub, abort::UNSUPPORTED_ACCESS));
        }
        let data = od.read(index, sub).map_err(|c| (index, sub, c))?;
        if data.len() <= 4 {
            let unused = 4 - data.len() as u8;
            let mut tail = [0u8; 4];
            tail[..data.len()].copy_from_slice(data);
            return Ok(response(0x43 | (unused << 2), index, sub, &tail));
        }
        let room = capacity.saturating_sub(10);
        let first = data.len().min(room);
        let mut tail = (data.len() as u32).to_le_bytes().to_vec();
        tail.extend_from_slice(&data[..first]);
        if first < data.len() {
            self.upload = Some(Upload {
                data: data.to_vec(),
                at: first,
                toggle: false,
            });
        }
        Ok(response(0x41, index, sub, &tail))
    }

    fn upload_segment(&mut self, cmd: u8, capacity: usize) -> Result<Vec<u8>, (u16, u8, u32)> {
        let Some(mut u) = self.upload.take() else {
            return Err((0, 0, abort::COMMAND));
        };
        let toggle = cmd & 0x10 != 0;
        if toggle != u.toggle {
            return Err((0, 0, abort::TOGGLE));
        }
        let room = capacity.saturating_sub(3);
        let chunk = (u.data.len() - u.at).min(room);
        let last = u.at + chunk == u.data.len();
        let unused = 7usize.saturating_sub(chunk) as u8;
        let mut r = Vec::with_capacity(3 + chunk.max(7));
        r.extend_from_slice(&(SERVICE_SDO_RESPONSE << 12).to_le_bytes());
        r.push(if toggle { 0x10 } else { 0 } | (unused << 1) | u8::from(last));
        r.extend_from_slice(&u.data[u.at..u.at + chunk]);
        r.resize(3 + chunk.max(7), 0);
        self.stats.segments += 1;
        u.at += chunk;
        u.toggle = !u.toggle;
        if !last {
            self.upload = Some(u);
        }
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::device::DeviceSpec;
    use crate::regs::al;

    fn req(cmd: u8, index: u16, sub: u8, tail: &[u8]) -> Vec<u8> {
        let mut r = (SERVICE_SDO_REQUEST << 12).to_le_bytes().to_vec();
        r.push(cmd);
        r.extend_from_slice(&index.to_le_bytes());
        r.push(sub);
        r.extend_from_slice(tail);
        r
    }

    fn setup() -> (SdoServer, Od) {
        (
            SdoServer::default(),
            Od::new(&DeviceSpec::drive("drive-under-test")),
        )
    }

    #[test]
    fn expedited_download_and_upload() {
        let (mut s, mut od) = setup();
        // 2 bytes: n = 2 unused -> 0x2B
        let r = s
            .handle(
                &mut od,
                al::PRE_OP,
                &req(0x2B, 0x6007, 0, &[3, 0, 0, 0]),
                122,
            )
            .expect("response");
        assert_eq!(r[2], 0x60);
        assert_eq!(od.int(0x6007, 0), 3);
        let r = s
            .handle(&mut od, al::PRE_OP, &req(0x40, 0x6007, 0, &[0; 4]), 122)
            .expect("up");
        assert_eq!(r[2], 0x4B, "expedited, size indicated, 2 bytes unused");
        assert_eq!(&r[6..8], &[3, 0]);
        let r = s
            .handle(&mut od, al::PRE_OP, &req(0x40, 0x1018, 1, &[0; 4]), 122)
            .expect("up");
        assert_eq!(r[2], 0x43);
        assert_eq!(
            u32::from_le_bytes([r[6], r[7], r[8], r[9]]),
            crate::device::TEST_VENDOR
        );
    }

    #[test]
    fn aborts_carry_the_code() {
        let (mut s, mut od) = setup();
        let code = |r: &[u8]| {
            assert_eq!(r[2], 0x80);
            u32::from_le_bytes([r[6], r[7], r[8], r[9]])
        };
        let r = s
            .handle(&mut od, al::PRE_OP, &req(0x40, 0x7777, 0, &[0; 4]), 122)
            .expect("r");
        assert_eq!(code(&r), abort::NO_OBJECT);
        let r = s
            .handle(&mut od, al::PRE_OP, &req(0x23, 0x1018, 1, &[0; 4]), 122)
            .expect("r");
        assert_eq!(code(&r), abort::READ_ONLY);
        let r = s
            .handle(&mut od, al::OP, &req(0x2F, 0x1C12, 0, &[0; 4]), 122)
            .expect("r");
        assert_eq!(code(&r), abort::DEVICE_STATE);
        let r = s
            .handle(&mut od, al::PRE_OP, &req(0xE0, 0x1000, 0, &[0; 4]), 122)
            .expect("r");
        assert_eq!(code(&r), abort::COMMAND);
    }

    /// The 200-byte vendor object through a 122-byte mailbox: a normal upload with the first
    /// 112 bytes, then segments with alternating toggle until the last bit.
    #[test]
    fn segmented_upload_and_download() {
        let (mut s, mut od) = setup();
        let expect: Vec<u8> = (0..200u8).collect();
        let r = s
            .handle(&mut od, al::PRE_OP, &req(0x40, 0x2100, 0, &[0; 4]), 122)
            .expect("init");
        assert_eq!(r[2], 0x41);
        assert_eq!(u32::from_le_bytes([r[6], r[7], r[8], r[9]]), 200);
        let mut got = r[10..].to_vec();
        assert_eq!(got.len(), 112);
        let mut toggle = 0u8;
        loop {
            let r = s
                .handle(
                    &mut od,
                    al::PRE_OP,
                    &(SERVICE_SDO_REQUEST << 12)
                        .to_le_bytes()
                        .iter()
                        .copied()
                        .chain([0x60 | toggle << 4, 0, 0, 0, 0, 0, 0, 0])
                        .collect::<Vec<_>>(),
                    122,
                )
                .expect("segment");
            assert_eq!(r[2] & 0x10, toggle << 4);
            let mut data = &r[3..];
            if data.len() == 7 {
                data = &data[..7 - usize::from((r[2] >> 1) & 7)];
            }
            got.extend_from_slice(data);
            if r[2] & 1 != 0 {
                break;
            }
            toggle ^= 1;
        }
        assert_eq!(got, expect);
        // a wrong toggle aborts
        s.handle(&mut od, al::PRE_OP, &req(0x40, 0x2100, 0, &[0; 4]), 50)
            .expect("init");
        let r = s
            .handle(&mut od, al::PRE_OP, &req(0x70, 0, 0, &[0; 4]), 50)
            .expect("bad toggle");
        assert_eq!(u32::from_le_bytes([r[6], r[7], r[8], r[9]]), abort::TOGGLE);
        // download of 20 bytes: normal initiate with 10, then a segment of 7 and one of 3
        let new: Vec<u8> = (100..120u8).collect();
        let mut init = (20u32).to_le_bytes().to_vec();
        init.extend_from_slice(&new[..10]);
        let r = s
            .handle(&mut od, al::PRE_OP, &req(0x21, 0x2100, 0, &init), 122)
            .expect("dl");
        assert_eq!(r[2], 0x60);
        let seg = |cmd: u8, data: &[u8]| {
            let mut v = (SERVICE_SDO_REQUEST << 12).to_le_bytes().to_vec();
            v.push(cmd);
            v.extend_from_slice(data);
            v.resize(3 + data.len().max(7), 0);
            v
        };
        let r = s
            .handle(&mut od, al::PRE_OP, &seg(0x00, &new[10..17]), 122)
            .expect("seg1");
        assert_eq!(r[2], 0x20);
        // 3 data bytes in a 7-byte segment: nnn = 4, toggle 1, last
        let r = s
            .handle(
                &mut od,
                al::PRE_OP,
                &seg(0x10 | 4 << 1 | 1, &new[17..20]),
                122,
            )
            .expect("seg2");
        assert_eq!(r[2], 0x30);
        assert_eq!(od.read(0x2100, 0).expect("read"), &new[..]);
    }
}
