//! VTK XML output that ParaView and pyvista open: `.vti` image data (cell data, appended
//! raw binary, little-endian, UInt64 headers) and the `.pvd` collection that lists them
//! with their times.

use crate::grid::Grid;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// One cell-data array to write: a name and a scalar field on the grid, or three fields
/// as a vector.
pub enum CellArray<'a> {
    Scalar(&'a str, &'a [f64]),
    Vector(&'a str, [&'a [f64]; 3]),
}

/// Float width in the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Width {
    F32,
    F64,
}

/// Writes interior cells of `arrays` as a `.vti` file.
pub fn write_vti(path: &Path, grid: &Grid, arrays: &[CellArray], width: Width) -> io::Result<()> {
    let [nx, ny, nz] = grid.n;
    let (ty, bytes) = match width {
        Width::F32 => ("Float32", 4usize),
        Width::F64 => ("Float64", 8usize),
    };
    let cells = grid.cells();
    let mut header = String::new();
    header.push_str("<?xml version=\"1.0\"?>\n");
    header.push_str("<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n");
    header.push_str(&format!(
        "  <ImageData WholeExtent=\"0 {nx} 0 {ny} 0 {nz}\" Origin=\"{:e} {:e} {:e}\" Spacing=\"{:e} {:e} {:e}\">\n",
        grid.origin[0], grid.origin[1], grid.origin[2], grid.cell, grid.cell, grid.cell
    ));
    header.push_str(&format!("    <Piece Extent=\"0 {nx} 0 {ny} 0 {nz}\">\n"));
    let first_scalar = arrays.iter().find_map(|a| if let CellArray::Scalar(n, _) = a { Some(*n) } else { None }).unwrap_or("");
    header.push_str(&format!("      <CellData Scalars=\"{first_scalar}\">\n"));
    let mut offset = 0usize;
    for a in arrays {
        let (name, comps) = match a {
            CellArray::Scalar(n, _) => (*n, 1),
            CellArray::Vector(n, _) => (*n, 3),
        };
        header.push_str(&format!(
            "        <DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"appended\" offset=\"{offset}\"/>\n"
        ));
        offset += 8 + cells * comps * bytes;
    }
    header.push_str("      </CellData>\n    </Piece>\n  </ImageData>\n  <AppendedData encoding=\"raw\">\n   _");
    let file = std::fs::File::create(path)?;
    let mut w = io::BufWriter::with_capacity(1 << 20, file);
    w.write_all(header.as_bytes())?;
    let mut buf: Vec<u8> = Vec::with_capacity(grid.n[0] * 3 * bytes);
    for a in arrays {
        let (fields, comps): (Vec<&[f64]>, usize) = match a {
            CellArray::Scalar(_, f) => (vec![*f], 1),
            CellArray::Vector(_, f) => (f.to_vec(), 3),
        };
        w.write_all(&((cells * comps * bytes) as u64).to_le_bytes())?;
        for k in 0..nz {
            for j in 0..ny {
                buf.clear();
                for c in grid.row(j, k) {
                    for f in &fields {
                        match width {
                            Width::F32 => buf.extend_from_slice(&(f[c] as f32).to_le_bytes()),
                            Width::F64 => buf.extend_from_slice(&f[c].to_le_bytes()),
                        }
                    }
                }
                w.write_all(&buf)?;
            }
        }
    }
    w.write_all(b"\n  </AppendedData>\n</VTKFile>\n")?;
    w.flush()
}

/// A `.pvd` collection, rewritten in full after every added frame so that a run stopped
/// early still leaves a readable file.
pub struct Collection {
    path: PathBuf,
    frames: Vec<(f64, String)>,
}

impl Collection {
    pub fn new(path: PathBuf) -> Self {
        Collection { path, frames: Vec::new() }
    }

    /// Adds a frame at `time` (s) whose file is `file` (relative to the .pvd).
    pub fn add(&mut self, time: f64, file: &str) -> io::Result<()> {
        self.frames.push((time, file.to_string()));
        self.write()
    }

    /// A collection of these frames (time in s, file relative to the .pvd), not yet written.
    pub fn with_frames(path: PathBuf, frames: Vec<(f64, String)>) -> Self {
        Collection { path, frames }
    }

    /// Writes the .pvd file with the frames added so far.
    pub fn write(&self) -> io::Result<()> {
        let mut s = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
        );
        for (t, f) in &self.frames {
            s.push_str(&format!("    <DataSet timestep=\"{t:e}\" group=\"\" part=\"0\" file=\"{f}\"/>\n"));
        }
        s.push_str("  </Collection>\n</VTKFile>\n");
        std::fs::write(&self.path, s)
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}

/// Reads back a `.vti` written by [`write_vti`]: (extent, array name → values). Used by
/// tests and by tools that post-process keyhole's own output.
pub fn read_vti(path: &Path) -> io::Result<([usize; 3], Vec<(String, usize, Vec<f64>)>)> {
    let data = std::fs::read(path)?;
    let bad = |m: &str| io::Error::new(io::ErrorKind::InvalidData, m.to_string());
    let marker = data.windows(2).position(|w| w == b" _").ok_or_else(|| bad("no appended data"))? + 2;
    let head = std::str::from_utf8(&data[..marker]).map_err(|_| bad("header is not UTF-8"))?;
    let attr = |s: &str, name: &str| -> Option<String> {
        let key = format!("{name}=\"");
        let start = s.find(&key)? + key.len();
        let end = s[start..].find('"')? + start;
        Some(s[start..end].to_string())
    };
    let ext: Vec<usize> =
        attr(head, "WholeExtent").ok_or_else(|| bad("no extent"))?.split_whitespace().map(|v| v.parse().unwrap_or(0)).collect();
    let n = [ext[1] - ext[0], ext[3] - ext[2], ext[5] - ext[4]];
    let mut arrays = Vec::new();
    for line in head.lines().filter(|l| l.contains("<DataArray")) {
        let name = attr(line, "Name").ok_or_else(|| bad("array without name"))?;
        let comps: usize = attr(line, "NumberOfComponents").and_then(|v| v.parse().ok()).unwrap_or(1);
        let offset: usize = attr(line, "offset").and_then(|v| v.parse().ok()).ok_or_else(|| bad("no offset"))?;
        let ty = attr(line, "type").unwrap_or_default();
        let start = marker + offset;
        let len = u64::from_le_bytes(data[start..start + 8].try_into().unwrap()) as usize;
        let body = &data[start + 8..start + 8 + len];
        let values: Vec<f64> = if ty == "Float32" {
            body.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap()) as f64).collect()
        } else {
            body.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect()
        };
        arrays.push((name, comps, values));
    }
    Ok((n, arrays))
}

/// One point-data array of a `.vtp` file.
pub enum PointArray<'a> {
    Scalar(&'a str, &'a [f64]),
    Vector(&'a str, &'a [[f64; 3]]),
    Id(&'a str, &'a [u64]),
}

/// Writes points (grain centres, m) with point data as VTK XML poly data (`.vtp`, vertex
/// cells, appended raw binary, double precision), for ParaView's glyph filter.
pub fn write_vtp(path: &Path, points: &[[f64; 3]], arrays: &[PointArray]) -> io::Result<()> {
    let n = points.len();
    let mut header = String::new();
    header.push_str("<?xml version=\"1.0\"?>\n");
    header.push_str("<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <PolyData>\n");
    header.push_str(&format!(
        "    <Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{n}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n"
    ));
    let first_scalar = arrays.iter().find_map(|a| if let PointArray::Scalar(s, _) = a { Some(*s) } else { None }).unwrap_or("");
    let first_vector = arrays.iter().find_map(|a| if let PointArray::Vector(s, _) = a { Some(*s) } else { None }).unwrap_or("");
    header.push_str(&format!("      <PointData Scalars=\"{first_scalar}\" Vectors=\"{first_vector}\">\n"));
    let mut offset = 0usize;
    for a in arrays {
        let (name, ty, comps) = match a {
            PointArray::Scalar(s, _) => (*s, "Float64", 1),
            PointArray::Vector(s, _) => (*s, "Float64", 3),
            PointArray::Id(s, _) => (*s, "Int64", 1),
        };
        header.push_str(&format!(
            "        <DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"appended\" offset=\"{offset}\"/>\n"
        ));
        offset += 8 + n * comps * 8;
    }
    header.push_str("      </PointData>\n      <Points>\n");
    header.push_str(&format!(
        "        <DataArray type=\"Float64\" Name=\"points\" NumberOfComponents=\"3\" format=\"appended\" offset=\"{offset}\"/>\n"
    ));
    offset += 8 + n * 24;
    header.push_str("      </Points>\n      <Verts>\n");
    header.push_str(&format!("        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"appended\" offset=\"{offset}\"/>\n"));
    offset += 8 + n * 8;
    header.push_str(&format!("        <DataArray type=\"Int64\" Name=\"offsets\" format=\"appended\" offset=\"{offset}\"/>\n"));
    header.push_str("      </Verts>\n    </Piece>\n  </PolyData>\n  <AppendedData encoding=\"raw\">\n   _");
    let file = std::fs::File::create(path)?;
    let mut w = io::BufWriter::with_capacity(1 << 20, file);
    w.write_all(header.as_bytes())?;
    for a in arrays {
        match a {
            PointArray::Scalar(_, v) => {
                w.write_all(&((n * 8) as u64).to_le_bytes())?;
                for x in v.iter() {
                    w.write_all(&x.to_le_bytes())?;
                }
            }
            PointArray::Vector(_, v) => {
                w.write_all(&((n * 24) as u64).to_le_bytes())?;
                for x in v.iter().flatten() {
                    w.write_all(&x.to_le_bytes())?;
                }
            }
            PointArray::Id(_, v) => {
                w.write_all(&((n * 8) as u64).to_le_bytes())?;
                for x in v.iter() {
                    w.write_all(&(*x as i64).to_le_bytes())?;
                }
            }
        }
    }
    w.write_all(&((n * 24) as u64).to_le_bytes())?;
    for x in points.iter().flatten() {
        w.write_all(&x.to_le_bytes())?;
    }
    w.write_all(&((n * 8) as u64).to_le_bytes())?;
    for i in 0..n as i64 {
        w.write_all(&i.to_le_bytes())?;
    }
    w.write_all(&((n * 8) as u64).to_le_bytes())?;
    for i in 1..=n as i64 {
        w.write_all(&i.to_le_bytes())?;
    }
    w.write_all(b"\n  </AppendedData>\n</VTKFile>\n")?;
    w.flush()
}

/// Writes straight segments (from, to; m) with one value per segment (`name`) as VTK XML
/// poly-data lines (`.vtp`, ASCII), e.g. the ray segments of one step.
pub fn write_lines_vtp(path: &Path, segments: &[([f64; 3], [f64; 3])], name: &str, values: &[f64]) -> io::Result<()> {
    let n = segments.len();
    let file = std::fs::File::create(path)?;
    let mut w = io::BufWriter::new(file);
    writeln!(w, "<?xml version=\"1.0\"?>")?;
    writeln!(w, "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <PolyData>")?;
    writeln!(
        w,
        "    <Piece NumberOfPoints=\"{}\" NumberOfVerts=\"0\" NumberOfLines=\"{n}\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">",
        2 * n
    )?;
    writeln!(w, "      <CellData Scalars=\"{name}\">\n        <DataArray type=\"Float64\" Name=\"{name}\" format=\"ascii\">")?;
    for v in values {
        writeln!(w, "{v:e}")?;
    }
    writeln!(w, "        </DataArray>\n      </CellData>\n      <Points>\n        <DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">")?;
    for (a, b) in segments {
        writeln!(w, "{:e} {:e} {:e} {:e} {:e} {:e}", a[0], a[1], a[2], b[0], b[1], b[2])?;
    }
    writeln!(
        w,
        "        </DataArray>\n      </Points>\n      <Lines>\n        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">"
    )?;
    for i in 0..2 * n {
        writeln!(w, "{i}")?;
    }
    writeln!(w, "        </DataArray>\n        <DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">")?;
    for i in 1..=n {
        writeln!(w, "{}", 2 * i)?;
    }
    writeln!(w, "        </DataArray>\n      </Lines>\n    </Piece>\n  </PolyData>\n</VTKFile>")?;
    w.flush()
}

/// Reads back a `.vtp` written by [`write_vtp`]: (number of points, name → (components,
/// values)), the points under "points".
pub fn read_vtp(path: &Path) -> io::Result<(usize, Vec<(String, usize, Vec<f64>)>)> {
    let data = std::fs::read(path)?;
    let bad = |m: &str| io::Error::new(io::ErrorKind::InvalidData, m.to_string());
    let marker = data.windows(2).position(|w| w == b" _").ok_or_else(|| bad("no appended data"))? + 2;
    let head = std::str::from_utf8(&data[..marker]).map_err(|_| bad("header is not UTF-8"))?;
    let attr = |s: &str, name: &str| -> Option<String> {
        let key = format!("{name}=\"");
        let start = s.find(&key)? + key.len();
        let end = s[start..].find('"')? + start;
        Some(s[start..end].to_string())
    };
    let n: usize = attr(head, "NumberOfPoints").and_then(|v| v.parse().ok()).ok_or_else(|| bad("no point count"))?;
    let mut arrays = Vec::new();
    for line in head.lines().filter(|l| l.contains("<DataArray")) {
        let name = attr(line, "Name").ok_or_else(|| bad("array without name"))?;
        let comps: usize = attr(line, "NumberOfComponents").and_then(|v| v.parse().ok()).unwrap_or(1);
        let offset: usize = attr(line, "offset").and_then(|v| v.parse().ok()).ok_or_else(|| bad("no offset"))?;
        let ty = attr(line, "type").unwrap_or_default();
        let start = marker + offset;
        let len = u64::from_le_bytes(data[start..start + 8].try_into().map_err(|_| bad("short file"))?) as usize;
        let body = data.get(start + 8..start + 8 + len).ok_or_else(|| bad("short file"))?;
        let values: Vec<f64> = if ty == "Int64" {
            body.chunks_exact(8).map(|b| i64::from_le_bytes(b.try_into().unwrap()) as f64).collect()
        } else {
            body.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect()
        };
        arrays.push((name, comps, values));
    }
    Ok((n, arrays))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vtp_round_trip() {
        let dir = std::env::temp_dir().join(format!("keyhole-vtp-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("p.vtp");
        let pts = [[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]];
        write_vtp(
            &p,
            &pts,
            &[
                PointArray::Scalar("radius", &[0.5, 0.25]),
                PointArray::Vector("velocity", &[[1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]),
                PointArray::Id("id", &[7, 9]),
            ],
        )
        .unwrap();
        let (n, arrays) = read_vtp(&p).unwrap();
        assert_eq!(n, 2);
        let get = |name: &str| arrays.iter().find(|a| a.0 == name).unwrap().2.clone();
        assert_eq!(get("radius"), vec![0.5, 0.25]);
        assert_eq!(get("velocity")[4], -1.0);
        assert_eq!(get("id"), vec![7.0, 9.0]);
        assert_eq!(get("points")[3], 3.0);
        assert_eq!(get("offsets"), vec![1.0, 2.0]);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn vti_round_trip() {
        let g = Grid::new([3, 2, 4], 1e-6, [1e-6, 0.0, -2e-6], [false; 3], 2);
        let mut a = g.zeros();
        let mut b = g.zeros();
        for k in 0..4 {
            for j in 0..2 {
                for i in 0..3 {
                    a[g.idx(i, j, k)] = (i + 10 * j + 100 * k) as f64;
                    b[g.idx(i, j, k)] = -(i as f64);
                }
            }
        }
        let dir = std::env::temp_dir().join(format!("keyhole-vti-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("t.vti");
        write_vti(&p, &g, &[CellArray::Scalar("a", &a), CellArray::Vector("v", [&a, &b, &a])], Width::F64).unwrap();
        let (n, arrays) = read_vti(&p).unwrap();
        assert_eq!(n, [3, 2, 4]);
        assert_eq!(arrays[0].0, "a");
        assert_eq!(arrays[0].2[1 + 3 + 6 * 2], 211.0); // cell (1, 1, 2)
        assert_eq!(arrays[1].1, 3);
        assert_eq!(arrays[1].2[3 * 2 + 1], -2.0);
        std::fs::remove_dir_all(&dir).ok();
    }
}
