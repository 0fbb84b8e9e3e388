//! Batch snapshots: a restored batch continues bit for bit; bytes that are
//! not a snapshot of a batch of the restoring config are refused by name.

use crate::batch::StepChecked;
use cranegym_env::physics::{ALPHA, BETA};
use cranegym_env::{AutoReset, Batch, CraneError, EnvConfig, EnvState, StepBuffers, ValidConfig, sample_episode, step as step_env};
use rand::SeedableRng;
use rand_pcg::Pcg64;

/// Residual actions (an embedded operator with plans and shaper filters),
/// observation noise (the RNG stream moves every observation), a delay line,
/// force drives, gusts and pushes (their streams and processes), an
/// anemometer (its stream, delay line and running mean), the error filter,
/// and short
/// episodes so that a few hundred steps cross several autoresets.
fn stateful_config() -> ValidConfig {
    let overrides = r#"
        [task]
        time_limit = 6.0
        action_mode = "residual"
        observation_noise = 0.01
        action_delay = 2
        residual = { shaper = "zvd", scale = 0.5 }
        anemometer = { enabled = true, noise = 0.3, delay = 3, averaging_time = 4.0 }
        error_filter = { enabled = true, time_constant = 2.0 }
        [disturbance.wind]
        mean_speed = { uniform = [4.0, 12.0] }
        spectrum = "kaimal"
        length_scale = 150.0
        [disturbance.push]
        rate = 1.0
    "#;
    EnvConfig::load("polar_crane", Some(overrides.parse().expect("toml"))).expect("config")
}

/// Everything one step of a batch writes, floats as bits so that NaN
/// compares equal to itself.
#[derive(Debug, PartialEq)]
struct Outputs {
    observations: Vec<u32>,
    rewards: Vec<u32>,
    terminated: Vec<u8>,
    truncated: Vec<u8>,
    final_observations: Vec<u32>,
    infos: Vec<u64>,
}

impl Outputs {
    fn ended(&self) -> usize {
        self.terminated.iter().zip(&self.truncated).filter(|(a, b)| **a + **b > 0).count()
    }
}

/// Steps `batch` once with action set `k`, from zeroed buffers.
fn step(batch: &mut Batch, k: usize) -> Outputs {
    let (n, d) = (batch.len(), batch.observation_size());
    let actions: Vec<f32> = (0..n * batch.action_size()).map(|j| (((j * 7919 + k * 104_729) % 1000) as f32 / 1000.0 - 0.5) * 0.6).collect();
    let mut out = StepBuffers::new(n, d);
    batch.step_checked(&actions, out.output()).expect("step");
    let StepBuffers { observations, rewards, terminated, truncated, final_observations, infos } = out;
    Outputs {
        observations: observations.iter().map(|v| v.to_bits()).collect(),
        rewards: rewards.iter().map(|v| v.to_bits()).collect(),
        terminated,
        truncated,
        final_observations: final_observations.iter().map(|v| v.to_bits()).collect(),
        infos: infos.iter().map(|v| v.to_bits()).collect(),
    }
}

/// 70 envs on two threads, stepped until a step ends an episode (so that,
/// under next-step autoreset, some envs are due for a reset) and then `more`
/// steps; returns the batch and the steps taken.
fn mid_episode(mode: AutoReset, more: usize) -> (Batch, usize) {
    let mut batch = Batch::new(stateful_config(), 70, 11, Some(2), mode).expect("batch");
    let mut k = 0;
    while step(&mut batch, k).ended() == 0 {
        k += 1;
    }
    for _ in 0..more {
        k += 1;
        step(&mut batch, k);
    }
    (batch, k + 1)
}

#[test]
fn a_restored_batch_continues_bit_for_bit_through_autoresets() {
    for (mode, more) in [(AutoReset::NextStep, 0), (AutoReset::NextStep, 7), (AutoReset::SameStep, 3)] {
        let (mut original, k) = mid_episode(mode, more);
        let snapshot = original.snapshot().expect("snapshot");
        // On one thread: the outputs depend on no thread count.
        let mut restored = Batch::restore(stateful_config(), Some(1), mode, &snapshot).expect("restore");
        assert_eq!(restored.len(), original.len());
        assert_eq!(restored.snapshot().expect("snapshot"), snapshot, "{mode:?}: a restored batch's snapshot is the snapshot");
        let mut ended = 0;
        for j in k..k + 300 {
            let expected = step(&mut original, j);
            assert_eq!(step(&mut restored, j), expected, "{mode:?}: step {j} differs");
            ended += expected.ended();
        }
        // Every env's 60-step episode ended at least four times.
        assert!(ended >= 4 * original.len(), "{mode:?}: only {ended} episodes ended");
    }
}

#[test]
fn a_restored_batch_keeps_the_ended_flags() {
    // Without autoreset an ended env must be reset; the restored batch knows
    // which, and refuses the same step the original refuses.
    let (mut original, k) = mid_episode(AutoReset::Disabled, 0);
    let snapshot = original.snapshot().expect("snapshot");
    let mut restored = Batch::restore(stateful_config(), None, AutoReset::Disabled, &snapshot).expect("restore");
    let actions = vec![0.0f32; original.len() * original.action_size()];
    for batch in [&mut original, &mut restored] {
        let (n, d) = (batch.len(), batch.observation_size());
        let mut out = StepBuffers::new(n, d);
        let error = batch.step_checked(&actions, out.output()).expect_err("an ended env");
        assert!(matches!(&error, CraneError::State(m) if m.contains("has ended")), "{error}");
    }
    let first = |batch: &mut Batch| {
        let mut obs = vec![0.0f32; batch.len() * batch.observation_size()];
        batch.reset(None, None, &mut obs).expect("reset");
        obs.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    };
    assert_eq!(first(&mut restored), first(&mut original), "the next episodes' first observations");
    for j in k..k + 50 {
        assert_eq!(step(&mut restored, j), step(&mut original, j), "step {j}");
    }
}

/// A step reuses the swing's trigonometry that the step before computed,
/// for the same angles only: a state whose angles a caller changed steps
/// exactly as its serialised copy, which remembers nothing. With rigging the
/// payload's angles count too: an edit of them alone changes the step.
#[test]
fn an_edited_state_steps_as_its_serialised_copy() {
    let plain = EnvConfig::load("polar_crane_kinematic", None).expect("config").into_inner();
    let hook_option = "crane.hook_mass = 1.0e4\ncrane.rigging_length = 4.0".parse().expect("toml");
    let hook = EnvConfig::load("polar_crane_kinematic", Some(hook_option)).expect("hook config").into_inner();
    let rope = |state: &mut EnvState| {
        state.crane.q[ALPHA] += 0.01;
        state.crane.q[BETA] -= 0.02;
    };
    let sling = |state: &mut EnvState| {
        let rigging = state.rigging.as_mut().expect("rigging");
        rigging.angles[0] += 0.01;
        rigging.angles[1] -= 0.02;
    };
    for (config, edit) in [(&plain, &rope as &dyn Fn(&mut EnvState)), (&hook, &rope), (&hook, &sling)] {
        let (episode, mut state) = sample_episode(config, &mut Pcg64::seed_from_u64(4));
        for _ in 0..20 {
            step_env(config, &episode, &mut state, &[0.6, -0.4]);
        }
        edit(&mut state);
        let bytes = postcard::to_allocvec(&state).expect("serialise");
        let mut copy: EnvState = postcard::from_bytes(&bytes).expect("deserialise");
        for _ in 0..30 {
            let edited = step_env(config, &episode, &mut state, &[0.2, 0.5]);
            let copied = step_env(config, &episode, &mut copy, &[0.2, 0.5]);
            assert_eq!(edited, copied);
            assert_eq!(state.crane.to_array().map(f64::to_bits), copy.crane.to_array().map(f64::to_bits));
            assert_eq!(state.rigging, copy.rigging);
        }
    }
}

/// The message of a refused snapshot, which must name the argument.
fn refusal(config: ValidConfig, bytes: &[u8]) -> String {
    match Batch::restore(config, Some(1), AutoReset::NextStep, bytes) {
        Err(CraneError::InvalidValue { field, value, expected }) => {
            assert_eq!(field, "snapshot");
            format!("{value}; expected {expected}")
        }
        Err(other) => panic!("expected an invalid `snapshot`, got {other}"),
        Ok(_) => panic!("{} bytes restored", bytes.len()),
    }
}

#[test]
fn bytes_that_are_not_a_snapshot_of_this_config_are_refused() {
    let batch = Batch::new(stateful_config(), 3, 0, Some(1), AutoReset::NextStep).expect("batch");
    let snapshot = batch.snapshot().expect("snapshot");
    let header = 20;

    assert!(refusal(stateful_config(), b"").contains("without the snapshot header"));
    assert!(refusal(stateful_config(), b"not a snapshot at all, just text").contains("without the snapshot header"));
    assert!(refusal(stateful_config(), &snapshot[..header - 2]).contains("cut after the header"));
    let mut later = snapshot.clone();
    later[header - 4] = 99;
    assert!(refusal(stateful_config(), &later).contains("format 99"));
    // Every cut of the body is corrupt, never a panic.
    for len in header..snapshot.len() {
        assert!(refusal(stateful_config(), &snapshot[..len]).contains("corrupt bytes"), "cut at {len}");
    }
    let mut longer = snapshot.clone();
    longer.push(0);
    assert!(refusal(stateful_config(), &longer).contains("followed by 1 more bytes"));
    // Garbage after the header.
    let mut garbage = snapshot[..header].to_vec();
    garbage.extend((0..4000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8));
    let message = refusal(stateful_config(), &garbage);
    assert!(message.contains("corrupt bytes") || message.contains("more bytes") || message.contains("snapshot of"), "{message}");

    let mut other = stateful_config().into_inner();
    other.task.time_limit = 7.0;
    assert!(refusal(other.validate().expect("valid config"), &snapshot).contains("another config"));
    let mut privileged = stateful_config().into_inner();
    privileged.task.privileged = true;
    let message = refusal(privileged.validate().expect("valid config"), &snapshot);
    assert!(message.contains("observations of 28 entries; expected a snapshot of this config's observations of 29 entries"), "{message}");
}
