//! The client of the shared-memory server (`cranegym-shm`) as a batch with
//! the same buffers and semantics as the in-process [`crate::Batch`].

use std::time::Duration;

use cranegym_env::{INFO_FIELDS, StepOutput};
use cranegym_shm::client::{Pending, Reply, WAIT_SLICE};
use cranegym_shm::protocol::{RequestHeader, ResponseHeader, Status, command, flag, join_f64, pack_text, step_response_len, unpack_text};
use cranegym_shm::server::{MAX_SESSIONS, MAX_SPIN_US};
use cranegym_shm::{Client, Server, ServerConfig, ShmError};
use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArray1, PyReadwriteArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use cranegym_env::limits::{MAX_ENVS, MAX_THREADS};

use crate::convert::{self, Seeds, count, seeds, slice, slice_mut, step_output};
use crate::errors::{Result, ShapeError, StateError, exclusive, guard};

/// A timeout in seconds as a `Duration`: `Duration::from_secs_f64` panics on
/// values it cannot hold (1e20 s), so this checks first and names the
/// argument.
fn duration(name: &str, seconds: f64) -> Result<Duration> {
    Duration::try_from_secs_f64(seconds)
        .ok()
        .filter(|d| !d.is_zero())
        .ok_or_else(|| cranegym_env::CraneError::invalid(name, seconds, "a finite time > 0 s (at most about 1.8e19 s)").into())
}

/// A session on a server: a batch of envs served from another process.
#[pyclass(module = "cranegym._native")]
pub struct RemoteBatch {
    client: Option<Client>,
    session: u64,
    num_envs: usize,
    observation_size: usize,
    action_size: usize,
    timeout: Duration,
    spin: Duration,
    config_toml: String,
    dt: f64,
}

impl RemoteBatch {
    fn client(&mut self) -> Result<&mut Client> {
        self.client.as_mut().ok_or_else(|| StateError::new_err("the remote environment is closed").into())
    }

    /// Sends a request and waits for its response in slices, checking for
    /// Ctrl-C between them; `read` consumes the payload.
    fn call<T>(
        &mut self,
        py: Python<'_>,
        header: RequestHeader,
        payload: &[f32],
        read: impl FnOnce(&ResponseHeader, &[f32]) -> Result<T>,
    ) -> Result<T> {
        let (timeout, spin) = (self.timeout, self.spin);
        let client = self.client()?;
        let mut pending: Pending = client.send(header, payload)?;
        let start = std::time::Instant::now();
        let client: &Client = client;
        let mut first = true;
        loop {
            let slice_spin = if first { spin } else { Duration::ZERO };
            first = false;
            let (back, reply): (Pending, std::result::Result<Option<Reply>, ShmError>) = py.detach(move || {
                let reply = client.wait(&pending, WAIT_SLICE, slice_spin);
                (pending, reply)
            });
            pending = back;
            if let Some(reply) = reply? {
                let h = *reply.user_header();
                if h.status != Status::Ok as u32 {
                    let message = unpack_text(reply.payload(), h.text_bytes as usize).unwrap_or_default();
                    return Err(ShmError::Rejected { status: Status::from_code(h.status).unwrap_or(Status::BadRequest), message }.into());
                }
                return read(&h, reply.payload());
            }
            py.check_signals()?;
            if start.elapsed() > timeout {
                return Err(ShmError::Timeout(client.service().to_owned(), timeout).into());
            }
        }
    }
}

#[pymethods]
impl RemoteBatch {
    #[new]
    #[pyo3(signature = (service = "cranegym", config = "polar_crane", num_envs = None, seed = None, autoreset = "same_step", overrides = None, timeout = 5.0, spin_us = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        service: &str,
        config: &str,
        num_envs: Option<&Bound<'_, PyAny>>,
        seed: Option<&Bound<'_, PyAny>>,
        autoreset: &str,
        overrides: Option<&Bound<'_, PyDict>>,
        timeout: f64,
        spin_us: Option<&Bound<'_, PyAny>>,
    ) -> Result<Self> {
        let num_envs = num_envs.map_or(Ok(1), |n| count(n, "num_envs", 1, MAX_ENVS))?;
        let seed = seed.map_or(Ok(0), |s| convert::seed(s, "seed", num_envs - 1))?;
        let spin_us = spin_us.map_or(Ok(50), |s| count(s, "spin_us", 0, MAX_SPIN_US))? as u64;
        let loaded = crate::load(config, overrides)?;
        let mode = match crate::autoreset_mode(autoreset)? {
            cranegym_env::AutoReset::NextStep => 0,
            cranegym_env::AutoReset::SameStep => 1,
            cranegym_env::AutoReset::Disabled => 2,
        };
        let timeout = duration("timeout", timeout)?;
        let text = loaded.to_toml_string();
        let client = py.detach(|| Client::connect(service, timeout))?;
        let mut batch = Self {
            client: Some(client),
            session: 0,
            num_envs,
            observation_size: 0,
            action_size: 0,
            timeout,
            spin: Duration::from_micros(spin_us),
            config_toml: text.clone(),
            dt: loaded.sim.dt,
        };
        let header = RequestHeader {
            command: command::OPEN,
            num_envs: num_envs as u32,
            seed,
            text_bytes: text.len() as u32,
            flags: mode << flag::AUTORESET_SHIFT,
            ..RequestHeader::default()
        };
        let (session, d, k) =
            batch.call(py, header, &pack_text(&text), |h, _| Ok((h.session, h.observation_size as usize, h.action_size as usize)))?;
        batch.session = session;
        batch.observation_size = d;
        batch.action_size = k;
        Ok(batch)
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// Length of one observation.
    #[getter]
    fn observation_size(&self) -> usize {
        self.observation_size
    }

    /// Length of one action.
    #[getter]
    fn action_size(&self) -> usize {
        self.action_size
    }

    /// The configuration as TOML text.
    #[getter]
    fn config_toml(&self) -> String {
        self.config_toml.clone()
    }

    /// Control period [s].
    #[getter]
    fn dt(&self) -> f64 {
        self.dt
    }

    /// Whether `close` was called.
    #[getter]
    fn closed(&self) -> bool {
        self.client.is_none()
    }

    /// The session id on the server.
    #[getter]
    fn session(&self) -> u64 {
        self.session
    }

    /// As `Batch.reset`.
    #[pyo3(signature = (observations, seed = None, mask = None))]
    fn reset(
        slf: &Bound<'_, Self>,
        py: Python<'_>,
        mut observations: PyReadwriteArray2<'_, f32>,
        seed: Option<&Bound<'_, PyAny>>,
        mask: Option<PyReadonlyArray1<'_, bool>>,
    ) -> Result<()> {
        let mut this = exclusive(slf, "remote environment")?;
        let n = this.num_envs;
        let mask = mask.as_ref().map(|m| slice("mask", m)).transpose()?;
        let obs = slice_mut("observations", &mut observations)?;
        match seeds(seed, n)? {
            Seeds::Stream => this.reset_masked(py, obs, None, mask),
            Seeds::Base(seed) => this.reset_masked(py, obs, Some((seed, 0)), mask),
            // One request per seeded env, each giving exactly its seed.
            Seeds::Each(each) => {
                let selected = |i: usize| mask.is_none_or(|m| m[i]);
                let stream: Vec<bool> = (0..n).map(|i| selected(i) && each[i].is_none()).collect();
                if stream.contains(&true) {
                    this.reset_masked(py, obs, None, Some(&stream))?;
                }
                for (i, s) in each.iter().enumerate() {
                    if let (Some(s), true) = (s, selected(i)) {
                        let only: Vec<bool> = (0..n).map(|j| j == i).collect();
                        this.reset_masked(py, obs, Some((*s, flag::EXACT_SEED)), Some(&only))?;
                    }
                }
                Ok(())
            }
        }
    }

    /// As `Batch.step`.
    #[allow(clippy::too_many_arguments)]
    fn step(
        slf: &Bound<'_, Self>,
        py: Python<'_>,
        actions: PyReadonlyArray2<'_, f32>,
        observations: PyReadwriteArray2<'_, f32>,
        rewards: PyReadwriteArray1<'_, f32>,
        terminated: PyReadwriteArray1<'_, u8>,
        truncated: PyReadwriteArray1<'_, u8>,
        final_observations: PyReadwriteArray2<'_, f32>,
        infos: PyReadwriteArray2<'_, f64>,
    ) -> Result<()> {
        exclusive(slf, "remote environment")?.step_into(
            py,
            actions,
            observations,
            rewards,
            terminated,
            truncated,
            final_observations,
            infos,
        )
    }

    /// Closes the session on the server (it frees the envs) and disconnects.
    fn close(slf: &Bound<'_, Self>, py: Python<'_>) -> Result<()> {
        exclusive(slf, "remote environment")?.close_session(py)
    }

    fn __repr__(&self) -> String {
        format!("RemoteBatch(session={}, num_envs={}, closed={})", self.session, self.num_envs, self.client.is_none())
    }
}

impl RemoteBatch {
    /// Resets the envs where `mask` is true (all without one); `seed` is
    /// `(seed, extra flags)`.
    fn reset_masked(&mut self, py: Python<'_>, obs: &mut [f32], seed: Option<(u64, u32)>, mask: Option<&[bool]>) -> Result<()> {
        let n = self.num_envs;
        expect("observations", obs.len(), n * self.observation_size)?;
        let mask_words: Option<Vec<f32>> = match mask {
            Some(m) => {
                expect("mask", m.len(), n)?;
                Some(m.iter().map(|b| f32::from(u8::from(*b))).collect())
            }
            None => None,
        };
        let mut flags = 0;
        if let Some((_, extra)) = seed {
            flags |= flag::HAS_SEED | extra;
        }
        if mask_words.is_some() {
            flags |= flag::HAS_MASK;
        }
        let header = RequestHeader {
            command: command::RESET,
            session: self.session,
            num_envs: n as u32,
            flags,
            seed: seed.map_or(0, |(s, _)| s),
            ..RequestHeader::default()
        };
        let mask_ref = mask_words.as_deref();
        self.call(py, header, mask_ref.unwrap_or(&[]), |_, payload| {
            expect("reset response", payload.len(), obs.len())?;
            match mask_ref {
                // Only the masked rows were reset; keep the others.
                Some(mask) => {
                    let d = obs.len() / n;
                    for (i, m) in mask.iter().enumerate() {
                        if *m != 0.0 {
                            obs[i * d..(i + 1) * d].copy_from_slice(&payload[i * d..(i + 1) * d]);
                        }
                    }
                }
                None => obs.copy_from_slice(payload),
            }
            Ok(())
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn step_into(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray2<'_, f32>,
        mut observations: PyReadwriteArray2<'_, f32>,
        mut rewards: PyReadwriteArray1<'_, f32>,
        mut terminated: PyReadwriteArray1<'_, u8>,
        mut truncated: PyReadwriteArray1<'_, u8>,
        mut final_observations: PyReadwriteArray2<'_, f32>,
        mut infos: PyReadwriteArray2<'_, f64>,
    ) -> Result<()> {
        let (n, d) = (self.num_envs, self.observation_size);
        let actions = slice("actions", &actions)?;
        expect("actions", actions.len(), n * self.action_size)?;
        if let Some(index) = actions.iter().position(|a| !a.is_finite()) {
            return Err(cranegym_env::CraneError::NonFinite { what: "actions", index, value: f64::from(actions[index]) }.into());
        }
        let out = step_output(&mut observations, &mut rewards, &mut terminated, &mut truncated, &mut final_observations, &mut infos)?;
        let StepOutput { observations: obs, rewards, terminated, truncated, final_observations: final_obs, infos } = out;
        for (what, len, want) in [
            ("observations", obs.len(), n * d),
            ("final_observations", final_obs.len(), n * d),
            ("rewards", rewards.len(), n),
            ("terminated", terminated.len(), n),
            ("truncated", truncated.len(), n),
            ("infos", infos.len(), n * INFO_FIELDS.len()),
        ] {
            expect(what, len, want)?;
        }
        let header = RequestHeader { command: command::STEP, session: self.session, num_envs: n as u32, ..RequestHeader::default() };
        self.call(py, header, actions, |_, payload| {
            expect("step response", payload.len(), step_response_len(n, d))?;
            let (o, rest) = payload.split_at(n * d);
            let (r, rest) = rest.split_at(n);
            let (te, rest) = rest.split_at(n);
            let (tr, rest) = rest.split_at(n);
            let (fo, inf) = rest.split_at(n * d);
            obs.copy_from_slice(o);
            rewards.copy_from_slice(r);
            for i in 0..n {
                terminated[i] = u8::from(te[i] != 0.0);
                truncated[i] = u8::from(tr[i] != 0.0);
            }
            final_obs.copy_from_slice(fo);
            for (slot, words) in infos.iter_mut().zip(inf.chunks_exact(2)) {
                *slot = join_f64([words[0], words[1]]);
            }
            Ok(())
        })
    }

    fn close_session(&mut self, py: Python<'_>) -> Result<()> {
        if self.client.is_none() {
            return Ok(());
        }
        let header = RequestHeader { command: command::CLOSE, session: self.session, ..RequestHeader::default() };
        let result = self.call(py, header, &[], |_, _| Ok(()));
        self.client = None;
        // A dead server has nothing left to free.
        match result {
            Err(crate::errors::Error::Shm(ShmError::ServerDied(_) | ShmError::NoServer(_))) => Ok(()),
            other => other,
        }
    }
}

fn expect(what: &'static str, got: usize, expected: usize) -> Result<()> {
    if got == expected {
        Ok(())
    } else {
        Err(ShapeError::new_err(format!("wrong shape for `{what}`: expected {expected} elements, got {got}")).into())
    }
}

/// `(sessions, clients)` of the server on `service`.
#[pyfunction]
#[pyo3(signature = (service = "cranegym", timeout = 5.0))]
pub fn server_status(py: Python<'_>, service: &str, timeout: f64) -> Result<(u32, u32)> {
    let timeout = duration("timeout", timeout)?;
    let status = py.detach(|| -> std::result::Result<(u32, u32), ShmError> {
        let mut client = Client::connect(service, timeout)?;
        let reply = client.call(RequestHeader { command: command::STATUS, ..RequestHeader::default() }, &[], timeout)?;
        let h = reply.user_header();
        Ok((h.sessions, h.clients))
    })?;
    Ok(status)
}

/// Runs a server in this process until Ctrl-C (checked every 100 ms);
/// prints `ready` on stdout once clients can connect. Without `spin_us` the
/// server spins adaptively after each answer (see `ServerConfig`); with it,
/// it always spins that long (0: always blocks).
#[pyfunction]
#[pyo3(signature = (service = "cranegym", threads = None, max_sessions = None, max_envs = None, spin_us = None))]
pub fn serve(
    py: Python<'_>,
    service: &str,
    threads: Option<&Bound<'_, PyAny>>,
    max_sessions: Option<&Bound<'_, PyAny>>,
    max_envs: Option<&Bound<'_, PyAny>>,
    spin_us: Option<&Bound<'_, PyAny>>,
) -> Result<()> {
    let defaults = ServerConfig::default();
    let mut config = ServerConfig { service: service.to_owned(), ..ServerConfig::default() };
    config.threads = given_arg(threads).map_or(Ok(defaults.threads), |n| count(n, "threads", 0, MAX_THREADS))?;
    config.max_sessions = given_arg(max_sessions).map_or(Ok(defaults.max_sessions), |n| count(n, "max_sessions", 1, MAX_SESSIONS))?;
    config.max_envs = given_arg(max_envs).map_or(Ok(defaults.max_envs), |n| count(n, "max_envs", 1, MAX_ENVS))?;
    if let Some(spin) = given_arg(spin_us) {
        config.spin_us = count(spin, "spin_us", 0, MAX_SPIN_US)? as u64;
        config.adaptive_spin = false;
    }
    let mut server = py.detach(|| Server::new(config))?;
    py.import("builtins")?.call_method1("print", ("ready",))?;
    py.import("sys")?.getattr("stdout")?.call_method0("flush")?;
    loop {
        let server = &mut server;
        py.detach(move || {
            let until = std::time::Instant::now() + Duration::from_millis(100);
            guard(|| server.run(|| std::time::Instant::now() >= until))
        })?;
        py.check_signals()?;
    }
}

/// An optional argument that is neither absent nor `None`.
fn given_arg<'a, 'py>(obj: Option<&'a Bound<'py, PyAny>>) -> Option<&'a Bound<'py, PyAny>> {
    obj.filter(|o| !o.is_none())
}
