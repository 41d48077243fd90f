//! The planning channel wiring: which channel a planner plans with, built for a world. One place
//! for what the agent's dry run and flight and the offline training and evaluation all need.

use std::path::PathBuf;
use std::sync::Arc;

use planner::channel::ChannelModel;
use planner::env::ModelError;
use planner::features::FeatureSpec;
use planner::scenario::World;

use crate::ckm::{CkmError, CkmModel};

/// Which channel a planner plans with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ChannelChoice {
    /// The probabilistic A2G model with the scenario's preset.
    A2g,
    /// The site-specific ground truth itself (an oracle: what perfect channel knowledge buys).
    Truth,
    /// An exported CKM in this ONNX file, run by tract.
    Ckm(PathBuf),
}

impl ChannelChoice {
    /// The σ of the planning channel's error that training draws by default with this channel,
    /// dB ([`ModelError`]): [`ModelError::TRAINING_SIGMA_CKM_DB`] for a CKM,
    /// [`ModelError::TRAINING_SIGMA_DB`] otherwise.
    pub fn training_model_error_db(&self) -> f64 {
        match self {
            ChannelChoice::Ckm(_) => ModelError::TRAINING_SIGMA_CKM_DB,
            ChannelChoice::A2g | ChannelChoice::Truth => ModelError::TRAINING_SIGMA_DB,
        }
    }
}

/// Why a planning channel could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ChannelError {
    #[error("loading the CKM {}", path.display())]
    Ckm {
        path: PathBuf,
        #[source]
        source: CkmError,
    },
}

/// The planning channel `choice` for `world`. A CKM is fixed at load to `batch` GUs per call
/// (the most GUs it will be asked about at once; larger calls run in chunks).
pub fn planning_channel(
    world: &World,
    choice: &ChannelChoice,
    batch: usize,
) -> Result<Arc<dyn ChannelModel>, ChannelError> {
    Ok(match choice {
        ChannelChoice::A2g => Arc::new(world.a2g_channel()),
        ChannelChoice::Truth => Arc::new(world.truth.clone()),
        ChannelChoice::Ckm(path) => {
            let a = &world.scenario.area;
            let spec = FeatureSpec::new(a.size_m, a.h_min_m, a.h_max_m);
            Arc::new(
                CkmModel::load(path, world.site.clone(), &spec, batch).map_err(|source| {
                    ChannelError::Ckm {
                        path: path.clone(),
                        source,
                    }
                })?,
            )
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner::scenario::Scenario;

    #[test]
    fn each_choice_builds_its_channel_and_a_bad_ckm_names_its_file() {
        let world = Scenario::paper().build().expect("paper world");
        let a2g = planning_channel(&world, &ChannelChoice::A2g, 15).expect("a2g");
        assert_eq!(a2g.name(), "a2g");
        let truth = planning_channel(&world, &ChannelChoice::Truth, 15).expect("truth");
        assert_eq!(truth.name(), world.truth.name());
        let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(crate::ckm::DEFAULT_CKM);
        let ckm = planning_channel(&world, &ChannelChoice::Ckm(shipped), 15).expect("ckm");
        assert_eq!(ckm.name(), "ckm-kd-128/64/32/16");
        let missing = PathBuf::from("no/such/ckm.onnx");
        let e = planning_channel(&world, &ChannelChoice::Ckm(missing), 15)
            .err()
            .expect("a missing CKM fails");
        assert_eq!(e.to_string(), "loading the CKM no/such/ckm.onnx");
        assert!(std::error::Error::source(&e).is_some());
    }
}
