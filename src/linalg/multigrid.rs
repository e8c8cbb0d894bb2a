//! Geometric multigrid V-cycle for [`Stencil7`] operators with variable coefficients.
//!
//! Coarsening is by agglomeration: every coarse cell is the union of up to 2×2×2 fine cells
//! (axes with one cell, or frozen by anisotropy, are not coarsened). Restriction sums the
//! fine residuals of the children (R = Pᵀ), prolongation injects the coarse correction into
//! every child (piecewise-constant P). The coarse operator is the Galerkin product PᵀAP
//! with its face conductances scaled by `coarse_face_scale` along coarsened axes: with a
//! piecewise-constant P the plain Galerkin product is twice too stiff along a coarsened axis
//! (it sums four fine faces of conductance kΔL where a rediscretisation would give 2kΔL),
//! so the default scale 0.5 recovers the rediscretised operator for smooth coefficients
//! while keeping the Galerkin treatment of coefficient jumps (density ratios of 10⁴ in the
//! pressure equation, metal–gas conductivity ratios of 10³ in the energy equation).
//!
//! The smoother is red–black Gauss–Seidel; the cycle is symmetric (pre-smoothing red then
//! black, post-smoothing black then red, a fixed number of symmetric sweeps on the
//! coarsest grid), so it is a valid preconditioner for conjugate gradients.

use super::stencil::{colouring_is_proper, dot_row, refresh_plane_halos, sweep, PlaneHook, RowX, Stencil7, SweepOptions};
use crate::comm::Communicator;
use crate::grid::{Grid, SharedMut, SharedMut32};
use rayon::prelude::*;

/// Parameters of the multigrid cycle.
#[derive(Clone, Debug)]
pub struct MultigridParams {
    /// Red–black sweeps before restriction on each level.
    pub pre_sweeps: usize,
    /// Red–black sweeps after prolongation on each level.
    pub post_sweeps: usize,
    /// Stop coarsening once a level has at most this many cells.
    pub coarsest_cells: usize,
    /// Symmetric sweep pairs on the coarsest level.
    pub coarsest_sweeps: usize,
    /// Scale of coarse face conductances along coarsened axes (0.5 = rediscretisation).
    pub coarse_face_scale: f64,
    /// Sweeps before and after on the finest level, if different from the coarse levels'
    /// (the finest level dominates the cost).
    pub fine_sweeps: Option<usize>,
}

impl Default for MultigridParams {
    fn default() -> Self {
        MultigridParams {
            pre_sweeps: 2,
            post_sweeps: 2,
            coarsest_cells: 64,
            coarsest_sweeps: 24,
            coarse_face_scale: 0.5,
            fine_sweeps: None,
        }
    }
}

impl MultigridParams {
    /// The cycle of the pressure equation: the default's two sweeps on the finest level,
    /// six on each coarse level. The pressure operator's coefficients Δt/ρ jump by the
    /// density ratio (10⁴ metal–vapour) across the interface, and on the flat, elongated
    /// domains of a track (say 140 × 30 × 60 cells) the first levels coarsen only the long
    /// axes (70 × 30 × 60, then 35 × 30 × 30): the coarse operators are then anisotropic,
    /// where a point smoother needs more sweeps. The coarse levels together hold about two
    /// thirds as many cells as the finest (the first level half), so a cycle costs
    /// some 40 % more, and the iterations halve (a case VI keyhole at 5 µm: 21.4
    /// → 10.2 per step; at 10 µm 15.7 → 7.8; a falling drop in a 64³ box 8.2 → 7.2;
    /// docs/performance.md).
    pub fn pressure() -> Self {
        MultigridParams { pre_sweeps: 6, post_sweeps: 6, fine_sweeps: Some(2), ..Default::default() }
    }
}

/// One coarse level.
struct Level {
    grid: Grid,
    /// Whether each axis was coarsened from the next finer level.
    coarsened: [bool; 3],
    op: Stencil7,
    x: Vec<f64>,
    b: Vec<f64>,
}

/// A multigrid hierarchy below a fine grid.
pub struct Multigrid {
    pub params: MultigridParams,
    levels: Vec<Level>,
}

impl Multigrid {
    /// Builds the coarse grids below `fine` (their operators are set by [`Multigrid::setup`]).
    pub fn new(fine: &Grid, params: MultigridParams) -> Self {
        let mut levels = Vec::new();
        let mut n = fine.n;
        let mut cell = fine.cell;
        loop {
            let cells: usize = n.iter().product();
            if cells <= params.coarsest_cells {
                break;
            }
            // Coarsen every axis with more than one cell, but do not let one axis run ahead
            // of the others by more than a factor 2 (keeps aggregates near-isotropic).
            let max_n = *n.iter().max().unwrap();
            let mut coarsened = [false; 3];
            for a in 0..3 {
                coarsened[a] = n[a] > 1 && 2 * n[a] > max_n;
            }
            if !coarsened.iter().any(|&c| c) {
                break;
            }
            let mut nc = n;
            for a in 0..3 {
                if coarsened[a] {
                    nc[a] = n[a].div_ceil(2);
                }
            }
            cell *= 2.0;
            let grid = Grid::new(nc, cell, fine.origin, fine.periodic, 1);
            levels.push(Level { op: Stencil7::zeros(&grid), x: grid.zeros(), b: grid.zeros(), grid, coarsened });
            n = nc;
        }
        Multigrid { params, levels }
    }

    /// Number of levels including the fine one.
    pub fn depth(&self) -> usize {
        self.levels.len() + 1
    }

    /// Recomputes the coarse operators from the fine operator (whose `inv_diag` the caller
    /// keeps current, see [`Stencil7::finish`]).
    pub fn setup(&mut self, fine_grid: &Grid, fine_op: &Stencil7) {
        let scale = self.params.coarse_face_scale;
        for l in 0..self.levels.len() {
            let (finer, rest) = self.levels.split_at_mut(l);
            let level = &mut rest[0];
            let (fg, fop) = if l == 0 { (fine_grid, fine_op) } else { (&finer[l - 1].grid, &finer[l - 1].op) };
            galerkin(fg, fop, &level.grid, level.coarsened, scale, &mut level.op);
            level.op.finish(&level.grid);
        }
    }

    /// Like [`Multigrid::setup`] when only the fine operator's `diag` changed: recomputes the
    /// coarse diagonals (sums of their children's) and inverse diagonals.
    pub fn setup_diagonal(&mut self, fine_grid: &Grid, fine_op: &Stencil7) {
        for l in 0..self.levels.len() {
            let (finer, rest) = self.levels.split_at_mut(l);
            let level = &mut rest[0];
            let (fg, fop) = if l == 0 { (fine_grid, fine_op) } else { (&finer[l - 1].grid, &finer[l - 1].op) };
            let (cg, coarsened) = (&level.grid, level.coarsened);
            let nf = fg.n;
            cg.clone().par_planes_mut32(&mut level.op.diag, |kc, plane| {
                let p0 = cg.plane_start(kc);
                for jc in 0..cg.n[1] {
                    for ic in 0..cg.n[0] {
                        let mut d = 0.0f64;
                        for k in children(kc, coarsened[2], nf[2]) {
                            for j in children(jc, coarsened[1], nf[1]) {
                                for i in children(ic, coarsened[0], nf[0]) {
                                    d += fop.diag[fg.idx(i, j, k)] as f64;
                                }
                            }
                        }
                        plane[cg.idx(ic, jc, kc) - p0] = d as f32;
                    }
                }
            });
            level.op.finish(&level.grid);
        }
    }

    /// Applies one V-cycle to `r` with a zero initial guess: `z ≈ A⁻¹ r`.
    pub fn precondition(&mut self, fine_grid: &Grid, fine_op: &Stencil7, comm: &dyn Communicator, r: &[f64], z: &mut [f64]) {
        self.precondition_dot(fine_grid, fine_op, comm, r, z);
    }

    /// [`Multigrid::precondition`], also returning the local Σ r·z (computed in the last pass).
    pub fn precondition_dot(&mut self, fine_grid: &Grid, fine_op: &Stencil7, comm: &dyn Communicator, r: &[f64], z: &mut [f64]) -> f64 {
        let p = self.params.clone();
        if self.levels.is_empty() {
            smooth_from_zero(fine_op, fine_grid, comm, z, r, 2 * p.coarsest_sweeps, None);
            return fine_grid.dot(r, z);
        }
        // Down the V: smooth, and restrict the residual in the same pass.
        {
            let c = &mut self.levels[0];
            smooth_from_zero(fine_op, fine_grid, comm, z, r, p.fine_sweeps.unwrap_or(p.pre_sweeps), Some((&c.grid, c.coarsened, &mut c.b)));
        }
        let last = self.levels.len() - 1;
        for l in 0..last {
            let (a, b) = self.levels.split_at_mut(l + 1);
            let (this, next) = (&mut a[l], &mut b[0]);
            smooth_from_zero(
                &this.op,
                &this.grid,
                comm,
                &mut this.x,
                &this.b,
                p.pre_sweeps,
                Some((&next.grid, next.coarsened, &mut next.b)),
            );
        }
        // Coarsest level: a fixed number of sweeps.
        {
            let c = &mut self.levels[last];
            smooth_from_zero(&c.op, &c.grid, comm, &mut c.x, &c.b, 2 * p.coarsest_sweeps, None);
        }
        // Up the V: prolong the correction inside the first post-smoothing pass.
        for l in (0..last).rev() {
            let (a, b) = self.levels.split_at_mut(l + 1);
            let (this, next) = (&mut a[l], &b[0]);
            smooth_after_prolongation(
                &this.op,
                &this.grid,
                comm,
                &mut this.x,
                &this.b,
                p.post_sweeps,
                (&next.grid, next.coarsened, &next.x),
                None,
            );
        }
        let c = &self.levels[0];
        let sweeps = p.fine_sweeps.unwrap_or(p.post_sweeps);
        if sweeps == 0 {
            smooth_after_prolongation(fine_op, fine_grid, comm, z, r, 0, (&c.grid, c.coarsened, &c.x), None);
            return fine_grid.dot(r, z);
        }
        let mut parts = vec![0.0; fine_grid.n[2]];
        let parts_ptr = SharedMut(parts.as_mut_ptr());
        let zp = SharedMut(z.as_mut_ptr());
        let dot = move |k: usize| {
            let mut sum = 0.0;
            for j in 0..fine_grid.n[1] {
                let row = fine_grid.row(j, k);
                // SAFETY: plane k of z is final and no longer written; parts[k] is ours.
                let zr = unsafe { std::slice::from_raw_parts(zp.at(row.start) as *const f64, row.len()) };
                sum += dot_row(&r[row], zr);
            }
            unsafe { *parts_ptr.at(k) = sum };
        };
        smooth_after_prolongation(fine_op, fine_grid, comm, z, r, sweeps, (&c.grid, c.coarsened, &c.x), Some(&dot));
        parts.iter().sum()
    }
}

/// `sweeps` red–black sweeps (red first) from a zero guess; with `restrict_to`, the last
/// sweep also writes the restricted residual into the coarse right-hand side.
fn smooth_from_zero(
    op: &Stencil7,
    grid: &Grid,
    comm: &dyn Communicator,
    x: &mut [f64],
    b: &[f64],
    sweeps: usize,
    restrict_to: Option<(&Grid, [bool; 3], &mut [f64])>,
) {
    let proper = colouring_is_proper(grid);
    if !proper {
        x.iter_mut().for_each(|v| *v = 0.0);
    }
    match restrict_to {
        None => {
            for s in 0..sweeps {
                sweep(op, grid, comm, x, b, SweepOptions { first: s % 2, from_zero: s == 0 && proper, ..Default::default() });
            }
        }
        Some((cg, coarsened, bc)) => {
            if sweeps == 0 {
                x.iter_mut().for_each(|v| *v = 0.0);
                restrict_residual(grid, op, x, b, cg, coarsened, bc);
                return;
            }
            for s in 0..sweeps - 1 {
                sweep(op, grid, comm, x, b, SweepOptions { first: 0, from_zero: s == 0 && proper, ..Default::default() });
            }
            let xp = SharedMut(x.as_mut_ptr());
            let bcp = SharedMut(bc.as_mut_ptr());
            let hook = move |k: usize| unsafe { restrict_plane(grid, op, xp, b, k, cg, coarsened, bcp) };
            sweep(op, grid, comm, x, b, SweepOptions { first: 0, from_zero: sweeps == 1 && proper, before: None, after: Some(&hook) });
        }
    }
}

/// Adds the coarse correction and applies `sweeps` red–black sweeps (black first); the
/// prolongation is done plane by plane inside the first sweep.
/// With `last_hook`, it runs as the `after` hook of the last sweep.
#[allow(clippy::too_many_arguments)]
fn smooth_after_prolongation(
    op: &Stencil7,
    grid: &Grid,
    comm: &dyn Communicator,
    x: &mut [f64],
    b: &[f64],
    sweeps: usize,
    from: (&Grid, [bool; 3], &[f64]),
    last_hook: Option<PlaneHook>,
) {
    let (cg, coarsened, xc) = from;
    if sweeps == 0 {
        prolong_add(cg, coarsened, xc, grid, x);
        comm.exchange_halos(grid, x);
        return;
    }
    let xp = SharedMut(x.as_mut_ptr());
    let hook = move |k: usize| unsafe { prolong_plane(cg, coarsened, xc, grid, xp, k) };
    let after = |s: usize| if s + 1 == sweeps { last_hook } else { None };
    sweep(op, grid, comm, x, b, SweepOptions { first: 1, from_zero: false, before: Some(&hook), after: after(0) });
    for s in 1..sweeps {
        sweep(op, grid, comm, x, b, SweepOptions { first: 1, after: after(s), ..Default::default() });
    }
}

/// The fine cells (along one axis) that form coarse cell `c`.
#[inline]
fn children(c: usize, coarsened: bool, n_fine: usize) -> std::ops::Range<usize> {
    if coarsened {
        2 * c..(2 * c + 2).min(n_fine)
    } else {
        c..c + 1
    }
}

/// The fine face index (along one axis) that coincides with coarse face `c`.
#[inline]
fn fine_face(c: usize, coarsened: bool, n_fine: usize) -> usize {
    if coarsened {
        (2 * c).min(n_fine)
    } else {
        c
    }
}

/// Coarse operator: diagonal = Σ children's d, face = scale · Σ fine faces on it.
fn galerkin(fg: &Grid, fop: &Stencil7, cg: &Grid, coarsened: [bool; 3], scale: f64, cop: &mut Stencil7) {
    let sc = |a: usize| if coarsened[a] { scale as f32 } else { 1.0 };
    let (sx, sy, sz) = (sc(0), sc(1), sc(2));
    let (nf, nc) = (fg.n, cg.n);
    let ptr = [
        SharedMut32(cop.diag.as_mut_ptr()),
        SharedMut32(cop.cx.as_mut_ptr()),
        SharedMut32(cop.cy.as_mut_ptr()),
        SharedMut32(cop.cz.as_mut_ptr()),
    ];
    // Adds fine row `f` (cells along x) into coarse row `out`, pairing children along x.
    let add_cells = |out: &mut [f32], f: &[f32]| {
        if coarsened[0] {
            for (i, v) in f.iter().enumerate() {
                out[i / 2] += v;
            }
        } else {
            for (o, v) in out.iter_mut().zip(f) {
                *o += v;
            }
        }
    };
    // Planes K = 0..=nz_c: the extra plane holds the top boundary z-faces.
    (0..=nc[2]).into_par_iter().for_each(|kc| {
        for jc in 0..=nc[1] {
            let crow = cg.idx(0, jc, kc);
            // SAFETY: each coarse plane kc is written by exactly one task; rows lie in the grid.
            let row = |p: SharedMut32, len: usize| unsafe { std::slice::from_raw_parts_mut(p.at(crow), len) };
            if jc < nc[1] && kc < nc[2] {
                let d = row(ptr[0], nc[0]);
                d.iter_mut().for_each(|v| *v = 0.0);
                let x = row(ptr[1], nc[0] + 1);
                x.iter_mut().for_each(|v| *v = 0.0);
                for k in children(kc, coarsened[2], nf[2]) {
                    for j in children(jc, coarsened[1], nf[1]) {
                        let s = fg.idx(0, j, k);
                        add_cells(d, &fop.diag[s..s + nf[0]]);
                        let f = &fop.cx[s..s + nf[0] + 1];
                        for (ic, v) in x.iter_mut().enumerate() {
                            *v += f[fine_face(ic, coarsened[0], nf[0])];
                        }
                    }
                }
                x.iter_mut().for_each(|v| *v *= sx);
            }
            if kc < nc[2] {
                let y = row(ptr[2], nc[0]);
                y.iter_mut().for_each(|v| *v = 0.0);
                if jc <= nc[1] {
                    let j = fine_face(jc, coarsened[1], nf[1]);
                    for k in children(kc, coarsened[2], nf[2]) {
                        let s = fg.idx(0, j, k);
                        add_cells(y, &fop.cy[s..s + nf[0]]);
                    }
                }
                y.iter_mut().for_each(|v| *v *= sy);
            }
            if jc < nc[1] {
                let z = row(ptr[3], nc[0]);
                z.iter_mut().for_each(|v| *v = 0.0);
                let k = fine_face(kc, coarsened[2], nf[2]);
                for j in children(jc, coarsened[1], nf[1]) {
                    let s = fg.idx(0, j, k);
                    add_cells(z, &fop.cz[s..s + nf[0]]);
                }
                z.iter_mut().for_each(|v| *v *= sz);
            }
        }
    });
}

/// `b_c = R (b_f − A_f x_f)`: fine residuals summed into their coarse parent.
fn restrict_residual(fg: &Grid, fop: &Stencil7, x: &[f64], b: &[f64], cg: &Grid, coarsened: [bool; 3], bc: &mut [f64]) {
    let [_, sy, sz] = fg.stride();
    cg.par_planes_mut(bc, |kc, plane| {
        let p0 = cg.plane_start(kc);
        for jc in 0..cg.n[1] {
            for c in cg.row(jc, kc) {
                plane[c - p0] = 0.0;
            }
        }
        let nx = fg.n[0];
        for k in children(kc, coarsened[2], fg.n[2]) {
            for j in 0..fg.n[1] {
                let jc = if coarsened[1] { j / 2 } else { j };
                let s = fg.idx(0, j, k);
                let rc = fop.row(s, nx, sy, sz);
                let rx = RowX::new(x, s, nx, sy, sz);
                let bb = &b[s..s + nx];
                let crow = cg.idx(0, jc, kc) - p0;
                if coarsened[0] {
                    let out = &mut plane[crow..crow + nx.div_ceil(2)];
                    let mut start = 0;
                    let mut tmp = [0.0f64; 64];
                    while start < nx {
                        let m = 64.min(nx - start);
                        for q in 0..m {
                            tmp[q] = bb[start + q] - rc.apply(&rx, start + q);
                        }
                        for q in 0..m {
                            out[(start + q) / 2] += tmp[q];
                        }
                        start += m;
                    }
                } else {
                    let out = &mut plane[crow..crow + nx];
                    for i in 0..nx {
                        out[i] += bb[i] - rc.apply(&rx, i);
                    }
                }
            }
        }
    });
}

/// The residual of fine plane `k`, summed into its coarse parents (the coarse plane is
/// zeroed by its first child plane).
///
/// # Safety
/// Planes k − 1..=k + 1 of `x` are final and not written meanwhile; the coarse plane of k
/// is touched by no other thread.
#[allow(clippy::too_many_arguments)]
unsafe fn restrict_plane(fg: &Grid, fop: &Stencil7, x: SharedMut, b: &[f64], k: usize, cg: &Grid, coarsened: [bool; 3], bc: SharedMut) {
    let [nx, ny, _] = fg.n;
    let [_, sy, sz] = fg.stride();
    let kc = if coarsened[2] { k / 2 } else { k };
    if !coarsened[2] || k % 2 == 0 {
        for jc in 0..cg.n[1] {
            let s = cg.idx(0, jc, kc);
            std::slice::from_raw_parts_mut(bc.at(s), cg.n[0]).iter_mut().for_each(|v| *v = 0.0);
        }
    }
    let mut tmp = [0.0f64; 64];
    for j in 0..ny {
        let jc = if coarsened[1] { j / 2 } else { j };
        let s = fg.idx(0, j, k);
        let rc = fop.row(s, nx, sy, sz);
        let rx = RowX::from_raw(x.at(0) as *const f64, s, nx, sy, sz);
        let bb = &b[s..s + nx];
        let out = std::slice::from_raw_parts_mut(bc.at(cg.idx(0, jc, kc)), cg.n[0]);
        let mut start = 0;
        while start < nx {
            let m = 64.min(nx - start);
            for q in 0..m {
                tmp[q] = bb[start + q] - rc.apply(&rx, start + q);
            }
            if coarsened[0] {
                for q in 0..m {
                    out[(start + q) / 2] += tmp[q];
                }
            } else {
                for q in 0..m {
                    out[start + q] += tmp[q];
                }
            }
            start += m;
        }
    }
}

/// `x_f += P x_c` on fine plane `k`, then its periodic halos.
///
/// # Safety
/// Plane k of `xf` is touched by no other thread meanwhile.
unsafe fn prolong_plane(cg: &Grid, coarsened: [bool; 3], xc: &[f64], fg: &Grid, xf: SharedMut, k: usize) {
    let kc = if coarsened[2] { k / 2 } else { k };
    for j in 0..fg.n[1] {
        let jc = if coarsened[1] { j / 2 } else { j };
        let crow = &xc[cg.idx(0, jc, kc)..cg.idx(0, jc, kc) + cg.n[0]];
        let row = std::slice::from_raw_parts_mut(xf.at(fg.idx(0, j, k)), fg.n[0]);
        if coarsened[0] {
            for (i, v) in row.iter_mut().enumerate() {
                *v += crow[i / 2];
            }
        } else {
            for (v, c) in row.iter_mut().zip(crow) {
                *v += c;
            }
        }
    }
    if fg.periodic[0] || fg.periodic[1] {
        refresh_plane_halos(fg, xf, k);
    }
}

/// `x_f += P x_c`: every fine cell receives its parent's correction.
fn prolong_add(cg: &Grid, coarsened: [bool; 3], xc: &[f64], fg: &Grid, xf: &mut [f64]) {
    fg.par_planes_mut(xf, |k, plane| {
        let p0 = fg.plane_start(k);
        let kc = if coarsened[2] { k / 2 } else { k };
        for j in 0..fg.n[1] {
            let jc = if coarsened[1] { j / 2 } else { j };
            let crow = cg.idx(0, jc, kc);
            for (i, c) in fg.row(j, k).enumerate() {
                let ic = if coarsened[0] { i / 2 } else { i };
                plane[c - p0] += xc[crow + ic];
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::comm::Serial;

    /// The fused sweeps (zero guess, restriction and prolongation inside the pass) must give
    /// exactly the unfused results, for any thread count and slab split.
    #[test]
    fn fused_hooks_match_separate_passes() {
        for (n, periodic) in [([9usize, 7, 13], [false; 3]), ([8, 6, 10], [true, true, true]), ([12, 1, 9], [false, true, false])] {
            let fg = Grid::new(n, 1.0, [0.0; 3], periodic, 1);
            let mut op = Stencil7::zeros(&fg);
            for k in 0..n[2] {
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        let c = fg.idx(i, j, k);
                        op.diag[c] = 0.3 + 0.01 * ((i * 7 + j * 3 + k) % 5) as f32;
                        if i > 0 || periodic[0] {
                            op.cx[c] = 1.0 + 0.1 * (k % 3) as f32;
                        }
                        if (j > 0 || periodic[1]) && n[1] > 1 {
                            op.cy[c] = 0.7;
                        }
                        if k > 0 || periodic[2] {
                            op.cz[c] = 1.3 + 0.05 * (i % 4) as f32;
                        }
                    }
                }
            }
            for k in 0..n[2] {
                for j in 0..n[1] {
                    if periodic[0] {
                        op.cx[fg.idx(n[0], j, k)] = op.cx[fg.idx(0, j, k)];
                    }
                }
                for i in 0..n[0] {
                    if periodic[1] && n[1] > 1 {
                        op.cy[fg.idx(i, n[1], k)] = op.cy[fg.idx(i, 0, k)];
                    }
                }
            }
            for j in 0..n[1] {
                for i in 0..n[0] {
                    if periodic[2] {
                        op.cz[fg.idx(i, j, n[2])] = op.cz[fg.idx(i, j, 0)];
                    }
                }
            }
            op.finish(&fg);
            let mut b = fg.zeros();
            for (q, v) in b.iter_mut().enumerate() {
                *v = ((q * 31) % 17) as f64 - 8.0;
            }
            let coarsened = [n[0] > 1, n[1] > 1, n[2] > 1];
            let nc = [n[0].div_ceil(2), if n[1] > 1 { n[1].div_ceil(2) } else { 1 }, n[2].div_ceil(2)];
            let cg = Grid::new(nc, 2.0, [0.0; 3], periodic, 1);
            let mut xc = cg.zeros();
            for (q, v) in xc.iter_mut().enumerate() {
                *v = ((q * 13) % 7) as f64 * 0.1;
            }
            // reference: memset, plain sweeps, separate restriction; separate prolongation
            let reference = || {
                let mut x = fg.zeros();
                sweep(&op, &fg, &Serial, &mut x, &b, SweepOptions::default());
                sweep(&op, &fg, &Serial, &mut x, &b, SweepOptions::default());
                let mut bc = cg.zeros();
                restrict_residual(&fg, &op, &x, &b, &cg, coarsened, &mut bc);
                let mut y = x.clone();
                prolong_add(&cg, coarsened, &xc, &fg, &mut y);
                Serial.exchange_halos(&fg, &mut y);
                sweep(&op, &fg, &Serial, &mut y, &b, SweepOptions { first: 1, ..Default::default() });
                (x, bc, y)
            };
            let (x_ref, bc_ref, y_ref) = reference();
            for threads in [1, 2, 5] {
                rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| {
                    let mut x = fg.filled(123.0); // stale values: must not matter
                    Serial.exchange_halos(&fg, &mut x);
                    let mut bc = cg.filled(-7.0);
                    smooth_from_zero(&op, &fg, &Serial, &mut x, &b, 2, Some((&cg, coarsened, &mut bc)));
                    for k in 0..n[2] {
                        for j in 0..n[1] {
                            for c in fg.row(j, k) {
                                assert_eq!(x[c].to_bits(), x_ref[c].to_bits(), "{n:?} threads {threads}");
                            }
                        }
                    }
                    for k in 0..nc[2] {
                        for j in 0..nc[1] {
                            for c in cg.row(j, k) {
                                assert_eq!(bc[c].to_bits(), bc_ref[c].to_bits(), "{n:?} threads {threads}");
                            }
                        }
                    }
                    let mut y = x.clone();
                    smooth_after_prolongation(&op, &fg, &Serial, &mut y, &b, 1, (&cg, coarsened, &xc), None);
                    for k in 0..n[2] {
                        for j in 0..n[1] {
                            for c in fg.row(j, k) {
                                assert_eq!(y[c].to_bits(), y_ref[c].to_bits(), "{n:?} threads {threads}");
                            }
                        }
                    }
                });
            }
        }
    }
}
