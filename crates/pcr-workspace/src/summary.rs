//! What a sweep found, in a form that merges exactly in any order: counts, maxima, sums
//! in integer units (nN, nm), and the voxel occupancy of the converged end-effector
//! positions with the least strain seen in each voxel.
//!
//! Volume method: the end-effector positions of the converged poses are binned into
//! cubic voxels aligned to the base frame's origin; the volume is the number of occupied
//! voxels times the voxel volume, and a voxel is under a strain limit when some pose in
//! it is. Voxels are stored at half the stated edge `h`; the volume is reported at `h`,
//! and at `h/2` and `2h` as the estimate of the resolution error (too fine a voxel leaves
//! holes between samples, too coarse a one swells the boundary).

use std::collections::{BTreeMap, HashSet};

use nalgebra::Vector3;
use pcr_model::FailureKind;
use serde::{Deserialize, Serialize};

/// One integer unit of the force sums, N (exact sums in any order, to 1 nN per term).
const FORCE_UNIT_N: f64 = 1e-9;
/// One integer unit of the position sums, m.
const POSITION_UNIT_M: f64 = 1e-9;

/// The mergeable summary of some blocks of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Edge of the stored voxels, m: half the stated resolution.
    pub fine_edge_m: f64,
    /// Samples solved.
    pub poses: u64,
    /// Samples whose forward solve converged on the branch connected to home.
    pub converged: u64,
    /// Of those, the ones reached only in smaller steps or along the line from home (the
    /// step from the neighbour failed or jumped to another branch).
    pub subdivided: u64,
    /// Of the converged, the equilibria that are not stable with the actuators held (past
    /// a limit point: the robot would leave them on its own).
    pub unstable: u64,
    /// Samples not reached on that branch, by reason: the solver's, or `branch_jump`
    /// (every step size landed on another equilibrium branch).
    pub failures: BTreeMap<String, u64>,
    /// Largest bending strain of any leg over the converged poses.
    pub max_strain: f64,
    /// Largest actuator force magnitude `|tau_i|` over the converged poses, N.
    pub max_actuator_force_n: f64,
    /// Sum of `|tau_i|` over every leg of every converged pose, nN.
    pub force_sum_nn: u128,
    /// Sum over converged poses of the pose's largest `|tau_i|`, nN.
    pub pose_max_force_sum_nn: u128,
    /// Legs in each pose (the divisor of the mean force).
    pub legs: u64,
    /// Sum of the converged end-effector positions, nm.
    pub position_sum_nm: [i128; 3],
    /// Occupied voxels (integer coordinates at `fine_edge_m`) and the least maximum
    /// strain of a pose in each.
    #[serde(with = "voxel_list")]
    pub voxels: BTreeMap<[i32; 3], f64>,
}

/// A volume by voxel occupancy at a stated voxel edge, with the same at half and double
/// the edge.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Volume {
    /// The stated voxel edge `h`, m.
    pub edge_m: f64,
    /// Volume at `h`, m^3.
    pub m3: f64,
    /// Volume at `h/2`, m^3.
    pub half_edge_m3: f64,
    /// Volume at `2h`, m^3.
    pub double_edge_m3: f64,
}

impl Volume {
    /// The resolution error estimate: the larger change when the voxel edge is halved or
    /// doubled, m^3.
    pub fn error_m3(&self) -> f64 {
        (self.half_edge_m3 - self.m3)
            .abs()
            .max((self.double_edge_m3 - self.m3).abs())
    }
}

/// Reachable and strain-limited volume at one strain limit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Volumes {
    /// The strain limit (a fraction, 0.025 = 2.5 %).
    pub strain_limit: f64,
    /// Every converged position.
    pub reachable: Volume,
    /// Positions of poses whose maximum strain is at most `strain_limit`.
    pub strain_limited: Volume,
}

impl Summary {
    /// An empty summary storing voxels of `fine_edge_m`, for poses of `legs` legs.
    pub fn new(fine_edge_m: f64, legs: usize) -> Self {
        Summary {
            fine_edge_m,
            poses: 0,
            converged: 0,
            subdivided: 0,
            unstable: 0,
            failures: BTreeMap::new(),
            max_strain: 0.0,
            max_actuator_force_n: 0.0,
            force_sum_nn: 0,
            pose_max_force_sum_nn: 0,
            legs: legs as u64,
            position_sum_nm: [0; 3],
            voxels: BTreeMap::new(),
        }
    }

    /// Counts a converged pose: its end-effector position, largest leg strain and
    /// actuator forces; `subdivided` if it took smaller steps than the grid's.
    pub fn add_converged(
        &mut self,
        position_m: &Vector3<f64>,
        max_strain: f64,
        tau_n: impl Iterator<Item = f64>,
        subdivided: bool,
    ) {
        self.poses += 1;
        self.converged += 1;
        self.subdivided += u64::from(subdivided);
        self.max_strain = self.max_strain.max(max_strain);
        let mut pose_max = 0.0_f64;
        for tau in tau_n {
            pose_max = pose_max.max(tau.abs());
            self.force_sum_nn += (tau.abs() / FORCE_UNIT_N).round() as u128;
        }
        self.max_actuator_force_n = self.max_actuator_force_n.max(pose_max);
        self.pose_max_force_sum_nn += (pose_max / FORCE_UNIT_N).round() as u128;
        for (sum, x) in self.position_sum_nm.iter_mut().zip(position_m.iter()) {
            *sum += (x / POSITION_UNIT_M).round() as i128;
        }
        let key = position_m.map(|x| (x / self.fine_edge_m).floor() as i32);
        let least = self
            .voxels
            .entry([key.x, key.y, key.z])
            .or_insert(max_strain);
        *least = least.min(max_strain);
    }

    /// Counts a pose that was not reached, by the reason's name ([`failure_name`], or
    /// `branch_jump`).
    pub fn add_failure(&mut self, reason: &str) {
        self.poses += 1;
        *self.failures.entry(reason.to_owned()).or_default() += 1;
    }

    /// Adds `other` (of the same voxel edge and leg count) to this summary; the result does
    /// not depend on the order in which summaries are merged.
    pub fn merge(&mut self, other: &Summary) {
        self.poses += other.poses;
        self.converged += other.converged;
        self.subdivided += other.subdivided;
        self.unstable += other.unstable;
        for (kind, count) in &other.failures {
            *self.failures.entry(kind.clone()).or_default() += count;
        }
        self.max_strain = self.max_strain.max(other.max_strain);
        self.max_actuator_force_n = self.max_actuator_force_n.max(other.max_actuator_force_n);
        // Saturating: a sweep's sums are far from the limits; only a damaged part file
        // reaches them, and must not overflow.
        self.force_sum_nn = self.force_sum_nn.saturating_add(other.force_sum_nn);
        self.pose_max_force_sum_nn =
            (self.pose_max_force_sum_nn).saturating_add(other.pose_max_force_sum_nn);
        for (sum, x) in self.position_sum_nm.iter_mut().zip(other.position_sum_nm) {
            *sum = sum.saturating_add(x);
        }
        for (key, strain) in &other.voxels {
            let least = self.voxels.entry(*key).or_insert(*strain);
            *least = least.min(*strain);
        }
    }

    /// Mean `|tau_i|` over every leg of every converged pose, N (0 with none).
    pub fn mean_actuator_force_n(&self) -> f64 {
        let terms = self.converged * self.legs;
        mean(self.force_sum_nn, terms) * FORCE_UNIT_N
    }

    /// Mean over converged poses of the pose's largest `|tau_i|`, N.
    pub fn mean_pose_max_force_n(&self) -> f64 {
        mean(self.pose_max_force_sum_nn, self.converged) * FORCE_UNIT_N
    }

    /// Mean converged end-effector position, m (zero with none).
    pub fn centroid_m(&self) -> Vector3<f64> {
        let n = self.converged.max(1) as f64;
        Vector3::from(self.position_sum_nm.map(|s| s as f64 / n * POSITION_UNIT_M))
    }

    /// Reachable and strain-limited volumes at `strain_limit`, at the stated voxel edge
    /// (twice the stored one).
    pub fn volumes(&self, strain_limit: f64) -> Volumes {
        Volumes {
            strain_limit,
            reachable: self.volume(f64::INFINITY),
            strain_limited: self.volume(strain_limit),
        }
    }

    fn volume(&self, strain_limit: f64) -> Volume {
        let at = |level: u32| {
            let edge = self.fine_edge_m * f64::from(1 << level);
            self.occupied(level, strain_limit) as f64 * edge.powi(3)
        };
        Volume {
            edge_m: 2.0 * self.fine_edge_m,
            m3: at(1),
            half_edge_m3: at(0),
            double_edge_m3: at(2),
        }
    }

    /// Voxels of edge `fine_edge_m * 2^level` holding a pose of at most `strain_limit`.
    fn occupied(&self, level: u32, strain_limit: f64) -> usize {
        let coarse = |i: i32| i.div_euclid(1 << level);
        let cells: HashSet<[i32; 3]> = self
            .voxels
            .iter()
            .filter(|(_, strain)| **strain <= strain_limit)
            .map(|(key, _)| key.map(coarse))
            .collect();
        cells.len()
    }

    /// Centres of the stored voxels, m, with their least strain (a point cloud of what
    /// the summary holds, for plots of merged sweeps).
    pub fn voxel_centres(&self) -> impl Iterator<Item = (Vector3<f64>, f64)> + '_ {
        self.voxels.iter().map(|(key, strain)| {
            let centre = Vector3::from(key.map(|i| (f64::from(i) + 0.5) * self.fine_edge_m));
            (centre, *strain)
        })
    }
}

fn mean(sum: u128, count: u64) -> f64 {
    if count == 0 {
        0.0
    } else {
        sum as f64 / count as f64
    }
}

/// The name of a solver failure in summaries and the per-pose CSV.
pub fn failure_name(kind: FailureKind) -> &'static str {
    match kind {
        FailureKind::MaxIterations => "max_iterations",
        FailureKind::Diverged => "diverged",
        FailureKind::Stalled => "stalled",
        FailureKind::Singular => "singular",
        FailureKind::InvalidInput => "invalid_input",
    }
}

/// Voxels as a list of `[[i, j, k], strain]` (JSON object keys must be strings).
mod voxel_list {
    use std::collections::BTreeMap;

    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(
        voxels: &BTreeMap<[i32; 3], f64>,
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        let list: Vec<(&[i32; 3], &f64)> = voxels.iter().collect();
        list.serialize(serializer)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(
        deserializer: D,
    ) -> Result<BTreeMap<[i32; 3], f64>, D::Error> {
        let list: Vec<([i32; 3], f64)> = Vec::deserialize(deserializer)?;
        Ok(list.into_iter().collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A box of 4 x 3 x 2 mm filled with points 0.1 mm apart has, at a 1 mm voxel aligned
    /// with it, the box's volume, and its strain-limited part the share under the limit.
    #[test]
    fn a_filled_box_has_its_volume() {
        let mut summary = Summary::new(0.5e-3, 1);
        for i in 0..40 {
            for j in 0..30 {
                for k in 0..20 {
                    let p = Vector3::new(i as f64, j as f64, k as f64) * 0.1e-3
                        + Vector3::repeat(0.05e-3);
                    // Strain grows with x: under 1 % for x < 2 mm.
                    summary.add_converged(&p, 0.005 * p.x / 1e-3, [1.0].into_iter(), false);
                }
            }
        }
        let v = summary.volumes(0.01);
        assert!((v.reachable.m3 - 24e-9).abs() < 1e-15, "{v:?}");
        assert!((v.reachable.half_edge_m3 - 24e-9).abs() < 1e-15);
        // At 2 mm the 3 mm side spans two voxels: 4 x 4 x 2.
        assert!((v.reachable.double_edge_m3 - 32e-9).abs() < 1e-15);
        assert!((v.reachable.error_m3() - 8e-9).abs() < 1e-15);
        assert!((v.strain_limited.m3 - 12e-9).abs() < 1e-15, "{v:?}");
        assert!((summary.mean_actuator_force_n() - 1.0).abs() < 1e-12);
        assert!((summary.centroid_m() - Vector3::new(2e-3, 1.5e-3, 1e-3)).norm() < 1e-9);
    }

    #[test]
    fn merging_is_order_independent() {
        let points = [(1.0, 0.01), (-2.5, 0.03), (3.7, 0.002), (1.1, 0.005)];
        let summary_of = |order: &[usize]| {
            let mut total = Summary::new(1e-3, 2);
            for &i in order {
                let mut one = Summary::new(1e-3, 2);
                let (x, strain) = points[i];
                let p = Vector3::new(x, 0.3 * x, -x) * 1e-3;
                one.add_converged(&p, strain, [x, -0.3 * x].into_iter(), i == 0);
                one.add_failure(failure_name(FailureKind::Stalled));
                total.merge(&one);
            }
            total
        };
        assert_eq!(summary_of(&[0, 1, 2, 3]), summary_of(&[3, 1, 0, 2]));
        let s = summary_of(&[0, 1, 2, 3]);
        assert_eq!((s.poses, s.converged, s.subdivided), (8, 4, 1));
        assert_eq!(s.failures["stalled"], 4);
        assert_eq!(s.max_actuator_force_n, 3.7);
        assert_eq!(s.voxels.len(), 4);
    }
}
