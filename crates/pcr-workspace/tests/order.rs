//! The serpentine order visits every grid sample once, each a single step of one leg from
//! the one before.
#![allow(clippy::unwrap_used)]

use std::collections::HashSet;

use pcr_workspace::Grid;
use proptest::prelude::*;

proptest! {
    #[test]
    fn serpentine_visits_each_sample_once_by_single_steps(per_leg in 2usize..=6, legs in 1usize..=6) {
        let grid = Grid { per_leg, legs };
        let len = grid.len().unwrap();
        let mut seen = HashSet::new();
        let mut previous = vec![0; legs];
        let mut digits = vec![0; legs];
        for k in 0..len {
            grid.digits(k, &mut digits);
            prop_assert!(digits.iter().all(|&d| d < per_leg));
            prop_assert!(seen.insert(digits.clone()), "sample {:?} visited twice", digits);
            if k > 0 {
                let steps: Vec<usize> = previous
                    .iter()
                    .zip(&digits)
                    .map(|(a, b): (&usize, &usize)| a.abs_diff(*b))
                    .collect();
                prop_assert_eq!(steps.iter().sum::<usize>(), 1, "{:?} -> {:?}", previous, digits);
            }
            previous.clone_from(&digits);
        }
        prop_assert_eq!(seen.len() as u64, len);
        prop_assert_eq!(len, (per_leg as u64).pow(legs as u32));
    }
}
