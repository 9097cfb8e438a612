//! One-layer sensor coupling between the SPH wind and the kites (thesis 5.2 and 5.3, after
//! Akinci et al. 2012, "Versatile rigid-fluid coupling for incompressible SPH").
//!
//! A kite is sampled by one layer of *sensor* particles ([`SensorSet`]). Each sensor gets a
//! virtual volume from its sensor neighbours (5.13) so that a single layer contributes to the
//! density of nearby wind particles (5.14) as a full boundary would; the sensors push wind particles
//! by a pressure force (5.15) and a friction force (5.17, 5.18), and feel the exact opposite
//! (5.16, 5.19), summed per sensor (5.20, 5.21). The kite sums its sensors' forces (6.2, 6.3).
//!
//! Deviations from the thesis' text, each for a reason:
//! - 5.15 and 5.17 use the Spiky gradient, like the fluid pressure (see [`super::kernels`]).
//! - 5.17: the thesis writes `-m_w V_s Pi grad W`; that has no unit of force. Akinci's form,
//!   `-m_w (rho_0 V_s) Pi grad W`, has, and is what we use.
//! - 5.18: the thesis writes `max(v_ij . x_ij, 0)`; Akinci (eq. 11, after Monaghan's artificial
//!   viscosity) uses `min(v_ij . x_ij, 0)`: friction acts while a wind particle approaches the
//!   sensor, not (as a sticky pull) while it leaves. We follow Akinci.
//! - 5.15 pushes along the sensor's normal (`SphParams::sensor_pressure_along_normal`): pressure
//!   on a thin sheet acts normal to it; along sensor-particle lines the sheet's edges push in its
//!   plane, a drag a zero-thickness plate does not feel (measured 0.17 q A at 10 deg).
//! - The viscous factor is `nu = 2 sigma h c_s / (rho_i + rho_0)` (the thesis' form, with the
//!   sensor's side at the wind's rest density, as Akinci's `2 rho_i` would give at rest).
//!
//! 5.2, the distance check during particle movement, is [`crossing`]: a wind particle that would
//! pass a sensor's plane within that sensor's patch is put back on its side and loses its normal
//! velocity relative to the sensor; the momentum it loses goes to that sensor.

use glam::Vec3;
use rayon::prelude::*;

use super::bits_key::{BitsKey, Part};
use super::grid::NeighbourGrid;
use super::kernels::Kernels;
use super::SphParams;

/// The sensor particles of every SPH kite, struct of arrays. The world fills the inputs each step;
/// the wind fills `forces`.
#[derive(Debug, Default, Clone)]
pub struct SensorSet {
    /// Position at the start of the step, m. Sensors are taken to move at `velocities` through
    /// the step (sub-steps interpolate).
    pub positions: Vec<Vec3>,
    /// Velocity, m/s.
    pub velocities: Vec<Vec3>,
    /// m_s, kg (thesis table 7.4: 0.002). Only ratios enter 5.13.
    pub masses: Vec<f32>,
    /// Unit normal of the kite surface at the sensor, m/m.
    pub normals: Vec<Vec3>,
    /// Index of the kite the sensor belongs to (the world's numbering).
    pub owner: Vec<u32>,
    /// Output: mean force the wind exerted on each sensor over the last step, N (5.21 plus the
    /// momentum of stopped particles, 5.2).
    pub forces: Vec<Vec3>,
    /// V_s (5.13), m^3, computed by [`SensorSet::update_geometry`].
    pub volumes: Vec<f32>,
    /// Distance to the nearest sensor of the same kite, m: the reach of a sensor's share of the
    /// sheet in the crossing check (5.2).
    pub patch_radius_m: Vec<f32>,
    /// Rate of turn of each sensor's normal, 1/s, from its face's rigid motion (see
    /// [`SensorSet::update_geometry`]).
    pub normal_rates: Vec<Vec3>,
    /// The inputs of the last [`SensorSet::update_geometry`] and its kernel radius, bit for bit:
    /// while they stay the same (walls that never move), so do its outputs, and it does nothing.
    geometry_of: BitsKey,
}

impl SensorSet {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Empties the set, keeping its buffers.
    pub fn clear(&mut self) {
        self.positions.clear();
        self.velocities.clear();
        self.masses.clear();
        self.normals.clear();
        self.owner.clear();
        self.forces.clear();
        self.volumes.clear();
        self.patch_radius_m.clear();
        self.normal_rates.clear();
        self.geometry_of.clear();
    }

    /// The inputs of [`SensorSet::update_geometry`] and its kernel radius `h_bits`: positions,
    /// velocities, normals, masses, owners.
    fn geometry_inputs<'a>(&'a self, h_bits: &'a [u32; 1]) -> [Part<'a>; 6] {
        [
            Part::Vec3s(&self.positions),
            Part::Vec3s(&self.velocities),
            Part::Vec3s(&self.normals),
            Part::F32s(&self.masses),
            Part::U32s(&self.owner),
            Part::U32s(h_bits),
        ]
    }

    /// Adds one sensor.
    pub fn push(&mut self, position: Vec3, velocity: Vec3, mass_kg: f32, normal: Vec3, owner: u32) {
        assert!(
            position.is_finite() && velocity.is_finite(),
            "sensor state must be finite"
        );
        assert!(mass_kg > 0.0, "sensor mass must be positive, got {mass_kg}");
        self.positions.push(position);
        self.velocities.push(velocity);
        self.masses.push(mass_kg);
        self.normals.push(normal.normalize_or(Vec3::X));
        self.owner.push(owner);
    }

    /// Normal of sensor `k` at `t_s` into the step, turned at its rate.
    pub fn normal_at(&self, k: usize, t_s: f32) -> Vec3 {
        (self.normals[k] + self.normal_rates[k] * t_s).normalize()
    }

    /// Sum of `forces`, N.
    pub fn total_force(&self) -> Vec3 {
        self.forces.iter().copied().sum()
    }

    /// Sensor volumes (5.13) and patch radii from the current positions, using `grid` as scratch,
    /// and `forces` zeroed. Sensors whose inputs (and the kernel) are bit for bit those of the last
    /// call keep their outputs: static walls pay for their volumes once.
    pub fn update_geometry(&mut self, k: &Kernels, grid: &mut NeighbourGrid) {
        let n = self.len();
        assert!(
            self.velocities.len() == n
                && self.masses.len() == n
                && self.normals.len() == n
                && self.owner.len() == n,
            "sensor arrays must have one entry per sensor"
        );
        self.forces.clear();
        self.forces.resize(n, Vec3::ZERO);
        let h_bits = [k.h_m.to_bits()];
        if self.volumes.len() == n && self.geometry_of.matches(&self.geometry_inputs(&h_bits)) {
            // The same sensors as last time (static walls): the same volumes, patches and rates.
            return;
        }
        grid.build(&self.positions, k.h_m);
        let grid = &*grid;
        let pos = &self.positions;
        let mass = &self.masses;
        let owner = &self.owner;
        let vel = &self.velocities;
        let nor = &self.normals;
        self.volumes.resize(n, 0.0);
        self.patch_radius_m.resize(n, 0.0);
        self.normal_rates.resize(n, Vec3::ZERO);
        self.volumes
            .par_iter_mut()
            .zip(self.patch_radius_m.par_iter_mut())
            .zip(self.normal_rates.par_iter_mut())
            .enumerate()
            .for_each(|(i, ((v, patch), rate))| {
                let mut sum = 0.0f32;
                let mut nearest2 = f32::INFINITY;
                // The normal's rate on a rigid face: (omega x n) . dr = -(dv . n) for every pair
                // of sensors of the face; least squares over the in-plane basis (t1, t2).
                let ni = nor[i];
                let t1 = ni.any_orthonormal_vector();
                let t2 = ni.cross(t1);
                let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0f32, 0.0, 0.0, 0.0, 0.0);
                grid.for_each_range(pos[i], k.h_m, |s, e| {
                    for &j in &grid.sorted[s..e] {
                        let j = j as usize;
                        let dr = pos[j] - pos[i];
                        let r2 = dr.length_squared();
                        sum += mass[j] * k.poly6_r2(r2);
                        if j != i && owner[j] == owner[i] && r2 > 1e-12 {
                            nearest2 = nearest2.min(r2);
                            if nor[j].dot(ni) > 0.9999 {
                                let (p, q) = (dr.dot(t1), dr.dot(t2));
                                let rhs = -(vel[j] - vel[i]).dot(ni);
                                a11 += p * p;
                                a12 += p * q;
                                a22 += q * q;
                                b1 += p * rhs;
                                b2 += q * rhs;
                            }
                        }
                    }
                });
                let det = a11 * a22 - a12 * a12;
                *rate = if det > 1e-12 * (a11 + a22).powi(2) && det > 0.0 {
                    t1 * ((a22 * b1 - a12 * b2) / det) + t2 * ((a11 * b2 - a12 * b1) / det)
                } else {
                    Vec3::ZERO
                };
                *v = mass[i] / sum;
                // The patch reaches the nearest neighbour, so patches overlap and leave no gap on a
                // rectangular lattice of aspect ratio up to sqrt(3); a lone sensor claims half a kernel
                // radius.
                *patch = if nearest2.is_finite() {
                    nearest2.sqrt()
                } else {
                    0.5 * k.h_m
                };
            });
        let mut key = std::mem::take(&mut self.geometry_of);
        key.set(&self.geometry_inputs(&h_bits));
        self.geometry_of = key;
    }
}

/// Constants of the wind-sensor interaction for one sub-step.
#[derive(Debug, Clone, Copy)]
pub struct Coupling {
    /// rho_0 of the wind, kg/m^3.
    pub rest_density: f32,
    /// sigma, the viscosity coefficient between wind and kite (see [`SphParams::sensor_friction`]).
    pub friction_sigma: f32,
    /// c_s in the viscous factor, m/s (thesis: 90).
    pub friction_sound_speed_m_s: f32,
    /// epsilon of 5.18 (thesis: 0.01).
    pub epsilon: f32,
    /// Whether the sensor pressure (5.15) acts along the sheet's normal (see
    /// [`SphParams::sensor_pressure_along_normal`]) rather than along the sensor-particle line.
    pub pressure_along_normal: bool,
}

impl Coupling {
    /// The coupling of a wind of `params` at rest density `rest_density`.
    pub fn new(params: &SphParams, rest_density: f32) -> Self {
        Self {
            rest_density,
            friction_sigma: params.sensor_friction,
            friction_sound_speed_m_s: params.friction_sound_speed_m_s,
            epsilon: 0.01,
            pressure_along_normal: params.sensor_pressure_along_normal,
        }
    }

    /// Force of sensor k on wind particle i (5.15 + 5.17); the sensor feels minus this (5.16,
    /// 5.19). `r = x_i - x_k`, `v_rel = v_i - v_k`, `n` the sensor's unit normal, `psi = rho_0
    /// V_k`, `pressure_term = p_i / rho_i^2`, `m_i` the wind particle's mass.
    #[inline(always)]
    // Nine quantities of one pair, each computed at the call: a struct would be filled to be emptied.
    #[allow(clippy::too_many_arguments)]
    pub fn force_on_wind(
        &self,
        k: &Kernels,
        r: Vec3,
        len: f32,
        v_rel: Vec3,
        n: Vec3,
        psi: f32,
        m_i: f32,
        rho_i: f32,
        pressure_term: f32,
    ) -> Vec3 {
        let grad = k.spiky_grad_len(r, len);
        let vx = v_rel.dot(r);
        let pi = if vx < 0.0 {
            let nu = 2.0 * self.friction_sigma * k.h_m * self.friction_sound_speed_m_s
                / (rho_i + self.rest_density);
            -nu * vx / (len * len + self.epsilon * k.h2)
        } else {
            0.0
        };
        let grad_p = if self.pressure_along_normal {
            n * grad.dot(n)
        } else {
            grad
        };
        (grad_p * pressure_term + grad * pi) * (-m_i * psi)
    }
}

impl Coupling {
    /// The pressure part of [`Coupling::force_on_wind`] alone (5.15), for a pressure term
    /// `pressure_term` (the box's background pressure on a particle at the sheet).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)] // as force_on_wind
    pub fn sensor_pressure_on_wind(
        &self,
        k: &Kernels,
        r: Vec3,
        len: f32,
        n: Vec3,
        psi: f32,
        m_i: f32,
        pressure_term: f32,
    ) -> Vec3 {
        let grad = k.spiky_grad_len(r, len);
        let grad_p = if self.pressure_along_normal {
            n * grad.dot(n)
        } else {
            grad
        };
        grad_p * (pressure_term * -m_i * psi)
    }
}

/// Half-thickness of the sheet in the distance check, m: well above the rounding of f32 positions
/// a few tens of metres from the origin (~1e-6 m), well below the offset at which a stopped
/// particle is put back (1e-3 of the spacing).
pub const ON_SHEET_M: f32 = 1e-5;

/// The distance check of 5.2 for one wind particle against one sensor over one sub-step.
///
/// `x0`, `x1`: particle at the start and (tentatively) the end of the sub-step; `s0`, `s1`: the
/// sensor then; `n0`, `n1` its normal then; `patch` its patch radius. With each sensor's plane
/// turned with the sheet, the sensors of one flat face agree on which side a particle is (with
/// the step's normal at both ends, neighbouring sensors of a turning kite disagreed by up to 1e-4
/// m, and a particle sliding along the sheet was pushed to and fro between them: measured).
/// Returns the signed distances `(d0, d1)` to the sensor's plane when the particle goes from one side to the other within the
/// patch (a crossing), else `None`. Swept: particle, sensor and normal move linearly over the
/// sub-step, and the patch is tested where the particle meets the plane, not at the end point, so
/// a long oblique move that passes through the patch is caught.
///
/// A particle that starts within [`ON_SHEET_M`] of the plane is on the sheet and may leave it to
/// either side: its side is below the rounding of sensor positions, so sensors of one flat sheet
/// would disagree on it (measured: a particle at d0 = -9e-8 m, put on the + side against one
/// sensor, then counted as crossing against its neighbour).
#[inline]
pub fn crossing(
    x0: Vec3,
    x1: Vec3,
    s0: Vec3,
    s1: Vec3,
    n0: Vec3,
    n1: Vec3,
    patch: f32,
) -> Option<(f32, f32)> {
    let d0 = (x0 - s0).dot(n0);
    let d1 = (x1 - s1).dot(n1);
    if d0.abs() <= ON_SHEET_M || (d0 > 0.0) == (d1 > 0.0) && d1 != 0.0 {
        return None;
    }
    // d0 and d1 differ in sign (or d1 = 0), so d0 - d1 != 0.
    let t = d0 / (d0 - d1);
    let rel = (x0 - s0).lerp(x1 - s1, t);
    let n = n0.lerp(n1, t).normalize_or(n1);
    let lateral = rel - rel.dot(n) * n;
    if lateral.length_squared() > patch * patch {
        return None;
    }
    Some((d0, d1))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fast oblique move through a sensor's patch that ends beside the patch is a crossing (the
    /// end point alone would not show it), and a move that passes the plane outside the patch is
    /// not.
    #[test]
    fn the_sheet_check_is_swept() {
        let (s, n, patch) = (Vec3::ZERO, Vec3::X, 0.05);
        // Through the plane at y = 0.02 (inside), ending at y = 0.2 (outside the patch).
        let (x0, x1) = (Vec3::new(-0.1, -0.16, 0.0), Vec3::new(0.1, 0.2, 0.0));
        let c = crossing(x0, x1, s, s, n, n, patch).expect("the move passes through the patch");
        assert!(c.0 < 0.0 && c.1 > 0.0, "signed distances {c:?}");
        // Through the plane at y = 0.1 (outside), ending at y = 0.0 (inside the patch's reach).
        let (x0, x1) = (Vec3::new(-0.1, 0.2, 0.0), Vec3::new(0.1, 0.0, 0.0));
        assert!(crossing(x0, x1, s, s, n, n, patch).is_none());
        // A sensor moving along with the particle: no relative crossing.
        let (x0, x1) = (Vec3::new(-0.01, 0.0, 0.0), Vec3::new(0.09, 0.0, 0.0));
        let (s0, s1) = (Vec3::ZERO, Vec3::new(0.1, 0.0, 0.0));
        assert!(crossing(x0, x1, s0, s1, n, n, patch).is_none());
    }
}
