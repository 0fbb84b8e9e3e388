//! Input shapers: impulse sequences convolved with a reference so that the
//! vibration each impulse excites cancels the others' (Singer & Seering
//! 1990; Singhose, Seering & Singer 1994; Singhose, *Command Generation for
//! Dynamic Systems*, 2009).
//!
//! Designs for a mode of natural frequency `ω` and damping `ζ`, with
//! `K = exp(−ζπ/√(1−ζ²))` and damped period `T_d = 2π / (ω √(1−ζ²))`:
//!
//! | shaper | amplitudes | times |
//! |---|---|---|
//! | ZV | `[1, K] / (1 + K)` | `[0, T_d/2]` |
//! | ZVD | `[1, 2K, K²] / (1 + K)²` | `[0, T_d/2, T_d]` |
//! | ZVDD | `[1, 3K, 3K², K³] / (1 + K)³` | `[0, T_d/2, T_d, 3T_d/2]` |
//! | EI (`V_tol`) | `[(1+V)/4, (1−V)/2, (1+V)/4]` | `[0, T/2, T]` |
//! | 2-hump EI | `[a, ½−a, ½−a, a]`, `a = (3X²+2X+3V²)/(16X)`, `X = (V²(√(1−V²)+1))^{1/3}` | `[0, T/2, T, 3T/2]` |
//!
//! The EI family is designed undamped (`ζ = 0`): its closed forms exist only
//! there, and a crane's rope swing is damped by well under 1 %.
//!
//! [`ShaperFilter`] applies a shaper as a FIR filter to a reference sampled
//! every `dt`, with impulse times off the sampling grid split linearly
//! between the two neighbouring samples (a first-order fractional delay);
//! the impulse times can follow a changing rope length from step to step.

use std::collections::VecDeque;
use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::error::{CraneError, Result};
use crate::model::modes::pendulum_frequencies;

/// The shaper designs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ShaperKind {
    /// Zero vibration: two impulses.
    Zv,
    /// Zero vibration and derivative: three impulses.
    Zvd,
    /// Zero vibration, derivative and second derivative: four impulses.
    Zvdd,
    /// Extra-insensitive: three impulses, residual `V_tol` at the design
    /// frequency and below it over a wider band.
    Ei,
    /// Two-hump extra-insensitive: four impulses.
    Ei2,
}

impl ShaperKind {
    /// All designs.
    pub const ALL: [ShaperKind; 5] = [ShaperKind::Zv, ShaperKind::Zvd, ShaperKind::Zvdd, ShaperKind::Ei, ShaperKind::Ei2];

    /// Controller name used in reports: `zv`, `zvd`, `zvdd`, `ei`, `ei2`.
    pub fn name(self) -> &'static str {
        match self {
            ShaperKind::Zv => "zv",
            ShaperKind::Zvd => "zvd",
            ShaperKind::Zvdd => "zvdd",
            ShaperKind::Ei => "ei",
            ShaperKind::Ei2 => "ei2",
        }
    }

    /// Parses a controller name.
    pub fn parse(name: &str) -> Result<Self> {
        Self::ALL.iter().copied().find(|k| k.name() == name).ok_or_else(|| CraneError::UnknownName {
            kind: "shaper",
            name: name.to_owned(),
            expected: Self::ALL.map(ShaperKind::name).join(", "),
        })
    }

    /// Duration of the shaper in periods of the design frequency.
    pub fn periods(self) -> f64 {
        match self {
            ShaperKind::Zv => 0.5,
            ShaperKind::Zvd | ShaperKind::Ei => 1.0,
            ShaperKind::Zvdd | ShaperKind::Ei2 => 1.5,
        }
    }
}

/// The small-oscillation frequencies [rad/s] of the load on its rope,
/// which the shapers are designed for: `(slow, fast)`, `fast` only with a
/// hook block (`rigging > 0`, the double pendulum's two modes,
/// [`crate::physics::hook::pendulum_frequencies`]); without one the
/// pendulum's `√(g / l)`.
pub fn swing_frequencies(gravity: f64, rope: f64, rigging: f64, hook_mass: f64, payload_mass: f64) -> (f64, Option<f64>) {
    if rigging == 0.0 {
        return ((gravity / rope).sqrt(), None);
    }
    let (slow, fast) = pendulum_frequencies(hook_mass, payload_mass, rope, rigging, gravity);
    (slow, Some(fast))
}

/// A shaped controller's design: one shaper for the slowest swing mode, or
/// (`two_mode`) the convolution of the shapers for both modes of a hook
/// block ([`Shaper::convolve`]), which is the single design where there is
/// no hook block.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ShaperSpec {
    /// The design of each mode.
    pub kind: ShaperKind,
    /// Shape both modes of a hook block, not only the slow one.
    pub two_mode: bool,
}

impl ShaperSpec {
    /// The suffix of a two-mode design's name: `zv_2mode`.
    pub const TWO_MODE_SUFFIX: &'static str = "_2mode";

    /// Every design: the single-mode ones in [`ShaperKind::ALL`]'s order,
    /// then the two-mode ones.
    pub fn all() -> Vec<ShaperSpec> {
        [false, true].into_iter().flat_map(|two_mode| ShaperKind::ALL.map(|kind| ShaperSpec { kind, two_mode })).collect()
    }

    /// Controller name used in reports: `zv`, …, `zv_2mode`, ….
    pub fn name(self) -> String {
        let suffix = if self.two_mode { Self::TWO_MODE_SUFFIX } else { "" };
        format!("{}{suffix}", self.kind.name())
    }

    /// Parses a controller name.
    pub fn parse(name: &str) -> Result<Self> {
        Self::all().into_iter().find(|spec| spec.name() == name).ok_or_else(|| CraneError::UnknownName {
            kind: "shaper",
            name: name.to_owned(),
            expected: Self::all().into_iter().map(ShaperSpec::name).collect::<Vec<_>>().join(", "),
        })
    }

    /// The undamped design for swing frequencies `(slow, fast)` (as
    /// [`swing_frequencies`] gives them) and the EI family's `v_tol`.
    pub fn design(self, (slow, fast): (f64, Option<f64>), v_tol: f64) -> Result<Shaper> {
        let shaper = Shaper::design(self.kind, slow, 0.0, v_tol)?;
        match fast {
            Some(fast) if self.two_mode => Ok(shaper.convolve(&Shaper::design(self.kind, fast, 0.0, v_tol)?)),
            _ => Ok(shaper),
        }
    }
}

impl From<ShaperKind> for ShaperSpec {
    /// The single-mode design of `kind`.
    fn from(kind: ShaperKind) -> Self {
        Self { kind, two_mode: false }
    }
}

/// A designed impulse sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Shaper {
    /// Impulse amplitudes (they sum to one).
    pub amplitudes: Vec<f64>,
    /// Impulse times [s], the first zero.
    pub times: Vec<f64>,
}

/// Default tolerable vibration of the EI designs (5 %).
pub const DEFAULT_V_TOL: f64 = 0.05;

impl Shaper {
    /// Designs `kind` for natural frequency `omega` [rad/s], damping ratio
    /// `zeta` (ignored by the EI family) and tolerable vibration `v_tol` (EI
    /// family only).
    pub fn design(kind: ShaperKind, omega: f64, zeta: f64, v_tol: f64) -> Result<Self> {
        if !(omega > 0.0 && omega.is_finite()) {
            return Err(CraneError::invalid("shaper frequency", omega, "a frequency > 0 rad/s"));
        }
        if !(0.0..1.0).contains(&zeta) {
            return Err(CraneError::invalid("shaper damping", zeta, "a damping ratio in [0, 1)"));
        }
        if !(v_tol > 0.0 && v_tol < 1.0) {
            return Err(CraneError::invalid("shaper v_tol", v_tol, "a tolerable vibration in (0, 1)"));
        }
        let damped = (1.0 - zeta * zeta).sqrt();
        let k = (-zeta * PI / damped).exp();
        let half = PI / (omega * damped);
        let half_undamped = PI / omega;
        let (amplitudes, times) = match kind {
            ShaperKind::Zv => (vec![1.0, k], vec![0.0, half]),
            ShaperKind::Zvd => (vec![1.0, 2.0 * k, k * k], vec![0.0, half, 2.0 * half]),
            ShaperKind::Zvdd => (vec![1.0, 3.0 * k, 3.0 * k * k, k * k * k], vec![0.0, half, 2.0 * half, 3.0 * half]),
            ShaperKind::Ei => {
                let v = v_tol;
                (vec![(1.0 + v) / 4.0, (1.0 - v) / 2.0, (1.0 + v) / 4.0], vec![0.0, half_undamped, 2.0 * half_undamped])
            }
            ShaperKind::Ei2 => {
                let v = v_tol;
                let x = (v * v * ((1.0 - v * v).sqrt() + 1.0)).cbrt();
                let a = (3.0 * x * x + 2.0 * x + 3.0 * v * v) / (16.0 * x);
                (vec![a, 0.5 - a, 0.5 - a, a], vec![0.0, half_undamped, 2.0 * half_undamped, 3.0 * half_undamped])
            }
        };
        let total: f64 = amplitudes.iter().sum();
        Ok(Self { amplitudes: amplitudes.iter().map(|a| a / total).collect(), times })
    }

    /// The two-mode shaper `self ∗ other`: every impulse of `self` followed
    /// by a copy of `other`, amplitudes multiplied and times added, impulses
    /// that coincide merged. Its impulse sequence's transform is the product
    /// of the two, so its residual vibration is `V_self(ω, ζ) · V_other(ω, ζ)`
    /// at every frequency: it cancels both design modes (the convolved
    /// multi-mode shapers of Singer and Seering 1990, and of Singhose 2009 for
    /// double-pendulum cranes).
    pub fn convolve(&self, other: &Shaper) -> Shaper {
        let mut pairs: Vec<(f64, f64)> = self
            .times
            .iter()
            .zip(&self.amplitudes)
            .flat_map(|(t, a)| other.times.iter().zip(&other.amplitudes).map(move |(u, b)| (t + u, a * b)))
            .collect();
        pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut merged: Vec<(f64, f64)> = Vec::with_capacity(pairs.len());
        for (time, amplitude) in pairs {
            match merged.last_mut() {
                // Equal up to round-off: `t1 + u0` and `t0 + u1` of equal designs.
                Some(last) if time - last.0 <= 1e-12 * time.max(1.0) => last.1 += amplitude,
                _ => merged.push((time, amplitude)),
            }
        }
        let (times, amplitudes) = merged.into_iter().unzip();
        Shaper { amplitudes, times }
    }

    /// Duration (time of the last impulse) [s].
    pub fn duration(&self) -> f64 {
        self.times.last().copied().unwrap_or(0.0)
    }

    /// Residual vibration `V(ω, ζ)`: the amplitude of vibration left by the
    /// impulse sequence relative to a single unit impulse, for a mode of
    /// frequency `omega` and damping `zeta` (Singhose 2009, eq. 3.18).
    pub fn residual_vibration(&self, omega: f64, zeta: f64) -> f64 {
        let damped = omega * (1.0 - zeta * zeta).sqrt();
        let end = self.duration();
        let (mut c, mut s) = (0.0, 0.0);
        for (a, t) in self.amplitudes.iter().zip(&self.times) {
            let decay = (-zeta * omega * (end - t)).exp();
            c += a * decay * libm::cos(damped * t);
            s += a * decay * libm::sin(damped * t);
        }
        (c * c + s * s).sqrt()
    }

    /// The band of frequency ratios `ω / ω_design` around 1 where
    /// `V <= v_limit`, found by scanning outward from the design frequency in
    /// steps of `1e-5` and refining each edge by bisection. Returns
    /// `(low, high)`.
    pub fn insensitivity_band(&self, omega_design: f64, v_limit: f64) -> (f64, f64) {
        let v = |ratio: f64| self.residual_vibration(ratio * omega_design, 0.0);
        let edge = |direction: f64| {
            let step = 1e-5;
            let mut inside = 1.0;
            let mut ratio: f64 = 1.0;
            while (ratio - 1.0).abs() < 0.99 {
                ratio += direction * step;
                if v(ratio) > v_limit {
                    let (mut a, mut b) = (inside, ratio);
                    for _ in 0..60 {
                        let mid = 0.5 * (a + b);
                        if v(mid) > v_limit { b = mid } else { a = mid }
                    }
                    return a;
                }
                inside = ratio;
            }
            ratio
        };
        (edge(-1.0), edge(1.0))
    }
}

/// A shaper applied as a FIR filter to a reference sampled every `dt`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShaperFilter {
    dt: f64,
    /// Past inputs, newest last, as long as the longest delay needs.
    history: VecDeque<f64>,
}

impl ShaperFilter {
    /// A filter at rest (zero history) for sampling period `dt`.
    pub fn new(dt: f64) -> Self {
        Self { dt, history: VecDeque::new() }
    }

    /// Feeds `input` and returns the shaped output `Σ A_i u(t − t_i)`, with
    /// `u` linearly interpolated between samples.
    pub fn apply(&mut self, shaper: &Shaper, input: f64) -> f64 {
        self.history.push_back(input);
        let needed = (shaper.duration() / self.dt).ceil() as usize + 2;
        while self.history.len() > needed {
            self.history.pop_front();
        }
        let newest = self.history.len() - 1;
        let sample = |lag: usize| if lag <= newest { self.history[newest - lag] } else { 0.0 };
        shaper
            .amplitudes
            .iter()
            .zip(&shaper.times)
            .map(|(a, t)| {
                let delay = t / self.dt;
                let whole = delay.floor();
                let fraction = delay - whole;
                let lag = whole as usize;
                a * ((1.0 - fraction) * sample(lag) + fraction * sample(lag + 1))
            })
            .sum()
    }
}
