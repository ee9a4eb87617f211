//! End-to-end tests of the `aod` binary.
