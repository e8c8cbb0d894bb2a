//! Evaporation with the Knudsen-layer-equivalent model of §2.2 (Eqs. 2–6, 19).
//!
//! Every step, from the temperatures and fractions after the phase advection:
//!
//! ```text
//!   Region V   vaporised metal:   α₁ > 0, T > T_LV, on the interface (a face neighbour with less metal)
//!   Region IV  inner boundary:    α₁ = 0, a face neighbour of a Region V cell
//!   Region III generated vapour:  α₁ = 0, not IV or V, a face neighbour of a Region IV cell
//!
//!   ṁ_i   = j(T_i) A_i / V                  metal lost by V cell i, kg/(m³ s)   (Eq. 19)
//!   j(T)  = 0.54 p0 √(M/(2πRT)) exp(L_v M (T − T_LV)/(R T T_LV))                   kg/(m² s)
//!   (ṁ_v)_k = Σ_i ṁ_i V/V_k                 vapour gained by III cell k         (Eq. 2)
//!   (F_v)_k = −Σ_i (F_r)_i,  F_r = p_r A_i n_i / V   reaction of the recoil       (Eq. 3)
//!   (φ_v)_k = Σ_i (ṁ_i V/ρ_v) e_v(T_i) / V_k        the vapour is formed at T_i   (Eq. 4)
//!   F_IB  = −K_IB (u_f − ū_t),  ρ_IB = ρ̄_t/2          on the IV cells             (Eqs. 5, 6)
//!   ∇·u   = Σ ṁ/ρ = (ṁ_v)_k/ρ_v − ṁ_i/ρ₁                                         (Eq. 18)
//! ```
//!
//! (Eq. 3 with `recoil_reaction`; without it the metal carries the recoil whole, which on a
//! curved hot surface is what keeps the melt from being torn: docs/model.md, readings)
//!
//! where cell k is the Region III cell whose centre lies within ΔL/2 of the line from cell
//! i's centre along its outward normal −n_i (n = ∇α₁/|∇α₁| points into the metal, ERRATA.md)
//! and is nearest to cell i, ū_t and ρ̄_t are the mean velocity and density of the Region V
//! cells next to the IV cell (the reference frames of the evaporation units it belongs to).
//!
//! Two readings, documented in docs/validation.md: Eq. 19's α₁/ΔL is the interface area per
//! volume of a surface cell whose interface lies on a cell face; keyhole uses the cell's
//! interface area A_i = ΔL² Σ_a Σ_± ½(|n_a(i)| + |n_a(i±a)|) (α_i − α_{i±a})⁺, which is α₁/ΔL·V
//! there and sums to the true area of a plane at any position and orientation, so the mass
//! loss does not depend on where the interface sits in its cells. The mean of the two cells'
//! normals is the normal at the face, where the interface crosses the line of cells; with the
//! cell's own normal alone a curve's area came out short by about 0.27 ΔL/R (first order). Eq. 4 heats the new vapour
//! to T_i with the metal's heat capacity; in the enthalpy form the vapour is formed with its
//! own enthalpy at T_i, and the difference to the metal enthalpy it came from is booked in the
//! energy budget as `evaporation`.
//!
//! The rates computed here set the divergence of this step's projection; the next step's
//! phase advection moves the mass with them (its face fluxes carry that divergence), so the
//! volume fractions stay summing to one.

use crate::grid::Grid;
use crate::materials::{Material, ThermalTable};

/// Region of a cell in the evaporation model (Fig. 2B).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Region {
    None = 0,
    /// Region III.
    GeneratedVapor = 3,
    /// Region IV.
    InnerBoundary = 4,
    /// Region V.
    VaporizedMetal = 5,
}

/// Metal fractions at or below this count as α₁ = 0 (VOF crumbs do not evaporate).
const ALPHA_EMPTY: f64 = 1e-6;
/// A cell whose metal exceeds its face neighbours' by less than this in all is not on the
/// interface (it would evaporate over less than 1e-4 ΔL²).
const MIN_DROP: f64 = 1e-4;
/// How far (in cells) the search for a generated-vapour cell follows the normal.
const SEARCH_CELLS: f64 = 6.0;

/// Parameters of the model (SI).
#[derive(Clone, Debug)]
pub struct EvaporationParams {
    /// Ambient pressure p0 of Eq. 19 and of the recoil pressure, Pa.
    pub ambient_pressure: f64,
    /// Densities of the metal and the vapour as the flow holds them, kg/m³.
    pub metal_density: f64,
    pub vapor_density: f64,
    /// Whether the recoil pressure acts on the metal (its reaction, Eq. 3, then acts on the
    /// vapour).
    pub recoil: bool,
    /// Whether the inner boundary (Eqs. 5, 6) and the recoil reaction (Eq. 3) act: the
    /// Knudsen-layer equivalent; without it only the mass transfer (Eqs. 2, 4, 19) acts.
    pub knudsen_layer: bool,
    /// Whether the recoil's reaction acts on the generated vapour (Eq. 3) when the
    /// Knudsen-layer equivalent is on.
    pub recoil_reaction: bool,
    /// K_IB of Eq. 5 (the metal's K_c, as in the paper), kg/(m³ s).
    pub inner_boundary_permeability: f64,
    /// Largest step, s: a cell never loses more than half its metal in one.
    pub max_dt: f64,
}

/// What one update found.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EvaporationReport {
    /// Cells in Regions V, IV and III.
    pub vaporized_cells: usize,
    pub inner_boundary_cells: usize,
    pub generated_vapor_cells: usize,
    /// Region V cells along whose normal no vapour cell was found (they do not evaporate).
    pub unmapped_cells: usize,
    /// Total evaporation rate, kg/s.
    pub rate: f64,
}

/// What an update set, cell by cell (see [`Evaporation::snapshot`]).
pub struct EvaporationSnapshot {
    #[allow(clippy::type_complexity)]
    cells: Vec<(usize, u8, [f64; 4], [f64; 3])>,
    inner_boundary: Vec<(usize, [f64; 3], f64)>,
    pairs: Vec<(usize, usize, f64)>,
    report: EvaporationReport,
}

/// The model's fields (allocated once).
pub struct Evaporation {
    grid: Grid,
    pub params: EvaporationParams,
    /// Region of each cell ([`Region`] as u8).
    pub region: Vec<u8>,
    /// Metal lost by each cell, kg/(m³ s) (Eq. 19, −ṁ₁).
    pub metal_loss: Vec<f64>,
    /// Vapour gained by each cell, kg/(m³ s) (Eq. 2, ṁ_v).
    pub vapor_gain: Vec<f64>,
    /// Enthalpy of the vapour formed in each cell per unit time, W/m³ (Eq. 4).
    pub vapor_energy: Vec<f64>,
    /// Divergence source Σ ṁ_i/ρ_i of each cell, 1/s (Eq. 18).
    pub divergence: Vec<f64>,
    /// Reaction of the recoil on the generated vapour, N/m³, cell-centred (Eq. 3).
    pub vapor_force: [Vec<f64>; 3],
    /// Inner boundary cells (Eqs. 5, 6): (cell, ū_t (m/s), ρ̄_t/2 (kg/m³)).
    pub inner_boundary: Vec<(usize, [f64; 3], f64)>,
    /// The evaporation units: (V cell, its III cell, metal mass rate (kg/s)).
    pub pairs: Vec<(usize, usize, f64)>,
    /// The cells written by the last update (to clear them cheaply).
    touched: Vec<usize>,
    pub report: EvaporationReport,
}

impl Evaporation {
    pub fn new(grid: &Grid, params: EvaporationParams) -> Self {
        let z = || grid.zeros();
        Evaporation {
            grid: grid.clone(),
            params,
            region: vec![0; grid.len()],
            metal_loss: z(),
            vapor_gain: z(),
            vapor_energy: z(),
            divergence: z(),
            vapor_force: [z(), z(), z()],
            inner_boundary: Vec::new(),
            pairs: Vec::new(),
            touched: Vec::new(),
            report: EvaporationReport::default(),
        }
    }

    /// The cells of the regions found by the last update (every cell with a rate, a
    /// force or a divergence source is among them).
    pub fn cells(&self) -> &[usize] {
        &self.touched
    }

    /// A copy of what the last update set (sparse: its cells), for undoing a step.
    pub fn snapshot(&self) -> EvaporationSnapshot {
        let cells = self
            .touched
            .iter()
            .map(|&c| {
                let force = [self.vapor_force[0][c], self.vapor_force[1][c], self.vapor_force[2][c]];
                (c, self.region[c], [self.metal_loss[c], self.vapor_gain[c], self.vapor_energy[c], self.divergence[c]], force)
            })
            .collect();
        EvaporationSnapshot { cells, inner_boundary: self.inner_boundary.clone(), pairs: self.pairs.clone(), report: self.report }
    }

    /// Puts back what [`Evaporation::snapshot`] copied.
    pub fn restore(&mut self, snap: &EvaporationSnapshot) {
        self.clear();
        for &(c, region, [loss, gain, energy, div], force) in &snap.cells {
            self.region[c] = region;
            self.metal_loss[c] = loss;
            self.vapor_gain[c] = gain;
            self.vapor_energy[c] = energy;
            self.divergence[c] = div;
            for a in 0..3 {
                self.vapor_force[a][c] = force[a];
            }
            self.touched.push(c);
        }
        self.inner_boundary.clone_from(&snap.inner_boundary);
        self.pairs.clone_from(&snap.pairs);
        self.report = snap.report;
    }

    /// Writes what the last update set into a checkpoint: the next step's phase advection
    /// moves mass with its pairs, and its energy advection gives the vapour their enthalpy.
    pub(crate) fn save(&self, w: &mut crate::io::checkpoint::CheckpointWriter) {
        let snap = self.snapshot();
        let cells: Vec<u64> = snap.cells.iter().map(|c| c.0 as u64).collect();
        let regions: Vec<u64> = snap.cells.iter().map(|c| c.1 as u64).collect();
        let rates: Vec<f64> = snap.cells.iter().flat_map(|c| c.2.into_iter().chain(c.3)).collect();
        w.u64s("evaporation.cells", &cells);
        w.u64s("evaporation.regions", &regions);
        w.f64s("evaporation.rates", &rates);
        let ib: Vec<u64> = snap.inner_boundary.iter().map(|b| b.0 as u64).collect();
        let ib_values: Vec<f64> = snap.inner_boundary.iter().flat_map(|b| b.1.into_iter().chain([b.2])).collect();
        w.u64s("evaporation.inner_boundary", &ib);
        w.f64s("evaporation.inner_boundary_values", &ib_values);
        let pair_cells: Vec<u64> = snap.pairs.iter().flat_map(|p| [p.0 as u64, p.1 as u64]).collect();
        let pair_rates: Vec<f64> = snap.pairs.iter().map(|p| p.2).collect();
        w.u64s("evaporation.pair_cells", &pair_cells);
        w.f64s("evaporation.pair_rates", &pair_rates);
        let r = &snap.report;
        w.u64s(
            "evaporation.report_cells",
            &[r.vaporized_cells, r.inner_boundary_cells, r.generated_vapor_cells, r.unmapped_cells].map(|n| n as u64),
        );
        w.f64("evaporation.report_rate", r.rate);
    }

    /// Reads back what [`Evaporation::save`] wrote (every cell index checked against the grid).
    pub(crate) fn load(&mut self, c: &crate::io::checkpoint::Checkpoint) -> Result<(), crate::io::checkpoint::CheckpointError> {
        use crate::io::checkpoint::CheckpointError;
        let len = self.grid.len();
        let index = |name: &str, v: u64| -> Result<usize, CheckpointError> {
            usize::try_from(v)
                .ok()
                .filter(|&i| i < len)
                .ok_or_else(|| CheckpointError::Invalid { name: name.into(), what: format!("cell {v} is outside the grid ({len} cells)") })
        };
        let cells = c.u64s("evaporation.cells")?;
        let regions = c.u64s("evaporation.regions")?;
        let rates = c.f64s_of("evaporation.rates", 7 * cells.len())?;
        if regions.len() != cells.len() {
            return Err(CheckpointError::WrongLength { name: "evaporation.regions".into(), expected: cells.len(), found: regions.len() });
        }
        let mut snap = EvaporationSnapshot {
            cells: Vec::with_capacity(cells.len()),
            inner_boundary: Vec::new(),
            pairs: Vec::new(),
            report: Default::default(),
        };
        for (q, (&cell, &region)) in cells.iter().zip(regions).enumerate() {
            let region = u8::try_from(region).ok().filter(|&r| matches!(r, 0 | 3 | 4 | 5)).ok_or_else(|| CheckpointError::Invalid {
                name: "evaporation.regions".into(),
                what: format!("{region} is not a region"),
            })?;
            let v = &rates[7 * q..7 * q + 7];
            snap.cells.push((index("evaporation.cells", cell)?, region, [v[0], v[1], v[2], v[3]], [v[4], v[5], v[6]]));
        }
        let ib = c.u64s("evaporation.inner_boundary")?;
        let ib_values = c.f64s_of("evaporation.inner_boundary_values", 4 * ib.len())?;
        for (q, &cell) in ib.iter().enumerate() {
            let v = &ib_values[4 * q..4 * q + 4];
            snap.inner_boundary.push((index("evaporation.inner_boundary", cell)?, [v[0], v[1], v[2]], v[3]));
        }
        let pair_rates = c.f64s("evaporation.pair_rates")?;
        let pair_cells = c.u64s("evaporation.pair_cells")?;
        if pair_cells.len() != 2 * pair_rates.len() {
            return Err(CheckpointError::WrongLength {
                name: "evaporation.pair_cells".into(),
                expected: 2 * pair_rates.len(),
                found: pair_cells.len(),
            });
        }
        for (q, &rate) in pair_rates.iter().enumerate() {
            snap.pairs.push((
                index("evaporation.pair_cells", pair_cells[2 * q])?,
                index("evaporation.pair_cells", pair_cells[2 * q + 1])?,
                rate,
            ));
        }
        let counts = c.u64s("evaporation.report_cells")?;
        if counts.len() != 4 {
            return Err(CheckpointError::WrongLength { name: "evaporation.report_cells".into(), expected: 4, found: counts.len() });
        }
        let n = |v: u64| v as usize;
        snap.report = EvaporationReport {
            vaporized_cells: n(counts[0]),
            inner_boundary_cells: n(counts[1]),
            generated_vapor_cells: n(counts[2]),
            unmapped_cells: n(counts[3]),
            rate: c.f64("evaporation.report_rate")?,
        };
        self.restore(&snap);
        Ok(())
    }

    /// Resets the cells the last update wrote (regions, rates, forces, inner boundary).
    fn clear(&mut self) {
        for &c in &self.touched {
            self.region[c] = Region::None as u8;
            for f in [&mut self.metal_loss, &mut self.vapor_gain, &mut self.vapor_energy, &mut self.divergence] {
                f[c] = 0.0;
            }
            for f in &mut self.vapor_force {
                f[c] = 0.0;
            }
        }
        self.touched.clear();
        self.inner_boundary.clear();
        self.pairs.clear();
    }

    /// Whether any cell evaporates.
    pub fn active(&self) -> bool {
        self.report.vaporized_cells > self.report.unmapped_cells
    }

    /// Interior cell index of the signed cell position `q`, wrapped on periodic axes;
    /// `None` outside a non-periodic side.
    fn interior(&self, q: [isize; 3]) -> Option<usize> {
        self.interior_position(q).map(|w| self.grid.idx(w[0], w[1], w[2]))
    }

    /// Cell position (i, j, k) of the signed position `q`, wrapped on periodic axes; `None`
    /// outside a non-periodic side.
    fn interior_position(&self, q: [isize; 3]) -> Option<[usize; 3]> {
        let g = &self.grid;
        let mut w = [0usize; 3];
        for a in 0..3 {
            let n = g.n[a] as isize;
            w[a] = if g.periodic[a] {
                q[a].rem_euclid(n) as usize
            } else if q[a] < 0 || q[a] >= n {
                return None;
            } else {
                q[a] as usize
            };
        }
        Some(w)
    }

    /// The face neighbours of interior cell (i, j, k) that are interior cells.
    fn neighbours(&self, ijk: [usize; 3]) -> impl Iterator<Item = usize> + '_ {
        (0..6).filter_map(move |f| {
            let a = f / 2;
            if self.grid.n[a] == 1 {
                return None;
            }
            let mut q = ijk.map(|v| v as isize);
            q[a] += if f % 2 == 0 { -1 } else { 1 };
            self.interior(q)
        })
    }

    /// Recomputes the regions and rates from the metal fraction `metal` (halos filled), the
    /// temperature (K), the face velocities (m/s, for the inner boundary's ū_t) and the
    /// cell densities `density` (kg/m³). `vapor_table` gives the vapour's enthalpy per volume.
    pub fn update(
        &mut self,
        material: &Material,
        vapor_table: &ThermalTable,
        metal: &[f64],
        temperature: &[f64],
        velocity: &[Vec<f64>; 3],
        density: &[f64],
    ) -> EvaporationReport {
        self.clear();
        let g = self.grid.clone();
        let (n, h) = (g.n, g.cell);
        let vol = g.cell_volume();
        let t_lv = material.boiling;
        let p = self.params.clone();
        let mut report = EvaporationReport::default();

        // Region V: hot metal on the interface, with its normal and interface area.
        let hot: Vec<Vec<(usize, [usize; 3])>> = {
            use rayon::prelude::*;
            (0..n[2])
                .into_par_iter()
                .map(|k| {
                    let mut list = Vec::new();
                    for j in 0..n[1] {
                        let row = g.row(j, k);
                        for c in row.clone() {
                            if metal[c] > ALPHA_EMPTY && temperature[c] > t_lv {
                                list.push((c, [c - row.start, j, k]));
                            }
                        }
                    }
                    list
                })
                .collect()
        };
        let mut vaporized = Vec::new();
        for (c, ijk) in hot.into_iter().flatten() {
            // n = ∇α₁/|∇α₁| by Youngs' weighted differences over the 27 neighbours (halos
            // hold the boundary values), and the metal drop to each face neighbour
            let grad = self.youngs_gradient(metal, ijk);
            let mut drop = [0.0; 3];
            for a in 0..3 {
                if n[a] == 1 {
                    continue;
                }
                let (lo, hi) = (self.neighbour_value(metal, ijk, a, -1), self.neighbour_value(metal, ijk, a, 1));
                drop[a] = (metal[c] - lo).max(0.0) + (metal[c] - hi).max(0.0);
            }
            let norm = (grad[0] * grad[0] + grad[1] * grad[1] + grad[2] * grad[2]).sqrt();
            if drop.iter().sum::<f64>() <= MIN_DROP {
                continue; // inside the metal (up to round-off and crumbs): no interface
            }
            let normal = if norm > 0.0 {
                grad.map(|v| v / norm)
            } else {
                // a symmetric crumb: its largest drop gives the direction
                let a = (0..3).max_by(|&x, &y| drop[x].total_cmp(&drop[y])).unwrap_or(2);
                let mut e = [0.0; 3];
                e[a] = -1.0;
                e
            };
            // each drop counts with the mean of this cell's and the neighbour's |n_a|: the
            // normal halfway across the face, where the interface crosses the line of cells
            // (this cell's own normal, inside the crossing, under-counts a curve by ≈ 0.27 ΔL/R)
            let mut weighted = 0.0;
            for a in 0..3 {
                if n[a] == 1 {
                    continue;
                }
                for dir in [-1isize, 1] {
                    let d = (metal[c] - self.neighbour_value(metal, ijk, a, dir)).max(0.0);
                    if d == 0.0 {
                        continue;
                    }
                    let mut q = ijk.map(|v| v as isize);
                    q[a] += dir;
                    let across = self.interior_position(q).and_then(|q| {
                        let gq = self.youngs_gradient(metal, q);
                        let norm_q = (gq[0] * gq[0] + gq[1] * gq[1] + gq[2] * gq[2]).sqrt();
                        (norm_q > 0.0).then(|| gq[a].abs() / norm_q)
                    });
                    weighted += d * across.map_or(normal[a].abs(), |nq| 0.5 * (normal[a].abs() + nq));
                }
            }
            let area = h * h * weighted;
            if area <= 0.0 {
                continue;
            }
            self.region[c] = Region::VaporizedMetal as u8;
            self.touched.push(c);
            vaporized.push((c, ijk, normal, area));
        }
        report.vaporized_cells = vaporized.len();

        // Region IV: empty cells next to Region V; Region III: empty cells next to IV.
        let mut inner = Vec::new();
        for &(_, ijk, _, _) in &vaporized {
            let nbs: Vec<usize> = self.neighbours(ijk).collect();
            for j in nbs {
                if metal[j] <= ALPHA_EMPTY && self.region[j] == Region::None as u8 {
                    self.region[j] = Region::InnerBoundary as u8;
                    self.touched.push(j);
                    inner.push(j);
                }
            }
        }
        report.inner_boundary_cells = inner.len();
        for &j in &inner {
            let ijk = self.grid.position(j);
            let nbs: Vec<usize> = self.neighbours(ijk).collect();
            for k in nbs {
                if metal[k] <= ALPHA_EMPTY && self.region[k] == Region::None as u8 {
                    self.region[k] = Region::GeneratedVapor as u8;
                    self.touched.push(k);
                    report.generated_vapor_cells += 1;
                }
            }
        }

        // Eqs. 19, 2, 3, 4: each V cell's mass, recoil reaction and enthalpy go to the III
        // cell along its outward normal.
        for &(c, ijk, normal, area) in &vaporized {
            let Some(k) = self.vapor_cell(ijk, normal) else {
                report.unmapped_cells += 1;
                continue;
            };
            let t = temperature[c];
            // a cell never gives more than half its metal in a step
            let cap = 0.5 * metal[c] * p.metal_density * vol / p.max_dt;
            let rate = (material.evaporation_mass_flux(t, p.ambient_pressure) * area).min(cap); // kg/s
            if rate <= 0.0 {
                continue;
            }
            report.rate += rate;
            self.pairs.push((c, k, rate));
            self.metal_loss[c] += rate / vol;
            self.vapor_gain[k] += rate / vol;
            // the vapour formed at T_i: its volume rate times its enthalpy per volume
            self.vapor_energy[k] += rate / p.vapor_density * vapor_table.energy(t) / vol;
            if p.knudsen_layer && p.recoil && p.recoil_reaction {
                let force = material.recoil_pressure(t, p.ambient_pressure) * area / vol;
                for a in 0..3 {
                    self.vapor_force[a][k] -= force * normal[a];
                }
            }
        }
        for &c in &self.touched {
            self.divergence[c] = self.vapor_gain[c] / p.vapor_density - self.metal_loss[c] / p.metal_density;
        }

        // Eqs. 5, 6: the inner boundary moves with (and is half as dense as) its V cells.
        if p.knudsen_layer {
            for &j in &inner {
                let ijk = self.grid.position(j);
                let (mut u, mut rho, mut count) = ([0.0; 3], 0.0, 0.0);
                for i in self.neighbours(ijk) {
                    if self.region[i] == Region::VaporizedMetal as u8 && self.metal_loss[i] > 0.0 {
                        let v = cell_velocity(&g, velocity, i);
                        for a in 0..3 {
                            u[a] += v[a];
                        }
                        rho += density[i];
                        count += 1.0;
                    }
                }
                if count > 0.0 {
                    self.inner_boundary.push((j, u.map(|v| v / count), 0.5 * rho / count));
                }
            }
        }
        self.report = report;
        report
    }

    /// Youngs' gradient of `field` at interior cell `ijk` (up to a positive factor): the
    /// differences across the cell along each axis, weighted 4, 2, 1 by how far the pair
    /// lies from the cell's axis line (centre, edge, corner rows), which makes it exact in
    /// direction for a plane far better than the central difference alone.
    fn youngs_gradient(&self, field: &[f64], ijk: [usize; 3]) -> [f64; 3] {
        let g = &self.grid;
        let value = |q: [isize; 3]| -> f64 {
            let mut q = q;
            for a in 0..3 {
                if g.n[a] == 1 {
                    q[a] = 0;
                }
            }
            match self.interior(q) {
                Some(c) => field[c],
                None => {
                    // beyond a non-periodic side: the boundary cell's value (zero gradient)
                    let clamped =
                        [0, 1, 2]
                            .map(|a| if g.periodic[a] { q[a].rem_euclid(g.n[a] as isize) } else { q[a].clamp(0, g.n[a] as isize - 1) });
                    field[g.idx(clamped[0] as usize, clamped[1] as usize, clamped[2] as usize)]
                }
            }
        };
        let base = ijk.map(|v| v as isize);
        let mut grad = [0.0; 3];
        for a in 0..3 {
            if g.n[a] == 1 {
                continue;
            }
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            for db in -1isize..=1 {
                for dc in -1isize..=1 {
                    let w = [4.0, 2.0, 1.0][(db.abs() + dc.abs()) as usize];
                    let mut lo = base;
                    lo[b] += db;
                    lo[c] += dc;
                    let mut hi = lo;
                    lo[a] -= 1;
                    hi[a] += 1;
                    grad[a] += w * (value(hi) - value(lo));
                }
            }
        }
        grad
    }

    /// The value of `field` at the face neighbour of interior cell `ijk` along axis `a`
    /// (`dir` ±1): the wrapped cell on periodic axes, the halo (boundary value) otherwise.
    fn neighbour_value(&self, field: &[f64], ijk: [usize; 3], a: usize, dir: isize) -> f64 {
        let mut q = ijk.map(|v| v as isize);
        q[a] += dir;
        match self.interior(q) {
            Some(c) => field[c],
            None => field[self.grid.idx_signed(q[0], q[1], q[2])],
        }
    }

    /// The Region III cell along the outward normal of V cell `ijk`: among the cells the line
    /// from its centre along −n passes within SEARCH_CELLS cells, those in Region III whose
    /// centre is within ΔL/2 of the line, the nearest (§2.2); if none is that close, the III
    /// cell the line passes closest to.
    fn vapor_cell(&self, ijk: [usize; 3], normal: [f64; 3]) -> Option<usize> {
        let out = normal.map(|v| -v);
        let start = ijk.map(|v| v as f64 + 0.5);
        let mut last: Option<[isize; 3]> = None;
        let mut best: Option<(f64, usize)> = None;
        let mut nearest_line: Option<(f64, usize)> = None;
        // (squared distance from cell i, squared offset from the line) of cell q, in cells
        let measure = |q: [isize; 3]| {
            let r = [0, 1, 2].map(|a| q[a] as f64 + 0.5 - start[a]);
            let along = r[0] * out[0] + r[1] * out[1] + r[2] * out[2];
            let r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
            (r2, r2 - along * along)
        };
        let is_vapor_cell = |c: usize| self.region[c] == Region::GeneratedVapor as u8;
        let steps = (SEARCH_CELLS * 8.0) as usize;
        for step in 1..=steps {
            let t = step as f64 / 8.0; // in cells
            let q = [0, 1, 2].map(|a| (start[a] + out[a] * t).floor() as isize);
            if Some(q) == last {
                continue;
            }
            last = Some(q);
            let Some(c) = self.interior(q) else { break };
            if is_vapor_cell(c) {
                let (r2, off2) = measure(q);
                if off2 < 0.25 && best.is_none_or(|(d, _)| r2 < d) {
                    best = Some((r2, c));
                }
            }
            // the fallback also looks beside the line: it can pass a III cell by a corner
            for f in 0..6 {
                let mut nb = q;
                nb[f / 2] += if f % 2 == 0 { -1 } else { 1 };
                if let Some(c) = self.interior(nb).filter(|&c| is_vapor_cell(c)) {
                    let (_, off2) = measure(nb);
                    if nearest_line.is_none_or(|(d, _)| off2 < d) {
                        nearest_line = Some((off2, c));
                    }
                }
            }
            if best.is_some() {
                break;
            }
        }
        // on a staircase the line can pass the Region III layer between cell centres: then
        // the III cell it passes closest to; where it leaves the domain first (a V cell at a
        // side wall), the nearest III cell within four cells
        if let Some((_, c)) = best.or(nearest_line) {
            return Some(c);
        }
        let mut nearest: Option<(f64, usize)> = None;
        for dk in -4isize..=4 {
            for dj in -4isize..=4 {
                for di in -4isize..=4 {
                    let q = [start[0] as isize + di, start[1] as isize + dj, start[2] as isize + dk];
                    if let Some(c) = self.interior(q).filter(|&c| is_vapor_cell(c)) {
                        let (r2, _) = measure(q);
                        if nearest.is_none_or(|(d, _)| r2 < d) {
                            nearest = Some((r2, c));
                        }
                    }
                }
            }
        }
        nearest.map(|(_, c)| c)
    }
}

/// Cell-centred velocity of cell `c`: the mean of its two faces per axis, m/s.
pub fn cell_velocity(g: &Grid, velocity: &[Vec<f64>; 3], c: usize) -> [f64; 3] {
    let s = g.stride();
    [0, 1, 2].map(|a| 0.5 * (velocity[a][c] + velocity[a][c + s[a]]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::materials::{ti6al4v, ti6al4v_vapor};
    use crate::vof::geometry::cut_volume;

    /// The paper's model with the test cases' densities.
    fn test_params() -> EvaporationParams {
        EvaporationParams {
            ambient_pressure: 101e3,
            metal_density: 4000.0,
            vapor_density: 1.0,
            recoil: true,
            knudsen_layer: true,
            recoil_reaction: true,
            inner_boundary_permeability: 5.56e6,
            max_dt: 1e-9,
        }
    }

    /// A 2D plane interface at angle `theta` (rad) from horizontal, offset `offset` cells:
    /// returns (Σ rates / (j × plane area in the domain), unmapped cells, III cells).
    fn plane(theta: f64, offset: f64) -> (f64, usize, usize) {
        let (nx, nz, h) = (64usize, 80usize, 5e-6);
        let g = Grid::new([nx, 1, nz], h, [0.0; 3], [false, true, false], 2);
        let m = ti6al4v();
        let table = ThermalTable::new(&ti6al4v_vapor(), false, 6000.0);
        let t = m.boiling + 150.0;
        let mut metal = g.zeros();
        let normal = [theta.sin(), 0.0, theta.cos()]; // metal where n·x ≤ s
        let s0 = (nz as f64 / 2.0 + offset) * theta.cos() + nx as f64 / 2.0 * theta.sin();
        for k in 0..nz {
            for i in 0..nx {
                let lo = [i as f64, 0.0, k as f64];
                let s = s0 - normal[0] * lo[0] - normal[2] * lo[2];
                metal[g.idx(i, 0, k)] = cut_volume(normal, [1.0; 3], s);
            }
        }
        g.fill_zero_gradient_halos(&mut metal);
        let temperature = g.filled(t);
        let velocity = [g.zeros(), g.zeros(), g.zeros()];
        let params = test_params();
        let mut ev = Evaporation::new(&g, params);
        let r = ev.update(&m, &table, &metal, &temperature, &velocity, &g.zeros());
        // the plane's length in the domain: nx cells across (it leaves through the sides)
        let area = nx as f64 * h / theta.cos() * h;
        // the side walls see no interface beyond them: one column pair's share is missing
        let edge = normal[0] * normal[0] / normal[2] * h * h;
        (r.rate / (m.evaporation_mass_flux(t, 101e3) * (area - edge)), r.unmapped_cells, r.generated_vapor_cells)
    }

    /// A 2D circle of metal of radius `radius` cells, centred off the cell corners, its cell
    /// fractions sampled on 32 × 32 points per cell: Σ rates / (j × its perimeter × ΔL).
    fn circle(radius: f64) -> f64 {
        let n = (2.0 * radius) as usize + 8;
        let h = 5e-6;
        let g = Grid::new([n, 1, n], h, [0.0; 3], [false, true, false], 2);
        let m = ti6al4v();
        let table = ThermalTable::new(&ti6al4v_vapor(), false, 6000.0);
        let t = m.boiling + 150.0;
        let centre = [n as f64 / 2.0 + 0.21, n as f64 / 2.0 + 0.37];
        let sub = 32;
        let mut metal = g.zeros();
        for k in 0..n {
            for i in 0..n {
                let mut inside = 0;
                for a in 0..sub {
                    for b in 0..sub {
                        let x = i as f64 + (a as f64 + 0.5) / sub as f64 - centre[0];
                        let z = k as f64 + (b as f64 + 0.5) / sub as f64 - centre[1];
                        inside += usize::from(x * x + z * z < radius * radius);
                    }
                }
                metal[g.idx(i, 0, k)] = inside as f64 / (sub * sub) as f64;
            }
        }
        g.fill_zero_gradient_halos(&mut metal);
        let params = test_params();
        let mut ev = Evaporation::new(&g, params);
        let r = ev.update(&m, &table, &metal, &g.filled(t), &[g.zeros(), g.zeros(), g.zeros()], &g.zeros());
        let area = 2.0 * std::f64::consts::PI * radius * h * h;
        r.rate / (m.evaporation_mass_flux(t, 101e3) * area)
    }

    /// A curved interface evaporates over its own area: within 1 % at 5, 10 and 20 cells per
    /// radius. With each cell's own normal alone the area fell short by about 0.27 ΔL/R
    /// (0.950, 0.975, 0.986 of it; docs/validation.md).
    #[test]
    fn a_circle_evaporates_over_its_own_perimeter() {
        for radius in [5.0, 10.0, 20.0] {
            let ratio = circle(radius);
            eprintln!("R/ΔL = {radius}: area ratio {ratio:.5}");
            assert!((ratio - 1.0).abs() < 0.01, "R/ΔL = {radius}: {ratio}");
        }
    }

    /// The evaporating area is the plane's at any angle and any position in its cells
    /// (Eq. 19's α₁/ΔL would give between one half and one of it), and every V cell finds
    /// its generated-vapour cell along the normal.
    #[test]
    fn a_plane_evaporates_over_its_own_area_at_any_angle_and_offset() {
        for deg in [0.0f64, 10.0, 25.0, 40.0] {
            for offset in [0.0, 0.3, 0.5, 0.8] {
                let (ratio, unmapped, generated) = plane(deg.to_radians(), offset);
                eprintln!("{deg}° offset {offset}: area ratio {ratio:.5}, unmapped {unmapped}, III cells {generated}");
                assert!((ratio - 1.0).abs() < 0.01, "{deg}° offset {offset}: {ratio}");
                assert_eq!(unmapped, 0, "{deg}° offset {offset}");
                assert!(generated >= 64, "{deg}° offset {offset}: {generated} generated-vapour cells");
            }
        }
    }
}
