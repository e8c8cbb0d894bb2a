//! The DEM engine in a checkpoint: everything a velocity-Verlet sub-step reads from the one
//! before it, so that a resumed powder run repeats the uninterrupted one bit for bit.
//!
//! ```text
//!   grains        id, material, R, m, I, 1/m, 1/I, T', x, v, ω, F, M (in list order)
//!   walls         name, shape, velocity, travel still to go
//!   histories     the half neighbour list as built (start, partners with their contact
//!                 flag, pair constants, tangential ξ, epsd2 rolling torque, slab layers)
//!                 and the per-wall ξ and rolling histories, flags and near masks
//!   bookkeeping   drift since the last build, grains marked for removal, next id,
//!                 whether the forces are current and whether a build is due, counters
//! ```
//!
//! The list is stored as built rather than rebuilt on loading: a build renumbers the grains
//! and reorders every sum, so only the stored list gives the same bits. Everything is
//! checked on loading (lengths, partner and layer indices, materials), since the force
//! loop indexes through the list without bounds checks.

use super::neighbor::{PairEntry, INDEX};
use super::vec3::V3;
use super::walls::{Shape, Wall};
use super::{Dem, DemStats};
use crate::io::checkpoint::{Checkpoint, CheckpointError, CheckpointWriter};

fn flat(v: &[V3]) -> Vec<f64> {
    v.iter().flat_map(|x| x.iter().copied()).collect()
}

fn invalid(name: &str, what: impl Into<String>) -> CheckpointError {
    CheckpointError::Invalid { name: name.into(), what: what.into() }
}

/// The record `name` as `len` vectors.
fn vectors(c: &Checkpoint, name: &str, len: usize) -> Result<Vec<V3>, CheckpointError> {
    Ok(c.f64s_of(name, 3 * len)?.chunks_exact(3).map(|x| [x[0], x[1], x[2]]).collect())
}

/// The u64 record `name`, which must hold `len` values each below `bound`, as u32s.
fn indices(c: &Checkpoint, name: &str, len: usize, bound: u64) -> Result<Vec<u32>, CheckpointError> {
    let v = c.u64s(name)?;
    if v.len() != len {
        return Err(CheckpointError::WrongLength { name: name.into(), expected: len, found: v.len() });
    }
    v.iter().map(|&x| if x < bound { Ok(x as u32) } else { Err(invalid(name, format!("{x} is not below {bound}"))) }).collect()
}

/// The u64 record `name`, which must hold `len` values of at most 16 bits.
fn masks(c: &Checkpoint, name: &str, len: usize) -> Result<Vec<u16>, CheckpointError> {
    Ok(indices(c, name, len, 1 << 16)?.into_iter().map(|x| x as u16).collect())
}

impl Dem {
    /// Writes the engine's state under the record names `dem.*` (see the module documentation).
    pub(crate) fn save(&self, w: &mut CheckpointWriter) {
        let p = &self.particles;
        w.u64s("dem.id", &p.id);
        w.u64s("dem.material", &p.material.iter().map(|&m| m as u64).collect::<Vec<_>>());
        for (name, v) in [
            ("radius", &p.radius),
            ("mass", &p.mass),
            ("inertia", &p.inertia),
            ("inv_mass", &p.inv_mass),
            ("inv_inertia", &p.inv_inertia),
            ("temperature", &p.temperature),
        ] {
            w.f64s(&format!("dem.{name}"), v);
        }
        for (name, v) in [("pos", &p.pos), ("vel", &p.vel), ("omega", &p.omega), ("force", &p.force), ("torque", &p.torque)] {
            w.f64s(&format!("dem.{name}"), &flat(v));
        }
        // walls: name lines, then per wall [kind, six shape numbers, velocity, travel]
        let names: Vec<&str> = self.walls.iter().map(|x| x.name.as_str()).collect();
        w.text("dem.wall_names", &names.join("\n"));
        let mut walls = Vec::with_capacity(11 * self.walls.len());
        for wall in &self.walls {
            match wall.shape {
                Shape::Plane { axis, position, side } => walls.extend([0.0, axis as f64, position, side, 0.0, 0.0, 0.0]),
                Shape::Box { lo, hi } => walls.extend([1.0, lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]]),
            }
            walls.extend(wall.velocity);
            walls.push(wall.travel);
        }
        w.f64s("dem.walls", &walls);
        let l = &self.list;
        let u = |v: &[u32]| v.iter().map(|&x| x as u64).collect::<Vec<_>>();
        w.u64s("dem.list.start", &u(&l.start));
        w.u64s("dem.list.nbr", &u(&l.nbr));
        w.u64s("dem.list.layers", &u(&l.layers));
        w.u64s("dem.list.law", &l.entries.iter().map(|e| e.law as u64).collect::<Vec<_>>());
        // the constants are single precision: f32 → f64 → f32 is exact
        w.f64s("dem.list.constants", &l.entries.iter().flat_map(|e| [e.kn, e.gn, e.kt, e.reff].map(f64::from)).collect::<Vec<_>>());
        w.f64s("dem.list.shear", &l.entries.iter().flat_map(|e| e.shear).collect::<Vec<_>>());
        w.f64s("dem.list.roll", &flat(&l.roll));
        w.f64s("dem.wall_shear", &flat(&self.wall_shear));
        w.f64s("dem.wall_roll", &flat(&self.wall_roll));
        w.u64s("dem.wall_flags", &self.wall_flags.iter().map(|&f| f as u64).collect::<Vec<_>>());
        w.u64s("dem.wall_near", &self.wall_near.iter().map(|&f| f as u64).collect::<Vec<_>>());
        w.u64s("dem.keep", &self.keep.iter().map(|&k| k as u64).collect::<Vec<_>>());
        let s = &self.stats;
        w.u64s(
            "dem.counters",
            &[
                self.next_id,
                self.forces_current as u64,
                self.needs_rebuild as u64,
                s.steps,
                s.rebuilds,
                s.left_domain,
                s.deleted,
                s.non_finite,
                s.particle_steps,
            ],
        );
        w.f64s("dem.clock", &[self.drift, s.time]);
    }

    /// Puts what [`Dem::save`] wrote into this engine, which must have been built from the
    /// same configuration (materials, walls at t = 0); every index is checked.
    pub(crate) fn load(&mut self, c: &Checkpoint) -> Result<(), CheckpointError> {
        let id = c.u64s("dem.id")?.to_vec();
        let n = id.len();
        if n >= INDEX as usize {
            return Err(invalid("dem.id", format!("{n} grains are more than the list can index")));
        }
        let nm = self.config.materials.len();
        let material = indices(c, "dem.material", n, nm as u64)?;
        let real = |name: &str| -> Result<Vec<f64>, CheckpointError> { Ok(c.f64s_of(name, n)?.to_vec()) };
        let (radius, mass, inertia) = (real("dem.radius")?, real("dem.mass")?, real("dem.inertia")?);
        let (inv_mass, inv_inertia, temperature) = (real("dem.inv_mass")?, real("dem.inv_inertia")?, real("dem.temperature")?);
        if let Some(i) = (0..n).find(|&i| !(radius[i] > 0.0 && radius[i].is_finite() && mass[i] > 0.0 && inertia[i] > 0.0)) {
            return Err(invalid("dem.radius", format!("grain {} has radius {:e} m, mass {:e} kg", id[i], radius[i], mass[i])));
        }
        let v3 = |name: &str| vectors(c, name, n);
        let (pos, vel, omega, force, torque) = (v3("dem.pos")?, v3("dem.vel")?, v3("dem.omega")?, v3("dem.force")?, v3("dem.torque")?);

        let names = c.text("dem.wall_names")?;
        let names: Vec<&str> = if names.is_empty() { Vec::new() } else { names.split('\n').collect() };
        let nw = names.len();
        if nw > 16 {
            return Err(invalid("dem.wall_names", format!("{nw} walls; at most 16 are supported")));
        }
        let numbers = c.f64s_of("dem.walls", 11 * nw)?;
        let mut walls = Vec::with_capacity(nw);
        for (name, x) in names.iter().zip(numbers.chunks_exact(11)) {
            let shape = match x[0] {
                0.0 if matches!(x[1], 0.0 | 1.0 | 2.0) => Shape::Plane { axis: x[1] as usize, position: x[2], side: x[3] },
                1.0 => Shape::Box { lo: [x[1], x[2], x[3]], hi: [x[4], x[5], x[6]] },
                _ => return Err(invalid("dem.walls", format!("wall \"{name}\" has no shape this keyhole knows ({}, {})", x[0], x[1]))),
            };
            walls.push(Wall { name: name.to_string(), shape, velocity: [x[7], x[8], x[9]], travel: x[10] });
        }

        // the list: start[i]..start[i + 1] are i's partners j > i, sorted; layers split 0..n
        let start_raw = c.u64s("dem.list.start")?;
        if start_raw.len() != n + 1 || start_raw[0] != 0 || start_raw.windows(2).any(|w| w[1] < w[0]) {
            return Err(invalid("dem.list.start", format!("not the offsets of a list of {n} grains")));
        }
        let pairs = start_raw[n] as usize;
        let start = indices(c, "dem.list.start", n + 1, pairs as u64 + 1)?;
        let nbr = c.u64s("dem.list.nbr")?;
        if nbr.len() != pairs {
            return Err(CheckpointError::WrongLength { name: "dem.list.nbr".into(), expected: pairs, found: nbr.len() });
        }
        let mut partners = Vec::with_capacity(pairs);
        for i in 0..n {
            let mut last = i as u64;
            for &raw in &nbr[start[i] as usize..start[i + 1] as usize] {
                let j = raw & INDEX as u64;
                if raw >> 32 != 0 || j <= last || j >= n as u64 {
                    return Err(invalid(
                        "dem.list.nbr",
                        format!("grain {i} lists partner {j} ({n} grains, partners sorted and above {i})"),
                    ));
                }
                last = j;
                partners.push(raw as u32);
            }
        }
        let layers_raw = c.u64s("dem.list.layers")?;
        if layers_raw.len() < 2
            || layers_raw[0] != 0
            || layers_raw[layers_raw.len() - 1] != n as u64
            || layers_raw.windows(2).any(|w| w[1] < w[0])
        {
            return Err(invalid("dem.list.layers", format!("not the slab layers of {n} grains")));
        }
        let layers = indices(c, "dem.list.layers", layers_raw.len(), n as u64 + 1)?;
        // a pair of layer k reaches at most layer k + 1 (the force loop's parallel split)
        for k in 0..layers.len() - 1 {
            let top = layers[(k + 2).min(layers.len() - 1)];
            for i in layers[k] as usize..layers[k + 1] as usize {
                if let Some(&j) = partners[start[i] as usize..start[i + 1] as usize].iter().find(|&&j| j & INDEX >= top) {
                    return Err(invalid(
                        "dem.list.layers",
                        format!("grain {i} of layer {k} lists grain {} beyond the next layer", j & INDEX),
                    ));
                }
            }
        }
        let laws = indices(c, "dem.list.law", pairs, (nm * nm) as u64)?;
        let constants = c.f64s_of("dem.list.constants", 4 * pairs)?;
        let shear = vectors(c, "dem.list.shear", pairs)?;
        let entries: Vec<PairEntry> = (0..pairs)
            .map(|e| {
                let k = &constants[4 * e..4 * e + 4];
                PairEntry { kn: k[0] as f32, gn: k[1] as f32, kt: k[2] as f32, reff: k[3] as f32, law: laws[e], shear: shear[e] }
            })
            .collect();
        let epsd2 = self.roll == super::ROLL_EPSD2;
        let roll = vectors(c, "dem.list.roll", if epsd2 { pairs } else { 0 })?;
        let wall_shear = vectors(c, "dem.wall_shear", n * nw)?;
        let wall_roll = vectors(c, "dem.wall_roll", if epsd2 { n * nw } else { 0 })?;
        let wall_flags = masks(c, "dem.wall_flags", n)?;
        let wall_near = masks(c, "dem.wall_near", n)?;
        let all = ((1u32 << nw) - 1) as u16;
        if wall_flags.iter().chain(&wall_near).any(|&f| f & !all != 0) {
            return Err(invalid("dem.wall_flags", format!("a grain is flagged for a wall beyond the {nw} walls")));
        }
        let keep = indices(c, "dem.keep", n, 2)?.into_iter().map(|k| k == 1).collect();
        let k = c.u64s("dem.counters")?;
        if k.len() != 9 || k[1] > 1 || k[2] > 1 {
            return Err(invalid("dem.counters", "not the engine's counters"));
        }
        let clock = c.f64s_of("dem.clock", 2)?;

        let p = &mut self.particles;
        (p.id, p.material, p.radius, p.mass, p.inertia) = (id, material, radius, mass, inertia);
        (p.inv_mass, p.inv_inertia, p.temperature) = (inv_mass, inv_inertia, temperature);
        (p.pos, p.vel, p.omega, p.force, p.torque) = (pos, vel, omega, force, torque);
        self.walls = walls;
        let l = &mut self.list;
        (l.start, l.nbr, l.entries, l.roll, l.layers) = (start, partners, entries, roll, layers);
        (self.wall_shear, self.wall_roll, self.wall_flags, self.wall_near, self.keep) =
            (wall_shear, wall_roll, wall_flags, wall_near, keep);
        (self.next_id, self.forces_current, self.needs_rebuild) = (k[0], k[1] == 1, k[2] == 1);
        self.stats = DemStats {
            steps: k[3],
            rebuilds: k[4],
            left_domain: k[5],
            deleted: k[6],
            non_finite: k[7],
            particle_steps: k[8],
            time: clock[1],
        };
        self.drift = clock[0];
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::contact::{Cohesion, DemMaterial, RollingModel};
    use super::super::particles::Grain;
    use super::super::{DemConfig, Wall};
    use super::*;

    fn engine(model: RollingModel) -> Dem {
        let material = DemMaterial {
            density: 4430.0,
            youngs_modulus: 1e8,
            poisson_ratio: 0.3,
            restitution: 0.5,
            friction: 0.5,
            rolling_friction: 0.1,
            rolling_model: model,
        };
        Dem::new(DemConfig {
            materials: vec![material],
            gravity: [0.0, 0.0, -9.81],
            skin: 2e-6,
            domain: [[0.0; 3], [200e-6, 200e-6, 400e-6]],
            walls: vec![Wall::plane("floor", 2, 0.0, 1.0), Wall::plane("x_min", 0, 0.0, 1.0)],
            cohesion: Cohesion::None,
        })
        .unwrap()
    }

    /// A packed block of grains, pressed together and spinning, thrown at the floor and the
    /// x_min wall: a few thousand sub-steps in, it has grain and wall contacts with
    /// tangential histories, and list builds behind it.
    fn falling_heap(model: RollingModel) -> Dem {
        let mut dem = engine(model);
        for k in 0..48 {
            let (a, b, c) = ((k % 4) as f64, ((k / 4) % 3) as f64, (k / 12) as f64);
            let pos = [10.5e-6 + 19.9e-6 * a, 12e-6 + 19.9e-6 * b, 10.5e-6 + 19.9e-6 * c];
            let vel = [-0.1 - 0.01 * b, 0.02 * (a - 1.5), -0.3];
            dem.add(&Grain { pos, radius: 10e-6, vel, omega: [5e3 * (b - 1.0), 3e3, 0.0] }, 0, 300.0);
        }
        dem.advance(2e-9, 3000);
        dem
    }

    #[test]
    fn a_loaded_engine_takes_the_same_steps_bit_for_bit() {
        for model in [RollingModel::Cdt, RollingModel::Epsd2] {
            let mut a = falling_heap(model);
            assert!(a.contacts() > 10, "{model:?}: {} contacts", a.contacts());
            assert!(a.stats.rebuilds > 1);
            let mut w = CheckpointWriter::new();
            a.save(&mut w);
            let c = Checkpoint::from_bytes(&w.to_bytes(), std::path::Path::new("test")).unwrap();
            let mut b = engine(model);
            b.load(&c).unwrap();
            a.advance(2e-9, 2000);
            b.advance(2e-9, 2000);
            let bits = |d: &Dem| -> Vec<u64> {
                let p = &d.particles;
                p.pos.iter().chain(&p.vel).chain(&p.omega).flatten().map(|x| x.to_bits()).collect()
            };
            assert_eq!(a.particles.id, b.particles.id);
            assert!(bits(&a) == bits(&b), "{model:?}: the grains differ after 2000 sub-steps");
            assert_eq!(a.stats.rebuilds, b.stats.rebuilds);
            assert_eq!(a.contact_energy().to_bits(), b.contact_energy().to_bits());
        }
    }

    #[test]
    fn a_list_that_points_outside_the_grains_is_refused() {
        let refused = |spoil: &dyn Fn(&mut Dem)| -> String {
            let mut a = falling_heap(RollingModel::Cdt);
            spoil(&mut a);
            let mut w = CheckpointWriter::new();
            a.save(&mut w);
            let c = Checkpoint::from_bytes(&w.to_bytes(), std::path::Path::new("test")).unwrap();
            engine(RollingModel::Cdt).load(&c).unwrap_err().to_string()
        };
        // a partner past the last grain
        let e = refused(&|d| {
            let i = (0..d.len()).find(|&i| d.list.start[i + 1] > d.list.start[i]).unwrap();
            d.list.nbr[d.list.start[i] as usize] = 48;
        });
        assert!(e.contains("dem.list.nbr") && e.contains("partner 48"), "{e}");
        // a material the engine does not have
        let e = refused(&|d| d.particles.material[3] = 1);
        assert!(e.contains("dem.material") && e.contains("not below 1"), "{e}");
        // a wall flag beyond the two walls
        let e = refused(&|d| d.wall_flags[0] = 4);
        assert!(e.contains("dem.wall_flags"), "{e}");
    }
}
