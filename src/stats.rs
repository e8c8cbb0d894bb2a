//! Statistics of a run's `metrics.csv` over a time window: the quasi-steady keyhole and melt
//! pool that `keyhole stats` prints and `keyhole sweep` tabulates.

use crate::io::read_csv;
use std::path::Path;

/// Mean, population standard deviation, least and largest value of a column over the window.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Spread {
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
}

impl Spread {
    fn of(values: &[f64]) -> Spread {
        let n = values.len().max(1) as f64;
        let mean = values.iter().sum::<f64>() / n;
        let std = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
        let min = values.iter().copied().fold(f64::INFINITY, f64::min);
        let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Spread { mean, std, min, max }
    }
}

/// A run's metrics over the output times t_from ≤ t ≤ t_to.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WindowStats {
    /// The window, s.
    pub from_s: f64,
    pub to_s: f64,
    /// Output rows in it.
    pub rows: usize,
    /// Keyhole depth below the original surface, m.
    pub keyhole_depth_m: Spread,
    /// The depression under the beam (within R0 of its axis), m; None for a `metrics.csv`
    /// without the column or with rows in the window that have no value (resumed from an
    /// older checkpoint).
    pub keyhole_depth_at_beam_m: Option<Spread>,
    /// Front-wall angle from the horizontal, degrees.
    pub front_wall_angle_deg: Spread,
    pub absorptivity: Spread,
    /// Melt-pool depth and width, m.
    pub melt_depth_m: Spread,
    pub melt_width_m: Spread,
    /// Largest vapour and melt speeds, m/s.
    pub max_vapor_speed_m_s: Spread,
    pub max_melt_speed_m_s: Spread,
    /// The last row's time (s), step and balances (relative errors).
    pub last_time_s: f64,
    pub last_step: f64,
    pub mass_error_metal: f64,
    pub mass_error_vapor: f64,
    pub energy_error: f64,
    /// Metal volume out of the domain by the last row (spatter), m³; None without the column
    /// or its value.
    pub metal_outflow_m3: Option<f64>,
}

/// The statistics of `folder/metrics.csv` over [from, to] (s); without `from` the window
/// starts half-way through the rows written, without `to` it runs to the last row.
pub fn window_stats(folder: &Path, from: Option<f64>, to: Option<f64>) -> Result<WindowStats, String> {
    let path = folder.join("metrics.csv");
    let (header, rows) = read_csv(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let col = |name: &str| header.iter().position(|h| h == name).ok_or(format!("{} has no column {name}", path.display()));
    let t = col("time_s")?;
    let columns = [
        col("keyhole_depth_m")?,
        col("front_wall_angle_deg")?,
        col("absorptivity")?,
        col("melt_depth_m")?,
        col("melt_width_m")?,
        col("max_vapor_speed_m_s")?,
        col("max_melt_speed_m_s")?,
    ];
    let (step, em, ev, ee) = (col("step")?, col("mass_error_metal")?, col("mass_error_vapor")?, col("energy_error")?);
    let rows: Vec<&Vec<f64>> = rows.iter().filter(|r| r.len() == header.len()).collect();
    let last = *rows.last().ok_or(format!("{} has no rows", path.display()))?;
    let end = last[t];
    let (lo, hi) = (from.unwrap_or(0.5 * end), to.unwrap_or(end));
    // output times are written with 10 significant digits
    let tol = 1e-9 * end.abs().max(1e-300);
    let window: Vec<&&Vec<f64>> = rows.iter().filter(|r| r[t] >= lo - tol && r[t] <= hi + tol && r[t] > 0.0).collect();
    if window.is_empty() {
        return Err(format!("{} has no rows between t = {lo:.4e} s and {hi:.4e} s (its last is at {end:.4e} s)", path.display()));
    }
    let spread = |c: usize| Spread::of(&window.iter().map(|r| r[c]).collect::<Vec<f64>>());
    // the columns added later: a value in every row of the window, or none
    let optional = |name: &str| header.iter().position(|h| h == name);
    let at_beam = optional("keyhole_depth_at_beam_m").filter(|&c| window.iter().all(|r| r[c].is_finite())).map(spread);
    let outflow = optional("metal_outflow_m3").map(|c| last[c]).filter(|v| v.is_finite());
    Ok(WindowStats {
        from_s: lo,
        to_s: hi,
        rows: window.len(),
        keyhole_depth_m: spread(columns[0]),
        keyhole_depth_at_beam_m: at_beam,
        front_wall_angle_deg: spread(columns[1]),
        absorptivity: spread(columns[2]),
        melt_depth_m: spread(columns[3]),
        melt_width_m: spread(columns[4]),
        max_vapor_speed_m_s: spread(columns[5]),
        max_melt_speed_m_s: spread(columns[6]),
        last_time_s: end,
        last_step: last[step],
        mass_error_metal: last[em],
        mass_error_vapor: last[ev],
        energy_error: last[ee],
        metal_outflow_m3: outflow,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_window_averages_its_rows_only() {
        let d = std::env::temp_dir().join(format!("keyhole-stats-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let header = crate::io::METRIC_COLUMNS.join(",");
        let mut text = header.clone() + "\n";
        // keyhole depth 0, 10, 20, 30, 40 µm at t = 0 … 40 µs
        for i in 0..5 {
            let mut m =
                crate::io::Metrics { time_s: i as f64 * 1e-5, step: 10 * i, keyhole_depth_m: i as f64 * 1e-5, ..Default::default() };
            m.energy_error = 1e-6 * i as f64;
            text += &m.values().iter().map(|v| format!("{v:.9e}")).collect::<Vec<_>>().join(",");
            text += "\n";
        }
        std::fs::write(d.join("metrics.csv"), text).unwrap();
        // default: the second half (20, 30, 40 µs)
        let s = window_stats(&d, None, None).unwrap();
        assert_eq!(s.rows, 3);
        assert!((s.keyhole_depth_m.mean - 3e-5).abs() < 1e-15);
        assert!((s.keyhole_depth_m.std - (2.0f64 / 3.0).sqrt() * 1e-5).abs() < 1e-15);
        assert_eq!((s.keyhole_depth_m.min, s.keyhole_depth_m.max), (2e-5, 4e-5));
        assert_eq!((s.last_step, s.energy_error), (40.0, 4e-6));
        let s = window_stats(&d, Some(1e-5), Some(2e-5)).unwrap();
        assert_eq!(s.rows, 2);
        assert!((s.keyhole_depth_m.mean - 1.5e-5).abs() < 1e-15);
        assert!(window_stats(&d, Some(1e-3), None).unwrap_err().contains("no rows between"));
        std::fs::remove_dir_all(&d).unwrap();
    }

    /// The columns added later are read when every row of the window has them: the depth
    /// under the beam is averaged, the metal out is the last row's. A window with a row
    /// resumed from an older checkpoint (NaN) or a file written before the columns has none.
    #[test]
    fn the_later_columns_are_read_when_the_window_has_them() {
        let d = std::env::temp_dir().join(format!("keyhole-stats-later-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let row = |i: u64, at_beam: f64| crate::io::Metrics {
            time_s: i as f64 * 1e-5,
            step: 10 * i,
            keyhole_depth_m: 5e-5,
            keyhole_depth_at_beam_m: at_beam,
            metal_outflow_m3: i as f64 * 1e-15,
            ..Default::default()
        };
        let write = |rows: &[crate::io::Metrics], columns: usize| {
            let mut text = crate::io::METRIC_COLUMNS[..columns].join(",") + "\n";
            for m in rows {
                text += &m.values()[..columns].iter().map(|v| format!("{v:.9e}")).collect::<Vec<_>>().join(",");
                text += "\n";
            }
            std::fs::write(d.join("metrics.csv"), text).unwrap();
        };
        let full = crate::io::METRIC_COUNT;
        write(&[row(0, f64::NAN), row(1, f64::NAN), row(2, 2e-5), row(3, 4e-5)], full);
        let s = window_stats(&d, Some(2e-5), None).unwrap();
        let at_beam = s.keyhole_depth_at_beam_m.unwrap();
        assert!((at_beam.mean - 3e-5).abs() < 1e-15 && (at_beam.min, at_beam.max) == (2e-5, 4e-5));
        assert_eq!(s.metal_outflow_m3, Some(3e-15));
        // a window reaching back into the resumed rows has no depth under the beam
        assert_eq!(window_stats(&d, Some(1e-5), None).unwrap().keyhole_depth_at_beam_m, None);
        // a file from before the columns: neither, and the rest as before
        write(&[row(0, 0.0), row(1, 0.0), row(2, 0.0)], crate::io::METRIC_COLUMNS_BEFORE_BEAM_DEPTH);
        let s = window_stats(&d, None, None).unwrap();
        assert_eq!((s.keyhole_depth_at_beam_m, s.metal_outflow_m3), (None, None));
        assert!((s.keyhole_depth_m.mean - 5e-5).abs() < 1e-15);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
