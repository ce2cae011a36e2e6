//! Workspace sweeps of parallel continuum robots (seed Sec. 3.8.3, Fig. 3.14).
//!
//! Every leg is sampled at `per_leg` equally spaced positions over its stroke; the
//! `per_leg^legs` samples are walked in a serpentine order ([`order`]) in which
//! consecutive samples differ by one step of one leg, so that each forward (`F_qw`) solve
//! is warm-started from its neighbour. The order is cut into fixed blocks of
//! [`SweepSpec::block_len`] samples: a block starts with a cold solve, so its results do
//! not depend on which worker, thread count or shard solved it, and a sweep split into
//! shards ([`Shard`]) merges ([`Part::merge`]) into exactly the summary of the whole run.
//!
//! Volumes are by voxel occupancy ([`summary`]): the number of voxels of edge `h` holding
//! at least one converged end-effector position, at `h/2`, `h` and `2h` so the resolution
//! error can be read off. Plots are in [`plot`]. SI units throughout; mm only in
//! [`plot`] and in the names of fields that say so.

pub mod order;
pub mod part;
pub mod plot;
pub mod summary;
pub mod sweep;

pub use order::{Grid, Shard, ShardError};
pub use part::{MergeError, Part, SweepId};
pub use summary::{Summary, Volumes};
pub use sweep::{PoseRecord, PoseStatus, SweepOutput, SweepSpec};
