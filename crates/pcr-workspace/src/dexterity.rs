//! Dexterity over the workspace (seed Sec. 3.8.3, Fig. 3.14 d): at hub positions spread
//! uniformly through the reachable cloud, the range of orientations the poses near each
//! hub take in every direction.
//!
//! Method, as the seed's where it can be: hubs on a cubic grid of spacing
//! [`DexteritySettings::hub_spacing_m`]; the cluster of a hub is every reached pose within
//! [`DexteritySettings::radius_m`] of it (1 mm in the seed); its mean orientation is the
//! Karcher (geodesic) mean on SO(3); the angular displacement of each pose is the rotation
//! vector `log(R_mean^T R)`. The seed then takes the largest origin-centred sphere inside
//! the non-convex boundary of those displacements (Matlab's `boundary()`, shrink 0.5);
//! here the boundary is read by directions instead: for each of
//! [`DexteritySettings::directions`] directions spread evenly over the sphere (a
//! Fibonacci lattice), the reach is the farthest projection onto it of a displacement
//! within [`DexteritySettings::cone_rad`] of it, and the sphere's radius is the smallest
//! reach (the lattice's smallest refined by a pattern search on the sphere). With the default 90 deg cone the reach is the support function and the sphere
//! the largest one inside the convex hull (shrink 0 in `boundary()`'s terms: an upper
//! bound of the seed's metric); narrower cones follow a non-convex boundary, but need
//! dense clusters (an 8^6 sweep has about 30 poses per 1 mm hub, too few for 15 deg
//! cones). Like the seed's, the metric is set by the direction in which the range is
//! smallest.

use std::collections::HashMap;

use nalgebra::{UnitQuaternion, Vector3};
use rayon::prelude::*;

/// A reached pose: the end-effector position (m) and orientation.
pub type Pose = (Vector3<f64>, UnitQuaternion<f64>);

/// How hubs, clusters and the sphere are chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DexteritySettings {
    /// Spacing of the hub grid, m.
    pub hub_spacing_m: f64,
    /// Poses within this distance of a hub form its cluster, m.
    pub radius_m: f64,
    /// Clusters with fewer poses are not evaluated.
    pub min_poses: usize,
    /// Directions in which the range is read.
    pub directions: usize,
    /// Half-angle of the cone around each direction, rad (90 deg: the convex hull).
    pub cone_rad: f64,
}

impl Default for DexteritySettings {
    /// Hubs 1 mm apart, clusters within 1 mm (the seed's), at least 8 poses, 200
    /// directions (refined, [`inscribed_diameter`]), 90 deg cones (the convex hull).
    fn default() -> Self {
        DexteritySettings {
            hub_spacing_m: 1e-3,
            radius_m: 1e-3,
            min_poses: 8,
            directions: 200,
            cone_rad: std::f64::consts::FRAC_PI_2,
        }
    }
}

/// The dexterity at one hub.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hub {
    /// The hub's position, m.
    pub position_m: Vector3<f64>,
    /// Poses in its cluster.
    pub poses: usize,
    /// The cluster's Karcher mean orientation.
    pub mean: UnitQuaternion<f64>,
    /// Diameter of the largest origin-centred ball inside the angular displacements, rad.
    pub diameter_rad: f64,
    /// The largest displacement about the mean orientation's z axis either way, rad (the
    /// seed notes it is about three times the others).
    pub twist_range_rad: f64,
}

/// The Karcher mean of `rotations` (at least one): the rotation minimising the summed
/// squared geodesic distances, by the fixed-point iteration `R <- R exp(mean log(R^T R_i))`
/// from the first, until the update is below 1e-12 rad (at most 100 iterations).
pub fn karcher_mean(rotations: &[UnitQuaternion<f64>]) -> UnitQuaternion<f64> {
    let Some(first) = rotations.first() else {
        return UnitQuaternion::identity();
    };
    let mut mean = *first;
    for _ in 0..100 {
        let step = rotations
            .iter()
            .map(|r| (mean.inverse() * r).scaled_axis())
            .sum::<Vector3<f64>>()
            / rotations.len() as f64;
        mean *= UnitQuaternion::from_scaled_axis(step);
        if step.norm() < 1e-12 {
            break;
        }
    }
    mean
}

/// `count` unit vectors spread evenly over the sphere (a Fibonacci lattice).
pub fn sphere_directions(count: usize) -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..count)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / count as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f64;
            Vector3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

/// Diameter of the largest origin-centred ball inside the displacements `points` (rad),
/// read by `directions` with cones of half-angle `cone_rad`: twice the smallest reach,
/// the lattice's three smallest refined by a pattern search on the sphere (steps from
/// 0.1 rad down to 1e-5 rad), so the result does not hang on the lattice's spacing.
pub fn inscribed_diameter(
    points: &[Vector3<f64>],
    directions: &[Vector3<f64>],
    cone_rad: f64,
) -> f64 {
    let cos_cone = cone_rad.cos();
    let reach = |u: &Vector3<f64>| {
        points
            .iter()
            .filter(|p| p.norm() > 0.0 && p.dot(u) >= cos_cone * p.norm() - 1e-15)
            .map(|p| p.dot(u))
            .fold(0.0, f64::max)
    };
    let mut lattice: Vec<(f64, Vector3<f64>)> = directions.iter().map(|u| (reach(u), *u)).collect();
    lattice.sort_by(|a, b| a.0.total_cmp(&b.0));
    let smallest = lattice
        .iter()
        .take(3)
        .map(|&(value, u)| refine(&reach, u, value))
        .fold(f64::INFINITY, f64::min);
    match smallest.is_finite() {
        true => 2.0 * smallest,
        false => 0.0,
    }
}

/// A pattern search for the smallest `reach` near the unit vector `start` (where it is
/// `value`): moves along two tangents either way, halving the step when none helps.
fn refine(reach: &dyn Fn(&Vector3<f64>) -> f64, start: Vector3<f64>, value: f64) -> f64 {
    let (mut best, mut value) = (start, value);
    let mut step = 0.1;
    while step > 1e-5 {
        let helper = if best.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let t1 = best.cross(&helper).normalize();
        let t2 = best.cross(&t1);
        let moved = [t1, -t1, t2, -t2].into_iter().find_map(|t| {
            let candidate = (best + t * step).normalize();
            let v = reach(&candidate);
            (v < value).then_some((candidate, v))
        });
        match moved {
            Some((candidate, v)) => (best, value) = (candidate, v),
            None => step *= 0.5,
        }
    }
    value
}

/// The number of hubs [`hubs`] looks at (each is reported to its `progress`).
pub fn hub_count(poses: &[Pose], settings: &DexteritySettings) -> usize {
    hub_keys(poses, settings).len()
}

/// The hub grid's cells that hold a pose, sorted.
fn hub_keys(poses: &[Pose], settings: &DexteritySettings) -> Vec<[i64; 3]> {
    let mut keys: Vec<[i64; 3]> = poses
        .iter()
        .map(|(p, _)| p.map(|x| (x / settings.hub_spacing_m).round() as i64))
        .map(|k| [k.x, k.y, k.z])
        .collect();
    keys.sort_unstable();
    keys.dedup();
    keys
}

/// The dexterity at every hub of the cloud of reached poses `(position, orientation)`,
/// hubs in parallel (rayon); `progress` is called with the hubs finished since its last
/// call.
pub fn hubs(
    poses: &[Pose],
    settings: &DexteritySettings,
    progress: &(dyn Fn(u64) + Sync),
) -> Vec<Hub> {
    let cell = settings.radius_m;
    let key = |p: &Vector3<f64>| p.map(|x| (x / cell).floor() as i64);
    let mut bins: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    for (i, (p, _)) in poses.iter().enumerate() {
        let k = key(p);
        bins.entry([k.x, k.y, k.z]).or_default().push(i);
    }
    let directions = sphere_directions(settings.directions);
    hub_keys(poses, settings)
        .into_par_iter()
        .filter_map(|k| {
            let hub = Vector3::new(k[0] as f64, k[1] as f64, k[2] as f64) * settings.hub_spacing_m;
            let cluster = cluster(poses, &bins, &hub, settings.radius_m, &key);
            progress(1);
            (cluster.len() >= settings.min_poses)
                .then(|| evaluate(hub, &cluster, &directions, settings))
        })
        .collect()
}

/// The orientations of the poses within `radius` of `hub`.
fn cluster(
    poses: &[Pose],
    bins: &HashMap<[i64; 3], Vec<usize>>,
    hub: &Vector3<f64>,
    radius: f64,
    key: &(dyn Fn(&Vector3<f64>) -> Vector3<i64> + Sync),
) -> Vec<UnitQuaternion<f64>> {
    let centre = key(hub);
    let mut out = Vec::new();
    for dx in -1..=1 {
        for dy in -1..=1 {
            for dz in -1..=1 {
                let Some(members) = bins.get(&[centre.x + dx, centre.y + dy, centre.z + dz]) else {
                    continue;
                };
                out.extend(
                    members
                        .iter()
                        .filter(|&&i| (poses[i].0 - hub).norm() <= radius)
                        .map(|&i| poses[i].1),
                );
            }
        }
    }
    out
}

/// The dexterity of one hub's cluster.
fn evaluate(
    position_m: Vector3<f64>,
    cluster: &[UnitQuaternion<f64>],
    directions: &[Vector3<f64>],
    settings: &DexteritySettings,
) -> Hub {
    let mean = karcher_mean(cluster);
    let displacements: Vec<Vector3<f64>> = cluster
        .iter()
        .map(|r| (mean.inverse() * r).scaled_axis())
        .collect();
    let twist = |sign: f64| displacements.iter().map(|d| sign * d.z).fold(0.0, f64::max);
    Hub {
        position_m,
        poses: cluster.len(),
        mean,
        diameter_rad: inscribed_diameter(&displacements, directions, settings.cone_rad),
        twist_range_rad: twist(1.0) + twist(-1.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_karcher_mean_of_a_symmetric_set_is_its_centre() {
        let centre = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let set: Vec<_> = [
            Vector3::x(),
            -Vector3::x(),
            Vector3::y(),
            -Vector3::y(),
            Vector3::z() * 0.5,
            -Vector3::z() * 0.5,
        ]
        .iter()
        .map(|a| centre * UnitQuaternion::from_scaled_axis(a * 0.4))
        .collect();
        assert!(karcher_mean(&set).angle_to(&centre) < 1e-10);
        // Not the first element, where the iteration starts.
        assert!(set[0].angle_to(&centre) > 0.39);
    }

    /// Displacements filling a box of half-widths a, b, c hold a ball of radius
    /// min(a, b, c): the diameter is twice it, within the lattice's resolution.
    #[test]
    fn a_box_of_displacements_holds_a_ball_of_its_smallest_half_width() {
        let (a, b, c) = (0.3, 0.5, 0.9);
        let mut points = Vec::new();
        let n = 12;
        for i in 0..=n {
            for j in 0..=n {
                for k in 0..=n {
                    let f = |i: usize, h: f64| h * (2.0 * i as f64 / n as f64 - 1.0);
                    points.push(Vector3::new(f(i, a), f(j, b), f(k, c)));
                }
            }
        }
        let directions = sphere_directions(200);
        for cone in [15f64.to_radians(), std::f64::consts::FRAC_PI_2] {
            let d = inscribed_diameter(&points, &directions, cone);
            assert!((d - 2.0 * a).abs() < 0.05 * 2.0 * a, "{d}");
            // A lopsided set: nothing towards -x, the ball has no room.
            let half: Vec<_> = points.iter().filter(|p| p.x > 0.0).copied().collect();
            assert!(inscribed_diameter(&half, &directions, cone) < 0.1 * a);
        }
        // Sparse: the eight corners alone. Their convex hull is the box (the same ball);
        // 15 deg cones find no corner near an axis and leave no room.
        let corners: Vec<_> = points
            .iter()
            .filter(|p| p.x.abs() == a && p.y.abs() == b && p.z.abs() == c)
            .copied()
            .collect();
        assert_eq!(corners.len(), 8);
        let hull = inscribed_diameter(&corners, &directions, std::f64::consts::FRAC_PI_2);
        assert!((hull - 2.0 * a).abs() < 0.01 * 2.0 * a, "{hull}");
        assert_eq!(
            inscribed_diameter(&corners, &directions, 15f64.to_radians()),
            0.0
        );
    }

    #[test]
    fn fibonacci_directions_are_unit_and_balanced() {
        let dirs = sphere_directions(200);
        assert!(dirs.iter().all(|d| (d.norm() - 1.0).abs() < 1e-12));
        // Balanced: their mean is near the centre (each vector is of length 1).
        assert!(dirs.iter().sum::<Vector3<f64>>().norm() / 200.0 < 0.01);
    }

    /// Poses at one place, turned about x, y and z by up to +-0.2 rad each: one hub whose
    /// diameter is 0.4 rad (the box's smallest width) and twist range 0.4 rad.
    #[test]
    fn one_cluster_of_turned_poses_gives_its_range() {
        let mut poses = Vec::new();
        let n = 8;
        for i in 0..=n {
            for j in 0..=n {
                for k in 0..=n {
                    let f = |i: usize| 0.2 * (2.0 * i as f64 / n as f64 - 1.0);
                    let r = UnitQuaternion::from_scaled_axis(Vector3::new(f(i), f(j), f(k)));
                    poses.push((Vector3::new(1e-5, 2e-5, 40e-3), r));
                }
            }
        }
        let settings = DexteritySettings::default();
        assert_eq!(hub_count(&poses, &settings), 1);
        let found = hubs(&poses, &settings, &|_| {});
        assert_eq!(found.len(), 1);
        let hub = found[0];
        assert_eq!(hub.poses, poses.len());
        assert!(hub.mean.angle() < 1e-9);
        assert!(
            (hub.diameter_rad - 0.4).abs() < 0.03,
            "{}",
            hub.diameter_rad
        );
        assert!((hub.twist_range_rad - 0.4).abs() < 1e-9);
    }
}
