//! Report pictures (SVG, plotters): the paper's radar chart of the CKM comparison and the
//! learning curves.
//!
//! plotters has no radar chart; it is drawn from polygons and text on the backend (by hand).

use plotters::prelude::*;

use crate::ckm::EpochLog;
use crate::report::{CkmReport, ModelRow};

/// A radar axis: its label and the row's value on it.
type Axis = (&'static str, fn(&ModelRow) -> f64);

/// The radar chart's axes (lower is better on every axis).
fn axes() -> Vec<Axis> {
    vec![
        ("RMSE (dB)", |r| r.test.rmse_db),
        ("MSE (dB²)", |r| r.test.mse_db2),
        ("MAPE (%)", |r| r.test.mape_percent),
        ("training time (s)", |r| r.train_time_s),
        ("inference (µs/link)", |r| r.infer_per_link_us),
        ("parameters", |r| r.params as f64),
    ]
}

/// Min–max scaling to [0.1, 1] over the models, as in the paper (a constant axis maps to 0.55).
pub fn radar_scale(values: &[f64]) -> Vec<f64> {
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    values
        .iter()
        .map(|v| {
            if hi > lo {
                0.1 + 0.9 * (v - lo) / (hi - lo)
            } else {
                0.55
            }
        })
        .collect()
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// The radar chart of the report's learned models and baselines (oracle rows left out: they
/// are floors, not predictors), SVG text.
pub fn radar_svg(report: &CkmReport) -> Result<String, String> {
    let rows: Vec<&ModelRow> = report.rows.iter().filter(|r| r.kind != "oracle").collect();
    let mut svg = String::new();
    draw_radar(&rows, &mut svg).map_err(|e| format!("drawing the radar chart: {e}"))?;
    Ok(svg)
}

fn draw_radar(rows: &[&ModelRow], svg: &mut String) -> Result<(), Box<dyn std::error::Error>> {
    let (w, h) = (1120i32, 640i32);
    let root = SVGBackend::with_string(svg, (w as u32, h as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let (cx, cy, radius) = (330.0f64, 330.0f64, 240.0f64);
    let axes = axes();
    let k = axes.len();
    let at = |i: usize, r: f64| -> (i32, i32) {
        let a = -std::f64::consts::FRAC_PI_2 + 2.0 * std::f64::consts::PI * i as f64 / k as f64;
        (
            (cx + radius * r * a.cos()) as i32,
            (cy + radius * r * a.sin()) as i32,
        )
    };
    root.draw(&Text::new(
        "CKM comparison (min–max scaled to 0.1–1; smaller is better)",
        (20, 15),
        ("sans-serif", 18),
    ))?;
    for ring in [0.25, 0.5, 0.75, 1.0] {
        let mut pts: Vec<(i32, i32)> = (0..k).map(|i| at(i, ring)).collect();
        pts.push(pts[0]);
        root.draw(&PathElement::new(pts, RGBColor(200, 200, 200)))?;
    }
    for (i, (label, _)) in axes.iter().enumerate() {
        root.draw(&PathElement::new(
            vec![at(i, 0.0), at(i, 1.0)],
            RGBColor(170, 170, 170),
        ))?;
        let (x, y) = at(i, 1.12);
        root.draw(&Text::new(
            label.to_string(),
            (x - 45, y - 6),
            ("sans-serif", 14),
        ))?;
    }
    let scaled: Vec<Vec<f64>> = axes
        .iter()
        .map(|(_, f)| radar_scale(&rows.iter().map(|r| f(r)).collect::<Vec<_>>()))
        .collect();
    for (m, row) in rows.iter().enumerate() {
        let colour = PALETTE[m % PALETTE.len()];
        let mut pts: Vec<(i32, i32)> = (0..k).map(|i| at(i, scaled[i][m])).collect();
        pts.push(pts[0]);
        root.draw(&Polygon::new(pts.clone(), colour.mix(0.08)))?;
        root.draw(&PathElement::new(pts, colour.stroke_width(2)))?;
        let y = 80 + 26 * m as i32;
        root.draw(&Rectangle::new([(660, y), (680, y + 14)], colour.filled()))?;
        root.draw(&Text::new(
            format!("{} ({:.2} dB)", row.name, row.test.rmse_db),
            (688, y),
            ("sans-serif", 14),
        ))?;
    }
    root.present()?;
    Ok(())
}

/// Learning curves (normalised MSE, log scale) of each trained variant, SVG text.
pub fn curves_svg(curves: &[(String, Vec<EpochLog>)]) -> Result<String, String> {
    let mut svg = String::new();
    draw_curves(curves, &mut svg).map_err(|e| format!("drawing the learning curves: {e}"))?;
    Ok(svg)
}

fn draw_curves(
    curves: &[(String, Vec<EpochLog>)],
    svg: &mut String,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::with_string(svg, (900, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let epochs = curves
        .iter()
        .map(|(_, c)| c.len())
        .max()
        .unwrap_or(1)
        .max(2);
    let vals = curves
        .iter()
        .flat_map(|(_, c)| c.iter().flat_map(|e| [e.train_mse, e.val_mse]))
        .filter(|v| v.is_finite() && *v > 0.0);
    let (lo, hi) = vals.fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let (lo, hi) = if lo < hi {
        (lo * 0.8, hi * 1.25)
    } else {
        (1e-4, 1.0)
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "CKM learning curves (solid: validation, dashed: training)",
            ("sans-serif", 18),
        )
        .margin(15)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d(1usize..epochs, (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .y_desc("MSE (normalised gain)")
        .draw()?;
    for (m, (name, c)) in curves.iter().enumerate() {
        let colour = PALETTE[m % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(
                c.iter().map(|e| (e.epoch, e.val_mse)),
                colour.stroke_width(2),
            ))?
            .label(format!("{name} validation"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        chart.draw_series(DashedLineSeries::new(
            c.iter().map(|e| (e.epoch, e.train_mse)),
            6,
            4,
            colour.into(),
        ))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// The columns of a PPO `train_log.csv` the learning-curve plot uses.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
pub struct CurveRow {
    pub global_step: usize,
    #[serde(rename = "charts/episodic_return")]
    pub episodic_return: f64,
    #[serde(rename = "charts/success_rate")]
    pub success_rate: f64,
}

/// Reads the rows of a PPO training log (NaN cells stay NaN).
pub fn read_learning_curve(path: &std::path::Path) -> anyhow::Result<Vec<CurveRow>> {
    use anyhow::Context as _;
    let mut r =
        csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    r.deserialize()
        .map(|row| {
            row.with_context(|| format!("{}: a row that is not a training log row", path.display()))
        })
        .collect()
}

/// Two panels against environment steps: the training episodes' mean return, and the success
/// rate of training episodes (line) and of held-out validation (points).
pub fn policy_curves_svg(
    rows: &[CurveRow],
    validation: &[crate::ppo::session::Validation],
) -> Result<String, String> {
    let mut svg = String::new();
    draw_policy_curves(rows, validation, &mut svg)
        .map_err(|e| format!("drawing the policy learning curves: {e}"))?;
    Ok(svg)
}

fn draw_policy_curves(
    rows: &[CurveRow],
    validation: &[crate::ppo::session::Validation],
    svg: &mut String,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::with_string(svg, (900, 720)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(360);
    let x_max = rows.iter().map(|r| r.global_step).max().unwrap_or(1).max(2);
    let rets: Vec<(usize, f64)> = rows
        .iter()
        .filter(|r| r.episodic_return.is_finite())
        .map(|r| (r.global_step, r.episodic_return))
        .collect();
    let (lo, hi) = rets
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (_, v)| {
            (a.min(*v), b.max(*v))
        });
    let (lo, hi) = if lo < hi {
        (lo, hi)
    } else {
        (lo - 1.0, lo + 1.0)
    };
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
    let pad = 0.05 * (hi - lo);
    let mut c = ChartBuilder::on(&top)
        .caption(
            "PPO: mean return of the training episodes",
            ("sans-serif", 18),
        )
        .margin(15)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d(0usize..x_max, (lo - pad)..(hi + pad))?;
    c.configure_mesh()
        .x_desc("environment steps")
        .y_desc("charts/episodic_return")
        .draw()?;
    c.draw_series(LineSeries::new(rets, PALETTE[0].stroke_width(2)))?;
    let mut c = ChartBuilder::on(&bottom)
        .caption(
            "success rate (line: training episodes, points: held-out validation)",
            ("sans-serif", 18),
        )
        .margin(15)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d(0usize..x_max, 0.0f64..1.05)?;
    c.configure_mesh()
        .x_desc("environment steps")
        .y_desc("success rate")
        .draw()?;
    c.draw_series(LineSeries::new(
        rows.iter()
            .filter(|r| r.success_rate.is_finite())
            .map(|r| (r.global_step, r.success_rate)),
        PALETTE[1].stroke_width(2),
    ))?;
    c.draw_series(
        validation
            .iter()
            .map(|v| Circle::new((v.global_step, v.success_rate), 4, PALETTE[2].filled())),
    )?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radar_scaling_maps_the_extremes_to_the_papers_range() {
        let s = radar_scale(&[3.0, 7.0, 5.0]);
        assert_eq!(s, vec![0.1, 1.0, 0.55]);
        assert_eq!(radar_scale(&[2.0, 2.0]), vec![0.55, 0.55]);
    }

    #[test]
    fn learning_curves_draw_one_line_per_variant() {
        let curve = |k: f64| -> Vec<EpochLog> {
            (1..=5)
                .map(|e| EpochLog {
                    epoch: e,
                    train_mse: k / e as f64,
                    val_mse: 1.2 * k / e as f64,
                    lr: 1e-3,
                })
                .collect()
        };
        let svg =
            curves_svg(&[("kd".into(), curve(0.1)), ("basic".into(), curve(0.2))]).expect("svg");
        assert!(svg.contains("kd validation") && svg.contains("basic validation"));
    }
}
