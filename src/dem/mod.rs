//! Discrete element method for the powder grains: paper Eq. 17 without the fluid force
//! (the CFD–DEM coupling is a later issue),
//!
//! ```text
//!   m_p dv_p/dt = m_p g + Σ F_p-p + Σ F_p-w
//!   I_p dω_p/dt = Σ M_t + Σ M_r
//! ```
//!
//! with Hertz–Mindlin contacts and rolling resistance ([`contact`]), cell-list neighbour
//! search ([`neighbor`]), planar and box walls ([`walls`]), and velocity Verlet for
//! translation and rotation:
//!
//! ```text
//!   v ← v + ½Δt (F/m + g),  ω ← ω + ½Δt M/I,  x ← x + Δt v      (kick, drift)
//!   F, M ← contacts at the new x with the half-step v, ω          (force)
//!   v ← v + ½Δt (F/m + g),  ω ← ω + ½Δt M/I                      (kick)
//! ```
//!
//! Consecutive sub-steps fuse the closing and opening half kicks. The force loop runs the
//! even slab layers, then the odd ones, in parallel; each grain's forces are summed in a
//! fixed order, so results are the same for every thread count. Grains whose centre leaves
//! the domain are removed at the next list build and counted.

pub mod bed;
pub mod checkpoint;
pub mod contact;
pub mod measure;
pub mod neighbor;
pub mod particles;
pub mod powder;
pub mod rng;
pub mod vec3;
pub mod walls;

pub use contact::{Cohesion, DemMaterial, PairLaw, RollingModel};
pub use particles::{Grain, Particles};
pub use walls::{Shape, Wall};

use contact::{contact, roll_code, ContactConstants, ROLL_CDT, ROLL_EPSD2, ROLL_NONE};
use neighbor::{NeighborList, PairEntry, INDEX, IN_CONTACT};
use particles::Scratch;
use rayon::prelude::*;
use vec3::*;

/// Why a DEM engine cannot be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DemError {
    #[error("the grain materials use different rolling models; one model per run is supported")]
    MixedRollingModels,
    #[error("no grain material given")]
    NoMaterial,
}

/// Settings of a DEM engine.
#[derive(Clone, Debug)]
pub struct DemConfig {
    /// Grain materials (index = `Particles::material`).
    pub materials: Vec<DemMaterial>,
    /// Gravitational acceleration g, m/s².
    pub gravity: V3,
    /// Neighbour-list skin, m.
    pub skin: f64,
    /// Lower and upper corner of the domain, m: grains whose centre leaves it are removed.
    pub domain: [V3; 2],
    /// Walls.
    pub walls: Vec<Wall>,
    /// Cohesion hook.
    pub cohesion: Cohesion,
}

/// Counters of a DEM run.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct DemStats {
    /// DEM steps taken.
    pub steps: u64,
    /// Neighbour-list builds.
    pub rebuilds: u64,
    /// Grains removed because their centre left the domain.
    pub left_domain: u64,
    /// Grains removed on purpose (strike-off of a generated layer).
    pub deleted: u64,
    /// Grains removed because their position became non-finite (a failed run).
    pub non_finite: u64,
    /// Σ grains × steps.
    pub particle_steps: u64,
    /// Simulated DEM time, s.
    pub time: f64,
}

/// The DEM engine: grains, walls, contact laws, neighbour list and scratch space.
pub struct Dem {
    pub particles: Particles,
    pub walls: Vec<Wall>,
    pub config: DemConfig,
    pub stats: DemStats,
    laws: Vec<PairLaw>,
    roll: u8,
    list: NeighborList,
    /// Tangential history of grain i against wall w at `i * walls + w`, m.
    wall_shear: Vec<V3>,
    /// epsd2 rolling history of grain i against wall w, N m.
    wall_roll: Vec<V3>,
    /// Bit w set: grain i has a wall-w history (touched it at the last force evaluation).
    wall_flags: Vec<u16>,
    /// Bit w set: grain i may touch wall w before the next list build (within the skin of a
    /// fixed wall at the build, or the wall moves).
    wall_near: Vec<u16>,
    /// Bound on the largest displacement since the last list build, m.
    drift: f64,
    /// Grains to keep at the next build.
    keep: Vec<bool>,
    scratch: Scratch,
    v3_scratch: Vec<V3>,
    next_id: u64,
    /// Whether `particles.force/torque` hold the forces of the current positions.
    forces_current: bool,
    needs_rebuild: bool,
}

/// A raw pointer that may cross threads; every use states why no two threads touch the
/// same element.
#[derive(Clone, Copy)]
struct Ptr<T>(*mut T);
unsafe impl<T> Sync for Ptr<T> {}
unsafe impl<T> Send for Ptr<T> {}

impl<T> Ptr<T> {
    fn new(v: &mut [T]) -> Ptr<T> {
        Ptr(v.as_mut_ptr())
    }
    /// # Safety
    /// `i` is in bounds and no other thread accesses element `i` meanwhile.
    #[inline(always)]
    unsafe fn at<'a>(self, i: usize) -> &'a mut T {
        &mut *self.0.add(i)
    }
}

/// Everything the force loop reads and writes, as raw pointers (see [`Dem::forces`]).
#[derive(Clone, Copy)]
struct Kernel<'a> {
    pos: Ptr<V3>,
    vel: Ptr<V3>,
    omega: Ptr<V3>,
    inv_mass: &'a [f64],
    inv_inertia: &'a [f64],
    keep: Ptr<bool>,
    post: Post,
    gravity: V3,
    domain: [V3; 2],
    radius: &'a [f64],
    mass: &'a [f64],
    material: &'a [u32],
    start: &'a [u32],
    nbr: Ptr<u32>,
    layers: &'a [u32],
    laws: &'a [PairLaw],
    n_materials: usize,
    walls: &'a [Wall],
    cohesion: Cohesion,
    dt: f64,
    force: Ptr<V3>,
    torque: Ptr<V3>,
    entries: Ptr<PairEntry>,
    roll: Ptr<V3>,
    wall_shear: Ptr<V3>,
    wall_roll: Ptr<V3>,
    wall_flags: Ptr<u16>,
    wall_near: &'a [u16],
}

/// What the force pass does to a grain once its forces are complete.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Post {
    /// Nothing (the forces stay for the next kick).
    None,
    /// v ← v + kick (F/m + g), ω ← ω + kick M/I; the forces stay.
    Kick { kick: f64 },
    /// The kick, then x ← x + dt v, and the force arrays are cleared for the next pass.
    KickDrift { kick: f64, dt: f64 },
}

impl Kernel<'_> {
    /// The post-force update of the grains of layers [k0, k1): returns the largest squared
    /// speed (m²/s²) and whether a grain left the domain.
    ///
    /// # Safety
    /// No other thread reads or writes these layers meanwhile.
    unsafe fn finish(self, k0: usize, k1: usize) -> (f64, bool) {
        let k1 = k1.min(self.layers.len() - 1);
        if k0 >= k1 {
            return (0.0, false);
        }
        let (a, b) = (self.layers[k0] as usize, self.layers[k1] as usize);
        kick_drift_range(
            self.pos,
            self.vel,
            self.omega,
            self.force,
            self.torque,
            self.inv_mass,
            self.inv_inertia,
            self.keep,
            self.gravity,
            self.domain,
            self.post,
            a,
            b,
        )
    }

    /// Contacts of the grains of slab layer `k`: pairs (i, j > i) with i in layer k (j in
    /// layer k or k + 1) and their walls.
    ///
    /// # Safety
    /// No other thread may run layers k − 1, k or k + 1 at the same time: layer k writes the
    /// forces of layers k and k + 1, the history entries of layer k's grains and their wall
    /// histories only.
    #[inline(never)]
    unsafe fn layer<const ROLL: u8>(self, k: usize) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return self.layer_avx2::<ROLL>(k);
        }
        self.layer_body::<ROLL>(k)
    }

    /// [`Kernel::layer`] compiled with AVX2 (VEX encoding, wider registers). No fused
    /// multiply–add is enabled, so results are bit-identical to the baseline build.
    ///
    /// # Safety
    /// As [`Kernel::layer`]; the CPU supports AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn layer_avx2<const ROLL: u8>(self, k: usize) {
        self.layer_body::<ROLL>(k)
    }

    #[inline(always)]
    unsafe fn layer_body<const ROLL: u8>(self, k: usize) {
        let nw = self.walls.len();
        let mut zero = [0.0; 3];
        for i in self.layers[k] as usize..self.layers[k + 1] as usize {
            let xi = *self.pos.at(i);
            let vi = *self.vel.at(i);
            let wi = *self.omega.at(i);
            let ri = self.radius[i];
            let mut fi = [0.0; 3];
            let mut ti = [0.0; 3];
            for e in self.start[i] as usize..self.start[i + 1] as usize {
                let nb = self.nbr.at(e);
                let j = (*nb & INDEX) as usize;
                let rj = self.radius[j];
                let d = sub(xi, *self.pos.at(j));
                let r2 = norm2(d);
                let rs = ri + rj;
                if r2 >= rs * rs {
                    if *nb & IN_CONTACT != 0 {
                        *nb &= INDEX;
                        self.entries.at(e).shear = [0.0; 3];
                        if ROLL == ROLL_EPSD2 {
                            *self.roll.at(e) = [0.0; 3];
                        }
                    }
                    continue;
                }
                *nb |= IN_CONTACT;
                let entry = self.entries.at(e);
                let r = r2.sqrt();
                let n = scale(d, 1.0 / r);
                let delta = rs - r;
                let law = &self.laws[entry.law as usize];
                let kc = ContactConstants { kn: entry.kn as f64, gn: entry.gn as f64, kt: entry.kt as f64, reff: entry.reff as f64 };
                let roll = if ROLL == ROLL_EPSD2 { self.roll.at(e) } else { &mut zero };
                let c = contact::<ROLL>(
                    law,
                    &kc,
                    self.cohesion,
                    n,
                    delta,
                    sub(vi, *self.vel.at(j)),
                    wi,
                    *self.omega.at(j),
                    ri - 0.5 * delta,
                    rj - 0.5 * delta,
                    self.dt,
                    &mut entry.shear,
                    roll,
                );
                add_to(&mut fi, c.f);
                add_to(&mut ti, c.ti);
                sub_from(self.force.at(j), c.f);
                add_to(self.torque.at(j), c.tj);
            }
            let flags = self.wall_flags.at(i);
            let mut todo = *flags | self.wall_near[i];
            while todo != 0 {
                let w = todo.trailing_zeros() as usize;
                todo &= todo - 1;
                let wall = &self.walls[w];
                let h = i * nw + w;
                let bit = 1u16 << w;
                match wall.touch(xi, ri) {
                    Some(hit) => {
                        *flags |= bit;
                        let law = &self.laws[self.material[i] as usize * (self.n_materials + 1)];
                        let (kn, gn, kt) = law.constants(ri, self.mass[i]);
                        let kc = ContactConstants { kn, gn, kt, reff: ri };
                        let roll = if ROLL == ROLL_EPSD2 { self.wall_roll.at(h) } else { &mut zero };
                        let c = contact::<ROLL>(
                            law,
                            &kc,
                            self.cohesion,
                            hit.n,
                            hit.delta,
                            sub(vi, wall.velocity),
                            wi,
                            [0.0; 3],
                            ri - 0.5 * hit.delta,
                            0.0,
                            self.dt,
                            self.wall_shear.at(h),
                            roll,
                        );
                        add_to(&mut fi, c.f);
                        add_to(&mut ti, c.ti);
                    }
                    None if *flags & bit != 0 => {
                        *flags &= !bit;
                        *self.wall_shear.at(h) = [0.0; 3];
                        if ROLL == ROLL_EPSD2 {
                            *self.wall_roll.at(h) = [0.0; 3];
                        }
                    }
                    None => {}
                }
            }
            add_to(self.force.at(i), fi);
            add_to(self.torque.at(i), ti);
        }
    }
}

impl Dem {
    /// An engine without grains.
    pub fn new(config: DemConfig) -> Result<Dem, DemError> {
        let first = config.materials.first().ok_or(DemError::NoMaterial)?;
        if config.materials.iter().any(|m| m.rolling_model != first.rolling_model) {
            return Err(DemError::MixedRollingModels);
        }
        let nm = config.materials.len();
        let mut laws = Vec::with_capacity(nm * nm);
        for a in &config.materials {
            for b in &config.materials {
                laws.push(PairLaw::new(a, b));
            }
        }
        let roll = if first.rolling_friction > 0.0 { roll_code(first.rolling_model) } else { ROLL_NONE };
        Ok(Dem {
            particles: Particles::default(),
            walls: config.walls.clone(),
            config,
            stats: DemStats::default(),
            laws,
            roll,
            list: NeighborList::default(),
            wall_shear: Vec::new(),
            wall_roll: Vec::new(),
            wall_flags: Vec::new(),
            wall_near: Vec::new(),
            drift: 0.0,
            keep: Vec::new(),
            scratch: Scratch::default(),
            v3_scratch: Vec::new(),
            next_id: 0,
            forces_current: false,
            needs_rebuild: true,
        })
    }

    /// Adds a grain of material `material` at temperature `temperature` (K); returns its id.
    pub fn add(&mut self, g: &Grain, material: u32, temperature: f64) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        let density = self.config.materials[material as usize].density;
        self.particles.push(id, g, density, material, temperature);
        let nw = self.walls.len();
        self.wall_shear.extend(std::iter::repeat_n([0.0; 3], nw));
        if self.roll == ROLL_EPSD2 {
            self.wall_roll.extend(std::iter::repeat_n([0.0; 3], nw));
        }
        self.wall_flags.push(0);
        self.keep.push(true);
        self.forces_current = false;
        self.needs_rebuild = true;
        id
    }

    /// Removes the grains for which `remove(index)` is true (counted as deleted).
    pub fn delete_where(&mut self, remove: impl Fn(&Particles, usize) -> bool) {
        let mut any = false;
        for i in 0..self.particles.len() {
            if remove(&self.particles, i) {
                self.keep[i] = false;
                self.stats.deleted += 1;
                any = true;
            }
        }
        if any {
            self.rebuild();
            self.forces_current = false;
        }
    }

    /// Adds a wall (its histories start empty).
    pub fn add_wall(&mut self, wall: Wall) -> Result<(), String> {
        if self.walls.len() >= 16 {
            return Err("at most 16 walls are supported".into());
        }
        let n = self.particles.len();
        let nw = self.walls.len();
        let widen = |h: &mut Vec<V3>| {
            let mut out = Vec::with_capacity(n * (nw + 1));
            for i in 0..n {
                out.extend_from_slice(&h[i * nw..(i + 1) * nw]);
                out.push([0.0; 3]);
            }
            *h = out;
        };
        widen(&mut self.wall_shear);
        if self.roll == ROLL_EPSD2 {
            widen(&mut self.wall_roll);
        }
        self.walls.push(wall);
        let all = self.all_walls();
        self.wall_flags.iter_mut().for_each(|f| *f = all);
        self.update_wall_near();
        self.forces_current = false;
        Ok(())
    }

    /// Removes the wall named `name` (the blade after spreading).
    pub fn remove_wall(&mut self, name: &str) {
        let Some(w) = self.walls.iter().position(|x| x.name == name) else { return };
        let n = self.particles.len();
        let nw = self.walls.len();
        let narrow = |h: &mut Vec<V3>| {
            let mut out = Vec::with_capacity(n * (nw - 1));
            for i in 0..n {
                for k in 0..nw {
                    if k != w {
                        out.push(h[i * nw + k]);
                    }
                }
            }
            *h = out;
        };
        narrow(&mut self.wall_shear);
        if self.roll == ROLL_EPSD2 {
            narrow(&mut self.wall_roll);
        }
        self.walls.remove(w);
        let all = self.all_walls();
        self.wall_flags.iter_mut().for_each(|f| *f = all);
        self.update_wall_near();
        self.forces_current = false;
    }

    /// Number of grains.
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    /// The law between materials a and b.
    pub fn law(&self, a: usize, b: usize) -> &PairLaw {
        &self.laws[a * self.config.materials.len() + b]
    }

    /// Smallest Rayleigh time over the grains, s (infinite without grains).
    pub fn rayleigh_time(&self) -> f64 {
        let p = &self.particles;
        (0..p.len()).map(|i| self.config.materials[p.material[i] as usize].rayleigh_time(p.radius[i])).fold(f64::INFINITY, f64::min)
    }

    /// Advances `steps` velocity-Verlet steps of `dt` (s).
    pub fn advance(&mut self, dt: f64, steps: usize) {
        if steps == 0 {
            return;
        }
        if self.needs_rebuild {
            self.rebuild();
        }
        if !self.forces_current {
            self.zero_forces();
            self.forces(0.0, Post::None);
        }
        // opening half kick and drift; later drifts are fused into the force passes
        let (mut max_v2, mut out) = self.kick_drift(0.5 * dt, dt);
        for s in 0..steps {
            for w in &mut self.walls {
                w.advance(dt);
            }
            self.drift += max_v2.sqrt() * dt;
            if out || 2.0 * self.drift > self.config.skin {
                self.rebuild();
            }
            let post = if s + 1 < steps { Post::KickDrift { kick: dt, dt } } else { Post::Kick { kick: 0.5 * dt } };
            (max_v2, out) = self.forces(dt, post);
            self.stats.steps += 1;
            self.stats.particle_steps += self.particles.len() as u64;
            self.stats.time += dt;
        }
        self.forces_current = true;
    }

    /// Which walls each grain may reach before the next build: grains move less than skin/2
    /// between builds, so a fixed wall farther than R + skin cannot be touched.
    fn update_wall_near(&mut self) {
        let p = &self.particles;
        let skin = self.config.skin;
        self.wall_near.clear();
        let walls = &self.walls;
        self.wall_near.extend((0..p.len()).map(|i| {
            let mut bits = 0u16;
            for (w, wall) in walls.iter().enumerate() {
                let moving = wall.travel > 0.0 && norm2(wall.velocity) > 0.0;
                if moving || wall.touch(p.pos[i], p.radius[i] + skin).is_some() {
                    bits |= 1 << w;
                }
            }
            bits
        }));
    }

    /// The flag mask with every wall's bit set.
    fn all_walls(&self) -> u16 {
        ((1u32 << self.walls.len()) - 1) as u16
    }

    fn zero_forces(&mut self) {
        let p = &mut self.particles;
        p.force.iter_mut().for_each(|f| *f = [0.0; 3]);
        p.torque.iter_mut().for_each(|t| *t = [0.0; 3]);
    }

    /// Renumbers the grains by cell, drops the ones marked for removal, rebuilds the list.
    fn rebuild(&mut self) {
        let nw = self.walls.len();
        // grains marked for removal with a non-finite position did not leave: they blew up
        for i in 0..self.particles.len() {
            if !self.keep[i] && !self.particles.pos[i].iter().all(|x| x.is_finite()) {
                self.stats.non_finite += 1;
                self.stats.left_domain = self.stats.left_domain.saturating_sub(1);
            }
        }
        let mut with_roll = [&mut self.wall_shear, &mut self.wall_roll];
        let hist: &mut [&mut Vec<V3>] = if self.roll == ROLL_EPSD2 { &mut with_roll } else { &mut with_roll[..1] };
        let laws = &self.laws;
        self.list.rebuild(
            &mut self.particles,
            &self.keep,
            self.config.skin,
            laws,
            self.config.materials.len(),
            self.roll == ROLL_EPSD2,
            hist,
            nw,
            &mut self.scratch,
            &mut self.v3_scratch,
        );
        self.keep.clear();
        self.keep.resize(self.particles.len(), true);
        self.drift = 0.0;
        // histories were renumbered with the grains; flag every wall so that stale ones
        // are cleared at the next force evaluation
        self.wall_flags.clear();
        let all = self.all_walls();
        self.wall_flags.resize(self.particles.len(), all);
        self.update_wall_near();
        self.stats.rebuilds += 1;
        self.needs_rebuild = false;
    }

    /// v ← v + kick (F/m + g), ω ← ω + kick M/I, x ← x + dt v, forces cleared. Marks
    /// grains that left the domain; returns the largest squared speed (m²/s²) and whether
    /// any grain left.
    fn kick_drift(&mut self, kick: f64, dt: f64) -> (f64, bool) {
        let p = &mut self.particles;
        let n = p.len();
        let r = kick_drift_range(
            Ptr::new(&mut p.pos),
            Ptr::new(&mut p.vel),
            Ptr::new(&mut p.omega),
            Ptr::new(&mut p.force),
            Ptr::new(&mut p.torque),
            &p.inv_mass,
            &p.inv_inertia,
            Ptr::new(&mut self.keep),
            self.config.gravity,
            self.config.domain,
            Post::KickDrift { kick, dt },
            0,
            n,
        );
        if r.1 {
            self.count_leavers();
        }
        r
    }

    fn count_leavers(&mut self) {
        self.stats.left_domain += self.keep.iter().filter(|k| !**k).count() as u64;
    }

    /// Contact forces and torques at the current positions; tangential histories advance
    /// by `dt` (s) of relative motion.
    /// The force arrays must be zero on entry. Each grain gets `post` once its forces are
    /// complete; returns the largest squared speed after it and whether a grain left.
    fn forces(&mut self, dt: f64, post: Post) -> (f64, bool) {
        let p = &mut self.particles;
        let k = Kernel {
            pos: Ptr::new(&mut p.pos),
            vel: Ptr::new(&mut p.vel),
            omega: Ptr::new(&mut p.omega),
            inv_mass: &p.inv_mass,
            inv_inertia: &p.inv_inertia,
            keep: Ptr::new(&mut self.keep),
            post,
            gravity: self.config.gravity,
            domain: self.config.domain,
            radius: &p.radius,
            mass: &p.mass,
            material: &p.material,
            start: &self.list.start,
            nbr: Ptr::new(&mut self.list.nbr),
            layers: &self.list.layers,
            laws: &self.laws,
            n_materials: self.config.materials.len(),
            walls: &self.walls,
            cohesion: self.config.cohesion,
            dt,
            force: Ptr::new(&mut p.force),
            torque: Ptr::new(&mut p.torque),
            entries: Ptr::new(&mut self.list.entries),
            roll: Ptr::new(&mut self.list.roll),
            wall_shear: Ptr::new(&mut self.wall_shear),
            wall_roll: Ptr::new(&mut self.wall_roll),
            wall_flags: Ptr::new(&mut self.wall_flags),
            wall_near: &self.wall_near,
        };
        let r = match self.roll {
            ROLL_CDT => run_layers::<ROLL_CDT>(k),
            ROLL_EPSD2 => run_layers::<ROLL_EPSD2>(k),
            _ => run_layers::<ROLL_NONE>(k),
        };
        self.forces_current = post == Post::None || matches!(post, Post::Kick { .. });
        if r.1 {
            self.count_leavers();
        }
        r
    }

    /// Elastic energy stored in the contacts (normal Hertz springs and tangential springs),
    /// J, at the current positions.
    pub fn contact_energy(&self) -> f64 {
        let p = &self.particles;
        let mut u = 0.0;
        if self.needs_rebuild || self.list.start.len() != p.len() + 1 {
            // the list is stale (grains were added): all pairs, for the normal springs only
            for i in 0..p.len() {
                for j in i + 1..p.len() {
                    let delta = p.radius[i] + p.radius[j] - norm2(sub(p.pos[i], p.pos[j])).sqrt();
                    if delta > 0.0 {
                        let law = self.law(p.material[i] as usize, p.material[j] as usize);
                        let (ri, rj, mi, mj) = (p.radius[i], p.radius[j], p.mass[i], p.mass[j]);
                        let (kn, _, _) = law.constants(ri * rj / (ri + rj), mi * mj / (mi + mj));
                        u += contact::hertz_energy(kn as f32 as f64, delta);
                    }
                }
                for wall in &self.walls {
                    if let Some(hit) = wall.touch(p.pos[i], p.radius[i]) {
                        let (kn, _, _) = self.law(p.material[i] as usize, p.material[i] as usize).constants(p.radius[i], p.mass[i]);
                        u += contact::hertz_energy(kn, hit.delta);
                    }
                }
            }
            return u;
        }
        for i in 0..p.len() {
            for k in self.list.start[i] as usize..self.list.start[i + 1] as usize {
                let (e, j) = (&self.list.entries[k], (self.list.nbr[k] & INDEX) as usize);
                let rs = p.radius[i] + p.radius[j];
                let r = norm2(sub(p.pos[i], p.pos[j])).sqrt();
                if r < rs {
                    let delta = rs - r;
                    u += contact::hertz_energy(e.kn as f64, delta) + 0.5 * e.kt as f64 * delta.sqrt() * norm2(e.shear);
                }
            }
            for (w, wall) in self.walls.iter().enumerate() {
                if let Some(hit) = wall.touch(p.pos[i], p.radius[i]) {
                    let law = self.law(p.material[i] as usize, p.material[i] as usize);
                    let (kn, _, kt) = law.constants(p.radius[i], p.mass[i]);
                    u += contact::hertz_energy(kn, hit.delta)
                        + 0.5 * kt * hit.delta.sqrt() * norm2(self.wall_shear[i * self.walls.len() + w]);
                }
            }
        }
        u
    }

    /// Gravitational potential energy −Σ m g·x, J.
    pub fn gravity_energy(&self) -> f64 {
        let g = self.config.gravity;
        let p = &self.particles;
        particles::fixed_sum(p.len(), |i| -p.mass[i] * dot(g, p.pos[i]))
    }

    /// Total mechanical energy: kinetic (translation + rotation) + contact + gravity, J.
    pub fn mechanical_energy(&self) -> f64 {
        self.particles.translational_energy() + self.particles.rotational_energy() + self.contact_energy() + self.gravity_energy()
    }

    /// Number of pairs in the neighbour list.
    pub fn listed_pairs(&self) -> usize {
        self.list.entries.len()
    }

    /// Number of touching grain pairs (0 before the first step).
    pub fn contacts(&self) -> usize {
        let p = &self.particles;
        if self.list.start.len() != p.len() + 1 {
            return 0;
        }
        let mut n = 0;
        for i in 0..p.len() {
            for k in self.list.start[i] as usize..self.list.start[i + 1] as usize {
                let j = (self.list.nbr[k] & INDEX) as usize;
                let rs = p.radius[i] + p.radius[j];
                if norm2(sub(p.pos[i], p.pos[j])) < rs * rs {
                    n += 1;
                }
            }
        }
        n
    }
}

/// Fewest grains for which the force pass runs in parallel.
pub const PARALLEL_MIN_GRAINS: usize = 3000;

/// Runs the force kernel over every slab layer: even layers in parallel, then odd ones.
/// A grain's forces are complete once the tasks of its layer and of the layer below have
/// run: layer 0 after even task 0, layers k and k + 1 after odd task k; that task then
/// applies the post-force update to them (no other task touches them any more this pass).
fn run_layers<const ROLL: u8>(k: Kernel) -> (f64, bool) {
    let nl = k.layers.len().saturating_sub(1);
    // below a few thousand grains a pass takes tens of µs: waking threads costs more
    let grains = k.layers.last().copied().unwrap_or(0) as usize;
    let serial = rayon::current_num_threads() == 1 || grains < PARALLEL_MIN_GRAINS;
    let post = k.post != Post::None;
    let task = |phase: usize, t: usize| -> (f64, bool) {
        let layer = phase + 2 * t;
        // SAFETY: see `Kernel::layer` and the completion rule above.
        unsafe {
            k.layer::<ROLL>(layer);
            match (post, phase, layer) {
                (false, _, _) => (0.0, false),
                (true, 0, 0) => k.finish(0, 1),
                (true, 0, _) => (0.0, false),
                (true, _, _) => k.finish(layer, layer + 2),
            }
        }
    };
    let mut result = (0.0f64, false);
    for phase in 0..2 {
        let tasks = (nl + 1).saturating_sub(phase) / 2;
        let r = if serial || tasks < 2 {
            (0..tasks).map(|t| task(phase, t)).fold((0.0f64, false), |a, b| (a.0.max(b.0), a.1 || b.1))
        } else {
            (0..tasks).into_par_iter().map(|t| task(phase, t)).reduce(|| (0.0, false), |a, b| (a.0.max(b.0), a.1 || b.1))
        };
        result = (result.0.max(r.0), result.1 || r.1);
    }
    result
}

/// The kick (and drift) of grains [a, b) (see [`Post`]).
#[allow(clippy::too_many_arguments)]
fn kick_drift_range(
    pos: Ptr<V3>,
    vel: Ptr<V3>,
    omega: Ptr<V3>,
    force: Ptr<V3>,
    torque: Ptr<V3>,
    inv_mass: &[f64],
    inv_inertia: &[f64],
    keep: Ptr<bool>,
    g: V3,
    [lo, hi]: [V3; 2],
    post: Post,
    a: usize,
    b: usize,
) -> (f64, bool) {
    let (kick, dt) = match post {
        Post::None => return (0.0, false),
        Post::Kick { kick } => (kick, 0.0),
        Post::KickDrift { kick, dt } => (kick, dt),
    };
    let drift = matches!(post, Post::KickDrift { .. });
    let mut worst: f64 = 0.0;
    let mut left = false;
    for i in a..b {
        // SAFETY: the caller owns grains [a, b).
        let (x, v, w, f, t) = unsafe { (pos.at(i), vel.at(i), omega.at(i), force.at(i), torque.at(i)) };
        let (im, ii) = (inv_mass[i], inv_inertia[i]);
        for c in 0..3 {
            v[c] += kick * (f[c] * im + g[c]);
            w[c] += kick * t[c] * ii;
        }
        worst = worst.max(norm2(*v));
        if drift {
            for c in 0..3 {
                x[c] += dt * v[c];
            }
            *f = [0.0; 3];
            *t = [0.0; 3];
            let inside = x[0] >= lo[0] && x[0] <= hi[0] && x[1] >= lo[1] && x[1] <= hi[1] && x[2] >= lo[2] && x[2] <= hi[2];
            if !inside {
                unsafe { *keep.at(i) = false };
                left = true;
            }
        }
    }
    (worst, left)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn material() -> DemMaterial {
        DemMaterial {
            density: 2500.0,
            youngs_modulus: 1e7,
            poisson_ratio: 0.3,
            restitution: 0.5,
            friction: 0.5,
            rolling_friction: 0.05,
            rolling_model: RollingModel::Cdt,
        }
    }

    #[test]
    fn grains_leaving_through_an_open_face_are_removed_and_counted() {
        let cfg = DemConfig {
            materials: vec![material()],
            gravity: [0.0; 3],
            skin: 1e-5,
            domain: [[0.0; 3], [1e-3; 3]],
            walls: vec![Wall::plane("x_min", 0, 0.0, 1.0)],
            cohesion: Cohesion::None,
        };
        let mut dem = Dem::new(cfg).unwrap();
        dem.add(&Grain { pos: [5e-4, 5e-4, 5e-4], radius: 1e-4, vel: [1.0, 0.0, 0.0], omega: [0.0; 3] }, 0, 300.0);
        dem.add(&Grain { pos: [3e-4, 5e-4, 5e-4], radius: 1e-4, vel: [-1.0, 0.0, 0.0], omega: [0.0; 3] }, 0, 300.0);
        dem.advance(1e-6, 1000);
        // the first left through x_max (no wall); the second bounced off the x_min wall
        assert_eq!(dem.len(), 1);
        assert_eq!(dem.stats.left_domain, 1);
        assert_eq!(dem.particles.id[0], 1);
        assert!(dem.particles.vel[0][0] > 0.0);
        dem.advance(1e-6, 2000);
        assert!(dem.is_empty() && dem.stats.left_domain == 2);
        dem.advance(1e-6, 10); // an empty engine steps
    }
}
