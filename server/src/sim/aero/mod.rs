//! Aerodynamics of the kite's sail without SPH wind, per sensor panel: the rungs of the fidelity
//! ladder below SPH (`docs/architecture.md`). Each rung turns the relative wind at a face's
//! sensors into forces at those sensors, so the kite integrator does not know which rung ran.
//! - [`table`]: Okamoto et al. 2009's coefficient table, with a flat-plate post-stall model.

pub mod table;
