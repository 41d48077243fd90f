//! The trajectory as CSV: one row per step with time, ENU position and velocity, angles, power,
//! the associated GUs (`;`-separated indices) and the cumulative bits delivered to each GU.

use nalgebra::Vector3;

use super::ExportError;
use crate::rollout::MissionLog;
use crate::trajectory::TrajectoryPoint;

/// One CSV row, as read back.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvRow {
    pub point: TrajectoryPoint,
    pub associated: Vec<usize>,
    pub delivered_bits: Vec<f64>,
}

/// The header: fixed columns, then `delivered_bits_gu{i}` per GU.
pub fn header(n_gus: usize) -> Vec<String> {
    let mut h: Vec<String> = [
        "t_s",
        "x_enu_m",
        "y_enu_m",
        "z_enu_m",
        "vx_enu_mps",
        "vy_enu_mps",
        "vz_enu_mps",
        "heading_rad",
        "pitch_rad",
        "tx_power_dbm",
        "associated_gus",
        "delivered_bits_total",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    h.extend((0..n_gus).map(|i| format!("delivered_bits_gu{i}")));
    h
}

/// Writes the mission log as CSV text.
pub fn write_trajectory_csv(log: &MissionLog) -> Result<String, ExportError> {
    let n = log.delivered_bits.first().map(|d| d.len()).unwrap_or(0);
    let mut w = ::csv::Writer::from_writer(vec![]);
    w.write_record(header(n))?;
    for ((p, assoc), bits) in log
        .trajectory
        .points
        .iter()
        .zip(&log.associated)
        .zip(&log.delivered_bits)
    {
        let mut rec: Vec<String> = [
            p.t_s,
            p.pos_enu_m.x,
            p.pos_enu_m.y,
            p.pos_enu_m.z,
            p.vel_enu_mps.x,
            p.vel_enu_mps.y,
            p.vel_enu_mps.z,
            p.heading_rad,
            p.pitch_rad,
            p.tx_power_dbm,
        ]
        .iter()
        .map(|v| v.to_string())
        .collect();
        rec.push(
            assoc
                .iter()
                .enumerate()
                .filter(|(_, a)| **a)
                .map(|(i, _)| i.to_string())
                .collect::<Vec<_>>()
                .join(";"),
        );
        rec.push(bits.iter().sum::<f64>().to_string());
        rec.extend(bits.iter().map(|b| b.to_string()));
        w.write_record(rec)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| ExportError::Csv(::csv::Error::from(e.into_error())))?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

/// Reads a trajectory CSV written by [`write_trajectory_csv`].
pub fn read_trajectory_csv(text: &str) -> Result<Vec<CsvRow>, ExportError> {
    let mut r = ::csv::Reader::from_reader(text.as_bytes());
    let n_cols = r.headers()?.len();
    if n_cols < 12 {
        return Err(ExportError::Format {
            what: "trajectory CSV",
            line: 1,
            message: format!("{n_cols} columns, expected at least 12"),
        });
    }
    let mut rows = vec![];
    for (k, rec) in r.records().enumerate() {
        let rec = rec?;
        let line = k + 2;
        let num = |i: usize| -> Result<f64, ExportError> {
            rec.get(i)
                .unwrap_or("")
                .parse::<f64>()
                .map_err(|e| ExportError::Format {
                    what: "trajectory CSV",
                    line,
                    message: format!("column {i}: {e}"),
                })
        };
        let associated = rec
            .get(10)
            .unwrap_or("")
            .split(';')
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<usize>().map_err(|e| ExportError::Format {
                    what: "trajectory CSV",
                    line,
                    message: format!("associated_gus `{s}`: {e}"),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        rows.push(CsvRow {
            point: TrajectoryPoint {
                t_s: num(0)?,
                pos_enu_m: Vector3::new(num(1)?, num(2)?, num(3)?),
                vel_enu_mps: Vector3::new(num(4)?, num(5)?, num(6)?),
                heading_rad: num(7)?,
                pitch_rad: num(8)?,
                tx_power_dbm: num(9)?,
            },
            associated,
            delivered_bits: (12..n_cols).map(num).collect::<Result<Vec<_>, _>>()?,
        });
    }
    Ok(rows)
}
