//! Site-specific channel datasets: (GU position, UAV position) → measured loss under the ground
//! truth, with a split that keeps test points away from training points.
//!
//! Two sampling modes:
//! - **uniform**: a GU on a random street point, the UAV uniform in the flight box; the split is
//!   by *region*: the GU's cell in a 4 × 4 partition of the area decides train/val/test, so test
//!   GUs stand in streets no training GU stood in.
//! - **flights**: measurement flights, as a real campaign would give. Each flight draws a few GUs
//!   on streets and flies a random polyline through the box at changing altitude, measuring every
//!   `step_m`; the split is by *flight*.
//!
//! The measured gain is `g = −(L + n)` dB with `n ~ N(0, σ_meas²)` i.i.d. (the ground truth's
//! measurement noise). The CSV holds `xG,yG,zG,xU,yU,zU,d,g`, then `group` (flight or region),
//! `split`, then the shared CKM features ([`planner::features`]).

use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result, bail, ensure};
use nalgebra::Vector3;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng, rngs::StdRng};
use serde::{Deserialize, Serialize};

use planner::features::{CKM_FEATURES, FeatureSpec, ckm_features};
use planner::scenario::World;
use planner::seed::derive_seed;

/// How samples are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SamplingMode {
    Uniform,
    Flights,
}

/// Which part of the data a sample belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    Train,
    Val,
    Test,
}

impl Split {
    pub fn as_str(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }

    fn parse(s: &str) -> Option<Split> {
        match s {
            "train" => Some(Split::Train),
            "val" => Some(Split::Val),
            "test" => Some(Split::Test),
            _ => None,
        }
    }
}

/// Dataset settings (saved beside the data).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DatasetConfig {
    pub mode: SamplingMode,
    pub samples: usize,
    pub seed: u64,
    /// Share of groups held out for testing.
    pub test_fraction: f64,
    /// Share of the remaining groups used for validation (the paper's 70:30).
    pub val_fraction: f64,
    /// GUs measured along each flight.
    pub gus_per_flight: usize,
    /// Distance between measurements along a flight, m.
    pub step_m: f64,
}

impl Default for DatasetConfig {
    fn default() -> Self {
        DatasetConfig {
            mode: SamplingMode::Flights,
            samples: 60_000,
            seed: 1,
            test_fraction: 0.15,
            val_fraction: 0.3,
            gus_per_flight: 6,
            step_m: 10.0,
        }
    }
}

/// One measured link.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub gu: Vector3<f64>,
    pub uav: Vector3<f64>,
    /// Measured gain `−L` in dB (noise included).
    pub gain_db: f64,
    /// Flight id or region id.
    pub group: u32,
    pub split: Split,
}

/// One measurement flight: the GUs it measures and the UAV positions it measures them from.
struct Flight {
    gus: Vec<Vector3<f64>>,
    path: Vec<Vector3<f64>>,
}

/// Assigns groups `0..n` to splits by a seeded shuffle: test first, then val of the rest.
fn split_groups(n: usize, cfg: &DatasetConfig, rng: &mut StdRng) -> Vec<Split> {
    let mut ids: Vec<usize> = (0..n).collect();
    ids.shuffle(rng);
    let n_test =
        ((n as f64 * cfg.test_fraction).round() as usize).clamp(1, n.saturating_sub(2).max(1));
    let n_val = (((n - n_test) as f64 * cfg.val_fraction).round() as usize)
        .clamp(1, (n - n_test).saturating_sub(1).max(1));
    let mut out = vec![Split::Train; n];
    for (k, &g) in ids.iter().enumerate() {
        out[g] = if k < n_test {
            Split::Test
        } else if k < n_test + n_val {
            Split::Val
        } else {
            Split::Train
        };
    }
    out
}

/// Draws the dataset. `progress(done)` is called now and then with the samples drawn so far.
pub fn generate(
    world: &World,
    cfg: &DatasetConfig,
    mut progress: impl FnMut(usize),
) -> Result<Vec<Sample>> {
    ensure!(
        cfg.samples >= 10,
        "--samples must be at least 10, got {}",
        cfg.samples
    );
    ensure!(
        (0.0..1.0).contains(&cfg.test_fraction) && (0.0..1.0).contains(&cfg.val_fraction),
        "split fractions must be in [0, 1): test {}, val {}",
        cfg.test_fraction,
        cfg.val_fraction
    );
    let mut rng = StdRng::seed_from_u64(derive_seed(cfg.seed, "dataset"));
    let mut noise_rng = StdRng::seed_from_u64(derive_seed(cfg.seed, "measurement-noise"));
    let s = &world.scenario;
    let f = world.fence;
    let mut samples = Vec::with_capacity(cfg.samples);
    match cfg.mode {
        SamplingMode::Uniform => {
            let regions = 4usize;
            let splits = split_groups(regions * regions, cfg, &mut rng);
            while samples.len() < cfg.samples {
                let gu = street_gu(world, &mut rng)?;
                let uav = Vector3::new(
                    rng.random_range(f.min_enu_m[0]..=f.max_enu_m[0]),
                    rng.random_range(f.min_enu_m[1]..=f.max_enu_m[1]),
                    rng.random_range(f.min_enu_m[2]..=f.max_enu_m[2]),
                );
                let cell =
                    |v: f64| ((v / s.area.size_m * regions as f64) as usize).min(regions - 1);
                let group = (cell(gu.y) * regions + cell(gu.x)) as u32;
                let gain_db = -world.truth.measured_loss_db(&gu, &uav, &mut noise_rng);
                samples.push(Sample {
                    gu,
                    uav,
                    gain_db,
                    group,
                    split: splits[group as usize],
                });
                if samples.len() % 1000 == 0 {
                    progress(samples.len());
                }
            }
        }
        SamplingMode::Flights => {
            // Flights are drawn first, then split, so the split does not depend on sample order.
            let flights = draw_flights(world, cfg, cfg.samples, &mut rng)?;
            let splits = split_groups(flights.len(), cfg, &mut rng);
            'outer: for (id, Flight { gus, path }) in flights.iter().enumerate() {
                for uav in path {
                    for gu in gus {
                        if samples.len() >= cfg.samples {
                            break 'outer;
                        }
                        let gain_db = -world.truth.measured_loss_db(gu, uav, &mut noise_rng);
                        samples.push(Sample {
                            gu: *gu,
                            uav: *uav,
                            gain_db,
                            group: id as u32,
                            split: splits[id],
                        });
                        if samples.len() % 1000 == 0 {
                            progress(samples.len());
                        }
                    }
                }
            }
        }
    }
    progress(samples.len());
    Ok(samples)
}

/// A GU on a random street point of `world`'s site, at the scenario's GU height.
fn street_gu(world: &World, rng: &mut StdRng) -> Result<Vector3<f64>> {
    let s = &world.scenario;
    let p = world
        .site
        .random_street_point(rng, s.area.size_m, 10_000)
        .context("the site has no free street to place a GU")?;
    Ok(Vector3::new(p[0], p[1], s.gus.height_m))
}

/// Measurement flights over `world` until they hold at least `links` GU–UAV links: each draws
/// `cfg.gus_per_flight` GUs on streets and a polyline of 3–6 legs through the flight box,
/// sampled every `cfg.step_m`.
fn draw_flights(
    world: &World,
    cfg: &DatasetConfig,
    links: usize,
    rng: &mut StdRng,
) -> Result<Vec<Flight>> {
    let f = world.fence;
    let mut flights: Vec<Flight> = vec![];
    let mut total = 0;
    while total < links {
        let gus = (0..cfg.gus_per_flight.max(1))
            .map(|_| street_gu(world, rng))
            .collect::<Result<Vec<_>>>()?;
        let legs = rng.random_range(3..=6);
        let mut corners = vec![];
        for _ in 0..=legs {
            corners.push(Vector3::new(
                rng.random_range(f.min_enu_m[0]..=f.max_enu_m[0]),
                rng.random_range(f.min_enu_m[1]..=f.max_enu_m[1]),
                rng.random_range(f.min_enu_m[2]..=f.max_enu_m[2]),
            ));
        }
        let mut path = vec![];
        for w in corners.windows(2) {
            let n = ((w[1] - w[0]).norm() / cfg.step_m.max(0.1)).ceil().max(1.0) as usize;
            path.extend((0..n).map(|k| w[0] + (w[1] - w[0]) * (k as f64 / n as f64)));
        }
        total += path.len() * gus.len();
        flights.push(Flight { gus, path });
    }
    Ok(flights)
}

/// The geometry of `links` links on new measurement flights (as [`generate`] flies them, from
/// `seed`), without measuring them: (GU, UAV) positions for a conditional generator to fill in.
pub fn flight_links(
    world: &World,
    cfg: &DatasetConfig,
    links: usize,
    seed: u64,
) -> Result<Vec<(Vector3<f64>, Vector3<f64>)>> {
    let mut rng = StdRng::seed_from_u64(derive_seed(seed, "flight-geometry"));
    let flights = draw_flights(world, cfg, links, &mut rng)?;
    Ok(flights
        .iter()
        .flat_map(|fl| {
            fl.path
                .iter()
                .flat_map(|uav| fl.gus.iter().map(move |gu| (*gu, *uav)))
        })
        .take(links)
        .collect())
}

/// A data budget: `n` links of `samples`' `split`, whole flights (groups) in a seeded order, the
/// last one cut short. Refuses a budget larger than the split.
pub fn budget(samples: &[Sample], split: Split, n: usize, seed: u64) -> Result<Vec<Sample>> {
    let pool: Vec<&Sample> = samples.iter().filter(|s| s.split == split).collect();
    ensure!(
        n <= pool.len(),
        "budget {n} is larger than the {} {} links in the data",
        pool.len(),
        split.as_str()
    );
    let mut groups: Vec<u32> = pool.iter().map(|s| s.group).collect();
    groups.sort_unstable();
    groups.dedup();
    groups.shuffle(&mut StdRng::seed_from_u64(derive_seed(seed, "budget")));
    let mut out = Vec::with_capacity(n);
    for g in groups {
        for s in pool.iter().filter(|s| s.group == g) {
            if out.len() == n {
                return Ok(out);
            }
            out.push((*s).clone());
        }
    }
    Ok(out)
}

/// SHA-256 (hex) of the samples in order — positions, gain, group and split — recorded in every
/// model card so a model can be traced to its exact training data.
pub fn samples_hash(samples: &[Sample]) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    for s in samples {
        for v in [s.gu.x, s.gu.y, s.gu.z, s.uav.x, s.uav.y, s.uav.z, s.gain_db] {
            h.update(v.to_le_bytes());
        }
        h.update(s.group.to_le_bytes());
        h.update(s.split.as_str().as_bytes());
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// The feature spec of a world.
pub fn feature_spec(world: &World) -> FeatureSpec {
    let s = &world.scenario;
    FeatureSpec::new(s.area.size_m, s.area.h_min_m, s.area.h_max_m)
}

const FIXED_COLUMNS: [&str; 10] = [
    "xG", "yG", "zG", "xU", "yU", "zU", "d", "g", "group", "split",
];

/// Writes the samples as CSV with the features of `world`'s site.
pub fn write_csv(path: &Path, world: &World, samples: &[Sample]) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = csv::Writer::from_writer(std::io::BufWriter::new(file));
    let spec = feature_spec(world);
    let mut header: Vec<String> = FIXED_COLUMNS.iter().map(|s| s.to_string()).collect();
    header.extend(spec.names().into_iter().map(|n| format!("f_{n}")));
    w.write_record(&header)?;
    let mut feats = vec![0.0f32; CKM_FEATURES];
    for s in samples {
        ckm_features(&world.site, &spec, &s.gu, &s.uav, &mut feats);
        let mut rec: Vec<String> = [
            s.gu.x,
            s.gu.y,
            s.gu.z,
            s.uav.x,
            s.uav.y,
            s.uav.z,
            (s.uav - s.gu).norm(),
            s.gain_db,
        ]
        .iter()
        .map(|v| v.to_string())
        .collect();
        rec.push(s.group.to_string());
        rec.push(s.split.as_str().into());
        rec.extend(feats.iter().map(|v| v.to_string()));
        w.write_record(&rec)?;
    }
    w.flush()?;
    let mut inner = w
        .into_inner()
        .map_err(|e| anyhow::anyhow!("flushing {}: {}", path.display(), e.error()))?;
    inner.flush()?;
    Ok(())
}

/// Reads samples back (positions, gain, group and split; features are recomputed by whoever
/// needs them, with the shared builder).
pub fn read_csv(path: &Path) -> Result<Vec<Sample>> {
    let mut r =
        csv::Reader::from_path(path).with_context(|| format!("opening {}", path.display()))?;
    let headers = r.headers()?.clone();
    for (i, want) in FIXED_COLUMNS.iter().enumerate() {
        if headers.get(i) != Some(want) {
            bail!(
                "{}: column {} is {:?}, expected `{want}` (columns must start with {})",
                path.display(),
                i + 1,
                headers.get(i).unwrap_or(""),
                FIXED_COLUMNS.join(",")
            );
        }
    }
    let mut out = vec![];
    for (k, rec) in r.records().enumerate() {
        let rec = rec.with_context(|| format!("{}: row {}", path.display(), k + 2))?;
        let num = |i: usize| -> Result<f64> {
            let v = rec.get(i).unwrap_or("");
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .with_context(|| {
                    format!(
                        "{}: row {}, column `{}`: `{v}` is not a finite number",
                        path.display(),
                        k + 2,
                        FIXED_COLUMNS[i]
                    )
                })
        };
        let split_s = rec.get(9).unwrap_or("");
        out.push(Sample {
            gu: Vector3::new(num(0)?, num(1)?, num(2)?),
            uav: Vector3::new(num(3)?, num(4)?, num(5)?),
            gain_db: num(7)?,
            group: num(8)? as u32,
            split: Split::parse(split_s).with_context(|| {
                format!(
                    "{}: row {}, column `split`: `{split_s}` is not train, val or test",
                    path.display(),
                    k + 2
                )
            })?,
        });
    }
    ensure!(!out.is_empty(), "{}: no samples", path.display());
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner::scenario::Scenario;

    #[test]
    fn flights_split_by_flight_and_round_trip_through_csv() -> Result<()> {
        let world = Scenario::paper().build()?;
        // About 900 samples per flight: ~20 flights.
        let cfg = DatasetConfig {
            samples: 20_000,
            gus_per_flight: 3,
            ..DatasetConfig::default()
        };
        let a = generate(&world, &cfg, |_| {})?;
        assert_eq!(a.len(), 20_000);
        // Deterministic.
        assert_eq!(a, generate(&world, &cfg, |_| {})?);
        // Each flight sits wholly in one split, and every split is used.
        let mut by_group = std::collections::HashMap::new();
        for s in &a {
            assert_eq!(*by_group.entry(s.group).or_insert(s.split), s.split);
            assert!(world.fence.contains(&s.uav));
            assert!(!world.site.is_inside_building([s.gu.x, s.gu.y]));
        }
        for split in [Split::Train, Split::Val, Split::Test] {
            assert!(a.iter().any(|s| s.split == split), "{split:?} empty");
        }
        let dir = tempfile::tempdir()?;
        let p = dir.path().join("d.csv");
        write_csv(&p, &world, &a)?;
        let back = read_csv(&p)?;
        assert_eq!(back.len(), a.len());
        for (x, y) in back.iter().zip(&a) {
            assert_eq!(
                (x.gu, x.uav, x.gain_db, x.group, x.split),
                (y.gu, y.uav, y.gain_db, y.group, y.split)
            );
        }
        // Gains are plausible channel gains.
        assert!(a.iter().all(|s| (-160.0..-80.0).contains(&s.gain_db)));
        Ok(())
    }

    #[test]
    fn uniform_split_is_by_region() -> Result<()> {
        let world = Scenario::paper().build()?;
        let cfg = DatasetConfig {
            mode: SamplingMode::Uniform,
            samples: 2000,
            ..DatasetConfig::default()
        };
        let a = generate(&world, &cfg, |_| {})?;
        for s in &a {
            let cell = |v: f64| ((v / 1000.0 * 4.0) as u32).min(3);
            assert_eq!(s.group, cell(s.gu.y) * 4 + cell(s.gu.x));
        }
        Ok(())
    }

    #[test]
    fn bad_csv_names_file_row_and_column() -> Result<()> {
        let dir = tempfile::tempdir()?;
        let p = dir.path().join("bad.csv");
        std::fs::write(
            &p,
            "xG,yG,zG,xU,yU,zU,d,g,group,split\n1,2,1.5,3,4,300,1,-100,0,train\n1,2,x,3,4,300,1,-100,0,train\n",
        )?;
        let e = read_csv(&p).expect_err("bad number").to_string();
        assert!(
            e.contains("bad.csv") && e.contains("row 3") && e.contains("zG"),
            "{e}"
        );
        std::fs::write(
            &p,
            "xG,yG,zG,xU,yU,zU,d,g,group,split\n1,2,1.5,3,4,300,1,-100,0,holdout\n",
        )?;
        let e = read_csv(&p).expect_err("bad split").to_string();
        assert!(e.contains("holdout"), "{e}");
        std::fs::write(&p, "a,b\n1,2\n")?;
        let e = read_csv(&p).expect_err("bad header").to_string();
        assert!(e.contains("expected `xG`"), "{e}");
        Ok(())
    }
}
