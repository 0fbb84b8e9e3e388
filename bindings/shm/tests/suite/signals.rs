//! The `cranegym-server` binary stops cleanly on SIGTERM and SIGINT: it
//! exits with status 0 and frees its iceoryx2 services, so that they are
//! gone from iceoryx2's service list. A killed server cannot free them; the
//! next server on the name takes it over.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use cranegym_shm::Client;
use cranegym_shm::protocol::{Ipc, Request, Status, ipc_config};
use iceoryx2::prelude::*;

/// Guards against a hang only; a clean stop takes milliseconds.
const HANG_GUARD: Duration = Duration::from_secs(20);

struct Running {
    child: Child,
    /// Drains the server's stderr (a closed pipe would fail its last line).
    log: Option<JoinHandle<Vec<String>>>,
}

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts the binary and returns once it answers a `STATUS` request.
fn start(service: &str) -> Running {
    let mut child = Command::new(env!("CARGO_BIN_EXE_cranegym-server"))
        .args(["--service", service, "--threads", "1"])
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn cranegym-server");
    let mut lines = BufReader::new(child.stderr.take().expect("stderr")).lines();
    // iceoryx2's own warnings (at the server's default level `warn`, e.g.
    // on looking up its config files) may come before the server's line.
    let mut before = Vec::new();
    loop {
        let line = lines.next().unwrap_or_else(|| panic!("no `serving` line; the server wrote {before:?}")).expect("text");
        if line.contains("serving") {
            break;
        }
        before.push(line);
    }
    let log = std::thread::spawn(move || lines.map_while(Result::ok).collect());
    let mut client = Client::connect(service, HANG_GUARD).expect("connect");
    let (header, payload) = Request::Status.encode();
    let reply = client.call(header, &payload, HANG_GUARD).expect("status");
    assert_eq!(reply.user_header().status, Status::Ok as u32);
    Running { child, log: Some(log) }
}

fn signal(server: &Running, name: &str) {
    let pid = server.child.id().to_string();
    let status = Command::new("kill").args(["-s", name, &pid]).status().expect("kill");
    assert!(status.success());
}

/// Waits for the exit; returns its status and the server's stderr.
fn exit_of(server: &mut Running) -> (ExitStatus, Vec<String>) {
    let start = Instant::now();
    loop {
        if let Some(status) = server.child.try_wait().expect("wait") {
            let log = server.log.take().expect("log").join().expect("log thread");
            return (status, log);
        }
        assert!(start.elapsed() < HANG_GUARD, "the server did not stop within {HANG_GUARD:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The services of `service` that iceoryx2 lists.
fn listed(service: &str) -> Vec<String> {
    let mut names = Vec::new();
    Ipc::list(&ipc_config(), |details| {
        let name = details.static_details.name().as_str().to_owned();
        if name.starts_with(&format!("{service}/")) {
            names.push(name);
        }
        CallbackProgression::Continue
    })
    .expect("list services");
    names.sort();
    names
}

fn unique(name: &str) -> String {
    format!("cranegym-test/signals-{name}/{}", std::process::id())
}

fn stops_cleanly_on(signal_name: &str) {
    let service = unique(signal_name);
    let mut server = start(&service);
    let expected: Vec<String> = ["requests", "responses", "rpc"].iter().map(|s| format!("{service}/{s}")).collect();
    assert_eq!(listed(&service), expected);
    signal(&server, signal_name);
    let (status, log) = exit_of(&mut server);
    assert_eq!(status.code(), Some(0), "{status:?}; stderr: {log:?}");
    assert_eq!(log, ["cranegym-server: stopped"]);
    assert_eq!(listed(&service), Vec::<String>::new(), "the services must be freed");
    // The name is free for a new server, which serves.
    let mut again = start(&service);
    signal(&again, signal_name);
    assert_eq!(exit_of(&mut again).0.code(), Some(0));
}

#[test]
fn sigterm_stops_the_server_and_frees_its_services() {
    stops_cleanly_on("TERM");
}

#[test]
fn sigint_stops_the_server_and_frees_its_services() {
    stops_cleanly_on("INT");
}

#[test]
fn the_next_server_takes_over_the_name_of_a_killed_one() {
    let service = unique("KILL");
    let mut server = start(&service);
    signal(&server, "KILL");
    assert!(exit_of(&mut server).0.code().is_none(), "killed by a signal");
    // Whether the dead node's services are still listed now depends on
    // whether another iceoryx2 node (the other tests' servers run at the
    // same time) has already cleaned up after it; either way the name must
    // serve again, and a clean stop must leave nothing behind.
    let mut next = start(&service);
    signal(&next, "TERM");
    assert_eq!(exit_of(&mut next).0.code(), Some(0));
    assert_eq!(listed(&service), Vec::<String>::new());
}
