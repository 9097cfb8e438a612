//! The wind: the ambient flow every kite and line feels ([`ambient`]: uniform, power or log
//! profile with height, seeded gusts; [`power_law`]: its power law four heights at once), and
//! the SPH wind of thesis ch. 5 that a scene may put around its kites ([`sph`]).

pub mod ambient;
pub mod power_law;
pub mod sph;
