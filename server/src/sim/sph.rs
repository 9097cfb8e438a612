//! WCSPH wind (thesis 5.1; Mueller et al. 2003) that follows the kites, coupled to them through
//! one layer of sensor particles ([`super::akinci`]).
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
//! ## Air's magnitude (why the thesis' table 7.3 is not used as it stands)
//! Table 7.3 gives a rest density of 1000 kg/m^3 and 0.001 kg particles: a liquid. The thesis'
//! emitter (200 particles a step at 8 m/s over about a square metre) makes a stream of a few
//! kg/m^3, far below that rest density, so `p = k (rho - rho_0)` would be a strong suction
//! everywhere (or, clamped, zero). We keep the thesis' emitter (200 particles a step at 8 m/s and
//! 1/60 s, at most 30 000 alive) and match the *mass* to air instead: the emitter lays particles
//! on a lattice of spacing `d`, each of mass `rho_air d^3`, so the stream's density and momentum
//! flux are air's (1.21 kg/m^3, rho v^2) and forces on the sensors come out in air's magnitude
//! without any force scale. The rest density rho_0 is the Poly6 density of that lattice, so the
//! undisturbed stream is at zero gauge pressure.
//!
//! Pressure is `p = B ((rho / rho_0)^gamma - 1)`, clamped at zero (the stream is a free jet in
//! ambient air: suction would make it contract like a liquid with surface tension). For the wind,
//! gamma = 1 and B = rho_0 c^2, i.e. the thesis' `k (rho - rho_0)` with k = c^2. The sound speed c
//! is artificial (WCSPH): at Mach v/c = 0.5 the stagnation pressure is off by M^2/4 = 6 %, and
//! the step stays affordable.
//!
//! Gravity does not act on the wind: in the atmosphere it is balanced by the ambient pressure
//! gradient, which a finite stream cannot represent.

use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;

use super::akinci::{crossing, Coupling, SensorSet};
use super::grid::{NeighbourGrid, Stencil};
use super::kernels::Kernels;
use super::sph_pairs::{neighbours, pair_forces, Coords, Packed, PairConsts, PairIsa};
use super::wind::AmbientWind;

/// Particles per parallel work unit; fixed so results do not depend on the thread count.
const CHUNK: usize = 512;

/// Parameters of the SPH wind. [`SphParams::thesis`] is the thesis' preset, air-matched.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SphParams {
    /// N_fluid, most wind particles alive at once (table 7.3: 30 000).
    pub max_particles: usize,
    /// d, emitter lattice spacing, m. Default: the spacing at which a square emitter of
    /// `emitter_side_m` lays 200 particles a step at 8 m/s and 1/60 s (7.2).
    pub spacing_m: f32,
    /// h / d: kernel support radius over the spacing (2: about 33 neighbours).
    pub support_over_spacing: f32,
    /// Density of the air the stream stands for, kg/m^3; sets the particle mass rho_air d^3.
    pub air_density_kg_m3: f32,
    /// c, artificial sound speed, m/s; with gamma = 1 the thesis' k_press = c^2.
    pub sound_speed_m_s: f32,
    /// gamma of the pressure law (1: the thesis' linear law).
    pub exponent: f32,
    /// mu of eq. 5.6, kg/(m s) (table 7.3: 0.01).
    pub viscosity: f32,
    /// alpha of Monaghan's artificial viscosity between wind particles (1992). Eq. 5.6 at the
    /// thesis' mu leaves the sound waves of WCSPH undamped: the stream heats up (particle speeds
    /// spread by 2 m/s within a second); a bulk viscosity that acts only between approaching
    /// particles damps them without making the wind as viscous as honey.
    pub artificial_viscosity: f32,
    /// sigma, wind-kite friction coefficient of 5.17/5.18 (table 7.4: 1.0; see `thesis()` for
    /// the default).
    pub sensor_friction: f32,
    /// Whether the sensor pressure (5.15) pushes along the sheet's normal (true) or, as the
    /// thesis writes it, along the line from sensor to particle (false). See `thesis()`.
    pub sensor_pressure_along_normal: bool,
    /// c_s in the friction's viscous factor, m/s (thesis 5.3: 90).
    pub friction_sound_speed_m_s: f32,
    /// Acoustic Courant number: sub-step <= cfl * h / (c + v_approach), v_approach the largest
    /// speed at which two neighbours approach (see `SphWind::substep_count`).
    pub cfl: f32,
    /// Flow Courant number past the sheet: sub-step <= flow_courant * h / v_rel, v_rel the
    /// largest speed of a wind particle relative to a sensor (see `SphWind::substep_count`).
    pub flow_courant: f32,
    /// Upper bound on sub-steps per step (bounds the cost of a step).
    pub max_substeps: u32,
    /// Side of the emitter's square, m, around the kites' cross-section.
    pub emitter_side_m: f32,
    /// Distance of the emitter upstream of the most upstream kite, m.
    pub emitter_upstream_m: f32,
    /// Depth of the inflow buffer behind the emitter plane, m: particles there move with the
    /// ambient wind whatever the forces. Without it the emitter is a subsonic inflow that fixes
    /// both the density and the speed: a pressure wave from the kite (sound outruns the wind
    /// upstream) slows the newest layers, the next layer lands too close, and the pile-up feeds
    /// itself (measured: the stream's speeds spread by 2 m/s within a second at c = 16 m/s).
    pub inflow_buffer_m: f32,
    /// Particles are retired beyond this distance downstream of the last kite, m.
    pub region_downstream_m: f32,
    /// Particles further than this downstream of the last kite, or outside the region's box
    /// behind it, form the *far wake*: they move on at their velocity without SPH. Nothing there
    /// can act on a kite (it is downstream); the stream is still drawn to its full length.
    /// Infinity makes every particle SPH.
    pub active_downstream_m: f32,
    /// SPH particles are kept this far outside the emitter's cross-section, m; upstream of the
    /// last kite particles beyond it are retired, behind it they join the far wake.
    pub region_margin_m: f32,
    /// Emitter jitter, share of the spacing (seeded).
    pub jitter: f32,
}

impl Default for SphParams {
    fn default() -> Self {
        Self::thesis()
    }
}

impl SphParams {
    /// Table 7.3 and 7.2's emitter, with the mass matched to air (see the module doc).
    pub fn thesis() -> Self {
        let side = 1.6f32;
        // 200 particles a step: side^2 * v * dt / d^3 = 200 at v = 8 m/s, dt = 1/60 s.
        let d = (side * side * 8.0 / 60.0 / 200.0).cbrt();
        Self {
            max_particles: 30_000,
            spacing_m: d,
            support_over_spacing: 2.0,
            air_density_kg_m3: super::AIR_DENSITY_KG_M3,
            sound_speed_m_s: 16.0,
            exponent: 1.0,
            viscosity: 0.01,
            artificial_viscosity: 0.1,
            // Table 7.4's sigma = 1.0 is physically wrong here: at the 12 cm spacing the friction
            // stops a layer a kernel radius thick (a real boundary layer is millimetres thick), and
            // it made 62 % of a plate's force at 90 deg and an edge-on plate's CD 0.25 (measured,
            // `kitefest bench aero --aero sph --alpha 0 --split --sensor-friction 1`). 0.0025
            // gives the edge-on plate the wind tunnel's CD ~0.015.
            sensor_friction: 0.0025,
            // Pressure on a thin sheet acts along its normal; along sensor-particle lines (the
            // thesis' 5.15) the sheet's edges push in its plane: 0.17 q A tangential at 10 deg.
            sensor_pressure_along_normal: true,
            friction_sound_speed_m_s: 90.0,
            // Half the measured limits (docs/RESULTS.md, section 4; `SphWind::substep_count`).
            cfl: 0.5,
            flow_courant: 0.2,
            max_substeps: 32,
            emitter_side_m: side,
            emitter_upstream_m: 1.5,
            inflow_buffer_m: 2.0 * d,
            // Long enough for the 2.4 s of stream that 30 000 particles are at 200 a step (7.2);
            // at `max_particles` the furthest wake makes room (`retire`).
            region_downstream_m: 24.0,
            active_downstream_m: 3.0,
            region_margin_m: 1.0,
            jitter: 0.02,
        }
    }

    /// h, kernel support radius, m.
    pub fn support_m(&self) -> f32 {
        self.spacing_m * self.support_over_spacing
    }

    /// Mass of a wind particle, kg.
    pub fn particle_mass_kg(&self) -> f32 {
        self.air_density_kg_m3 * self.spacing_m.powi(3)
    }

    fn validate(&self) {
        assert!(
            self.spacing_m > 0.0 && self.support_over_spacing >= 1.0,
            "SPH spacing and support must be positive"
        );
        assert!(
            self.sound_speed_m_s > 0.0 && self.exponent >= 1.0,
            "SPH sound speed and exponent must be positive"
        );
        assert!(
            self.cfl > 0.0
                && self.cfl <= 1.0
                && self.flow_courant > 0.0
                && self.flow_courant <= 1.0
                && self.max_substeps >= 1,
            "SPH cfl and flow_courant in (0, 1], max_substeps >= 1"
        );
    }
}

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
    sen_start: Vec<u32>,
    sen: Vec<u32>,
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
    /// Instruction set of the pair loops ([`PairIsa::detect`] by default; `Scalar` forces the
    /// portable path, whose results differ from the SIMD one by float rounding).
    pub isa: PairIsa,
    /// Particles: the SPH ones first (`..n_active`), then the far wake.
    positions: Vec<Vec3>,
    velocities: Vec<Vec3>,
    n_active: usize,
    densities: Vec<f32>,
    /// p / rho^2 per particle, m^5 / (kg s^2).
    pressure_terms: Vec<f32>,
    accels: Vec<Vec3>,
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
    sensor_x0: Vec<Vec3>,
    sensor_x1: Vec<Vec3>,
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
            isa: PairIsa::detect(),
            positions: Vec::new(),
            velocities: Vec::new(),
            n_active: 0,
            densities: Vec::new(),
            pressure_terms: Vec::new(),
            accels: Vec::new(),
            packed: Vec::new(),
            coords: Coords::default(),
            scratch: Vec::new(),
            scratch_b: Vec::new(),
            grid: NeighbourGrid::new(),
            stencil: None,
            sensor_stencil: None,
            sensor_grid: NeighbourGrid::new(),
            sensor_x0: Vec::new(),
            sensor_x1: Vec::new(),
            sensor_n0: Vec::new(),
            sensor_n1: Vec::new(),
            sensor_acc: Vec::new(),
            chunks: Vec::new(),
            focus: Vec::new(),
            emit_accum_m: 0.0,
            primed: false,
            inflow: None,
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
        let mut sensor_scratch = std::mem::take(&mut self.sensor_grid);
        sensors.update_geometry(&self.kernels, &mut sensor_scratch);
        self.sensor_grid = sensor_scratch;
        self.sensor_acc.clear();
        self.sensor_acc.resize(sensors.len(), [0.0; 3]);
        self.inflow = None;
        if self.open {
            stats.retired = self.retire(dt_s, ambient, time_s);
            stats.emitted = self.emit(dt_s, ambient, time_s);
            if let Some(r) = self.region(ambient) {
                let v = ambient.velocity_at(r.emitter_centre(), time_s);
                self.inflow = Some((r.u, r.s_emit + self.params.inflow_buffer_m, v));
            }
        }
        self.partition_active(ambient);
        stats.active = self.n_active;
        let ambient_speed = self.inflow.map_or(0.0, |(_, _, v)| v.length());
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
                for a in 0..3 {
                    on_wind[a] += c.wind_from_sensors[a] * w + c.wind_impulse[a] / dt_s as f64;
                }
                stats.collisions += c.collisions;
                stats.crossings += c.crossings;
            }
            let used = &self.chunks[..self.n_active.div_ceil(CHUNK)];
            self.last_max_accel = used.iter().map(|c| c.max_accel).fold(0.0, f32::max);
            self.last_max_approach = used.iter().map(|c| c.max_approach).fold(0.0, f32::max);
            self.last_max_sensor_rel = used.iter().map(|c| c.max_sensor_rel).fold(0.0, f32::max);
        }
        // The far wake moves on ballistically.
        for (x, v) in self.positions[self.n_active..]
            .iter_mut()
            .zip(&self.velocities[self.n_active..])
        {
            *x += *v * dt_s;
        }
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

    /// Sensor positions at the start and end of the sub-step (moving at their velocities).
    fn place_sensors(&mut self, sensors: &SensorSet, t0: f32, t1: f32) {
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

    /// Counting sort into cells and permutation of the particle arrays into cell order.
    fn sort(&mut self) {
        let h = self.kernels.h_m;
        // Cells of h/2: the trimmed row ranges then hold about 2.5 times the neighbours, against 6.5
        // times for cells of h.
        let n = self.n_active;
        self.grid.build(&self.positions[..n], 0.5 * h);
        let order = &self.grid.sorted;
        self.packed.resize(n, Packed::default());
        let (pos, vel) = (&self.positions, &self.velocities);
        self.packed
            .par_iter_mut()
            .with_min_len(4096)
            .zip(order.par_iter())
            .for_each(|(d, &o)| {
                d.x = pos[o as usize];
                d.v = vel[o as usize];
            });
        let packed = &self.packed;
        self.positions[..n]
            .par_iter_mut()
            .with_min_len(4096)
            .zip(self.velocities[..n].par_iter_mut())
            .zip(packed.par_iter())
            .for_each(|((x, v), p)| {
                *x = p.x;
                *v = p.v;
            });
        if self.isa != PairIsa::Scalar {
            self.coords.fill(&self.positions[..n]);
        }
        // After the permutation a range of `sorted` is a range of particles.
        for (i, s) in self.grid.sorted.iter_mut().enumerate() {
            *s = i as u32;
        }
        let n_chunks = n.div_ceil(CHUNK);
        if self.chunks.len() < n_chunks {
            self.chunks.resize_with(n_chunks, Chunk::default);
        }
        self.densities.resize(n, 0.0);
        self.pressure_terms.resize(n, 0.0);
        self.accels.resize(n, Vec3::ZERO);
    }

    /// Neighbour lists (wind particles and sensors within h of each particle, the particle itself
    /// included) and, from the same distances, the density with sensor volumes (5.4, 5.14) and
    /// the pressure term p / rho^2.
    fn search(&mut self, sensors: &SensorSet) {
        let n = self.n_active;
        let n_chunks = n.div_ceil(CHUNK);
        self.sensor_grid.build(&self.sensor_x0, self.kernels.h_m);
        let k = self.kernels;
        let m = self.mass_kg;
        let rho0 = self.rest_density;
        let b = rho0 * self.params.sound_speed_m_s.powi(2) / self.params.exponent;
        let gamma = self.params.exponent;
        let pos = &self.positions;
        let coords = &self.coords;
        let isa = self.isa;
        let grid = &self.grid;
        let sgrid = &self.sensor_grid;
        let sx = &self.sensor_x0;
        let vol = &sensors.volumes;
        let h2 = k.h2;
        if self.stencil.as_ref().is_none_or(|(c, _)| *c != grid.cell_m) {
            self.stencil = Some((grid.cell_m, Stencil::new(k.h_m, grid.cell_m)));
        }
        let stencil = &self.stencil.as_ref().expect("stencil just built").1;
        if self
            .sensor_stencil
            .as_ref()
            .is_none_or(|(c, _)| *c != sgrid.cell_m)
        {
            self.sensor_stencil = Some((sgrid.cell_m, Stencil::new(k.h_m, sgrid.cell_m)));
        }
        let sensor_stencil = &self.sensor_stencil.as_ref().expect("stencil just built").1;
        self.chunks[..n_chunks]
            .par_iter_mut()
            .zip(self.densities[..n].par_chunks_mut(CHUNK))
            .zip(self.pressure_terms[..n].par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(ci, ((ch, rho), pt))| {
                ch.nbr_start.clear();
                ch.sen_start.clear();
                ch.sen.clear();
                let mut len = 0usize;
                let lo = ci * CHUNK;
                for li in 0..rho.len() {
                    let xi = pos[lo + li];
                    ch.nbr_start.push(len as u32);
                    // Sum of (h^2 - r^2)^3 over the particles within h (5.4; itself included).
                    let sum_w = neighbours(
                        isa,
                        grid,
                        stencil,
                        coords,
                        pos,
                        xi,
                        h2,
                        &mut ch.nbr,
                        &mut len,
                    );
                    ch.sen_start.push(ch.sen.len() as u32);
                    let sen = &mut ch.sen;
                    let mut sum_s = 0.0;
                    sgrid.for_each_range_stencil(xi, sensor_stencil, |s, e| {
                        for &kk in &sgrid.sorted[s..e] {
                            let r2 = (xi - sx[kk as usize]).length_squared();
                            if r2 < h2 {
                                sen.push(kk);
                                sum_s += vol[kk as usize] * k.poly6_r2(r2);
                            }
                        }
                    });
                    let r = m * k.poly6_alpha1 * sum_w + rho0 * sum_s;
                    let p = if gamma == 1.0 {
                        b * (r / rho0 - 1.0)
                    } else {
                        b * ((r / rho0).powf(gamma) - 1.0)
                    };
                    rho[li] = r;
                    pt[li] = p.max(0.0) / (r * r);
                }
                ch.nbr_start.push(len as u32);
                ch.sen_start.push(ch.sen.len() as u32);
            });
        let (rho, pt) = (&self.densities, &self.pressure_terms);
        self.packed
            .par_iter_mut()
            .with_min_len(4096)
            .enumerate()
            .for_each(|(i, p)| {
                p.rho = rho[i];
                p.pt = pt[i];
            });
    }

    /// Accelerations from pressure (5.5), viscosity (5.6) and the sensors (5.15, 5.17); the
    /// sensors' reactions (5.16, 5.19) are recorded per chunk.
    fn forces(&mut self, sensors: &SensorSet, stats: &mut StepStats) {
        let n = self.n_active;
        let k = self.kernels;
        let m = self.mass_kg;
        let mu = self.params.viscosity;
        let g = self.gravity;
        // Monaghan's Pi_ij = -nu (v_ij . x_ij) / (|x_ij|^2 + eps h^2), nu = 2 alpha h c / (rho_i + rho_j).
        let av = 2.0 * self.params.artificial_viscosity * k.h_m * self.params.sound_speed_m_s;
        let av_eps = 0.01 * k.h2;
        let coupling = Coupling::new(&self.params, self.rest_density);
        let rho0 = self.rest_density;
        let pk = &self.packed;
        let sx = &self.sensor_x0;
        let sv = &sensors.velocities;
        let sn = &sensors.normals;
        let vol = &sensors.volumes;
        let pc = PairConsts {
            h: k.h_m,
            spiky_c: k.spiky_grad_c,
            visc_c: k.visc_lap_c,
            m,
            av,
            av_eps,
        };
        let isa = self.isa;
        let n_chunks = n.div_ceil(CHUNK);
        self.accels[..n]
            .par_chunks_mut(CHUNK)
            .zip(self.chunks[..n_chunks].par_iter_mut())
            .enumerate()
            .for_each(|(ci, (acc, ch))| {
                ch.sensor_forces.clear();
                ch.wind_from_sensors = [0.0; 3];
                let mut max_a = 0.0f32;
                let mut max_app = 0.0f32;
                let mut max_rel = 0.0f32;
                for li in 0..acc.len() {
                    let i = ci * CHUNK + li;
                    let Packed {
                        x: xi,
                        rho: rhoi,
                        v: vi,
                        pt: pti,
                    } = pk[i];
                    let list = &ch.nbr[ch.nbr_start[li] as usize..ch.nbr_start[li + 1] as usize];
                    let (mut a, visc, app) = pair_forces(isa, pk, i, list, &pc);
                    max_app = max_app.max(app);
                    a += visc * (mu / rhoi);
                    let mut f_s = Vec3::ZERO;
                    for &s in &ch.sen[ch.sen_start[li] as usize..ch.sen_start[li + 1] as usize] {
                        let su = s as usize;
                        let r = xi - sx[su];
                        let len = r.length();
                        max_rel = max_rel.max((vi - sv[su]).length());
                        let f = coupling.force_on_wind(
                            &k,
                            r,
                            len,
                            vi - sv[su],
                            sn[su],
                            rho0 * vol[su],
                            m,
                            rhoi,
                            pti,
                        );
                        f_s += f;
                        ch.sensor_forces.push((s, -f));
                    }
                    for c in 0..3 {
                        ch.wind_from_sensors[c] += f_s[c] as f64;
                    }
                    a += f_s / m;
                    max_a = max_a.max(a.length());
                    acc[li] = a + g;
                }
                ch.max_accel = max_a;
                ch.max_approach = max_app;
                ch.max_sensor_rel = max_rel;
            });
        for c in &self.chunks[..n_chunks] {
            stats.neighbour_pairs +=
                (c.nbr_start[c.nbr_start.len() - 1] as usize - (c.nbr_start.len() - 1)) as u64;
            stats.sensor_pairs += c.sen.len() as u64;
        }
    }

    /// Symplectic Euler, then the distance check against the sensor sheet (5.2): a particle that
    /// would pass a sensor's plane within its patch stops on its own side, with its normal velocity
    /// relative to the sensor removed; that momentum goes to the sensor.
    ///
    /// The check is swept: `crossing` tests where the particle meets the plane, and the sensors
    /// looked up around the end point are all those within the particle's move plus the largest
    /// sensor move and patch, which holds every sensor whose patch the particle can pass through
    /// during the sub-step, however long the move.
    fn integrate(&mut self, dts: f32, sensors: &SensorSet) {
        let n = self.n_active;
        let n_chunks = n.div_ceil(CHUNK);
        self.sensor_grid.build(&self.sensor_x1, self.kernels.h_m);
        let sgrid = &self.sensor_grid;
        let (sx0, sx1) = (&self.sensor_x0, &self.sensor_x1);
        let (sn0, sn1) = (&self.sensor_n0, &self.sensor_n1);
        let sv = &sensors.velocities;
        let patch = &sensors.patch_radius_m;
        let reach = patch.iter().copied().fold(0.0f32, f32::max)
            + dts * sv.iter().map(|v| v.length()).fold(0.0f32, f32::max);
        let m = self.mass_kg;
        let offset = 1e-3 * self.params.spacing_m;
        let acc = &self.accels;
        let inflow = self.inflow;
        self.positions[..n]
            .par_chunks_mut(CHUNK)
            .zip(self.velocities[..n].par_chunks_mut(CHUNK))
            .zip(self.chunks[..n_chunks].par_iter_mut())
            .enumerate()
            .for_each(|(ci, ((xs, vs), ch))| {
                ch.impulses.clear();
                ch.wind_impulse = [0.0; 3];
                ch.collisions = 0;
                ch.crossings = 0;
                for li in 0..xs.len() {
                    let i = ci * CHUNK + li;
                    let x0 = xs[li];
                    let mut v = match inflow {
                        Some((u, s_end, v_amb)) if x0.dot(u) < s_end => v_amb,
                        _ => vs[li] + acc[i] * dts,
                    };
                    let mut x1 = x0 + v * dts;
                    if !sgrid.is_empty() {
                        let mut corrected = false;
                        // Up to three passes: a correction against one sensor may meet another's plane.
                        for _ in 0..3 {
                            let mut hit = None;
                            sgrid.for_each_range(x1, reach + (x1 - x0).length(), |s, e| {
                                for &k in &sgrid.sorted[s..e] {
                                    let k = k as usize;
                                    if hit.is_none() {
                                        if let Some(c) = crossing(
                                            x0, x1, sx0[k], sx1[k], sn0[k], sn1[k], patch[k],
                                        ) {
                                            hit = Some((k, c));
                                        }
                                    }
                                }
                            });
                            let Some((k, (d0, d1))) = hit else { break };
                            let nk = sn1[k];
                            x1 += (offset.copysign(d0) - d1) * nk;
                            let vn = (v - sv[k]).dot(nk);
                            if vn * d0 < 0.0 {
                                let dv = -vn * nk;
                                v += dv;
                                ch.impulses.push((k as u32, -m * dv));
                                for c in 0..3 {
                                    ch.wind_impulse[c] += (m * dv[c]) as f64;
                                }
                            }
                            ch.collisions += 1;
                            corrected = true;
                        }
                        // Unmoved, the end point was just checked against the same sensors.
                        let mut crossed = false;
                        if corrected {
                            sgrid.for_each_range(x1, reach + (x1 - x0).length(), |s, e| {
                                for &k in &sgrid.sorted[s..e] {
                                    let k = k as usize;
                                    crossed |=
                                        crossing(x0, x1, sx0[k], sx1[k], sn0[k], sn1[k], patch[k])
                                            .is_some();
                                }
                            });
                        }
                        ch.crossings += crossed as u64;
                    }
                    xs[li] = x1;
                    vs[li] = v;
                }
            });
    }

    /// Stable partition: SPH particles (upstream of the far wake) first, the far wake after.
    /// The SPH particles are those inside the region's box and upstream of `active_downstream_m`
    /// behind the last kite; the rest (downstream, or thrown sideways out of the box behind the
    /// kites) are the ballistic far wake. With `active_downstream_m` infinite every particle is
    /// SPH.
    fn partition_active(&mut self, ambient: &AmbientWind) {
        let n = self.positions.len();
        let region = match self.region(ambient) {
            Some(r) if self.open => r,
            _ => {
                self.n_active = n;
                return;
            }
        };
        self.scratch.clear();
        self.scratch_b.clear();
        let mut w = 0;
        for r in 0..n {
            let (x, v) = (self.positions[r], self.velocities[r]);
            let sph = if self.params.active_downstream_m.is_finite() {
                x.dot(region.u) <= region.s_active && region.contains(x)
            } else {
                true
            };
            if sph {
                self.positions[w] = x;
                self.velocities[w] = v;
                w += 1;
            } else {
                self.scratch.push(x);
                self.scratch_b.push(v);
            }
        }
        self.positions[w..].copy_from_slice(&self.scratch);
        self.velocities[w..].copy_from_slice(&self.scratch_b);
        self.n_active = w;
    }

    /// Retires particles outside the region around the kites (and below the ground); returns how
    /// many.
    ///
    /// Behind the last kite only the far end of the region (and the ground) retires: the wake
    /// spreads sideways past the kite, and retiring it at the region's sides kept only a fifth of
    /// the 2.4 s of stream the region holds (measured: 6 200 particles of 30 000 in
    /// `thesis-single`). What leaves the box behind the kites is ballistic far wake
    /// (`partition_active`), so it costs no SPH and does not stretch the grid (measured: keeping
    /// such particles in SPH made the grid 600 000 cells for 7 000 particles).
    ///
    /// At `max_particles` the wake furthest downstream makes room for this step's layers, so the
    /// inflow never misses a layer while there is wake to drop.
    fn retire(&mut self, dt_s: f32, ambient: &AmbientWind, time_s: f32) -> usize {
        let Some(region) = self.region(ambient) else {
            return 0;
        };
        // The last kite's plane.
        let s_wake = self
            .focus
            .iter()
            .map(|f| f.dot(region.u))
            .fold(f32::NEG_INFINITY, f32::max);
        let (u, s_end) = (region.u, region.s_end);
        let keep = |p: Vec3| {
            let s = p.dot(u);
            region.contains(p) || (s > s_wake && s <= s_end && p.y >= 0.0)
        };
        let before = self.positions.len();
        let mut w = 0;
        for r in 0..before {
            let p = self.positions[r];
            if p.is_finite() && self.velocities[r].is_finite() && keep(p) {
                self.positions[w] = p;
                self.velocities[w] = self.velocities[r];
                w += 1;
            }
        }
        self.positions.truncate(w);
        self.velocities.truncate(w);
        // This step's layers (as `emit` will lay them).
        let d = self.params.spacing_m;
        let speed = ambient
            .velocity_at(region.emitter_centre(), time_s)
            .dot(u)
            .max(0.0);
        let layers = ((self.emit_accum_m + speed * dt_s) / d).floor() as usize;
        let (na, nb) = layer_dims(&region, d);
        let over = (w + layers * na * nb).saturating_sub(self.params.max_particles);
        if over > 0 {
            let mut wake: Vec<(f32, usize)> = (0..w)
                .map(|i| (self.positions[i].dot(u), i))
                .filter(|&(s, _)| s > s_wake)
                .collect();
            let drop = over.min(wake.len());
            if drop > 0 {
                let k = wake.len() - drop;
                wake.select_nth_unstable_by(k, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                let mut gone = vec![false; w];
                for &(_, i) in &wake[k..] {
                    gone[i] = true;
                }
                let mut kept = 0;
                for r in 0..w {
                    if !gone[r] {
                        self.positions[kept] = self.positions[r];
                        self.velocities[kept] = self.velocities[r];
                        kept += 1;
                    }
                }
                self.positions.truncate(kept);
                self.velocities.truncate(kept);
            }
        }
        before - self.positions.len()
    }

    /// Emits whole lattice layers at the emitter plane as the ambient wind carries the previous
    /// ones away (so the density is the lattice's whatever the speed and step); returns how many.
    fn emit(&mut self, dt_s: f32, ambient: &AmbientWind, time_s: f32) -> usize {
        let Some(region) = self.region(ambient) else {
            return 0;
        };
        let d = self.params.spacing_m;
        let centre = region.emitter_centre();
        let wind = ambient.velocity_at(centre, time_s);
        let speed = wind.dot(region.u).max(0.0);
        let before = self.positions.len();
        // `emit_accum_m` is how far the newest layer has come from the emitter plane at the start
        // of the step; a layer emitted now starts `v dt` short of where it must be at the step's
        // end, so that every layer is one spacing behind the previous one.
        if !self.primed {
            // Fill from the emitter to just upstream of the kites, so they meet the wind at once.
            self.primed = true;
            self.emit_accum_m = 0.0;
            let mut s = 0.0;
            while s < region.s_kite - 2.0 * d {
                self.emit_layer(&region, s, ambient, time_s);
                s += d;
            }
        }
        let travel = speed * dt_s;
        self.emit_accum_m += travel;
        while self.emit_accum_m >= d {
            self.emit_accum_m -= d;
            self.emit_layer(&region, self.emit_accum_m - travel, ambient, time_s);
        }
        self.positions.len() - before
    }

    fn emit_layer(&mut self, region: &Region, s: f32, ambient: &AmbientWind, time_s: f32) {
        let d = self.params.spacing_m;
        let (na, nb) = layer_dims(region, d);
        if self.positions.len() + na * nb > self.params.max_particles {
            return;
        }
        let j = self.params.jitter * d;
        for ib in 0..nb {
            for ia in 0..na {
                let a = region.a0 + (ia as f32 + 0.5) * d + j * self.uniform();
                let b = region.b0 + (ib as f32 + 0.5) * d + j * self.uniform();
                let ss = s + j * self.uniform();
                let p = region.point(region.s_emit + ss, a, b);
                self.positions.push(p);
                self.velocities.push(ambient.velocity_at(p, time_s));
            }
        }
    }

    /// Uniform in [-1, 1) (splitmix64).
    fn uniform(&mut self) -> f32 {
        self.rng = self.rng.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.rng;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        ((z >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }

    fn region(&self, ambient: &AmbientWind) -> Option<Region> {
        if self.focus.is_empty() {
            return None;
        }
        let u = ambient.direction().normalize_or(Vec3::X);
        let e1 = Vec3::Y.cross(u).normalize_or(Vec3::Z);
        let e2 = u.cross(e1);
        let p = &self.params;
        let (mut s0, mut s1) = (f32::INFINITY, f32::NEG_INFINITY);
        let (mut a0, mut a1, mut b0, mut b1) = (
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
        );
        for f in &self.focus {
            s0 = s0.min(f.dot(u));
            s1 = s1.max(f.dot(u));
            a0 = a0.min(f.dot(e1));
            a1 = a1.max(f.dot(e1));
            b0 = b0.min(f.dot(e2));
            b1 = b1.max(f.dot(e2));
        }
        let half = 0.5 * p.emitter_side_m;
        let s_emit = s0 - p.emitter_upstream_m;
        Some(Region {
            u,
            e1,
            e2,
            s_emit,
            s_kite: p.emitter_upstream_m,
            s_end: s1 + p.region_downstream_m,
            s_active: s1 + p.active_downstream_m,
            a0: a0 - half,
            a1: a1 + half,
            b0: b0 - half,
            b1: b1 + half,
            margin: p.region_margin_m,
            spacing: p.spacing_m,
        })
    }
}

/// Lattice nodes of one emitter layer across and up the emitter's square.
fn layer_dims(region: &Region, d: f32) -> (usize, usize) {
    let na = ((region.a1 - region.a0) / d).round().max(1.0) as usize;
    let nb = ((region.b1 - region.b0) / d).round().max(1.0) as usize;
    (na, nb)
}

/// The emitter's frame and the box around the kites in which particles live.
struct Region {
    /// Along the wind, across it (horizontal), and the third axis.
    u: Vec3,
    e1: Vec3,
    e2: Vec3,
    /// Emitter plane, along `u`, m.
    s_emit: f32,
    /// Distance from the emitter to the first kite, m.
    s_kite: f32,
    /// Retirement plane downstream, along `u`, m.
    s_end: f32,
    /// Start of the far wake, along `u`, m.
    s_active: f32,
    /// Emitter cross-section along e1 and e2, m.
    a0: f32,
    a1: f32,
    b0: f32,
    b1: f32,
    margin: f32,
    spacing: f32,
}

impl Region {
    fn point(&self, s: f32, a: f32, b: f32) -> Vec3 {
        self.u * s + self.e1 * a + self.e2 * b
    }
    fn emitter_centre(&self) -> Vec3 {
        self.point(
            self.s_emit,
            0.5 * (self.a0 + self.a1),
            0.5 * (self.b0 + self.b1),
        )
    }
    fn contains(&self, p: Vec3) -> bool {
        let (s, a, b) = (p.dot(self.u), p.dot(self.e1), p.dot(self.e2));
        p.y >= 0.0
            && s >= self.s_emit - 2.0 * self.spacing
            && s <= self.s_end
            && a >= self.a0 - self.margin
            && a <= self.a1 + self.margin
            && b >= self.b0 - self.margin
            && b <= self.b1 + self.margin
    }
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
