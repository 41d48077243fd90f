//! Knife-edge diffraction over building edges (ITU-R P.526).
//!
//! Single edge: `J(ν) = 6.9 + 20·log10(√((ν − 0.1)² + 1) + ν − 0.1)` dB for ν > −0.78, else 0.
//! Several edges: the Deygout construction — the edge with the largest ν over the whole path is
//! the principal edge; the sub-paths on either side of it are treated the same way, recursively,
//! up to `max_depth` levels (ITU-R P.526 uses a principal and at most two secondary edges, i.e.
//! depth 2). Geometry is worked in the vertical plane of the link: each point is `(s, z)` with `s`
//! the horizontal distance along the ground track and `z` the height, both in metres.
//!
//! Written by hand: no maintained crate implements P.526 knife-edge loss.

/// Below this ν an edge is far enough under the line of sight that it costs nothing.
pub const NU_NO_LOSS: f64 = -0.78;

/// Shortest distance from an endpoint to an edge, so that an edge at an endpoint (a GU standing
/// against a wall) gives a large but finite ν.
const MIN_EDGE_DISTANCE_M: f64 = 0.5;

/// A point in the vertical profile of a link: horizontal distance `s_m` along the track, height `z_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfilePoint {
    pub s_m: f64,
    pub z_m: f64,
}

/// ITU-R P.526 single knife-edge loss `J(ν)` in dB.
pub fn knife_edge_loss_db(nu: f64) -> f64 {
    if nu <= NU_NO_LOSS {
        return 0.0;
    }
    let v = nu - 0.1;
    6.9 + 20.0 * ((v * v + 1.0).sqrt() + v).log10()
}

/// Fresnel–Kirchhoff parameter `ν = h·√(2/λ · (1/d1 + 1/d2))` of `edge` on the path `a → b`.
///
/// `h` is the edge's distance above the straight line `a → b`, measured perpendicular to it
/// (positive when the edge obstructs), and `d1`, `d2` are the distances along the line from each
/// end to the foot of that perpendicular. Working along the slant line, not the ground, matters
/// for steep A2G links.
pub fn fresnel_nu(a: ProfilePoint, b: ProfilePoint, edge: ProfilePoint, wavelength_m: f64) -> f64 {
    let (ds, dz) = (b.s_m - a.s_m, b.z_m - a.z_m);
    let len = (ds * ds + dz * dz).sqrt();
    if len <= f64::EPSILON {
        return f64::NEG_INFINITY;
    }
    let (us, uz) = (ds / len, dz / len);
    let (es, ez) = (edge.s_m - a.s_m, edge.z_m - a.z_m);
    let along = es * us + ez * uz;
    // Cross product of the line direction with the edge vector: positive above the line.
    let h = us * ez - uz * es;
    let d1 = along.max(MIN_EDGE_DISTANCE_M);
    let d2 = (len - along).max(MIN_EDGE_DISTANCE_M);
    h * (2.0 / wavelength_m * (1.0 / d1 + 1.0 / d2)).sqrt()
}

/// Deygout multiple knife-edge loss in dB over `edges` (in any order) between `a` and `b`.
///
/// Only edges strictly between `a` and `b` along the track count. `max_depth` = 1 is the principal
/// edge alone; 2 adds one secondary edge on each side (ITU-R P.526 practice).
pub fn deygout_loss_db(
    a: ProfilePoint,
    b: ProfilePoint,
    edges: &[ProfilePoint],
    wavelength_m: f64,
    max_depth: u32,
) -> f64 {
    if max_depth == 0 {
        return 0.0;
    }
    let (lo, hi) = if a.s_m <= b.s_m {
        (a.s_m, b.s_m)
    } else {
        (b.s_m, a.s_m)
    };
    let mut best: Option<(f64, ProfilePoint)> = None;
    for &e in edges {
        if e.s_m <= lo || e.s_m >= hi {
            continue;
        }
        let nu = fresnel_nu(a, b, e, wavelength_m);
        if best.is_none_or(|(bn, _)| nu > bn) {
            best = Some((nu, e));
        }
    }
    let Some((nu, principal)) = best else {
        return 0.0;
    };
    if nu <= NU_NO_LOSS {
        return 0.0;
    }
    knife_edge_loss_db(nu)
        + deygout_loss_db(a, principal, edges, wavelength_m, max_depth - 1)
        + deygout_loss_db(principal, b, edges, wavelength_m, max_depth - 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    const LAMBDA_2GHZ: f64 = 0.149_896_229;

    fn p(s_m: f64, z_m: f64) -> ProfilePoint {
        ProfilePoint { s_m, z_m }
    }

    #[test]
    fn knife_edge_at_zero_is_six_db() {
        let j0 = knife_edge_loss_db(0.0);
        // 6.9 + 20·log10(√1.01 − 0.1) = 6.03 dB.
        assert!((j0 - 6.03).abs() < 0.01, "{j0}");
        assert_eq!(knife_edge_loss_db(-0.78), 0.0);
        assert_eq!(knife_edge_loss_db(-3.0), 0.0);
        // Large ν: J ≈ 13 + 20·log10(ν).
        assert!((knife_edge_loss_db(10.0) - (13.0 + 20.0)).abs() < 0.2);
    }

    #[test]
    fn edge_on_the_line_has_nu_zero_and_six_db() {
        let (a, b) = (p(0.0, 1.5), p(400.0, 301.5));
        let on_line = p(100.0, 76.5);
        let nu = fresnel_nu(a, b, on_line, LAMBDA_2GHZ);
        assert!(nu.abs() < 1e-9, "{nu}");
        let loss = deygout_loss_db(a, b, &[on_line], LAMBDA_2GHZ, 2);
        assert!((loss - 6.03).abs() < 0.01, "{loss}");
    }

    #[test]
    fn nu_matches_hand_computation_on_a_flat_path() {
        // Horizontal path, edge 10 m above it at 100 m from a and 900 m from b:
        // ν = 10·√(2/λ·(1/100 + 1/900)) = 10·√(13.343·0.011111) = 3.8504.
        let nu = fresnel_nu(p(0.0, 0.0), p(1000.0, 0.0), p(100.0, 10.0), LAMBDA_2GHZ);
        assert!((nu - 3.8504).abs() < 1e-3, "{nu}");
        // Below the line: negative.
        let nu = fresnel_nu(p(0.0, 0.0), p(1000.0, 0.0), p(100.0, -10.0), LAMBDA_2GHZ);
        assert!(nu < 0.0);
    }

    #[test]
    fn deygout_adds_secondary_edges_and_ignores_edges_outside_the_path() {
        let (a, b) = (p(0.0, 0.0), p(1000.0, 0.0));
        let e1 = p(300.0, 5.0);
        let e2 = p(700.0, 5.0);
        let single = deygout_loss_db(a, b, &[e1], LAMBDA_2GHZ, 2);
        let double = deygout_loss_db(a, b, &[e1, e2], LAMBDA_2GHZ, 2);
        assert!(single > 6.0);
        assert!(double > single, "{double} vs {single}");
        // Depth 1 keeps only the principal edge.
        let principal_only = deygout_loss_db(a, b, &[e1, e2], LAMBDA_2GHZ, 1);
        assert!((principal_only - single).abs() < 1e-9);
        // An edge beyond b does not count.
        let outside = deygout_loss_db(a, b, &[p(1200.0, 50.0)], LAMBDA_2GHZ, 2);
        assert_eq!(outside, 0.0);
    }
}
