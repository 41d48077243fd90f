//! The mission picture (SVG): top view with buildings, GUs (numbered, coloured by completion)
//! and the path coloured by altitude, with its colour bar; altitude over time; each GU's
//! delivered data over time, with a legend. Whole-number ticks, few enough not to overlap.

use plotters::prelude::*;

use planner::mission::gu_finished;
use planner::rollout::MissionLog;
use planner::scenario::World;

/// Blue (H_min) → red (H_max).
fn altitude_colour(frac: f64) -> RGBColor {
    let f = frac.clamp(0.0, 1.0);
    RGBColor(
        (40.0 + 215.0 * f) as u8,
        (90.0 * (1.0 - f)) as u8,
        (255.0 * (1.0 - f)) as u8,
    )
}

/// The drawing backend failed (its error, as text: plotters' errors are not `Send`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("drawing the mission picture: {0}")]
pub struct PlotError(pub String);

/// Renders the picture as SVG text.
pub fn mission_svg(world: &World, log: &MissionLog) -> Result<String, PlotError> {
    let mut svg = String::new();
    draw(world, log, &mut svg).map_err(|e| PlotError(e.to_string()))?;
    Ok(svg)
}

fn draw(
    world: &World,
    log: &MissionLog,
    svg: &mut String,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::with_string(svg, (1380, 720)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(720);
    let (bar_area, right) = right.split_horizontally(80);
    let (alt_area, data_area) = right.split_vertically(360);
    let f = world.fence;
    let payload = world.scenario.mission.payload_bits;
    let (h0, h1) = (f.min_enu_m[2], f.max_enu_m[2]);

    // Top view.
    let mut top = ChartBuilder::on(&left)
        .caption(
            format!(
                "{}: top view (path coloured by altitude, blue {h0:.0} m → red {h1:.0} m)",
                log.trajectory.planner
            ),
            ("sans-serif", 16),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(
            f.min_enu_m[0]..f.max_enu_m[0],
            f.min_enu_m[1]..f.max_enu_m[1],
        )?;
    let whole = |v: &f64| format!("{v:.0}");
    top.configure_mesh()
        .x_desc("east (m)")
        .y_desc("north (m)")
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&whole)
        .y_label_formatter(&whole)
        .draw()?;
    let h_max = world.site.max_height_m().max(1.0);
    for b in world.site.buildings() {
        let shade = (220.0 - 140.0 * b.height_m() / h_max) as u8;
        let pts: Vec<(f64, f64)> = b.footprint_enu_m().iter().map(|p| (p[0], p[1])).collect();
        top.draw_series(std::iter::once(Polygon::new(
            pts,
            RGBColor(shade, shade, shade).filled(),
        )))?;
    }
    let mut path = vec![world.start_enu_m];
    path.extend(log.trajectory.points.iter().map(|p| p.pos_enu_m));
    top.draw_series(path.windows(2).map(|w| {
        let frac = ((w[0].z + w[1].z) / 2.0 - h0) / (h1 - h0).max(1e-9);
        PathElement::new(
            vec![(w[0].x, w[0].y), (w[1].x, w[1].y)],
            altitude_colour(frac).stroke_width(2),
        )
    }))?;
    let last = log.delivered_bits.last();
    top.draw_series(world.gus_enu_m.iter().enumerate().map(|(i, g)| {
        let done = last.map(|d| gu_finished(d[i], payload)).unwrap_or(false);
        let c = if done { GREEN.mix(0.9) } else { RED.mix(0.9) };
        Circle::new((g.x, g.y), 6, c.filled())
    }))?;
    top.draw_series(world.gus_enu_m.iter().enumerate().map(|(i, g)| {
        Text::new(
            format!("{i}"),
            (g.x + 12.0, g.y + 12.0),
            ("sans-serif", 13).into_font().color(&BLACK),
        )
    }))?;
    top.draw_series(std::iter::once(TriangleMarker::new(
        (world.start_enu_m.x, world.start_enu_m.y),
        8,
        BLACK.filled(),
    )))?;

    // Altitude over time.
    let t_end = log
        .trajectory
        .points
        .last()
        .map(|p| p.t_s)
        .unwrap_or(1.0)
        .max(1.0);
    let mut alt = ChartBuilder::on(&alt_area)
        .caption("altitude", ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t_end, h0..h1)?;
    alt.configure_mesh()
        .x_desc("time (s)")
        .y_desc("z (m)")
        .x_labels(8)
        .y_labels(6)
        .x_label_formatter(&whole)
        .y_label_formatter(&whole)
        .draw()?;
    let mut series = vec![(0.0, world.start_enu_m.z)];
    series.extend(log.trajectory.points.iter().map(|p| (p.t_s, p.pos_enu_m.z)));
    alt.draw_series(LineSeries::new(series, BLUE.stroke_width(2)))?;

    // Delivered data per GU.
    let mut data = ChartBuilder::on(&data_area)
        .caption("delivered data per GU", ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t_end, 0.0..payload / 1e6 * 1.05)?;
    data.configure_mesh()
        .x_desc("time (s)")
        .y_desc("Mbit")
        .x_labels(8)
        .y_labels(5)
        .x_label_formatter(&whole)
        .y_label_formatter(&whole)
        .draw()?;
    for i in 0..world.gus_enu_m.len() {
        let colour = Palette99::pick(i);
        let mut s = vec![(0.0, 0.0)];
        s.extend(
            log.trajectory
                .points
                .iter()
                .zip(&log.delivered_bits)
                .map(|(p, d)| (p.t_s, d[i] / 1e6)),
        );
        data.draw_series(LineSeries::new(s, colour.stroke_width(1)))?
            .label(format!("GU {i}"))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 14, y)], colour.stroke_width(2))
            });
    }
    data.configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .label_font(("sans-serif", 10))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    colour_bar(&bar_area, h0, h1)?;
    root.present()?;
    Ok(())
}

/// The altitude colour bar of the path: H_min (bottom) to H_max (top), ticks every 100 m.
fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    h0: f64,
    h1: f64,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let mut bar = ChartBuilder::on(area)
        .caption("z (m)", ("sans-serif", 13))
        .margin_top(40)
        .margin_bottom(40)
        .margin_left(8)
        .y_label_area_size(40)
        .build_cartesian_2d(0.0..1.0, h0..h1)?;
    bar.configure_mesh()
        .disable_x_mesh()
        .disable_y_mesh()
        .disable_x_axis()
        .y_labels(((h1 - h0) / 100.0).round().max(1.0) as usize + 1)
        .y_label_formatter(&|v| format!("{v:.0}"))
        .y_label_style(("sans-serif", 12))
        .draw()?;
    let n = 50;
    bar.draw_series((0..n).map(|k| {
        let (a, b) = (k as f64 / n as f64, (k + 1) as f64 / n as f64);
        Rectangle::new(
            [(0.0, h0 + a * (h1 - h0)), (1.0, h0 + b * (h1 - h0))],
            altitude_colour((a + b) / 2.0).filled(),
        )
    }))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner::channel::A2gChannel;
    use planner::env::{EnvConfig, MissionEnv};
    use planner::planners::heuristic::{HeuristicConfig, HeuristicPlanner};
    use planner::rollout::run_mission;
    use planner::scenario::Scenario;

    #[test]
    fn svg_has_the_three_panels_every_building_and_every_gu() {
        let mut s = Scenario::paper();
        s.gus.count = Some(3);
        let world = s.build().expect("world");
        let ch = A2gChannel {
            params: world.a2g,
            carrier_hz: 2e9,
        };
        let mut env = MissionEnv::new(&world, ch, EnvConfig::default()).expect("env");
        let mut p = HeuristicPlanner::plan(
            env.params(),
            &world.gus_enu_m,
            &ch,
            HeuristicConfig::default(),
        );
        let log = run_mission(&mut env, &mut p).expect("run");
        let svg = mission_svg(&world, &log).expect("draws");
        assert!(svg.trim_start().starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        for caption in ["top view", "altitude", "delivered data per GU"] {
            assert!(svg.contains(caption), "missing {caption}");
        }
        // One polygon per building, plus the start marker (a triangle).
        assert_eq!(
            svg.matches("<polygon").count(),
            world.site.buildings().len() + 1
        );
        assert_eq!(svg.matches("<circle").count(), world.gus_enu_m.len());
        // Every GU is labelled on the map and in the legend of the data panel; the colour bar
        // has its caption; ticks are whole numbers.
        // plotters writes each text on its own line: `<text …>\nTEXT\n</text>`.
        let text = |t: &str| svg.contains(&format!(">\n{t}\n</text>"));
        for i in 0..world.gus_enu_m.len() {
            assert!(text(&format!("GU {i}")), "no legend entry for GU {i}");
            assert!(text(&format!("{i}")), "no map label for GU {i}");
        }
        assert!(text("z (m)"), "no colour bar");
        assert!(text("300") && !text("300.0"), "ticks not whole");
    }
}
