//! Uniform Cartesian grid of cubic cells, and the memory layout of every field.
//!
//! A [`Grid`] describes one block of the domain (the whole domain in a serial run, one
//! sub-domain under MPI): `n` interior cells per axis, a layer of `halo` ghost cells on
//! every side, the cell size and the position of the block in the global domain.
//!
//! Fields are plain `Vec<f64>` in structure-of-arrays form, one value per cell including
//! the halo, x fastest in memory:
//!
//! ```text
//!   index(i, j, k) = (i + g) + (j + g)·sy + (k + g)·sz,   sy = nx + 2g,  sz = sy·(ny + 2g)
//!
//!        k (z) ▲            halo (g cells)
//!              │   ┌───┬───┬───┬───┐
//!              │   │   │ h │ h │   │
//!              │   ├───┼───┼───┼───┤
//!              │   │ h │0,1│1,1│ h │   interior cells i = 0..nx, j = 0..ny, k = 0..nz
//!              │   ├───┼───┼───┼───┤   cell (i,j,k) spans [origin + i·Δ, origin + (i+1)·Δ]
//!              │   │ h │0,0│1,0│ h │
//!              │   └───┴───┴───┴───┘
//!              └────────────────────▶ i (x)
//! ```
//!
//! Face-centred quantities (fluxes, operator coefficients, later the staggered velocity)
//! use the same layout: the value stored at cell `(i, j, k)` belongs to the face on the
//! *low* side of that cell along the axis in question, so the face between cells `i − 1`
//! and `i` has index `index(i, j, k)` and the high boundary face of the block lives in the
//! first halo cell `i = nx`.
//!
//! Parallel loops run over z-planes ([`Grid::par_planes_mut`]); every reduction that must
//! be reproducible is summed plane by plane in a fixed order, so results do not depend on
//! the number of threads.

use rayon::prelude::*;

/// One of the three coordinate axes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Axis {
    X = 0,
    Y = 1,
    Z = 2,
}

impl Axis {
    pub const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];
}

/// One of the six faces of a box, in the order x_min, x_max, y_min, y_max, z_min, z_max.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Face {
    XMin = 0,
    XMax = 1,
    YMin = 2,
    YMax = 3,
    ZMin = 4,
    ZMax = 5,
}

impl Face {
    pub const ALL: [Face; 6] = [Face::XMin, Face::XMax, Face::YMin, Face::YMax, Face::ZMin, Face::ZMax];

    pub fn axis(self) -> Axis {
        Axis::ALL[self as usize / 2]
    }

    /// True for the high (`*_max`) face of an axis.
    pub fn is_high(self) -> bool {
        self as usize % 2 == 1
    }

    /// The case-file name of the face (`"x_min"` …).
    pub fn name(self) -> &'static str {
        ["x_min", "x_max", "y_min", "y_max", "z_min", "z_max"][self as usize]
    }
}

/// One block of a uniform grid of cubic cells with halo layers.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// Interior cells of this block along x, y, z.
    pub n: [usize; 3],
    /// Ghost-cell layers on each side.
    pub halo: usize,
    /// Edge length of the cubic cells, m.
    pub cell: f64,
    /// Coordinates of the low corner of the block's interior, m.
    pub origin: [f64; 3],
    /// Whether the block wraps around along each axis (periodic domain, single block).
    pub periodic: [bool; 3],
    stride: [usize; 3],
    len: usize,
}

impl Grid {
    /// A block of `n` cells of size `cell` (m) with its low corner at `origin` (m).
    pub fn new(n: [usize; 3], cell: f64, origin: [f64; 3], periodic: [bool; 3], halo: usize) -> Self {
        assert!(n.iter().all(|&m| m > 0), "a grid needs at least one cell per axis");
        let sy = n[0] + 2 * halo;
        let sz = sy * (n[1] + 2 * halo);
        let len = sz * (n[2] + 2 * halo);
        Grid { n, halo, cell, origin, periodic, stride: [1, sy, sz], len }
    }

    /// Length of a field on this grid, halo included.
    #[inline]
    pub fn len(&self) -> usize {
        self.len
    }

    /// A grid always has cells; provided for API symmetry with `len`.
    #[inline]
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Number of interior cells.
    #[inline]
    pub fn cells(&self) -> usize {
        self.n[0] * self.n[1] * self.n[2]
    }

    /// Index offsets of a unit step along x, y and z.
    #[inline]
    pub fn stride(&self) -> [usize; 3] {
        self.stride
    }

    /// Memory index of interior cell (i, j, k) (0-based interior indices).
    #[inline(always)]
    pub fn idx(&self, i: usize, j: usize, k: usize) -> usize {
        let g = self.halo;
        (i + g) + (j + g) * self.stride[1] + (k + g) * self.stride[2]
    }

    /// Memory index of cell (i, j, k) where indices may reach into the halo (−g ≤ i < n + g).
    #[inline(always)]
    pub fn idx_signed(&self, i: isize, j: isize, k: isize) -> usize {
        let g = self.halo as isize;
        ((i + g) + (j + g) * self.stride[1] as isize + (k + g) * self.stride[2] as isize) as usize
    }

    /// Interior position (i, j, k) of the memory index `c` of an interior cell.
    #[inline]
    pub fn position(&self, c: usize) -> [usize; 3] {
        let (s, g) = (self.stride, self.halo);
        [c % s[1] - g, (c % s[2]) / s[1] - g, c / s[2] - g]
    }

    /// Cell volume, m³.
    #[inline]
    pub fn cell_volume(&self) -> f64 {
        self.cell * self.cell * self.cell
    }

    /// Centre of interior cell (i, j, k), m.
    #[inline]
    pub fn center(&self, i: usize, j: usize, k: usize) -> [f64; 3] {
        [
            self.origin[0] + (i as f64 + 0.5) * self.cell,
            self.origin[1] + (j as f64 + 0.5) * self.cell,
            self.origin[2] + (k as f64 + 0.5) * self.cell,
        ]
    }

    /// Extent of the block's interior, m: `[min, max]` per axis.
    pub fn bounds(&self) -> [[f64; 2]; 3] {
        let mut b = [[0.0; 2]; 3];
        for a in 0..3 {
            b[a] = [self.origin[a], self.origin[a] + self.n[a] as f64 * self.cell];
        }
        b
    }

    /// A field of zeros.
    pub fn zeros(&self) -> Vec<f64> {
        vec![0.0; self.len]
    }

    /// A field filled with `v`.
    pub fn filled(&self, v: f64) -> Vec<f64> {
        vec![v; self.len]
    }

    /// Memory range of the interior cells of row (j, k).
    #[inline]
    pub fn row(&self, j: usize, k: usize) -> std::ops::Range<usize> {
        let s = self.idx(0, j, k);
        s..s + self.n[0]
    }

    /// Calls `f(k, plane)` in parallel for every interior z-plane, where `plane` is the
    /// mutable slice of `out` holding that plane (halo rows and columns included; index it
    /// with `idx(i, j, k) - plane_start(k)`).
    pub fn par_planes_mut<F>(&self, out: &mut [f64], f: F)
    where
        F: Fn(usize, &mut [f64]) + Sync + Send,
    {
        let sz = self.stride[2];
        let g = self.halo;
        let nz = self.n[2];
        out.par_chunks_mut(sz).enumerate().skip(g).take(nz).for_each(|(kk, plane)| f(kk - g, plane));
    }

    /// [`Grid::par_planes_mut`] where `f` also returns a number for its plane: their sum,
    /// added in plane order (bit-reproducible for any thread count).
    pub fn par_planes_mut_sum<F>(&self, out: &mut [f64], f: F) -> f64
    where
        F: Fn(usize, &mut [f64]) -> f64 + Sync + Send,
    {
        let sz = self.stride[2];
        let g = self.halo;
        let nz = self.n[2];
        let sums: Vec<f64> = out.par_chunks_mut(sz).enumerate().skip(g).take(nz).map(|(kk, plane)| f(kk - g, plane)).collect();
        sums.iter().sum()
    }

    /// [`Grid::par_planes_mut`] for a single-precision field.
    pub fn par_planes_mut32<F>(&self, out: &mut [f32], f: F)
    where
        F: Fn(usize, &mut [f32]) + Sync + Send,
    {
        let sz = self.stride[2];
        let g = self.halo;
        let nz = self.n[2];
        out.par_chunks_mut(sz).enumerate().skip(g).take(nz).for_each(|(kk, plane)| f(kk - g, plane));
    }

    /// Start index of z-plane k (interior index) in a field.
    #[inline]
    pub fn plane_start(&self, k: usize) -> usize {
        (k + self.halo) * self.stride[2]
    }

    /// Sum of `f(k)` over interior planes, evaluated in parallel and added in plane order
    /// (bit-reproducible for any thread count).
    pub fn sum_planes<F>(&self, f: F) -> f64
    where
        F: Fn(usize) -> f64 + Sync + Send,
    {
        let parts: Vec<f64> = (0..self.n[2]).into_par_iter().map(&f).collect();
        parts.iter().sum()
    }

    /// Maximum of `f(k)` over interior planes.
    pub fn max_planes<F>(&self, f: F) -> f64
    where
        F: Fn(usize) -> f64 + Sync + Send,
    {
        (0..self.n[2]).into_par_iter().map(f).reduce(|| f64::NEG_INFINITY, f64::max)
    }

    /// Maxima of the two values of `f(k)` over interior planes.
    pub fn max_planes_pair<F>(&self, f: F) -> (f64, f64)
    where
        F: Fn(usize) -> (f64, f64) + Sync + Send,
    {
        (0..self.n[2]).into_par_iter().map(f).reduce(|| (f64::NEG_INFINITY, f64::NEG_INFINITY), |a, b| (a.0.max(b.0), a.1.max(b.1)))
    }

    /// Sum of a field over interior cells (reproducible).
    pub fn sum(&self, field: &[f64]) -> f64 {
        self.sum_planes(|k| {
            let mut s = 0.0;
            for j in 0..self.n[1] {
                s += crate::linalg::stencil::sum_row(&field[self.row(j, k)]);
            }
            s
        })
    }

    /// Dot product over interior cells (reproducible).
    pub fn dot(&self, a: &[f64], b: &[f64]) -> f64 {
        self.sum_planes(|k| {
            let mut s = 0.0;
            for j in 0..self.n[1] {
                let r = self.row(j, k);
                s += crate::linalg::stencil::dot_row(&a[r.clone()], &b[r]);
            }
            s
        })
    }

    /// Maximum of a field over interior cells.
    pub fn max(&self, field: &[f64]) -> f64 {
        self.max_planes(|k| {
            let mut m = f64::NEG_INFINITY;
            for j in 0..self.n[1] {
                for &v in &field[self.row(j, k)] {
                    m = m.max(v);
                }
            }
            m
        })
    }

    /// Fills the halo layers of every periodic axis with the wrapped interior values.
    /// Axes are processed x, y, z in turn, so edges and corners come out right.
    pub fn fill_periodic_halos(&self, f: &mut [f64]) {
        for axis in Axis::ALL {
            if self.periodic[axis as usize] {
                self.fill_axis_halos(f, axis, HaloFill::Periodic);
            }
        }
    }

    /// Memory indices of the cells at index 0 along axis `a` (every i, j, k with that index
    /// 0): in the face layout of axis `a` they are the low boundary faces, and index
    /// + n[a] · stride[a] is the high boundary face opposite.
    pub fn low_layer(&self, a: usize) -> impl Iterator<Item = usize> + '_ {
        let (b1, b2) = [(1, 2), (0, 2), (0, 1)][a];
        (0..self.n[b2]).flat_map(move |q2| {
            (0..self.n[b1]).map(move |q1| {
                let mut ijk = [0; 3];
                ijk[b1] = q1;
                ijk[b2] = q2;
                self.idx(ijk[0], ijk[1], ijk[2])
            })
        })
    }

    /// Copies the low boundary face values along `a` (face layout) to their periodic twins
    /// on the high side.
    pub fn copy_periodic_faces<T: Copy>(&self, faces: &mut [T], a: usize) {
        let high = self.n[a] * self.stride()[a];
        for c in self.low_layer(a) {
            faces[c + high] = faces[c];
        }
    }

    /// Fills the halo layers of the non-periodic faces by copying the nearest interior
    /// cell (zero normal gradient), after the periodic ones.
    pub fn fill_zero_gradient_halos(&self, f: &mut [f64]) {
        for axis in Axis::ALL {
            let fill = if self.periodic[axis as usize] { HaloFill::Periodic } else { HaloFill::ZeroGradient };
            self.fill_axis_halos(f, axis, fill);
        }
    }

    /// Fills the halos of one axis (over the full extent of the other two axes, halos
    /// included, so calling x, y, z in order fills edges and corners).
    pub fn fill_axis_halos(&self, f: &mut [f64], axis: Axis, fill: HaloFill) {
        let a = axis as usize;
        let g = self.halo as isize;
        let n = self.n[a] as isize;
        let s = self.stride[a] as isize;
        let (b1, b2) = match a {
            0 => (1usize, 2usize),
            1 => (0, 2),
            _ => (0, 1),
        };
        let (m1, m2) = (self.n[b1] as isize + 2 * g, self.n[b2] as isize + 2 * g);
        let (s1, s2) = (self.stride[b1] as isize, self.stride[b2] as isize);
        for q2 in 0..m2 {
            for q1 in 0..m1 {
                let base = q1 * s1 + q2 * s2 + g * s; // index of interior cell 0 along `axis`
                for layer in 0..g {
                    let lo = base - (layer + 1) * s;
                    let hi = base + (n + layer) * s;
                    let (src_lo, src_hi) = match fill {
                        HaloFill::Periodic => {
                            let l = (n - 1 - layer).rem_euclid(n);
                            let h = layer.rem_euclid(n);
                            (base + l * s, base + h * s)
                        }
                        HaloFill::ZeroGradient => (base, base + (n - 1) * s),
                    };
                    f[lo as usize] = f[src_lo as usize];
                    f[hi as usize] = f[src_hi as usize];
                }
            }
        }
    }
}

/// How a halo layer is filled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HaloFill {
    /// Copies from the opposite side of the block (periodic wrap).
    Periodic,
    /// Copies the nearest interior cell (zero normal gradient).
    ZeroGradient,
}

/// A raw pointer to a field that several threads may write at provably disjoint indices
/// (red–black smoothers, plane-parallel scatter). Every use states why the writes are
/// disjoint.
#[derive(Clone, Copy)]
pub(crate) struct SharedMut(pub *mut f64);
unsafe impl Send for SharedMut {}
unsafe impl Sync for SharedMut {}

/// [`SharedMut`] for single-precision fields.
#[derive(Clone, Copy)]
pub(crate) struct SharedMut32(pub *mut f32);
unsafe impl Send for SharedMut32 {}
unsafe impl Sync for SharedMut32 {}

impl SharedMut32 {
    #[inline(always)]
    pub fn at(&self, i: usize) -> *mut f32 {
        // SAFETY: callers index within the field the pointer was taken from.
        unsafe { self.0.add(i) }
    }
}

impl SharedMut {
    /// Pointer to element `i`. (A method, so closures capture the whole wrapper.)
    #[inline(always)]
    pub fn at(&self, i: usize) -> *mut f64 {
        // SAFETY: callers index within the field the pointer was taken from.
        unsafe { self.0.add(i) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_layout_is_x_fastest_with_halo() {
        let g = Grid::new([4, 3, 2], 1.0, [0.0; 3], [false; 3], 2);
        assert_eq!(g.stride(), [1, 8, 8 * 7]);
        assert_eq!(g.len(), 8 * 7 * 6);
        assert_eq!(g.idx(0, 0, 0), 2 + 2 * 8 + 2 * 56);
        assert_eq!(g.idx(1, 0, 0) - g.idx(0, 0, 0), 1);
        assert_eq!(g.idx_signed(-2, -2, -2), 0);
        assert_eq!(g.center(1, 2, 0), [1.5, 2.5, 0.5]);
    }

    #[test]
    fn periodic_halo_wraps_and_zero_gradient_copies() {
        let g = Grid::new([3, 2, 2], 1.0, [0.0; 3], [true, false, false], 1);
        let mut f = g.zeros();
        for k in 0..2 {
            for j in 0..2 {
                for i in 0..3 {
                    f[g.idx(i, j, k)] = (i + 10 * j + 100 * k) as f64;
                }
            }
        }
        g.fill_zero_gradient_halos(&mut f);
        assert_eq!(f[g.idx_signed(-1, 1, 1)], f[g.idx(2, 1, 1)]);
        assert_eq!(f[g.idx_signed(3, 0, 1)], f[g.idx(0, 0, 1)]);
        assert_eq!(f[g.idx_signed(1, -1, 0)], f[g.idx(1, 0, 0)]);
        assert_eq!(f[g.idx_signed(1, 2, 1)], f[g.idx(1, 1, 1)]);
        assert_eq!(f[g.idx_signed(1, 0, 2)], f[g.idx(1, 0, 1)]);
        // corner: periodic in x, zero gradient in z
        assert_eq!(f[g.idx_signed(-1, 0, 2)], f[g.idx(2, 0, 1)]);
    }

    #[test]
    fn reductions_are_independent_of_thread_count() {
        let g = Grid::new([17, 9, 13], 1.0, [0.0; 3], [false; 3], 1);
        let mut f = g.zeros();
        for (n, v) in f.iter_mut().enumerate() {
            *v = ((n * 7919) % 1000) as f64 * 1e-3 + 1e-9 * n as f64;
        }
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(|| g.sum(&f));
        let three = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap().install(|| g.sum(&f));
        assert_eq!(one.to_bits(), three.to_bits());
    }
}
