//! Report pictures (SVG, plotters): the paper's radar chart of the CKM comparison, the
//! learning curves, line charts and flown tracks (the paper's Fig. 6).
//!
//! A leaf: it draws plain series (the simple structs below) and knows nothing of the reports or
//! the training that produce them; the callers convert their data.
//!
//! plotters has no radar chart; it is drawn from polygons and text on the backend (by hand).

use plotters::prelude::*;

/// Why a picture could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The drawing backend failed.
    #[error("drawing the {chart}: {message}")]
    Draw {
        chart: &'static str,
        message: String,
    },
    /// A radar series does not give one value per axis.
    #[error("drawing the radar chart: {label:?} has {values} values for {axes} axes")]
    RadarShape {
        label: String,
        values: usize,
        axes: usize,
    },
}

impl PlotError {
    /// Maps a drawing failure of `chart` to [`PlotError::Draw`].
    pub(crate) fn draw(
        chart: &'static str,
    ) -> impl FnOnce(Box<dyn std::error::Error>) -> PlotError {
        move |e| PlotError::Draw {
            chart,
            message: e.to_string(),
        }
    }
}

/// The legend of every chart here: the series labels on a translucent white box with a black
/// border.
pub(crate) fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
}

/// One model on the radar chart: its legend label and its raw values, one per axis (in the
/// order of the axes; each axis is min–max scaled over the series by [`radar_scale`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RadarSeries {
    pub label: String,
    pub values: Vec<f64>,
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

/// The radar chart of `series` over the axes labelled `axes` (lower is better on every axis),
/// SVG text.
pub fn radar_svg(axes: &[&str], series: &[RadarSeries]) -> Result<String, PlotError> {
    if let Some(s) = series.iter().find(|s| s.values.len() != axes.len()) {
        return Err(PlotError::RadarShape {
            label: s.label.clone(),
            values: s.values.len(),
            axes: axes.len(),
        });
    }
    let mut svg = String::new();
    draw_radar(axes, series, &mut svg).map_err(PlotError::draw("radar chart"))?;
    Ok(svg)
}

fn draw_radar(
    axes: &[&str],
    series: &[RadarSeries],
    svg: &mut String,
) -> Result<(), Box<dyn std::error::Error>> {
    let (w, h) = (1120i32, 640i32);
    let root = SVGBackend::with_string(svg, (w as u32, h as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let (cx, cy, radius) = (330.0f64, 330.0f64, 240.0f64);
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
    for (i, label) in axes.iter().enumerate() {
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
    let scaled: Vec<Vec<f64>> = (0..k)
        .map(|i| radar_scale(&series.iter().map(|s| s.values[i]).collect::<Vec<_>>()))
        .collect();
    for (m, s) in series.iter().enumerate() {
        let colour = PALETTE[m % PALETTE.len()];
        let mut pts: Vec<(i32, i32)> = (0..k).map(|i| at(i, scaled[i][m])).collect();
        pts.push(pts[0]);
        root.draw(&Polygon::new(pts.clone(), colour.mix(0.08)))?;
        root.draw(&PathElement::new(pts, colour.stroke_width(2)))?;
        let y = 80 + 26 * m as i32;
        root.draw(&Rectangle::new([(660, y), (680, y + 14)], colour.filled()))?;
        root.draw(&Text::new(s.label.clone(), (688, y), ("sans-serif", 14)))?;
    }
    root.present()?;
    Ok(())
}

/// One epoch of a learning curve: the training and validation losses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochPoint {
    pub epoch: usize,
    pub train: f64,
    pub val: f64,
}

/// A named learning curve.
#[derive(Debug, Clone, PartialEq)]
pub struct LearningCurve {
    pub name: String,
    pub epochs: Vec<EpochPoint>,
}

/// Learning curves (normalised MSE, log scale) of each trained variant, SVG text.
pub fn curves_svg(curves: &[LearningCurve]) -> Result<String, PlotError> {
    let mut svg = String::new();
    draw_curves(curves, &mut svg).map_err(PlotError::draw("learning curves"))?;
    Ok(svg)
}

fn draw_curves(
    curves: &[LearningCurve],
    svg: &mut String,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::with_string(svg, (900, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let epochs = curves
        .iter()
        .map(|c| c.epochs.len())
        .max()
        .unwrap_or(1)
        .max(2);
    let vals = curves
        .iter()
        .flat_map(|c| c.epochs.iter().flat_map(|e| [e.train, e.val]))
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
    for (m, c) in curves.iter().enumerate() {
        let colour = PALETTE[m % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(
                c.epochs.iter().map(|e| (e.epoch, e.val)),
                colour.stroke_width(2),
            ))?
            .label(format!("{} validation", c.name))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        chart.draw_series(DashedLineSeries::new(
            c.epochs.iter().map(|e| (e.epoch, e.train)),
            6,
            4,
            colour.into(),
        ))?;
    }
    draw_legend(&mut chart)?;
    root.present()?;
    Ok(())
}

/// One PPO update on the policy learning curve: the training episodes' mean return and success
/// rate after `global_step` environment steps (NaN: no episode ended; such points are skipped).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainingPoint {
    pub global_step: usize,
    pub episodic_return: f64,
    pub success_rate: f64,
}

/// One held-out validation on the policy learning curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValidationPoint {
    pub global_step: usize,
    pub success_rate: f64,
}

/// Two panels against environment steps: the training episodes' mean return, and the success
/// rate of training episodes (line) and of held-out validation (points).
pub fn policy_curves_svg(
    rows: &[TrainingPoint],
    validation: &[ValidationPoint],
) -> Result<String, PlotError> {
    let mut svg = String::new();
    draw_policy_curves(rows, validation, &mut svg)
        .map_err(PlotError::draw("policy learning curves"))?;
    Ok(svg)
}

fn draw_policy_curves(
    rows: &[TrainingPoint],
    validation: &[ValidationPoint],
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

/// A flown track for [`tracks_svg`]: `(t, x, y, z)` points, s and ENU m.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    pub label: String,
    pub points: Vec<[f64; 4]>,
}

/// The paper's Fig. 6 layout: the tracks seen from above over the `side_m` square (GUs as
/// crosses, the start as a square) beside their altitude over time, SVG text.
pub fn tracks_svg(
    title: &str,
    side_m: f64,
    altitude_m: (f64, f64),
    gus: &[(f64, f64)],
    tracks: &[Track],
) -> Result<String, PlotError> {
    let mut svg = String::new();
    draw_tracks(title, side_m, altitude_m, gus, tracks, &mut svg)
        .map_err(PlotError::draw("track picture"))?;
    Ok(svg)
}

fn draw_tracks(
    title: &str,
    side_m: f64,
    (z0, z1): (f64, f64),
    gus: &[(f64, f64)],
    tracks: &[Track],
    svg: &mut String,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::with_string(svg, (1300, 620)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 20))?;
    let (left, right) = root.split_horizontally(600);
    let mut top = ChartBuilder::on(&left)
        .caption("top view", ("sans-serif", 16))
        .margin(15)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..side_m, 0.0..side_m)?;
    let whole = |v: &f64| format!("{v:.0}");
    top.configure_mesh()
        .x_desc("x east (m)")
        .y_desc("y north (m)")
        .x_label_formatter(&whole)
        .y_label_formatter(&whole)
        .draw()?;
    top.draw_series(
        gus.iter()
            .map(|&(x, y)| Cross::new((x, y), 6, BLACK.stroke_width(2))),
    )?
    .label("GU")
    .legend(|(x, y)| Cross::new((x + 10, y), 5, BLACK.stroke_width(2)));
    let t_end = tracks
        .iter()
        .flat_map(|t| t.points.iter().map(|p| p[0]))
        .fold(1.0, f64::max);
    let mut alt = ChartBuilder::on(&right)
        .caption("altitude over time", ("sans-serif", 16))
        .margin(15)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..t_end * 1.02, z0..z1)?;
    alt.configure_mesh()
        .x_desc("time (s)")
        .y_desc("altitude z (m)")
        .x_label_formatter(&whole)
        .y_label_formatter(&whole)
        .draw()?;
    for (k, t) in tracks.iter().enumerate() {
        let colour = PALETTE[k % PALETTE.len()];
        top.draw_series(LineSeries::new(
            t.points.iter().map(|p| (p[1], p[2])),
            colour.stroke_width(2),
        ))?
        .label(t.label.clone())
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
        alt.draw_series(LineSeries::new(
            t.points.iter().map(|p| (p[0], p[3])),
            colour.stroke_width(2),
        ))?
        .label(t.label.clone())
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    if let Some(p) = tracks.first().and_then(|t| t.points.first()) {
        top.draw_series(std::iter::once(Rectangle::new(
            [(p[1] - 12.0, p[2] - 12.0), (p[1] + 12.0, p[2] + 12.0)],
            BLACK.filled(),
        )))?;
    }
    draw_legend(&mut top)?;
    draw_legend(&mut alt)?;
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
        let curve = |name: &str, k: f64| LearningCurve {
            name: name.into(),
            epochs: (1..=5)
                .map(|e| EpochPoint {
                    epoch: e,
                    train: k / e as f64,
                    val: 1.2 * k / e as f64,
                })
                .collect(),
        };
        let svg = curves_svg(&[curve("kd", 0.1), curve("basic", 0.2)]).expect("svg");
        assert!(svg.contains("kd validation") && svg.contains("basic validation"));
    }

    #[test]
    fn a_radar_series_without_one_value_per_axis_is_an_error_naming_it() {
        let series = [RadarSeries {
            label: "kNN".into(),
            values: vec![1.0],
        }];
        let e = radar_svg(&["RMSE (dB)", "MAPE (%)"], &series).expect_err("shape");
        assert_eq!(
            e.to_string(),
            "drawing the radar chart: \"kNN\" has 1 values for 2 axes"
        );
    }
}

/// A named line of (x, y) points for [`lines_svg`].
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Colour index into the palette (lines of one group share it).
    pub colour: usize,
    pub dashed: bool,
}

/// Lines over a logarithmic x axis (e.g. a metric against a data budget), SVG text.
pub fn lines_svg(
    title: &str,
    x_label: &str,
    y_label: &str,
    lines: &[Line],
) -> Result<String, PlotError> {
    let mut svg = String::new();
    draw_lines(title, x_label, y_label, lines, &mut svg).map_err(PlotError::draw("line chart"))?;
    Ok(svg)
}

fn draw_lines(
    title: &str,
    x_label: &str,
    y_label: &str,
    lines: &[Line],
    svg: &mut String,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::with_string(svg, (1000, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let pts = || lines.iter().flat_map(|l| l.points.iter());
    let fold = |f: fn(&(f64, f64)) -> f64| {
        pts()
            .map(f)
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            })
    };
    let (x0, x1) = fold(|p| p.0);
    let (y0, y1) = fold(|p| p.1);
    let (x0, x1) = if x0 > 0.0 && x1 > x0 {
        (x0 / 1.2, x1 * 1.2)
    } else {
        (1.0, 10.0)
    };
    let (y0, y1) = if y1 > y0 {
        (y0 - 0.05 * (y1 - y0), y1 + 0.05 * (y1 - y0))
    } else {
        (y0 - 1.0, y0 + 1.0)
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(15)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d((x0..x1).log_scale(), y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .draw()?;
    for l in lines {
        let colour = PALETTE[l.colour % PALETTE.len()];
        let series = if l.dashed {
            chart.draw_series(DashedLineSeries::new(
                l.points.iter().copied(),
                6,
                4,
                colour.stroke_width(2),
            ))?
        } else {
            chart.draw_series(LineSeries::new(
                l.points.iter().copied(),
                colour.stroke_width(2),
            ))?
        };
        series
            .label(l.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        chart.draw_series(l.points.iter().map(|p| Circle::new(*p, 3, colour.filled())))?;
    }
    draw_legend(&mut chart)?;
    root.present()?;
    Ok(())
}
