//! Inference of exported policy MLPs (`agents/train.py` writes them), so
//! that learned policies run inside Rust batches like the baselines.
//!
//! The JSON document (`"format": "cranegym-mlp-v1"`) holds the observation
//! normalization of stable-baselines3's `VecNormalize` — `clip((o − mean) /
//! √(var + ε), ±clip)` — and dense layers `y = act(W x + b)` with `W` of shape
//! `(out, in)`; the last layer's output is the action, clipped to `[−1, 1]`.
//! An optional `env_overrides` object carries the controller-side settings
//! the policy was trained with (read by the Python evaluation).

use serde::Deserialize;

use crate::config::EnvConfig;
use crate::control::Controller;
use crate::env::CraneEnv;
use crate::error::{CraneError, Result};

/// Activation of a layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum Activation {
    /// `x`.
    Identity,
    /// `tanh x`.
    Tanh,
    /// `max(x, 0)`.
    Relu,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LayerDocument {
    weight: Vec<Vec<f64>>,
    bias: Vec<f64>,
    activation: Activation,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PolicyDocument {
    format: String,
    observation_mean: Vec<f64>,
    observation_var: Vec<f64>,
    epsilon: f64,
    clip_observation: Option<f64>,
    layers: Vec<LayerDocument>,
    /// Controller-side settings the policy was trained with (a residual
    /// agent's `task.action_mode` and `task.residual`), which the Python
    /// evaluation merges into a suite's config; not part of the network.
    #[serde(default, rename = "env_overrides")]
    _env_overrides: Option<serde_json::Value>,
}

#[derive(Debug, Clone)]
struct Layer {
    weight: Vec<f64>,
    bias: Vec<f64>,
    inputs: usize,
    activation: Activation,
}

/// A feed-forward policy with its observation normalization.
#[derive(Debug, Clone)]
pub struct Mlp {
    mean: Vec<f64>,
    inverse_std: Vec<f64>,
    clip: f64,
    layers: Vec<Layer>,
}

impl Mlp {
    /// Parses and checks an exported policy.
    pub fn from_json(text: &str) -> Result<Self> {
        let doc: PolicyDocument = serde_json::from_str(text)
            .map_err(|e| CraneError::Config { source_name: " in policy JSON".to_owned(), message: e.to_string() })?;
        if doc.format != "cranegym-mlp-v1" {
            return Err(CraneError::invalid("policy.format", &doc.format, "\"cranegym-mlp-v1\""));
        }
        let inputs = doc.observation_mean.len();
        if doc.observation_var.len() != inputs {
            return Err(CraneError::Shape {
                what: "policy observation_var",
                expected: format!("({inputs},)"),
                got: format!("({},)", doc.observation_var.len()),
            });
        }
        // JSON carries no NaN or infinity (serde_json refuses numbers out of
        // range), so weights and means are finite here; weights large enough
        // to overflow in `act` are caught where the action is used (the
        // evaluation reports the scenario and step).
        if let Some(i) = doc.observation_var.iter().position(|v| !(*v >= 0.0 && v.is_finite())) {
            return Err(CraneError::invalid(format!("policy.observation_var[{i}]"), doc.observation_var[i], "a finite variance >= 0"));
        }
        if !(doc.epsilon > 0.0 && doc.epsilon.is_finite()) {
            return Err(CraneError::invalid(
                "policy.epsilon",
                doc.epsilon,
                "a finite number > 0 (it keeps 1 / sqrt(var + epsilon) finite)",
            ));
        }
        if let Some(clip) = doc.clip_observation
            && (clip.is_nan() || clip <= 0.0)
        {
            return Err(CraneError::invalid("policy.clip_observation", clip, "a bound > 0 (or null for no clipping)"));
        }
        let mut width = inputs;
        let mut layers = Vec::with_capacity(doc.layers.len());
        for layer in doc.layers {
            let outputs = layer.bias.len();
            if layer.weight.len() != outputs || layer.weight.iter().any(|row| row.len() != width) {
                return Err(CraneError::Shape {
                    what: "policy layer weight",
                    expected: format!("({outputs}, {width})"),
                    got: format!("{} rows of lengths {:?}", layer.weight.len(), layer.weight.iter().map(Vec::len).collect::<Vec<_>>()),
                });
            }
            layers.push(Layer { weight: layer.weight.concat(), bias: layer.bias, inputs: width, activation: layer.activation });
            width = outputs;
        }
        if layers.is_empty() {
            return Err(CraneError::invalid("policy.layers", "[]", "at least one layer"));
        }
        let inverse_std = doc.observation_var.iter().map(|v| 1.0 / (v + doc.epsilon).sqrt()).collect();
        Ok(Self { mean: doc.observation_mean, inverse_std, clip: doc.clip_observation.unwrap_or(f64::INFINITY), layers })
    }

    /// Observation length the network takes.
    pub fn input_size(&self) -> usize {
        self.mean.len()
    }

    /// Action length the network gives.
    pub fn output_size(&self) -> usize {
        self.layers.last().map_or(0, |l| l.bias.len())
    }

    /// The action for `observation`, clipped to `[−1, 1]`.
    pub fn act(&self, observation: &[f32], action: &mut [f32]) {
        let mut x: Vec<f64> = observation
            .iter()
            .zip(self.mean.iter().zip(&self.inverse_std))
            .map(|(o, (m, s))| ((f64::from(*o) - m) * s).clamp(-self.clip, self.clip))
            .collect();
        for layer in &self.layers {
            x = layer
                .bias
                .iter()
                .enumerate()
                .map(|(j, b)| {
                    let row = &layer.weight[j * layer.inputs..(j + 1) * layer.inputs];
                    let z = b + row.iter().zip(&x).map(|(w, v)| w * v).sum::<f64>();
                    match layer.activation {
                        Activation::Identity => z,
                        Activation::Tanh => z.tanh(),
                        Activation::Relu => z.max(0.0),
                    }
                })
                .collect();
        }
        for (slot, value) in action.iter_mut().zip(&x) {
            *slot = value.clamp(-1.0, 1.0) as f32;
        }
    }
}

/// An exported policy MLP as a controller; it decides every
/// `task.action_repeat` control periods and holds its action in between,
/// as the env step it was trained on does.
#[derive(Debug, Clone)]
pub struct PolicyController {
    network: Mlp,
    repeat: u32,
    steps: u32,
}

impl PolicyController {
    /// Checks that `network` fits `config`'s observation and action sizes.
    pub fn new(config: &EnvConfig, network: Mlp) -> Result<Self> {
        let inputs = crate::task::observation_size(config);
        let outputs = config.task.axes.count();
        if network.input_size() != inputs || network.output_size() != outputs {
            return Err(CraneError::Shape {
                what: "policy network",
                expected: format!("{inputs} inputs and {outputs} outputs"),
                got: format!("{} inputs and {} outputs", network.input_size(), network.output_size()),
            });
        }
        // The config's validation bounds the repeat to 1..=100.
        let repeat = u32::try_from(config.task.action_repeat).unwrap_or(1).max(1);
        Ok(Self { network, repeat, steps: 0 })
    }
}

impl Controller for PolicyController {
    fn reset(&mut self, _env: &CraneEnv) {
        self.steps = 0;
    }

    fn act(&mut self, _env: &CraneEnv, observation: &[f32], action: &mut [f32]) {
        if self.steps % self.repeat == 0 {
            self.network.act(observation, action);
        }
        self.steps += 1;
    }
}
