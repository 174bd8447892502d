//! Wavefront OBJ meshes: `v x y z` vertices and `f i j k ...` faces (`i`, `i/t`, `i/t/n` or
//! `i//n`; negative indices count back from the last vertex), polygons fan-triangulated. Other
//! statements (normals, texture coordinates, groups, materials) are read past.

use crate::{Error, Result};

fn fmt_err(path: &str, line: usize, message: impl Into<String>) -> Error {
    Error::FileFormat { path: path.to_string(), location: format!("line {line}"), message: message.into() }
}

/// A triangle mesh from OBJ text: vertices as read (file units) and faces, every index checked
/// against the vertices; `name` is used in error messages.
pub fn parse_obj_mesh(text: &str, name: &str) -> Result<(Vec<[f64; 3]>, Vec<[u32; 3]>)> {
    let mut vertices: Vec<[f64; 3]> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut poly: Vec<u32> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let mut toks = line.split_whitespace();
        match toks.next() {
            Some("v") => {
                let c: Vec<f64> = toks.take(3).map(|t| t.parse::<f64>().map_err(|_| fmt_err(name, line_no, format!("vertex coordinate {t:?} is not a number")))).collect::<Result<_>>()?;
                let [x, y, z] = c[..] else {
                    return Err(fmt_err(name, line_no, "vertex needs 3 coordinates"));
                };
                vertices.push([x, y, z]);
            }
            Some("f") => {
                poly.clear();
                for t in toks {
                    let first = t.split('/').next().unwrap_or("");
                    let k: i64 = first.parse().map_err(|_| fmt_err(name, line_no, format!("face index {first:?} is not an integer")))?;
                    // positive: absolute (checked at the end); negative: back from the last vertex so far
                    let idx = if k > 0 { k - 1 } else { vertices.len() as i64 + k };
                    let idx = u32::try_from(idx).ok().filter(|_| k != 0).ok_or_else(|| fmt_err(name, line_no, format!("face index {k} refers to no vertex")))?;
                    poly.push(idx);
                }
                if poly.len() < 3 {
                    return Err(fmt_err(name, line_no, "face needs 3 vertices"));
                }
                faces.extend((1..poly.len() - 1).map(|j| [poly[0], poly[j], poly[j + 1]]));
            }
            _ => {}
        }
    }
    if let Some(bad) = faces.iter().flatten().find(|&&i| i as usize >= vertices.len()) {
        return Err(Error::FileFormat { path: name.to_string(), location: "faces".into(), message: format!("face index {} is not a vertex (the file has {} vertices)", bad + 1, vertices.len()) });
    }
    Ok((vertices, faces))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faces_are_fanned_and_checked() {
        let text = "# quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1/1/1 2//1 3 -1\n";
        let (v, f) = parse_obj_mesh(text, "q.obj").unwrap();
        assert_eq!(v.len(), 4);
        assert_eq!(f, vec![[0, 1, 2], [0, 2, 3]]);
        for bad in ["v 0 0\n", "v 0 0 x\n", "v 0 0 0\nf 1 2\n", "v 0 0 0\nf 1 1 100000000000000000000\n", "v 0 0 0\nf 1 1 2\n", "f 0 1 2\n"] {
            let e = parse_obj_mesh(bad, "b.obj").unwrap_err().to_string();
            assert!(e.contains("b.obj: "), "{e}");
        }
    }
}
