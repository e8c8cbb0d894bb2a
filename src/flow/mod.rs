//! Fluid flow: prescribed velocity fields for advection tests; the Navier–Stokes solver
//! (Eq. 20) joins here.

pub mod curvature;
pub mod ns;
pub mod prescribed;

use crate::grid::Grid;

/// Largest cell-centre speed (the mean of the two face velocities along each axis), m/s.
pub fn max_cell_speed(grid: &Grid, flux: &[Vec<f64>; 3]) -> f64 {
    let s = grid.stride();
    let area = grid.cell * grid.cell;
    grid.max_planes(|k| {
        let mut m: f64 = 0.0;
        for j in 0..grid.n[1] {
            for c in grid.row(j, k) {
                let u = [0, 1, 2].map(|a| 0.5 * (flux[a][c] + flux[a][c + s[a]]) / area);
                m = m.max((u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt());
            }
        }
        m
    })
    .max(0.0)
}

/// Largest cell-centre speed, m/s, from face fluxes (m³/s), over the cells where
/// `inside(c)` holds (0 if none).
pub fn max_cell_speed_where(grid: &Grid, flux: &[Vec<f64>; 3], inside: impl Fn(usize) -> bool + Sync) -> f64 {
    let s = grid.stride();
    let area = grid.cell * grid.cell;
    grid.max_planes(|k| {
        let mut m: f64 = 0.0;
        for j in 0..grid.n[1] {
            for c in grid.row(j, k) {
                if inside(c) {
                    let u = [0, 1, 2].map(|a| 0.5 * (flux[a][c] + flux[a][c + s[a]]) / area);
                    m = m.max((u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt());
                }
            }
        }
        m
    })
    .max(0.0)
}

/// Cell-centre velocity components, m/s, from face fluxes.
pub fn cell_velocity(grid: &Grid, flux: &[Vec<f64>; 3]) -> [Vec<f64>; 3] {
    let s = grid.stride();
    let area = grid.cell * grid.cell;
    let mut out = [grid.zeros(), grid.zeros(), grid.zeros()];
    for (a, o) in out.iter_mut().enumerate() {
        for k in 0..grid.n[2] {
            for j in 0..grid.n[1] {
                for c in grid.row(j, k) {
                    o[c] = 0.5 * (flux[a][c] + flux[a][c + s[a]]) / area;
                }
            }
        }
    }
    out
}
