//! The top view as an RGB array (gymnasium's `render_mode="rgb_array"`): buildings shaded by
//! height, the path so far, the GUs (red, green once served), the start (black). Drawn with
//! plotters' bitmap backend into a buffer; no text, so no font library is needed.

use nalgebra::Vector3;
use plotters::prelude::*;

use planner::mission::gu_finished;
use planner::scenario::World;

/// `size` = (width, height) pixels; row-major RGB bytes, `height × width × 3`.
pub fn top_view_rgb(
    world: &World,
    gus: &[Vector3<f64>],
    delivered_bits: &[f64],
    track: &[Vector3<f64>],
    size: (u32, u32),
) -> Result<Vec<u8>, String> {
    let mut buf = vec![255u8; size.0 as usize * size.1 as usize * 3];
    draw(world, gus, delivered_bits, track, size, &mut buf).map_err(|e| e.to_string())?;
    Ok(buf)
}

fn draw(
    world: &World,
    gus: &[Vector3<f64>],
    delivered_bits: &[f64],
    track: &[Vector3<f64>],
    size: (u32, u32),
    buf: &mut [u8],
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
    root.fill(&WHITE)?;
    let f = world.fence;
    let mut chart = ChartBuilder::on(&root).margin(4).build_cartesian_2d(
        f.min_enu_m[0]..f.max_enu_m[0],
        f.min_enu_m[1]..f.max_enu_m[1],
    )?;
    let h_max = world.site.max_height_m().max(1.0);
    for b in world.site.buildings() {
        let shade = (220.0 - 140.0 * b.height_m() / h_max) as u8;
        let pts: Vec<(f64, f64)> = b.footprint_enu_m().iter().map(|p| (p[0], p[1])).collect();
        chart.draw_series(std::iter::once(Polygon::new(
            pts,
            RGBColor(shade, shade, shade).filled(),
        )))?;
    }
    chart.draw_series(std::iter::once(PathElement::new(
        track.iter().map(|p| (p.x, p.y)).collect::<Vec<_>>(),
        BLUE.stroke_width(2),
    )))?;
    let payload = world.scenario.mission.payload_bits;
    let r = (size.0.min(size.1) / 80).max(2);
    chart.draw_series(gus.iter().enumerate().map(|(i, g)| {
        let done = delivered_bits
            .get(i)
            .is_some_and(|b| gu_finished(*b, payload));
        Circle::new((g.x, g.y), r, if done { GREEN } else { RED }.filled())
    }))?;
    let s = world.start_enu_m;
    chart.draw_series(std::iter::once(TriangleMarker::new(
        (s.x, s.y),
        r + 2,
        BLACK.filled(),
    )))?;
    if let Some(p) = track.last() {
        chart.draw_series(std::iter::once(Circle::new(
            (p.x, p.y),
            r + 1,
            BLUE.filled(),
        )))?;
    }
    root.present()?;
    Ok(())
}
