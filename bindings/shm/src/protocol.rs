//! The wire protocol: one iceoryx2 request-response service with `[f32]`
//! payloads and versioned `#[repr(C)]` headers, plus one event service per
//! direction for wake-ups (request-response ports cannot join a WaitSet in
//! iceoryx2 0.10).
//!
//! | command | request payload | response payload |
//! |---|---|---|
//! | `OPEN` | the env config as TOML text (bytes packed 4 per `f32` word) | — |
//! | `RESET` | optional reset mask (`n` words, 0 or 1) | observations `n × d` |
//! | `STEP` | actions `n × k` | [`StepLayout`]: the core's outputs ([`STEP_FIELDS`]) in order — observations `n × d`, rewards `n`, terminated `n`, truncated `n`, final observations `n × d`, infos `n × 12` as `f64` (2 words each) |
//! | `CLOSE` | — | — |
//! | `STATUS` | — | — (`sessions` and `clients` in the header) |
//! | `SET_TASK` | [`TaskChange`] as TOML text: `change` (the table) and optional `indices` | — |
//!
//! Both sides go through this module: the client encodes a [`Request`] and
//! decodes its reply ([`decode_reply`], [`decode_step`], [`decode_reset`]);
//! the server decodes the request ([`decode`]) and encodes the reply
//! ([`encode_step`], [`encode_refusal`]). A response whose status is not
//! [`Status::Ok`] carries its error message as text; its status says which
//! kind of error it is, so the client raises what the in-process batch
//! would. Header type names carry the protocol version, so binaries of
//! different versions refuse each other's service at open; the `version`
//! field is checked on every request too. `docs/protocol.md` describes the
//! protocol for readers of the repository.

use std::borrow::Cow;

use cranegym_env::limits::try_filled;
use cranegym_env::{
    AutoReset, CheckedActions, Column, CraneError, Dtype, STEP_FIELDS, STEP_OUTPUTS, StepOutput, check_actions, check_seed,
};
use iceoryx2::config::Config;
use iceoryx2::prelude::*;

/// Protocol version; bump on any change of the headers, payload layouts or
/// status codes.
pub const PROTOCOL_VERSION: u32 = 4;

/// Service flavour: ports are `Send + Sync` (needed inside a pyo3 class) and
/// interoperate with `ipc::Service` peers.
pub type Ipc = ipc_threadsafe::Service;

/// Request commands.
pub mod command {
    /// Open a session: a batch of envs for this client.
    pub const OPEN: u32 = 1;
    /// Reset the session's envs.
    pub const RESET: u32 = 2;
    /// Step the session's envs.
    pub const STEP: u32 = 3;
    /// Close the session and free its envs.
    pub const CLOSE: u32 = 4;
    /// Report the server's sessions and clients.
    pub const STATUS: u32 = 5;
    /// Change the task of the session's envs ([`cranegym_env::Batch::set_task`]).
    pub const SET_TASK: u32 = 6;
}

/// Request flags.
pub mod flag {
    /// `RESET`: the `seed` field is set.
    pub const HAS_SEED: u32 = 1;
    /// `RESET`: the payload is a reset mask.
    pub const HAS_MASK: u32 = 2;
    /// `RESET` with `HAS_SEED`: every reset env gets `seed` itself rather
    /// than `seed + i` (per-env seeds, one env per request).
    pub const EXACT_SEED: u32 = 4;
    /// `OPEN`: autoreset mode bits, the mode's index in
    /// [`AUTORESET_MODES`](super::AUTORESET_MODES).
    pub const AUTORESET_SHIFT: u32 = 8;
}

/// The autoreset modes on the wire: a mode's code is its index.
pub const AUTORESET_MODES: [AutoReset; 3] = [AutoReset::NextStep, AutoReset::SameStep, AutoReset::Disabled];

cranegym_env::coded_enum! {
    /// Response status: `Ok`, or the kind of error, with a stable code. The
    /// client's bindings map each kind to one exception class.
    pub enum Status: u32 {
        /// Done.
        Ok = 0 => "ok",
        /// The request's protocol version differs from the server's.
        VersionMismatch = 1 => "version_mismatch",
        /// Unknown command, wrong payload length, or a server limit exceeded.
        BadRequest = 2 => "bad_request",
        /// No session with that id (closed, never opened, freed, or another
        /// client's).
        UnknownSession = 3 => "unknown_session",
        /// An invalid value, an unknown name or an invalid env config.
        Rejected = 4 => "rejected",
        /// An array of the wrong shape (the actions).
        Shape = 5 => "shape",
        /// A NaN or infinite input (the actions).
        NonFinite = 6 => "non_finite",
        /// The simulated state left the model's domain.
        Simulation = 7 => "simulation",
        /// Not allowed in the session's state (stepping an ended episode
        /// without autoreset).
        State = 8 => "state",
        /// A bug in the server (a caught panic; the session is closed).
        Internal = 9 => "internal",
    }
}

impl Status {
    /// The status that carries a core error.
    pub fn of(error: &CraneError) -> Self {
        match error {
            CraneError::InvalidValue { .. }
            | CraneError::UnknownName { .. }
            | CraneError::Config { .. }
            | CraneError::Io { .. }
            | CraneError::Plan(_) => Status::Rejected,
            CraneError::Shape { .. } => Status::Shape,
            CraneError::NonFinite { .. } | CraneError::ControllerOutput { .. } => Status::NonFinite,
            CraneError::Simulation { .. } => Status::Simulation,
            CraneError::State(_) => Status::State,
        }
    }
}

/// Header of every request.
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("cranegym::RequestHeader.v4")]
pub struct RequestHeader {
    /// [`PROTOCOL_VERSION`] of the sender.
    pub version: u32,
    /// One of [`command`].
    pub command: u32,
    /// Session id (`OPEN`: ignored).
    pub session: u64,
    /// Sequence number, echoed in the response.
    pub sequence: u64,
    /// `OPEN`: number of envs (ignored otherwise).
    pub num_envs: u32,
    /// Bit set of [`flag`].
    pub flags: u32,
    /// `OPEN`, `RESET`: seed.
    pub seed: u64,
    /// Length of a text payload in bytes (`OPEN`, `SET_TASK`).
    pub text_bytes: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

/// Header of every response.
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("cranegym::ResponseHeader.v4")]
pub struct ResponseHeader {
    /// [`PROTOCOL_VERSION`] of the server.
    pub version: u32,
    /// A [`Status`] code.
    pub status: u32,
    /// The session (`OPEN`: the new one).
    pub session: u64,
    /// The request's sequence number.
    pub sequence: u64,
    /// Envs of the session.
    pub num_envs: u32,
    /// Observation length.
    pub observation_size: u32,
    /// Action length.
    pub action_size: u32,
    /// Length of a text payload in bytes (errors).
    pub text_bytes: u32,
    /// `STATUS`: open sessions.
    pub sessions: u32,
    /// `STATUS`: connected clients.
    pub clients: u32,
}

/// A request: what the client encodes ([`Request::encode`]) and the server
/// decodes ([`decode`]), checked against the protocol and the server's
/// limits.
#[derive(Debug, Clone, PartialEq)]
pub enum Request<'a> {
    /// Open a session of `num_envs` envs with the config `config` (TOML).
    Open {
        /// Envs of the session, within the server's limit.
        num_envs: usize,
        /// Seed of env 0 (env `i` gets `seed + i`).
        seed: u64,
        /// Autoreset mode.
        autoreset: AutoReset,
        /// The env config, as TOML text.
        config: Cow<'a, str>,
    },
    /// Reset a session's envs.
    Reset {
        /// The session.
        session: u64,
        /// The seed, with whether every env gets exactly it.
        seed: Option<(u64, bool)>,
        /// Which envs to reset (all without a mask).
        mask: Option<Cow<'a, [bool]>>,
    },
    /// Step a session's envs.
    Step {
        /// The session.
        session: u64,
        /// The actions, `n × k`, checked by the batch's own rule
        /// ([`check_actions`]) at decode, the server's one check. A client
        /// may send unchecked actions with [`step_header`].
        actions: CheckedActions<'a>,
    },
    /// Close a session.
    Close {
        /// The session.
        session: u64,
    },
    /// Report sessions and clients.
    Status,
    /// Change the task of a session's envs.
    SetTask {
        /// The session.
        session: u64,
        /// The change and the envs it is for.
        change: TaskChange,
    },
}

/// A `SET_TASK` request's body ([`cranegym_env::Batch::set_task`]'s
/// arguments), sent as TOML text: one text for a table and a list, parsed
/// by the toml crate the configs are parsed with.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskChange {
    /// The change (nested tables or dotted keys under
    /// [`cranegym_env::TASK_SECTIONS`]).
    pub change: toml::Table,
    /// The envs it is for (all without).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub indices: Option<Vec<usize>>,
}

impl<'a> Request<'a> {
    /// The request's header (version set, sequence left to the client) and
    /// payload (the actions of a `STEP` borrowed, not copied).
    pub fn encode(&self) -> (RequestHeader, Cow<'a, [f32]>) {
        let header = RequestHeader { version: PROTOCOL_VERSION, ..RequestHeader::default() };
        match self {
            Request::Open { num_envs, seed, autoreset, config } => {
                let mode = AUTORESET_MODES.iter().position(|m| m == autoreset).unwrap_or_default() as u32;
                let header = RequestHeader {
                    command: command::OPEN,
                    num_envs: u32::try_from(*num_envs).unwrap_or(u32::MAX),
                    seed: *seed,
                    text_bytes: u32::try_from(config.len()).unwrap_or(u32::MAX),
                    flags: mode << flag::AUTORESET_SHIFT,
                    ..header
                };
                (header, Cow::Owned(pack_text(config)))
            }
            Request::Reset { session, seed, mask } => {
                let mut flags = 0;
                if let Some((_, exact)) = seed {
                    flags |= flag::HAS_SEED | if *exact { flag::EXACT_SEED } else { 0 };
                }
                if mask.is_some() {
                    flags |= flag::HAS_MASK;
                }
                let words = mask.as_ref().map_or_else(Vec::new, |m| m.iter().map(|b| f32::from(u8::from(*b))).collect());
                let header =
                    RequestHeader { command: command::RESET, session: *session, flags, seed: seed.map_or(0, |(s, _)| s), ..header };
                (header, Cow::Owned(words))
            }
            Request::Step { session, actions } => (step_header(*session), Cow::Borrowed(actions.as_slice())),
            Request::Close { session } => (RequestHeader { command: command::CLOSE, session: *session, ..header }, Cow::Borrowed(&[])),
            Request::Status => (RequestHeader { command: command::STATUS, ..header }, Cow::Borrowed(&[])),
            Request::SetTask { session, change } => {
                let text = toml::to_string(change).unwrap_or_default();
                let text_bytes = u32::try_from(text.len()).unwrap_or(u32::MAX);
                (RequestHeader { command: command::SET_TASK, session: *session, text_bytes, ..header }, Cow::Owned(pack_text(&text)))
            }
        }
    }
}

/// The header of a `STEP` request of `session`, whose payload is the
/// actions as they are: the server's decode checks them, so that a client
/// need not (the remote batch sends its caller's actions unchecked, and
/// their refusal is the server's).
pub fn step_header(session: u64) -> RequestHeader {
    RequestHeader { version: PROTOCOL_VERSION, command: command::STEP, session, ..RequestHeader::default() }
}

/// An error status and its message.
pub type Refusal = (Status, String);

/// The refusal that carries a core error.
pub fn refusal(error: CraneError) -> Refusal {
    (Status::of(&error), error.to_string())
}

/// Decodes a request. `sizes(session)` gives an open session's `(envs,
/// action length)`. Never panics and allocates no more than the payload
/// holds: every size in the header is checked before use.
pub fn decode<'a>(
    header: &RequestHeader,
    payload: &'a [f32],
    max_envs: usize,
    sizes: impl Fn(u64) -> Option<(usize, usize)>,
) -> Result<Request<'a>, Refusal> {
    if header.version != PROTOCOL_VERSION {
        return Err((
            Status::VersionMismatch,
            format!("protocol version mismatch: server speaks {PROTOCOL_VERSION}, request has {}", header.version),
        ));
    }
    let session = header.session;
    let known = || {
        sizes(session)
            .ok_or_else(|| (Status::UnknownSession, format!("no session {session} on this server (closed, freed, or never opened)")))
    };
    match header.command {
        command::OPEN => decode_open(header, payload, max_envs),
        command::STATUS => Ok(Request::Status),
        command::CLOSE => known().map(|_| Request::Close { session }),
        command::RESET => {
            let (n, _) = known()?;
            decode_reset_request(header, payload, n)
        }
        command::STEP => {
            let (n, k) = known()?;
            Ok(Request::Step { session, actions: check_actions(payload, n, k).map_err(refusal)? })
        }
        command::SET_TASK => {
            known()?;
            Ok(Request::SetTask { session, change: decode_task_change(header, payload)? })
        }
        other => Err((Status::BadRequest, format!("unknown command {other}"))),
    }
}

/// The [`TaskChange`] of a `SET_TASK` payload; the change's own checks are
/// the batch's.
fn decode_task_change(header: &RequestHeader, payload: &[f32]) -> Result<TaskChange, Refusal> {
    let Some(text) = unpack_text(payload, header.text_bytes as usize) else {
        return Err((Status::BadRequest, "set_task payload: the change is not UTF-8 text of the stated length".to_owned()));
    };
    toml::from_str(&text).map_err(|e| (Status::BadRequest, format!("set_task payload: not a task change: {e}")))
}

fn decode_open<'a>(header: &RequestHeader, payload: &[f32], max_envs: usize) -> Result<Request<'a>, Refusal> {
    let num_envs = header.num_envs as usize;
    if num_envs == 0 || num_envs > max_envs {
        return Err((Status::BadRequest, format!("num_envs: expected 1 to {max_envs} (the server's --max-envs), got {num_envs}")));
    }
    check_seed("seed", header.seed.into(), num_envs - 1).map_err(refusal)?;
    let Some(config) = unpack_text(payload, header.text_bytes as usize) else {
        return Err((Status::BadRequest, "open payload: the config is not UTF-8 text of the stated length".to_owned()));
    };
    let code = (header.flags >> flag::AUTORESET_SHIFT) & 0xff;
    let Some(autoreset) = AUTORESET_MODES.get(code as usize).copied() else {
        return Err((Status::BadRequest, format!("unknown autoreset mode {code}: expected 0 to {}", AUTORESET_MODES.len() - 1)));
    };
    Ok(Request::Open { num_envs, seed: header.seed, autoreset, config: Cow::Owned(config) })
}

fn decode_reset_request<'a>(header: &RequestHeader, payload: &[f32], n: usize) -> Result<Request<'a>, Refusal> {
    let has_mask = header.flags & flag::HAS_MASK != 0;
    let expected = if has_mask { n } else { 0 };
    if payload.len() != expected {
        return Err((Status::BadRequest, format!("reset payload: expected {expected} words, got {}", payload.len())));
    }
    let seed = (header.flags & flag::HAS_SEED != 0).then_some((header.seed, header.flags & flag::EXACT_SEED != 0));
    if let Some((seed, false)) = seed {
        check_seed("seed", seed.into(), n - 1).map_err(refusal)?;
    }
    let mask = has_mask.then(|| Cow::Owned(payload.iter().map(|v| *v != 0.0).collect()));
    Ok(Request::Reset { session: header.session, seed, mask })
}

/// The response header to `request`: status `Ok`, its session and sequence.
pub fn response_header(request: &RequestHeader) -> ResponseHeader {
    ResponseHeader {
        version: PROTOCOL_VERSION,
        status: Status::Ok as u32,
        session: request.session,
        sequence: request.sequence,
        ..ResponseHeader::default()
    }
}

/// Writes a refusal into a response header; returns the payload (the
/// message as text).
pub fn encode_refusal(header: &mut ResponseHeader, (status, message): &Refusal) -> Vec<f32> {
    header.status = *status as u32;
    header.text_bytes = u32::try_from(message.len()).unwrap_or(u32::MAX);
    pack_text(message)
}

/// `Ok` for a response with status `Ok`, else its refusal (an unknown code,
/// from a newer server, is a bad request).
pub fn decode_reply(header: &ResponseHeader, payload: &[f32]) -> Result<(), Refusal> {
    match Status::from_code(header.status) {
        Some(Status::Ok) => Ok(()),
        status => Err((
            status.unwrap_or(Status::BadRequest),
            unpack_text(payload, header.text_bytes as usize).unwrap_or_else(|| format!("status {} without a message", header.status)),
        )),
    }
}

/// Words of one value of `dtype` on the wire: an `f32` as it is, a flag as
/// 0.0 or 1.0, an `f64` as two words.
fn words_per_value(dtype: Dtype) -> usize {
    match dtype {
        Dtype::F32 | Dtype::U8 => 1,
        Dtype::F64 => 2,
    }
}

/// The layout of a `STEP` response for `num_envs` envs of observation
/// length `observation_size`: the outputs of the core's table
/// ([`STEP_FIELDS`]) one after the other, each as words.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepLayout {
    /// Envs.
    pub num_envs: usize,
    /// Observation length.
    pub observation_size: usize,
}

impl StepLayout {
    /// Words of each output, in [`STEP_FIELDS`] order.
    fn parts(self) -> [usize; STEP_OUTPUTS] {
        STEP_FIELDS.map(|field| self.num_envs * field.width.per_env(self.observation_size) * words_per_value(field.dtype))
    }

    /// Words of the response.
    pub fn len(self) -> usize {
        self.parts().iter().sum()
    }

    /// Whether the response is empty (no envs).
    pub fn is_empty(self) -> bool {
        self.len() == 0
    }

    fn check(self, payload: usize) -> Result<(), CraneError> {
        let expected = self.len();
        if payload == expected {
            Ok(())
        } else {
            Err(CraneError::Shape { what: "step response", expected: format!("{expected} words"), got: format!("{payload} words") })
        }
    }

    /// `payload` cut into the words of each output.
    fn split(self, payload: &mut [f32]) -> [&mut [f32]; STEP_OUTPUTS] {
        let mut rest = payload;
        self.parts().map(|len| {
            let (part, tail) = std::mem::take(&mut rest).split_at_mut(len);
            rest = tail;
            part
        })
    }
}

/// Where the batch writes one output of a `STEP` reply.
#[derive(Debug)]
enum Scratch {
    /// Straight into the payload (`f32` outputs travel as they are).
    Payload,
    /// Flags, converted to words after the step.
    U8(Vec<u8>),
    /// `f64` values, converted to two words each after the step.
    F64(Vec<f64>),
}

impl Scratch {
    /// The output's buffer: `part` of the payload, or the scratch's.
    fn column<'a>(&'a mut self, part: &'a mut [f32]) -> Column<'a> {
        match self {
            Scratch::Payload => Column::F32(part),
            Scratch::U8(values) => Column::U8(values),
            Scratch::F64(values) => Column::F64(values),
        }
    }

    /// Writes the scratch's values into their `part` of the payload.
    fn write(&self, part: &mut [f32]) {
        match self {
            Scratch::Payload => {}
            Scratch::U8(flags) => part.iter_mut().zip(flags).for_each(|(word, flag)| *word = f32::from(*flag)),
            Scratch::F64(values) => {
                part.chunks_exact_mut(2).zip(values).for_each(|(words, value)| words.copy_from_slice(&split_f64(*value)))
            }
        }
    }
}

/// The typed step outputs that do not travel as they are (flags, `f64`
/// infos): the batch writes them here, [`encode_step`] converts them to
/// words. One per session, so nothing is allocated per step.
#[derive(Debug)]
pub struct StepScratch {
    outputs: [Scratch; STEP_OUTPUTS],
}

impl StepScratch {
    /// Scratch for the replies of `layout` (fallible: a session this
    /// process cannot hold is refused).
    pub fn new(layout: StepLayout) -> Result<Self, CraneError> {
        let mut outputs = [(); STEP_OUTPUTS].map(|()| Scratch::Payload);
        for (output, field) in outputs.iter_mut().zip(STEP_FIELDS) {
            let len = layout.num_envs.saturating_mul(field.width.per_env(layout.observation_size));
            *output = match field.dtype {
                Dtype::F32 => Scratch::Payload,
                Dtype::U8 => Scratch::U8(try_filled("num_envs", len, 0)?),
                Dtype::F64 => Scratch::F64(try_filled("num_envs", len, 0.0)?),
            };
        }
        Ok(Self { outputs })
    }
}

/// Writes a `STEP` response into `payload` ([`StepLayout::len`] words):
/// `step` fills the outputs — the `f32` ones straight into the payload, the
/// others into `scratch` — which are then converted to words.
pub fn encode_step(
    layout: StepLayout,
    payload: &mut [f32],
    scratch: &mut StepScratch,
    step: impl FnOnce(StepOutput<'_>) -> Result<(), CraneError>,
) -> Result<(), CraneError> {
    layout.check(payload.len())?;
    let mut parts = layout.split(payload);
    let mut outputs = scratch.outputs.iter_mut().zip(parts.iter_mut());
    let columns = [(); STEP_OUTPUTS].map(|()| outputs.next().map_or(Column::F32(&mut []), |(output, part)| output.column(part)));
    let out = StepOutput::from_columns(columns)
        .ok_or_else(|| CraneError::State("internal error: the step scratch does not match the core's table of outputs".to_owned()))?;
    step(out)?;
    for (output, part) in scratch.outputs.iter().zip(parts.iter_mut()) {
        output.write(part);
    }
    Ok(())
}

/// Reads a `STEP` response into the caller's buffers (checked by the
/// batch's own rule, [`StepOutput::check`]).
pub fn decode_step(layout: StepLayout, payload: &[f32], out: StepOutput<'_>) -> Result<(), CraneError> {
    layout.check(payload.len())?;
    out.check(layout.num_envs, layout.observation_size)?;
    let mut rest = payload;
    for (column, len) in out.into_columns().into_iter().zip(layout.parts()) {
        let (words, tail) = rest.split_at(len);
        rest = tail;
        match column {
            Column::F32(values) => values.copy_from_slice(words),
            Column::U8(flags) => flags.iter_mut().zip(words).for_each(|(flag, word)| *flag = u8::from(*word != 0.0)),
            Column::F64(values) => values.iter_mut().zip(words.chunks_exact(2)).for_each(|(value, w)| *value = join_f64([w[0], w[1]])),
        }
    }
    Ok(())
}

/// Reads a `RESET` response (the observations of all `n` envs, `n × d`)
/// into `observations`, only the rows where `mask` is true if given (the
/// others were not reset and keep their values).
pub fn decode_reset(payload: &[f32], mask: Option<&[bool]>, observations: &mut [f32]) -> Result<(), CraneError> {
    let shape =
        |what, expected: usize, got: usize| CraneError::Shape { what, expected: format!("{expected} words"), got: format!("{got} words") };
    if payload.len() != observations.len() {
        return Err(shape("reset response", observations.len(), payload.len()));
    }
    let Some(mask) = mask else {
        observations.copy_from_slice(payload);
        return Ok(());
    };
    if mask.is_empty() || observations.len() % mask.len() != 0 {
        return Err(shape("mask", observations.len(), mask.len()));
    }
    let d = observations.len() / mask.len();
    for ((row, reset), selected) in observations.chunks_exact_mut(d).zip(payload.chunks_exact(d)).zip(mask) {
        if *selected {
            row.copy_from_slice(reset);
        }
    }
    Ok(())
}

/// Packs text into `f32` words (4 bytes each, little-endian, zero padded),
/// carried bit for bit.
pub fn pack_text(text: &str) -> Vec<f32> {
    text.as_bytes()
        .chunks(4)
        .map(|chunk| {
            let mut word = [0u8; 4];
            word[..chunk.len()].copy_from_slice(chunk);
            f32::from_bits(u32::from_le_bytes(word))
        })
        .collect()
}

/// Unpacks `bytes` bytes of text from `f32` words; `None` if the words are
/// too few or the bytes are not UTF-8.
pub fn unpack_text(words: &[f32], bytes: usize) -> Option<String> {
    if bytes > words.len().saturating_mul(4) {
        return None;
    }
    let raw: Vec<u8> = words.iter().flat_map(|w| w.to_bits().to_le_bytes()).take(bytes).collect();
    String::from_utf8(raw).ok()
}

/// An `f64` as two `f32` words (low, high), bit for bit.
#[inline]
fn split_f64(value: f64) -> [f32; 2] {
    let bits = value.to_bits();
    [f32::from_bits(bits as u32), f32::from_bits((bits >> 32) as u32)]
}

/// The `f64` of two words written by [`split_f64`].
#[inline]
fn join_f64(words: [f32; 2]) -> f64 {
    f64::from_bits(u64::from(words[0].to_bits()) | (u64::from(words[1].to_bits()) << 32))
}

/// The iceoryx2 config every cranegym process uses: its own file prefix, so
/// that its shared memory and stale files never mix with other iceoryx2
/// users'; default cleanup of dead nodes on creation and open (a restart
/// after a crash reclaims the stale resources).
pub fn ipc_config() -> Config {
    let mut config = Config::default();
    if let Ok(prefix) = FileName::new(b"cranegym_") {
        config.global.prefix = prefix;
    }
    config
}

/// Names of the three services behind one service name.
#[derive(Debug, Clone)]
pub struct ServiceNames {
    /// Request-response service.
    pub rpc: ServiceName,
    /// Client → server wake-ups.
    pub requests: ServiceName,
    /// Server → client wake-ups.
    pub responses: ServiceName,
}

impl ServiceNames {
    /// The names for `service` (ASCII, at most 240 bytes).
    pub fn new(service: &str) -> Result<Self, crate::ShmError> {
        let name = |suffix: &str| {
            ServiceName::new(&format!("{service}/{suffix}"))
                .map_err(|e| crate::ShmError::Setup(format!("invalid service name {service:?}: {e:?}")))
        };
        Ok(Self { rpc: name("rpc")?, requests: name("requests")?, responses: name("responses")? })
    }
}

/// The request-response port factory.
pub type Rpc = iceoryx2::service::port_factory::request_response::PortFactory<Ipc, [f32], RequestHeader, [f32], ResponseHeader>;
/// The event port factory.
pub type Events = iceoryx2::service::port_factory::event::PortFactory<Ipc>;

/// Most clients a server accepts at once.
pub const MAX_CLIENTS: usize = 32;

/// Opens (or creates) the request-response service with the protocol's QoS;
/// both sides call this, so the limits agree.
pub fn open_rpc(node: &Node<Ipc>, names: &ServiceNames) -> Result<Rpc, crate::ShmError> {
    node.service_builder(&names.rpc)
        .request_response::<[f32], [f32]>()
        .request_user_header::<RequestHeader>()
        .response_user_header::<ResponseHeader>()
        .max_clients(MAX_CLIENTS)
        .max_servers(1)
        .max_nodes(MAX_CLIENTS + 4)
        .max_active_requests_per_client(2)
        .max_loaned_requests(2)
        .max_response_buffer_size(2)
        .enable_fire_and_forget_requests(false)
        .open_or_create()
        .map_err(|e| crate::ShmError::Setup(format!("cannot open service {:?}: {e:?}", names.rpc.as_str())))
}

/// Opens (or creates) an event service.
pub fn open_events(node: &Node<Ipc>, name: &ServiceName) -> Result<Events, crate::ShmError> {
    node.service_builder(name)
        .event()
        .max_notifiers(MAX_CLIENTS + 4)
        .max_listeners(MAX_CLIENTS + 4)
        .open_or_create()
        .map_err(|e| crate::ShmError::Setup(format!("cannot open event service {:?}: {e:?}", name.as_str())))
}

/// A node; `signals` is `Disabled` where the host process owns its signals
/// (a client, a server inside Python).
pub fn create_node(name: &str, signals: SignalHandlingMode) -> Result<Node<Ipc>, crate::ShmError> {
    let node_name = NodeName::new(name).map_err(|e| crate::ShmError::Setup(format!("invalid node name {name:?}: {e:?}")))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&ipc_config())
        .signal_handling_mode(signals)
        .create::<Ipc>()
        .map_err(|e| crate::ShmError::Setup(format!("cannot create iceoryx2 node: {e:?}")))
}

/// Sets iceoryx2's log level by name (`trace` … `fatal`; unknown names keep
/// `warn`).
pub fn set_log_level(name: &str) {
    let level = match name {
        "trace" => LogLevel::Trace,
        "debug" => LogLevel::Debug,
        "info" => LogLevel::Info,
        "error" => LogLevel::Error,
        "fatal" => LogLevel::Fatal,
        _ => LogLevel::Warn,
    };
    iceoryx2::prelude::set_log_level(level);
}
