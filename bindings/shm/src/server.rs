//! The environment server: sessions of env batches for any number of
//! clients, served over iceoryx2 shared memory.
//!
//! One thread receives requests and answers them in arrival order, so no
//! client starves another; each session's batch steps on `threads` threads.
//! The server blocks in a WaitSet on the request event and a housekeeping
//! interval (never busy-polls, unless `spin_us` asks for a short spin before
//! blocking). On each housekeeping tick it removes the stale resources of
//! dead nodes and frees the sessions whose client is gone.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use cranegym_env::batch::{AutoReset, Batch, INFO_FIELDS, StepOutput};
use cranegym_env::config::EnvConfig;
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::identifiers::UniqueClientId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server as ServerPort;
use iceoryx2::prelude::*;
use serde::{Deserialize, Serialize};

use crate::ShmError;
use crate::protocol::{
    Ipc, PROTOCOL_VERSION, RequestHeader, ResponseHeader, Rpc, ServiceNames, Status, command, create_node, flag, open_events,
    open_rpc, pack_text, split_f64, step_response_len, unpack_text,
};

/// Server settings (`configs/server.toml`, overridable by flags).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerConfig {
    /// Service name clients connect to (ASCII). Default `"cranegym"`.
    pub service: String,
    /// Threads stepping each session's batch; 0 means all cores. Default `0`.
    pub threads: usize,
    /// Most sessions open at once. Default `64`.
    pub max_sessions: usize,
    /// Most envs in one session. Default `65536`.
    pub max_envs: usize,
    /// Busy-poll this long for the next request before blocking [µs].
    /// Default `0` (always block: on 2 cores a spinning server steals the
    /// trainer's core).
    pub spin_us: u64,
    /// Interval of dead-client cleanup [ms]. Default `250`.
    pub housekeeping_ms: u64,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self { service: "cranegym".to_owned(), threads: 0, max_sessions: 64, max_envs: 65536, spin_us: 0, housekeeping_ms: 250 }
    }
}

impl ServerConfig {
    /// Parses a TOML document, rejecting unknown keys.
    pub fn from_toml_str(text: &str) -> Result<Self, ShmError> {
        toml::from_str(text).map_err(|e| ShmError::Setup(format!("invalid server config: {e}")))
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
    Observations { session: u64 },
    Step { session: u64 },
    Status,
    Error(Status, String),
}

impl Server {
    /// Creates the services and the server port. A server whose previous
    /// instance was killed reclaims its stale resources here.
    pub fn new(config: ServerConfig) -> Result<Self, ShmError> {
        let node = create_node("cranegym-server")?;
        let names = ServiceNames::new(&config.service)?;
        let rpc = open_rpc(&node, &names)?;
        let port = rpc
            .server_builder()
            .initial_max_slice_len(4096)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| ShmError::Setup(format!("cannot create the server port (is another server running on {:?}?): {e:?}", config.service)))?;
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
        while !stop() {
            sessions.serve_pending(ports)?;
            // Busy-poll for `spin` after the last request before blocking:
            // a client stepping in a loop sends its next request soon.
            let mut until = Instant::now() + spin;
            while Instant::now() < until {
                if sessions.serve_pending(ports)? > 0 {
                    until = Instant::now() + spin;
                } else {
                    std::hint::spin_loop();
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
    /// Answers every pending request; returns how many.
    fn serve_pending(&mut self, ports: &Ports) -> Result<usize, ShmError> {
        let mut served = 0;
        while let Some(request) = ports.port.receive().map_err(|e| ShmError::Ipc(format!("receive: {e:?}")))? {
            // A failed answer (its client died in between, or its response
            // could not be loaned) costs that request only, never the server.
            if let Err(e) = self.answer(ports, &request) {
                eprintln!("cranegym-server: request {} of session {}: {e}", request.user_header().sequence, request.user_header().session);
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
        let reply = if header.version != PROTOCOL_VERSION {
            Reply::Error(
                Status::VersionMismatch,
                format!("protocol version mismatch: server speaks {PROTOCOL_VERSION}, request has {}", header.version),
            )
        } else {
            self.handle(&header, request.payload(), request.origin())
        };
        let mut response_header = ResponseHeader {
            version: PROTOCOL_VERSION,
            status: Status::Ok as u32,
            session: header.session,
            sequence: header.sequence,
            ..ResponseHeader::default()
        };
        match reply {
            Reply::Error(status, message) => {
                let text = pack_text(&message);
                response_header.status = status as u32;
                response_header.text_bytes = message.len() as u32;
                let mut response = request.loan_slice(text.len()).map_err(respond_error)?;
                *response.user_header_mut() = response_header;
                response.payload_mut().copy_from_slice(&text);
                response.send().map_err(respond_error)?;
            }
            Reply::Status => {
                response_header.sessions = self.open.len() as u32;
                response_header.clients = ports.rpc.dynamic_config().number_of_clients() as u32;
                let mut response = request.loan_slice(0).map_err(respond_error)?;
                *response.user_header_mut() = response_header;
                response.send().map_err(respond_error)?;
            }
            Reply::Empty { session, num_envs, observation_size, action_size } => {
                response_header.session = session;
                response_header.num_envs = num_envs as u32;
                response_header.observation_size = observation_size as u32;
                response_header.action_size = action_size as u32;
                let mut response = request.loan_slice(0).map_err(respond_error)?;
                *response.user_header_mut() = response_header;
                response.send().map_err(respond_error)?;
            }
            Reply::Observations { session } => {
                let s = self.open.get_mut(&session).ok_or_else(|| ShmError::Ipc("session vanished".into()))?;
                let (n, d) = s.describe(&mut response_header);
                let mut response = request.loan_slice(n * d).map_err(respond_error)?;
                *response.user_header_mut() = response_header;
                let mask = mask_of(&header, request.payload(), n);
                let seed = (header.flags & flag::HAS_SEED != 0).then_some(header.seed);
                s.batch.reset(seed, mask.as_deref(), response.payload_mut()).map_err(|e| ShmError::Ipc(e.to_string()))?;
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
        }
        Ok(())
    }

    /// Validates a request and performs what needs no response buffer.
    fn handle(&mut self, header: &RequestHeader, payload: &[f32], origin: UniqueClientId) -> Reply {
        match header.command {
            command::OPEN => self.open_session(header, payload, origin),
            command::STATUS => Reply::Status,
            command::RESET | command::STEP | command::CLOSE => {
                let Some(session) = self.open.get(&header.session) else {
                    return Reply::Error(Status::UnknownSession, format!("no session {} on this server (closed, freed, or never opened)", header.session));
                };
                if session.owner != origin {
                    return Reply::Error(Status::UnknownSession, format!("session {} belongs to another client", header.session));
                }
                let (n, k) = (session.batch.len(), session.batch.action_size());
                match header.command {
                    command::CLOSE => {
                        self.open.remove(&header.session);
                        Reply::Empty { session: header.session, num_envs: 0, observation_size: 0, action_size: 0 }
                    }
                    command::RESET => {
                        let expected = if header.flags & flag::HAS_MASK != 0 { n } else { 0 };
                        if payload.len() != expected {
                            return Reply::Error(Status::BadRequest, format!("reset payload: expected {expected} words, got {}", payload.len()));
                        }
                        Reply::Observations { session: header.session }
                    }
                    _ => {
                        if payload.len() != n * k {
                            return Reply::Error(Status::BadRequest, format!("step payload: expected {n} x {k} actions, got {} words", payload.len()));
                        }
                        if let Some(i) = payload.iter().position(|a| !a.is_finite()) {
                            return Reply::Error(Status::Rejected, format!("non-finite value in `actions` at index {i}: {}", payload[i]));
                        }
                        Reply::Step { session: header.session }
                    }
                }
            }
            other => Reply::Error(Status::BadRequest, format!("unknown command {other}")),
        }
    }

    fn open_session(&mut self, header: &RequestHeader, payload: &[f32], origin: UniqueClientId) -> Reply {
        if self.open.len() >= self.config.max_sessions {
            return Reply::Error(Status::BadRequest, format!("the server has its maximum of {} sessions", self.config.max_sessions));
        }
        let num_envs = header.num_envs as usize;
        if num_envs == 0 || num_envs > self.config.max_envs {
            return Reply::Error(Status::BadRequest, format!("num_envs: expected 1 to {}, got {num_envs}", self.config.max_envs));
        }
        let Some(text) = unpack_text(payload, header.text_bytes as usize) else {
            return Reply::Error(Status::BadRequest, "open payload: the config is not UTF-8 text of the stated length".to_owned());
        };
        let autoreset = match (header.flags >> flag::AUTORESET_SHIFT) & 0xff {
            0 => AutoReset::NextStep,
            1 => AutoReset::SameStep,
            2 => AutoReset::Disabled,
            other => return Reply::Error(Status::BadRequest, format!("unknown autoreset mode {other}")),
        };
        let config = match EnvConfig::from_toml_str(&text) {
            Ok(config) => config,
            Err(e) => return Reply::Error(Status::Rejected, e.to_string()),
        };
        let threads = (self.config.threads > 0).then_some(self.config.threads);
        let batch = match Batch::new(config, num_envs, header.seed, threads, autoreset) {
            Ok(batch) => batch,
            Err(e) => return Reply::Error(Status::Rejected, e.to_string()),
        };
        let session = self.next;
        self.next += 1;
        let (observation_size, action_size) = (batch.observation_size(), batch.action_size());
        self.open.insert(
            session,
            Session {
                batch,
                owner: origin,
                terminated: vec![0; num_envs],
                truncated: vec![0; num_envs],
                infos: vec![0.0; num_envs * INFO_FIELDS.len()],
            },
        );
        Reply::Empty { session, num_envs, observation_size, action_size }
    }
}

fn mask_of(header: &RequestHeader, payload: &[f32], n: usize) -> Option<Vec<bool>> {
    (header.flags & flag::HAS_MASK != 0 && payload.len() == n).then(|| payload.iter().map(|v| *v != 0.0).collect())
}
