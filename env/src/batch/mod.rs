//! A batch of environments stepped in one call (EnvPool's design: env logic
//! in [`crate::env`], batching and threads here).
//!
//! - Env `i` of a batch seeded `s` draws from the stream seeded `s + i` —
//!   the convention of gymnasium's `SyncVectorEnv` and SB3's `make_vec_env`
//!   — so results depend neither on the thread count nor on how the batch is
//!   split.
//! - Outputs are written into caller-provided buffers; nothing is allocated
//!   per step.
//! - Batches of fewer than `2 ×` [`MIN_ENVS_PER_THREAD`] envs, or with one
//!   thread, run in the calling thread. Otherwise the batch is cut into one
//!   contiguous chunk per thread: the caller steps the first and a private
//!   pool of `num_threads − 1` workers the others, so exactly `num_threads`
//!   threads work and none is woken per env.
//! - Inputs are checked before any env moves: a bad action loses nothing.
//!   Actions are checked where they enter ([`check_actions`]), and the step
//!   takes only [`CheckedActions`].

pub(crate) mod snapshot;

use std::sync::Arc;

use nalgebra::Vector3;

use crate::config::{EnvConfig, ValidConfig};
use crate::env::{CraneEnv, SharedConfig};
use crate::error::{CraneError, Result, check_finite};
use crate::limits::{MAX_ENVS, MAX_THREADS, check_count, try_filled, try_vec};
use crate::task::{Cause, equivalent_amplitude, observation_size};

/// Smallest chunk worth a thread of its own (about 10 µs of work at the
/// default settings, the cost of waking a worker).
pub const MIN_ENVS_PER_THREAD: usize = 32;

/// What happens to an env whose episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AutoReset {
    /// The step that ends an episode returns its last observation; the next
    /// step resets the env instead of stepping it (its action is ignored,
    /// reward 0, not done). Gymnasium's default.
    NextStep,
    /// The ending step resets the env at once and returns the new episode's
    /// first observation; the last one goes to `final_observations`.
    /// Stable-baselines3's convention.
    SameStep,
    /// No automatic reset: stepping an ended env is an error.
    Disabled,
}

/// The fields of an env's `infos` row, written every step: the cause code
/// ([`Cause`] as a number, 0 while running), then the episode so far — the
/// summary at its end — and the wind velocity the step's drag used
/// ([`crate::env::Transition::wind`], building frame [m/s]), and the number
/// of task changes ([`Batch::set_task`]) the episode's config has had.
pub const INFO_FIELDS: [&str; 12] = [
    "cause",
    "episode_return",
    "episode_length",
    "final_position_error",
    "residual_swing",
    "residual_swing_mm",
    "peak_swing",
    "episode_time",
    "wind_x",
    "wind_y",
    "wind_z",
    "task_version",
];

/// How many values a step output holds per env.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Width {
    /// One value.
    One,
    /// One observation (`obs_size` values).
    Observation,
    /// One info row ([`INFO_FIELDS`]).
    Info,
}

impl Width {
    /// Values per env for observations of length `obs_size`.
    pub fn per_env(self, obs_size: usize) -> usize {
        match self {
            Width::One => 1,
            Width::Observation => obs_size,
            Width::Info => INFO_FIELDS.len(),
        }
    }

    /// The shape of `n` envs' values, as numpy writes it: `(n,)` or `(n, w)`.
    pub fn shape(self, n: usize, obs_size: usize) -> String {
        match self {
            Width::One => format!("({n},)"),
            _ => format!("({n}, {})", self.per_env(obs_size)),
        }
    }
}

/// The element type of a step output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dtype {
    /// `f32`.
    F32,
    /// `u8` (flags, 0 or 1).
    U8,
    /// `f64`.
    F64,
}

/// One output of a batch step: its name, element type and width. The table
/// of them, [`STEP_FIELDS`], is the one description of a step's outputs that
/// the bindings (to allocate and read the arrays) and the server's protocol
/// (to lay out its reply) are built from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepField {
    /// The output's name (a field of [`StepOutput`]).
    pub name: &'static str,
    /// Its element type.
    pub dtype: Dtype,
    /// Its values per env.
    pub width: Width,
}

/// One output's buffer, typed by its [`Dtype`].
#[derive(Debug)]
pub enum Column<'a> {
    /// An `f32` output.
    F32(&'a mut [f32]),
    /// A `u8` output.
    U8(&'a mut [u8]),
    /// An `f64` output.
    F64(&'a mut [f64]),
}

/// The element types of step outputs.
pub trait StepElement: Sized {
    /// The element's [`Dtype`].
    const DTYPE: Dtype;
    /// The buffer of a [`Column`] of this type.
    fn of(column: Column<'_>) -> Option<&mut [Self]>;
}

macro_rules! step_element {
    ($($ty:ty => $variant:ident),*) => {$(
        impl StepElement for $ty {
            const DTYPE: Dtype = Dtype::$variant;
            fn of(column: Column<'_>) -> Option<&mut [Self]> {
                if let Column::$variant(values) = column { Some(values) } else { None }
            }
        }
        impl<'a> From<&'a mut [$ty]> for Column<'a> {
            fn from(values: &'a mut [$ty]) -> Self {
                Column::$variant(values)
            }
        }
    )*};
}

step_element!(f32 => F32, u8 => U8, f64 => F64);

/// Defines [`StepOutput`] and [`STEP_FIELDS`] from one list, so that an
/// output is added in one place: the struct's field, its row of the table,
/// and the conversions to and from [`Column`]s all come from its line.
macro_rules! step_outputs {
    ($($(#[doc = $doc:literal])* $name:ident: $ty:ty, $width:ident;)*) => {
        /// Output buffers of one batch step ([`STEP_FIELDS`] describes them):
        /// each holds `n ×` its width values. Flags are bytes (0 or 1).
        #[derive(Debug)]
        pub struct StepOutput<'a> {
            $($(#[doc = $doc])* pub $name: &'a mut [$ty],)*
        }

        /// Owned buffers of batch steps, for callers in Rust (a benchmark,
        /// a test): [`StepBuffers::output`] lends them as a [`StepOutput`].
        #[derive(Debug, Clone, PartialEq)]
        pub struct StepBuffers {
            $($(#[doc = $doc])* pub $name: Vec<$ty>,)*
        }

        impl StepBuffers {
            /// Zeroed buffers for `n` envs of observation length `obs_size`.
            pub fn new(n: usize, obs_size: usize) -> Self {
                Self { $($name: vec![<$ty>::default(); n * Width::$width.per_env(obs_size)],)* }
            }

            /// The buffers as one step's output.
            pub fn output(&mut self) -> StepOutput<'_> {
                StepOutput { $($name: &mut self.$name,)* }
            }
        }

        /// The outputs of a batch step, in [`StepOutput`]'s order.
        pub const STEP_FIELDS: [StepField; STEP_OUTPUTS] =
            [$(StepField { name: stringify!($name), dtype: <$ty as StepElement>::DTYPE, width: Width::$width },)*];

        /// Number of outputs of a batch step.
        pub const STEP_OUTPUTS: usize = [$(stringify!($name)),*].len();

        impl<'a> StepOutput<'a> {
            /// The buffers as columns, in [`STEP_FIELDS`] order.
            pub fn into_columns(self) -> [Column<'a>; STEP_OUTPUTS] {
                [$(Column::from(self.$name),)*]
            }

            /// The outputs of `columns` in [`STEP_FIELDS`] order; `None` if a
            /// column has another element type than its field's (a bug of
            /// the caller).
            pub fn from_columns(columns: [Column<'a>; STEP_OUTPUTS]) -> Option<Self> {
                let [$($name,)*] = columns;
                Some(Self { $($name: <$ty as StepElement>::of($name)?,)* })
            }

            /// The buffers' lengths, in [`STEP_FIELDS`] order.
            fn lens(&self) -> [usize; STEP_OUTPUTS] {
                [$(self.$name.len(),)*]
            }

            /// The first `envs` envs' outputs and the rest's.
            fn split_at(self, envs: usize, obs_size: usize) -> (Self, Self) {
                $(let $name = self.$name.split_at_mut(envs * Width::$width.per_env(obs_size));)*
                (Self { $($name: $name.0,)* }, Self { $($name: $name.1,)* })
            }
        }
    };
}

step_outputs! {
    /// Observation after the step (the new episode's first where an episode
    /// ended under [`AutoReset::SameStep`]).
    observations: f32, Observation;
    /// Reward of the step.
    rewards: f32, One;
    /// 1 where the episode terminated.
    terminated: u8, One;
    /// 1 where the episode was truncated.
    truncated: u8, One;
    /// Last observation of an ended episode (written only where done under
    /// [`AutoReset::SameStep`]).
    final_observations: f32, Observation;
    /// The episode so far ([`INFO_FIELDS`], cause 0: running), its summary
    /// where it ended; after a [`AutoReset::NextStep`] reset, the new
    /// episode's start (0 steps).
    infos: f64, Info;
}

impl StepOutput<'_> {
    /// Checks the buffers' lengths for `n` envs of observation length
    /// `obs_size`; every front end (in process or remote) checks with this.
    pub fn check(&self, n: usize, obs_size: usize) -> Result<()> {
        for (field, len) in STEP_FIELDS.iter().zip(self.lens()) {
            expect_len(field.name, len, n * field.width.per_env(obs_size), || field.width.shape(n, obs_size))?;
        }
        Ok(())
    }
}

/// A step's actions that passed [`check_actions`]: `num_envs × action_size`
/// entries, every one finite. [`Batch::step`] takes only these, so that each
/// front end checks its actions once, where they enter (the Python bindings,
/// the server's decode).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckedActions<'a> {
    actions: &'a [f32],
    num_envs: usize,
    action_size: usize,
}

impl<'a> CheckedActions<'a> {
    /// The actions, row-major.
    pub fn as_slice(&self) -> &'a [f32] {
        self.actions
    }

    /// The envs they are for and the length of each env's action.
    pub fn shape(&self) -> (usize, usize) {
        (self.num_envs, self.action_size)
    }
}

/// Checks a step's actions for `n` envs of `action_size` each: the shape,
/// then that every entry is finite. The one action check of every front end
/// (the in-process bindings, the server's decode).
pub fn check_actions(actions: &[f32], n: usize, action_size: usize) -> Result<CheckedActions<'_>> {
    expect_len("actions", actions.len(), n * action_size, || format!("({n}, {action_size})"))?;
    check_finite("actions", actions.iter().map(|a| f64::from(*a)))?;
    Ok(CheckedActions { actions, num_envs: n, action_size })
}

/// The environments of a batch and their threads.
pub struct Batch {
    config: Arc<EnvConfig>,
    envs: Vec<CraneEnv>,
    ended: Vec<bool>,
    autoreset: AutoReset,
    pool: Option<rayon::ThreadPool>,
    num_threads: usize,
}

impl std::fmt::Debug for Batch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Batch")
            .field("config", &self.config.name)
            .field("num_envs", &self.envs.len())
            .field("num_threads", &self.num_threads)
            .field("autoreset", &self.autoreset)
            .finish()
    }
}

/// The per-env slices of a contiguous range of a batch.
struct Lanes<'a> {
    envs: &'a mut [CraneEnv],
    ended: &'a mut [bool],
    actions: &'a [f32],
    out: StepOutput<'a>,
}

impl<'a> Lanes<'a> {
    /// Splits into chunks of at most `size` envs.
    fn split(self, size: usize, action_size: usize, obs_size: usize) -> Vec<Lanes<'a>> {
        let mut chunks = Vec::with_capacity(self.envs.len().div_ceil(size));
        let mut rest = self;
        while rest.envs.len() > size {
            let (envs, envs_rest) = rest.envs.split_at_mut(size);
            let (ended, ended_rest) = rest.ended.split_at_mut(size);
            let (actions, actions_rest) = rest.actions.split_at(size * action_size);
            let (out, out_rest) = rest.out.split_at(size, obs_size);
            chunks.push(Lanes { envs, ended, actions, out });
            rest = Lanes { envs: envs_rest, ended: ended_rest, actions: actions_rest, out: out_rest };
        }
        chunks.push(rest);
        chunks
    }

    fn step(self, autoreset: AutoReset, action_size: usize, obs_size: usize) {
        let info_size = INFO_FIELDS.len();
        let o = self.out;
        for (i, env) in self.envs.iter_mut().enumerate() {
            let obs = &mut o.observations[i * obs_size..(i + 1) * obs_size];
            let info = &mut o.infos[i * info_size..(i + 1) * info_size];
            if self.ended[i] {
                // NextStep: this step is the reset.
                env.reset(None);
                env.observe(obs);
                write_info(env, Cause::Running, start_scores(env), &Vector3::zeros(), info);
                self.ended[i] = false;
                o.rewards[i] = 0.0;
                o.terminated[i] = 0;
                o.truncated[i] = 0;
                continue;
            }
            let t = env.step(&self.actions[i * action_size..(i + 1) * action_size]);
            o.rewards[i] = t.reward as f32;
            o.terminated[i] = u8::from(t.terminated());
            o.truncated[i] = u8::from(t.truncated());
            write_info(env, t.cause, (t.position_error, t.swing_amplitude), &t.wind, info);
            if t.cause == Cause::Running {
                env.observe(obs);
                continue;
            }
            match autoreset {
                AutoReset::SameStep => {
                    env.observe(&mut o.final_observations[i * obs_size..(i + 1) * obs_size]);
                    env.reset(None);
                    env.observe(obs);
                }
                AutoReset::NextStep | AutoReset::Disabled => {
                    env.observe(obs);
                    self.ended[i] = true;
                }
            }
        }
    }
}

/// Writes env's info row ([`INFO_FIELDS`]) after a step: `cause` and the
/// episode so far — its return, steps, the payload's distance to the target
/// and its swing amplitude as the task scored them (from the step's
/// [`crate::env::Transition`], so that they are not computed twice per
/// step), that amplitude as a horizontal excursion in mm, the peak swing
/// angle, the time and the `wind` the step's last control period was
/// integrated in (zero in a reset's row: no period has passed), and the
/// episode's task version ([`CraneEnv::task_version`]). Written
/// every step, so that every step's info has the same numeric fields
/// (replay buffers store them all); where the episode ended, the row is its
/// summary. The distance and swing are NaN only where the state left the
/// model's domain (`invalid_state`).
fn write_info(env: &CraneEnv, cause: Cause, (distance, swing): (f64, f64), wind: &Vector3<f64>, info: &mut [f64]) {
    let state = env.state();
    let swing_mm = if swing.is_finite() { state.crane.q[crate::model::dynamics::L] * libm::sin(swing) * 1000.0 } else { f64::NAN };
    let values = [
        f64::from(cause as u8),
        state.episode_return,
        f64::from(state.steps),
        distance,
        swing,
        swing_mm,
        state.peak_swing,
        state.time,
        wind.x,
        wind.y,
        wind.z,
        f64::from(env.task_version()),
    ];
    info.copy_from_slice(&values);
}

/// The distance and swing amplitude of an episode's start, for the info row
/// of a next-step reset (no step has scored it): the single pendulum's
/// equivalent amplitude, the scored one without rigging or wind.
fn start_scores(env: &CraneEnv) -> (f64, f64) {
    let state = env.state();
    let crane = &state.crane;
    let (ex, ey) = state.payload_error;
    let swing = equivalent_amplitude(&env.episode().params, crane, &crane.swing_trig());
    ((ex * ex + ey * ey).sqrt(), swing)
}

impl Batch {
    /// `num_envs` environments of `config` (checked once, when it was
    /// validated) on `num_threads` threads (default: the available
    /// parallelism), env `i` seeded `seed + i`.
    ///
    /// Sizes are checked against [`crate::limits`] and the envs allocated
    /// fallibly, so an oversized batch is an error, not an abort; no more
    /// threads start than the batch can use (one per
    /// [`MIN_ENVS_PER_THREAD`] envs).
    pub fn new(config: ValidConfig, num_envs: usize, seed: u64, num_threads: Option<usize>, autoreset: AutoReset) -> Result<Self> {
        check_count("num_envs", num_envs, 1, MAX_ENVS, "a number of environments")?;
        let num_threads = thread_count(num_threads, num_envs)?;
        check_seed("seed", seed.into(), num_envs - 1)?;
        let pool = worker_pool(num_threads)?;
        let config = Arc::new(config.into_inner());
        let mut envs = try_vec("num_envs", num_envs)?;
        let shared = SharedConfig::new(config.clone());
        envs.extend((0..num_envs).map(|i| CraneEnv::sharing(shared.clone(), seed + i as u64)));
        let ended = try_filled("num_envs", num_envs, false)?;
        Ok(Self { config, envs, ended, autoreset, pool, num_threads })
    }

    /// The batch's state as bytes: every env's RNG stream, episode, state
    /// and task changes ([`Batch::set_task`]), and which envs' episodes have
    /// ended (not the config, threads or autoreset mode; layout in the
    /// `snapshot` module's docs).
    /// [`Batch::restore`] rebuilds a batch that continues bit for bit.
    pub fn snapshot(&self) -> Result<Vec<u8>> {
        snapshot::encode(&self.config, self.envs.iter().map(CraneEnv::record).collect(), self.ended.clone())
    }

    /// The batch of a [`Batch::snapshot`] taken of a batch of `config`, on
    /// `num_threads` threads (as for [`Batch::new`]) with `autoreset`: every
    /// step from here on returns what the snapshot's batch would have, bit
    /// for bit, whatever the thread count.
    ///
    /// Bytes that are not a snapshot, of another format, or of a batch of
    /// another config (its TOML text differs) are an [`CraneError::InvalidValue`]
    /// of `snapshot` saying what does not match.
    pub fn restore(config: ValidConfig, num_threads: Option<usize>, autoreset: AutoReset, snapshot: &[u8]) -> Result<Self> {
        let (records, ended) = snapshot::decode(&config, snapshot)?;
        let num_threads = thread_count(num_threads, records.len())?;
        let pool = worker_pool(num_threads)?;
        let config = Arc::new(config.into_inner());
        // Envs that share a changed config share its text: one validation each.
        let mut changed: Vec<(String, SharedConfig)> = Vec::new();
        let mut resolve = |task: Option<(String, u32)>| -> Result<Option<(SharedConfig, u32)>> {
            let Some((text, version)) = task else { return Ok(None) };
            if let Some((_, known)) = changed.iter().find(|(t, _)| *t == text) {
                return Ok(Some((known.clone(), version)));
            }
            let change = text.parse::<toml::Table>().map_err(|e| {
                CraneError::invalid("snapshot", format!("a task change that is not TOML ({e})"), "the bytes of a batch's snapshot()")
            })?;
            let new = SharedConfig::new(Arc::new(changed_config(&config, &config, &change)?));
            changed.push((text, new.clone()));
            Ok(Some((new, version)))
        };
        let own = SharedConfig::new(config.clone());
        let mut envs = try_vec("snapshot", records.len())?;
        for mut record in records {
            let current = resolve(record.task.current.take())?.unwrap_or_else(|| (own.clone(), 0));
            let pending = resolve(record.task.pending.take())?;
            envs.push(CraneEnv::from_record(record, current, pending));
        }
        Ok(Self { config, envs, ended, autoreset, pool, num_threads })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether the batch is empty (never: `new` requires one env).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The batch's own configuration, the one it was built with (an env
    /// whose task was changed has its own, [`CraneEnv::config`]).
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// Threads that step the batch.
    pub fn num_threads(&self) -> usize {
        self.num_threads
    }

    /// Autoreset mode.
    pub fn autoreset(&self) -> AutoReset {
        self.autoreset
    }

    /// Length of one observation.
    pub fn observation_size(&self) -> usize {
        observation_size(&self.config)
    }

    /// Length of one action.
    pub fn action_size(&self) -> usize {
        self.config.task.axes.count()
    }

    /// The environments (read-only: for inspection and reference rollouts).
    pub fn envs(&self) -> &[CraneEnv] {
        &self.envs
    }

    /// Resets every env (or those where `mask` is true), reseeding env `i`
    /// with `seed + i` if a seed is given, and writes the observations of the
    /// reset envs into `observations` (`n × obs_size`).
    pub fn reset(&mut self, seed: Option<u64>, mask: Option<&[bool]>, observations: &mut [f32]) -> Result<()> {
        let n = self.len();
        let obs_size = self.observation_size();
        expect_len("observations", observations.len(), n * obs_size, || format!("({n}, {obs_size})"))?;
        if let Some(mask) = mask {
            expect_len("mask", mask.len(), n, || format!("({n},)"))?;
        }
        if let Some(seed) = seed {
            check_seed("seed", seed.into(), n - 1)?;
        }
        for (i, env) in self.envs.iter_mut().enumerate() {
            if mask.is_some_and(|m| !m[i]) {
                continue;
            }
            env.reset(seed.map(|s| s + i as u64));
            env.observe(&mut observations[i * obs_size..(i + 1) * obs_size]);
            self.ended[i] = false;
        }
        Ok(())
    }

    /// Resets env `i` with exactly `seeds[i]` (`None`: its stream goes on),
    /// for the envs where `mask` is true (all without a mask).
    pub fn reset_each(&mut self, seeds: &[Option<u64>], mask: Option<&[bool]>, observations: &mut [f32]) -> Result<()> {
        let n = self.len();
        let obs_size = self.observation_size();
        expect_len("seed", seeds.len(), n, || format!("({n},)"))?;
        expect_len("observations", observations.len(), n * obs_size, || format!("({n}, {obs_size})"))?;
        if let Some(mask) = mask {
            expect_len("mask", mask.len(), n, || format!("({n},)"))?;
        }
        for (i, env) in self.envs.iter_mut().enumerate() {
            if mask.is_some_and(|m| !m[i]) {
                continue;
            }
            env.reset(seeds[i]);
            env.observe(&mut observations[i * obs_size..(i + 1) * obs_size]);
            self.ended[i] = false;
        }
        Ok(())
    }

    /// Changes the task of the envs at `indices` (all without): `change`
    /// (nested tables or dotted keys under [`crate::TASK_SECTIONS`]) is merged over
    /// each env's latest config and validated as a whole config, and takes
    /// effect at the env's next reset; the running episode keeps the config
    /// it was drawn from. Every env's new config is checked before any env
    /// takes one, so on an error (a bad index, a key outside the sections, a
    /// value out of its range, a change of the observation's size) no env
    /// changes. A change draws no randomness: the same seed and the same
    /// changes at the same steps give the same trajectories. The episode's
    /// `task_version` info counts the changes its config has had.
    pub fn set_task(&mut self, change: &toml::Table, indices: Option<&[usize]>) -> Result<()> {
        let n = self.len();
        let selected: Vec<usize> = match indices {
            Some(indices) => {
                if let Some(bad) = indices.iter().find(|&&i| i >= n) {
                    return Err(CraneError::invalid("indices", bad, format!("env indices in 0..{n} (num_envs = {n})")));
                }
                indices.to_vec()
            }
            None => (0..n).collect(),
        };
        // Envs that share a config share its changed one: one validation each.
        let mut changed: Vec<(Arc<EnvConfig>, SharedConfig)> = Vec::new();
        let mut queued = Vec::with_capacity(selected.len());
        for &i in &selected {
            let (shared, version) = self.envs[i].next_task();
            let config = shared.config();
            let new = match changed.iter().find(|(old, _)| Arc::ptr_eq(old, config)) {
                Some((_, new)) => new.clone(),
                None => {
                    let new = SharedConfig::new(Arc::new(changed_config(&self.config, config, change)?));
                    changed.push((config.clone(), new.clone()));
                    new
                }
            };
            queued.push((i, new, version + 1));
        }
        for (i, config, version) in queued {
            self.envs[i].queue_task(config, version);
        }
        Ok(())
    }

    /// The batch's actions of a step, checked ([`check_actions`] for this
    /// batch's size).
    pub fn check_actions<'a>(&self, actions: &'a [f32]) -> Result<CheckedActions<'a>> {
        check_actions(actions, self.len(), self.action_size())
    }

    /// Steps every env with its row of `actions` (checked; values outside
    /// `[−1, 1]` are clipped). Actions checked for a batch of another shape
    /// are a shape error.
    pub fn step(&mut self, actions: CheckedActions<'_>, out: StepOutput<'_>) -> Result<()> {
        let n = self.len();
        let (action_size, obs_size) = (self.action_size(), self.observation_size());
        if actions.shape() != (n, action_size) {
            let (rows, cols) = actions.shape();
            return Err(CraneError::Shape { what: "actions", expected: format!("({n}, {action_size})"), got: format!("({rows}, {cols})") });
        }
        out.check(n, obs_size)?;
        if self.autoreset == AutoReset::Disabled
            && let Some(i) = self.ended.iter().position(|e| *e)
        {
            return Err(CraneError::State(format!("env {i}'s episode has ended; call reset() before stepping it again")));
        }

        let autoreset = self.autoreset;
        let lanes = Lanes { envs: &mut self.envs, ended: &mut self.ended, actions: actions.as_slice(), out };
        match &self.pool {
            Some(pool) if n >= 2 * MIN_ENVS_PER_THREAD => {
                let threads = self.num_threads.min(n / MIN_ENVS_PER_THREAD);
                let mut chunks = lanes.split(n.div_ceil(threads), action_size, obs_size).into_iter();
                let first = chunks.next();
                pool.in_place_scope(|scope| {
                    for chunk in chunks {
                        scope.spawn(move |_| chunk.step(autoreset, action_size, obs_size));
                    }
                    if let Some(first) = first {
                        first.step(autoreset, action_size, obs_size);
                    }
                });
            }
            _ => lanes.step(autoreset, action_size, obs_size),
        }
        Ok(())
    }
}

/// `config` with `change` merged and validated, of the observation size
/// of the batch's own config `base`.
fn changed_config(base: &EnvConfig, config: &EnvConfig, change: &toml::Table) -> Result<EnvConfig> {
    let new = config.with_task_change(change.clone())?.into_inner();
    let (size, new_size) = (observation_size(base), observation_size(&new));
    if new_size != size {
        let value = toml::Value::Table(change.clone());
        return Err(CraneError::invalid(
            "task change",
            value,
            format!("a change that keeps the observation size {size} (this one makes it {new_size}: rigging added or removed)"),
        ));
    }
    Ok(new)
}

/// The threads that step `num_envs` envs when `num_threads` are asked for
/// (`None`: the available parallelism): no more than one per
/// [`MIN_ENVS_PER_THREAD`] envs.
fn thread_count(num_threads: Option<usize>, num_envs: usize) -> Result<usize> {
    let num_threads = match num_threads {
        Some(n) => {
            check_count("num_threads", n, 1, MAX_THREADS, "a number of threads")?;
            n
        }
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    Ok(num_threads.min((num_envs / MIN_ENVS_PER_THREAD).max(1)))
}

/// The `num_threads − 1` workers beside the calling thread (none for one
/// thread).
fn worker_pool(num_threads: usize) -> Result<Option<rayon::ThreadPool>> {
    if num_threads <= 1 {
        return Ok(None);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(num_threads - 1)
        .thread_name(|i| format!("cranegym-{i}"))
        .build()
        .map_err(|e| CraneError::State(format!("cannot start {} worker threads: {e}", num_threads - 1)))?;
    Ok(Some(pool))
}

/// The seed rule of every front end (the bindings, the server's protocol,
/// the batch and the evaluation): gymnasium's, a non-negative integer, here
/// below 2**64; `offset` more envs take `seed + 1 ...` and must stay below
/// 2**64 as well, so that no two envs share a stream by wrapping around.
/// `seed` is wide so that a caller's negative or oversized integer is
/// checked by this rule too.
pub fn check_seed(name: &str, seed: i128, offset: usize) -> Result<u64> {
    match u64::try_from(seed) {
        Ok(valid) if valid.checked_add(offset as u64).is_some() => Ok(valid),
        _ => {
            let expected = if offset == 0 {
                "a non-negative integer below 2**64".to_owned()
            } else {
                format!("a non-negative integer below 2**64 - {offset} (env i takes seed + i)")
            };
            Err(CraneError::invalid(name, seed, expected))
        }
    }
}

fn expect_len(what: &'static str, got: usize, expected: usize, shape: impl Fn() -> String) -> Result<()> {
    if got == expected { Ok(()) } else { Err(CraneError::Shape { what, expected: shape(), got: format!("{got} elements") }) }
}
