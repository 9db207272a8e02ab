//! From a [`Reading`] to the external [`Wrench`] on the cover: eqs. (1)-(5), with gravity
//! compensation of the cover, saturation flags and a [`Tare`].
//!
//! Per reading: counts -> sensor compressions `s_i = gain_i (count_i - offset_i) - tare_i`
//! -> `F_res`, `tau_res` (eqs. (1), (2)) -> `F_sen`, `tau_p` (eqs. (3), (4), with the
//! cover's weight rotated into the module frame) -> the line point r_hat (eq. (5)).
//! Fixed-size nalgebra only: no allocation, no locks, no I/O.

use nalgebra::{Isometry3, Rotation3, SVector, Vector3};

use crate::config::ContactMode;
use crate::contact_point::cover_point;
use crate::module::{Module, SensorVector};
use crate::wire::{Reading, SENSORS};

/// Invalid input to the wrench computation (nothing is computed).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum WrenchError {
    /// The orientation of the module frame contains NaN or infinity.
    #[error("the module orientation has a non-finite entry")]
    NonFiniteOrientation,
    /// A sensor force given directly is NaN or infinite.
    #[error("sensor {0}: force is not finite")]
    NonFiniteForce(usize),
    /// A load given to the simulator is NaN or infinite.
    #[error("the load has a non-finite component")]
    NonFiniteLoad,
}

/// The external wrench on the cover, in the module frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wrench {
    /// F_sen, the external force on the cover (N), eq. (3).
    pub force: Vector3<f64>,
    /// tau_p, the torque of the external load about the origin O (N m), eq. (4).
    pub torque: Vector3<f64>,
    /// r_hat: the point of the line of action closest to O (m), eq. (5); `None` when
    /// |F_sen| is below `contact.min_line_force_n`.
    pub line_point: Option<Vector3<f64>>,
    /// The contact point handed downstream (the centre of link 4 unless configured).
    pub contact_point: Vector3<f64>,
    /// Eq. (7): the point on the cover where the wrench axis enters it, when the module resolves
    /// it (a single, unsaturated force pressing into the cover, see [`crate::contact_point`]);
    /// computed whenever the module file describes the cover's shape.
    pub cover_point: Option<Vector3<f64>>,
    /// `contact_point` is `cover_point` (contact mode `cover` and the point resolved).
    pub contact_point_resolved: bool,
    /// F_res, the resultant of the sensors' forces on the cover, eq. (1).
    pub resultant_force: Vector3<f64>,
    /// tau_res, their torque about O, eq. (2).
    pub resultant_torque: Vector3<f64>,
    /// s_i, the sensor compressions after calibration and tare (N).
    pub sensor_forces: [f64; SENSORS],
    /// Bit i: sensor i is within the margin of its range (top).
    pub saturated_high: u8,
    /// Bit i: sensor i is within the margin of 0 (one-sided bottom).
    pub saturated_low: u8,
    /// Rolling counter of the reading.
    pub counter: u8,
}

impl Wrench {
    /// Bit i: sensor i saturated at either end.
    pub fn saturated(&self) -> u8 {
        self.saturated_high | self.saturated_low
    }

    /// `true` if any sensor is saturated: the wrench is then a lower bound, not a measurement.
    pub fn is_saturated(&self) -> bool {
        self.saturated() != 0
    }

    /// The torque of the external load about `point` (module frame): `tau_p - point x F_sen`.
    pub fn torque_about(&self, point: &Vector3<f64>) -> Vector3<f64> {
        self.torque - point.cross(&self.force)
    }

    /// Every vector and point rotated by `rotation` (module -> world orientation): axes of the
    /// world, but points still relative to O and the torque still about O.
    pub fn rotated(&self, rotation: &Rotation3<f64>) -> Self {
        Self {
            force: rotation * self.force,
            torque: rotation * self.torque,
            line_point: self.line_point.map(|p| rotation * p),
            contact_point: rotation * self.contact_point,
            cover_point: self.cover_point.map(|p| rotation * p),
            resultant_force: rotation * self.resultant_force,
            resultant_torque: rotation * self.resultant_torque,
            ..*self
        }
    }

    /// Into the world frame with the module pose `pose` (module -> world): vectors rotated,
    /// points (`line_point`, `contact_point`) transformed to world coordinates; the torques
    /// stay about O (now at `pose.translation`), in world axes.
    pub fn to_world(&self, pose: &Isometry3<f64>) -> Self {
        let rotation = pose.rotation.to_rotation_matrix();
        let mut w = self.rotated(&rotation);
        let t = pose.translation.vector;
        w.line_point = w.line_point.map(|p| p + t);
        w.cover_point = w.cover_point.map(|p| p + t);
        w.contact_point += t;
        w
    }
}

/// Per-sensor force offsets (N) found by [`Tare`], subtracted after calibration.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct TareOffsets(pub [f64; SENSORS]);

/// Computes the wrench of each reading (eqs. (1)-(5)).
///
/// ```
/// use nalgebra::Rotation3;
/// use touchplan_tactile::{Load, Module, SensorModel, WrenchEstimator};
/// let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/tactile/link4.toml");
/// let module = Module::load(path.as_ref())?;
/// // 5 N pushing down at a point on top of the cover, module frame level with the world.
/// let load = Load::force_at([0.0, 0.0, -5.0].into(), [0.05, 0.0, 0.05].into());
/// let up = Rotation3::identity();
/// let forces = SensorModel::new(&module).sensor_forces(&load, &up)?.forces;
/// let w = WrenchEstimator::new(&module).estimate_from_forces(&forces, &up, 0)?;
/// assert!((w.force - load.force).norm() < 1e-9);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Debug)]
pub struct WrenchEstimator {
    module: Module,
    tare: SensorVector,
    /// m g in the world frame.
    weight_world: Vector3<f64>,
}

impl WrenchEstimator {
    /// An estimator with no tare.
    pub fn new(module: &Module) -> Self {
        Self {
            module: module.clone(),
            tare: SensorVector::zeros(),
            weight_world: module.gravity() * module.cover_mass(),
        }
    }

    /// The module description.
    pub fn module(&self) -> &Module {
        &self.module
    }

    /// Sets the tare offsets (from [`Tare`]).
    pub fn set_tare(&mut self, tare: &TareOffsets) {
        self.tare = SensorVector::from(tare.0);
    }

    /// The tare offsets in use.
    pub fn tare(&self) -> TareOffsets {
        TareOffsets(self.tare.into())
    }

    /// Calibrated absolute compressions `gain_i (count_i - offset_i)` (N), before tare.
    pub fn calibrate(&self, counts: &[u16; SENSORS]) -> [f64; SENSORS] {
        let m = &self.module;
        let mut s = [0.0; SENSORS];
        for (i, out) in s.iter_mut().enumerate() {
            *out = m.gains()[i] * (f64::from(counts[i]) - m.offsets()[i]);
        }
        s
    }

    /// The wrench of one reading. `orientation` rotates module-frame vectors into the world
    /// frame (from the joint state and forward kinematics of link 4).
    pub fn estimate(
        &self,
        reading: &Reading,
        orientation: &Rotation3<f64>,
    ) -> Result<Wrench, WrenchError> {
        let s = self.calibrate(&reading.counts);
        self.estimate_from_forces(&s, orientation, reading.counter)
    }

    /// The wrench from calibrated absolute compressions (N, before tare), e.g. a simulator's
    /// noise-free forces.
    pub fn estimate_from_forces(
        &self,
        forces: &[f64; SENSORS],
        orientation: &Rotation3<f64>,
        counter: u8,
    ) -> Result<Wrench, WrenchError> {
        // A sum is finite only if every term is (NaN and inf propagate): one branch each.
        if !orientation.matrix().sum().is_finite() {
            return Err(WrenchError::NonFiniteOrientation);
        }
        // Checked after the tare: a non-finite tare offset must not pass either.
        let s = SensorVector::from(*forces) - self.tare;
        if !s.sum().is_finite() {
            let i = s.iter().position(|f| !f.is_finite()).unwrap_or(0);
            return Err(WrenchError::NonFiniteForce(i));
        }
        let m = &self.module;
        let (range, margin) = (m.range(), m.saturation_margin());
        let mut high = 0u8;
        let mut low = 0u8;
        for (i, &f) in forces.iter().enumerate() {
            if f >= range - margin {
                high |= 1 << i;
            }
            if f <= margin {
                low |= 1 << i;
            }
        }

        // Compression-space wrench A s = [sum s_i n_i; sum s_i r_i x n_i] = -[F_res; tau_res].
        let a = m.wrench_map();
        let mut a_s = SVector::<f64, 6>::zeros();
        for i in 0..SENSORS {
            a_s += a.column(i) * s[i];
        }
        // eq. (1): F_res = sum F_S,i with F_S,i = -s_i n_i (sensor i on the cover).
        let resultant_force = -a_s.fixed_rows::<3>(0).into_owned();
        // eq. (2): tau_res = sum r_i x F_S,i.
        let resultant_torque = -a_s.fixed_rows::<3>(3).into_owned();
        // Weight of the cover in the module frame, at its centre of mass.
        let weight = orientation.inverse_transform_vector(&self.weight_world);
        // eq. (3): F_sen + F_G + F_res = 0.
        let force = -weight - resultant_force;
        // eq. (4): tau_p + tau_res (+ r_G x F_G) = 0.
        let torque = -resultant_torque - m.cover_com().cross(&weight);
        let line_point = line_point(&force, &torque, m.config().contact.min_line_force_n);
        let cover_point = match m.cover_geometry() {
            Some(g) if high | low == 0 => cover_point(&force, &torque, g, m.point_limits()).ok(),
            _ => None,
        };
        let (contact_point, contact_point_resolved) =
            match (m.contact_mode(), line_point, cover_point) {
                (ContactMode::LinePoint, Some(p), _) => (p, false),
                (ContactMode::Cover, _, Some(p)) => (p, true),
                _ => (*m.contact_point(), false),
            };
        Ok(Wrench {
            force,
            torque,
            line_point,
            contact_point,
            cover_point,
            contact_point_resolved,
            resultant_force,
            resultant_torque,
            sensor_forces: s.into(),
            saturated_high: high,
            saturated_low: low,
            counter,
        })
    }
}

/// eq. (5): r_hat, the point of the line of action of `force` closest to O.
///
/// Computed as `F x tau / |F|^2`, which is eq. (5),
/// `r_hat = (F x tau)/|F x tau| * |tau|/|F|`, whenever tau is perpendicular to F (the torque
/// of a single force always is); when a measured tau has a component along F (noise, or a
/// couple), this is the point of the wrench axis closest to O, and it stays defined for
/// tau = 0 (r_hat = 0) where eq. (5) is 0/0. `None` if |F| < `min_force`.
pub fn line_point(
    force: &Vector3<f64>,
    torque: &Vector3<f64>,
    min_force: f64,
) -> Option<Vector3<f64>> {
    let f2 = force.norm_squared();
    if f2 < min_force * min_force || f2 == 0.0 {
        return None;
    }
    Some(force.cross(torque) / f2)
}

/// Tare at rest: averages N readings and finds per-sensor offsets that make the
/// gravity-compensated wrench zero.
///
/// The offsets are the minimum-norm correction `A^+ (A s_mean - w_G)`, where `w_G` is the
/// wrench the sensors must carry for the cover's weight alone (averaged over the
/// orientations seen). Only the 6 wrench components are observable: the part of each
/// sensor's bias that lies in the null space of A (like the preload) is left alone, and
/// does not affect the wrench anyway. Allocation-free.
#[derive(Clone, Debug)]
pub struct Tare {
    samples: usize,
    seen: usize,
    sum_s: SensorVector,
    sum_w: SVector<f64, 6>,
}

impl Tare {
    /// A tare over `samples` readings (at least 1).
    pub fn new(samples: usize) -> Self {
        Self {
            samples: samples.max(1),
            seen: 0,
            sum_s: SensorVector::zeros(),
            sum_w: SVector::zeros(),
        }
    }

    /// Readings taken so far.
    pub fn seen(&self) -> usize {
        self.seen
    }

    /// Readings needed.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Adds one reading taken at rest with the module at `orientation`; returns the offsets
    /// once `samples` readings are in (apply them with [`WrenchEstimator::set_tare`]).
    pub fn push(
        &mut self,
        estimator: &WrenchEstimator,
        reading: &Reading,
        orientation: &Rotation3<f64>,
    ) -> Result<Option<TareOffsets>, WrenchError> {
        if !orientation.matrix().iter().all(|x| x.is_finite()) {
            return Err(WrenchError::NonFiniteOrientation);
        }
        let m = estimator.module();
        let s = SensorVector::from(estimator.calibrate(&reading.counts));
        let weight = orientation.inverse_transform_vector(&estimator.weight_world);
        let tau_g = m.cover_com().cross(&weight);
        self.sum_s += s;
        self.sum_w +=
            SVector::<f64, 6>::new(weight.x, weight.y, weight.z, tau_g.x, tau_g.y, tau_g.z);
        self.seen += 1;
        if self.seen < self.samples {
            return Ok(None);
        }
        let n = self.seen as f64;
        let residual = m.wrench_map() * (self.sum_s / n) - self.sum_w / n;
        let offsets = m.wrench_map_pinv() * residual;
        Ok(Some(TareOffsets(offsets.into())))
    }
}
