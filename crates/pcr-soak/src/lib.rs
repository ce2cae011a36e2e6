//! The soak test of pcr-teleop: the real `pcrd` against the emulated board for minutes
//! or hours, under a seeded random operator ([`operator`]) and a seeded random fault
//! schedule ([`faults`]), driven by [`driver`] (binary `pcr-soak`), then judged by an
//! independent referee ([`referee`], binary `pcr-referee`) that reads only the files the
//! run left ([`logs`]) and never the daemon's own checks. docs/soak.md has the rules,
//! the tolerances and a report.

pub mod driver;
pub mod faults;
pub mod logs;
pub mod operator;
pub mod referee;
