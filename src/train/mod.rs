//! Training the policy: behaviour cloning on the A-star experts.

pub mod bc;
