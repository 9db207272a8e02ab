//! [`Module`]: the validated geometry and calibration of one tactile module, with the
//! precomputed 6x8 map from sensor forces to the wrench and its pseudoinverse.
//!
//! # Conventions
//!
//! All vectors are in the module frame (the URDF frame `tactile_link4`, origin O at the
//! centre of link 4, x along the link). Sensor i sits at r_i and measures one scalar
//! `s_i >= 0`, its compression: the cover pushes on the sensor with `s_i n_i`, so the
//! sensor's force on the cover is `F_S,i = -s_i n_i`. The cover is in equilibrium under
//! F_S,i, its weight F_G (at the centre of mass r_G) and the external force F_sen:
//!
//! ```text
//! F_sen = -F_G - F_res           = sum s_i n_i             - F_G          eqs. (1), (3)
//! tau_p = -tau_res - r_G x F_G   = sum s_i (r_i x n_i)     - r_G x F_G    eqs. (2), (4)
//! ```
//!
//! i.e. `[F_sen; tau_p] + [F_G; r_G x F_G] = A s` with the 6x8 matrix
//! `A = [n_i ; r_i x n_i]` ([`Module::wrench_map`]). Eq. (4) of the paper has no weight
//! torque (its cover's centre of mass is at O); with `com = [0, 0, 0]` the two agree.
//!
//! The one-sided sensors are preloaded by assembly with a self-equilibrated pattern p
//! (`A p = 0`, all `p_i > 0`): the preload shows in every sensor but not in the wrench,
//! and lets each sensor both gain and lose force under a load.

use std::path::Path;

use nalgebra::{SMatrix, SVector, Vector3};

use crate::config::{ConfigError, ContactMode, CoverShapeKind, ModuleConfig};
use crate::contact_point::{CoverGeometry, PointLimits};
use crate::wire::{SENSORS, WireFormat};

/// 6x8 map from sensor compressions to `[force; torque]`.
pub type WrenchMap = SMatrix<f64, 6, SENSORS>;
/// 8x6 pseudoinverse of the wrench map.
pub type WrenchMapPinv = SMatrix<f64, SENSORS, 6>;
/// Eight per-sensor values.
pub type SensorVector = SVector<f64, SENSORS>;

/// Relative tolerance of |n_i| = 1 in the file.
const AXIS_TOLERANCE: f64 = 1e-6;
/// The smallest singular value of A, relative to the largest, below which the arrangement
/// counts as not restraining all 6 degrees of freedom.
const RANK_TOLERANCE: f64 = 1e-6;
/// Relative tolerance of the preload self-equilibrium |A p| <= tol * sum |p_i|.
const PRELOAD_TOLERANCE: f64 = 1e-6;
/// Allowed deviation of a sensor's gain from 1/counts_per_newton.
const GAIN_TOLERANCE: f64 = 0.2;

/// A validated tactile module (see the module docs for the conventions).
#[derive(Clone, Debug)]
pub struct Module {
    config: ModuleConfig,
    wire: WireFormat,
    positions: [Vector3<f64>; SENSORS],
    axes: [Vector3<f64>; SENSORS],
    offsets: SensorVector,
    gains: SensorVector,
    preload: SensorVector,
    a: WrenchMap,
    a_pinv: WrenchMapPinv,
    singular_values: SVector<f64, 6>,
    max_count: u16,
    gravity: Vector3<f64>,
    com: Vector3<f64>,
    contact_point: Vector3<f64>,
    cover_geometry: Option<CoverGeometry>,
    point_limits: PointLimits,
}

impl Module {
    /// Reads, parses and validates a module file.
    ///
    /// ```
    /// let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/tactile/link4.toml");
    /// let module = touchplan_tactile::Module::load(path.as_ref())?;
    /// assert_eq!(module.config().frame, "tactile_link4");
    /// assert!(module.condition_number() < 100.0);
    /// # Ok::<(), touchplan_tactile::ConfigError>(())
    /// ```
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let config = ModuleConfig::read(path)?;
        Self::from_config(config, &path.display().to_string())
    }

    /// Parses and validates TOML text; `file` names the source in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        Self::from_config(ModuleConfig::from_toml_str(text, file)?, file)
    }

    /// Validates a parsed configuration: unit axes, full rank, ranges, calibration that fits
    /// the ADC, a self-equilibrated positive preload. `file` names the source in errors.
    pub fn from_config(config: ModuleConfig, file: &str) -> Result<Self, ConfigError> {
        let bad = |key: &str, reason: String| ConfigError::invalid(file, key, reason);
        let finite3 = |key: &str, v: &[f64; 3]| -> Result<Vector3<f64>, ConfigError> {
            if v.iter().all(|x| x.is_finite()) {
                Ok(Vector3::from(*v))
            } else {
                Err(bad(key, format!("{v:?} has a non-finite component")))
            }
        };
        let positive = |key: &str, v: f64| -> Result<f64, ConfigError> {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(bad(key, format!("{v} must be a finite number > 0")))
            }
        };

        if config.frame.trim().is_empty() {
            return Err(bad(
                "frame",
                "must name the URDF frame of the module".into(),
            ));
        }
        let gravity = finite3("gravity", &config.gravity)?;

        // [can]
        let can = &config.can;
        if can.interface.is_empty() || can.interface.len() > 15 {
            return Err(bad(
                "can.interface",
                format!("{:?} must be 1..=15 characters (IFNAMSIZ)", can.interface),
            ));
        }
        let wire = WireFormat::new(can.ids).map_err(|e| bad("can.ids", e.to_string()))?;
        positive("can.cycle_ms", can.cycle_ms)?;
        positive("can.max_age_ms", can.max_age_ms)?;
        if can.max_age_ms < can.cycle_ms {
            return Err(bad(
                "can.max_age_ms",
                format!(
                    "{} ms is shorter than one cycle ({} ms): every reading would be stale",
                    can.max_age_ms, can.cycle_ms
                ),
            ));
        }

        // [adc]
        if !(1..=12).contains(&config.adc.bits) {
            return Err(bad(
                "adc.bits",
                format!(
                    "{} must be 1..=12 (the wire format carries 12-bit counts)",
                    config.adc.bits
                ),
            ));
        }
        let max_count = (1u16 << config.adc.bits) - 1;

        // [sensor]
        let s = &config.sensor;
        let range = positive("sensor.range_n", s.range_n)?;
        let cpn = positive("sensor.counts_per_newton", s.counts_per_newton)?;
        if !(s.saturation_margin_n.is_finite()
            && s.saturation_margin_n >= 0.0
            && s.saturation_margin_n < range / 2.0)
        {
            return Err(bad(
                "sensor.saturation_margin_n",
                format!(
                    "{} must be in 0..{} (half the range)",
                    s.saturation_margin_n,
                    range / 2.0
                ),
            ));
        }
        if !(s.noise_std_n.is_finite() && s.noise_std_n >= 0.0) {
            return Err(bad(
                "sensor.noise_std_n",
                format!("{} must be >= 0", s.noise_std_n),
            ));
        }

        // [cover]
        if !(config.cover.mass_kg.is_finite() && config.cover.mass_kg >= 0.0) {
            return Err(bad(
                "cover.mass_kg",
                format!("{} must be >= 0", config.cover.mass_kg),
            ));
        }
        let com = finite3("cover.com", &config.cover.com)?;

        let cover = &config.cover;
        let cover_geometry = match cover.shape {
            CoverShapeKind::None => None,
            CoverShapeKind::Cylinder => {
                let need = |key: &str, v: Option<f64>| {
                    v.ok_or_else(|| bad(key, "missing: the cylinder needs it".into()))
                        .and_then(|v| positive(key, v))
                };
                Some(CoverGeometry::Cylinder {
                    radius: need("cover.radius_m", cover.radius_m)?,
                    half_length: need("cover.half_length_m", cover.half_length_m)?,
                })
            }
            CoverShapeKind::Box => {
                let h = cover.half_extents_m.ok_or_else(|| {
                    bad("cover.half_extents_m", "missing: the box needs it".into())
                })?;
                for v in h {
                    positive("cover.half_extents_m", v)?;
                }
                Some(CoverGeometry::Box {
                    half: Vector3::from(h),
                })
            }
        };

        // [contact]
        let contact_point = finite3("contact.point", &config.contact.point)?;
        positive("contact.min_line_force_n", config.contact.min_line_force_n)?;
        let c = &config.contact;
        positive("contact.min_point_force_n", c.min_point_force_n)?;
        positive("contact.max_pitch_m", c.max_pitch_m)?;
        if !(c.max_normal_angle_deg.is_finite()
            && c.max_normal_angle_deg > 0.0
            && c.max_normal_angle_deg < 90.0)
        {
            return Err(bad(
                "contact.max_normal_angle_deg",
                format!("{} must be in (0, 90)", c.max_normal_angle_deg),
            ));
        }
        if c.mode == ContactMode::Cover && cover_geometry.is_none() {
            return Err(bad(
                "contact.mode",
                "\"cover\" (eq. (7)) needs the cover's shape: set cover.shape".into(),
            ));
        }
        let point_limits = PointLimits {
            min_force: c.min_point_force_n,
            max_pitch: c.max_pitch_m,
            min_cos: c.max_normal_angle_deg.to_radians().cos(),
        };

        // [[sensors]]
        if config.sensors.len() != SENSORS {
            return Err(bad(
                "sensors",
                format!(
                    "has {} entries; the module has exactly {SENSORS} sensors",
                    config.sensors.len()
                ),
            ));
        }
        let mut positions = [Vector3::zeros(); SENSORS];
        let mut axes = [Vector3::zeros(); SENSORS];
        let mut offsets = SensorVector::zeros();
        let mut gains = SensorVector::zeros();
        let mut preload = SensorVector::zeros();
        for (i, e) in config.sensors.iter().enumerate() {
            let key = |k: &str| format!("sensors[{i}].{k}");
            positions[i] = finite3(&key("position"), &e.position)?;
            let axis = finite3(&key("axis"), &e.axis)?;
            let norm = axis.norm();
            if (norm - 1.0).abs() > AXIS_TOLERANCE {
                return Err(bad(
                    &key("axis"),
                    format!("{:?} has length {norm}, must be a unit vector", e.axis),
                ));
            }
            axes[i] = axis / norm;
            if !(e.offset_counts.is_finite()
                && e.offset_counts >= 0.0
                && e.offset_counts <= f64::from(max_count))
            {
                return Err(bad(
                    &key("offset_counts"),
                    format!(
                        "{} must be within the ADC's 0..={max_count}",
                        e.offset_counts
                    ),
                ));
            }
            let gain = positive(&key("gain_n_per_count"), e.gain_n_per_count)?;
            let nominal = 1.0 / cpn;
            if (gain / nominal - 1.0).abs() > GAIN_TOLERANCE {
                return Err(bad(
                    &key("gain_n_per_count"),
                    format!(
                        "{gain} is more than {}% off the nominal 1/counts_per_newton = {nominal}",
                        GAIN_TOLERANCE * 100.0
                    ),
                ));
            }
            let full_scale = e.offset_counts + range / gain;
            if full_scale > f64::from(max_count) {
                return Err(bad(
                    &key("gain_n_per_count"),
                    format!(
                        "the range {range} N maps to count {full_scale:.0}, beyond the ADC's {max_count}"
                    ),
                ));
            }
            offsets[i] = e.offset_counts;
            gains[i] = gain;
            let margin = s.saturation_margin_n;
            if !(e.preload_n.is_finite() && e.preload_n > margin && e.preload_n < range - margin) {
                return Err(bad(
                    &key("preload_n"),
                    format!(
                        "{} must lie inside the unsaturated band {margin}..{} N",
                        e.preload_n,
                        range - margin
                    ),
                ));
            }
            preload[i] = e.preload_n;
        }

        let a = wrench_map(&positions, &axes);
        let svd = a.svd(false, false);
        let mut singular_values = svd.singular_values;
        singular_values
            .as_mut_slice()
            .sort_unstable_by(|x, y| y.total_cmp(x));
        let (smax, smin) = (singular_values[0], singular_values[5]);
        // Written so that a NaN singular value also fails.
        if smin.is_nan() || smin <= RANK_TOLERANCE * smax {
            let rank = singular_values
                .iter()
                .filter(|&&v| v > RANK_TOLERANCE * smax)
                .count();
            return Err(bad(
                "sensors",
                format!(
                    "the sensor positions and axes restrain only {rank} of 6 degrees of freedom \
                     (singular values {:?})",
                    singular_values.as_slice()
                ),
            ));
        }
        // Full row rank: A^+ = A^T (A A^T)^-1.
        let gram = a * a.transpose();
        let gram_inv = gram
            .try_inverse()
            .ok_or_else(|| bad("sensors", "the wrench map A A^T is singular".into()))?;
        let a_pinv = a.transpose() * gram_inv;

        let residual = a * preload;
        let scale = preload.abs().sum();
        let (fres, tres) = (
            residual.fixed_rows::<3>(0).norm(),
            residual.fixed_rows::<3>(3).norm(),
        );
        if fres > PRELOAD_TOLERANCE * scale || tres > PRELOAD_TOLERANCE * scale {
            return Err(bad(
                "sensors.preload_n",
                format!(
                    "the preload is not self-equilibrated: it leaves a force of {fres:.3e} N and a \
                     torque of {tres:.3e} N m on the cover (must be zero: A p = 0)"
                ),
            ));
        }

        Ok(Self {
            config,
            wire,
            positions,
            axes,
            offsets,
            gains,
            preload,
            a,
            a_pinv,
            singular_values,
            max_count,
            gravity,
            com,
            contact_point,
            cover_geometry,
            point_limits,
        })
    }

    /// The configuration as read.
    pub fn config(&self) -> &ModuleConfig {
        &self.config
    }

    /// The frame identifiers.
    pub fn wire_format(&self) -> WireFormat {
        self.wire
    }

    /// r_i, the sensor positions (m, module frame).
    pub fn positions(&self) -> &[Vector3<f64>; SENSORS] {
        &self.positions
    }

    /// n_i, the unit compression axes.
    pub fn axes(&self) -> &[Vector3<f64>; SENSORS] {
        &self.axes
    }

    /// ADC counts at 0 N, per sensor.
    pub fn offsets(&self) -> &SensorVector {
        &self.offsets
    }

    /// N per count, per sensor.
    pub fn gains(&self) -> &SensorVector {
        &self.gains
    }

    /// Assembly preload p (N), self-equilibrated.
    pub fn preload(&self) -> &SensorVector {
        &self.preload
    }

    /// The 6x8 map `A = [n_i; r_i x n_i]` from compressions to `[F; tau about O]`.
    pub fn wrench_map(&self) -> &WrenchMap {
        &self.a
    }

    /// Its pseudoinverse `A^T (A A^T)^-1` (minimum-norm sensor forces of a wrench).
    pub fn wrench_map_pinv(&self) -> &WrenchMapPinv {
        &self.a_pinv
    }

    /// Singular values of A, descending (force rows in N, torque rows in N m).
    pub fn singular_values(&self) -> &SVector<f64, 6> {
        &self.singular_values
    }

    /// Condition number of A (largest / smallest singular value), raw units.
    pub fn condition_number(&self) -> f64 {
        self.singular_values[0] / self.singular_values[5]
    }

    /// Condition number of A with its torque rows divided by `length` (m), i.e. torques
    /// expressed as forces at that lever arm: a unit-independent measure of the arrangement.
    pub fn scaled_condition_number(&self, length: f64) -> f64 {
        let mut scaled = self.a;
        for r in 3..6 {
            scaled.row_mut(r).scale_mut(1.0 / length);
        }
        let sv = scaled.singular_values();
        sv.max() / sv.min()
    }

    /// Sensing range (N).
    pub fn range(&self) -> f64 {
        self.config.sensor.range_n
    }

    /// Saturation margin (N).
    pub fn saturation_margin(&self) -> f64 {
        self.config.sensor.saturation_margin_n
    }

    /// Largest ADC count, `2^bits - 1`.
    pub fn max_count(&self) -> u16 {
        self.max_count
    }

    /// Gravity in the world frame (m/s^2).
    pub fn gravity(&self) -> &Vector3<f64> {
        &self.gravity
    }

    /// Cover mass (kg).
    pub fn cover_mass(&self) -> f64 {
        self.config.cover.mass_kg
    }

    /// Cover centre of mass r_G (m, module frame).
    pub fn cover_com(&self) -> &Vector3<f64> {
        &self.com
    }

    /// The fixed contact point (module frame).
    pub fn contact_point(&self) -> &Vector3<f64> {
        &self.contact_point
    }

    /// The cover's shape for eq. (7), if the file describes it.
    pub fn cover_geometry(&self) -> Option<&CoverGeometry> {
        self.cover_geometry.as_ref()
    }

    /// The limits of eq. (7)'s point.
    pub fn point_limits(&self) -> &PointLimits {
        &self.point_limits
    }

    /// Contact point mode.
    pub fn contact_mode(&self) -> ContactMode {
        self.config.contact.mode
    }

    /// Sensor noise standard deviation (N), for the simulator.
    pub fn noise_std(&self) -> f64 {
        self.config.sensor.noise_std_n
    }

    /// Maximum age of a reading before it is stale.
    pub fn max_age(&self) -> std::time::Duration {
        std::time::Duration::from_secs_f64(self.config.can.max_age_ms * 1e-3)
    }
}

/// `A = [n_i; r_i x n_i]`, column i for sensor i.
pub fn wrench_map(
    positions: &[Vector3<f64>; SENSORS],
    axes: &[Vector3<f64>; SENSORS],
) -> WrenchMap {
    let mut a = WrenchMap::zeros();
    for i in 0..SENSORS {
        let t = positions[i].cross(&axes[i]);
        a.fixed_view_mut::<3, 1>(0, i).copy_from(&axes[i]);
        a.fixed_view_mut::<3, 1>(3, i).copy_from(&t);
    }
    a
}
