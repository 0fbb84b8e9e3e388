//! Snapshots of a batch ([`crate::Batch::snapshot`],
//! [`crate::Batch::restore`]): every env's RNG stream, episode and state
//! (drives, delayed actions, the embedded operator with its plans and shaper
//! filters) and the batch's ended flags, as bytes from which a batch is
//! rebuilt that continues bit for bit. The bindings pickle and deep-copy
//! envs with them.
//!
//! Layout: a magic prefix, the format version (little-endian `u32`), then
//! the [`Snapshot`] in postcard, a compact serde format that writes floats
//! as their IEEE bits (NaN payloads survive). The config is not stored, only
//! the SHA-1 digest of its TOML text ([`EnvConfig::to_toml_string`]), which
//! the restoring config must match; the caches derived from the config are
//! recomputed. An env whose task was changed ([`crate::Batch::set_task`])
//! stores the task sections of its configs as TOML text
//! ([`TaskRecord`]), which the restore merges over the restoring config
//! and validates again, as a change.

use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::config::{ActionMode, EnvConfig};
use crate::error::{CraneError, Result};
use crate::limits::{MAX_ENVS, check_count};
use crate::model::disturbance::Disturbances;
use crate::task::episode::Episode;
use crate::task::observation_size;
use crate::task::state::EnvState;

/// The first bytes of every snapshot: garbage is told from a snapshot here.
const MAGIC: &[u8; 16] = b"cranegym-batch\0\0";

/// The layout version; a snapshot of another layout is refused, not misread.
/// Format 2: the hook model (`crane.hook_mass`, `crane.rigging_length` and
/// the payload's swing [`EnvState::rigging`]). Format 3: each env's
/// disturbance streams and processes ([`Disturbances`]). Format 4: each
/// env's task changes ([`TaskRecord`]).
const FORMAT: u32 = 4;

/// What one env is made of, its config aside.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct EnvRecord {
    /// The env's RNG stream, where the next episode and noise come from.
    pub(crate) rng: Pcg64,
    /// The env's wind and push streams and the episode's disturbance state.
    pub(crate) disturbances: Disturbances,
    /// The episode's constants.
    pub(crate) episode: Episode,
    /// The episode's state.
    pub(crate) state: EnvState,
    /// The env's task changes.
    pub(crate) task: TaskRecord,
}

/// An env's task changes: the task sections ([`crate::TASK_SECTIONS`]) of
/// the running episode's config (none: the batch's own) and of the pending
/// change, as TOML text, each with its version.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub(crate) struct TaskRecord {
    /// The running episode's config.
    pub(crate) current: Option<(String, u32)>,
    /// The change waiting for the next reset.
    pub(crate) pending: Option<(String, u32)>,
}

/// The task sections of `config` as TOML text: a change that turns the
/// batch's own config into `config` (a change replaces the start, target
/// and disturbance tables and adds or replaces `[randomize]` entries, and
/// no change removes one, so the sections in full are such a change).
pub(crate) fn task_text(config: &EnvConfig) -> String {
    let mut task = toml::Table::new();
    for (name, value) in [("start", toml::Table::try_from(&config.task.start)), ("target", toml::Table::try_from(&config.task.target))] {
        task.insert(name.to_owned(), toml::Value::Table(value.unwrap_or_default()));
    }
    let mut sections = toml::Table::new();
    sections.insert("task".to_owned(), toml::Value::Table(task));
    sections.insert("randomize".to_owned(), toml::Value::Table(toml::Table::try_from(&config.randomize).unwrap_or_default()));
    sections.insert("disturbance".to_owned(), toml::Value::Table(toml::Table::try_from(&config.disturbance).unwrap_or_default()));
    toml::to_string(&sections).unwrap_or_default()
}

/// The stored part of a batch.
#[derive(Serialize, Deserialize)]
struct Snapshot {
    /// SHA-1 of the config's TOML text.
    config: [u8; 20],
    observation_size: usize,
    envs: Vec<EnvRecord>,
    ended: Vec<bool>,
}

/// Encodes the envs and ended flags of a batch of `config`.
pub(crate) fn encode(config: &EnvConfig, envs: Vec<EnvRecord>, ended: Vec<bool>) -> Result<Vec<u8>> {
    let snapshot = Snapshot { config: digest(config), observation_size: observation_size(config), envs, ended };
    let mut bytes = MAGIC.to_vec();
    bytes.extend_from_slice(&FORMAT.to_le_bytes());
    postcard::to_extend(&snapshot, bytes).map_err(|e| CraneError::State(format!("cannot encode the batch's snapshot: {e}")))
}

/// Decodes a snapshot and checks it against `config`: the env records and
/// ended flags, or an error saying what does not match.
pub(crate) fn decode(config: &EnvConfig, bytes: &[u8]) -> Result<(Vec<EnvRecord>, Vec<bool>)> {
    const EXPECTED: &str = "the bytes of a batch's snapshot()";
    let body = bytes
        .strip_prefix(MAGIC.as_slice())
        .ok_or_else(|| CraneError::invalid("snapshot", format!("{} bytes without the snapshot header", bytes.len()), EXPECTED))?;
    let (format, body) = body
        .split_first_chunk::<4>()
        .ok_or_else(|| CraneError::invalid("snapshot", format!("{} bytes, cut after the header", bytes.len()), EXPECTED))?;
    let format = u32::from_le_bytes(*format);
    if format != FORMAT {
        return Err(CraneError::invalid("snapshot", format!("format {format}"), format!("format {FORMAT}, this cranegym's")));
    }
    let (snapshot, rest): (Snapshot, _) =
        postcard::take_from_bytes(body).map_err(|e| CraneError::invalid("snapshot", format!("corrupt bytes ({e})"), EXPECTED))?;
    if !rest.is_empty() {
        return Err(CraneError::invalid("snapshot", format!("a snapshot followed by {} more bytes", rest.len()), EXPECTED));
    }
    snapshot.check(config)?;
    Ok((snapshot.envs, snapshot.ended))
}

impl Snapshot {
    /// Checks the snapshot against the config it is restored with.
    fn check(&self, config: &EnvConfig) -> Result<()> {
        let n = self.envs.len();
        check_count("snapshot", n, 1, MAX_ENVS, "a snapshot of a number of environments")?;
        if self.ended.len() != n {
            return Err(CraneError::invalid("snapshot", format!("{} ended flags for {n} envs", self.ended.len()), "one flag per env"));
        }
        let size = observation_size(config);
        if self.observation_size != size {
            return Err(CraneError::invalid(
                "snapshot",
                format!("a snapshot of observations of {} entries", self.observation_size),
                format!("a snapshot of this config's observations of {size} entries"),
            ));
        }
        if self.config != digest(config) {
            return Err(CraneError::invalid(
                "snapshot",
                "a snapshot of a batch of another config",
                "a snapshot of a batch of this config (the SHA-1 of its TOML text differs)",
            ));
        }
        // A matching digest implies these; they guard the step against bytes
        // crafted to pass it.
        let residual = config.task.action_mode == ActionMode::Residual;
        for (i, env) in self.envs.iter().enumerate() {
            let state = &env.state;
            if state.delayed.len() != config.task.action_delay || state.operator.is_some() != residual {
                return Err(CraneError::invalid(
                    "snapshot",
                    format!("env {i} with {} delayed actions and operator {}", state.delayed.len(), state.operator.is_some()),
                    format!("{} delayed actions and operator {residual}, as the config has", config.task.action_delay),
                ));
            }
        }
        Ok(())
    }
}

/// The SHA-1 digest of the config's TOML text.
fn digest(config: &EnvConfig) -> [u8; 20] {
    sha1_smol::Sha1::from(config.to_toml_string()).digest().bytes()
}
