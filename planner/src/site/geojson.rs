//! Import of real building footprints from GeoJSON (for example an OpenStreetMap export).
//!
//! Every `Polygon` or `MultiPolygon` feature is a building. Its height comes from the `height`
//! property (a number, or a string such as `"12"` or `"12.5 m"`), else from `building:levels` ×
//! `metres_per_level`, else from `default_height_m` if one is given; otherwise the import fails
//! naming the feature. Only the outer ring is used: courtyards count as built (a conservative
//! choice for LoS). Longitude/latitude are projected to ENU metres around `origin`.
//! Features of other geometry types are skipped and counted, never dropped silently.

use std::path::{Path, PathBuf};

use geojson::{GeoJson, Value};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::{Building, BuildingError, Site};
use crate::geodesy::{GeoPoint, LocalFrame};

/// How to read a GeoJSON building file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GeoJsonOptions {
    /// Geodetic origin of the local ENU frame (the UAV's start).
    pub origin: GeoPoint,
    /// Height for features that give neither `height` nor `building:levels`.
    pub default_height_m: Option<f64>,
    /// Storey height used with `building:levels`, m.
    pub metres_per_level: f64,
}

/// What went wrong reading a GeoJSON file; every variant names the file.
#[derive(Debug, Error)]
pub enum GeoJsonError {
    #[error("cannot read GeoJSON file {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not valid GeoJSON: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: expected a FeatureCollection or a Feature, got a bare geometry")]
    NotFeatures { path: PathBuf },
    #[error("{path}: feature {index}{id}: {reason}")]
    Feature {
        path: PathBuf,
        index: usize,
        id: String,
        reason: String,
    },
    #[error("{path}: no Polygon or MultiPolygon features ({skipped} other features skipped)")]
    NoBuildings { path: PathBuf, skipped: usize },
}

/// The result of an import: the site and what was left out.
#[derive(Debug, Clone)]
pub struct GeoJsonImport {
    pub site: Site,
    /// Features that were not polygons (points, lines, ...).
    pub skipped_features: usize,
}

/// Reads a GeoJSON file of building footprints.
pub fn load_geojson_file(
    path: &Path,
    opts: &GeoJsonOptions,
) -> Result<GeoJsonImport, GeoJsonError> {
    let text = std::fs::read_to_string(path).map_err(|source| GeoJsonError::Io {
        path: path.to_owned(),
        source,
    })?;
    parse_geojson(&text, path, opts)
}

/// Parses GeoJSON text; `path` is only used in error messages.
pub fn parse_geojson(
    text: &str,
    path: &Path,
    opts: &GeoJsonOptions,
) -> Result<GeoJsonImport, GeoJsonError> {
    let gj: GeoJson = text
        .parse()
        .map_err(|e: geojson::Error| GeoJsonError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
    let features = match gj {
        GeoJson::FeatureCollection(fc) => fc.features,
        GeoJson::Feature(f) => vec![f],
        GeoJson::Geometry(_) => {
            return Err(GeoJsonError::NotFeatures {
                path: path.to_owned(),
            });
        }
    };
    let frame = LocalFrame::new(opts.origin);
    let mut buildings = Vec::new();
    let mut skipped = 0;
    for (index, f) in features.iter().enumerate() {
        let fail = |reason: String| GeoJsonError::Feature {
            path: path.to_owned(),
            index,
            id: f
                .id
                .as_ref()
                .map(|id| match id {
                    geojson::feature::Id::String(s) => format!(" (id {s})"),
                    geojson::feature::Id::Number(n) => format!(" (id {n})"),
                })
                .unwrap_or_default(),
            reason,
        };
        let polygons = match f.geometry.as_ref().map(|g| &g.value) {
            Some(Value::Polygon(p)) => vec![p],
            Some(Value::MultiPolygon(mp)) => mp.iter().collect(),
            _ => {
                skipped += 1;
                continue;
            }
        };
        let height_m = feature_height_m(f, opts).map_err(&fail)?;
        for rings in polygons {
            let outer = rings
                .first()
                .ok_or_else(|| fail("polygon has no rings".into()))?;
            let mut ring = Vec::with_capacity(outer.len());
            for pos in outer {
                if pos.len() < 2 {
                    return Err(fail(format!(
                        "position {pos:?} needs longitude and latitude"
                    )));
                }
                let (lon, lat) = (pos[0], pos[1]);
                if !(-180.0..=180.0).contains(&lon) || !(-90.0..=90.0).contains(&lat) {
                    return Err(fail(format!(
                        "position ({lon}, {lat}) is not a longitude/latitude in degrees"
                    )));
                }
                let enu = frame.to_enu(&GeoPoint {
                    lat_deg: lat,
                    lon_deg: lon,
                    alt_m: opts.origin.alt_m,
                });
                ring.push([enu.x, enu.y]);
            }
            let b = Building::polygon(ring, height_m)
                .map_err(|e: BuildingError| fail(e.to_string()))?;
            buildings.push(b);
        }
    }
    if buildings.is_empty() {
        return Err(GeoJsonError::NoBuildings {
            path: path.to_owned(),
            skipped,
        });
    }
    Ok(GeoJsonImport {
        site: Site::new(buildings),
        skipped_features: skipped,
    })
}

fn number_of(v: &serde_json::Value) -> Option<f64> {
    match v {
        serde_json::Value::Number(n) => n.as_f64(),
        // OSM writes "12", "12.5", "12 m" or "12m".
        serde_json::Value::String(s) => {
            let t = s.trim();
            let t = t.strip_suffix('m').unwrap_or(t).trim();
            t.parse().ok()
        }
        _ => None,
    }
}

fn feature_height_m(f: &geojson::Feature, opts: &GeoJsonOptions) -> Result<f64, String> {
    let prop = |k: &str| f.properties.as_ref().and_then(|p| p.get(k));
    let h = if let Some(v) = prop("height") {
        number_of(v).ok_or_else(|| format!("property `height` = {v} is not a height in metres"))?
    } else if let Some(v) = prop("building:levels") {
        let levels = number_of(v)
            .ok_or_else(|| format!("property `building:levels` = {v} is not a number"))?;
        levels * opts.metres_per_level
    } else if let Some(h) = opts.default_height_m {
        h
    } else {
        return Err(
            "no `height` or `building:levels` property and no default height was given".into(),
        );
    };
    if h.is_finite() && h > 0.0 {
        Ok(h)
    } else {
        Err(format!("height {h} m must be a finite number > 0"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ORIGIN: GeoPoint = GeoPoint {
        lat_deg: 22.5,
        lon_deg: 113.9,
        alt_m: 0.0,
    };

    fn opts() -> GeoJsonOptions {
        GeoJsonOptions {
            origin: ORIGIN,
            default_height_m: None,
            metres_per_level: 3.0,
        }
    }

    fn square(lon: f64, lat: f64, props: &str) -> String {
        let d = 0.0002;
        format!(
            r#"{{"type":"Feature","properties":{props},"geometry":{{"type":"Polygon","coordinates":[[[{lon},{lat}],[{},{lat}],[{},{}],[{lon},{}],[{lon},{lat}]]]}}}}"#,
            lon + d,
            lon + d,
            lat + d,
            lat + d
        )
    }

    fn collection(features: &[String]) -> String {
        format!(
            r#"{{"type":"FeatureCollection","features":[{}]}}"#,
            features.join(",")
        )
    }

    #[test]
    fn imports_heights_levels_and_projects_to_enu() {
        let text = collection(&[
            square(113.9, 22.5, r#"{"height":"21.5 m"}"#),
            square(113.901, 22.5, r#"{"building:levels":4}"#),
            r#"{"type":"Feature","properties":{},"geometry":{"type":"Point","coordinates":[113.9,22.5]}}"#.into(),
        ]);
        let imp = parse_geojson(&text, Path::new("city.geojson"), &opts()).expect("valid");
        assert_eq!(imp.skipped_features, 1);
        let b = imp.site.buildings();
        assert_eq!(b.len(), 2);
        assert_eq!(b[0].height_m(), 21.5);
        assert_eq!(b[1].height_m(), 12.0);
        // 0.0002° of longitude at 22.5° N ≈ 20.57 m; of latitude ≈ 22.12 m.
        let bb = b[0].bbox();
        assert!((bb.max[0] - bb.min[0] - 20.57).abs() < 0.1, "{bb:?}");
        assert!((bb.max[1] - bb.min[1] - 22.12).abs() < 0.1, "{bb:?}");
        assert!(bb.min[0].abs() < 1e-6 && bb.min[1].abs() < 1e-6);
        // 0.001° east ≈ 102.8 m.
        assert!((b[1].bbox().min[0] - 102.8).abs() < 0.2);
    }

    #[test]
    fn missing_height_names_the_feature() {
        let text = collection(&[
            square(113.9, 22.5, r#"{"height":10}"#),
            square(113.9, 22.5, r#"{"name":"x"}"#),
        ]);
        let err = parse_geojson(&text, Path::new("osm.geojson"), &opts())
            .expect_err("no height")
            .to_string();
        assert!(err.contains("osm.geojson"), "{err}");
        assert!(err.contains("feature 1"), "{err}");
        assert!(err.contains("height"), "{err}");
        // With a default height it imports.
        let with_default = GeoJsonOptions {
            default_height_m: Some(9.0),
            ..opts()
        };
        let imp = parse_geojson(&text, Path::new("osm.geojson"), &with_default).expect("ok");
        assert_eq!(imp.site.buildings()[1].height_m(), 9.0);
    }

    #[test]
    fn bad_files_give_clear_errors() {
        let p = Path::new("bad.geojson");
        let e = parse_geojson("{ not json", p, &opts())
            .expect_err("parse")
            .to_string();
        assert!(
            e.contains("bad.geojson") && e.contains("not valid GeoJSON"),
            "{e}"
        );
        let e = parse_geojson(r#"{"type":"Point","coordinates":[1,2]}"#, p, &opts())
            .expect_err("geometry")
            .to_string();
        assert!(e.contains("bare geometry"), "{e}");
        let e = parse_geojson(&collection(&[]), p, &opts())
            .expect_err("empty")
            .to_string();
        assert!(e.contains("no Polygon"), "{e}");
        let e = parse_geojson(
            &collection(&[square(113.9, 22.5, r#"{"height":"tall"}"#)]),
            p,
            &opts(),
        )
        .expect_err("bad height")
        .to_string();
        assert!(e.contains("tall"), "{e}");
        let e = parse_geojson(
            &collection(&[square(113.9, 22.5, r#"{"height":-3}"#)]),
            p,
            &opts(),
        )
        .expect_err("negative")
        .to_string();
        assert!(e.contains("> 0"), "{e}");
        let degenerate = r#"{"type":"Feature","id":"way/7","properties":{"height":5},"geometry":{"type":"Polygon","coordinates":[[[113.9,22.5],[113.9,22.5],[113.9,22.5],[113.9,22.5]]]}}"#;
        let e = parse_geojson(&collection(&[degenerate.into()]), p, &opts())
            .expect_err("degenerate")
            .to_string();
        assert!(e.contains("way/7") && e.contains("vertices"), "{e}");
        let far = r#"{"type":"Feature","properties":{"height":5},"geometry":{"type":"Polygon","coordinates":[[[500000,4000000],[500010,4000000],[500010,4000010],[500000,4000000]]]}}"#;
        let e = parse_geojson(&collection(&[far.into()]), p, &opts())
            .expect_err("projected coordinates")
            .to_string();
        assert!(e.contains("longitude/latitude"), "{e}");
        let e = load_geojson_file(Path::new("/nonexistent/x.geojson"), &opts())
            .expect_err("io")
            .to_string();
        assert!(e.contains("/nonexistent/x.geojson"), "{e}");
    }
}
