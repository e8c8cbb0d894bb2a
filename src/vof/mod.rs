//! Phase advection (Eq. 18): three volume fractions, metal α₁, vapour α₂ and ambient gas α₃,
//! with Σα = 1 kept exactly (α₃ = 1 − α₁ − α₂ after every step).
//!
//! Each phase is advected with the scheme its local Courant number calls for (§2.6 step 6):
//! geometric isoAdvector ([`isoadvector`]) where the step Courant number of the phase's
//! interface cells is at most one, bounded sub-cycled MULES ([`mules`]) above — or the scheme
//! forced by `[vof] scheme`. The vapour is bounded by the space the metal leaves,
//! 0 ≤ α₂ ≤ 1 − α₁.

pub mod geometry;
pub mod isoadvector;
pub mod mules;

use crate::grid::Grid;
use isoadvector::IsoAdvector;
use mules::Mules;

/// Which advection scheme a phase uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scheme {
    /// isoAdvector where the phase's interface Courant number is ≤ 1, MULES above.
    Auto,
    IsoAdvector,
    Mules,
}

/// What the advection of one step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VofReport {
    /// Scheme used for the metal and the vapour (true: isoAdvector).
    pub metal_geometric: bool,
    pub vapor_geometric: bool,
    /// Largest cell Courant number of the step.
    pub courant: f64,
    /// isoAdvector sub-steps the metal took (1 unless `time.metal_sub_cycles` > 1).
    pub metal_sub_steps: usize,
    /// Volumes clipped by the schemes' last-resort bounding, m³ (mass errors).
    pub metal_clipped: f64,
    pub vapor_clipped: f64,
    /// Surface cells of the metal.
    pub metal_surface_cells: usize,
    /// Volumes that left through open (outflow) boundary faces, m³.
    pub metal_outflow: f64,
    pub vapor_outflow: f64,
    /// Metal volume removed by evaporation and vapour volume formed by it, m³ (Eq. 18's
    /// ṁ_i/ρ_i sources).
    pub metal_evaporated: f64,
    pub vapor_formed: f64,
}

/// Work of the MULES sub-steps, in rows of cells along x × sub-steps (`summary.json`'s
/// `mules_rows`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct MulesRows {
    /// Rows a sub-step worked on: those holding the phase, and their four neighbour rows.
    pub worked: u64,
    /// Rows left out: none of the phase in them or their neighbour rows.
    pub skipped: u64,
    /// Gauss–Seidel sweeps of the semi-implicit steps' predictors (`vof.vapor_mules =
    /// "implicit"`; 0 otherwise).
    pub predictor_sweeps: u64,
    /// Cell sub-steps of the local sub-cycles' fast cells (cells × sub-steps; the slow
    /// cells' one step a step is in `worked`).
    pub fast_cell_steps: u64,
}

/// The mass transfer of evaporation over a step (Eq. 18's sources ṁ_i/ρ_i), on the cells
/// that have one.
pub struct MassTransfer<'a> {
    /// The evaporation units: (metal cell, vapour cell, metal mass rate (kg/s)).
    pub pairs: &'a [(usize, usize, f64)],
    /// Densities of metal and vapour, kg/m³.
    pub metal_density: f64,
    pub vapor_density: f64,
}

/// Advection scratch space and scheme choice.
pub struct Vof {
    pub scheme: Scheme,
    /// The vapour's MULES in one semi-implicit step ([`Mules::step_implicit`],
    /// `vof.vapor_mules = "implicit"`) instead of explicit sub-steps.
    pub vapor_implicit: bool,
    iso: IsoAdvector,
    mules: Mules,
    upper: Vec<f64>,
    /// Metal and vapour volume through each face during the last step, m³ (positive along
    /// +axis), kept when [`Vof::track_face_volumes`] was called: the energy equation moves
    /// each phase's enthalpy with them.
    pub face_volumes: Option<[[Vec<f64>; 3]; 2]>,
    /// Whether the vapour's face volumes are all zero already (no vapour last step).
    vapor_faces_zero: bool,
    /// Most isoAdvector sub-steps of the metal in a step (`time.metal_sub_cycles`) and the
    /// Courant number each keeps (`time.max_courant`).
    metal_sub_cycles: usize,
    sub_step_courant: f64,
    /// The fractions the last step's mass transfer changed: (cell, metal fraction removed,
    /// vapour fraction added).
    pub transfer: Vec<(usize, f64, f64)>,
}

impl Vof {
    pub fn new(grid: &Grid, scheme: Scheme) -> Self {
        Vof {
            scheme,
            vapor_implicit: false,
            iso: IsoAdvector::new(grid),
            mules: Mules::new(grid),
            upper: grid.zeros(),
            face_volumes: None,
            vapor_faces_zero: true,
            metal_sub_cycles: 1,
            sub_step_courant: 1.0,
            transfer: Vec::new(),
        }
    }

    /// Lets the metal's isoAdvector take up to `sub_cycles` sub-steps in a step, as many as
    /// keep each one's Courant number within `sub_step_courant` (1: one step, as built).
    pub fn sub_cycle_metal(&mut self, sub_step_courant: f64, sub_cycles: usize) {
        self.sub_step_courant = sub_step_courant;
        self.metal_sub_cycles = sub_cycles.max(1);
    }

    /// The MULES sub-steps' rows of cells worked and skipped since [`Vof::new`]
    /// (row-sub-steps; a row skipped holds none of the phase, nor do its neighbour rows).
    pub fn mules_rows(&self) -> MulesRows {
        MulesRows {
            worked: self.mules.rows_worked as u64,
            skipped: self.mules.rows_skipped as u64,
            predictor_sweeps: self.mules.predictor_sweeps as u64,
            fast_cell_steps: self.mules.fast_cell_steps as u64,
        }
    }

    /// Keeps the phase volumes through the faces of every step (see `face_volumes`).
    pub fn track_face_volumes(&mut self, grid: &Grid) {
        let faces = || [grid.zeros(), grid.zeros(), grid.zeros()];
        self.face_volumes = Some([faces(), faces()]);
    }

    /// Advances the three fractions by `dt` (s) with face fluxes `flux` (m³/s) and, where
    /// evaporation runs, its mass transfer (whose volume sources the fluxes' divergence
    /// carries).
    #[allow(clippy::too_many_arguments)]
    pub fn advect(
        &mut self,
        grid: &Grid,
        metal: &mut [f64],
        vapor: &mut [f64],
        gas: &mut [f64],
        flux: &[Vec<f64>; 3],
        dt: f64,
        transfer: Option<&MassTransfer>,
    ) -> VofReport {
        self.transfer.clear();
        let courant = isoadvector::courant(grid, flux, dt);
        // §2.6 step (6): the metal's scheme by its own Courant number, that of the cells
        // that hold metal; the fast vapour elsewhere and the crumbs it carries do not count
        // (switching the whole metal to MULES for a crumb smears the melt's surface, and the
        // heated smear runs away; isoAdvector's bounding clips what a crumb overshoots, which
        // the metal's mass error shows)
        let metal_courant = if courant <= 1.0 && self.metal_sub_cycles == 1 {
            courant
        } else {
            let held: &[f64] = metal;
            isoadvector::courant_where(grid, flux, dt, |c| held[c] > crate::flow::ns::METAL_CELL)
        };
        // with `time.metal_sub_cycles`, as many isoAdvector sub-steps as keep each within
        // max_courant (interIsoFoam's nAlphaSubCycles), at most that many
        let sub_steps = if self.metal_sub_cycles > 1 {
            ((metal_courant / self.sub_step_courant).ceil() as usize).clamp(1, self.metal_sub_cycles)
        } else {
            1
        };
        let geometric = match self.scheme {
            Scheme::IsoAdvector => true,
            Scheme::Mules => false,
            Scheme::Auto => metal_courant / sub_steps as f64 <= 1.0,
        };
        let mut report = VofReport { courant, metal_geometric: geometric, metal_sub_steps: 1, ..Default::default() };
        let mut faces = self.face_volumes.take();
        if geometric && sub_steps == 1 {
            let r = self.iso.step(grid, metal, flux, dt);
            report.metal_clipped = r.clipped_volume;
            report.metal_surface_cells = r.surface_cells;
            report.metal_outflow = r.outflow_volume;
            if let Some(f) = faces.as_mut() {
                std::mem::swap(&mut f[0], &mut self.iso.dv);
            }
        } else if geometric {
            // the sub-steps' face volumes add up to the step's (what the energy moves with)
            report.metal_sub_steps = sub_steps;
            for m in 0..sub_steps {
                let r = self.iso.step(grid, metal, flux, dt / sub_steps as f64);
                report.metal_clipped += r.clipped_volume;
                report.metal_surface_cells = r.surface_cells;
                report.metal_outflow += r.outflow_volume;
                if let Some(f) = faces.as_mut() {
                    for (total, sub) in f[0].iter_mut().zip(&self.iso.dv) {
                        if m == 0 {
                            total.copy_from_slice(sub);
                        } else {
                            total.iter_mut().zip(sub).for_each(|(t, v)| *t += v);
                        }
                    }
                }
            }
        } else {
            let r = self.mules.step(grid, metal, flux, dt, None, faces.as_mut().map(|f| &mut f[0]), &mut []);
            report.metal_clipped = r.clipped_volume;
            report.metal_outflow = r.outflow_volume;
        }
        // evaporation's metal loss (Eq. 18, ṁ₁/ρ₁), at most what the cell holds, and the
        // vapour of exactly that mass in the unit's vapour cell (ṁ₂ = −ṁ₁, Eq. 2)
        if let Some(t) = transfer {
            let vol = grid.cell_volume();
            let mut slot = std::collections::HashMap::new();
            for &(i, k, rate) in t.pairs {
                let removed = (rate * dt / (t.metal_density * vol)).min(metal[i].max(0.0));
                if removed <= 0.0 {
                    continue;
                }
                metal[i] -= removed;
                report.metal_evaporated += removed * vol;
                for (c, dm, dv) in [(i, removed, 0.0), (k, 0.0, removed * t.metal_density / t.vapor_density)] {
                    let at = *slot.entry(c).or_insert_with(|| {
                        self.transfer.push((c, 0.0, 0.0));
                        self.transfer.len() - 1
                    });
                    self.transfer[at].1 += dm;
                    self.transfer[at].2 += dv;
                }
            }
            grid.fill_zero_gradient_halos(metal);
        }
        let mut sources_applied = false;
        // the vapour: only where there is some
        let any_vapor = grid.max(vapor) > 0.0 || !self.transfer.is_empty();
        if any_vapor {
            let vapor_geometric = match self.scheme {
                Scheme::IsoAdvector => true,
                Scheme::Mules | Scheme::Auto => false,
            };
            report.vapor_geometric = vapor_geometric;
            for (u, m) in self.upper.iter_mut().zip(metal.iter()) {
                *u = (1.0 - m).max(0.0);
            }
            if vapor_geometric {
                let r = self.iso.step(grid, vapor, flux, dt);
                report.vapor_clipped = r.clipped_volume;
                report.vapor_outflow = r.outflow_volume;
                if let Some(f) = faces.as_mut() {
                    std::mem::swap(&mut f[1], &mut self.iso.dv);
                }
                // keep within the space left by the metal, passing overshoots on
                report.vapor_clipped += mules::restore_bounds(grid, vapor, Some(&self.upper));
                grid.fill_zero_gradient_halos(vapor);
            } else {
                // the vapour formed enters within the sub-steps (Eq. 18's source)
                let mut sources: Vec<(usize, f64, f64)> = self.transfer.iter().map(|&(c, _, added)| (c, added / dt, 0.0)).collect();
                let r = if self.vapor_implicit {
                    self.mules.step_implicit(grid, vapor, flux, dt, Some(&self.upper), faces.as_mut().map(|f| &mut f[1]), &mut sources)
                } else {
                    self.mules.step(grid, vapor, flux, dt, Some(&self.upper), faces.as_mut().map(|f| &mut f[1]), &mut sources)
                };
                report.vapor_clipped = r.clipped_volume;
                report.vapor_outflow = r.outflow_volume;
                for (entry, &(_, _, added)) in self.transfer.iter_mut().zip(&sources) {
                    report.vapor_formed += added * grid.cell_volume();
                    entry.2 = added;
                }
                sources_applied = true;
            }
        } else if let (Some(f), false) = (faces.as_mut(), self.vapor_faces_zero) {
            for a in &mut f[1] {
                a.iter_mut().for_each(|v| *v = 0.0);
            }
        }
        // the vapour formed (Eq. 18, ṁ₂/ρ₂) (MULES adds it within its sub-steps); what does
        // not fit in its cell (full of vapour already) goes on to the neighbours with room
        if !self.transfer.is_empty() && !sources_applied {
            let mut overfull = false;
            for entry in &self.transfer {
                let c = entry.0;
                vapor[c] += entry.2;
                report.vapor_formed += entry.2 * grid.cell_volume();
                overfull |= vapor[c] > self.upper[c];
            }
            if overfull {
                report.vapor_clipped += mules::restore_bounds(grid, vapor, Some(&self.upper));
            }
            grid.fill_zero_gradient_halos(vapor);
        }
        self.vapor_faces_zero = !any_vapor;
        self.face_volumes = faces;
        for ((g, m), v) in gas.iter_mut().zip(metal.iter()).zip(vapor.iter()) {
            *g = 1.0 - m - v;
        }
        report
    }
}

/// Net phase volume out through the non-periodic boundary faces, m³, from the face volumes
/// `dv` of a step (m³, positive along +axis). Closed faces carry no flux, so this is what
/// the open (outflow) faces let out.
pub fn boundary_outflow(grid: &Grid, dv: &[Vec<f64>; 3]) -> f64 {
    let mut out = 0.0;
    for a in (0..3).filter(|&a| !grid.periodic[a]) {
        let high = grid.n[a] * grid.stride()[a];
        out += grid.low_layer(a).map(|low| dv[a][low + high] - dv[a][low]).sum::<f64>();
    }
    out
}

/// Volume of a phase in the interior cells, m³.
pub fn phase_volume(grid: &Grid, alpha: &[f64]) -> f64 {
    grid.sum(alpha) * grid.cell_volume()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flow::prescribed::PrescribedFlow;
    use crate::initial::{apply_regions, Phase, Region, Shape};

    /// Translating a sphere diagonally by a whole number of cells through a periodic box
    /// and back returns it with the volume conserved to rounding.
    #[test]
    fn uniform_translation_conserves_volume_and_keeps_bounds() {
        let n = 24;
        let g = Grid::new([n, n, n], 1.0 / n as f64, [0.0; 3], [true; 3], 2);
        let (mut m, mut ga, mut v, mut t) = (g.zeros(), g.filled(1.0), g.zeros(), g.zeros());
        apply_regions(
            &g,
            &[Region { shape: Shape::Sphere { center: [0.5; 3], radius: 0.2 }, phase: Phase::Metal, temperature: None }],
            &mut m,
            &mut ga,
            &mut v,
            &mut t,
        );
        let v0 = phase_volume(&g, &m);
        let mut flux = [g.zeros(), g.zeros(), g.zeros()];
        PrescribedFlow::Uniform { velocity: [1.0, 0.5, 0.25] }.face_fluxes(&g, 0.0, &mut flux);
        let mut vof = Vof::new(&g, Scheme::IsoAdvector);
        let dt = 0.4 / n as f64; // Courant 0.7
        for _ in 0..60 {
            let r = vof.advect(&g, &mut m, &mut v, &mut ga, &flux, dt, None);
            assert!(r.metal_clipped.abs() < 1e-12 * v0, "{r:?}");
        }
        assert!((phase_volume(&g, &m) / v0 - 1.0).abs() < 1e-12);
        assert!(m.iter().all(|&a| (-1e-12..=1.0 + 1e-12).contains(&a)));
    }

    /// `time.metal_sub_cycles`: a step at Courant 0.9 with sub-steps of at most 0.5 takes two
    /// isoAdvector sub-steps, which give the bits of two half steps, with face volumes that
    /// add up to theirs; a step at 0.4 is not split, and with sub-cycling off a step is one.
    #[test]
    fn metal_sub_cycles_are_half_steps() {
        let n = 20;
        let g = Grid::new([n, n, n], 1.0 / n as f64, [0.0; 3], [true; 3], 2);
        let (mut m, mut ga, mut v, mut t) = (g.zeros(), g.filled(1.0), g.zeros(), g.zeros());
        apply_regions(
            &g,
            &[Region { shape: Shape::Sphere { center: [0.5; 3], radius: 0.25 }, phase: Phase::Metal, temperature: None }],
            &mut m,
            &mut ga,
            &mut v,
            &mut t,
        );
        let mut flux = [g.zeros(), g.zeros(), g.zeros()];
        PrescribedFlow::Uniform { velocity: [1.0, 0.5, 0.3] }.face_fluxes(&g, 0.0, &mut flux);
        let dt = 0.5 / n as f64; // Courant 0.9 (the sum of the outflow faces)
        assert!((isoadvector::courant(&g, &flux, dt) - 0.9).abs() < 1e-12);
        let (v0, m0, ga0) = (phase_volume(&g, &m), m.clone(), ga.clone());
        // reference: two plain half steps
        let mut plain = Vof::new(&g, Scheme::Auto);
        plain.track_face_volumes(&g);
        let (mut m_ref, mut ga_ref, mut v_ref) = (m0.clone(), ga0.clone(), v.clone());
        let mut faces_ref = [g.zeros(), g.zeros(), g.zeros()];
        for _ in 0..2 {
            let r = plain.advect(&g, &mut m_ref, &mut v_ref, &mut ga_ref, &flux, 0.5 * dt, None);
            assert_eq!(r.metal_sub_steps, 1);
            for (total, half) in faces_ref.iter_mut().zip(&plain.face_volumes.as_ref().unwrap()[0]) {
                total.iter_mut().zip(half).for_each(|(a, b)| *a += b);
            }
        }
        let mut sub = Vof::new(&g, Scheme::Auto);
        sub.track_face_volumes(&g);
        sub.sub_cycle_metal(0.5, 4);
        let r = sub.advect(&g, &mut m, &mut v, &mut ga, &flux, dt, None);
        assert_eq!((r.metal_sub_steps, r.metal_geometric), (2, true), "{r:?}");
        assert!(m.iter().zip(&m_ref).all(|(a, b)| a == b), "the sub-steps are the half steps");
        let faces = &sub.face_volumes.as_ref().unwrap()[0];
        let scale = g.cell_volume();
        for (a, b) in faces.iter().zip(&faces_ref) {
            assert!(a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-14 * scale), "face volumes add up");
        }
        assert!((phase_volume(&g, &m) / v0 - 1.0).abs() < 1e-12);
        assert!(m.iter().all(|&a| (-1e-12..=1.0 + 1e-12).contains(&a)));
        // a slower step is not split; without sub-cycling a step at 0.9 is one
        let r = sub.advect(&g, &mut m, &mut v, &mut ga, &flux, 0.4 * dt, None);
        assert_eq!(r.metal_sub_steps, 1);
        let r = plain.advect(&g, &mut m, &mut v, &mut ga, &flux, dt, None);
        assert_eq!((r.metal_sub_steps, r.metal_geometric), (1, true));
    }

    /// Evaporation into a vapour cell without room for all of its vapour (filled by vapour
    /// already there): the vapour that does not fit goes on to the neighbours with room,
    /// so metal + vapour mass is exact, nothing is clipped and no cell exceeds its cap.
    #[test]
    fn vapour_without_room_goes_to_the_neighbours() {
        for scheme in [Scheme::IsoAdvector, Scheme::Mules] {
            for vapour_before in [1.0, 0.9, 0.5] {
                let g = Grid::new([4, 1, 4], 1e-6, [0.0; 3], [true, true, false], 2);
                let (mut m, mut v, mut ga) = (g.zeros(), g.zeros(), g.filled(1.0));
                let (metal_cell, vapor_cell) = (g.idx(1, 0, 1), g.idx(1, 0, 2));
                m[metal_cell] = 0.5;
                v[vapor_cell] = vapour_before;
                for c in 0..g.len() {
                    ga[c] = 1.0 - m[c] - v[c];
                }
                let (rho_m, rho_v) = (4000.0, 0.1);
                // the unit removes 1e-5 of the metal cell: 0.4 of the vapour cell's volume
                let removed = 1e-5;
                let dt = 1e-9;
                let rate = removed * rho_m * g.cell_volume() / dt;
                let pairs = [(metal_cell, vapor_cell, rate)];
                let transfer = MassTransfer { pairs: &pairs, metal_density: rho_m, vapor_density: rho_v };
                let flux = [g.zeros(), g.zeros(), g.zeros()];
                let mass = |m: &[f64], v: &[f64]| phase_volume(&g, m) * rho_m + phase_volume(&g, v) * rho_v;
                let before = mass(&m, &v);
                let mut vof = Vof::new(&g, scheme);
                let r = vof.advect(&g, &mut m, &mut v, &mut ga, &flux, dt, Some(&transfer));
                let case = format!("{scheme:?}, vapour {vapour_before}");
                assert!((mass(&m, &v) - before).abs() < 1e-12 * before, "{case}: metal + vapour mass");
                assert!((m[metal_cell] - (0.5 - removed)).abs() < 1e-15, "{case}: {}", m[metal_cell]);
                assert!((r.vapor_formed - 0.4 * g.cell_volume()).abs() < 1e-12 * g.cell_volume(), "{case}: {r:?}");
                assert!(r.vapor_clipped.abs() < 1e-12 * g.cell_volume(), "{case}: {r:?}");
                assert!((0..g.len()).all(|c| v[c] <= 1.0 - m[c] + 1e-14 && v[c] >= -1e-14), "{case}");
                assert!((v[vapor_cell] - (vapour_before + 0.4).min(1.0)).abs() < 1e-12, "{case}: {}", v[vapor_cell]);
            }
        }
    }

    /// Metal and vapour in contact in a uniform flow for 40 steps at the given largest cell
    /// Courant number with `scheme`: asserts Σα = 1 to rounding and 0 ≤ α_vapour ≤ 1 − α_metal
    /// in every step; returns the relative volume changes of metal and vapour, the vapour
    /// volume the scheme reports as clipped (relative), and whether the last step used the
    /// geometric scheme (metal, vapour).
    fn three_phase_run(scheme: Scheme, courant: f64) -> (f64, f64, f64, (bool, bool)) {
        let n = 24;
        let g = Grid::new([n, n, n], 1.0 / n as f64, [0.0; 3], [true; 3], 2);
        let (mut m, mut ga, mut v, mut t) = (g.zeros(), g.filled(1.0), g.zeros(), g.zeros());
        apply_regions(
            &g,
            &[
                Region { shape: Shape::Sphere { center: [0.3, 0.5, 0.5], radius: 0.18 }, phase: Phase::Metal, temperature: None },
                Region { shape: Shape::Sphere { center: [0.62, 0.5, 0.5], radius: 0.15 }, phase: Phase::Vapor, temperature: None },
            ],
            &mut m,
            &mut ga,
            &mut v,
            &mut t,
        );
        let (m0, v0) = (phase_volume(&g, &m), phase_volume(&g, &v));
        let mut flux = [g.zeros(), g.zeros(), g.zeros()];
        PrescribedFlow::Uniform { velocity: [1.0, 0.3, -0.2] }.face_fluxes(&g, 0.0, &mut flux);
        let mut vof = Vof::new(&g, scheme);
        // largest cell Courant Σ|φ_out|Δt/V = 1.5 u Δt/h
        let dt = courant / (1.5 * n as f64);
        let mut clipped = 0.0;
        let mut used = (true, true);
        for _ in 0..40 {
            let r = vof.advect(&g, &mut m, &mut v, &mut ga, &flux, dt, None);
            clipped += r.vapor_clipped;
            used = (r.metal_geometric, r.vapor_geometric);
            for k in 0..n {
                for j in 0..n {
                    for c in g.row(j, k) {
                        // the gas is 1 − α_metal − α_vapour: the sum is one to rounding
                        assert!((m[c] + v[c] + ga[c] - 1.0).abs() <= 2.0 * f64::EPSILON, "Σα at cell {c}");
                        assert!(m[c] >= -1e-12 && v[c] >= -1e-12 && v[c] <= 1.0 - m[c] + 1e-12, "bounds at {c}: {} {}", m[c], v[c]);
                    }
                }
            }
        }
        (phase_volume(&g, &m) / m0 - 1.0, (phase_volume(&g, &v) - v0) / v0, clipped / v0, used)
    }

    /// Co = 1.6, auto: MULES for both. Where the numerically diffused phases overlap, the
    /// vapour above 1 − α_metal is passed on to the neighbours instead of clipped (clipping
    /// lost 3.5 % of it here).
    #[test]
    fn three_phases_at_courant_above_one_stay_bounded_and_conserved() {
        let (dm, dv, clipped, geometric) = three_phase_run(Scheme::Auto, 1.6);
        assert_eq!(geometric, (false, false));
        assert!(dm.abs() < 1e-10 && dv.abs() < 1e-8, "metal {dm:e}, vapour {dv:e}");
        // what is lost is what the report says was clipped
        assert!((dv - clipped).abs() < 1e-12, "{dv:e} against {clipped:e}");
    }

    /// Co = 0.8 with isoAdvector forced for both phases.
    #[test]
    fn three_phases_by_isoadvector_stay_bounded_and_conserved() {
        let (dm, dv, _, geometric) = three_phase_run(Scheme::IsoAdvector, 0.8);
        assert_eq!(geometric, (true, true));
        assert!(dm.abs() < 1e-12 && dv.abs() < 1e-12, "metal {dm:e}, vapour {dv:e}");
    }

    /// A metal sphere (isoAdvector) and a vapour sphere (MULES) carried by a uniform flow out
    /// through the open high-x face of a box: what is inside plus what the reports say left
    /// is the initial volume, all of it leaves, and nothing but gas comes in at the low face.
    #[test]
    fn phases_leave_through_open_faces_and_are_accounted_for() {
        let n = 20;
        let g = Grid::new([n, n, n], 1.0 / n as f64, [0.0; 3], [false; 3], 2);
        let (mut m, mut ga, mut v, mut t) = (g.zeros(), g.filled(1.0), g.zeros(), g.zeros());
        let regions = [
            Region { shape: Shape::Sphere { center: [0.7, 0.3, 0.5], radius: 0.15 }, phase: Phase::Metal, temperature: None },
            Region { shape: Shape::Sphere { center: [0.7, 0.7, 0.5], radius: 0.15 }, phase: Phase::Vapor, temperature: None },
        ];
        apply_regions(&g, &regions, &mut m, &mut ga, &mut v, &mut t);
        let (m0, v0) = (phase_volume(&g, &m), phase_volume(&g, &v));
        let mut flux = [g.zeros(), g.zeros(), g.zeros()];
        // along x only: the y and z boundary faces carry nothing
        PrescribedFlow::Uniform { velocity: [1.0, 0.0, 0.0] }.face_fluxes(&g, 0.0, &mut flux);
        let mut vof = Vof::new(&g, Scheme::Auto);
        let (mut m_out, mut v_out) = (0.0, 0.0);
        let dt = 0.7 / n as f64;
        for step in 0..40 {
            // metal at Co = 0.7 by isoAdvector; the vapour always by MULES
            let r = vof.advect(&g, &mut m, &mut v, &mut ga, &flux, dt, None);
            assert!(r.metal_geometric && !r.vapor_geometric);
            m_out += r.metal_outflow;
            v_out += r.vapor_outflow;
            let (dm, dv) = (phase_volume(&g, &m) + m_out - m0, phase_volume(&g, &v) + v_out - v0);
            assert!(dm.abs() < 1e-12 * m0 && dv.abs() < 1e-12 * v0, "step {step}: metal {dm:e}, vapour {dv:e}");
            for c in (0..n).flat_map(|k| (0..n).map(move |j| (j, k))).map(|(j, k)| g.idx(0, j, k)) {
                assert!(m[c] == 0.0 && v[c] < 1e-14, "step {step}: inflow cell has metal {} vapour {}", m[c], v[c]);
            }
        }
        // the spheres started within 0.45 of the open face and moved 1.4
        assert!(phase_volume(&g, &m) < 1e-12 * m0 && phase_volume(&g, &v) < 1e-6 * v0, "{} {}", phase_volume(&g, &m), phase_volume(&g, &v));
        assert!((m_out / m0 - 1.0).abs() < 1e-12, "{}", m_out / m0);
    }
}

#[cfg(test)]
mod deformation {
    use super::*;
    use crate::flow::prescribed::PrescribedFlow;
    use crate::initial::{apply_regions, Phase, Region, Shape};

    /// LeVeque's 3D deformation at n³: returns (L1 shape error, volume drift, seconds).
    pub fn run(n: usize, scheme: Scheme) -> (f64, f64, f64) {
        let g = Grid::new([n, n, n], 1.0 / n as f64, [0.0; 3], [false; 3], 2);
        let (mut m, mut ga, mut v, mut t) = (g.zeros(), g.filled(1.0), g.zeros(), g.zeros());
        apply_regions(
            &g,
            &[Region { shape: Shape::Sphere { center: [0.35; 3], radius: 0.15 }, phase: Phase::Metal, temperature: None }],
            &mut m,
            &mut ga,
            &mut v,
            &mut t,
        );
        let m0 = m.clone();
        let v0 = phase_volume(&g, &m);
        let flow = crate::flow::prescribed::PrescribedFluxes::new(PrescribedFlow::Vortex3d { period: 3.0 }, &g);
        let dt = 0.0025 * 64.0 / n as f64;
        let steps = (3.0 / dt).round() as usize;
        let mut flux = [g.zeros(), g.zeros(), g.zeros()];
        let mut vof = Vof::new(&g, scheme);
        let start = std::time::Instant::now();
        for s in 0..steps {
            flow.fill((s as f64 + 0.5) * dt, &mut flux);
            vof.advect(&g, &mut m, &mut v, &mut ga, &flux, dt, None);
        }
        let secs = start.elapsed().as_secs_f64();
        let mut err = 0.0;
        for k in 0..n {
            for j in 0..n {
                for c in g.row(j, k) {
                    err += (m[c] - m0[c]).abs();
                }
            }
        }
        (err * g.cell_volume() / v0, phase_volume(&g, &m) / v0 - 1.0, secs)
    }

    #[test]
    #[ignore]
    fn leveque_report() {
        for n in [32, 64] {
            let (e, d, s) = run(n, Scheme::IsoAdvector);
            println!("n={n} L1={e:.4e} drift={d:.2e} secs={s:.2}");
        }
    }
}
