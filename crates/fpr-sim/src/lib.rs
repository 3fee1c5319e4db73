//! `fpr-sim`: simulator of flying parallel robots.
//!
//! Placeholder member of the workspace: the rapier3d plant, sensor models,
//! closed-loop scenarios and the `fpr` command arrive with their own issue.
//! It re-exports the core model so downstream code can already depend on it.

pub use fpr_core as core;
