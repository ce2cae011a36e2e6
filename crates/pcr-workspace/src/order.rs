//! The sample grid, the tree the sweep walks it by, and shards.
//!
//! Sample `k` has digits `d_j` (the position index of leg `j`, leg 0 the fastest):
//! `k = sum_j d_j n^j`. The sweep follows the equilibrium branch connected to the robot's
//! home, so it walks a tree rooted at the grid's home sample `h` (every leg at the
//! position nearest `q = 0`): the parent of a sample is the sample with the lowest leg
//! whose digit differs from home moved one step back towards home. From the root the
//! walk thus moves the highest leg out along its line, from each of those nodes the next
//! leg along its line, and so on down to leg 0; every solve starts from a neighbour one
//! step of one leg away that is itself connected to home.
//!
//! The walk is cut into blocks by the digits of the top [`BLOCK_LEGS`] legs: a block is
//! a subtree whose root is reached from home along at most two lines, so each block is
//! solved from home alone and its results do not depend on the worker, the thread count
//! or the shard that solved it.

use std::ops::Range;
use std::str::FromStr;

/// How many of the highest legs fix a block (`n^2` blocks: 64 in the 8^6 sweep).
pub const BLOCK_LEGS: usize = 2;

/// The actuation grid: `legs` legs at `per_leg` positions each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Grid {
    /// Positions per leg (at least 2: the two ends of the stroke).
    pub per_leg: usize,
    /// Number of legs.
    pub legs: usize,
}

impl Grid {
    /// Number of samples, `per_leg^legs`; `None` if it does not fit in a `u64`.
    pub fn len(&self) -> Option<u64> {
        let legs = u32::try_from(self.legs).ok()?;
        (self.per_leg as u64).checked_pow(legs)
    }

    /// Whether the grid has no sample (no legs, or no positions).
    pub fn is_empty(&self) -> bool {
        self.per_leg == 0 || self.legs == 0
    }

    /// The per-leg position indices of sample `k`, into `digits` (length `legs`).
    pub fn digits(&self, k: u64, digits: &mut [usize]) {
        let n = self.per_leg as u64;
        let mut rest = k;
        for digit in digits.iter_mut().take(self.legs) {
            *digit = (rest % n) as usize;
            rest /= n;
        }
    }

    /// The sample index of `digits`.
    pub fn index(&self, digits: &[usize]) -> u64 {
        let n = self.per_leg as u64;
        digits.iter().rev().fold(0, |k, &d| k * n + d as u64)
    }

    /// Number of legs that fix a block: [`BLOCK_LEGS`], or every leg of a smaller robot.
    fn block_legs(&self) -> usize {
        BLOCK_LEGS.min(self.legs)
    }

    /// Number of blocks (subtrees) of the walk.
    pub fn blocks(&self) -> u64 {
        (self.per_leg as u64).pow(self.block_legs() as u32)
    }

    /// Samples in each block.
    pub fn block_len(&self) -> u64 {
        (self.per_leg as u64).pow((self.legs - self.block_legs()) as u32)
    }
}

/// Which state a move starts from or is stored into: the slots of a walking worker.
/// Slot `legs + 1` holds the solved home (`q = 0`, not a grid sample), slot `j + 1` the
/// node whose line of leg `j` is being walked.
pub type Slot = usize;

/// One step of the walk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Move {
    /// Solve sample `sample` starting from the state in slot `from`, store it in `to`;
    /// `record` when the sample belongs to the block being walked and is not recorded by a
    /// later [`Move::Record`] (nodes above leg 0 are recorded when leg 0's line passes
    /// them at home).
    Solve {
        /// The sample to solve.
        sample: u64,
        /// The slot holding the neighbour to start from.
        from: Slot,
        /// The slot to store the solution in (may be `from`).
        to: Slot,
        /// Whether the sample is one of the block's.
        record: bool,
    },
    /// Record the sample already held in `slot` (a node whose remaining legs are home).
    Record {
        /// The sample held.
        sample: u64,
        /// Its slot.
        slot: Slot,
    },
}

/// The walk of a grid from its home sample.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Walk {
    /// The grid.
    pub grid: Grid,
    /// Per leg, the index of the grid position nearest `q = 0`.
    pub home: Vec<usize>,
}

impl Walk {
    /// The slot of the solved home (`q = 0`).
    pub fn home_slot(&self) -> Slot {
        self.grid.legs + 1
    }

    /// The digits of block `block`'s root: home, but for the top legs.
    fn block_digits(&self, block: u64) -> Vec<usize> {
        let mut digits = self.home.clone();
        let top = self.grid.legs - self.grid.block_legs();
        let mut rest = block;
        for digit in &mut digits[top..] {
            *digit = (rest % self.grid.per_leg as u64) as usize;
            rest /= self.grid.per_leg as u64;
        }
        digits
    }

    /// Every move of block `block`, in order: from home (`q = 0`) to the home sample, out
    /// to the block's root along the top legs' lines, then the block's subtree.
    pub fn block_moves(&self, block: u64) -> Vec<Move> {
        let legs = self.grid.legs;
        let target = self.block_digits(block);
        let mut digits = self.home.clone();
        let mut moves = vec![Move::Solve {
            sample: self.grid.index(&digits),
            from: self.home_slot(),
            to: legs,
            record: false,
        }];
        self.line(legs - 1, legs, &mut digits, &target, &mut moves);
        moves
    }

    /// The line of leg `j` from the node in slot `source` (whose digit `j` is home):
    /// every position for a free leg, only the way to the block's digit for a top leg;
    /// each node then walks the next leg's lines.
    fn line(
        &self,
        j: usize,
        source: Slot,
        digits: &mut [usize],
        target: &[usize],
        out: &mut Vec<Move>,
    ) {
        let top = j >= self.grid.legs - self.grid.block_legs();
        let home = self.home[j];
        let n = self.grid.per_leg;
        let (up, down): (Range<usize>, Vec<usize>) = match top {
            false => (home + 1..n, (0..home).rev().collect()),
            true if target[j] >= home => (home + 1..target[j] + 1, Vec::new()),
            true => (0..0, (target[j]..home).rev().collect()),
        };
        if !top || target[j] == home {
            self.visit(j, source, digits, target, out);
        }
        for half in [up.collect::<Vec<_>>(), down] {
            let mut from = source;
            for d in half {
                digits[j] = d;
                out.push(Move::Solve {
                    sample: self.grid.index(digits),
                    from,
                    to: j,
                    record: j == 0 && self.in_block(digits, target),
                });
                from = j;
                if !top || d == target[j] {
                    self.visit(j, j, digits, target, out);
                }
            }
            digits[j] = home;
        }
    }

    /// Below the node in slot `slot` at level `j`: the lines of leg `j - 1`, or, at leg
    /// 0, nothing more (the node was recorded when solved, or is recorded here).
    fn visit(
        &self,
        j: usize,
        slot: Slot,
        digits: &mut [usize],
        target: &[usize],
        out: &mut Vec<Move>,
    ) {
        if j > 0 {
            self.line(j - 1, slot, digits, target, out);
        } else if slot != 0 {
            out.push(Move::Record {
                sample: self.grid.index(digits),
                slot,
            });
        }
    }

    /// Whether `digits` has the block's top digits.
    fn in_block(&self, digits: &[usize], target: &[usize]) -> bool {
        let top = self.grid.legs - self.grid.block_legs();
        digits[top..] == target[top..]
    }
}

/// Part `index` of `count` (0-based) of a sweep, as given by `--shard K/N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Which part, `0..count`.
    pub index: u64,
    /// How many parts.
    pub count: u64,
}

/// Why a `K/N` shard string is not one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("expected K/N with 0 <= K < N (e.g. 0/16), got {0:?}")]
pub struct ShardError(pub String);

impl FromStr for Shard {
    type Err = ShardError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let bad = || ShardError(text.to_owned());
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let index: u64 = k.trim().parse().map_err(|_| bad())?;
        let count: u64 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl Shard {
    /// The whole sweep as one part.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// The blocks of `blocks` this part sweeps: contiguous, the parts tiling `0..blocks`
    /// (sizes differ by at most one).
    pub fn blocks(&self, blocks: u64) -> Range<u64> {
        let edge = |i: u64| ((blocks as u128 * i as u128) / self.count as u128) as u64;
        edge(self.index)..edge(self.index + 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_strings() {
        assert_eq!(
            "2/16".parse(),
            Ok(Shard {
                index: 2,
                count: 16
            })
        );
        for bad in ["", "1", "16/16", "1/0", "-1/4", "a/4", "1/4/5"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn shards_tile_the_blocks() {
        for count in 1..9 {
            let mut next = 0;
            for index in 0..count {
                let range = Shard { index, count }.blocks(13);
                assert_eq!(range.start, next);
                next = range.end;
            }
            assert_eq!(next, 13);
        }
    }

    #[test]
    fn digits_and_index_are_inverse() {
        let grid = Grid {
            per_leg: 3,
            legs: 4,
        };
        let mut d = [0; 4];
        for k in 0..81 {
            grid.digits(k, &mut d);
            assert_eq!(grid.index(&d), k);
        }
        grid.digits(5, &mut d);
        assert_eq!(d, [2, 1, 0, 0]);
    }
}
