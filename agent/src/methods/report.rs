//! What a training run reports, typed by method ([`MethodReport`]), and
//! the few numbers the command line and the sweeps show of it
//! ([`Headline`]).

use serde::Serialize;

use super::bc::FitReport;
use super::ccil::CcilReport;
use super::ibc::IbcReport;
use super::icp::IcpReport;

/// A training run's report. It serializes to its method's report as it
/// is (no tag): the `report` of a policy file.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum MethodReport {
    /// Behavioral cloning.
    Bc(FitReport),
    /// BC+IRMv1.
    BcIrm(FitReport),
    /// CCIL: its policy's fit and its graph selection.
    Ccil(CcilReport),
    /// IBC: its three phases.
    Ibc(Box<IbcReport>),
    /// ICP: its search and its policy's fit.
    Icp(IcpReport),
    /// BC with V-REx.
    Vrex(FitReport),
}

/// The headline numbers of a report: those a sweep stores with every job
/// (`train` of a job file) and `ibc train` prints. Fields a method does
/// not have are left out of the JSON.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Headline {
    /// Accuracy of the greedy action on the training rows (IBC: its
    /// phase-3 policy's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub train_accuracy: Option<f64>,
    /// The penalty weight a training-domain validation chose.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub penalty_weight: Option<f64>,
    /// The anneal step a training-domain validation chose.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub anneal_updates: Option<usize>,
    /// The chosen grid point's mean held-out accuracy over the training
    /// environments.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub held_out_accuracy: Option<f64>,
    /// CCIL: how the graph was selected (`policy_execution` or `none`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub selection_mode: Option<String>,
    /// CCIL: the selected graph.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub selection_graph: Option<Vec<bool>>,
    /// CCIL: the environment episodes the selection used.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub selection_episodes: Option<usize>,
    /// ICP: the observation dims the policy reads; IBC: those its phase-3
    /// encoder reads, when not all (`encoder_dims`, `encoder_inputs`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dims: Option<Vec<usize>>,
    /// IBC: the latents the policy reads.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub parents: Option<Vec<usize>>,
    /// IBC: phase 2 found no parent, so the policy reads every latent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub parents_fallback: Option<bool>,
    /// IBC: phase 1's identifiability (MCC), when the true state is known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mcc: Option<f64>,
    /// IBC: share of the kept latents that are true causes, when known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub parent_precision: Option<f64>,
    /// IBC: share of the true causes that are kept, when known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub parent_recall: Option<f64>,
}

impl MethodReport {
    /// The fit of the policy network (IBC: its phase-3 policy).
    pub fn policy_fit(&self) -> &FitReport {
        match self {
            MethodReport::Bc(fit) | MethodReport::BcIrm(fit) | MethodReport::Vrex(fit) => fit,
            MethodReport::Ccil(r) => &r.fit,
            MethodReport::Ibc(r) => &r.policy,
            MethodReport::Icp(r) => &r.fit,
        }
    }

    /// The headline numbers.
    pub fn headline(&self) -> Headline {
        let fit = self.policy_fit();
        let chosen = fit.selection.as_ref().and_then(|s| s.points.get(s.chosen));
        let mut headline = Headline {
            train_accuracy: Some(fit.train_accuracy),
            penalty_weight: chosen.map(|p| p.penalty_weight),
            anneal_updates: chosen.map(|p| p.anneal_updates),
            held_out_accuracy: chosen.map(|p| p.mean_held_out_accuracy),
            ..Headline::default()
        };
        match self {
            MethodReport::Bc(_) | MethodReport::BcIrm(_) | MethodReport::Vrex(_) => {}
            MethodReport::Ccil(r) => {
                headline.selection_mode = Some(r.selection.mode.clone());
                headline.selection_graph = Some(r.selection.graph.clone());
                headline.selection_episodes = Some(r.selection.episodes_used);
            }
            MethodReport::Ibc(r) => {
                headline.parents = Some(r.kept.clone());
                headline.parents_fallback = Some(r.fallback);
                headline.mcc = r.identifiability.as_ref().map(|m| m.mcc);
                headline.parent_precision = r.parent_scores.as_ref().map(|s| s.precision);
                headline.parent_recall = r.parent_scores.as_ref().map(|s| s.recall);
                headline.dims = r.encoder_dims.clone();
            }
            MethodReport::Icp(r) => {
                headline.dims = Some(r.dims.clone());
                headline.parents_fallback = Some(r.fallback);
            }
        }
        headline
    }
}

impl Headline {
    /// As JSON (an object of the fields present).
    pub fn to_value(&self) -> serde_json::Value {
        // A struct of numbers, strings and lists always serializes.
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}
