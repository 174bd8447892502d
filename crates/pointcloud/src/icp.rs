//! Iterative Closest Point: point-to-point (Umeyama/Kabsch), point-to-plane (linearized least
//! squares) and generalized ICP (plane-to-plane, Segal et al. 2009), correspondences = nearest
//! target point closer than the maximum distance.
//!
//! Convergence as in PCL/Open3D: stop when the increment is below `transformation_epsilon`
//! (rotation angle in radians and translation in metres) or the relative change of the inlier
//! RMSE is below `relative_rmse`.

use nalgebra::{Matrix3, Matrix4, Matrix6, Vector3, Vector6};

use crate::dense_grid::DenseGrid;
use crate::kdtree::KdTree;
use crate::normals::{Neighbourhood, estimate_normals};
use crate::{Error, Point, Result, check_positive};

/// The error metric.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IcpMethod {
    /// Minimise point-to-point distances.
    PointToPoint,
    /// Minimise distances along the target normals.
    PointToPlane,
    /// Generalized ICP: each pair's offset weighted by the inverse of the sum of the two
    /// points' surface covariances (flat along their normals), source normals estimated from
    /// its 20 nearest neighbours.
    Generalized,
}

impl std::str::FromStr for IcpMethod {
    type Err = Error;

    /// Parses `"point_to_plane" | "point_to_point" | "generalized"`.
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "point_to_plane" => Ok(Self::PointToPlane),
            "point_to_point" => Ok(Self::PointToPoint),
            "generalized" => Ok(Self::Generalized),
            other => Err(Error::InvalidParameter(format!("method must be 'point_to_plane', 'point_to_point' or 'generalized', got {other:?}"))),
        }
    }
}

impl IcpMethod {
    /// Whether the target needs normals.
    #[must_use]
    pub fn needs_target_normals(self) -> bool {
        matches!(self, Self::PointToPlane | Self::Generalized)
    }
}

/// Thickness of generalized ICP's surface covariances relative to their extent in the plane
/// (the usual 1e-3).
const GICP_EPSILON: f64 = 1e-3;
/// Neighbours of a source point for its generalized-ICP normal.
const GICP_NEIGHBOURS: usize = 20;

/// Parameters of [`icp`].
#[derive(Debug, Clone, Copy)]
pub struct IcpParams {
    /// Correspondences farther than this are ignored, metres.
    pub max_correspondence_distance: f64,
    /// The metric.
    pub method: IcpMethod,
    /// Iteration limit.
    pub max_iterations: usize,
    /// Stop when the increment's rotation (rad) and translation (m) are both below this.
    pub transformation_epsilon: f64,
    /// Stop when the inlier RMSE changes by less than this fraction.
    pub relative_rmse: f64,
}

impl Default for IcpParams {
    fn default() -> Self {
        Self { max_correspondence_distance: 0.05, method: IcpMethod::PointToPlane, max_iterations: 50, transformation_epsilon: 1e-8, relative_rmse: 1e-7 }
    }
}

/// Result of [`icp`].
#[derive(Debug, Clone)]
pub struct IcpResult {
    /// `T_target_source`, 4x4 row-major, metres.
    pub transform: [[f64; 4]; 4],
    /// Fraction of source points with a correspondence after the final transform.
    pub fitness: f64,
    /// RMSE of the corresponding distances after the final transform, metres.
    pub inlier_rmse: f64,
    /// Iterations run.
    pub iterations: usize,
    /// True when a convergence criterion was met before `max_iterations`.
    pub converged: bool,
}

fn apply(t: &Matrix4<f64>, p: &Point) -> Vector3<f64> {
    let v = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
    t.fixed_view::<3, 3>(0, 0) * v + t.fixed_view::<3, 1>(0, 3)
}

/// A registration target prepared once — its points, normals (for point-to-plane) and kd-tree —
/// so that many alignments against the same model (recognition tries several hypotheses per
/// cluster) do not rebuild them each time.
#[derive(Debug, Clone)]
pub struct IcpTarget {
    points: Vec<Point>,
    normals: Option<Vec<Point>>,
    tree: KdTree,
    /// Dense grid of cells about two point spacings wide, for the nearest neighbour near the
    /// previous correspondence (most queries once ICP settles); `None` for a degenerate target.
    near: Option<DenseGrid>,
}

impl IcpTarget {
    /// Prepares `points` (metres). `normals` are used for point-to-plane; with `None` and
    /// `with_normals`, they are estimated (30 nearest neighbours, as [`icp`] does).
    pub fn new(points: &[Point], normals: Option<&[Point]>, with_normals: bool) -> Result<Self> {
        if let Some(n) = normals {
            if n.len() != points.len() {
                return Err(Error::InvalidInput(format!("{} target points but {} normals", points.len(), n.len())));
            }
        }
        let normals = match normals {
            Some(n) => Some(n.to_vec()),
            None if with_normals => Some(estimate_normals(points, points, Neighbourhood::Knn(30), [0.0; 3], false)?.0),
            None => None,
        };
        let tree = KdTree::new(points);
        let cell = tree.median_leaf_extent() / 2.0;
        let near = if cell > 0.0 { DenseGrid::new(points, cell) } else { None };
        Ok(Self { points: points.to_vec(), normals, tree, near })
    }

    /// Number of target points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when there are no target points.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Whether point-to-plane can run against it.
    #[must_use]
    pub fn has_normals(&self) -> bool {
        self.normals.is_some()
    }
}

/// Aligns `source` to `target`, starting from `init` (identity when `None`). Point-to-plane
/// uses `target_normals` or estimates them (30 nearest neighbours).
pub fn icp(source: &[Point], target: &[Point], target_normals: Option<&[Point]>, init: Option<[[f64; 4]; 4]>, params: &IcpParams) -> Result<IcpResult> {
    check_params(params)?;
    let prepared = IcpTarget::new(target, target_normals, params.method.needs_target_normals())?;
    icp_prepared(source, &prepared, init, params)
}

fn check_params(params: &IcpParams) -> Result<()> {
    check_positive("max_correspondence_distance", params.max_correspondence_distance)?;
    if params.max_iterations == 0 {
        return Err(Error::InvalidParameter("max_iterations must be >= 1".into()));
    }
    crate::limits::check_count("max_iterations", params.max_iterations, crate::limits::MAX_ICP_ITERATIONS)?;
    Ok(())
}

/// Fails unless `m` is a finite rigid transform: orthonormal rotation block with determinant
/// +1 (to 1e-4, float32 round-off passes) and last row `0 0 0 1`.
pub fn check_rigid(name: &str, m: &[[f64; 4]; 4]) -> Result<()> {
    if m.iter().flatten().any(|v| !v.is_finite()) {
        return Err(Error::InvalidInput(format!("{name} holds NaN or infinite values")));
    }
    let r = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
    let off = (r.transpose() * r - nalgebra::Matrix3::identity()).abs().max();
    let det = r.determinant();
    let bottom = [m[3][0], m[3][1], m[3][2], m[3][3] - 1.0].iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    if off > 1e-4 || (det - 1.0).abs() > 1e-4 || bottom > 1e-9 {
        return Err(Error::InvalidInput(format!(
            "{name} is not a rigid transform (|R^T R - I| = {off:.2e}, det R = {det:.6}, last row {:?})",
            m[3]
        )));
    }
    Ok(())
}

/// Source points in the coarse phase of [`icp_prepared`].
const COARSE_POINTS: usize = 256;
/// The coarse phase ends when an increment turns less than this (radians) and moves less than
/// a tenth of it in metres (0.1 mm), or the RMSE changes by less than [`COARSE_RELATIVE_RMSE`].
const COARSE_EPSILON: f64 = 1e-3;
/// Relative RMSE change that ends the coarse phase (a looser one, 1 %, can stop it after a
/// first step that slides along the surface).
const COARSE_RELATIVE_RMSE: f64 = 1e-3;

/// [`icp`] against a target prepared once with [`IcpTarget::new`].
///
/// Coarse to fine: a source of more than `2 * COARSE_POINTS` points is first aligned by an
/// evenly strided subset of about [`COARSE_POINTS`] (the early iterations, where the
/// correspondences are far and their searches dear, cost a fraction), then by all points from
/// there under the given criteria, so the result is the full-resolution fixed point. Iterations
/// of both phases count towards `max_iterations`.
pub fn icp_prepared(source: &[Point], prepared: &IcpTarget, init: Option<[[f64; 4]; 4]>, params: &IcpParams) -> Result<IcpResult> {
    check_params(params)?;
    let src: Vec<Point> = source.iter().copied().filter(crate::is_finite).collect();
    let mut t = Matrix4::<f64>::identity();
    if let Some(m) = init {
        check_rigid("init", &m)?;
        for r in 0..4 {
            for c in 0..4 {
                t[(r, c)] = m[r][c];
            }
        }
    }
    let normals: Option<&[Point]> = match (params.method.needs_target_normals(), &prepared.normals) {
        (true, Some(n)) => Some(n),
        (true, None) => {
            return Err(Error::InvalidInput(format!("{:?} ICP needs a target prepared with normals", params.method)));
        }
        (false, _) => None,
    };
    // generalized ICP: the source's own surface normals
    let src_normals: Option<Vec<Point>> = if params.method == IcpMethod::Generalized {
        let k = GICP_NEIGHBOURS.min(src.len());
        if k < 3 {
            return Err(Error::InvalidInput(format!("generalized ICP needs at least 3 finite source points, got {}", src.len())));
        }
        Some(estimate_normals(&src, &src, Neighbourhood::Knn(k), [0.0; 3], false)?.0)
    } else {
        None
    };
    let aligner = Aligner { prepared, normals, generalized: params.method == IcpMethod::Generalized, md2: (params.max_correspondence_distance as f32).powi(2) };
    // the previous correspondence of each source point seeds (or spares) its next search
    let mut tracks = vec![Track::NONE; src.len()];
    let mut iterations = 0;
    if src.len() > 2 * COARSE_POINTS {
        let stride = src.len() / COARSE_POINTS;
        let coarse: Vec<Point> = src.iter().step_by(stride).copied().collect();
        let coarse_normals: Option<Vec<Point>> = src_normals.as_ref().map(|n| n.iter().step_by(stride).copied().collect());
        let mut coarse_tracks = vec![Track::NONE; coarse.len()];
        // at most half the budget, so that the full set always gets the rest
        let criteria = Criteria { max_iterations: params.max_iterations / 2, rotation: COARSE_EPSILON, translation: 0.1 * COARSE_EPSILON, relative_rmse: params.relative_rmse.max(COARSE_RELATIVE_RMSE) };
        let run = aligner.iterate(&coarse, coarse_normals.as_deref(), &mut coarse_tracks, t, criteria);
        (t, iterations) = (run.transform, run.iterations);
        // each point starts its search from the correspondence of the coarse point it follows
        for (i, tr) in tracks.iter_mut().enumerate() {
            tr.nearest = coarse_tracks[(i / stride).min(coarse_tracks.len() - 1)].nearest;
        }
    }
    let criteria = Criteria {
        // what the coarse phase left of the budget (none: the full set is only evaluated)
        max_iterations: params.max_iterations.saturating_sub(iterations),
        rotation: params.transformation_epsilon,
        translation: params.transformation_epsilon,
        relative_rmse: params.relative_rmse,
    };
    let run = aligner.iterate(&src, src_normals.as_deref(), &mut tracks, t, criteria);
    let mut transform = [[0.0; 4]; 4];
    for r in 0..4 {
        for c in 0..4 {
            transform[r][c] = run.transform[(r, c)];
        }
    }
    Ok(IcpResult { transform, fitness: run.fitness, inlier_rmse: run.inlier_rmse, iterations: iterations + run.iterations, converged: run.converged })
}

/// Point-to-point increment (Kabsch/Umeyama on the matched pairs); `None` if degenerate.
fn point_to_point_step(usable: &[&Correspondence], tv: impl Fn(u32) -> Vector3<f64>) -> Option<Matrix4<f64>> {
    let n = usable.len() as f64;
    let ms = usable.iter().fold(Vector3::zeros(), |a, e| a + e.2) / n;
    let mt = usable.iter().fold(Vector3::zeros(), |a, e| a + tv(e.1)) / n;
    let mut h = Matrix3::<f64>::zeros();
    for e in usable {
        h += (e.2 - ms) * (tv(e.1) - mt).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (vt.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = vt.transpose() * d * u.transpose();
    let tr = mt - r * ms;
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&tr);
    Some(m)
}

/// Point-to-plane increment (linearised small rotation, least squares over the matched pairs'
/// plane distances); `None` if degenerate.
fn point_to_plane_step(usable: &[&Correspondence], tv: impl Fn(u32) -> Vector3<f64>, nrm: &[Point]) -> Option<Matrix4<f64>> {
    // the normal equations' upper triangle (21 of 36 products) and right-hand side
    let mut ata = [0.0f64; 21];
    let mut atb = [0.0f64; 6];
    for e in usable {
        let nn = nrm[e.1 as usize];
        let n = Vector3::new(f64::from(nn[0]), f64::from(nn[1]), f64::from(nn[2]));
        let s = e.2;
        let r = (s - tv(e.1)).dot(&n);
        let c = s.cross(&n);
        let j = [c.x, c.y, c.z, n.x, n.y, n.z];
        let mut k = 0;
        for a in 0..6 {
            for b in a..6 {
                ata[k] += j[a] * j[b];
                k += 1;
            }
            atb[a] -= j[a] * r;
        }
    }
    let mut a = Matrix6::<f64>::zeros();
    let mut k = 0;
    for i in 0..6 {
        for l in i..6 {
            a[(i, l)] = ata[k];
            a[(l, i)] = ata[k];
            k += 1;
        }
    }
    let x = a.cholesky()?.solve(&Vector6::from_column_slice(&atb));
    let r = nalgebra::Rotation3::new(Vector3::new(x[0], x[1], x[2])).into_inner();
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&Vector3::new(x[3], x[4], x[5]));
    Some(m)
}

/// Generalized-ICP increment (Segal et al. 2009): each pair's offset `d` weighted by the
/// inverse of `C_t + R C_s Rᵀ`, where a point's covariance is flat along its normal,
/// `C = I − (1 − ε) n nᵀ` (ε = [`GICP_EPSILON`]) and `R` is the current rotation; Gauss–Newton
/// on a small rotation `ω` and translation `v` (`d ≈ d + ω × q + v` for the moved source point
/// `q`). `None` if degenerate.
fn generalized_step(usable: &[&Correspondence], tv: impl Fn(u32) -> Vector3<f64>, target_normals: &[Point], source_normals: &[Point], t: &Matrix4<f64>) -> Option<Matrix4<f64>> {
    let rot = t.fixed_view::<3, 3>(0, 0).into_owned();
    let vec3 = |p: &Point| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
    let mut h = Matrix6::<f64>::zeros();
    let mut g = Vector6::<f64>::zeros();
    for e in usable {
        let q = e.2;
        let d = q - tv(e.1);
        let (nt, ns) = (vec3(&target_normals[e.1 as usize]), rot * vec3(&source_normals[e.0]));
        let c = Matrix3::identity() * 2.0 - (nt * nt.transpose() + ns * ns.transpose()) * (1.0 - GICP_EPSILON);
        let m = c.try_inverse()?;
        // J = [-[q]x | I]: the offset's derivative by (ω, v)
        let mut j = nalgebra::Matrix3x6::<f64>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-q.cross_matrix()));
        j.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
        let mj = m * j;
        h += j.transpose() * mj;
        g += mj.transpose() * d;
    }
    let x = h.cholesky()?.solve(&(-g));
    let r = nalgebra::Rotation3::new(Vector3::new(x[0], x[1], x[2])).into_inner();
    let mut inc = Matrix4::identity();
    inc.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    inc.fixed_view_mut::<3, 1>(0, 3).copy_from(&Vector3::new(x[3], x[4], x[5]));
    Some(inc)
}

/// One source point's correspondence: source index, target index, transformed source point,
/// squared distance.
type Correspondence = (usize, u32, Vector3<f64>, f64);

/// What the last exact search for one source point found: the nearest target point, where the
/// query stood, and how far (metres) the query may move with that point staying the nearest
/// (half the gap to every other point). Once ICP settles the source moves by micrometres per
/// iteration, so most queries reuse their answer without a search.
#[derive(Debug, Clone, Copy)]
struct Track {
    nearest: u32,
    at: [f32; 3],
    slack: f32,
}

impl Track {
    const NONE: Self = Self { nearest: u32::MAX, at: [0.0; 3], slack: -1.0 };
}

/// When one ICP phase stops: after `max_iterations`, or when an increment turns less than
/// `rotation` (radians) and moves less than `translation` (metres), or the RMSE changes by less
/// than the fraction `relative_rmse`.
struct Criteria {
    max_iterations: usize,
    rotation: f64,
    translation: f64,
    relative_rmse: f64,
}

impl Criteria {
    /// Whether an increment turns and moves less than the thresholds.
    fn holds(&self, inc: &Matrix4<f64>) -> bool {
        // the angle from the skew part and the trace (acos of the trace alone is too coarse
        // near zero: 1e-16 off identity reads as 1.5e-8 rad)
        let r = inc.fixed_view::<3, 3>(0, 0);
        let w = Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]) / 2.0;
        let rot_angle = w.norm().atan2((r.trace() - 1.0) / 2.0);
        rot_angle < self.rotation && inc.fixed_view::<3, 1>(0, 3).norm() < self.translation
    }
}

/// What one ICP phase ended with.
struct Run {
    transform: Matrix4<f64>,
    iterations: usize,
    converged: bool,
    fitness: f64,
    inlier_rmse: f64,
}

/// The target side of an alignment.
struct Aligner<'a> {
    prepared: &'a IcpTarget,
    /// Target normals for point-to-plane and generalized ICP, `None` for point-to-point.
    normals: Option<&'a [Point]>,
    /// Generalized ICP (the source normals come with each phase's points).
    generalized: bool,
    /// Squared maximum correspondence distance, m².
    md2: f32,
}

impl Aligner<'_> {
    /// Nearest target point of each source point under `t` (exact; `tracks` are updated),
    /// into `out`.
    fn correspond(&self, src: &[Point], tracks: &mut [Track], t: &Matrix4<f64>, out: &mut Vec<Correspondence>) {
        let target = &self.prepared.points;
        out.clear();
        let mut prev = u32::MAX;
        for (i, (p, tr)) in src.iter().zip(tracks.iter_mut()).enumerate() {
            let q = apply(t, p);
            let qf = [q.x as f32, q.y as f32, q.z as f32];
            let found = if tr.slack >= 0.0 && crate::grid::dist2(&qf, &tr.at) <= tr.slack * tr.slack {
                // still the nearest: every other point was more than 2 * slack farther
                let d2 = crate::grid::dist2(&target[tr.nearest as usize], &qf);
                (d2 < self.md2).then_some(tr.nearest)
            } else {
                // the closer of its own last answer and the previous source point's (a neighbour
                // in the cloud, so usually near: the first searches start close too)
                let d2_of = |j: u32| (j, crate::grid::dist2(&target[j as usize], &qf));
                let hint = [tr.nearest, prev].into_iter().filter(|&j| j != u32::MAX).map(d2_of).min_by(|a, b| a.1.total_cmp(&b.1));
                // near the previous correspondence the grid answers exactly from a few cells
                // (with room to move); far from it (or without one) the tree searches
                let near = match (hint, &self.prepared.near) {
                    (Some(b), Some(g)) if b.1 < self.md2 => g.nearest_within(&qf, b, 3),
                    _ => None,
                };
                *tr = match near {
                    Some(((j, d2), other)) => Track { nearest: j, at: qf, slack: 0.49 * (other.sqrt() - d2.sqrt()) - 1e-6 },
                    None => match self.prepared.tree.nearest_from(&qf, self.md2, hint) {
                        Some((j, _)) => Track { nearest: j, at: qf, slack: -1.0 },
                        None => Track::NONE,
                    },
                };
                (tr.nearest != u32::MAX).then_some(tr.nearest)
            };
            if let Some(j) = found {
                prev = j;
                let tp = target[j as usize];
                let d2 = (q - Vector3::new(f64::from(tp[0]), f64::from(tp[1]), f64::from(tp[2]))).norm_squared();
                out.push((i, j, q, d2));
            }
        }
    }

    /// ICP iterations from `t` until the `criteria` hold.
    fn iterate(&self, src: &[Point], src_normals: Option<&[Point]>, tracks: &mut [Track], mut t: Matrix4<f64>, criteria: Criteria) -> Run {
        let target = &self.prepared.points;
        let stats = |c: &[Correspondence]| -> (f64, f64) {
            if c.is_empty() || src.is_empty() {
                return (0.0, 0.0);
            }
            (c.len() as f64 / src.len() as f64, (c.iter().map(|e| e.3).sum::<f64>() / c.len() as f64).sqrt())
        };
        let mut corr = Vec::with_capacity(src.len());
        self.correspond(src, tracks, &t, &mut corr);
        let (_, mut rmse) = stats(&corr);
        let mut iterations = 0;
        let mut converged = false;
        let mut prev_inc: Option<Matrix4<f64>> = None;
        while iterations < criteria.max_iterations {
            let usable: Vec<&Correspondence> = match (self.normals, src_normals) {
                (Some(n), Some(sn)) => corr.iter().filter(|e| crate::is_finite(&n[e.1 as usize]) && crate::is_finite(&sn[e.0])).collect(),
                (Some(n), None) => corr.iter().filter(|e| crate::is_finite(&n[e.1 as usize])).collect(),
                _ => corr.iter().collect(),
            };
            if usable.len() < 6 {
                break;
            }
            let tv = |j: u32| {
                let p = target[j as usize];
                Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
            };
            let Some(inc) = (match (self.normals, src_normals) {
                (Some(nrm), Some(sn)) if self.generalized => generalized_step(&usable, tv, nrm, sn, &t),
                (None, _) => point_to_point_step(&usable, tv),
                (Some(nrm), _) => point_to_plane_step(&usable, tv, nrm),
            }) else {
                break;
            };
            // a correspondence flipping back and forth makes a two-step cycle that more
            // iterations cannot leave: the increment undoes the previous one, so stop here
            if let Some(p) = prev_inc
                && criteria.holds(&(inc * p))
            {
                converged = true;
                break;
            }
            prev_inc = Some(inc);
            t = inc * t;
            iterations += 1;
            self.correspond(src, tracks, &t, &mut corr);
            let (_, new_rmse) = stats(&corr);
            let rel = if rmse > 0.0 { (rmse - new_rmse).abs() / rmse } else { 0.0 };
            rmse = new_rmse;
            if criteria.holds(&inc) || rel < criteria.relative_rmse || new_rmse == 0.0 {
                converged = true;
                break;
            }
        }
        let (fitness, inlier_rmse) = stats(&corr);
        Run { transform: t, iterations, converged, fitness, inlier_rmse }
    }
}


#[cfg(test)]
mod tests {
    use super::*;

    /// A bumpy 60 x 60 surface (3600 points: the coarse phase runs) moved by 2 cm.
    fn surface() -> (Vec<Point>, Vec<Point>) {
        let t: Vec<Point> = (0..3600).map(|i| {
            let (x, y) = ((i % 60) as f32 * 0.004, (i / 60) as f32 * 0.004);
            [x, y, 0.01 * (x * 40.0).sin() * (y * 30.0).cos()]
        }).collect();
        let s = t.iter().map(|p| [p[0] + 0.02, p[1] - 0.01, p[2] + 0.005]).collect();
        (s, t)
    }

    #[test]
    fn reused_correspondences_are_the_exact_nearest() {
        // the source creeps over the target in small steps (as ICP does once it settles): every
        // correspondence, reused or searched, is at the brute-force nearest distance
        let (s, t) = surface();
        let prepared = IcpTarget::new(&t, None, false).unwrap();
        let aligner = Aligner { prepared: &prepared, normals: None, generalized: false, md2: 0.05f32 * 0.05 };
        let mut tracks = vec![Track::NONE; s.len()];
        let mut out = Vec::new();
        let mut reused = 0;
        for step in 0..12 {
            let mut m = Matrix4::identity();
            let a = 1e-3 * f64::from(step);
            m.fixed_view_mut::<3, 3>(0, 0).copy_from(nalgebra::Rotation3::new(Vector3::new(0.0, 0.0, a)).matrix());
            m[(0, 3)] = -0.02 + 2e-4 * f64::from(step);
            let before: Vec<f32> = tracks.iter().map(|tr| tr.slack).collect();
            aligner.correspond(&s, &mut tracks, &m, &mut out);
            assert_eq!(out.len(), s.len());
            for &(i, j, q, _) in &out {
                let qf = [q.x as f32, q.y as f32, q.z as f32];
                let want = t.iter().map(|p| crate::grid::dist2(p, &qf)).fold(f32::MAX, f32::min);
                assert_eq!(crate::grid::dist2(&t[j as usize], &qf), want, "step {step}, point {i}");
                reused += usize::from(before[i] >= 0.0 && tracks[i].at != qf);
            }
        }
        assert!(reused > s.len(), "only {reused} correspondences reused");
    }

    #[test]
    fn coarse_to_fine_converges_and_keeps_the_iteration_budget() {
        let (s, t) = surface();
        // point-to-plane recovers the shift (point-to-point slides slowly on such a surface)
        let r = icp(&s, &t, None, None, &IcpParams::default()).unwrap();
        assert!(r.inlier_rmse < 1e-4, "rmse {}", r.inlier_rmse);
        assert!((r.transform[0][3] + 0.02).abs() < 1e-4 && (r.transform[1][3] - 0.01).abs() < 1e-4, "{:?}", r.transform);
        // generalized ICP recovers it too
        let g = icp(&s, &t, None, None, &IcpParams { method: IcpMethod::Generalized, ..Default::default() }).unwrap();
        assert!(g.inlier_rmse < 1e-4, "gicp rmse {}", g.inlier_rmse);
        assert!((g.transform[0][3] + 0.02).abs() < 1e-4 && (g.transform[1][3] - 0.01).abs() < 1e-4, "{:?}", g.transform);
        for method in [IcpMethod::PointToPlane, IcpMethod::PointToPoint, IcpMethod::Generalized] {
            for budget in [1, 2, 5] {
                let r = icp(&s, &t, None, None, &IcpParams { method, max_iterations: budget, ..Default::default() }).unwrap();
                assert!(r.iterations <= budget, "{method:?}: {} iterations for a budget of {budget}", r.iterations);
            }
        }
    }
}
