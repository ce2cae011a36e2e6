//! Workspace sweeps of parallel continuum robots (seed Sec. 3.8.3, Fig. 3.14).
//!
//! Every leg is sampled at `per_leg` equally spaced positions over its stroke; the
//! `per_leg^legs` samples are walked as a tree rooted at home ([`order`]): each forward
//! (`F_qw`) solve starts from a neighbour one step of one leg away that was itself reached
//! from home, and each step is checked for a jump to another equilibrium branch
//! ([`sweep`]), so the workspace reported is that of equilibria connected to home (where
//! the robot has several, the walk's path picks one: docs/workspace.md). The
//! walk is cut into blocks, each walked from home alone, so its results do not depend on
//! which worker, thread count or shard solved it, and a sweep split into shards
//! ([`Shard`]) merges ([`Part::merge`]) into exactly the summary of the whole run. Each
//! pose reached is also classified as stable or not with the actuators held.
//!
//! Volumes are by voxel occupancy ([`summary`]): the number of voxels of edge `h` holding
//! at least one converged end-effector position, at `h/2`, `h` and `2h` so the resolution
//! error can be read off. The dexterity map of the seed's Fig. 3.14 d is [`dexterity`].
//! Plots are in [`plot`]. SI units throughout; mm only in
//! [`plot`] and in the names of fields that say so.

pub mod dexterity;
pub mod order;
pub mod part;
pub mod plot;
pub mod summary;
pub mod sweep;

pub use order::{Grid, Move, Shard, ShardError, Walk};
pub use part::{MergeError, Part, SweepId};
pub use summary::{Summary, Volumes};
pub use sweep::{
    check_voxel_edge, PoseRecord, PoseStatus, SweepError, SweepOutput, SweepSpec, MIN_VOXEL_EDGE_M,
};
