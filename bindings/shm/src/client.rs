//! The client side: sends requests and waits for their responses, noticing a
//! dead server within one wait slice.

use std::time::{Duration, Instant};

use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::Client as ClientPort;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::response::Response;

use crate::ShmError;
use crate::protocol::{
    Ipc, PROTOCOL_VERSION, Request, RequestHeader, ResponseHeader, Rpc, ServiceNames, create_node, open_events, open_rpc,
};

/// A request in flight.
pub type Pending = PendingResponse<Ipc, [f32], RequestHeader, [f32], ResponseHeader>;
/// A received response (a read-only view of shared memory).
pub type Reply = Response<Ipc, [f32], ResponseHeader>;

/// Longest a wait blocks before checking the server's liveness: a dead server
/// is noticed within about this long.
pub const WAIT_SLICE: Duration = Duration::from_millis(50);

/// A connection to a server.
pub struct Client {
    service: String,
    rpc: Rpc,
    port: ClientPort<Ipc, [f32], RequestHeader, [f32], ResponseHeader>,
    requests: Notifier<Ipc>,
    responses: Listener<Ipc>,
    sequence: u64,
    node: Node<Ipc>,
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client").field("service", &self.service).finish()
    }
}

impl Client {
    /// Connects to the server of `service`, waiting up to `timeout` for one.
    pub fn connect(service: &str, timeout: Duration) -> Result<Self, ShmError> {
        let node = create_node("cranegym-client", SignalHandlingMode::Disabled)?;
        let names = ServiceNames::new(service)?;
        let rpc = open_rpc(&node, &names)?;
        let port = rpc
            .client_builder()
            .initial_max_slice_len(4096)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| ShmError::Setup(format!("cannot create a client port on {service:?}: {e:?}")))?;
        let requests = open_events(&node, &names.requests)?
            .notifier_builder()
            .create()
            .map_err(|e| ShmError::Setup(format!("cannot create the request notifier: {e:?}")))?;
        let responses = open_events(&node, &names.responses)?
            .listener_builder()
            .create()
            .map_err(|e| ShmError::Setup(format!("cannot create the response listener: {e:?}")))?;
        let client = Self { service: service.to_owned(), rpc, port, requests, responses, sequence: 0, node };
        let start = Instant::now();
        while client.rpc.dynamic_config().number_of_servers() == 0 || client.server_dead() {
            if start.elapsed() >= timeout {
                return Err(ShmError::NoServer(service.to_owned()));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(client)
    }

    /// The service name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// Sends a request (its `version` and `sequence` are filled in) and wakes
    /// the server.
    pub fn send(&mut self, mut header: RequestHeader, payload: &[f32]) -> Result<Pending, ShmError> {
        self.sequence += 1;
        header.version = if header.version == 0 { PROTOCOL_VERSION } else { header.version };
        header.sequence = self.sequence;
        let mut request = self.port.loan_slice_uninit(payload.len()).map_err(|e| ShmError::Ipc(format!("loan: {e:?}")))?;
        *request.user_header_mut() = header;
        let pending = request.write_from_slice(payload).send().map_err(|e| ShmError::Ipc(format!("send: {e:?}")))?;
        if pending.number_of_server_connections() == 0 {
            return Err(ShmError::NoServer(self.service.clone()));
        }
        self.requests.notify().map_err(|e| ShmError::Ipc(format!("notify: {e:?}")))?;
        Ok(pending)
    }

    /// Encodes and sends a request.
    pub fn request(&mut self, request: &Request<'_>) -> Result<Pending, ShmError> {
        let (header, payload) = request.encode();
        self.send(header, &payload)
    }

    /// Waits up to `wait` (busy-polling the first `spin`) for the response to
    /// `pending`; `Ok(None)` if none came in that time and the server lives.
    pub fn wait(&self, pending: &Pending, wait: Duration, spin: Duration) -> Result<Option<Reply>, ShmError> {
        let start = Instant::now();
        let receive = || pending.receive().map_err(|e| ShmError::Ipc(format!("receive: {e:?}")));
        while start.elapsed() < spin {
            if let Some(reply) = receive()? {
                return self.consumed(reply);
            }
            // As the server's spin: let the server have the core if it needs it.
            std::thread::yield_now();
        }
        loop {
            if let Some(reply) = receive()? {
                return self.consumed(reply);
            }
            let left = wait.saturating_sub(start.elapsed());
            if left.is_zero() {
                return Ok(None);
            }
            let woken = match self.responses.timed_wait(|_| {}, left.min(WAIT_SLICE)) {
                Ok(woken) => woken,
                // A signal (Ctrl-C) cut the wait short: return, so that the
                // caller can handle it, and wait again if it wants to.
                Err(ListenerWaitError::InterruptSignal) => return Ok(None),
                Err(e) => return Err(ShmError::Ipc(format!("wait: {e:?}"))),
            };
            if woken == 0 {
                // A quiet slice: the response may still have slipped in
                // unannounced; if not, is the server alive?
                if let Some(reply) = receive()? {
                    return self.consumed(reply);
                }
                if self.server_dead() {
                    return Err(ShmError::ServerDied(self.service.clone()));
                }
            }
        }
    }

    /// Drops the notifications that announced `reply` (and other clients'
    /// responses), so the next wait blocks.
    fn consumed(&self, reply: Reply) -> Result<Option<Reply>, ShmError> {
        self.responses.try_wait(|_| {}).map_err(|e| ShmError::Ipc(format!("wait: {e:?}")))?;
        Ok(Some(reply))
    }

    /// Sends and waits, up to `timeout`.
    pub fn call(&mut self, header: RequestHeader, payload: &[f32], timeout: Duration) -> Result<Reply, ShmError> {
        let pending = self.send(header, payload)?;
        self.wait(&pending, timeout, Duration::ZERO)?.ok_or_else(|| ShmError::Timeout(self.service.clone(), timeout))
    }

    /// Whether the server's node is dead (its stale resources are removed on
    /// the way, so that a restarted server can take over).
    pub fn server_dead(&self) -> bool {
        let mut ids = Vec::new();
        self.rpc.dynamic_config().list_servers(|server| {
            ids.push(server.node_id);
            CallbackProgression::Continue
        });
        let mut dead = false;
        for id in ids {
            match Node::<Ipc>::state_of(self.node.config(), id) {
                Ok(Some(NodeState::Dead(view))) => {
                    dead = true;
                    let _ = view.try_remove_stale_resources();
                }
                Ok(None) => dead = true,
                _ => {}
            }
        }
        dead
    }
}
