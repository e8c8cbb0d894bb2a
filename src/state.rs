//! The physical state of a run: fields, clock, melt history and energy budget.
//!
//! Scratch buffers live with the solvers that use them; `State` holds only what describes
//! the physics at the current time (what a checkpoint would store).

use crate::case::Setup;
use crate::grid::Grid;

/// Per-cell record of the last solidification, for microstructure models.
#[derive(Clone, Debug)]
pub struct MeltHistory {
    /// Time the cell last cooled through the melt isotherm (T_s + T_l)/2, s; −1 if never.
    pub solidified_at: Vec<f64>,
    /// |∇T| at that moment, K/m.
    pub gradient: Vec<f64>,
    /// Cooling rate −dT/dt at that moment, K/s.
    pub cooling_rate: Vec<f64>,
    /// Highest temperature the cell has reached, K.
    pub peak_temperature: Vec<f64>,
}

/// Energy bookkeeping since t = 0, J.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct EnergyBudget {
    /// Enthalpy of the domain at t = 0, J.
    pub initial: f64,
    /// Beam energy that reached the domain, J.
    pub incident: f64,
    /// Laser energy absorbed by the metal, J.
    pub absorbed: f64,
    /// Convective and radiative losses at the metal surface, J.
    pub surface_loss: f64,
    /// Net conduction into the domain through fixed-temperature faces, J.
    pub boundary_inflow: f64,
    /// Enthalpy carried out by the flow through open (outflow) faces, net, J.
    pub advected_out: f64,
    /// Viscous dissipation turned into heat (Eq. 24, third term), J.
    pub dissipation: f64,
    /// Enthalpy the evaporated metal had beyond that of the vapour it formed (Eq. 4 in the
    /// enthalpy form; the latent heat L_v is the evaporative cooling in `surface_loss`), J.
    pub evaporation: f64,
    /// Enthalpy the VOF bounding's fraction changes brought in the energy advection (part of
    /// `stored`, J): where a step's fractions differ from what its face volumes and the mass
    /// transfer moved (isoAdvector's last-resort clip and hand-back, MULES's bound
    /// restoration), the enthalpy moves with the volume, so this is what the volume the
    /// bounding made or destroyed held (zero where it conserves volume). Not a physical
    /// source, so it is not in the balance: it is part of the energy error, and is kept to
    /// show how much. Counted from t = 0 (from the resume, when a checkpoint written before
    /// it was kept is resumed).
    pub bounding: f64,
}

impl EnergyBudget {
    /// Energy lost from the domain: surface losses, net conduction out and enthalpy carried
    /// out through open faces, J.
    pub fn lost(&self) -> f64 {
        self.surface_loss - self.boundary_inflow + self.advected_out + self.evaporation
    }

    /// (absorbed + dissipated − stored − lost) / scale, with `stored` the enthalpy gained since
    /// t = 0 (J) and the scale the largest of the absorbed laser energy, |stored| and |lost|
    /// (the absorbed energy in a laser run; without a laser the energy that moved, so that a
    /// round-off absorbed energy cannot blow the ratio up), and at least 1e-9 of the initial
    /// enthalpy (where nothing moves, the round-off of summing the enthalpy is not an error
    /// of order one).
    pub fn error(&self, enthalpy_now: f64) -> f64 {
        let stored = enthalpy_now - self.initial;
        let residual = self.absorbed + self.dissipation - stored - self.lost();
        let scale = self.absorbed.abs().max(stored.abs()).max(self.lost().abs()).max(1e-9 * self.initial.abs());
        if scale > 0.0 {
            residual / scale
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::EnergyBudget;

    #[test]
    fn a_budget_where_nothing_moves_reports_round_off_not_an_error_of_order_one() {
        // a static case at 4500 K: the stored enthalpy changes by summation round-off only
        let b = EnergyBudget { initial: 1.2347508494698855e-4, ..Default::default() };
        let now = b.initial * (1.0 + 4.0 * f64::EPSILON);
        assert!(b.error(now).abs() < 1e-6, "{}", b.error(now));
        // a real imbalance is still reported against the energy that moved
        let c = EnergyBudget { initial: 1.0, absorbed: 1e-3, ..Default::default() };
        assert!((c.error(1.0 + 0.9e-3) - 0.1).abs() < 1e-9, "{}", c.error(1.0 + 0.9e-3));
    }
}

/// Fields and clock.
#[derive(Clone, Debug)]
pub struct State {
    /// Simulated time, s.
    pub time: f64,
    /// Steps taken.
    pub step: u64,
    /// Temperature, K.
    pub temperature: Vec<f64>,
    /// Volumetric enthalpy, J/m³ (relative to the tables' zero at 1 K).
    pub enthalpy: Vec<f64>,
    /// Metal volume fraction α_1.
    pub metal: Vec<f64>,
    /// Ambient-gas volume fraction α_3.
    pub gas: Vec<f64>,
    /// Vapour volume fraction α_2.
    pub vapor: Vec<f64>,
    /// Absorbed laser power density of the last step, W/m³.
    pub laser_heat: Vec<f64>,
    /// Face volume fluxes of the last step, m³/s (face layout: x, y, z faces).
    pub flux: [Vec<f64>; 3],
    /// Face velocities of the flow solver, m/s (face layout).
    pub velocity: [Vec<f64>; 3],
    /// Pressure, Pa (relative: the flow solver fixes its mean to zero in a closed domain).
    pub pressure: Vec<f64>,
    pub history: MeltHistory,
    pub budget: EnergyBudget,
    /// Metal and vapour volume that left through open (outflow) faces since t = 0, m³.
    pub outflow_volume: [f64; 2],
    /// Metal volume removed by evaporation and vapour volume it formed since t = 0, m³.
    pub evaporated_volume: f64,
    pub vapor_formed_volume: f64,
    /// Metal and vapour volume the VOF schemes' last-resort bounding clipped since t = 0, m³
    /// (positive: added; part of the mass errors).
    pub clipped_volume: [f64; 2],
}

impl State {
    /// The state at t = 0: metal below `substrate_top` (cut cells get their exact volume
    /// fraction), gas above, everything at the ambient temperature. The enthalpy is set by
    /// the caller, which owns the property tables.
    pub fn initial(setup: &Setup) -> State {
        let g = &setup.grid;
        let top = setup.case.domain.substrate_top;
        let t0 = setup.case.boundaries.ambient_temperature;
        let mut metal = g.zeros();
        for k in 0..g.n[2] {
            let z0 = g.origin[2] + k as f64 * g.cell;
            let mut frac = ((top - z0) / g.cell).clamp(0.0, 1.0);
            // a surface on a cell face must give exact 0 and 1, not 1 − 2e-16
            if frac < 1e-9 {
                frac = 0.0;
            } else if frac > 1.0 - 1e-9 {
                frac = 1.0;
            }
            for j in 0..g.n[1] {
                for c in g.row(j, k) {
                    metal[c] = frac;
                }
            }
        }
        g.fill_zero_gradient_halos(&mut metal);
        let mut gas: Vec<f64> = metal.iter().map(|a| 1.0 - a).collect();
        let mut vapor = g.zeros();
        let mut temperature = g.filled(t0);
        crate::initial::apply_regions(g, &setup.regions, &mut metal, &mut gas, &mut vapor, &mut temperature);
        g.fill_zero_gradient_halos(&mut temperature);
        State {
            time: 0.0,
            step: 0,
            enthalpy: g.zeros(),
            vapor,
            laser_heat: g.zeros(),
            flux: [g.zeros(), g.zeros(), g.zeros()],
            velocity: [g.zeros(), g.zeros(), g.zeros()],
            pressure: g.zeros(),
            history: MeltHistory {
                solidified_at: g.filled(-1.0),
                gradient: g.zeros(),
                cooling_rate: g.zeros(),
                peak_temperature: g.filled(t0),
            },
            budget: EnergyBudget::default(),
            outflow_volume: [0.0; 2],
            evaporated_volume: 0.0,
            vapor_formed_volume: 0.0,
            clipped_volume: [0.0; 2],
            temperature,
            metal,
            gas,
        }
    }

    /// Total enthalpy of the interior cells, J.
    pub fn total_enthalpy(&self, grid: &Grid) -> f64 {
        grid.sum(&self.enthalpy) * grid.cell_volume()
    }
}
