//! The sample grid, its serpentine (reflected mixed-radix Gray code) order, and shards.
//!
//! Sample `k` of the order has digits `d_j` (the position index of leg `j`, leg 0 the
//! fastest): `r_j = (k / n^j) mod n` reflected to `n - 1 - r_j` when `k / n^(j+1)` is odd.
//! Going from `k` to `k + 1` either changes `r_0` by one (no carry), or carries: the
//! digits that wrap also flip their reflection, so they keep their value, and the first
//! digit that does not wrap moves by one. Hence consecutive samples differ by one step of
//! one leg, for any `n` (a boustrophedon through nested loops).

use std::ops::Range;
use std::str::FromStr;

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

    /// The per-leg position indices of sample `k` of the serpentine order, into `digits`
    /// (length `legs`).
    pub fn digits(&self, k: u64, digits: &mut [usize]) {
        let n = self.per_leg as u64;
        let mut rest = k;
        for digit in digits.iter_mut().take(self.legs) {
            let raw = rest % n;
            rest /= n;
            // `rest` is now k / n^(j+1): odd means this digit runs backwards.
            *digit = if rest % 2 == 1 { n - 1 - raw } else { raw } as usize;
        }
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
    fn two_legs_of_three_walk_like_a_snake() {
        let grid = Grid {
            per_leg: 3,
            legs: 2,
        };
        let mut d = [0; 2];
        let walk: Vec<[usize; 2]> = (0..9)
            .map(|k| {
                grid.digits(k, &mut d);
                d
            })
            .collect();
        let expected = [
            [0, 0],
            [1, 0],
            [2, 0],
            [2, 1],
            [1, 1],
            [0, 1],
            [0, 2],
            [1, 2],
            [2, 2],
        ];
        assert_eq!(walk, expected);
    }
}
