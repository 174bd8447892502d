//! PLY reader and writer (`ascii 1.0` and `binary_little_endian 1.0`).
//!
//! Reads the `vertex` element's `x y z` (float/double), `nx ny nz`, `red green blue [alpha]`
//! (uchar), `curvature` and `label`; other elements and properties are read past. Meshes
//! ([`parse_ply_mesh`]) also read the `face` element's vertex index lists.

use std::path::Path;

use crate::cloud::PointCloud;
use crate::{Error, Result};

/// The two supported PLY encodings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyFormat {
    /// Text.
    Ascii,
    /// Little-endian binary.
    BinaryLittleEndian,
}

impl std::str::FromStr for PlyFormat {
    type Err = Error;

    /// Parses `"ascii" | "binary"` (`binary_little_endian` also accepted).
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "ascii" => Ok(Self::Ascii),
            "binary" | "binary_little_endian" => Ok(Self::BinaryLittleEndian),
            other => Err(Error::InvalidParameter(format!("PLY format must be 'ascii' or 'binary', got {other:?}"))),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }
    fn read(self, b: &[u8]) -> f64 {
        match self {
            Self::I8 => f64::from(b[0] as i8),
            Self::U8 => f64::from(b[0]),
            Self::I16 => f64::from(i16::from_le_bytes([b[0], b[1]])),
            Self::U16 => f64::from(u16::from_le_bytes([b[0], b[1]])),
            Self::I32 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Self::U32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Self::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Self::F64 => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
        }
    }
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    kind: Scalar,
    list_count: Option<Scalar>,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

fn fmt_err(path: &str, location: impl Into<String>, message: impl Into<String>) -> Error {
    Error::FileFormat { path: path.to_string(), location: location.into(), message: message.into() }
}

/// Reads a PLY file's vertices.
pub fn read_ply(path: impl AsRef<Path>) -> Result<PointCloud> {
    let p = path.as_ref();
    let name = p.display().to_string();
    let bytes = crate::limits::read_cloud_file(p)?;
    parse_ply(&bytes, &name)
}

/// The header: encoding, elements, and the byte offset where the data begins.
fn parse_header(bytes: &[u8], name: &str) -> Result<(PlyFormat, Vec<Element>, usize)> {
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut format: Option<PlyFormat> = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        if pos >= bytes.len() {
            return Err(fmt_err(name, format!("byte offset {pos}"), "header ends before end_header"));
        }
        let end = bytes[pos..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |k| pos + k);
        let raw = &bytes[pos..end];
        pos = (end + 1).min(bytes.len());
        line_no += 1;
        let line = std::str::from_utf8(raw).map_err(|_| fmt_err(name, format!("header line {line_no}"), "not valid text"))?.trim();
        let toks: Vec<&str> = line.split_whitespace().collect();
        let loc = format!("header line {line_no}");
        if line_no == 1 {
            if line != "ply" {
                return Err(fmt_err(name, loc, "not a PLY file (first line is not 'ply')"));
            }
            continue;
        }
        match toks.first().copied() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => {
                format = Some(match toks.get(1).copied() {
                    Some("ascii") => PlyFormat::Ascii,
                    Some("binary_little_endian") => PlyFormat::BinaryLittleEndian,
                    other => return Err(fmt_err(name, loc, format!("unsupported format {other:?} (ascii and binary_little_endian are)"))),
                });
            }
            Some("element") => {
                let (Some(en), Some(c)) = (toks.get(1), toks.get(2)) else {
                    return Err(fmt_err(name, loc, "element needs a name and a count"));
                };
                let count = c.parse().map_err(|_| fmt_err(name, loc.clone(), format!("element count {c:?} is not an integer")))?;
                elements.push(Element { name: (*en).to_string(), count, props: Vec::new() });
            }
            Some("property") => {
                let Some(el) = elements.last_mut() else {
                    return Err(fmt_err(name, loc, "property before any element"));
                };
                let bad = |t: &str| fmt_err(name, loc.clone(), format!("unknown property type {t:?}"));
                if toks.get(1) == Some(&"list") {
                    let (Some(c), Some(v), Some(pn)) = (toks.get(2), toks.get(3), toks.get(4)) else {
                        return Err(fmt_err(name, loc, "list property needs count type, value type and name"));
                    };
                    let ct = Scalar::parse(c).ok_or_else(|| bad(c))?;
                    let vt = Scalar::parse(v).ok_or_else(|| bad(v))?;
                    el.props.push(Property { name: (*pn).to_string(), kind: vt, list_count: Some(ct) });
                } else {
                    let (Some(t), Some(pn)) = (toks.get(1), toks.get(2)) else {
                        return Err(fmt_err(name, loc, "property needs a type and a name"));
                    };
                    let kind = Scalar::parse(t).ok_or_else(|| bad(t))?;
                    el.props.push(Property { name: (*pn).to_string(), kind, list_count: None });
                }
            }
            Some("end_header") => break,
            Some(other) => return Err(fmt_err(name, loc, format!("unknown header keyword {other:?}"))),
        }
    }
    let format = format.ok_or_else(|| fmt_err(name, "header (format)", "missing format line"))?;
    Ok((format, elements, pos))
}

/// The data of one element: its scalar properties row by row, and the first list property of
/// each row (as `list_starts[r]..list_starts[r + 1]` into `list_values`).
#[derive(Debug, Default)]
struct ElementData {
    scalars: Vec<f64>,
    list_values: Vec<f64>,
    list_starts: Vec<usize>,
}

/// Reads the data of elements `0..=last`, keeping those marked in `keep`.
fn read_body(bytes: &[u8], pos: usize, format: PlyFormat, elements: &[Element], last: usize, keep: &[bool], name: &str) -> Result<Vec<ElementData>> {
    let body = &bytes[pos..];
    let mut out: Vec<ElementData> = elements.iter().map(|_| ElementData::default()).collect();
    match format {
        PlyFormat::Ascii => {
            let text = std::str::from_utf8(body).map_err(|e| fmt_err(name, format!("byte offset {}", pos + e.valid_up_to()), "ASCII data is not valid text"))?;
            let mut lines = text.lines().filter(|l| !l.trim().is_empty());
            for (ei, el) in elements.iter().enumerate().take(last + 1) {
                let data = &mut out[ei];
                let first_list = el.props.iter().position(|p| p.list_count.is_some());
                for r in 0..el.count {
                    let Some(line) = lines.next() else {
                        return Err(fmt_err(name, format!("element {} row {r}", el.name), format!("data ends after {r} of {} rows", el.count)));
                    };
                    let mut toks = line.split_whitespace();
                    if keep[ei] && first_list.is_some() {
                        data.list_starts.push(data.list_values.len());
                    }
                    for (pi, p) in el.props.iter().enumerate() {
                        let bad = || fmt_err(name, format!("element {} row {r} property {}", el.name, p.name), "missing or invalid value");
                        if p.list_count.is_some() {
                            let k: usize = toks.next().and_then(|t| t.parse().ok()).ok_or_else(bad)?;
                            for _ in 0..k {
                                let t = toks.next().ok_or_else(bad)?;
                                if keep[ei] && first_list == Some(pi) {
                                    data.list_values.push(t.parse().map_err(|_| bad())?);
                                }
                            }
                        } else {
                            let v: f64 = toks.next().and_then(|t| t.parse().ok()).ok_or_else(bad)?;
                            if keep[ei] {
                                data.scalars.push(v);
                            }
                        }
                    }
                }
                if keep[ei] && first_list.is_some() {
                    data.list_starts.push(data.list_values.len());
                }
            }
        }
        PlyFormat::BinaryLittleEndian => {
            let mut off = 0usize;
            for (ei, el) in elements.iter().enumerate().take(last + 1) {
                let data = &mut out[ei];
                if el.props.iter().all(|p| p.list_count.is_none()) {
                    let rec: usize = el.props.iter().map(|p| p.kind.size()).sum();
                    let need = rec.checked_mul(el.count).ok_or_else(|| fmt_err(name, "header", "size overflow"))?;
                    if body.len() - off < need {
                        return Err(fmt_err(name, format!("byte offset {}", pos + body.len()), format!("element {} truncated: {need} bytes needed, {} present", el.name, body.len() - off)));
                    }
                    if keep[ei] {
                        data.scalars.reserve(el.count * el.props.len());
                        for r in 0..el.count {
                            let mut o = off + r * rec;
                            for p in &el.props {
                                data.scalars.push(p.kind.read(&body[o..]));
                                o += p.kind.size();
                            }
                        }
                    }
                    off += need;
                } else {
                    let first_list = el.props.iter().position(|p| p.list_count.is_some());
                    for r in 0..el.count {
                        if keep[ei] {
                            data.list_starts.push(data.list_values.len());
                        }
                        for (pi, p) in el.props.iter().enumerate() {
                            let trunc = |off: usize| fmt_err(name, format!("byte offset {}", pos + off), format!("element {} row {r} property {} truncated", el.name, p.name));
                            if let Some(ct) = p.list_count {
                                if body.len() - off < ct.size() {
                                    return Err(trunc(off));
                                }
                                let k = ct.read(&body[off..]);
                                if !(0.0..=1e7).contains(&k) {
                                    return Err(fmt_err(name, format!("byte offset {}", pos + off), format!("list length {k} is invalid")));
                                }
                                off += ct.size();
                                let need = k as usize * p.kind.size();
                                if body.len() - off < need {
                                    return Err(trunc(off));
                                }
                                if keep[ei] && first_list == Some(pi) {
                                    for j in 0..k as usize {
                                        data.list_values.push(p.kind.read(&body[off + j * p.kind.size()..]));
                                    }
                                }
                                off += need;
                            } else {
                                if body.len() - off < p.kind.size() {
                                    return Err(trunc(off));
                                }
                                if keep[ei] {
                                    data.scalars.push(p.kind.read(&body[off..]));
                                }
                                off += p.kind.size();
                            }
                        }
                    }
                    if keep[ei] {
                        data.list_starts.push(data.list_values.len());
                    }
                }
            }
        }
    }
    Ok(out)
}

/// The vertex element's index and the columns of its scalar properties `x`, `y`, `z`.
fn vertex_columns(elements: &[Element], name: &str) -> Result<(usize, Vec<String>, [usize; 3])> {
    let Some(vi) = elements.iter().position(|e| e.name == "vertex") else {
        return Err(fmt_err(name, "header (element vertex)", "no vertex element"));
    };
    // checked before the body so that a huge count of property-less rows is not looped over
    let names: Vec<String> = elements[vi].props.iter().filter(|p| p.list_count.is_none()).map(|p| p.name.clone()).collect();
    let col = |k: &str| names.iter().position(|p| p == k);
    let (Some(ix), Some(iy), Some(iz)) = (col("x"), col("y"), col("z")) else {
        return Err(fmt_err(name, "header (element vertex)", "properties x, y and z are required"));
    };
    Ok((vi, names, [ix, iy, iz]))
}

/// A triangle mesh from a PLY file's bytes: vertices `(x, y, z)` as read (file units) and the
/// `face` element's first list property fan-triangulated, indices checked against the vertex
/// count; `name` is used in error messages.
pub fn parse_ply_mesh(bytes: &[u8], name: &str) -> Result<(Vec<[f64; 3]>, Vec<[u32; 3]>)> {
    let (format, elements, pos) = parse_header(bytes, name)?;
    let (vi, names, [ix, iy, iz]) = vertex_columns(&elements, name)?;
    let Some(fi) = elements.iter().position(|e| e.name == "face" && e.props.iter().any(|p| p.list_count.is_some())) else {
        return Err(fmt_err(name, "header (element face)", "a mesh needs a 'face' element with a vertex index list"));
    };
    let keep: Vec<bool> = (0..elements.len()).map(|i| i == vi || i == fi).collect();
    let data = read_body(bytes, pos, format, &elements, vi.max(fi), &keep, name)?;
    let stride = names.len();
    let vertices: Vec<[f64; 3]> = data[vi].scalars.chunks_exact(stride.max(1)).map(|v| [v[ix], v[iy], v[iz]]).collect();
    let face = &data[fi];
    let mut faces = Vec::new();
    for (r, w) in face.list_starts.windows(2).enumerate() {
        let poly = &face.list_values[w[0]..w[1]];
        let index = |v: f64| -> Result<u32> {
            if v.fract() == 0.0 && v >= 0.0 && (v as usize) < vertices.len() {
                Ok(v as u32)
            } else {
                Err(fmt_err(name, format!("element face row {r}"), format!("vertex index {v} outside 0..{}", vertices.len())))
            }
        };
        for k in 1..poly.len().saturating_sub(1) {
            faces.push([index(poly[0])?, index(poly[k])?, index(poly[k + 1])?]);
        }
    }
    Ok((vertices, faces))
}

/// Parses PLY bytes; `name` is used in error messages.
pub fn parse_ply(bytes: &[u8], name: &str) -> Result<PointCloud> {
    let (format, elements, pos) = parse_header(bytes, name)?;
    let (vi, names, [ix, iy, iz]) = vertex_columns(&elements, name)?;
    let nv = elements[vi].count;
    let keep: Vec<bool> = (0..elements.len()).map(|i| i == vi).collect();
    let values = read_body(bytes, pos, format, &elements, vi, &keep, name)?.swap_remove(vi).scalars;
    let stride = names.len();
    let col = |k: &str| names.iter().position(|p| p == k);
    let row = |r: usize| &values[r * stride..(r + 1) * stride];
    let points = (0..nv).map(|r| { let v = row(r); [v[ix] as f32, v[iy] as f32, v[iz] as f32] }).collect();
    let normals = match (col("nx"), col("ny"), col("nz")) {
        (Some(a), Some(b), Some(c)) => Some((0..nv).map(|r| { let v = row(r); [v[a] as f32, v[b] as f32, v[c] as f32] }).collect()),
        _ => None,
    };
    let rgba = match (col("red"), col("green"), col("blue")) {
        (Some(a), Some(b), Some(c)) => {
            let al = col("alpha");
            Some((0..nv).map(|r| {
                let v = row(r);
                let ch = |x: f64| (x.clamp(0.0, 255.0) as u32) & 0xff;
                let alpha = al.map_or(255, |i| ch(v[i]));
                alpha << 24 | ch(v[a]) << 16 | ch(v[b]) << 8 | ch(v[c])
            }).collect())
        }
        _ => None,
    };
    let curvature = col("curvature").map(|i| (0..nv).map(|r| row(r)[i] as f32).collect());
    let labels = col("label").map(|i| (0..nv).map(|r| row(r)[i].max(0.0) as u32).collect());
    Ok(PointCloud { points, rgba, normals, curvature, labels, width: nv, height: 1, viewpoint: [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0] })
}

/// Writes the cloud's vertices (x y z, then nx ny nz, red green blue alpha, curvature, label
/// where present) as PLY. An organized cloud is written flat (PLY has no width/height).
pub fn write_ply(path: impl AsRef<Path>, cloud: &PointCloud, format: PlyFormat) -> Result<()> {
    let p = path.as_ref();
    let bytes = encode_ply(cloud, format)?;
    std::fs::write(p, bytes).map_err(|source| Error::Io { path: p.display().to_string(), source })
}

/// Encodes the cloud as PLY bytes.
pub fn encode_ply(cloud: &PointCloud, format: PlyFormat) -> Result<Vec<u8>> {
    cloud.validate()?;
    let n = cloud.len();
    let mut header = format!(
        "ply\nformat {} 1.0\ncomment written by manualbot\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\n",
        if format == PlyFormat::Ascii { "ascii" } else { "binary_little_endian" }
    );
    if cloud.normals.is_some() {
        header.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if cloud.rgba.is_some() {
        header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n");
    }
    if cloud.curvature.is_some() {
        header.push_str("property float curvature\n");
    }
    if cloud.labels.is_some() {
        header.push_str("property uint label\n");
    }
    header.push_str("end_header\n");
    let mut out = header.into_bytes();
    for i in 0..n {
        let mut floats: Vec<f32> = cloud.points[i].to_vec();
        if let Some(nr) = &cloud.normals {
            floats.extend_from_slice(&nr[i]);
        }
        let color = cloud.rgba.as_ref().map(|c| {
            let v = c[i];
            [(v >> 16) as u8, (v >> 8) as u8, v as u8, (v >> 24) as u8]
        });
        let curv = cloud.curvature.as_ref().map(|c| c[i]);
        let label = cloud.labels.as_ref().map(|l| l[i]);
        match format {
            PlyFormat::Ascii => {
                let mut parts: Vec<String> = floats.iter().map(|v| format!("{v}")).collect();
                if let Some(c) = color {
                    parts.extend(c.iter().map(u8::to_string));
                }
                if let Some(c) = curv {
                    parts.push(format!("{c}"));
                }
                if let Some(l) = label {
                    parts.push(l.to_string());
                }
                out.extend_from_slice(parts.join(" ").as_bytes());
                out.push(b'\n');
            }
            PlyFormat::BinaryLittleEndian => {
                for v in floats {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                if let Some(c) = color {
                    out.extend_from_slice(&c);
                }
                if let Some(c) = curv {
                    out.extend_from_slice(&c.to_le_bytes());
                }
                if let Some(l) = label {
                    out.extend_from_slice(&l.to_le_bytes());
                }
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roundtrip_and_faces() {
        let mut c = PointCloud::from_points(vec![[0.1, -0.2, 0.3], [1.0, 2.0, 3.0]]);
        c.rgba = Some(vec![0xff102030, 0x80ffffff]);
        c.normals = Some(vec![[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]);
        for f in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian] {
            let b = encode_ply(&c, f).unwrap();
            let r = parse_ply(&b, "m.ply").unwrap();
            assert_eq!(r.points, c.points);
            assert_eq!(r.rgba, c.rgba);
            assert_eq!(r.normals, c.normals);
            assert!(parse_ply(&b[..b.len() - 9], "m.ply").is_err());
        }
        let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
        let r = parse_ply(text.as_bytes(), "f.ply").unwrap();
        assert_eq!(r.points.len(), 3);
        let (v, f) = parse_ply_mesh(text.as_bytes(), "f.ply").unwrap();
        assert_eq!((v.len(), f), (3, vec![[0, 1, 2]]));
        let quad = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
        assert_eq!(parse_ply_mesh(quad.as_bytes(), "q.ply").unwrap().1, vec![[0, 1, 2], [0, 2, 3]]);
        let e = parse_ply_mesh(quad.replace("4 0 1 2 3", "3 0 1 9").as_bytes(), "q.ply").unwrap_err().to_string();
        assert!(e.contains("vertex index 9"), "{e}");
        let mut bin = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
        for x in [0f32, 0., 0., 1., 0., 0., 0., 1., 0.] {
            bin.extend_from_slice(&x.to_le_bytes());
        }
        bin.push(3);
        for i in [0i32, 1, 2] {
            bin.extend_from_slice(&i.to_le_bytes());
        }
        assert_eq!(parse_ply_mesh(&bin, "b.ply").unwrap(), (vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![[0, 1, 2]]));
        assert!(parse_ply_mesh(&bin[..bin.len() - 2], "b.ply").is_err());
        let e = parse_ply(b"ply\nformat ascii 1.0\nelement vertex 2\nproperty flaot x\nend_header\n", "bad.ply").unwrap_err().to_string();
        assert!(e.contains("bad.ply") && e.contains("flaot"), "{e}");
        // found by cargo-fuzz: a huge count of property-less binary rows fails at the header
        let e = parse_ply(b"ply\nformat binary_little_endian 1.0\nelement vertex 100000000000\nend_header\n", "h.ply").unwrap_err().to_string();
        assert!(e.contains("x, y and z"), "{e}");
    }
}
