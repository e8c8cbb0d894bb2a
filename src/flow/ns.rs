//! Incompressible, variable-density, variable-viscosity Navier–Stokes on the staggered
//! (MAC) grid (Eq. 20 without the thermal terms): velocity components on the faces, pressure
//! at cell centres.
//!
//! One step (§2.6 step 8), after the phases have been advected and the properties updated:
//!
//! ```text
//!   ρ_f (u** − uⁿ)/Δt = −ρ_f (uⁿ·∇)uⁿ + ∇·(μ∇u**)                      (viscosity implicit)
//!   u* = u** + Δt (g + f_σ/ρ_f)                                         (face accelerations)
//!   ∇·(Δt/ρ_f ∇p) = ∇·u* − S                                           (projection)
//!   uⁿ⁺¹ = u* − Δt/ρ_f ∇p
//! ```
//!
//! with ρ = Σα_i ρ_i and μ = Σα_i μ_i (Eq. 1), ρ_f the arithmetic face mean, S = Σ ṁ_i/ρ_i the
//! divergence source of evaporation (zero until it exists). Surface tension is the CSF term of
//! Eq. 20 with the 2ρ/ρ_sum weighting written as the exact gradient σκ ∇G(α₁),
//! G(α) = ∫₀^α 2ρ(a)/ρ_sum da, evaluated at the faces like ∇p: the discrete pressure can
//! balance it exactly (balanced force), so a drop at rest stays at rest up to the error of
//! the curvature. The viscous term is Eq. 20's ∇·(μ∇u) for each component, solved with the
//! multigrid-preconditioned conjugate gradients of [`crate::linalg`]; so is the pressure.

use super::curvature::curvature;
use crate::case::FaceKind;
use crate::comm::Communicator;
use crate::grid::{Grid, SharedMut, SharedMut32};
use crate::linalg::{Multigrid, MultigridParams, Pcg, SolveStats, Stencil7, Tolerance};
use rayon::prelude::*;

/// Cells with more metal than this count as metal cells for the step's Courant limit
/// (`max_courant`); VOF crumbs carried by the vapour do not.
pub const METAL_CELL: f64 = 1e-3;

/// Constant phase properties of an isothermal flow (SI).
#[derive(Clone, Copy, Debug)]
pub struct FluidProperties {
    /// Densities of metal, gas, vapour, kg/m³.
    pub density: [f64; 3],
    /// Viscosities of metal, gas, vapour, Pa s.
    pub viscosity: [f64; 3],
    /// Surface tension of the metal–gas interface, N/m (0: off).
    pub surface_tension: f64,
}

/// Parameters of the flow solver.
#[derive(Clone, Debug)]
pub struct FlowParams {
    /// Gravity, m/s².
    pub gravity: [f64; 3],
    /// Kind of each face (x_min … z_max).
    pub faces: [FaceKind; 6],
    /// Pressure solve: residual relative to ‖rhs‖.
    pub pressure_tolerance: f64,
    /// Viscous solves: residual relative to ‖rhs‖.
    pub viscous_tolerance: f64,
    /// Most CG iterations per solve.
    pub max_iterations: usize,
    /// Semi-Lagrangian momentum advection (stable at any Courant number) in place of the
    /// explicit first-order upwind.
    pub semi_lagrangian: bool,
    /// With `semi_lagrangian`: the departure velocity weighted by the face densities of
    /// its stencil, Σ w ρ u / Σ w ρ (the heavy phase does not take up the light phase's
    /// velocity across an interface), in place of the plain trilinear Σ w u.
    pub mass_weighted_departure: bool,
    /// The shear stress's viscosity on a cell edge as the harmonic mean of the four cells
    /// around it (layers in series), in place of their arithmetic mean.
    pub harmonic_edge_viscosity: bool,
    /// Flux-form transport of the momentum with the phase advection's mass fluxes
    /// ([`FlowSolver::set_phase_transport`]), the semi-Lagrangian value (with
    /// `semi_lagrangian`, `mass_weighted_departure`) where a control volume would send out
    /// more mass than it holds.
    pub conservative_momentum: bool,
}

/// Outcome of one flow step.
#[derive(Clone, Debug, Default)]
pub struct FlowReport {
    pub pressure: SolveStats,
    pub viscous: [SolveStats; 3],
    /// Largest face speed after the step, m/s.
    pub max_speed: f64,
    /// Wall time of surface tension, momentum predictor and projection, s.
    pub seconds: [f64; 3],
}

/// The solver of one velocity component on its face grid.
struct Component {
    /// Whether the component is solved (false: identically zero, a flat 2D axis).
    active: bool,
    /// The face grid: unknown faces as cells (halo 1).
    grid: Grid,
    /// First unknown face index along the component's axis (0 periodic, 1 walls).
    offset: usize,
    op: Stencil7,
    mg: Multigrid,
    pcg: Pcg,
    rhs: Vec<f64>,
    x: Vec<f64>,
}

/// Scratch space and solvers of the flow (allocated once).
pub struct FlowSolver {
    grid: Grid,
    pub params: FlowParams,
    pub props: FluidProperties,
    rho: Vec<f64>,
    mu: Vec<f64>,
    /// Darcy damping coefficient of each cell, kg/(m³ s) (Eq. 20; zero without the energy
    /// equation): implicit in the predictor, and in the Δt/ρ of the projection as
    /// Δt/(ρ + Δt D), so the solid is held against every force, pressure included.
    darcy: Vec<f64>,
    /// Surface tension of each cell at its temperature, N/m (Eq. 23), when set by
    /// [`FlowSolver::set_thermal_properties`]; otherwise the constant of `props`.
    sigma: Option<Vec<f64>>,
    /// Whether the Marangoni stress (Eq. 20, third term) acts (it needs σ(T)).
    pub marangoni: bool,
    /// Recoil pressure of each cell at its temperature, Pa (Eq. 20, fourth term), when set
    /// by [`FlowSolver::set_thermal_properties`].
    recoil: Option<Vec<f64>>,
    /// Density change of each cell's metal from the flow's constant metal density,
    /// α₁ (ρ₁(T) − ρ₁), kg/m³: its weight is the buoyancy (Boussinesq), when set.
    buoyancy: Option<Vec<f64>>,
    /// Evaporation's coupling (Eqs. 3, 5, 6, 18), when it runs: see [`FlowSolver::set_evaporation`].
    evaporation: Option<EvaporationCoupling>,
    /// Interface curvature of the metal, 1/m (output field).
    pub curvature: Vec<f64>,
    force: [Vec<f64>; 3],
    p_op: Stencil7,
    p_mg: Multigrid,
    p_pcg: Pcg,
    p_rhs: Vec<f64>,
    comps: Vec<Component>,
    /// Whether every face is closed (the pressure is then defined up to a constant).
    closed: bool,
    /// Which faces (x_min … z_max) are open: outflow faces, where the pressure is fixed to
    /// zero and the normal velocity is free.
    open: [bool; 6],
    /// The step of the last pressure operator, s.
    dt: f64,
    /// The mass fluxes of the step's phase advection, with `conservative_momentum`.
    transport: Option<PhaseTransport>,
    /// The faces of metal that took the conservative transport and that fell back, so far.
    momentum_faces: [std::sync::atomic::AtomicU64; 2],
}

/// What the phase advection of a step moved, for the conservative momentum transport.
struct PhaseTransport {
    /// Density of each cell at the step start, kg/m³ (Eq. 1 with the start's fractions).
    density_start: Vec<f64>,
    /// Mass through each face during the step, kg (positive along +axis): each phase's
    /// volume through the face times its density.
    mass: [Vec<f64>; 3],
}

/// What evaporation gives the flow each step.
struct EvaporationCoupling {
    /// Divergence source Σ ṁ_i/ρ_i per cell, 1/s (Eq. 18).
    divergence: Vec<f64>,
    /// Cells with a body force (the recoil's reaction on the vapour, Eq. 3): (cell, N/m³).
    forces: Vec<(usize, [f64; 3])>,
    /// K_IB ū_t per cell of the inner boundary, kg/(m² s²) (Eq. 5's reference velocity;
    /// zero elsewhere), cell-centred.
    darcy_target: [Vec<f64>; 3],
    /// The cells whose `darcy_target` is set.
    target_cells: Vec<usize>,
}

impl FlowSolver {
    pub fn new(grid: &Grid, params: FlowParams, props: FluidProperties) -> Self {
        let mut comps = Vec::new();
        for a in 0..3 {
            let periodic = grid.periodic[a];
            let active = !(grid.n[a] == 1 && periodic);
            let mut n = grid.n;
            let offset = if periodic { 0 } else { 1 };
            n[a] = if periodic { grid.n[a] } else { grid.n[a].saturating_sub(1).max(1) };
            let coupled = [0, 1, 2].map(|b| grid.periodic[b] && n[b] > 1);
            let g = Grid::new(n, grid.cell, grid.origin, coupled, 1);
            comps.push(Component {
                active: active && (periodic || grid.n[a] > 1),
                op: Stencil7::zeros(&g),
                mg: Multigrid::new(&g, MultigridParams::default()),
                pcg: Pcg::new(&g),
                rhs: g.zeros(),
                x: g.zeros(),
                grid: g,
                offset,
            });
        }
        let coupled = [0, 1, 2].map(|b| grid.periodic[b] && grid.n[b] > 1);
        let pg = Grid::new(grid.n, grid.cell, grid.origin, coupled, grid.halo);
        let open = params.faces.map(|f| f == FaceKind::Outflow);
        let closed = !open.iter().any(|&o| o);
        FlowSolver {
            rho: grid.zeros(),
            mu: grid.zeros(),
            darcy: grid.zeros(),
            sigma: None,
            marangoni: true,
            recoil: None,
            buoyancy: None,
            evaporation: None,
            curvature: grid.zeros(),
            force: [grid.zeros(), grid.zeros(), grid.zeros()],
            p_op: Stencil7::zeros(&pg),
            p_mg: Multigrid::new(&pg, MultigridParams::pressure()),
            p_pcg: Pcg::new(&pg),
            p_rhs: grid.zeros(),
            comps,
            closed,
            open,
            dt: 0.0,
            transport: None,
            momentum_faces: Default::default(),
            grid: pg,
            params,
            props,
        }
    }

    /// Updates ρ and μ from the phase fractions (Eq. 1).
    pub fn update_properties(&mut self, metal: &[f64], gas: &[f64], vapor: &[f64]) {
        let p = &self.props;
        for c in 0..self.grid.len() {
            let a = [metal[c], gas[c], vapor[c]];
            self.rho[c] = a[0] * p.density[0] + a[1] * p.density[1] + a[2] * p.density[2];
            self.mu[c] = a[0] * p.viscosity[0] + a[1] * p.viscosity[1] + a[2] * p.viscosity[2];
        }
        self.grid.fill_zero_gradient_halos(&mut self.rho);
        self.grid.fill_zero_gradient_halos(&mut self.mu);
    }

    /// The mass the step's phase advection moved, for the conservative momentum transport
    /// (`conservative_momentum`; call after the advection, before [`FlowSolver::step`]):
    /// the fractions of the step start, each phase's volume through the faces (metal,
    /// vapour; m³) and the volume fluxes the advection used (m³/s) over `dt` (s). The gas
    /// takes the rest of each face's volume.
    pub fn set_phase_transport(&mut self, start: [&[f64]; 3], face_volumes: &[[Vec<f64>; 3]; 2], flux: &[Vec<f64>; 3], dt: f64) {
        if !self.params.conservative_momentum {
            return;
        }
        let len = self.grid.len();
        let t = self.transport.get_or_insert_with(|| PhaseTransport {
            density_start: vec![0.0; len],
            mass: [vec![0.0; len], vec![0.0; len], vec![0.0; len]],
        });
        let [rm, rg, rv] = self.props.density;
        let [metal, gas, vapor] = start;
        t.density_start.par_iter_mut().enumerate().for_each(|(c, rho)| *rho = metal[c] * rm + gas[c] * rg + vapor[c] * rv);
        for a in 0..3 {
            let (dm, dv, phi) = (&face_volumes[0][a], &face_volumes[1][a], &flux[a]);
            t.mass[a].par_iter_mut().enumerate().for_each(|(f, m)| {
                let total = phi[f] * dt;
                *m = rm * dm[f] + rv * dv[f] + rg * (total - dm[f] - dv[f]);
            });
        }
    }

    /// The temperature-dependent properties of a run with the energy equation, after
    /// [`FlowSolver::update_properties`]: `cell(c)` gives [viscosity (Pa s), surface tension
    /// (N/m), Darcy coefficient (kg/(m³ s)), recoil pressure (Pa), buoyant density change
    /// α₁(ρ₁(T) − ρ₁) (kg/m³)] of cell c.
    pub fn set_thermal_properties(&mut self, cell: impl Fn(usize) -> [f64; 5] + Sync) {
        let g = self.grid.clone();
        let sigma = self.sigma.get_or_insert_with(|| g.zeros());
        let recoil = self.recoil.get_or_insert_with(|| g.zeros());
        let buoyancy = self.buoyancy.get_or_insert_with(|| g.zeros());
        let ptrs = [
            SharedMut(self.mu.as_mut_ptr()),
            SharedMut(sigma.as_mut_ptr()),
            SharedMut(self.darcy.as_mut_ptr()),
            SharedMut(recoil.as_mut_ptr()),
            SharedMut(buoyancy.as_mut_ptr()),
        ];
        (0..g.n[2]).into_par_iter().for_each(|k| {
            for j in 0..g.n[1] {
                for c in g.row(j, k) {
                    let values = cell(c);
                    for (p, v) in ptrs.iter().zip(values) {
                        // SAFETY: plane k is written by this task only.
                        unsafe { *p.at(c) = v };
                    }
                }
            }
        });
        g.fill_zero_gradient_halos(&mut self.mu);
        g.fill_zero_gradient_halos(sigma);
        g.fill_zero_gradient_halos(&mut self.darcy);
        g.fill_zero_gradient_halos(recoil);
        g.fill_zero_gradient_halos(buoyancy);
    }

    /// Evaporation's terms for the coming step, after the properties: the divergence source
    /// of Eq. 18, the recoil's reaction on the generated vapour (Eq. 3), and on the inner
    /// boundary the pressure drop −K_IB (u − ū_t) (implicit, like the Darcy damping) with
    /// the density ρ̄_t/2 (Eqs. 5, 6).
    pub fn set_evaporation(&mut self, ev: &crate::evaporation::Evaporation) {
        let g = self.grid.clone();
        let coupling = self.evaporation.get_or_insert_with(|| EvaporationCoupling {
            divergence: g.zeros(),
            forces: Vec::new(),
            darcy_target: [g.zeros(), g.zeros(), g.zeros()],
            target_cells: Vec::new(),
        });
        for &c in &coupling.target_cells {
            for t in &mut coupling.darcy_target {
                t[c] = 0.0;
            }
        }
        coupling.target_cells.clear();
        coupling.divergence.copy_from_slice(&ev.divergence);
        coupling.forces.clear();
        for &c in ev.cells() {
            let f = [ev.vapor_force[0][c], ev.vapor_force[1][c], ev.vapor_force[2][c]];
            if f != [0.0; 3] {
                coupling.forces.push((c, f));
            }
        }
        let k_ib = ev.params.inner_boundary_permeability;
        for &(c, u, rho) in &ev.inner_boundary {
            self.rho[c] = rho;
            self.darcy[c] += k_ib;
            for a in 0..3 {
                coupling.darcy_target[a][c] = k_ib * u[a];
            }
            coupling.target_cells.push(c);
        }
    }

    /// Viscous dissipation μ (∇u + ∇uᵀ) : ∇u of each cell (Eq. 24, third term), W/m³, into
    /// `out`, from the face velocities (m/s) and the cells' viscosities of the last step:
    /// normal strain rates across each cell exactly, shear rates by central differences of
    /// the cell-centred velocities (one-sided at non-periodic sides). Returns ∫Φ dV, W.
    pub fn dissipation(&self, velocity: &[Vec<f64>; 3], out: &mut [f64]) -> f64 {
        let g = &self.grid;
        let (n, s, h) = (g.n, g.stride(), g.cell);
        let centre = |a: usize, c: usize| 0.5 * (velocity[a][c] + velocity[a][c + s[a]]);
        let ptr = SharedMut(out.as_mut_ptr());
        let mu = &self.mu;
        let total: f64 = (0..n[2])
            .into_par_iter()
            .map(|k| {
                let mut sum = 0.0;
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        let ijk = [i, j, k];
                        let c = g.idx(i, j, k);
                        // ∂u_a/∂x_b
                        let mut grad = [[0.0; 3]; 3];
                        for a in 0..3 {
                            for b in 0..3 {
                                if n[b] == 1 {
                                    continue;
                                }
                                grad[a][b] = if a == b {
                                    (velocity[a][c + s[a]] - velocity[a][c]) / h
                                } else {
                                    let lo_in = ijk[b] > 0 || g.periodic[b];
                                    let hi_in = ijk[b] + 1 < n[b] || g.periodic[b];
                                    let lo = if ijk[b] > 0 { c - s[b] } else { c + (n[b] - 1) * s[b] };
                                    let hi = if ijk[b] + 1 < n[b] { c + s[b] } else { c - (n[b] - 1) * s[b] };
                                    match (lo_in, hi_in) {
                                        (true, true) => (centre(a, hi) - centre(a, lo)) / (2.0 * h),
                                        (true, false) => (centre(a, c) - centre(a, lo)) / h,
                                        (false, true) => (centre(a, hi) - centre(a, c)) / h,
                                        (false, false) => 0.0,
                                    }
                                };
                            }
                        }
                        let mut phi = 0.0;
                        for a in 0..3 {
                            phi += 2.0 * grad[a][a] * grad[a][a];
                            for b in a + 1..3 {
                                let shear = grad[a][b] + grad[b][a];
                                phi += shear * shear;
                            }
                        }
                        let value = mu[c] * phi;
                        // SAFETY: cell c belongs to plane k, written by this task only.
                        unsafe { *ptr.at(c) = value };
                        sum += value;
                    }
                }
                sum
            })
            .sum();
        total * g.cell_volume()
    }

    /// The cell densities ρ = Σα_i ρ_i (Eq. 1) of the coming step, kg/m³.
    /// σ(T) of every cell (N/m), when the energy equation sets it (Eq. 23).
    #[cfg(test)]
    pub(crate) fn surface_tension_field(&self) -> Option<&[f64]> {
        self.sigma.as_deref()
    }

    pub fn density(&self) -> &[f64] {
        &self.rho
    }

    /// Evaporation's body forces (Eq. 3) at the faces: each cell's force split between its
    /// two faces per axis (momentum is conserved).
    fn add_evaporation_forces(&mut self) {
        let Some(ev) = self.evaporation.as_ref() else { return };
        let g = &self.grid;
        let (n, s) = (g.n, g.stride());
        for &(c, f) in &ev.forces {
            let ijk = g.position(c);
            for a in 0..3 {
                if n[a] == 1 || f[a] == 0.0 {
                    continue;
                }
                // low face of c, and its high face (the low face of the next cell; on a
                // periodic axis the last cell's high face is stored as the first cell's low)
                if ijk[a] > 0 || g.periodic[a] {
                    self.force[a][c] += 0.5 * f[a];
                }
                if ijk[a] + 1 < n[a] {
                    self.force[a][c + s[a]] += 0.5 * f[a];
                } else if g.periodic[a] {
                    self.force[a][c - (n[a] - 1) * s[a]] += 0.5 * f[a];
                }
            }
        }
        for a in 0..3 {
            if g.periodic[a] && n[a] > 1 {
                g.copy_periodic_faces(&mut self.force[a], a);
            }
        }
    }

    /// Buoyancy of the metal (Boussinesq): the weight of α₁(ρ₁(T) − ρ₁) at each face, added
    /// to the face forces, N/m³ (the constant-density weight is the gravity term).
    fn add_buoyancy(&mut self) {
        let Some(drho) = self.buoyancy.as_ref() else { return };
        let g = &self.grid;
        let (n, s) = (g.n, g.stride());
        for a in 0..3 {
            let ga = self.params.gravity[a];
            if n[a] == 1 || ga == 0.0 {
                continue;
            }
            g.par_planes_mut(&mut self.force[a], |k, plane| {
                let p0 = g.plane_start(k);
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        let ijk = [i, j, k];
                        if ijk[a] == 0 && !g.periodic[a] {
                            continue;
                        }
                        let c = g.idx(i, j, k);
                        let l = if ijk[a] == 0 { c + (n[a] - 1) * s[a] } else { c - s[a] };
                        plane[c - p0] += 0.5 * (drho[l] + drho[c]) * ga;
                    }
                }
            });
            if g.periodic[a] {
                g.copy_periodic_faces(&mut self.force[a], a);
            }
        }
    }

    /// Largest surface tension in the domain, N/m.
    fn sigma_max(&self) -> f64 {
        match &self.sigma {
            Some(s) => self.grid.max_planes(|k| {
                let mut m: f64 = 0.0;
                for j in 0..self.grid.n[1] {
                    for c in self.grid.row(j, k) {
                        m = m.max(s[c]);
                    }
                }
                m
            }),
            None => self.props.surface_tension,
        }
    }

    /// Δt·D at face between cells `l` and `r` added to ρ_f: the effective density of the
    /// implicit Darcy damping, kg/m³.
    #[inline]
    fn darcy_density(&self, l: usize, r: usize, dt: f64) -> f64 {
        0.5 * dt * (self.darcy[l] + self.darcy[r])
    }

    /// The inner boundary's K_IB ū_t at the face between cells `l` and `r` along `a`,
    /// N/m³ (Eq. 5's reference velocity; zero without evaporation).
    #[inline]
    fn darcy_target(&self, a: usize, l: usize, r: usize) -> f64 {
        match &self.evaporation {
            Some(e) if !e.target_cells.is_empty() => 0.5 * (e.darcy_target[a][l] + e.darcy_target[a][r]),
            _ => 0.0,
        }
    }

    /// Largest stable step: advective (Courant `max_courant` in cells that hold metal,
    /// `max_gas_courant` in the others) and capillary limits, s, and which of them it is.
    pub fn step_limit(
        &self,
        velocity: &[Vec<f64>; 3],
        metal: &[f64],
        max_courant: f64,
        max_gas_courant: f64,
    ) -> (f64, crate::simulation::StepLimit) {
        use crate::simulation::StepLimit;
        let h = self.grid.cell;
        let s = self.grid.stride();
        let (metal_rate, gas_rate) = self.grid.max_planes_pair(|k| {
            let (mut m, mut gm): (f64, f64) = (0.0, 0.0);
            for j in 0..self.grid.n[1] {
                for c in self.grid.row(j, k) {
                    let mut out = 0.0;
                    for a in 0..3 {
                        out += (-velocity[a][c]).max(0.0) + velocity[a][c + s[a]].max(0.0);
                    }
                    if metal[c] > METAL_CELL {
                        m = m.max(out / h);
                    } else {
                        gm = gm.max(out / h);
                    }
                }
            }
            (m, gm)
        });
        let limit = |rate: f64, courant: f64| if rate > 0.0 { courant / rate } else { f64::INFINITY };
        let sigma = self.sigma_max();
        let cap = if sigma > 0.0 {
            ((self.props.density[0] + self.props.density[1]) * h.powi(3) / (4.0 * std::f64::consts::PI * sigma)).sqrt()
        } else {
            f64::INFINITY
        };
        [
            (limit(metal_rate, max_courant), StepLimit::MetalCourant),
            (limit(gas_rate, max_gas_courant), StepLimit::GasCourant),
            (cap, StepLimit::Capillary),
        ]
        .into_iter()
        .fold((f64::INFINITY, StepLimit::Capillary), |a, b| if b.0 < a.0 { b } else { a })
    }

    /// One step of `dt` (s): velocity (face layout, m/s) and pressure (Pa) updated in place.
    pub fn step(
        &mut self,
        comm: &dyn Communicator,
        metal: &[f64],
        velocity: &mut [Vec<f64>; 3],
        pressure: &mut [f64],
        dt: f64,
    ) -> FlowReport {
        let mut report = FlowReport::default();
        let clock = std::time::Instant::now();
        self.surface_tension(metal);
        self.add_buoyancy();
        self.add_evaporation_forces();
        self.pressure_operator(dt);
        report.seconds[0] = clock.elapsed().as_secs_f64();
        let clock = std::time::Instant::now();
        for a in 0..3 {
            report.viscous[a] = self.predict(comm, a, velocity, dt);
        }
        report.seconds[1] = clock.elapsed().as_secs_f64();
        let clock = std::time::Instant::now();
        report.pressure = self.project(comm, velocity, pressure);
        report.seconds[2] = clock.elapsed().as_secs_f64();
        report.max_speed = (0..3).map(|a| self.grid.max_planes(|k| face_max(&self.grid, &velocity[a], k))).fold(0.0, f64::max);
        report
    }

    /// The net surface force on the domain, N (Σ of the face forces times the cell volume):
    /// of the normal part σκ∇G alone, and with the Marangoni stress (`marangoni` on). For a
    /// closed interface the exact total is zero; a diagnostic of the discretisation (it
    /// overwrites the force field, which the next step recomputes).
    pub(crate) fn net_surface_force(&mut self, metal: &[f64]) -> ([f64; 3], [f64; 3]) {
        let vol = self.grid.cell_volume();
        let keep = self.marangoni;
        self.marangoni = false;
        self.surface_tension(metal);
        let normal = [0, 1, 2].map(|a| self.force[a].iter().sum::<f64>() * vol);
        self.marangoni = keep;
        self.surface_tension(metal);
        let total = [0, 1, 2].map(|a| self.force[a].iter().sum::<f64>() * vol);
        (normal, total)
    }

    /// The net recoil force on the metal, N: Σ over the faces of p_r ∇G(α₁) (Eq. 20, fourth
    /// term) times the cell volume, as the surface force adds it. A diagnostic.
    pub(crate) fn net_recoil_force(&self, metal: &[f64]) -> [f64; 3] {
        let Some(pr) = self.recoil.as_ref() else { return [0.0; 3] };
        let (rm, rg) = (self.props.density[0], self.props.density[1]);
        let g_of = |a: f64| 2.0 / (rm + rg) * (rg * a + 0.5 * (rm - rg) * a * a);
        let (n, s, h) = (self.grid.n, self.grid.stride(), self.grid.cell);
        let mut total = [0.0; 3];
        for (a, sum) in total.iter_mut().enumerate() {
            if n[a] == 1 {
                continue;
            }
            for k in 0..n[2] {
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        let ijk = [i, j, k];
                        if ijk[a] == 0 && !self.grid.periodic[a] {
                            continue;
                        }
                        let c = self.grid.idx(i, j, k);
                        let l = if ijk[a] == 0 { c + (n[a] - 1) * s[a] } else { c - s[a] };
                        *sum += recoil_at_face(pr[l], pr[c], metal[l], metal[c], (rm, rg)) * (g_of(metal[c]) - g_of(metal[l])) / h;
                    }
                }
            }
            *sum *= h * h * h;
        }
        total
    }

    /// Surface-tension force per unit volume on the faces, N/m³.
    fn surface_tension(&mut self, metal: &[f64]) {
        let sigma = self.props.surface_tension;
        for f in &mut self.force {
            f.iter_mut().for_each(|v| *v = 0.0);
        }
        let recoil_on = self.recoil.as_ref().is_some_and(|r| self.grid.max(r) > 0.0);
        if self.sigma_max() <= 0.0 && !recoil_on {
            return;
        }
        curvature(&self.grid, metal, &mut self.curvature);

        let (rm, rg) = (self.props.density[0], self.props.density[1]);
        let sum = rm + rg;
        // G(α) = ∫₀^α 2ρ(a)/ρ_sum da with ρ(a) = ρ_g + a (ρ_m − ρ_g)
        let g_of = |a: f64| 2.0 / sum * (rg * a + 0.5 * (rm - rg) * a * a);
        let grid = &self.grid;
        let s = grid.stride();
        let h = grid.cell;
        let n = grid.n;
        let (curvature, sigma_cells, marangoni) = (&self.curvature, self.sigma.as_deref(), self.marangoni);
        let recoil = self.recoil.as_deref().filter(|_| recoil_on);
        for a in 0..3 {
            if n[a] == 1 {
                continue;
            }
            grid.par_planes_mut(&mut self.force[a], |k, plane| {
                let p0 = grid.plane_start(k);
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        let ijk = [i, j, k];
                        if ijk[a] == 0 && !grid.periodic[a] {
                            continue;
                        }
                        let c = grid.idx(i, j, k);
                        let l = if ijk[a] == 0 { c + (n[a] - 1) * s[a] } else { c - s[a] };
                        let (kl, kr) = (curvature[l], curvature[c]);
                        let kappa = match (kl != 0.0, kr != 0.0) {
                            (true, true) => 0.5 * (kl + kr),
                            (true, false) => kl,
                            (false, true) => kr,
                            _ => 0.0,
                        };
                        let mut f = 0.0;
                        if kappa != 0.0 {
                            // σ at the face: the mean of the two cells' σ(T) (Eq. 23), or the constant
                            let sigma_f = sigma_cells.map_or(sigma, |s| 0.5 * (s[l] + s[c]));
                            f = sigma_f * kappa * (g_of(metal[c]) - g_of(metal[l])) / h;
                        }
                        if let (true, Some(sg)) = (marangoni, sigma_cells) {
                            f += marangoni_face(metal, sg, c, l, a, s, h, (rm, rg));
                        }
                        if let Some(pr) = recoil {
                            // Eq. 20, fourth term: p_r n |∇α₁| 2ρ/ρ_sum = p_r ∇G(α₁), pushing
                            // the surface into the metal (n points into it), with p_r at the face
                            // weighted by the cells' densities
                            let p_face = recoil_at_face(pr[l], pr[c], metal[l], metal[c], (rm, rg));
                            f += p_face * (g_of(metal[c]) - g_of(metal[l])) / h;
                        }
                        plane[c - p0] = f;
                    }
                }
            });
            if grid.periodic[a] {
                grid.copy_periodic_faces(&mut self.force[a], a);
            }
        }
    }

    /// Face velocity of component `a` at face (i, j, k) — possibly outside the domain, where
    /// the boundary conditions give it: 0 on closed faces normal to `a`, and the mirror of
    /// the inside value (−u no-slip, +u slip) for tangential ghosts.
    fn face_value(&self, velocity: &[Vec<f64>; 3], a: usize, q: [isize; 3]) -> f64 {
        let n = self.grid.n;
        let mut q = q;
        let mut sign = 1.0;
        for b in 0..3 {
            let nb = n[b] as isize;
            let max = if b == a { nb } else { nb - 1 };
            if self.grid.periodic[b] {
                q[b] = q[b].rem_euclid(nb);
                continue;
            }
            if q[b] < 0 || q[b] > max {
                let face = if q[b] < 0 { 2 * b } else { 2 * b + 1 };
                if b == a {
                    if !self.open[face] {
                        return 0.0; // beyond a closed normal boundary face
                    }
                    // beyond an open face: zero gradient, the boundary face's own value
                    q[b] = if q[b] < 0 { 0 } else { nb };
                } else {
                    sign *= match self.params.faces[face] {
                        FaceKind::Wall => -1.0,
                        _ => 1.0,
                    };
                    q[b] = if q[b] < 0 { -q[b] - 1 } else { 2 * max - q[b] + 1 };
                }
            }
            if b == a && ((q[b] == 0 && !self.open[2 * b]) || (q[b] == nb && !self.open[2 * b + 1])) {
                return 0.0; // on a closed normal boundary face
            }
        }
        sign * velocity[a][self.grid.idx_signed(q[0], q[1], q[2])]
    }

    /// Semi-Lagrangian advection of component `a` at its face `q` between cells `l` and
    /// `r`: uⁿ_a at the departure point x_f − Δt uⁿ(x_f), trilinear on the a-face lattice
    /// (boundary ghosts as [`FlowSolver::face_value`] gives them), m/s. The face's velocity
    /// vector takes the other components as the mean of the four faces around it.
    fn departure_value(&self, vel: &[Vec<f64>; 3], a: usize, q: [isize; 3], l: usize, r: usize, dt: f64) -> f64 {
        let g = &self.grid;
        let (n, s, h) = (g.n, g.stride(), g.cell);
        let mut base = q;
        let mut w = [0.0; 3];
        for b in 0..3 {
            if n[b] == 1 && g.periodic[b] {
                continue;
            }
            let ub = if b == a {
                vel[a][r]
            } else {
                let sb = s[b];
                0.25 * (vel[b][l] + vel[b][r] + vel[b][l + sb] + vel[b][r + sb])
            };
            let mut x = q[b] as f64 - ub * dt / h;
            if !g.periodic[b] {
                x = x.clamp(-1.0, n[b] as f64 + 1.0);
            }
            // floor: truncation where x ≥ 0 (the common case; without SSE4.1 f64::floor
            // is a library call)
            let f = if x >= 0.0 { (x as isize) as f64 } else { x.floor() };
            base[b] = f as isize;
            w[b] = x - f;
        }
        // fast path: every corner used is an interior face of the a-lattice (normal faces
        // 1..n−1 along a, cells 0..n−1 across), where face_value is the stored value itself
        let interior = (0..3).all(|b| {
            let (lo, hi) = if b == a { (1, n[b] as isize - 1) } else { (0, n[b] as isize - 1) };
            base[b] >= lo && base[b] <= hi && (w[b] == 0.0 || base[b] < hi)
        });
        let va = &vel[a];
        // interior corners are read by their linear index: the base's, plus the stride of
        // each axis taken
        let first = if interior { g.idx_signed(base[0], base[1], base[2]) } else { 0 };
        // with mass_weighted_departure each corner is weighted by its face density too:
        // Σ w ρ u / Σ w ρ, the momentum per mass at the departure point. Across a melt–vapour
        // interface (density ratio 2e4) the plain Σ w u hands a melt face a share of the
        // vapour's speed each step, and at hundreds of m/s that share tears melt off; with the
        // densities it is the vapour's momentum that is handed over, 2e4 times less.
        let mass_weighted = self.params.mass_weighted_departure;
        let (mut value, mut mass) = (0.0, 0.0);
        for corner in 0..8usize {
            let mut at = base;
            let mut offset = 0;
            let mut weight = 1.0;
            for b in 0..3 {
                if (corner >> b) & 1 == 1 {
                    weight *= w[b];
                    at[b] += 1;
                    offset += s[b];
                } else {
                    weight *= 1.0 - w[b];
                }
            }
            if weight == 0.0 {
                continue;
            }
            let u = if interior { va[first + offset] } else { self.face_value(vel, a, at) };
            if mass_weighted {
                let rho = if interior {
                    let f = first + offset;
                    0.5 * (self.rho[f - s[a]] + self.rho[f])
                } else {
                    self.face_density(a, at)
                };
                value += weight * rho * u;
                mass += weight * rho;
            } else {
                value += weight * u;
            }
        }
        if !mass_weighted {
            value
        } else if mass > 0.0 {
            value / mass
        } else {
            0.0
        }
    }

    /// Conservative transport of component `a` at its face `q` (field index `fc`, cells `l`
    /// and `fc` on either side): the momentum per mass (m/s) its control volume (the half
    /// cells on either side of the face) holds after the step's mass fluxes have carried
    /// momentum through its six faces, first-order upwind,
    ///
    ///   u* = (m⁰ uⁿ + Σ_in M u_upwind − Σ_out M uⁿ) / (m⁰ + Σ_in M − Σ_out M),
    ///
    /// with m⁰ = ρ⁰_f V the volume's mass at the step start and M the mass through each of
    /// its faces: along `a` the mean of the two a-faces of the cell it crosses, across `a`
    /// the mean of the two cells' faces it halves. Their sum is the mean of the two cells'
    /// mass balances, so the volume's mass moves exactly as the phase advection moved the
    /// cells' (Rudman 1998; Arrufat et al., Computers & Fluids 2021). `None` where the
    /// volume would send out more mass than it holds (the update would no longer be a mean of
    /// the velocities carried).
    ///
    /// `counts` tallies the faces of metal (start density above 1 % of the metal's) that
    /// took the transport and that did not.
    fn conservative_value(&self, vel: &[Vec<f64>; 3], a: usize, q: [isize; 3], fc: usize, l: usize, counts: &mut [u64; 2]) -> Option<f64> {
        let t = self.transport.as_ref()?;
        let g = &self.grid;
        let (n, h) = (g.n, g.cell);
        let vol = h * h * h;
        let u0 = vel[a][fc];
        let m0 = 0.5 * (t.density_start[l] + t.density_start[fc]) * vol;
        if m0 <= 0.0 {
            return None;
        }
        let shifted = |b: usize, by: isize| {
            let mut p = q;
            p[b] += by;
            p
        };
        let (mut momentum, mut mass, mut out) = (m0 * u0, m0, 0.0);
        for b in 0..3 {
            if n[b] == 1 {
                continue; // a flat axis: what leaves through one face comes back through the other
            }
            let mb = &t.mass[b];
            // mass into the volume through its low face and out through its high face, kg
            let (m_lo, m_hi) = if b == a {
                let (lo, hi) = (self.cell_index(shifted(a, -1)), self.cell_index(shifted(a, 1)));
                (0.5 * (mb[lo] + mb[fc]), 0.5 * (mb[fc] + mb[hi]))
            } else {
                let (l_hi, r_hi) = (self.cell_index(shifted_cell(q, a, b)), self.cell_index(shifted(b, 1)));
                (0.5 * (mb[l] + mb[fc]), 0.5 * (mb[l_hi] + mb[r_hi]))
            };
            let u_lo = if m_lo > 0.0 { self.face_value(vel, a, shifted(b, -1)) } else { u0 };
            let u_hi = if m_hi < 0.0 { self.face_value(vel, a, shifted(b, 1)) } else { u0 };
            momentum += m_lo * u_lo - m_hi * u_hi;
            mass += m_lo - m_hi;
            out += m_hi.max(0.0) + (-m_lo).max(0.0);
        }
        let carried = (out <= m0 && mass > 0.0).then(|| momentum / mass);
        if m0 > 0.01 * self.props.density[0] * vol {
            counts[usize::from(carried.is_none())] += 1;
        }
        carried
    }

    /// The faces of metal that took the conservative momentum transport and that fell back
    /// to the semi-Lagrangian value, since the solver was made (`conservative_momentum`).
    pub fn conservative_faces(&self) -> [u64; 2] {
        [0, 1].map(|i| self.momentum_faces[i].load(std::sync::atomic::Ordering::Relaxed))
    }

    /// Viscosity of the shear stress on a cell edge from the four cells around it, Pa s:
    /// their mean, or with `harmonic_edge_viscosity` their harmonic mean (the stress across
    /// layers in series, exact for an interface along the edge).
    #[inline]
    fn edge_viscosity(&self, mu: [f64; 4]) -> f64 {
        if self.params.harmonic_edge_viscosity {
            4.0 / (1.0 / mu[0] + 1.0 / mu[1] + 1.0 / mu[2] + 1.0 / mu[3])
        } else {
            0.25 * (mu[0] + mu[1] + mu[2] + mu[3])
        }
    }

    /// Density of the face of component `a` at signed face-grid index `at`, kg/m³: the mean
    /// of its two cells, with indices outside the domain clamped to the nearest cell
    /// (wrapped across periodic axes).
    fn face_density(&self, a: usize, at: [isize; 3]) -> f64 {
        let g = &self.grid;
        let cell = |mut q: [isize; 3]| {
            for b in 0..3 {
                let nb = g.n[b] as isize;
                q[b] = if g.periodic[b] { q[b].rem_euclid(nb) } else { q[b].clamp(0, nb - 1) };
            }
            g.idx(q[0] as usize, q[1] as usize, q[2] as usize)
        };
        let mut low = at;
        low[a] -= 1;
        0.5 * (self.rho[cell(low)] + self.rho[cell(at)])
    }

    /// The face of component `a` at index `ijk` of its face grid (first unknown face `off`
    /// along `a`): its grid index `f`, field index, the cell on its low side as signed
    /// indices and that cell's field index (through the boundary mapping of `cell_index`).
    #[inline]
    fn component_face(&self, a: usize, off: usize, ijk: [usize; 3]) -> ([usize; 3], usize, [isize; 3], usize) {
        let mut f = ijk;
        f[a] += off;
        let fc = self.grid.idx(f[0], f[1], f[2]);
        let mut left = [f[0] as isize, f[1] as isize, f[2] as isize];
        left[a] -= 1;
        (f, fc, left, self.cell_index(left))
    }

    /// Momentum predictor of component `a`: implicit viscosity, explicit advection,
    /// gravity and surface tension.
    fn predict(&mut self, comm: &dyn Communicator, a: usize, velocity: &mut [Vec<f64>; 3], dt: f64) -> SolveStats {
        if !self.comps[a].active {
            velocity[a].iter_mut().for_each(|v| *v = 0.0);
            return SolveStats { converged: true, ..Default::default() };
        }
        let g = &self.grid;
        let n = g.n;
        let s = g.stride();
        let h = g.cell;
        let vol = h * h * h;
        let cg = self.comps[a].grid.clone();
        let off = self.comps[a].offset;
        // the component's buffers, reused every step
        let mut op = std::mem::replace(&mut self.comps[a].op, Stencil7::empty());
        let mut rhs = std::mem::take(&mut self.comps[a].rhs);
        let mut x = std::mem::take(&mut self.comps[a].x);
        for arr in [&mut op.diag, &mut op.cx, &mut op.cy, &mut op.cz] {
            arr.iter_mut().for_each(|v| *v = 0.0);
        }
        let ptr = (
            SharedMut32(op.diag.as_mut_ptr()),
            SharedMut32(op.cx.as_mut_ptr()),
            SharedMut32(op.cy.as_mut_ptr()),
            SharedMut32(op.cz.as_mut_ptr()),
            SharedMut(rhs.as_mut_ptr()),
            SharedMut(x.as_mut_ptr()),
        );
        let this = &*self;
        let vel: &[Vec<f64>; 3] = velocity;
        (0..cg.n[2]).into_par_iter().for_each(|kk| {
            let (pd, px, py, pz, pr, pxx) = ptr;
            let mut counts = [0u64; 2];
            for jj in 0..cg.n[1] {
                for ii in 0..cg.n[0] {
                    let (f, fc, left, l) = this.component_face(a, off, [ii, jj, kk]);
                    let r = fc;
                    let rho_f = 0.5 * (this.rho[l] + this.rho[r]);
                    let c = cg.idx(ii, jj, kk);
                    // fast path: a face whose whole stencil is inside the domain needs no
                    // boundary logic (same arithmetic as the general path below)
                    let interior = (0..3).all(|b| {
                        if n[b] == 1 {
                            true
                        } else if b == a {
                            f[b] >= 2 && f[b] + 2 <= n[b]
                        } else {
                            f[b] >= 1 && f[b] + 2 <= n[b]
                        }
                    });
                    if interior {
                        let va = &vel[a];
                        let u = va[fc];
                        let mut adv = 0.0;
                        // storage plus the implicit Darcy damping (Eq. 20)
                        let diag = (rho_f + this.darcy_density(l, r, dt)) * vol / dt;
                        for b in 0..3 {
                            if n[b] == 1 {
                                continue;
                            }
                            let sb = s[b];
                            if !this.params.semi_lagrangian {
                                // first-order upwind (uⁿ·∇)uⁿ (the semi-Lagrangian carry
                                // below needs none of it)
                                let ub = if b == a {
                                    u
                                } else {
                                    let vb = &vel[b];
                                    0.25 * (vb[l] + vb[fc] + vb[l + sb] + vb[fc + sb])
                                };
                                if ub != 0.0 {
                                    let un = if ub > 0.0 { va[fc - sb] } else { va[fc + sb] };
                                    adv += ub * if ub > 0.0 { u - un } else { un - u } / h;
                                }
                            }
                            // viscous coupling to the low neighbour along b (Eq. 20: ∇·(μ∇u)),
                            // stored on this cell's low side
                            let mu_lo = if b == a {
                                this.mu[l]
                            } else {
                                this.edge_viscosity([this.mu[l], this.mu[r], this.mu[l - sb], this.mu[r - sb]])
                            };
                            let arr = [ptr.1, ptr.2, ptr.3][b];
                            // SAFETY: entry c belongs to plane kk, written by this task only.
                            unsafe { *arr.at(c) = (mu_lo * h) as f32 };
                        }
                        let q = [f[0] as isize, f[1] as isize, f[2] as isize];
                        let carried = if let Some(v) = this.conservative_value(vel, a, q, fc, l, &mut counts) {
                            v
                        } else if this.params.semi_lagrangian {
                            this.departure_value(vel, a, q, l, fc, dt)
                        } else {
                            u - dt * adv
                        };
                        // SAFETY: as below, entry c belongs to this task's plane.
                        unsafe {
                            *ptr.4.at(c) = rho_f * vol / dt * carried + vol * this.darcy_target(a, l, r);
                            *ptr.5.at(c) = carried;
                            *ptr.0.at(c) = diag as f32;
                        }
                        continue;
                    }
                    let q = [f[0] as isize, f[1] as isize, f[2] as isize];
                    let u = this.face_value(vel, a, q);
                    // advection (uⁿ·∇)uⁿ, first-order upwind on the staggered grid (the
                    // semi-Lagrangian carry below needs none of it)
                    let mut adv = 0.0;
                    for b in 0..3 {
                        if this.params.semi_lagrangian || (n[b] == 1 && g.periodic[b]) {
                            continue;
                        }
                        // transport velocity of axis b at this face
                        let ub = if b == a {
                            u
                        } else {
                            // the four b-faces of the two cells beside this face
                            let (lo_l, lo_r) = (left, q);
                            let (mut hi_l, mut hi_r) = (left, q);
                            hi_l[b] += 1;
                            hi_r[b] += 1;
                            0.25 * (this.face_value(vel, b, lo_l)
                                + this.face_value(vel, b, lo_r)
                                + this.face_value(vel, b, hi_l)
                                + this.face_value(vel, b, hi_r))
                        };
                        if ub == 0.0 {
                            continue;
                        }
                        let mut nb = q;
                        nb[b] += if ub > 0.0 { -1 } else { 1 };
                        let un = this.face_value(vel, a, nb);
                        adv += ub * if ub > 0.0 { u - un } else { un - u } / h;
                    }
                    // SAFETY: every entry written below belongs to cell c of plane kk, written by
                    // this task only (couplings are stored on the low side of each cell).
                    let mut diag = (rho_f + this.darcy_density(l, r, dt)) * vol / dt;
                    unsafe {
                        let carried = if let Some(v) = this.conservative_value(vel, a, q, fc, l, &mut counts) {
                            v
                        } else if this.params.semi_lagrangian {
                            this.departure_value(vel, a, q, l, fc, dt)
                        } else {
                            u - dt * adv
                        };
                        *pr.at(c) = rho_f * vol / dt * carried + vol * this.darcy_target(a, l, r);
                        *pxx.at(c) = carried;
                    }
                    // viscous couplings (Eq. 20: ∇·(μ∇u)) with their boundary treatment
                    for b in 0..3 {
                        if cg.n[b] == 1 && cg.periodic[b] {
                            continue;
                        }
                        for (dir, lo) in [(-1isize, true), (1, false)] {
                            // viscosity between this face and its neighbour along b
                            let mu = if b == a {
                                // the cell between the two a-faces
                                if lo {
                                    this.mu[l]
                                } else {
                                    this.mu[r]
                                }
                            } else {
                                let mut e = [l, r];
                                let mut shifted = [left, q];
                                for sh in &mut shifted {
                                    sh[b] += dir;
                                }
                                e[0] = this.cell_index_clamped(shifted[0], l);
                                e[1] = this.cell_index_clamped(shifted[1], r);
                                this.edge_viscosity([this.mu[l], this.mu[r], this.mu[e[0]], this.mu[e[1]]])
                            };
                            let coef = mu * h;
                            let idx_b = [ii, jj, kk][b] as isize + dir;
                            let inside = cg.periodic[b] || (idx_b >= 0 && idx_b < cg.n[b] as isize);
                            if inside {
                                // each coupling is stored once, on the low side of the higher
                                // cell (that cell's own task writes it)
                                if lo {
                                    let arr = [px, py, pz][b];
                                    unsafe { *arr.at(c) = coef as f32 };
                                }
                            } else if b == a {
                                // the neighbour is the boundary face: on a closed face
                                // Dirichlet u = 0 a whole cell away; on an open face zero
                                // gradient (no coupling)
                                let face = if dir < 0 { 2 * b } else { 2 * b + 1 };
                                if !this.open[face] {
                                    diag += coef;
                                }
                            } else {
                                // tangential ghost beyond a wall (no-slip: Dirichlet 0 half a
                                // cell away) or slip/symmetry (no shear)
                                let face = if dir < 0 { 2 * b } else { 2 * b + 1 };
                                if this.params.faces[face] == FaceKind::Wall {
                                    diag += 2.0 * coef;
                                }
                            }
                        }
                    }
                    unsafe { *pd.at(c) = diag as f32 };
                }
            }
            if counts != [0, 0] {
                for (total, n) in this.momentum_faces.iter().zip(counts) {
                    total.fetch_add(n, std::sync::atomic::Ordering::Relaxed);
                }
            }
        });
        // periodic high faces mirror the low ones
        for b in 0..3 {
            if cg.periodic[b] && cg.n[b] > 1 {
                cg.copy_periodic_faces(
                    match b {
                        0 => &mut op.cx,
                        1 => &mut op.cy,
                        _ => &mut op.cz,
                    },
                    b,
                );
            }
        }
        op.finish(&cg);
        let stats = {
            let comp = &mut self.comps[a];
            comp.mg.setup(&cg, &op);
            let norm = cg.dot(&rhs, &rhs).sqrt();
            let tol =
                Tolerance { relative: 0.0, absolute: self.params.viscous_tolerance * norm, max_iterations: self.params.max_iterations };
            comp.pcg.solve(&cg, &op, &mut comp.mg, comm, &rhs, &mut x, tol)
        };
        // back to the face layout, adding the face accelerations of gravity and surface
        // tension after the viscous solve, so that they reach the projection undiffused and
        // the pressure can balance them exactly (balanced force)
        let coef = [&self.p_op.cx, &self.p_op.cy, &self.p_op.cz][a];
        {
            let this = &*self;
            let x = &x;
            // the component's face plane kk is the grid's plane kk (+ the offset along z)
            let shift = if a == 2 { off } else { 0 };
            g.par_planes_mut(&mut velocity[a], |k, plane| {
                let Some(kk) = k.checked_sub(shift).filter(|&kk| kk < cg.n[2]) else { return };
                let p0 = g.plane_start(k);
                for jj in 0..cg.n[1] {
                    for ii in 0..cg.n[0] {
                        let (_, fc, _, l) = this.component_face(a, off, [ii, jj, kk]);
                        let rho_f = 0.5 * (this.rho[l] + this.rho[fc]);
                        // Δt/ρ_f as the pressure operator holds it
                        let dt_over_rho = coef[fc] as f64 / h;
                        plane[fc - p0] = x[cg.idx(ii, jj, kk)] + dt_over_rho * (rho_f * this.params.gravity[a] + this.force[a][fc]);
                    }
                }
            });
        }
        if g.periodic[a] {
            g.copy_periodic_faces(&mut velocity[a], a);
        } else {
            // Boundary faces normal to a: zero on closed faces; on open faces the old
            // velocity plus gravity, with Δt/ρ of the inner cell as the pressure's boundary
            // coefficient holds it (so a hydrostatic column under an open face stays at
            // rest). Viscosity and advection of the normal component vanish there (zero
            // gradient). Inflow comes from the ambient at rest at the boundary's total
            // pressure (OpenFOAM's totalPressure): the static pressure at the face is
            // p₀ − ½ρw² for an inflow speed w, which decelerates the inflow by
            // Δt w²/h in the step — taken implicitly, w ← w/(1 + wΔt/h), so the inflow
            // cannot reverse and a self-sustained inflow (the zero-gradient ghost feeding
            // the face its own value) dies out instead of running away.
            let (open_lo, open_hi) = (self.open[2 * a], self.open[2 * a + 1]);
            let dt_h = dt / h;
            let damp_inflow = |w: f64| w / (1.0 + w * dt_h);
            for k in 0..n[2] {
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        let ijk = [i, j, k];
                        if ijk[a] == 0 {
                            let c = g.idx(i, j, k);
                            let hi = c + n[a] * s[a];
                            let inner_hi = hi - s[a];
                            velocity[a][c] = if open_lo {
                                let u = velocity[a][c];
                                let u = if u > 0.0 { damp_inflow(u) } else { u };
                                u + self.open_dt_over_rho(c) * self.rho[c] * self.params.gravity[a]
                            } else {
                                0.0
                            };
                            velocity[a][hi] = if open_hi {
                                let u = velocity[a][hi];
                                let u = if u < 0.0 { -damp_inflow(-u) } else { u };
                                u + self.open_dt_over_rho(inner_hi) * self.rho[inner_hi] * self.params.gravity[a]
                            } else {
                                0.0
                            };
                        }
                    }
                }
            }
        }
        let comp = &mut self.comps[a];
        comp.op = op;
        comp.rhs = rhs;
        comp.x = x;
        stats
    }

    /// Δt/ρ at an open boundary face of inner cell `c`, s m³/kg, as the pressure operator
    /// holds it: its boundary coefficient 2Δt h/ρ_c (the face is half a cell away), rounded
    /// to single precision like every coefficient.
    fn open_dt_over_rho(&self, c: usize) -> f64 {
        let h = self.grid.cell;
        ((2.0 * self.dt * h / (self.rho[c] + self.dt * self.darcy[c])) as f32) as f64 / (2.0 * h)
    }

    /// The pressure operator Σ_f (Δt h/ρ_f)(φ_c − φ_nb): its face coefficients Δt h/ρ_f also
    /// give the predictor's face accelerations, so that pressure and face forces balance.
    /// On open faces p = 0 at the face, half a cell from the centre: 2Δt h/ρ_c on the diagonal.
    fn pressure_operator(&mut self, dt: f64) {
        self.dt = dt;
        let open = self.open;
        let g = &self.grid;
        let n = g.n;
        let s = g.stride();
        let h = g.cell;
        let rho = &self.rho;
        let darcy = &self.darcy;
        let op = &mut self.p_op;
        let ptr = (
            SharedMut32(op.diag.as_mut_ptr()),
            SharedMut32(op.cx.as_mut_ptr()),
            SharedMut32(op.cy.as_mut_ptr()),
            SharedMut32(op.cz.as_mut_ptr()),
        );
        (0..n[2]).into_par_iter().for_each(|k| {
            let p = ptr;
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let ijk = [i, j, k];
                    let c = g.idx(i, j, k);
                    let mut boundary = 0.0f64;
                    for a in 0..3 {
                        if n[a] > 1 || !g.periodic[a] {
                            let on_lo = ijk[a] == 0 && open[2 * a];
                            let on_hi = ijk[a] + 1 == n[a] && open[2 * a + 1];
                            let count = on_lo as u32 + on_hi as u32;
                            boundary += count as f64 * ((2.0 * dt * h / (rho[c] + dt * darcy[c])) as f32) as f64;
                        }
                    }
                    // SAFETY: entry c belongs to plane k, written by this task only.
                    unsafe { *p.0.at(c) = boundary as f32 };
                    for a in 0..3 {
                        let open = (ijk[a] > 0 || g.periodic[a]) && n[a] > 1;
                        let coef = if open {
                            let l = if ijk[a] == 0 { c + (n[a] - 1) * s[a] } else { c - s[a] };
                            // Δt/ρ_f, with the Darcy damping as an added density Δt D_f
                            dt * h / (0.5 * (rho[l] + rho[c]) + 0.5 * dt * (darcy[l] + darcy[c]))
                        } else {
                            0.0
                        };
                        unsafe { *[p.1, p.2, p.3][a].at(c) = coef as f32 };
                    }
                }
            }
        });
        for a in 0..3 {
            if g.periodic[a] && n[a] > 1 {
                let arr = match a {
                    0 => &mut op.cx,
                    1 => &mut op.cy,
                    _ => &mut op.cz,
                };
                g.copy_periodic_faces(arr, a);
            }
        }
    }

    /// Index of cell q (signed, may be a halo cell on non-periodic axes; wrapped on periodic).
    fn cell_index(&self, q: [isize; 3]) -> usize {
        let mut q = q;
        for b in 0..3 {
            if self.grid.periodic[b] {
                q[b] = q[b].rem_euclid(self.grid.n[b] as isize);
            }
        }
        self.grid.idx_signed(q[0], q[1], q[2])
    }

    /// As `cell_index`, but a cell beyond a non-periodic boundary is replaced by `fallback`.
    fn cell_index_clamped(&self, q: [isize; 3], fallback: usize) -> usize {
        for b in 0..3 {
            if !self.grid.periodic[b] && (q[b] < 0 || q[b] >= self.grid.n[b] as isize) {
                return fallback;
            }
        }
        self.cell_index(q)
    }

    /// Projection: solves for the pressure and makes the velocity divergence free.
    fn project(&mut self, comm: &dyn Communicator, velocity: &mut [Vec<f64>; 3], pressure: &mut [f64]) -> SolveStats {
        let g = self.grid.clone();
        let n = g.n;
        let s = g.stride();
        let h = g.cell;
        let area = h * h;
        // rhs −Σ_f u*·n A (the operator was assembled before the predictor)
        let divergence = self.evaporation.as_ref().map(|e| &e.divergence[..]);
        {
            let vel = &*velocity;
            g.par_planes_mut(&mut self.p_rhs, |k, plane| {
                let p0 = g.plane_start(k);
                for j in 0..n[1] {
                    for c in g.row(j, k) {
                        let mut div: f64 = (0..3).map(|a| (vel[a][c + s[a]] - vel[a][c]) * area).sum();
                        if let Some(d) = divergence {
                            // ∇·u = Σ ṁ_i/ρ_i (Eq. 18)
                            div -= d[c] * area * h;
                        }
                        plane[c - p0] = -div;
                    }
                }
            });
        }
        if self.closed {
            // a closed domain: the rhs must sum to zero (it does up to rounding)
            let m = g.sum(&self.p_rhs) / g.cells() as f64;
            g.par_planes_mut(&mut self.p_rhs, |k, plane| {
                let p0 = g.plane_start(k);
                for j in 0..n[1] {
                    for c in g.row(j, k) {
                        plane[c - p0] -= m;
                    }
                }
            });
        }
        self.p_op.finish(&g);
        self.p_mg.setup(&g, &self.p_op);
        let norm = g.dot(&self.p_rhs, &self.p_rhs).sqrt();
        let tol = Tolerance { relative: 0.0, absolute: self.params.pressure_tolerance * norm, max_iterations: self.params.max_iterations };
        // φ is the whole pressure (the operator holds Δt/ρ_f), started from the last step's:
        // where the pressure changes little from step to step (hydrostatic and capillary
        // balance, a steady vapour jet) the solve starts close to its solution
        let mut phi = pressure.to_vec();
        let stats = self.p_pcg.solve(&g, &self.p_op, &mut self.p_mg, comm, &self.p_rhs, &mut phi, tol);
        if self.closed {
            let m = g.sum(&phi) / g.cells() as f64;
            phi.iter_mut().for_each(|v| *v -= m);
        }
        g.fill_zero_gradient_halos(&mut phi);
        // correct the velocity: u = u* − Δt/ρ_f ∇φ
        for a in 0..3 {
            if n[a] == 1 {
                continue;
            }
            let coef = [&self.p_op.cx, &self.p_op.cy, &self.p_op.cz][a];
            let phi = &phi;
            g.par_planes_mut(&mut velocity[a], |k, plane| {
                let p0 = g.plane_start(k);
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        let ijk = [i, j, k];
                        if ijk[a] == 0 && !g.periodic[a] {
                            continue;
                        }
                        let c = g.idx(i, j, k);
                        let l = if ijk[a] == 0 { c + (n[a] - 1) * s[a] } else { c - s[a] };
                        // Δt/ρ_f exactly as the operator holds it (f32), so that the corrected
                        // divergence is the solver's residual and the face forces balance
                        plane[c - p0] -= coef[c] as f64 / (h * h) * (phi[c] - phi[l]);
                    }
                }
            });
            // open faces: p = 0 at the face, half a cell from the inner centre
            if !g.periodic[a] && (self.open[2 * a] || self.open[2 * a + 1]) {
                for lo in g.low_layer(a) {
                    let hi_face = lo + n[a] * s[a];
                    let hi_cell = hi_face - s[a];
                    if self.open[2 * a] {
                        velocity[a][lo] -= 2.0 * self.open_dt_over_rho(lo) / h * phi[lo];
                    }
                    if self.open[2 * a + 1] {
                        velocity[a][hi_face] += 2.0 * self.open_dt_over_rho(hi_cell) / h * phi[hi_cell];
                    }
                }
            }
            if g.periodic[a] {
                g.copy_periodic_faces(&mut velocity[a], a);
            }
        }
        // φ is the pressure (the predictor does not carry ∇pⁿ: a pressure-free projection)
        pressure.copy_from_slice(&phi);
        stats
    }
}

/// The recoil pressure at the face between cells `l` and `c`, Pa, from the cells' p_r(T)
/// (`pr_l`, `pr_c`) and metal fractions: their mean weighted by the cells' densities
/// ρ(α) = ρ_g + α (ρ_m − ρ_g), `rho` = (ρ_m, ρ_g). Eq. 20 weights the recoil of each cell by
/// 2ρ/ρ_sum, so the gas side of an interface carries almost none of it: across a sharp
/// interface the face takes the metal's p_r (that of its surface temperature, as the reaction
/// on the vapour of Eq. 3 does), not the mean with the gas's, which at 10 µm cells can be some
/// hundred kelvin colder or hotter than the surface.
#[inline]
fn recoil_at_face(pr_l: f64, pr_c: f64, metal_l: f64, metal_c: f64, rho: (f64, f64)) -> f64 {
    let (rm, rg) = rho;
    let (wl, wc) = (rg + metal_l.clamp(0.0, 1.0) * (rm - rg), rg + metal_c.clamp(0.0, 1.0) * (rm - rg));
    (wl * pr_l + wc * pr_c) / (wl + wc)
}

/// Marangoni stress of Eq. 20 (third term) at the `a`-face between cells `l` and `c`, N/m³:
///
/// ```text
///   f = (∇σ − n (n·∇σ)) |∇α₁| 2ρ/ρ_sum,   ∇σ = (dσ/dT) ∇T,   n = ∇α₁/|∇α₁|
/// ```
///
/// with ∇σ taken from the cells' σ(T) (so the piecewise Eq. 23 is differentiated as it is),
/// the gradients at the face by the difference across it along `a` and the mean of the two
/// cells' central differences across, and ρ of the face's mean fraction.
#[allow(clippy::too_many_arguments)]
#[inline]
fn marangoni_face(metal: &[f64], sigma: &[f64], c: usize, l: usize, a: usize, s: [usize; 3], h: f64, rho: (f64, f64)) -> f64 {
    let mut g_alpha = [0.0; 3];
    let mut g_sigma = [0.0; 3];
    for b in 0..3 {
        if b == a {
            g_alpha[b] = (metal[c] - metal[l]) / h;
            g_sigma[b] = (sigma[c] - sigma[l]) / h;
        } else {
            let sb = s[b];
            let across = |f: &[f64]| 0.25 * (f[c + sb] - f[c - sb] + f[l + sb] - f[l - sb]) / h;
            g_alpha[b] = across(metal);
            g_sigma[b] = across(sigma);
        }
    }
    let mag = (g_alpha[0] * g_alpha[0] + g_alpha[1] * g_alpha[1] + g_alpha[2] * g_alpha[2]).sqrt();
    if mag == 0.0 {
        return 0.0;
    }
    let n_dot = (g_alpha[0] * g_sigma[0] + g_alpha[1] * g_sigma[1] + g_alpha[2] * g_sigma[2]) / mag;
    let tangential = g_sigma[a] - g_alpha[a] / mag * n_dot;
    let (rm, rg) = rho;
    let alpha_f = 0.5 * (metal[c] + metal[l]);
    let weight = 2.0 * (rg + alpha_f * (rm - rg)) / (rm + rg);
    tangential * mag * weight
}

/// The cell on the low side (along `a`) of face `q`, one step up along `b`, as signed
/// indices.
fn shifted_cell(q: [isize; 3], a: usize, b: usize) -> [isize; 3] {
    let mut p = q;
    p[a] -= 1;
    p[b] += 1;
    p
}

fn face_max(g: &Grid, v: &[f64], k: usize) -> f64 {
    let mut m: f64 = 0.0;
    for j in 0..=g.n[1] {
        let s = g.idx(0, j.min(g.n[1]), k);
        for q in s..s + g.n[0] + 1 {
            m = m.max(v[q].abs());
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Solver settings of the unit tests: walls on every face, tight tolerances.
    pub(super) fn closed_box_params(gravity: [f64; 3]) -> FlowParams {
        FlowParams {
            gravity,
            faces: [FaceKind::Wall; 6],
            pressure_tolerance: 1e-10,
            viscous_tolerance: 1e-10,
            max_iterations: 200,
            semi_lagrangian: false,
            mass_weighted_departure: false,
            harmonic_edge_viscosity: false,
            conservative_momentum: false,
        }
    }

    /// Semi-Lagrangian departure across a heavy–light interface: a heavy face whose
    /// departure point lies half-way into the light fluid (moving at 100 m/s) takes half
    /// of that speed from the plain trilinear stencil, and the light fluid's share of the
    /// momentum, 100 ρ_l/(ρ_h + ρ_l), from the mass-weighted one; away from the interface
    /// the two agree.
    #[test]
    fn a_mass_weighted_departure_does_not_hand_the_light_phase_speed_to_the_heavy() {
        let h = 1e-5;
        let g = Grid::new([6, 6, 6], h, [0.0; 3], [false; 3], 2);
        let (heavy, light) = (4000.0, 1.0);
        let props = FluidProperties { density: [heavy, light, light], viscosity: [0.01; 3], surface_tension: 0.0 };
        let mut metal = g.zeros();
        let mut gas = g.zeros();
        for k in 0..6 {
            for j in 0..6 {
                for i in 0..6 {
                    if k < 3 {
                        metal[g.idx(i, j, k)] = 1.0;
                    } else {
                        gas[g.idx(i, j, k)] = 1.0;
                    }
                }
            }
        }
        let dt = 1e-8;
        let mut vel = [g.zeros(), g.zeros(), g.filled(-0.5 * h / dt)];
        for k in 3..6 {
            for j in 0..6 {
                for i in 0..=6 {
                    vel[0][g.idx(i, j, k)] = 100.0;
                }
            }
        }
        let departure = |mass: bool, k: usize| {
            let params = FlowParams { semi_lagrangian: true, mass_weighted_departure: mass, ..closed_box_params([0.0; 3]) };
            let mut flow = FlowSolver::new(&g, params, props);
            flow.update_properties(&metal, &gas, &g.zeros());
            assert_eq!((flow.face_density(0, [3, 3, 2]), flow.face_density(0, [3, 3, 3])), (heavy, light));
            assert_eq!(flow.face_density(0, [0, 3, 2]), heavy);
            flow.departure_value(&vel, 0, [3, 3, k as isize], g.idx(2, 3, k), g.idx(3, 3, k), dt)
        };
        assert!((departure(false, 2) - 50.0).abs() < 1e-12);
        let share = 100.0 * light / (heavy + light);
        assert!((departure(true, 2) - share).abs() < 1e-12 * share.max(1.0), "{}", departure(true, 2));
        assert!((departure(false, 4) - 100.0).abs() < 1e-12 && (departure(true, 4) - 100.0).abs() < 1e-12);
    }

    /// Φ of a linear shear u_x = γ z is μγ² in every interior cell, and a solid-body
    /// rotation dissipates nothing.
    #[test]
    fn dissipation_of_a_shear_and_of_a_rotation() {
        let h = 1e-5;
        let g = Grid::new([6, 6, 6], h, [0.0; 3], [false; 3], 2);
        let props = FluidProperties { density: [1000.0; 3], viscosity: [0.01; 3], surface_tension: 0.0 };
        let params = closed_box_params([0.0; 3]);
        let mut flow = FlowSolver::new(&g, params, props);
        let ones = g.filled(1.0);
        flow.update_properties(&ones, &g.zeros(), &g.zeros());
        let gamma = 1e4;
        let mut vel = [g.zeros(), g.zeros(), g.zeros()];
        for k in 0..6 {
            for j in 0..6 {
                for i in 0..=6 {
                    vel[0][g.idx(i, j, k)] = gamma * (k as f64 + 0.5) * h;
                }
            }
        }
        let mut phi = g.zeros();
        flow.dissipation(&vel, &mut phi);
        for k in 1..5 {
            let v = phi[g.idx(2, 3, k)];
            assert!((v / (0.01 * gamma * gamma) - 1.0).abs() < 1e-12, "{v}");
        }
        // rotation about y: u = −ω (z − z0), w = ω (x − x0)
        let (omega, c0) = (1e3, 3.0 * h);
        let mut rot = [g.zeros(), g.zeros(), g.zeros()];
        // (u on x-faces at x = i h, z = (k + ½) h; w on z-faces at x = (i + ½) h, z = k h)
        for k in 0..6 {
            for j in 0..6 {
                for i in 0..=6 {
                    rot[0][g.idx(i, j, k)] = -omega * ((k as f64 + 0.5) * h - c0);
                }
            }
        }
        for k in 0..=6 {
            for j in 0..6 {
                for i in 0..6 {
                    rot[2][g.idx(i, j, k)] = omega * ((i as f64 + 0.5) * h - c0);
                }
            }
        }
        flow.dissipation(&rot, &mut phi);
        for k in 1..5 {
            assert!(phi[g.idx(2, 3, k)].abs() < 1e-9, "{}", phi[g.idx(2, 3, k)]);
        }
    }
}

#[cfg(test)]
mod warm_start_tests {
    use super::tests::closed_box_params;
    use super::*;
    use crate::comm::Serial;

    /// A water column at rest under gravity in a closed box: the first projection builds the
    /// hydrostatic pressure from zero; the second starts from it (the last step's pressure)
    /// and needs no iteration, with the same pressure and the fluid still at rest.
    #[test]
    fn the_pressure_solve_starts_from_the_last_pressure() {
        let h = 1e-3;
        let n = 8;
        let g = Grid::new([n, 1, n], h, [0.0; 3], [false, true, false], 2);
        let props = FluidProperties { density: [1000.0, 1.0, 1.0], viscosity: [1e-3, 1e-5, 1e-5], surface_tension: 0.0 };
        let params = closed_box_params([0.0, 0.0, -9.81]);
        let mut flow = FlowSolver::new(&g, params, props);
        let mut metal = g.zeros();
        for k in 0..n / 2 {
            for i in 0..n {
                metal[g.idx(i, 0, k)] = 1.0;
            }
        }
        g.fill_zero_gradient_halos(&mut metal);
        let gas: Vec<f64> = metal.iter().map(|m| 1.0 - m).collect();
        flow.update_properties(&metal, &gas, &g.zeros());
        let mut vel = [g.zeros(), g.zeros(), g.zeros()];
        let mut p = g.zeros();
        let first = flow.step(&Serial, &metal, &mut vel, &mut p, 1e-4);
        assert!(first.pressure.converged && first.pressure.iterations > 0, "{:?}", first.pressure);
        let p1 = p.clone();
        let second = flow.step(&Serial, &metal, &mut vel, &mut p, 1e-4);
        assert!(second.pressure.converged && second.pressure.iterations == 0, "{:?}", second.pressure);
        // the hydrostatic jump across the column, and still at rest
        let (top, bottom) = (p[g.idx(0, 0, n - 1)], p[g.idx(0, 0, 0)]);
        // centre to centre: 3.5 cells of water and 3.5 of gas
        let expected = (1000.0 + 1.0) * 9.81 * (n as f64 / 2.0 - 0.5) * h;
        assert!(((bottom - top) / expected - 1.0).abs() < 1e-9, "{} vs {expected}", bottom - top);
        assert!(p.iter().zip(&p1).all(|(a, b)| (a - b).abs() <= 1e-9 * expected), "pressure changed");
        assert!(second.max_speed < 1e-9, "{}", second.max_speed);
    }
}
