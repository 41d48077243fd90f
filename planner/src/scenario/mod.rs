//! Mission scenarios in TOML, with validation that names the field and the allowed range.
//!
//! A [`Scenario`] is the file as written (every seed optional, derived from the top-level `seed`
//! when absent); [`Scenario::build`] turns it into a [`World`]: the site, the ground truth, the
//! GU positions, the planning A2G parameters, the kinematic limits and the geofence. The paper's
//! scenario ships as `sitl-configs/scenarios/paper.toml` and is built in as [`Scenario::paper`].
//!
//! # Layout
//! - [`spec`]: the sections of the file as written (`[area]`, `[uav]`, `[radio]`, …).
//! - [`validate`]: every field checked against its allowed range, errors naming the field.
//! - [`build`]: the scenario made concrete as a [`World`], and the mission and environment built
//!   from a world ([`MissionParams::from_world`], [`MissionEnv::new`]).

pub mod build;
pub mod spec;
pub mod validate;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::a2g::{A2gParams, noise_power_dbm};
use crate::env::EnvConfig;
use crate::geodesy::GeoPoint;
use crate::kinematics::{FlightBox, KinematicLimits};
use crate::site::Site;
use crate::site::geojson::GeoJsonError;
use crate::truth::GroundTruth;
pub use spec::{AreaSpec, ChannelSpec, GeoSpec, GuSpec, MissionSpec, RadioSpec, SiteSpec, UavSpec};

/// The most GUs a scenario may hold, and the most observation slots (`env.max_gus`) it may ask for.
pub const MAX_GUS: usize = 64;

/// The paper's scenario file, built in.
pub const PAPER_TOML: &str = include_str!("../../../sitl-configs/scenarios/paper.toml");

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
    pub env: EnvConfig,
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
    fn validation_holes_are_closed() {
        // Issue 14, item 8: each was accepted before, and failed (or hung) later.
        let refused = |edit: &dyn Fn(&mut Scenario), field: &str| {
            let mut s = Scenario::paper();
            edit(&mut s);
            let e = s.validate().expect_err(field).to_string();
            assert!(e.contains(field), "{field}: {e}");
        };
        refused(&|s| s.area.size_m = 100_000.0, "area.size_m");
        refused(&|s| s.mission.dt_s = 1e-6, "mission.dt_s");
        refused(
            &|s| {
                s.mission.t_max_s = 86_400.0;
                s.mission.dt_s = 0.1;
            },
            "mission.dt_s",
        );
        refused(&|s| s.geo.alt_m = f64::NAN, "geo.alt_m");
        refused(
            &|s| s.env.reward.time_per_s = f64::NAN,
            "env.reward.time_per_s",
        );
        refused(
            &|s| s.env.reward.shaping_per_gu = -1.0,
            "env.reward.shaping_per_gu",
        );
        refused(
            &|s| s.env.reward.completion_bonus = f64::INFINITY,
            "env.reward.completion_bonus",
        );
        Scenario::paper()
            .validate()
            .expect("the paper scenario stays valid");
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
        // One 30 m building on a square footprint of 0.0002° with its south-west corner at (lon, lat).
        let square = |lon: f64, lat: f64| {
            let (e, n) = (lon + 0.0002, lat + 0.0002);
            format!(
                r#"{{"type":"FeatureCollection","features":[{{"type":"Feature","properties":{{"height":30}},"geometry":{{"type":"Polygon","coordinates":[[[{lon},{lat}],[{e},{lat}],[{e},{n}],[{lon},{n}],[{lon},{lat}]]]}}}}]}}"#
            )
        };
        let (lon, lat) = (149.1660, -35.3630);
        let city = square(lon, lat);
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
        // Footprints 1000 km away (a wrong origin or file) are refused, naming the building.
        let far = square(lon, lat + 9.0);
        std::fs::write(dir.path().join("city.geojson"), far).expect("write");
        let e = Scenario::load(&scen_path)
            .expect("valid")
            .build()
            .expect_err("far away")
            .to_string();
        assert!(
            e.contains("site.path")
                && e.contains("building 0")
                && e.contains("outside the flight area"),
            "{e}"
        );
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
