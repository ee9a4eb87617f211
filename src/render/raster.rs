//! Triangle rasterisation: clipping at the near plane, edge functions at pixel centres and a
//! quantity interpolated linearly in screen space (1/z for the perspective camera, depth for
//! the orthographic shadow map). The caller decides what a covered pixel does.

use glam::{Vec2, Vec3};

/// Distance of the near clipping plane in metres.
pub const NEAR_M: f32 = 0.25;

/// A vertex in screen space: pixel position and the value to interpolate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScreenVertex {
    /// Pixel position.
    pub p: Vec2,
    /// Interpolated linearly across the triangle in screen space.
    pub value: f32,
}

/// Clips a camera-space triangle against z = NEAR_M (Sutherland-Hodgman); returns 0, 3 or 4
/// vertices in order.
pub fn clip_near(v: [Vec3; 3]) -> (usize, [Vec3; 4]) {
    let mut out = [Vec3::ZERO; 4];
    let mut n = 0;
    for i in 0..3 {
        let (a, b) = (v[i], v[(i + 1) % 3]);
        let (ina, inb) = (a.z >= NEAR_M, b.z >= NEAR_M);
        if ina {
            out[n] = a;
            n += 1;
        }
        if ina != inb {
            let t = (NEAR_M - a.z) / (b.z - a.z);
            out[n] = a + (b - a) * t;
            n += 1;
        }
    }
    (n, out)
}

/// Calls `visit(x, y, value)` for every pixel of a `width` x `height` image whose centre lies
/// inside the screen triangle (either winding; pixels on a shared edge go to one side only).
pub fn fill_triangle(v: [ScreenVertex; 3], width: u32, height: u32, mut visit: impl FnMut(usize, usize, f32)) {
    let [a, b, c] = v;
    let area = (b.p - a.p).perp_dot(c.p - a.p);
    if area.abs() < 1e-12 || !area.is_finite() {
        return;
    }
    let min = a.p.min(b.p).min(c.p);
    let max = a.p.max(b.p).max(c.p);
    let x0 = (min.x - 0.5).ceil().max(0.0) as i64;
    let y0 = (min.y - 0.5).ceil().max(0.0) as i64;
    let x1 = ((max.x - 0.5).floor() as i64).min(width as i64 - 1);
    let y1 = ((max.y - 0.5).floor() as i64).min(height as i64 - 1);
    if x0 > x1 || y0 > y1 {
        return;
    }
    let inv = 1.0 / area;
    // Top-left style tie break: an edge owns its pixels only if it faces one fixed way.
    let owns = |e0: Vec2, e1: Vec2| {
        let d = (e1 - e0) * area.signum();
        d.y < 0.0 || (d.y == 0.0 && d.x > 0.0)
    };
    let edges = [(b.p, c.p), (c.p, a.p), (a.p, b.p)];
    let bias: [f32; 3] = edges.map(|(e0, e1)| if owns(e0, e1) { 0.0 } else { -1e-7 });
    for y in y0..=y1 {
        let py = y as f32 + 0.5;
        for x in x0..=x1 {
            let p = Vec2::new(x as f32 + 0.5, py);
            let w0 = (c.p - b.p).perp_dot(p - b.p) * inv;
            let w1 = (a.p - c.p).perp_dot(p - c.p) * inv;
            let w2 = 1.0 - w0 - w1;
            if w0 + bias[0] < 0.0 || w1 + bias[1] < 0.0 || w2 + bias[2] < 0.0 {
                continue;
            }
            visit(x as usize, y as usize, w0 * a.value + w1 * b.value + w2 * c.value);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sv(x: f32, y: f32) -> ScreenVertex {
        ScreenVertex { p: Vec2::new(x, y), value: 1.0 }
    }

    #[test]
    fn two_triangles_of_a_square_cover_it_exactly_once() {
        let mut count = vec![0u32; 16 * 16];
        for tri in [[sv(2.0, 2.0), sv(10.0, 2.0), sv(10.0, 10.0)], [sv(2.0, 2.0), sv(10.0, 10.0), sv(2.0, 10.0)]] {
            fill_triangle(tri, 16, 16, |x, y, _| count[y * 16 + x] += 1);
        }
        assert_eq!(count.iter().filter(|&&c| c == 1).count(), 64);
        assert!(count.iter().all(|&c| c <= 1));
    }

    #[test]
    fn near_clipping_keeps_the_front_part() {
        let (n, _) = clip_near([Vec3::new(0.0, 0.0, -1.0), Vec3::new(1.0, 0.0, -1.0), Vec3::new(0.0, 1.0, -2.0)]);
        assert_eq!(n, 0);
        let (n, out) = clip_near([Vec3::new(0.0, 0.0, 5.0), Vec3::new(1.0, 0.0, -1.0), Vec3::new(0.0, 1.0, 5.0)]);
        assert_eq!(n, 4);
        assert!(out[..n].iter().all(|v| v.z >= NEAR_M - 1e-6));
    }

    #[test]
    fn value_interpolates_linearly() {
        let tri = [
            ScreenVertex { p: Vec2::new(0.0, 0.0), value: 0.0 },
            ScreenVertex { p: Vec2::new(8.0, 0.0), value: 8.0 },
            ScreenVertex { p: Vec2::new(0.0, 8.0), value: 0.0 },
        ];
        fill_triangle(tri, 8, 8, |x, _, v| assert!((v - (x as f32 + 0.5)).abs() < 1e-4));
    }
}
