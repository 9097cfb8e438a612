//! Aerodynamics of the kite's sail without SPH wind, per sensor panel: the rungs of the fidelity
//! ladder below SPH (`docs/architecture.md`). Each rung turns the relative wind at a face's
//! sensors into forces at those sensors, so the kite integrator does not know which rung ran.
//! - [`table`]: Okamoto et al. 2009's coefficient table, with a flat-plate post-stall model
//!   (`aero = "okamoto"`, or its older name `"table"`); also the per-panel hot path every
//!   coefficient rung shares ([`table::AeroTable`]).
//! - [`plate`]: a thin flat plate from theory and published constants (`aero = "plate"`):
//!   Helmbold's lift slope, Lamar's side-edge vortex lift by Polhamus' suction analogy, stall where
//!   the centre section stalls, Hoerner's normal plate; tabulated once per face into an
//!   [`table::AeroTable`].
//! - [`vlm`]: a vortex lattice over all faces of a kite (`aero = "vlm"`), with the plate's side-edge
//!   vortex lift and its post-stall, and the trailing wake of the other kites of its train.

pub mod plate;
pub mod table;
pub mod vlm;
