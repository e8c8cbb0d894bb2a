//! Verification of the ray tracer (§2.3, Eqs. 7–16) on fixed geometries: the metal's
//! volume fraction α′_1 is set directly and the tracer is called once (no time stepping).
//!
//! ```text
//!   flat plate, normal incidence:   A = 1 − R(θ = 0, ε)   (Eq. 13; 0.3279 for ε = 0.2)
//!                                   q(depth + ΔL)/q(depth) = e^{−γ ΔL}   (Beer–Lambert, Eq. 15)
//!   tilted plane at θ:              A = 1 − R(θ, ε)   (one bounce: the reflected ray leaves)
//!   cavities (cylinder, hemispherical bottom): A independent of ΔL, rising with depth/diameter
//!   every geometry:                 |incident − absorbed − escaped − residual| / incident < 1e-9
//! ```

use super::{Check, Outcome, Size};
use crate::grid::Grid;
use crate::io::plots::compare_png;
use crate::laser::raytrace::{trace, RayOptics, RayStats};
use crate::laser::{Beam, BeamState, LaserPower, SurfaceAbsorption};
use crate::materials::fresnel_absorptivity;
use std::path::Path;

/// Ti-6Al-4V's optics (Table 1; γ as read in ERRATA.md) with the default threshold.
pub fn ti64_optics() -> RayOptics {
    RayOptics { epsilon: 0.2, refractive_index: 3.47, attenuation: 1.92e5, threshold: 0.01, symmetry: [[false; 2]; 3] }
}

fn beam(radius: f64, focus_z: f64) -> Beam {
    Beam { radius, wavelength: 1.07e-6, focus_z, absorption: SurfaceAbsorption::RayTracing(ti64_optics()) }
}

/// Traces `beam` at (x, y) with 100 W over `metal` (halos filled).
pub fn trace_once(g: &Grid, b: &Beam, at: [f64; 2], metal: &[f64]) -> (LaserPower, RayStats, Vec<f64>) {
    let mut q = g.zeros();
    let st = BeamState { position: at, power: 100.0, velocity: [0.0; 2] };
    let (p, s) = trace(g, b, &ti64_optics(), &st, metal, &mut q, None);
    (p, s, q)
}

/// |incident − absorbed − escaped − residual| / incident.
pub fn balance(p: &LaserPower) -> f64 {
    (p.incident - p.absorbed - p.escaped - p.residual).abs() / p.incident
}

/// Area of the part of the unit square [0,1]² where a·(x, y) ≥ c (Sutherland–Hodgman clip).
fn square_fraction(a: [f64; 2], c: f64) -> f64 {
    let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
    let f = |p: [f64; 2]| a[0] * p[0] + a[1] * p[1] - c;
    let mut poly: Vec<[f64; 2]> = Vec::with_capacity(8);
    for i in 0..4 {
        let (p, q) = (sq[i], sq[(i + 1) % 4]);
        let (fp, fq) = (f(p), f(q));
        if fp >= 0.0 {
            poly.push(p);
        }
        if (fp >= 0.0) != (fq >= 0.0) {
            let t = fp / (fp - fq);
            poly.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
        }
    }
    let mut area = 0.0;
    for i in 0..poly.len() {
        let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
        area += p[0] * q[1] - q[0] * p[1];
    }
    (0.5 * area).abs()
}

/// A 2D slab (one periodic cell along y) with metal on the side of the plane through
/// (x0, z0) that its normal n = (sin θ, 0, −cos θ) points to: the plane makes θ with the
/// horizontal, and a vertical ray meets it at incidence θ. Exact area fractions.
pub fn tilted_plane(theta: f64, h: f64, nx: usize, nz: usize) -> (Grid, Vec<f64>) {
    let g = Grid::new([nx, 1, nz], h, [0.0; 3], [false, true, false], 2);
    let mut a = g.zeros();
    let (x0, z0) = (0.5 * nx as f64, 0.5 * nz as f64); // in cells
    let n = [theta.sin(), -theta.cos()];
    for k in 0..nz {
        for i in 0..nx {
            // n·(p − p0) ≥ 0 with p = (i + u, k + w)
            let c = n[0] * (x0 - i as f64) + n[1] * (z0 - k as f64);
            a[g.idx(i, 0, k)] = square_fraction(n, c);
        }
    }
    g.fill_zero_gradient_halos(&mut a);
    (g, a)
}

/// Volume fractions of the region where `side(x) > 0` (a signed distance, m): 1 or 0 for
/// cells whose centre is more than 0.9 Δx inside or outside, else the share of 8³
/// sub-samples inside.
fn sampled_fraction(g: &Grid, side: impl Fn([f64; 3]) -> f64) -> Vec<f64> {
    const S: usize = 8;
    let h = g.cell;
    let mut a = g.zeros();
    for k in 0..g.n[2] {
        for j in 0..g.n[1] {
            for i in 0..g.n[0] {
                let x = g.center(i, j, k);
                let d = side(x);
                a[g.idx(i, j, k)] = if d > 0.9 * h {
                    1.0
                } else if d < -0.9 * h {
                    0.0
                } else {
                    let offset = |p: usize| h * ((p as f64 + 0.5) / S as f64 - 0.5);
                    let mut inside = 0usize;
                    for p in 0..S {
                        for q in 0..S {
                            for r in 0..S {
                                if side([x[0] + offset(p), x[1] + offset(q), x[2] + offset(r)]) > 0.0 {
                                    inside += 1;
                                }
                            }
                        }
                    }
                    inside as f64 / (S * S * S) as f64
                };
            }
        }
    }
    a
}

/// A 3D box with metal on the side of the plane through its centre that the normal
/// n = (sin θ cos φ, sin θ sin φ, −cos θ) points to (θ from the vertical, azimuth φ), volume
/// fractions by 8³ sub-samples.
pub fn oblique_plane(theta: f64, phi: f64, h: f64, n: [usize; 3]) -> (Grid, Vec<f64>) {
    let g = Grid::new(n, h, [0.0; 3], [false; 3], 2);
    let nn = [theta.sin() * phi.cos(), theta.sin() * phi.sin(), -theta.cos()];
    let c = [0.5 * n[0] as f64 * h, 0.5 * n[1] as f64 * h, 0.5 * n[2] as f64 * h];
    let side = |x: [f64; 3]| nn[0] * (x[0] - c[0]) + nn[1] * (x[1] - c[1]) + nn[2] * (x[2] - c[2]);
    let mut a = sampled_fraction(&g, side);
    g.fill_zero_gradient_halos(&mut a);
    (g, a)
}

/// A plate whose top is at `top` (m) with a cavity: a cylinder of radius `r` (m) about the
/// vertical axis through (cx, cy), ending in a hemisphere whose lowest point is `depth` (m)
/// below the top. Volume fractions by 8³ sub-samples in the cells near the surface.
pub fn cavity(h: f64, size: [f64; 3], top: f64, r: f64, depth: f64) -> (Grid, Vec<f64>) {
    let n = [(size[0] / h).round() as usize, (size[1] / h).round() as usize, (size[2] / h).round() as usize];
    let g = Grid::new(n, h, [0.0; 3], [false; 3], 2);
    let a = cavity_fraction(&g, [0.5 * size[0], 0.5 * size[1]], top, r, depth);
    (g, a)
}

/// The metal fraction of [`cavity`] on grid `g` (halos filled), axis through `c` (m).
pub fn cavity_fraction(g: &Grid, c: [f64; 2], top: f64, r: f64, depth: f64) -> Vec<f64> {
    let (cx, cy) = (c[0], c[1]);
    let zb = top - depth + r; // centre of the hemisphere
                              // signed distance to the gas (negative in the gas)
    let dist = |x: [f64; 3]| -> f64 {
        let rho = (x[0] - cx).hypot(x[1] - cy);
        let d_cav = if x[2] >= zb { rho - r } else { (rho * rho + (x[2] - zb).powi(2)).sqrt() - r };
        d_cav.min(top - x[2])
    };
    let mut a = sampled_fraction(g, dist);
    g.fill_zero_gradient_halos(&mut a);
    a
}

/// Cavity radius, m, beam 1/e² radius 0.6 of it.
pub const CAVITY_R: f64 = 50e-6;

/// Absorptivity of the cavity of radius `r` and depth `aspect` × 2r at cell `h` (beam
/// R0 = 0.6 r focused at the top).
pub fn cavity_absorptivity(h: f64, r: f64, aspect: f64) -> (LaserPower, RayStats) {
    let depth = aspect * 2.0 * r;
    let side = (4.4 * r / h).ceil() * h;
    let top = depth + 20e-6;
    let (g, a) = cavity(h, [side, side, top + 20e-6], top, r, depth);
    let (p, s, _) = trace_once(&g, &beam(0.6 * r, top), [0.5 * side, 0.5 * side], &a);
    (p, s)
}

/// Exact absorptivity of a hemispherical bowl of radius `r` (its rim in the plate top) under
/// a vertical Gaussian beam of 1/e² radius `r0` on its axis, as the tracer defines it (rays
/// stopped below `threshold` of their energy). A vertical ray stays in its meridional plane and
/// meets the sphere at the same incidence θ = asin(ρ/r) at every bounce; each chord turns the
/// hit point by π − 2θ about the centre, so the ray hits N = ⌊(θ + π/2)/(π − 2θ)⌋ + 1 times
/// before it leaves through the opening, absorbing Σ_k A R^k (Eq. 13). The beam outside the
/// rim meets the flat plate at normal incidence.
pub fn bowl_reference(r: f64, r0: f64, epsilon: f64, threshold: f64) -> f64 {
    let n = 20_000;
    let mut sum = 0.0;
    for i in 0..n {
        let rho = (i as f64 + 0.5) / n as f64 * r;
        let theta = (rho / r).asin();
        let hits = ((theta + 0.5 * std::f64::consts::PI) / (std::f64::consts::PI - 2.0 * theta)).floor() as usize + 1;
        let a = fresnel_absorptivity(theta.cos(), epsilon);
        let (mut p, mut absorbed) = (1.0, 0.0);
        for _ in 0..hits.min(crate::laser::raytrace::MAX_BOUNCES) {
            absorbed += p * a;
            p *= 1.0 - a;
            if p < threshold {
                break;
            }
        }
        // radial density of the Gaussian's power: (4ρ/r0²) exp(−2ρ²/r0²)
        sum += absorbed * 4.0 * rho / (r0 * r0) * (-2.0 * rho * rho / (r0 * r0)).exp() * (r / n as f64);
    }
    sum + fresnel_absorptivity(1.0, epsilon) * (-2.0 * r * r / (r0 * r0)).exp()
}

/// Flat plate at normal incidence: absorptivity, balance and the Beer–Lambert fall-off.
pub fn flat_plate(size: Size, plots: Option<&Path>) -> Result<Outcome, String> {
    let mut out = Outcome::default();
    let h = if size == Size::Ci { 5e-6 } else { 2.5e-6 };
    let n = [(200e-6 / h) as usize, (200e-6 / h) as usize, (100e-6 / h) as usize];
    let g = Grid::new(n, h, [0.0; 3], [false; 3], 2);
    let top = n[2] / 2; // metal in k < top
    let mut profile = Vec::new();
    for (label, partial) in [("sharp top", 0.0), ("top layer α′ = 0.4", 0.4)] {
        let mut a = g.zeros();
        for k in 0..=top {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    a[g.idx(i, j, k)] = if k < top { 1.0 } else { partial };
                }
            }
        }
        g.fill_zero_gradient_halos(&mut a);
        let b = beam(40e-6, top as f64 * h);
        let (p, s, q) = trace_once(&g, &b, [100e-6, 100e-6], &a);
        let want = fresnel_absorptivity(1.0, 0.2);
        out.checks.push(Check::relative("ray-flat-plate", &format!("absorptivity, {label}"), "1", want, p.absorbed / p.incident, 0.005));
        out.checks.push(Check::bound("ray-flat-plate", &format!("energy balance, {label}"), "1", 0.0, balance(&p), balance(&p), 1e-9));
        out.notes.push(format!(
            "{label}: {} rays, {} incidences, incident {:.6} W, absorbed {:.6} W, escaped {:.6} W, residual {:.3e} W.",
            s.rays, s.hits, p.incident, p.absorbed, p.escaped, p.residual
        ));
        if partial == 0.0 {
            // Beer–Lambert: the decay rate fitted over the cuboid's cells below the axis
            let (ic, jc) = (n[0] / 2, n[1] / 2);
            let cells = (25e-6 / h).round() as usize;
            let mut sum = 0.0;
            for d in 0..cells {
                let q0 = q[g.idx(ic, jc, top - 1 - d)];
                let q1 = q[g.idx(ic, jc, top - 2 - d)];
                sum += (q0 / q1).ln() / h;
                profile.push(((d as f64 + 0.5) * h * 1e6, q0 / q[g.idx(ic, jc, top - 1)]));
            }
            let gamma = sum / cells as f64;
            out.checks.push(Check::relative("ray-flat-plate", "Beer–Lambert decay rate of the absorbed heat", "1/m", 1.92e5, gamma, 1e-6));
        }
    }
    out.notes.push(format!(
        "Beam R0 = 40 µm, 100 W, Ti-6Al-4V optics (ε = 0.2, e = 3.47, γ = 1.92e5 1/m), cell {} µm, {} cells.",
        h * 1e6,
        g.cells()
    ));
    out.plots.extend(super::cases::plot(plots, "ray-flat-plate.png", |path| {
        let analytic: Vec<(f64, f64)> = profile.iter().map(|&(z, _)| (z, (-1.92e5 * (z * 1e-6 - 0.5 * h)).exp())).collect();
        compare_png(
            path,
            "Flat plate: absorbed heat on the beam axis against depth",
            ("depth below the surface (µm)", "q / q(top cell)"),
            &[("Beer–Lambert e^(−γ depth)", analytic)],
            &[("ray tracer", profile.clone())],
        )
    }));
    Ok(out)
}

/// Tilted planes at 30°, 60° and 75°: the absorptivity against the Fresnel curve.
pub fn tilted_plane_case(size: Size, plots: Option<&Path>) -> Result<Outcome, String> {
    let mut out = Outcome::default();
    let h = if size == Size::Ci { 2e-6 } else { 1e-6 };
    let r0 = 20e-6;
    let mut curve = Vec::new();
    for deg in [30.0f64, 60.0, 75.0] {
        let theta = deg.to_radians();
        let nx = (200e-6 / h) as usize;
        let nz = (640e-6 / h) as usize;
        let (g, a) = tilted_plane(theta, h, nx, nz);
        let b = beam(r0, 320e-6);
        let (p, s, _) = trace_once(&g, &b, [100e-6, 0.5 * h], &a);
        let want = fresnel_absorptivity(theta.cos(), 0.2);
        let got = p.absorbed / p.incident;
        out.checks.push(Check::relative("ray-tilted-plane", &format!("absorptivity at θ = {deg}°"), "1", want, got, 0.02));
        out.checks.push(Check::bound(
            "ray-tilted-plane",
            &format!("energy balance at θ = {deg}°"),
            "1",
            0.0,
            balance(&p),
            balance(&p),
            1e-9,
        ));
        out.notes.push(format!(
            "θ = {deg}°: {} rays, {} incidences ({:.3} per ray), {} degenerate normals, absorbed {:.5} W of {:.5} W.",
            s.rays,
            s.hits,
            s.hits as f64 / s.rays as f64,
            s.degenerate,
            p.absorbed,
            p.incident
        ));
        curve.push((deg, got));
    }
    out.notes.push(format!("2D slab (one periodic cell along y), cell {} µm, beam R0 = 20 µm, exact area fractions.", h * 1e6));
    // 3D: a plane at 60° whose normal is 30° off the x-z plane (no grid symmetry), 2.5 µm cells
    {
        let (deg, phi) = (60.0f64, 30.0f64);
        let h3 = 2.5e-6;
        let (g, a) = oblique_plane(deg.to_radians(), phi.to_radians(), h3, [40, 40, 100]);
        let b = beam(10e-6, 125e-6);
        let (p, s, _) = trace_once(&g, &b, [50e-6, 50e-6], &a);
        let want = fresnel_absorptivity(deg.to_radians().cos(), 0.2);
        out.checks.push(Check::relative(
            "ray-tilted-plane",
            &format!("3D absorptivity at θ = {deg}°, azimuth {phi}°"),
            "1",
            want,
            p.absorbed / p.incident,
            0.02,
        ));
        out.checks.push(Check::bound("ray-tilted-plane", "3D energy balance", "1", 0.0, balance(&p), balance(&p), 1e-9));
        out.notes.push(format!(
            "3D plane at θ = {deg}°, azimuth {phi}°, 40 × 40 × 100 cells of 2.5 µm, beam R0 = 10 µm: {} rays, {:.3} incidences per ray, {} degenerate normals.",
            s.rays,
            s.hits as f64 / s.rays as f64,
            s.degenerate
        ));
    }
    out.plots.extend(super::cases::plot(plots, "ray-tilted-plane.png", |path| {
        let fresnel: Vec<(f64, f64)> = (0..=89).map(|d| (d as f64, fresnel_absorptivity((d as f64).to_radians().cos(), 0.2))).collect();
        compare_png(
            path,
            "Tilted plane: absorptivity against incidence angle",
            ("θ (°)", "absorptivity"),
            &[("Fresnel, Eq. 13, ε = 0.2", fresnel)],
            &[("ray tracer", curve.clone())],
        )
    }));
    Ok(out)
}

/// Grid independence of a cavity (depth/diameter 2): 5 µm against 2.5 µm cells.
pub fn cavity_grid(size: Size, _plots: Option<&Path>) -> Result<Outcome, String> {
    let mut out = Outcome::default();
    let _ = size; // the same pair of grids at both sizes (the tracer takes about a second)
    let (p5, _) = cavity_absorptivity(5e-6, CAVITY_R, 2.0);
    let (p25, s25) = cavity_absorptivity(2.5e-6, CAVITY_R, 2.0);
    // the same cavity at half the size, i.e. at 10 and 5 cells per radius: reported only
    let (q10, _) = cavity_absorptivity(5e-6, 0.5 * CAVITY_R, 2.0);
    let (q5, _) = cavity_absorptivity(2.5e-6, 0.5 * CAVITY_R, 2.0);
    let (b10, b5) = (q10.absorbed / q10.incident, q5.absorbed / q5.incident);
    let (a5, a25) = (p5.absorbed / p5.incident, p25.absorbed / p25.incident);
    out.checks.push(Check::relative("ray-cavity-grid", "absorptivity 5 µm against 2.5 µm cells", "1", a25, a5, 0.03));
    for (cell, p) in [("5 µm", &p5), ("2.5 µm", &p25)] {
        out.checks.push(Check::bound("ray-cavity-grid", &format!("energy balance, {cell}"), "1", 0.0, balance(p), balance(p), 1e-9));
    }
    out.notes.push(format!(
        "Cylindrical cavity of radius 50 µm with a hemispherical bottom, 200 µm deep (depth/diameter 2); beam R0 = 30 µm focused at the top. \
         Absorptivity {a5:.4} (5 µm), {a25:.4} (2.5 µm; {:.2} incidences per ray, residual {:.2e} of the incident power). \
         The same shape at half the size (radius 25 µm, 5 and 10 cells per radius): {b10:.4} (5 µm), {b5:.4} (2.5 µm), {:.1} % apart.",
        s25.hits as f64 / s25.rays as f64,
        p25.residual / p25.incident,
        100.0 * (b10 / b5 - 1.0).abs()
    ));
    Ok(out)
}

/// Absorptivity of cavities of depth/diameter 0.5 … 3: rises, and exceeds 0.6 from 2 on.
pub fn cavity_aspect(size: Size, plots: Option<&Path>) -> Result<Outcome, String> {
    let mut out = Outcome::default();
    let _ = size; // 2.5 µm cells at both sizes (about a second)
    let h = 2.5e-6;
    let aspects = [0.5, 1.0, 2.0, 3.0];
    let mut curve = Vec::new();
    for &ar in &aspects {
        let (p, s) = cavity_absorptivity(h, CAVITY_R, ar);
        let a = p.absorbed / p.incident;
        out.checks.push(Check::bound(
            "ray-cavity",
            &format!("energy balance, depth/diameter {ar}"),
            "1",
            0.0,
            balance(&p),
            balance(&p),
            1e-9,
        ));
        if ar >= 2.0 {
            // one-sided: error is the shortfall below 0.6
            out.checks.push(Check::bound(
                "ray-cavity",
                &format!("absorptivity ≥ 0.6 at depth/diameter {ar}"),
                "1",
                0.6,
                a,
                (0.6 - a).max(0.0),
                0.0,
            ));
        }
        out.notes.push(format!(
            "depth/diameter {ar}: absorptivity {a:.4}, {:.2} incidences per ray, {} capped rays.",
            s.hits as f64 / s.rays as f64,
            s.capped
        ));
        curve.push((ar, a));
    }
    // depth/diameter 0.5 is a hemispherical bowl: an exact reference
    let bowl = bowl_reference(CAVITY_R, 0.6 * CAVITY_R, 0.2, 0.01);
    out.checks.push(Check::relative("ray-cavity", "hemispherical bowl (depth/diameter 0.5), exact", "1", bowl, curve[0].1, 0.02));
    let (coarse, _) = cavity_absorptivity(5e-6, CAVITY_R, 0.5);
    out.notes.push(format!(
        "Bowl: exact {bowl:.4}; tracer {:.4} at 2.5 µm (20 cells per radius), {:.4} at 5 µm (10 cells per radius).",
        curve[0].1,
        coarse.absorbed / coarse.incident
    ));
    let rises = curve.windows(2).filter(|w| w[1].1 <= w[0].1).count();
    out.checks.push(Check::bound(
        "ray-cavity",
        "absorptivity rises with depth/diameter (steps that do not)",
        "1",
        0.0,
        rises as f64,
        rises as f64,
        0.0,
    ));
    out.notes.push(format!("Cavity radius 50 µm with a hemispherical bottom, beam R0 = 30 µm focused at the top, cell {} µm.", h * 1e6));
    out.plots.extend(super::cases::plot(plots, "ray-cavity.png", |path| {
        compare_png(
            path,
            "Cavity absorptivity against depth/diameter",
            ("depth / diameter", "absorptivity"),
            &[("flat plate, Eq. 13 at θ = 0", vec![(0.0, fresnel_absorptivity(1.0, 0.2)), (3.0, fresnel_absorptivity(1.0, 0.2))])],
            &[("ray tracer", curve.clone())],
        )
    }));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn square_fraction_is_exact() {
        assert!((square_fraction([1.0, 0.0], 0.25) - 0.75).abs() < 1e-15);
        assert!((square_fraction([1.0, 1.0], 1.0) - 0.5).abs() < 1e-15);
        assert!((square_fraction([0.0, -1.0], 0.0) - 0.0).abs() < 1e-15);
        assert!((square_fraction([0.0, 1.0], -1.0) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn bowl_reference_limits() {
        // a beam much narrower than the bowl: one bounce at normal incidence
        let a = bowl_reference(1.0, 0.01, 0.2, 0.01);
        assert!((a - fresnel_absorptivity(1.0, 0.2)).abs() < 1e-3, "{a}");
        // the Python cross-check of this formula gave 0.38915 for r0 = 0.6 r
        assert!((bowl_reference(1.0, 0.6, 0.2, 0.01) - 0.38915).abs() < 2e-4);
    }

    /// The grid study of docs/validation.md (prints, asserts nothing):
    /// `cargo test --release --lib print_cavities -- --ignored --nocapture`.
    #[test]
    #[ignore = "diagnostic: prints the cavity grid study"]
    fn print_cavities() {
        for r in [25e-6, 40e-6, 50e-6] {
            for h in [5e-6, 2.5e-6] {
                for ar in [0.5, 1.0, 2.0, 3.0] {
                    let (p, s) = cavity_absorptivity(h, r, ar);
                    eprintln!("r {r:e} h {h:e} ar {ar}: A {:.4} {:?} {:?}", p.absorbed / p.incident, p, s);
                }
            }
        }
        for deg in [30.0f64, 60.0, 75.0] {
            let h = 2e-6;
            let (g, a) = tilted_plane(deg.to_radians(), h, 100, 320);
            let (p, s, _) = trace_once(&g, &beam(20e-6, 320e-6), [100e-6, 1e-6], &a);
            eprintln!(
                "plane {deg}: A {:.4} want {:.4} {:?} {:?}",
                p.absorbed / p.incident,
                fresnel_absorptivity(deg.to_radians().cos(), 0.2),
                p,
                s
            );
        }
    }
}
