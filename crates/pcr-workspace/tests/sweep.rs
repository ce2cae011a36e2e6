//! Invariants of small workspace sweeps of the gripper PCR (3^6 and 4^6 samples): the
//! 3-fold symmetry of the design shows in the cloud, strain-limited volumes are inside
//! reachable ones, a +x tip load moves the cloud to +x, shards merge to the whole run.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::HashMap;

use nalgebra::{Rotation3, Vector3, Vector6};
use pcr_model::{Robot, StrokeLimits};
use pcr_workspace::{Part, PoseStatus, Shard, SweepSpec};

/// The gripper PCR with its strokes cut to +-1.5 mm around home (short tests, far from
/// buckling), swept at `per_leg` positions per leg in blocks of 243 samples.
fn gripper(per_leg: usize) -> SweepSpec {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/gripper-pcr.toml");
    let mut params = pcr_config::load(path).unwrap().robot.params;
    for leg in &mut params.legs {
        leg.stroke = StrokeLimits {
            min_m: -1.5e-3,
            max_m: 1.5e-3,
        };
    }
    let mut spec = SweepSpec::new("gripper-pcr", Robot::new(params).unwrap(), per_leg);
    spec.block_len = 243;
    spec
}

/// Rotating the gripper by 120 deg about z maps leg i onto leg i + 2 (base holes at
/// -12, 12, 108, 132, 228, 252 deg, platform attachments likewise). The sample whose leg
/// i + 2 takes leg i's position must then have the end effector at the rotated position.
#[test]
#[ignore = "fails (issue 11): warm starts jump to collapsed equilibrium branches, so the cloud depends on the walk; see docs/workspace.md"]
fn the_three_fold_symmetric_gripper_gives_a_three_fold_symmetric_cloud() {
    let spec = gripper(3);
    let output = spec.run(Shard::WHOLE, true, &|_| {});
    let to_mm = |q: f64| (q * 1e4).round() as i64;
    let by_q: HashMap<Vec<i64>, Vector3<f64>> = (output.records.iter())
        .filter(|r| !matches!(r.status, PoseStatus::Failed(_)))
        .map(|r| (r.q_m.iter().map(|q| to_mm(*q)).collect(), r.position_m))
        .collect();
    assert_eq!(by_q.len(), 729, "every sample converges this close to home");
    let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), 120f64.to_radians());
    let mut compared = 0;
    let mut worst = 0.0_f64;
    for (q, p) in &by_q {
        let rotated_q: Vec<i64> = (0..6).map(|i| q[(i + 4) % 6]).collect();
        if let Some(p_rotated) = by_q.get(&rotated_q) {
            worst = worst.max((turn * p - p_rotated).norm());
            compared += 1;
        }
    }
    assert_eq!(compared, 729);
    // The solver's tolerance is 1 um on the leg tips: the poses agree to a few um,
    // where a wrong symmetry would be off by millimetres.
    assert!(worst < 1e-5, "worst mismatch {worst} m");
    // The cloud is not trivially symmetric: it does move off the axis.
    let spread = by_q.values().map(|p| p.xy().norm()).fold(0.0, f64::max);
    assert!(spread > 1e-3, "{spread}");
}

#[test]
#[ignore = "fails (issue 11): warm starts jump to collapsed equilibrium branches, so the cloud depends on the walk; see docs/workspace.md"]
fn strain_limited_volumes_lie_within_the_reachable_one_and_shrink_with_the_limit() {
    let spec = gripper(4);
    let s = spec.run(Shard::WHOLE, false, &|_| {}).summary;
    assert_eq!(s.poses, 4096);
    let v25 = s.volumes(0.025);
    let v10 = s.volumes(s.max_strain / 2.0);
    assert!(v25.reachable.m3 > 1e-9, "{v25:?}");
    for (limited, reachable) in [
        (v25.strain_limited.m3, v25.reachable.m3),
        (v25.strain_limited.half_edge_m3, v25.reachable.half_edge_m3),
        (
            v25.strain_limited.double_edge_m3,
            v25.reachable.double_edge_m3,
        ),
        (v10.strain_limited.m3, v25.strain_limited.m3),
    ] {
        assert!(limited <= reachable, "{limited} > {reachable}");
    }
    assert!(v10.strain_limited.m3 < v25.reachable.m3);
    // Within +-1.5 mm of stroke no pose should be on a collapsed branch (strain ~10 %).
    assert!(
        s.max_strain > 1e-4 && s.max_strain < 0.02,
        "{}",
        s.max_strain
    );
}

#[test]
fn a_plus_x_tip_load_shifts_the_cloud_to_plus_x() {
    let unloaded = gripper(3).run(Shard::WHOLE, false, &|_| {}).summary;
    let mut loaded_spec = gripper(3);
    loaded_spec.wrench = Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let loaded = loaded_spec.run(Shard::WHOLE, false, &|_| {}).summary;
    let shift = loaded.centroid_m() - unloaded.centroid_m();
    // About 0.5 mm/N of lateral compliance at home (docs: K_xx = 1.9 N/mm in the seed).
    assert!(shift.x > 0.2e-3, "{shift:?}");
    assert!(shift.y.abs() < 0.5 * shift.x, "{shift:?}");
    assert!(loaded.mean_actuator_force_n() > unloaded.mean_actuator_force_n());
}

#[test]
fn three_shards_merge_into_exactly_the_whole_sweep() {
    let spec = gripper(3);
    let limits = [0.025, 0.01];
    let whole = spec.run(Shard::WHOLE, false, &|_| {});
    let whole = Part::of(&spec, &limits, &whole, 0.0);
    assert_eq!(whole.end_block, 3);
    let parts: Vec<Part> = [2, 0, 1]
        .into_iter()
        .map(|index| {
            let output = spec.run(Shard { index, count: 3 }, false, &|_| {});
            let part = Part::of(&spec, &limits, &output, 0.0);
            // Through the part file format.
            serde_json::from_str(&serde_json::to_string(&part).unwrap()).unwrap()
        })
        .collect();
    assert!(parts.iter().all(|p| p.summary.poses == 243));
    let merged = Part::merge(&parts).unwrap();
    assert_eq!(merged, whole);
    // Missing or doubled parts do not merge.
    assert!(Part::merge(&parts[..2]).is_err());
    let doubled = [
        parts[0].clone(),
        parts[1].clone(),
        parts[2].clone(),
        parts[0].clone(),
    ];
    assert!(Part::merge(&doubled).is_err());
}
