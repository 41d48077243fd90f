//! The sections of a scenario file, as written (validated by [`super::validate`]).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::a2g::A2gEnvironment;
use crate::site::synthetic::CityPreset;
use crate::truth::GroundTruthParams;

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
