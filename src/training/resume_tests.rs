//! Unit tests of the resumed-config check and the tensor digest.

use super::*;
use serde_json::json;

const RULES: ResumeRules = ResumeRules { free: &["name", "dqn", "detector.nms_iou"], may_grow: &["bc.epochs"] };

fn config() -> Value {
    json!({
        "name": "x",
        "seed": 0,
        "detector": { "backbone_channels": [16, 32, 64], "nms_iou": 0.6, "backend": "flex" },
        "bc": { "epochs": 2, "learning_rate": 0.001 },
        "dqn": { "updates": 400 },
    })
}

fn changed(edit: impl FnOnce(&mut Value)) -> Vec<ConfigChange> {
    let mut now = config();
    edit(&mut now);
    config_changes(&config(), &now, &RULES)
}

#[test]
fn equal_configs_and_free_fields_are_no_change() {
    assert!(changed(|_| {}).is_empty());
    assert!(changed(|c| c["name"] = json!("y")).is_empty());
    // A free section frees everything under it; a free field only itself.
    assert!(changed(|c| c["dqn"]["updates"] = json!(1)).is_empty());
    assert!(changed(|c| c["dqn"] = json!({ "updates": 3, "gamma": 0.5 })).is_empty());
    assert!(changed(|c| c["detector"]["nms_iou"] = json!(0.5)).is_empty());
    // A rule names a whole path segment: `name` does not free `names`.
    assert_eq!(changed(|c| c["names"] = json!(1)).len(), 1);
}

#[test]
fn a_changed_setting_is_named_with_both_values() {
    let c = changed(|c| c["bc"]["learning_rate"] = json!(0.002));
    assert_eq!(c.len(), 1);
    assert_eq!(c[0].path, "bc.learning_rate");
    assert_eq!(c[0].to_string(), "bc.learning_rate was 0.001 when the checkpoint was made and is 0.002 now");
    // Arrays element by element; strings quoted; a type change is a change.
    let c = changed(|c| c["detector"]["backbone_channels"][2] = json!(48));
    assert_eq!(c[0].to_string(), "detector.backbone_channels[2] was 64 when the checkpoint was made and is 48 now");
    let c = changed(|c| c["detector"]["backend"] = json!("ndarray"));
    assert_eq!(c[0].to_string(), "detector.backend was \"flex\" when the checkpoint was made and is \"ndarray\" now");
    let c = changed(|c| c["seed"] = json!("0"));
    assert_eq!((c[0].path.as_str(), c[0].now.clone()), ("seed", Some(json!("0"))));
    // An array of another length is named whole.
    let c = changed(|c| c["detector"]["backbone_channels"] = json!([16, 32]));
    assert_eq!(c[0].path, "detector.backbone_channels");
    // A key missing on either side.
    let c = changed(|c| {
        c["bc"].as_object_mut().unwrap().remove("learning_rate");
        c["bc"]["batch_size"] = json!(8);
    });
    assert_eq!(
        c.iter().map(ToString::to_string).collect::<Vec<_>>(),
        [
            "bc.learning_rate was 0.001 when the checkpoint was made and is absent now",
            "bc.batch_size was absent when the checkpoint was made and is 8 now",
        ]
    );
}

#[test]
fn an_epoch_count_may_grow_but_not_shrink() {
    assert!(changed(|c| c["bc"]["epochs"] = json!(5)).is_empty());
    let c = changed(|c| c["bc"]["epochs"] = json!(1));
    assert_eq!(c[0].to_string(), "bc.epochs was 2 when the checkpoint was made and is 1 now (it may grow, not shrink)");
    // Not a number: a plain change.
    assert!(!changed(|c| c["bc"]["epochs"] = json!(null))[0].to_string().contains("shrink"));
}

#[test]
fn the_refusal_names_the_folder_every_change_and_the_way_out() {
    let dir = Path::new("runs/x/policy-bc");
    check_resume_config(dir, &config(), &config(), &RULES).unwrap();
    let mut now = config();
    now["bc"]["learning_rate"] = json!(0.002);
    let err = check_resume_config(dir, &config(), &now, &RULES).unwrap_err().to_string();
    assert_eq!(
        err,
        "cannot resume runs/x/policy-bc: bc.learning_rate was 0.001 when the checkpoint was made and is 0.002 now; \
         start over without --resume or restore the setting"
    );
    now["seed"] = json!(1);
    let err = check_resume_config(dir, &config(), &now, &RULES).unwrap_err().to_string();
    // In key order (serde_json's maps are sorted).
    assert!(err.contains("bc.learning_rate was 0.001 when") && err.contains("now; seed was 0 when"), "{err}");
    assert!(err.ends_with("restore the settings"), "{err}");
}

#[test]
fn the_tensor_digest_follows_the_weights_not_the_file_bytes() {
    use burn::nn::{Initializer, Linear, LinearConfig};
    use burn::tensor::{Device, Tensor};
    let dev = Device::flex();
    // Constant weights: no draw from the device's random generator other tests seed.
    let linear = |value| LinearConfig::new(3, 2).with_initializer(Initializer::Constant { value }).init(&dev);
    let dir = tempfile::tempdir().unwrap();
    let path = |n: &str| dir.path().join(n);
    let (a, b): (Linear, Linear) = (linear(0.5), linear(0.5));
    save_module_atomic(a.clone(), &path("a.bpk")).unwrap();
    save_module_atomic(b, &path("b.bpk")).unwrap();
    save_module_atomic(a.clone(), &path("a-again.bpk")).unwrap();
    let digest = |n: &str| tensor_digest(&path(n)).unwrap();
    assert_eq!(digest("a.bpk"), digest("b.bpk"), "same weights, same digest");
    assert_eq!(digest("a.bpk"), digest("a-again.bpk"));
    assert_eq!(digest("a.bpk").len(), 64);
    // The parameter ids differ, so the bytes do (two modules built apart).
    assert_ne!(std::fs::read(path("a.bpk")).unwrap(), std::fs::read(path("b.bpk")).unwrap());
    // One weight changed: another digest.
    let mut weight = a.weight.val().into_data().try_to_vec::<f32>().unwrap();
    weight[3] += 1e-3;
    let mut c = a.clone();
    c.weight = c.weight.map(|_| Tensor::<2>::from_data(burn::tensor::TensorData::new(weight, [3, 2]), &dev));
    save_module_atomic(c, &path("c.bpk")).unwrap();
    assert_ne!(digest("a.bpk"), digest("c.bpk"));
    // Not a burnpack: an error that names the file.
    std::fs::write(path("junk.bpk"), b"not a burnpack").unwrap();
    let err = tensor_digest(&path("junk.bpk")).unwrap_err().to_string();
    assert!(err.starts_with(&format!("reading {}: ", path("junk.bpk").display())), "{err}");
}

#[test]
fn a_saved_batch_norm_holds_its_last_running_statistics_and_saving_does_not_change_training() {
    use burn::nn::{BatchNorm, BatchNormConfig};
    use burn::tensor::{Device, Tensor, TensorData};
    let dev = Device::flex().autodiff();
    // Fixed inputs: no draw from the device's random generator other tests seed.
    let batch = |shift: f32| {
        let v: Vec<f32> = (0..24).map(|i| (i % 7) as f32 * 0.5 + shift).collect();
        Tensor::<4>::from_data(TensorData::new(v, [2, 3, 2, 2]), &dev)
    };
    let mean = |m: &BatchNorm| m.valid().running_mean.value().into_data().try_to_vec::<f32>().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("norm.bpk");

    // Two training steps; the file written after the second holds the second's statistics.
    let trained: BatchNorm = BatchNormConfig::new(3).init(&dev);
    let _ = trained.forward(batch(0.0));
    let _ = trained.forward(batch(1.0));
    save_module_atomic(trained.clone(), &path).unwrap();
    let loaded = load_module(BatchNormConfig::new(3).init(&dev), &path).unwrap();
    assert_eq!(mean(&loaded), mean(&trained), "the file holds the trained statistics, not one step before");
    let x = batch(0.25);
    let (a, b) = (trained.valid().forward(x.clone().inner()), loaded.valid().forward(x.inner()));
    assert_eq!(a.into_data().try_to_vec::<f32>().unwrap(), b.into_data().try_to_vec::<f32>().unwrap());

    // A save between two steps leaves the trajectory as it was.
    let (plain, saved): (BatchNorm, BatchNorm) =
        (BatchNormConfig::new(3).init(&dev), BatchNormConfig::new(3).init(&dev));
    for (i, shift) in [0.0, 2.0, -1.0].into_iter().enumerate() {
        let _ = plain.forward(batch(shift));
        let _ = saved.forward(batch(shift));
        if i == 1 {
            save_module_atomic(saved.clone(), &path).unwrap();
        }
    }
    assert_eq!(mean(&plain), mean(&saved));
}
