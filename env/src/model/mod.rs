//! The physical model: the crane's parameters ([`params`]), its equations
//! of motion ([`dynamics`], with the hook block's double pendulum), the
//! speed-reference drives ([`drive`]), the fixed-step integrator and its
//! guards ([`integrator`]), the disturbances that act on the payload
//! ([`disturbance`]), the double pendulum's modes in closed form
//! ([`modes`]) and the open-loop [`simulate`] entry point. Nothing here
//! knows of the task, the controllers or the batch.

pub(crate) mod disturbance;
pub(crate) mod drive;
pub(crate) mod dynamics;
pub(crate) mod integrator;
pub(crate) mod modes;
pub(crate) mod params;
pub(crate) mod simulate;
