//! The physics of kitefest, after the thesis "A Kite Simulation System using Position-based
//! Method" (Liu 2017) and the coefficient-table model of Okamoto et al. 2009.
//!
//! One home per concept, grouped by what a reader looks for:
//! - [`world`]: [`World`] and its `step`, the stages of a tick in order (read this first).
//! - [`line`]: the kite line shared by every method (nodes, the bodies on it, tension, reel),
//!   its shared [`line::forces`] (weight, drag, rope springs), and the methods that step it:
//!   [`line::csm`] (Chain Shape Matching, thesis ch. 4) with [`line::strain_limit`] (the direct
//!   projection and the thesis' sweeps), [`line::xpbd`] (XPBD, Macklin 2016) and
//!   [`line::mass_spring`] (explicit springs, the stability baseline).
//! - [`kite`]: rigid kites, their sensors and bridle (thesis ch. 6), and [`kite::tail`]: the
//!   thesis' mass-spring tails (eq. 6.1) and the cheaper position-based ones.
//! - [`aero`]: aerodynamics of the sail without SPH wind, one file per rung
//!   ([`aero::table`]: Okamoto 2009; [`aero::plate`]: the flat plate from theory).
//! - [`wind`]: the ambient wind ([`wind::ambient`], profile and gusts) and the SPH wind of
//!   ch. 5 ([`wind::sph`]: equation of state, kernels, grid, pair loops, the Akinci coupling).
//! - [`scene`]: TOML scene files into a [`World`]; [`limits`]: the bounds every layer shares;
//!   [`input_script`]: timelines of pilots' input for headless runs (`kitefest sim --input`).
//! - [`ground`]: the ground as a contact (grass friction) for line nodes, tail nodes and kites.
//! - [`quarantine`]: non-finite and physically impossible state contained per kite and line.
//! - [`reference`]: analytic references (catenary, hanging mass, hanging chain modes, Bessel J0).
//! - [`rng`]: the one seeded generator (splitmix64).
//!
//! Conventions: SI units, y up, x downwind of the default wind, f32 state.

pub mod aero;
pub mod ground;
pub mod input_script;
pub mod kite;
pub mod limits;
pub mod line;
pub mod quarantine;
pub mod reference;
pub mod rng;
pub mod scene;
pub mod wind;
pub mod world;

pub use scene::{Scene, SceneError};
pub use world::{KiteView, PilotInput, SimEvent, World};

/// Identifies a kite within a world for the world's lifetime.
pub type KiteId = u32;

/// Standard gravity, m/s^2 (thesis table 7.2).
pub const GRAVITY_M_S2: f32 = 9.81;
/// Density of air at sea level, kg/m^3 (the figure the predecessor code uses).
pub const AIR_DENSITY_KG_M3: f32 = 1.21;
