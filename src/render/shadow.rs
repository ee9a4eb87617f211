//! Sun shadows: an orthographic depth map seen from the sun, made once per scenario and
//! looked up (with 2 x 2 percentage-closer filtering) for every shaded point.

use super::raster::{ScreenVertex, fill_triangle};
use crate::world::Triangle;
use glam::{Vec2, Vec3};

/// Depth of the scene as seen from the sun.
#[derive(Debug, Clone)]
pub struct ShadowMap {
    u: Vec3,
    v: Vec3,
    toward_sun: Vec3,
    extent_m: f32,
    size: u32,
    depth: Vec<f32>,
}

impl ShadowMap {
    /// Renders the triangles' depth along the sun direction over a square of half-side
    /// `extent_m` around O, at `size` x `size` texels.
    pub fn build(triangles: &[Triangle], sun_dir: Vec3, extent_m: f32, size: u32) -> Self {
        let toward_sun = sun_dir.normalize();
        let helper = if toward_sun.z.abs() < 0.99 { Vec3::Z } else { Vec3::X };
        let u = helper.cross(toward_sun).normalize();
        let v = toward_sun.cross(u);
        let mut map = Self { u, v, toward_sun, extent_m, size, depth: vec![f32::INFINITY; (size * size) as usize] };
        for t in triangles {
            let sv = t.v.map(|p| ScreenVertex { p: map.texel(p), value: -p.dot(toward_sun) });
            let depth = &mut map.depth;
            fill_triangle(sv, size, size, |x, y, d| {
                let slot = &mut depth[y * size as usize + x];
                if d < *slot {
                    *slot = d;
                }
            });
        }
        map
    }

    fn texel(&self, p: Vec3) -> Vec2 {
        let s = self.size as f32 / (2.0 * self.extent_m);
        Vec2::new((p.dot(self.u) + self.extent_m) * s, (p.dot(self.v) + self.extent_m) * s)
    }

    /// Share of sunlight reaching `p` in [0, 1] (1 = fully lit).
    pub fn light(&self, p: Vec3) -> f32 {
        let t = self.texel(p) - Vec2::splat(0.5);
        let d = -p.dot(self.toward_sun);
        let bias = 0.08 + 2.0 * self.extent_m / self.size as f32;
        let (x0, y0) = (t.x.floor(), t.y.floor());
        let (fx, fy) = (t.x - x0, t.y - y0);
        let lit = |x: f32, y: f32| -> f32 {
            if x < 0.0 || y < 0.0 || x >= self.size as f32 || y >= self.size as f32 {
                return 1.0;
            }
            let stored = self.depth[y as usize * self.size as usize + x as usize];
            if d <= stored + bias { 1.0 } else { 0.0 }
        };
        let top = lit(x0, y0) * (1.0 - fx) + lit(x0 + 1.0, y0) * fx;
        let bottom = lit(x0, y0 + 1.0) * (1.0 - fx) + lit(x0 + 1.0, y0 + 1.0) * fx;
        top * (1.0 - fy) + bottom * fy
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::Material;
    use crate::world::mesh::{Frame2, MeshBuilder};

    #[test]
    fn a_tall_box_shadows_the_ground_away_from_the_sun() {
        let mut m = MeshBuilder::default();
        let mat = m.material(Material::Solid(Vec3::ONE));
        m.oriented_box(Frame2::new(Vec2::ZERO, 0.0), 4.0, 4.0, 0.0, 10.0, mat, mat, 0);
        // Sun in the east (+x), 45 degrees up: the shadow falls to the west.
        let sun = Vec3::new(1.0, 0.0, 1.0).normalize();
        let map = ShadowMap::build(&m.triangles, sun, 30.0, 512);
        assert!(map.light(Vec3::new(-6.0, 0.0, 0.0)) < 0.01, "west of the box is in shadow");
        assert!(map.light(Vec3::new(6.0, 0.0, 0.0)) > 0.99, "east of the box is lit");
        assert!(map.light(Vec3::new(-14.0, 0.0, 0.0)) > 0.99, "beyond the shadow's length is lit");
        assert!(map.light(Vec3::new(0.0, 0.0, 10.0)) > 0.99, "the roof is lit");
    }
}
