//! The CKM onboard: an exported ONNX model run by tract behind the planner's
//! [`ChannelModel`], one batched call for all GUs.
//!
//! Loading checks everything that could make predictions silently wrong, each with an error that
//! names the file: the card (JSON beside the model and the copy inside its metadata must agree;
//! format, versions, feature layout), the scene geometry the model was trained for, and the
//! graph's input names and shapes. Shapes are fixed at load (`[batch, 26]`, `[batch, 1]`) and
//! the plan is optimised once; calls with more GUs than `batch` run in chunks, fewer are padded.
//! Links from many UAV positions (a rehearsed flight) fill the same batches
//! ([`CkmModel::gain_db_links`]).

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use nalgebra::Vector3;
use tract_onnx::prelude::*;

use planner::channel::ChannelModel;
use planner::features::{
    CKM_FEATURES, FeatureSpec, GuSurroundings, ckm_features_around, gu_surroundings,
};
use planner::model_card::{CardError, CkmCard, INPUT_A2G_GAIN, INPUT_FEATURES, OUTPUT_GAIN};
use planner::site::Site;

pub use crate::model_file::card_path;
use crate::model_file::{self, ModelFileError};

/// The shipped default CKM (relative to the repository root): the compact knowledge-driven
/// model (128/64/32/16 wide; as accurate on the test split as the paper-width KD-CKM at about
/// 1/4 of its inference time, which keeps the control step for 15 GUs within 0.5 ms).
pub const DEFAULT_CKM: &str = "models/pretrained/ckm_kd_compact.onnx";

/// Why a CKM could not be loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum CkmError {
    #[error(transparent)]
    File(#[from] ModelFileError),
    #[error("{path}: model card: {source}")]
    Card { path: PathBuf, source: CardError },
    #[error("CKM inference failed: {0}")]
    Run(String),
    #[error(
        "{path}: the model predicts a non-finite gain ({gain_db}) for the probe link from {} to {} (ENU m): refusing a model that outputs NaN or infinity",
        point(uav_enu_m),
        point(gu_enu_m)
    )]
    NotFinite {
        path: PathBuf,
        gain_db: f64,
        uav_enu_m: [f64; 3],
        gu_enu_m: [f64; 3],
    },
}

fn point(p: &[f64; 3]) -> String {
    format!("({:.0}, {:.0}, {:.1})", p[0], p[1], p[2])
}

/// A loaded CKM.
#[derive(Debug)]
pub struct CkmModel {
    card: CkmCard,
    site: Arc<Site>,
    batch: usize,
    name: String,
    state: Mutex<Runner>,
}

#[derive(Debug)]
struct Runner {
    state: TypedSimpleState,
    features: Vec<f32>,
    prior: Vec<f32>,
    /// The GU-only features of the GUs seen lately, found by position: a mission's GUs stay
    /// put, and a caller may ask for some of them (the rehearsal of the way home asks only for
    /// the unfinished ones) without the others being computed again. Cleared when it outgrows
    /// [`SURROUNDINGS_PER_BATCH`] batches (a new layout).
    surroundings: Vec<(Vector3<f64>, GuSurroundings)>,
    /// For each GU of the current call, its entry in `surroundings`.
    slots: Vec<usize>,
}

/// The surroundings cache holds at most this many batches of GUs before it starts again.
const SURROUNDINGS_PER_BATCH: usize = 4;

impl CkmModel {
    /// Loads `onnx` (and its card beside it, if present) for a scene described by `spec`,
    /// fixing the batch to `batch` rows (the mission's GU count is the natural choice).
    pub fn load(
        onnx: &Path,
        site: Arc<Site>,
        spec: &FeatureSpec,
        batch: usize,
    ) -> Result<Self, CkmError> {
        let (model, card): (_, CkmCard) = model_file::read(onnx)?;
        let card_err = |source| CkmError::Card {
            path: onnx.to_path_buf(),
            source,
        };
        card.validate().map_err(card_err)?;
        card.check_geometry(spec).map_err(card_err)?;
        let inputs = [(INPUT_FEATURES, CKM_FEATURES), (INPUT_A2G_GAIN, 1)];
        model_file::check_inputs(&model, onnx, &inputs)?;
        let batch = batch.max(1);
        let model = model_file::optimise(model, onnx, &inputs, batch, (OUTPUT_GAIN, 1))?;
        let plan = model
            .into_runnable()
            .map_err(|e| model_file::onnx_err(onnx, e))?;
        let state = plan.spawn().map_err(|e| model_file::onnx_err(onnx, e))?;
        let model = CkmModel {
            // Widths go into the name only when they are not the paper's, so reports tell the
            // compact onboard network from the paper-width one.
            name: match card.widths.as_slice() {
                [] | [512, 256, 128, 64] => format!("ckm-{}", card.variant),
                w => format!(
                    "ckm-{}-{}",
                    card.variant,
                    w.iter()
                        .map(|x| x.to_string())
                        .collect::<Vec<_>>()
                        .join("/")
                ),
            },
            card,
            site,
            batch,
            state: Mutex::new(Runner {
                state,
                features: vec![0.0; batch * CKM_FEATURES],
                prior: vec![0.0; batch],
                surroundings: Vec::new(),
                slots: Vec::new(),
            }),
        };
        model.probe(onnx, spec)?;
        Ok(model)
    }

    /// Refuses a model whose predictions are not finite: from the middle of the flight box (at
    /// H_min and at H_max) to the ground at the area's centre and corners.
    fn probe(&self, onnx: &Path, spec: &FeatureSpec) -> Result<(), CkmError> {
        let x = spec.size_m;
        let gus: Vec<Vector3<f64>> = [(0.5, 0.5), (0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
            .iter()
            .map(|(a, b)| Vector3::new(a * x, b * x, 1.5))
            .collect();
        let mut gain = vec![0.0; gus.len()];
        for z in [spec.h_min_m, spec.h_max_m] {
            let uav = Vector3::new(0.5 * x, 0.5 * x, z);
            self.gain_db_batch(&uav, &gus, &mut gain)?;
            if let Some((g, gu)) = gain.iter().zip(&gus).find(|(g, _)| !g.is_finite()) {
                return Err(CkmError::NotFinite {
                    path: onnx.to_path_buf(),
                    gain_db: *g,
                    uav_enu_m: uav.into(),
                    gu_enu_m: (*gu).into(),
                });
            }
        }
        Ok(())
    }

    pub fn card(&self) -> &CkmCard {
        &self.card
    }

    pub fn batch(&self) -> usize {
        self.batch
    }

    /// Predicted gains (dB, `−loss`) from `uav_enu_m` to each of `gus_enu_m`.
    pub fn gain_db_batch(
        &self,
        uav_enu_m: &Vector3<f64>,
        gus_enu_m: &[Vector3<f64>],
        gain_db: &mut [f64],
    ) -> Result<(), CkmError> {
        self.gain_db_rows(Uavs::One(uav_enu_m), gus_enu_m, gain_db)
    }

    /// Predicted gains (dB) of each link `k`, from `uavs_enu_m[k]` to `gus_enu_m[k]`: many UAV
    /// positions in as few tract calls as the batch allows.
    pub fn gain_db_links(
        &self,
        uavs_enu_m: &[Vector3<f64>],
        gus_enu_m: &[Vector3<f64>],
        gain_db: &mut [f64],
    ) -> Result<(), CkmError> {
        if uavs_enu_m.len() != gus_enu_m.len() || gain_db.len() != gus_enu_m.len() {
            return Err(CkmError::Run(format!(
                "{} UAV positions, {} GUs and {} outputs: a link needs one of each",
                uavs_enu_m.len(),
                gus_enu_m.len(),
                gain_db.len()
            )));
        }
        self.gain_db_rows(Uavs::Each(uavs_enu_m), gus_enu_m, gain_db)
    }

    fn gain_db_rows(
        &self,
        uavs: Uavs<'_>,
        gus_enu_m: &[Vector3<f64>],
        gain_db: &mut [f64],
    ) -> Result<(), CkmError> {
        let mut guard = self
            .state
            .lock()
            .map_err(|_| CkmError::Run("the inference state was poisoned by a panic".into()))?;
        let r = &mut *guard;
        let spec = &self.card.feature_spec;
        if r.surroundings.len() + gus_enu_m.len()
            > SURROUNDINGS_PER_BATCH * self.batch.max(gus_enu_m.len())
        {
            r.surroundings.clear();
        }
        r.slots.clear();
        for gu in gus_enu_m {
            let slot = match r.surroundings.iter().position(|(at, _)| at == gu) {
                Some(k) => k,
                None => {
                    r.surroundings
                        .push((*gu, gu_surroundings(&self.site, spec, gu)));
                    r.surroundings.len() - 1
                }
            };
            r.slots.push(slot);
        }
        for (c, (gus, out)) in gus_enu_m
            .chunks(self.batch)
            .zip(gain_db.chunks_mut(self.batch))
            .enumerate()
        {
            for (k, gu) in gus.iter().enumerate() {
                let row = c * self.batch + k;
                let uav_enu_m = uavs.at(row);
                let features = &mut r.features[k * CKM_FEATURES..(k + 1) * CKM_FEATURES];
                let around = &r.surroundings[r.slots[row]].1;
                ckm_features_around(&self.site, spec, gu, around, uav_enu_m, features);
                r.prior[k] = -self
                    .card
                    .a2g
                    .mean_loss_db(self.card.carrier_hz, uav_enu_m, gu)
                    as f32;
            }
            // Padding rows: any finite input (rows are independent once BatchNorm is folded).
            r.features[gus.len() * CKM_FEATURES..].fill(0.0);
            r.prior[gus.len()..].fill(0.0);
            let inputs: TVec<TValue> = tvec![
                Tensor::from_shape(&[self.batch, CKM_FEATURES], &r.features)
                    .map_err(|e| CkmError::Run(e.to_string()))?
                    .into(),
                Tensor::from_shape(&[self.batch, 1], &r.prior)
                    .map_err(|e| CkmError::Run(e.to_string()))?
                    .into(),
            ];
            crate::model_file::run_f32(&mut r.state, inputs, |vals| {
                for (o, v) in out.iter_mut().zip(vals) {
                    *o = f64::from(*v);
                }
            })
            .map_err(CkmError::Run)?;
        }
        Ok(())
    }
}

/// The UAV end of each row: one position for all, or one per row.
#[derive(Clone, Copy)]
enum Uavs<'a> {
    One(&'a Vector3<f64>),
    Each(&'a [Vector3<f64>]),
}

impl<'a> Uavs<'a> {
    fn at(self, row: usize) -> &'a Vector3<f64> {
        match self {
            Uavs::One(p) => p,
            Uavs::Each(ps) => &ps[row],
        }
    }
}

/// Gains written into `loss_db` by `gains`, as losses: negated, or on an inference error every
/// loss NaN (and the error logged), because the planner's trait is infallible and NaN is what
/// the safety supervisor rejects.
fn as_loss_db(gains: Result<(), CkmError>, loss_db: &mut [f64]) {
    match gains {
        Ok(()) => loss_db.iter_mut().for_each(|l| *l = -*l),
        Err(e) => {
            tracing::error!("{e}");
            loss_db.fill(f64::NAN);
        }
    }
}

impl ChannelModel for CkmModel {
    fn name(&self) -> &str {
        &self.name
    }

    /// On an inference error every loss is NaN ([`as_loss_db`]).
    fn loss_db_batch(
        &self,
        uav_enu_m: &Vector3<f64>,
        gus_enu_m: &[Vector3<f64>],
        loss_db: &mut [f64],
    ) {
        as_loss_db(self.gain_db_batch(uav_enu_m, gus_enu_m, loss_db), loss_db);
    }

    /// On an inference error every loss is NaN ([`as_loss_db`]).
    fn loss_db_links(
        &self,
        uavs_enu_m: &[Vector3<f64>],
        gus_enu_m: &[Vector3<f64>],
        loss_db: &mut [f64],
    ) {
        as_loss_db(self.gain_db_links(uavs_enu_m, gus_enu_m, loss_db), loss_db);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner::scenario::Scenario;

    /// Links from many UAV positions, batched across positions, give what one call per
    /// position gives; lengths that do not pair up are refused (NaN through the trait), and the
    /// trait's links are the negated gains.
    #[test]
    fn links_from_many_positions_match_one_call_per_position() {
        let world = Scenario::paper().build().expect("paper world");
        let a = &world.scenario.area;
        let spec = FeatureSpec::new(a.size_m, a.h_min_m, a.h_max_m);
        let onnx = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(DEFAULT_CKM);
        let ckm = CkmModel::load(&onnx, world.site.clone(), &spec, 4).expect("shipped CKM");
        let gus = [
            Vector3::new(120.0, 830.0, 1.5),
            Vector3::new(640.0, 210.0, 1.5),
        ];
        // 9 positions × 2 GUs = 18 links: 5 batches of 4, the last padded.
        let path: Vec<Vector3<f64>> = (0..9)
            .map(|k| Vector3::new(900.0 - 80.0 * k as f64, 100.0 + 60.0 * k as f64, 150.0))
            .collect();
        let (uavs, ends): (Vec<_>, Vec<_>) = path
            .iter()
            .flat_map(|u| gus.iter().map(move |g| (*u, *g)))
            .unzip();
        let mut linked = vec![0.0; uavs.len()];
        ckm.gain_db_links(&uavs, &ends, &mut linked).expect("links");
        for (k, u) in path.iter().enumerate() {
            let mut one = [0.0; 2];
            ckm.gain_db_batch(u, &gus, &mut one).expect("batch");
            for (j, g) in one.iter().enumerate() {
                let l = linked[2 * k + j];
                assert!((l - g).abs() <= 1e-4, "position {k} GU {j}: {l} vs {g} dB");
            }
        }
        let mut loss = vec![0.0; uavs.len()];
        ckm.loss_db_links(&uavs, &ends, &mut loss);
        assert!(loss.iter().zip(&linked).all(|(l, g)| *l == -*g));
        let e = ckm
            .gain_db_links(&uavs[1..], &ends, &mut linked)
            .expect_err("unpaired");
        assert!(e.to_string().contains("17 UAV positions, 18 GUs"), "{e}");
        // Through the infallible trait an error is NaN, what the supervisor rejects.
        ckm.loss_db_links(&uavs[1..], &ends, &mut loss);
        assert!(loss.iter().all(|l| l.is_nan()));
    }
}
