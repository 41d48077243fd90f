//! What a reproduction is made of and what it records (`report.json`): the model files, the
//! settings, the comparisons and the ordering check.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::ppo::compare::Comparison;

/// The models a reproduction uses.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelFiles {
    /// The CKM the CKM-planning methods observe (ONNX, card beside it).
    pub ckm: PathBuf,
    /// ckm-PPO (KDCKM-PPO) and a2g-PPO (los-PPO).
    pub ckm_policy: PathBuf,
    pub a2g_policy: PathBuf,
    /// The CKM comparison (`report.json` of `pretrain`).
    pub ckm_report: PathBuf,
}

impl ModelFiles {
    /// The files `pretrain` and `train-policy` write into `dir` (`models/pretrained` ships them).
    /// ckm-PPO is the ensemble of seeds where `dir` holds one (the shipped
    /// `policy_ckm_ensemble.json`), else the single `policy_ckm.onnx` (what `--retrain` writes).
    pub fn in_dir(dir: &Path) -> Self {
        // Each file named as the shipped one is (the constants the loaders default to).
        let named = |shipped: &str| {
            let p = Path::new(shipped);
            dir.join(p.file_name().unwrap_or(p.as_os_str()))
        };
        // Looked for as the policy loader looks for it (beside the working folder or in the
        // data folders), so a relative `dir` finds the ensemble wherever it finds the rest.
        let ensemble = Some(named(inference::policy::DEFAULT_POLICY))
            .filter(|path| inference::model_file::locate(path).is_ok_and(|p| p.exists()));
        ModelFiles {
            ckm: named(inference::ckm::DEFAULT_CKM),
            ckm_policy: ensemble.unwrap_or_else(|| named(inference::policy::SEED1_POLICY)),
            a2g_policy: named(inference::policy::DEFAULT_A2G_POLICY),
            ckm_report: dir.join("report.json"),
        }
    }
}

/// Settings of a reproduction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReproduceConfig {
    /// Held-out layouts (20 for the record).
    pub layouts: usize,
    /// Seed of the held-out layouts (the evaluation's 2026).
    pub seed: u64,
}

/// Everything a reproduction produced (`report.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Reproduction {
    pub scenario: String,
    pub scenario_hash: String,
    pub models: ModelFiles,
    pub config: ReproduceConfig,
    /// Table I on the paper's own layout (one layout).
    pub paper_layout: Comparison,
    /// Table I over the held-out layouts.
    pub held_out: Comparison,
    /// Where the paper's ordering (KDCKM-PPO < los-PPO < los-BCD-loose < los-BCD) holds.
    pub ordering: Vec<OrderingCheck>,
    /// Files written, relative to the output folder.
    pub files: Vec<String>,
}

/// One step of the paper's ordering, checked on the held-out mean mission time (failures
/// counted as T_max).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OrderingCheck {
    pub faster: String,
    pub slower: String,
    pub faster_s: f64,
    pub slower_s: f64,
    pub holds: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ckm-PPO is the ensemble where the folder holds one, else the single policy.
    #[test]
    fn the_models_folder_flies_its_ensemble_where_it_has_one() {
        let dir = tempfile::tempdir().expect("tempdir");
        assert_eq!(
            ModelFiles::in_dir(dir.path()).ckm_policy,
            dir.path().join("policy_ckm.onnx")
        );
        let ensemble = dir.path().join("policy_ckm_ensemble.json");
        std::fs::write(&ensemble, "{}").expect("write");
        assert_eq!(ModelFiles::in_dir(dir.path()).ckm_policy, ensemble);
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("pretrained");
        assert_eq!(
            ModelFiles::in_dir(&shipped).ckm_policy,
            shipped.join("policy_ckm_ensemble.json")
        );
    }
}
