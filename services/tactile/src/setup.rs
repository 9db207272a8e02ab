//! What a tactile stage is built from: [`Setup`], the module's configuration and the robot
//! model, loaded and checked against each other before the stage starts.
//!
//! ```
//! use touchplan_tactile::setup::Setup;
//!
//! let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
//! let config = format!("{root}/config/tactile/link4.toml");
//! let urdf = format!("{root}/config/robot/crops9.urdf");
//! let setup = Setup::load(config.as_ref(), urdf.as_ref())?;
//! assert_eq!(setup.module.config().frame, "tactile_link4");
//! # Ok::<(), touchplan_tactile::setup::SetupError>(())
//! ```

use crate::Module;
use crate::config::ConfigError;
use std::path::Path;
use touchplan_kinematics::{Chain, LinkRef, ModelError};

/// Why a tactile stage cannot be set up (each names the file and the reason).
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The module's configuration is invalid.
    #[error("loading {file}: {source}")]
    Module {
        /// The configuration file.
        file: String,
        /// What is wrong.
        source: Box<ConfigError>,
    },
    /// The robot model cannot be loaded.
    #[error("loading {file}: {source}")]
    Model {
        /// The URDF.
        file: String,
        /// What is wrong.
        source: Box<ModelError>,
    },
    /// The module's frame is not a link of the robot model.
    #[error("{config}: frame = {frame:?} is not a link of {urdf}")]
    Frame {
        /// The configuration file.
        config: String,
        /// Its `frame`.
        frame: String,
        /// The URDF.
        urdf: String,
    },
}

/// The module, the chain from `base_link` to `tool0`, and the link the module sits on.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The validated module.
    pub module: Module,
    /// The robot model's chain (for the link's orientation in gravity compensation).
    pub chain: Chain,
    /// The module's link (its `frame`) in the chain.
    pub link: LinkRef,
}

impl Setup {
    /// Loads the module configuration `config` and the robot model `urdf` and finds the
    /// module's frame in it.
    pub fn load(config: &Path, urdf: &Path) -> Result<Self, SetupError> {
        let module = Module::load(config).map_err(|e| SetupError::Module {
            file: config.display().to_string(),
            source: Box::new(e),
        })?;
        let chain =
            Chain::from_urdf_file(urdf, "base_link", "tool0").map_err(|e| SetupError::Model {
                file: urdf.display().to_string(),
                source: Box::new(e),
            })?;
        let frame = &module.config().frame;
        let link = chain.link(frame).ok_or_else(|| SetupError::Frame {
            config: config.display().to_string(),
            frame: frame.clone(),
            urdf: urdf.display().to_string(),
        })?;
        Ok(Self {
            module,
            chain,
            link,
        })
    }
}
