//! Bounded algebraic advection of a volume fraction: flux-corrected transport in the form
//! of OpenFOAM's MULES (multidimensional universal limiter for explicit solution), with
//! the interface-compression flux of interFoam, sub-cycled so that each sub-step keeps the
//! cell Courant number below 0.5 — so the scheme stays bounded at any step Courant number
//! (the paper's use for the fast vapour, §2.1).
//!
//! Per sub-step Δτ, with face fluxes φ and the interface normal n̂_f at the face:
//!
//! ```text
//!   F_L = φ α_upwind                                   (bounded low order)
//!   F_H = φ α_f + c |φ| (n̂_f·ŝ_f) α_f (1 − α_f)       (van Leer α_f, compression c)
//!   F   = F_L + λ_f (F_H − F_L)                        (Zalesak's limiter λ_f ∈ [0, 1])
//!   α  ← α − Δτ/V Σ_f F
//! ```
//!
//! λ_f keeps every cell between the local extrema of the old solution and inside the bounds
//! given by the caller ([0, 1] for one phase; [0, 1 − α_metal] for the vapour of a
//! three-phase mixture).
//!
//! **Only the rows where the phase is.** A cell that holds none of the phase, among face
//! neighbours that hold none, takes none in a sub-step: its upwind fluxes carry zero, and a
//! face between two empty cells has no antidiffusive part. So each sub-step works on the
//! rows of cells along x, (j, k), that hold some of the phase (or a source) and their four
//! neighbour rows; the others keep their zeros. For the vapour of a keyhole that leaves out
//! the plate beside and below the keyhole, and the result is the same as over the whole
//! domain (unit test `rows_without_the_phase_are_left_out_exactly`).
//!
//! **Semi-implicit MULES** ([`Mules::step_implicit`], OpenFOAM's `MULESCorr`; the
//! "implicit MULES" of DESIGN.md for the vapour). Instead of ⌈Co/0.5⌉ explicit sub-steps,
//! one step of any Courant number in two parts:
//!
//! ```text
//!   (α_P − α⁰) V/Δt + Σ_out φ α_P − Σ_in φ α_P,upwind = S V      (implicit upwind predictor)
//!   α = α_P − Δt/V Σ_f λ_f (F_H(α_P) − F_L(α_P))                (one limited correction)
//! ```
//!
//! The predictor is an M-matrix (diagonal 1 + Δt/V Σ_out φ), solved by Gauss–Seidel sweeps
//! in alternating order; its fluxes are then re-applied explicitly from α⁰, so the volume is
//! conserved to rounding whatever the sweeps left. Zalesak's limiter over the whole step
//! keeps the correction within the predictor's local extrema at any Courant number.

use crate::grid::{Grid, SharedMut};
use rayon::prelude::*;

/// Interface-compression coefficient c (interFoam's cAlpha).
pub const COMPRESSION: f64 = 1.0;
/// Largest Courant number of a sub-step.
const SUB_COURANT: f64 = 0.5;

/// Scratch space of the MULES step.
pub struct Mules {
    low: Vec<f64>,
    anti: [Vec<f64>; 3],
    r_plus: Vec<f64>,
    r_minus: Vec<f64>,
    /// Every sub-step over every row (false: only the rows that hold the phase and their
    /// neighbours; the same result, for tests and benchmarks to compare).
    pub whole_domain: bool,
    /// Row-sub-steps worked and skipped since [`Mules::new`] (the saving, for reports).
    pub rows_worked: usize,
    pub rows_skipped: usize,
    rows: Rows,
    /// The implicit step's start values α⁰ + Δt S (its right-hand side).
    start: Vec<f64>,
    /// Gauss–Seidel sweeps of the implicit predictor since [`Mules::new`].
    pub predictor_sweeps: usize,
    /// Sub-cycle only the fast cells, whose step Courant number Σ_out φΔt/V is above 0.5,
    /// and the source cells ([`Mules::step`]); false:
    /// every row with the phase takes every sub-step (the scheme before 2026-12-22).
    pub local_sub_cycles: bool,
    /// Cell sub-steps taken by the fast cells of the local sub-cycles (cells × sub-steps).
    pub fast_cell_steps: usize,
    /// The fast cells' face volumes over a step, m³ (read on their faces only).
    fast_volumes: [Vec<f64>; 3],
    local: LocalScratch,
    /// A fast sub-step's cell results (α_low, R⁺, R⁻, outflow m³; then α), reused.
    fast_updates: Vec<(f64, f64, f64, f64)>,
    fast_values: Vec<f64>,
}

/// Buffers of [`Mules::step`]'s local sub-cycles.
#[derive(Default)]
struct LocalScratch {
    /// The fast cells, in index order, and whether each cell is one.
    fast: Vec<usize>,
    is_fast: Vec<bool>,
    /// Their faces: (axis, face index, face position).
    faces: Vec<(usize, usize, [usize; 3])>,
}

/// Largest change of a cell in the last Gauss–Seidel sweep of the implicit predictor at
/// which it counts as solved (the fluxes are re-applied from α⁰ after, so the volume is
/// conserved exactly; this bounds how far α_P may sit from its cap or from 0).
const PREDICTOR_TOLERANCE: f64 = 1e-12;
/// Most sweeps of the implicit predictor.
const PREDICTOR_SWEEPS: usize = 200;

/// The rows of cells along x, (j, k), that a sub-step works on.
struct Rows {
    ny: usize,
    nz: usize,
    /// Whether row (j, k) holds some of the phase or a source, at j + ny k.
    held: Vec<bool>,
    /// Whether it or one of its four neighbour rows does: its cells are updated.
    cells: Vec<bool>,
}

impl Rows {
    /// Whether the cells of row (j, k) are worked on.
    #[inline]
    fn cell(&self, j: usize, k: usize) -> bool {
        self.cells[j + self.ny * k]
    }

    /// Whether the faces stored at row (j, k) (its x-faces, and the low y- and z-faces of
    /// its cells; j ≤ ny, k ≤ nz) are needed: they bound a worked cell.
    #[inline]
    fn faces(&self, j: usize, k: usize) -> bool {
        let (ny, nz) = (self.ny, self.nz);
        (j < ny && k < nz && self.cell(j, k)) || (j >= 1 && k < nz && self.cell(j - 1, k)) || (k >= 1 && j < ny && self.cell(j, k - 1))
    }

    /// Whether any cell of plane k is worked on.
    fn plane(&self, k: usize) -> bool {
        self.cells[self.ny * k..self.ny * (k + 1)].iter().any(|&w| w)
    }
}

impl Mules {
    pub fn new(grid: &Grid) -> Self {
        Mules {
            low: grid.zeros(),
            anti: [grid.zeros(), grid.zeros(), grid.zeros()],
            r_plus: grid.zeros(),
            r_minus: grid.zeros(),
            whole_domain: false,
            rows_worked: 0,
            rows_skipped: 0,
            rows: Rows {
                ny: grid.n[1],
                nz: grid.n[2],
                held: vec![false; grid.n[1] * grid.n[2]],
                cells: vec![false; grid.n[1] * grid.n[2]],
            },
            start: grid.zeros(),
            predictor_sweeps: 0,
            local_sub_cycles: true,
            fast_cell_steps: 0,
            fast_volumes: [grid.zeros(), grid.zeros(), grid.zeros()],
            local: LocalScratch::default(),
            fast_updates: Vec::new(),
            fast_values: Vec::new(),
        }
    }

    /// Marks the rows a sub-step must work on: those holding some of the phase or a source
    /// cell, and their four neighbour rows (every row with a periodic z axis or with
    /// `whole_domain`). Returns the first and last plane with a row worked on (None: no
    /// phase and no source, so nothing moves).
    fn mark_rows(&mut self, grid: &Grid, alpha: &[f64], sources: &[(usize, f64, f64)]) -> Option<(usize, usize)> {
        self.mark_rows_with(grid, alpha, sources, &[])
    }

    /// [`Mules::mark_rows`], with the rows of the cells `also` held too.
    fn mark_rows_with(&mut self, grid: &Grid, alpha: &[f64], sources: &[(usize, f64, f64)], also: &[usize]) -> Option<(usize, usize)> {
        let [_, ny, nz] = grid.n;
        let rows = &mut self.rows;
        if self.whole_domain || grid.periodic[2] {
            rows.cells.iter_mut().for_each(|w| *w = true);
            return Some((0, nz - 1));
        }
        rows.held.par_chunks_mut(ny).enumerate().for_each(|(k, plane)| {
            for (j, held) in plane.iter_mut().enumerate() {
                *held = alpha[grid.row(j, k)].iter().any(|&a| a != 0.0);
            }
        });
        for c in sources.iter().map(|s| s.0).chain(also.iter().copied()) {
            let [_, j, k] = grid.position(c);
            rows.held[j + ny * k] = true;
        }
        let periodic_y = grid.periodic[1] && ny > 1;
        let held = &rows.held;
        let at = |j: usize, k: usize| held[j + ny * k];
        rows.cells.par_chunks_mut(ny).enumerate().for_each(|(k, plane)| {
            for (j, work) in plane.iter_mut().enumerate() {
                let below = j >= 1 && at(j - 1, k) || periodic_y && j == 0 && at(ny - 1, k);
                let above = j + 1 < ny && at(j + 1, k) || periodic_y && j + 1 == ny && at(0, k);
                *work = at(j, k) || below || above || (k >= 1 && at(j, k - 1)) || (k + 1 < nz && at(j, k + 1));
            }
        });
        let first = (0..nz).find(|&k| rows.plane(k))?;
        let last = (0..nz).rev().find(|&k| rows.plane(k))?;
        Some((first, last))
    }

    /// Advances `alpha` by `dt` (s) with face fluxes `flux` (m³/s); `upper` gives the upper
    /// bound of each cell (None: 1). Open (outflow) boundary faces let the phase out upwind
    /// and let only ambient gas in.
    /// With `face_volumes`, the phase volume through each face during the step is written
    /// there (m³, positive along +axis; the bounding's last-resort transfers are not in it).
    pub fn step(
        &mut self,
        grid: &Grid,
        alpha: &mut [f64],
        flux: &[Vec<f64>; 3],
        dt: f64,
        upper: Option<&[f64]>,
        mut face_volumes: Option<&mut [Vec<f64>; 3]>,
        sources: &mut [(usize, f64, f64)],
    ) -> MulesReport {
        let co = super::isoadvector::courant(grid, flux, dt);
        let subs = ((co / SUB_COURANT).ceil() as usize).max(1);
        let tau = dt / subs as f64;
        let mut report = MulesReport { sub_steps: subs, ..Default::default() };
        if let Some(fv) = face_volumes.as_deref_mut() {
            for f in fv.iter_mut() {
                f.iter_mut().for_each(|v| *v = 0.0);
            }
        }
        // local sub-cycles (not across a periodic seam, whose twin faces have their own indices)
        if subs > 1 && self.local_sub_cycles && !(0..3).any(|a| grid.periodic[a] && grid.n[a] > 1) {
            self.step_local(grid, alpha, flux, dt, subs, upper, face_volumes, sources, &mut report);
            grid.fill_zero_gradient_halos(alpha);
            return report;
        }
        for sub in 0..subs {
            grid.fill_zero_gradient_halos(alpha);
            let Some(planes) = self.mark_rows(grid, alpha, sources) else {
                // none of the phase and no source: nothing moves (the face volumes stay 0)
                self.rows_skipped += grid.n[1] * grid.n[2];
                continue;
            };
            let worked = self.rows.cells.iter().filter(|&&w| w).count();
            self.rows_worked += worked;
            self.rows_skipped += grid.n[1] * grid.n[2] - worked;
            let (clipped, outflow) = self.sub_step(grid, alpha, flux, tau, upper, face_volumes.as_deref_mut(), planes, None, None);
            report.clipped_volume += clipped;
            report.outflow_volume += outflow;
            // volume sources (cell, rate (1/s), added so far): a share each sub-step, so that
            // what the divergent fluxes carry away is there to carry; a share that does not
            // fit under the cell's cap goes on to the neighbours with room (the next
            // sub-step's bounding, or the one below after the last)
            let mut overfull = false;
            for (c, rate, added) in sources.iter_mut() {
                let share = *rate * tau;
                alpha[*c] += share;
                *added += share;
                overfull |= alpha[*c] > upper.map_or(1.0, |u| u[*c]);
            }
            if overfull && sub + 1 == subs {
                report.clipped_volume += restore_bounds(grid, alpha, upper);
            }
        }
        grid.fill_zero_gradient_halos(alpha);
        report
    }

    /// [`Mules::step`] above sub-step Courant `SUB_COURANT`, with local sub-cycles (two-level
    /// local time stepping): the fast cells, whose outflow in the step exceeds
    /// `SUB_COURANT` of their volume (Σ_out φΔt/V > 0.5), and the source cells take the
    /// `subs` sub-steps (each of Courant ≤ 0.5) with the other cells held as they were; then
    /// the slow cells take one step of `dt`, in which their faces with fast cells carry the
    /// volumes those sub-steps moved. Each face's volume is one number for both its cells,
    /// so the phase is conserved; a slow cell's Courant number is at most 0.5, as a
    /// sub-step's. The faces between a fast and a slow cell carry the upwind flux only (no
    /// antidiffusive part), so neither side's limiter has to bound the other.
    #[allow(clippy::too_many_arguments)]
    fn step_local(
        &mut self,
        grid: &Grid,
        alpha: &mut [f64],
        flux: &[Vec<f64>; 3],
        dt: f64,
        subs: usize,
        upper: Option<&[f64]>,
        mut face_volumes: Option<&mut [Vec<f64>; 3]>,
        sources: &mut [(usize, f64, f64)],
        report: &mut MulesReport,
    ) {
        let tau = dt / subs as f64;
        let (n, s) = (grid.n, grid.stride());
        // the fast cells, in index order
        let (_, above) = super::isoadvector::cells_above(grid, flux, dt, SUB_COURANT);
        let mut scratch = std::mem::take(&mut self.local);
        let LocalScratch { fast, is_fast, faces } = &mut scratch;
        fast.clear();
        fast.extend(above);
        is_fast.clear();
        is_fast.resize(grid.len(), false);
        for &c in fast.iter() {
            is_fast[c] = true;
        }
        for &(c, _, _) in sources.iter() {
            if !is_fast[c] {
                is_fast[c] = true;
                fast.push(c);
            }
        }
        fast.sort_unstable();
        // their faces, each once: (axis, face index, face position)
        faces.clear();
        for &c in fast.iter() {
            let ijk = grid.position(c);
            for a in 0..3 {
                faces.push((a, c, ijk));
                let mut hi = ijk;
                hi[a] += 1;
                faces.push((a, c + s[a], hi));
            }
        }
        faces.sort_unstable_by_key(|&(a, f, _)| (a, f));
        faces.dedup_by_key(|&mut (a, f, _)| (a, f));
        for &(a, f, _) in faces.iter() {
            self.fast_volumes[a][f] = 0.0;
        }
        // (1) the fast cells' sub-steps
        for _ in 0..subs {
            grid.fill_zero_gradient_halos(alpha);
            report.outflow_volume += self.fast_sub_step(grid, alpha, flux, tau, upper, fast, is_fast, faces);
            for (c, rate, added) in sources.iter_mut() {
                let share = *rate * tau;
                alpha[*c] += share;
                *added += share;
            }
        }
        self.fast_cell_steps += fast.len() * subs;
        // (2) the slow cells' step
        grid.fill_zero_gradient_halos(alpha);
        match self.mark_rows_with(grid, alpha, &[], fast) {
            None => self.rows_skipped += n[1] * n[2],
            Some(planes) => {
                let worked = self.rows.cells.iter().filter(|&&w| w).count();
                self.rows_worked += worked;
                self.rows_skipped += n[1] * n[2] - worked;
                // (the fast volumes are read there, so they are lent out of self for it)
                let volumes = std::mem::take(&mut self.fast_volumes);
                let fixed = Some((is_fast.as_slice(), &volumes));
                let (clipped, outflow) = self.sub_step(grid, alpha, flux, dt, upper, face_volumes.as_deref_mut(), planes, None, fixed);
                self.fast_volumes = volumes;
                report.clipped_volume += clipped;
                report.outflow_volume += outflow;
            }
        }
        if let Some(fv) = face_volumes {
            for &(a, f, _) in faces.iter() {
                fv[a][f] += self.fast_volumes[a][f];
            }
        }
        // (a source share that did not fit under its cell's cap went on to the neighbours
        // with room in the slow cells' bounding: the source rows are worked there)
        self.local = scratch;
    }

    /// Advances `alpha` by `dt` (s) in one semi-implicit step (module doc: the implicit
    /// upwind predictor, then one correction by the limited antidiffusive fluxes), whatever
    /// the Courant number. Arguments and results as [`Mules::step`]; the sources enter the
    /// predictor whole, and `sub_steps` is 1.
    pub fn step_implicit(
        &mut self,
        grid: &Grid,
        alpha: &mut [f64],
        flux: &[Vec<f64>; 3],
        dt: f64,
        upper: Option<&[f64]>,
        mut face_volumes: Option<&mut [Vec<f64>; 3]>,
        sources: &mut [(usize, f64, f64)],
    ) -> MulesReport {
        let mut report = MulesReport { sub_steps: 1, ..Default::default() };
        if let Some(fv) = face_volumes.as_deref_mut() {
            for f in fv.iter_mut() {
                f.iter_mut().for_each(|v| *v = 0.0);
            }
        }
        // (1) the predictor's right-hand side α⁰ + Δt S, and its Gauss–Seidel solution
        let mut start = std::mem::take(&mut self.start);
        start.copy_from_slice(alpha);
        for (c, rate, added) in sources.iter_mut() {
            start[*c] += *rate * dt;
            *added += *rate * dt;
        }
        self.predictor_sweeps += implicit_upwind(grid, alpha, &start, flux, dt);
        grid.fill_zero_gradient_halos(alpha);
        // (2) the fluxes of α_P from α⁰ (exact conservation), and the limited correction
        match self.mark_rows(grid, alpha, sources) {
            None => self.rows_skipped += grid.n[1] * grid.n[2],
            Some(planes) => {
                let worked = self.rows.cells.iter().filter(|&&w| w).count();
                self.rows_worked += worked;
                self.rows_skipped += grid.n[1] * grid.n[2] - worked;
                let (clipped, outflow) = self.sub_step(grid, alpha, flux, dt, upper, face_volumes, planes, Some(&start), None);
                report.clipped_volume = clipped;
                report.outflow_volume = outflow;
            }
        }
        self.start = start;
        grid.fill_zero_gradient_halos(alpha);
        report
    }

    /// One bounded sub-step on the cells of the rows marked in `self.rows` (which lie in the
    /// z-planes `planes` = (first, last); the others hold none of the phase and take none)
    /// and their faces; returns (volume clipped, volume out through open faces), m³.
    /// Every flux is taken from `alpha`; with `start` (the implicit step's α⁰ + Δt S) the
    /// low-order update starts from it, so that `alpha` (the implicit predictor α_P) is
    /// re-taken from its own upwind fluxes before the correction; without, from `alpha`
    /// (an explicit sub-step). With `fixed` = (fast cells, their faces' volumes) the cells
    /// marked fast were advanced already ([`Mules::step`]'s local sub-cycles): they are left
    /// as they are, and their faces carry the given volumes (m³) and no correction.
    #[allow(clippy::too_many_arguments)]
    fn sub_step(
        &mut self,
        grid: &Grid,
        alpha: &mut [f64],
        flux: &[Vec<f64>; 3],
        tau: f64,
        upper: Option<&[f64]>,
        face_volumes: Option<&mut [Vec<f64>; 3]>,
        planes: (usize, usize),
        start: Option<&[f64]>,
        fixed: Option<(&[bool], &[Vec<f64>; 3])>,
    ) -> (f64, f64) {
        // the cells' planes, and the planes of their faces (a plane's low faces; the last
        // cell plane's high z-faces are in plane last + 1)
        let cell_planes = planes.0..planes.1 + 1;
        let face_planes = planes.0..planes.1 + 2;
        let rows = &self.rows;
        let n = grid.n;
        let s = grid.stride();
        let vol = grid.cell_volume();
        let alpha_ro: &[f64] = alpha;
        let fast = |c: usize| fixed.is_some_and(|(f, _)| f[c]);
        // Face fluxes: low order into `low` as the upwind update, antidiffusive part in `anti`.
        let anti = [SharedMut(self.anti[0].as_mut_ptr()), SharedMut(self.anti[1].as_mut_ptr()), SharedMut(self.anti[2].as_mut_ptr())];
        face_planes.clone().into_par_iter().for_each(|k| {
            for j in 0..=n[1] {
                if !rows.faces(j, k) {
                    continue;
                }
                for i in 0..=n[0] {
                    let ijk = [i, j, k];
                    let c = grid.idx(i, j, k);
                    for a in 0..3 {
                        let (b1, b2) = [(1, 2), (0, 2), (0, 1)][a];
                        if ijk[b1] >= n[b1] || ijk[b2] >= n[b2] {
                            continue;
                        }
                        let value =
                            if fast(c) || fast(c.wrapping_sub(s[a])) { 0.0 } else { antidiffusive_flux(grid, alpha_ro, flux, a, c, ijk) };
                        // SAFETY: face (a, c) is written by this task only.
                        unsafe { *anti[a].at(c) = value };
                    }
                }
            }
        });
        // Low-order update and Zalesak's bounds.
        let low = SharedMut(self.low.as_mut_ptr());
        let (rp, rm) = (SharedMut(self.r_plus.as_mut_ptr()), SharedMut(self.r_minus.as_mut_ptr()));
        let this_anti = &self.anti;
        let outflow: f64 = cell_planes
            .clone()
            .into_par_iter()
            .map(|k| {
                let mut out = 0.0;
                for j in 0..n[1] {
                    if !rows.cell(j, k) {
                        continue;
                    }
                    let row = grid.row(j, k);
                    for c in row.clone() {
                        if fast(c) {
                            continue;
                        }
                        let ijk = [c - row.start, j, k];
                        let (a_low, r_plus, r_minus, o) =
                            upwind_and_bounds(grid, alpha_ro, flux, this_anti, c, ijk, tau, upper, start, fixed);
                        out += o;
                        // SAFETY: plane k is written by this task only.
                        unsafe {
                            *low.at(c) = a_low;
                            *rp.at(c) = r_plus;
                            *rm.at(c) = r_minus;
                        }
                    }
                }
                out
            })
            .sum();
        if grid.periodic.iter().any(|&p| p) {
            grid.fill_periodic_halos(&mut self.r_plus);
            grid.fill_periodic_halos(&mut self.r_minus);
        }
        // Limit the antidiffusive fluxes and apply them.
        for a in 0..3 {
            let anti = SharedMut(self.anti[a].as_mut_ptr());
            let (rp, rm) = (&self.r_plus, &self.r_minus);
            face_planes.clone().into_par_iter().for_each(|k| {
                for j in 0..=n[1] {
                    if !rows.faces(j, k) {
                        continue;
                    }
                    for i in 0..=n[0] {
                        let c = grid.idx(i, j, k);
                        // SAFETY: face (a, c) is written by this task only.
                        unsafe { *anti.at(c) = limited(*anti.at(c), c, s[a], rp, rm) };
                    }
                }
            });
        }
        if let Some(fv) = face_volumes {
            // the face volumes of this sub-step: upwind part (ambient gas only entering
            // through open faces) plus the limited antidiffusive part
            for a in 0..3 {
                let (b1, b2) = [(1, 2), (0, 2), (0, 1)][a];
                let out = SharedMut(fv[a].as_mut_ptr());
                let anti = &self.anti[a];
                face_planes.clone().into_par_iter().for_each(|k| {
                    for j in 0..=n[1] {
                        if !rows.faces(j, k) {
                            continue;
                        }
                        for i in 0..=n[0] {
                            let ijk = [i, j, k];
                            if ijk[b1] >= n[b1] || ijk[b2] >= n[b2] {
                                continue;
                            }
                            let c = grid.idx(i, j, k);
                            if fast(c) || fast(c.wrapping_sub(s[a])) {
                                continue; // (the fast cells' sub-steps summed them)
                            }
                            // SAFETY: face (a, c) of plane k is written by this task only.
                            unsafe { *out.at(c) += face_volume(grid, alpha_ro, flux, anti, a, c, ijk, tau) };
                        }
                    }
                });
            }
        }
        let a_ptr = SharedMut(alpha.as_mut_ptr());
        let (low, anti) = (&self.low, &self.anti);
        cell_planes.clone().into_par_iter().for_each(|k| {
            for j in 0..n[1] {
                if !rows.cell(j, k) {
                    continue;
                }
                for c in grid.row(j, k) {
                    if fast(c) {
                        continue;
                    }
                    let net = anti[0][c] - anti[0][c + s[0]] + anti[1][c] - anti[1][c + s[1]] + anti[2][c] - anti[2][c + s[2]];
                    // SAFETY: plane k of alpha is written by this task only; alpha is not read.
                    unsafe { *a_ptr.at(c) = low[c] + tau / vol * net };
                }
            }
        });
        // The limiter bounds the antidiffusive part; the upwind part can still overshoot a
        // cell's cap (the vapour's cap 1 − α_metal moves with the metal): pass overshoots
        // and undershoots on to the neighbours, and clip only what is left.
        (restore_bounds_in(grid, alpha, upper, cell_planes, Some(&rows.cells)), outflow)
    }

    /// One sub-step of the fast cells alone (`fast`, their faces `fast_faces` as (axis, face
    /// index, face position)): the explicit sub-step of [`Mules::sub_step`] with the other
    /// cells held as they are; the faces between a fast and a slow cell carry the upwind
    /// flux only. The faces' volumes in it are added to `self.fast_volumes` (m³). No
    /// bounding here: its transfers could take from a slow cell what that cell has already
    /// let out to the fast ones; the slow cells' step bounds both. Returns the volume out
    /// through open faces, m³.
    #[allow(clippy::too_many_arguments)]
    fn fast_sub_step(
        &mut self,
        grid: &Grid,
        alpha: &mut [f64],
        flux: &[Vec<f64>; 3],
        tau: f64,
        upper: Option<&[f64]>,
        fast: &[usize],
        is_fast: &[bool],
        fast_faces: &[(usize, usize, [usize; 3])],
    ) -> f64 {
        let s = grid.stride();
        let vol = grid.cell_volume();
        let alpha_ro: &[f64] = alpha;
        // (in parallel over the lists, each entry writing its own cell or face; chunks of at
        // least MIN_LEN, as the lists may be short)
        const MIN_LEN: usize = 512;
        let anti = [SharedMut(self.anti[0].as_mut_ptr()), SharedMut(self.anti[1].as_mut_ptr()), SharedMut(self.anti[2].as_mut_ptr())];
        fast_faces.par_iter().with_min_len(MIN_LEN).for_each(|&(a, c, ijk)| {
            let both = is_fast[c] && is_fast[c.wrapping_sub(s[a])];
            let value = if both { antidiffusive_flux(grid, alpha_ro, flux, a, c, ijk) } else { 0.0 };
            // SAFETY: each face (a, c) is listed once.
            unsafe { *anti[a].at(c) = value };
        });
        let this_anti = &self.anti;
        let mut updates = std::mem::take(&mut self.fast_updates);
        fast.par_iter()
            .with_min_len(MIN_LEN)
            .map(|&c| upwind_and_bounds(grid, alpha_ro, flux, this_anti, c, grid.position(c), tau, upper, None, None))
            .collect_into_vec(&mut updates);
        let mut outflow = 0.0;
        for (&c, &(a_low, r_plus, r_minus, o)) in fast.iter().zip(&updates) {
            outflow += o;
            self.low[c] = a_low;
            self.r_plus[c] = r_plus;
            self.r_minus[c] = r_minus;
        }
        self.fast_updates = updates;
        if grid.periodic.iter().any(|&p| p) {
            grid.fill_periodic_halos(&mut self.r_plus);
            grid.fill_periodic_halos(&mut self.r_minus);
        }
        let anti = [SharedMut(self.anti[0].as_mut_ptr()), SharedMut(self.anti[1].as_mut_ptr()), SharedMut(self.anti[2].as_mut_ptr())];
        let volumes = [
            SharedMut(self.fast_volumes[0].as_mut_ptr()),
            SharedMut(self.fast_volumes[1].as_mut_ptr()),
            SharedMut(self.fast_volumes[2].as_mut_ptr()),
        ];
        let (rp, rm) = (&self.r_plus, &self.r_minus);
        fast_faces.par_iter().with_min_len(MIN_LEN).for_each(|&(a, c, ijk)| {
            // SAFETY: each face (a, c) is listed once; the face volume reads its own face's
            // limited flux only.
            unsafe {
                let limited_flux = limited(*anti[a].at(c), c, s[a], rp, rm);
                *anti[a].at(c) = limited_flux;
                let phi = flux[a][c];
                let v = if phi == 0.0 { 0.0 } else { face_volume_with(grid, alpha_ro, phi, limited_flux, a, c, ijk, tau) };
                *volumes[a].at(c) += v;
            }
        });
        let (low, anti) = (&self.low, &self.anti);
        let mut values = std::mem::take(&mut self.fast_values);
        fast.par_iter()
            .with_min_len(MIN_LEN)
            .map(|&c| {
                let net = anti[0][c] - anti[0][c + s[0]] + anti[1][c] - anti[1][c + s[1]] + anti[2][c] - anti[2][c + s[2]];
                low[c] + tau / vol * net
            })
            .collect_into_vec(&mut values);
        for (&c, &v) in fast.iter().zip(&values) {
            alpha[c] = v;
        }
        self.fast_values = values;
        outflow
    }
}

/// MULES's antidiffusive flux through face c along axis a at position `ijk` (ijk[a] from 0
/// to n[a]), m³/s: van Leer's interpolation from the upwind side with the interface
/// compression, less the upwind flux. Zero on non-periodic boundary faces, between two
/// empty or two full cells, and where no flux crosses.
#[inline]
fn antidiffusive_flux(grid: &Grid, alpha: &[f64], flux: &[Vec<f64>; 3], a: usize, c: usize, ijk: [usize; 3]) -> f64 {
    let (n, s, h) = (grid.n, grid.stride(), grid.cell);
    let (b1, b2) = [(1, 2), (0, 2), (0, 1)][a];
    let boundary = (ijk[a] == 0 || ijk[a] == n[a]) && !grid.periodic[a];
    let phi = flux[a][c];
    // (between two cells both empty or both full the flux is upwind: no antidiffusive part,
    // no compression)
    let (l, r) = (c.wrapping_sub(s[a]), c);
    let uniform = !boundary && n[a] > 1 && {
        let (al, ar) = (alpha[l], alpha[r]);
        al == ar && (al == 0.0 || al == 1.0)
    };
    if boundary || uniform || phi == 0.0 || n[a] <= 1 {
        return 0.0;
    }
    let (al, ar) = (alpha[l], alpha[r]);
    let up = if phi > 0.0 { al } else { ar };
    // van Leer interpolation from the upwind side
    let (uu, u, d) = if phi > 0.0 { (alpha[l - s[a]], al, ar) } else { (alpha[r + s[a]], ar, al) };
    let ratio = if (d - u).abs() > 1e-300 { (u - uu) / (d - u) } else { 0.0 };
    let limiter = (ratio + ratio.abs()) / (1.0 + ratio.abs());
    let af = u + 0.5 * limiter * (d - u);
    // interface normal at the face: the α difference across it against the transverse
    // differences
    let gn = (ar - al) / h;
    let gt = |b: usize| 0.25 * (alpha[r + s[b]] - alpha[r - s[b]] + alpha[l + s[b]] - alpha[l - s[b]]) / h;
    let g2 = gn * gn + gt(b1).powi(2) + gt(b2).powi(2);
    let nf = if g2 > 1e-300 { gn / g2.sqrt() } else { 0.0 };
    let compression = COMPRESSION * phi.abs() * nf * af.clamp(0.0, 1.0) * (1.0 - af.clamp(0.0, 1.0));
    phi * af + compression - phi * up
}

/// The upwind update of cell c (at `ijk`) over `tau` (s) and Zalesak's factors for its
/// antidiffusive fluxes `anti`: (α_low, R⁺, R⁻, phase volume out through open faces m³).
/// With `start` the update starts from start[c]; with `fixed` = (fast cells, volumes) a
/// face to a fast cell carries the given volume (m³).
#[allow(clippy::too_many_arguments)]
#[inline]
fn upwind_and_bounds(
    grid: &Grid,
    alpha: &[f64],
    flux: &[Vec<f64>; 3],
    anti: &[Vec<f64>; 3],
    c: usize,
    ijk: [usize; 3],
    tau: f64,
    upper: Option<&[f64]>,
    start: Option<&[f64]>,
    fixed: Option<(&[bool], &[Vec<f64>; 3])>,
) -> (f64, f64, f64, f64) {
    let (n, s) = (grid.n, grid.stride());
    let vol = grid.cell_volume();
    let mut out = 0.0;
    let mut net_low = 0.0;
    let (mut p_plus, mut p_minus) = (0.0, 0.0);
    let (mut lo_b, mut hi_b) = (alpha[c], alpha[c]);
    for a in 0..3 {
        for (face, sign, nb) in [(c, 1.0, c.wrapping_sub(s[a])), (c + s[a], -1.0, c + s[a])] {
            // sign: +1 for the low face (positive flux enters), −1 for the high face
            let phi = flux[a][face];
            let boundary = !grid.periodic[a] && if sign > 0.0 { ijk[a] == 0 } else { ijk[a] + 1 == n[a] };
            let entering = (phi > 0.0) == (sign > 0.0);
            // through an open boundary face only ambient gas enters
            let nb_alpha = if boundary && entering { 0.0 } else { alpha[nb] };
            match fixed {
                Some((fast, volumes)) if !boundary && fast[nb] => net_low += sign * volumes[a][face] / tau,
                _ => {
                    let up = if entering { nb_alpha } else { alpha[c] };
                    net_low += sign * phi * up;
                    if boundary {
                        out -= sign * phi * up * tau;
                    }
                }
            }
            let anti_in = sign * anti[a][face];
            if anti_in > 0.0 {
                p_plus += anti_in;
            } else {
                p_minus -= anti_in;
            }
            if phi != 0.0 {
                lo_b = lo_b.min(nb_alpha);
                hi_b = hi_b.max(nb_alpha);
            }
        }
    }
    let a_low = start.map_or(alpha[c], |s0| s0[c]) + tau / vol * net_low;
    let cap = upper.map_or(1.0, |u| u[c]);
    let hi_b = hi_b.min(cap);
    let lo_b = lo_b.max(0.0);
    let q_plus = ((hi_b - a_low) * vol / tau).max(0.0);
    let q_minus = ((a_low - lo_b) * vol / tau).max(0.0);
    let r_plus = if p_plus > 0.0 { (q_plus / p_plus).min(1.0) } else { 1.0 };
    let r_minus = if p_minus > 0.0 { (q_minus / p_minus).min(1.0) } else { 1.0 };
    (a_low, r_plus, r_minus, out)
}

/// Zalesak's limit of the antidiffusive flux `f` (m³/s) through face c along the axis of
/// `stride`, with the cells' factors R⁺ (`rp`) and R⁻ (`rm`); f > 0 moves α from the low
/// cell to the high one.
#[inline]
fn limited(f: f64, c: usize, stride: usize, rp: &[f64], rm: &[f64]) -> f64 {
    if f == 0.0 {
        return 0.0;
    }
    let (l, r) = (c - stride, c);
    let lambda = if f > 0.0 { rp[r].min(rm[l]) } else { rp[l].min(rm[r]) };
    lambda * f
}

/// The phase volume through face c along axis a at `ijk` in a sub-step of `tau` (s), m³ along
/// +axis: the upwind part (ambient gas only entering through open faces) plus the limited
/// antidiffusive part `anti` (of this axis).
#[allow(clippy::too_many_arguments)]
#[inline]
fn face_volume(grid: &Grid, alpha: &[f64], flux: &[Vec<f64>; 3], anti: &[f64], a: usize, c: usize, ijk: [usize; 3], tau: f64) -> f64 {
    let phi = flux[a][c];
    if phi == 0.0 {
        return 0.0;
    }
    face_volume_with(grid, alpha, phi, anti[c], a, c, ijk, tau)
}

/// [`face_volume`] with the face's flux `phi` (m³/s, nonzero) and limited antidiffusive flux
/// `anti` (m³/s) given.
#[allow(clippy::too_many_arguments)]
#[inline]
fn face_volume_with(grid: &Grid, alpha: &[f64], phi: f64, anti: f64, a: usize, c: usize, ijk: [usize; 3], tau: f64) -> f64 {
    let (n, s) = (grid.n, grid.stride());
    let open = !grid.periodic[a] && (ijk[a] == 0 || ijk[a] == n[a]);
    let up = if phi > 0.0 {
        if open && ijk[a] == 0 {
            0.0
        } else {
            alpha[c - s[a]]
        }
    } else if open && ijk[a] == n[a] {
        0.0
    } else {
        alpha[c]
    };
    tau * (phi * up + anti)
}

/// What one MULES step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MulesReport {
    pub sub_steps: usize,
    /// Volume clipped by the last-resort bounding, m³ (positive: added).
    pub clipped_volume: f64,
    /// Phase volume out through open (outflow) boundary faces, m³.
    pub outflow_volume: f64,
}

/// Solves the implicit upwind predictor of [`Mules::step_implicit`] in place,
///
/// ```text
///   α_c (1 + Δt/V Σ_out φ) = start_c + Δt/V Σ_in φ α_upwind
/// ```
///
/// (open boundary faces let only ambient gas in, closed ones carry no flux), by
/// Gauss–Seidel sweeps over the cells, forward and backward in turn (each order carries
/// the flow along its own directions in one sweep), from `alpha` as the first guess.
/// Returns the number of sweeps: until no cell changed by more than
/// [`PREDICTOR_TOLERANCE`] in the last, at most [`PREDICTOR_SWEEPS`]. Serial, so
/// deterministic for any thread count.
pub fn implicit_upwind(grid: &Grid, alpha: &mut [f64], start: &[f64], flux: &[Vec<f64>; 3], dt: f64) -> usize {
    let n = grid.n;
    let s = grid.stride();
    let k_dt = dt / grid.cell_volume();
    // the neighbour across the low or high face of cell c along a (None: a boundary face)
    let across = |c: usize, ijk: [usize; 3], a: usize, high: bool| -> Option<usize> {
        let edge = if high { ijk[a] + 1 == n[a] } else { ijk[a] == 0 };
        match (edge, grid.periodic[a], high) {
            (false, _, true) => Some(c + s[a]),
            (false, _, false) => Some(c - s[a]),
            (true, true, true) => Some(c - (n[a] - 1) * s[a]),
            (true, true, false) => Some(c + (n[a] - 1) * s[a]),
            (true, false, _) => None,
        }
    };
    let solve = |alpha: &[f64], c: usize, ijk: [usize; 3]| -> f64 {
        let (mut inflow, mut outflow) = (0.0, 0.0);
        for a in 0..3 {
            let (lo, hi) = (flux[a][c], flux[a][c + s[a]]);
            if lo > 0.0 {
                inflow += across(c, ijk, a, false).map_or(0.0, |q| lo * alpha[q]);
            } else {
                outflow -= lo;
            }
            if hi < 0.0 {
                inflow -= across(c, ijk, a, true).map_or(0.0, |q| hi * alpha[q]);
            } else {
                outflow += hi;
            }
        }
        (start[c] + k_dt * inflow) / (1.0 + k_dt * outflow)
    };
    let mut sweeps = 0;
    loop {
        let forward = sweeps % 2 == 0;
        let order = |m: usize, len: usize| if forward { m } else { len - 1 - m };
        let mut change: f64 = 0.0;
        for kk in 0..n[2] {
            let k = order(kk, n[2]);
            for jj in 0..n[1] {
                let j = order(jj, n[1]);
                for ii in 0..n[0] {
                    let i = order(ii, n[0]);
                    let c = grid.idx(i, j, k);
                    let value = solve(alpha, c, [i, j, k]);
                    change = change.max((value - alpha[c]).abs());
                    alpha[c] = value;
                }
            }
        }
        sweeps += 1;
        if change <= PREDICTOR_TOLERANCE || sweeps >= PREDICTOR_SWEEPS {
            return sweeps;
        }
    }
}

/// Passes the excess of cells above their cap (`upper`, or 1) on to the nearest cells with
/// room, and fills cells below 0 from the nearest cells with some: the face neighbours first,
/// in proportion to the room (or the content) of each, then the next layer of cells out (a
/// search through the cells with a cap above zero, that is not through full metal), and so on,
/// up to `REACH` cells from the offending one; what remains out of bounds is clipped. A cell
/// takes at most its room and gives at most its content, so no transfer puts another cell
/// out of bounds. Returns the clipped volume, m³ (positive: added). Serial over the (few)
/// offending cells, in grid order: deterministic for any thread count.
pub fn restore_bounds(grid: &Grid, alpha: &mut [f64], upper: Option<&[f64]>) -> f64 {
    restore_bounds_in(grid, alpha, upper, 0..grid.n[2], None)
}

/// [`restore_bounds`] for a field whose cells out of bounds all lie in the z-planes
/// `planes`, and there in the rows (j, k) marked in `rows` (at j + ny k; None: every row):
/// those are searched and clipped, and so are the rows the transfers reach (whose cells
/// take at most their room, but to the rounding).
fn restore_bounds_in(grid: &Grid, alpha: &mut [f64], upper: Option<&[f64]>, planes: std::ops::Range<usize>, rows: Option<&[bool]>) -> f64 {
    const TOL: f64 = 1e-14;
    /// Cells searched from one offending cell before what is left of its excess is clipped.
    const REACH: usize = 4096;
    let n = grid.n;
    let cap = |c: usize| upper.map_or(1.0, |u| u[c]).max(0.0);
    let neighbours = |ijk: [usize; 3]| {
        let mut out = [None; 6];
        for a in 0..3 {
            if n[a] == 1 {
                continue;
            }
            for (slot, step) in [(2 * a, -1isize), (2 * a + 1, 1)] {
                let mut q = [ijk[0] as isize, ijk[1] as isize, ijk[2] as isize];
                q[a] += step;
                if q[a] < 0 || q[a] >= n[a] as isize {
                    if !grid.periodic[a] {
                        continue;
                    }
                    q[a] = q[a].rem_euclid(n[a] as isize);
                }
                let q = [q[0] as usize, q[1] as usize, q[2] as usize];
                out[slot] = Some((q, grid.idx(q[0], q[1], q[2])));
            }
        }
        out
    };
    let bad: Vec<([usize; 3], usize)> = {
        let a: &[f64] = alpha;
        planes
            .clone()
            .into_par_iter()
            .flat_map_iter(|k| {
                let mut v = Vec::new();
                for j in 0..n[1] {
                    if rows.is_some_and(|r| !r[j + n[1] * k]) {
                        continue;
                    }
                    for (i, c) in grid.row(j, k).enumerate() {
                        if a[c] > cap(c) + TOL || a[c] < -TOL {
                            v.push(([i, j, k], c));
                        }
                    }
                }
                v.into_iter()
            })
            .collect()
    };
    // the planes to clip: those given, and any a transfer reached (whose cells take at most
    // their room, but to the rounding)
    let (mut clip_first, mut clip_last) = (planes.start, planes.end);
    let mut clip_rows = rows.map(|r| r.to_vec());
    if !bad.is_empty() {
        // the offending cell that last reached a cell (the search's visited marks)
        let mut reached = vec![u32::MAX; alpha.len()];
        let (mut layer, mut next) = (Vec::new(), Vec::new());
        for (mark, (ijk, c)) in bad.into_iter().enumerate() {
            let mark = mark as u32;
            // (an earlier transfer may have filled an undershoot)
            let top = cap(c);
            let over = alpha[c] > top + TOL;
            if !over && alpha[c] >= -TOL {
                continue;
            }
            let mut left = if over { alpha[c] - top } else { -alpha[c] };
            let what_it_can = |a: f64, q: usize| if over { (cap(q) - a).max(0.0) } else { a.max(0.0) };
            reached[c] = mark;
            layer.clear();
            layer.push((ijk, c));
            let mut searched = 1;
            while left > 0.0 && !layer.is_empty() && searched < REACH {
                next.clear();
                for &(p, _) in &layer {
                    for (q_ijk, q) in neighbours(p).into_iter().flatten() {
                        if reached[q] != mark && cap(q) > 0.0 {
                            reached[q] = mark;
                            next.push((q_ijk, q));
                        }
                    }
                }
                searched += next.len();
                let room: f64 = next.iter().map(|&(_, q)| what_it_can(alpha[q], q)).sum();
                if room > 0.0 {
                    let moved = left.min(room);
                    for &(q_ijk, q) in &next {
                        let share = moved * what_it_can(alpha[q], q) / room;
                        alpha[q] += if over { share } else { -share };
                        clip_first = clip_first.min(q_ijk[2]);
                        clip_last = clip_last.max(q_ijk[2] + 1);
                        if let Some(r) = clip_rows.as_mut() {
                            r[q_ijk[1] + n[1] * q_ijk[2]] = true;
                        }
                    }
                    left -= moved;
                }
                std::mem::swap(&mut layer, &mut next);
            }
            alpha[c] = if over { top + left } else { -left };
        }
    }
    let vol = grid.cell_volume();
    grid.par_planes_mut_sum(alpha, |k, plane| {
        if !(clip_first..clip_last).contains(&k) {
            return 0.0;
        }
        let (p0, mut clipped) = (grid.plane_start(k), 0.0);
        for j in 0..n[1] {
            if clip_rows.as_ref().is_some_and(|r| !r[j + n[1] * k]) {
                continue;
            }
            for c in grid.row(j, k) {
                let bounded = plane[c - p0].clamp(0.0, cap(c));
                clipped += (bounded - plane[c - p0]) * vol;
                plane[c - p0] = bounded;
            }
        }
        clipped
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn interior_sum(g: &Grid, f: &[f64]) -> f64 {
        let mut s = 0.0;
        for k in 0..g.n[2] {
            for j in 0..g.n[1] {
                s += g.row(j, k).map(|c| f[c]).sum::<f64>();
            }
        }
        s
    }

    #[test]
    fn an_excess_travels_through_full_cells_to_the_nearest_room() {
        // a block of full cells with one overfull cell in a corner and room only in the far
        // corner: the excess is passed on through the full cells, layer by layer, none clipped
        let g = Grid::new([5, 5, 5], 1e-6, [0.0; 3], [false; 3], 2);
        let mut alpha = g.filled(1.0);
        let (over, room) = (g.idx(0, 0, 0), g.idx(4, 4, 4));
        alpha[over] = 1.2;
        alpha[room] = 0.5;
        let before = interior_sum(&g, &alpha);
        let clipped = restore_bounds(&g, &mut alpha, None);
        assert_eq!(clipped, 0.0);
        let after = interior_sum(&g, &alpha);
        assert!((after - before).abs() < 1e-12, "volume changed by {}", after - before);
        for k in 0..5 {
            for j in 0..5 {
                for c in g.row(j, k) {
                    assert!((-1e-14..=1.0 + 1e-14).contains(&alpha[c]), "cell {c}: {}", alpha[c]);
                }
            }
        }
        assert!((alpha[room] - 0.7).abs() < 1e-12, "the room took {}", alpha[room] - 0.5);
    }

    #[test]
    fn what_cannot_be_passed_on_is_clipped_and_counted() {
        // an undershoot among empty cells has nowhere to take from; an overshoot under caps
        // of zero all round has nowhere to go
        let g = Grid::new([4, 4, 4], 1e-6, [0.0; 3], [false; 3], 2);
        let mut alpha = g.zeros();
        alpha[g.idx(1, 1, 1)] = -3e-6;
        let mut cap = g.zeros();
        let c = g.idx(3, 3, 3);
        cap[c] = 0.1;
        alpha[c] = 0.15;
        let clipped = restore_bounds(&g, &mut alpha, Some(&cap));
        let vol = g.cell_volume();
        assert!((clipped - (3e-6 - 0.05) * vol).abs() < 1e-12 * vol, "clipped {clipped}");
        assert_eq!(alpha[g.idx(1, 1, 1)], 0.0);
        assert!((alpha[c] - 0.1).abs() < 1e-15);
    }

    /// The speed of [`plate_under_a_vortex`]'s vortex, m/s.
    const VORTEX_SPEED: f64 = 2.0;

    /// A 14 × 10 × 24 box of 1 µm cells (y periodic or walled) over a metal plate: the caps
    /// 1 − α_metal are 0 in planes 0–7 and 0.5 in plane 8. The face fluxes are a
    /// divergence-free vortex in the x–z plane above the plate, from a stream function on
    /// the cell corners that is zero on the walls (φ_x = ψ(k + 1) − ψ(k), φ_z = ψ(i) − ψ(i + 1),
    /// × h), and a drift along y above it (uniform if periodic, else zero at the walls).
    /// Returns (grid, caps, fluxes).
    fn plate_under_a_vortex(periodic_y: bool) -> (Grid, Vec<f64>, [Vec<f64>; 3]) {
        let (nx, ny, nz) = (14, 10, 24);
        let h = 1e-6;
        let g = Grid::new([nx, ny, nz], h, [0.0; 3], [false, periodic_y, false], 2);
        let mut upper = g.filled(1.0);
        for k in 0..9 {
            for j in 0..ny {
                for c in g.row(j, k) {
                    upper[c] = if k < 8 { 0.0 } else { 0.5 };
                }
            }
        }
        let psi = |i: usize, k: usize| {
            let (x, z) = (i as f64 / nx as f64, (k as f64 - 8.0) / (nz as f64 - 8.0));
            if k < 8 {
                0.0
            } else {
                (std::f64::consts::PI * x).sin().powi(2) * (std::f64::consts::PI * z).sin().powi(2)
            }
        };
        let speed = VORTEX_SPEED;
        let mut flux = [g.zeros(), g.zeros(), g.zeros()];
        for k in 0..=nz {
            for j in 0..=ny {
                for i in 0..=nx {
                    let c = g.idx(i, j, k);
                    if k < nz && j < ny {
                        flux[0][c] = speed * h * h * (psi(i, k + 1) - psi(i, k));
                    }
                    if i < nx && j < ny {
                        flux[2][c] = speed * h * h * (psi(i, k) - psi(i + 1, k));
                    }
                    if i < nx && (9..nz).contains(&k) {
                        let shape = if periodic_y { 1.0 } else { (std::f64::consts::PI * j as f64 / ny as f64).sin() };
                        flux[1][c] = 0.7 * speed * h * h * shape;
                    }
                }
            }
        }
        (g, upper, flux)
    }

    /// The sub-steps work only on the rows that hold the vapour (and their neighbour rows):
    /// a vapour blob swept by a vortex in x–z and a drift in y over a metal plate (cap 0 in
    /// the plate), with a source beside the plate's surface, gives the same fractions, face
    /// volumes and clipped volume as sub-steps over the whole domain, with y periodic (the
    /// blob across the seam) or walled, while the rows of the plate below and of the empty
    /// gas are skipped.
    #[test]
    fn rows_without_the_phase_are_left_out_exactly() {
        // (local sub-cycles: only across no periodic seam, so with periodic_y = false)
        for (periodic_y, implicit, local) in
            [(true, false, false), (false, false, false), (true, true, false), (false, true, false), (false, false, true)]
        {
            let (g, upper, flux) = plate_under_a_vortex(periodic_y);
            let (ny, nz) = (g.n[1], g.n[2]);
            let (h, speed) = (g.cell, VORTEX_SPEED);
            // the vapour: a blob in planes 12–15 and rows 9, 0, 1 (across the periodic seam)
            let mut alpha = g.zeros();
            for k in 12..16 {
                for j in [9, 0, 1] {
                    for (i, c) in g.row(j, k).enumerate() {
                        if (4..9).contains(&i) {
                            alpha[c] = 0.3 + 0.05 * (k - 12) as f64;
                        }
                    }
                }
            }
            let dt = 1.2 * h / speed; // several sub-steps a step
            let run = |whole: bool| {
                let mut m = Mules::new(&g);
                m.whole_domain = whole;
                m.local_sub_cycles = local;
                let mut a = alpha.clone();
                let mut faces = [g.zeros(), g.zeros(), g.zeros()];
                let mut all_faces = Vec::new();
                let mut clipped = 0.0;
                for step in 0..12 {
                    if step == 6 {
                        // the melt takes some rows over (their vapour gone): rows beside
                        // them are worked while they are not, and their faces must not keep
                        // the last sub-step's fluxes; across the periodic seam, row 0 is
                        // worked for row 9's sake alone
                        for k in 8..nz {
                            for j in [0, 1, 5, 6, 7] {
                                a[g.row(j, k)].iter_mut().for_each(|v| *v = 0.0);
                            }
                        }
                        for k in 16..19 {
                            for j in 0..ny {
                                a[g.row(j, k)].iter_mut().for_each(|v| *v = 0.0);
                            }
                        }
                    }
                    // a source in the first cell above the plate's surface
                    let mut sources = vec![(g.idx(7, 4, 9), 2e5, 0.0)];
                    let r = if implicit {
                        m.step_implicit(&g, &mut a, &flux, dt, Some(&upper), Some(&mut faces), &mut sources)
                    } else {
                        m.step(&g, &mut a, &flux, dt, Some(&upper), Some(&mut faces), &mut sources)
                    };
                    clipped += r.clipped_volume;
                    all_faces.push(faces.clone());
                }
                (a, all_faces, clipped, m.rows_skipped, m.rows_worked)
            };
            let (whole, whole_faces, whole_clipped, _, _) = run(true);
            let (part, part_faces, part_clipped, skipped, worked) = run(false);
            // (the implicit predictor spreads a trace of the phase downstream within a step,
            // so fewer rows are left empty; with local sub-cycles the rows are counted in the
            // slow cells' one step a step)
            let share = if implicit || local { 4 } else { 2 };
            assert!(skipped > worked / share, "skipped {skipped} row-sub-steps of {}", skipped + worked);
            for k in 0..nz {
                for j in 0..ny {
                    for c in g.row(j, k) {
                        let i = c - g.row(j, k).start;
                        assert!(
                            part[c] == whole[c],
                            "periodic y {periodic_y}, implicit {implicit}, cell ({i}, {j}, {k}): {} against {}",
                            part[c],
                            whole[c]
                        );
                    }
                }
            }
            for (step, (p, w)) in part_faces.iter().zip(&whole_faces).enumerate() {
                for a in 0..3 {
                    assert!(
                        p[a].iter().zip(&w[a]).all(|(x, y)| x == y),
                        "periodic y {periodic_y}, implicit {implicit}: face volumes of step {step}, axis {a}"
                    );
                }
            }
            assert_eq!(part_clipped, whole_clipped);
            // the vapour reached the plate's surface, where the plate caps it, and drifted
            // along y into rows it did not hold
            assert!((9..12).any(|k| (0..ny).any(|j| g.row(j, k).any(|c| part[c] > 1e-3))));
            assert!((0..8).all(|k| (0..ny).all(|j| g.row(j, k).all(|c| part[c] == 0.0))));
            assert!((9..nz).any(|k| g.row(4, k).any(|c| part[c] > 1e-3)), "periodic y {periodic_y}: no drift along y");
        }
    }

    /// A bar along x of `nx` cells (periodic, or open at both ends) with a uniform face
    /// flux of Courant number `co` in a step of 1 s, and a square pulse in cells 5–12.
    fn bar(nx: usize, periodic: bool, co: f64) -> (Grid, [Vec<f64>; 3], Vec<f64>) {
        let h = 1e-6;
        let g = Grid::new([nx, 1, 1], h, [0.0; 3], [periodic, true, true], 2);
        let mut flux = [g.zeros(), g.zeros(), g.zeros()];
        for i in 0..=nx {
            flux[0][g.idx(i, 0, 0)] = co * h * h * h;
        }
        let mut alpha = g.zeros();
        for i in 5..13 {
            alpha[g.idx(i, 0, 0)] = 1.0;
        }
        (g, flux, alpha)
    }

    /// The implicit upwind predictor solves α_i (1 + c) = α⁰_i + c α_{i−1}: against the
    /// recurrence itself on an open bar (nothing enters at i = 0) and, on a periodic one,
    /// against its closed form α_i = Σ_m (c/(1 + c))^m α⁰_{i−m} / (1 + c), at Courant 0.3, 3
    /// and 9.
    #[test]
    fn the_implicit_predictor_solves_the_upwind_recurrence() {
        for co in [0.3, 3.0, 9.0] {
            for periodic in [false, true] {
                let nx = 40;
                let (g, flux, start) = bar(nx, periodic, co);
                let mut alpha = start.clone();
                let sweeps = implicit_upwind(&g, &mut alpha, &start, &flux, 1.0);
                let at = |i: usize| g.idx(i % nx, 0, 0);
                let mut worst: f64 = 0.0;
                let mut previous = 0.0;
                for i in 0..nx {
                    let exact = if periodic {
                        let r = co / (1.0 + co);
                        (0..4000).map(|m| r.powi(m as i32) * start[at(i + 4000 * nx - m)]).sum::<f64>() / (1.0 + co)
                    } else {
                        (start[at(i)] + co * previous) / (1.0 + co)
                    };
                    previous = exact;
                    worst = worst.max((alpha[at(i)] - exact).abs());
                }
                assert!(worst < 1e-11, "Courant {co}, periodic {periodic}: off by {worst:e} after {sweeps} sweeps");
                assert!(sweeps < PREDICTOR_SWEEPS, "Courant {co}, periodic {periodic}: {sweeps} sweeps");
            }
        }
    }

    /// A pulse carried along a periodic bar by the semi-implicit step at Courant 0.4, 2.5 and
    /// 6 in one step each: its volume is kept to rounding, it stays within [0, 1], and its
    /// centroid moves with the flow (within 3 % of the distance; the explicit sub-steps,
    /// within 1 %); the correction keeps it sharper than the predictor alone (the spreads
    /// are printed: at Courant 2.5 and above the step is nearly as diffusive as the implicit
    /// upwind predictor, whose variance grows by Co (1 + Co) cells² a step).
    #[test]
    fn the_semi_implicit_step_carries_a_pulse_bounded_at_any_courant_number() {
        let nx = 200;
        for co in [0.4f64, 2.5, 6.0] {
            let steps = (60.0 / co).round() as usize;
            let run = |implicit: bool, correct: bool| {
                let (g, flux, mut alpha) = bar(nx, true, co);
                let mut m = Mules::new(&g);
                let mut faces = [g.zeros(), g.zeros(), g.zeros()];
                for _ in 0..steps {
                    if !implicit {
                        m.step(&g, &mut alpha, &flux, 1.0, None, Some(&mut faces), &mut []);
                    } else if correct {
                        m.step_implicit(&g, &mut alpha, &flux, 1.0, None, Some(&mut faces), &mut []);
                    } else {
                        let start = alpha.clone();
                        implicit_upwind(&g, &mut alpha, &start, &flux, 1.0);
                    }
                }
                let row: Vec<f64> = (0..nx).map(|i| alpha[g.idx(i, 0, 0)]).collect();
                let volume: f64 = row.iter().sum();
                let centroid = row.iter().enumerate().map(|(i, a)| (i as f64 + 0.5) * a).sum::<f64>() / volume;
                // the pulse's spread: its second moment about the centroid, cells²
                let spread = row.iter().enumerate().map(|(i, a)| (i as f64 + 0.5 - centroid).powi(2) * a).sum::<f64>() / volume;
                let (lo, hi) = row.iter().fold((f64::MAX, f64::MIN), |(l, h), &a| (l.min(a), h.max(a)));
                (volume, centroid, spread, lo, hi)
            };
            let travel = co * steps as f64;
            let expected = 9.0 + travel;
            for (implicit, correct, tolerance) in [(false, true, 0.01), (true, true, 0.03), (true, false, 0.03)] {
                let (volume, centroid, _, lo, hi) = run(implicit, correct);
                assert!((volume - 8.0).abs() < 1e-11, "Courant {co} ({implicit}, {correct}): volume {volume}");
                assert!(lo >= -1e-12 && hi <= 1.0 + 1e-12, "Courant {co} ({implicit}, {correct}): [{lo}, {hi}]");
                assert!(
                    (centroid - expected).abs() < tolerance * travel,
                    "Courant {co} ({implicit}, {correct}): centroid {centroid} against {expected}"
                );
            }
            let (_, _, corrected, _, _) = run(true, true);
            let (_, _, predicted, _, _) = run(true, false);
            let (_, _, explicit, _, _) = run(false, true);
            eprintln!("Courant {co}: spread (cells²) explicit {explicit:.2}, semi-implicit {corrected:.2}, predictor alone {predicted:.2} (the pulse's own 5.25)");
            let share = if co < 1.0 { 0.15 } else { 0.97 };
            assert!(corrected < share * predicted, "Courant {co}: spread {corrected} against the predictor's {predicted}");
        }
    }

    /// The semi-implicit step at Courant 4 on the vortex, drift, capped plate and source of
    /// `rows_without_the_phase_are_left_out_exactly`: the vapour volume changes by what the
    /// source adds, less what the bounding clipped, to rounding; the face volumes are the
    /// step's transport (each cell's change is the net of its faces plus its source, where
    /// nothing was passed on); every cell stays within [0, cap].
    #[test]
    fn the_semi_implicit_step_keeps_volume_and_caps_at_courant_4() {
        let (g, upper, flux) = plate_under_a_vortex(true);
        let (ny, nz) = (g.n[1], g.n[2]);
        let mut alpha = g.zeros();
        for k in 12..16 {
            for j in 0..4 {
                for (i, c) in g.row(j, k).enumerate() {
                    if (4..9).contains(&i) {
                        alpha[c] = 0.6;
                    }
                }
            }
        }
        let mut m = Mules::new(&g);
        let co_one = crate::vof::isoadvector::courant(&g, &flux, 1.0);
        let dt = 4.0 / co_one;
        let vol = g.cell_volume();
        let (mut added, mut clipped) = (0.0, 0.0);
        let mut faces = [g.zeros(), g.zeros(), g.zeros()];
        let mut worst_face_balance: f64 = 0.0;
        let volume0 = g.sum(&alpha) * vol;
        for _ in 0..15 {
            let before = alpha.clone();
            let source = g.idx(7, 4, 9);
            let mut sources = vec![(source, 0.05 / dt, 0.0)];
            let r = m.step_implicit(&g, &mut alpha, &flux, dt, Some(&upper), Some(&mut faces), &mut sources);
            assert_eq!(r.sub_steps, 1);
            added += sources[0].2 * vol;
            clipped += r.clipped_volume;
            // each cell away from the source and the plate's cap: the net of its faces
            for k in 10..nz {
                for j in 0..ny {
                    for c in g.row(j, k) {
                        let s = g.stride();
                        let net: f64 = (0..3).map(|a| faces[a][c] - faces[a][c + s[a]]).sum();
                        worst_face_balance = worst_face_balance.max(((alpha[c] - before[c]) * vol - net).abs() / vol);
                    }
                }
            }
            for c in 0..alpha.len() {
                if g.position(c).iter().zip(g.n).all(|(&p, n)| p < n) {
                    assert!(alpha[c] >= -1e-12 && alpha[c] <= upper[c] + 1e-12, "{} against cap {}", alpha[c], upper[c]);
                }
            }
        }
        let volume = g.sum(&alpha) * vol;
        let error = (volume - volume0 - added - clipped) / (volume0 + added);
        assert!(error.abs() < 1e-12, "volume error {error:e}");
        assert!(worst_face_balance < 1e-9, "a cell's change is off its faces' net by {worst_face_balance:e}");
        assert!(m.predictor_sweeps < 15 * 60, "{} sweeps", m.predictor_sweeps);
        // the vapour reached the capped surface and drifted along y
        assert!((9..12).any(|k| (0..ny).any(|j| g.row(j, k).any(|c| alpha[c] > 1e-3))));
    }

    /// Local sub-cycles: in the plate under the vortex at Courant 4 (eight sub-steps of 0.5
    /// for the fastest cells) only the cells above Courant 0.5 and the source take the
    /// sub-steps. The volume is kept to 1e-12 (less the clip) and every cell stays within
    /// [0, cap]; without the plate's cap (so without bounding transfers) each cell's change
    /// is its faces' net to 1e-9 of a cell; the blob's centroid (1 % of its travel) and
    /// spread (1 %) end near those of whole-domain sub-cycles (which are steps of Courant
    /// 0.5), its cells within 1e-3 of the volume (L1).
    #[test]
    fn local_sub_cycles_keep_volume_bounds_and_faces() {
        // (without the drift along y, whose walls make it divergent: the vortex alone is
        // divergence-free, so no cell overfills and the bounding moves nothing)
        let (g, upper, mut flux) = plate_under_a_vortex(false);
        flux[1].iter_mut().for_each(|v| *v = 0.0);
        let (ny, nz) = (g.n[1], g.n[2]);
        let mut alpha0 = g.zeros();
        for k in 12..16 {
            for j in 0..4 {
                for (i, c) in g.row(j, k).enumerate() {
                    if (4..9).contains(&i) {
                        alpha0[c] = 0.6;
                    }
                }
            }
        }
        let co_one = crate::vof::isoadvector::courant(&g, &flux, 1.0);
        let dt = 4.0 / co_one;
        let vol = g.cell_volume();
        let s = g.stride();
        let interior = |c: usize| g.position(c).iter().zip(g.n).all(|(&p, n)| p < n);
        let run = |local: bool, cap: Option<&[f64]>| {
            let mut m = Mules::new(&g);
            m.local_sub_cycles = local;
            let mut alpha = alpha0.clone();
            let (mut added, mut clipped) = (0.0, 0.0);
            let mut faces = [g.zeros(), g.zeros(), g.zeros()];
            let mut worst_face_balance: f64 = 0.0;
            let volume0 = g.sum(&alpha) * vol;
            for _ in 0..15 {
                let before = alpha.clone();
                let mut sources = vec![(g.idx(7, 4, 9), 0.0125 * co_one, 0.0)];
                let r = m.step(&g, &mut alpha, &flux, dt, cap, Some(&mut faces), &mut sources);
                assert_eq!(r.sub_steps, 8);
                added += sources[0].2 * vol;
                clipped += r.clipped_volume;
                for k in 10..nz {
                    for j in 0..ny {
                        for c in g.row(j, k) {
                            let net: f64 = (0..3).map(|a| faces[a][c] - faces[a][c + s[a]]).sum();
                            worst_face_balance = worst_face_balance.max(((alpha[c] - before[c]) * vol - net).abs() / vol);
                        }
                    }
                }
                for c in (0..alpha.len()).filter(|&c| interior(c)) {
                    let top = cap.map_or(1.0, |u| u[c]);
                    assert!(alpha[c] >= -1e-12 && alpha[c] <= top + 1e-12, "{} against cap {top}", alpha[c]);
                }
            }
            let error = (g.sum(&alpha) * vol - volume0 - added - clipped) / (volume0 + added);
            assert!(error.abs() < 1e-12, "volume error {error:e}");
            (alpha, m.fast_cell_steps, worst_face_balance)
        };
        let (local, fast_cell_steps, _) = run(true, Some(&upper));
        let (whole, none, _) = run(false, Some(&upper));
        assert_eq!(none, 0);
        let (_, _, balance) = run(true, None);
        assert!(balance < 1e-9, "a cell's change is off its faces' net by {balance:e}");
        // the fast cells' share of the cell sub-steps that whole-domain sub-cycles take
        let share = fast_cell_steps as f64 / (15 * 8 * g.cells()) as f64;
        assert!(share > 0.05 && share < 0.8, "{share}");
        // the phase's centroid (cells) and spread about it (cells²)
        let moments = |a: &[f64]| {
            let (mut m0, mut m1, mut m2) = (0.0, [0.0; 3], 0.0);
            for c in (0..a.len()).filter(|&c| interior(c)) {
                let p = g.position(c).map(|q| q as f64);
                m0 += a[c];
                for d in 0..3 {
                    m1[d] += a[c] * p[d];
                }
                m2 += a[c] * (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
            }
            let x = m1.map(|v| v / m0);
            (x, m2 / m0 - (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]))
        };
        let ((x_local, s_local), (x_whole, s_whole), (x0, s0)) = (moments(&local), moments(&whole), moments(&alpha0));
        let l1 = (0..local.len()).filter(|&c| interior(c)).map(|c| (local[c] - whole[c]).abs()).sum::<f64>() / g.sum(&whole);
        let travel = (0..3).map(|d| (x_whole[d] - x0[d]).powi(2)).sum::<f64>().sqrt();
        let shift = (0..3).map(|d| (x_local[d] - x_whole[d]).powi(2)).sum::<f64>().sqrt();
        println!(
            "centroid (cells): start {x0:.3?}, whole-domain {x_whole:.3?}, local {x_local:.3?}; spread (cells²): start {s0:.3}, \
             whole-domain {s_whole:.3}, local {s_local:.3}; L1 difference {l1:.4e} of the volume; fast cells take {share:.3} of the cell sub-steps; \
             face balance without the cap {balance:.1e}"
        );
        assert!(shift < 0.01 * travel, "centroids {x_local:?} and {x_whole:?} (travel {travel})");
        assert!((s_local / s_whole - 1.0).abs() < 0.01, "spreads {s_local} and {s_whole}");
        assert!(l1 < 1e-3, "L1 difference {l1:e}");
    }
}
