//! Mission output formats, as pure text in and out (the CLI writes the files):
//! - [`csv`]: the trajectory, one row per step;
//! - [`geo`]: a GeoJSON FeatureCollection of the path (with altitude), GUs and buildings;
//! - [`waypoints`]: waypoints extracted from any trajectory, as an ArduPilot/QGC
//!   `QGC WPL 110` file and a QGroundControl `.plan`;
//! - [`summary`]: the `summary.json` record of a plan, with the scenario's hash.
//!
//! Geodetic coordinates come from the scenario's ENU origin ([`crate::geodesy::LocalFrame`]):
//! ENU z is height above the origin (home), which is what MAVLink's relative-altitude frame wants.

pub mod csv;
pub mod geo;
pub mod summary;
pub mod waypoints;

use thiserror::Error;

/// A file of ours that does not read back.
#[derive(Debug, Error)]
pub enum ExportError {
    #[error("CSV: {0}")]
    Csv(#[from] ::csv::Error),
    #[error("{what}: line {line}: {message}")]
    Format {
        what: &'static str,
        line: usize,
        message: String,
    },
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
}

#[cfg(test)]
mod tests {
    use std::path::Path;
    use std::sync::Arc;

    use nalgebra::Vector3;

    use super::waypoints::{
        MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT, extract_waypoints,
        mission_items, read_qgc_plan, read_wpl, write_qgc_plan, write_wpl,
    };
    use super::*;
    use crate::bounds::{BoundConfig, mission_lower_bound};
    use crate::channel::{A2gChannel, ChannelModel};
    use crate::env::{EnvConfig, MissionEnv};
    use crate::evaluate::evaluate;
    use crate::geodesy::LocalFrame;
    use crate::mission::MissionParams;
    use crate::planners::heuristic::{HeuristicConfig, HeuristicPlanner};
    use crate::rollout::{MissionLog, run_mission};
    use crate::scenario::{Scenario, World};
    use crate::site::geojson::{GeoJsonOptions, parse_geojson};
    use crate::trajectory::{Trajectory, TrajectoryPoint};

    fn paper_mission() -> (World, MissionParams, MissionLog) {
        let world = Scenario::paper().build().expect("world");
        let a2g = A2gChannel {
            params: world.a2g,
            carrier_hz: world.scenario.radio.carrier_hz,
        };
        let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
        let mut env = MissionEnv::new(&world, a2g, EnvConfig::default())
            .expect("env")
            .with_delivery_channel(truth);
        let mut planner = HeuristicPlanner::plan(
            env.params(),
            &world.gus_enu_m,
            &a2g,
            HeuristicConfig::default(),
        );
        let log = run_mission(&mut env, &mut planner).expect("run");
        let params = env.params().clone();
        (world, params, log)
    }

    #[test]
    fn csv_reads_back_exactly() {
        let (_, _, log) = paper_mission();
        let text = csv::write_trajectory_csv(&log).expect("csv");
        assert!(text.starts_with("t_s,x_enu_m,y_enu_m,z_enu_m,"));
        let rows = csv::read_trajectory_csv(&text).expect("reads");
        assert_eq!(rows.len(), log.trajectory.points.len());
        for ((r, p), (a, d)) in rows
            .iter()
            .zip(&log.trajectory.points)
            .zip(log.associated.iter().zip(&log.delivered_bits))
        {
            assert_eq!(&r.point, p);
            let assoc: Vec<usize> = a
                .iter()
                .enumerate()
                .filter(|(_, x)| **x)
                .map(|(i, _)| i)
                .collect();
            assert_eq!(&r.associated, &assoc);
            assert_eq!(&r.delivered_bits, d);
        }
        let e = csv::read_trajectory_csv("t_s,x\n1,2\n")
            .expect_err("too few columns")
            .to_string();
        assert!(e.contains("columns"), "{e}");
    }

    #[test]
    fn geojson_reads_back_and_its_buildings_reimport() {
        let (world, params, log) = paper_mission();
        let frame = LocalFrame::new(world.scenario.origin());
        let text = geo::write_mission_geojson(
            &frame,
            &world.start_enu_m,
            &log,
            &world.gus_enu_m,
            params.payload_bits,
            &world.site,
        );
        let fc: geojson::FeatureCollection = text.parse().expect("valid GeoJSON");
        let Some(geojson::Value::LineString(path)) =
            fc.features[0].geometry.as_ref().map(|g| g.value.clone())
        else {
            panic!("first feature is the trajectory LineString");
        };
        assert_eq!(path.len(), log.trajectory.points.len() + 1);
        let back = frame.to_enu(&crate::geodesy::GeoPoint {
            lon_deg: path[5][0],
            lat_deg: path[5][1],
            alt_m: path[5][2],
        });
        assert!((back - log.trajectory.points[4].pos_enu_m).norm() < 1e-3);
        let gus = fc
            .features
            .iter()
            .filter(|f| f.property("kind").and_then(|k| k.as_str()) == Some("gu"))
            .count();
        assert_eq!(gus, world.gus_enu_m.len());
        let imp = parse_geojson(
            &text,
            Path::new("mission.geojson"),
            &GeoJsonOptions {
                origin: world.scenario.origin(),
                default_height_m: None,
                metres_per_level: 3.0,
            },
        )
        .expect("buildings re-import");
        assert_eq!(imp.skipped_features, 1 + world.gus_enu_m.len());
        assert_eq!(imp.site.buildings().len(), world.site.buildings().len());
        for (a, b) in imp.site.buildings().iter().zip(world.site.buildings()) {
            assert_eq!(a.height_m(), b.height_m());
            for (p, q) in a.footprint_enu_m().iter().zip(b.footprint_enu_m()) {
                assert!((p[0] - q[0]).abs() < 1e-3 && (p[1] - q[1]).abs() < 1e-3);
            }
        }
    }

    #[test]
    fn waypoints_keep_holds_and_read_back_in_both_formats() {
        let (world, params, log) = paper_mission();
        let frame = LocalFrame::new(world.scenario.origin());
        let wps = extract_waypoints(&log.trajectory, &world.start_enu_m, 0.5, 5.0);
        let held: f64 = wps.iter().map(|w| w.hold_s).sum();
        let hovering = log
            .trajectory
            .points
            .windows(2)
            .filter(|w| (w[1].pos_enu_m - w[0].pos_enu_m).norm() <= 0.5)
            .count() as f64;
        assert!(
            (held - hovering * params.dt_s).abs() <= params.dt_s * wps.len() as f64,
            "{held} vs {hovering}"
        );
        assert!(
            wps.len() < log.trajectory.points.len() / 2,
            "{} waypoints",
            wps.len()
        );
        let items = mission_items(&frame, &world.start_enu_m, &wps);
        assert_eq!(items[0].command, MAV_CMD_NAV_TAKEOFF);
        assert_eq!(items.last().map(|i| i.command), Some(MAV_CMD_NAV_LAND));
        assert!(
            items[1..items.len() - 1]
                .iter()
                .all(|i| i.command == MAV_CMD_NAV_WAYPOINT)
        );
        // Every waypoint altitude is inside the flight box.
        assert!(
            items[1..items.len() - 1]
                .iter()
                .all(|i| (250.0..=750.0).contains(&i.alt_m))
        );

        let wpl = write_wpl(&frame, &items);
        let (home, back) = read_wpl(&wpl).expect("reads");
        assert!((home.lat_deg - world.scenario.geo.lat_deg).abs() < 1e-8);
        assert_eq!(back.len(), items.len());
        // WPL has no NaN: "keep yaw" reads back as 0.
        let wpl_params = |p: [f64; 4]| p.map(|x| if x.is_nan() { 0.0 } else { x });
        for (a, b) in back.iter().zip(&items) {
            assert_eq!(
                (a.command, a.frame, a.params),
                (b.command, b.frame, wpl_params(b.params))
            );
            assert!((a.lat_deg - b.lat_deg).abs() < 1e-8 && (a.lon_deg - b.lon_deg).abs() < 1e-8);
            assert!((a.alt_m - b.alt_m).abs() < 1e-3);
        }
        assert!(read_wpl("QGC WPL 120\n").is_err());
        let e = read_wpl("QGC WPL 110\n0\t1\t0\n")
            .expect_err("short line")
            .to_string();
        assert!(e.contains("line 2") && e.contains("12"), "{e}");

        let plan = write_qgc_plan(&frame, &items, &params.fence, 50.0, 3);
        assert_eq!(plan["fileType"], "Plan");
        assert_eq!(plan["mission"]["version"], 2);
        assert_eq!(
            plan["geoFence"]["polygons"][0]["polygon"]
                .as_array()
                .map(|p| p.len()),
            Some(4)
        );
        assert!(
            plan["mission"]["items"][1]["params"][3].is_null(),
            "yaw is null: keep heading"
        );
        let back = read_qgc_plan(&plan.to_string()).expect("reads");
        assert_eq!(back.len(), items.len());
        for (a, b) in back.iter().zip(&items) {
            assert_eq!((a.command, a.frame), (b.command, b.frame));
            assert_eq!(a.params.map(f64::to_bits), b.params.map(f64::to_bits));
            assert_eq!(
                (a.lat_deg, a.lon_deg, a.alt_m),
                (b.lat_deg, b.lon_deg, b.alt_m)
            );
        }
        let e = read_qgc_plan(r#"{"fileType":"Mission"}"#)
            .expect_err("wrong type")
            .to_string();
        assert!(e.contains("fileType"), "{e}");
    }

    #[test]
    fn waypoint_extraction_on_a_hand_made_path() {
        // East 100 m in 2 steps, hover 3 s, then north 100 m in 2 steps.
        let p = |t: f64, x: f64, y: f64| TrajectoryPoint {
            t_s: t,
            pos_enu_m: Vector3::new(x, y, 300.0),
            vel_enu_mps: Vector3::zeros(),
            heading_rad: 0.0,
            pitch_rad: 0.0,
            tx_power_dbm: 33.0,
        };
        let traj = Trajectory {
            planner: "hand".into(),
            dt_s: 1.0,
            points: vec![
                p(1.0, 50.0, 0.0),
                p(2.0, 100.0, 0.0),
                p(3.0, 100.0, 0.0),
                p(4.0, 100.0, 0.0),
                p(5.0, 100.0, 0.0),
                p(6.0, 100.0, 50.0),
                p(7.0, 100.0, 100.0),
            ],
        };
        let w = extract_waypoints(&traj, &Vector3::new(0.0, 0.0, 300.0), 0.5, 1.0);
        assert_eq!(w.len(), 2, "{w:?}");
        assert_eq!(w[0].pos_enu_m, Vector3::new(100.0, 0.0, 300.0));
        assert_eq!(w[0].hold_s, 3.0);
        assert_eq!(w[1].pos_enu_m, Vector3::new(100.0, 100.0, 300.0));
    }

    #[test]
    fn summary_round_trips_and_hash_tracks_the_scenario() {
        let (world, params, log) = paper_mission();
        let ev = evaluate(
            &log.trajectory,
            &params,
            &world.gus_enu_m,
            &world.truth,
            25.0,
        );
        let lb = mission_lower_bound(
            &params,
            &world.gus_enu_m,
            &world.truth,
            25.0,
            BoundConfig {
                grid_m: 100.0,
                altitude_levels: 3,
                rx_slack_db: 3.0,
            },
        );
        let s = summary::PlanSummary::new(&world.scenario, "a2g", &ev, &lb);
        assert_eq!(s.scored_by, "truth");
        let back: summary::PlanSummary =
            serde_json::from_str(&serde_json::to_string(&s).expect("json")).expect("reads");
        assert_eq!(back, s);
        assert_eq!(s.scenario_hash, summary::scenario_hash(&Scenario::paper()));
        let mut other = Scenario::paper();
        other.seed += 1;
        assert_ne!(s.scenario_hash, summary::scenario_hash(&other));
        assert_eq!(s.scenario_hash.len(), 64);
    }
}
