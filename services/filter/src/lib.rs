//! Contact-force filtering for touchplan: turns the raw force of a tactile module into the
//! filtered sensor force `F_sen` and the internal contact force `F_p` the planner feeds back
//! (paper Sec. IV-E.4 and IV-E.5).
//!
//! - [`FilterSpec`] / [`Sos`]: Butterworth or Bessel low-pass design (analog prototype,
//!   pre-warped bilinear transform, second-order sections), matching scipy's
//!   `butter/bessel(..., output='sos')` section for section.
//! - [`SosFilter`]: one channel, transposed direct form II per section in f64 (the paper's
//!   order-8 filter is unstable in direct form in f32 and loses precision in f64), the same
//!   arithmetic as scipy's `sosfilt` (bit-identical outputs for the same coefficients); [`SosFilter::reset_to_steady_state`] is `sosfilt_zi(sos) * x`.
//! - [`VectorFilter`]: the same low-pass on three force components, warm-started.
//! - [`DirectionFilter`]: rate limit on the rotation of the unit force vector.
//! - [`threshold`]: eq. (35).
//! - [`ContactFilter`] + [`ContactFilterConfig`]: the per-module pipeline the filter stage
//!   steps at 1 kHz, and its TOML configuration (`config/filter/default.toml`).
//! - [`stage::ContactStage`]: the filter stage's cycle ([`touchplan_runtime::cycle::CycleStep`]);
//!   [`ports`]: the stage binary's iceoryx2 wiring of it.
//!
//! Every `step` works on fixed-size state: no allocation, no locking, no logging. A non-finite
//! input is rejected and the previous output held; NaN never propagates.
//!
//! The paper's filter (Butterworth, order 8, 10 Hz at 1 kHz) lags about 82 ms (group delay at
//! DC) and overshoots a step by about 16%: the paper names the filter design as the main
//! influence on the planner's stability, so kind, order and cutoff are configuration.
//!
//! ```
//! use nalgebra::Vector3;
//! use touchplan_filter::{ContactFilter, ContactFilterConfig};
//!
//! let mut filter = ContactFilter::new(&ContactFilterConfig::default())?;
//! for _ in 0..1000 {
//!     let out = filter.step(Vector3::new(0.0, 0.0, 12.0));
//!     assert!((out.f_p.z - 10.0).abs() < 1e-6); // |F_sen| - F_th
//! }
//! # Ok::<(), touchplan_filter::ValidationError>(())
//! ```
#![forbid(unsafe_code)]

mod config;
mod contact;
mod design;
mod direction;
mod sos;
mod threshold;
mod vector;

pub mod ports;
pub mod stage;

pub use config::{ConfigError, ContactFilterConfig, ValidationError};
pub use contact::{ContactFilter, ContactForces};
pub use design::{DesignError, FilterKind, FilterSpec};
pub use direction::{
    ANTIPODAL_SIN_EPSILON, DirectionError, DirectionFilter, ZERO_FORCE_EPSILON_N, angle_between,
};
pub use sos::{MAX_ORDER, MAX_SECTIONS, Sos, SosError, SosFilter};
pub use threshold::threshold;
pub use vector::VectorFilter;
