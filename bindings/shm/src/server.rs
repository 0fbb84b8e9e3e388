//! The environment server: sessions of env batches for any number of
//! clients, served over iceoryx2 shared memory.
//!
//! One thread receives requests and answers them in arrival order, so no
//! client starves another; each session's batch steps on `threads` threads.
//! After an answer the server spins up to `spin_us` for the next request
//! while the client keeps up (`adaptive_spin`), and otherwise blocks in a
//! WaitSet on the request event and a housekeeping interval. On each
//! housekeeping tick it removes the stale resources of dead nodes and frees
//! the sessions whose client is gone. Requests are decoded and checked by
//! [`crate::protocol::decode`]; a request that fails or panics costs only
//! its own answer (and a panicking session), never the server.

use std::collections::HashMap;
use std::panic::AssertUnwindSafe;
use std::time::{Duration, Instant};

use cranegym_env::limits::{MAX_ENVS, MAX_THREADS, check_count, try_filled};
use cranegym_env::{AutoReset, Batch, EnvConfig, INFO_FIELDS, StepOutput};
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::identifiers::UniqueClientId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server as ServerPort;
use iceoryx2::prelude::*;
use serde::{Deserialize, Serialize};

use crate::ShmError;
use crate::protocol::{
    Ipc, PROTOCOL_VERSION, Request as Decoded, RequestHeader, ResponseHeader, Rpc, ServiceNames, Status, create_node, decode, open_events,
    open_rpc, pack_text, split_f64, step_response_len,
};

/// Most sessions a server holds (`max_sessions`): each session is at least
/// one env batch and its buffers, and [`crate::protocol::MAX_CLIENTS`]
/// clients rarely need more than a few each.
pub const MAX_SESSIONS: usize = 4096;

/// Longest spin after an answer [µs] (`spin_us`): one second of a burned
/// core is already far past any latency gain.
pub const MAX_SPIN_US: usize = 1_000_000;

/// Server settings (`configs/server.toml`, overridable by flags).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerConfig {
    /// Service name clients connect to (ASCII). Default `"cranegym"`.
    pub service: String,
    /// Threads stepping each session's batch; 0 means all cores. Default `0`.
    pub threads: usize,
    /// Most sessions open at once, 1 to [`MAX_SESSIONS`]. Default `64`.
    pub max_sessions: usize,
    /// Most envs in one session, 1 to [`MAX_ENVS`]. Default `65536`.
    pub max_envs: usize,
    /// Busy-poll this long after an answer for the next request before
    /// blocking [µs], at most [`MAX_SPIN_US`]. Default `100`: a client
    /// stepping in a loop sends its next request within microseconds, and
    /// waking a blocked server costs about 40 µs of its round trip.
    pub spin_us: u64,
    /// Spin only while the client keeps up: after an answer the server spins
    /// if the request before came within `spin_us` of the answer before it,
    /// and blocks at once otherwise, so that a client that thinks between
    /// steps (a policy update, say) costs no spinning core, and an idle
    /// server none either. `false`: always spin `spin_us`. Default `true`.
    pub adaptive_spin: bool,
    /// Interval of dead-client cleanup [ms]. Default `250`.
    pub housekeeping_ms: u64,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            service: "cranegym".to_owned(),
            threads: 0,
            max_sessions: 64,
            max_envs: 65536,
            spin_us: 100,
            adaptive_spin: true,
            housekeeping_ms: 250,
        }
    }
}

impl ServerConfig {
    /// Parses a TOML document, rejecting unknown keys and invalid values.
    pub fn from_toml_str(text: &str) -> Result<Self, ShmError> {
        let config: Self = toml::from_str(text).map_err(|e| ShmError::Setup(format!("invalid server config: {e}")))?;
        config.validate()?;
        Ok(config)
    }

    /// Checks the limits, so that a server never starts only to refuse
    /// every client (`max_envs = 0`) or to accept what it cannot hold.
    pub fn validate(&self) -> Result<(), ShmError> {
        let check = |name: &str, value: usize, min: usize, max: usize| {
            check_count(name, value, min, max, "an integer").map_err(|e| ShmError::Setup(format!("invalid server config: {e}")))
        };
        check("threads", self.threads, 0, MAX_THREADS)?;
        check("max_sessions", self.max_sessions, 1, MAX_SESSIONS)?;
        check("max_envs", self.max_envs, 1, MAX_ENVS)?;
        check("spin_us", usize::try_from(self.spin_us).unwrap_or(usize::MAX), 0, MAX_SPIN_US)?;
        Ok(())
    }
}

type Request = ActiveRequest<Ipc, [f32], RequestHeader, [f32], ResponseHeader>;

struct Session {
    batch: Batch,
    owner: UniqueClientId,
    terminated: Vec<u8>,
    truncated: Vec<u8>,
    infos: Vec<f64>,
}

impl Session {
    /// Writes the batch's sizes into a response header; returns `(n, d)`.
    fn describe(&self, header: &mut ResponseHeader) -> (usize, usize) {
        let (n, d) = (self.batch.len(), self.batch.observation_size());
        header.num_envs = n as u32;
        header.observation_size = d as u32;
        header.action_size = self.batch.action_size() as u32;
        (n, d)
    }
}

/// The iceoryx2 side of a server.
struct Ports {
    rpc: Rpc,
    port: ServerPort<Ipc, [f32], RequestHeader, [f32], ResponseHeader>,
    requests: Listener<Ipc>,
    responses: Notifier<Ipc>,
    // Keeps the node, and with it the ports, alive.
    _node: Node<Ipc>,
}

/// The sessions of a server.
struct Sessions {
    config: ServerConfig,
    open: HashMap<u64, Session>,
    next: u64,
}

/// A running server.
pub struct Server {
    ports: Ports,
    sessions: Sessions,
    /// When the next housekeeping is due (kept across calls of `run`).
    next_housekeeping: Instant,
}

impl std::fmt::Debug for Server {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Server").field("service", &self.sessions.config.service).field("sessions", &self.sessions.open.len()).finish()
    }
}

fn respond_error<E: std::fmt::Debug>(e: E) -> ShmError {
    ShmError::Ipc(format!("respond: {e:?}"))
}

/// The reply to one request, before it is written.
enum Reply {
    Empty { session: u64, num_envs: usize, observation_size: usize, action_size: usize },
    Observations { session: u64, seed: Option<(u64, bool)>, mask: Option<Vec<bool>> },
    Step { session: u64 },
    Status,
    Error(Status, String),
}

impl Server {
    /// Creates the services and the server port. A server whose previous
    /// instance was killed reclaims its stale resources here.
    pub fn new(config: ServerConfig) -> Result<Self, ShmError> {
        config.validate()?;
        let node = create_node("cranegym-server")?;
        let names = ServiceNames::new(&config.service)?;
        let rpc = open_rpc(&node, &names)?;
        let port =
            rpc.server_builder().initial_max_slice_len(4096).allocation_strategy(AllocationStrategy::PowerOfTwo).create().map_err(|e| {
                ShmError::Setup(format!("cannot create the server port (is another server running on {:?}?): {e:?}", config.service))
            })?;
        let requests = open_events(&node, &names.requests)?
            .listener_builder()
            .create()
            .map_err(|e| ShmError::Setup(format!("cannot create the request listener: {e:?}")))?;
        let responses = open_events(&node, &names.responses)?
            .notifier_builder()
            .create()
            .map_err(|e| ShmError::Setup(format!("cannot create the response notifier: {e:?}")))?;
        Ok(Self {
            ports: Ports { rpc, port, requests, responses, _node: node },
            sessions: Sessions { config, open: HashMap::new(), next: 1 },
            next_housekeeping: Instant::now(),
        })
    }

    /// Serves until `stop()` returns true (checked at least every 100 ms).
    pub fn run(&mut self, mut stop: impl FnMut() -> bool) -> Result<(), ShmError> {
        let Self { ports, sessions, next_housekeeping } = self;
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| ShmError::Setup(format!("cannot create a WaitSet: {e:?}")))?;
        let request_guard = waitset.attach_notification(&ports.requests).map_err(|e| ShmError::Setup(format!("{e:?}")))?;
        let tick = Duration::from_millis(sessions.config.housekeeping_ms.max(1));
        let spin = Duration::from_micros(sessions.config.spin_us);
        let adaptive = sessions.config.adaptive_spin;
        // When the last answer went out, and whether the request after the
        // one before came within `spin` of it (adaptive spinning).
        let mut answered: Option<Instant> = None;
        let mut quick = false;
        while !stop() {
            let arrival = Instant::now();
            if sessions.serve_pending(ports)? > 0 {
                if let Some(previous) = answered {
                    quick = arrival.duration_since(previous) <= spin;
                }
                answered = Some(Instant::now());
                // Busy-poll for the next request of a client stepping in a
                // loop before blocking; waking from the WaitSet costs more.
                if !spin.is_zero() && (quick || !adaptive) {
                    let mut until = Instant::now() + spin;
                    // A client that never pauses must not hold off the
                    // housekeeping or the stop check: end the spin when
                    // housekeeping is due.
                    while Instant::now() < until.min(*next_housekeeping) {
                        if sessions.serve_pending(ports)? > 0 {
                            quick = true;
                            answered = Some(Instant::now());
                            until = Instant::now() + spin;
                        } else {
                            // Yield rather than burn: on a loaded machine
                            // (2 cores, a trainer) the client needs this core
                            // to send the next request; on an idle one the
                            // yield returns at once.
                            std::thread::yield_now();
                        }
                    }
                }
            }
            let mut woken = false;
            waitset
                .wait_and_process_once_with_timeout(
                    |id| {
                        woken |= id.has_event_from(&request_guard);
                        CallbackProgression::Continue
                    },
                    tick.min(Duration::from_millis(100)),
                )
                .map_err(|e| ShmError::Ipc(format!("WaitSet: {e:?}")))?;
            if woken {
                // Consume every notification, or the WaitSet fires at once again.
                ports.requests.try_wait(|_| {}).map_err(|e| ShmError::Ipc(format!("listener: {e:?}")))?;
            }
            if Instant::now() >= *next_housekeeping {
                sessions.housekeeping(ports);
                *next_housekeeping = Instant::now() + tick;
            }
        }
        Ok(())
    }
}

impl Sessions {
    /// Answers every pending request; returns how many. A request that
    /// fails — its client died, its response could not be loaned, or the
    /// native code panicked — costs that request only, never the server,
    /// and its client gets an error status where it can still receive one.
    fn serve_pending(&mut self, ports: &Ports) -> Result<usize, ShmError> {
        let mut served = 0;
        while let Some(request) = ports.port.receive().map_err(|e| ShmError::Ipc(format!("receive: {e:?}")))? {
            let header = *request.user_header();
            let failure = match std::panic::catch_unwind(AssertUnwindSafe(|| self.answer(ports, &request))) {
                Ok(Ok(())) => None,
                Ok(Err(e)) => Some(e.to_string()),
                Err(panic) => {
                    // The session's state is unknown after a panic: free it.
                    self.open.remove(&header.session);
                    Some(format!("internal error in the server (session {} closed): {}", header.session, panic_message(&panic)))
                }
            };
            if let Some(message) = failure {
                eprintln!("cranegym-server: request {} of session {}: {message}", header.sequence, header.session);
                let _ = respond(&request, &header, Reply::Error(Status::Rejected, message));
            }
            served += 1;
        }
        if served > 0 {
            ports.responses.notify().map_err(|e| ShmError::Ipc(format!("notify: {e:?}")))?;
        }
        Ok(served)
    }

    /// Removes dead nodes' stale resources and frees their sessions.
    fn housekeeping(&mut self, ports: &Ports) {
        let _ = ports.rpc.nodes(|state| {
            if let NodeState::Dead(view) = state {
                let _ = view.try_remove_stale_resources();
            }
            CallbackProgression::Continue
        });
        let mut live = Vec::new();
        ports.rpc.dynamic_config().list_clients(|client| {
            live.push(client.client_id);
            CallbackProgression::Continue
        });
        self.open.retain(|_, session| live.contains(&session.owner));
    }

    fn answer(&mut self, ports: &Ports, request: &Request) -> Result<(), ShmError> {
        let header = *request.user_header();
        let reply = self.handle(&header, request.payload(), request.origin());
        let mut response_header = response_header(&header);
        match reply {
            Reply::Status => {
                response_header.sessions = self.open.len() as u32;
                response_header.clients = ports.rpc.dynamic_config().number_of_clients() as u32;
                let mut response = request.loan_slice(0).map_err(respond_error)?;
                *response.user_header_mut() = response_header;
                response.send().map_err(respond_error)?;
            }
            Reply::Observations { session, seed, mask } => {
                let s = self.open.get_mut(&session).ok_or_else(|| ShmError::Ipc("session vanished".into()))?;
                let (n, d) = s.describe(&mut response_header);
                let mut response = request.loan_slice(n * d).map_err(respond_error)?;
                *response.user_header_mut() = response_header;
                let result = match seed {
                    Some((seed, true)) => s.batch.reset_each(&vec![Some(seed); n], mask.as_deref(), response.payload_mut()),
                    other => s.batch.reset(other.map(|(seed, _)| seed), mask.as_deref(), response.payload_mut()),
                };
                result.map_err(|e| ShmError::Ipc(e.to_string()))?;
                response.send().map_err(respond_error)?;
            }
            Reply::Step { session } => {
                let s = self.open.get_mut(&session).ok_or_else(|| ShmError::Ipc("session vanished".into()))?;
                let (n, d) = s.describe(&mut response_header);
                let mut response = request.loan_slice(step_response_len(n, d)).map_err(respond_error)?;
                *response.user_header_mut() = response_header;
                let payload = response.payload_mut();
                let (observations, rest) = payload.split_at_mut(n * d);
                let (rewards, rest) = rest.split_at_mut(n);
                let (terminated, rest) = rest.split_at_mut(n);
                let (truncated, rest) = rest.split_at_mut(n);
                let (final_observations, infos) = rest.split_at_mut(n * d);
                let out = StepOutput {
                    observations,
                    rewards,
                    terminated: &mut s.terminated,
                    truncated: &mut s.truncated,
                    final_observations,
                    infos: &mut s.infos,
                };
                s.batch.step(request.payload(), out).map_err(|e| ShmError::Ipc(e.to_string()))?;
                for i in 0..n {
                    terminated[i] = f32::from(s.terminated[i]);
                    truncated[i] = f32::from(s.truncated[i]);
                }
                for (words, value) in infos.chunks_exact_mut(2).zip(&s.infos) {
                    words.copy_from_slice(&split_f64(*value));
                }
                response.send().map_err(respond_error)?;
            }
            other => respond(request, &header, other)?,
        }
        Ok(())
    }

    /// Decodes and checks a request and performs what needs no response
    /// buffer.
    fn handle(&mut self, header: &RequestHeader, payload: &[f32], origin: UniqueClientId) -> Reply {
        let sizes = |id: u64| self.open.get(&id).map(|s| (s.batch.len(), s.batch.action_size()));
        let request = match decode(header, payload, self.config.max_envs, sizes) {
            Ok(request) => request,
            Err((status, message)) => return Reply::Error(status, message),
        };
        let session = header.session;
        if !matches!(request, Decoded::Open { .. } | Decoded::Status) && self.open.get(&session).is_some_and(|s| s.owner != origin) {
            return Reply::Error(Status::UnknownSession, format!("session {session} belongs to another client"));
        }
        match request {
            Decoded::Open { num_envs, seed, autoreset, config } => self.open_session(num_envs, seed, autoreset, &config, origin),
            Decoded::Status => Reply::Status,
            Decoded::Close { session } => {
                self.open.remove(&session);
                Reply::Empty { session, num_envs: 0, observation_size: 0, action_size: 0 }
            }
            Decoded::Reset { session, seed, mask } => Reply::Observations { session, seed, mask },
            Decoded::Step { session } => Reply::Step { session },
        }
    }

    fn open_session(&mut self, num_envs: usize, seed: u64, autoreset: AutoReset, text: &str, origin: UniqueClientId) -> Reply {
        if self.open.len() >= self.config.max_sessions {
            return Reply::Error(
                Status::BadRequest,
                format!("the server has its maximum of {} sessions (--max-sessions)", self.config.max_sessions),
            );
        }
        let config = match EnvConfig::from_toml_str(text) {
            Ok(config) => config,
            Err(e) => return Reply::Error(Status::Rejected, e.to_string()),
        };
        let threads = (self.config.threads > 0).then_some(self.config.threads);
        // Fallible allocation throughout: a session this process cannot hold
        // is refused, and the other sessions go on.
        let session = Batch::new(config, num_envs, seed, threads, autoreset).and_then(|batch| {
            Ok(Session {
                terminated: try_filled("num_envs", num_envs, 0)?,
                truncated: try_filled("num_envs", num_envs, 0)?,
                infos: try_filled("num_envs", num_envs * INFO_FIELDS.len(), 0.0)?,
                batch,
                owner: origin,
            })
        });
        let session_data = match session {
            Ok(session) => session,
            Err(e) => return Reply::Error(Status::Rejected, e.to_string()),
        };
        let id = self.next;
        self.next += 1;
        let (observation_size, action_size) = (session_data.batch.observation_size(), session_data.batch.action_size());
        self.open.insert(id, session_data);
        Reply::Empty { session: id, num_envs, observation_size, action_size }
    }
}

fn response_header(header: &RequestHeader) -> ResponseHeader {
    ResponseHeader {
        version: PROTOCOL_VERSION,
        status: Status::Ok as u32,
        session: header.session,
        sequence: header.sequence,
        ..ResponseHeader::default()
    }
}

/// Sends a reply that carries no batch data: an error message or an empty
/// acknowledgement.
fn respond(request: &Request, header: &RequestHeader, reply: Reply) -> Result<(), ShmError> {
    let mut response_header = response_header(header);
    let text = match reply {
        Reply::Error(status, message) => {
            response_header.status = status as u32;
            response_header.text_bytes = message.len() as u32;
            pack_text(&message)
        }
        Reply::Empty { session, num_envs, observation_size, action_size } => {
            response_header.session = session;
            response_header.num_envs = num_envs as u32;
            response_header.observation_size = observation_size as u32;
            response_header.action_size = action_size as u32;
            Vec::new()
        }
        _ => return Err(ShmError::Ipc("a batch reply needs its session".to_owned())),
    };
    let mut response = request.loan_slice(text.len()).map_err(respond_error)?;
    *response.user_header_mut() = response_header;
    response.payload_mut().copy_from_slice(&text);
    response.send().map_err(respond_error)
}

fn panic_message(panic: &Box<dyn std::any::Any + Send>) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".to_owned())
}
