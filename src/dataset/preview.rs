//! Contact-sheet previews (to be written).
