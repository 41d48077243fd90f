//! Mission scenarios in TOML, with validation that names the field and the allowed range.
//!
//! A [`Scenario`] is the file as written (every seed optional, derived from the top-level `seed`
//! when absent); [`Scenario::build`] turns it into a [`World`]: the site, the ground truth, the
//! GU positions, the planning A2G parameters, the kinematic limits and the geofence. The paper's
//! scenario ships as `sitl-configs/scenarios/paper.toml` and is built in as [`Scenario::paper`].

use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::Vector3;
use rand::{SeedableRng, rngs::StdRng};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::a2g::{A2gEnvironment, A2gParams, noise_power_dbm};
use crate::geodesy::GeoPoint;
use crate::kinematics::{FlightBox, KinematicLimits};
use crate::seed::derive_seed;
use crate::site::Site;
use crate::site::geojson::{GeoJsonError, GeoJsonOptions, load_geojson_file};
use crate::site::synthetic::{CityPreset, SyntheticCity};
use crate::truth::{GroundTruth, GroundTruthParams};

/// The most GUs a scenario may hold (the observation layout of later issues is sized by it).
pub const MAX_GUS: usize = 64;

/// The paper's scenario file, built in.
pub const PAPER_TOML: &str = include_str!("../../sitl-configs/scenarios/paper.toml");

/// What is wrong with a scenario; every variant names the file.
#[derive(Debug, Error)]
pub enum ScenarioError {
    #[error("cannot read scenario {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("scenario {path} is not valid: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("scenario {path}: `{field}` = {value} is out of range: {allowed}")]
    Invalid {
        path: PathBuf,
        field: &'static str,
        value: String,
        allowed: String,
    },
    #[error("scenario {path}: site: {source}")]
    Site {
        path: PathBuf,
        #[source]
        source: GeoJsonError,
    },
    #[error("scenario {path}: could only place {placed} of {wanted} GUs on streets")]
    GuPlacement {
        path: PathBuf,
        placed: usize,
        wanted: usize,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AreaSpec {
    /// Side X of the horizontal box `[0, X]²`, m.
    pub size_m: f64,
    pub h_min_m: f64,
    pub h_max_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UavSpec {
    pub start_enu_m: [f64; 3],
    pub v_max_mps: f64,
    pub a_max_mps2: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RadioSpec {
    pub p_max_dbm: f64,
    /// Association threshold P_min, dBm.
    pub p_min_dbm: f64,
    pub carrier_hz: f64,
    /// Total bandwidth shared by the associated GUs, Hz.
    pub bandwidth_hz: f64,
    pub noise_figure_db: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionSpec {
    /// Payload η_min every GU must receive, bits.
    pub payload_bits: f64,
    pub t_max_s: f64,
    /// Planner step, s.
    pub dt_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelSpec {
    /// The planning model's preset.
    pub a2g_preset: A2gEnvironment,
    #[serde(default)]
    pub truth: GroundTruthParams,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SiteSpec {
    /// A seeded Manhattan-grid city from ITU-R P.1410 statistics.
    Synthetic {
        preset: CityPreset,
        #[serde(default)]
        seed: Option<u64>,
    },
    /// Building footprints from a GeoJSON file (relative paths are relative to the scenario file).
    Geojson {
        path: PathBuf,
        #[serde(default)]
        default_height_m: Option<f64>,
        #[serde(default = "default_metres_per_level")]
        metres_per_level: f64,
    },
}

fn default_metres_per_level() -> f64 {
    3.0
}

fn default_gu_height_m() -> f64 {
    1.5
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GuSpec {
    /// Number of GUs placed at random on streets (give this or `positions_enu_m`).
    #[serde(default)]
    pub count: Option<usize>,
    #[serde(default)]
    pub seed: Option<u64>,
    /// Explicit horizontal positions, ENU m.
    #[serde(default)]
    pub positions_enu_m: Option<Vec<[f64; 2]>>,
    /// Antenna height above the street, m.
    #[serde(default = "default_gu_height_m")]
    pub height_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeoSpec {
    pub lat_deg: f64,
    pub lon_deg: f64,
    #[serde(default)]
    pub alt_m: f64,
}

/// A scenario file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    /// Feeds every RNG of the scenario (site, GUs, shadowing) unless a section gives its own.
    pub seed: u64,
    pub area: AreaSpec,
    pub uav: UavSpec,
    pub radio: RadioSpec,
    pub mission: MissionSpec,
    pub channel: ChannelSpec,
    pub site: SiteSpec,
    pub gus: GuSpec,
    pub geo: GeoSpec,
    /// Environment settings: GU slots, return radius, power range, reward weights (defaults if
    /// the section is absent).
    #[serde(default)]
    pub env: crate::env::EnvConfig,
    /// The file this came from (not part of the TOML).
    #[serde(skip)]
    pub source: PathBuf,
}

/// A scenario made concrete.
#[derive(Debug, Clone)]
pub struct World {
    pub scenario: Scenario,
    pub site: Arc<Site>,
    pub truth: GroundTruth,
    /// GU antenna positions, ENU m.
    pub gus_enu_m: Vec<Vector3<f64>>,
    pub a2g: A2gParams,
    pub limits: KinematicLimits,
    pub fence: FlightBox,
    pub start_enu_m: Vector3<f64>,
}

impl Scenario {
    /// The built-in paper scenario.
    pub fn paper() -> Scenario {
        Scenario::from_toml_str(PAPER_TOML, Path::new("sitl-configs/scenarios/paper.toml"))
            .expect("the shipped paper scenario is valid (tested)")
    }

    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.to_owned(),
            source,
        })?;
        Scenario::from_toml_str(&text, path)
    }

    /// Parses and validates TOML; `path` names the source in errors and anchors relative paths.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
        let mut s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        s.source = path.to_owned();
        s.validate()?;
        Ok(s)
    }

    /// The scenario as TOML (for saving the resolved config beside outputs).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot serialise scenario: {e}\n"))
    }

    fn invalid(
        &self,
        field: &'static str,
        value: impl std::fmt::Display,
        allowed: &str,
    ) -> ScenarioError {
        ScenarioError::Invalid {
            path: self.source.clone(),
            field,
            value: value.to_string(),
            allowed: allowed.to_owned(),
        }
    }

    fn check(
        &self,
        field: &'static str,
        value: f64,
        ok: impl Fn(f64) -> bool,
        allowed: &str,
    ) -> Result<(), ScenarioError> {
        if value.is_finite() && ok(value) {
            Ok(())
        } else {
            Err(self.invalid(field, value, allowed))
        }
    }

    /// Checks every field against its allowed range.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let a = &self.area;
        self.check(
            "area.size_m",
            a.size_m,
            |v| v > 0.0 && v <= 100_000.0,
            "(0, 100000] m",
        )?;
        self.check("area.h_min_m", a.h_min_m, |v| v > 0.0, "> 0 m")?;
        self.check(
            "area.h_max_m",
            a.h_max_m,
            |v| v > a.h_min_m,
            &format!("> area.h_min_m = {} m", a.h_min_m),
        )?;
        let u = &self.uav;
        let [x, y, z] = u.start_enu_m;
        let horiz = format!("[0, {}] m (inside the area)", a.size_m);
        self.check(
            "uav.start_enu_m[0]",
            x,
            |v| (0.0..=a.size_m).contains(&v),
            &horiz,
        )?;
        self.check(
            "uav.start_enu_m[1]",
            y,
            |v| (0.0..=a.size_m).contains(&v),
            &horiz,
        )?;
        self.check(
            "uav.start_enu_m[2]",
            z,
            |v| (a.h_min_m..=a.h_max_m).contains(&v),
            &format!(
                "[{}, {}] m (between area.h_min_m and area.h_max_m)",
                a.h_min_m, a.h_max_m
            ),
        )?;
        self.check(
            "uav.v_max_mps",
            u.v_max_mps,
            |v| v > 0.0 && v <= 200.0,
            "(0, 200] m/s",
        )?;
        self.check(
            "uav.a_max_mps2",
            u.a_max_mps2,
            |v| v > 0.0 && v <= 100.0,
            "(0, 100] m/s²",
        )?;
        let r = &self.radio;
        self.check(
            "radio.p_max_dbm",
            r.p_max_dbm,
            |v| (-30.0..=60.0).contains(&v),
            "[-30, 60] dBm",
        )?;
        self.check(
            "radio.p_min_dbm",
            r.p_min_dbm,
            |v| v < r.p_max_dbm && v > -200.0,
            &format!("(-200, radio.p_max_dbm = {}) dBm", r.p_max_dbm),
        )?;
        self.check(
            "radio.carrier_hz",
            r.carrier_hz,
            |v| (1e8..=1e11).contains(&v),
            "[1e8, 1e11] Hz",
        )?;
        self.check(
            "radio.bandwidth_hz",
            r.bandwidth_hz,
            |v| v > 0.0 && v <= 1e10,
            "(0, 1e10] Hz",
        )?;
        self.check(
            "radio.noise_figure_db",
            r.noise_figure_db,
            |v| (0.0..=30.0).contains(&v),
            "[0, 30] dB",
        )?;
        let m = &self.mission;
        self.check(
            "mission.payload_bits",
            m.payload_bits,
            |v| v > 0.0,
            "> 0 bits",
        )?;
        self.check(
            "mission.t_max_s",
            m.t_max_s,
            |v| v > 0.0 && v <= 86_400.0,
            "(0, 86400] s",
        )?;
        self.check(
            "mission.dt_s",
            m.dt_s,
            |v| v > 0.0 && v <= m.t_max_s,
            &format!("(0, mission.t_max_s = {}] s", m.t_max_s),
        )?;
        let t = &self.channel.truth;
        let sigma = |v: f64| (0.0..=20.0).contains(&v);
        self.check(
            "channel.truth.eta_los_db",
            t.eta_los_db,
            |v| (0.0..=20.0).contains(&v),
            "[0, 20] dB",
        )?;
        self.check(
            "channel.truth.los_shadow_sigma_db",
            t.los_shadow_sigma_db,
            sigma,
            "[0, 20] dB",
        )?;
        self.check(
            "channel.truth.nlos_shadow_sigma_db",
            t.nlos_shadow_sigma_db,
            sigma,
            "[0, 20] dB",
        )?;
        self.check(
            "channel.truth.measurement_noise_db",
            t.measurement_noise_db,
            sigma,
            "[0, 20] dB",
        )?;
        self.check(
            "channel.truth.decorrelation_gu_m",
            t.decorrelation_gu_m,
            |v| v > 0.0,
            "> 0 m",
        )?;
        self.check(
            "channel.truth.decorrelation_uav_m",
            t.decorrelation_uav_m,
            |v| v > 0.0,
            "> 0 m",
        )?;
        self.check(
            "channel.truth.diffraction_cap_db",
            t.diffraction_cap_db,
            |v| (6.0..=100.0).contains(&v),
            "[6, 100] dB",
        )?;
        if !(1..=4096).contains(&t.shadow_features) {
            return Err(self.invalid(
                "channel.truth.shadow_features",
                t.shadow_features,
                "1 to 4096",
            ));
        }
        if !(1..=5).contains(&t.deygout_depth) {
            return Err(self.invalid("channel.truth.deygout_depth", t.deygout_depth, "1 to 5"));
        }
        if let SiteSpec::Geojson {
            default_height_m,
            metres_per_level,
            ..
        } = &self.site
        {
            if let Some(h) = default_height_m {
                self.check(
                    "site.default_height_m",
                    *h,
                    |v| v > 0.0 && v < a.h_min_m,
                    "(0, area.h_min_m) m",
                )?;
            }
            self.check(
                "site.metres_per_level",
                *metres_per_level,
                |v| v > 0.0 && v <= 10.0,
                "(0, 10] m",
            )?;
        }
        let g = &self.gus;
        self.check(
            "gus.height_m",
            g.height_m,
            |v| v >= 0.0 && v < a.h_min_m,
            &format!("[0, area.h_min_m = {}) m", a.h_min_m),
        )?;
        match (&g.count, &g.positions_enu_m) {
            (Some(_), Some(_)) => {
                return Err(self.invalid(
                    "gus",
                    "both `count` and `positions_enu_m`",
                    "give exactly one of them",
                ));
            }
            (None, None) => {
                return Err(self.invalid(
                    "gus",
                    "neither `count` nor `positions_enu_m`",
                    "give exactly one of them",
                ));
            }
            (Some(n), None) if !(1..=MAX_GUS).contains(n) => {
                return Err(self.invalid("gus.count", n, &format!("1 to {MAX_GUS}")));
            }
            (None, Some(p)) => {
                if !(1..=MAX_GUS).contains(&p.len()) {
                    return Err(self.invalid(
                        "gus.positions_enu_m",
                        format!("{} positions", p.len()),
                        &format!("1 to {MAX_GUS}"),
                    ));
                }
                for q in p {
                    if !q
                        .iter()
                        .all(|v| v.is_finite() && (0.0..=a.size_m).contains(v))
                    {
                        return Err(self.invalid("gus.positions_enu_m", format!("{q:?}"), &horiz));
                    }
                }
            }
            _ => {}
        }
        let e = &self.env;
        let n_gus = self
            .gus
            .positions_enu_m
            .as_ref()
            .map(Vec::len)
            .or(self.gus.count)
            .unwrap_or(0);
        if !(1..=MAX_GUS).contains(&e.max_gus) || n_gus > e.max_gus {
            return Err(self.invalid(
                "env.max_gus",
                e.max_gus,
                &format!("1 to {MAX_GUS}, and at least the {n_gus} GUs of the scenario"),
            ));
        }
        self.check(
            "env.return_radius_m",
            e.return_radius_m,
            |v| v > 0.0 && v <= a.size_m,
            "(0, area.size_m] m",
        )?;
        self.check(
            "env.power_range_db",
            e.power_range_db,
            |v| (0.0..=100.0).contains(&v),
            "[0, 100] dB",
        )?;
        self.check(
            "env.reward.gamma",
            e.reward.gamma,
            |v| v > 0.0 && v <= 1.0,
            "(0, 1]",
        )?;
        self.check(
            "env.reward.elevation_threshold_deg",
            e.reward.elevation_threshold_deg,
            |v| (0.0..=90.0).contains(&v),
            "[0, 90]°",
        )?;
        self.check(
            "geo.lat_deg",
            self.geo.lat_deg,
            |v| (-90.0..=90.0).contains(&v),
            "[-90, 90]°",
        )?;
        self.check(
            "geo.lon_deg",
            self.geo.lon_deg,
            |v| (-180.0..=180.0).contains(&v),
            "[-180, 180]°",
        )?;
        Ok(())
    }

    /// Geodetic position of the ENU origin.
    pub fn origin(&self) -> GeoPoint {
        GeoPoint {
            lat_deg: self.geo.lat_deg,
            lon_deg: self.geo.lon_deg,
            alt_m: self.geo.alt_m,
        }
    }

    /// The flight box `[0, X]² × [H_min, H_max]`.
    pub fn fence(&self) -> FlightBox {
        FlightBox {
            min_enu_m: [0.0, 0.0, self.area.h_min_m],
            max_enu_m: [self.area.size_m, self.area.size_m, self.area.h_max_m],
        }
    }

    /// Noise power over the whole bandwidth, dBm.
    pub fn noise_power_dbm(&self) -> f64 {
        noise_power_dbm(self.radio.bandwidth_hz, self.radio.noise_figure_db)
    }

    /// Builds the site, the ground truth and the GUs.
    pub fn build(&self) -> Result<World, ScenarioError> {
        let site = Arc::new(self.build_site()?);
        let truth = GroundTruth::new(
            site.clone(),
            self.radio.carrier_hz,
            self.channel.truth,
            derive_seed(self.seed, "shadowing"),
        );
        let gus_enu_m = self.place_gus(&site)?;
        Ok(World {
            scenario: self.clone(),
            site,
            truth,
            gus_enu_m,
            a2g: self.channel.a2g_preset.params(),
            limits: KinematicLimits {
                v_max_mps: self.uav.v_max_mps,
                a_max_mps2: self.uav.a_max_mps2,
            },
            fence: self.fence(),
            start_enu_m: Vector3::from(self.uav.start_enu_m),
        })
    }

    fn build_site(&self) -> Result<Site, ScenarioError> {
        match &self.site {
            SiteSpec::Synthetic { preset, seed } => {
                let mut city = SyntheticCity::preset(*preset, self.area.size_m);
                // The paper assumes every roof below the UAV's lowest altitude.
                city.max_height_m = city.max_height_m.min(self.area.h_min_m - 1.0);
                Ok(city.generate(seed.unwrap_or_else(|| derive_seed(self.seed, "site"))))
            }
            SiteSpec::Geojson {
                path,
                default_height_m,
                metres_per_level,
            } => {
                let resolved = if path.is_relative() {
                    self.source.parent().unwrap_or(Path::new(".")).join(path)
                } else {
                    path.clone()
                };
                let opts = GeoJsonOptions {
                    origin: self.origin(),
                    default_height_m: *default_height_m,
                    metres_per_level: *metres_per_level,
                };
                let imported =
                    load_geojson_file(&resolved, &opts).map_err(|source| ScenarioError::Site {
                        path: self.source.clone(),
                        source,
                    })?;
                Ok(imported.site)
            }
        }
    }

    fn place_gus(&self, site: &Site) -> Result<Vec<Vector3<f64>>, ScenarioError> {
        let z = self.gus.height_m;
        if let Some(p) = &self.gus.positions_enu_m {
            return Ok(p.iter().map(|q| Vector3::new(q[0], q[1], z)).collect());
        }
        let wanted = self.gus.count.unwrap_or(0);
        let mut rng = StdRng::seed_from_u64(
            self.gus
                .seed
                .unwrap_or_else(|| derive_seed(self.seed, "gus")),
        );
        let mut gus = Vec::with_capacity(wanted);
        while gus.len() < wanted {
            match site.random_street_point(&mut rng, self.area.size_m, 10_000) {
                Some(p) => gus.push(Vector3::new(p[0], p[1], z)),
                None => break,
            }
        }
        if gus.len() < wanted {
            return Err(ScenarioError::GuPlacement {
                path: self.source.clone(),
                placed: gus.len(),
                wanted,
            });
        }
        Ok(gus)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(edit: impl Fn(&mut toml::Table)) -> Result<Scenario, ScenarioError> {
        let mut t: toml::Table = toml::from_str(PAPER_TOML).expect("paper.toml is TOML");
        edit(&mut t);
        Scenario::from_toml_str(&toml::to_string(&t).expect("table"), Path::new("test.toml"))
    }

    fn set(t: &mut toml::Table, section: &str, key: &str, v: toml::Value) {
        t.get_mut(section)
            .and_then(|s| s.as_table_mut())
            .expect("section")
            .insert(key.into(), v);
    }

    #[test]
    fn paper_scenario_builds_with_the_papers_numbers() {
        let s = Scenario::paper();
        assert_eq!(s.area.size_m, 1000.0);
        assert_eq!((s.area.h_min_m, s.area.h_max_m), (250.0, 750.0));
        assert_eq!(s.uav.start_enu_m, [0.0, 0.0, 250.0]);
        assert_eq!((s.uav.v_max_mps, s.uav.a_max_mps2), (50.0, 20.0));
        assert_eq!((s.radio.p_max_dbm, s.radio.p_min_dbm), (33.0, -70.0));
        let w = s.build().expect("builds");
        assert_eq!(w.gus_enu_m.len(), 15);
        for g in &w.gus_enu_m {
            assert!(
                !w.site.is_inside_building([g.x, g.y]),
                "GU on a roof: {g:?}"
            );
            assert_eq!(g.z, 1.5);
        }
        assert!(w.site.max_height_m() < 250.0);
        // Deterministic.
        let w2 = Scenario::paper().build().expect("builds");
        assert_eq!(w.gus_enu_m, w2.gus_enu_m);
        assert_eq!(w.site.buildings(), w2.site.buildings());
    }

    #[test]
    fn out_of_range_fields_are_named() {
        let e = with(|t| set(t, "uav", "v_max_mps", toml::Value::Float(-5.0)))
            .expect_err("negative speed")
            .to_string();
        assert!(
            e.contains("test.toml")
                && e.contains("uav.v_max_mps")
                && e.contains("-5")
                && e.contains("(0, 200]"),
            "{e}"
        );
        let e = with(|t| set(t, "area", "h_max_m", toml::Value::Float(100.0)))
            .expect_err("h_max below h_min")
            .to_string();
        assert!(e.contains("area.h_max_m") && e.contains("250"), "{e}");
        let e = with(|t| {
            set(
                t,
                "uav",
                "start_enu_m",
                toml::Value::try_from([0.0, 0.0, 100.0]).expect("array"),
            )
        })
        .expect_err("start below the box")
        .to_string();
        assert!(e.contains("uav.start_enu_m[2]"), "{e}");
        let e = with(|t| set(t, "mission", "dt_s", toml::Value::Float(0.0)))
            .expect_err("zero dt")
            .to_string();
        assert!(e.contains("mission.dt_s"), "{e}");
        let e = with(|t| {
            set(
                t,
                "gus",
                "positions_enu_m",
                toml::Value::try_from(vec![[1.0, 2.0]]).expect("array"),
            )
        })
        .expect_err("both count and positions")
        .to_string();
        assert!(e.contains("exactly one"), "{e}");
        let e = with(|t| set(t, "gus", "count", toml::Value::Integer(500)))
            .expect_err("too many GUs")
            .to_string();
        assert!(e.contains("gus.count") && e.contains("500"), "{e}");
        let e = with(|t| {
            let env = t
                .get_mut("env")
                .and_then(|e| e.as_table_mut())
                .expect("env section");
            env.insert("max_gus".into(), toml::Value::Integer(8));
        })
        .expect_err("15 GUs in 8 slots")
        .to_string();
        assert!(e.contains("env.max_gus") && e.contains('8'), "{e}");
        let e = with(|t| set(t, "radio", "p_min_dbm", toml::Value::Float(40.0)))
            .expect_err("threshold above p_max")
            .to_string();
        assert!(e.contains("radio.p_min_dbm"), "{e}");
    }

    #[test]
    fn syntax_errors_unknown_fields_and_bad_enums_are_reported() {
        let e = Scenario::from_toml_str("name = ", Path::new("broken.toml"))
            .expect_err("syntax")
            .to_string();
        assert!(e.contains("broken.toml"), "{e}");
        let e = with(|t| set(t, "uav", "v_max_kmh", toml::Value::Float(5.0)))
            .expect_err("unknown field")
            .to_string();
        assert!(e.contains("v_max_kmh"), "{e}");
        let e = with(|t| set(t, "site", "preset", toml::Value::String("martian".into())))
            .expect_err("bad preset")
            .to_string();
        assert!(e.contains("martian"), "{e}");
        let e = with(|t| set(t, "site", "kind", toml::Value::String("lidar".into())))
            .expect_err("bad kind")
            .to_string();
        assert!(e.contains("lidar"), "{e}");
        let e = Scenario::load(Path::new("/nonexistent/s.toml"))
            .expect_err("io")
            .to_string();
        assert!(e.contains("/nonexistent/s.toml"), "{e}");
    }

    #[test]
    fn geojson_sites_load_relative_to_the_scenario_and_report_their_errors() {
        let dir = tempfile::tempdir().expect("tempdir");
        let d = 0.0002;
        let (lon, lat) = (149.1660, -35.3630);
        let city = format!(
            r#"{{"type":"FeatureCollection","features":[{{"type":"Feature","properties":{{"height":30}},"geometry":{{"type":"Polygon","coordinates":[[[{lon},{lat}],[{},{lat}],[{},{}],[{lon},{}],[{lon},{lat}]]]}}}}]}}"#,
            lon + d,
            lon + d,
            lat + d,
            lat + d
        );
        std::fs::write(dir.path().join("city.geojson"), city).expect("write");
        let text = PAPER_TOML.replace(
            "kind = \"synthetic\"         # or \"geojson\" with path = \"...\", default_height_m = ...\npreset = \"urban\"",
            "kind = \"geojson\"\npath = \"city.geojson\"",
        );
        assert!(text.contains("city.geojson"));
        let scen_path = dir.path().join("s.toml");
        std::fs::write(&scen_path, &text).expect("write");
        let w = Scenario::load(&scen_path)
            .expect("valid")
            .build()
            .expect("builds");
        assert_eq!(w.site.buildings().len(), 1);
        assert_eq!(w.site.buildings()[0].height_m(), 30.0);
        // A missing GeoJSON file is named in the error.
        std::fs::remove_file(dir.path().join("city.geojson")).expect("rm");
        let e = Scenario::load(&scen_path)
            .expect("valid")
            .build()
            .expect_err("missing")
            .to_string();
        assert!(e.contains("s.toml") && e.contains("city.geojson"), "{e}");
    }
}
