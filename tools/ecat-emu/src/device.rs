//! What one emulated SubDevice is: its identity, its kind (a coupler without process data, an
//! I/O terminal, a CiA 402 drive with one or more axes), its PDO assignment (fixed or
//! configurable), its distributed clock, and the physics of its axes.
//!
//! A topology is a list of these in bus order ([`Topology`], also read from TOML by the binary).

use serde::Deserialize;

/// The identity object 0x1018 and SII words 0x08..0x0F.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Identity {
    /// Vendor id (ETG-assigned).
    pub vendor_id: u32,
    /// Product code.
    pub product_code: u32,
    /// Revision number.
    #[serde(default)]
    pub revision: u32,
    /// Serial number.
    #[serde(default)]
    pub serial: u32,
}

/// How a drive's PDO assignment (0x1C12/0x1C13) and mapping (0x16xx/0x1Axx) behave.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PdoAssignment {
    /// Writable in PRE-OP (the main device writes its own mapping).
    #[default]
    Configurable,
    /// Read only: every write is refused with abort 0x06010002.
    Fixed,
}

/// The kind of a SubDevice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// A bus coupler (EK1100-like): no mailbox, no process data.
    Coupler,
    /// A digital I/O terminal without mailbox: `io_bytes` of outputs (SM0) and of inputs (SM1);
    /// its inputs echo its outputs inverted.
    Io,
    /// A CiA 402 drive with a CoE mailbox and `axes` axes.
    Drive,
}

/// The physics of one emulated axis (in encoder counts).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AxisPhysics {
    /// Velocity limit (counts/s).
    pub max_velocity: f64,
    /// First-order lag of velocity (CSV) and position (CSP), time constant (s).
    pub tau_s: f64,
    /// CST: acceleration per unit of target torque (counts/s^2 per 0.1 % of rated torque).
    pub accel_per_permille: f64,
    /// CST: viscous friction (1/s).
    pub friction_per_s: f64,
    /// Quick-stop and fault-reaction deceleration (counts/s^2).
    pub quick_stop_decel: f64,
    /// Position at power-on (counts).
    pub initial_position: f64,
}

impl Default for AxisPhysics {
    fn default() -> Self {
        Self {
            max_velocity: 1.0e7,
            tau_s: 0.002,
            accel_per_permille: 1.0e5,
            friction_per_s: 5.0,
            quick_stop_decel: 1.0e8,
            initial_position: 0.0,
        }
    }
}

/// One SubDevice.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeviceSpec {
    /// Name (SII string, object 0x1008).
    pub name: String,
    /// Kind.
    pub kind: Kind,
    /// Identity.
    pub identity: Identity,
    /// Axes of a drive (1..=4); objects of axis `a` sit at 0x6000 + 0x800 * a.
    #[serde(default = "one")]
    pub axes: u8,
    /// PDO assignment of a drive.
    #[serde(default)]
    pub pdo: PdoAssignment,
    /// The drive has object 0x6007 (abort connection option code; optional in CiA 402).
    #[serde(default = "yes")]
    pub has_abort_option: bool,
    /// Bytes of outputs and of inputs of an I/O terminal.
    #[serde(default = "one")]
    pub io_bytes: u8,
    /// The ESC has distributed clocks (64 bit).
    #[serde(default = "yes")]
    pub dc: bool,
    /// Drift of this ESC's local clock against the host clock (parts per million).
    #[serde(default)]
    pub drift_ppm: f64,
    /// Physics of every axis.
    #[serde(default)]
    pub physics: AxisPhysics,
}

fn one() -> u8 {
    1
}
fn yes() -> bool {
    true
}

/// Vendor id the emulator's devices use by default (an unassigned test value).
pub const TEST_VENDOR: u32 = 0x00E0_C0DE;

impl DeviceSpec {
    /// A one-axis drive with a configurable PDO assignment.
    pub fn drive(name: &str) -> Self {
        Self {
            name: name.into(),
            kind: Kind::Drive,
            identity: Identity {
                vendor_id: TEST_VENDOR,
                product_code: 0x0000_0402,
                revision: 1,
                serial: 0,
            },
            axes: 1,
            pdo: PdoAssignment::Configurable,
            has_abort_option: true,
            io_bytes: 0,
            dc: true,
            drift_ppm: 0.0,
            physics: AxisPhysics::default(),
        }
    }

    /// A coupler (no mailbox, no process data).
    pub fn coupler(name: &str) -> Self {
        Self {
            kind: Kind::Coupler,
            identity: Identity {
                vendor_id: TEST_VENDOR,
                product_code: 0x0000_1100,
                revision: 1,
                serial: 0,
            },
            axes: 0,
            has_abort_option: false,
            ..Self::drive(name)
        }
    }

    /// A digital I/O terminal with `bytes` bytes each way.
    pub fn io(name: &str, bytes: u8) -> Self {
        Self {
            kind: Kind::Io,
            identity: Identity {
                vendor_id: TEST_VENDOR,
                product_code: 0x0000_2000 + u32::from(bytes),
                revision: 1,
                serial: 0,
            },
            axes: 0,
            io_bytes: bytes,
            has_abort_option: false,
            dc: false,
            ..Self::drive(name)
        }
    }

    /// With `axes` axes (drives).
    pub fn with_axes(mut self, axes: u8) -> Self {
        self.axes = axes;
        self.identity.product_code = 0x0000_0402 + 0x1_0000 * u32::from(axes.saturating_sub(1));
        self
    }

    /// With a fixed PDO assignment (drives).
    pub fn fixed_pdo(mut self) -> Self {
        self.pdo = PdoAssignment::Fixed;
        self.identity.product_code |= 0x0100_0000;
        self
    }

    /// Whether it has a CoE mailbox.
    pub fn has_mailbox(&self) -> bool {
        self.kind == Kind::Drive
    }

    /// Checks the ranges; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        if self.kind == Kind::Drive && !(1..=4).contains(&self.axes) {
            return Err(format!(
                "{}: axes must be 1..=4, is {}",
                self.name, self.axes
            ));
        }
        if self.kind == Kind::Io && !(1..=64).contains(&self.io_bytes) {
            return Err(format!(
                "{}: io_bytes must be 1..=64, is {}",
                self.name, self.io_bytes
            ));
        }
        if !self.drift_ppm.is_finite() || self.drift_ppm.abs() > 1000.0 {
            return Err(format!("{}: drift_ppm must be within +-1000", self.name));
        }
        if self.name.is_empty() || self.name.len() > 60 {
            return Err("a name must have 1..=60 bytes".into());
        }
        Ok(())
    }
}

/// The SubDevices of a bus, in order.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Topology {
    /// In bus order (the first is next to the main device).
    pub subdevice: Vec<DeviceSpec>,
}

impl Topology {
    /// Parses a topology file's text.
    pub fn parse(text: &str) -> Result<Self, String> {
        let t: Self = toml::from_str(text).map_err(|e| e.to_string())?;
        if t.subdevice.is_empty() || t.subdevice.len() > 64 {
            return Err("1..=64 [[subdevice]] entries are needed".into());
        }
        for d in &t.subdevice {
            d.validate()?;
        }
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topology_from_toml() {
        let t = Topology::parse(
            r#"
[[subdevice]]
name = "coupler"
kind = "coupler"
identity = { vendor_id = 2, product_code = 0x044c2c52 }
[[subdevice]]
name = "axis pair"
kind = "drive"
axes = 2
pdo = "fixed"
identity = { vendor_id = 0xE0C0DE, product_code = 0x402 }
physics = { max_velocity = 5000.0 }
"#,
        )
        .expect("parse");
        assert_eq!(t.subdevice[0].kind, Kind::Coupler);
        assert_eq!(t.subdevice[1].axes, 2);
        assert_eq!(t.subdevice[1].pdo, PdoAssignment::Fixed);
        assert_eq!(t.subdevice[1].physics.max_velocity, 5000.0);
        assert_eq!(t.subdevice[1].physics.tau_s, AxisPhysics::default().tau_s);
        assert!(Topology::parse("[[subdevice]]\nname = \"x\"\nkind = \"drive\"\naxes = 9\nidentity = { vendor_id = 1, product_code = 1 }").is_err());
    }
}
