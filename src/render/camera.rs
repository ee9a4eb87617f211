//! The pinhole camera on the view hemisphere, always looking at the target area O.
//! Camera axes: x right, y up, z forward (depth). Pixel (i, j) covers [i, i + 1) x [j, j + 1);
//! image y grows downwards.

use glam::{Vec2, Vec3};

/// A pinhole camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Centre of projection in world coordinates.
    pub position: Vec3,
    /// Unit vector along image x.
    pub right: Vec3,
    /// Unit vector along image -y.
    pub up: Vec3,
    /// Unit viewing direction.
    pub forward: Vec3,
    /// Focal length in pixels.
    pub focal_px: f32,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Camera {
    /// The camera at longitude `lon_deg` (0 = on the +x axis, counter-clockwise seen from
    /// above), latitude `lat_deg` above the ground and `distance_m` from O = (0, 0, 0), looking
    /// at O, with horizontal field of view `hfov_deg`.
    pub fn on_hemisphere(lon_deg: f64, lat_deg: f64, distance_m: f64, width: u32, height: u32, hfov_deg: f64) -> Self {
        let (lon, lat) = (lon_deg.to_radians() as f32, lat_deg.to_radians() as f32);
        let radial = Vec3::new(lat.cos() * lon.cos(), lat.cos() * lon.sin(), lat.sin());
        let forward = -radial;
        // The tangent of increasing longitude, defined even when looking straight down.
        let right = Vec3::new(-lon.sin(), lon.cos(), 0.0);
        let up = right.cross(forward);
        let focal_px = (width as f64 / 2.0 / (hfov_deg.to_radians() / 2.0).tan()) as f32;
        Self { position: radial * distance_m as f32, right, up, forward, focal_px, width, height }
    }

    /// The same view at `factor` times the resolution.
    pub fn scaled(&self, factor: u32) -> Self {
        Self {
            focal_px: self.focal_px * factor as f32,
            width: self.width * factor,
            height: self.height * factor,
            ..*self
        }
    }

    /// Image centre in pixels.
    pub fn centre(&self) -> Vec2 {
        Vec2::new(self.width as f32 / 2.0, self.height as f32 / 2.0)
    }

    /// A world point in camera coordinates (x right, y up, z depth).
    pub fn to_camera(&self, p: Vec3) -> Vec3 {
        let d = p - self.position;
        Vec3::new(d.dot(self.right), d.dot(self.up), d.dot(self.forward))
    }

    /// Image position of a camera-space point with z > 0.
    pub fn project_camera(&self, c: Vec3) -> Vec2 {
        self.centre() + Vec2::new(c.x, -c.y) * (self.focal_px / c.z)
    }

    /// Image position and depth of a world point, `None` behind the camera.
    pub fn project(&self, p: Vec3) -> Option<(Vec2, f32)> {
        let c = self.to_camera(p);
        (c.z > 1e-6).then(|| (self.project_camera(c), c.z))
    }

    /// The world direction through image point `px`, scaled so its depth component is 1:
    /// the world point at depth z on that ray is `position + z * ray(px)`.
    pub fn ray(&self, px: Vec2) -> Vec3 {
        let n = (px - self.centre()) / self.focal_px;
        self.forward + self.right * n.x - self.up * n.y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_projects_to_the_centre_and_up_is_up() {
        for (lon, lat) in [(0.0, 30.0), (135.0, 45.0), (270.0, 60.0), (10.0, 90.0)] {
            let cam = Camera::on_hemisphere(lon, lat, 50.0, 160, 128, 48.0);
            let (px, depth) = cam.project(Vec3::ZERO).unwrap();
            assert!((px - Vec2::new(80.0, 64.0)).length() < 1e-3, "{lon} {lat}: {px}");
            assert!((depth - 50.0).abs() < 1e-3);
            if lat < 90.0 {
                let (above, _) = cam.project(Vec3::new(0.0, 0.0, 3.0)).unwrap();
                assert!(above.y < 64.0, "a point above O appears higher in the image");
            }
        }
    }

    #[test]
    fn a_known_point_projects_where_the_pinhole_model_says() {
        // Camera on +x at 40 m, 30 deg up, f = 80 / tan(24 deg) px.
        let cam = Camera::on_hemisphere(0.0, 30.0, 40.0, 160, 128, 48.0);
        let f = 80.0 / 24f32.to_radians().tan();
        assert!((cam.focal_px - f).abs() < 1e-3);
        // A point 5 m along +y (the camera's right at longitude 0) at O's depth.
        let (px, depth) = cam.project(Vec3::new(0.0, 5.0, 0.0)).unwrap();
        assert!((depth - 40.0).abs() < 1e-4);
        assert!((px.x - (80.0 + f * 5.0 / 40.0)).abs() < 1e-3 && (px.y - 64.0).abs() < 1e-3, "{px}");
        // A car (4.5 m) at 80 m is about 10 px long.
        let far = Camera::on_hemisphere(0.0, 30.0, 80.0, 160, 128, 48.0);
        let a = far.project(Vec3::new(0.0, -2.25, 0.0)).unwrap().0;
        let b = far.project(Vec3::new(0.0, 2.25, 0.0)).unwrap().0;
        assert!(((b.x - a.x) - 10.1).abs() < 0.5, "{}", b.x - a.x);
    }

    #[test]
    fn ray_reaches_the_projected_point() {
        let cam = Camera::on_hemisphere(200.0, 45.0, 60.0, 160, 128, 48.0);
        let p = Vec3::new(3.0, -4.0, 1.5);
        let (px, z) = cam.project(p).unwrap();
        assert!((cam.position + cam.ray(px) * z - p).length() < 1e-3);
        assert!(cam.project(cam.position - cam.forward).is_none());
    }
}
