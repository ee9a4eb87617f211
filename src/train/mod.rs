//! Training the policy: behaviour cloning on the A-star experts, then Double DQN over the
//! cache environment.

pub mod bc;
pub mod dqn;
pub mod env;
pub mod replay;
