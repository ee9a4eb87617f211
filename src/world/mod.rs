//! Procedural scenarios: the target area O at the origin, target vehicles near it, occluders
//! that hide them from some viewpoints and not others, textured ground and a sun. World axes:
//! x east, y north, z up, metres. A [`Scene`] is triangles plus what the labels need.

pub mod carla;
pub mod ground;
pub mod mesh;

use glam::Vec3;
use serde::{Deserialize, Serialize};

pub use ground::Ground;

/// The kind of a scenario, as in CARLA-AOD's cities, towns and countryside.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ScenarioKind {
    /// Streets between tall buildings.
    Urban,
    /// Houses, gardens and street trees.
    Town,
    /// Fields, a country road, barns, sheds and trees.
    Rural,
}

impl ScenarioKind {
    /// All kinds, in the order scenarios are numbered.
    pub const ALL: [ScenarioKind; 3] = [ScenarioKind::Urban, ScenarioKind::Town, ScenarioKind::Rural];

    /// Lowercase name, the prefix of scenario names (`urban-01`).
    pub fn name(self) -> &'static str {
        match self {
            ScenarioKind::Urban => "urban",
            ScenarioKind::Town => "town",
            ScenarioKind::Rural => "rural",
        }
    }
}

/// The four vehicle classes of CARLA-AOD, with real-world sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VehicleClass {
    /// ~4.5 x 1.8 x 1.5 m.
    Car,
    /// ~5 x 2 x 2.2 m.
    Van,
    /// ~8 x 2.5 x 3.2 m, a cab and a cargo box.
    Truck,
    /// ~11 x 2.5 x 3.2 m.
    Bus,
}

impl VehicleClass {
    /// All classes, in category-id order (ids 1 to 4).
    pub const ALL: [VehicleClass; 4] = [VehicleClass::Car, VehicleClass::Van, VehicleClass::Truck, VehicleClass::Bus];

    /// The class name as written in `categories`.
    pub fn name(self) -> &'static str {
        match self {
            VehicleClass::Car => "car",
            VehicleClass::Van => "van",
            VehicleClass::Truck => "truck",
            VehicleClass::Bus => "bus",
        }
    }

    /// The COCO category id (1-based).
    pub fn category_id(self) -> u64 {
        self as u64 + 1
    }

    /// Nominal (length, width, height) in metres.
    pub fn nominal_size(self) -> (f32, f32, f32) {
        match self {
            VehicleClass::Car => (4.5, 1.8, 1.5),
            VehicleClass::Van => (5.0, 2.0, 2.2),
            VehicleClass::Truck => (8.0, 2.5, 3.2),
            VehicleClass::Bus => (11.0, 2.5, 3.2),
        }
    }
}

/// How a surface is shaded. Patterns are evaluated per pixel from the world position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Material {
    /// A plain colour (linear RGB albedo).
    Solid(Vec3),
    /// Vehicle paint: slightly glossy colour.
    Paint(Vec3),
    /// Dark, slightly blue glass.
    Glass,
    /// Tyres and undercarriage.
    Rubber,
    /// A building wall with a grid of windows (base colour; floors 3 m, windows 2.5 m apart).
    Facade(Vec3),
    /// A house wall with sparse windows.
    HouseWall(Vec3),
    /// Leaves, with a noisy darker texture.
    Foliage(Vec3),
    /// Roof tiles or sheet metal, with faint stripes.
    Roof(Vec3),
}

/// One triangle of the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triangle {
    /// Corners in world coordinates.
    pub v: [Vec3; 3],
    /// Index into [`Scene::materials`].
    pub material: u16,
    /// 0 for scenery, k + 1 for target vehicle k.
    pub object: u16,
}

/// A target vehicle as the labels need it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Vehicle {
    /// Its class.
    pub class: VehicleClass,
    /// Centre of its footprint on the ground (x, y) in metres.
    pub position: [f32; 2],
    /// Heading in radians from +x, counter-clockwise.
    pub yaw: f32,
    /// (length, width, height) of its 3-D bounding box in metres.
    pub size: [f32; 3],
}

impl Vehicle {
    /// The 8 corners of its 3-D bounding box in world coordinates.
    pub fn corners(&self) -> [Vec3; 8] {
        let (s, c) = self.yaw.sin_cos();
        let [l, w, h] = self.size;
        let mut out = [Vec3::ZERO; 8];
        for (i, corner) in out.iter_mut().enumerate() {
            let lx = if i & 1 == 0 { -l / 2.0 } else { l / 2.0 };
            let ly = if i & 2 == 0 { -w / 2.0 } else { w / 2.0 };
            let z = if i & 4 == 0 { 0.0 } else { h };
            *corner = Vec3::new(self.position[0] + c * lx - s * ly, self.position[1] + s * lx + c * ly, z);
        }
        out
    }
}

/// The sun and sky.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Unit vector pointing from the ground towards the sun.
    pub sun_dir: Vec3,
    /// Sun colour and strength (linear RGB).
    pub sun_color: Vec3,
    /// Ambient (sky) light (linear RGB).
    pub ambient: Vec3,
    /// Sky colour at the horizon, for rays that miss the ground.
    pub sky: Vec3,
}

/// A scenario's world, ready to render.
#[derive(Debug, Clone)]
pub struct Scene {
    /// Name, e.g. `urban-01`.
    pub name: String,
    /// Its kind.
    pub kind: ScenarioKind,
    /// Every triangle: vehicles, buildings, trees.
    pub triangles: Vec<Triangle>,
    /// Materials the triangles refer to.
    pub materials: Vec<Material>,
    /// The target vehicles; vehicle k's triangles have `object == k + 1`.
    pub vehicles: Vec<Vehicle>,
    /// The ground's layout and texture.
    pub ground: Ground,
    /// Sun and sky.
    pub lighting: Lighting,
    /// Radius in metres of a disc around O that holds every object (for the shadow map).
    pub extent_m: f32,
    /// Seed for per-pixel texture noise.
    pub texture_seed: u64,
}

/// Built-in world presets (`dataset.preset`, `aod dataset generate --preset`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// CARLA-AOD-shaped: urban, town and rural scenarios, cars, vans, trucks and buses.
    CarlaAod,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vehicle_corners_span_its_size_and_rotate() {
        let v = Vehicle {
            class: VehicleClass::Car,
            position: [10.0, -2.0],
            yaw: std::f32::consts::FRAC_PI_2,
            size: [4.5, 1.8, 1.5],
        };
        let c = v.corners();
        let (min, max) =
            c.iter().fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(a, b), &p| (a.min(p), b.max(p)));
        // Rotated by 90 degrees, its length lies along y.
        assert!((max.y - min.y - 4.5).abs() < 1e-4 && (max.x - min.x - 1.8).abs() < 1e-4);
        assert!((max.z - 1.5).abs() < 1e-6 && min.z == 0.0);
        assert!(((min.x + max.x) / 2.0 - 10.0).abs() < 1e-4);
    }
}
