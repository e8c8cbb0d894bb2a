//! PNG plots: temperature cross-sections with the melt-pool and surface contours, and
//! metrics over time (plotters, with an embedded DejaVu Sans font so no system fonts are
//! needed).

use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: Once = Once::new();

fn ensure_font() {
    FONT.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../assets/DejaVuSans.ttf");
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, bytes);
    });
}

type PlotResult = Result<(), String>;

/// Axis tick labels that stay readable from 1e-9 to 1e9.
fn tick(v: &f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-2..1e5).contains(&a) {
        format!("{v:.1e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.2}")
    }
}

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// A 2D slice of cell-centred values, row-major with `nx` columns (rows go up in the
/// vertical coordinate).
#[derive(Clone, Debug)]
pub struct Slice {
    pub nx: usize,
    pub ny: usize,
    /// Horizontal extent [min, max], m.
    pub x_range: [f64; 2],
    /// Vertical extent [min, max], m.
    pub y_range: [f64; 2],
    pub values: Vec<f64>,
}

impl Slice {
    fn at(&self, i: usize, j: usize) -> f64 {
        self.values[j * self.nx + i]
    }
}

/// Perceptually ordered colour map (dark → bright), t in [0, 1].
pub fn colormap(t: f64) -> RGBColor {
    const STOPS: [(f64, [f64; 3]); 6] = [
        (0.0, [0.0, 0.0, 4.0]),
        (0.2, [51.0, 16.0, 104.0]),
        (0.4, [136.0, 34.0, 106.0]),
        (0.6, [212.0, 72.0, 66.0]),
        (0.8, [249.0, 150.0, 10.0]),
        (1.0, [252.0, 255.0, 164.0]),
    ];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let k = STOPS.iter().position(|s| s.0 >= t).unwrap_or(STOPS.len() - 1).max(1);
    let (a, b) = (STOPS[k - 1], STOPS[k]);
    let w = (t - a.0) / (b.0 - a.0);
    let c = |q: usize| (a.1[q] + w * (b.1[q] - a.1[q])).round() as u8;
    RGBColor(c(0), c(1), c(2))
}

/// Segments of the `level` contour of a slice (marching squares over cell centres), in m.
/// Cells where `mask` is false are treated as below the level.
pub fn contour(slice: &Slice, level: f64, mask: Option<&Slice>) -> Vec<[(f64, f64); 2]> {
    let (nx, ny) = (slice.nx, slice.ny);
    let dx = (slice.x_range[1] - slice.x_range[0]) / nx as f64;
    let dy = (slice.y_range[1] - slice.y_range[0]) / ny as f64;
    let val = |i: usize, j: usize| {
        let v = slice.at(i, j);
        match mask {
            Some(m) if m.at(i, j) < 0.5 => f64::NEG_INFINITY.max(level - 1e30),
            _ => v,
        }
    };
    let pos = |i: f64, j: f64| (slice.x_range[0] + (i + 0.5) * dx, slice.y_range[0] + (j + 0.5) * dy);
    let mut segs = Vec::new();
    if nx < 2 || ny < 2 {
        return segs;
    }
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            let v = [val(i, j), val(i + 1, j), val(i + 1, j + 1), val(i, j + 1)];
            let corners = [(i as f64, j as f64), (i as f64 + 1.0, j as f64), (i as f64 + 1.0, j as f64 + 1.0), (i as f64, j as f64 + 1.0)];
            let mut pts = Vec::with_capacity(4);
            for e in 0..4 {
                let (a, b) = (e, (e + 1) % 4);
                if (v[a] >= level) != (v[b] >= level) {
                    let w = ((level - v[a]) / (v[b] - v[a])).clamp(0.0, 1.0);
                    let p = (corners[a].0 + w * (corners[b].0 - corners[a].0), corners[a].1 + w * (corners[b].1 - corners[a].1));
                    pts.push(pos(p.0, p.1));
                }
            }
            if pts.len() == 2 {
                segs.push([pts[0], pts[1]]);
            } else if pts.len() == 4 {
                segs.push([pts[0], pts[1]]);
                segs.push([pts[2], pts[3]]);
            }
        }
    }
    segs
}

/// A temperature section with the melt-pool contour (T = `t_melt` inside the metal) and
/// the metal surface (α = 0.5), coloured from `t_range[0]` to `t_range[1]` K.
#[allow(clippy::too_many_arguments)]
pub fn section_png(
    path: &Path,
    title: &str,
    axes: (&str, &str),
    temperature: &Slice,
    metal: &Slice,
    t_melt: f64,
    t_range: [f64; 2],
) -> PlotResult {
    ensure_font();
    let um = 1e6;
    let aspect = (temperature.y_range[1] - temperature.y_range[0]) / (temperature.x_range[1] - temperature.x_range[0]);
    let plot_w = 900u32;
    let plot_h = ((plot_w as f64 - 170.0) * aspect + 110.0).clamp(240.0, 900.0) as u32;
    let root = BitMapBackend::new(path, (plot_w, plot_h)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (main, bar) = root.split_horizontally(plot_w - 110);
    let xr = temperature.x_range[0] * um..temperature.x_range[1] * um;
    let yr = temperature.y_range[0] * um..temperature.y_range[1] * um;
    let mut chart = ChartBuilder::on(&main)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(xr, yr)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(format!("{} (µm)", axes.0))
        .y_desc(format!("{} (µm)", axes.1))
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    let dx = (temperature.x_range[1] - temperature.x_range[0]) / temperature.nx as f64 * um;
    let dy = (temperature.y_range[1] - temperature.y_range[0]) / temperature.ny as f64 * um;
    let span = (t_range[1] - t_range[0]).max(1e-9);
    chart
        .draw_series((0..temperature.ny).flat_map(|j| (0..temperature.nx).map(move |i| (i, j))).map(|(i, j)| {
            let x0 = temperature.x_range[0] * um + i as f64 * dx;
            let y0 = temperature.y_range[0] * um + j as f64 * dy;
            let c = colormap((temperature.at(i, j) - t_range[0]) / span);
            Rectangle::new([(x0, y0), (x0 + dx, y0 + dy)], c.filled())
        }))
        .map_err(err)?;
    let to_um = |s: [(f64, f64); 2]| vec![(s[0].0 * um, s[0].1 * um), (s[1].0 * um, s[1].1 * um)];
    chart
        .draw_series(contour(metal, 0.5, None).into_iter().map(|s| PathElement::new(to_um(s), RGBColor(120, 200, 255).stroke_width(2))))
        .map_err(err)?
        .label("surface (α = 0.5)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RGBColor(120, 200, 255).stroke_width(2)));
    chart
        .draw_series(contour(temperature, t_melt, Some(metal)).into_iter().map(|s| PathElement::new(to_um(s), WHITE.stroke_width(2))))
        .map_err(err)?
        .label(format!("melt pool ({t_melt:.0} K)"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], WHITE.stroke_width(2)));
    chart
        .configure_series_labels()
        .background_style(RGBColor(40, 40, 40).mix(0.7))
        .label_font(("sans-serif", 13).into_font().color(&WHITE))
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(err)?;
    // colour bar
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(40)
        .margin_bottom(50)
        .margin_right(10)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..1.0, t_range[0]..t_range[1])
        .map_err(err)?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc("T (K)")
        .y_label_formatter(&tick)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    let steps = 120;
    cb.draw_series((0..steps).map(|s| {
        let a = t_range[0] + span * s as f64 / steps as f64;
        let b = t_range[0] + span * (s + 1) as f64 / steps as f64;
        Rectangle::new([(0.0, a), (1.0, b)], colormap(s as f64 / steps as f64).filled())
    }))
    .map_err(err)?;
    root.present().map_err(err)
}

/// Several named series (x, y) in one panel.
pub struct Panel<'a> {
    pub title: &'a str,
    pub y_label: &'a str,
    pub series: Vec<(&'a str, Vec<(f64, f64)>)>,
}

/// A column of panels sharing the x axis.
pub fn panels_png(path: &Path, title: &str, x_label: &str, panels: &[Panel]) -> PlotResult {
    ensure_font();
    let h = 260 * panels.len() as u32 + 40;
    let root = BitMapBackend::new(path, (900, h)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(err)?;
    let areas = root.split_evenly((panels.len(), 1));
    let colours = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189)];
    for (area, p) in areas.iter().zip(panels) {
        let all: Vec<(f64, f64)> =
            p.series.iter().flat_map(|s| s.1.iter().copied()).filter(|v| v.0.is_finite() && v.1.is_finite()).collect();
        if all.is_empty() {
            continue;
        }
        let (mut x0, mut x1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, v| (a.0.min(v.0), a.1.max(v.0)));
        let (mut y0, mut y1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, v| (a.0.min(v.1), a.1.max(v.1)));
        if x1 <= x0 {
            x1 = x0 + 1.0;
            x0 -= 1.0;
        }
        let pad = if y1 > y0 { 0.05 * (y1 - y0) } else { 0.5 * y0.abs().max(1e-12) };
        y0 -= pad;
        y1 += pad;
        let mut chart = ChartBuilder::on(area)
            .caption(p.title, ("sans-serif", 15))
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(p.y_label)
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(err)?;
        for (n, (name, pts)) in p.series.iter().enumerate() {
            let col = colours[n % colours.len()];
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), col.stroke_width(2)))
                .map_err(err)?
                .label(*name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2)));
        }
        if p.series.len() > 1 {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 12))
                .draw()
                .map_err(err)?;
        }
    }
    root.present().map_err(err)
}

/// Points with markers and lines for reference curves (validation plots): `lines` are
/// drawn as curves, `points` as circles.
pub fn compare_png(
    path: &Path,
    title: &str,
    axes: (&str, &str),
    lines: &[(&str, Vec<(f64, f64)>)],
    points: &[(&str, Vec<(f64, f64)>)],
) -> PlotResult {
    ensure_font();
    let root = BitMapBackend::new(path, (800, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let all: Vec<(f64, f64)> =
        lines.iter().chain(points).flat_map(|s| s.1.iter().copied()).filter(|v| v.0.is_finite() && v.1.is_finite()).collect();
    if all.is_empty() {
        return Ok(());
    }
    let (x0, x1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, v| (a.0.min(v.0), a.1.max(v.0)));
    let (y0, y1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, v| (a.0.min(v.1), a.1.max(v.1)));
    let py = 0.05 * (y1 - y0).max(1e-12);
    let px = 0.02 * (x1 - x0).max(1e-12);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0 - px..x1 + px, y0 - py..y1 + py)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(axes.0)
        .y_desc(axes.1)
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    let colours = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189), RGBColor(255, 127, 14)];
    for (n, (name, pts)) in lines.iter().enumerate() {
        let col = colours[n % colours.len()];
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), col.stroke_width(2)))
            .map_err(err)?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2)));
    }
    for (n, (name, pts)) in points.iter().enumerate() {
        let col = colours[(n + lines.len()) % colours.len()];
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 4, col.filled())))
            .map_err(err)?
            .label(*name)
            .legend(move |(x, y)| Circle::new((x + 9, y), 4, col.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)
}

/// The P–V process map of `keyhole sweep`: each point (scan speed m/s, power W, keyhole
/// depth m) a disc coloured by its depth and labelled in µm.
pub fn pv_map_png(path: &Path, title: &str, points: &[(f64, f64, f64)]) -> PlotResult {
    ensure_font();
    let root = BitMapBackend::new(path, (900, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 16)).map_err(err)?;
    let finite: Vec<&(f64, f64, f64)> = points.iter().filter(|p| p.0.is_finite() && p.1.is_finite() && p.2.is_finite()).collect();
    let (mut v0, mut v1) = finite.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| (a.0.min(p.0), a.1.max(p.0)));
    let (mut p0, mut p1) = finite.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| (a.0.min(p.1), a.1.max(p.1)));
    if finite.is_empty() {
        (v0, v1, p0, p1) = (0.0, 1.0, 0.0, 1.0);
    }
    let (pad_v, pad_p) = (0.15 * (v1 - v0).max(0.1 * v1.abs().max(1e-3)), 0.15 * (p1 - p0).max(0.1 * p1.abs().max(1.0)));
    let (v0, v1, p0, p1) = (v0 - pad_v, v1 + pad_v, p0 - pad_p, p1 + pad_p);
    let d_max = finite.iter().map(|p| p.2).fold(0.0, f64::max).max(1e-12);
    let mut chart =
        ChartBuilder::on(&root).margin(15).x_label_area_size(45).y_label_area_size(60).build_cartesian_2d(v0..v1, p0..p1).map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("scan speed (m/s)")
        .y_desc("laser power (W)")
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    for &&(v, p, d) in &finite {
        let colour = colormap(0.15 + 0.8 * d / d_max);
        chart.draw_series(std::iter::once(Circle::new((v, p), 16, colour.filled()))).map_err(err)?;
        chart.draw_series(std::iter::once(Circle::new((v, p), 16, BLACK.stroke_width(1)))).map_err(err)?;
        chart
            .draw_series(std::iter::once(Text::new(
                format!("{:.0} µm", d * 1e6),
                (v + 0.035 * (v1 - v0), p + 0.01 * (p1 - p0)),
                ("sans-serif", 14).into_font().color(&BLACK),
            )))
            .map_err(err)?;
    }
    root.present().map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contour_of_a_linear_field_is_straight_and_placed_exactly() {
        let (nx, ny) = (6, 5);
        let values: Vec<f64> = (0..ny).flat_map(|_| (0..nx).map(|i| i as f64)).collect();
        let s = Slice { nx, ny, x_range: [0.0, 6.0], y_range: [0.0, 5.0], values };
        let segs = contour(&s, 2.25, None);
        assert_eq!(segs.len(), ny - 1);
        for seg in segs {
            for p in seg {
                assert!((p.0 - 2.75).abs() < 1e-12, "{p:?}"); // centre of column 2 is 2.5; +0.25
            }
        }
        assert_eq!(colormap(0.0), RGBColor(0, 0, 4));
        assert_eq!(colormap(1.0), RGBColor(252, 255, 164));
    }
}
