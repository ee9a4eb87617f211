//! Software rasteriser.
