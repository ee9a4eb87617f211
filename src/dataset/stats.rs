//! Dataset statistics (to be written).
