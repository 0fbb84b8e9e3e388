//! The double pendulum's small-oscillation modes on a fixed support
//! (`docs/model.md`, "Hook block and rigging"): closed forms of the
//! parameters alone, so that the parameters' validation, the shapers and the
//! task can use them without the equations of motion.

/// The two small-oscillation frequencies `(ω_slow, ω_fast)` [rad/s] of the
/// double pendulum on a fixed support (`docs/model.md`, "Hook block and
/// rigging"): the roots of `m_h l d ω⁴ − m g (l + d) ω² + m g² = 0`,
/// `m = m_h + m_p`,
/// `ω² = g / (2 m_h l d) [m (l + d) ∓ √(m (m (l + d)² − 4 m_h l d))]`.
pub fn pendulum_frequencies(hook_mass: f64, payload_mass: f64, rope: f64, rigging: f64, gravity: f64) -> (f64, f64) {
    let (m1, m, l, d) = (hook_mass, hook_mass + payload_mass, rope, rigging);
    let root = (m * (m * (l + d) * (l + d) - 4.0 * m1 * l * d)).sqrt();
    let scale = gravity / (2.0 * m1 * l * d);
    // The slow root by Vieta (ω_s² ω_f² = m g² / (m_h l d)), which keeps its
    // precision when m_h l d is small against m (l + d)².
    let fast = scale * (m * (l + d) + root);
    let slow = m * gravity * gravity / (m1 * l * d) / fast;
    (slow.sqrt(), fast.sqrt())
}

/// Shape `(θ1, θ2)` of the slow mode (the angles of hook and payload in the
/// ratio of the mode, `θ1 = 1`), from the first row of `(K − ω² M) c = 0`:
/// `θ2 = m (g − ω² l) / (ω² m_p d)`.
pub fn slow_mode_shape(hook_mass: f64, payload_mass: f64, rope: f64, rigging: f64, gravity: f64) -> (f64, f64) {
    let (slow, _) = pendulum_frequencies(hook_mass, payload_mass, rope, rigging, gravity);
    let w2 = slow * slow;
    (1.0, (hook_mass + payload_mass) * (gravity - w2 * rope) / (w2 * payload_mass * rigging))
}
