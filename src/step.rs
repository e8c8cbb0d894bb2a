//! The time step, in the order of the paper's solution procedure (§2.6, Fig. 4).
//!
//! ```text
//!   (1) initial conditions ............ State::initial, powder bed (once)
//!   (2) DEM, Eq. 17 ................... Dem::advance, sub-steps of time.dem_dt
//!   (3) fictitious particle domain .... not in this build (coupling issue)
//!   (4) properties, Eq. 1 ............. phase tables; fixed while nothing moves
//!   (5) laser, Eqs. 12–16 ............. laser::deposit_surface, laser::raytrace::trace
//!       energy, Eq. 24 ................ ThermalSolver::step (+ FlowSolver::dissipation)
//!   (6) phase advection, Eq. 18 ....... Vof::advect (isoAdvector / MULES) with the mass
//!                                       transfer of the last rates (Eqs. 2, 19)
//!       energy advection, Eq. 24 ...... ThermalSolver::advect (vapour formed at T_i, Eq. 4)
//!   (7) properties, Eq. 1, 20–23 ...... FlowSolver::update_properties, set_thermal_properties
//!       evaporation, Eqs. 2–6, 19 ..... Evaporation::update, FlowSolver::set_evaporation
//!   (8) momentum + pressure, Eq. 20 ... FlowSolver::step (projection with ∇·u = Σṁ/ρ)
//! ```
//!
//! Each stage is one line, timed under the name the run's timing table prints.
//!
//! The DEM stage runs once the energy equation of the step has converged: the grains do not
//! feel the fields yet, and when the coupling comes they will use the fields at the start of
//! the step, which a retried energy solve does not change. An isothermal run
//! (`physics.thermal = false`) skips the laser and the energy equation.

use crate::diagnostics::record_melt_history;
use crate::laser::raytrace::trace;
use crate::laser::{deposit_surface, LaserPower, SurfaceAbsorption};
use crate::simulation::{Simulation, StepReport};
use std::time::Instant;

impl Simulation {
    /// One step of `dt` (s). Returns `None` (having changed only T and E, whose old values
    /// are in `t_before`/`e_before`) when the energy equation did not converge, so the caller
    /// can restore them and retry with a smaller step.
    pub fn advance(&mut self, dt: f64) -> Option<StepReport> {
        let t_mid_step = self.state.time + 0.5 * dt;
        let thermal_on = self.setup.case.physics.thermal;
        if let Some(m) = &mut self.moving_before {
            // the moving fields before the step: a step that fails the checks is undone
            m.save(&self.state);
        }
        if thermal_on {
            // The state before the step: for retries, the melt history and the energy equation.
            self.t_before.copy_from_slice(&self.state.temperature);
            self.e_before.copy_from_slice(&self.state.enthalpy);
        }

        // (5) Laser energy absorbed at the metal surface (Eq. 12, Eq. 13), beam at mid-step.
        let laser = if thermal_on {
            let clock = Instant::now();
            let laser = self.deposit_laser(t_mid_step);
            self.timers.add("laser", clock);
            laser
        } else {
            LaserPower::default()
        };

        // (5) Energy equation (Eq. 24): conduction, fusion, convection, radiation,
        // evaporative cooling, and the viscous dissipation of the velocity at the step start.
        let clock = Instant::now();
        let mut dissipated = 0.0;
        let mut thermal = if !thermal_on {
            crate::thermal::ThermalReport { converged: true, ..Default::default() }
        } else {
            let s = &mut self.state;
            let source = match (&self.flow, self.heat_source.is_empty()) {
                (Some(flow), false) => {
                    dissipated = self.comm.sum(flow.dissipation(&s.velocity, &mut self.heat_source));
                    for (q, l) in self.heat_source.iter_mut().zip(&s.laser_heat) {
                        *q += l;
                    }
                    &self.heat_source
                }
                _ => &s.laser_heat,
            };
            let phases = self.tables.phases(&s.metal, &s.gas, &s.vapor);
            self.thermal.step(self.comm.as_ref(), &phases, source, dt, &self.e_before, &mut s.temperature, &mut s.enthalpy)
        };
        // what the energy equation received beyond the laser is the dissipation
        thermal.flows.absorbed -= dissipated;
        self.timers.add("energy", clock);
        if !thermal.converged {
            self.energy_failure = Some(crate::simulation::EnergyFailure {
                worst_cell: thermal.worst_cell,
                mismatch: thermal.mismatch,
                linear_failure: thermal.linear_failure,
                bad_coefficient: thermal.bad_coefficient,
                residuals: thermal.linear_residuals,
            });
            if std::env::var_os("KEYHOLE_DEBUG").is_some() {
                eprintln!(
                    "debug: t = {:.6e} dt = {:.3e}: {} iterations, mismatch {:.3e} K, linear failure {}, solves {:?}",
                    self.state.time,
                    dt,
                    thermal.iterations,
                    thermal.mismatch,
                    thermal.linear_failure,
                    thermal.solves.last()
                );
            }
            return None;
        }

        // (2) The grains (Eq. 17), now that the step is accepted.
        self.advance_grains(dt);

        // (6) Phase advection (Eq. 18): a prescribed field at mid-step, or the flow's face
        // fluxes of the step start.
        if let Some(p) = &self.prescribed {
            let clock = Instant::now();
            p.fill(t_mid_step, &mut self.state.flux);
            let s = &mut self.state;
            self.last_vof = self.vof.advect(&self.setup.grid, &mut s.metal, &mut s.vapor, &mut s.gas, &s.flux, dt, None);
            s.outflow_volume[0] += self.comm.sum(self.last_vof.metal_outflow);
            s.outflow_volume[1] += self.comm.sum(self.last_vof.vapor_outflow);
            self.timers.add("advection", clock);
            self.advect_energy(dt);
        }
        if let Some(mut flow) = self.flow.take() {
            let clock = Instant::now();
            let s = &mut self.state;
            // with evaporation, the mass transfer whose divergence the fluxes carry (the
            // rates of the last step's update, Eqs. 2, 18, 19)
            let transfer = self.evaporation.as_ref().filter(|e| e.active()).map(|e| crate::vof::MassTransfer {
                pairs: &e.pairs,
                metal_density: e.params.metal_density,
                vapor_density: e.params.vapor_density,
            });
            self.last_vof = self.vof.advect(&self.setup.grid, &mut s.metal, &mut s.vapor, &mut s.gas, &s.flux, dt, transfer.as_ref());
            s.outflow_volume[0] += self.comm.sum(self.last_vof.metal_outflow);
            s.outflow_volume[1] += self.comm.sum(self.last_vof.vapor_outflow);
            s.evaporated_volume += self.comm.sum(self.last_vof.metal_evaporated);
            s.vapor_formed_volume += self.comm.sum(self.last_vof.vapor_formed);
            s.clipped_volume[0] += self.comm.sum(self.last_vof.metal_clipped);
            s.clipped_volume[1] += self.comm.sum(self.last_vof.vapor_clipped);
            self.timers.add("advection", clock);
            self.advect_energy(dt);
            // the momentum moves with the mass the advection moved (flow.momentum_advection =
            // "conservative")
            if let (Some(start), Some(faces)) = (&self.moving_before, &self.vof.face_volumes) {
                let s = &self.state;
                flow.set_phase_transport([&start.metal, &start.gas, &start.vapor], faces, &s.flux, dt);
            }
            // (7) Properties (Eq. 1) from the new fractions and temperatures.
            self.update_flow_properties(&mut flow);
            let s = &mut self.state;
            // (6) Evaporation from the new temperatures and fractions: Regions V, IV, III,
            // the mass transfer (Eqs. 2, 19), the vapour's enthalpy (Eq. 4), the recoil's
            // reaction (Eq. 3), the inner boundary (Eqs. 5, 6) and the divergence they give.
            if let Some(ev) = self.evaporation.as_mut() {
                let clock = Instant::now();
                ev.update(&self.setup.metal, &self.tables.vapor, &s.metal, &s.temperature, &s.velocity, flow.density());
                flow.set_evaporation(ev);
                self.timers.add("evaporation", clock);
            }
            // (8) Momentum and pressure (Eq. 20): predictor and projection.
            let clock = Instant::now();
            self.last_flow = flow.step(self.comm.as_ref(), &s.metal, &mut s.velocity, &mut s.pressure, dt);
            let ft = &mut self.flow_times;
            ft.forces += self.last_flow.seconds[0];
            ft.predictor += self.last_flow.seconds[1];
            ft.projection += self.last_flow.seconds[2];
            ft.viscous_iterations += self.last_flow.viscous.iter().map(|v| v.iterations as u64).sum::<u64>();
            ft.pressure_iterations += self.last_flow.pressure.iterations as u64;
            if std::env::var_os("KEYHOLE_DEBUG").is_some() {
                let r = &self.last_flow;
                eprintln!(
                    "debug: t = {:.6e} dt = {:.3e}: pressure {} iterations ({:.2e} -> {:.2e}), viscous {:?}, max speed {:.3e} m/s, seconds {:?}",
                    s.time,
                    dt,
                    r.pressure.iterations,
                    r.pressure.initial_residual,
                    r.pressure.final_residual,
                    r.viscous.map(|v| v.iterations),
                    r.max_speed,
                    r.seconds
                );
            }
            let area = self.setup.grid.cell * self.setup.grid.cell;
            for a in 0..3 {
                for (f, v) in s.flux[a].iter_mut().zip(&s.velocity[a]) {
                    *f = v * area;
                }
            }
            self.timers.add("momentum + pressure", clock);
            self.flow = Some(flow);
        }

        // Book-keeping: clock, energy budget (the melt history once the step is accepted).
        self.state.time += dt;
        self.state.step += 1;
        let b = &mut self.state.budget;
        b.incident += laser.incident * dt;
        b.absorbed += thermal.flows.absorbed * dt;
        b.dissipation += dissipated * dt;
        b.surface_loss += thermal.flows.surface_loss * dt;
        b.boundary_inflow += thermal.flows.boundary_inflow * dt;
        let linear_iterations: usize = thermal.solves.iter().map(|s| s.iterations).sum();
        self.totals.linear_iterations += linear_iterations as u64;
        self.totals.linear_solves += thermal.solves.len() as u64;
        self.totals.enthalpy_iterations += thermal.iterations as u64;
        self.last = StepReport {
            dt,
            incident_power: laser.incident,
            escaped_power: laser.escaped,
            residual_power: laser.residual,
            absorbed_power: thermal.flows.absorbed,
            enthalpy_iterations: thermal.iterations,
            linear_iterations,
        };
        Some(self.last)
    }

    /// Flow properties (Eq. 1) from the fractions; with the energy equation the viscosity
    /// (Eq. 22), surface tension (Eq. 23), Darcy damping (Eq. 20), recoil pressure and
    /// buoyant density change at T.
    pub(crate) fn update_flow_properties(&self, flow: &mut crate::flow::ns::FlowSolver) {
        let s = &self.state;
        flow.update_properties(&s.metal, &s.gas, &s.vapor);
        if self.setup.case.physics.thermal {
            let (m, ga, v) = (&self.setup.metal, &self.setup.gas, &self.setup.vapor);
            let (metal, gas, vapor, temperature) = (&s.metal, &s.gas, &s.vapor, &s.temperature);
            let p0 = self.setup.case.boundaries.ambient_pressure;
            let (recoil, buoyancy) = (self.setup.case.physics.recoil, self.setup.case.physics.buoyancy);
            let rho_metal = flow.props.density[0];
            // with physics.recoil_less_thrust: j²(1/ρ_v − 1/ρ₁) per (kg/(m² s))², the thrust the
            // resolved vapour flow puts on an evaporating surface (docs/model.md, readings)
            let thrust_per_flux_squared =
                if self.setup.case.physics.recoil_less_thrust { 1.0 / flow.props.density[2] - 1.0 / rho_metal } else { 0.0 };
            flow.set_thermal_properties(|c| {
                let t = temperature[c];
                let mu = metal[c] * m.mushy_viscosity(t) + gas[c] * ga.viscosity.at(t) + vapor[c] * v.viscosity.at(t);
                // Eq. 20, fourth term, less the resolved vapour thrust when asked
                let p_r = if !recoil {
                    0.0
                } else if thrust_per_flux_squared > 0.0 {
                    let (p_r, j) = m.recoil_pressure_and_mass_flux(t, p0);
                    (p_r - j * j * thrust_per_flux_squared).max(0.0)
                } else {
                    m.recoil_pressure(t, p0)
                };
                let drho = if buoyancy { metal[c] * (m.density.at(t) - rho_metal) } else { 0.0 };
                [mu, m.surface_tension_at(t), m.darcy_coefficient(metal[c], t), p_r, drho]
            });
        }
    }

    /// The melt history of the step just accepted (the time each cell solidified, the
    /// gradient and cooling rate then): after the checks, so a retried step leaves none.
    pub(crate) fn record_history(&mut self, dt: f64) {
        if self.setup.case.physics.thermal {
            let clock = Instant::now();
            let s = &mut self.state;
            let t_mid = self.setup.metal.melting_midpoint();
            record_melt_history(&self.setup.grid, &mut s.history, &self.t_before, &s.temperature, &s.metal, t_mid, s.time, dt);
            self.timers.add("melt history", clock);
        }
    }

    /// (6) The energy moves with the phases (Eq. 24's advection terms), with the face volumes
    /// of the advection just done; the surface cells of the losses follow the metal.
    fn advect_energy(&mut self, dt: f64) {
        if !self.setup.case.physics.thermal {
            return;
        }
        let clock = Instant::now();
        let s = &mut self.state;
        let faces = self.vof.face_volumes.as_ref().expect("face volumes are tracked when the energy equation runs with moving phases");
        let phases = self.tables.phases(&s.metal, &s.gas, &s.vapor);
        let t_in = self.setup.case.boundaries.ambient_temperature;
        let start = self.moving_before.as_ref().expect("the fields of the step start are kept when the phases move");
        // evaporation's transfer with the enthalpy per volume of the vapour it forms
        let transfer: Vec<(usize, f64, f64, f64)> = match &self.evaporation {
            Some(ev) => self
                .vof
                .transfer
                .iter()
                .map(|&(c, removed, added)| {
                    let e_vapor =
                        if ev.vapor_gain[c] > 0.0 { ev.vapor_energy[c] * ev.params.vapor_density / ev.vapor_gain[c] } else { 0.0 };
                    (c, removed, added, e_vapor)
                })
                .collect(),
            None => Vec::new(),
        };
        let step = crate::thermal::PhaseTransport {
            flux: &s.flux,
            face_volumes: faces,
            before: (&start.metal, &start.vapor),
            transfer: &transfer,
            dt,
            inflow_temperature: t_in,
        };
        let debug = std::env::var_os("KEYHOLE_DEBUG").is_some();
        let temperature_before = if debug { s.temperature.clone() } else { Vec::new() };
        let moved = self.thermal.advect(&phases, &step, &mut s.temperature, &mut s.enthalpy);
        if debug {
            // the cells the advection left below zero kelvin, with what moved them
            let g = &self.setup.grid;
            for k in 0..g.n[2] {
                for j in 0..g.n[1] {
                    for (i, c) in g.row(j, k).enumerate() {
                        if s.temperature[c] > 0.0 {
                            continue;
                        }
                        let transfer = transfer.iter().find(|t| t.0 == c).map(|t| (t.1, t.2));
                        eprintln!(
                            "debug: t = {:.6e}: cell ({i}, {j}, {k}) at {:.1} K after the energy advection ({:.1} K before): metal {:.3e} -> {:.3e}, vapour {:.3e} -> {:.3e}, transfer {transfer:?}, bounding's enthalpy {:.3e} J/m3 of {:.3e} J/m3",
                            s.time,
                            s.temperature[c],
                            temperature_before[c],
                            start.metal[c],
                            s.metal[c],
                            start.vapor[c],
                            s.vapor[c],
                            self.thermal.bounding_energy(c),
                            s.enthalpy[c],
                        );
                        eprintln!("debug:   {}", self.thermal.describe_transport(&phases, &step, &temperature_before, c, [i, j, k]));
                    }
                }
            }
        }
        s.budget.advected_out += self.comm.sum(moved.out_of_domain);
        s.budget.evaporation += self.comm.sum(moved.evaporation);
        s.budget.bounding += self.comm.sum(moved.bounding);
        self.comm.exchange_halos(&self.setup.grid, &mut s.temperature);
        self.thermal.update_interface(&s.metal);
        self.timers.add("energy advection", clock);
    }

    /// (2) DEM: whole sub-steps of at most `time.dem_dt` covering `dt` (s).
    fn advance_grains(&mut self, dt: f64) {
        if let Some(d) = self.dem.as_mut() {
            let clock = Instant::now();
            let n = ((dt / d.dt) * (1.0 - 1e-12)).ceil().max(1.0) as usize;
            d.engine.advance(dt / n as f64, n);
            self.timers.add("DEM", clock);
        }
    }

    /// The ray segments (incoming and reflected) of the beam at the current time, traced
    /// again serially; `None` unless the laser is ray-traced and on.
    pub fn ray_segments(&self) -> Option<Vec<crate::laser::raytrace::Segment>> {
        let l = self.setup.laser.as_ref()?;
        let SurfaceAbsorption::RayTracing(optics) = &l.beam.absorption else { return None };
        let beam_state = l.path.state_at(self.state.time)?;
        let mut heat = self.setup.grid.zeros();
        let mut segments = Vec::new();
        trace(&self.setup.grid, &l.beam, optics, &beam_state, &self.state.metal, &mut heat, Some(&mut segments));
        Some(segments)
    }

    /// Fills `state.laser_heat` for the beam at time `t` (zero when the beam is off).
    fn deposit_laser(&mut self, t: f64) -> LaserPower {
        let s = &mut self.state;
        match self.setup.laser.as_ref().and_then(|l| l.path.state_at(t).map(|b| (l, b))) {
            Some((l, beam_state)) => match &l.beam.absorption {
                SurfaceAbsorption::RayTracing(optics) => {
                    let (power, stats) = trace(&self.setup.grid, &l.beam, optics, &beam_state, &s.metal, &mut s.laser_heat, None);
                    self.ray_stats = stats;
                    power
                }
                _ => deposit_surface(&self.setup.grid, &l.beam, &beam_state, &s.metal, &mut s.laser_heat),
            },
            None => {
                s.laser_heat.iter_mut().for_each(|q| *q = 0.0);
                LaserPower::default()
            }
        }
    }
}
