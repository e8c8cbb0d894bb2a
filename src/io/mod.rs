//! Output files: VTK for ParaView, CSV metrics, JSON summary, PNG plots.

pub mod checkpoint;
pub mod plots;
pub mod vtk;

use serde::Serialize;
use std::io::Write;
use std::path::Path;

/// One row of `metrics.csv` (DESIGN.md §3). Units in the names.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct Metrics {
    pub time_s: f64,
    pub step: u64,
    pub dt_s: f64,
    #[serde(rename = "peak_temperature_K")]
    pub peak_temperature_k: f64,
    pub melt_depth_m: f64,
    pub melt_width_m: f64,
    pub melt_length_m: f64,
    pub melt_volume_m3: f64,
    pub keyhole_depth_m: f64,
    #[serde(rename = "absorbed_power_W")]
    pub absorbed_power_w: f64,
    pub absorptivity: f64,
    pub energy_error: f64,
    pub max_velocity_m_s: f64,
    pub mass_error_metal: f64,
    pub mass_error_vapor: f64,
    /// Grains in the domain (DEM), 1.
    pub particles: u64,
    /// Grains removed since t = 0 because they left the domain, 1.
    pub particles_removed: u64,
    /// Kinetic energy of the grains, translation + rotation, J.
    #[serde(rename = "particle_kinetic_energy_J")]
    pub particle_kinetic_energy_j: f64,
    /// Largest grain speed, m/s.
    #[serde(rename = "particle_max_speed_m_s")]
    pub particle_max_speed_m_s: f64,
    /// Laser power incident on the domain, W.
    #[serde(rename = "laser_power_W")]
    pub laser_power_w: f64,
    /// Laser power that left the domain, W.
    #[serde(rename = "escaped_power_W")]
    pub escaped_power_w: f64,
    /// Laser power of rays the tracer stopped following (threshold, caps), W.
    #[serde(rename = "residual_power_W")]
    pub residual_power_w: f64,
    /// Largest cell speed in molten metal (metal fraction ≥ 0.5, liquid fraction > 0), m/s.
    pub max_melt_speed_m_s: f64,
    /// Largest cell speed in vapour (vapour fraction ≥ 0.5), m/s.
    pub max_vapor_speed_m_s: f64,
    /// Metal mass evaporated since t = 0 (Eq. 19), kg.
    #[serde(rename = "evaporated_mass_kg")]
    pub evaporated_mass_kg: f64,
    /// Angle of the keyhole's front wall from the horizontal, degrees (0: no keyhole).
    pub front_wall_angle_deg: f64,
    /// Depth of the depression under the beam below the original surface, m: over the
    /// columns within the beam's 1/e² radius R0 of its axis (`keyhole_depth_m` is over the
    /// whole plate and may lie in a trench behind the beam). NaN in rows resumed from a
    /// checkpoint written before the column existed.
    pub keyhole_depth_at_beam_m: f64,
    /// Metal volume that has left the domain through its open boundaries since t = 0
    /// (spatter), m³. NaN in rows resumed from a checkpoint written before the column existed.
    pub metal_outflow_m3: f64,
}

/// Columns of `metrics.csv` in the checkpoints written before `keyhole_depth_at_beam_m` and
/// `metal_outflow_m3` (their rows are read with those two as NaN).
pub const METRIC_COLUMNS_BEFORE_BEAM_DEPTH: usize = 26;

/// Column names of `metrics.csv`, in order (the particle columns follow DESIGN.md's).
pub const METRIC_COLUMNS: [&str; METRIC_COUNT] = [
    "time_s",
    "step",
    "dt_s",
    "peak_temperature_K",
    "melt_depth_m",
    "melt_width_m",
    "melt_length_m",
    "melt_volume_m3",
    "keyhole_depth_m",
    "absorbed_power_W",
    "absorptivity",
    "energy_error",
    "max_velocity_m_s",
    "mass_error_metal",
    "mass_error_vapor",
    "particles",
    "particles_removed",
    "particle_kinetic_energy_J",
    "particle_max_speed_m_s",
    "laser_power_W",
    "escaped_power_W",
    "residual_power_W",
    "max_melt_speed_m_s",
    "max_vapor_speed_m_s",
    "evaporated_mass_kg",
    "front_wall_angle_deg",
    "keyhole_depth_at_beam_m",
    "metal_outflow_m3",
];

/// How many columns `metrics.csv` has.
pub const METRIC_COUNT: usize = 28;

impl Metrics {
    /// Field-wise maximum of two rows.
    pub fn max(&self, o: &Metrics) -> Metrics {
        Metrics {
            time_s: self.time_s.max(o.time_s),
            step: self.step.max(o.step),
            dt_s: self.dt_s.max(o.dt_s),
            peak_temperature_k: self.peak_temperature_k.max(o.peak_temperature_k),
            melt_depth_m: self.melt_depth_m.max(o.melt_depth_m),
            melt_width_m: self.melt_width_m.max(o.melt_width_m),
            melt_length_m: self.melt_length_m.max(o.melt_length_m),
            melt_volume_m3: self.melt_volume_m3.max(o.melt_volume_m3),
            keyhole_depth_m: self.keyhole_depth_m.max(o.keyhole_depth_m),
            absorbed_power_w: self.absorbed_power_w.max(o.absorbed_power_w),
            absorptivity: self.absorptivity.max(o.absorptivity),
            energy_error: if self.energy_error.abs() >= o.energy_error.abs() { self.energy_error } else { o.energy_error },
            max_velocity_m_s: self.max_velocity_m_s.max(o.max_velocity_m_s),
            mass_error_metal: if self.mass_error_metal.abs() >= o.mass_error_metal.abs() {
                self.mass_error_metal
            } else {
                o.mass_error_metal
            },
            mass_error_vapor: if self.mass_error_vapor.abs() >= o.mass_error_vapor.abs() {
                self.mass_error_vapor
            } else {
                o.mass_error_vapor
            },
            particles: self.particles.max(o.particles),
            particles_removed: self.particles_removed.max(o.particles_removed),
            particle_kinetic_energy_j: self.particle_kinetic_energy_j.max(o.particle_kinetic_energy_j),
            particle_max_speed_m_s: self.particle_max_speed_m_s.max(o.particle_max_speed_m_s),
            laser_power_w: self.laser_power_w.max(o.laser_power_w),
            escaped_power_w: self.escaped_power_w.max(o.escaped_power_w),
            residual_power_w: self.residual_power_w.max(o.residual_power_w),
            max_melt_speed_m_s: self.max_melt_speed_m_s.max(o.max_melt_speed_m_s),
            max_vapor_speed_m_s: self.max_vapor_speed_m_s.max(o.max_vapor_speed_m_s),
            evaporated_mass_kg: self.evaporated_mass_kg.max(o.evaporated_mass_kg),
            front_wall_angle_deg: self.front_wall_angle_deg.max(o.front_wall_angle_deg),
            keyhole_depth_at_beam_m: self.keyhole_depth_at_beam_m.max(o.keyhole_depth_at_beam_m),
            metal_outflow_m3: self.metal_outflow_m3.max(o.metal_outflow_m3),
        }
    }

    /// The row of these values in [`METRIC_COLUMNS`] order (the counts rounded).
    pub fn from_values(v: &[f64; METRIC_COUNT]) -> Metrics {
        let count = |x: f64| if x > 0.0 { x.round() as u64 } else { 0 };
        Metrics {
            time_s: v[0],
            step: count(v[1]),
            dt_s: v[2],
            peak_temperature_k: v[3],
            melt_depth_m: v[4],
            melt_width_m: v[5],
            melt_length_m: v[6],
            melt_volume_m3: v[7],
            keyhole_depth_m: v[8],
            absorbed_power_w: v[9],
            absorptivity: v[10],
            energy_error: v[11],
            max_velocity_m_s: v[12],
            mass_error_metal: v[13],
            mass_error_vapor: v[14],
            particles: count(v[15]),
            particles_removed: count(v[16]),
            particle_kinetic_energy_j: v[17],
            particle_max_speed_m_s: v[18],
            laser_power_w: v[19],
            escaped_power_w: v[20],
            residual_power_w: v[21],
            max_melt_speed_m_s: v[22],
            max_vapor_speed_m_s: v[23],
            evaporated_mass_kg: v[24],
            front_wall_angle_deg: v[25],
            keyhole_depth_at_beam_m: v[26],
            metal_outflow_m3: v[27],
        }
    }

    /// Values in [`METRIC_COLUMNS`] order.
    pub fn values(&self) -> [f64; METRIC_COUNT] {
        [
            self.time_s,
            self.step as f64,
            self.dt_s,
            self.peak_temperature_k,
            self.melt_depth_m,
            self.melt_width_m,
            self.melt_length_m,
            self.melt_volume_m3,
            self.keyhole_depth_m,
            self.absorbed_power_w,
            self.absorptivity,
            self.energy_error,
            self.max_velocity_m_s,
            self.mass_error_metal,
            self.mass_error_vapor,
            self.particles as f64,
            self.particles_removed as f64,
            self.particle_kinetic_energy_j,
            self.particle_max_speed_m_s,
            self.laser_power_w,
            self.escaped_power_w,
            self.residual_power_w,
            self.max_melt_speed_m_s,
            self.max_vapor_speed_m_s,
            self.evaporated_mass_kg,
            self.front_wall_angle_deg,
            self.keyhole_depth_at_beam_m,
            self.metal_outflow_m3,
        ]
    }
}

/// `metrics.csv`, written row by row and flushed, so a stopped run keeps its history.
pub struct MetricsCsv {
    file: std::io::BufWriter<std::fs::File>,
}

impl MetricsCsv {
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let mut file = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(file, "{}", METRIC_COLUMNS.join(","))?;
        file.flush()?;
        Ok(MetricsCsv { file })
    }

    pub fn push(&mut self, m: &Metrics) -> std::io::Result<()> {
        let v = m.values();
        let cells: Vec<String> = v
            .iter()
            .enumerate()
            .map(|(i, x)| match METRIC_COLUMNS[i] {
                // the counts as integers
                "step" => format!("{}", m.step),
                "particles" => format!("{}", m.particles),
                "particles_removed" => format!("{}", m.particles_removed),
                _ => format!("{x:.9e}"),
            })
            .collect();
        writeln!(self.file, "{}", cells.join(","))?;
        self.file.flush()
    }
}

/// Reads a `metrics.csv` back (header → columns), for tests and post-processing.
pub fn read_csv(path: &Path) -> std::io::Result<(Vec<String>, Vec<Vec<f64>>)> {
    let text = std::fs::read_to_string(path)?;
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap_or("").split(',').map(|s| s.trim().to_string()).collect();
    let rows =
        lines.filter(|l| !l.trim().is_empty()).map(|l| l.split(',').map(|v| v.trim().parse().unwrap_or(f64::NAN)).collect()).collect();
    Ok((header, rows))
}
