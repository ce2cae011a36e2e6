//! Part files of a sharded sweep (`--shard K/N`) and their merge.
//!
//! A part holds what identifies the sweep (robot, grid, blocks, wrench, tolerances, voxel
//! edge), the blocks it covers, and its [`Summary`]. Parts merge when they describe the
//! same sweep and their blocks tile the whole walk exactly once; since each block is
//! walked from home alone and summaries merge in any order, the merge equals the whole run's summary.

use serde::{Deserialize, Serialize};

use crate::summary::Summary;
use crate::sweep::{check_voxel_edge, SweepOutput, SweepSpec};

/// The format tag of part files.
pub const PART_FORMAT: &str = "pcr-workspace-part/2";

/// What identifies a sweep; parts merge only when theirs are equal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepId {
    /// The robot's name.
    pub robot: String,
    /// Positions per leg.
    pub per_leg: usize,
    /// Legs.
    pub legs: usize,
    /// Samples per block.
    pub block_len: u64,
    /// Blocks in the whole order.
    pub blocks: u64,
    /// Stroke of each leg `[min, max]`, m.
    pub strokes_m: Vec<[f64; 2]>,
    /// Applied tip wrench, N and N*m.
    pub wrench: [f64; 6],
    /// Solver tolerances: position m, angle rad, force N, moment N*m.
    pub tolerances: [f64; 4],
    /// Stated voxel edge, m.
    pub voxel_edge_m: f64,
    /// Strain limits the summaries report volumes at (the first is the configured one).
    pub strain_limits: Vec<f64>,
}

impl SweepId {
    /// The identity of `spec`, reported at `strain_limits`.
    pub fn of(spec: &SweepSpec, strain_limits: &[f64]) -> Self {
        let o = &spec.options;
        SweepId {
            robot: spec.name.clone(),
            per_leg: spec.per_leg,
            legs: spec.robot.leg_count(),
            block_len: spec.grid().block_len(),
            blocks: spec.grid().blocks(),
            strokes_m: (spec.robot.params().legs.iter())
                .map(|leg| [leg.stroke.min_m, leg.stroke.max_m])
                .collect(),
            wrench: spec.wrench.into(),
            tolerances: [
                o.tolerance_position_m,
                o.tolerance_angle_rad,
                o.tolerance_force_n,
                o.tolerance_moment_nm,
            ],
            voxel_edge_m: spec.voxel_edge_m,
            strain_limits: strain_limits.to_vec(),
        }
    }
}

/// One part of a sweep, as written to and read from a part file (JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Part {
    /// [`PART_FORMAT`].
    pub format: String,
    /// The sweep this is part of.
    pub sweep: SweepId,
    /// First block covered.
    pub first_block: u64,
    /// One past the last block covered.
    pub end_block: u64,
    /// Wall-clock seconds this part took.
    pub seconds: f64,
    /// The part's summary.
    pub summary: Summary,
}

/// Why parts do not merge.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MergeError {
    /// No part was given.
    #[error("no part files given")]
    Empty,
    /// A file is not a part file of this format.
    #[error("part {index}: not a {PART_FORMAT} file (format {found:?})")]
    Format {
        /// Position of the part in the list.
        index: usize,
        /// Its format tag.
        found: String,
    },
    /// A part belongs to another sweep.
    #[error("part {index} is of another sweep than part 0 ({what} differs)")]
    OtherSweep {
        /// Position of the part in the list.
        index: usize,
        /// Which field differs.
        what: &'static str,
    },
    /// A part's own figures do not add up (an edited or damaged part file).
    #[error("part {index} does not add up: {problem}")]
    Inconsistent {
        /// Position of the part in the list.
        index: usize,
        /// What does not add up.
        problem: String,
    },
    /// The parts do not cover every block exactly once.
    #[error("the parts do not tile blocks 0..{blocks}: {problem}")]
    Coverage {
        /// Blocks of the whole sweep.
        blocks: u64,
        /// A missing or doubly covered range.
        problem: String,
    },
}

impl Part {
    /// The part file content of a sweep's output, reported at `strain_limits`.
    pub fn of(spec: &SweepSpec, strain_limits: &[f64], output: &SweepOutput, seconds: f64) -> Self {
        Part {
            format: PART_FORMAT.to_owned(),
            sweep: SweepId::of(spec, strain_limits),
            first_block: output.blocks.start,
            end_block: output.blocks.end,
            seconds,
            summary: output.summary.clone(),
        }
    }

    /// Merges parts of one sweep covering every block exactly once into one part
    /// covering them all; its `seconds` is the sum of the parts' (CPU-side wall time).
    pub fn merge(parts: &[Part]) -> Result<Part, MergeError> {
        let first = parts.first().ok_or(MergeError::Empty)?;
        for (index, part) in parts.iter().enumerate() {
            if part.format != PART_FORMAT {
                let found = part.format.clone();
                return Err(MergeError::Format { index, found });
            }
            if let Some(what) = difference(&first.sweep, &part.sweep) {
                return Err(MergeError::OtherSweep { index, what });
            }
            if let Some(problem) = part.inconsistency() {
                return Err(MergeError::Inconsistent { index, problem });
            }
        }
        check_tiling(parts, first.sweep.blocks)?;
        let mut summary = Summary::new(first.summary.fine_edge_m, first.sweep.legs);
        for part in parts {
            summary.merge(&part.summary);
        }
        Ok(Part {
            format: PART_FORMAT.to_owned(),
            sweep: first.sweep.clone(),
            first_block: 0,
            end_block: first.sweep.blocks,
            seconds: parts.iter().map(|p| p.seconds).sum(),
            summary,
        })
    }

    /// What in this part does not add up, if anything: its voxel edge is not one a sweep
    /// takes or not twice its summary's, its blocks lie outside the sweep, or its counts
    /// are not one per sample of its blocks. A part written by a sweep always adds up.
    fn inconsistency(&self) -> Option<String> {
        let (sweep, summary) = (&self.sweep, &self.summary);
        if let Err(e) = check_voxel_edge(sweep.voxel_edge_m) {
            return Some(e.to_string());
        }
        if summary.fine_edge_m * 2.0 != sweep.voxel_edge_m || summary.legs != sweep.legs as u64 {
            return Some("its summary is not of its sweep's voxel edge and legs".to_owned());
        }
        let (first, end) = (self.first_block, self.end_block);
        if first > end || end > sweep.blocks {
            return Some(format!(
                "blocks {first}..{end} are not within 0..{}",
                sweep.blocks
            ));
        }
        let samples = (end - first).checked_mul(sweep.block_len);
        let failed = (summary.failures.values()).try_fold(0_u64, |sum, n| sum.checked_add(*n));
        let counted = failed.and_then(|f| f.checked_add(summary.converged));
        if samples != Some(summary.poses) || counted != Some(summary.poses) {
            return Some(format!(
                "{} poses ({} converged, the rest failed) for blocks {first}..{end} of {} \
                 samples each",
                summary.poses, summary.converged, sweep.block_len
            ));
        }
        if summary.subdivided.max(summary.unstable) > summary.converged {
            return Some("more poses subdivided or unstable than converged".to_owned());
        }
        None
    }
}

/// The first field in which two sweep identities differ.
fn difference(a: &SweepId, b: &SweepId) -> Option<&'static str> {
    let checks = [
        ("robot", a.robot == b.robot),
        ("per_leg", a.per_leg == b.per_leg && a.legs == b.legs),
        (
            "block_len",
            a.block_len == b.block_len && a.blocks == b.blocks,
        ),
        ("strokes_m", a.strokes_m == b.strokes_m),
        ("wrench", a.wrench == b.wrench),
        ("tolerances", a.tolerances == b.tolerances),
        ("voxel_edge_m", a.voxel_edge_m == b.voxel_edge_m),
        ("strain_limits", a.strain_limits == b.strain_limits),
    ];
    checks
        .into_iter()
        .find(|(_, same)| !same)
        .map(|(what, _)| what)
}

fn check_tiling(parts: &[Part], blocks: u64) -> Result<(), MergeError> {
    let mut ranges: Vec<(u64, u64)> = parts.iter().map(|p| (p.first_block, p.end_block)).collect();
    ranges.sort_unstable();
    let mut next = 0;
    for (start, end) in ranges {
        if start != next || end < start {
            let problem = if start > next {
                format!("blocks {next}..{start} missing")
            } else {
                format!("blocks {start}..{} covered twice", next.min(end))
            };
            return Err(MergeError::Coverage { blocks, problem });
        }
        next = end;
    }
    if next != blocks {
        let problem = format!("blocks {next}..{blocks} missing");
        return Err(MergeError::Coverage { blocks, problem });
    }
    Ok(())
}
