//! Geometric advection of a volume fraction: the isoAdvector method of Roenby, Bredmose &
//! Jasak (R. Soc. Open Sci. 3 (2016) 160405) on a uniform Cartesian grid.
//!
//! Per step, for the volume fraction α of one phase and face volume fluxes φ (m³/s):
//!
//! 1. α is interpolated to the cell vertices (mean of the eight cells around a vertex).
//! 2. In every surface cell (0 < α < 1) an isoface is placed: a plane with the normal of the
//!    vertex field's gradient (the gradient of its trilinear interpolant at the cell centre),
//!    positioned so that it cuts off exactly the volume αV (Scardovelli–Zaleski relations,
//!    [`super::geometry`]). This is the planar-isoface (PLIC) reconstruction variant of the
//!    isoAdvector framework (Scheufler & Roenby, J. Comput. Phys. 383 (2019) 1); it matches
//!    the cell's volume exactly instead of approximately.
//! 3. The isoface moves along its normal with the velocity interpolated at the isoface
//!    centre, U_n = u(x_S)·n̂. The phase volume crossing a face of the cell during the step is
//!    ΔV_f = φ_f/|S_f| ∫ A_f(τ) dτ, with A_f(τ) the face area on the phase side of the moving
//!    isoface; for a planar isoface the integral is exact in closed form.
//! 4. Faces whose upwind cell is full or empty carry α_upwind φ_f Δt.
//! 5. α^{n+1} = α^n − Σ_f ΔV_f / V, then bounding: the excess of an overfilled cell is
//!    passed on downstream (or held back upstream), the deficit of an over-emptied cell drawn
//!    from upstream (or held back downstream), face by face and within what each face carries,
//!    so that the volume is conserved; the rare remainder (tails of thin filaments, ~1e-8 of
//!    the volume over a deformation test) is clipped and handed back to all interface cells in
//!    proportion to α(1 − α) (at most 0.25 α(1 − α) a cell, which keeps every cell in
//!    [0, 1]), so the total is conserved to rounding unless the interface is too small to
//!    take it.

use super::geometry::{plane_for_volume, swept_area};
use crate::grid::{Grid, SharedMut};
use rayon::prelude::*;

/// Cells with TOL < α < 1 − TOL are surface cells.
pub const SURFACE_TOL: f64 = 1e-8;
/// Passes of the conservative bounding.
const BOUNDING_PASSES: usize = 20;

/// Scratch space of the isoAdvector step (allocated once).
pub struct IsoAdvector {
    vertex: Vec<f64>,
    /// Unit normal of the isoface pointing out of the phase.
    q: [Vec<f64>; 3],
    /// Plane offset in cell-local coordinates (origin at the cell's low corner): the phase
    /// occupies q·ξ ≤ σ.
    sigma: Vec<f64>,
    /// Normal speed of the isoface, m/s.
    speed: Vec<f64>,
    surface: Vec<bool>,
    /// Phase volume through each face during the step, m³ (positive along +axis).
    pub(crate) dv: [Vec<f64>; 3],
}

/// What one step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AdvectionReport {
    /// Surface cells.
    pub surface_cells: usize,
    /// Phase volume the local bounding could not place, clipped and handed back to the
    /// interface cells in proportion to α(1 − α), m³ (a diagnostic: the total is conserved
    /// unless the interface is too small to take it, see `MAX_HAND_BACK`).
    pub clipped_volume: f64,
    /// Largest cell Courant number Σ|φ_out| Δt / V.
    pub courant: f64,
    /// Phase volume that left through open (outflow) boundary faces, m³ (net; what came in
    /// counts negative — nothing does: inflow through an open face is ambient gas).
    pub outflow_volume: f64,
}

impl IsoAdvector {
    pub fn new(grid: &Grid) -> Self {
        IsoAdvector {
            vertex: grid.zeros(),
            q: [grid.zeros(), grid.zeros(), grid.zeros()],
            sigma: grid.zeros(),
            speed: grid.zeros(),
            surface: vec![false; grid.len()],
            dv: [grid.zeros(), grid.zeros(), grid.zeros()],
        }
    }

    /// Advances `alpha` (halos filled, interior updated, halos refilled) by `dt` (s) with
    /// the face fluxes `flux` (m³/s, the face layout of [`crate::grid`]).
    pub fn step(&mut self, grid: &Grid, alpha: &mut [f64], flux: &[Vec<f64>; 3], dt: f64) -> AdvectionReport {
        grid.fill_zero_gradient_halos(alpha);
        self.interpolate_vertices(grid, alpha);
        let surface_cells = self.reconstruct(grid, alpha, flux);
        self.face_fluxes(grid, alpha, flux, dt);
        let courant = courant(grid, flux, dt);
        let clipped_volume = self.update(grid, alpha, flux, dt);
        // after the bounding, which may change what leaves through open faces
        let outflow_volume = super::boundary_outflow(grid, &self.dv);
        grid.fill_zero_gradient_halos(alpha);
        AdvectionReport { surface_cells, clipped_volume, courant, outflow_volume }
    }

    /// Vertex (i, j, k) sits at the low corner of cell (i, j, k); its value is the mean of
    /// the eight cells sharing it (halo cells carry the boundary values).
    fn interpolate_vertices(&mut self, grid: &Grid, alpha: &[f64]) {
        let [sx, sy, sz] = grid.stride();
        let n = grid.n;
        let v = SharedMut(self.vertex.as_mut_ptr());
        (0..=n[2]).into_par_iter().for_each(|k| {
            for j in 0..=n[1] {
                for i in 0..=n[0] {
                    let c = grid.idx(i, j, k);
                    let s = alpha[c]
                        + alpha[c - sx]
                        + alpha[c - sy]
                        + alpha[c - sx - sy]
                        + alpha[c - sz]
                        + alpha[c - sx - sz]
                        + alpha[c - sy - sz]
                        + alpha[c - sx - sy - sz];
                    // SAFETY: plane k of the vertex field is written by this task only.
                    unsafe { *v.at(c) = 0.125 * s };
                }
            }
        });
    }

    /// Places the isoface in every surface cell; returns their number.
    fn reconstruct(&mut self, grid: &Grid, alpha: &[f64], flux: &[Vec<f64>; 3]) -> usize {
        let [sx, sy, sz] = grid.stride();
        let n = grid.n;
        let h = grid.cell;
        let area = h * h;
        let vol = grid.cell_volume();
        let vert = &self.vertex;
        let ptr = (
            SharedMut(self.q[0].as_mut_ptr()),
            SharedMut(self.q[1].as_mut_ptr()),
            SharedMut(self.q[2].as_mut_ptr()),
            SharedMut(self.sigma.as_mut_ptr()),
            SharedMut(self.speed.as_mut_ptr()),
        );
        let surf = self.surface.as_mut_ptr() as usize;
        let counts: Vec<usize> = (0..n[2])
            .into_par_iter()
            .map(|k| {
                let (qx, qy, qz, sg, sp) = ptr;
                let mut count = 0;
                for j in 0..n[1] {
                    for c in grid.row(j, k) {
                        let a = alpha[c];
                        let is_surface = a > SURFACE_TOL && a < 1.0 - SURFACE_TOL;
                        // SAFETY: plane k is written by this task only.
                        unsafe { *(surf as *mut bool).add(c) = is_surface };
                        if !is_surface {
                            continue;
                        }
                        count += 1;
                        // gradient of the trilinear vertex interpolant at the cell centre
                        let vx = |di: usize, dj: usize, dk: usize| vert[c + di * sx + dj * sy + dk * sz];
                        let gx = (vx(1, 0, 0) - vx(0, 0, 0) + vx(1, 1, 0) - vx(0, 1, 0) + vx(1, 0, 1) - vx(0, 0, 1) + vx(1, 1, 1)
                            - vx(0, 1, 1))
                            * 0.25;
                        let gy = (vx(0, 1, 0) - vx(0, 0, 0) + vx(1, 1, 0) - vx(1, 0, 0) + vx(0, 1, 1) - vx(0, 0, 1) + vx(1, 1, 1)
                            - vx(1, 0, 1))
                            * 0.25;
                        let gz = (vx(0, 0, 1) - vx(0, 0, 0) + vx(1, 0, 1) - vx(1, 0, 0) + vx(0, 1, 1) - vx(0, 1, 0) + vx(1, 1, 1)
                            - vx(1, 1, 0))
                            * 0.25;
                        let mut g = [gx, gy, gz];
                        let mut norm = (gx * gx + gy * gy + gz * gz).sqrt();
                        if norm < 1e-12 {
                            // no vertex gradient (an isolated blob): central differences
                            g = [alpha[c + sx] - alpha[c - sx], alpha[c + sy] - alpha[c - sy], alpha[c + sz] - alpha[c - sz]];
                            norm = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
                        }
                        // q points out of the phase; without any gradient, a horizontal plane
                        let q = if norm > 1e-12 { [-g[0] / norm, -g[1] / norm, -g[2] / norm] } else { [0.0, 0.0, 1.0] };
                        let sigma = plane_for_volume(q, [h, h, h], a * vol);
                        // isoface centre: the point of the plane nearest the cell centre,
                        // kept inside the cell; velocity linear in each direction inside the cell
                        let half = 0.5 * h;
                        let dist = q[0] * half + q[1] * half + q[2] * half - sigma;
                        let xi =
                            [(half - q[0] * dist).clamp(0.0, h), (half - q[1] * dist).clamp(0.0, h), (half - q[2] * dist).clamp(0.0, h)];
                        let u = [
                            (flux[0][c] + (flux[0][c + sx] - flux[0][c]) * xi[0] / h) / area,
                            (flux[1][c] + (flux[1][c + sy] - flux[1][c]) * xi[1] / h) / area,
                            (flux[2][c] + (flux[2][c + sz] - flux[2][c]) * xi[2] / h) / area,
                        ];
                        unsafe {
                            *qx.at(c) = q[0];
                            *qy.at(c) = q[1];
                            *qz.at(c) = q[2];
                            *sg.at(c) = sigma;
                            *sp.at(c) = u[0] * q[0] + u[1] * q[1] + u[2] * q[2];
                        }
                    }
                }
                count
            })
            .collect();
        counts.iter().sum()
    }

    /// Phase volume through every face during the step.
    fn face_fluxes(&mut self, grid: &Grid, alpha: &[f64], flux: &[Vec<f64>; 3], dt: f64) {
        let n = grid.n;
        let h = grid.cell;
        let area = h * h;
        let stride = grid.stride();
        let this = &*self;
        let out = [
            SharedMut(self.dv[0].as_ptr() as *mut f64),
            SharedMut(self.dv[1].as_ptr() as *mut f64),
            SharedMut(self.dv[2].as_ptr() as *mut f64),
        ];
        (0..=n[2]).into_par_iter().for_each(|k| {
            for j in 0..=n[1] {
                for i in 0..=n[0] {
                    let ijk = [i, j, k];
                    let c = grid.idx(i, j, k);
                    for a in 0..3 {
                        // face a of cell (i, j, k) lies between it and its low neighbour
                        let (b1, b2) = [(1, 2), (0, 2), (0, 1)][a];
                        if ijk[b1] >= n[b1] || ijk[b2] >= n[b2] {
                            continue;
                        }
                        let at_lo = ijk[a] == 0;
                        let at_hi = ijk[a] == n[a];
                        let phi = flux[a][c];
                        let mut value = 0.0;
                        // A non-periodic boundary face carries a flux only when it is open
                        // (outflow): what leaves is the inner cell's phase; what enters is
                        // ambient gas, so none of this phase.
                        let open_boundary = (at_lo || at_hi) && !grid.periodic[a];
                        let inflow = open_boundary && ((at_lo && phi > 0.0) || (at_hi && phi < 0.0));
                        if phi != 0.0 && !inflow {
                            // the two cells of the face (periodic faces wrap; on an open face
                            // the outer one is the halo cell, never the donor)
                            let wrap = grid.periodic[a];
                            let lo = if at_lo && wrap { c + (n[a] - 1) * stride[a] } else { c - stride[a] };
                            let hi = if at_hi && wrap { c - (n[a] - 1) * stride[a] } else { c };
                            let (up, x_face) = if phi > 0.0 { (lo, h) } else { (hi, 0.0) };
                            value = if this.surface[up] {
                                let q = [this.q[0][up], this.q[1][up], this.q[2][up]];
                                let s0 = this.sigma[up] - q[a] * x_face;
                                let un = this.speed[up];
                                let m = [q[b1], q[b2]];
                                let sweep = if (un * dt).abs() > 1e-12 * h {
                                    swept_area(m, [h, h], s0, s0 + un * dt) / un
                                } else {
                                    super::geometry::cut_area(m, [h, h], s0) * dt
                                };
                                phi.signum() * (phi.abs() / area * sweep).clamp(0.0, phi.abs() * dt)
                            } else {
                                alpha[up].clamp(0.0, 1.0) * phi * dt
                            };
                        }
                        // SAFETY: plane k of the face arrays is written by this task only.
                        unsafe { *out[a].at(c) = value };
                        // the periodic high face is the same face as the low one
                        if at_lo && grid.periodic[a] {
                            let hi_face = c + n[a] * stride[a];
                            unsafe { *out[a].at(hi_face) = value };
                        }
                    }
                }
            }
        });
    }

    /// α^{n+1} from the face volumes, with bounding; returns the clipped volume.
    fn update(&mut self, grid: &Grid, alpha: &mut [f64], flux: &[Vec<f64>; 3], dt: f64) -> f64 {
        let vol = grid.cell_volume();
        let stride = grid.stride();
        let n = grid.n;
        let dv = &self.dv;
        // α^{n+1} = α^n − Σ_f ΔV_f / V, in place (only face volumes are read).
        let a_ptr = SharedMut(alpha.as_mut_ptr());
        let outside: Vec<Vec<usize>> = (0..n[2])
            .into_par_iter()
            .map(|k| {
                let mut v = Vec::new();
                for j in 0..n[1] {
                    for c in grid.row(j, k) {
                        let net = dv[0][c + stride[0]] - dv[0][c] + dv[1][c + stride[1]] - dv[1][c] + dv[2][c + stride[2]] - dv[2][c];
                        // SAFETY: plane k of alpha is written by this task only.
                        let new = unsafe {
                            *a_ptr.at(c) -= net / vol;
                            *a_ptr.at(c)
                        };
                        if !(-BOUND_TOL..=1.0 + BOUND_TOL).contains(&new) {
                            v.push(c);
                        }
                    }
                }
                v
            })
            .collect();
        let mut outside: Vec<usize> = outside.into_iter().flatten().collect();
        if !outside.is_empty() {
            self.redistribute(grid, alpha, flux, dt, &mut outside);
        }
        // Clip what is left, then give the clipped volume back to the interface cells in
        // proportion to α(1 − α): α + s α(1 − α) stays in [0, 1] for |s| ≤ 1, and s is kept
        // to at most `MAX_HAND_BACK`, so the total is conserved to rounding unless the
        // interface is too small to take the clip (then it takes what it can).
        let clipped = grid.par_planes_mut_sum(alpha, |k, plane| {
            let (p0, mut clipped) = (grid.plane_start(k), 0.0);
            for j in 0..n[1] {
                for c in grid.row(j, k) {
                    let a = plane[c - p0];
                    if !(0.0..=1.0).contains(&a) {
                        let b = a.clamp(0.0, 1.0);
                        clipped += (b - a) * vol;
                        plane[c - p0] = b;
                    }
                }
            }
            clipped
        });
        if clipped != 0.0 {
            let weight = grid.sum_planes(|k| {
                let mut w = 0.0;
                for j in 0..n[1] {
                    for c in grid.row(j, k) {
                        w += alpha[c] * (1.0 - alpha[c]);
                    }
                }
                w
            });
            if weight > 0.0 {
                let scale = (-clipped / (weight * vol)).clamp(-MAX_HAND_BACK, MAX_HAND_BACK);
                let a_ptr = SharedMut(alpha.as_mut_ptr());
                (0..n[2]).into_par_iter().for_each(|k| {
                    for j in 0..n[1] {
                        for c in grid.row(j, k) {
                            // SAFETY: plane k is written by this task only.
                            unsafe {
                                let a = *a_ptr.at(c);
                                *a_ptr.at(c) = a + scale * a * (1.0 - a);
                            }
                        }
                    }
                });
            }
        }
        clipped
    }

    /// Conservative bounding: an overfilled cell passes its excess on through its outflow
    /// faces to neighbours with room (or holds back inflow), an over-emptied cell draws its
    /// deficit through its inflow faces from neighbours with some phase (or holds back
    /// outflow); through an open boundary face the phase may leave (or leave less) but not
    /// come in. Every transfer moves phase volume through one face, within what the face
    /// carries in the step (|φ|Δt), so the total is conserved exactly (what an open face lets
    /// out is the outflow the report counts). Cells are visited in
    /// memory order, so the result does not depend on the thread count.
    fn redistribute(&mut self, grid: &Grid, alpha: &mut [f64], flux: &[Vec<f64>; 3], dt: f64, cells: &mut Vec<usize>) {
        let vol = grid.cell_volume();
        let stride = grid.stride();
        let n = grid.n;
        for _sweep in 0..BOUNDING_PASSES {
            let mut next = Vec::new();
            for &c in cells.iter() {
                let a = alpha[c];
                if (-BOUND_TOL..=1.0 + BOUND_TOL).contains(&a) {
                    continue;
                }
                let over = a > 1.0;
                let mut need = if over { (a - 1.0) * vol } else { -a * vol };
                // The six faces: (axis, face index, neighbour, sign: +1 if positive dv leaves c).
                // A non-periodic boundary face has the outside as its neighbour (OUTSIDE):
                // it carries flux only where it is open, and there the phase may leave
                // without limit of room but never comes in.
                let ijk = cell_ijk(grid, c);
                let mut faces = [(0usize, 0usize, 0usize, 0.0f64); 6];
                let mut nf = 0;
                for ax in 0..3 {
                    for (face, nb, sign, at_edge) in
                        [(c, c.wrapping_sub(stride[ax]), -1.0, ijk[ax] == 0), (c + stride[ax], c + stride[ax], 1.0, ijk[ax] + 1 == n[ax])]
                    {
                        let nb = match (at_edge, grid.periodic[ax]) {
                            (true, false) => OUTSIDE,
                            (true, true) => wrap(grid, nb, ax, sign),
                            _ => nb,
                        };
                        faces[nf] = (ax, face, nb, sign);
                        nf += 1;
                    }
                }
                // Rounds: pass on (over) / draw in (under) along the flow to neighbours with room
                // (or phase to spare); hold back against the flow; finally pass on / draw in
                // regardless, so the excess travels on with the flow to where there is room.
                for round in 0..4 {
                    for &(ax, face, nb, sign) in &faces[..nf] {
                        if need <= 0.0 {
                            break;
                        }
                        let phi = flux[ax][face];
                        let leaves = phi * sign > 0.0; // the flow leaves c through this face
                        let cap = phi.abs() * dt;
                        let carried = self.dv[ax][face] * phi.signum(); // phase volume along the flow
                        let outside = nb == OUTSIDE;
                        // room for the phase in, and phase to spare from, the neighbour
                        let room_nb = || if outside { f64::INFINITY } else { ((1.0 - alpha[nb]) * vol).max(0.0) };
                        let have_nb = || if outside { f64::INFINITY } else { (alpha[nb] * vol).max(0.0) };
                        if outside && !over && !leaves {
                            continue; // nothing of the phase can be drawn in from outside
                        }
                        let (t, delta_c) = match (over, round, leaves) {
                            // overfilled: carry more out to a neighbour with room
                            (true, 0, true) => {
                                let t = need.min(room_nb()).min(cap - carried).max(0.0);
                                (t, -t)
                            }
                            // overfilled: take in less from a donor with room to keep it
                            (true, 1, false) => {
                                let t = need.min(room_nb()).min(carried).max(0.0);
                                (-t, -t)
                            }
                            // emptied: draw more in from a neighbour that has some
                            (false, 0, false) => {
                                let t = need.min(have_nb()).min(cap - carried).max(0.0);
                                (t, t)
                            }
                            // emptied: send out less to a receiver that can spare it
                            (false, 1, true) => {
                                let t = need.min(have_nb()).min(carried).max(0.0);
                                (-t, t)
                            }
                            (true, 2, true) => {
                                let t = need.min(cap - carried).max(0.0);
                                (t, -t)
                            }
                            (true, 3, false) => {
                                let t = need.min(carried).max(0.0);
                                (-t, -t)
                            }
                            (false, 2, false) => {
                                let t = need.min(cap - carried).max(0.0);
                                (t, t)
                            }
                            (false, 3, true) => {
                                let t = need.min(carried).max(0.0);
                                (-t, t)
                            }
                            _ => continue,
                        };
                        if t == 0.0 {
                            continue;
                        }
                        // t is the change of the phase volume carried along the flow
                        self.dv[ax][face] += t * phi.signum();
                        if grid.periodic[ax] {
                            mirror_periodic_face(grid, &mut self.dv[ax], face, ax);
                        }
                        alpha[c] += delta_c / vol;
                        need -= delta_c.abs();
                        if !outside {
                            alpha[nb] -= delta_c / vol;
                            if !(-BOUND_TOL..=1.0 + BOUND_TOL).contains(&alpha[nb]) {
                                next.push(nb);
                            }
                        }
                    }
                    if need <= 0.0 {
                        break;
                    }
                }
                if need > 0.0 {
                    next.push(c);
                }
            }
            if next.is_empty() {
                break;
            }
            next.sort_unstable();
            next.dedup();
            *cells = next;
        }
    }
}

/// The largest share s of α(1 − α) the hand-back of the clipped volume changes a cell by
/// (α + s α(1 − α) stays in [0, 1] for |s| ≤ 1): a clip of 0.66 of a cell from a thin mist
/// early in a keyhole run, when the plate's flat surface gives the interface a Σ α(1 − α) of
/// only 22 cells, is handed back at s = 0.03; the guard it replaced (Σ α(1 − α) above 100
/// times the clip) dropped it and made the volume.
const MAX_HAND_BACK: f64 = 0.25;

/// Cells slightly outside [0, 1] by rounding are left alone.
const BOUND_TOL: f64 = 1e-14;

/// The neighbour across a non-periodic boundary face in the bounding.
const OUTSIDE: usize = usize::MAX;

/// Interior (i, j, k) of memory index `c`.
fn cell_ijk(grid: &Grid, c: usize) -> [usize; 3] {
    let s = grid.stride();
    let g = grid.halo;
    let k = c / s[2];
    let j = (c % s[2]) / s[1];
    let i = c % s[1];
    [i - g, j - g, k - g]
}

/// The interior cell a halo index `nb` stands for across a periodic axis.
fn wrap(grid: &Grid, nb: usize, axis: usize, sign: f64) -> usize {
    let s = grid.stride()[axis];
    let len = grid.n[axis] * s;
    if sign < 0.0 {
        nb + len
    } else {
        nb - len
    }
}

/// Copies a periodic boundary face value to its twin on the other side.
fn mirror_periodic_face(grid: &Grid, dv: &mut [f64], face: usize, axis: usize) {
    let s = grid.stride()[axis];
    let ijk = {
        // faces at index 0 and n along the axis are the same face
        let c = face;
        let st = grid.stride();
        let g = grid.halo;
        let k = c / st[2];
        let j = (c % st[2]) / st[1];
        let i = c % st[1];
        [i as isize - g as isize, j as isize - g as isize, k as isize - g as isize]
    };
    let n = grid.n[axis] as isize;
    if ijk[axis] == 0 {
        dv[face + n as usize * s] = dv[face];
    } else if ijk[axis] == n {
        dv[face - n as usize * s] = dv[face];
    }
}

/// Largest cell Courant number Σ_out |φ| Δt / V.
pub fn courant(grid: &Grid, flux: &[Vec<f64>; 3], dt: f64) -> f64 {
    courant_where(grid, flux, dt, |_| true)
}

/// The largest step Courant number Σ_out φΔt/V of the cells and the cells whose own number
/// is above `threshold`, in index order (none when the largest is at most `threshold`).
/// The local sub-cycles of MULES and of the energy advection take these as their fast cells.
pub fn cells_above(grid: &Grid, flux: &[Vec<f64>; 3], dt: f64, threshold: f64) -> (f64, Vec<usize>) {
    let s = grid.stride();
    let vol = grid.cell_volume();
    let planes: Vec<(f64, Vec<usize>)> = (0..grid.n[2])
        .into_par_iter()
        .map(|k| {
            let (mut m, mut list): (f64, Vec<usize>) = (0.0, Vec::new());
            for j in 0..grid.n[1] {
                for c in grid.row(j, k) {
                    let mut out = 0.0;
                    for a in 0..3 {
                        out += (-flux[a][c]).max(0.0) + flux[a][c + s[a]].max(0.0);
                    }
                    let courant = out * dt / vol;
                    m = m.max(courant);
                    if courant > threshold {
                        list.push(c);
                    }
                }
            }
            (m, list)
        })
        .collect();
    let courant = planes.iter().fold(0.0f64, |m, p| m.max(p.0));
    if courant <= threshold {
        return (courant, Vec::new());
    }
    (courant, planes.into_iter().flat_map(|p| p.1).collect())
}

/// The largest step Courant number Σ_out φΔt/V of the cells where `cell(c)` holds.
pub fn courant_where(grid: &Grid, flux: &[Vec<f64>; 3], dt: f64, cell: impl Fn(usize) -> bool + Sync) -> f64 {
    let s = grid.stride();
    let vol = grid.cell_volume();
    grid.max_planes(|k| {
        let mut m: f64 = 0.0;
        for j in 0..grid.n[1] {
            for c in grid.row(j, k) {
                if !cell(c) {
                    continue;
                }
                let mut out = 0.0;
                for a in 0..3 {
                    out += (-flux[a][c]).max(0.0) + flux[a][c + s[a]].max(0.0);
                }
                m = m.max(out * dt / vol);
            }
        }
        m
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bounding across an open boundary face: an over-emptied or overfilled cell at the
    /// top of a column lets less or more of the phase out through the face (within what it
    /// carries), so nothing is clipped; nothing is ever drawn in from outside.
    /// The clip's hand-back on a small interface: a line of eight cells, at rest (so the
    /// local bounding can move nothing), two interface cells at α = 0.5 (Σ α(1 − α) = 0.5)
    /// and a cell at α = −0.02. The clip is handed back whole (s = 0.04), where the guard
    /// before it (Σ α(1 − α) above 100 times the clip) made the volume; a clip of 0.5 is
    /// handed back as far as s = `MAX_HAND_BACK` allows, and every cell stays in [0, 1].
    #[test]
    fn a_clip_is_handed_back_to_a_small_interface_as_far_as_it_fits() {
        let g = Grid::new([8, 1, 1], 1.0, [0.0; 3], [true; 3], 2);
        let flux = [g.zeros(), g.zeros(), g.zeros()];
        for (deficit, kept) in [(0.02, 0.0), (0.5, 0.5 - MAX_HAND_BACK * 0.5)] {
            let mut iso = IsoAdvector::new(&g);
            let mut alpha = g.zeros();
            alpha[g.idx(2, 0, 0)] = 0.5;
            alpha[g.idx(3, 0, 0)] = 0.5;
            alpha[g.idx(6, 0, 0)] = -deficit;
            let before: f64 = (0..8).map(|i| alpha[g.idx(i, 0, 0)]).sum();
            let clipped = iso.update(&g, &mut alpha, &flux, 1.0);
            let after: f64 = (0..8).map(|i| alpha[g.idx(i, 0, 0)]).sum();
            assert!((clipped - deficit).abs() < 1e-15, "clipped {clipped}");
            assert!(
                (after - before - kept).abs() < 1e-15,
                "a clip of {deficit}: the volume changed by {}, expected {kept}",
                after - before
            );
            for i in 0..8 {
                let a = alpha[g.idx(i, 0, 0)];
                assert!((0.0..=1.0).contains(&a), "cell {i} at {a}");
            }
        }
    }

    #[test]
    fn bounding_lets_the_phase_leave_through_an_open_face_but_not_enter() {
        let g = Grid::new([1, 1, 4], 1.0, [0.0; 3], [false; 3], 2);
        let (c3, c2) = (g.idx(0, 0, 3), g.idx(0, 0, 2));
        let top = g.idx(0, 0, 4); // the high z face of the top cell
        let run = |alpha_top: f64, alpha_below: f64, phi: f64, out: f64| {
            let mut iso = IsoAdvector::new(&g);
            let mut flux = [g.zeros(), g.zeros(), g.zeros()];
            for k in 1..=4 {
                flux[2][g.idx(0, 0, k)] = phi; // |φ|Δt = 0.5 of a cell per face
            }
            iso.dv[2][top] = out;
            let mut alpha = g.zeros();
            alpha[c3] = alpha_top;
            alpha[c2] = alpha_below;
            iso.redistribute(&g, &mut alpha, &flux, 1.0, &mut vec![c3]);
            (alpha[c3], alpha[c2], iso.dv[2][top], crate::vof::boundary_outflow(&g, &iso.dv))
        };
        // over-emptied (0.3 went out, the cell held 0.2) with an empty cell below: 0.1 less leaves
        let (a3, a2, dv, outflow) = run(-0.1, 0.0, 0.5, 0.3);
        assert!(a3.abs() < 1e-15 && a2 == 0.0, "{a3} {a2}");
        assert!((dv - 0.2).abs() < 1e-15 && (outflow - 0.2).abs() < 1e-15, "{dv} {outflow}");
        // overfilled with a full cell below: 0.1 more leaves (the face carries up to 0.5)
        let (a3, a2, dv, _) = run(1.1, 1.0, 0.5, 0.2);
        assert!((a3 - 1.0).abs() < 1e-15 && a2 == 1.0, "{a3} {a2}");
        assert!((dv - 0.3).abs() < 1e-15, "{dv}");
        // over-emptied while the flow enters through the top: nothing comes in from outside
        let (a3, _, dv, _) = run(-0.1, 0.0, -0.5, 0.0);
        assert_eq!((a3, dv), (-0.1, 0.0));
    }
}
