//! The camera's pose on the view hemisphere as a rigid transform `target → camera`.
//!
//! Frames: `target` has its origin at O with z up (the world frame of `render::camera`);
//! `camera` is the optical frame Foxglove expects of an image: +x right in the image, +y down,
//! +z along the optical axis (into the image). The axes are the renderer's (`right`, `-up`,
//! `forward` of [`crate::render::camera::Camera::on_hemisphere`]), so the recorded pose is the
//! one the images were rendered from.

use glam::{DMat3, DQuat, DVec3};

/// The camera at longitude `lon_deg`, latitude `lat_deg` and `distance_m` from O, looking at O:
/// its position in the `target` frame and the rotation whose columns are the camera's x, y, z
/// axes in that frame (so `rotation * p_camera + position = p_target`).
pub fn camera_pose(lon_deg: f64, lat_deg: f64, distance_m: f64) -> (DVec3, DQuat) {
    let (lon, lat) = (lon_deg.to_radians(), lat_deg.to_radians());
    let radial = DVec3::new(lat.cos() * lon.cos(), lat.cos() * lon.sin(), lat.sin());
    let forward = -radial;
    // The tangent of increasing longitude: defined even when looking straight down (as the
    // renderer does it).
    let right = DVec3::new(-lon.sin(), lon.cos(), 0.0);
    let down = forward.cross(right); // right × down = forward: a right-handed frame
    let rotation = DQuat::from_mat3(&DMat3::from_cols(right, down, forward)).normalize();
    (radial * distance_m, rotation)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::camera::Camera;

    #[test]
    fn the_optical_axis_points_at_the_target_from_the_hemisphere() {
        for (lon, lat, d) in [(0.0, 90.0, 30.0), (0.0, 0.0, 10.0), (135.0, 45.0, 50.0), (270.0, 60.0, 80.0)] {
            let (t, q) = camera_pose(lon, lat, d);
            assert!((t.length() - d).abs() < 1e-9, "{lon} {lat}: {t}");
            let axis = q * DVec3::Z;
            assert!((axis - (-t / d)).length() < 1e-9, "{lon} {lat}: {axis} vs {}", -t / d);
            // O sits on the optical axis, at depth d, in camera coordinates.
            let o_cam = q.inverse() * (DVec3::ZERO - t);
            assert!((o_cam - DVec3::new(0.0, 0.0, d)).length() < 1e-9, "{o_cam}");
        }
        let (t, _) = camera_pose(0.0, 90.0, 30.0);
        assert!((t - DVec3::new(0.0, 0.0, 30.0)).length() < 1e-9);
    }

    #[test]
    fn the_axes_are_the_renderers() {
        for (lon, lat) in [(0.0, 30.0), (135.0, 45.0), (270.0, 60.0), (10.0, 90.0)] {
            let (_, q) = camera_pose(lon, lat, 50.0);
            let cam = Camera::on_hemisphere(lon, lat, 50.0, 160, 128, 48.0);
            let f = |v: glam::Vec3| v.as_dvec3();
            assert!((q * DVec3::X - f(cam.right)).length() < 1e-6);
            assert!((q * DVec3::Y + f(cam.up)).length() < 1e-6, "image y grows downwards");
            assert!((q * DVec3::Z - f(cam.forward)).length() < 1e-6);
        }
    }
}
