//! The policy (Section III-C): the encoder of F_t, the head that reads F_t, D_t, C_t and HA_t,
//! and the action predictor; plus the plain-Rust inputs and the mask of valid moves.

pub mod encoder;
pub mod input;
pub mod net;

pub use net::{Policy, PolicyHeads, PolicyInput};
