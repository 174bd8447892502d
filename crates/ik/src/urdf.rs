//! Serial chains from URDF (parsed by the `urdf-rs` crate).
//!
//! Revolute, continuous (revolute without limits), prismatic and fixed joints are supported;
//! floating, planar and spherical joints on the chain are rejected. The URDF must be a tree:
//! a link with two parent joints or a cycle is reported as malformed.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use nalgebra::{Unit, Vector3};

use crate::chain::{origin_xyz_rpy, Chain, Joint, JointKind};
use crate::error::{Error, Result};

/// Reads the chain `base` -> `tip` from a URDF file.
///
/// # Errors
/// `UrdfFormat` when the file cannot be read or parsed, or the chain is not a valid serial chain;
/// `InvalidParameter` when `base`/`tip` name no link of the file.
pub fn chain_from_urdf_file(path: impl AsRef<Path>, base: &str, tip: &str) -> Result<Chain> {
    let path = path.as_ref();
    use std::io::Read;
    let cannot = |e: std::io::Error| Error::UrdfFormat(format!("cannot read {}: {e}", path.display()));
    // read at most one byte over the limit (a device or pipe has no size to check first)
    let mut bytes = Vec::new();
    std::fs::File::open(path).map_err(cannot)?.take(crate::limits::MAX_URDF_BYTES as u64 + 1).read_to_end(&mut bytes).map_err(cannot)?;
    if bytes.len() > crate::limits::MAX_URDF_BYTES {
        return Err(Error::UrdfFormat(format!("{} is over the limit of {} bytes", path.display(), crate::limits::MAX_URDF_BYTES)));
    }
    let text = String::from_utf8(bytes).map_err(|e| Error::UrdfFormat(format!("{} is not UTF-8: {e}", path.display())))?;
    chain_from_urdf_str(&text, base, tip)
}

/// Reads the chain `base` -> `tip` from URDF text.
///
/// # Errors
/// As [`chain_from_urdf_file`].
pub fn chain_from_urdf_str(text: &str, base: &str, tip: &str) -> Result<Chain> {
    crate::limits::check_urdf_text(text)?;
    let robot = urdf_rs::read_from_string(text).map_err(|e| Error::UrdfFormat(format!("{e}")))?;
    let links: HashSet<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
    // child link -> joint; a link with two parents makes a loop / non-tree.
    let mut parent_joint: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
    for j in &robot.joints {
        for (role, link) in [("parent", &j.parent.link), ("child", &j.child.link)] {
            if !links.contains(link.as_str()) {
                return Err(Error::UrdfFormat(format!("joint {}: {role} link {link:?} is not defined", j.name)));
            }
        }
        if parent_joint.insert(j.child.link.as_str(), j).is_some() {
            return Err(Error::UrdfFormat(format!(
                "link {:?} has more than one parent joint (the URDF is not a tree: a kinematic loop)",
                j.child.link
            )));
        }
    }
    for (what, name) in [("base", base), ("tip", tip)] {
        if !links.contains(name) {
            return Err(Error::InvalidParameter(format!(
                "{what} link {name:?} is not in the URDF (links: {})",
                sorted(&links)
            )));
        }
    }
    // Walk from the tip up to the base.
    let mut chain_rev: Vec<&urdf_rs::Joint> = Vec::new();
    let mut link = tip;
    let mut seen: HashSet<&str> = HashSet::new();
    while link != base {
        if !seen.insert(link) {
            return Err(Error::UrdfFormat(format!("cycle through link {link:?}")));
        }
        let Some(j) = parent_joint.get(link) else {
            return Err(Error::UrdfFormat(format!(
                "no joint chain from {base:?} to {tip:?}: link {link:?} has no parent joint"
            )));
        };
        chain_rev.push(j);
        link = j.parent.link.as_str();
    }
    chain_rev.reverse();
    let mut joints = Vec::with_capacity(chain_rev.len());
    for j in chain_rev {
        let kind = match j.joint_type {
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => JointKind::Revolute,
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            urdf_rs::JointType::Fixed => JointKind::Fixed,
            ref other => {
                return Err(Error::UrdfFormat(format!(
                    "joint {}: unsupported type {other:?} (revolute, continuous, prismatic, fixed)",
                    j.name
                )));
            }
        };
        let axis = Vector3::from(j.axis.xyz.0);
        let axis = if kind == JointKind::Fixed {
            Vector3::z_axis()
        } else {
            let n = axis.norm();
            if !(n.is_finite() && n > 1e-12) {
                return Err(Error::UrdfFormat(format!("joint {}: zero or non-finite axis", j.name)));
            }
            Unit::new_normalize(axis)
        };
        let (lower, upper, velocity) = match (kind, &j.joint_type) {
            (JointKind::Fixed, _) => (0.0, 0.0, 0.0),
            (_, urdf_rs::JointType::Continuous) => (f64::NEG_INFINITY, f64::INFINITY, positive_or_inf(j.limit.velocity)),
            _ => {
                let (lo, hi) = (j.limit.lower, j.limit.upper);
                // URDF 1.0: revolute/prismatic without <limit> parse as 0..0; treat as unlimited.
                if lo == 0.0 && hi == 0.0 {
                    (f64::NEG_INFINITY, f64::INFINITY, positive_or_inf(j.limit.velocity))
                } else {
                    (lo, hi, positive_or_inf(j.limit.velocity))
                }
            }
        };
        if lower > upper || lower.is_nan() || upper.is_nan() {
            return Err(Error::UrdfFormat(format!("joint {}: lower limit {lower} above upper {upper}", j.name)));
        }
        let origin = origin_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0);
        if origin.to_homogeneous().iter().any(|v| !v.is_finite()) {
            return Err(Error::UrdfFormat(format!("joint {}: non-finite origin", j.name)));
        }
        joints.push(Joint { name: j.name.clone(), kind, origin, axis, lower, upper, velocity });
    }
    if joints.iter().all(|j| !j.is_movable()) {
        return Err(Error::UrdfFormat(format!("the chain {base:?} -> {tip:?} has no movable joint")));
    }
    Chain::new(joints, base, tip).map_err(|e| Error::UrdfFormat(e.to_string()))
}

fn positive_or_inf(v: f64) -> f64 {
    if v.is_finite() && v > 0.0 { v } else { f64::INFINITY }
}

fn sorted(set: &HashSet<&str>) -> String {
    let mut v: Vec<&str> = set.iter().copied().collect();
    v.sort_unstable();
    v.join(", ")
}
