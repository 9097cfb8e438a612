//! The physics of kitefest, after the thesis "A Kite Simulation System using Position-based
//! Method" (Liu 2017) and the coefficient-table model of Okamoto et al. 2009.
//!
//! One concept per file, named after its paper or thesis section:
//! - [`world`]: [`World`] and its `step`, the stages of a tick in order.
//! - [`line`]: the kite line, shared by its three methods: [`string_csm`] (Chain Shape Matching,
//!   thesis ch. 4; its strain limiting in [`strain_limit_direct`]), [`string_xpbd`] (XPBD,
//!   Macklin 2016) and [`mass_spring`] (explicit springs; also the tails).
//! - [`kite`]: rigid kites, their sensors and bridle (thesis ch. 6); [`kite_tail`]: their tails.
//! - [`aero_table`]: coefficient-table aerodynamics (Okamoto 2009).
//! - [`sph`], [`kernels`], [`grid`], [`akinci`]: SPH wind and its one-layer sensor coupling (ch. 5);
//!   [`sph_pairs`]: its two pair loops, scalar and SIMD.
//! - [`wind`]: ambient wind: profile with height, seeded gusts; [`power_law`]: its power law for
//!   four heights at once.
//! - [`scene`]: TOML scene files into a [`World`].
//! - [`quarantine`]: non-finite state contained per kite.
//! - [`reference`]: analytic references (catenary, hanging mass, hanging chain modes) for tests.
//!
//! Conventions: SI units, y up, x downwind of the default wind, f32 state.

pub mod aero_table;
pub mod akinci;
pub mod grid;
pub mod kernels;
pub mod kite;
pub mod kite_tail;
pub mod line;
pub mod mass_spring;
pub mod power_law;
pub mod quarantine;
pub mod reference;
pub mod scene;
pub mod sph;
pub mod sph_pairs;
pub mod strain_limit_direct;
pub mod string_csm;
pub mod string_xpbd;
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
