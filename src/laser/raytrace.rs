//! The VOF-compatible ray tracer of §2.3 (Eqs. 7–16), on the metal's overall volume
//! fraction α′_1.
//!
//! ```text
//!   (1) beam discretisation, Eq. 12:  one ray per cell column, q_I = f_L q_I0,
//!                                     f_L,i = max(α′_1,i − max_{j above i} α′_1,j, 0)
//!                                     (cells with α′ ≤ 10⁻⁶ are transparent)
//!   (2) reflection, Eqs. 7, 8, 13:    n = ∇α′_1/|∇α′_1| (into the metal), cos θ = |n · v_I|,
//!                                     v_R = v_I − 2 (v_I · n) n,  q_R = R(θ, ε) q_I
//!   (3) refraction, Eqs. 9, 10, 14:   ṽ_T = v_I/e − n (cos θ/e − √(1 − (1 − cos²θ)/e²)),
//!                                     q_T = (1 − R) q_I
//!   (4) penetration, Eq. 15:          q_P,j = C_e (e^{−γ(l_p − l_0)} − e^{−γ(l_p + α_j ΔL − l_0)}) q_T
//!                                     over the cells of the energy cuboid, times C_r = q_T / Σ_j q_P,j
//!   (5) iteration, Eq. 16:            the reflected ray is the next incident ray, until it keeps
//!                                     less than `threshold` of its first energy
//! ```
//!
//! Readings of the parts the paper leaves open (docs/model.md, "Ray tracing"):
//! - normals n = ∇α′_1/|∇α′_1| by height functions (7-cell columns of α′ along the axis
//!   closest to the normal, centred differences of the neighbouring columns; Youngs' 27-point
//!   gradient picks the side and serves where no axis has a slope), exact for planes; where
//!   |∇α′_1| vanishes the normal is taken along the ray (normal incidence);
//! - the next incident cell is found by marching the reflected ray cell by cell from the
//!   centre of Cell i (Amanatides & Woo's traversal): the first cell with metal (α′ > 10⁻⁶)
//!   whose normal faces the ray (v_R · n_j > 0) and whose centre lies within ΔL/2 of the ray
//!   (d_R of Eq. 11), or — so that a ray cannot slip through a thin interface between cell
//!   centres — any cell with α′ ≥ 1/2 whose normal faces the ray; cells with α′ < 1/2 and no
//!   neighbour (3×3×3) with α′ ≥ 1/2 are debris the grid does not resolve and are passed by,
//!   and a qualifying cell with α′ < 1/2 yields to a cell with α′ ≥ 1/2 among the next two
//!   along the ray (with its normal if that faces the ray, else the held cell's); one without
//!   such a cell behind it is a thin cell that takes only its share of the ray (Eq. 12 along
//!   the reflected ray: the k-th thin cell max(α′_k − max_{j<k} α′_j, 0) of it) while the
//!   rest goes on; a ray that reaches the
//!   inside of the metal (α′ ≥ 1/2, |∇α′| = 0) without a hit meets the last cell with
//!   α′ ≥ 1/2 and a normal that it crossed (cos θ = |n · v|, as the paper defines θ);
//! - the cuboid is 25 µm long; its cells are those with 0 ≤ l_p ≤ 25 µm and d_v < ΔL; the
//!   gas length l_0 of a cell sums C_e (1 − α′) ΔL over the cells strictly closer along the
//!   ray; the metal depth l_p − l_0 is clamped at 0; C_r then makes the ray deposit exactly
//!   q_T (a cuboid without metal leaves q_T in Cell i, which has metal);
//! - rays leaving the domain through a non-periodic face escape; periodic faces wrap; a
//!   symmetry face is a mirror: the ray goes on into the mirror image of the domain (its
//!   cells read from their images inside, its direction and normals reflected there), so a
//!   half domain traces what the whole one would (unit test); so does a refracted ray's
//!   energy cuboid, whose cells beyond the plane deposit into their images;
//! - a ray below the threshold, at the bounce cap or at the length cap stops; its power is
//!   the residual (not absorbed).
//!
//! Parallel and deterministic: the columns are traced in parallel; each column writes its
//! deposits to its own list, and the lists are added to the heat field in column order, so
//! the field is the same bit for bit whatever the number of threads.

use super::{Beam, BeamState, Footprint, LaserPower};
use crate::grid::Grid;
use crate::materials::fresnel_absorptivity;
use rayon::prelude::*;

/// Length of the energy cuboid of a refracted ray, m (§2.3 step 4: 25 µm).
pub const CUBOID_LENGTH: f64 = 25e-6;
/// Hard cap on the reflections of one ray.
pub const MAX_BOUNCES: usize = 100;
/// Hard cap on the pieces one ray of the beam is split into at thin cells.
pub const MAX_PIECES: usize = 1000;
/// Cells with a metal fraction at or below this are gas for the tracer.
const METAL_MIN: f64 = 1e-6;

/// Cells looked at along a reflected ray behind a qualifying incident cell with less than half
/// metal, for one with half metal or more to take the ray instead.
const LOOK_AHEAD: usize = 2;

/// The optical constants of the metal and the tracer's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayOptics {
    /// ε of the Fresnel reflectivity (Eq. 13), 1.
    pub epsilon: f64,
    /// Refractive index e (Eq. 9), > 1.
    pub refractive_index: f64,
    /// Attenuation coefficient γ (Eq. 15), 1/m.
    pub attenuation: f64,
    /// A ray is followed until it keeps less than this fraction of its first energy (step 5).
    pub threshold: f64,
    /// Which domain faces, [low, high] along x, y, z, are symmetry planes (mirrors for rays).
    pub symmetry: [[bool; 2]; 3],
}

/// Per axis, whether a cell of a ray's walk is the mirror image of the interior cell it
/// reads (an odd number of symmetry planes crossed).
type Flip = [bool; 3];

/// `v` reflected along the flipped axes (between the walk's frame and the cell's).
#[inline]
fn mirrored(v: [f64; 3], flip: Flip) -> [f64; 3] {
    [0, 1, 2].map(|a| if flip[a] { -v[a] } else { v[a] })
}

/// What one trace did, besides the power account.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RayStats {
    /// Rays launched (interface cells of the beam columns with f_L > 0).
    pub rays: usize,
    /// Incidences (first hits and reflections) computed.
    pub hits: usize,
    /// Rays stopped by the bounce or length cap.
    pub capped: usize,
    /// Incidences at a cell with |∇α′_1| ≈ 0 (normal taken along the ray).
    pub degenerate: usize,
    /// Pieces split off reflected rays at thin cells.
    pub split: usize,
}

/// One straight piece of a ray, for inspection (rays_NNNN.vtp).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    pub from: [f64; 3],
    pub to: [f64; 3],
    /// Power carried, W.
    pub power: f64,
}

#[inline]
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
fn normalized(a: [f64; 3]) -> [f64; 3] {
    let n = dot(a, a).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}

/// The overlap ratio C_e of a cell whose centre is `d` cells from the cuboid's axis, with
/// k_T = (|v_x| + |v_y| + |v_z|)² (§2.3 step 4).
#[inline]
pub fn overlap(d: f64, k_t: f64) -> f64 {
    let s = 2.0 * d;
    if s < 1.0 {
        1.0 - 0.5 * s.powf(k_t)
    } else if s < 2.0 {
        0.5 * (2.0 - s).powf(k_t)
    } else {
        0.0
    }
}

/// Refracted direction, Eqs. 9–10, for a ray `v` meeting a surface of normal `n` (into the
/// metal, n · v = cos θ ≥ 0) with refractive index `e` > 1.
#[inline]
pub fn refracted(v: [f64; 3], n: [f64; 3], cos_theta: f64, e: f64) -> [f64; 3] {
    let root = (1.0 - (1.0 - cos_theta * cos_theta) / (e * e)).max(0.0).sqrt();
    let b = cos_theta / e - root;
    normalized([v[0] / e - n[0] * b, v[1] / e - n[1] * b, v[2] / e - n[2] * b])
}

/// Scratch space of one worker (reused from ray to ray: no allocation in the loops).
#[derive(Default)]
struct Scratch {
    /// Cuboid cells: (l_p in cells, memory index, C_e, α′).
    cuboid: Vec<(f64, usize, f64, f64)>,
    /// Pieces of the current ray waiting for their incidence.
    pieces: Vec<Piece>,
}

/// The tracer's view of the grid.
struct Tracer<'a> {
    grid: &'a Grid,
    metal: &'a [f64],
    optics: RayOptics,
    n: [isize; 3],
    stride: [isize; 3],
    /// Cuboid length in cells.
    cuboid_cells: f64,
    /// Largest length of one reflected segment, cells.
    max_march: f64,
    gamma_h: f64,
}

/// Outcome of one look along a reflected ray.
enum March {
    /// The next incident cell: the ray meets the surface there with all that is left of it.
    Hit {
        /// The interior cell (the image's original where the ray crossed a symmetry plane).
        cell: [isize; 3],
        /// In the walk's frame.
        normal: Option<[f64; 3]>,
        flip: Flip,
        /// Where the walk met it (beyond a symmetry plane: outside the domain).
        at: [isize; 3],
    },
    /// A thin interface cell (α′ < 1/2, facing normal, within ΔL/2 of the ray, and no cell
    /// with half metal or more right behind it along the ray): it intercepts part of the ray
    /// (Eq. 12 along the reflected ray) and the walk goes on behind it.
    Thin {
        cell: [isize; 3],
        normal: Option<[f64; 3]>,
        alpha: f64,
        flip: Flip,
        at: [isize; 3],
    },
    Escaped,
    Capped,
}

/// A reflected ray's cell-by-cell traversal (Amanatides & Woo), resumable after a thin cell.
#[derive(Clone, Copy)]
struct Walk {
    /// The cell the ray left (its centre is on the ray).
    start: [isize; 3],
    d: [f64; 3],
    /// Current cell, unwrapped.
    cell: [isize; 3],
    step: [isize; 3],
    t_max: [f64; 3],
    t_delta: [f64; 3],
    /// The last cell with half metal or more and a normal not facing the ray that the ray
    /// crossed (the fallback incidence): (cell, normal in the walk's frame, flip, where met).
    last: Option<([isize; 3], [f64; 3], Flip, [isize; 3])>,
    /// A qualifying cell below half metal, held while the next LOOK_AHEAD cells are looked at.
    pending: Option<Held>,
}

/// A candidate incident cell with α′ < 1/2 (see [`Walk::pending`]).
#[derive(Clone, Copy)]
struct Held {
    cell: [isize; 3],
    /// In the walk's frame.
    normal: Option<[f64; 3]>,
    alpha: f64,
    flip: Flip,
    at: [isize; 3],
    /// Cells along the ray still to look at.
    left: usize,
    /// The traversal right behind it (current cell, t_max), where the walk resumes when the
    /// held cell turns out thin.
    resume: ([isize; 3], [f64; 3]),
}

/// One piece of a ray waiting for its incidence: (cell, direction, power W, normal, bounces).
type Piece = ([isize; 3], [f64; 3], f64, Option<[f64; 3]>, usize);

impl<'a> Tracer<'a> {
    fn new(grid: &'a Grid, metal: &'a [f64], optics: &RayOptics) -> Self {
        let [nx, ny, nz] = grid.n;
        let s = grid.stride();
        Tracer {
            grid,
            metal,
            optics: *optics,
            n: [nx as isize, ny as isize, nz as isize],
            stride: [s[0] as isize, s[1] as isize, s[2] as isize],
            cuboid_cells: CUBOID_LENGTH / grid.cell,
            max_march: 3.0 * (nx + ny + nz) as f64,
            gamma_h: optics.attenuation * grid.cell,
        }
    }
}

impl Tracer<'_> {
    #[inline]
    fn index(&self, c: [isize; 3]) -> usize {
        self.grid.idx(c[0] as usize, c[1] as usize, c[2] as usize)
    }

    #[inline]
    fn alpha(&self, m: usize) -> f64 {
        self.metal[m].clamp(0.0, 1.0)
    }

    /// Youngs' weighted gradient of α′_1 at interior cell `c` (unit, into the metal),
    /// `None` where |∇α′_1| ≈ 0.
    fn youngs(&self, c: [isize; 3]) -> Option<[f64; 3]> {
        let m = self.index(c) as isize;
        let [sx, sy, sz] = self.stride;
        let a = |o: isize| self.metal[(m + o) as usize].clamp(0.0, 1.0);
        const W: [f64; 3] = [1.0, 2.0, 1.0];
        let mut g = [0.0; 3];
        for p in -1..=1isize {
            for q in -1..=1isize {
                let w = W[(p + 1) as usize] * W[(q + 1) as usize];
                g[0] += w * (a(sx + p * sy + q * sz) - a(-sx + p * sy + q * sz));
                g[1] += w * (a(sy + p * sx + q * sz) - a(-sy + p * sx + q * sz));
                g[2] += w * (a(sz + p * sx + q * sy) - a(-sz + p * sx + q * sy));
            }
        }
        let norm = dot(g, g).sqrt();
        // the weights sum to 16: a jump of 1e-6 across the cell is "no gradient"
        if norm > 16e-6 && norm.is_finite() {
            Some([g[0] / norm, g[1] / norm, g[2] / norm])
        } else {
            None
        }
    }

    /// Whether cell `c` (α′ < 1/2) is metal debris: no cell of its 3×3×3 neighbourhood
    /// holds half metal or more, so it belongs to no interface the grid resolves. Such a
    /// cell intercepts a reflected ray only over its metal's small cross-section; taken as
    /// an incident cell it would receive the whole ray into its small heat capacity (in the
    /// keyhole of case VI, 50 times the heating per metal volume of the melt surface and
    /// temperatures above 20 000 K), so a reflected ray passes it by.
    fn is_debris(&self, c: [isize; 3]) -> bool {
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if self.alpha_clamped([c[0] + dx, c[1] + dy, c[2] + dz]) >= 0.5 {
                        return false;
                    }
                }
            }
        }
        true
    }

    /// α′_1 of cell `c`, wrapped on periodic axes, mirrored at symmetry faces and clamped to
    /// the domain on the others (zero gradient across the boundary).
    #[inline]
    fn alpha_clamped(&self, mut c: [isize; 3]) -> f64 {
        for a in 0..3 {
            if c[a] < 0 || c[a] >= self.n[a] {
                c[a] = match self.fold_axis(a, c[a]) {
                    Some((v, _)) => v,
                    None => c[a].clamp(0, self.n[a] - 1),
                };
            }
        }
        self.alpha(self.index(c))
    }

    /// Unit normal into the metal at interior cell `c` (Eq. 7): n = ∇α′_1/|∇α′_1| estimated
    /// by height functions — for each axis d along which α′ changes (Youngs' gradient sets the
    /// side), the metal in columns of 7 cells along d gives the slopes of the surface from
    /// centred differences of the four neighbouring columns; the axis whose normal is closest to
    /// it wins (slopes ≤ 1, where heights are exact for a plane). `None` where |∇α′_1| ≈ 0.
    fn normal(&self, c: [isize; 3]) -> Option<[f64; 3]> {
        let g = self.youngs(c)?;
        // the 3 × 3 × 7 stencils stay inside the domain: read without wrapping or clamping
        let inside = (0..3).all(|a| c[a] >= 3 && c[a] + 3 < self.n[a]);
        let m = self.index(c) as isize;
        let mut best: Option<([f64; 3], f64)> = None;
        for d in 0..3 {
            if g[d].abs() < 1e-3 {
                continue;
            }
            let (e1, e2) = ((d + 1) % 3, (d + 2) % 3);
            // the metal in a column of 7 cells along d through (e1, e2) offsets (a, b)
            let column = |a: isize, b: isize| -> f64 {
                let mut sum = 0.0;
                if inside {
                    let base = m + a * self.stride[e1] + b * self.stride[e2];
                    for t in -3..=3isize {
                        sum += self.metal[(base + t * self.stride[d]) as usize].clamp(0.0, 1.0);
                    }
                } else {
                    let mut q = c;
                    q[e1] += a;
                    q[e2] += b;
                    for t in -3..=3isize {
                        let mut r = q;
                        r[d] += t;
                        sum += self.alpha_clamped(r);
                    }
                }
                sum
            };
            let (xp, xm, yp, ym) = (column(1, 0), column(-1, 0), column(0, 1), column(0, -1));
            let mut n = [0.0; 3];
            n[e1] = 0.5 * (xp - xm);
            n[e2] = 0.5 * (yp - ym);
            n[d] = g[d].signum();
            let n = normalized(n);
            if best.is_none_or(|b| n[d].abs() > b.1) {
                best = Some((n, n[d].abs()));
            }
        }
        Some(best.map_or(g, |b| b.0))
    }

    /// The interior index along axis `a` of position `v`: wrapped on a periodic axis,
    /// reflected at symmetry faces (with whether it is a mirror image); `None` once it is
    /// beyond any other face.
    #[inline]
    fn fold_axis(&self, a: usize, mut v: isize) -> Option<(isize, bool)> {
        let n = self.n[a];
        if self.grid.periodic[a] {
            return Some((v.rem_euclid(n), false));
        }
        let mut flip = false;
        loop {
            if v < 0 {
                if !self.optics.symmetry[a][0] {
                    return None;
                }
                v = -1 - v;
            } else if v >= n {
                if !self.optics.symmetry[a][1] {
                    return None;
                }
                v = 2 * n - 1 - v;
            } else {
                return Some((v, flip));
            }
            flip = !flip;
        }
    }

    /// The interior cell that cell `c` of a walk reads, and which axes it is mirrored on;
    /// `None` once the walk has left the domain.
    #[inline]
    fn fold(&self, mut c: [isize; 3]) -> Option<([isize; 3], Flip)> {
        let mut flip = [false; 3];
        for a in 0..3 {
            if c[a] < 0 || c[a] >= self.n[a] {
                (c[a], flip[a]) = self.fold_axis(a, c[a])?;
            }
        }
        Some((c, flip))
    }

    /// Starts the walk of the reflected ray from the centre of cell `start` along `d` (unit).
    fn walk(&self, start: [isize; 3], d: [f64; 3]) -> Walk {
        let mut w =
            Walk { start, d, cell: start, step: [0; 3], t_max: [f64::INFINITY; 3], t_delta: [f64::INFINITY; 3], last: None, pending: None };
        for a in 0..3 {
            if d[a] > 1e-12 {
                w.step[a] = 1;
                w.t_delta[a] = 1.0 / d[a];
                w.t_max[a] = 0.5 * w.t_delta[a];
            } else if d[a] < -1e-12 {
                w.step[a] = -1;
                w.t_delta[a] = -1.0 / d[a];
                w.t_max[a] = 0.5 * w.t_delta[a];
            }
        }
        w
    }

    /// Walks the reflected ray on to its next incident cell (step 2): the first cell with
    /// metal whose normal faces the ray within ΔL/2 of it, or a thin cell on the way. After
    /// a thin cell the walk resumes right behind it.
    fn next_incidence(&self, w: &mut Walk) -> March {
        let d = w.d;
        loop {
            let a = if w.t_max[0] <= w.t_max[1] && w.t_max[0] <= w.t_max[2] {
                0
            } else if w.t_max[1] <= w.t_max[2] {
                1
            } else {
                2
            };
            let next = if w.t_max[a] <= self.max_march {
                w.cell[a] += w.step[a];
                w.t_max[a] += w.t_delta[a];
                self.fold(w.cell).ok_or(March::Escaped)
            } else {
                Err(March::Capped)
            };
            let (c, flip) = match next {
                Ok(c) => c,
                // a held thin cell is met before the ray leaves; the walk comes back here
                Err(end) => {
                    return match w.pending.take() {
                        Some(held) => {
                            (w.cell, w.t_max) = held.resume;
                            March::Thin { cell: held.cell, normal: held.normal, alpha: held.alpha, flip: held.flip, at: held.at }
                        }
                        None => end,
                    };
                }
            };
            let alpha = self.alpha(self.index(c));
            if let Some(held) = w.pending {
                // a candidate below half metal was met: a cell with half metal or more right
                // behind it along the ray takes the ray instead — the surface the ray meets,
                // with its own normal where that faces the ray and the candidate's otherwise
                // (the metal is there either way; the candidate's heat capacity is not)
                if alpha >= 0.5 {
                    w.pending = None;
                    let normal = self.normal(c).map(|n| mirrored(n, flip)).filter(|n| dot(d, *n) > 0.0).or(held.normal);
                    return March::Hit { cell: c, normal, flip, at: w.cell };
                }
                // nothing substantive behind it: the candidate takes only its share, and the
                // walk goes on right behind it
                if held.left <= 1 {
                    // nothing substantive behind it: a thin interface the ray crosses
                    w.pending = None;
                    (w.cell, w.t_max) = held.resume;
                    return March::Thin { cell: held.cell, normal: held.normal, alpha: held.alpha, flip: held.flip, at: held.at };
                }
                w.pending = Some(Held { left: held.left - 1, ..held });
                continue;
            }
            if alpha <= METAL_MIN {
                continue;
            }
            if alpha < 0.5 && self.is_debris(c) {
                // metal debris the grid does not resolve: the ray passes it by
                continue;
            }
            let off = [(w.cell[0] - w.start[0]) as f64, (w.cell[1] - w.start[1]) as f64, (w.cell[2] - w.start[2]) as f64];
            let s = dot(off, d);
            let d_r2 = (dot(off, off) - s * s).max(0.0);
            if d_r2 >= 0.25 && alpha < 0.5 {
                // cannot be the next incident cell
                continue;
            }
            // in the walk's frame (reflected back where the cell is a mirror image)
            let normal = self.normal(c).map(|n| mirrored(n, flip));
            match normal {
                Some(n) if dot(d, n) > 0.0 && alpha < 0.5 => {
                    w.pending = Some(Held { cell: c, normal, alpha, flip, at: w.cell, left: LOOK_AHEAD, resume: (w.cell, w.t_max) })
                }
                Some(n) if dot(d, n) > 0.0 => return March::Hit { cell: c, normal, flip, at: w.cell },
                // a substantive cell whose normal does not face the ray: the fallback below
                Some(n) if alpha >= 0.5 => w.last = Some((c, n, flip, w.cell)),
                Some(_) => {}
                // inside the metal without having met a cell that qualifies (a grazing ray
                // through noisy normals): it meets the surface at the last cell with half metal
                // or more it crossed, or here at normal incidence if it crossed none
                None if alpha >= 0.5 => {
                    return match w.last {
                        Some((lc, ln, lf, la)) => March::Hit { cell: lc, normal: Some(ln), flip: lf, at: la },
                        None => March::Hit { cell: c, normal: None, flip, at: w.cell },
                    };
                }
                None => {}
            }
        }
    }

    /// Marches the reflected ray from the centre of cell `start` along `d` (unit) to its next
    /// incident cell with all of its power, passing thin cells by (for tests of the walk).
    #[cfg(test)]
    fn march(&self, start: [isize; 3], d: [f64; 3]) -> March {
        let mut w = self.walk(start, d);
        loop {
            match self.next_incidence(&mut w) {
                March::Thin { .. } => continue,
                m => return m,
            }
        }
    }

    /// Deposits `q_t` (W) along the refracted ray from the centre of cell `start` in
    /// direction `v` (step 4, Eq. 15 with C_r), appending (memory index, W) to `out`.
    fn penetrate(&self, start: [isize; 3], v: [f64; 3], q_t: f64, scratch: &mut Scratch, out: &mut Vec<(usize, f64)>) {
        if q_t <= 0.0 {
            return;
        }
        let len = self.cuboid_cells;
        let k_t = {
            let s = v[0].abs() + v[1].abs() + v[2].abs();
            s * s
        };
        let mut lo = [0isize; 3];
        let mut hi = [0isize; 3];
        for a in 0..3 {
            let e = len * v[a];
            lo[a] = start[a] + (e.min(0.0) - 1.0).floor() as isize;
            hi[a] = start[a] + (e.max(0.0) + 1.0).ceil() as isize;
            if !self.grid.periodic[a] {
                if !self.optics.symmetry[a][0] {
                    lo[a] = lo[a].max(0);
                }
                if !self.optics.symmetry[a][1] {
                    hi[a] = hi[a].min(self.n[a] - 1);
                }
            }
        }
        let cells = &mut scratch.cuboid;
        cells.clear();
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let w = [(x - start[0]) as f64, (y - start[1]) as f64, (z - start[2]) as f64];
                    let l_p = dot(w, v);
                    if l_p < -1e-9 || l_p > len + 1e-9 {
                        continue;
                    }
                    let d_v2 = dot(w, w) - l_p * l_p;
                    if d_v2 >= 1.0 - 1e-12 {
                        continue;
                    }
                    let c_e = overlap(d_v2.max(0.0).sqrt(), k_t);
                    if c_e <= 0.0 {
                        continue;
                    }
                    // beyond a symmetry plane: the image's original takes the deposit
                    let Some((c, _)) = self.fold([x, y, z]) else { continue };
                    let m = self.index(c);
                    cells.push((l_p, m, c_e, self.alpha(m)));
                }
            }
        }
        cells.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        // Eq. 15: weights; l_0 sums the gas of the cells strictly closer along the ray.
        let (mut l0, mut pending, mut total) = (0.0, 0.0, 0.0);
        let mut group_l = f64::NEG_INFINITY;
        for cell in cells.iter_mut() {
            let (l_p, _, c_e, alpha) = *cell;
            if l_p > group_l + 1e-9 {
                l0 += pending;
                pending = 0.0;
                group_l = l_p;
            }
            pending += c_e * (1.0 - alpha);
            let depth = (l_p - l0).max(0.0);
            let w = if alpha > 0.0 { c_e * ((-self.gamma_h * depth).exp() - (-self.gamma_h * (depth + alpha)).exp()) } else { 0.0 };
            cell.2 = w;
            total += w;
        }
        if total > 0.0 && total.is_finite() {
            let c_r = q_t / total;
            for &(_, m, w, _) in cells.iter() {
                if w > 0.0 {
                    out.push((m, c_r * w));
                }
            }
        } else {
            out.push((self.index(start), q_t));
        }
    }

    /// Traces one ray of power `p0` (W) entering cell `start` along `v0` (steps 2–5), until
    /// what is reflected falls below `laser.reflection_threshold` of its first power (step 5).
    /// A ray launched with less than that share of `p_column` (W), the power of the beam's
    /// column it was launched in (Eq. 12 splits a column's power among its cells: `p0` ≤
    /// `p_column`), is held to the column's threshold instead: it is not followed beyond its
    /// first incidence. Such rays are launched in the gas's metal mist (α′ of 10⁻⁶ to 10⁻²
    /// over the metal); in the 5 µm keyhole of case VI they carried 0.15 % of the beam's power
    /// and made 87 % of the incidences. Returns (escaped, residual) power; deposits go to `out`.
    ///
    /// A reflected ray that crosses thin cells (March::Thin) is split as Eq. 12 splits the
    /// beam over a column: the k-th thin cell intercepts max(α′_k − max_{j<k} α′_j, 0) of the
    /// reflected power, and the surface the ray then meets takes what is left, 1 − max_j α′_j.
    /// Every piece is followed like a ray of its own (to the same threshold).
    #[allow(clippy::too_many_arguments)]
    fn trace_ray(
        &self,
        start: [isize; 3],
        v0: [f64; 3],
        p0: f64,
        p_column: f64,
        stats: &mut RayStats,
        scratch: &mut Scratch,
        out: &mut Vec<(usize, f64)>,
        mut segments: Option<&mut Vec<Segment>>,
    ) -> (f64, f64) {
        let h = self.grid.cell;
        let threshold = self.optics.threshold * if p0 >= self.optics.threshold * p_column { p0 } else { p_column };
        let center = |c: [isize; 3]| [0, 1, 2].map(|a| self.grid.origin[a] + (c[a] as f64 + 0.5) * h);
        let (mut escaped, mut residual) = (0.0, 0.0);
        let mut pieces = std::mem::take(&mut scratch.pieces);
        pieces.clear();
        pieces.push((start, v0, p0, self.normal(start), 0));
        let mut launched = 1usize;
        while let Some((cell, v, p, normal, bounces)) = pieces.pop() {
            if bounces >= MAX_BOUNCES {
                stats.capped += 1;
                residual += p;
                continue;
            }
            stats.hits += 1;
            // Eq. 7, oriented along the ray so that cos θ = |n · v_I| ≥ 0
            let n = match normal {
                Some(n) if dot(n, v) >= 0.0 => n,
                Some(n) => [-n[0], -n[1], -n[2]],
                None => {
                    stats.degenerate += 1;
                    v
                }
            };
            let cos_theta = dot(n, v).clamp(0.0, 1.0);
            // Eqs. 13–14
            let q_t = fresnel_absorptivity(cos_theta, self.optics.epsilon) * p;
            let q_r = p - q_t;
            // Eqs. 9–10 and step 4
            let v_t = refracted(v, n, cos_theta, self.optics.refractive_index);
            self.penetrate(cell, v_t, q_t, scratch, out);
            // Eq. 8
            let v_r = normalized([v[0] - 2.0 * cos_theta * n[0], v[1] - 2.0 * cos_theta * n[1], v[2] - 2.0 * cos_theta * n[2]]);
            if !(q_r >= threshold) {
                residual += q_r.max(0.0);
                continue;
            }
            let mut walk = self.walk(cell, v_r);
            // the largest α′ of the thin cells crossed so far (Eq. 12's max over the cells above)
            let mut intercepted: f64 = 0.0;
            loop {
                let m = self.next_incidence(&mut walk);
                let (to, power) = match m {
                    March::Thin { at, alpha, .. } => (Some(at), q_r * (alpha - intercepted).max(0.0)),
                    March::Hit { at, .. } => (Some(at), q_r * (1.0 - intercepted)),
                    March::Escaped | March::Capped => (None, q_r * (1.0 - intercepted)),
                };
                if let Some(seg) = segments.as_deref_mut().filter(|_| power > 0.0) {
                    // drawn where the walk went (beyond a symmetry plane: in the mirror image)
                    let from = center(cell);
                    let to = to.map_or_else(|| self.exit_point(from, v_r), center);
                    seg.push(Segment { from, to, power });
                }
                match m {
                    // the next piece starts in the cell's own frame: direction and normal
                    // reflected back where the walk met it as a mirror image
                    March::Thin { cell: c, normal: nj, alpha, flip, .. } => {
                        if power <= 0.0 {
                            continue;
                        }
                        intercepted = alpha;
                        if launched >= MAX_PIECES {
                            stats.capped += 1;
                            residual += power;
                            continue;
                        }
                        stats.split += 1;
                        launched += 1;
                        pieces.push((c, mirrored(v_r, flip), power, nj.map(|n| mirrored(n, flip)), bounces + 1));
                    }
                    March::Hit { cell: c, normal: nj, flip, .. } => {
                        pieces.push((c, mirrored(v_r, flip), power, nj.map(|n| mirrored(n, flip)), bounces + 1));
                        launched += 1;
                        break;
                    }
                    March::Escaped => {
                        escaped += power;
                        break;
                    }
                    March::Capped => {
                        stats.capped += 1;
                        residual += power;
                        break;
                    }
                }
            }
        }
        scratch.pieces = pieces;
        (escaped, residual)
    }

    /// Where a ray from `from` (m) along `v` leaves the domain box (for rays_NNNN.vtp), or
    /// the box with its mirror images beyond symmetry faces (a ray escapes through the far
    /// side of the image).
    fn exit_point(&self, from: [f64; 3], v: [f64; 3]) -> [f64; 3] {
        let l = 2.0 * self.grid.cell * (self.n[0] + self.n[1] + self.n[2]) as f64;
        let mut b = self.grid.bounds();
        let mut t = l;
        for a in 0..3 {
            let size = b[a][1] - b[a][0];
            match self.optics.symmetry[a] {
                [true, true] => continue, // mirrors on both sides: it leaves along the others
                [true, false] => b[a][0] -= size,
                [false, true] => b[a][1] += size,
                [false, false] => {}
            }
            if v[a] > 0.0 {
                t = t.min((b[a][1] - from[a]) / v[a]);
            } else if v[a] < 0.0 {
                t = t.min((b[a][0] - from[a]) / v[a]);
            }
        }
        [from[0] + t * v[0], from[1] + t * v[1], from[2] + t * v[2]]
    }
}

/// Traces the beam (steps 1–5 of §2.3): writes the absorbed heat `heat` (W/m³; zeroed
/// first) from the metal's overall volume fraction `metal` (halos filled), and returns the
/// power account, with incident = absorbed + escaped + residual. The incident power is the
/// beam as discretised on the columns: Σ f_L q_I0 ΔL³ over the launched rays plus the
/// power of the columns' unintercepted part (1 − max α′, which escapes through the bottom).
/// `segments`, if given, receives the reflected ray segments (for rays_NNNN.vtp).
pub fn trace(
    grid: &Grid,
    beam: &Beam,
    optics: &RayOptics,
    state: &BeamState,
    metal: &[f64],
    heat: &mut [f64],
    segments: Option<&mut Vec<Segment>>,
) -> (LaserPower, RayStats) {
    heat.par_iter_mut().for_each(|q| *q = 0.0);
    if state.power <= 0.0 {
        return (LaserPower::default(), RayStats::default());
    }
    let h = grid.cell;
    let nz = grid.n[2];
    let fp = Footprint::new(grid, beam, state);
    let tracer = Tracer::new(grid, metal, optics);
    let columns: Vec<(usize, usize)> = (fp.j[0]..fp.j[1]).flat_map(|j| (fp.i[0]..fp.i[1]).map(move |i| (i, j))).collect();
    let bottom = grid.origin[2];
    let run_column = |scratch: &mut Scratch, (i, j): (usize, usize), mut segs: Option<&mut Vec<Segment>>| {
        let mut out = Vec::new();
        let mut stats = RayStats::default();
        let (mut incident, mut escaped, mut residual) = (0.0, 0.0, 0.0);
        let mut above_max: f64 = 0.0;
        for k in (0..nz).rev() {
            let a = metal[grid.idx(i, j, k)].clamp(0.0, 1.0);
            // a trace of metal (α′ ≤ METAL_MIN, the mist the schemes leave in the gas) is
            // transparent: the beam passes on to the metal below, as a reflected ray does
            if a <= METAL_MIN {
                continue;
            }
            let f_l = (a - above_max).max(0.0);
            if f_l > 0.0 {
                let z = grid.origin[2] + (k as f64 + 0.5) * h;
                // Eq. 12: q_I = f_L q_I0, here as power (W) = q_I ΔL³
                let p_column = state.power * fp.share(grid, i, j, beam.radius_at(z));
                let p = f_l * p_column;
                if p > 0.0 {
                    stats.rays += 1;
                    incident += p;
                    if let Some(seg) = segs.as_deref_mut() {
                        let to = grid.center(i, j, k);
                        seg.push(Segment { from: [to[0], to[1], grid.origin[2] + nz as f64 * h], to, power: p });
                    }
                    let (e, r) = tracer.trace_ray(
                        [i as isize, j as isize, k as isize],
                        [0.0, 0.0, -1.0],
                        p,
                        p_column,
                        &mut stats,
                        scratch,
                        &mut out,
                        segs.as_deref_mut(),
                    );
                    escaped += e;
                    residual += r;
                }
            }
            above_max = above_max.max(a);
            if above_max >= 1.0 {
                break;
            }
        }
        if above_max < 1.0 {
            let through = (1.0 - above_max) * state.power * fp.share(grid, i, j, beam.radius_at(bottom));
            incident += through;
            escaped += through;
        }
        (out, stats, [incident, escaped, residual])
    };
    let results: Vec<_> = match segments {
        Some(segs) => {
            let mut scratch = Scratch::default();
            columns.iter().map(|&c| run_column(&mut scratch, c, Some(&mut *segs))).collect()
        }
        None => columns.par_iter().map_init(Scratch::default, |s, &c| run_column(s, c, None)).collect(),
    };
    // Eq. 16, summed in column order (deterministic for any thread count).
    let inv_vol = 1.0 / grid.cell_volume();
    let mut power = LaserPower::default();
    let mut stats = RayStats::default();
    for (out, st, [inc, esc, res]) in &results {
        for &(m, q) in out {
            heat[m] += q * inv_vol;
            power.absorbed += q;
        }
        power.incident += inc;
        power.escaped += esc;
        power.residual += res;
        stats.rays += st.rays;
        stats.hits += st.hits;
        stats.capped += st.capped;
        stats.degenerate += st.degenerate;
        stats.split += st.split;
    }
    (power, stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laser::SurfaceAbsorption;

    fn optics() -> RayOptics {
        RayOptics { epsilon: 0.2, refractive_index: 3.47, attenuation: 1.92e5, threshold: 0.01, symmetry: [[false; 2]; 3] }
    }

    fn beam(r: f64, focus: f64) -> Beam {
        Beam { radius: r, wavelength: 1.07e-6, focus_z: focus, absorption: SurfaceAbsorption::RayTracing(optics()) }
    }

    #[test]
    fn refraction_and_overlap_special_cases() {
        // flat plate: n = (0, 0, −1), v = (0, 0, −1) → v_T = (0, 0, −1)
        let t = refracted([0.0, 0.0, -1.0], [0.0, 0.0, -1.0], 1.0, 3.47);
        assert!((t[2] + 1.0).abs() < 1e-15 && t[0].abs() < 1e-15);
        // Snell: sin θ_T = sin θ / e
        let th = 60f64.to_radians();
        let n = [th.sin(), 0.0, -th.cos()];
        let t = refracted([0.0, 0.0, -1.0], n, th.cos(), 2.0);
        let cos_t = dot(t, n);
        assert!(((1.0 - cos_t * cos_t).sqrt() - th.sin() / 2.0).abs() < 1e-12);
        // C_e: 1 at the axis, 1/2 at ΔL/2, 0 at ΔL, for every k_T
        for k in [1.0, 2.0, 3.0] {
            assert_eq!(overlap(0.0, k), 1.0);
            assert!((overlap(0.5, k) - 0.5).abs() < 1e-15);
            assert_eq!(overlap(1.0, k), 0.0);
        }
    }

    fn plate(n: [usize; 3], h: f64, top: usize, partial: f64) -> (Grid, Vec<f64>) {
        let g = Grid::new(n, h, [0.0; 3], [false; 3], 2);
        let mut a = g.zeros();
        for k in 0..=top {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    a[g.idx(i, j, k)] = if k < top { 1.0 } else { partial };
                }
            }
        }
        g.fill_zero_gradient_halos(&mut a);
        (g, a)
    }

    #[test]
    fn flat_plate_fresnel_and_beer_lambert() {
        let h = 5e-6;
        let (g, a) = plate([40, 40, 20], h, 10, 0.0);
        let b = beam(30e-6, 50e-6);
        let st = BeamState { position: [100e-6, 100e-6], power: 100.0, velocity: [0.0; 2] };
        let mut q = g.zeros();
        let (p, s) = trace(&g, &b, &optics(), &st, &a, &mut q, None);
        let want = fresnel_absorptivity(1.0, 0.2);
        assert!((p.absorbed / p.incident - want).abs() < 1e-12, "{p:?}");
        assert!((p.incident - p.absorbed - p.escaped - p.residual).abs() < 1e-12 * p.incident);
        assert_eq!(s.degenerate, 0);
        // Beer–Lambert along the column below the surface cell (k = 9)
        let ratio = q[g.idx(20, 20, 8)] / q[g.idx(20, 20, 9)];
        assert!((ratio - (-1.92e5 * h).exp()).abs() < 1e-12, "{ratio}");
        assert_eq!(q[g.idx(20, 20, 10)], 0.0);
    }

    /// A reflected ray passes metal debris (cells below half metal with no neighbour at half
    /// or more) and meets the surface beyond it; a cell of the same fraction next to the
    /// surface belongs to it, and the ray takes the surface's substantive cell behind it.
    #[test]
    fn reflected_rays_pass_debris_by() {
        let h = 5e-6;
        // metal k ≤ 2, and a two-cell crumb (α 0.05 over 0.2) on the axis well above it
        let (g, mut a) = plate([11, 11, 12], h, 3, 0.0);
        a[g.idx(5, 5, 7)] = 0.05;
        a[g.idx(5, 5, 6)] = 0.2;
        g.fill_zero_gradient_halos(&mut a);
        let tracer = Tracer::new(&g, &a, &optics());
        let down = [0.0, 0.0, -1.0];
        assert!(tracer.is_debris([5, 5, 7]) && tracer.is_debris([5, 5, 6]));
        match tracer.march([5, 5, 10], down) {
            March::Hit { cell, .. } => assert_eq!(cell, [5, 5, 2], "the ray stopped at the debris"),
            _ => panic!("the ray missed the plate"),
        }
        // the same fractions resting on the surface belong to it
        let (g2, mut b) = plate([11, 11, 12], h, 3, 0.0);
        b[g2.idx(5, 5, 4)] = 0.05;
        b[g2.idx(5, 5, 3)] = 0.2;
        g2.fill_zero_gradient_halos(&mut b);
        let on_surface = Tracer { grid: &g2, metal: &b, ..tracer };
        assert!(!on_surface.is_debris([5, 5, 3]));
        // and the ray meets that interface at its substantive cell, the plate's top (k = 2),
        // not at the thin outer cell (α′ = 0.2) in front of it
        match on_surface.march([5, 5, 10], down) {
            March::Hit { cell, .. } => assert_eq!(cell, [5, 5, 2]),
            _ => panic!("the ray missed the plate"),
        }
    }

    /// A reflected ray crossing a thin cell (α′ = 0.2, beside a blob with more than half metal,
    /// so not debris, and nothing substantive behind it along the ray) leaves 0.2 of itself
    /// there (Eq. 12 along the ray) and goes on with the rest; the whole ray used to end in
    /// the thin cell, whose small heat capacity then ran to 1e5 K in the 3D keyhole.
    #[test]
    fn thin_cells_intercept_their_share_of_a_reflected_ray() {
        let h = 5e-6;
        // plate k ≤ 2; the thin cell on the axis at k = 6, the blob diagonally above it
        let (g, mut a) = plate([11, 11, 14], h, 3, 0.0);
        a[g.idx(5, 5, 6)] = 0.2;
        a[g.idx(6, 5, 7)] = 0.6;
        g.fill_zero_gradient_halos(&mut a);
        let tracer = Tracer::new(&g, &a, &optics());
        let up = [0.0, 0.0, 1.0];
        assert!(!tracer.is_debris([5, 5, 6]));
        let mut w = tracer.walk([5, 5, 2], up);
        match tracer.next_incidence(&mut w) {
            March::Thin { cell, alpha, .. } => assert_eq!((cell, alpha), ([5, 5, 6], 0.2)),
            _ => panic!("the ray did not meet the thin cell"),
        }
        assert!(matches!(tracer.next_incidence(&mut w), March::Escaped), "nothing else is on the way up");
        // the whole trace: normal incidence on the plate, the reflection goes straight up
        let (mut stats, mut scratch, mut out) = (RayStats::default(), Scratch::default(), Vec::new());
        let p0 = 1.0;
        let (escaped, residual) = tracer.trace_ray([5, 5, 2], [0.0, 0.0, -1.0], p0, p0, &mut stats, &mut scratch, &mut out, None);
        let absorbed: f64 = out.iter().map(|&(_, q)| q).sum();
        let direct = fresnel_absorptivity(1.0, 0.2) * p0;
        let q_r = p0 - direct;
        assert_eq!(stats.split, 1);
        assert!((absorbed + escaped + residual - p0).abs() < 1e-12);
        // 0.8 of the reflection escapes past the thin cell; the piece it keeps is 0.2 of it
        assert!(escaped >= 0.8 * q_r - 1e-12 && escaped <= q_r, "{escaped} of {q_r}");
        assert!(absorbed - direct <= 0.2 * q_r + 1e-12 && absorbed > direct, "{absorbed}");
    }

    /// A thin cell (α′ = 0.2) on a sheet whose cell (α′ = 0.6) has a normal that does not face
    /// the ray (the sheet's gradient points to the thin side): the ray meets the sheet cell,
    /// with the thin cell's normal — neither the thin cell (its heat capacity) nor the plate
    /// below (through the sheet).
    #[test]
    fn a_ray_meets_a_sheet_at_its_substantive_cell() {
        let h = 5e-6;
        let (g, mut a) = plate([11, 11, 14], h, 3, 0.0);
        for j in 0..11 {
            for i in 0..11 {
                a[g.idx(i, j, 7)] = 0.2;
                a[g.idx(i, j, 6)] = 0.6;
            }
        }
        g.fill_zero_gradient_halos(&mut a);
        let tracer = Tracer::new(&g, &a, &optics());
        let down = [0.0, 0.0, -1.0];
        assert!(tracer.normal([5, 5, 6]).is_some_and(|n| dot(n, down) < 0.0), "the sheet cell's normal faces up");
        match tracer.march([5, 5, 12], down) {
            March::Hit { cell, normal, .. } => {
                assert_eq!(cell, [5, 5, 6]);
                assert!(normal.is_some_and(|n| dot(n, down) > 0.9), "{normal:?}");
            }
            _ => panic!("the ray missed the sheet"),
        }
    }

    #[test]
    fn gas_inside_the_cuboid_does_not_attenuate() {
        // metal (k ≤ 9) with a gas layer at k = 7 and a half-filled layer at k = 5: on the axis
        // the metal depth l_p − l_0 skips the gas, so the heat below the gap continues the
        // Beer–Lambert fall-off of the metal above it (Eq. 15, l_0)
        let h = 2e-6;
        let (g, mut a) = plate([30, 30, 20], h, 10, 0.0);
        for j in 0..30 {
            for i in 0..30 {
                a[g.idx(i, j, 7)] = 0.0;
                a[g.idx(i, j, 5)] = 0.5;
            }
        }
        g.fill_zero_gradient_halos(&mut a);
        let b = beam(10e-6, 20e-6);
        let st = BeamState { position: [30e-6, 30e-6], power: 10.0, velocity: [0.0; 2] };
        let mut q = g.zeros();
        let (p, _) = trace(&g, &b, &optics(), &st, &a, &mut q, None);
        assert!((p.incident - p.absorbed - p.escaped - p.residual).abs() < 1e-12 * p.incident);
        let at = |k: usize| q[g.idx(15, 15, k)];
        let e = (-1.92e5 * h).exp();
        assert_eq!(at(7), 0.0);
        assert!((at(8) / at(9) - e).abs() < 1e-12);
        assert!((at(6) / at(8) - e).abs() < 1e-12, "{} vs {e}", at(6) / at(8));
        // the half-filled cell absorbs the slab of half a cell: (1 − e^{−γΔL/2}) of what reaches it
        let half = (1.0 - (-1.92e5 * 0.5 * h).exp()) / (1.0 - e);
        assert!((at(5) / at(6) - e * half).abs() < 1e-12, "{}", at(5) / at(6));
        // below it the metal depth has grown by half a cell only
        assert!((at(4) / at(5) - (-1.92e5 * 0.5 * h).exp() / half).abs() < 1e-12);
    }

    /// A tilted elliptic keyhole cut into a plate, symmetric about the plane y = 0, on a grid
    /// of `ny` cells across from `y0` (m): the metal's fractions with zero-gradient halos.
    fn tilted_keyhole(ny: usize, y0: f64) -> (Grid, Vec<f64>) {
        let h = 5e-6;
        let n = [32, ny, 36];
        let g = Grid::new(n, h, [0.0, y0, 0.0], [false; 3], 2);
        let mut a = g.zeros();
        let (c, semi, tilt) = ([80e-6, 0.0, 140e-6], [28e-6, 22e-6, 70e-6], 15f64.to_radians());
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let x = g.center(i, j, k);
                    let (dx, dy, dz) = (x[0] - c[0], x[1] - c[1], x[2] - c[2]);
                    // the ellipsoid's axes tilted about y: its front wall leans like a moving keyhole's
                    let (u, w) = (dx * tilt.cos() - dz * tilt.sin(), dx * tilt.sin() + dz * tilt.cos());
                    let r = ((u / semi[0]).powi(2) + (dy / semi[1]).powi(2) + (w / semi[2]).powi(2)).sqrt();
                    // distance from the wall, roughly, in cells
                    let outside_hole = ((r - 1.0) * semi[1] / h + 0.5).clamp(0.0, 1.0);
                    let below_top = ((140e-6 - x[2]) / h + 0.5).clamp(0.0, 1.0);
                    a[g.idx(i, j, k)] = outside_hole.min(below_top);
                }
            }
        }
        g.fill_zero_gradient_halos(&mut a);
        (g, a)
    }

    /// A beam ray launched with less than the threshold of its column's power is not
    /// followed beyond its first incidence (its reflection is residual); with its own first
    /// power as the reference it is followed on, as a ray of a whole column is.
    #[test]
    fn a_ray_below_its_columns_threshold_stops_at_its_first_incidence() {
        let (g, a) = tilted_keyhole(24, -60e-6);
        let tracer = Tracer::new(&g, &a, &optics());
        let (mut followed, mut held) = (0, 0);
        for i in 4..28 {
            // the column's first cell with metal, as the beam launches it
            let j = 12;
            let Some(k) = (0..36).rev().find(|&k| a[g.idx(i, j, k)] > METAL_MIN) else { continue };
            let start = [i as isize, j as isize, k as isize];
            let trace = |p0: f64, p_column: f64| {
                let (mut stats, mut scratch, mut out) = (RayStats::default(), Scratch::default(), Vec::new());
                let (escaped, residual) = tracer.trace_ray(start, [0.0, 0.0, -1.0], p0, p_column, &mut stats, &mut scratch, &mut out, None);
                let absorbed: f64 = out.iter().map(|&(_, q)| q).sum();
                assert!((absorbed + escaped + residual - p0).abs() < 1e-15, "column {i}: the power does not balance");
                (stats.hits, absorbed, residual)
            };
            let (hits_own, ..) = trace(0.005, 0.005);
            let (hits_column, absorbed, residual) = trace(0.005, 1.0);
            assert_eq!(hits_column, 1, "column {i}");
            assert!((absorbed + residual - 0.005).abs() < 1e-15, "column {i}: what is not absorbed is residual");
            if hits_own > 1 {
                followed += 1;
            }
            held += 1;
        }
        assert!(held > 10 && followed > 3, "{held} columns traced, {followed} with reflections met again");
    }

    /// A symmetry face is a mirror for rays and for the energy cuboid: half of a keyhole
    /// symmetric about y = 0, traced with the symmetry face y_min, receives the same heat
    /// as that half of the whole keyhole (to round-off) and half its power; the same half
    /// with y_min a plain face (rays escape there) does not.
    #[test]
    fn a_symmetry_face_traces_half_of_the_whole() {
        let h = 5e-6;
        let (full, a_full) = tilted_keyhole(32, -16.0 * h);
        let (half, a_half) = tilted_keyhole(16, 0.0);
        let b = beam(30e-6, 140e-6);
        let st = BeamState { position: [83e-6, 0.0], power: 200.0, velocity: [0.0; 2] };
        let mirror = RayOptics { symmetry: [[false; 2], [true, false], [false; 2]], ..optics() };
        let mut q_full = full.zeros();
        let (p_full, s_full) = trace(&full, &b, &optics(), &st, &a_full, &mut q_full, None);
        let mut q_half = half.zeros();
        let (p_half, s_half) = trace(&half, &b, &mirror, &st, &a_half, &mut q_half, None);
        let mut q_open = half.zeros();
        let (p_open, _) = trace(&half, &b, &optics(), &st, &a_half, &mut q_open, None);
        let q_max = q_full.iter().fold(0.0f64, |m, &q| m.max(q));
        let (mut worst, mut worst_open) = (0.0f64, 0.0f64);
        for k in 0..36 {
            for j in 0..16 {
                for i in 0..32 {
                    let whole = q_full[full.idx(i, j + 16, k)];
                    worst = worst.max((q_half[half.idx(i, j, k)] - whole).abs() / q_max);
                    worst_open = worst_open.max((q_open[half.idx(i, j, k)] - whole).abs() / q_max);
                }
            }
        }
        eprintln!(
            "whole {p_full:?} ({} hits), half {p_half:?} ({} hits), without the mirror {p_open:?}; worst heat difference {worst:.2e} (without {worst_open:.2e}) of the peak",
            s_full.hits, s_half.hits
        );
        assert!(p_full.absorbed / p_full.incident > 0.5, "the keyhole traps the beam: {p_full:?}");
        assert!(worst < 1e-9, "{worst}");
        for (x, y) in [(p_half.incident, p_full.incident), (p_half.absorbed, p_full.absorbed), (p_half.escaped, p_full.escaped)] {
            assert!((2.0 * x - y).abs() < 1e-9 * p_full.incident, "{p_half:?} against {p_full:?}");
        }
        assert!(worst_open > 1e-2 && p_open.escaped > 1.5 * p_half.escaped, "{worst_open}, {p_open:?}");
        // the drawn rays (rays_NNNN.vtp) go on into the mirror image and end inside it
        let mut segments = Vec::new();
        let mut q = half.zeros();
        trace(&half, &b, &mirror, &st, &a_half, &mut q, Some(&mut segments));
        let image = [[0.0, 160e-6], [-80e-6, 80e-6], [0.0, 180e-6]];
        let inside = |p: [f64; 3]| (0..3).all(|a| p[a] >= image[a][0] - 1e-12 && p[a] <= image[a][1] + 1e-12);
        assert!(segments.iter().all(|s| inside(s.from) && inside(s.to)));
        assert!(segments.iter().any(|s| s.to[1] < 0.0), "no ray drawn beyond the symmetry plane");
    }

    #[test]
    fn same_field_for_any_thread_count() {
        let h = 5e-6;
        let n = [30, 30, 30];
        let g = Grid::new(n, h, [0.0; 3], [false; 3], 2);
        let mut a = g.zeros();
        // a plate with a spherical dimple
        let c = [75e-6, 75e-6, 110e-6];
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let x = g.center(i, j, k);
                    let d = ((x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2) + (x[2] - c[2]).powi(2)).sqrt();
                    let inside_plate = x[2] < 100e-6;
                    let v = if inside_plate { ((d - 40e-6) / h + 0.5).clamp(0.0, 1.0) } else { 0.0 };
                    a[g.idx(i, j, k)] = v;
                }
            }
        }
        g.fill_zero_gradient_halos(&mut a);
        let b = beam(25e-6, 100e-6);
        let st = BeamState { position: [75e-6, 75e-6], power: 100.0, velocity: [0.0; 2] };
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut q = g.zeros();
                let (p, _) = trace(&g, &b, &optics(), &st, &a, &mut q, None);
                (q, p)
            })
        };
        let (q1, p1) = run(1);
        let (q3, p3) = run(3);
        assert!(q1.iter().zip(&q3).all(|(x, y)| x.to_bits() == y.to_bits()));
        assert_eq!(p1, p3);
        assert!((p1.incident - p1.absorbed - p1.escaped - p1.residual).abs() < 1e-9 * p1.incident);
        // concave: more than one bounce raises the absorptivity above a flat plate's
        assert!(p1.absorbed / p1.incident > fresnel_absorptivity(1.0, 0.2), "{p1:?}");
    }

    #[test]
    fn noise_uniform_and_periodic_fields_end_without_nan() {
        let h = 5e-6;
        let b = beam(20e-6, 50e-6);
        let st = BeamState { position: [50e-6, 50e-6], power: 100.0, velocity: [0.0; 2] };
        let check = |g: &Grid, a: &[f64]| {
            let mut q = g.zeros();
            let (p, s) = trace(g, &b, &optics(), &st, a, &mut q, None);
            assert!(q.iter().all(|x| x.is_finite() && *x >= 0.0));
            assert!(p.absorbed.is_finite() && p.escaped >= 0.0 && p.residual >= 0.0, "{p:?}");
            assert!((p.incident - p.absorbed - p.escaped - p.residual).abs() < 1e-9 * p.incident, "{p:?}");
            (p, s)
        };
        // random fractions (a xorshift stream): grazing rays and noisy normals everywhere
        let g = Grid::new([20, 20, 20], h, [0.0; 3], [false; 3], 2);
        let mut a = g.zeros();
        let mut x: u64 = 0x9E3779B97F4A7C15;
        for k in 0..20 {
            for j in 0..20 {
                for i in 0..20 {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    a[g.idx(i, j, k)] = if k < 15 { (x >> 11) as f64 / (1u64 << 53) as f64 } else { 0.0 };
                }
            }
        }
        g.fill_zero_gradient_halos(&mut a);
        let (p, s) = check(&g, &a);
        assert!(s.rays > 0 && p.absorbed > 0.0);
        // a uniform half-filled domain: no gradient anywhere (degenerate normals only)
        let mut u = g.filled(0.5);
        g.fill_zero_gradient_halos(&mut u);
        let (_, s) = check(&g, &u);
        assert!(s.degenerate > 0);
        // periodic in x and y, a plate with a steep groove: rays may circle the domain
        let gp = Grid::new([20, 20, 20], h, [0.0; 3], [true, true, false], 2);
        let mut w = gp.zeros();
        for k in 0..20 {
            for j in 0..20 {
                for i in 0..20 {
                    let groove = (i as f64 - 9.5).abs() < 3.0 && k > 4;
                    w[gp.idx(i, j, k)] = if k < 12 && !groove {
                        1.0
                    } else if k == 12 && !groove {
                        0.3
                    } else {
                        0.0
                    };
                }
            }
        }
        gp.fill_zero_gradient_halos(&mut w);
        check(&gp, &w);
        // beam off: nothing
        let mut q = g.zeros();
        let off = BeamState { power: 0.0, ..st };
        let (p, _) = trace(&g, &b, &optics(), &off, &a, &mut q, None);
        assert_eq!(p, LaserPower::default());
        assert!(q.iter().all(|&v| v == 0.0));
    }
}
