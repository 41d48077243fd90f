//! The mission as GeoJSON: the flown path as a LineString of `[lon, lat, alt]` (alt in metres
//! above the ellipsoid, per RFC 7946's optional third coordinate), the GUs as Points with their
//! delivery status, and the buildings as Polygons with their height.

use geojson::{Feature, FeatureCollection, Geometry, JsonObject, Value};
use nalgebra::Vector3;
use serde_json::json;

use crate::geodesy::LocalFrame;
use crate::mission::gu_finished;
use crate::rollout::MissionLog;
use crate::site::Site;

fn props(v: serde_json::Value) -> Option<JsonObject> {
    v.as_object().cloned()
}

fn lon_lat_alt(frame: &LocalFrame, p: &Vector3<f64>) -> Vec<f64> {
    let g = frame.to_geodetic(p);
    vec![g.lon_deg, g.lat_deg, g.alt_m]
}

/// The FeatureCollection as text.
pub fn write_mission_geojson(
    frame: &LocalFrame,
    start_enu_m: &Vector3<f64>,
    log: &MissionLog,
    gus_enu_m: &[Vector3<f64>],
    payload_bits: f64,
    site: &Site,
) -> String {
    let mut features = vec![];
    let mut path = vec![lon_lat_alt(frame, start_enu_m)];
    path.extend(
        log.trajectory
            .points
            .iter()
            .map(|p| lon_lat_alt(frame, &p.pos_enu_m)),
    );
    features.push(Feature {
        bbox: None,
        geometry: Some(Geometry::new(Value::LineString(path))),
        id: None,
        properties: props(json!({
            "kind": "trajectory",
            "planner": log.trajectory.planner,
            "dt_s": log.trajectory.dt_s,
            "steps": log.trajectory.points.len(),
        })),
        foreign_members: None,
    });
    let last = log.delivered_bits.last();
    for (i, g) in gus_enu_m.iter().enumerate() {
        let delivered = last.map(|d| d[i]).unwrap_or(0.0);
        features.push(Feature {
            bbox: None,
            geometry: Some(Geometry::new(Value::Point(lon_lat_alt(frame, g)))),
            id: None,
            properties: props(json!({
                "kind": "gu",
                "gu": i,
                "delivered_bits": delivered,
                "payload_bits": payload_bits,
                "complete": gu_finished(delivered, payload_bits),
            })),
            foreign_members: None,
        });
    }
    for b in site.buildings() {
        let mut ring: Vec<Vec<f64>> = b
            .footprint_enu_m()
            .iter()
            .map(|p| {
                let g = frame.to_geodetic(&Vector3::new(p[0], p[1], 0.0));
                vec![g.lon_deg, g.lat_deg]
            })
            .collect();
        if let Some(first) = ring.first().cloned() {
            ring.push(first);
        }
        features.push(Feature {
            bbox: None,
            geometry: Some(Geometry::new(Value::Polygon(vec![ring]))),
            id: None,
            properties: props(json!({ "kind": "building", "height": b.height_m() })),
            foreign_members: None,
        });
    }
    FeatureCollection {
        bbox: None,
        features,
        foreign_members: None,
    }
    .to_string()
}
