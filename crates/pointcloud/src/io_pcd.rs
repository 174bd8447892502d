//! PCD v0.7 reader and writer (`ascii`, `binary`, `binary_compressed`), PCL-compatible.
//!
//! Recognised fields: `x y z` (F4/F8), `rgb`/`rgba` (packed, F4 or U4), `normal_x normal_y
//! normal_z`, `curvature`, `label`; any other field (including `_` padding) is read past. Malformed
//! input gives [`Error::FileFormat`] naming the header keyword or the byte offset.

use std::path::Path;

use crate::cloud::PointCloud;
use crate::{Error, Result, lzf};

/// The three PCD data encodings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PcdData {
    /// Text, one point per line.
    Ascii,
    /// Little-endian records, point-major.
    Binary,
    /// LZF-compressed, field-major (PCL's `binary_compressed`).
    BinaryCompressed,
}

impl std::str::FromStr for PcdData {
    type Err = Error;

    /// Parses `"ascii" | "binary" | "binary_compressed"`.
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "ascii" => Ok(Self::Ascii),
            "binary" => Ok(Self::Binary),
            "binary_compressed" => Ok(Self::BinaryCompressed),
            other => Err(Error::InvalidParameter(format!(
                "data must be 'ascii', 'binary' or 'binary_compressed', got {other:?}"
            ))),
        }
    }
}

#[derive(Debug, Clone)]
struct Field {
    name: String,
    size: usize,
    kind: u8,
    count: usize,
    offset: usize, // byte offset inside a point record
}

fn fmt_err(path: &str, location: impl Into<String>, message: impl Into<String>) -> Error {
    Error::FileFormat { path: path.to_string(), location: location.into(), message: message.into() }
}

/// Reads a PCD file.
pub fn read_pcd(path: impl AsRef<Path>) -> Result<PointCloud> {
    let p = path.as_ref();
    let name = p.display().to_string();
    let bytes = crate::limits::read_cloud_file(p)?;
    parse_pcd(&bytes, &name)
}

/// Parses PCD bytes; `name` is used in error messages.
pub fn parse_pcd(bytes: &[u8], name: &str) -> Result<PointCloud> {
    let mut pos = 0usize;
    let mut fields: Vec<String> = Vec::new();
    let mut sizes: Vec<usize> = Vec::new();
    let mut types: Vec<u8> = Vec::new();
    let mut counts: Option<Vec<usize>> = None;
    let mut width: Option<usize> = None;
    let mut height: Option<usize> = None;
    let mut points: Option<usize> = None;
    let mut viewpoint = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let mut data: Option<PcdData> = None;
    let mut line_no = 0usize;
    while data.is_none() {
        if pos >= bytes.len() {
            return Err(fmt_err(name, format!("byte offset {pos}"), "header ends before the DATA line"));
        }
        let end = bytes[pos..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |k| pos + k);
        let line_bytes = &bytes[pos..end];
        let line_start = pos;
        pos = (end + 1).min(bytes.len());
        line_no += 1;
        let Ok(line) = std::str::from_utf8(line_bytes) else {
            return Err(fmt_err(name, format!("header line {line_no} (byte offset {line_start})"), "not valid text"));
        };
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut toks = line.split_whitespace();
        let key = toks.next().unwrap_or_default().to_ascii_uppercase();
        let rest: Vec<&str> = toks.collect();
        let loc = format!("header line {line_no} ({key})");
        let parse_usize = |s: &str| -> Result<usize> {
            s.parse::<usize>().map_err(|_| fmt_err(name, loc.clone(), format!("{s:?} is not a non-negative integer")))
        };
        match key.as_str() {
            "VERSION" => {}
            "FIELDS" | "COLUMNS" => fields = rest.iter().map(|s| (*s).to_string()).collect(),
            "SIZE" => sizes = rest.iter().map(|s| parse_usize(s)).collect::<Result<_>>()?,
            "TYPE" => {
                types = rest
                    .iter()
                    .map(|s| match *s {
                        "F" | "f" => Ok(b'F'),
                        "U" | "u" => Ok(b'U'),
                        "I" | "i" => Ok(b'I'),
                        other => Err(fmt_err(name, loc.clone(), format!("unknown type {other:?} (expected F, U or I)"))),
                    })
                    .collect::<Result<_>>()?;
            }
            "COUNT" => counts = Some(rest.iter().map(|s| parse_usize(s)).collect::<Result<_>>()?),
            "WIDTH" => width = Some(parse_usize(rest.first().copied().unwrap_or(""))?),
            "HEIGHT" => height = Some(parse_usize(rest.first().copied().unwrap_or(""))?),
            "POINTS" => points = Some(parse_usize(rest.first().copied().unwrap_or(""))?),
            "VIEWPOINT" => {
                if rest.len() != 7 {
                    return Err(fmt_err(name, loc, format!("expected 7 numbers, got {}", rest.len())));
                }
                for (v, s) in viewpoint.iter_mut().zip(&rest) {
                    *v = s.parse::<f64>().map_err(|_| fmt_err(name, loc.clone(), format!("{s:?} is not a number")))?;
                }
            }
            "DATA" => data = Some(rest.first().copied().unwrap_or("").parse::<PcdData>().map_err(|_| {
                fmt_err(name, loc.clone(), format!("unknown encoding {:?}", rest.first().copied().unwrap_or("")))
            })?),
            other => return Err(fmt_err(name, loc.clone(), format!("unknown header keyword {other:?}"))),
        }
    }
    let data = data.unwrap_or(PcdData::Ascii);
    if fields.is_empty() {
        return Err(fmt_err(name, "header (FIELDS)", "missing or empty"));
    }
    let nf = fields.len();
    if sizes.len() != nf {
        return Err(fmt_err(name, "header (SIZE)", format!("{} sizes for {nf} fields", sizes.len())));
    }
    if types.len() != nf {
        return Err(fmt_err(name, "header (TYPE)", format!("{} types for {nf} fields", types.len())));
    }
    let counts = counts.unwrap_or_else(|| vec![1; nf]);
    if counts.len() != nf {
        return Err(fmt_err(name, "header (COUNT)", format!("{} counts for {nf} fields", counts.len())));
    }
    let mut layout = Vec::with_capacity(nf);
    let mut offset = 0usize;
    for i in 0..nf {
        let (size, kind) = (sizes[i], types[i]);
        let ok = match kind {
            b'F' => size == 4 || size == 8,
            _ => matches!(size, 1 | 2 | 4 | 8),
        };
        if !ok {
            return Err(fmt_err(name, "header (SIZE/TYPE)", format!("field {} has unsupported size {size} for type {}", fields[i], kind as char)));
        }
        if counts[i] == 0 || counts[i] > 1 << 20 {
            return Err(fmt_err(name, "header (COUNT)", format!("field {} has count {}", fields[i], counts[i])));
        }
        layout.push(Field { name: fields[i].clone(), size, kind, count: counts[i], offset });
        offset += size * counts[i];
    }
    let record = offset;
    let width = width.ok_or_else(|| fmt_err(name, "header (WIDTH)", "missing"))?;
    let height = height.unwrap_or(1);
    let n = width.checked_mul(height).ok_or_else(|| fmt_err(name, "header (WIDTH/HEIGHT)", "overflow"))?;
    if let Some(p) = points {
        if p != n {
            return Err(fmt_err(name, "header (POINTS)", format!("POINTS {p} but WIDTH x HEIGHT = {n}")));
        }
    }
    let body = &bytes[pos..];
    let rec_bytes: Vec<u8>; // point-major records
    let (records, stride): (&[u8], usize) = match data {
        PcdData::Ascii => {
            rec_bytes = parse_ascii_body(body, pos, &layout, record, n, name)?;
            (&rec_bytes, record)
        }
        PcdData::Binary => {
            let need = n.checked_mul(record).ok_or_else(|| fmt_err(name, "header", "size overflow"))?;
            if body.len() < need {
                return Err(fmt_err(
                    name,
                    format!("byte offset {}", pos + body.len()),
                    format!("binary data truncated: {need} bytes needed for {n} points, {} present", body.len()),
                ));
            }
            (&body[..need], record)
        }
        PcdData::BinaryCompressed => {
            if body.len() < 8 {
                return Err(fmt_err(name, format!("byte offset {pos}"), "compressed data header (8 bytes) truncated"));
            }
            let csize = u32::from_le_bytes([body[0], body[1], body[2], body[3]]) as usize;
            let usize_ = u32::from_le_bytes([body[4], body[5], body[6], body[7]]) as usize;
            let need = n.checked_mul(record).ok_or_else(|| fmt_err(name, "header", "size overflow"))?;
            if usize_ != need {
                return Err(fmt_err(name, format!("byte offset {}", pos + 4), format!("uncompressed size {usize_} but {n} points x {record} bytes = {need}")));
            }
            if body.len() - 8 < csize {
                return Err(fmt_err(name, format!("byte offset {}", pos), format!("compressed size {csize} but only {} bytes follow", body.len() - 8)));
            }
            if need > crate::limits::MAX_DECODED_BYTES {
                return Err(fmt_err(name, format!("byte offset {}", pos + 4), format!("uncompressed size {need} is over the limit of {} bytes", crate::limits::MAX_DECODED_BYTES)));
            }
            if need > csize.saturating_mul(90).saturating_add(64) {
                return Err(fmt_err(name, format!("byte offset {}", pos + 4), format!("uncompressed size {need} is impossible for {csize} bytes of LZF data")));
            }
            let soa = if need == 0 { Vec::new() } else {
                lzf::decompress(&body[8..8 + csize], need).map_err(|(off, msg)| {
                    fmt_err(name, format!("byte offset {}", pos + 8 + off), format!("bad LZF data: {msg}"))
                })?
            };
            // field-major -> point-major
            let mut aos = crate::limits::zeroed(need, name, "decompressed records")?;
            let mut base = 0usize;
            for f in &layout {
                let fb = f.size * f.count;
                for i in 0..n {
                    aos[i * record + f.offset..i * record + f.offset + fb].copy_from_slice(&soa[base + i * fb..base + (i + 1) * fb]);
                }
                base += fb * n;
            }
            rec_bytes = aos;
            (&rec_bytes, record)
        }
    };
    decode_records(records, stride, &layout, n, width, height, viewpoint, name)
}

fn parse_ascii_body(body: &[u8], base: usize, layout: &[Field], record: usize, n: usize, name: &str) -> Result<Vec<u8>> {
    let text = std::str::from_utf8(body).map_err(|e| fmt_err(name, format!("byte offset {}", base + e.valid_up_to()), "ASCII data is not valid text"))?;
    let values_per_point: usize = layout.iter().map(|f| f.count).sum();
    // every value takes at least one character and one separator: reject lying sizes before
    // allocating for them
    if n.saturating_mul(values_per_point.saturating_mul(2)) > body.len() + 1 {
        return Err(fmt_err(name, format!("byte offset {}", base + body.len()), format!("{} bytes of ASCII data cannot hold the {n} points the header declares", body.len())));
    }
    let mut out = crate::limits::zeroed(n.saturating_mul(record), name, "ASCII records")?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    for i in 0..n {
        let Some(line) = lines.next() else {
            return Err(fmt_err(name, format!("byte offset {}", base + body.len()), format!("ASCII data has {i} points, header declares {n}")));
        };
        let mut toks = line.split_whitespace();
        let rec = &mut out[i * record..(i + 1) * record];
        for f in layout {
            for c in 0..f.count {
                let Some(tok) = toks.next() else {
                    return Err(fmt_err(name, format!("data line {} (point {i})", i + 1), format!("{} values, expected {values_per_point}", line.split_whitespace().count())));
                };
                let at = f.offset + c * f.size;
                let bad = || fmt_err(name, format!("data line {} (point {i}, field {})", i + 1, f.name), format!("{tok:?} is not a valid {}{}", f.kind as char, f.size));
                match (f.kind, f.size) {
                    (b'F', 4) => rec[at..at + 4].copy_from_slice(&(parse_f64(tok).ok_or_else(bad)? as f32).to_le_bytes()),
                    (b'F', 8) => rec[at..at + 8].copy_from_slice(&parse_f64(tok).ok_or_else(bad)?.to_le_bytes()),
                    (b'U', s) => {
                        let v: u64 = tok.parse().map_err(|_| bad())?;
                        if s < 8 && v >> (8 * s) != 0 {
                            return Err(bad());
                        }
                        rec[at..at + s].copy_from_slice(&v.to_le_bytes()[..s]);
                    }
                    (_, s) => {
                        let v: i64 = tok.parse().map_err(|_| bad())?;
                        rec[at..at + s].copy_from_slice(&v.to_le_bytes()[..s]);
                    }
                }
            }
        }
    }
    Ok(out)
}

fn parse_f64(tok: &str) -> Option<f64> {
    match tok {
        "nan" | "NaN" | "-nan" | "NAN" | "-NaN" => Some(f64::NAN),
        "inf" | "Inf" => Some(f64::INFINITY),
        "-inf" | "-Inf" => Some(f64::NEG_INFINITY),
        _ => tok.parse::<f64>().ok(),
    }
}

fn read_f(rec: &[u8], f: &Field) -> f32 {
    let b = &rec[f.offset..];
    match (f.kind, f.size) {
        (b'F', 4) => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        (b'F', 8) => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]) as f32,
        _ => read_u(rec, f) as f32,
    }
}

fn read_u(rec: &[u8], f: &Field) -> u64 {
    let b = &rec[f.offset..f.offset + f.size];
    let mut v = [0u8; 8];
    v[..f.size].copy_from_slice(b);
    u64::from_le_bytes(v)
}

#[allow(clippy::too_many_arguments)]
fn decode_records(recs: &[u8], stride: usize, layout: &[Field], n: usize, width: usize, height: usize, viewpoint: [f64; 7], name: &str) -> Result<PointCloud> {
    let find = |k: &str| layout.iter().find(|f| f.name == k);
    let (Some(fx), Some(fy), Some(fz)) = (find("x"), find("y"), find("z")) else {
        return Err(fmt_err(name, "header (FIELDS)", "fields x, y and z are required"));
    };
    for f in [fx, fy, fz] {
        if f.kind != b'F' {
            return Err(fmt_err(name, "header (TYPE)", format!("field {} must be of type F", f.name)));
        }
    }
    let mut points = Vec::with_capacity(n);
    for i in 0..n {
        let r = &recs[i * stride..(i + 1) * stride];
        points.push([read_f(r, fx), read_f(r, fy), read_f(r, fz)]);
    }
    let rgba = find("rgba").or_else(|| find("rgb")).map(|f| {
        (0..n)
            .map(|i| {
                let r = &recs[i * stride..(i + 1) * stride];
                if f.size == 4 { read_u(r, f) as u32 } else { read_f(r, f).to_bits() }
            })
            .collect::<Vec<u32>>()
    });
    let normals = match (find("normal_x"), find("normal_y"), find("normal_z")) {
        (Some(a), Some(b), Some(c)) => Some(
            (0..n)
                .map(|i| {
                    let r = &recs[i * stride..(i + 1) * stride];
                    [read_f(r, a), read_f(r, b), read_f(r, c)]
                })
                .collect(),
        ),
        _ => None,
    };
    let curvature = find("curvature").map(|f| (0..n).map(|i| read_f(&recs[i * stride..(i + 1) * stride], f)).collect());
    let labels = find("label").map(|f| (0..n).map(|i| read_u(&recs[i * stride..(i + 1) * stride], f) as u32).collect());
    Ok(PointCloud { points, rgba, normals, curvature, labels, width, height, viewpoint })
}

/// Writes `cloud` as PCD v0.7 with the given encoding. Fields written: `x y z`, then `rgba`,
/// `normal_x normal_y normal_z`, `curvature`, `label` where present.
pub fn write_pcd(path: impl AsRef<Path>, cloud: &PointCloud, data: PcdData) -> Result<()> {
    let p = path.as_ref();
    let bytes = encode_pcd(cloud, data)?;
    std::fs::write(p, bytes).map_err(|source| Error::Io { path: p.display().to_string(), source })
}

/// Encodes `cloud` as PCD bytes.
pub fn encode_pcd(cloud: &PointCloud, data: PcdData) -> Result<Vec<u8>> {
    cloud.validate()?;
    let n = cloud.len();
    // (name, type, per-point writer as f32 bits or u32)
    let mut names = vec!["x", "y", "z"];
    let mut types = vec!["F", "F", "F"];
    let mut cols: Vec<Box<dyn Fn(usize) -> ([u8; 4], String) + '_>> = Vec::new();
    let fcol = |v: f32| (v.to_le_bytes(), fmt_f32(v));
    for k in 0..3 {
        cols.push(Box::new(move |i| fcol(cloud.points[i][k])));
    }
    if let Some(c) = &cloud.rgba {
        names.push("rgba");
        types.push("U");
        cols.push(Box::new(move |i| (c[i].to_le_bytes(), c[i].to_string())));
    }
    if let Some(nr) = &cloud.normals {
        for (k, nm) in ["normal_x", "normal_y", "normal_z"].into_iter().enumerate() {
            names.push(nm);
            types.push("F");
            cols.push(Box::new(move |i| fcol(nr[i][k])));
        }
    }
    if let Some(c) = &cloud.curvature {
        names.push("curvature");
        types.push("F");
        cols.push(Box::new(move |i| fcol(c[i])));
    }
    if let Some(l) = &cloud.labels {
        names.push("label");
        types.push("U");
        cols.push(Box::new(move |i| (l[i].to_le_bytes(), l[i].to_string())));
    }
    let nf = names.len();
    let vp = cloud.viewpoint;
    let mut out = format!(
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {}\nHEIGHT {}\nVIEWPOINT {} {} {} {} {} {} {}\nPOINTS {n}\nDATA {}\n",
        names.join(" "),
        vec!["4"; nf].join(" "),
        types.join(" "),
        vec!["1"; nf].join(" "),
        cloud.width,
        cloud.height,
        vp[0], vp[1], vp[2], vp[3], vp[4], vp[5], vp[6],
        match data { PcdData::Ascii => "ascii", PcdData::Binary => "binary", PcdData::BinaryCompressed => "binary_compressed" }
    )
    .into_bytes();
    match data {
        PcdData::Ascii => {
            let mut s = String::with_capacity(n * nf * 12);
            for i in 0..n {
                for (k, c) in cols.iter().enumerate() {
                    if k > 0 {
                        s.push(' ');
                    }
                    s.push_str(&c(i).1);
                }
                s.push('\n');
            }
            out.extend_from_slice(s.as_bytes());
        }
        PcdData::Binary => {
            out.reserve(n * nf * 4);
            for i in 0..n {
                for c in &cols {
                    out.extend_from_slice(&c(i).0);
                }
            }
        }
        PcdData::BinaryCompressed => {
            let mut soa = Vec::with_capacity(n * nf * 4);
            for c in &cols {
                for i in 0..n {
                    soa.extend_from_slice(&c(i).0);
                }
            }
            let comp = lzf::compress(&soa);
            out.extend_from_slice(&(comp.len() as u32).to_le_bytes());
            out.extend_from_slice(&(soa.len() as u32).to_le_bytes());
            out.extend_from_slice(&comp);
        }
    }
    Ok(out)
}

fn fmt_f32(v: f32) -> String {
    if v.is_nan() { "nan".into() } else if v.is_infinite() { if v > 0.0 { "inf".into() } else { "-inf".into() } } else { format!("{v}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> PointCloud {
        let mut c = PointCloud::from_points(vec![[0.1, -0.2, 0.3], [f32::NAN, f32::NAN, f32::NAN], [1.5e-7, 2.0, -3.25]]);
        c.rgba = Some(vec![0xff102030, 0, 0xffffffff]);
        c.normals = Some(vec![[0.0, 0.0, 1.0]; 3]);
        c.curvature = Some(vec![0.01, 0.0, 0.5]);
        c.labels = Some(vec![1, 2, 30]);
        c.width = 3;
        c
    }

    fn same(a: &PointCloud, b: &PointCloud) {
        assert_eq!(a.len(), b.len());
        for (p, q) in a.points.iter().zip(&b.points) {
            for k in 0..3 {
                assert!(p[k].to_bits() == q[k].to_bits() || (p[k].is_nan() && q[k].is_nan()));
            }
        }
        assert_eq!(a.rgba, b.rgba);
        assert_eq!(a.labels, b.labels);
        assert_eq!(a.curvature, b.curvature);
    }

    #[test]
    fn roundtrip_all_encodings() {
        let c = sample();
        for d in [PcdData::Ascii, PcdData::Binary, PcdData::BinaryCompressed] {
            let bytes = encode_pcd(&c, d).unwrap();
            let back = parse_pcd(&bytes, "mem.pcd").unwrap();
            same(&c, &back);
        }
    }

    #[test]
    fn truncated_and_lying_files_error() {
        let c = sample();
        for d in [PcdData::Ascii, PcdData::Binary, PcdData::BinaryCompressed] {
            let bytes = encode_pcd(&c, d).unwrap();
            for cut in [10, bytes.len() / 2, bytes.len() - 3] {
                let r = parse_pcd(&bytes[..cut], "t.pcd");
                assert!(matches!(r, Err(Error::FileFormat { .. })), "{d:?} cut {cut}: {r:?}");
            }
        }
        let text = String::from_utf8(encode_pcd(&c, PcdData::Ascii).unwrap()).unwrap();
        let bad = text.replace("SIZE 4 4 4", "SIZE 4 4");
        let e = parse_pcd(bad.as_bytes(), "s.pcd").unwrap_err().to_string();
        assert!(e.contains("s.pcd") && e.contains("SIZE"), "{e}");
        let bad = text.replace("TYPE F", "TYPE Q");
        assert!(parse_pcd(bad.as_bytes(), "q.pcd").unwrap_err().to_string().contains("unknown type"));
        let bad = text.replace("POINTS 3", "POINTS 4");
        assert!(parse_pcd(bad.as_bytes(), "p.pcd").unwrap_err().to_string().contains("POINTS"));
    }
}
