//! Melt-pool metrics, keyhole depth and the melt history.
//!
//! Melt (DESIGN.md §3): metal (α_1 ≥ 0.5) at or above T_mid = (T_s + T_l)/2. Depth, width
//! and length are read off the T_mid isotherm, linearly interpolated between the centre of
//! a melt cell and the centre of its non-melt metal neighbour (not counted in whole cells),
//! over the largest face-connected set of melt cells (spatter is not the pool).
//! Width is across and length along the scan direction (across = y for a stationary beam
//! or a scan along x). A melt pool that touches a symmetry face is mirrored across it.

use crate::case::FaceKind;
use crate::grid::{Face, Grid};
use crate::state::MeltHistory;
use rayon::prelude::*;

/// Size of the melt pool.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MeltPool {
    /// Below the original surface (substrate_top), m.
    pub depth: f64,
    /// Across the scan direction, m.
    pub width: f64,
    /// Along the scan direction, m.
    pub length: f64,
    /// Liquid metal volume Σ α_1 f(T) V, m³.
    pub volume: f64,
}

#[derive(Clone, Copy)]
struct Extent {
    along: [f64; 2],
    across: [f64; 2],
    z_min: f64,
    volume: f64,
    touches: [bool; 6],
    any: bool,
}

impl Extent {
    fn empty() -> Self {
        Extent {
            along: [f64::INFINITY, f64::NEG_INFINITY],
            across: [f64::INFINITY, f64::NEG_INFINITY],
            z_min: f64::INFINITY,
            volume: 0.0,
            touches: [false; 6],
            any: false,
        }
    }
    fn add(&mut self, p: [f64; 3], dir: [f64; 2]) {
        let along = p[0] * dir[0] + p[1] * dir[1];
        let across = -p[0] * dir[1] + p[1] * dir[0];
        self.along = [self.along[0].min(along), self.along[1].max(along)];
        self.across = [self.across[0].min(across), self.across[1].max(across)];
        self.z_min = self.z_min.min(p[2]);
        self.any = true;
    }
    fn merge(mut self, o: Extent) -> Extent {
        self.along = [self.along[0].min(o.along[0]), self.along[1].max(o.along[1])];
        self.across = [self.across[0].min(o.across[0]), self.across[1].max(o.across[1])];
        self.z_min = self.z_min.min(o.z_min);
        self.volume += o.volume;
        for f in 0..6 {
            self.touches[f] |= o.touches[f];
        }
        self.any |= o.any;
        self
    }
}

/// Measures the melt pool. `liquid_fraction(t)` is the metal's f(T) (Eq. 21); `dir` the
/// unit scan direction in the x-y plane.
#[allow(clippy::too_many_arguments)]
pub fn melt_pool(
    grid: &Grid,
    temperature: &[f64],
    metal: &[f64],
    t_mid: f64,
    substrate_top: f64,
    dir: [f64; 2],
    faces: &[FaceKind; 6],
    liquid_fraction: impl Fn(f64) -> f64 + Sync,
) -> MeltPool {
    let h = grid.cell;
    let n = grid.n;
    let stride = grid.stride();
    let vol = grid.cell_volume();
    let pool = largest_region(grid, |c| metal[c] >= 0.5 && temperature[c] >= t_mid);
    let is_melt = |c: usize| pool[c];
    let ext = (0..n[2])
        .into_par_iter()
        .map(|k| {
            let mut e = Extent::empty();
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let c = grid.idx(i, j, k);
                    if metal[c] > 0.0 {
                        e.volume += metal[c] * liquid_fraction(temperature[c]) * vol;
                    }
                    if !is_melt(c) {
                        continue;
                    }
                    let centre = grid.center(i, j, k);
                    e.add(centre, dir);
                    let ijk = [i, j, k];
                    for f in Face::ALL {
                        let a = f.axis() as usize;
                        let high = f.is_high();
                        let at_boundary = if high { ijk[a] + 1 == n[a] } else { ijk[a] == 0 };
                        let mut p = centre;
                        if at_boundary {
                            if grid.periodic[a] {
                                continue;
                            }
                            p[a] += if high { 0.5 * h } else { -0.5 * h };
                            e.touches[f as usize] = true;
                            e.add(p, dir);
                            continue;
                        }
                        let nb = if high { c + stride[a] } else { c - stride[a] };
                        if metal[nb] >= 0.5 && temperature[nb] < t_mid {
                            let w = (temperature[c] - t_mid) / (temperature[c] - temperature[nb]);
                            p[a] += if high { w * h } else { -w * h };
                            e.add(p, dir);
                        }
                    }
                }
            }
            e
        })
        .reduce(Extent::empty, Extent::merge);
    if !ext.any {
        return MeltPool { volume: ext.volume, ..Default::default() };
    }
    let mut width = ext.across[1] - ext.across[0];
    let mut length = ext.along[1] - ext.along[0];
    // Mirror across symmetry faces parallel to the scan direction (or normal to it).
    let along_x = dir[0].abs() > 1.0 - 1e-9;
    let along_y = dir[1].abs() > 1.0 - 1e-9;
    let b = grid.bounds();
    let sym = |f: Face| faces[f as usize] == FaceKind::Symmetry && ext.touches[f as usize];
    if along_x {
        let s = dir[0].signum();
        let (lo, hi) = (ext.across[0] * s, ext.across[1] * s); // across = y·sign
        let (ylo, yhi) = (lo.min(hi), lo.max(hi));
        if sym(Face::YMin) {
            width = 2.0 * (yhi - b[1][0]);
        } else if sym(Face::YMax) {
            width = 2.0 * (b[1][1] - ylo);
        }
        if sym(Face::XMin) || sym(Face::XMax) {
            length *= 2.0;
        }
    } else if along_y {
        if sym(Face::XMin) || sym(Face::XMax) {
            width *= 2.0;
        }
        if sym(Face::YMin) || sym(Face::YMax) {
            length *= 2.0;
        }
    }
    MeltPool { depth: (substrate_top - ext.z_min).max(0.0), width, length, volume: ext.volume }
}

/// The largest face-connected set of the interior cells where `inside` holds (periodic
/// axes wrap): the melt pool proper, without the spatter drops flying above it or resting
/// on the plate beside it, which would otherwise widen and lengthen the pool.
fn largest_region(grid: &Grid, inside: impl Fn(usize) -> bool + Sync) -> Vec<bool> {
    let n = grid.n;
    let s = grid.stride();
    let mut label = vec![0u32; grid.len()];
    let mut sizes = vec![0usize]; // label 0: outside or not yet visited
    let mut stack = Vec::new();
    for k in 0..n[2] {
        for j in 0..n[1] {
            for c in grid.row(j, k) {
                if label[c] != 0 || !inside(c) {
                    continue;
                }
                let id = sizes.len() as u32;
                let mut size = 0;
                label[c] = id;
                stack.push(c);
                while let Some(q) = stack.pop() {
                    size += 1;
                    let ijk = grid.position(q);
                    for a in 0..3 {
                        if n[a] == 1 {
                            continue;
                        }
                        let lo = if ijk[a] > 0 {
                            Some(q - s[a])
                        } else if grid.periodic[a] {
                            Some(q + (n[a] - 1) * s[a])
                        } else {
                            None
                        };
                        let hi = if ijk[a] + 1 < n[a] {
                            Some(q + s[a])
                        } else if grid.periodic[a] {
                            Some(q - (n[a] - 1) * s[a])
                        } else {
                            None
                        };
                        for nb in [lo, hi].into_iter().flatten() {
                            if label[nb] == 0 && inside(nb) {
                                label[nb] = id;
                                stack.push(nb);
                            }
                        }
                    }
                }
                sizes.push(size);
            }
        }
    }
    let largest = (1..sizes.len()).max_by_key(|&l| sizes[l]).unwrap_or(0) as u32;
    label.iter().map(|&l| l != 0 && l == largest).collect()
}

/// Depth of the vapour depression below the original surface, m: the largest drop of the
/// metal column height Σ_k α_1 ΔL under `substrate_top` (0 on a flat plate).
pub fn keyhole_depth(grid: &Grid, metal: &[f64], substrate_top: f64) -> f64 {
    deepest_column(grid, metal, substrate_top, |_, _| true)
}

/// The depression under the beam, m: [`keyhole_depth`] over the columns whose centres lie
/// within `radius` (m) of the beam axis `axis` (x, y; m), and the column the axis falls in.
/// Behind a moving beam the depression may stay open where the melt does not come back
/// (a trench, or spatter that left): this is the depth the beam itself drills, the one an
/// X-ray image of the keyhole shows.
pub fn keyhole_depth_near(grid: &Grid, metal: &[f64], substrate_top: f64, axis: [f64; 2], radius: f64) -> f64 {
    let column_of = |d: usize| ((axis[d] - grid.origin[d]) / grid.cell).floor().clamp(0.0, (grid.n[d] - 1) as f64) as usize;
    let own = (column_of(0), column_of(1));
    deepest_column(grid, metal, substrate_top, |i, j| {
        let x = grid.origin[0] + (i as f64 + 0.5) * grid.cell - axis[0];
        let y = grid.origin[1] + (j as f64 + 0.5) * grid.cell - axis[1];
        (i, j) == own || x.hypot(y) <= radius
    })
}

/// The largest drop of the metal column height below `substrate_top` over the columns
/// (i, j) that `take` accepts, m (0 if none drops).
fn deepest_column(grid: &Grid, metal: &[f64], substrate_top: f64, take: impl Fn(usize, usize) -> bool + Sync) -> f64 {
    let n = grid.n;
    let lowest = (0..n[1])
        .into_par_iter()
        .map(|j| {
            let mut low = f64::INFINITY;
            for i in (0..n[0]).filter(|&i| take(i, j)) {
                let height: f64 = (0..n[2]).map(|k| metal[grid.idx(i, j, k)]).sum::<f64>() * grid.cell;
                low = low.min(grid.origin[2] + height);
            }
            low
        })
        .reduce(|| f64::INFINITY, f64::min);
    (substrate_top - lowest).max(0.0)
}

/// Angle of the keyhole's front wall from the horizontal, degrees (the paper's θ, Fig. 10D;
/// 90° is a vertical wall): in the row along the scan direction `dir` (x or y, whichever
/// it is closer to) through the deepest point of the depression, the depth profile
/// d(s) = `substrate_top` − Σ_k α₁ ΔL is followed from the deepest point forwards; θ is
/// the secant slope of the wall between where d falls to 90 % and to 10 % of the deepest
/// (crossings interpolated between cell centres). 0 without a depression two cells deep.
pub fn front_wall_angle(grid: &Grid, metal: &[f64], substrate_top: f64, dir: [f64; 2]) -> f64 {
    let n = grid.n;
    let a = if dir[0].abs() >= dir[1].abs() { 0 } else { 1 };
    let b = 1 - a;
    let forward: isize = if dir[a] >= 0.0 { 1 } else { -1 };
    let h = grid.cell;
    let depth_at = |s: usize, t: usize| -> f64 {
        let (i, j) = if a == 0 { (s, t) } else { (t, s) };
        let height: f64 = (0..n[2]).map(|k| metal[grid.idx(i, j, k)]).sum::<f64>() * h;
        substrate_top - (grid.origin[2] + height)
    };
    // the deepest column
    let (mut deepest, mut at) = (f64::NEG_INFINITY, (0, 0));
    for t in 0..n[b] {
        for s in 0..n[a] {
            let d = depth_at(s, t);
            if d > deepest {
                deepest = d;
                at = (s, t);
            }
        }
    }
    if deepest < 2.0 * h {
        return 0.0;
    }
    // where the profile ahead of the deepest point crosses a depth, s (m from the deepest)
    let crossing = |level: f64| -> Option<f64> {
        let (mut s, mut d) = (at.0 as isize, deepest);
        loop {
            let next = s + forward;
            if next < 0 || next >= n[a] as isize {
                return None;
            }
            let dn = depth_at(next as usize, at.1);
            if dn <= level {
                let from_deepest = (s - at.0 as isize).unsigned_abs() as f64 + (d - level) / (d - dn);
                return Some(from_deepest * h);
            }
            (s, d) = (next, dn);
        }
    };
    match (crossing(0.9 * deepest), crossing(0.1 * deepest)) {
        (Some(s90), Some(s10)) if s10 > s90 => (0.8 * deepest / (s10 - s90)).atan().to_degrees(),
        (Some(_), Some(_)) => 90.0,
        _ => 0.0,
    }
}

/// Records solidification events of the step from `t_old` to `t_new` (K) ending at `time`
/// (s) after `dt` (s): cells of metal that cooled through `t_mid`, with the interpolated
/// crossing time, |∇T| and the cooling rate; updates the peak temperature.
pub fn record_melt_history(
    grid: &Grid,
    history: &mut MeltHistory,
    t_old: &[f64],
    t_new: &[f64],
    metal: &[f64],
    t_mid: f64,
    time: f64,
    dt: f64,
) {
    let [_, sy, sz] = grid.stride();
    let inv2h = 0.5 / grid.cell;
    let n = grid.n;
    let ptrs = (
        crate::grid::SharedMut(history.solidified_at.as_mut_ptr()),
        crate::grid::SharedMut(history.gradient.as_mut_ptr()),
        crate::grid::SharedMut(history.cooling_rate.as_mut_ptr()),
        crate::grid::SharedMut(history.peak_temperature.as_mut_ptr()),
    );
    (0..n[2]).into_par_iter().for_each(|k| {
        let (sa, gr, cr, pk) = ptrs;
        for j in 0..n[1] {
            for c in grid.row(j, k) {
                let (a, b) = (t_old[c], t_new[c]);
                // SAFETY: plane k is written by this task only.
                unsafe {
                    if b > *pk.at(c) {
                        *pk.at(c) = b;
                    }
                    if metal[c] >= 0.5 && a >= t_mid && b < t_mid {
                        let w = (a - t_mid) / (a - b);
                        *sa.at(c) = time - dt + w * dt;
                        let g = [
                            (t_new[c + 1] - t_new[c - 1]) * inv2h,
                            (t_new[c + sy] - t_new[c - sy]) * inv2h,
                            (t_new[c + sz] - t_new[c - sz]) * inv2h,
                        ];
                        *gr.at(c) = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
                        *cr.at(c) = (a - b) / dt;
                    }
                }
            }
        }
    });
}

#[cfg(test)]
mod tests {
    /// A V-shaped depression with a 60° front wall and a 30° rear wall reads 60° along +x
    /// and 30° along −x, at any depth that spans a few cells; a flat plate reads 0.
    #[test]
    fn front_wall_angle_of_a_wedge() {
        let h = 5e-6;
        let g = Grid::new([80, 1, 60], h, [0.0; 3], [false, true, false], 2);
        let top = 200e-6;
        let mut metal = g.zeros();
        let (x0, depth) = (200e-6, 100e-6);
        let (front, rear) = (60f64.to_radians().tan(), 30f64.to_radians().tan());
        for i in 0..80 {
            // the surface height of column i: its mean over the column (exact for a wedge
            // whose kink is at a column edge)
            let x = (i as f64 + 0.5) * h;
            let d = if x >= x0 { (depth - (x - x0) * front).max(0.0) } else { (depth - (x0 - x) * rear).max(0.0) };
            let height = top - d;
            for k in 0..60 {
                let z0 = k as f64 * h;
                metal[g.idx(i, 0, k)] = ((height - z0) / h).clamp(0.0, 1.0);
            }
        }
        let forward = front_wall_angle(&g, &metal, top, [1.0, 0.0]);
        let backward = front_wall_angle(&g, &metal, top, [-1.0, 0.0]);
        assert!((forward - 60.0).abs() < 1.0, "{forward}");
        assert!((backward - 30.0).abs() < 1.0, "{backward}");
        let flat: Vec<f64> = (0..g.len()).map(|c| if c < g.idx(0, 0, 40) { 1.0 } else { 0.0 }).collect();
        assert_eq!(front_wall_angle(&g, &flat, top, [1.0, 0.0]), 0.0);
    }

    use super::*;

    /// A linear temperature field T = T0 − G·(distance below the top): the interpolated
    /// isotherm depth must be exact, not rounded to cells.
    #[test]
    fn melt_depth_is_interpolated_between_cell_centres() {
        let h = 1e-5;
        let g = Grid::new([10, 10, 20], h, [0.0; 3], [false; 3], 2);
        let mut t = g.zeros();
        let mut a = g.zeros();
        let top = 20.0 * h;
        let iso_depth = 37e-6;
        for k in 0..20 {
            for j in 0..10 {
                for i in 0..10 {
                    let c = g.idx(i, j, k);
                    a[c] = 1.0;
                    let z = g.center(i, j, k)[2];
                    let x = g.center(i, j, k)[0];
                    // melt where depth < iso_depth and x in the middle band
                    t[c] = 2000.0 + 1e7 * ((z - (top - iso_depth)).min(3e-5 - (x - 5e-5).abs()));
                }
            }
        }
        g.fill_zero_gradient_halos(&mut t);
        let faces = [FaceKind::Wall; 6];
        let mp = melt_pool(&g, &t, &a, 2000.0, top, [1.0, 0.0], &faces, |_| 0.0);
        assert!((mp.depth - iso_depth).abs() < 1e-9, "{mp:?}");
        assert!((mp.length - 6e-5).abs() < 1e-9, "{mp:?}");
        assert!((mp.width - 10.0 * h).abs() < 1e-12, "{mp:?}"); // touches both y walls
    }

    /// A molten spatter drop resting on the plate beside the pool, and one flying above it,
    /// are not part of the pool: width, length and depth are the pool's alone.
    #[test]
    fn spatter_does_not_widen_the_melt_pool() {
        let h = 1e-5;
        let g = Grid::new([20, 20, 12], h, [0.0; 3], [false; 3], 2);
        let top = 8.0 * h;
        let (mut t, mut a) = (g.filled(300.0), g.zeros());
        for k in 0..8 {
            for j in 0..20 {
                for i in 0..20 {
                    a[g.idx(i, j, k)] = 1.0;
                }
            }
        }
        // the pool: cells 8..12 in x and y, the top three layers
        for k in 5..8 {
            for j in 8..12 {
                for i in 8..12 {
                    t[g.idx(i, j, k)] = 3000.0;
                }
            }
        }
        let faces = [FaceKind::Wall; 6];
        let alone = melt_pool(&g, &t, &a, 2000.0, top, [1.0, 0.0], &faces, |_| 0.0);
        // a drop on the plate at y = 1.5 cells, and one in the gas above the pool
        for c in [g.idx(10, 1, 8), g.idx(3, 10, 10)] {
            a[c] = 1.0;
            t[c] = 3000.0;
        }
        g.fill_zero_gradient_halos(&mut t);
        let with_spatter = melt_pool(&g, &t, &a, 2000.0, top, [1.0, 0.0], &faces, |_| 0.0);
        assert_eq!((with_spatter.width, with_spatter.length, with_spatter.depth), (alone.width, alone.length, alone.depth));
        assert!(alone.width > 3.5 * h && alone.width < 4.0 * h, "{alone:?}"); // 3 cells + 2 × 0.37 to T_mid
    }

    #[test]
    fn flat_plate_has_no_keyhole() {
        let g = Grid::new([4, 4, 10], 1e-5, [0.0; 3], [false; 3], 2);
        let mut a = g.zeros();
        for k in 0..6 {
            for j in 0..4 {
                for i in 0..4 {
                    a[g.idx(i, j, k)] = if k == 5 { 0.5 } else { 1.0 };
                }
            }
        }
        assert!(keyhole_depth(&g, &a, 5.5e-5).abs() < 1e-15);
        a[g.idx(2, 2, 5)] = 0.0;
        a[g.idx(2, 2, 4)] = 0.25;
        assert!((keyhole_depth(&g, &a, 5.5e-5) - 1.25e-5).abs() < 1e-15);
    }

    /// The depth under the beam sees only the columns within the radius of its axis (and
    /// the one the axis is in): a trench behind the beam is not the beam's keyhole.
    #[test]
    fn the_depth_under_the_beam_ignores_a_trench_behind_it() {
        let g = Grid::new([12, 4, 10], 1e-5, [0.0; 3], [false; 3], 2);
        let mut a = g.zeros();
        for k in 0..5 {
            for j in 0..4 {
                for i in 0..12 {
                    a[g.idx(i, j, k)] = 1.0;
                }
            }
        }
        let top = 5e-5;
        // a trench 3 cells deep at i = 1, a keyhole 1.5 cells deep at i = 9
        for k in 2..5 {
            a[g.idx(1, 0, k)] = 0.0;
        }
        a[g.idx(9, 0, 4)] = 0.0;
        a[g.idx(9, 0, 3)] = 0.5;
        assert!((keyhole_depth(&g, &a, top) - 3e-5).abs() < 1e-15);
        let near = |x: f64, r: f64| keyhole_depth_near(&g, &a, top, [x, 0.0], r);
        assert!((near(9.5e-5, 2.5e-5) - 1.5e-5).abs() < 1e-15);
        // from x = 4.5e-5 the trench's column centre (1.5e-5, 0.5e-5) is 3.04e-5 away
        assert!((near(4.5e-5, 3.0e-5) - 0.0).abs() < 1e-15);
        assert!((near(4.5e-5, 3.1e-5) - 3e-5).abs() < 1e-15);
        // a radius below half a cell still takes the axis's own column
        assert!((near(9.2e-5, 1e-7) - 1.5e-5).abs() < 1e-15);
        // an axis outside the domain takes the nearest edge column
        assert!((near(-1e-3, 1e-7) - 0.0).abs() < 1e-15);
    }
}
