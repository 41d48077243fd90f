//! The quality report's pictures (SVG, plotters): real vs synthetic marginals, gain against
//! distance and elevation (real and synthetic side by side), and the training curves.

use plotters::prelude::*;

use crate::plots::{PlotError, draw_legend};

const REAL: RGBColor = RGBColor(31, 119, 180);
const SYNTH: RGBColor = RGBColor(214, 39, 40);
/// Points per scatter panel (an even subsample beyond it).
const SCATTER_POINTS: usize = 4000;

fn span(v: &[f64]) -> (f64, f64) {
    let (a, b) = v
        .iter()
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(*x), b.max(*x))
        });
    if a < b {
        (a, b)
    } else if a.is_finite() {
        (a - 1.0, a + 1.0)
    } else {
        (0.0, 1.0)
    }
}

fn density(v: &[f64], lo: f64, hi: f64, bins: usize) -> Vec<f64> {
    let mut h = vec![0.0; bins];
    let w = (hi - lo) / bins as f64;
    for x in v.iter().filter(|x| x.is_finite()) {
        let k = (((x - lo) / w) as isize).clamp(0, bins as isize - 1) as usize;
        h[k] += 1.0;
    }
    let n = v.len().max(1) as f64;
    h.iter().map(|c| c / (n * w)).collect()
}

/// One histogram panel per column: real (blue) and synthetic (red) densities.
pub fn marginals_svg(
    names: &[&str],
    real: &[Vec<f64>],
    synthetic: &[Vec<f64>],
) -> Result<String, PlotError> {
    let mut svg = String::new();
    draw_marginals(names, real, synthetic, &mut svg).map_err(PlotError::draw("marginals"))?;
    Ok(svg)
}

fn draw_marginals(
    names: &[&str],
    real: &[Vec<f64>],
    synthetic: &[Vec<f64>],
    svg: &mut String,
) -> Result<(), Box<dyn std::error::Error>> {
    let cols = 4;
    let rows = names.len().div_ceil(cols);
    let root = SVGBackend::with_string(svg, (1200, 300 * rows as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let panels = root.split_evenly((rows, cols));
    for (k, name) in names.iter().enumerate() {
        let both: Vec<f64> = real[k].iter().chain(&synthetic[k]).copied().collect();
        let (lo, hi) = span(&both);
        let bins = 40;
        let (dr, ds) = (
            density(&real[k], lo, hi, bins),
            density(&synthetic[k], lo, hi, bins),
        );
        let top = dr.iter().chain(&ds).copied().fold(0.0, f64::max).max(1e-12) * 1.1;
        let mut chart = ChartBuilder::on(&panels[k])
            .caption(*name, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(25)
            .y_label_area_size(45)
            .build_cartesian_2d(lo..hi, 0.0..top)?;
        chart.configure_mesh().y_labels(4).x_labels(5).draw()?;
        let w = (hi - lo) / bins as f64;
        for (d, colour, label) in [(&dr, REAL, "real"), (&ds, SYNTH, "synthetic")] {
            chart
                .draw_series(LineSeries::new(
                    d.iter().enumerate().flat_map(|(b, v)| {
                        [(lo + b as f64 * w, *v), (lo + (b + 1) as f64 * w, *v)]
                    }),
                    colour.stroke_width(2),
                ))?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
        }
        if k == 0 {
            draw_legend(&mut chart)?;
        }
    }
    root.present()?;
    Ok(())
}

fn subsample(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let step = points.len().div_ceil(SCATTER_POINTS).max(1);
    points.iter().step_by(step).copied().collect()
}

/// Two scatter panels with shared axes: real (left) and synthetic (right).
pub fn side_by_side_svg(
    title: &str,
    x_label: &str,
    y_label: &str,
    real: &[(f64, f64)],
    synthetic: &[(f64, f64)],
) -> Result<String, PlotError> {
    let mut svg = String::new();
    draw_side_by_side(title, x_label, y_label, real, synthetic, &mut svg)
        .map_err(PlotError::draw("scatter"))?;
    Ok(svg)
}

fn draw_side_by_side(
    title: &str,
    x_label: &str,
    y_label: &str,
    real: &[(f64, f64)],
    synthetic: &[(f64, f64)],
    svg: &mut String,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::with_string(svg, (1200, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let xs: Vec<f64> = real.iter().chain(synthetic).map(|p| p.0).collect();
    let ys: Vec<f64> = real.iter().chain(synthetic).map(|p| p.1).collect();
    let ((x0, x1), (y0, y1)) = (span(&xs), span(&ys));
    let panels = root.split_evenly((1, 2));
    for (panel, (pts, colour, name)) in panels
        .iter()
        .zip([(real, REAL, "real"), (synthetic, SYNTH, "synthetic")])
    {
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!("{title}: {name} ({} links)", pts.len()),
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .draw()?;
        chart.draw_series(
            subsample(pts)
                .into_iter()
                .map(|p| Circle::new(p, 1, colour.mix(0.35).filled())),
        )?;
    }
    root.present()?;
    Ok(())
}

/// The training curves: the critic's Wasserstein estimate and the generator's loss per epoch.
pub fn curves_svg(epochs: &[(usize, f64, f64)]) -> Result<String, PlotError> {
    let mut svg = String::new();
    draw_curves(epochs, &mut svg).map_err(PlotError::draw("WGAN training curves"))?;
    Ok(svg)
}

fn draw_curves(
    epochs: &[(usize, f64, f64)],
    svg: &mut String,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::with_string(svg, (900, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let ys: Vec<f64> = epochs.iter().flat_map(|e| [e.1, e.2]).collect();
    let (y0, y1) = span(&ys);
    let n = epochs.last().map_or(2, |e| e.0).max(2);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "WGAN training: critic's Wasserstein estimate and generator loss per epoch",
            ("sans-serif", 16),
        )
        .margin(15)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d(1usize..n, y0..y1)?;
    chart.configure_mesh().x_desc("epoch").draw()?;
    for (pick, colour, label) in [
        (
            1usize,
            REAL,
            "Wasserstein estimate (mean D(real) − mean D(fake))",
        ),
        (2, SYNTH, "generator loss (−mean D(fake))"),
    ] {
        chart
            .draw_series(LineSeries::new(
                epochs
                    .iter()
                    .map(|e| (e.0, if pick == 1 { e.1 } else { e.2 })),
                colour.stroke_width(2),
            ))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
    }
    draw_legend(&mut chart)?;
    root.present()?;
    Ok(())
}
