//! A scenario survey: how well each GU can be served from where, under the ground truth and under
//! the A2G planning model, and what a single hover point would achieve. Pure computation plus a
//! text rendering; the CLI prints it.

use std::fmt::Write as _;

use nalgebra::Vector3;

use planner::a2g::received_power_dbm;
use planner::kinematics::min_travel_time_s;
use planner::scenario::World;
use planner::service::shared_service_time_s;

/// Per-GU coverage over the survey grid.
#[derive(Debug, Clone)]
pub struct GuCoverage {
    pub pos_enu_m: Vector3<f64>,
    /// Fraction of grid points where the GU associates at P_max, under the truth.
    pub covered_truth: f64,
    /// The same under the A2G model.
    pub covered_a2g: f64,
    /// Fraction of grid points with a clear line of sight.
    pub los: f64,
}

/// The best single hover point: the one that serves the most GUs, and among those the one with
/// the shortest out–serve–back mission for the GUs it serves.
#[derive(Debug, Clone)]
pub struct HoverPlan {
    pub pos_enu_m: Vector3<f64>,
    /// GUs served from here.
    pub served: usize,
    pub service_s: f64,
    /// Out, serve, back: rest-to-rest flights at the kinematic limits plus the service time.
    pub mission_s: f64,
}

#[derive(Debug, Clone)]
pub struct Survey {
    pub points: usize,
    pub gus: Vec<GuCoverage>,
    /// RMSE of the A2G mean loss against the truth over every (GU, grid point) link, dB.
    pub a2g_rmse_db: f64,
    pub hover: Option<HoverPlan>,
}

/// Surveys a grid of UAV positions, `grid_m` apart horizontally, at six altitudes.
pub fn run(world: &World, grid_m: f64) -> Survey {
    let s = &world.scenario;
    let f = world.fence;
    let n_xy = ((f.max_enu_m[0] - f.min_enu_m[0]) / grid_m).floor() as usize + 1;
    let altitudes: Vec<f64> = (0..6)
        .map(|k| f.min_enu_m[2] + (f.max_enu_m[2] - f.min_enu_m[2]) * k as f64 / 5.0)
        .collect();
    let mut gus: Vec<GuCoverage> = world
        .gus_enu_m
        .iter()
        .map(|g| GuCoverage {
            pos_enu_m: *g,
            covered_truth: 0.0,
            covered_a2g: 0.0,
            los: 0.0,
        })
        .collect();
    let (mut sq, mut n_links, mut points) = (0.0, 0usize, 0usize);
    let mut best: Option<HoverPlan> = None;
    let mut served_rx = Vec::with_capacity(gus.len());
    for &z in &altitudes {
        for j in 0..n_xy {
            for i in 0..n_xy {
                let uav = Vector3::new(i as f64 * grid_m, j as f64 * grid_m, z);
                points += 1;
                let mut cover = 0;
                served_rx.clear();
                for (k, g) in world.gus_enu_m.iter().enumerate() {
                    let truth = world.truth.link(g, &uav);
                    let a2g = world.a2g.mean_loss_db(s.radio.carrier_hz, &uav, g);
                    sq += (a2g - truth.loss_db).powi(2);
                    n_links += 1;
                    let rx = received_power_dbm(s.radio.p_max_dbm, truth.loss_db);
                    let served = rx >= s.radio.p_min_dbm;
                    if served {
                        served_rx.push(rx);
                    }
                    cover += usize::from(served);
                    gus[k].covered_truth += f64::from(u8::from(served));
                    gus[k].covered_a2g += f64::from(u8::from(
                        received_power_dbm(s.radio.p_max_dbm, a2g) >= s.radio.p_min_dbm,
                    ));
                    gus[k].los += f64::from(u8::from(truth.los));
                }
                if cover == 0 {
                    continue;
                }
                if let Some(service_s) = shared_service_time_s(
                    &served_rx,
                    s.radio.p_min_dbm,
                    s.radio.bandwidth_hz,
                    s.radio.noise_figure_db,
                    s.mission.payload_bits,
                ) {
                    let fly = min_travel_time_s(
                        (uav - world.start_enu_m).norm(),
                        world.limits.v_max_mps,
                        world.limits.a_max_mps2,
                    );
                    let mission_s = 2.0 * fly + service_s;
                    if best
                        .as_ref()
                        .is_none_or(|b| (cover, -mission_s) > (b.served, -b.mission_s))
                    {
                        best = Some(HoverPlan {
                            pos_enu_m: uav,
                            served: cover,
                            service_s,
                            mission_s,
                        });
                    }
                }
            }
        }
    }
    for g in &mut gus {
        g.covered_truth /= points as f64;
        g.covered_a2g /= points as f64;
        g.los /= points as f64;
    }
    Survey {
        points,
        gus,
        a2g_rmse_db: (sq / n_links.max(1) as f64).sqrt(),
        hover: best,
    }
}

/// The survey as a human-readable report.
pub fn render(world: &World, survey: &Survey) -> String {
    let s = &world.scenario;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "scenario `{}`: {:.0} m × {:.0} m, UAV {:.0}–{:.0} m, {} GUs, P_max {} dBm, P_min {} dBm, \
         {:.1} MHz, payload {:.1} Mbit/GU",
        s.name,
        s.area.size_m,
        s.area.size_m,
        s.area.h_min_m,
        s.area.h_max_m,
        world.gus_enu_m.len(),
        s.radio.p_max_dbm,
        s.radio.p_min_dbm,
        s.radio.bandwidth_hz / 1e6,
        s.mission.payload_bits / 1e6
    );
    let _ = writeln!(
        out,
        "site: {} buildings, tallest {:.1} m; survey of {} UAV positions",
        world.site.buildings().len(),
        world.site.max_height_m(),
        survey.points
    );
    let _ = writeln!(
        out,
        "\n GU      x (m)    y (m)   LoS   served(truth)  served(A2G)"
    );
    for (k, g) in survey.gus.iter().enumerate() {
        let _ = writeln!(
            out,
            "{:>3} {:>9.1} {:>8.1} {:>6.2} {:>14.2} {:>12.2}",
            k, g.pos_enu_m.x, g.pos_enu_m.y, g.los, g.covered_truth, g.covered_a2g
        );
    }
    let _ = writeln!(
        out,
        "\nA2G model vs ground truth over all surveyed links: RMSE {:.2} dB",
        survey.a2g_rmse_db
    );
    match &survey.hover {
        Some(h) => {
            let _ = writeln!(
                out,
                "best single hover point ({:.0}, {:.0}, {:.0}) m serves {} of {} GUs (truth): \
                 service {:.1} s, out + serve + back {:.1} s",
                h.pos_enu_m.x,
                h.pos_enu_m.y,
                h.pos_enu_m.z,
                h.served,
                world.gus_enu_m.len(),
                h.service_s,
                h.mission_s
            );
            if h.served < world.gus_enu_m.len() {
                let _ = writeln!(out, "no single point serves every GU: the UAV must move");
            }
        }
        None => {
            let _ = writeln!(out, "no surveyed point serves any GU");
        }
    }
    out
}
