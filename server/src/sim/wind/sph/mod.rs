//! WCSPH wind (thesis 5.1; Mueller et al. 2003) that follows the kites, coupled to them through
//! one layer of sensor particles ([`akinci`]).
//!
//! [`SphWind::step`] advances the wind by one world step:
//! 1. `retire` particles outside the region around the kites, `emit` new layers upstream (7.2),
//!    `partition_active` into SPH particles (the box around the kites, up to
//!    `active_downstream_m` behind them) and the ballistic far wake;
//! 2. choose the sub-step by measured stability bounds: acoustic and flow Courant numbers and a
//!    force bound (`substep_count`);
//! 3. per sub-step: `sort` particles into grid cells (counting sort, arrays permuted so neighbours
//!    are contiguous) -> `search` neighbour lists (wind and sensors), with the density (5.4 with
//!    the sensor volumes, 5.14) summed in the same pass over the candidates -> `forces` (pressure
//!    5.5, viscosity 5.6, sensor pressure and friction 5.15-5.21) over the stored lists ->
//!    `integrate` with the swept distance check against the sensor sheet (5.2).
//!
//! The preset and its match to air's magnitude: [`params`]; the emitter, the region and the far
//! wake (thesis 7.2): `emitter`; the four passes of a sub-step: `passes`; their two pair loops,
//! 8-wide with AVX2 and FMA where the CPU has them (chosen at run time, [`SphWind::set_isa`]):
//! [`pairs`]. Where the time goes, `kitefest bench step` (SPH phase times) and
//! `kitefest bench sph-block`.

use std::time::Instant;

use glam::Vec3;

use crate::sim::wind::ambient::AmbientWind;
use akinci::SensorSet;
use bits_key::{BitsKey, Part};
use grid::{NeighbourGrid, Stencil};
use kernels::Kernels;
use pairs::{Coords, Packed, PairIsa, RangeCache};
use reach_mask::ReachMask;

pub mod akinci;
mod bits_key;
pub mod grid;
pub mod kernels;
pub mod pairs;
mod reach_mask;

mod emitter;
mod params;
mod passes;
mod wind_box;

pub use params::{Eos, Formulation, SphParams};
use wind_box::BoxFrame;

/// Particles per parallel work unit; fixed so results do not depend on the thread count.
const CHUNK: usize = 512;

/// What one step did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepStats {
    pub substeps: u32,
    pub particles: usize,
    /// Particles that took part in SPH (the rest are the far wake).
    pub active: usize,
    pub emitted: usize,
    pub retired: usize,
    /// Wind-wind neighbour pairs visited (each ordered pair counts), summed over sub-steps.
    pub neighbour_pairs: u64,
    /// Wind-sensor pairs visited, summed over sub-steps.
    pub sensor_pairs: u64,
    /// Particles stopped at the sheet by the distance check (5.2).
    pub collisions: u64,
    /// Particles that still ended a sub-step across the sheet (should stay 0).
    pub crossings: u64,
    /// Mean force of the sensors on the wind over the step, N, summed on the particles' side
    /// (5.20 and the momentum stopped at the sheet): minus the sum of `SensorSet::forces`, which
    /// is summed on the sensors' side (5.21), up to rounding.
    pub force_on_wind_from_sensors_n: [f64; 3],
    /// Seconds spent in the grid build and permutation (`sort`), the neighbour search with the
    /// density summed in the same pass (`search`), forces, integration (with the distance check),
    /// and the whole step.
    pub sort_s: f64,
    pub search_s: f64,
    pub forces_s: f64,
    pub integrate_s: f64,
    pub total_s: f64,
}

/// Per-chunk neighbour lists and outputs, reused across sub-steps.
#[derive(Debug, Default)]
struct Chunk {
    nbr_start: Vec<u32>,
    nbr: Vec<u32>,
    /// Scratch list of a buffer particle's density on a path that cannot sum without one.
    scratch: Vec<u32>,
    sen_start: Vec<u32>,
    sen: Vec<u32>,
    /// Whether a sensor lay within h of each particle at the search (before a buffer particle's
    /// lists are dropped): one that had none cannot reach the sheet in a short sub-step.
    near_sheet: Vec<bool>,
    /// The last candidate ranges of this chunk's search.
    ranges: RangeCache,
    /// The same for the sensors: most particles have none near, and the cache makes their empty
    /// query a key comparison.
    sensor_ranges: RangeCache,
    /// (sensor, force of this chunk's particle on it, N), in particle order.
    sensor_forces: Vec<(u32, Vec3)>,
    /// (sensor, impulse given to it by stopped particles, N s).
    impulses: Vec<(u32, Vec3)>,
    /// Particle-side sums of this chunk: force of the sensors on its particles (5.20), N, and the
    /// momentum its particles lost at the sheet (5.2), N s.
    wind_from_sensors: [f64; 3],
    wind_impulse: [f64; 3],
    max_accel: f32,
    max_approach: f32,
    /// Largest speed of a particle relative to a sensor it interacts with, m/s.
    max_sensor_rel: f32,
    collisions: u64,
    crossings: u64,
}

/// The SPH wind, struct of arrays.
pub struct SphWind {
    pub params: SphParams,
    kernels: Kernels,
    /// rho_0, kg/m^3.
    rest_density: f32,
    mass_kg: f32,
    /// Extra acceleration on every particle, m/s^2 (zero for wind; gravity in `bench sph-block`).
    pub gravity: Vec3,
    /// Sub-steps per step forced, bypassing the CFL choice (the fixed-step benchmark).
    pub fixed_substeps: Option<u32>,
    /// When false, nothing is emitted or retired (a closed box of fluid).
    pub open: bool,
    /// Instruction set of the pair loops ([`SphWind::set_isa`]).
    isa: PairIsa,
    /// Particles: the SPH ones first (`..n_active`), then the far wake.
    positions: Vec<Vec3>,
    velocities: Vec<Vec3>,
    n_active: usize,
    densities: Vec<f32>,
    /// p / rho^2 per particle, m^5 / (kg s^2).
    pressure_terms: Vec<f32>,
    accels: Vec<Vec3>,
    /// The box's open sides: velocity of each lateral buffer particle this sub-step.
    side_velocities: Vec<Vec3>,
    packed: Vec<Packed>,
    /// Cell-ordered SPH positions as struct of arrays (the SIMD candidate test).
    coords: Coords,
    scratch: Vec<Vec3>,
    scratch_b: Vec<Vec3>,
    grid: NeighbourGrid,
    /// Cell edge of `grid` and the stencil of the kernel support for it.
    stencil: Option<(f32, Stencil)>,
    sensor_stencil: Option<(f32, Stencil)>,
    sensor_grid: NeighbourGrid,
    /// Where the sensor query of `sensor_stencil` on `sensor_grid` can find a sensor; built once
    /// the grid is kept from one sub-step's search to the next (static walls), dropped whenever
    /// the grid is rebuilt.
    sensor_mask: Option<ReachMask>,
    /// Scratch of `SensorSet::update_geometry`.
    geometry_grid: NeighbourGrid,
    sensor_x0: Vec<Vec3>,
    sensor_x1: Vec<Vec3>,
    /// The inputs of the last `place_sensors`.
    placed_from: BitsKey,
    /// Sensor normals at the start and end of the sub-step (the sheet turns with the kite).
    sensor_n0: Vec<Vec3>,
    sensor_n1: Vec<Vec3>,
    sensor_acc: Vec<[f64; 3]>,
    chunks: Vec<Chunk>,
    focus: Vec<Vec3>,
    emit_accum_m: f32,
    primed: bool,
    /// This step's inflow buffer: wind direction, end of the buffer along it (m), wind speed.
    inflow: Option<(Vec3, f32, Vec3)>,
    /// This step's box (the `box` formulation).
    box_frame: Option<BoxFrame>,
    /// The ambient wind at this step's time (the box's buffers move with it).
    wind_now: Option<crate::sim::wind::ambient::WindAtTime>,
    rng: u64,
    last_max_accel: f32,
    /// Largest speed at which two neighbours approached in the last sub-step, m/s.
    last_max_approach: f32,
    /// Largest speed of a particle relative to a sensor it interacted with in the last sub-step.
    last_max_sensor_rel: f32,
    /// Crossings over the wind's life.
    pub total_crossings: u64,
    pub last_stats: StepStats,
}

impl SphWind {
    pub fn new(params: SphParams, seed: u64) -> Self {
        params.validate();
        let kernels = Kernels::new(params.support_m());
        let mass_kg = params.particle_mass_kg();
        // rho_0: the Poly6 density at a node of the emitter's lattice (5.4).
        let d = params.spacing_m;
        let reach = (params.support_over_spacing.ceil() as i32) + 1;
        let mut sum = 0.0f64;
        for i in -reach..=reach {
            for j in -reach..=reach {
                for k in -reach..=reach {
                    sum += kernels.poly6(Vec3::new(i as f32, j as f32, k as f32) * d) as f64;
                }
            }
        }
        let rest_density = (mass_kg as f64 * sum) as f32;
        Self {
            params,
            kernels,
            rest_density,
            mass_kg,
            gravity: Vec3::ZERO,
            fixed_substeps: None,
            open: true,
            isa: PairIsa::best(),
            positions: Vec::new(),
            velocities: Vec::new(),
            n_active: 0,
            densities: Vec::new(),
            pressure_terms: Vec::new(),
            accels: Vec::new(),
            side_velocities: Vec::new(),
            packed: Vec::new(),
            coords: Coords::default(),
            scratch: Vec::new(),
            scratch_b: Vec::new(),
            grid: NeighbourGrid::new(),
            stencil: None,
            sensor_stencil: None,
            sensor_grid: NeighbourGrid::new(),
            sensor_mask: None,
            geometry_grid: NeighbourGrid::new(),
            sensor_x0: Vec::new(),
            sensor_x1: Vec::new(),
            placed_from: BitsKey::default(),
            sensor_n0: Vec::new(),
            sensor_n1: Vec::new(),
            sensor_acc: Vec::new(),
            chunks: Vec::new(),
            focus: Vec::new(),
            emit_accum_m: 0.0,
            primed: false,
            inflow: None,
            box_frame: None,
            wind_now: None,
            rng: seed ^ 0x9e37_79b9_7f4a_7c15,
            last_max_accel: 0.0,
            last_max_approach: 0.0,
            last_max_sensor_rel: 0.0,
            total_crossings: 0,
            last_stats: StepStats::default(),
        }
    }

    /// A wind with a given rest density and particle mass (a fluid block rather than air).
    pub fn with_rest_density(
        params: SphParams,
        seed: u64,
        rest_density: f32,
        mass_kg: f32,
    ) -> Self {
        let mut w = Self::new(params, seed);
        w.rest_density = rest_density;
        w.mass_kg = mass_kg;
        w
    }

    /// Instruction set of the pair loops: [`PairIsa::best`] unless set.
    pub fn isa(&self) -> PairIsa {
        self.isa
    }

    /// Runs the pair loops with `isa` ([`PairIsa::SCALAR`] forces the portable path, whose
    /// results differ from the SIMD one by float rounding: [`pairs`]).
    pub fn set_isa(&mut self, isa: PairIsa) {
        self.isa = isa;
    }

    /// Kite centres the emitter and the region follow, m.
    pub fn set_focus(&mut self, centres: &[Vec3]) {
        assert!(
            centres.iter().all(|c| c.is_finite()),
            "SPH focus must be finite"
        );
        self.focus.clear();
        self.focus.extend_from_slice(centres);
    }

    pub fn positions(&self) -> &[Vec3] {
        &self.positions
    }
    pub fn velocities(&self) -> &[Vec3] {
        &self.velocities
    }
    pub fn densities(&self) -> &[f32] {
        &self.densities
    }
    pub fn len(&self) -> usize {
        self.positions.len()
    }
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
    /// rho_0, kg/m^3.
    pub fn rest_density(&self) -> f32 {
        self.rest_density
    }
    /// Mass of one particle, kg.
    pub fn particle_mass_kg(&self) -> f32 {
        self.mass_kg
    }
    pub fn kernels(&self) -> &Kernels {
        &self.kernels
    }

    /// Adds particles directly (tests, benchmarks).
    pub fn add_particles(&mut self, positions: &[Vec3], velocity: Vec3) {
        assert!(
            positions.iter().all(|p| p.is_finite()) && velocity.is_finite(),
            "particles must be finite"
        );
        self.positions.extend_from_slice(positions);
        self.velocities
            .extend(std::iter::repeat_n(velocity, positions.len()));
    }

    /// A hash of the particle state (positions and velocities, bit for bit).
    pub fn state_hash(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for (p, v) in self.positions.iter().zip(&self.velocities) {
            for x in [p.x, p.y, p.z, v.x, v.y, v.z] {
                h ^= x.to_bits() as u64;
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        }
        h
    }

    /// Advances the wind by `dt_s`; fills `sensors.forces` with the mean force on each sensor.
    pub fn step(
        &mut self,
        dt_s: f32,
        ambient: &AmbientWind,
        time_s: f32,
        sensors: &mut SensorSet,
    ) -> StepStats {
        assert!(
            dt_s > 0.0 && dt_s.is_finite(),
            "SPH step needs a positive dt, got {dt_s}"
        );
        let t_start = Instant::now();
        let mut stats = StepStats::default();
        sensors.update_geometry(&self.kernels, &mut self.geometry_grid);
        self.sensor_acc.clear();
        self.sensor_acc.resize(sensors.len(), [0.0; 3]);
        self.inflow = None;
        self.box_frame = None;
        self.wind_now = Some(ambient.at_time(time_s));
        if self.open {
            if self.params.formulation == Formulation::Box {
                stats.retired = self.retire_box(ambient);
                stats.emitted = self.emit(dt_s, ambient, time_s);
                self.box_frame = self.box_frame(ambient, time_s);
            } else {
                stats.retired = self.retire(dt_s, ambient, time_s);
                stats.emitted = self.emit(dt_s, ambient, time_s);
                self.inflow = self.inflow_buffer(ambient, time_s);
            }
        }
        self.partition_active(ambient);
        stats.active = self.n_active;
        let ambient_speed = match (self.inflow, self.box_frame) {
            (Some((_, _, v)), _) => v.length(),
            (None, Some(b)) => b.wind_speed_m_s,
            _ => 0.0,
        };
        let n_sub = self.substep_count(dt_s, ambient_speed, sensors);
        let dts = dt_s / n_sub as f32;
        let mut on_wind = [0.0f64; 3];
        for s in 0..n_sub {
            let t0 = s as f32 * dts;
            self.place_sensors(sensors, t0, t0 + dts);
            let t = Instant::now();
            self.sort();
            stats.sort_s += t.elapsed().as_secs_f64();
            let t = Instant::now();
            self.search(sensors);
            stats.search_s += t.elapsed().as_secs_f64();
            let t = Instant::now();
            self.forces(sensors, &mut stats);
            stats.forces_s += t.elapsed().as_secs_f64();
            let t = Instant::now();
            self.integrate(dts, sensors);
            stats.integrate_s += t.elapsed().as_secs_f64();
            let w = dts as f64 / dt_s as f64;
            for c in &self.chunks[..self.n_active.div_ceil(CHUNK)] {
                for &(k, f) in &c.sensor_forces {
                    let a = &mut self.sensor_acc[k as usize];
                    a[0] += f.x as f64 * w;
                    a[1] += f.y as f64 * w;
                    a[2] += f.z as f64 * w;
                }
                for &(k, j) in &c.impulses {
                    let a = &mut self.sensor_acc[k as usize];
                    a[0] += j.x as f64 / dt_s as f64;
                    a[1] += j.y as f64 / dt_s as f64;
                    a[2] += j.z as f64 / dt_s as f64;
                }
                let per_axis = c.wind_from_sensors.iter().zip(&c.wind_impulse);
                for (a, (&from_sensors, &impulse)) in on_wind.iter_mut().zip(per_axis) {
                    *a += from_sensors * w + impulse / dt_s as f64;
                }
                stats.collisions += c.collisions;
                stats.crossings += c.crossings;
            }
            let used = &self.chunks[..self.n_active.div_ceil(CHUNK)];
            self.last_max_accel = used.iter().map(|c| c.max_accel).fold(0.0, f32::max);
            self.last_max_approach = used.iter().map(|c| c.max_approach).fold(0.0, f32::max);
            self.last_max_sensor_rel = used.iter().map(|c| c.max_sensor_rel).fold(0.0, f32::max);
        }
        self.advance_far_wake(dt_s);
        for (f, a) in sensors.forces.iter_mut().zip(&self.sensor_acc) {
            *f = Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32);
        }
        stats.force_on_wind_from_sensors_n = on_wind;
        stats.substeps = n_sub;
        stats.particles = self.positions.len();
        stats.total_s = t_start.elapsed().as_secs_f64();
        self.total_crossings += stats.crossings;
        self.last_stats = stats.clone();
        stats
    }

    /// Sub-steps for this step: the largest sub-step that meets three bounds, each measured with
    /// `kitefest bench sph-stability` (a stream of this preset past a held plate, docs/RESULTS.md
    /// section 4) and taken at half or less of where the stream blew up:
    /// - acoustic (Monaghan 1992): dt (c + v_approach) / h <= `cfl`, v_approach the largest speed
    ///   at which two neighbours approached in the last sub-step (a Lagrangian method advects a
    ///   uniform stream exactly, so the wind speed itself does not enter). Measured stable up to
    ///   dt c / h = 1.07 with a slow flow; default 0.5.
    /// - flow past the sheet: dt v_rel / h <= `flow_courant`, v_rel the largest speed of a wind
    ///   particle relative to a sensor it interacted with in the last sub-step, and at least the
    ///   ambient wind plus the fastest sensor (the stream that is about to arrive). A particle
    ///   that moves too far into the sensors' kernel between two force evaluations is thrown back
    ///   too hard: measured stable at dt v / h = 0.35 and unstable from 0.42 with c = 4 m/s; with
    ///   c = 16 m/s stable at (dt c / h, dt v / h) = (0.56, 0.28), unstable at (0.70, 0.35).
    ///   Default 0.2 (with cfl 0.5 the pair stays inside the measured stable point).
    /// - force: dt <= 0.25 sqrt(d / a_max) (Monaghan 1992, d the smoothing length).
    ///
    /// The distance check (5.2) is a swept test over the sub-step (see `integrate`), so it needs no
    /// bound of its own.
    fn substep_count(&self, dt_s: f32, ambient_speed_m_s: f32, sensors: &SensorSet) -> u32 {
        if let Some(n) = self.fixed_substeps {
            return n.max(1);
        }
        let p = &self.params;
        let v_sensor = sensors
            .velocities
            .iter()
            .map(|v| v.length())
            .fold(0.0, f32::max);
        let h = self.kernels.h_m;
        let mut dt_max = p.cfl * h / (p.sound_speed_m_s + self.last_max_approach);
        if !sensors.is_empty() {
            let v_rel = self.last_max_sensor_rel.max(ambient_speed_m_s + v_sensor);
            if v_rel > 0.0 {
                dt_max = dt_max.min(p.flow_courant * h / v_rel);
            }
        }
        if self.last_max_accel > 0.0 {
            dt_max = dt_max.min(0.25 * (p.spacing_m / self.last_max_accel).sqrt());
        }
        ((dt_s / dt_max).ceil() as u32).clamp(1, p.max_substeps)
    }

    /// Sensor positions at the start and end of the sub-step (moving at their velocities), unless
    /// they were placed from the same inputs, bit for bit, last time (static walls).
    fn place_sensors(&mut self, sensors: &SensorSet, t0: f32, t1: f32) {
        let times = [t0, t1];
        let inputs = [
            Part::Vec3s(&sensors.positions),
            Part::Vec3s(&sensors.velocities),
            Part::Vec3s(&sensors.normals),
            Part::Vec3s(&sensors.normal_rates),
            Part::F32s(&times),
        ];
        if self.placed_from.matches(&inputs) {
            return;
        }
        self.placed_from.set(&inputs);
        self.sensor_x0.clear();
        self.sensor_x1.clear();
        for (x, v) in sensors.positions.iter().zip(&sensors.velocities) {
            self.sensor_x0.push(*x + *v * t0);
            self.sensor_x1.push(*x + *v * t1);
        }
        self.sensor_n0.clear();
        self.sensor_n1.clear();
        for k in 0..sensors.len() {
            self.sensor_n0.push(sensors.normal_at(k, t0));
            self.sensor_n1.push(sensors.normal_at(k, t1));
        }
    }
}
