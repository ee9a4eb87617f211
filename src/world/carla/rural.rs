//! The rural layout: a country road through fields, a farmyard with a barn, sheds and a
//! silo, lay-bys, hay bales, a shipping container, tree rows and clumps.

use super::props::{Prop, random_tree};
use super::{Layout, Slot, TARGET_RADIUS_M, jitter, pick};
use crate::world::Material;
use crate::world::ground::{CentreLine, Patch, Road, Surface, Terrain};
use crate::world::mesh::Frame2;
use glam::{Vec2, Vec3};
use rand::RngExt;
use rand::rngs::StdRng;

const RURAL_LEAVES: Vec3 = Vec3::new(0.17, 0.31, 0.10);

/// Draws a rural layout.
pub(super) fn rural(rng: &mut StdRng) -> Layout {
    let mut lay =
        Layout::new(Terrain::Fields { cell_m: rng.random_range(18.0..30.0), yaw: rng.random_range(-0.3..0.3) });
    let dirt = rng.random_bool(0.35);
    let road = Road {
        a: Vec2::new(-80.0, -3.0),
        b: Vec2::new(80.0, -3.0),
        lanes_each_way: 1,
        lane_m: 3.0,
        sidewalk_m: 0.0,
        surface: if dirt { Surface::Dirt } else { Surface::Asphalt },
        centre_line: if dirt { CentreLine::None } else { CentreLine::Dashed },
        crosswalks: false,
    };
    lay.ground.roads.push(road);
    lay.slots.push(Slot::lane(Vec2::new(-TARGET_RADIUS_M, -4.5), Vec2::new(TARGET_RADIUS_M, -4.5), 0.8));
    lay.slots.push(Slot::lane(Vec2::new(TARGET_RADIUS_M, -1.5), Vec2::new(-TARGET_RADIUS_M, -1.5), 0.8));
    // The farmyard north of the road with a barn at its back and sheds at its sides.
    let yard = Patch {
        centre: Vec2::new(rng.random_range(-3.0..3.0), 9.5),
        yaw: 0.0,
        size: Vec2::new(24.0, 13.0),
        surface: Surface::Dirt,
        bay_m: 0.0,
    };
    lay.ground.patches.push(yard);
    for k in 0..3 {
        let at =
            Vec2::new(yard.centre.x - 8.0 + 8.0 * k as f32 + rng.random_range(-1.0..1.0), rng.random_range(8.5..12.5));
        lay.slots.push(Slot::spot(at, rng.random_range(0.0..std::f32::consts::TAU), 1.0, 9.0));
    }
    let barn_len = rng.random_range(14.0..20.0f32);
    let barn = Prop::Gabled {
        f: Frame2::new(Vec2::new(yard.centre.x + rng.random_range(-4.0..4.0), 16.0 + 5.5), 0.0),
        length: barn_len,
        width: rng.random_range(9.0..11.0),
        wall_h: rng.random_range(5.0..7.0),
        rise: rng.random_range(3.0..4.5),
        wall: Material::Solid(pick(
            rng,
            &[Vec3::new(0.55, 0.14, 0.10), Vec3::new(0.45, 0.32, 0.22), Vec3::new(0.55, 0.55, 0.52)],
        )),
        roof: pick(rng, &[Vec3::new(0.35, 0.35, 0.37), Vec3::new(0.45, 0.18, 0.12)]),
    };
    lay.props.push(barn);
    for side in [-1.0f32, 1.0] {
        if rng.random_bool(0.8) {
            let shed = Prop::Gabled {
                f: Frame2::new(
                    Vec2::new(yard.centre.x + side * rng.random_range(12.5..14.5), rng.random_range(7.0..12.0)),
                    std::f32::consts::FRAC_PI_2,
                ),
                length: rng.random_range(5.0..8.0),
                width: rng.random_range(4.0..5.5),
                wall_h: rng.random_range(3.0..4.2),
                rise: rng.random_range(1.0..1.8),
                wall: Material::Solid(pick(
                    rng,
                    &[Vec3::new(0.50, 0.38, 0.25), Vec3::new(0.6, 0.6, 0.58), Vec3::new(0.3, 0.35, 0.3)],
                )),
                roof: Vec3::new(0.5, 0.5, 0.52),
            };
            if lay.try_prop(shed, true)
                && let Prop::Gabled { f, width, .. } = shed
            {
                // A vehicle parked along the shed's yard side, hidden from beyond the shed.
                let at = f.origin - Vec2::new(side * (width / 2.0 + 1.6), 0.0);
                lay.slots.push(Slot::spot(at, std::f32::consts::FRAC_PI_2, 1.5, 6.0));
            }
        }
    }
    // Lay-bys on the verge south of the road, between the trees of the row planted next.
    for _ in 0..2 {
        let at = Vec2::new(rng.random_range(-10.0..10.0f32), -7.4);
        lay.slots.push(Slot::spot(at, 0.0, 0.6, 9.0));
    }
    if rng.random_bool(0.6) {
        let silo = Prop::Silo {
            at: Vec2::new(yard.centre.x + pick(rng, &[-1.0f32, 1.0]) * (barn_len / 2.0 + 3.5), 21.0),
            radius: rng.random_range(2.0..3.0),
            height: rng.random_range(10.0..14.0),
        };
        lay.try_prop(silo, true);
    }
    // Hay bales stacked in the fields, and a shipping container at the yard's edge (a box
    // the size of a truck's cargo: a hard negative for the detector).
    for _ in 0..rng.random_range(1..4) {
        let centre = Vec2::new(rng.random_range(-35.0..35.0f32), rng.random_range(-30.0..30.0f32));
        let yaw = rng.random_range(0.0..std::f32::consts::PI);
        for k in 0..rng.random_range(2..6) {
            let f = Frame2::new(centre, yaw).offset(k as f32 * 1.8, 0.0);
            let straw = Material::Solid(jitter(rng, Vec3::new(0.72, 0.62, 0.35), 0.08));
            lay.try_prop(Prop::Block { f, length: 1.6, width: 1.6, height: 1.3, material: straw }, true);
        }
    }
    if rng.random_bool(0.6) {
        let colour = pick(rng, &[Vec3::new(0.2, 0.35, 0.6), Vec3::new(0.65, 0.2, 0.12), Vec3::new(0.3, 0.45, 0.3)]);
        let at = Vec2::new(yard.centre.x + pick(rng, &[-1.0f32, 1.0]) * rng.random_range(8.0..11.0), 20.0);
        let container = Prop::Block {
            f: Frame2::new(at, 0.0),
            length: 6.1,
            width: 2.45,
            height: 2.6,
            material: Material::Roof(colour),
        };
        lay.try_prop(container, true);
    }
    // Tree rows along the road's south side and clumps in the fields.
    let mut x = rng.random_range(-40.0..-30.0f32);
    while x < 40.0 {
        if rng.random_bool(0.7) {
            let tree =
                random_tree(rng, 2.5..4.5, 2.5..4.0, 5.5..9.0, RURAL_LEAVES, |_, r| Vec2::new(x, -7.5 - r * 0.6));
            lay.try_prop(tree, true);
        }
        x += rng.random_range(5.0..9.0f32);
    }
    for _ in 0..rng.random_range(4..10) {
        let tree = random_tree(rng, 2.5..5.0, 2.5..4.0, 5.5..9.5, RURAL_LEAVES, |rng, _| {
            Vec2::new(rng.random_range(-40.0..40.0f32), rng.random_range(-35.0..35.0f32))
        });
        lay.try_prop(tree, true);
    }
    lay
}
