//! The solver's hot loop allocates nothing: warm solves (with Jacobian rebuilds, Broyden
//! updates and the predictor) and matrix computations on a preallocated workspace.
#![allow(clippy::unwrap_used)]
mod support;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use pcr_model::scenario::Scenario;
use pcr_model::{MatrixWorkspace, Robot};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts calls on the current thread.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_during(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(|a| a.get());
    f();
    ALLOCATIONS.with(|a| a.get()) - before
}

#[test]
fn warm_solves_do_not_allocate() {
    for mut scenario in [
        Scenario::published_ik(support::prototype_406()).unwrap(),
        Scenario::gripper_teleop(support::gripper_pcr()).unwrap(),
    ] {
        scenario.run(5); // let the history fill up
        let mut builds = 0;
        let count = allocations_during(|| {
            for _ in 0..300 {
                builds += scenario.step().unwrap().jacobian_builds;
            }
        });
        assert_eq!(count, 0);
        assert!(builds > 0, "the run should include Jacobian rebuilds");
    }
}

#[test]
fn matrices_allocate_only_their_outputs() {
    let robot = Robot::new(support::prototype_406()).unwrap();
    let state = support::solve_home(&robot);
    let mut workspace = MatrixWorkspace::new(robot);
    workspace.compute(&state).unwrap();
    // The three dynamically sized result matrices (J, K, W); nothing else.
    let count = allocations_during(|| {
        workspace.compute(&state).unwrap();
    });
    assert_eq!(count, 3);
}

#[test]
fn the_compliance_alone_allocates_nothing() {
    let robot = Robot::new(support::gripper_pcr()).unwrap();
    let state = support::solve_home(&robot);
    let mut workspace = MatrixWorkspace::new(robot);
    let mut compliance = None;
    let count = allocations_during(|| {
        compliance = workspace.compliance(&state);
    });
    assert_eq!(count, 0);
    assert_eq!(compliance, workspace.compute(&state).map(|m| m.compliance));
}

#[test]
fn the_approximate_models_allocate_nothing_per_call() {
    use pcr_model::approximate::{ApproximateKind, ApproximateModel};
    let robot = Robot::new(support::gripper_pcr()).unwrap();
    let home = support::solve_home(&robot);
    let target = support::pose([1e-3, 0.0, 41e-3], [0.02, 0.0, 0.0]);
    for kind in ApproximateKind::ALL {
        let mut model = ApproximateModel::new(kind, &robot, &home).unwrap();
        let mut q = [0.0; 6];
        let count = allocations_during(|| model.inverse(&target, &mut q));
        assert_eq!(count, 0, "{kind:?}");
        assert!(q.iter().any(|x| *x != 0.0), "{kind:?} moved no leg");
    }
}
