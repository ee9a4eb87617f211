//! The `carla-aod` preset: urban, town and rural scenarios shaped like the paper's CARLA-AOD
//! (Section IV-A): 3 to 8 target vehicles of 4 classes near the centre O, with varied colours
//! and traffic-like placement, and occluders that hide them from some viewpoints and not
//! others (urban: tall buildings beside the streets; town: houses and trees; rural: trees,
//! barns, sheds and silos). Every layout is built in a local frame with axis-aligned roads
//! and then turned by a random angle, so roads do not always line up with the longitudes.

use super::ground::{CentreLine, Ground, Patch, Road, Surface, Terrain};
use super::mesh::{Frame2, MeshBuilder};
use super::{Lighting, Material, ScenarioKind, Scene, Vehicle, VehicleClass, mix_seed};
use glam::{Vec2, Vec3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// Vehicles are centred within this radius of O (metres), so the area fills the frame at 40 m.
pub const TARGET_RADIUS_M: f32 = 12.0;

/// The names and kinds of the preset's scenarios: `urban-01`, ..., `town-01`, ..., `rural-01`, ...
pub fn scenario_list(per_kind: usize) -> Vec<(String, ScenarioKind)> {
    ScenarioKind::ALL.iter().flat_map(|&k| (1..=per_kind).map(move |i| (format!("{}-{i:02}", k.name()), k))).collect()
}

/// Something that stands on the ground: the occluders.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Prop {
    /// A flat-roofed block with a window grid, and a plant room 2.5 m tall on the roof if `hut`.
    Building { f: Frame2, length: f32, width: f32, height: f32, wall: Vec3, hut: bool },
    /// Walls with a gable roof (houses, barns, sheds).
    Gabled { f: Frame2, length: f32, width: f32, wall_h: f32, rise: f32, wall: Material, roof: Vec3 },
    /// A trunk and an ellipsoid canopy.
    Tree { at: Vec2, trunk_h: f32, canopy_r: f32, canopy_h: f32, leaves: Vec3 },
    /// A grain silo.
    Silo { at: Vec2, radius: f32, height: f32 },
    /// A plain box: a bin, a bench, a hedge, a hay bale, a shipping container.
    Block { f: Frame2, length: f32, width: f32, height: f32, material: Material },
    /// A street lamp: a pole with an arm reaching along the heading.
    Lamp { f: Frame2, height: f32 },
}

impl Prop {
    /// An axis-aligned building (x extent `length`, y extent `width`); blocks over 14 m get a plant room.
    fn building(centre: Vec2, length: f32, width: f32, height: f32, wall: Vec3) -> Prop {
        Prop::Building { f: Frame2::new(centre, 0.0), length, width, height, wall, hut: height > 14.0 }
    }

    /// Footprint as (frame, length, width) and top height.
    fn footprint(&self) -> (Frame2, f32, f32, f32) {
        match *self {
            Prop::Building { f, length, width, height, hut, .. } => {
                (f, length, width, height + if hut { 2.5 } else { 0.0 })
            }
            Prop::Gabled { f, length, width, wall_h, rise, .. } => (f, length + 0.6, width + 0.6, wall_h + rise),
            Prop::Tree { at, canopy_r, canopy_h, .. } => {
                (Frame2::new(at, 0.0), 2.0 * canopy_r, 2.0 * canopy_r, canopy_h + canopy_r * 0.8)
            }
            Prop::Silo { at, radius, height } => {
                (Frame2::new(at, 0.0), 2.0 * radius, 2.0 * radius, height + 0.5 * radius)
            }
            Prop::Block { f, length, width, height, .. } => (f, length, width, height),
            Prop::Lamp { f, height } => (f.offset(LAMP_ARM_M / 2.0, 0.0), LAMP_ARM_M + 0.4, 0.4, height + 0.3),
        }
    }

    /// The prop lowered so its top is at most `limit` metres (a building loses its plant
    /// room first; nothing goes below 3 m for buildings or 10% of its size for the rest).
    fn capped(self, limit: f32) -> Prop {
        let (.., top) = self.footprint();
        let scale = (limit / top).clamp(0.1, 1.0);
        match self {
            Prop::Building { f, length, width, height, wall, .. } => {
                Prop::Building { f, length, width, height: height.min(limit).max(3.0), wall, hut: false }
            }
            Prop::Silo { at, radius, height } => {
                Prop::Silo { at, radius, height: (limit - 0.5 * radius).max(height * 0.1) }
            }
            Prop::Tree { at, trunk_h, canopy_r, canopy_h, leaves } => Prop::Tree {
                at,
                trunk_h: trunk_h * scale,
                canopy_r: canopy_r * scale,
                canopy_h: canopy_h * scale,
                leaves,
            },
            Prop::Gabled { f, length, width, wall_h, rise, wall, roof } => {
                Prop::Gabled { f, length, width, wall_h: wall_h * scale, rise: rise * scale, wall, roof }
            }
            Prop::Block { f, length, width, height, material } => {
                Prop::Block { f, length, width, height: height.min(limit).max(0.3), material }
            }
            Prop::Lamp { f, height } => Prop::Lamp { f, height: (limit - 0.3).max(2.0).min(height) },
        }
    }

    fn turned(self, rot: f32) -> Prop {
        let t = |f: Frame2| Frame2::new(Vec2::from_angle(rot).rotate(f.origin), f.yaw + rot);
        let p = |v: Vec2| Vec2::from_angle(rot).rotate(v);
        match self {
            Prop::Building { f, length, width, height, wall, hut } => {
                Prop::Building { f: t(f), length, width, height, wall, hut }
            }
            Prop::Gabled { f, length, width, wall_h, rise, wall, roof } => {
                Prop::Gabled { f: t(f), length, width, wall_h, rise, wall, roof }
            }
            Prop::Tree { at, trunk_h, canopy_r, canopy_h, leaves } => {
                Prop::Tree { at: p(at), trunk_h, canopy_r, canopy_h, leaves }
            }
            Prop::Silo { at, radius, height } => Prop::Silo { at: p(at), radius, height },
            Prop::Block { f, length, width, height, material } => {
                Prop::Block { f: t(f), length, width, height, material }
            }
            Prop::Lamp { f, height } => Prop::Lamp { f: t(f), height },
        }
    }

    fn build(&self, m: &mut MeshBuilder) {
        match *self {
            Prop::Building { f, length, width, height, wall, hut } => {
                let roof = m.material(Material::Solid(Vec3::new(0.32, 0.31, 0.30)));
                let facade = m.material(Material::Facade(wall));
                m.oriented_box(f, length, width, 0.0, height, roof, facade, 0);
                if hut {
                    // A rooftop plant room breaks the silhouette.
                    let hut_wall = m.material(Material::Solid(wall * 0.8));
                    let at = f.offset(length * 0.15, -width * 0.1);
                    m.oriented_box(at, length * 0.3, width * 0.3, height, height + 2.5, roof, hut_wall, 0);
                }
            }
            Prop::Gabled { f, length, width, wall_h, rise, wall, roof } => {
                let w = m.material(wall);
                let r = m.material(Material::Roof(roof));
                m.oriented_box(f, length, width, 0.0, wall_h, w, w, 0);
                m.gable_roof(f, length, width, wall_h, rise, 0.3, r, w, 0);
            }
            Prop::Tree { at, trunk_h, canopy_r, canopy_h, leaves } => {
                let bark = m.material(Material::Solid(Vec3::new(0.28, 0.2, 0.13)));
                let leaf = m.material(Material::Foliage(leaves));
                m.oriented_box(Frame2::new(at, 0.4), 0.45, 0.45, 0.0, trunk_h + 0.5, bark, bark, 0);
                m.ellipsoid(at.extend(canopy_h), Vec3::new(canopy_r, canopy_r, canopy_r * 0.8), 6, 10, leaf, 0);
            }
            Prop::Silo { at, radius, height } => {
                let metal = m.material(Material::Roof(Vec3::new(0.62, 0.63, 0.66)));
                m.cylinder(at, radius, 0.0, height, 14, metal, metal, 0);
                m.ellipsoid(at.extend(height), Vec3::new(radius, radius, radius * 0.5), 3, 14, metal, 0);
            }
            Prop::Block { f, length, width, height, material } => {
                let mat = m.material(material);
                m.oriented_box(f, length, width, 0.0, height, mat, mat, 0);
            }
            Prop::Lamp { f, height } => {
                let steel = m.material(Material::Solid(Vec3::splat(0.35)));
                let glow = m.material(Material::Solid(Vec3::new(0.9, 0.88, 0.75)));
                m.oriented_box(f, 0.2, 0.2, 0.0, height, steel, steel, 0);
                m.oriented_box(
                    f.offset(LAMP_ARM_M / 2.0, 0.0),
                    LAMP_ARM_M,
                    0.12,
                    height - 0.12,
                    height,
                    steel,
                    steel,
                    0,
                );
                m.oriented_box(f.offset(LAMP_ARM_M - 0.2, 0.0), 0.5, 0.3, height - 0.3, height - 0.12, steel, glow, 0);
            }
        }
    }
}

/// Reach of a street lamp's arm in metres.
const LAMP_ARM_M: f32 = 1.8;

/// An oriented rectangle for overlap tests.
#[derive(Debug, Clone, Copy)]
struct Rect {
    f: Frame2,
    half: Vec2,
}

impl Rect {
    fn new(f: Frame2, length: f32, width: f32) -> Self {
        Self { f, half: Vec2::new(length / 2.0, width / 2.0) }
    }

    fn axes(&self) -> [Vec2; 2] {
        let d = Vec2::from_angle(self.f.yaw);
        [d, d.perp()]
    }

    /// Separating-axis test.
    fn overlaps(&self, o: &Rect, margin: f32) -> bool {
        let d = o.f.origin - self.f.origin;
        for axis in self.axes().into_iter().chain(o.axes()) {
            let r = |q: &Rect| {
                let [a, b] = q.axes();
                q.half.x * a.dot(axis).abs() + q.half.y * b.dot(axis).abs()
            };
            if d.dot(axis).abs() > r(self) + r(o) + margin {
                return false;
            }
        }
        true
    }

    fn contains(&self, p: Vec2, margin: f32) -> bool {
        let l = Vec2::from_angle(-self.f.yaw).rotate(p - self.f.origin);
        l.x.abs() <= self.half.x + margin && l.y.abs() <= self.half.y + margin
    }
}

/// A place a vehicle may stand: a lane segment or a parking spot, in the local frame.
#[derive(Debug, Clone, Copy)]
struct Slot {
    /// Start of the segment the vehicle centre may slide along.
    from: Vec2,
    /// End of the segment.
    to: Vec2,
    /// Heading of a vehicle in the slot.
    yaw: f32,
    /// Relative chance of being picked.
    weight: f32,
    /// Longest vehicle that fits (metres).
    max_len: f32,
}

impl Slot {
    fn lane(from: Vec2, to: Vec2, weight: f32) -> Self {
        let yaw = (to - from).to_angle();
        Self { from, to, yaw, weight, max_len: 13.0 }
    }

    fn spot(at: Vec2, yaw: f32, weight: f32, max_len: f32) -> Self {
        Self { from: at, to: at, yaw, weight, max_len }
    }
}

/// Layout under construction, in the local frame.
struct Layout {
    /// Roads, patches and terrain in the local frame (seed set when the scene is made).
    ground: Ground,
    props: Vec<Prop>,
    slots: Vec<Slot>,
}

impl Layout {
    fn new(terrain: Terrain) -> Self {
        Self { ground: Ground { roads: vec![], patches: vec![], terrain, seed: 0 }, props: vec![], slots: vec![] }
    }

    /// The ground turned by `rot` about O, with its texture seed.
    fn ground(&self, rot: f32, seed: u64) -> Ground {
        let r = |v: Vec2| Vec2::from_angle(rot).rotate(v);
        let g = &self.ground;
        Ground {
            roads: g.roads.iter().map(|x| Road { a: r(x.a), b: r(x.b), ..*x }).collect(),
            patches: g.patches.iter().map(|x| Patch { centre: r(x.centre), yaw: x.yaw + rot, ..*x }).collect(),
            terrain: match g.terrain {
                Terrain::Fields { cell_m, yaw } => Terrain::Fields { cell_m, yaw: yaw + rot },
                t => t,
            },
            seed,
        }
    }

    /// Adds `p` unless its base stands on a road or patch or in a slot, or it overlaps
    /// another prop.
    fn try_prop(&mut self, p: Prop, keep_off_slots: bool) -> bool {
        let (f, l, w, _) = p.footprint();
        let r = Rect::new(f, l, w);
        // A canopy or a lamp's arm may overhang a lane (vehicles are later kept from under
        // it); its trunk or pole may not stand there.
        let base = match p {
            Prop::Tree { at, .. } => Rect::new(Frame2::new(at, 0.0), 1.5, 1.5),
            Prop::Lamp { f, .. } => Rect::new(f, 0.6, 0.6),
            _ => r,
        };
        let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0), (0.0, 0.0)]
            .map(|(a, b)| base.f.to_world(Vec2::new(a * base.half.x, b * base.half.y)));
        if corners.iter().any(|&c| self.ground.is_paved(c, 0.3)) {
            return false;
        }
        if keep_off_slots && self.slots.iter().any(|s| slot_rect(s).overlaps(&base, 0.5)) {
            return false;
        }
        if self.props.iter().any(|q| {
            let (qf, ql, qw, _) = q.footprint();
            Rect::new(qf, ql, qw).overlaps(&r, 0.5)
        }) {
            return false;
        }
        self.props.push(p);
        true
    }
}

fn slot_rect(s: &Slot) -> Rect {
    let mid = (s.from + s.to) / 2.0;
    let len = (s.to - s.from).length() + s.max_len.min(6.0);
    Rect::new(Frame2::new(mid, s.yaw), len, 2.6)
}

fn pick<T: Copy>(rng: &mut StdRng, items: &[T]) -> T {
    items[rng.random_range(0..items.len())]
}

fn pick_jitter(rng: &mut StdRng, colours: &[Vec3], amount: f32) -> Vec3 {
    let c = pick(rng, colours);
    jitter(rng, c, amount)
}

fn jitter(rng: &mut StdRng, c: Vec3, amount: f32) -> Vec3 {
    (c * (1.0 + rng.random_range(-amount..amount))).clamp(Vec3::ZERO, Vec3::ONE)
}

const CAR_COLOURS: [Vec3; 10] = [
    Vec3::new(0.86, 0.86, 0.86),
    Vec3::new(0.62, 0.63, 0.65),
    Vec3::new(0.07, 0.07, 0.08),
    Vec3::new(0.32, 0.33, 0.35),
    Vec3::new(0.66, 0.07, 0.06),
    Vec3::new(0.09, 0.19, 0.55),
    Vec3::new(0.10, 0.30, 0.16),
    Vec3::new(0.86, 0.70, 0.10),
    Vec3::new(0.70, 0.60, 0.45),
    Vec3::new(0.85, 0.38, 0.08),
];

const URBAN_LEAVES: Vec3 = Vec3::new(0.16, 0.32, 0.12);
const TOWN_LEAVES: Vec3 = Vec3::new(0.18, 0.34, 0.12);
const RURAL_LEAVES: Vec3 = Vec3::new(0.17, 0.31, 0.10);

/// A tree of random size: canopy radius, trunk height and canopy-centre height drawn from the
/// ranges (metres), leaves jittered around `leaves`; `at` places it given its canopy radius.
fn random_tree(
    rng: &mut StdRng,
    canopy_r: std::ops::Range<f32>,
    trunk_h: std::ops::Range<f32>,
    canopy_h: std::ops::Range<f32>,
    leaves: Vec3,
    at: impl FnOnce(&mut StdRng, f32) -> Vec2,
) -> Prop {
    let canopy_r = rng.random_range(canopy_r);
    let at = at(rng, canopy_r);
    let (trunk_h, canopy_h) = (rng.random_range(trunk_h), rng.random_range(canopy_h));
    Prop::Tree { at, trunk_h, canopy_r, canopy_h, leaves: jitter(rng, leaves, 0.2) }
}

fn urban(rng: &mut StdRng) -> Layout {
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

fn town(rng: &mut StdRng) -> Layout {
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

fn rural(rng: &mut StdRng) -> Layout {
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

/// Class frequencies per kind (car, van, truck, bus).
fn class_weights(kind: ScenarioKind) -> [f32; 4] {
    match kind {
        ScenarioKind::Urban => [0.36, 0.20, 0.16, 0.28],
        ScenarioKind::Town => [0.44, 0.24, 0.14, 0.18],
        ScenarioKind::Rural => [0.34, 0.22, 0.28, 0.16],
    }
}

fn pick_class(rng: &mut StdRng, w: [f32; 4]) -> VehicleClass {
    let mut r = rng.random_range(0.0..w.iter().sum::<f32>());
    for (c, wi) in VehicleClass::ALL.into_iter().zip(w) {
        if r < wi {
            return c;
        }
        r -= wi;
    }
    VehicleClass::Car
}

/// Places 3 to 8 vehicles in the layout's slots without overlaps. The first is of class
/// `first` when it fits (so every class appears in scenarios of every kind), the rest are
/// drawn with the kind's class frequencies.
fn place_vehicles(rng: &mut StdRng, kind: ScenarioKind, first: VehicleClass, lay: &Layout) -> Vec<Vehicle> {
    let n = rng.random_range(3..=8);
    let mut out: Vec<Vehicle> = Vec::with_capacity(n);
    let total: f32 = lay.slots.iter().map(|s| s.weight).sum();
    let obstacles: Vec<Rect> = lay
        .props
        .iter()
        .map(|p| {
            let (f, l, w, _) = p.footprint();
            Rect::new(f, l, w)
        })
        .collect();
    for attempt in 0..400 {
        if out.len() == n {
            break;
        }
        let class = if out.is_empty() && attempt < 200 { first } else { pick_class(rng, class_weights(kind)) };
        let (l, w, h) = class.nominal_size();
        let size =
            [l * rng.random_range(0.94..1.06), w * rng.random_range(0.97..1.03), h * rng.random_range(0.94..1.05)];
        let mut r = rng.random_range(0.0..total);
        let Some(slot) = lay.slots.iter().find(|s| {
            r -= s.weight;
            r < 0.0
        }) else {
            continue;
        };
        if size[0] > slot.max_len {
            continue;
        }
        let t = rng.random_range(0.0..=1.0f32);
        let pos = slot.from.lerp(slot.to, t);
        if pos.length() > TARGET_RADIUS_M {
            continue;
        }
        let yaw = slot.yaw + rng.random_range(-0.04..0.04);
        let rect = Rect::new(Frame2::new(pos, yaw), size[0], size[1]);
        let clear = out
            .iter()
            .all(|v| !Rect::new(Frame2::new(Vec2::from(v.position), v.yaw), v.size[0], v.size[1]).overlaps(&rect, 1.0))
            && obstacles.iter().all(|o| !o.overlaps(&rect, 0.4));
        if clear {
            out.push(Vehicle { class, position: pos.to_array(), yaw, size });
        }
    }
    out
}

/// Adds a vehicle's mesh (object id `object`) in the world frame.
fn build_vehicle(m: &mut MeshBuilder, v: &Vehicle, object: u16, rng: &mut StdRng) {
    let f = Frame2::new(Vec2::from(v.position), v.yaw);
    let [l, w, h] = v.size;
    let rubber = m.material(Material::Rubber);
    let glass = m.material(Material::Glass);
    let wheels = |m: &mut MeshBuilder, xs: &[f32], r: f32| {
        for &x in xs {
            for s in [-1.0f32, 1.0] {
                m.oriented_box(f.offset(x, s * (w / 2.0 - 0.14)), r * 2.0, 0.28, 0.0, r * 2.0, rubber, rubber, object);
            }
        }
    };
    match v.class {
        VehicleClass::Car => {
            let paint = m.material(Material::Paint(pick_jitter(rng, &CAR_COLOURS, 0.08)));
            wheels(m, &[-(l / 2.0 - 0.85), l / 2.0 - 0.85], 0.32);
            let belt = h * 0.6;
            m.oriented_box(f, l, w, 0.28, belt, paint, paint, object);
            let cabin = f.offset(-0.06 * l, 0.0);
            m.oriented_box(cabin, 0.5 * l, 0.9 * w, belt, h, paint, glass, object);
        }
        VehicleClass::Van => {
            let paint = m.material(Material::Paint(pick_jitter(
                rng,
                &[CAR_COLOURS[0], CAR_COLOURS[1], CAR_COLOURS[5], CAR_COLOURS[4], CAR_COLOURS[3]],
                0.06,
            )));
            wheels(m, &[-(l / 2.0 - 0.9), l / 2.0 - 0.9], 0.34);
            let hood = 0.85;
            m.oriented_box(f.offset(-hood / 2.0, 0.0), l - hood, w, 0.3, h, paint, paint, object);
            m.oriented_box(f.offset(l / 2.0 - hood / 2.0, 0.0), hood, w, 0.3, 1.05, paint, paint, object);
            // Windscreen and front side windows as thin glass slabs on the body.
            m.oriented_box(f.offset(l / 2.0 - hood + 0.02, 0.0), 0.06, w * 0.9, 1.15, h - 0.15, glass, glass, object);
            m.oriented_box(f.offset(l / 2.0 - hood - 0.6, 0.0), 1.0, w + 0.04, 1.2, h - 0.25, glass, glass, object);
        }
        VehicleClass::Truck => {
            let cab_paint = m.material(Material::Paint(pick_jitter(rng, &CAR_COLOURS, 0.08)));
            let cargo_colour = pick(
                rng,
                &[
                    Vec3::splat(0.88),
                    Vec3::splat(0.7),
                    Vec3::new(0.2, 0.35, 0.6),
                    Vec3::new(0.7, 0.15, 0.1),
                    Vec3::new(0.85, 0.5, 0.1),
                ],
            );
            let cargo = m.material(Material::Paint(jitter(rng, cargo_colour, 0.05)));
            let chassis = m.material(Material::Solid(Vec3::splat(0.12)));
            wheels(m, &[l / 2.0 - 1.1, -(l / 2.0 - 1.3), -(l / 2.0 - 2.5)], 0.45);
            m.oriented_box(f, l, w - 0.3, 0.45, 1.0, chassis, chassis, object);
            let cab_len = 2.1;
            m.oriented_box(
                f.offset(l / 2.0 - cab_len / 2.0, 0.0),
                cab_len,
                w,
                0.5,
                h - 0.35,
                cab_paint,
                cab_paint,
                object,
            );
            m.oriented_box(f.offset(l / 2.0 - 0.04, 0.0), 0.1, w * 0.88, 1.6, h - 0.6, glass, glass, object);
            m.oriented_box(f.offset(l / 2.0 - 0.8, 0.0), 0.9, w + 0.04, 1.7, h - 0.7, glass, glass, object);
            let cargo_len = l - cab_len - 0.3;
            m.oriented_box(f.offset(-l / 2.0 + cargo_len / 2.0, 0.0), cargo_len, w, 1.0, h, cargo, cargo, object);
        }
        VehicleClass::Bus => {
            let colour = pick(
                rng,
                &[
                    Vec3::new(0.88, 0.72, 0.10),
                    Vec3::new(0.70, 0.10, 0.08),
                    Vec3::new(0.12, 0.30, 0.62),
                    Vec3::new(0.15, 0.50, 0.25),
                    Vec3::splat(0.88),
                ],
            );
            let paint = m.material(Material::Paint(jitter(rng, colour, 0.05)));
            let roof = m.material(Material::Solid(Vec3::splat(0.82)));
            wheels(m, &[l / 2.0 - 2.4, -(l / 2.0 - 3.0)], 0.5);
            m.oriented_box(f, l, w, 0.35, h, roof, paint, object);
            m.oriented_box(f.offset(-0.3, 0.0), l - 1.6, w + 0.04, 1.45, 2.6, glass, glass, object);
            m.oriented_box(f.offset(l / 2.0 - 0.02, 0.0), 0.08, w * 0.92, 1.0, 2.75, glass, glass, object);
        }
    }
}

/// The tallest a prop on footprint `r` may be: 3 m below every camera that hovers over it
/// (footprint expanded by 4 m), and below every camera's line of sight to O, so no view is
/// a wall and every view sees the centre of the target area. `None` when nothing limits it.
fn height_limit(r: &Rect, cameras: &[Vec3]) -> Option<f32> {
    let centre = Vec3::new(0.0, 0.0, 0.5);
    let mut limit: Option<f32> = None;
    let mut lower = |z: f32| limit = Some(limit.map_or(z, |l: f32| l.min(z)));
    for c in cameras {
        if r.contains(c.truncate(), 4.0) {
            lower(c.z - 3.0);
        }
        // The sight line rises from O to the camera: its first point over the footprint is its lowest.
        if let Some(t) = (0..=200).map(|i| i as f32 / 200.0).find(|&t| r.contains(centre.lerp(*c, t).truncate(), 0.5)) {
            lower(centre.lerp(*c, t).z - 0.5);
        }
    }
    limit
}

/// Builds one scenario's world. `attempt` re-draws the layout when a screened layout
/// does not pose an active problem; `cameras` are the grid's camera positions: props are
/// kept below them and below their lines of sight to O (see [`height_limit`]).
pub fn build_scene(seed: u64, name: &str, kind: ScenarioKind, index: usize, attempt: u32, cameras: &[Vec3]) -> Scene {
    let mut rng = StdRng::seed_from_u64(mix_seed(&[seed, kind as u64, index as u64, attempt as u64]));
    let mut lay = match kind {
        ScenarioKind::Urban => urban(&mut rng),
        ScenarioKind::Town => town(&mut rng),
        ScenarioKind::Rural => rural(&mut rng),
    };
    // Classes take turns as each scenario's first vehicle, shifted per kind.
    let first = VehicleClass::ALL[(index + 2 * kind as usize) % VehicleClass::ALL.len()];
    let vehicles_local = place_vehicles(&mut rng, kind, first, &lay);
    let rot = rng.random_range(0.0..std::f32::consts::TAU);
    let turn = |p: Vec2| Vec2::from_angle(rot).rotate(p);
    let mut m = MeshBuilder::default();
    let vehicles: Vec<Vehicle> = vehicles_local
        .iter()
        .map(|v| Vehicle { position: turn(Vec2::from(v.position)).to_array(), yaw: v.yaw + rot, ..v.clone() })
        .collect();
    for (k, v) in vehicles.iter().enumerate() {
        build_vehicle(&mut m, v, k as u16 + 1, &mut rng);
    }
    let mut extent = 20.0f32;
    for p in lay.props.iter_mut() {
        *p = p.turned(rot);
        let (f, l, w, top) = p.footprint();
        if let Some(limit) = height_limit(&Rect::new(f, l, w), cameras)
            && top > limit
        {
            *p = p.capped(limit);
        }
        let (f, l, w, top) = p.footprint();
        extent = extent.max(f.origin.length() + l.hypot(w) / 2.0 + top * 0.6);
        p.build(&mut m);
    }
    let sun_az = rng.random_range(0.0..std::f32::consts::TAU);
    let sun_el = rng.random_range(35f32..70.0).to_radians();
    let warmth = rng.random_range(0.0..1.0f32);
    let lighting = Lighting {
        sun_dir: Vec3::new(sun_el.cos() * sun_az.cos(), sun_el.cos() * sun_az.sin(), sun_el.sin()),
        sun_color: Vec3::new(1.0, 0.96 - 0.06 * warmth, 0.90 - 0.12 * warmth) * rng.random_range(0.72..0.9),
        ambient: Vec3::new(0.36, 0.39, 0.46) * rng.random_range(0.85..1.1),
        sky: Vec3::new(0.74, 0.81, 0.90),
    };
    let ground_seed = rng.random::<u64>();
    Scene {
        name: name.to_string(),
        kind,
        triangles: m.triangles,
        materials: m.materials,
        vehicles,
        ground: lay.ground(rot, ground_seed),
        lighting,
        extent_m: extent.min(90.0),
        texture_seed: rng.random::<u64>(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::ViewGrid;

    fn cameras() -> Vec<Vec3> {
        let g = ViewGrid::carla_aod();
        g.states()
            .map(|s| {
                let (lon, lat, d) = g.pose(s).unwrap();
                crate::render::camera::Camera::on_hemisphere(lon, lat, d, 160, 128, 48.0).position
            })
            .collect()
    }

    #[test]
    fn every_scenario_has_3_to_8_vehicles_near_o_and_no_overlaps() {
        let cams = cameras();
        for (i, (name, kind)) in scenario_list(2).into_iter().enumerate() {
            let s = build_scene(11, &name, kind, i, 0, &cams);
            assert!((3..=8).contains(&s.vehicles.len()), "{name}: {}", s.vehicles.len());
            for (a, va) in s.vehicles.iter().enumerate() {
                assert!(Vec2::from(va.position).length() <= TARGET_RADIUS_M + 1e-3);
                let ra = Rect::new(Frame2::new(Vec2::from(va.position), va.yaw), va.size[0], va.size[1]);
                for vb in &s.vehicles[a + 1..] {
                    let rb = Rect::new(Frame2::new(Vec2::from(vb.position), vb.yaw), vb.size[0], vb.size[1]);
                    assert!(!ra.overlaps(&rb, 0.0), "{name}: vehicles overlap");
                }
            }
            // Every vehicle has triangles with its object id.
            for k in 0..s.vehicles.len() {
                assert!(s.triangles.iter().any(|t| t.object as usize == k + 1));
            }
        }
    }

    #[test]
    fn no_triangle_reaches_a_camera() {
        let cams = cameras();
        for (i, (name, kind)) in scenario_list(2).into_iter().enumerate() {
            let s = build_scene(5, &name, kind, i, 0, &cams);
            for c in &cams {
                for t in &s.triangles {
                    let near_xy = t.v.iter().any(|v| (v.truncate() - c.truncate()).length() < 1.0);
                    if near_xy {
                        assert!(t.v.iter().all(|v| v.z < c.z - 1.0), "{name}: a prop reaches the camera at {c}");
                    }
                }
            }
        }
    }

    /// Whether the segment p -> q crosses triangle `t` (Moller-Trumbore).
    fn segment_hits(p: Vec3, q: Vec3, t: &[Vec3; 3]) -> bool {
        let d = q - p;
        let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
        let h = d.cross(e2);
        let a = e1.dot(h);
        if a.abs() < 1e-9 {
            return false;
        }
        let f = 1.0 / a;
        let s = p - t[0];
        let u = f * s.dot(h);
        let qv = s.cross(e1);
        let v = f * d.dot(qv);
        let along = f * e2.dot(qv);
        (0.0..=1.0).contains(&u) && v >= 0.0 && u + v <= 1.0 && (0.0..=1.0).contains(&along)
    }

    #[test]
    fn every_camera_sees_the_centre_past_the_scenery() {
        let tri = [Vec3::new(1.0, -1.0, -1.0), Vec3::new(1.0, 1.0, -1.0), Vec3::new(1.0, 0.0, 1.0)];
        assert!(segment_hits(Vec3::ZERO, Vec3::new(2.0, 0.0, 0.0), &tri));
        assert!(!segment_hits(Vec3::ZERO, Vec3::new(0.9, 0.0, 0.0), &tri), "the segment stops short");
        let cams = cameras();
        let centre = Vec3::new(0.0, 0.0, 0.5);
        for (i, (name, kind)) in scenario_list(2).into_iter().enumerate() {
            let s = build_scene(9, &name, kind, i, 0, &cams);
            for c in &cams {
                let blocked = s.triangles.iter().filter(|t| t.object == 0).any(|t| segment_hits(centre, *c, &t.v));
                assert!(!blocked, "{name}: scenery blocks the line of sight from {c} to O");
            }
        }
    }

    #[test]
    fn same_seed_same_scene() {
        let cams = cameras();
        let a = build_scene(3, "town-01", ScenarioKind::Town, 0, 0, &cams);
        let b = build_scene(3, "town-01", ScenarioKind::Town, 0, 0, &cams);
        assert_eq!(a.triangles, b.triangles);
        assert_eq!(a.vehicles, b.vehicles);
        let c = build_scene(3, "town-01", ScenarioKind::Town, 0, 1, &cams);
        assert_ne!(a.vehicles, c.vehicles);
    }

    #[test]
    fn rectangles_overlap_by_separating_axes() {
        let a = Rect::new(Frame2::new(Vec2::ZERO, 0.0), 4.0, 2.0);
        assert!(a.overlaps(&Rect::new(Frame2::new(Vec2::new(3.9, 0.0), 0.0), 4.0, 2.0), 0.0));
        assert!(!a.overlaps(&Rect::new(Frame2::new(Vec2::new(4.1, 0.0), 0.0), 4.0, 2.0), 0.0));
        // Rotated 45 degrees: corners reach further.
        assert!(a.overlaps(&Rect::new(Frame2::new(Vec2::new(3.3, 0.0), 0.785), 2.0, 2.0), 0.0));
        assert!(a.contains(Vec2::new(1.9, 0.9), 0.0) && !a.contains(Vec2::new(2.1, 0.0), 0.0));
    }
}
