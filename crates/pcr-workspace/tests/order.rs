//! The walk visits every grid sample exactly once, each solved from a neighbour one step
//! of one leg away that was itself reached from home, and the blocks tile the grid.
#![allow(clippy::unwrap_used)]

use std::collections::HashSet;

use pcr_workspace::{Grid, Move, Walk};
use proptest::prelude::*;

/// Digits of every sample `walk` records over all blocks, checking each move on the way.
fn walk_all(walk: &Walk) -> Result<Vec<Vec<usize>>, TestCaseError> {
    let grid = walk.grid;
    let mut recorded = Vec::new();
    for block in 0..grid.blocks() {
        // What each slot holds: `None` is the solved home (q = 0, not a grid sample).
        let mut slots: Vec<Option<Vec<usize>>> = vec![None; grid.legs + 2];
        let mut filled = vec![false; grid.legs + 2];
        filled[walk.home_slot()] = true;
        let mut digits = vec![0; grid.legs];
        for step in walk.block_moves(block) {
            match step {
                Move::Solve {
                    sample,
                    from,
                    to,
                    record,
                } => {
                    prop_assert!(
                        filled[from],
                        "block {block}: move from an empty slot {from}"
                    );
                    grid.digits(sample, &mut digits);
                    match &slots[from] {
                        None => prop_assert_eq!(&digits, &walk.home, "only home starts from q = 0"),
                        Some(start) => {
                            let moved: usize =
                                start.iter().zip(&digits).map(|(a, b)| a.abs_diff(*b)).sum();
                            prop_assert_eq!(moved, 1, "{:?} -> {:?}", start, digits);
                        }
                    }
                    slots[to] = Some(digits.clone());
                    filled[to] = true;
                    if record {
                        recorded.push(digits.clone());
                    }
                }
                Move::Record { sample, slot } => {
                    grid.digits(sample, &mut digits);
                    prop_assert_eq!(slots[slot].as_ref(), Some(&digits));
                    recorded.push(digits.clone());
                }
            }
        }
    }
    Ok(recorded)
}

proptest! {
    #[test]
    fn the_walk_records_each_sample_once_from_a_neighbour(
        per_leg in 2usize..=5,
        legs in 1usize..=5,
        home_seed in any::<u64>(),
    ) {
        let grid = Grid { per_leg, legs };
        let home = (0..legs).map(|j| ((home_seed >> (4 * j)) as usize) % per_leg).collect();
        let walk = Walk { grid, home };
        let recorded = walk_all(&walk)?;
        let len = grid.len().unwrap();
        prop_assert_eq!(recorded.len() as u64, len);
        let unique: HashSet<_> = recorded.iter().collect();
        prop_assert_eq!(unique.len() as u64, len, "a sample recorded twice");
        prop_assert_eq!(grid.blocks() * grid.block_len(), len);
    }
}
