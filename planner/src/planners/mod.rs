//! The non-learned planners, each a [`crate::mission::Planner`]: the hover-and-fly heuristic
//! ([`heuristic`]), its closed-tour variant that leaves service to the way home
//! ([`closed_tour`]), and the paper's BCD/SCA baselines los-BCD and los-BCD-loose ([`bcd`]). A learned policy is a planner too (run by tract in the `inference`
//! crate, its actions read by [`crate::policy_driver::PolicyDriver`]).

pub mod bcd;
pub mod closed_tour;
pub mod heuristic;
