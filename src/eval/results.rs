//! `eval/results.json`: the one schema `aod eval` writes and `aod report` and `aod run` read
//! (field names are a stable interface, README documents them), and the text table `aod eval`
//! and `aod run` print. Unknown fields are ignored on reading, so a newer writer does not break
//! an older reader; every error names the file and the command that makes it.

use super::PolicyResult;
use super::speed::SpeedReport;
use crate::artifacts::MAKE_EVAL;
use crate::grid::{Action, CameraState};
use crate::table::Table;
use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// `results.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalResults {
    /// The step cap of the evaluation.
    pub max_steps: usize,
    /// `test` (the dataset's test split) or `all` (every scenario of a `--dataset`).
    pub split: String,
    /// The dataset evaluated on.
    pub dataset: PathBuf,
    /// Episodes per policy.
    pub episodes: usize,
    /// The figures of every policy, by name.
    pub policies: BTreeMap<String, PolicyResult>,
    /// The order the tables list the policies in.
    #[serde(default)]
    pub order: Vec<String>,
    /// The deployed loop's speed of every trained policy timed (empty when none was). Older
    /// files hold one object or `null`; both are read.
    #[serde(default, deserialize_with = "speed_list")]
    pub speed: Vec<PolicySpeed>,
    /// What the controls chose (absent in older files).
    #[serde(default)]
    pub controls: Controls,
    /// What made these figures (absent in older files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub made_by: Option<MadeBy>,
}

/// `made_by`: the master seed, the config's fingerprint and the build, so that a figure can be
/// traced to what made it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MadeBy {
    /// The master seed.
    pub seed: u64,
    /// The effective config's fingerprint (`crate::fsutil::fingerprint` of it).
    pub config: String,
    /// The build's identity (its sources' digest, as `aod run`'s stages record it).
    pub build: String,
    /// aod's version.
    pub version: String,
}

impl MadeBy {
    /// What `cfg` and this build make.
    pub fn new(cfg: &crate::config::ExperimentConfig) -> Self {
        Self {
            seed: cfg.seed,
            config: crate::fsutil::fingerprint(cfg),
            build: env!("AOD_BUILD_ID").to_string(),
            version: env!("CARGO_PKG_VERSION").to_string(),
        }
    }
}

/// The controls that see nothing: a policy's gain over the stronger of them is what it gains
/// by reading its inputs (its perception gain).
pub const BLIND_CONTROLS: [&str; 2] = ["best-fixed-view", "best-fixed-sequence"];

/// [`EvalResults::perception_gains`]: the strongest blind control, and each trained policy's
/// gain over it.
#[derive(Debug, Clone, PartialEq)]
pub struct PerceptionGains {
    /// The control's name.
    pub control: String,
    /// Its mAP@0.5.
    pub map: f64,
    /// Per trained policy, in table order: its mAP@0.5 minus the control's.
    pub gains: Vec<(String, f64)>,
}

/// `controls`: what the control policies chose, so a reader sees it; a control not evaluated
/// is left out.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Controls {
    /// `best-fixed-view`'s state.
    #[serde(rename = "best-fixed-view", default, skip_serializing_if = "Option::is_none")]
    pub best_fixed_view: Option<FixedView>,
    /// `best-fixed-sequence`'s moves.
    #[serde(rename = "best-fixed-sequence", default, skip_serializing_if = "Option::is_none")]
    pub best_fixed_sequence: Option<FixedSequence>,
}

/// The one sequence of moves `best-fixed-sequence` makes (`controls.best-fixed-sequence`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FixedSequence {
    /// The moves, in order (a move not valid where the camera is is skipped); empty: stop at once.
    pub actions: Vec<Action>,
    /// The per-image figure it was chosen by (`environment.metric`'s label).
    pub metric: String,
    /// That figure's mean over the final images from every state of the training scenarios.
    pub train_mean: f64,
    /// The beam width of the search that chose it.
    pub beam_width: usize,
    /// The longest sequence searched (the step cap).
    pub max_steps: usize,
    /// The dataset whose training scenarios were averaged over.
    pub dataset: PathBuf,
    /// Those training scenarios (the split's `train` list; never `test`).
    pub train_scenarios: Vec<String>,
}

/// The one state `best-fixed-view` walks to (`controls.best-fixed-view`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FixedView {
    /// Its grid indices.
    pub state: CameraState,
    /// Its flat index (`(lon_idx * n_lat + lat_idx) * n_scale + scale_idx`).
    pub index: usize,
    /// Its pose.
    pub pose: Pose,
    /// The per-image figure it was chosen by (`environment.metric`'s label).
    pub metric: String,
    /// That figure's mean over the training scenarios at this state.
    pub train_mean: f64,
    /// States whose mean equals `train_mean` exactly, this one included (more than 1: the
    /// lowest flat index among them was taken).
    pub tied_states: usize,
    /// The dataset whose training scenarios were averaged over (the run's own, also under
    /// `--dataset`).
    pub dataset: PathBuf,
    /// Those training scenarios (the split's `train` list; never `test`).
    pub train_scenarios: Vec<String>,
}

/// A camera pose on the hemisphere.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Longitude δ in degrees.
    pub longitude_deg: f64,
    /// Latitude θ in degrees.
    pub latitude_deg: f64,
    /// Distance λ from O in metres.
    pub distance_m: f64,
}

/// One trained policy's deployed-loop speed (`speed[i]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicySpeed {
    /// The policy timed.
    pub policy: String,
    /// FPN levels the policy reads (absent in older files).
    #[serde(default)]
    pub levels: Option<usize>,
    /// One run per thread count.
    pub runs: Vec<SpeedReport>,
}

/// `speed` as a list, from a list, one object or `null`.
fn speed_list<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<PolicySpeed>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Form {
        Many(Vec<PolicySpeed>),
        One(PolicySpeed),
    }
    Ok(match Option::<Form>::deserialize(d)? {
        Some(Form::Many(v)) => v,
        Some(Form::One(s)) => vec![s],
        None => Vec::new(),
    })
}

impl EvalResults {
    /// Loads and checks `path`; errors say to run `aod eval`.
    pub fn load(path: &Path) -> Result<Self> {
        crate::artifacts::require(path, MAKE_EVAL)?;
        let invalid = |reason: String| {
            anyhow::anyhow!("{} is invalid ({reason}): make it again with `{MAKE_EVAL}`", path.display())
        };
        let r: EvalResults = crate::fsutil::read_json_file(path).map_err(|e| invalid(format!("{e:#}")))?;
        r.check().map_err(|e| invalid(format!("{e:#}")))?;
        Ok(r)
    }

    /// Checks that every policy has one mAP per step and that `order` names known policies.
    pub fn check(&self) -> Result<()> {
        if self.policies.is_empty() {
            bail!("`policies` is empty");
        }
        for (name, p) in &self.policies {
            if p.map_per_step.len() != self.max_steps + 1 {
                bail!(
                    "`policies.{name}.map_per_step` has {} values; max_steps = {} needs {}",
                    p.map_per_step.len(),
                    self.max_steps,
                    self.max_steps + 1
                );
            }
        }
        if let Some(n) = self.order.iter().find(|n| !self.policies.contains_key(*n)) {
            bail!("`order` names `{n}`, which is not in `policies`");
        }
        Ok(())
    }

    /// The policies in table order: `order`, then any it leaves out, by name.
    pub fn ordered(&self) -> Vec<(&str, &PolicyResult)> {
        let mut names: Vec<&str> = self.order.iter().map(String::as_str).collect();
        names.extend(self.policies.keys().map(String::as_str).filter(|n| !self.order.iter().any(|o| o == n)));
        names.into_iter().map(|n| (n, &self.policies[n])).collect()
    }

    /// The results as the text table `aod eval` prints: one line per policy in table order, the
    /// mAP at t = 1..3 and at the step cap.
    pub fn table(&self) -> String {
        let shown: Vec<usize> = (1..=self.max_steps).filter(|t| *t <= 3 || *t == self.max_steps).collect();
        let mut header: Vec<String> =
            ["policy", "mAP@0.5", "t=0", "steps", "gap closed", "better/same/worse", "steps/s"]
                .map(String::from)
                .to_vec();
        header.extend(shown.iter().map(|t| format!("t={t}")));
        let mut table = Table::new(header).figures();
        for (name, r) in self.ordered() {
            let mut row = vec![
                name.to_string(),
                format!("{:.4}", r.map),
                format!("{:.4}", r.map_per_step[0]),
                format!("{:.2}", r.mean_steps),
                r.gap_closed.map_or("-".into(), |g| format!("{g:.3}")),
                format!("{:.2}/{:.2}/{:.2}", r.improved, r.same, r.worse),
                format!("{:.0}", r.steps_per_s),
            ];
            row.extend(shown.iter().map(|&t| format!("{:.4}", r.map_per_step[t])));
            table.push(row);
        }
        table.text()
    }

    /// What the controls chose, one line each, as `aod eval` prints them.
    pub fn control_lines(&self) -> Vec<String> {
        let mut lines = Vec::new();
        if let Some(v) = &self.controls.best_fixed_view {
            lines.push(Self::fixed_view_line(v));
        }
        if let Some(q) = &self.controls.best_fixed_sequence {
            let moves: Vec<String> = q.actions.iter().map(Action::to_string).collect();
            lines.push(format!(
                "best-fixed-sequence: {} (beam {}, at most {} moves), train mean {} {:.4} over {} scenarios",
                if moves.is_empty() { "stop at once".to_string() } else { moves.join(" ") },
                q.beam_width,
                q.max_steps,
                q.metric,
                q.train_mean,
                q.train_scenarios.len()
            ));
        }
        lines
    }

    /// The strongest blind control evaluated (`best-fixed-view` or `best-fixed-sequence`, the
    /// higher mAP@0.5 on this split: the harder comparison for a policy), with its mAP@0.5,
    /// and every trained policy's perception gain over it (its mAP@0.5 minus the control's),
    /// in table order; `None` without a blind control.
    pub fn perception_gains(&self) -> Option<PerceptionGains> {
        let (control, map) = BLIND_CONTROLS
            .iter()
            .filter_map(|&c| self.policies.get(c).map(|p| (c.to_string(), p.map)))
            .max_by(|a, b| a.1.total_cmp(&b.1))?;
        let gains = self
            .ordered()
            .into_iter()
            .filter(|(n, _)| !super::BASELINES.contains(n))
            .map(|(n, p)| (n.to_string(), p.map - map))
            .collect();
        Some(PerceptionGains { control, map, gains })
    }

    /// The perception gains as one line, as `aod eval` prints it; `None` without a blind
    /// control or a trained policy.
    pub fn perception_line(&self) -> Option<String> {
        let PerceptionGains { control, map, gains } = self.perception_gains()?;
        if gains.is_empty() {
            return None;
        }
        let each: Vec<String> = gains.iter().map(|(n, g)| format!("{n} {g:+.4}")).collect();
        Some(format!("perception gain over the strongest blind control ({control}, {map:.4}): {}", each.join(", ")))
    }

    fn fixed_view_line(v: &FixedView) -> String {
        let tie = if v.tied_states > 1 {
            format!(", tied with {} more states (the lowest index taken)", v.tied_states - 1)
        } else {
            String::new()
        };
        format!(
            "best-fixed-view: state {} (longitude {} deg, latitude {} deg, {} m), train mean {} {:.4} over {} scenarios{tie}",
            v.state,
            v.pose.longitude_deg,
            v.pose.latitude_deg,
            v.pose.distance_m,
            v.metric,
            v.train_mean,
            v.train_scenarios.len()
        )
    }

    /// One line per timed run of the deployed loop, as `aod eval` prints them.
    pub fn speed_lines(&self) -> Vec<String> {
        let mut lines = Vec::new();
        for s in &self.speed {
            let levels = s.levels.unwrap_or(1);
            for r in &s.runs {
                lines.push(format!(
                    "deployed loop ({}, {} level{}, {} thread{}): {:.1} steps/s (detector {:.1} ms + policy {:.1} ms a step, {} steps)",
                    s.policy,
                    levels,
                    if levels == 1 { "" } else { "s" },
                    r.threads,
                    if r.threads == 1 { "" } else { "s" },
                    r.steps_per_s,
                    r.detector_ms_per_step,
                    r.policy_ms_per_step,
                    r.steps
                ));
            }
        }
        lines
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_maps(maps: &[(&str, f64)]) -> EvalResults {
        let p = |map: f64| PolicyResult {
            map,
            map_per_step: vec![map; 2],
            mean_steps: 1.0,
            gap_closed: None,
            improved: 0.0,
            same: 1.0,
            worse: 0.0,
            steps_per_s: 1.0,
            episodes: 1,
        };
        EvalResults {
            max_steps: 1,
            split: "test".into(),
            dataset: PathBuf::from("d"),
            episodes: 1,
            policies: maps.iter().map(|&(n, m)| (n.to_string(), p(m))).collect(),
            order: maps.iter().map(|&(n, _)| n.to_string()).collect(),
            speed: Vec::new(),
            controls: Controls::default(),
            made_by: None,
        }
    }

    #[test]
    fn perception_gain_is_over_the_stronger_blind_control_and_only_for_trained_policies() {
        let r = with_maps(&[
            ("original", 0.5),
            ("best-fixed-view", 0.60),
            ("best-fixed-sequence", 0.65),
            ("oracle", 0.9),
            ("bc", 0.64),
            ("dqn", 0.70),
        ]);
        let PerceptionGains { control, map, gains } = r.perception_gains().unwrap();
        assert_eq!((control.as_str(), map), ("best-fixed-sequence", 0.65));
        let gains: Vec<(&str, f64)> = gains.iter().map(|(n, g)| (n.as_str(), (g * 1e6).round() / 1e6)).collect();
        assert_eq!(gains, [("bc", -0.01), ("dqn", 0.05)]);
        assert_eq!(
            r.perception_line().unwrap(),
            "perception gain over the strongest blind control (best-fixed-sequence, 0.6500): bc -0.0100, dqn +0.0500"
        );
        // One control is enough; none, or no trained policy, gives no line.
        let one = with_maps(&[("best-fixed-view", 0.6), ("dqn", 0.7)]);
        assert_eq!(one.perception_gains().unwrap().control, "best-fixed-view");
        assert_eq!(with_maps(&[("original", 0.5), ("dqn", 0.7)]).perception_gains(), None);
        assert_eq!(with_maps(&[("best-fixed-view", 0.6), ("oracle", 0.9)]).perception_line(), None);
    }
}
