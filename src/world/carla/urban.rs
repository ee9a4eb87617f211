//! The urban layout: a main street and a cross street with sidewalks, rows of tall
//! buildings (or a parking lot) on the four blocks, street lamps, bins, benches and trees.

use super::props::{Prop, random_tree};
use super::{Layout, Slot, TARGET_RADIUS_M, pick, pick_jitter};
use crate::world::Material;
use crate::world::ground::{CentreLine, Patch, Road, Surface, Terrain};
use crate::world::mesh::Frame2;
use glam::{Vec2, Vec3};
use rand::RngExt;
use rand::rngs::StdRng;

const URBAN_LEAVES: Vec3 = Vec3::new(0.16, 0.32, 0.12);

/// Draws an urban layout.
pub(super) fn urban(rng: &mut StdRng) -> Layout {
    let mut lay = Layout::new(Terrain::Plaza);
    let cross_x = rng.random_range(-4.0..4.0f32);
    let main_lanes = if rng.random_bool(0.7) { 2 } else { 1 };
    let main = Road {
        a: Vec2::new(-80.0, 0.0),
        b: Vec2::new(80.0, 0.0),
        lanes_each_way: main_lanes,
        lane_m: 3.5,
        sidewalk_m: 3.5,
        surface: Surface::Asphalt,
        centre_line: CentreLine::DoubleYellow,
        crosswalks: true,
    };
    let cross = Road {
        a: Vec2::new(cross_x, -80.0),
        b: Vec2::new(cross_x, 80.0),
        lanes_each_way: 1,
        lane_m: 3.5,
        sidewalk_m: 3.0,
        surface: Surface::Asphalt,
        centre_line: CentreLine::DoubleYellow,
        crosswalks: true,
    };
    let (mh, ch) = (main.half_width(), cross.half_width());
    lay.ground.roads = vec![main, cross];
    // Lanes, right-hand traffic: the main road's run through the intersection, the cross
    // street's stop short of it.
    for k in 0..main_lanes {
        let y = (k as f32 + 0.5) * 3.5;
        lay.slots.push(Slot::lane(Vec2::new(-TARGET_RADIUS_M, -y), Vec2::new(TARGET_RADIUS_M, -y), 1.0));
        lay.slots.push(Slot::lane(Vec2::new(TARGET_RADIUS_M, y), Vec2::new(-TARGET_RADIUS_M, y), 1.0));
    }
    let off = mh + 1.5;
    lay.slots.push(Slot::lane(Vec2::new(cross_x + 1.75, off), Vec2::new(cross_x + 1.75, TARGET_RADIUS_M), 0.5));
    lay.slots.push(Slot::lane(Vec2::new(cross_x - 1.75, -off), Vec2::new(cross_x - 1.75, -TARGET_RADIUS_M), 0.5));
    lay.slots.push(Slot::lane(Vec2::new(cross_x - 1.75, TARGET_RADIUS_M), Vec2::new(cross_x - 1.75, off), 0.5));
    lay.slots.push(Slot::lane(Vec2::new(cross_x + 1.75, -TARGET_RADIUS_M), Vec2::new(cross_x + 1.75, -off), 0.5));
    // Blocks: a row of buildings on each street front, or an open parking lot.
    let wall_colours = [
        Vec3::new(0.62, 0.58, 0.52),
        Vec3::new(0.45, 0.47, 0.50),
        Vec3::new(0.66, 0.52, 0.42),
        Vec3::new(0.78, 0.76, 0.70),
        Vec3::new(0.40, 0.33, 0.30),
    ];
    for (sx, sy) in [(1.0f32, 1.0f32), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)] {
        let x_edge = cross_x + sx * (ch + 3.0 + 0.3);
        let y_edge = sy * (mh + 3.5 + 0.3);
        if rng.random_bool(0.25) {
            // A parking lot with a couple of spots near the street.
            let size = Vec2::new(16.0, 14.0);
            let centre = Vec2::new(x_edge + sx * (size.x / 2.0 + 0.5), y_edge + sy * (size.y / 2.0 + 0.5));
            lay.ground.patches.push(Patch { centre, yaw: 0.0, size, surface: Surface::Asphalt, bay_m: 2.6 });
            let near = Vec2::new(centre.x - sx * 3.0, y_edge + sy * 3.0);
            lay.slots.push(Slot::spot(near, std::f32::consts::FRAC_PI_2, 0.6, 5.5));
            continue;
        }
        // Buildings along the main street, from the corner outwards.
        let mut x = x_edge;
        while (x - cross_x).abs() < 48.0 {
            let frontage = rng.random_range(8.0..16.0f32);
            let depth = rng.random_range(10.0..20.0f32);
            let height = rng.random_range(9.0..38.0f32);
            let setback = rng.random_range(0.0..1.5f32);
            let centre = Vec2::new(x + sx * frontage / 2.0, y_edge + sy * (setback + depth / 2.0));
            let wall = pick_jitter(rng, &wall_colours, 0.1);
            lay.try_prop(Prop::building(centre, frontage, depth, height, wall), true);
            x += sx * (frontage + rng.random_range(0.0..4.0f32));
        }
        // And along the cross street.
        let mut y = y_edge + sy * 21.0;
        while y.abs() < 45.0 {
            let frontage = rng.random_range(8.0..15.0f32);
            let depth = rng.random_range(9.0..16.0f32);
            let height = rng.random_range(9.0..30.0f32);
            let centre = Vec2::new(x_edge + sx * depth / 2.0, y + sy * frontage / 2.0);
            let wall = pick_jitter(rng, &wall_colours, 0.1);
            lay.try_prop(Prop::building(centre, depth, frontage, height, wall), true);
            y += sy * (frontage + rng.random_range(0.0..4.0f32));
        }
    }
    // Street lamps at the kerb, their arms over the road, and bins and benches on the sidewalks.
    for side in [-1.0f32, 1.0] {
        let mut x = rng.random_range(-44.0..-36.0f32);
        while x < 44.0 {
            let yaw = if side > 0.0 { -std::f32::consts::FRAC_PI_2 } else { std::f32::consts::FRAC_PI_2 };
            let lamp =
                Prop::Lamp { f: Frame2::new(Vec2::new(x, side * (mh + 1.0)), yaw), height: rng.random_range(6.5..8.0) };
            lay.try_prop(lamp, true);
            x += rng.random_range(16.0..24.0f32);
        }
    }
    for _ in 0..rng.random_range(3..8) {
        let at =
            Vec2::new(rng.random_range(-35.0..35.0f32), pick(rng, &[-1.0f32, 1.0]) * (mh + rng.random_range(1.2..3.0)));
        let item = if rng.random_bool(0.5) {
            let colour = pick(rng, &[Vec3::new(0.15, 0.3, 0.18), Vec3::splat(0.25), Vec3::new(0.45, 0.3, 0.2)]);
            Prop::Block {
                f: Frame2::new(at, 0.0),
                length: 0.7,
                width: 0.7,
                height: 1.1,
                material: Material::Solid(colour),
            }
        } else {
            let wood = Material::Solid(Vec3::new(0.42, 0.28, 0.16));
            Prop::Block { f: Frame2::new(at, 0.0), length: 1.9, width: 0.6, height: 0.55, material: wood }
        };
        lay.try_prop(item, true);
    }
    // A few street trees on the sidewalks' outer edge.
    for _ in 0..rng.random_range(0..5) {
        let tree = random_tree(rng, 1.6..2.4, 2.8..3.2, 4.5..6.0, URBAN_LEAVES, |rng, _| {
            Vec2::new(rng.random_range(-30.0..30.0f32), pick(rng, &[-1.0f32, 1.0]) * (mh + 2.8))
        });
        lay.try_prop(tree, true);
    }
    lay
}
