//! `aod map` end to end: figures equal to pycocotools' on a fixture, perfect detections of a
//! dataset's own annotations, and clear errors for malformed detections.

use crate::util::{Fixture, TestDir};
use serde_json::{Value, json};

fn fixture(name: &str) -> Value {
    let path = format!("{}/tests/fixtures/map/{name}.json", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn map_reproduces_the_pycocotools_fixture_and_reports_per_image() {
    let td = TestDir::new();
    let f = fixture("crowded");
    td.write("gt.json", f["gt"].to_string());
    td.write("dets.json", f["detections"].to_string());
    let out =
        td.aod(&["map", "--gt", "gt.json", "--detections", "dets.json", "--json", "--per-image", "--out", "m.json"]);
    let got: Value = serde_json::from_str(out.success()).unwrap();
    let close = |a: &Value, b: &Value| (a.as_f64().unwrap() - b.as_f64().unwrap()).abs() < 1e-6;
    assert!(close(&got["map50"], &f["reference"]["voc"]["map50"]), "{}", got["map50"]);
    assert!(close(&got["coco"]["map"], &f["reference"]["coco"]["map"]));
    assert!(close(&got["coco"]["ap50"], &f["reference"]["coco"]["ap50"]));
    assert_eq!(got["per_image"].as_array().unwrap().len(), 2);
    assert_eq!(serde_json::from_slice::<Value>(&std::fs::read(td.join("m.json")).unwrap()).unwrap(), got);
    let text = td.aod(&["map", "--gt", "gt.json", "--detections", "dets.json"]);
    assert!(text.success().contains("mAP@0.5 0.7000"), "{}", text.stdout);
}

#[test]
fn a_datasets_own_boxes_as_detections_score_one() {
    let td = TestDir::new();
    let fx = Fixture::new(&td, "data");
    fx.save();
    let coco: Value = serde_json::from_slice(&std::fs::read(td.join("data/annotations.json")).unwrap()).unwrap();
    let dets: Vec<Value> = coco["annotations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| json!({"image_id": a["image_id"], "category_id": a["category_id"], "bbox": a["bbox"], "score": 0.9}))
        .collect();
    td.write("dets.json", Value::from(dets).to_string());
    let out = td.aod(&["map", "--gt", "data/annotations.json", "--detections", "dets.json", "--json"]);
    let got: Value = serde_json::from_str(out.success()).unwrap();
    assert_eq!(got["map50"], 1.0);
    assert_eq!(got["coco"]["map"], 1.0);
}

#[test]
fn malformed_detections_are_clear_errors() {
    let td = TestDir::new();
    let f = fixture("ties");
    td.write("gt.json", f["gt"].to_string());
    let run = |dets: Value| {
        td.write("dets.json", dets.to_string());
        td.aod(&["map", "--gt", "gt.json", "--detections", "dets.json"])
    };
    let one = |edit: Value| {
        let mut d = json!({"image_id": 1, "category_id": 1, "bbox": [1, 2, 3, 4], "score": 0.5});
        for (k, v) in edit.as_object().unwrap() {
            d[k] = v.clone();
        }
        json!([d])
    };
    run(one(json!({"image_id": 42}))).fails_with(&["detection 0: image_id 42 is not an image"]);
    run(one(json!({"category_id": 9}))).fails_with(&["detection 0: category_id 9", "known: 1, 2, 3, 4"]);
    run(one(json!({"bbox": [1, 2, -3, 4]}))).fails_with(&["detection 0: bbox", "w >= 0"]);
    run(one(json!({"bbox": [1, 2, 3]}))).fails_with(&["dets.json", "[0].bbox"]);
    run(one(json!({"scor": 1.0}))).fails_with(&["dets.json", "scor"]);
    td.write("dets.json", r#"[{"image_id": 1, "category_id": 1, "bbox": [1, 2, 3, 4], "score": NaN}]"#);
    td.aod(&["map", "--gt", "gt.json", "--detections", "dets.json"]).fails_with(&["dets.json", "NaN", "finite"]);
    td.aod(&["map", "--gt", "missing.json", "--detections", "dets.json"]).fails_with(&["missing.json"]);
}
