//! End-to-end tests of the `aod` binary (ripgrep's shape: one binary, a temp folder per test).
//! Bad-input cases use hand-made datasets; `generate.rs` runs the built-in benchmark.

mod cache;
mod config;
mod degenerate;
mod fuzz;
mod generate;
mod heads;
mod import;
mod kill;
mod layering;
mod map;
mod pipeline;
mod policy;
mod safety;
mod space;
mod table2;
mod train;
mod util;

use serde_json::json;
use util::{Fixture, HEIGHT, TestDir, WIDTH, write_png};

/// Makes the fixture, lets `breakage` change it, saves it and runs `aod dataset inspect`.
fn inspect_broken(breakage: impl FnOnce(&mut Fixture)) -> util::Run {
    let td = TestDir::new();
    let mut fx = Fixture::new(&td, "data");
    breakage(&mut fx);
    fx.save();
    td.aod(&["dataset", "inspect", fx.dir()])
}

#[test]
fn inspect_prints_tables_and_a_summary_without_a_config_file() {
    let td = TestDir::new();
    let fx = Fixture::new(&td, "data");
    // No configs/default.json in the temp folder: a DIR must be enough.
    let run = td.aod(&["dataset", "inspect", fx.dir()]);
    let out = run.success();
    for needle in [
        "scenarios  2 (1 train, 0 val, 1 test)",
        "images     8 of 64x32 px, 4 per scenario",
        "instances per class",
        "car",
        "bus",
        "box size per scale",
        "occlusion per scenario",
        "rural-01",
        "urban-01",
    ] {
        assert!(out.contains(needle), "{needle:?} missing in\n{out}");
    }
    let last = out.lines().last().unwrap();
    assert!(last.ends_with(": 2 scenarios, 8 images, 16 instances; valid"), "{last}");
    // Every view has one of two instances occluded (50 %).
    let urban = out.lines().find(|l| l.starts_with("urban-01")).unwrap();
    assert!(urban.contains("50.0%  50.0%  50.0%"), "{urban}");
}

#[test]
fn inspect_json_goes_to_stdout_and_to_the_out_file() {
    let td = TestDir::new();
    let fx = Fixture::new(&td, "data");
    let run = td.aod(&["dataset", "inspect", fx.dir(), "--json", "--out", "stats/inspect.json"]);
    let stats: serde_json::Value = serde_json::from_str(run.success()).unwrap();
    assert_eq!(stats["n_images"], 8);
    assert_eq!(stats["n_instances"], 16);
    assert_eq!(stats["instances_per_class"], json!({"car": 8, "bus": 8}));
    assert_eq!(stats["per_scale"][0]["mean_box_height_px"], 10.0);
    assert_eq!(stats["per_scale"][1]["mean_box_width_px"], 10.0);
    assert_eq!(stats["per_scenario"][0]["name"], "rural-01");
    assert_eq!(stats["per_scenario"][0]["split"], "test");
    assert_eq!(stats["per_scenario"][0]["n_targets"], 2);
    assert_eq!(stats["per_scenario"][1]["occlusion"]["n_views_heavily_occluded"], 4);
    assert_eq!(stats["n_hidden"], 0);
    let file: serde_json::Value =
        serde_json::from_slice(&std::fs::read(td.join("stats/inspect.json")).unwrap()).unwrap();
    assert_eq!(file, stats);
    assert!(run.stderr.contains("8 images, 16 instances; valid"), "{}", run.stderr);
}

#[test]
fn inspect_without_dir_reads_the_config() {
    let td = TestDir::new();
    Fixture::new(&td, "data");
    td.write("exp.json", r#"{"name": "t", "dataset": {"dir": "data"}}"#);
    let out = td.aod(&["--config", "exp.json", "dataset", "inspect"]);
    assert!(out.success().contains("data: 2 scenarios"));
    // Without DIR and without a config file, the config error is reported.
    td.aod(&["dataset", "inspect"]).fails_with(&["configs/default.json"]);
}

#[test]
fn inspect_reports_a_missing_folder_or_file() {
    let td = TestDir::new();
    td.aod(&["dataset", "inspect", "nowhere"]).fails_with(&["nowhere", "does not exist"]);
    let fx = Fixture::new(&td, "data");
    std::fs::remove_file(fx.root.join("annotations.json")).unwrap();
    td.aod(&["dataset", "inspect", fx.dir()]).fails_with(&["annotations.json: file is missing"]);
}

#[test]
fn missing_image_is_named() {
    inspect_broken(|fx| {
        std::fs::remove_file(fx.root.join("images/urban-01/1_0_1.png")).unwrap();
    })
    .fails_with(&["images/urban-01/1_0_1.png: image file is missing", "annotations.json image 8"]);
}

#[test]
fn truncated_image_is_caught_by_decoding() {
    inspect_broken(|fx| {
        let path = fx.root.join("images/rural-01/0_0_1.png");
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    })
    .fails_with(&["images/rural-01/0_0_1.png: cannot decode the image"]);
    inspect_broken(|fx| {
        std::fs::write(fx.root.join("images/rural-01/1_0_0.png"), "not a png").unwrap();
    })
    .fails_with(&["images/rural-01/1_0_0.png: cannot decode the image"]);
}

#[test]
fn image_of_the_wrong_size_is_named() {
    inspect_broken(|fx| {
        write_png(&fx.root.join("images/urban-01/0_0_1.png"), WIDTH, HEIGHT - 2);
    })
    .fails_with(&["images/urban-01/0_0_1.png: image is 64x30 pixels but annotations.json image 6 declares 64x32"]);
}

#[test]
fn images_of_mixed_declared_sizes_are_rejected() {
    inspect_broken(|fx| fx.images()[3]["width"] = json!(32))
        .fails_with(&["annotations.json: image 4 (rural-01 1_0_1) is 32x32 but image 1 is 64x32"]);
}

#[test]
fn box_outside_the_image_is_named() {
    inspect_broken(|fx| fx.boxes()[2]["bbox"] = json!([50.0, 4.0, 20.0, 10.0])).fails_with(&[
        "annotations.json: annotation 3 (image 2, rural-01 0_0_1): bbox [50.0, 4.0, 20.0, 10.0]: x + w exceeds the image width 64",
    ]);
    inspect_broken(|fx| fx.boxes()[0]["bbox"] = json!([1.0, -2.0, 5.0, 5.0]))
        .fails_with(&["annotation 1 (image 1", "y < 0"]);
    inspect_broken(|fx| fx.boxes()[0]["bbox"] = json!([1.0, 2.0, 0.0, 5.0]))
        .fails_with(&["annotation 1 (image 1", "width w must be > 0"]);
    inspect_broken(|fx| fx.boxes()[0]["bbox"] = json!([1.0, 2.0, 5.0, 40.0]))
        .fails_with(&["annotation 1 (image 1", "y + h exceeds the image height 32"]);
}

#[test]
fn visibility_outside_unit_range_is_rejected() {
    inspect_broken(|fx| fx.boxes()[5]["visibility"] = json!(1.5))
        .fails_with(&["annotations.json: annotation 6 (image 3): visibility 1.5 is outside [0, 1]"]);
}

#[test]
fn unknown_category_and_image_are_named() {
    inspect_broken(|fx| fx.boxes()[4]["category_id"] = json!(9))
        .fails_with(&["annotations.json: annotation 5 (image 3): category_id 9 is not in `categories` (known: 1, 2)"]);
    inspect_broken(|fx| fx.boxes()[4]["image_id"] = json!(99))
        .fails_with(&["annotations.json: annotation 5: image_id 99 is not in `images`"]);
}

#[test]
fn duplicate_ids_are_rejected() {
    inspect_broken(|fx| fx.images()[2]["id"] = json!(1))
        .fails_with(&["annotations.json: image id 1 is used twice (`images[0]` and `images[2]`)"]);
    inspect_broken(|fx| fx.boxes()[3]["id"] = json!(2))
        .fails_with(&["annotations.json: annotation id 2 is used twice (`annotations[1]` and `annotations[3]`)"]);
    inspect_broken(|fx| fx.annotations["categories"][1]["id"] = json!(1))
        .fails_with(&["annotations.json: category id 1 is used twice"]);
}

#[test]
fn camera_outside_the_grid_names_the_axis() {
    inspect_broken(|fx| fx.images()[6]["camera"]["lat_idx"] = json!(5))
        .fails_with(&["annotations.json: image 7 (urban-01 1_5_0): camera lat_idx 5 is outside the grid (1 latitude)"]);
    inspect_broken(|fx| fx.images()[0]["camera"]["scale_idx"] = json!(2))
        .fails_with(&["camera scale_idx 2 is outside the grid (2 distances)"]);
}

#[test]
fn two_images_for_one_state_are_rejected() {
    inspect_broken(|fx| {
        let camera = fx.images()[4]["camera"].clone();
        fx.images()[5]["camera"] = camera;
    })
    .fails_with(&["annotations.json: images 5 and 6 are both scenario urban-01 at camera 0_0_0"]);
}

#[test]
fn scenario_missing_states_says_how_many_and_which() {
    inspect_broken(|fx| {
        // Drop urban-01's images 6 (0_0_1) and 8 (1_0_1) and their boxes.
        fx.images().retain(|img| ![6, 8].contains(&img["id"].as_u64().unwrap()));
        fx.boxes().retain(|a| ![6, 8].contains(&a["image_id"].as_u64().unwrap()));
    })
    .fails_with(&["annotations.json: scenario urban-01 has no image for 2 states of the grid (first missing: 0_0_1)"]);
}

#[test]
fn unknown_keys_are_named_with_their_json_path() {
    inspect_broken(|fx| {
        let camera = fx.images()[1]["camera"].clone();
        let img = fx.images()[1].as_object_mut().unwrap();
        img.remove("camera");
        img.insert("camerra".into(), camera);
    })
    .fails_with(&["annotations.json: at `images[1].camerra`: unknown field `camerra`"]);
    inspect_broken(|fx| fx.grid["latitudes"] = json!([45.0]))
        .fails_with(&["grid.json: at `latitudes`: unknown field `latitudes`"]);
    inspect_broken(|fx| fx.split["validation"] = json!([])).fails_with(&["split.json: at `validation`: unknown field"]);
}

#[test]
fn broken_json_and_bad_grids_are_named() {
    let td = TestDir::new();
    let fx = Fixture::new(&td, "data");
    std::fs::write(fx.root.join("annotations.json"), r#"{"images": [{"id": 1,"#).unwrap();
    td.aod(&["dataset", "inspect", fx.dir()]).fails_with(&["annotations.json: invalid JSON", "line 1"]);
    inspect_broken(|fx| fx.grid["latitudes_deg"] = json!([])).fails_with(&["grid.json: `latitudes_deg` is empty"]);
    inspect_broken(|fx| fx.images()[0]["camera"]["lon_idx"] = json!(-1))
        .fails_with(&["annotations.json: at `images[0].camera.lon_idx`", "-1"]);
}

#[test]
fn file_names_must_stay_inside_the_dataset() {
    inspect_broken(|fx| fx.images()[2]["file_name"] = json!("/etc/passwd")).fails_with(&[
        "annotations.json: image 3: file_name `/etc/passwd` must be a relative path inside the dataset folder",
    ]);
    inspect_broken(|fx| fx.images()[2]["file_name"] = json!("images/../../x.png"))
        .fails_with(&["image 3: file_name `images/../../x.png` must be a relative path"]);
}

#[test]
fn bad_splits_are_named() {
    inspect_broken(|fx| fx.split = json!({"train": ["urban-01", "town-07"], "test": ["rural-01"]}))
        .fails_with(&["split.json: `train` names scenario town-07, which has no images (known: rural-01, urban-01)"]);
    inspect_broken(|fx| fx.split = json!({"train": ["urban-01", "rural-01"], "test": ["rural-01"]}))
        .fails_with(&["split.json: scenario rural-01 is in both `train` and `test`"]);
    inspect_broken(|fx| fx.split = json!({"train": ["urban-01"], "val": ["rural-01"], "test": ["rural-01"]}))
        .fails_with(&["split.json: scenario rural-01 is in both `val` and `test`"]);
    inspect_broken(|fx| fx.split = json!({"train": ["urban-01"], "test": []}))
        .fails_with(&["split.json: scenario rural-01 is in none of `train`, `val` and `test`"]);
}

#[test]
fn preview_draws_every_view_with_its_boxes() {
    use aod::dataset::preview::{BLOCK_GAP_PX, THUMB_GAP_PX};
    let td = TestDir::new();
    let fx = Fixture::new(&td, "data");
    let run = td.aod(&["dataset", "preview", fx.dir(), "--scenario", "urban-01", "--out", "sheets/x.png"]);
    let out = run.success();
    assert!(out.contains("car: red") && out.contains("bus: green"), "{out}");
    let sheet = image::open(td.join("sheets/x.png")).unwrap().to_rgb8();
    // 2 longitudes in columns; 2 distance blocks of 1 latitude row each.
    assert_eq!(sheet.dimensions(), (2 * WIDTH + THUMB_GAP_PX, 2 * HEIGHT + BLOCK_GAP_PX));
    // The car's box at (4, 4) in the top-left view is drawn in red, solid.
    let red = image::Rgb([230, 25, 75]);
    assert_eq!(*sheet.get_pixel(4, 4), red);
    assert_eq!(*sheet.get_pixel(5, 4), red);
    // The same box in the far view at longitude 1 (bottom-right thumbnail).
    let (x0, y0) = (WIDTH + THUMB_GAP_PX, HEIGHT + BLOCK_GAP_PX);
    assert_eq!(*sheet.get_pixel(x0 + 4, y0 + 4), red);
    // The bus (visibility 0.3) is dashed: its top edge has gaps.
    let green = image::Rgb([60, 180, 75]);
    let top: Vec<bool> = (30..50).map(|x| *sheet.get_pixel(x, 4) == green).collect();
    assert!(top[0] && top.iter().any(|lit| !lit), "{top:?}");
}

#[test]
fn preview_defaults_to_the_run_folder_and_rejects_unknown_scenarios() {
    let td = TestDir::new();
    let fx = Fixture::new(&td, "data");
    td.write("exp.json", r#"{"name": "t", "runs_dir": "runs", "dataset": {"dir": "data"}}"#);
    let run = td.aod(&["-c", "exp.json", "dataset", "preview", "--scenario", "rural-01"]);
    assert!(run.success().contains("rural-01.png"));
    assert!(td.join("runs/t/preview/rural-01.png").is_file());
    td.aod(&["dataset", "preview", fx.dir(), "--scenario", "nope", "--out", "x.png"])
        .fails_with(&["no scenario `nope`", "available: rural-01, urban-01"]);
    assert!(!td.join("x.png").exists());
}
