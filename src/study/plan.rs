//! The plans of the paper's ablations (Tables IV to VI) as data: the rows of each study, the
//! config each row trains with at the `ablate` section's budget, and how its policy is made.

use crate::config::ExperimentConfig;
use serde_json::Value;
use std::collections::BTreeMap;

/// Which ablation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Study {
    /// 1 to 5 FPN levels: mAP and deployed steps/s per row (Table V).
    Layers,
    /// Original; + shallow features (RL only); + action prediction; + behaviour cloning (Table VI).
    Components,
    /// The gamma x learning-rate grid of the `ablate` section (Table IV).
    Hparams,
}

impl Study {
    /// The study's name (its folder and `table.json`'s `study`).
    pub fn name(self) -> &'static str {
        match self {
            Study::Layers => "layers",
            Study::Components => "components",
            Study::Hparams => "hparams",
        }
    }
}

/// How a row's policy is trained.
#[derive(Debug, Clone, PartialEq)]
pub enum Recipe {
    /// No policy: the detector's own view.
    Original,
    /// DQN only, from a fresh policy.
    RlOnly { prediction_loss: bool },
    /// Behaviour cloning, then DQN with L_P.
    BcThenDqn,
}

/// One row to make.
pub struct Plan {
    /// Folder name under `rows/`.
    pub key: String,
    /// The label in the table.
    pub name: String,
    /// The effective config (policy inputs, BC and DQN settings).
    pub cfg: ExperimentConfig,
    /// How its policy is made.
    pub recipe: Recipe,
    /// Extra columns set by the study.
    pub fixed: BTreeMap<String, Value>,
}

/// The run's config at the ablation budget: BC epochs and DQN updates from `ablate`.
pub fn row_base(cfg: &ExperimentConfig) -> ExperimentConfig {
    let mut c = cfg.clone();
    c.bc.epochs = cfg.ablate.bc_epochs;
    c.dqn.updates = cfg.ablate.dqn_updates;
    c.dqn.eval_every_steps = c.dqn.eval_every_steps.min(c.dqn.updates.div_ceil(4).max(1));
    c.dqn.finetune_encoder = false;
    c
}

/// The rows of `study`, its columns and its note.
pub fn plans(cfg: &ExperimentConfig, base: &ExperimentConfig, study: Study) -> (Vec<Plan>, Vec<String>, String) {
    let cols = |c: &[&str]| c.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let epoch = cfg.bc.epoch_samples.map_or_else(String::new, |n| format!(" of {n} samples"));
    let budget = format!(
        "each row: {} BC epoch(s){epoch} where it clones, {} DQN updates (encoder frozen unless the row says fine-tuned: {} updates), evaluated on the test scenarios, max {} steps",
        cfg.ablate.bc_epochs, cfg.ablate.dqn_updates, cfg.ablate.finetune_updates, base.dqn.max_steps
    );
    let plan = |key: String, name: String, cfg: ExperimentConfig, recipe: Recipe, fixed: &[(&str, Value)]| Plan {
        key,
        name,
        cfg,
        recipe,
        fixed: fixed.iter().map(|(k, v)| (k.to_string(), v.clone())).collect(),
    };
    match study {
        Study::Layers => {
            let rows = (1..=5)
                .map(|l| {
                    let mut c = base.clone();
                    c.policy.feature_levels = l;
                    let name = if l == 1 { "1 level (P3)".to_string() } else { format!("{l} levels (P3-P{})", l + 2) };
                    plan(format!("levels-{l}"), name, c, Recipe::BcThenDqn, &[("levels", Value::from(l))])
                })
                .collect();
            (
                rows,
                cols(&["levels", "mAP", "gap closed", "mean steps", "steps/s"]),
                format!(
                    "Table V. {budget}; steps/s: the deployed loop (detector on the live image + policy), 1 thread"
                ),
            )
        }
        Study::Components => {
            let mut fine = base.clone();
            fine.dqn.finetune_encoder = true;
            fine.dqn.updates = cfg.ablate.finetune_updates;
            fine.dqn.eval_every_steps = fine.dqn.updates.div_ceil(4).max(1);
            let rows = vec![
                plan("original".into(), "original".into(), base.clone(), Recipe::Original, &[]),
                plan(
                    "shallow".into(),
                    "+ shallow features (RL only)".into(),
                    base.clone(),
                    Recipe::RlOnly { prediction_loss: false },
                    &[],
                ),
                plan(
                    "prediction".into(),
                    "+ action prediction".into(),
                    base.clone(),
                    Recipe::RlOnly { prediction_loss: true },
                    &[],
                ),
                plan("bc".into(), "+ behaviour cloning".into(), base.clone(), Recipe::BcThenDqn, &[]),
                plan(
                    "bc-finetune".into(),
                    "+ behaviour cloning, encoder fine-tuned".into(),
                    fine,
                    Recipe::BcThenDqn,
                    &[],
                ),
            ];
            (
                rows,
                cols(&["mAP", "gap closed", "mean steps"]),
                format!(
                    "Table VI. {budget}; RL-only rows start from a fresh policy whose encoder stays at its random initialisation"
                ),
            )
        }
        Study::Hparams => {
            let mut rows = Vec::new();
            for &g in &cfg.ablate.gammas {
                for &lr in &cfg.ablate.learning_rates {
                    let mut c = base.clone();
                    c.dqn.gamma = g;
                    c.dqn.learning_rate = lr;
                    rows.push(plan(
                        format!("gamma-{g}-lr-{lr}"),
                        format!("gamma {g}, lr {lr}"),
                        c,
                        Recipe::BcThenDqn,
                        &[("gamma", Value::from(g)), ("learning rate", Value::from(lr))],
                    ));
                }
            }
            (
                rows,
                cols(&["gamma", "learning rate", "mAP", "gap closed"]),
                format!("Table IV. {budget}; every row starts from the same behaviour-cloning policy"),
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_study_plans_the_paper_rows_at_the_ablation_budget() {
        let mut cfg = ExperimentConfig::default();
        cfg.ablate.gammas = vec![0.97, 0.99];
        cfg.ablate.learning_rates = vec![0.01, 0.001, 0.0001];
        let base = row_base(&cfg);
        assert_eq!((base.bc.epochs, base.dqn.updates, base.dqn.finetune_encoder), (1, 30_000, false));
        let (layers, cols, _) = plans(&cfg, &base, Study::Layers);
        let levels: Vec<usize> = layers.iter().map(|p| p.cfg.policy.feature_levels).collect();
        assert_eq!(levels, [1, 2, 3, 4, 5]);
        assert!(layers.iter().all(|p| p.recipe == Recipe::BcThenDqn) && cols.contains(&"steps/s".to_string()));
        let (comp, _, _) = plans(&cfg, &base, Study::Components);
        let recipes: Vec<&Recipe> = comp.iter().map(|p| &p.recipe).collect();
        assert_eq!(
            recipes,
            [
                &Recipe::Original,
                &Recipe::RlOnly { prediction_loss: false },
                &Recipe::RlOnly { prediction_loss: true },
                &Recipe::BcThenDqn,
                &Recipe::BcThenDqn
            ]
        );
        assert!(comp[4].cfg.dqn.finetune_encoder && comp[4].cfg.dqn.updates == cfg.ablate.finetune_updates);
        let (grid, _, _) = plans(&cfg, &base, Study::Hparams);
        let pairs: Vec<(f64, f64)> = grid.iter().map(|p| (p.cfg.dqn.gamma, p.cfg.dqn.learning_rate)).collect();
        assert_eq!(pairs.len(), 6);
        assert_eq!((pairs[0], pairs[5]), ((0.97, 0.01), (0.99, 0.0001)));
        // Every row has its own folder, and the shared BC setting is the same across the grid.
        let keys: std::collections::HashSet<&str> = grid.iter().map(|p| p.key.as_str()).collect();
        assert_eq!(keys.len(), 6);
        assert!(grid.iter().all(|p| p.cfg.bc == grid[0].cfg.bc && p.cfg.policy == grid[0].cfg.policy));
    }
}
