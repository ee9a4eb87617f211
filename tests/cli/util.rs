//! Test helpers: a temporary folder per test, running the `aod` binary in it, and a small
//! hand-made dataset to break in specific ways.

use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::Command;

/// A temporary folder that is the working directory of every `aod` run in it.
pub struct TestDir {
    dir: tempfile::TempDir,
}

/// The outcome of one `aod` run.
pub struct Run {
    /// The command line, for messages.
    pub args: Vec<String>,
    /// Exit code (`None` when killed by a signal).
    pub code: Option<i32>,
    /// Standard output.
    pub stdout: String,
    /// Standard error.
    pub stderr: String,
}

/// The `aod` binary under test: `AOD_BIN` if set (a copy of this build's binary, when several
/// worktrees share one target folder), else the one cargo built for these tests.
pub fn aod_bin() -> PathBuf {
    std::env::var_os("AOD_BIN").map_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_aod")), PathBuf::from)
}

impl TestDir {
    /// A fresh, empty folder.
    pub fn new() -> Self {
        Self { dir: tempfile::Builder::new().prefix("aod-test-").tempdir().expect("creating a temporary folder") }
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        self.dir.path()
    }

    /// A path inside the folder.
    pub fn join(&self, rel: impl AsRef<Path>) -> PathBuf {
        self.dir.path().join(rel)
    }

    /// Writes a file (creating its parent folders).
    pub fn write(&self, rel: impl AsRef<Path>, bytes: impl AsRef<[u8]>) {
        let path = self.join(rel);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, bytes).unwrap();
    }

    /// Runs `aod` with `args` in this folder.
    pub fn aod(&self, args: &[&str]) -> Run {
        self.aod_env(&[], args)
    }

    /// Runs `aod` with `args` and extra environment variables in this folder.
    pub fn aod_env(&self, env: &[(&str, &str)], args: &[&str]) -> Run {
        let out = Command::new(aod_bin())
            .args(args)
            .current_dir(self.path())
            .env_remove("RUST_LOG")
            .envs(env.iter().copied())
            .output()
            .expect("running aod");
        Run {
            args: args.iter().map(|a| a.to_string()).collect(),
            code: out.status.code(),
            stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        }
    }
}

impl Run {
    /// Asserts exit code 0 and returns stdout.
    #[track_caller]
    pub fn success(&self) -> &str {
        assert_eq!(
            self.code,
            Some(0),
            "aod {:?} failed\nstdout:\n{}\nstderr:\n{}",
            self.args,
            self.stdout,
            self.stderr
        );
        &self.stdout
    }

    /// Asserts exit code 1 and that stderr holds every one of `needles`.
    #[track_caller]
    pub fn fails_with(&self, needles: &[&str]) {
        assert_eq!(
            self.code,
            Some(1),
            "aod {:?} should fail with exit code 1\nstdout:\n{}\nstderr:\n{}",
            self.args,
            self.stdout,
            self.stderr
        );
        for needle in needles {
            assert!(self.stderr.contains(needle), "aod {:?}: stderr lacks {needle:?}:\n{}", self.args, self.stderr);
        }
    }
}

/// Image size of the fixture.
pub const WIDTH: u32 = 64;
/// Image size of the fixture.
pub const HEIGHT: u32 = 32;
/// The fixture's scenarios, sorted; the first is in the test split.
pub const SCENARIOS: [&str; 2] = ["rural-01", "urban-01"];

/// A small valid dataset on disk: 2 longitudes (no wrap) x 1 latitude x 2 distances, two
/// scenarios, 64x32 PNGs, a car (visible) and a bus (visibility 0.3) in every image. Change
/// the JSON values and call [`Fixture::save`] to break it.
pub struct Fixture {
    /// The dataset folder.
    pub root: PathBuf,
    /// `grid.json`.
    pub grid: Value,
    /// `annotations.json`.
    pub annotations: Value,
    /// `split.json`.
    pub split: Value,
}

/// `(lon, lat, scale)` of every state of the fixture's grid, in flat-index order.
pub const STATES: [(usize, usize, usize); 4] = [(0, 0, 0), (0, 0, 1), (1, 0, 0), (1, 0, 1)];

impl Fixture {
    /// Writes the fixture, images included, into `dir/name`.
    pub fn new(td: &TestDir, name: &str) -> Self {
        let root = td.join(name);
        let mut images = Vec::new();
        let mut annotations = Vec::new();
        for scenario in SCENARIOS {
            for (lon, lat, scale) in STATES {
                let id = images.len() as u64 + 1;
                let file_name = format!("images/{scenario}/{lon}_{lat}_{scale}.png");
                images.push(json!({
                    "id": id, "file_name": file_name, "width": WIDTH, "height": HEIGHT,
                    "scenario": scenario,
                    "camera": {"lon_idx": lon, "lat_idx": lat, "scale_idx": scale}
                }));
                // Nearer views (scale 0) give bigger boxes.
                let (w, h) = if scale == 0 { (20.0, 10.0) } else { (10.0, 6.0) };
                for (k, (category, x, vis)) in [(1, 4.0, 1.0), (2, 30.0, 0.3)].into_iter().enumerate() {
                    annotations.push(json!({
                        "id": annotations.len() as u64 + 1, "image_id": id,
                        "category_id": category, "bbox": [x, 4.0, w, h], "area": w * h,
                        "iscrowd": 0, "visibility": vis, "truncated": false,
                        "instance_id": k + 1
                    }));
                }
                let path = root.join(&file_name);
                std::fs::create_dir_all(path.parent().unwrap()).unwrap();
                write_png(&path, WIDTH, HEIGHT);
            }
        }
        let fixture = Self {
            root,
            grid: json!({
                "longitudes_deg": [0.0, 90.0], "wrap_longitude": false,
                "latitudes_deg": [45.0], "distances_m": [40.0, 80.0]
            }),
            annotations: json!({
                "info": {"description": "hand-made test dataset"},
                "images": images,
                "annotations": annotations,
                "categories": [{"id": 1, "name": "car"}, {"id": 2, "name": "bus"}]
            }),
            split: json!({"train": [SCENARIOS[1]], "test": [SCENARIOS[0]]}),
        };
        fixture.save();
        fixture
    }

    /// (Re)writes the three JSON files.
    pub fn save(&self) {
        for (file, value) in
            [("grid.json", &self.grid), ("annotations.json", &self.annotations), ("split.json", &self.split)]
        {
            std::fs::write(self.root.join(file), serde_json::to_vec_pretty(value).unwrap()).unwrap();
        }
    }

    /// The dataset folder as a string argument.
    pub fn dir(&self) -> &str {
        self.root.to_str().unwrap()
    }

    /// The annotations' `images` list.
    pub fn images(&mut self) -> &mut Vec<Value> {
        self.annotations["images"].as_array_mut().unwrap()
    }

    /// The annotations' `annotations` list.
    pub fn boxes(&mut self) -> &mut Vec<Value> {
        self.annotations["annotations"].as_array_mut().unwrap()
    }
}

/// Writes a `width` x `height` RGB PNG with a gradient.
pub fn write_png(path: &Path, width: u32, height: u32) {
    let img = image::RgbImage::from_fn(width, height, |x, y| image::Rgb([(x * 4) as u8, (y * 8) as u8, 128]));
    img.save(path).unwrap();
}

/// The JSON file at `path` under `td` (panics, naming it, when it cannot be read or parsed).
pub fn json(td: &TestDir, path: &str) -> Value {
    serde_json::from_slice(&std::fs::read(td.join(path)).unwrap_or_else(|e| panic!("{path}: {e}"))).unwrap()
}

/// Validates every message of the MCAP file `path` against the JSON schema embedded beside its
/// channel, panicking on the first invalid one; returns how many were checked.
pub fn validate_mcap(path: &Path) -> u64 {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
    let mut validators = std::collections::BTreeMap::new();
    for (&id, c) in &summary.channels {
        let schema: Value = serde_json::from_slice(&c.schema.as_ref().expect("a schema").data).unwrap();
        validators.insert(id, jsonschema::validator_for(&schema).unwrap());
    }
    let mut checked = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let message: Value = serde_json::from_slice(&m.data).unwrap();
        let errors: Vec<String> = validators[&m.channel.id].iter_errors(&message).map(|e| e.to_string()).collect();
        assert!(errors.is_empty(), "{}: {} at {}: {errors:?}", path.display(), m.channel.topic, m.log_time);
        checked += 1;
    }
    checked
}

/// `s` with every run of spaces made one: a padded markdown table as its cells read.
pub fn squeezed(s: &str) -> String {
    s.split(' ').filter(|w| !w.is_empty()).collect::<Vec<_>>().join(" ")
}

/// `configs/smoke.json` at 96 x 64 pixels without supersampling (CI time), every budget as
/// smoke has it: the tests that run every stage use it; the images' size is a parameter of the
/// same code.
pub fn small_smoke_config() -> serde_json::Value {
    use serde_json::json;
    let smoke = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/smoke.json");
    let mut cfg: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(smoke).unwrap()).unwrap();
    (cfg["dataset"]["render"]["width"], cfg["dataset"]["render"]["height"]) = (json!(96), json!(64));
    cfg["dataset"]["render"]["supersample"] = json!(1);
    cfg
}

/// Writes [`small_smoke_config`] as `smoke.json` in `td` (run `smoke`, dataset
/// `datasets/smoke`, as the smoke config's) and returns that name for `--config`.
pub fn write_small_smoke(td: &TestDir) -> &'static str {
    td.write("smoke.json", serde_json::to_string_pretty(&small_smoke_config()).unwrap());
    "smoke.json"
}

/// [`small_smoke_config`] below the smoke budget, for tests that run the whole pipeline more
/// than once: no held-out folds, a few BC samples, DQN updates and DCCL steps, one timed
/// episode. Each stage runs; none learns much.
pub fn below_smoke_config() -> serde_json::Value {
    use serde_json::json;
    let mut cfg = small_smoke_config();
    cfg["heldout"]["folds"] = json!(0);
    cfg["bc"]["epoch_samples"] = json!(160);
    (cfg["dqn"]["updates"], cfg["dqn"]["eval_every_steps"], cfg["dqn"]["learning_starts"]) =
        (json!(100), json!(100), json!(50));
    for (key, v) in [("steps", 80), ("warmup_steps", 40), ("epsilon_decay_steps", 40), ("eval_every_steps", 80)] {
        cfg["dccl"][key] = json!(v);
    }
    cfg["eval"]["speed_episodes"] = json!(1);
    cfg
}
