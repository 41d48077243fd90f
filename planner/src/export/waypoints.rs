//! Waypoints from any trajectory, as an ArduPilot/QGC `QGC WPL 110` file and a QGroundControl
//! `.plan` (JSON, QGC's documented schema: fileType, version, groundStation, mission with items,
//! geoFence, rallyPoints).
//!
//! Extraction: runs of steps that stay within `dwell_m` of each other become one waypoint with a
//! hold time; between them the path is simplified with Ramer–Douglas–Peucker to `tolerance_m`.
//! The mission is: TAKEOFF to the start altitude, the waypoints (NAV_WAYPOINT, hold in param1),
//! then LAND at the start. Frame 3 (MAV_FRAME_GLOBAL_RELATIVE_ALT): altitude is ENU z, metres
//! above home, and home is the scenario's ENU origin. Yaw (param4) is NaN, "keep the current
//! heading": `null` in the `.plan`; the WPL text format has no NaN, so it writes 0 there, which
//! ArduPilot ignores for these commands.

use nalgebra::Vector3;
use serde_json::{Value, json};

use super::ExportError;
use crate::geodesy::LocalFrame;
use crate::kinematics::FlightBox;
use crate::trajectory::Trajectory;

/// MAVLink command ids used here.
pub const MAV_CMD_NAV_WAYPOINT: u16 = 16;
pub const MAV_CMD_NAV_LAND: u16 = 21;
pub const MAV_CMD_NAV_TAKEOFF: u16 = 22;
/// MAV_FRAME_GLOBAL (home line) and MAV_FRAME_GLOBAL_RELATIVE_ALT.
pub const FRAME_GLOBAL: u8 = 0;
pub const FRAME_GLOBAL_RELATIVE_ALT: u8 = 3;

/// One extracted waypoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    pub pos_enu_m: Vector3<f64>,
    pub hold_s: f64,
}

/// One mission item, in either file format.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionItem {
    pub command: u16,
    pub frame: u8,
    pub params: [f64; 4],
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

/// Waypoints of `traj` starting from `start_enu_m`.
pub fn extract_waypoints(
    traj: &Trajectory,
    start_enu_m: &Vector3<f64>,
    dwell_m: f64,
    tolerance_m: f64,
) -> Vec<Waypoint> {
    // Collapse dwell runs into one vertex with a hold time.
    let mut verts: Vec<Waypoint> = vec![Waypoint {
        pos_enu_m: *start_enu_m,
        hold_s: 0.0,
    }];
    for p in &traj.points {
        let last = verts.last_mut().expect("starts non-empty");
        if (p.pos_enu_m - last.pos_enu_m).norm() <= dwell_m {
            last.hold_s += traj.dt_s;
        } else {
            verts.push(Waypoint {
                pos_enu_m: p.pos_enu_m,
                hold_s: 0.0,
            });
        }
    }
    // RDP between vertices that must stay: the ends and every hold.
    let keep_idx: Vec<usize> = (0..verts.len())
        .filter(|&i| i == 0 || i + 1 == verts.len() || verts[i].hold_s > 0.0)
        .collect();
    let mut keep = vec![false; verts.len()];
    for w in keep_idx.windows(2) {
        rdp(&verts, w[0], w[1], tolerance_m, &mut keep);
    }
    for &i in &keep_idx {
        keep[i] = true;
    }
    // The start itself is the takeoff point, not a waypoint.
    verts
        .into_iter()
        .zip(keep)
        .skip(1)
        .filter(|(_, k)| *k)
        .map(|(v, _)| v)
        .collect()
}

fn rdp(v: &[Waypoint], a: usize, b: usize, tol: f64, keep: &mut [bool]) {
    if b <= a + 1 {
        return;
    }
    let (pa, pb) = (v[a].pos_enu_m, v[b].pos_enu_m);
    let ab = pb - pa;
    let len2 = ab.norm_squared();
    let (mut far, mut far_d) = (a, 0.0);
    for (i, w) in v.iter().enumerate().take(b).skip(a + 1) {
        let ap = w.pos_enu_m - pa;
        let d = if len2 > 0.0 {
            (ap - ab * (ap.dot(&ab) / len2).clamp(0.0, 1.0)).norm()
        } else {
            ap.norm()
        };
        if d > far_d {
            far = i;
            far_d = d;
        }
    }
    if far_d > tol {
        keep[far] = true;
        rdp(v, a, far, tol, keep);
        rdp(v, far, b, tol, keep);
    }
}

/// The mission items: TAKEOFF, waypoints, LAND at the start.
pub fn mission_items(
    frame: &LocalFrame,
    start_enu_m: &Vector3<f64>,
    waypoints: &[Waypoint],
) -> Vec<MissionItem> {
    let item = |command: u16, params: [f64; 4], p: &Vector3<f64>| {
        let g = frame.to_geodetic(&Vector3::new(p.x, p.y, 0.0));
        MissionItem {
            command,
            frame: FRAME_GLOBAL_RELATIVE_ALT,
            params,
            lat_deg: g.lat_deg,
            lon_deg: g.lon_deg,
            alt_m: p.z,
        }
    };
    let keep_yaw = f64::NAN;
    let mut items = vec![item(
        MAV_CMD_NAV_TAKEOFF,
        [0.0, 0.0, 0.0, keep_yaw],
        start_enu_m,
    )];
    for w in waypoints {
        items.push(item(
            MAV_CMD_NAV_WAYPOINT,
            [w.hold_s, 0.0, 0.0, keep_yaw],
            &w.pos_enu_m,
        ));
    }
    items.push(item(
        MAV_CMD_NAV_LAND,
        [0.0, 0.0, 0.0, keep_yaw],
        &Vector3::new(start_enu_m.x, start_enu_m.y, 0.0),
    ));
    items
}

/// `QGC WPL 110` text: line 0 is home (frame 0, absolute altitude), then the items.
pub fn write_wpl(frame: &LocalFrame, items: &[MissionItem]) -> String {
    let home = frame.origin();
    let mut out = String::from("QGC WPL 110\n");
    out.push_str(&format!(
        "0\t1\t{FRAME_GLOBAL}\t{MAV_CMD_NAV_WAYPOINT}\t0\t0\t0\t0\t{:.8}\t{:.8}\t{:.3}\t1\n",
        home.lat_deg, home.lon_deg, home.alt_m
    ));
    let wpl = |x: f64| if x.is_nan() { 0.0 } else { x };
    for (k, it) in items.iter().enumerate() {
        out.push_str(&format!(
            "{}\t0\t{}\t{}\t{}\t{}\t{}\t{}\t{:.8}\t{:.8}\t{:.3}\t1\n",
            k + 1,
            it.frame,
            it.command,
            wpl(it.params[0]),
            wpl(it.params[1]),
            wpl(it.params[2]),
            wpl(it.params[3]),
            it.lat_deg,
            it.lon_deg,
            it.alt_m
        ));
    }
    out
}

/// Reads `QGC WPL 110` text: `(home, items)`.
pub fn read_wpl(text: &str) -> Result<(MissionItem, Vec<MissionItem>), ExportError> {
    let bad = |line: usize, message: String| ExportError::Format {
        what: "QGC WPL",
        line,
        message,
    };
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == "QGC WPL 110" => {}
        other => {
            return Err(bad(
                1,
                format!("expected `QGC WPL 110`, got {:?}", other.map(|o| o.1)),
            ));
        }
    }
    let mut items = vec![];
    for (k, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split('\t').collect();
        if f.len() != 12 {
            return Err(bad(k + 1, format!("{} fields, expected 12", f.len())));
        }
        let num = |i: usize| -> Result<f64, ExportError> {
            f[i].trim()
                .parse::<f64>()
                .map_err(|e| bad(k + 1, format!("field {i} `{}`: {e}", f[i])))
        };
        let seq = num(0)? as usize;
        if seq != items.len() {
            return Err(bad(
                k + 1,
                format!("sequence number {seq}, expected {}", items.len()),
            ));
        }
        items.push(MissionItem {
            frame: num(2)? as u8,
            command: num(3)? as u16,
            params: [num(4)?, num(5)?, num(6)?, num(7)?],
            lat_deg: num(8)?,
            lon_deg: num(9)?,
            alt_m: num(10)?,
        });
    }
    if items.is_empty() {
        return Err(bad(2, "no home line".into()));
    }
    let home = items.remove(0);
    Ok((home, items))
}

/// A QGroundControl `.plan` (JSON) with the items, a geofence polygon from the flight box,
/// and no rally points. `firmware_type` is MAV_AUTOPILOT (3 ArduPilot, 12 PX4).
pub fn write_qgc_plan(
    frame: &LocalFrame,
    items: &[MissionItem],
    fence: &FlightBox,
    cruise_speed_mps: f64,
    firmware_type: u8,
) -> Value {
    let home = frame.origin();
    let qgc_items: Vec<Value> = items
        .iter()
        .enumerate()
        .map(|(k, it)| {
            json!({
                "type": "SimpleItem",
                "autoContinue": true,
                "command": it.command,
                "doJumpId": k + 1,
                "frame": it.frame,
                "params": [num(it.params[0]), num(it.params[1]), num(it.params[2]), num(it.params[3]), it.lat_deg, it.lon_deg, it.alt_m],
                "Altitude": it.alt_m,
                "AltitudeMode": 1,
                "AMSLAltAboveTerrain": null,
            })
        })
        .collect();
    let corner = |x: f64, y: f64| {
        let g = frame.to_geodetic(&Vector3::new(x, y, 0.0));
        json!([g.lat_deg, g.lon_deg])
    };
    let (lo, hi) = (fence.min_enu_m, fence.max_enu_m);
    json!({
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": firmware_type,
            "vehicleType": 2,
            "globalPlanAltitudeMode": 1,
            "globalPlanAltitudeMode": 1,
            "cruiseSpeed": cruise_speed_mps,
            "hoverSpeed": cruise_speed_mps,
            "plannedHomePosition": [home.lat_deg, home.lon_deg, home.alt_m],
            "items": qgc_items,
        },
        "geoFence": {
            "version": 2,
            "circles": [],
            "polygons": [{
                "inclusion": true,
                "version": 1,
                "polygon": [corner(lo[0], lo[1]), corner(hi[0], lo[1]), corner(hi[0], hi[1]), corner(lo[0], hi[1])],
            }],
        },
        "rallyPoints": { "version": 2, "points": [] },
    })
}

/// A JSON number, or `null` for NaN ("unchanged" in QGC's params).
fn num(x: f64) -> Value {
    serde_json::Number::from_f64(x)
        .map(Value::Number)
        .unwrap_or(Value::Null)
}

/// Reads the mission items back from a `.plan`, checking the schema's required fields.
pub fn read_qgc_plan(text: &str) -> Result<Vec<MissionItem>, ExportError> {
    let v: Value = serde_json::from_str(text)?;
    let bad = |message: String| ExportError::Format {
        what: "QGC plan",
        line: 0,
        message,
    };
    if v["fileType"] != "Plan" {
        return Err(bad(format!(
            "fileType is {}, expected \"Plan\"",
            v["fileType"]
        )));
    }
    for key in [
        "version",
        "groundStation",
        "mission",
        "geoFence",
        "rallyPoints",
    ] {
        if v.get(key).is_none() {
            return Err(bad(format!("missing `{key}`")));
        }
    }
    let items = v["mission"]["items"]
        .as_array()
        .ok_or_else(|| bad("mission.items is not an array".into()))?;
    items
        .iter()
        .enumerate()
        .map(|(k, it)| {
            let p = it["params"]
                .as_array()
                .filter(|p| p.len() == 7)
                .ok_or_else(|| bad(format!("item {k}: params must have 7 entries")))?;
            let f = |i: usize| p[i].as_f64().unwrap_or(f64::NAN);
            Ok(MissionItem {
                command: it["command"]
                    .as_u64()
                    .ok_or_else(|| bad(format!("item {k}: no command")))?
                    as u16,
                frame: it["frame"]
                    .as_u64()
                    .ok_or_else(|| bad(format!("item {k}: no frame")))?
                    as u8,
                params: [f(0), f(1), f(2), f(3)],
                lat_deg: f(4),
                lon_deg: f(5),
                alt_m: f(6),
            })
        })
        .collect()
}
