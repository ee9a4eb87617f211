//! Procedural scenarios.
