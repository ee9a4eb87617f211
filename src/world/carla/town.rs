//! The town layout: a residential street (sometimes with a side road), houses with
//! driveways, street trees, hedges and garden trees.

use super::props::{Prop, random_tree};
use super::{Layout, Slot, TARGET_RADIUS_M, jitter, pick};
use crate::world::Material;
use crate::world::ground::{CentreLine, Patch, Road, Surface, Terrain};
use crate::world::mesh::Frame2;
use glam::{Vec2, Vec3};
use rand::RngExt;
use rand::rngs::StdRng;

const TOWN_LEAVES: Vec3 = Vec3::new(0.18, 0.34, 0.12);

/// Draws a town layout.
pub(super) fn town(rng: &mut StdRng) -> Layout {
    let mut lay = Layout::new(Terrain::Lawn);
    let main = Road {
        a: Vec2::new(-80.0, 0.0),
        b: Vec2::new(80.0, 0.0),
        lanes_each_way: 1,
        lane_m: 3.25,
        sidewalk_m: 2.0,
        surface: Surface::Asphalt,
        centre_line: CentreLine::Dashed,
        crosswalks: false,
    };
    lay.ground.roads.push(main);
    let hw = main.half_width();
    lay.slots.push(Slot::lane(Vec2::new(-TARGET_RADIUS_M, -1.6), Vec2::new(TARGET_RADIUS_M, -1.6), 1.0));
    lay.slots.push(Slot::lane(Vec2::new(TARGET_RADIUS_M, 1.6), Vec2::new(-TARGET_RADIUS_M, 1.6), 1.0));
    if rng.random_bool(0.5) {
        let x = rng.random_range(-8.0..8.0f32);
        let side = pick(rng, &[-1.0f32, 1.0]);
        let r = Road {
            a: Vec2::new(x, 0.0),
            b: Vec2::new(x, side * 80.0),
            lanes_each_way: 1,
            lane_m: 3.0,
            sidewalk_m: 0.0,
            surface: Surface::Asphalt,
            centre_line: CentreLine::None,
            crosswalks: false,
        };
        lay.ground.roads.push(r);
        lay.slots.push(Slot::lane(
            Vec2::new(x + 1.5 * side, side * (hw + 3.0)),
            Vec2::new(x + 1.5 * side, side * TARGET_RADIUS_M),
            0.6,
        ));
    }
    let walls = [
        Material::HouseWall(Vec3::new(0.85, 0.80, 0.68)),
        Material::HouseWall(Vec3::new(0.75, 0.70, 0.62)),
        Material::HouseWall(Vec3::new(0.70, 0.45, 0.35)),
        Material::HouseWall(Vec3::new(0.86, 0.86, 0.82)),
        Material::HouseWall(Vec3::new(0.60, 0.66, 0.70)),
    ];
    let roofs = [
        Vec3::new(0.55, 0.20, 0.14),
        Vec3::new(0.30, 0.28, 0.28),
        Vec3::new(0.42, 0.26, 0.16),
        Vec3::new(0.25, 0.30, 0.38),
    ];
    for side in [-1.0f32, 1.0] {
        let mut x = rng.random_range(-44.0..-36.0f32);
        while x < 44.0 {
            let (length, width) = (rng.random_range(8.0..12.0f32), rng.random_range(7.0..10.0f32));
            let setback = rng.random_range(2.0..4.5f32);
            let y = side * (hw + 2.0 + setback + width / 2.0);
            let f = Frame2::new(Vec2::new(x + length / 2.0, y), 0.0);
            let house = Prop::Gabled {
                f,
                length,
                width,
                wall_h: pick(rng, &[3.4f32, 5.8, 6.2, 6.6]),
                rise: rng.random_range(2.0..3.5),
                wall: pick(rng, &walls),
                roof: pick(rng, &roofs),
            };
            if lay.try_prop(house, true) {
                // A driveway beside the house, often with a parked vehicle.
                let dx = x + length + 2.0;
                let depth = setback + width * 0.8;
                let centre = Vec2::new(dx, side * (hw + 2.0 + depth / 2.0));
                lay.ground.patches.push(Patch {
                    centre,
                    yaw: std::f32::consts::FRAC_PI_2,
                    size: Vec2::new(depth, 3.2),
                    surface: Surface::Concrete,
                    bay_m: 0.0,
                });
                if dx.abs() < TARGET_RADIUS_M {
                    let yaw = if side > 0.0 { std::f32::consts::FRAC_PI_2 } else { -std::f32::consts::FRAC_PI_2 };
                    lay.slots.push(Slot::spot(Vec2::new(dx, side * (hw + 2.0 + setback + 2.5)), yaw, 2.0, 5.5));
                }
            }
            x += length + rng.random_range(5.0..9.0f32);
        }
    }
    // Street trees on the verges, their canopies over the sidewalk and the kerb.
    for side in [-1.0f32, 1.0] {
        let mut x = rng.random_range(-40.0..-34.0f32);
        while x < 40.0 {
            if rng.random_bool(0.6) {
                let tree =
                    random_tree(rng, 1.8..2.6, 2.5..3.5, 4.5..6.0, TOWN_LEAVES, |_, _| Vec2::new(x, side * (hw + 1.4)));
                lay.try_prop(tree, true);
            }
            x += rng.random_range(7.0..12.0f32);
        }
    }
    // Hedges between the sidewalk and the gardens, broken by the driveways.
    for side in [-1.0f32, 1.0] {
        let mut x = rng.random_range(-42.0..-36.0f32);
        while x < 42.0 {
            let length = rng.random_range(4.0..9.0f32);
            if rng.random_bool(0.6) {
                let leaves = jitter(rng, Vec3::new(0.14, 0.30, 0.10), 0.15);
                let hedge = Prop::Block {
                    f: Frame2::new(Vec2::new(x + length / 2.0, side * (hw + 2.0 + 0.7)), 0.0),
                    length,
                    width: 0.9,
                    height: rng.random_range(1.1..1.8),
                    material: Material::Foliage(leaves),
                };
                lay.try_prop(hedge, true);
            }
            x += length + rng.random_range(0.5..3.0f32);
        }
    }
    // Garden trees.
    for _ in 0..rng.random_range(6..12) {
        let tree = random_tree(rng, 2.0..3.8, 2.0..3.5, 4.5..7.5, TOWN_LEAVES, |rng, _| {
            let side = pick(rng, &[-1.0f32, 1.0]);
            Vec2::new(rng.random_range(-40.0..40.0f32), side * rng.random_range(hw + 1.5..30.0))
        });
        lay.try_prop(tree, true);
    }
    lay
}
