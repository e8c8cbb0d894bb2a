//! The energy equation (Eq. 24) without flow, implicit in time, with melting by an
//! enthalpy method that conserves energy through the mushy zone.
//!
//! Per unit volume, with E(T) = Σ_p α_p E_p(T) the volumetric enthalpy of the cell's phases
//! ([`crate::materials::ThermalTable`]: sensible heat plus L_f ρ_m f(T), Eq. 21),
//!
//! ```text
//!   ∂E/∂t = S_l + ∇·(k ∇T) − [h_c (T − T_ref) + ε σ_sb (T⁴ − T_ref⁴)] |∇α′_1| 2Cρ_T/(C_iρ_i)_sum
//! ```
//!
//! (Eq. 24: laser, conduction, fusion through E, convection, radiation; the flow terms and
//! evaporation join with the flow and evaporation modules.) k = Σ α_p k_p (Eq. 1), face
//! conductivities are harmonic means, fixed-temperature faces sit half a cell from the
//! boundary cell centre.
//!
//! Backward Euler, solved by the enthalpy-linearisation iteration of Swaminathan & Voller
//! (Int. J. Heat Mass Transfer 35, 1992): at iterate m with slope a = dE/dT at T^m and the
//! losses linearised about T^m, solve the linear system for T*, then
//!
//! ```text
//!   E^{m+1} = E^m + a (T* − T^m),     T^{m+1} = T(E^{m+1})
//! ```
//!
//! Summed over the domain the update satisfies the discrete energy balance exactly, up to
//! the residual of the linear solve, whatever the number of iterations: the fluxes through
//! faces cancel pairwise and the losses and boundary fluxes are booked at T*, as used.
//! Conductivities are taken at the start of the step (T^n, semi-implicit: Ti-6Al-4V's
//! tabulated k jumps by 27 % at the liquidus, and a Picard iteration on k can cycle there);
//! the iteration resolves the enthalpy–temperature relation and the T⁴ loss. It stops when
//! T(E^{m+1}) agrees with T* and the surface temperatures that linearise the losses have
//! settled.

use crate::comm::Communicator;
use crate::grid::{Face, Grid, SharedMut, SharedMut32};
use crate::linalg::{Multigrid, MultigridParams, Pcg, SolveStats, Stencil7, Tolerance};
use crate::materials::{mixture_temperature, ThermalTable, GAS_CONSTANT, STEFAN_BOLTZMANN};
use rayon::prelude::*;
use std::time::Instant;

/// Parameters of the energy solve. Dimensional values in SI, as stated.
#[derive(Clone, Debug)]
pub struct ThermalParams {
    /// Linear-solve stopping residual relative to the first residual of the step.
    pub linear_tolerance: f64,
    /// Measure `linear_tolerance` against the first residual of the whole run instead.
    pub tolerance_from_first_step: bool,
    /// Most CG iterations per linear solve.
    pub linear_max_iterations: usize,
    /// Enthalpy iteration stops when |T(E^{m+1}) − T*| ≤ this everywhere, K.
    pub enthalpy_tolerance: f64,
    /// … and no surface cell (where losses act) moved by more than this between the
    /// linearisation point and the solution, K.
    pub surface_tolerance: f64,
    /// Most enthalpy iterations per step.
    pub max_iterations: usize,
    /// Convective loss on (Eq. 24, fifth term).
    pub convection: bool,
    /// Radiative loss on (Eq. 24, sixth term).
    pub radiation: bool,
    /// Convective heat-transfer coefficient h_c, W/(m² K).
    pub convection_coefficient: f64,
    /// Emissivity of the radiative loss, 1.
    pub emissivity: f64,
    /// Reference temperature T_ref of the losses, K.
    pub reference_temperature: f64,
    /// Evaporative cooling on (Eq. 24, seventh term): `Some((p0 in Pa, L_v in J/kg, M in
    /// kg/mol, T_LV in K))` of the metal.
    pub evaporative_cooling: Option<(f64, f64, f64, f64)>,
    /// Fixed temperature of each face (x_min … z_max), K; `None` is adiabatic (or periodic).
    pub face_temperature: [Option<f64>; 6],
}

/// What the phases did in a step, as the energy advection ([`ThermalSolver::advect`]) reads it.
#[derive(Clone, Copy)]
pub struct PhaseTransport<'a> {
    /// Volumetric flux through each face, m³/s along +axis (the low face of each cell).
    pub flux: &'a [Vec<f64>; 3],
    /// Metal and vapour volumes through each face in the step, m³ along +axis.
    pub face_volumes: &'a [[Vec<f64>; 3]; 2],
    /// Metal and vapour fractions at the step start.
    pub before: (&'a [f64], &'a [f64]),
    /// Evaporation's mass transfer: (cell, metal fraction removed, vapour fraction added,
    /// enthalpy per volume of the vapour formed (J/m³)).
    pub transfer: &'a [(usize, f64, f64, f64)],
    /// The step, s.
    pub dt: f64,
    /// Temperature of the ambient gas that open faces let in, K.
    pub inflow_temperature: f64,
}

/// The phases of the cells and their tables.
pub struct Phases<'a> {
    /// Metal volume fraction α_1 (overall α′_1 once powder exists), halos filled.
    pub metal: &'a [f64],
    /// Ambient gas volume fraction α_3.
    pub gas: &'a [f64],
    /// Metal vapour volume fraction α_2.
    pub vapor: &'a [f64],
    pub metal_table: &'a ThermalTable,
    pub gas_table: &'a ThermalTable,
    pub vapor_table: &'a ThermalTable,
}

impl Phases<'_> {
    #[inline(always)]
    fn fractions(&self, c: usize) -> [f64; 3] {
        [self.metal[c], self.gas[c], self.vapor[c]]
    }
    #[inline(always)]
    fn tables(&self) -> [&ThermalTable; 3] {
        [self.metal_table, self.gas_table, self.vapor_table]
    }
    /// Cell enthalpy at temperature `t`, J/m³.
    #[inline]
    pub fn energy(&self, c: usize, t: f64) -> f64 {
        if self.metal[c] >= 1.0 {
            return self.metal_table.energy(t);
        }
        if self.gas[c] >= 1.0 {
            return self.gas_table.energy(t);
        }
        let a = self.fractions(c);
        let tb = self.tables();
        let mut e = 0.0;
        for p in 0..3 {
            if a[p] > 0.0 {
                e += a[p] * tb[p].energy(t);
            }
        }
        e
    }
    /// Cell temperature from its enthalpy, K.
    #[inline]
    pub fn temperature(&self, c: usize, e: f64, guess: f64) -> f64 {
        if self.metal[c] >= 1.0 {
            return self.metal_table.temperature(e, guess);
        }
        if self.gas[c] >= 1.0 {
            return self.gas_table.temperature(e, guess);
        }
        mixture_temperature(&self.tables(), &self.fractions(c), e, guess)
    }
    /// Conductivity k = Σ α_p k_p (Eq. 1) of the cell at `t`, W/(m K).
    #[inline]
    fn conductivity(&self, c: usize, t: f64) -> f64 {
        let (i, w) = self.metal_table.locate(t); // every table shares the nodes
        if self.metal[c] >= 1.0 {
            return self.metal_table.conductivity_in(i, w);
        }
        let a = self.fractions(c);
        let tb = self.tables();
        (0..3).filter(|&p| a[p] > 0.0).map(|p| a[p] * tb[p].conductivity_in(i, w)).sum()
    }

    /// dE/dT of the cell at `t`, J/(m³ K).
    #[inline]
    fn slope(&self, c: usize, t: f64) -> f64 {
        let (i, _) = self.metal_table.locate(t);
        if self.metal[c] >= 1.0 {
            return self.metal_table.slope_in(i);
        }
        if self.gas[c] >= 1.0 {
            return self.gas_table.slope_in(i);
        }
        let a = self.fractions(c);
        let tb = self.tables();
        (0..3).filter(|&p| a[p] > 0.0).map(|p| a[p] * tb[p].slope_in(i)).sum()
    }

    /// (dE/dT, Cρ_T, (C_iρ_i)_sum) of the cell at `t`; the last two only if `surface`.
    #[inline]
    fn storage(&self, c: usize, t: f64, surface: bool) -> (f64, f64, f64) {
        let (i, w) = self.metal_table.locate(t);
        let a = self.fractions(c);
        let tb = self.tables();
        if !surface {
            if a[0] >= 1.0 {
                return (tb[0].slope_in(i), 0.0, 0.0);
            }
            if a[1] >= 1.0 {
                return (tb[1].slope_in(i), 0.0, 0.0);
            }
        }
        let (mut slope, mut rc, mut rc_sum) = (0.0, 0.0, 0.0);
        for p in 0..3 {
            if a[p] > 0.0 {
                slope += a[p] * tb[p].slope_in(i);
            }
            if surface && (p < 2 || a[p] > 0.0) {
                // the phases meeting at a metal surface: metal and gas, vapour if present
                let rcp = tb[p].rho_c_in(i, w);
                rc_sum += rcp;
                rc += a[p] * rcp;
            }
        }
        (slope, rc, rc_sum)
    }
}

/// Energy flows of one step (W, averaged over the step), as used by the final iterate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnergyFlows {
    /// Laser power deposited, W.
    pub absorbed: f64,
    /// Convective + radiative loss at the metal surface, W.
    pub surface_loss: f64,
    /// Net conduction into the domain through fixed-temperature faces, W.
    pub boundary_inflow: f64,
}

/// Outcome of one energy step.
#[derive(Clone, Debug, Default)]
pub struct ThermalReport {
    /// Enthalpy iterations taken.
    pub iterations: usize,
    /// Whether the enthalpy iteration converged.
    pub converged: bool,
    /// Whether a linear solve failed to reach its tolerance.
    pub linear_failure: bool,
    /// Accepted after stalling within 10× the enthalpy tolerance.
    pub stalled: bool,
    /// Where the linear system has a non-finite or negative coefficient or a non-finite
    /// right-hand side, if a linear solve failed: (cell, what).
    pub bad_coefficient: Option<(usize, &'static str)>,
    /// The failed linear solve's initial and final residual (W) and iterations.
    pub linear_residuals: (f64, f64, usize),
    /// Final max |T(E) − T*|, K.
    pub mismatch: f64,
    /// The cell (memory index, this block) of the final largest mismatch.
    pub worst_cell: Option<usize>,
    /// Every linear solve of the step.
    pub solves: Vec<SolveStats>,
    pub flows: EnergyFlows,
}

/// Wall time of the parts of the energy solve, s (accumulated over the run).
#[derive(Clone, Copy, Debug, Default)]
pub struct ThermalTimes {
    /// Conductivities and face conductances.
    pub faces: f64,
    /// Cell terms (apparent heat capacity, losses, boundary faces) and right-hand side.
    pub cells: f64,
    /// Smoother diagonal and coarse multigrid operators.
    pub setup: f64,
    /// Preconditioned conjugate gradients.
    pub solve: f64,
    /// Enthalpy update, inversion and energy bookkeeping.
    pub update: f64,
}

/// Harmonic-mean face conductance of two cells, W/K.
#[inline]
/// Evaporative heat flux of Eq. 24's seventh term at the surface temperature `t` (K):
/// 0.82 p0 L_v M/√(2πMRT) exp(L_v M (T − T_LV)/(R T T_LV)), W/m² (p0 in Pa, L_v in J/kg, M in
/// kg/mol, T_LV in K).
pub fn evaporative_flux(t: f64, p0: f64, lv: f64, m: f64, t_lv: f64) -> f64 {
    if t <= 0.0 {
        return 0.0;
    }
    let exponent = (lv * m * (t - t_lv) / (GAS_CONSTANT * t * t_lv)).min(700.0);
    0.82 * p0 * lv * m / (2.0 * std::f64::consts::PI * m * GAS_CONSTANT * t).sqrt() * exponent.exp()
}

/// [`evaporative_flux`] and its derivative in T, (W/m², W/(m² K)).
pub fn evaporative_flux_and_slope(t: f64, p0: f64, lv: f64, m: f64, t_lv: f64) -> (f64, f64) {
    let q = evaporative_flux(t, p0, lv, m, t_lv);
    if t <= 0.0 {
        return (0.0, 0.0);
    }
    (q, q * (lv * m / (GAS_CONSTANT * t * t) - 0.5 / t))
}

/// How a cell lets a phase out in the energy advection ([`ThermalSolver::advect`]).
#[derive(Clone, Copy)]
enum Leaving {
    /// None of the phase leaves the cell.
    Nothing,
    /// At the cell's own enthalpy, J/m³.
    Own(f64),
    /// The phase flows through the cell: in part with what its upstream cells let out.
    Through(ThroughForm),
}

/// The enthalpy a flow-through cell lets its phase out with, as a linear form in what its
/// upstream cells let out: constant + Σ weight × value(upstream cell), J/m³.
#[derive(Clone, Copy, Debug)]
struct ThroughForm {
    /// J/m³.
    constant: f64,
    /// (weight, upstream cell) for the first `count` entries; the weights are dimensionless.
    upstream: [(f64, usize); 6],
    count: usize,
}

impl ThroughForm {
    /// The form's value given what each upstream cell lets out (`value(cell)`, J/m³).
    #[inline]
    fn value(&self, value: impl Fn(usize) -> f64) -> f64 {
        self.upstream[..self.count].iter().fold(self.constant, |v, &(w, up)| v + w * value(up))
    }
}

/// The shortest chunk of the energy advection's fast-cell lists that one thread takes (the
/// lists may be short).
const FAST_MIN_LEN: usize = 256;

/// Most sweeps over the cells on a loop of flow-through cells; they stop once no value changes
/// by more than 1e-12 (relative).
const LOOP_SWEEPS: usize = 200;

/// Settles the enthalpies with which the flow-through cells of the energy advection let their
/// phase out (`leaving[p][c]`, J/m³). `through` lists them as (cell, position, phase);
/// `upstream_cells(i)` are the cells entry i receives its phase from, and `value(i, leaving)`
/// the enthalpy entry i lets out given the others. The cells are taken in the order of the
/// flow, each after every flow-through cell upstream of it, so a chain of any length is exact
/// in one pass; cells on (or downstream of) a loop of flow-through cells are then swept until
/// their values settle.
fn settle_flow_through<I: Iterator<Item = usize>>(
    through: &[(usize, [usize; 3], usize)],
    upstream_cells: impl Fn(usize) -> I,
    value: impl Fn(usize, &[Vec<f64>; 3]) -> f64,
    leaving: &mut [Vec<f64>; 3],
) {
    // the entries by (cell, phase), for the upstream lookups (a sorted list: the energy
    // advection lists them in that order already)
    let mut index: Vec<(usize, usize, usize)> = through.iter().enumerate().map(|(i, &(c, _, p))| (c, p, i)).collect();
    index.sort_unstable();
    let find = |c: usize, p: usize| index.binary_search_by(|&(ic, ip, _)| (ic, ip).cmp(&(c, p))).ok().map(|at| index[at].2);
    // the links (upstream entry j, downstream entry i), then each entry's downstream
    // entries in one flat list (from[j]..from[j + 1])
    let mut links: Vec<(u32, u32)> = Vec::new();
    let mut waiting = vec![0u32; through.len()];
    for (i, &(_, _, p)) in through.iter().enumerate() {
        for up in upstream_cells(i) {
            if let Some(j) = find(up, p) {
                // (a cell that is its own upstream, across a periodic axis one cell wide,
                // keeps its first estimate)
                if j != i {
                    links.push((j as u32, i as u32));
                    waiting[i] += 1;
                }
            }
        }
    }
    let mut from = vec![0usize; through.len() + 1];
    for &(j, _) in &links {
        from[j as usize + 1] += 1;
    }
    for j in 0..through.len() {
        from[j + 1] += from[j];
    }
    let mut downstream = vec![0u32; links.len()];
    let mut fill = from.clone();
    for &(j, i) in &links {
        downstream[fill[j as usize]] = i;
        fill[j as usize] += 1;
    }
    let mut ready: Vec<usize> = (0..through.len()).filter(|&i| waiting[i] == 0).collect();
    let mut settled = vec![false; through.len()];
    while let Some(i) = ready.pop() {
        let (c, _, p) = through[i];
        leaving[p][c] = value(i, leaving);
        settled[i] = true;
        for &d in &downstream[from[i]..from[i + 1]] {
            let d = d as usize;
            waiting[d] -= 1;
            if waiting[d] == 0 {
                ready.push(d);
            }
        }
    }
    let looped: Vec<usize> = (0..through.len()).filter(|&i| !settled[i]).collect();
    for _sweep in 0..LOOP_SWEEPS {
        let mut change = 0.0f64;
        for &i in &looped {
            let (c, _, p) = through[i];
            let v = value(i, leaving);
            change = change.max((v - leaving[p][c]).abs() / v.abs().max(f64::MIN_POSITIVE));
            leaving[p][c] = v;
        }
        if change <= 1e-12 {
            break;
        }
    }
}

/// One transport of the energy advection as [`ThermalSolver::advect`] reads it: the whole
/// step (`scale` 1) or one of its sub-steps (`scale` 1/n of the step's face volumes).
struct Transport<'a> {
    grid: &'a Grid,
    /// Volumetric flux through each face, m³/s along +axis.
    flux: &'a [Vec<f64>; 3],
    /// The step's metal and vapour volumes through each face, m³ along +axis.
    face_volumes: &'a [[Vec<f64>; 3]; 2],
    /// The share of the step's face volumes this transport carries, 1.
    scale: f64,
    /// The transport's time, s.
    dt: f64,
    /// Metal and vapour fractions at its start.
    before: (&'a [f64], &'a [f64]),
    /// Vapour fraction formed in it and its enthalpy per volume (J/m³), on the transfer cells.
    formed: &'a [Vec<f64>; 2],
    /// Temperatures at its start, K.
    temperature: &'a [f64],
    /// Temperatures at the step's start, K (read on the cells it carries; the same as
    /// `temperature` over the whole step): what the face volumes take of a phase beyond all
    /// the cell held and received leaves at this temperature's enthalpy, as the bounding
    /// gives that volume back.
    start_temperature: &'a [f64],
    /// Metal, vapour and gas.
    tables: [&'a ThermalTable; 3],
    /// Temperature of the ambient gas that open faces let in, K.
    inflow_temperature: f64,
}

impl Transport<'_> {
    /// Volume of phase p (metal, vapour, gas) through face f along axis a, m³ along +axis.
    #[inline(always)]
    fn phase_volume(&self, p: usize, a: usize, f: usize) -> f64 {
        let fv = self.face_volumes;
        match p {
            0 => fv[0][a][f] * self.scale,
            1 => fv[1][a][f] * self.scale,
            _ => self.flux[a][f] * self.dt - fv[0][a][f] * self.scale - fv[1][a][f] * self.scale,
        }
    }

    /// Whether face position q along axis a is a non-periodic boundary face.
    #[inline(always)]
    fn boundary(&self, a: usize, q: usize) -> bool {
        !self.grid.periodic[a] && (q == 0 || q == self.grid.n[a])
    }

    /// What enters cell c (at `ijk`) as phase p through each face, m³: (volume, the upstream
    /// cell, or None from outside the domain through an open boundary face).
    #[inline]
    fn inflow_sources(&self, c: usize, ijk: [usize; 3], p: usize) -> impl Iterator<Item = (f64, Option<usize>)> {
        let (n, s) = (self.grid.n, self.grid.stride());
        let mut list = [(0.0, None); 6];
        let mut count = 0;
        for a in 0..3 {
            let (lo, hi) = (self.phase_volume(p, a, c), self.phase_volume(p, a, c + s[a]));
            if lo > 0.0 {
                let up = if ijk[a] == 0 { c + (n[a] - 1) * s[a] } else { c - s[a] };
                list[count] = (lo, (!self.boundary(a, ijk[a])).then_some(up));
                count += 1;
            }
            if hi < 0.0 {
                let up = if ijk[a] + 1 == n[a] { c - (n[a] - 1) * s[a] } else { c + s[a] };
                list[count] = (-hi, (!self.boundary(a, ijk[a] + 1)).then_some(up));
                count += 1;
            }
        }
        list.into_iter().take(count)
    }

    /// How cell c (at `ijk`) lets phase p out: not at all, at its own enthalpy, or (flowing
    /// through) as a linear form in what its upstream cells let out.
    #[inline]
    fn leaving_value(&self, c: usize, ijk: [usize; 3], p: usize) -> Leaving {
        let s = self.grid.stride();
        let (before, formed, tables) = (self.before, self.formed, self.tables);
        let held = match p {
            0 => before.0[c],
            1 => before.1[c] + formed[0][c],
            _ => 1.0 - before.0[c] - before.1[c],
        };
        // volumes out and in (low face: positive enters from below; high face: positive
        // leaves)
        let (mut out, mut inflow) = (0.0, 0.0);
        for a in 0..3 {
            let (lo, hi) = (self.phase_volume(p, a, c), self.phase_volume(p, a, c + s[a]));
            out += (-lo).max(0.0) + hi.max(0.0);
            inflow += lo.max(0.0) + (-hi).max(0.0);
        }
        if out == 0.0 {
            return Leaving::Nothing; // nothing of phase p leaves c: the value is never read
        }
        let own_at = |t: f64| {
            if p == 1 && formed[0][c] > 0.0 {
                // what the cell held at its temperature and what formed at the source's
                let start = before.1[c].max(0.0);
                (start * tables[1].energy(t) + formed[0][c] * formed[1][c]) / (start + formed[0][c])
            } else {
                tables[p].energy(t)
            }
        };
        let (t, t_start) = (self.temperature[c], self.start_temperature[c]);
        let own = own_at(t);
        let content = held.max(0.0) * self.grid.cell_volume();
        if out <= content {
            return Leaving::Own(own);
        }
        // flow-through: what it held leaves at its own enthalpy, what passes beyond it up
        // to the inflow with the mean enthalpy of what came in, and what the face volumes
        // take beyond both (a cell the bounding clips: α^* < 0) at its enthalpy at the step
        // start, at which the bounding gives that volume back; in a sub-step of a cell of
        // little heat capacity (vapour with a trace of metal), taking it at the sub-step's
        // temperature instead fed each sub-step's error into the next (runaway temperatures),
        //   value = [content own + phantom own(T_start) + passing/inflow Σ_k V_k e_k] / out
        let passing = (out - content).min(inflow);
        let phantom = out - content - passing;
        // (each factor at most one: the volumes may be tiny, their products underflow)
        let split = phantom > 0.0 && t_start != t;
        let constant = if split { own * (content / out) + own_at(t_start) * (phantom / out) } else { own * (out - passing) / out };
        if inflow == 0.0 {
            return Leaving::Own(if split { constant } else { own });
        }
        let share = passing / out;
        let mut form = ThroughForm { constant, upstream: [(0.0, 0); 6], count: 0 };
        for (volume, source) in self.inflow_sources(c, ijk, p) {
            match source {
                Some(up) => {
                    form.upstream[form.count] = (share * (volume / inflow), up);
                    form.count += 1;
                }
                None => form.constant += share * (volume / inflow) * tables[p].energy(self.inflow_temperature),
            }
        }
        Leaving::Through(form)
    }

    /// Energy through face c along axis a at position `ijk` (ijk[a] from 0 to n[a]; not the
    /// high twin of a periodic face), J: each phase's volume times its donor's leaving
    /// enthalpy (`leaving`, J/m³); through an open face from outside, ambient gas at
    /// `inflow_temperature`.
    #[inline]
    fn face_energy(&self, a: usize, c: usize, ijk: [usize; 3], leaving: &[Vec<f64>; 3]) -> f64 {
        let (n, s) = (self.grid.n, self.grid.stride());
        let periodic = self.grid.periodic[a];
        let (at_lo, at_hi) = (ijk[a] == 0, ijk[a] == n[a]);
        let lo = if at_lo && periodic { c + (n[a] - 1) * s[a] } else { c.wrapping_sub(s[a]) };
        let mut f = 0.0;
        for p in 0..3 {
            let v = self.phase_volume(p, a, c);
            if v == 0.0 {
                continue;
            }
            let from_outside = !periodic && ((at_lo && v > 0.0) || (at_hi && v < 0.0));
            let e = if from_outside {
                self.tables[p].energy(self.inflow_temperature)
            } else if v > 0.0 {
                leaving[p][lo]
            } else {
                leaving[p][c]
            };
            f += v * e;
        }
        f
    }
}

/// One cell's update in the energy advection: its enthalpy (`e`, J/m³) less the net energy
/// out of it per volume (J/m³), plus the bounding's enthalpy (J/m³,
/// [`ThermalSolver::bounding_enthalpies`]) and, on a transfer cell, the transfer's fraction
/// changes (metal fraction removed, vapour fraction added) read as metal replaced by gas and
/// gas by vapour at its temperature ([`apply_transfer`] puts the real enthalpies in their
/// place), and the temperature (`t`, K) from the new enthalpy.
#[inline]
fn update_cell(phases: &Phases, c: usize, net_per_volume: f64, bounding: f64, transfer: (f64, f64), e: &mut f64, t: &mut f64) {
    let t_c = *t;
    let (removed, added) = transfer;
    let read_as_bounding = if removed != 0.0 || added != 0.0 {
        let e_gas = phases.gas_table.energy(t_c);
        -removed * (phases.metal_table.energy(t_c) - e_gas) + added * (phases.vapor_table.energy(t_c) - e_gas)
    } else {
        0.0
    };
    *e = *e - net_per_volume + bounding + read_as_bounding;
    *t = phases.temperature(c, *e, t_c);
}

/// The mass transfer in the energy advection: the cell update read the transfer's fraction
/// changes as bounding (metal replaced by gas, gas by vapour, all at the cell's
/// temperature); the gas came or went through the faces instead, and the metal leaves and
/// the vapour arrives with their own enthalpies. `transfer` = (cell, metal fraction
/// removed, vapour fraction added, vapour enthalpy per volume J/m³), `start` the cells'
/// temperatures before the update (K). Returns the enthalpy the evaporated metal had
/// beyond that of the vapour formed, J.
fn apply_transfer(
    phases: &Phases,
    transfer: &[(usize, f64, f64, f64)],
    start: &[f64],
    vol: f64,
    temperature: &mut [f64],
    enthalpy: &mut [f64],
) -> f64 {
    let mut evaporation = 0.0;
    for (&(c, removed, added, e_vapor), &t_c) in transfer.iter().zip(start) {
        let e_gas = phases.gas_table.energy(t_c);
        let e_metal = phases.metal_table.energy(t_c);
        let read_as_bounding = -removed * (e_metal - e_gas) + added * (phases.vapor_table.energy(t_c) - e_gas);
        let actual = -removed * e_metal + added * e_vapor;
        enthalpy[c] += actual - read_as_bounding;
        temperature[c] = phases.temperature(c, enthalpy[c], temperature[c]);
        evaporation += (removed * e_metal - added * e_vapor) * vol;
    }
    evaporation
}

/// What the energy advection ([`ThermalSolver::advect`]) moved across the budget's lines, J
/// (local to the block).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AdvectedEnergy {
    /// Energy carried out through open faces, net, J.
    pub out_of_domain: f64,
    /// Enthalpy the evaporated metal had beyond that of the vapour formed (Eq. 4), J.
    pub evaporation: f64,
    /// Enthalpy the VOF bounding's fraction changes brought in all
    /// ([`ThermalSolver::bounding_enthalpies`]), J: zero where the bounding conserves volume
    /// (its enthalpy moves with the volume); what the volume it made or destroyed held (and
    /// the rare moves between clipped cells alone). Not a physical source: it shows in the
    /// energy error.
    pub bounding: f64,
}

fn harmonic_one(ka: f64, kb: f64, h: f64) -> f32 {
    let s = ka + kb;
    if s > 0.0 {
        (2.0 * ka * kb / s * h) as f32
    } else {
        0.0
    }
}

/// A boundary cell with a fixed-temperature face.
#[derive(Clone, Copy, Debug)]
struct FixedFace {
    cell: usize,
    /// Face temperature, K.
    temperature: f64,
    /// Conductance 2kΔL from the cell centre to the face, W/K (set each step).
    conductance: f64,
}

/// A cell of the metal surface, where the convective and radiative losses act.
#[derive(Clone, Copy, Debug)]
struct SurfaceCell {
    cell: usize,
    /// Interface density |∇α′_1|, 1/m.
    area: f64,
    /// Loss at T^m, W/m³.
    base: f64,
    /// d(loss)/dT at T^m, W/(m³ K).
    slope: f64,
}

/// Buffers of [`ThermalSolver::advect`]'s sub-cycles (empty until the first one).
#[derive(Default)]
struct SubCycleScratch {
    /// Metal and vapour fractions at a sub-step's start and end and the gas at its end,
    /// read on the fast cells only.
    metal_start: Vec<f64>,
    vapor_start: Vec<f64>,
    metal_end: Vec<f64>,
    vapor_end: Vec<f64>,
    gas_end: Vec<f64>,
    /// The fast cells' temperatures at the step's start, K (read on them only).
    temperature_start: Vec<f64>,
    /// Whether each cell is carried in the sub-steps.
    is_fast: Vec<bool>,
    /// The faces of the fast cells: (axis, face index, position of the face).
    faces: Vec<(usize, usize, [usize; 3])>,
    /// Energy through each of those faces in one sub-step, J (read there only).
    face_energy: [Vec<f64>; 3],
    /// A sub-step's results on the fast cells and faces (leaving enthalpies, face energies J,
    /// new enthalpy J/m³ and temperature K), reused.
    leaving_values: Vec<[Leaving; 3]>,
    energies: Vec<f64>,
    updated: Vec<(f64, f64)>,
}

/// Buffers of [`ThermalSolver::bounding_enthalpies`] (empty until the first advection).
#[derive(Default)]
struct BoundingScratch {
    /// The metal fraction each cell's transfer removes and the vapour fraction it adds in
    /// the step (zero elsewhere; reset after each advection).
    transfer: [Vec<f64>; 2],
    /// The enthalpy the bounding gives each cell over the step, J/m³.
    energy: Vec<f64>,
}

/// Scratch space and solver of the energy equation (allocated once).
pub struct ThermalSolver {
    grid: Grid,
    /// The grid as the linear solver sees it: a periodic axis of one cell (a 2D run) has no
    /// coupling across it (zero face coefficients), so it is not periodic for the solver and
    /// its vectors need no halo refresh along it.
    solver_grid: Grid,
    op: Stencil7,
    rhs: Vec<f64>,
    t_star: Vec<f64>,
    slope: Vec<f64>,
    conductivity: Vec<f64>,
    /// Cells where |∇α′_1| > 0, with their losses linearised about T^m.
    surface: Vec<SurfaceCell>,
    /// Energy through each face in the advection of a step, J (allocated on first use).
    energy_flux: Option<[Vec<f64>; 3]>,
    /// Enthalpy per volume with which metal, vapour and gas leave each cell in the
    /// advection, J/m³ (allocated on first use).
    leaving_energy: Option<[Vec<f64>; 3]>,
    /// Vapour fraction formed in each cell by the step's evaporation and its enthalpy per
    /// volume, J/m³ (allocated on first use, nonzero only on the transfer cells).
    vapor_formed: Option<[Vec<f64>; 2]>,
    /// The sub-cycled advection's buffers, reused every step.
    sub_cycle: SubCycleScratch,
    bounding: BoundingScratch,
    /// Sub-cycle every cell above Courant 1, not only the fast ones (the scheme before
    /// local sub-cycles; tests compare the two).
    pub(crate) whole_domain_sub_cycles: bool,
    fixed: Vec<FixedFace>,
    mg: Multigrid,
    pcg: Pcg,
    /// First residual of the run (for `tolerance_from_first_step`).
    first_residual: Option<f64>,
    /// Temperature at the start of the previous step and of the one before, and those
    /// steps' sizes (s), for the extrapolated first guess.
    t_prev: Vec<f64>,
    t_prev2: Vec<f64>,
    previous: Option<f64>,
    previous2: Option<f64>,
    /// Whether `t_prev2` holds the T^n of a step not yet accepted (see `initial_guess`).
    pending: bool,
    /// Accumulated wall time per part.
    pub times: ThermalTimes,
    pub params: ThermalParams,
}

impl ThermalSolver {
    pub fn new(grid: &Grid, params: ThermalParams) -> Self {
        let coupled = [0, 1, 2].map(|a| grid.periodic[a] && grid.n[a] > 1);
        let solver_grid = Grid::new(grid.n, grid.cell, grid.origin, coupled, grid.halo);
        let mut fixed = Vec::new();
        let n = grid.n;
        for f in Face::ALL {
            if let Some(t) = params.face_temperature[f as usize] {
                let a = f.axis() as usize;
                let layer = if f.is_high() { n[a] - 1 } else { 0 };
                let (b1, b2) = [(1, 2), (0, 2), (0, 1)][a];
                for q2 in 0..n[b2] {
                    for q1 in 0..n[b1] {
                        let mut ijk = [0usize; 3];
                        ijk[a] = layer;
                        ijk[b1] = q1;
                        ijk[b2] = q2;
                        fixed.push(FixedFace { cell: grid.idx(ijk[0], ijk[1], ijk[2]), temperature: t, conductance: 0.0 });
                    }
                }
            }
        }
        ThermalSolver {
            op: Stencil7::zeros(grid),
            rhs: grid.zeros(),
            t_star: grid.zeros(),
            slope: grid.zeros(),
            conductivity: grid.zeros(),
            surface: Vec::new(),
            energy_flux: None,
            vapor_formed: None,
            sub_cycle: SubCycleScratch::default(),
            bounding: BoundingScratch::default(),
            whole_domain_sub_cycles: false,
            leaving_energy: None,
            fixed,
            mg: Multigrid::new(&solver_grid, MultigridParams::default()),
            solver_grid,
            pcg: Pcg::new(grid),
            first_residual: None,
            t_prev: grid.zeros(),
            t_prev2: grid.zeros(),
            previous: None,
            previous2: None,
            pending: false,
            times: ThermalTimes::default(),
            grid: grid.clone(),
            params,
        }
    }

    /// Rebuilds the list of surface cells from the interface density |∇α′_1| (1/m) of the
    /// metal fraction (call when the phases change). Central differences; the metal
    /// field's halos must be filled.
    pub fn update_interface(&mut self, metal: &[f64]) {
        let g = &self.grid;
        let [_, sy, sz] = g.stride();
        let inv2h = 0.5 / g.cell;
        let planes: Vec<Vec<SurfaceCell>> = (0..g.n[2])
            .into_par_iter()
            .map(|k| {
                let mut v = Vec::new();
                for j in 0..g.n[1] {
                    for c in g.row(j, k) {
                        let gx = (metal[c + 1] - metal[c - 1]) * inv2h;
                        let gy = (metal[c + sy] - metal[c - sy]) * inv2h;
                        let gz = (metal[c + sz] - metal[c - sz]) * inv2h;
                        let area = (gx * gx + gy * gy + gz * gz).sqrt();
                        if area > 0.0 {
                            v.push(SurfaceCell { cell: c, area, base: 0.0, slope: 0.0 });
                        }
                    }
                }
                v
            })
            .collect();
        self.surface = planes.into_iter().flatten().collect();
    }

    /// Advection of the energy (the ∇(CρT)·u and L_f ∇·(ρ u α_m) terms of Eq. 24), explicit
    /// and first-order upwind, after the phases have moved: each phase's enthalpy crosses a
    /// face with that phase's volume through it in the step (`face_volumes` of metal and
    /// vapour from the VOF advection, the rest of φΔt is ambient gas) at the donor cell's
    /// temperature,
    ///
    /// ```text
    ///   F_f = ΔV_metal e_metal(T_d) + ΔV_vapour e_vapour(T_d) + (φΔt − ΔV_metal − ΔV_vapour) e_gas(T_d)
    ///   E ← E − Σ_f ±F_f / V,   T ← T(E; α^{n+1})
    /// ```
    ///
    /// so energy moves with the phase that carries it (a cell's gas does not receive the
    /// metal's enthalpy when the interface passes) and a uniform temperature stays uniform.
    /// Where the VOF step's bounding changed a fraction beyond what its face volumes and the
    /// transfer moved (α^{n+1} ≠ α^n − Σ±ΔV/V, from `step.before` = (metal, vapour) at the
    /// step start: isoAdvector's last-resort clip and its hand-back to the interface cells,
    /// MULES's bound restoration), a clipped cell (its fractions after the face volumes
    /// outside [0, 1]) moves its phases at its own enthalpy, and the other cells balance
    /// what it gained or lost, phase by phase (gas too, which fills or yields the
    /// difference); so the bounding moves enthalpy with the volume it moves and conserves
    /// energy wherever it conserves volume ([`ThermalSolver::bounding_enthalpies`]). What the
    /// face volumes take from a cell beyond all it held and received (the volume the clip
    /// gives back) leaves at its enthalpy at the step start, in sub-steps too.
    /// Open (outflow) faces let ambient gas in at `step.inflow_temperature` (K) and whatever
    /// leaves out. `phases` holds the fractions after the advection. Needs a step Courant
    /// number of at most 1.
    ///
    /// Evaporation's mass transfer, `step.transfer` = (cell, metal fraction removed, vapour
    /// fraction added, enthalpy per volume of the vapour formed (J/m³)): the metal leaves
    /// with its enthalpy at the cell's temperature and the vapour brings its own (Eq. 4);
    /// the gas they displace or let in moved with the face fluxes, whose divergence carries
    /// the transfer. Returns the energy out through open faces, the enthalpy the
    /// evaporated metal had beyond that of the vapour formed, and the enthalpy the bounding's
    /// fraction changes brought in all (zero where it conserves volume), J (local);
    /// [`AdvectedEnergy`].
    ///
    /// Above a step Courant number of 1 (the vapour of a keyhole with
    /// `time.max_gas_courant` > 1) the cells above Courant 1 are sub-cycled: n = ⌈Co⌉
    /// sub-steps, each with 1/n of their face volumes and of the transfer, between fractions
    /// interpolated linearly from the step's start to its end — which is exactly what 1/n of
    /// the face volumes does to them, so each sub-step is the Courant ≤ 1 transport above.
    /// The other cells are carried once, over the whole step
    /// ([`ThermalSolver::advect_sub_cycled`]).
    pub fn advect(&mut self, phases: &Phases, step: &PhaseTransport, temperature: &mut [f64], enthalpy: &mut [f64]) -> AdvectedEnergy {
        let g = self.grid.clone();
        let (courant, mut fast) = crate::vof::isoadvector::cells_above(&g, step.flux, step.dt, 1.0);
        if self.whole_domain_sub_cycles && courant > 1.0 {
            let g = &g;
            fast = (0..g.n[2]).flat_map(|k| (0..g.n[1]).flat_map(move |j| g.row(j, k))).collect();
        }
        let bounding = self.bounding_enthalpies(phases, step, temperature);
        let subs = courant.ceil().max(1.0) as usize;
        let (out_of_domain, evaporation) = if subs == 1 {
            self.advect_once(phases, step, temperature, enthalpy)
        } else {
            self.advect_sub_cycled(phases, step, subs, &fast, temperature, enthalpy)
        };
        for &(c, ..) in step.transfer {
            self.bounding.transfer[0][c] = 0.0;
            self.bounding.transfer[1][c] = 0.0;
        }
        AdvectedEnergy { out_of_domain, evaporation, bounding }
    }

    /// What the last advection's whole-step transport moved through cell `c` (at `ijk`),
    /// phase by phase, for `KEYHOLE_DEBUG`: the fraction it held, the volumes out and in
    /// (cell volumes), its own enthalpy e_p(T) at `temperature` (the step start's, K), the
    /// enthalpy it let the phase out with, and the energies out and in (J/m³); then the
    /// faces' net energy out (J/m³; a sub-cycled cell's sub-steps carry their own values).
    pub fn describe_transport(&self, phases: &Phases, step: &PhaseTransport, temperature: &[f64], c: usize, ijk: [usize; 3]) -> String {
        let g = &self.grid;
        let (s, vol) = (g.stride(), g.cell_volume());
        let (Some(leaving), Some(energy_flux), Some(formed)) = (&self.leaving_energy, &self.energy_flux, &self.vapor_formed) else {
            return "no transport yet".into();
        };
        let transport = Transport {
            grid: g,
            flux: step.flux,
            face_volumes: step.face_volumes,
            scale: 1.0,
            dt: step.dt,
            before: step.before,
            formed,
            temperature,
            start_temperature: temperature,
            tables: [phases.metal_table, phases.vapor_table, phases.gas_table],
            inflow_temperature: step.inflow_temperature,
        };
        let held = [step.before.0[c], step.before.1[c], 1.0 - step.before.0[c] - step.before.1[c]];
        let mut text = String::new();
        for (p, name) in ["metal", "vapour", "gas"].into_iter().enumerate() {
            let (mut out, mut out_energy) = (0.0, 0.0);
            for a in 0..3 {
                let (lo, hi) = (transport.phase_volume(p, a, c), transport.phase_volume(p, a, c + s[a]));
                out += (-lo).max(0.0) + hi.max(0.0);
                out_energy += ((-lo).max(0.0) + hi.max(0.0)) * leaving[p][c];
            }
            let (mut inflow, mut in_energy) = (0.0, 0.0);
            for (volume, source) in transport.inflow_sources(c, ijk, p) {
                inflow += volume;
                in_energy += volume * source.map_or(transport.tables[p].energy(step.inflow_temperature), |up| leaving[p][up]);
            }
            text += &format!(
                "{name}: held {:.3e}, out {:.3e}, in {:.3e}, own {:.3e}, leaves at {:.3e}, energy out {:.3e}, in {:.3e}; ",
                held[p],
                out / vol,
                inflow / vol,
                transport.tables[p].energy(temperature[c]),
                leaving[p][c],
                out_energy / vol,
                in_energy / vol
            );
        }
        let net = (0..3).map(|a| energy_flux[a][c + s[a]] - energy_flux[a][c]).sum::<f64>() / vol;
        text + &format!("faces' net out {net:.3e}")
    }

    /// The enthalpy the bounding gave cell `c` in the last advection, J/m³ (a diagnostic).
    pub fn bounding_energy(&self, c: usize) -> f64 {
        self.bounding.energy.get(c).copied().unwrap_or(0.0)
    }

    /// The enthalpy the bounding gives each cell over the step (`self.bounding.energy`,
    /// J/m³), and sets the transfer's fractions (`self.bounding.transfer`). The bounding's
    /// change of phase p in cell c is δ_p = α_p^{n+1} − α_p^* with α_p^* = α_p^n − Σ±ΔV_p/V less
    /// the transfer's, the fraction the face volumes left (δ_gas = −δ_metal − δ_vapour).
    ///
    /// - A **clipped cell**, one whose α^* lies outside [0, 1] for some phase (isoAdvector's
    ///   last-resort clip, MULES's offending cells), moves every phase at its own enthalpy
    ///   e_p(T_c): the face volumes carried its phases at that enthalpy, so what the clip
    ///   undoes goes back at it too, and the cell's enthalpy stays that of its phases at a
    ///   temperature near T_c. (Given the volume back at a cooler mean instead, an over-drained
    ///   cell of hot metal traces in the vapour was left with less enthalpy than its phases
    ///   need at any temperature: negative temperatures and retried steps.)
    /// - The **other cells** (the hand-back's interface cells, MULES's neighbours that take or
    ///   give the excess) move a phase they lose at their own enthalpy and one they gain at
    ///   the mean ē_p = Σ_{δ<0} |δ_p| e_p(T_c) / Σ_{δ<0} |δ_p| of what these cells lost (their
    ///   own e_p(T_c) where none lost any); then, where clipped cells changed phase p, they
    ///   share the balance in proportion to |δ_p|, so that in all they bring −f Σ_clipped δ_p e_p
    ///   (what the clipped cells gained or lost), with f = −Σ_other δ_p / Σ_clipped δ_p in
    ///   [0, 1] the share of the clipped volume they balanced (1 where the volume is conserved,
    ///   near 0 where nothing was handed back).
    ///
    /// So the bounding conserves energy wherever the other cells balance the clipped cells'
    /// volume (Σ_c δ_p = 0: isoAdvector's clip is handed back, MULES's excess placed), and
    /// returns what it did not conserve, J (local): the volume not conserved at the clipped
    /// cells' enthalpy, and, where only clipped cells changed a phase (MULES filling one
    /// offending cell from another), the difference of their own enthalpies.
    fn bounding_enthalpies(&mut self, phases: &Phases, step: &PhaseTransport, temperature: &[f64]) -> f64 {
        /// How far α^* may lie outside [0, 1] by rounding in a cell that is not clipped.
        const CLIP_TOL: f64 = 1e-12;
        // the sums, per phase, at 7 p + …
        const CLIPPED_ENERGY: usize = 0; // Σ_clipped δ e (J/m³)
        const CLIPPED_CELLS: usize = 1; // clipped cells with δ ≠ 0
        const LOST_ENERGY: usize = 2; // Σ_other, δ<0 |δ| e
        const LOST: usize = 3; // Σ_other, δ<0 |δ|
        const GAINED_ENERGY: usize = 4; // Σ_other, δ>0 δ e
        const GAINED: usize = 5; // Σ_other, δ>0 δ
        const CLIPPED_VOLUME: usize = 6; // Σ_clipped δ
        let g = self.grid.clone();
        let (n, s) = (g.n, g.stride());
        let vol = g.cell_volume();
        let scratch = &mut self.bounding;
        let [metal_removed, vapor_added] = &mut scratch.transfer;
        for v in [metal_removed, vapor_added, &mut scratch.energy] {
            v.resize(g.len(), 0.0);
        }
        for &(c, removed, added, _) in step.transfer {
            scratch.transfer[0][c] += removed;
            scratch.transfer[1][c] += added;
        }
        let (face_volumes, before) = (step.face_volumes, step.before);
        let transfer = &scratch.transfer;
        let tables = [phases.metal_table, phases.vapor_table, phases.gas_table];
        let change = |c: usize| -> [f64; 3] {
            let moved = |dv: &[Vec<f64>; 3]| dv[0][c + s[0]] - dv[0][c] + dv[1][c + s[1]] - dv[1][c] + dv[2][c + s[2]] - dv[2][c];
            let metal = phases.metal[c] - (before.0[c] - moved(&face_volumes[0]) / vol) + transfer[0][c];
            let vapor = phases.vapor[c] - (before.1[c] - moved(&face_volumes[1]) / vol) - transfer[1][c];
            [metal, vapor, -metal - vapor]
        };
        let clipped = |c: usize, d: &[f64; 3]| {
            [phases.metal[c] - d[0], phases.vapor[c] - d[1], phases.gas[c] - d[2]].iter().any(|a| !(-CLIP_TOL..=1.0 + CLIP_TOL).contains(a))
        };
        // the sums, plane by plane, summed in the planes' order (the result does not
        // depend on the threads)
        let by_plane: Vec<[f64; 21]> = (0..n[2])
            .into_par_iter()
            .map(|k| {
                let mut sums = [0.0; 21];
                for j in 0..n[1] {
                    for c in g.row(j, k) {
                        let d = change(c);
                        let clip = clipped(c, &d);
                        for (p, &d) in d.iter().enumerate() {
                            if d == 0.0 {
                                continue;
                            }
                            let (sum, e) = (&mut sums[7 * p..7 * p + 7], tables[p].energy(temperature[c]));
                            if clip {
                                sum[CLIPPED_ENERGY] += d * e;
                                sum[CLIPPED_CELLS] += 1.0;
                                sum[CLIPPED_VOLUME] += d;
                            } else if d < 0.0 {
                                sum[LOST_ENERGY] -= d * e;
                                sum[LOST] -= d;
                            } else {
                                sum[GAINED_ENERGY] += d * e;
                                sum[GAINED] += d;
                            }
                        }
                    }
                }
                sums
            })
            .collect();
        let mut sums = [0.0; 21];
        for plane in &by_plane {
            for (total, x) in sums.iter_mut().zip(plane) {
                *total += x;
            }
        }
        // per phase: the mean enthalpy at which the other cells gain it (None: their own),
        // and the balance they share per |δ| (J/m³ per unit of |δ|)
        let rule = [0, 1, 2].map(|p| {
            let sum = &sums[7 * p..7 * p + 7];
            let gain_at = (sum[LOST] > 0.0).then(|| sum[LOST_ENERGY] / sum[LOST]);
            let moved = sum[LOST] + sum[GAINED];
            let share = if sum[CLIPPED_CELLS] > 0.0 && moved > 0.0 {
                let brought = -sum[LOST_ENERGY] + gain_at.map_or(sum[GAINED_ENERGY], |e| sum[GAINED] * e);
                // the share of the clipped cells' volume the other cells balanced (1 where
                // the volume is conserved; 0 where nothing was handed back and the others
                // moved rounding only; kept in [0, 1], so the others never bring more than
                // the clipped cells' own energy, whatever the signs)
                let clipped_volume = sum[CLIPPED_VOLUME];
                let balanced = if clipped_volume != 0.0 { (-(sum[GAINED] - sum[LOST]) / clipped_volume).clamp(0.0, 1.0) } else { 1.0 };
                (-balanced * sum[CLIPPED_ENERGY] - brought) / moved
            } else {
                0.0
            };
            (gain_at, share)
        });
        let energy_by_plane = g.par_planes_mut_sum(&mut scratch.energy, |k, plane| {
            let (p0, mut total) = (g.plane_start(k), 0.0);
            for j in 0..n[1] {
                for c in g.row(j, k) {
                    let d = change(c);
                    let clip = clipped(c, &d);
                    let mut e = 0.0;
                    for (p, &d) in d.iter().enumerate() {
                        if d == 0.0 {
                            continue;
                        }
                        let ((gain_at, share), own) = (rule[p], tables[p].energy(temperature[c]));
                        e += if clip {
                            d * own
                        } else if d < 0.0 {
                            d * own - share * d
                        } else {
                            d * gain_at.unwrap_or(own) + share * d
                        };
                    }
                    plane[c - p0] = e;
                    total += e;
                }
            }
            total
        });
        energy_by_plane * vol
    }

    /// One transport of [`ThermalSolver::advect`] at a step Courant number of at most 1.
    /// Returns the energy out through open faces and the evaporation's, J (local).
    fn advect_once(&mut self, phases: &Phases, step: &PhaseTransport, temperature: &mut [f64], enthalpy: &mut [f64]) -> (f64, f64) {
        let g = self.grid.clone();
        self.leaving_and_face_energies(phases, step, temperature);
        let energy_flux = self.energy_flux.as_ref().expect("set by leaving_and_face_energies");
        // energy out through the non-periodic boundary faces (only open ones carry flux)
        let out_of_domain = crate::vof::boundary_outflow(&g, energy_flux);
        let evaporation = self.update_cells(phases, step, None, temperature, enthalpy);
        (out_of_domain, evaporation)
    }

    /// [`ThermalSolver::advect`] above Courant 1, with local sub-cycles. `fast` lists the
    /// cells whose outflow in the step exceeds their volume (Σ_out φΔt/V > 1; all cells
    /// with `whole_domain_sub_cycles`), `subs` = ⌈Co⌉ of the fastest.
    ///
    /// 1. Every cell's leaving enthalpies and every face's energy over the whole step, as
    ///    one transport computes them ([`ThermalSolver::leaving_and_face_energies`]).
    /// 2. The fast cells alone in `subs` sub-steps, each carrying 1/subs of every face
    ///    volume and of the transfer between fractions interpolated linearly from the
    ///    step's start to its end (each sub-step is then a transport of Courant ≤ 1). Their
    ///    slow neighbours stay as they were at the step start and let their phases in with
    ///    the leaving enthalpies of (1). The energy through each face of a fast cell is the
    ///    sum over the sub-steps.
    /// 3. The slow cells once, over the whole step, with the faces' energies of (1) and,
    ///    on the faces they share with fast cells, of (2).
    ///
    /// Each face's energy is one number for both its cells, so the transport conserves
    /// energy exactly; a slow cell lets out at most its volume (its Courant number is at
    /// most 1; a phase flowing through it leaves partly with what came in, as in one
    /// transport, where a fast upstream cell counts with its values of (1)). This is
    /// two-level local time stepping: where the vapour of a keyhole runs
    /// at Courant 4–8 in a few percent of the cells, the rest are carried once instead of
    /// ⌈Co⌉ times.
    fn advect_sub_cycled(
        &mut self,
        phases: &Phases,
        step: &PhaseTransport,
        subs: usize,
        fast: &[usize],
        temperature: &mut [f64],
        enthalpy: &mut [f64],
    ) -> (f64, f64) {
        let g = self.grid.clone();
        let (n, s) = (g.n, g.stride());
        let vol = g.cell_volume();
        // (1) the whole step
        self.leaving_and_face_energies(phases, step, temperature);
        let mut scratch = std::mem::take(&mut self.sub_cycle);
        let SubCycleScratch {
            metal_start: m0,
            vapor_start: v0,
            metal_end: m1,
            vapor_end: v1,
            gas_end: gas,
            temperature_start,
            is_fast,
            faces,
            face_energy,
            leaving_values,
            energies,
            updated,
        } = &mut scratch;
        for buffer in [&mut *m0, &mut *v0, &mut *m1, &mut *v1, &mut *gas] {
            buffer.resize(g.len(), 0.0);
        }
        is_fast.clear();
        is_fast.resize(g.len(), false);
        temperature_start.resize(g.len(), 0.0);
        for &c in fast {
            is_fast[c] = true;
            temperature_start[c] = temperature[c];
        }
        // the faces of the fast cells, each once: (axis, face index, position of the face)
        // with a periodic high face under its low twin's index
        faces.clear();
        for &c in fast {
            let ijk = g.position(c);
            for a in 0..3 {
                faces.push((a, c, ijk));
                let mut hi = ijk;
                hi[a] += 1;
                if hi[a] == n[a] && g.periodic[a] {
                    hi[a] = 0;
                    faces.push((a, c + s[a] - n[a] * s[a], hi));
                } else {
                    faces.push((a, c + s[a], hi));
                }
            }
        }
        faces.sort_unstable_by_key(|&(a, f, _)| (a, f));
        faces.dedup_by_key(|&mut (a, f, _)| (a, f));
        let canonical = |a: usize, c: usize, ijk: [usize; 3]| {
            // the index of cell c's high face along a
            if ijk[a] + 1 == n[a] && g.periodic[a] {
                c + s[a] - n[a] * s[a]
            } else {
                c + s[a]
            }
        };
        for fe in face_energy.iter_mut() {
            fe.resize(g.len(), 0.0);
        }
        let energy_flux = self.energy_flux.as_mut().expect("set by leaving_and_face_energies");
        for &(a, f, _) in faces.iter() {
            energy_flux[a][f] = 0.0; // summed over the sub-steps below
        }
        let leaving = self.leaving_energy.as_mut().expect("set by leaving_and_face_energies");
        let formed = self.vapor_formed.as_mut().expect("set by leaving_and_face_energies");
        let fast_transfer: Vec<(usize, f64, f64, f64)> =
            step.transfer.iter().filter(|t| is_fast[t.0]).map(|&(c, r, a, e)| (c, r / subs as f64, a / subs as f64, e)).collect();
        for &(c, _, added, _) in &fast_transfer {
            formed[0][c] = added;
        }
        let tables = [phases.metal_table, phases.vapor_table, phases.gas_table];
        let scale = 1.0 / subs as f64;
        let mut evaporation = 0.0;
        let (bounding, transfer_fractions) = (&self.bounding.energy, &self.bounding.transfer);
        for m in 0..subs {
            let (w0, w1) = (m as f64 / subs as f64, (m + 1) as f64 / subs as f64);
            for &c in fast {
                let lerp = |a: f64, b: f64, w: f64| a + w * (b - a);
                m0[c] = lerp(step.before.0[c], phases.metal[c], w0);
                v0[c] = lerp(step.before.1[c], phases.vapor[c], w0);
                m1[c] = lerp(step.before.0[c], phases.metal[c], w1);
                v1[c] = lerp(step.before.1[c], phases.vapor[c], w1);
                gas[c] = 1.0 - m1[c] - v1[c];
            }
            let sub = Phases { metal: m1.as_slice(), gas: gas.as_slice(), vapor: v1.as_slice(), ..*phases };
            let transport = Transport {
                grid: &g,
                flux: step.flux,
                face_volumes: step.face_volumes,
                scale,
                dt: step.dt * scale,
                before: (m0.as_slice(), v0.as_slice()),
                formed,
                temperature,
                start_temperature: temperature_start,
                tables,
                inflow_temperature: step.inflow_temperature,
            };
            // the fast cells' leaving enthalpies; a slow upstream cell lets out what it did in
            // (1) (each cell's in parallel, then written in the cells' order)
            fast.par_iter()
                .with_min_len(FAST_MIN_LEN)
                .map(|&c| {
                    let ijk = g.position(c);
                    [0, 1, 2].map(|p| transport.leaving_value(c, ijk, p))
                })
                .collect_into_vec(leaving_values);
            let mut through = Vec::new();
            let mut forms = Vec::new();
            for (&c, value) in fast.iter().zip(leaving_values.iter()) {
                for (p, &leaving_p) in value.iter().enumerate() {
                    leaving[p][c] = match leaving_p {
                        Leaving::Nothing => 0.0,
                        Leaving::Own(own) => own,
                        Leaving::Through(form) => {
                            through.push((c, g.position(c), p));
                            forms.push(form);
                            form.value(|up| tables[p].energy(temperature[up]))
                        }
                    };
                }
            }
            settle_flow_through(
                &through,
                |i| forms[i].upstream[..forms[i].count].iter().map(|u| u.1),
                |i, leaving_now: &[Vec<f64>; 3]| forms[i].value(|up| leaving_now[through[i].2][up]),
                leaving,
            );
            // the energies through the fast cells' faces in the sub-step, and their sums
            faces
                .par_iter()
                .with_min_len(FAST_MIN_LEN)
                .map(|&(a, f, ijk)| transport.face_energy(a, f, ijk, leaving))
                .collect_into_vec(energies);
            for (&(a, f, _), &e) in faces.iter().zip(energies.iter()) {
                face_energy[a][f] = e;
                energy_flux[a][f] += e;
            }
            // the fast cells' update, as in `update_cells`
            let start: Vec<f64> = fast_transfer.iter().map(|&(c, ..)| temperature[c]).collect();
            let face_energy_ro = &*face_energy;
            let (enthalpy_ro, temperature_ro): (&[f64], &[f64]) = (enthalpy, temperature);
            fast.par_iter()
                .with_min_len(FAST_MIN_LEN)
                .map(|&c| {
                    let ijk = g.position(c);
                    let mut net = 0.0;
                    for a in 0..3 {
                        let hi = canonical(a, c, ijk);
                        net += face_energy_ro[a][hi] - face_energy_ro[a][c];
                    }
                    // 1/subs of the step's bounding and transfer
                    let fractions = (transfer_fractions[0][c] * scale, transfer_fractions[1][c] * scale);
                    let (mut e, mut t) = (enthalpy_ro[c], temperature_ro[c]);
                    update_cell(&sub, c, net / vol, bounding[c] * scale, fractions, &mut e, &mut t);
                    (e, t)
                })
                .collect_into_vec(updated);
            for (&c, &(e, t)) in fast.iter().zip(updated.iter()) {
                enthalpy[c] = e;
                temperature[c] = t;
            }
            evaporation += apply_transfer(&sub, &fast_transfer, &start, vol, temperature, enthalpy);
        }
        for p in 0..2 {
            for &(c, ..) in &fast_transfer {
                formed[p][c] = 0.0;
            }
        }
        for a in 0..3 {
            if g.periodic[a] {
                g.copy_periodic_faces(&mut energy_flux[a], a);
            }
        }
        let out_of_domain = crate::vof::boundary_outflow(&g, energy_flux);
        // (3) the slow cells, once
        evaporation += self.update_cells(phases, step, Some(is_fast.as_slice()), temperature, enthalpy);
        self.sub_cycle = scratch;
        (out_of_domain, evaporation)
    }

    /// Steps (1) and (2) of [`ThermalSolver::advect`] over the whole step: the enthalpy each
    /// phase leaves each cell with (`leaving_energy`, J/m³) and the energy through each face
    /// (`energy_flux`, J). Also sets `vapor_formed` on the transfer cells.
    fn leaving_and_face_energies(&mut self, phases: &Phases, step: &PhaseTransport, temperature: &[f64]) {
        let g = self.grid.clone();
        let n = g.n;
        let energy_flux = self.energy_flux.get_or_insert_with(|| [g.zeros(), g.zeros(), g.zeros()]);
        let leaving = self.leaving_energy.get_or_insert_with(|| [g.zeros(), g.zeros(), g.zeros()]);
        // the vapour formed in the step can leave within it: it counts as content, with
        // its own enthalpy (a source cell lets out more than it held at the start)
        let formed = self.vapor_formed.get_or_insert_with(|| [g.zeros(), g.zeros()]);
        for &(c, _, added, e_vapor) in step.transfer {
            formed[0][c] = added;
            formed[1][c] = e_vapor;
        }
        let tables = [phases.metal_table, phases.vapor_table, phases.gas_table];
        let transport = Transport {
            grid: &g,
            flux: step.flux,
            face_volumes: step.face_volumes,
            scale: 1.0,
            dt: step.dt,
            before: step.before,
            formed,
            temperature,
            start_temperature: temperature,
            tables,
            inflow_temperature: step.inflow_temperature,
        };
        // (1) The enthalpy per volume with which each phase leaves each cell: e_p(T_c) for
        // what the cell held at the step start; where more of the phase leaves than it held
        // (it flowed through within the step, as a thin film, a small drop or the VOF
        // bounding's transfers do), the excess leaves with the mean enthalpy of what came in,
        // which is what its upstream cells let out (found in the order of the flow:
        // `settle_flow_through`). Every face then carries its donor's value (conservative),
        // and a cell never gives more than it held plus received.
        {
            let ptrs = [SharedMut(leaving[0].as_mut_ptr()), SharedMut(leaving[1].as_mut_ptr()), SharedMut(leaving[2].as_mut_ptr())];
            let transport = &transport;
            // first estimate: upstream cells let their phase out at their own temperature
            let through: Vec<Vec<(usize, [usize; 3], usize, ThroughForm)>> = (0..n[2])
                .into_par_iter()
                .map(|k| {
                    let mut list = Vec::new();
                    for j in 0..n[1] {
                        let row = g.row(j, k);
                        for c in row.clone() {
                            let ijk = [c - row.start, j, k];
                            for p in 0..3 {
                                let value = match transport.leaving_value(c, ijk, p) {
                                    Leaving::Nothing => 0.0,
                                    Leaving::Own(own) => own,
                                    Leaving::Through(form) => {
                                        list.push((c, ijk, p, form));
                                        form.value(|up| tables[p].energy(temperature[up]))
                                    }
                                };
                                // SAFETY: plane k of each array is written by this task only.
                                unsafe { *ptrs[p].at(c) = value };
                            }
                        }
                    }
                    list
                })
                .collect();
            let (through, forms): (Vec<(usize, [usize; 3], usize)>, Vec<ThroughForm>) =
                through.into_iter().flatten().map(|(c, ijk, p, form)| ((c, ijk, p), form)).unzip();
            // then the flow-through cells take what their upstream cells actually let out:
            // in the order of the flow (each cell after the flow-through cells upstream of
            // it, exact along chains of any length), then, for cells on a loop of
            // flow-through cells, swept until the values settle
            settle_flow_through(
                &through,
                |i| forms[i].upstream[..forms[i].count].iter().map(|u| u.1),
                |i, leaving_now: &[Vec<f64>; 3]| forms[i].value(|up| leaving_now[through[i].2][up]),
                leaving,
            );
            for l in leaving.iter_mut() {
                g.fill_zero_gradient_halos(l);
            }
        }
        // (2) Face energies: each phase's volume times its donor's leaving enthalpy; through
        // an open face from outside, ambient gas at `inflow_temperature`.
        let leaving = &*leaving;
        for a in 0..3 {
            let (b1, b2) = [(1, 2), (0, 2), (0, 1)][a];
            let out = SharedMut(energy_flux[a].as_mut_ptr());
            let periodic = g.periodic[a];
            let transport = &transport;
            (0..=n[2]).into_par_iter().for_each(|k| {
                for j in 0..=n[1] {
                    for i in 0..=n[0] {
                        let ijk = [i, j, k];
                        if ijk[b1] >= n[b1] || ijk[b2] >= n[b2] {
                            continue;
                        }
                        let c = g.idx(i, j, k);
                        // (the periodic high face is the low one, copied below)
                        let f = if ijk[a] == n[a] && periodic { 0.0 } else { transport.face_energy(a, c, ijk, leaving) };
                        // SAFETY: face (a, c) of plane k is written by this task only.
                        unsafe { *out.at(c) = f };
                    }
                }
            });
            if periodic {
                g.copy_periodic_faces(&mut energy_flux[a], a);
            }
        }
    }

    /// Step (3) of [`ThermalSolver::advect`]: each cell's enthalpy less the net energy of
    /// its faces (`energy_flux`) and with the bounding's enthalpy (`self.bounding`), and
    /// its temperature; then the mass transfer's enthalpies. Cells marked in `skip` are
    /// left out (they were carried in sub-steps). Returns the enthalpy the evaporated
    /// metal had beyond that of the vapour formed, J (local), and clears `vapor_formed`.
    fn update_cells(
        &mut self,
        phases: &Phases,
        step: &PhaseTransport,
        skip: Option<&[bool]>,
        temperature: &mut [f64],
        enthalpy: &mut [f64],
    ) -> f64 {
        let g = self.grid.clone();
        let (n, s) = (g.n, g.stride());
        let vol = g.cell_volume();
        let (bounding, transfer_fractions) = (&self.bounding.energy, &self.bounding.transfer);
        let transfer: Vec<(usize, f64, f64, f64)> = match skip {
            Some(skip) => step.transfer.iter().filter(|t| !skip[t.0]).copied().collect(),
            None => step.transfer.to_vec(),
        };
        // the temperatures the transfer cells start from (the loop below overwrites them)
        let transfer_start: Vec<f64> = transfer.iter().map(|&(c, ..)| temperature[c]).collect();
        let (e_ptr, t_ptr) = (SharedMut(enthalpy.as_mut_ptr()), SharedMut(temperature.as_mut_ptr()));
        let ef = self.energy_flux.as_ref().expect("set by leaving_and_face_energies");
        (0..n[2]).into_par_iter().for_each(|k| {
            for j in 0..n[1] {
                for c in g.row(j, k) {
                    if skip.is_some_and(|skip| skip[c]) {
                        continue;
                    }
                    let net = ef[0][c + s[0]] - ef[0][c] + ef[1][c + s[1]] - ef[1][c] + ef[2][c + s[2]] - ef[2][c];
                    // (the transfer list's fractions of this cell, not the list above)
                    let fractions = (transfer_fractions[0][c], transfer_fractions[1][c]);
                    if net != 0.0 || bounding[c] != 0.0 || fractions != (0.0, 0.0) {
                        // SAFETY: plane k is written by this task only.
                        unsafe { update_cell(phases, c, net / vol, bounding[c], fractions, &mut *e_ptr.at(c), &mut *t_ptr.at(c)) };
                    }
                }
            }
        });
        let evaporation = apply_transfer(phases, &transfer, &transfer_start, vol, temperature, enthalpy);
        if let Some(f) = self.vapor_formed.as_mut() {
            for &(c, ..) in step.transfer {
                f[0][c] = 0.0;
                f[1][c] = 0.0;
            }
        }
        g.fill_zero_gradient_halos(temperature);
        evaporation
    }

    /// Sets the enthalpy field consistent with a temperature field.
    pub fn enthalpy_from_temperature(&self, phases: &Phases, temperature: &[f64], enthalpy: &mut [f64]) {
        let g = &self.grid;
        g.par_planes_mut(enthalpy, |k, plane| {
            let p0 = g.plane_start(k);
            for j in 0..g.n[1] {
                for c in g.row(j, k) {
                    plane[c - p0] = phases.energy(c, temperature[c]);
                }
            }
        });
    }

    /// Advances (T, E) by `dt` (s) with the volumetric laser source `source` (W/m³).
    /// `temperature` and `enthalpy` hold T^n and E^n on entry (with `e_start` a copy of
    /// E^n) and the new state on return (halos of T filled). During the iteration they hold
    /// the current iterate T^m, E^m.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        comm: &dyn Communicator,
        phases: &Phases,
        source: &[f64],
        dt: f64,
        e_start: &[f64],
        temperature: &mut [f64],
        enthalpy: &mut [f64],
    ) -> ThermalReport {
        let mut report = ThermalReport::default();
        let mut abs_target = match (self.params.tolerance_from_first_step, self.first_residual) {
            (true, Some(r)) => self.params.linear_tolerance * r,
            _ => 0.0,
        };
        let clock = Instant::now();
        self.assemble_faces(comm, phases, temperature);
        self.times.faces += clock.elapsed().as_secs_f64();
        let (mut best, mut best_before) = (f64::INFINITY, f64::INFINITY);
        let (mut last_mismatch, mut last_surface) = (0.0f64, 0.0f64);
        let mut absorbed = 0.0;
        for m in 0..self.params.max_iterations {
            let clock = Instant::now();
            let deposited = comm.sum(self.assemble_cells(phases, source, dt, temperature, enthalpy, e_start, m == 0));
            if m == 0 {
                absorbed = deposited;
            }
            let t1 = Instant::now();
            if m == 0 {
                self.mg.setup(&self.solver_grid, &self.op);
            } else {
                // faces are fixed within the step (k at T^n): only the diagonal changed
                self.mg.setup_diagonal(&self.solver_grid, &self.op);
            }
            let t2 = Instant::now();
            self.times.cells += (t1 - clock).as_secs_f64();
            self.times.setup += (t2 - t1).as_secs_f64();
            if m == 0 {
                self.initial_guess(temperature, dt);
            } // later iterations start from the previous T*, within the mismatch of T^m
              // Inexact Newton: while the iterate is far from consistent (large mismatch or
              // surface change) a 1e-3 reduction of the residual is enough; the iteration can
              // only stop after a solve to the full tolerance, which is what the energy balance
              // of the step rests on.
            let loose =
                m >= 1 && (last_mismatch > 100.0 * self.params.enthalpy_tolerance || last_surface > 100.0 * self.params.surface_tolerance);
            let tol = Tolerance {
                relative: if loose { 1e-3 } else { 0.0 },
                absolute: abs_target,
                max_iterations: self.params.linear_max_iterations,
            };
            let tol = if m == 0 && abs_target == 0.0 { Tolerance { relative: self.params.linear_tolerance, ..tol } } else { tol };
            let stats = self.pcg.solve(&self.solver_grid, &self.op, &mut self.mg, comm, &self.rhs, &mut self.t_star, tol);
            let t3 = Instant::now();
            self.times.solve += (t3 - t2).as_secs_f64();
            if m == 0 {
                if self.first_residual.is_none() {
                    self.first_residual = Some(stats.initial_residual);
                }
                if abs_target == 0.0 {
                    abs_target = self.params.linear_tolerance * stats.initial_residual;
                }
            }
            report.solves.push(stats);
            report.iterations = m + 1;
            let it = self.update(phases, temperature, enthalpy);
            let mut sums = [it.surface_loss, self.boundary_inflow()];
            comm.sum_in_place(&mut sums);
            report.flows = EnergyFlows { absorbed, surface_loss: sums[0], boundary_inflow: sums[1] };
            let (mismatch, surface_change) = (comm.max(it.mismatch), comm.max(it.surface_change));
            self.times.update += t3.elapsed().as_secs_f64();
            report.mismatch = mismatch;
            report.worst_cell = Some(it.worst_cell);
            if std::env::var_os("KEYHOLE_DEBUG").is_some() {
                eprintln!(
                    "debug:   enthalpy iteration {m}: mismatch {mismatch:.3e} K, surface change {surface_change:.3e} K, {} CG iterations",
                    stats.iterations
                );
            }
            if !stats.converged && stats.final_residual > 10.0 * abs_target.max(stats.initial_residual * self.params.linear_tolerance) {
                report.linear_failure = true;
                report.bad_coefficient = self.first_bad_coefficient();
                report.linear_residuals = (stats.initial_residual, stats.final_residual, stats.iterations);
                break;
            }
            let settled = surface_change <= self.params.surface_tolerance && !loose;
            (last_mismatch, last_surface) = (mismatch, surface_change);
            if mismatch <= self.params.enthalpy_tolerance && settled {
                report.converged = true;
                break;
            }
            // A cell on an isothermal front can cycle between the latent-heat bin and its
            // neighbour at a mismatch near the tolerance. Energy is conserved whatever the
            // iterate, so a stalled iteration within 10× the tolerance is accepted.
            best = best.min(mismatch);
            if m >= 3 && settled && mismatch <= 10.0 * self.params.enthalpy_tolerance && mismatch > 0.5 * best_before {
                report.converged = true;
                report.stalled = true;
                break;
            }
            if m % 4 == 3 {
                best_before = best;
            }
        }
        comm.exchange_halos(&self.grid, temperature);
        self.grid.fill_zero_gradient_halos(temperature);
        if report.converged {
            self.accept_step(dt);
        }
        report
    }

    /// The first interior cell whose system row is broken: a non-finite or negative cell
    /// term or face conductance, a non-finite right-hand side, or a zero diagonal with a
    /// source (a diagnostic for a failed linear solve).
    fn first_bad_coefficient(&self) -> Option<(usize, &'static str)> {
        let g = &self.grid;
        let [_, sy, sz] = g.stride();
        for k in 0..g.n[2] {
            for j in 0..g.n[1] {
                for c in g.row(j, k) {
                    let op = &self.op;
                    let checks: [(f64, &'static str); 8] = [
                        (op.diag[c] as f64, "cell term ρC V/Δt + losses"),
                        (op.cx[c] as f64, "x face conductance"),
                        (op.cx[c + 1] as f64, "x face conductance"),
                        (op.cy[c] as f64, "y face conductance"),
                        (op.cy[c + sy] as f64, "y face conductance"),
                        (op.cz[c] as f64, "z face conductance"),
                        (op.cz[c + sz] as f64, "z face conductance"),
                        (self.slope[c], "dE/dT"),
                    ];
                    for (v, what) in checks {
                        if !v.is_finite() || v < 0.0 {
                            return Some((c, what));
                        }
                    }
                    if !self.rhs[c].is_finite() {
                        return Some((c, "right-hand side"));
                    }
                    if op.full_diagonal(c, sy, sz) == 0.0 && self.rhs[c] != 0.0 {
                        // no storage and no conduction: the row cannot balance its source
                        return Some((c, "row without storage or conduction (zero diagonal)"));
                    }
                }
            }
        }
        None
    }

    /// First guess of the linear solve: T^n extrapolated in time through the starts of the
    /// last two accepted steps (quadratic Lagrange extrapolation; linear after the first
    /// step or a rejected attempt), the linearisation point staying T^n — only the solver's
    /// start changes. On the 100³ heat bench this takes the later steps from 4 to 3
    /// V-cycle iterations. T^n is kept for the next step once this one is accepted
    /// ([`ThermalSolver::accept_step`]).
    fn initial_guess(&mut self, t_n: &[f64], dt: f64) {
        if self.pending {
            // a rejected attempt overwrote T^{n-2} with T^n: extrapolate linearly
            self.previous2 = None;
        }
        let g = &self.grid;
        // weights of T^n, T^{n-1}, T^{n-2} at t^n + dt
        let w = match (self.previous, self.previous2) {
            (Some(d1), Some(d2)) if d1 > 0.0 && d2 > 0.0 => {
                let t = dt;
                [(t + d1) * (t + d1 + d2) / (d1 * (d1 + d2)), -t * (t + d1 + d2) / (d1 * d2), t * (t + d1) / ((d1 + d2) * d2)]
            }
            (Some(d1), _) if d1 > 0.0 => [1.0 + dt / d1, -dt / d1, 0.0],
            _ => [1.0, 0.0, 0.0],
        };
        let (prev, prev2) = (&self.t_prev, &self.t_prev2);
        g.par_planes_mut(&mut self.t_star, |k, plane| {
            let p0 = g.plane_start(k);
            for j in 0..g.n[1] {
                let r = g.row(j, k);
                let out = &mut plane[r.start - p0..r.end - p0];
                let (tn, tp, tq) = (&t_n[r.clone()], &prev[r.clone()], &prev2[r.clone()]);
                if w[2] != 0.0 {
                    for (((o, a), b), c) in out.iter_mut().zip(tn).zip(tp).zip(tq) {
                        *o = w[0] * a + w[1] * b + w[2] * c;
                    }
                } else {
                    for ((o, a), b) in out.iter_mut().zip(tn).zip(tp) {
                        *o = w[0] * a + w[1] * b;
                    }
                }
            }
        });
        // T^{n-2} is no longer needed: its buffer keeps T^n until the step is accepted
        self.t_prev2.copy_from_slice(t_n);
        self.pending = true;
    }

    /// Forgets the accepted steps of the first guess (after a step was undone: T^n
    /// repeats, so the next guess is T^n itself).
    pub fn forget_history(&mut self) {
        self.previous = None;
        self.previous2 = None;
        self.pending = false;
    }

    /// Writes what the solver carries from one step to the next (the first residual of the
    /// run, the last two accepted steps' start temperatures and sizes) into a checkpoint.
    pub(crate) fn save_memory(&self, w: &mut crate::io::checkpoint::CheckpointWriter) {
        let opt = |v: Option<f64>| v.unwrap_or(f64::NAN);
        w.f64s(
            "thermal.memory",
            &[opt(self.first_residual), opt(self.previous), opt(self.previous2), if self.pending { 1.0 } else { 0.0 }],
        );
        w.f64s("thermal.t_prev", &self.t_prev);
        w.f64s("thermal.t_prev2", &self.t_prev2);
    }

    /// Reads back what [`ThermalSolver::save_memory`] wrote.
    pub(crate) fn load_memory(&mut self, c: &crate::io::checkpoint::Checkpoint) -> Result<(), crate::io::checkpoint::CheckpointError> {
        let m = c.f64s_of("thermal.memory", 4)?;
        let opt = |v: f64| (!v.is_nan()).then_some(v);
        (self.first_residual, self.previous, self.previous2, self.pending) = (opt(m[0]), opt(m[1]), opt(m[2]), m[3] != 0.0);
        c.fill("thermal.t_prev", &mut self.t_prev)?;
        c.fill("thermal.t_prev2", &mut self.t_prev2)
    }

    /// Records the step of `dt` (s) whose energy solve converged: its start temperature
    /// becomes the history of the next first guess.
    fn accept_step(&mut self, dt: f64) {
        if self.pending {
            std::mem::swap(&mut self.t_prev, &mut self.t_prev2);
            self.previous2 = self.previous;
            self.previous = Some(dt);
            self.pending = false;
        }
    }

    /// Conductivities at the start-of-step temperature, the face conductances (harmonic
    /// means; periodic faces wrap; other block-boundary faces are 0) and the conductances of
    /// fixed-temperature faces.
    fn assemble_faces(&mut self, comm: &dyn Communicator, phases: &Phases, t_n: &[f64]) {
        let g = &self.grid;
        g.par_planes_mut(&mut self.conductivity, |k, plane| {
            let p0 = g.plane_start(k);
            for j in 0..g.n[1] {
                for c in g.row(j, k) {
                    plane[c - p0] = phases.conductivity(c, t_n[c]);
                }
            }
        });
        comm.exchange_halos(g, &mut self.conductivity);
        let kf = &self.conductivity;
        let h = g.cell;
        let [_, sy, sz] = g.stride();
        let n = g.n;
        let periodic = g.periodic;
        let (cx, cy, cz) =
            (SharedMut32(self.op.cx.as_mut_ptr()), SharedMut32(self.op.cy.as_mut_ptr()), SharedMut32(self.op.cz.as_mut_ptr()));
        // Harmonic mean of the two cell conductivities times ΔL (area ΔL², distance ΔL).
        #[inline(always)]
        // In single precision, like the stored coefficient (4 lanes per vector instead of 2;
        // the operator is the stored one, so conservation does not depend on this rounding).
        fn harmonic_row(out: &mut [f32], a: &[f64], b: &[f64], h: f64) {
            let h2 = 2.0 * h as f32;
            for ((o, &ka), &kb) in out.iter_mut().zip(a).zip(b) {
                let (ka, kb) = (ka as f32, kb as f32);
                let s = ka + kb;
                *o = if s > 0.0 { h2 * ka * kb / s } else { 0.0 };
            }
        }
        let nx = n[0];
        // Planes 0..=n_z: plane n_z holds the top boundary z-faces.
        (0..=n[2]).into_par_iter().for_each(|k| {
            let z_open = (k > 0 && k < n[2]) || (periodic[2] && n[2] > 1);
            for j in 0..=n[1] {
                let y_open = (j > 0 && j < n[1]) || (periodic[1] && n[1] > 1);
                let s = g.idx(0, j, k);
                // SAFETY: plane k is written by this task only; the rows lie in the grid.
                let row = |p: SharedMut32, len: usize| unsafe { std::slice::from_raw_parts_mut(p.at(s), len) };
                if j < n[1] && k < n[2] {
                    // x faces 0..=nx of the row: interior faces from neighbours, the two
                    // boundary faces wrap (periodic) or are closed
                    let out = row(cx, nx + 1);
                    harmonic_row(&mut out[1..nx], &kf[s..s + nx - 1], &kf[s + 1..s + nx], h);
                    let wrap = periodic[0] && nx > 1;
                    let edge = if wrap { harmonic_one(kf[s + nx - 1], kf[s], h) } else { 0.0 };
                    out[0] = edge;
                    out[nx] = edge;
                }
                if k < n[2] {
                    let out = row(cy, nx);
                    if y_open {
                        harmonic_row(out, &kf[s - sy..s - sy + nx], &kf[s..s + nx], h);
                    } else {
                        out.iter_mut().for_each(|v| *v = 0.0);
                    }
                }
                if j < n[1] {
                    let out = row(cz, nx);
                    if z_open {
                        harmonic_row(out, &kf[s - sz..s - sz + nx], &kf[s..s + nx], h);
                    } else {
                        out.iter_mut().for_each(|v| *v = 0.0);
                    }
                }
            }
        });
        for f in self.fixed.iter_mut() {
            f.conductance = (2.0 * kf[f.cell] * h) as f32 as f64;
        }
    }

    /// Cell terms about the current iterate T^m = `temperature` (with `enthalpy` = E^m,
    /// equal to `e_start` = E^n when `first`): storage with the apparent heat capacity a = dE/dT, the losses of the
    /// surface cells linearised about T^m, fixed-temperature faces, the right-hand side and
    /// the smoother's inverse diagonal. Returns Σ S V (W).
    #[allow(clippy::too_many_arguments)]
    fn assemble_cells(
        &mut self,
        phases: &Phases,
        source: &[f64],
        dt: f64,
        temperature: &[f64],
        enthalpy: &[f64],
        e_start: &[f64],
        first: bool,
    ) -> f64 {
        let g = &self.grid;
        let p = &self.params;
        let vol = g.cell_volume();
        let n = g.n;
        let t = temperature;
        let ptr = (
            SharedMut(self.slope.as_mut_ptr()),
            SharedMut32(self.op.diag.as_mut_ptr()),
            SharedMut(self.rhs.as_mut_ptr()),
            SharedMut32(self.op.inv_diag.as_mut_ptr()),
        );
        let e_old = e_start;
        let [_, sy, sz] = g.stride();
        let (cx, cy, cz) = (&self.op.cx, &self.op.cy, &self.op.cz);
        // Σ of the six face conductances of cell c (for the smoother's inverse diagonal).
        let faces =
            |c: usize| -> f64 { cx[c] as f64 + cx[c + 1] as f64 + cy[c] as f64 + cy[c + sy] as f64 + cz[c] as f64 + cz[c + sz] as f64 };
        let vol_dt = vol / dt;
        let deposited: Vec<f64> = (0..n[2])
            .into_par_iter()
            .map(|k| {
                let (slope, diag, rhs, inv) = ptr;
                let mut sum = 0.0;
                for j in 0..n[1] {
                    for c in g.row(j, k) {
                        let tc = t[c];
                        let a = phases.slope(c, tc);
                        // The diagonal is stored in single precision; the right-hand side
                        // uses the rounded value for the T^m term, so a cell in equilibrium
                        // stays exactly in equilibrium.
                        let d = ((a * vol_dt) as f32) as f64;
                        let s_v = source[c] * vol;
                        sum += s_v;
                        let change = if first { 0.0 } else { (enthalpy[c] - e_old[c]) * vol_dt };
                        let full = d + faces(c);
                        // SAFETY: plane k is written by this task only.
                        unsafe {
                            *slope.at(c) = a;
                            *diag.at(c) = d as f32;
                            *inv.at(c) = if full > 0.0 { (1.0 / full) as f32 } else { 0.0 };
                            *rhs.at(c) = d * tc - change + s_v;
                        }
                    }
                }
                sum
            })
            .collect();
        // Surface losses (Eq. 24): h_c (T − T_ref) and ε σ_sb (T⁴ − T_ref⁴), times
        // |∇α′_1| 2Cρ_T/(C_iρ_i)_sum, linearised about T^m.
        if p.convection || p.radiation || p.evaporative_cooling.is_some() {
            let (diag, rhs) = (SharedMut32(self.op.diag.as_mut_ptr()), SharedMut(self.rhs.as_mut_ptr()));
            self.surface.par_iter_mut().for_each(|sc| {
                let c = sc.cell;
                let tc = t[c];
                let (_, rc, rc_sum) = phases.storage(c, tc, true);
                let w = sc.area * 2.0 * rc / rc_sum;
                let (mut base, mut dloss) = (0.0, 0.0);
                if p.convection {
                    base += p.convection_coefficient * (tc - p.reference_temperature) * w;
                    dloss += p.convection_coefficient * w;
                }
                if p.radiation {
                    let tr = p.reference_temperature;
                    base += p.emissivity * STEFAN_BOLTZMANN * (tc.powi(4) - tr.powi(4)) * w;
                    dloss += 4.0 * p.emissivity * STEFAN_BOLTZMANN * tc.powi(3) * w;
                }
                if let Some((p0, lv, m, t_lv)) = p.evaporative_cooling {
                    // Eq. 24, seventh term: 0.82 p0 L_v M/√(2πMRT) exp(L_v M (T − T_LV)/(R T T_LV))
                    let (q, dq_dt) = evaporative_flux_and_slope(tc, p0, lv, m, t_lv);
                    base += q * w;
                    dloss += dq_dt * w;
                }
                sc.base = base;
                sc.slope = dloss;
                // SAFETY: every surface cell appears once in the list.
                unsafe {
                    let old = *diag.at(c) as f64;
                    let new = ((old + dloss * vol) as f32) as f64;
                    *diag.at(c) = new as f32;
                    *rhs.at(c) += (new - old) * tc - base * vol;
                }
            });
        }
        let mut changed: Vec<usize> = if p.convection || p.radiation || p.evaporative_cooling.is_some() {
            self.surface.iter().map(|s| s.cell).collect()
        } else {
            Vec::new()
        };
        // Fixed-temperature faces: conductance to the face, folded into diagonal and rhs.
        for f in &self.fixed {
            let c = f.cell;
            let old = self.op.diag[c] as f64;
            let new = ((old + f.conductance) as f32) as f64;
            self.op.diag[c] = new as f32;
            self.rhs[c] += (new - old - f.conductance) * t[c] + f.conductance * f.temperature;
            changed.push(c);
        }
        for c in changed {
            let full = self.op.full_diagonal(c, sy, sz);
            self.op.inv_diag[c] = if full > 0.0 { (1.0 / full) as f32 } else { 0.0 };
        }
        deposited.iter().sum()
    }

    /// Net conduction into the domain through fixed-temperature faces at T*, W (local).
    fn boundary_inflow(&self) -> f64 {
        self.fixed.iter().map(|f| f.conductance * (f.temperature - self.t_star[f.cell])).sum()
    }

    /// E^{m+1} and T^{m+1} = T(E^{m+1}) from the linear solution T*, in place over E^m and
    /// T^m, and the surface losses at T* as the linear system used them.
    fn update(&self, phases: &Phases, temperature: &mut [f64], enthalpy: &mut [f64]) -> IterateReport {
        let g = &self.grid;
        let vol = g.cell_volume();
        let e_ptr = SharedMut(enthalpy.as_mut_ptr());
        let t_ptr = SharedMut(temperature.as_mut_ptr());
        let bin_of = |t: f64| phases.metal_table.locate(t).0;
        // Surface losses at T* as linearised (before T^m is overwritten).
        let mut r = IterateReport::default();
        if self.params.convection || self.params.radiation || self.params.evaporative_cooling.is_some() {
            for sc in &self.surface {
                let change = self.t_star[sc.cell] - temperature[sc.cell];
                r.surface_change = r.surface_change.max(change.abs());
                r.surface_loss += (sc.base + sc.slope * change) * vol;
            }
        }
        let parts: Vec<IterateReport> = (0..g.n[2])
            .into_par_iter()
            .map(|k| {
                let mut r = IterateReport::default();
                for j in 0..g.n[1] {
                    for c in g.row(j, k) {
                        let ts = self.t_star[c];
                        // SAFETY: plane k of `temperature` is read and written by this task only.
                        let tm = unsafe { *t_ptr.at(c) };
                        let a = self.slope[c];
                        let dt_cell = ts - tm;
                        // SAFETY: plane k of both fields is written by this task only.
                        unsafe {
                            let e_m = *e_ptr.at(c);
                            // T* in the bin of T^m: E is linear there, so a is exact and the
                            // update is consistent by construction.
                            if bin_of(ts) == bin_of(tm) {
                                *e_ptr.at(c) = e_m + a * dt_cell;
                                *t_ptr.at(c) = ts;
                                continue;
                            }
                            // Voller's update books exactly the energy the linear system
                            // balanced; it is right whenever the slope a at T^m does not
                            // exceed the chord slope to T* (e.g. a front entering the
                            // latent-heat bin). Where a overestimates the chord (argon's
                            // ρC ∝ T^-1.05 over a large step) it would overshoot: take E(T*)
                            // there, a Newton step on T.
                            let e_chord = phases.energy(c, ts);
                            let chord = if dt_cell != 0.0 { (e_chord - e_m) / dt_cell } else { a };
                            let (e_new, t_new, lin_err) = if chord < a {
                                (e_chord, ts, (a - chord) / a * dt_cell.abs())
                            } else {
                                let e_v = e_m + a * dt_cell;
                                (e_v, phases.temperature(c, e_v, ts), 0.0)
                            };
                            *e_ptr.at(c) = e_new;
                            *t_ptr.at(c) = t_new;
                            let mm = (t_new - ts).abs().max(lin_err);
                            if mm > r.mismatch {
                                r.mismatch = mm;
                                r.worst_cell = c;
                            }
                        }
                    }
                }
                r
            })
            .collect();
        if let Some(w) = parts.iter().max_by(|a, b| a.mismatch.total_cmp(&b.mismatch)) {
            r.mismatch = w.mismatch;
            r.worst_cell = w.worst_cell;
        }
        r
    }
}

/// What one enthalpy update found (local to the block).
#[derive(Clone, Copy, Debug, Default)]
struct IterateReport {
    /// max |T^{m+1} − T*| and the linearisation error, K.
    mismatch: f64,
    /// The cell (memory index) where `mismatch` is largest.
    worst_cell: usize,
    /// max |T* − T^m| over cells with surface losses, K.
    surface_change: f64,
    /// Surface losses at T* as linearised, W.
    surface_loss: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The evaporative flux of Eq. 24 at the boiling point, and the slope the linearised
    /// loss uses against a central difference.
    #[test]
    fn evaporative_flux_value_and_slope() {
        let (p0, lv, m, t_lv) = (101_000.0, 9.83e6, 0.0446, 3315.0);
        let at_boiling = 0.82 * p0 * lv * m / (2.0 * std::f64::consts::PI * m * GAS_CONSTANT * t_lv).sqrt();
        assert!((evaporative_flux(t_lv, p0, lv, m, t_lv) / at_boiling - 1.0).abs() < 1e-14);
        for t in [2000.0, 3000.0, 3500.0] {
            let (_, slope) = evaporative_flux_and_slope(t, p0, lv, m, t_lv);
            let d = 1e-3;
            let numeric = (evaporative_flux(t + d, p0, lv, m, t_lv) - evaporative_flux(t - d, p0, lv, m, t_lv)) / (2.0 * d);
            assert!((slope / numeric - 1.0).abs() < 1e-6, "T {t}: {slope} vs {numeric}");
        }
        assert_eq!(evaporative_flux(0.0, p0, lv, m, t_lv), 0.0);
    }

    /// The Ti-6Al-4V, argon and vapour tables, and solver settings without surface losses, of
    /// the advection tests.
    fn advection_test_setup() -> ([ThermalTable; 3], ThermalParams) {
        use crate::materials::{argon, ti6al4v, ti6al4v_vapor};
        let tmax = crate::case::TABLE_T_MAX;
        let tables = [
            ThermalTable::new(&ti6al4v(), true, tmax),
            ThermalTable::new(&argon(), false, tmax),
            ThermalTable::new(&ti6al4v_vapor(), false, tmax),
        ];
        let params = ThermalParams {
            linear_tolerance: 1e-10,
            tolerance_from_first_step: false,
            linear_max_iterations: 100,
            enthalpy_tolerance: 1e-6,
            surface_tolerance: 0.1,
            max_iterations: 10,
            convection: false,
            radiation: false,
            convection_coefficient: 0.0,
            emissivity: 0.0,
            reference_temperature: 300.0,
            evaporative_cooling: None,
            face_temperature: [None; 6],
        };
        (tables, params)
    }

    /// A metal mist flowing through a chain of 40 cells, each cell's mist and all it receives
    /// leaving within the step (the flow-through rule), with argon flowing back: every cell
    /// loses exactly the enthalpy its own mist held at its temperature, and the result is the
    /// same whether the flow runs with or against the memory order (a chain longer than the
    /// sweeps once allowed, against the order, let stale upstream values through).
    #[test]
    fn a_mist_flowing_through_a_long_chain_takes_its_own_enthalpy_either_way() {
        let n = 40;
        let (h, dt) = (10e-6, 1e-9);
        let g = Grid::new([n, 1, 1], h, [0.0; 3], [false, true, true], 2);
        let vol = g.cell_volume();
        let ([metal_t, gas_t, vapor_t], params) = advection_test_setup();
        // cell of the q-th place along the flow, and the face (low face of a cell) between
        // places q and q + 1 with the sign of +axis along the flow
        let run = |forward: bool, mist: f64| -> (Vec<f64>, Vec<f64>) {
            let cell = |q: usize| g.idx(if forward { q } else { n - 1 - q }, 0, 0);
            let face = |q: usize| if forward { (cell(q + 1), 1.0) } else { (cell(q), -1.0) };
            let before_metal: Vec<f64> = {
                let mut m = g.zeros();
                (0..n).for_each(|q| m[cell(q)] = mist);
                m
            };
            let vapor = g.zeros();
            let mut temperature = g.zeros();
            (0..n).for_each(|q| temperature[cell(q)] = 2000.0 + 100.0 * q as f64);
            // the mist of places 0..=q crosses face q; argon flows back (no net volume)
            let mut metal_faces = [g.zeros(), g.zeros(), g.zeros()];
            let mut after_metal = before_metal.clone();
            for q in 0..n - 1 {
                let (f, sign) = face(q);
                let crossing = (q + 1) as f64 * mist;
                metal_faces[0][f] = sign * crossing * vol;
                after_metal[cell(q)] -= crossing;
                after_metal[cell(q + 1)] += crossing;
            }
            let gas: Vec<f64> = after_metal.iter().map(|m| 1.0 - m).collect();
            let flux = [g.zeros(), g.zeros(), g.zeros()];
            let faces = [metal_faces, [g.zeros(), g.zeros(), g.zeros()]];
            let mut solver = ThermalSolver::new(&g, params.clone());
            let before_gas: Vec<f64> = before_metal.iter().map(|m| 1.0 - m).collect();
            let start = Phases {
                metal: &before_metal,
                gas: &before_gas,
                vapor: &vapor,
                metal_table: &metal_t,
                gas_table: &gas_t,
                vapor_table: &vapor_t,
            };
            let mut enthalpy = g.zeros();
            solver.enthalpy_from_temperature(&start, &temperature, &mut enthalpy);
            let e0 = enthalpy.clone();
            let t0 = temperature.clone();
            let phases = Phases { metal: &after_metal, gas: &gas, vapor: &vapor, ..start };
            let step = PhaseTransport {
                flux: &flux,
                face_volumes: &faces,
                before: (&before_metal, &vapor),
                transfer: &[],
                dt,
                inflow_temperature: 300.0,
            };
            solver.advect(&phases, &step, &mut temperature, &mut enthalpy);
            // what each place would hold if its mist left with its own enthalpy and the
            // argon moved at its donors' temperatures
            let expected: Vec<f64> = (0..n - 1)
                .map(|q| {
                    let gas_in = (q + 1) as f64 * mist * gas_t.energy(t0[cell(q + 1)]);
                    let gas_out = if q > 0 { q as f64 * mist * gas_t.energy(t0[cell(q)]) } else { 0.0 };
                    e0[cell(q)] - mist * metal_t.energy(t0[cell(q)]) + gas_in - gas_out
                })
                .collect();
            let got: Vec<f64> = (0..n - 1).map(|q| enthalpy[cell(q)]).collect();
            ((0..n).map(|q| temperature[cell(q)]).collect(), expected.iter().zip(&got).map(|(e, g)| (g - e) / e).collect())
        };
        // a mist of 1e-4, and a trace of 1e-160 whose face volumes (1e-175 m³) square to
        // nothing in double precision (a product of two once gave an infinite enthalpy)
        for mist in [1e-4, 1e-160] {
            let (with, err_with) = run(true, mist);
            let (against, err_against) = run(false, mist);
            for (q, (a, b)) in with.iter().zip(&against).enumerate() {
                assert!((a - b).abs() < 1e-9, "mist {mist:e}, place {q}: {a} K with the memory order, {b} K against it");
            }
            for (q, e) in err_with.iter().chain(&err_against).enumerate() {
                assert!(e.abs() < 1e-12, "mist {mist:e}, place {}: enthalpy off by {e:e} (relative)", q % (n - 1));
            }
        }
    }

    /// The bounding's enthalpy, on a periodic line of three cells of half metal at 2000 K
    /// where cell 1 evaporates 0.05 of metal into 0.02 of vapour (the transfer, not
    /// bounding) and cell 0 ends the step with 0.1 more metal than its face volumes brought:
    /// - unbalanced (nothing taken elsewhere, as a clip without its hand-back), at rest and
    ///   in two sub-cycles of a Courant 2 flow around the line: the metal comes at cell 0's
    ///   own enthalpy, the advection reports 0.1 V (e_metal − e_gas)(2000 K) as bounding,
    ///   cell 0 gains it and keeps its temperature, and the transfer is counted as
    ///   evaporation (at rest);
    /// - balanced (cell 2, at 2500 K, ends with 0.1 less, as a hand-back would), at rest:
    ///   the metal moves with cell 2's enthalpy and the gas the other way with cell 0's, the
    ///   bounding gives nothing in all, and cell 0 gains 0.1 (e_metal(2500 K) − e_gas(2000 K)).
    #[test]
    fn the_bounding_moves_enthalpy_with_the_volume_it_moves() {
        let (h, dt, t0, t2) = (10e-6, 1e-9, 2000.0, 2500.0);
        let g = Grid::new([3, 1, 1], h, [0.0; 3], [true, true, true], 2);
        let vol = g.cell_volume();
        let ([metal_t, gas_t, vapor_t], params) = advection_test_setup();
        let cells: Vec<usize> = (0..3).map(|i| g.idx(i, 0, 0)).collect();
        let e_vapor_formed = vapor_t.energy(3500.0);
        for (courant, balanced) in [(0.0, false), (2.0, false), (0.0, true)] {
            let before_metal = {
                let mut m = g.zeros();
                cells.iter().for_each(|&c| m[c] = 0.5);
                m
            };
            let before_vapor = g.zeros();
            let (mut after_metal, mut after_vapor) = (before_metal.clone(), before_vapor.clone());
            after_metal[cells[0]] += 0.1; // the bounding
            if balanced {
                after_metal[cells[2]] -= 0.1;
            }
            after_metal[cells[1]] -= 0.05; // the transfer
            after_vapor[cells[1]] += 0.02;
            let gas: Vec<f64> = after_metal.iter().zip(&after_vapor).map(|(m, v)| 1.0 - m - v).collect();
            let before_gas: Vec<f64> = before_metal.iter().map(|m| 1.0 - m).collect();
            // a uniform flow along +x at the Courant number given (every face, with the
            // periodic twin), carrying half metal
            let flux_x = courant * vol / dt;
            let mut flux = [g.zeros(), g.zeros(), g.zeros()];
            let mut metal_faces = [g.zeros(), g.zeros(), g.zeros()];
            for i in 0..=3 {
                let f = g.idx(i, 0, 0);
                flux[0][f] = flux_x;
                metal_faces[0][f] = 0.5 * flux_x * dt;
            }
            let faces = [metal_faces, [g.zeros(), g.zeros(), g.zeros()]];
            let start = Phases {
                metal: &before_metal,
                gas: &before_gas,
                vapor: &before_vapor,
                metal_table: &metal_t,
                gas_table: &gas_t,
                vapor_table: &vapor_t,
            };
            let mut solver = ThermalSolver::new(&g, params.clone());
            let mut temperature = g.zeros();
            cells.iter().for_each(|&c| temperature[c] = t0);
            if balanced {
                temperature[cells[2]] = t2;
            }
            let mut enthalpy = g.zeros();
            solver.enthalpy_from_temperature(&start, &temperature, &mut enthalpy);
            let e0 = enthalpy.clone();
            let phases = Phases { metal: &after_metal, gas: &gas, vapor: &after_vapor, ..start };
            let transfer = [(cells[1], 0.05, 0.02, e_vapor_formed)];
            let step = PhaseTransport {
                flux: &flux,
                face_volumes: &faces,
                before: (&before_metal, &before_vapor),
                transfer: &transfer,
                dt,
                inflow_temperature: 300.0,
            };
            let moved = solver.advect(&phases, &step, &mut temperature, &mut enthalpy);
            let what = format!("Courant {courant}, balanced {balanced}");
            assert_eq!(moved.out_of_domain, 0.0);
            let gained = [0, 2].map(|i| (enthalpy[cells[i]] - e0[cells[i]]) * vol);
            if balanced {
                let expected = 0.1 * vol * (metal_t.energy(t2) - gas_t.energy(t0));
                let scale = 0.1 * vol * metal_t.energy(t2);
                assert!(moved.bounding.abs() < 1e-12 * scale, "{what}: bounding {:e} J", moved.bounding);
                assert!(
                    ((gained[0] - expected) / expected).abs() < 1e-9,
                    "{what}: cell 0 gained {:e} J, expected {expected:e} J",
                    gained[0]
                );
                assert!(
                    ((gained[1] + expected) / expected).abs() < 1e-9,
                    "{what}: cell 2 gained {:e} J, expected {:e} J",
                    gained[1],
                    -expected
                );
                assert!(
                    temperature[cells[0]] > t0 + 1.0,
                    "{what}: cell 0 at {} K after taking cell 2's hotter metal",
                    temperature[cells[0]]
                );
            } else {
                let expected = 0.1 * vol * (metal_t.energy(t0) - gas_t.energy(t0));
                assert!(
                    ((moved.bounding - expected) / expected).abs() < 1e-12,
                    "{what}: bounding {:e} J, expected {expected:e} J",
                    moved.bounding
                );
                assert!(
                    ((gained[0] - expected) / expected).abs() < 1e-9,
                    "{what}: cell 0 gained {:e} J, expected {expected:e} J",
                    gained[0]
                );
                assert!((temperature[cells[0]] - t0).abs() < 1e-6, "{what}: the bounding moved cell 0 to {} K", temperature[cells[0]]);
            }
            if courant == 0.0 {
                // (sub-cycled, the second half of the transfer leaves cell 1 at the
                // temperature the first half's hotter vapour gave it)
                let evaporated = (0.05 * metal_t.energy(t0) - 0.02 * e_vapor_formed) * vol;
                assert!(((moved.evaporation - evaporated) / evaporated).abs() < 1e-12, "{what}: {moved:?}");
            }
        }
    }

    /// One energy advection of `g` over `dt` (s) from the fractions `before` (metal, vapour)
    /// to `after` (gas the rest) with the temperature `temperature` (K, updated), the fluxes
    /// and face volumes given and no transfer: what it moved, and the enthalpy (J/m³) before
    /// and after.
    fn advect_once_from(
        g: &Grid,
        tables: &[ThermalTable; 3],
        params: ThermalParams,
        before: (&[f64], &[f64]),
        after: (&[f64], &[f64]),
        flux: &[Vec<f64>; 3],
        faces: &[[Vec<f64>; 3]; 2],
        dt: f64,
        temperature: &mut [f64],
    ) -> (AdvectedEnergy, Vec<f64>, Vec<f64>) {
        let [metal_t, gas_t, vapor_t] = tables;
        let rest = |(m, v): (&[f64], &[f64])| -> Vec<f64> { m.iter().zip(v).map(|(m, v)| 1.0 - m - v).collect() };
        let (before_gas, after_gas) = (rest(before), rest(after));
        let start =
            Phases { metal: before.0, gas: &before_gas, vapor: before.1, metal_table: metal_t, gas_table: gas_t, vapor_table: vapor_t };
        let mut solver = ThermalSolver::new(g, params);
        let mut enthalpy = g.zeros();
        solver.enthalpy_from_temperature(&start, temperature, &mut enthalpy);
        let e0 = enthalpy.clone();
        let phases = Phases { metal: after.0, gas: &after_gas, vapor: after.1, ..start };
        let step = PhaseTransport { flux, face_volumes: faces, before, transfer: &[], dt, inflow_temperature: 300.0 };
        let moved = solver.advect(&phases, &step, temperature, &mut enthalpy);
        (moved, e0, enthalpy)
    }

    /// A cell over-drained by its face volumes and clipped, on a periodic line of four
    /// cells in a Courant 0.5 flow along +x: cell 0 holds 0.02 of metal at 6000 K, its face
    /// volumes carry 0.03 of metal out (α^* = −0.01, clipped to 0), and
    /// - the hand-back takes the 0.01 from cells 2 and 3 (half metal at 2000 K), 0.005 each:
    ///   the clipped cell gets its volume back at its own enthalpy, so it ends as the gas it
    ///   is, between its own 6000 K and the 2000 K gas that flowed in (given it back at the
    ///   hand-back's cooler metal enthalpy, it was left ~100× below its gas's enthalpy: a
    ///   temperature below zero), the hand-back's cells pay for it, and the bounding gives
    ///   nothing in all;
    /// - nothing is handed back (cells 2 and 3 lose 1e-16 each, rounding): the clipped cell
    ///   ends the same, the bounding reports the 0.01 of metal it made (at the clipped cell's
    ///   enthalpy, less the gas it displaced), and cells 2 and 3 keep their temperatures
    ///   (their rounding-level volumes do not take the clipped cell's balance).
    #[test]
    fn a_clipped_cell_gets_its_volume_back_at_its_own_enthalpy() {
        for handed_back in [true, false] {
            let (h, dt, t_hot, t_pool) = (10e-6, 1e-9, 6000.0, 2000.0);
            let g = Grid::new([4, 1, 1], h, [0.0; 3], [true, true, true], 2);
            let vol = g.cell_volume();
            let (tables, params) = advection_test_setup();
            let [metal_t, gas_t, _] = &tables;
            let cells: Vec<usize> = (0..4).map(|i| g.idx(i, 0, 0)).collect();
            let mut before_metal = g.zeros();
            let mut temperature = g.zeros();
            for (i, &c) in cells.iter().enumerate() {
                before_metal[c] = if i == 0 { 0.02 } else { 0.5 };
                temperature[c] = if i == 0 { t_hot } else { t_pool };
            }
            let before_vapor = g.zeros();
            let mut after_metal = before_metal.clone();
            after_metal[cells[0]] = 0.0; // 0.02 − 0.03, clipped
            after_metal[cells[1]] += 0.03;
            let taken = if handed_back { 0.005 } else { 1e-16 };
            after_metal[cells[2]] -= taken; // the hand-back, or rounding
            after_metal[cells[3]] -= taken;
            let after_vapor = g.zeros();
            let flux_x = 0.5 * vol / dt;
            let mut flux = [g.zeros(), g.zeros(), g.zeros()];
            for i in 0..=4 {
                flux[0][g.idx(i, 0, 0)] = flux_x;
            }
            // metal crosses only the face between cells 0 and 1 (its periodic twin carries none)
            let mut metal_faces = [g.zeros(), g.zeros(), g.zeros()];
            metal_faces[0][g.idx(1, 0, 0)] = 0.03 * vol;
            let faces = [metal_faces, [g.zeros(), g.zeros(), g.zeros()]];
            let (moved, e0, enthalpy) = advect_once_from(
                &g,
                &tables,
                params,
                (&before_metal, &before_vapor),
                (&after_metal, &after_vapor),
                &flux,
                &faces,
                dt,
                &mut temperature,
            );
            // cell 0: 0.02 of metal and 0.48 of gas left at 6000 K, 0.5 of gas came from cell 3
            let expected = 0.5 * (gas_t.energy(t_hot) + gas_t.energy(t_pool));
            let got = enthalpy[cells[0]];
            assert!(((got - expected) / expected).abs() < 1e-9, "the clipped cell: {got:e} J/m³, expected {expected:e} J/m³");
            let t0 = temperature[cells[0]];
            assert!(t0 > t_pool && t0 < t_hot, "the clipped cell at {t0} K");
            let scale = 0.01 * vol * metal_t.energy(t_hot);
            let total: f64 = cells.iter().map(|&c| (enthalpy[c] - e0[c]) * vol).sum();
            let what = if handed_back { "handed back" } else { "not handed back" };
            if handed_back {
                assert!(moved.bounding.abs() < 1e-12 * scale, "{what}: bounding {:e} J", moved.bounding);
                assert!(total.abs() < 1e-12 * scale, "{what}: the line's enthalpy changed by {total:e} J");
                // the hand-back's cells paid what the clipped cell's metal held, half each
                for &c in &cells[2..] {
                    assert!(temperature[c] < t_pool - 1.0 && temperature[c] > 0.0, "cell {c} at {} K", temperature[c]);
                }
                let (t2, t3) = (temperature[cells[2]], temperature[cells[3]]);
                assert!((t2 - t3).abs() < 0.1 * (t_pool - t2), "the hand-back's cells at {t2} and {t3} K");
            } else {
                let made = 0.01 * vol * (metal_t.energy(t_hot) - gas_t.energy(t_hot));
                assert!(((moved.bounding - made) / made).abs() < 1e-9, "{what}: bounding {:e} J, expected {made:e} J", moved.bounding);
                assert!(((total - made) / made).abs() < 1e-9, "{what}: the line's enthalpy changed by {total:e} J, expected {made:e} J");
                for &c in &cells[2..] {
                    assert!((temperature[c] - t_pool).abs() < 1e-6, "{what}: cell {c} at {} K", temperature[c]);
                }
            }
        }
    }

    /// The clipped cell of a sub-cycled step: a periodic line of five cells in a Courant 4
    /// flow along +x (four sub-steps, every cell carried in them), vapour everywhere but
    /// for metal. Cell 1 is vapour at 8000 K with a trace of metal (1e-9) whose face volumes
    /// bring 0.0127 of metal in from cell 0 (half metal at 3000 K) and take 0.0214 out to
    /// cell 2 (half metal at 3000 K): α^* < 0, clipped to 0, and handed back from cells 3
    /// and 4 (half metal at 8000 K). What the face volumes take beyond all cell 1 held and
    /// received leaves at its enthalpy at the step start, at which the bounding gives it back,
    /// so every temperature stays within the 3000–8000 K it started in (cell 1 ends at
    /// 4386 K) and the line's enthalpy is kept. (Taken at the sub-steps' temperature, that
    /// volume's enthalpy, against the vapour's small heat capacity, fed each sub-step's error
    /// into the next: cell 1 ran up to 55 549 K and cell 0 fell to 2975 K.)
    #[test]
    fn a_sub_cycled_clipped_cell_stays_within_its_neighbours_temperatures() {
        let (h, dt, t_hot, t_cool) = (10e-6, 1e-9, 8000.0, 3000.0);
        let g = Grid::new([5, 1, 1], h, [0.0; 3], [true, true, true], 2);
        let vol = g.cell_volume();
        let (tables, params) = advection_test_setup();
        let metal_t = &tables[0];
        let cells: Vec<usize> = (0..5).map(|i| g.idx(i, 0, 0)).collect();
        let (mut before_metal, mut temperature) = (g.zeros(), g.zeros());
        for (i, &c) in cells.iter().enumerate() {
            before_metal[c] = if i == 1 { 1e-9 } else { 0.5 };
            temperature[c] = if i == 0 || i == 2 { t_cool } else { t_hot };
        }
        let before_vapor: Vec<f64> = before_metal.iter().map(|m| 1.0 - m).collect();
        let (into_1, out_of_1) = (0.0127, 0.0214);
        let mut after_metal = before_metal.clone();
        after_metal[cells[0]] -= into_1;
        after_metal[cells[1]] = 0.0; // 1e-9 + 0.0127 − 0.0214, clipped
        after_metal[cells[2]] += out_of_1;
        let handed_back = out_of_1 - into_1 - 1e-9;
        after_metal[cells[3]] -= 0.5 * handed_back;
        after_metal[cells[4]] -= 0.5 * handed_back;
        let after_vapor: Vec<f64> = after_metal.iter().map(|m| 1.0 - m).collect();
        // Courant 4 on every face; the vapour is the rest of each face's volume
        let flux_x = 4.0 * vol / dt;
        let (mut flux, mut metal_faces, mut vapor_faces) =
            ([g.zeros(), g.zeros(), g.zeros()], [g.zeros(), g.zeros(), g.zeros()], [g.zeros(), g.zeros(), g.zeros()]);
        for i in 0..=5 {
            let f = g.idx(i, 0, 0);
            flux[0][f] = flux_x;
            metal_faces[0][f] = match i {
                1 => into_1 * vol,
                2 => out_of_1 * vol,
                _ => 0.0,
            };
            vapor_faces[0][f] = flux_x * dt - metal_faces[0][f];
        }
        let faces = [metal_faces, vapor_faces];
        let (moved, e0, enthalpy) = advect_once_from(
            &g,
            &tables,
            params,
            (&before_metal, &before_vapor),
            (&after_metal, &after_vapor),
            &flux,
            &faces,
            dt,
            &mut temperature,
        );
        let total_before: f64 = cells.iter().map(|&c| e0[c] * vol).sum();
        for (i, &c) in cells.iter().enumerate() {
            let t = temperature[c];
            assert!((t_cool - 1e-6..=t_hot + 1e-6).contains(&t), "cell {i} at {t} K, outside the {t_cool}–{t_hot} K it started in");
        }
        let total: f64 = cells.iter().map(|&c| enthalpy[c] * vol).sum();
        let scale = handed_back * vol * metal_t.energy(t_hot);
        assert!(moved.bounding.abs() < 1e-12 * total_before, "bounding {:e} J", moved.bounding);
        assert!((total - total_before).abs() < 1e-9 * scale, "the line's enthalpy changed by {:e} J", total - total_before);
    }

    /// Flow-through cells on a loop (0 → 1 → 2 → 0) with a chain hanging off it (2 → 3 → 4),
    /// listed against the flow: each lets out the mean of its own value and its upstream's;
    /// the settled values solve the loop's linear equations.
    #[test]
    fn flow_through_values_settle_on_a_loop_and_its_chain() {
        let own = [1.0, 2.0, 4.0, 8.0, 16.0];
        let upstream = [2, 0, 1, 2, 3];
        // listed 4, 3, 2, 1, 0 (cells 10..14, phase 0)
        let through: Vec<(usize, [usize; 3], usize)> = (0..5).rev().map(|e| (10 + e, [0; 3], 0)).collect();
        let entry = |i: usize| through[i].0 - 10;
        let mut leaving = [vec![0.0; 15], vec![0.0; 15], vec![0.0; 15]];
        settle_flow_through(
            &through,
            |i| std::iter::once(10 + upstream[entry(i)]),
            |i, l: &[Vec<f64>; 3]| 0.5 * (own[entry(i)] + l[0][10 + upstream[entry(i)]]),
            &mut leaving,
        );
        // L0 = (1 + L2)/2, L1 = (2 + L0)/2, L2 = (4 + L1)/2: L0 = 7/4 + L0/8, so L0 = 2
        let l0 = 2.0;
        let l1 = (2.0 + l0) / 2.0;
        let l2 = (4.0 + l1) / 2.0;
        let l3 = (8.0 + l2) / 2.0;
        let l4 = (16.0 + l3) / 2.0;
        for (e, want) in [l0, l1, l2, l3, l4].into_iter().enumerate() {
            assert!((leaving[0][10 + e] - want).abs() < 1e-11, "cell {e}: {} against {want}", leaving[0][10 + e]);
        }
    }
}
