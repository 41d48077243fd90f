//! The non-learned planners, each a [`crate::mission::Planner`]: today the hover-and-fly
//! heuristic ([`heuristic`]). A learned policy is a planner too (run by tract in the `inference`
//! crate, its actions read by [`crate::policy_actions::PolicyDriver`]).

pub mod heuristic;
