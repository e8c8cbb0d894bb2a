//! Matrix-free linear solvers on the grid: the seven-point operator, a geometric multigrid
//! V-cycle and multigrid-preconditioned conjugate gradients.
//!
//! Every solve returns [`SolveStats`] (iterations, initial and final residual), which the
//! time step logs and the tests assert.

pub mod multigrid;
pub mod stencil;

pub use multigrid::{Multigrid, MultigridParams};
pub use stencil::Stencil7;

use crate::comm::Communicator;
use crate::grid::Grid;

/// Outcome of one linear solve.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveStats {
    /// Krylov iterations taken.
    pub iterations: usize,
    /// ‖b − A x₀‖₂ (global).
    pub initial_residual: f64,
    /// ‖b − A x‖₂ at exit (global).
    pub final_residual: f64,
    /// Whether the tolerance was met.
    pub converged: bool,
}

impl SolveStats {
    /// final / initial residual (0 when the initial residual was 0).
    pub fn reduction(&self) -> f64 {
        if self.initial_residual > 0.0 {
            self.final_residual / self.initial_residual
        } else {
            0.0
        }
    }
}

/// Stopping rule of a Krylov solve.
#[derive(Clone, Copy, Debug)]
pub struct Tolerance {
    /// Stop when ‖r‖ ≤ relative · ‖r₀‖ …
    pub relative: f64,
    /// … or when ‖r‖ ≤ absolute (in the units of the right-hand side).
    pub absolute: f64,
    /// Give up after this many iterations.
    pub max_iterations: usize,
}

impl Default for Tolerance {
    fn default() -> Self {
        Tolerance { relative: 1e-8, absolute: 0.0, max_iterations: 200 }
    }
}

/// Scratch vectors of the preconditioned conjugate-gradient solver.
pub struct Pcg {
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    ap: Vec<f64>,
}

impl Pcg {
    pub fn new(grid: &Grid) -> Self {
        Pcg { r: grid.zeros(), z: grid.zeros(), p: grid.zeros(), ap: grid.zeros() }
    }

    /// Solves `A x = b` by conjugate gradients preconditioned with one multigrid V-cycle,
    /// starting from the `x` passed in. `mg` must have been set up for `op`.
    pub fn solve(
        &mut self,
        grid: &Grid,
        op: &Stencil7,
        mg: &mut Multigrid,
        comm: &dyn Communicator,
        b: &[f64],
        x: &mut [f64],
        tol: Tolerance,
    ) -> SolveStats {
        comm.exchange_halos(grid, x);
        let mut sums = op.residual_and_norm(grid, x, b, &mut self.r);
        comm.sum_in_place(&mut sums);
        let r0 = sums[0].sqrt();
        let mut stats = SolveStats { iterations: 0, initial_residual: r0, final_residual: r0, converged: false };
        // Below ~1e-13 ‖b‖ the residual is rounding noise of double precision: never ask
        // for less.
        let floor = 1e-13 * sums[1].sqrt();
        let target = (tol.relative * r0).max(tol.absolute).max(floor);
        if r0 <= target || r0 == 0.0 {
            stats.converged = true;
            return stats;
        }
        if !r0.is_finite() {
            // a non-finite right-hand side or start: nothing to iterate on
            return stats;
        }
        // The loop fuses the vector updates into the passes that read the vectors anyway:
        //   z = M r and r·z in the V-cycle; x += α_prev p, p = z + β p and A p, p·Ap in one
        //   pass; r −= α Ap and r·r in one pass.
        let mut rz = comm.sum(mg.precondition_dot(grid, op, comm, &self.r, &mut self.z));
        let (mut alpha_prev, mut beta) = (0.0, 0.0);
        let mut pending = false; // whether x still lacks α p of the last iteration
        for it in 1..=tol.max_iterations {
            let pap = comm.sum(apply_update(grid, op, comm, beta, alpha_prev, &self.z, &mut self.p, x, &mut self.ap));
            stats.iterations = it;
            if !(pap > 0.0) {
                // Breakdown (A not positive definite on p, or p = 0): stop with what we have.
                pending = false;
                break;
            }
            let alpha = rz / pap;
            let rr = comm.sum(update_r(grid, alpha, &self.ap, &mut self.r));
            stats.final_residual = rr.sqrt();
            alpha_prev = alpha;
            pending = true;
            if stats.final_residual <= target {
                stats.converged = true;
                break;
            }
            let rz_new = comm.sum(mg.precondition_dot(grid, op, comm, &self.r, &mut self.z));
            beta = rz_new / rz;
            rz = rz_new;
        }
        if pending {
            axpy(grid, alpha_prev, &self.p, x);
        }
        comm.exchange_halos(grid, x);
        stats
    }
}

/// `r −= α Ap`; returns the local Σ r².
fn update_r(grid: &Grid, alpha: f64, ap: &[f64], r: &mut [f64]) -> f64 {
    use crate::grid::SharedMut;
    let mut parts = vec![0.0; grid.n[2]];
    let pp = SharedMut(parts.as_mut_ptr());
    grid.par_planes_mut(r, |k, plane| {
        let p0 = grid.plane_start(k);
        let mut s = 0.0;
        for j in 0..grid.n[1] {
            let row = grid.row(j, k);
            let apr = &ap[row.clone()];
            let rr = &mut plane[row.start - p0..row.end - p0];
            for (rv, a) in rr.iter_mut().zip(apr) {
                *rv -= alpha * a;
            }
            s += crate::linalg::stencil::dot_row(rr, rr);
        }
        // SAFETY: task k writes parts[k] only.
        unsafe { *pp.at(k) = s };
    });
    parts.iter().sum()
}

/// `x += α p` over interior cells.
fn axpy(grid: &Grid, alpha: f64, p: &[f64], x: &mut [f64]) {
    grid.par_planes_mut(x, |k, plane| {
        let p0 = grid.plane_start(k);
        for j in 0..grid.n[1] {
            let row = grid.row(j, k);
            for (xv, pv) in plane[row.start - p0..row.end - p0].iter_mut().zip(&p[row]) {
                *xv += alpha * pv;
            }
        }
    });
}

/// One pass of the CG direction update and the operator: for every plane,
/// `x += α_prev p`, `p = z + β p` (refreshing p's periodic halos), then `Ap = A p` one plane
/// behind, so the neighbours of each plane are updated before A reads them. Returns the
/// local Σ p·Ap. Planes are split into slabs; slab-edge planes are updated first.
#[allow(clippy::too_many_arguments)]
fn apply_update(
    grid: &Grid,
    op: &Stencil7,
    comm: &dyn Communicator,
    beta: f64,
    alpha_prev: f64,
    z: &[f64],
    p: &mut [f64],
    x: &mut [f64],
    ap: &mut [f64],
) -> f64 {
    use crate::grid::SharedMut;
    use crate::linalg::stencil::{dot_row, refresh_plane_halos, RowX};
    use rayon::prelude::*;
    let [nx, ny, nz] = grid.n;
    let [_, sy, sz] = grid.stride();
    let (pp, xp, app) = (SharedMut(p.as_mut_ptr()), SharedMut(x.as_mut_ptr()), SharedMut(ap.as_mut_ptr()));
    // The first iteration sets p = z exactly: what an earlier solve left in p must not enter,
    // not even as 0 · p (a non-finite p from a failed solve would poison every later one).
    let fresh = alpha_prev == 0.0 && beta == 0.0;
    // SAFETY (both closures): plane k of p, x and Ap is touched only by the task given k.
    let update = |k: usize| unsafe {
        for j in 0..ny {
            let s = grid.idx(0, j, k);
            let pr = std::slice::from_raw_parts_mut(pp.at(s), nx);
            let xr = std::slice::from_raw_parts_mut(xp.at(s), nx);
            let zr = &z[s..s + nx];
            if fresh {
                pr.copy_from_slice(zr);
            } else {
                for i in 0..nx {
                    xr[i] += alpha_prev * pr[i];
                    pr[i] = zr[i] + beta * pr[i];
                }
            }
        }
        if grid.periodic[0] || grid.periodic[1] {
            refresh_plane_halos(grid, pp, k);
        }
    };
    // SAFETY: planes k − 1..=k + 1 of p are updated and no longer written.
    let apply = |k: usize| unsafe {
        let mut sum = 0.0;
        for j in 0..ny {
            let s = grid.idx(0, j, k);
            let rc = op.row(s, nx, sy, sz);
            let rx = RowX::from_raw(pp.at(0) as *const f64, s, nx, sy, sz);
            let out = std::slice::from_raw_parts_mut(app.at(s), nx);
            for i in 0..nx {
                out[i] = rc.apply(&rx, i);
            }
            sum += dot_row(rx.c, out);
        }
        sum
    };
    let threads = rayon::current_num_threads().max(1);
    let slab = nz.div_ceil(threads).max(2);
    let slabs: Vec<(usize, usize)> = (0..nz).step_by(slab).map(|k0| (k0, (k0 + slab).min(nz))).collect();
    slabs.par_iter().for_each(|&(k0, k1)| {
        update(k0);
        if k1 - 1 > k0 {
            update(k1 - 1);
        }
    });
    if grid.periodic[2] {
        comm.exchange_halos(grid, p);
    }
    let mut parts = vec![0.0; nz];
    let parts_ptr = SharedMut(parts.as_mut_ptr());
    slabs.par_iter().for_each(|&(k0, k1)| {
        for k in k0..k1 {
            if k + 1 > k0 && k + 1 < k1 - 1 {
                update(k + 1);
            }
            // SAFETY: task of this slab writes parts[k] for its own planes only.
            unsafe { *parts_ptr.at(k) = apply(k) };
        }
    });
    parts.iter().sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::comm::Serial;

    /// A test operator on a non-periodic grid, filled cell by cell: `face(ijk, lower)` is the
    /// coefficient of the face between cell `ijk` and its lower neighbour `lower` along one
    /// axis, and `cell(ijk)` gives the cell's own diagonal term and right-hand side.
    pub(super) fn fill_operator(
        grid: &Grid,
        face: impl Fn([usize; 3], [usize; 3]) -> f64,
        cell: impl Fn([usize; 3]) -> (f64, f64),
    ) -> (Stencil7, Vec<f64>) {
        let n = grid.n;
        let mut op = Stencil7::zeros(grid);
        let mut b = grid.zeros();
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let c = grid.idx(i, j, k);
                    if i > 0 {
                        op.cx[c] = face([i, j, k], [i - 1, j, k]) as f32;
                    }
                    if j > 0 {
                        op.cy[c] = face([i, j, k], [i, j - 1, k]) as f32;
                    }
                    if k > 0 {
                        op.cz[c] = face([i, j, k], [i, j, k - 1]) as f32;
                    }
                    let (diag, rhs) = cell([i, j, k]);
                    op.diag[c] = diag as f32;
                    b[c] = rhs;
                }
            }
        }
        op.finish(grid);
        (op, b)
    }

    /// Variable-coefficient diffusion with a 10⁴ conductivity jump and Dirichlet faces:
    /// MG-PCG must converge to 1e-10 in few iterations and match the residual it reports.
    #[test]
    fn mgpcg_solves_jump_coefficient_problem() {
        let n = [24, 20, 28];
        let grid = Grid::new(n, 1.0, [0.0; 3], [false; 3], 1);
        let kfun = |[i, j, k]: [usize; 3]| if k < 14 && (i as f64 - 12.0).hypot(j as f64 - 10.0) > 5.0 { 1.0 } else { 1e-4 };
        let harmonic_mean = |a: f64, b: f64| 2.0 * a * b / (a + b);
        let (op, b) = fill_operator(
            &grid,
            |c, lower| harmonic_mean(kfun(c), kfun(lower)),
            |[i, j, k]| {
                let kc = kfun([i, j, k]);
                let mut diag = 1e-6;
                let mut rhs = 1e-3 * ((i * j + k) % 7) as f64;
                if k == 0 {
                    diag += 2.0 * kc; // Dirichlet bottom at 1
                    rhs += 2.0 * kc * 1.0;
                }
                if k == n[2] - 1 {
                    diag += 2.0 * kc; // Dirichlet top at 0
                }
                (diag, rhs)
            },
        );
        let mut mg = Multigrid::new(&grid, MultigridParams::default());
        mg.setup(&grid, &op);
        let mut pcg = Pcg::new(&grid);
        let mut x = grid.zeros();
        let tol = Tolerance { relative: 1e-10, absolute: 0.0, max_iterations: 100 };
        let stats = pcg.solve(&grid, &op, &mut mg, &Serial, &b, &mut x, tol);
        assert!(stats.converged, "{stats:?}");
        assert!(stats.iterations <= 40, "{stats:?}");
        let mut r = grid.zeros();
        let rr = op.residual(&grid, &x, &b, &mut r).sqrt();
        assert!(rr <= 1.01e-10 * stats.initial_residual, "true residual {rr} vs {stats:?}");
    }

    /// The pressure cycle ([`MultigridParams::pressure`]) on the shape of a track's half
    /// domain (64 × 12 × 24 cells: the first level coarsens only x, the second x and z): a pressure
    /// operator Δt/ρ with metal (ρ = 4000) under a light gas (ρ = 0.4, a density ratio of
    /// 10⁴) with a keyhole-like dent, open at the top. It must converge to 1e-10 in at most
    /// two thirds of the default cycle's iterations, to the same solution.
    #[test]
    fn the_pressure_cycle_pays_on_an_elongated_domain() {
        let n = [64, 12, 24];
        let grid = Grid::new(n, 1.0, [0.0; 3], [false; 3], 1);
        let rho = |i: usize, j: usize, k: usize| {
            let dent = (i as f64 - 20.0).hypot(j as f64) < 5.0 && k > 8;
            if k < 16 && !dent {
                4000.0
            } else {
                0.4
            }
        };
        let (op, b) = fill_operator(
            &grid,
            |[i, j, k], [li, lj, lk]| 2.0 / (rho(i, j, k) + rho(li, lj, lk)),
            |[i, j, k]| {
                // open top: p = 0 at the face
                let diag = if k == n[2] - 1 { 2.0 / rho(i, j, k) } else { 0.0 };
                (diag, ((i * 7 + j * 3 + k * 5) % 11) as f64 - 5.0)
            },
        );
        let tol = Tolerance { relative: 1e-10, absolute: 0.0, max_iterations: 200 };
        let solve = |params: MultigridParams| {
            let mut mg = Multigrid::new(&grid, params);
            mg.setup(&grid, &op);
            let mut x = grid.zeros();
            let stats = Pcg::new(&grid).solve(&grid, &op, &mut mg, &Serial, &b, &mut x, tol);
            assert!(stats.converged, "{stats:?}");
            (stats.iterations, x)
        };
        let (default_iterations, x_default) = solve(MultigridParams::default());
        let (pressure_iterations, x_pressure) = solve(MultigridParams::pressure());
        assert!(
            3 * pressure_iterations <= 2 * default_iterations,
            "pressure cycle {pressure_iterations} against the default's {default_iterations}"
        );
        let scale = x_default.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = x_default.iter().zip(&x_pressure).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(worst <= 1e-6 * scale, "solutions differ by {worst} (scale {scale})");
    }

    /// A solve of a non-finite right-hand side fails at once and leaves the solver usable: the
    /// next solve with the same scratch vectors converges to the same x as a fresh solver's
    /// (a stale non-finite search direction once stopped every later solve at its first
    /// iteration, as 0 · NaN is NaN).
    #[test]
    fn a_failed_solve_does_not_poison_the_next() {
        let n = [12, 10, 9];
        let grid = Grid::new(n, 1.0, [0.0; 3], [false; 3], 1);
        let (op, b) = fill_operator(&grid, |_, _| 1.0, |[i, j, k]| (0.01, ((i + 2 * j + 3 * k) % 5) as f64));
        let mut mg = Multigrid::new(&grid, MultigridParams::default());
        mg.setup(&grid, &op);
        let tol = Tolerance { relative: 1e-10, absolute: 0.0, max_iterations: 100 };
        let mut fresh_x = grid.zeros();
        let fresh = Pcg::new(&grid).solve(&grid, &op, &mut mg, &Serial, &b, &mut fresh_x, tol);
        assert!(fresh.converged, "{fresh:?}");
        let mut pcg = Pcg::new(&grid);
        let mut bad = b.clone();
        bad[grid.idx(3, 4, 5)] = f64::NAN;
        let mut x = grid.zeros();
        let failed = pcg.solve(&grid, &op, &mut mg, &Serial, &bad, &mut x, tol);
        assert!(!failed.converged && failed.iterations == 0, "{failed:?}");
        // what a failure inside the iteration would leave behind (in the interior cells:
        // the halos of non-periodic axes are never written)
        for k in 0..n[2] {
            for j in 0..n[1] {
                for c in grid.row(j, k) {
                    pcg.p[c] = f64::NAN;
                }
            }
        }
        let mut x = grid.zeros();
        let again = pcg.solve(&grid, &op, &mut mg, &Serial, &b, &mut x, tol);
        assert!(again.converged, "{again:?}");
        assert_eq!(again.iterations, fresh.iterations);
        let worst = x.iter().zip(&fresh_x).map(|(a, f)| (a - f).abs()).fold(0.0, f64::max);
        assert!(worst == 0.0, "differs from a fresh solver's x by {worst}");
    }

    /// Periodic axes, odd sizes and a one-cell axis (a 2D run) must all coarsen and converge.
    #[test]
    fn mgpcg_handles_periodic_odd_and_flat_grids() {
        for (n, periodic) in [([33, 1, 17], [false, true, false]), ([15, 9, 11], [true, true, true]), ([40, 6, 5], [true, false, false])] {
            let grid = Grid::new(n, 1.0, [0.0; 3], periodic, 1);
            let mut op = Stencil7::zeros(&grid);
            let mut b = grid.zeros();
            for k in 0..n[2] {
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        let c = grid.idx(i, j, k);
                        op.diag[c] = 0.01;
                        b[c] = (i as f64).sin() + (k as f64).cos();
                        for (a, arr) in [(0, &mut op.cx), (1, &mut op.cy), (2, &mut op.cz)] {
                            let idx = [i, j, k][a];
                            if n[a] > 1 && (idx > 0 || periodic[a]) {
                                arr[c] = 1.0;
                            }
                        }
                    }
                }
            }
            for k in 0..n[2] {
                for j in 0..n[1] {
                    if periodic[0] {
                        op.cx[grid.idx(n[0], j, k)] = 1.0;
                    }
                }
                for i in 0..n[0] {
                    if periodic[1] && n[1] > 1 {
                        op.cy[grid.idx(i, n[1], k)] = 1.0;
                    }
                }
            }
            for j in 0..n[1] {
                for i in 0..n[0] {
                    if periodic[2] {
                        op.cz[grid.idx(i, j, n[2])] = 1.0;
                    }
                }
            }
            op.finish(&grid);
            let mut mg = Multigrid::new(&grid, MultigridParams::default());
            mg.setup(&grid, &op);
            let mut x = grid.zeros();
            let stats = Pcg::new(&grid).solve(&grid, &op, &mut mg, &Serial, &b, &mut x, Tolerance::default());
            assert!(stats.converged && stats.iterations < 30, "{n:?} {stats:?}");
        }
    }
}

#[cfg(test)]
mod timing {
    use super::*;
    use crate::comm::Serial;

    /// Manual timing of the solver's passes on the 100³ bench operator:
    /// `cargo test --release --lib timing -- --ignored --nocapture` (`KH_N=60` for another size).
    #[test]
    #[ignore]
    fn pass_timings() {
        let n: usize = std::env::var("KH_N").ok().and_then(|v| v.parse().ok()).unwrap_or(100);
        let grid = Grid::new([n, n, n], 1e-5, [0.0; 3], [false; 3], 2);
        let (op, b) = super::tests::fill_operator(&grid, |_, _| 1e-10, |[_, _, k]| (1e-10, 1e-10 * (300.0 + k as f64)));
        let mut mg = Multigrid::new(&grid, MultigridParams::default());
        mg.setup(&grid, &op);
        let time = |name: &str, f: &mut dyn FnMut()| {
            f();
            let t0 = std::time::Instant::now();
            for _ in 0..20 {
                f();
            }
            println!("{name:<22} {:7.2} ms", t0.elapsed().as_secs_f64() / 20.0 * 1e3);
        };
        let (mut x, mut y, mut z, mut p, mut r) = (grid.zeros(), grid.zeros(), grid.zeros(), grid.zeros(), grid.zeros());
        time("apply_dot", &mut || {
            op.apply_dot(&grid, &b, &mut y);
        });
        time("residual", &mut || {
            op.residual(&grid, &b, &b, &mut y);
        });
        time("sweep", &mut || stencil::red_black_sweep(&op, &grid, &Serial, &mut x, &b, 0));
        time("V-cycle", &mut || {
            mg.precondition_dot(&grid, &op, &Serial, &b, &mut z);
        });
        time("apply_update", &mut || {
            apply_update(&grid, &op, &Serial, 0.5, 0.1, &b, &mut p, &mut x, &mut y);
        });
        r.copy_from_slice(&b);
        time("update_r", &mut || {
            update_r(&grid, 1e-3, &y, &mut r);
        });
        time("dot", &mut || {
            grid.dot(&b, &y);
        });
        time("copy", &mut || z.copy_from_slice(&b));
    }
}
