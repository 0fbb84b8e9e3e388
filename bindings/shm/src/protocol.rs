//! The wire protocol: one iceoryx2 request-response service with `[f32]`
//! payloads and versioned `#[repr(C)]` headers, plus one event service per
//! direction for wake-ups (request-response ports cannot join a WaitSet in
//! iceoryx2 0.10).
//!
//! | command | request payload | response payload |
//! |---|---|---|
//! | `OPEN` | the env config as TOML text (bytes packed 4 per `f32` word) | — |
//! | `RESET` | optional reset mask (`n` words, 0 or 1) | observations `n × d` |
//! | `STEP` | actions `n × k` | observations `n × d`, rewards `n`, terminated `n`, truncated `n`, final observations `n × d`, infos `n × 8` as `f64` (2 words each) |
//! | `CLOSE` | — | — |
//! | `STATUS` | — | — (`sessions` and `clients` in the header) |
//!
//! A response whose status is not [`Status::Ok`] carries its error message
//! as text. Header type names carry the protocol version, so binaries of
//! different versions refuse each other's service at open; the `version`
//! field is checked on every request too.

use cranegym_env::AutoReset;
use iceoryx2::config::Config;
use iceoryx2::prelude::*;

/// Protocol version; bump on any change of the headers or payload layouts.
pub const PROTOCOL_VERSION: u32 = 1;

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
    /// `OPEN`: autoreset mode bits (0 next-step, 1 same-step, 2 disabled).
    pub const AUTORESET_SHIFT: u32 = 8;
}

/// Response status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Status {
    /// Done.
    Ok = 0,
    /// The request's protocol version differs from the server's.
    VersionMismatch = 1,
    /// Unknown command, wrong payload length, or a limit exceeded.
    BadRequest = 2,
    /// No session with that id (closed, never opened, or freed).
    UnknownSession = 3,
    /// The env config or an argument was rejected (message attached).
    Rejected = 4,
}

impl Status {
    /// The status of a raw code.
    pub fn from_code(code: u32) -> Option<Self> {
        [Status::Ok, Status::VersionMismatch, Status::BadRequest, Status::UnknownSession, Status::Rejected]
            .into_iter()
            .find(|s| *s as u32 == code)
    }
}

/// Header of every request.
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("cranegym::RequestHeader.v1")]
pub struct RequestHeader {
    /// [`PROTOCOL_VERSION`] of the sender.
    pub version: u32,
    /// One of [`command`].
    pub command: u32,
    /// Session id (`OPEN`: ignored).
    pub session: u64,
    /// Sequence number, echoed in the response.
    pub sequence: u64,
    /// `OPEN`: number of envs; otherwise the session's, for checking.
    pub num_envs: u32,
    /// Bit set of [`flag`].
    pub flags: u32,
    /// `OPEN`, `RESET`: seed.
    pub seed: u64,
    /// Length of a text payload in bytes (`OPEN`).
    pub text_bytes: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

/// Header of every response.
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("cranegym::ResponseHeader.v1")]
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

/// A request the server can act on, decoded and checked against the
/// protocol and the server's limits; everything that depends on the
/// session's sizes is checked too (through the `sizes` lookup).
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// Open a session of `num_envs` envs with the config `config` (TOML).
    Open {
        /// Envs of the session, within the server's limit.
        num_envs: usize,
        /// Seed of env 0 (env `i` gets `seed + i`).
        seed: u64,
        /// Autoreset mode.
        autoreset: AutoReset,
        /// The env config, as TOML text.
        config: String,
    },
    /// Reset a session's envs.
    Reset {
        /// The session.
        session: u64,
        /// The seed, with whether every env gets exactly it.
        seed: Option<(u64, bool)>,
        /// Which envs to reset (all without a mask).
        mask: Option<Vec<bool>>,
    },
    /// Step a session's envs with the request payload as actions.
    Step {
        /// The session.
        session: u64,
    },
    /// Close a session.
    Close {
        /// The session.
        session: u64,
    },
    /// Report sessions and clients.
    Status,
}

/// An error status and its message.
pub type Refusal = (Status, String);

/// Decodes a request. `sizes(session)` gives an open session's `(envs,
/// action length)`. Never panics and allocates no more than the payload
/// holds: every size in the header is checked before use.
pub fn decode(
    header: &RequestHeader,
    payload: &[f32],
    max_envs: usize,
    sizes: impl Fn(u64) -> Option<(usize, usize)>,
) -> Result<Request, Refusal> {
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
        command::OPEN => {
            let num_envs = header.num_envs as usize;
            if num_envs == 0 || num_envs > max_envs {
                return Err((Status::BadRequest, format!("num_envs: expected 1 to {max_envs} (the server's --max-envs), got {num_envs}")));
            }
            if header.seed.checked_add(num_envs as u64 - 1).is_none() {
                return Err((
                    Status::Rejected,
                    format!("seed: expected a seed <= 2**64 - {num_envs} for {num_envs} envs, got {}", header.seed),
                ));
            }
            let Some(config) = unpack_text(payload, header.text_bytes as usize) else {
                return Err((Status::BadRequest, "open payload: the config is not UTF-8 text of the stated length".to_owned()));
            };
            let autoreset = match (header.flags >> flag::AUTORESET_SHIFT) & 0xff {
                0 => AutoReset::NextStep,
                1 => AutoReset::SameStep,
                2 => AutoReset::Disabled,
                other => return Err((Status::BadRequest, format!("unknown autoreset mode {other}"))),
            };
            Ok(Request::Open { num_envs, seed: header.seed, autoreset, config })
        }
        command::STATUS => Ok(Request::Status),
        command::CLOSE => known().map(|_| Request::Close { session }),
        command::RESET => {
            let (n, _) = known()?;
            let has_mask = header.flags & flag::HAS_MASK != 0;
            let expected = if has_mask { n } else { 0 };
            if payload.len() != expected {
                return Err((Status::BadRequest, format!("reset payload: expected {expected} words, got {}", payload.len())));
            }
            let seed = (header.flags & flag::HAS_SEED != 0).then_some((header.seed, header.flags & flag::EXACT_SEED != 0));
            if let Some((seed, false)) = seed
                && seed.checked_add(n as u64 - 1).is_none()
            {
                return Err((Status::Rejected, format!("seed: expected a seed <= 2**64 - {n} for {n} envs, got {seed}")));
            }
            let mask = has_mask.then(|| payload.iter().map(|v| *v != 0.0).collect());
            Ok(Request::Reset { session, seed, mask })
        }
        command::STEP => {
            let (n, k) = known()?;
            if payload.len() != n * k {
                return Err((Status::BadRequest, format!("step payload: expected {n} x {k} actions, got {} words", payload.len())));
            }
            if let Some(i) = payload.iter().position(|a| !a.is_finite()) {
                return Err((Status::Rejected, format!("non-finite value in `actions` at index {i}: {}", payload[i])));
            }
            Ok(Request::Step { session })
        }
        other => Err((Status::BadRequest, format!("unknown command {other}"))),
    }
}

/// Number of `f64` fields per env in a `STEP` response's infos.
pub const INFO_WORDS: usize = 2 * cranegym_env::INFO_FIELDS.len();

/// Words of a `STEP` response for `n` envs of observation length `d`.
pub fn step_response_len(n: usize, d: usize) -> usize {
    n * (2 * d + 3 + INFO_WORDS)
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
pub fn split_f64(value: f64) -> [f32; 2] {
    let bits = value.to_bits();
    [f32::from_bits(bits as u32), f32::from_bits((bits >> 32) as u32)]
}

/// The `f64` of two words written by [`split_f64`].
#[inline]
pub fn join_f64(words: [f32; 2]) -> f64 {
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

/// A node with signal handling disabled (the host process owns its signals).
pub fn create_node(name: &str) -> Result<Node<Ipc>, crate::ShmError> {
    let node_name = NodeName::new(name).map_err(|e| crate::ShmError::Setup(format!("invalid node name {name:?}: {e:?}")))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&ipc_config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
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
