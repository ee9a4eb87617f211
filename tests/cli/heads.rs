//! The other detection heads (`detector.head`: RetinaNet, ATSS, CenterNet, Faster R-CNN) end to end on the
//! smoke config at 96 x 64 pixels (`util::small_smoke_config`, CI time): each trains a smoke
//! epoch with its own loss columns and a falling loss, its metrics name it, it detects on an
//! image; the cache runs on one of them with the same P3 to P7 as FCOS's; each head's config
//! file loads with its head.

use crate::util::{TestDir, small_smoke_config};
use serde_json::Value;

const CONFIG: &str = "heads.json";

/// The header and the total-loss column of a training log.
fn log(td: &TestDir, head: &str) -> (String, Vec<f64>) {
    let csv = std::fs::read_to_string(td.join(format!("runs/{head}/detector/train_log.csv"))).unwrap();
    let header = csv.lines().next().unwrap().to_string();
    (header, csv.lines().skip(1).map(|l| l.split(',').nth(2).unwrap().parse().unwrap()).collect())
}

#[test]
fn every_head_trains_on_smoke_detects_and_one_feeds_the_cache() {
    let td = TestDir::new();
    let mut cfg = small_smoke_config();
    cfg["dataset"]["dir"] = "datasets/heads".into();
    td.write(CONFIG, serde_json::to_string_pretty(&cfg).unwrap());
    td.aod(&["--config", CONFIG, "-q", "dataset", "generate"]).success();
    for (head, columns) in [
        ("retinanet", "epoch,step,loss,cls,bbox,seconds"),
        ("atss", "epoch,step,loss,cls,bbox,centerness,seconds"),
        ("centernet", "epoch,step,loss,heatmap,size,offset,seconds"),
        ("faster-rcnn", "epoch,step,loss,rpn_cls,rpn_bbox,cls,bbox,seconds"),
    ] {
        let set_head = format!("detector.head={head}");
        let set_name = format!("name={head}");
        let args = ["--config", CONFIG, "--set", &set_head, "--set", &set_name, "-q"];
        let out = td.aod(&[&args[..], &["train", "--stage", "detector"]].concat()).success().to_string();
        assert!(out.contains("test mAP@0.5"), "{head}: {out}");
        let (header, losses) = log(&td, head);
        assert_eq!(header, columns, "{head}");
        // One epoch of the smoke split's 240 images at batch 8: the loss falls.
        assert_eq!(losses.len(), 30, "{head}");
        let first = losses[..5].iter().sum::<f64>() / 5.0;
        let last = losses[losses.len() - 5..].iter().sum::<f64>() / 5.0;
        assert!(last < first, "{head}: the loss should fall: first {first}, last {last}");
        let metrics: Value =
            serde_json::from_slice(&std::fs::read(td.join(format!("runs/{head}/detector/metrics.json"))).unwrap())
                .unwrap();
        assert_eq!(metrics["test"]["head"], head);
        assert!((0.0..=1.0).contains(&metrics["test"]["map50"].as_f64().unwrap()), "{head}: {metrics}");
        // The trained weights load and detect.
        let img = "datasets/heads/images/urban-01/0_0_0.png";
        let boxes: Value =
            serde_json::from_str(td.aod(&[&args[..], &["detect", "--image", img]].concat()).success()).unwrap();
        assert!(boxes.as_array().unwrap().len() <= 100, "{head}");
        // The detector folder's own config decides the head, not the current one.
        let other = if head == "retinanet" { "detector.head=centernet" } else { "detector.head=retinanet" };
        let dir = format!("runs/{head}/detector");
        td.aod(&["--config", CONFIG, "--set", other, "--set", &set_name, "detect", "--image", img, "--detector", &dir])
            .success();
    }

    // The cache on CenterNet's detector: the policy's inputs are the same FPN levels.
    let args = ["--config", CONFIG, "--set", "detector.head=centernet", "--set", "name=centernet", "-q", "cache"];
    let out = td.aod(&args).success().to_string();
    assert!(out.contains("cache: 720 images of 6 scenarios, 5 level(s) (64x8x12, 64x4x6,"), "{out}");
    assert!(td.join("runs/centernet/cache/map_matrix.json").exists());

    // Each head's config is the default benchmark with that head, in a run folder of its own
    // (`runs/default-<head>`, the name `aod study table2` gives its cell).
    for head in ["retinanet", "atss", "centernet", "faster-rcnn"] {
        let cfg = format!("{}/configs/{head}.json", env!("CARGO_MANIFEST_DIR"));
        let shown: Value = serde_json::from_str(td.aod(&["--config", &cfg, "config", "show"]).success()).unwrap();
        assert_eq!(shown["detector"]["head"], head);
        assert_eq!(shown["name"], format!("default-{head}"));
    }
    td.aod(&["--config", CONFIG, "--set", "detector.head=yolo", "config", "show"]).fails_with(&[
        "detector.head",
        "fcos",
        "retinanet",
        "atss",
        "centernet",
        "faster-rcnn",
    ]);
}
