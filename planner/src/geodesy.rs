//! WGS-84 geodetic coordinates ⇄ a local East-North-Up frame around an origin.
//!
//! Geodetic → ECEF → ENU by the standard rotation, and back with Bowring-style fixed-point
//! iteration for latitude (converges to < 1e-9° in a handful of steps at any altitude we fly).
//! Written by hand: the few small crates that do this are unmaintained, and the formulas are short
//! and checked below against known distances.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// WGS-84 semi-major axis, m.
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// A geodetic position: latitude and longitude in degrees, height above the ellipsoid in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GeoPoint {
    pub lat_deg: f64,
    pub lon_deg: f64,
    #[serde(default)]
    pub alt_m: f64,
}

fn e2() -> f64 {
    WGS84_F * (2.0 - WGS84_F)
}

fn to_ecef(p: &GeoPoint) -> Vector3<f64> {
    let (lat, lon) = (p.lat_deg.to_radians(), p.lon_deg.to_radians());
    let n = WGS84_A_M / (1.0 - e2() * lat.sin().powi(2)).sqrt();
    Vector3::new(
        (n + p.alt_m) * lat.cos() * lon.cos(),
        (n + p.alt_m) * lat.cos() * lon.sin(),
        (n * (1.0 - e2()) + p.alt_m) * lat.sin(),
    )
}

fn from_ecef(r: &Vector3<f64>) -> GeoPoint {
    let lon = r.y.atan2(r.x);
    let p = (r.x * r.x + r.y * r.y).sqrt();
    let mut lat = r.z.atan2(p * (1.0 - e2()));
    let mut alt = 0.0;
    for _ in 0..8 {
        let n = WGS84_A_M / (1.0 - e2() * lat.sin().powi(2)).sqrt();
        alt = p / lat.cos() - n;
        lat = r.z.atan2(p * (1.0 - e2() * n / (n + alt)));
    }
    GeoPoint {
        lat_deg: lat.to_degrees(),
        lon_deg: lon.to_degrees(),
        alt_m: alt,
    }
}

/// A local ENU frame (x east, y north, z up) whose origin is a geodetic point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    origin: GeoPoint,
    origin_ecef: Vector3<f64>,
    /// Rows are the east, north and up unit vectors in ECEF.
    ecef_to_enu: Matrix3<f64>,
}

impl LocalFrame {
    pub fn new(origin: GeoPoint) -> Self {
        let (lat, lon) = (origin.lat_deg.to_radians(), origin.lon_deg.to_radians());
        let (sl, cl, so, co) = (lat.sin(), lat.cos(), lon.sin(), lon.cos());
        let ecef_to_enu = Matrix3::new(
            -so,
            co,
            0.0, // east
            -sl * co,
            -sl * so,
            cl, // north
            cl * co,
            cl * so,
            sl, // up
        );
        LocalFrame {
            origin,
            origin_ecef: to_ecef(&origin),
            ecef_to_enu,
        }
    }

    pub fn origin(&self) -> GeoPoint {
        self.origin
    }

    /// ENU metres of a geodetic point.
    pub fn to_enu(&self, p: &GeoPoint) -> Vector3<f64> {
        self.ecef_to_enu * (to_ecef(p) - self.origin_ecef)
    }

    /// Geodetic point of ENU metres.
    pub fn to_geodetic(&self, enu_m: &Vector3<f64>) -> GeoPoint {
        from_ecef(&(self.origin_ecef + self.ecef_to_enu.transpose() * enu_m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CMAC: GeoPoint = GeoPoint {
        lat_deg: -35.363_261,
        lon_deg: 149.165_230,
        alt_m: 584.0,
    };

    #[test]
    fn small_offsets_match_known_arc_lengths() {
        let f = LocalFrame::new(CMAC);
        // One arc-second of latitude at 35° S is ≈ 30.82 m north; of longitude ≈ 25.24 m east.
        let n = f.to_enu(&GeoPoint {
            lat_deg: CMAC.lat_deg + 1.0 / 3600.0,
            ..CMAC
        });
        assert!((n.y - 30.82).abs() < 0.05 && n.x.abs() < 1e-3, "{n:?}");
        let e = f.to_enu(&GeoPoint {
            lon_deg: CMAC.lon_deg + 1.0 / 3600.0,
            ..CMAC
        });
        assert!((e.x - 25.24).abs() < 0.05 && e.y.abs() < 0.01, "{e:?}");
        // The origin maps to zero.
        assert!(f.to_enu(&CMAC).norm() < 1e-6);
    }

    #[test]
    fn round_trip_is_exact_to_a_millimetre() {
        let f = LocalFrame::new(CMAC);
        for enu in [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1000.0, 1000.0, 750.0),
            Vector3::new(-2500.0, 400.0, 30.0),
        ] {
            let back = f.to_enu(&f.to_geodetic(&enu));
            assert!((back - enu).norm() < 1e-3, "{enu:?} → {back:?}");
        }
    }
}
