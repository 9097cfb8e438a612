//! [`World`]: every kite, line and the wind of one room, and `step`, the stages of a tick.
//!
//! ## The stages of [`World::step`], in order (each timed, see [`StageTimings`])
//! 1. `inputs`: pilots' hand targets, hand velocities, reel rates and tugs; the gusts of this step.
//! 2. `aero_table`: coefficient-table aerodynamics on the sensor panels of every kite on `plate`
//!    or `okamoto` (both rungs run as an [`AeroTable`](super::aero::table::AeroTable) per face),
//!    and the vortex lattice of every kite on `vlm` ([`super::aero::vlm`]).
//! 3. `wind_sph`: the SPH wind fills the sensor forces of `aero = "sph"` kites.
//! 4. `kites_predict`: each kite gathers its forces and moments (eq. 6.2, 6.3) and predicts its pose.
//! 5. `lines`: each line solves with its kites attached as bodies ([`BodyLink`]).
//! 6. `kites_apply`: each kite takes its line's positional impulse; velocities from the poses.
//! 7. `tails`: tails step from the kites' new poses; their pull acts next step.
//! 8. `quarantine`: a kite or line that is non-finite or breaks a physical invariant (a segment's
//!    strain, a kite's reach from the hand, kinetic energy: [`quarantine`]) is reset to its launch
//!    pose, an event recorded naming the cause and the kite (or the line, when it has none).
//!
//! ## Determinism
//! Kites and lines are stepped in parallel (rayon) only where each item's result depends on that
//! item alone: no float is ever reduced across threads, so any thread count gives the same bits.

use std::time::Instant;

use glam::{Quat, Vec3};
use rayon::prelude::*;

use super::aero::vlm::Wake;
use super::kite::{AeroModel, Kite, KiteMount};
use super::limits::{HAND_SPEED_MAX_M_S, REEL_RATE_MAX_M_S, TUG_DISTANCE_M, TUG_DURATION_S};
use super::line::{BodyLink, Line, LineEnd, LineEnv, LineMethod, LineParams};
use super::quarantine::{self, Bounds, Headroom, ResetCause, Violation};
use super::scene::{KiteSpec, LineSpec, Scene};
use super::wind::ambient::AmbientWind;
use super::wind::sph::akinci::SensorSet;
use super::wind::sph::{SphWind, StepStats};
use super::{KiteId, AIR_DENSITY_KG_M3, GRAVITY_M_S2};

/// What a pilot does this tick (the server converts wire inputs to this).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PilotInput {
    /// Where the hand should go, m; it moves there at a bounded speed.
    pub hand_target: Option<Vec3>,
    /// Hand velocity, m/s, when no target is given.
    pub hand_velocity: Option<Vec3>,
    /// Reel rate, m/s: positive lengthens the line.
    pub reel_rate_m_s: f32,
    /// Tug strength 0..1: a short pull of the hand towards the pilot.
    pub tug: f32,
}

/// Something that happened during a step.
#[derive(Debug, Clone, PartialEq)]
pub enum SimEvent {
    /// A kite's state went non-finite or broke a physical invariant (or its line's did, or
    /// another kite's on it): the kite and its line were reset to the launch pose. `reason` names
    /// the kite or line at fault and the figures.
    KiteReset {
        kite: KiteId,
        cause: ResetCause,
        reason: String,
    },
    /// A line without a kite went non-finite or broke an invariant and was reset.
    LineReset {
        line: String,
        cause: ResetCause,
        reason: String,
    },
}

/// A read-only picture of one kite for snapshots, the CLI and tests.
#[derive(Debug, Clone, PartialEq)]
pub struct KiteView {
    pub id: KiteId,
    pub name: String,
    pub color: String,
    /// Outline polygons in the body frame (origin at the centre of gravity), m.
    pub faces: Vec<Vec<Vec3>>,
    /// Centre of gravity, m.
    pub position: Vec3,
    pub orientation: Quat,
    pub velocity: Vec3,
    /// Hand end of its line.
    pub hand: Vec3,
    /// Line points from the hand to this kite.
    pub line_points: Vec<Vec3>,
    pub line_length_m: f32,
    pub tension_hand_n: f32,
    pub tension_kite_n: f32,
    /// Each tail's points from its attachment to its end.
    pub tails: Vec<Vec<Vec3>>,
}

/// One kite as a snapshot reads it ([`World::for_each_kite_pose`]), borrowed.
pub struct KitePose<'a> {
    pub id: KiteId,
    /// Centre of gravity, m.
    pub position: Vec3,
    pub orientation: Quat,
    /// Hand end of its line.
    pub hand: Vec3,
    /// Line points from the hand to this kite.
    pub line_points: &'a [Vec3],
    pub line_length_m: f32,
    pub tension_hand_n: f32,
    tails: &'a [super::kite::tail::TailBody],
}

impl KitePose<'_> {
    /// Each tail's points from its attachment to its end.
    pub fn tails(&self) -> impl Iterator<Item = &[Vec3]> {
        self.tails.iter().map(|t| t.positions())
    }
}

/// A read-only picture of one line.
#[derive(Debug, Clone, PartialEq)]
pub struct LineView {
    pub name: String,
    pub method: LineMethod,
    /// Nodes from the hand to the far end, m.
    pub points: Vec<Vec3>,
    pub length_m: f32,
    pub tension_hand_n: f32,
    /// Pull on the kite at the far end (or the line's far-end tension without a kite), N.
    pub tension_kite_n: f32,
    /// Kites on it, from the hand outwards.
    pub kites: Vec<KiteId>,
}

/// Names of the stages of a step, in order.
pub const STAGES: [&str; 8] = [
    "inputs",
    "aero_table",
    "wind_sph",
    "kites_predict",
    "lines",
    "kites_apply",
    "tails",
    "quarantine",
];

/// Wall time of each stage: of the last step and summed over all steps, ns.
#[derive(Debug, Clone, Default)]
pub struct StageTimings {
    pub last_ns: [u64; STAGES.len()],
    pub total_ns: [u64; STAGES.len()],
    pub steps: u64,
}

impl StageTimings {
    /// (stage name, share of the summed time) for every stage.
    pub fn shares(&self) -> Vec<(&'static str, f64)> {
        let sum: u64 = self.total_ns.iter().sum();
        STAGES
            .iter()
            .zip(&self.total_ns)
            .map(|(n, t)| (*n, *t as f64 / sum.max(1) as f64))
            .collect()
    }
}

/// One line with what the world keeps about it.
struct LineSlot {
    name: String,
    line: Line,
    launch: Line,
    /// The pilot's hand (without the tug's excursion).
    hand: Vec3,
    hand_launch: Vec3,
    /// Time into the current tug and its strength.
    tug: Option<(f32, f32)>,
    /// Indices of its kites in `World::kites`, from the hand outwards.
    kites: Vec<usize>,
    /// Scratch: one link per kite, same order, reused every step.
    links: Vec<BodyLink>,
    /// Longest bridle arm (bridle point to centre of gravity) of its kites, m: the line's reach
    /// beyond its length, for the quarantine's bounds.
    arm_max_m: f32,
}

impl LineSlot {
    fn hand_now(&self) -> Vec3 {
        match self.tug {
            Some((t, strength)) => {
                let towards_kite =
                    self.line.positions.last().copied().unwrap_or(self.hand) - self.hand;
                let back = -Vec3::new(towards_kite.x, 0.0, towards_kite.z).normalize_or_zero();
                self.hand
                    + back
                        * (TUG_DISTANCE_M
                            * strength
                            * (std::f32::consts::PI * t / TUG_DURATION_S).sin())
            }
            None => self.hand,
        }
    }
}

/// Every kite, line and the wind of one room.
pub struct World {
    pub scene: Scene,
    dt_s: f32,
    tick: u64,
    wind: AmbientWind,
    lines: Vec<LineSlot>,
    kites: Vec<Kite>,
    next_id: KiteId,
    events: Vec<SimEvent>,
    /// Index of each kite in `kites`, for the pilots' inputs (hundreds of kites per festival).
    index_of: std::collections::HashMap<KiteId, usize>,
    timings: StageTimings,
    /// How close the last step came to the quarantine's bounds, worst over all lines and kites.
    headroom: Headroom,
    /// SPH wind, present when some kite of the scene has `aero = "sph"`.
    sph: Option<SphWind>,
    /// The SPH kites' sensors, filled each step (kite order, each kite's sensor order).
    sph_sensors: SensorSet,
    sph_focus: Vec<Vec3>,
}

fn for_each_mut<T: Send>(items: &mut [T], parallel: bool, f: impl Fn(&mut T) + Sync + Send) {
    if parallel {
        items.par_iter_mut().for_each(f);
    } else {
        items.iter_mut().for_each(f);
    }
}

impl World {
    pub fn from_scene(scene: &Scene) -> World {
        let mut w = World {
            scene: scene.clone(),
            dt_s: scene.dt_s,
            tick: 0,
            wind: AmbientWind::with_seed(scene.wind.clone(), scene.seed),
            lines: Vec::new(),
            kites: Vec::new(),
            next_id: 1,
            events: Vec::new(),
            index_of: std::collections::HashMap::new(),
            timings: StageTimings::default(),
            headroom: Headroom::default(),
            sph: scene
                .kites
                .iter()
                .any(|k| k.aero == AeroModel::Sph)
                .then(|| SphWind::new(scene.sph.clone(), scene.seed)),
            sph_sensors: SensorSet::new(),
            sph_focus: Vec::new(),
        };
        for l in &scene.lines {
            w.add_line(l);
        }
        for k in &scene.kites {
            let line = w
                .lines
                .iter()
                .position(|l| l.name == k.line)
                .expect("scene validated: the kite's line exists");
            w.attach_kite(k, line);
        }
        w
    }

    fn add_line(&mut self, l: &LineSpec) -> usize {
        let hand = Vec3::from(l.hand);
        let line = Line::new(l.params(), hand, Vec3::from(l.toward), l.length_m, l.end);
        self.lines.push(LineSlot {
            name: l.name.clone(),
            launch: line.clone(),
            line,
            hand,
            hand_launch: hand,
            tug: None,
            kites: Vec::new(),
            links: Vec::new(),
            arm_max_m: 0.0,
        });
        self.lines.len() - 1
    }

    fn attach_kite(&mut self, spec: &KiteSpec, line: usize) -> KiteId {
        let slot = &mut self.lines[line];
        let node = spec
            .line_node
            .unwrap_or(slot.line.positions.len() - 1)
            .min(slot.line.positions.len() - 1);
        // a kite held at its line's end faces back along the line
        let at = slot.line.positions[node];
        let toward_hand = slot.line.positions[node - 1] - at;
        let id = self.next_id;
        self.next_id += 1;
        let kite = Kite::new(
            id,
            &spec.name,
            &spec.color,
            spec.build(),
            KiteMount {
                line,
                node,
                bridle_world: at,
                toward_hand,
            },
        );
        // the kite takes the place of the line's own end treatment
        if node == slot.line.positions.len() - 1 {
            slot.line.end = LineEnd::Free;
            slot.launch.end = LineEnd::Free;
        }
        self.kites.push(kite);
        self.reindex();
        id
    }

    /// Rebuilds each line's list of kites (ordered by node) after kites or lines come or go.
    fn reindex(&mut self) {
        self.index_of = self
            .kites
            .iter()
            .enumerate()
            .map(|(i, k)| (k.id, i))
            .collect();
        for s in &mut self.lines {
            s.kites.clear();
        }
        for (i, k) in self.kites.iter().enumerate() {
            self.lines[k.line].kites.push(i);
        }
        let kites = &self.kites;
        for s in &mut self.lines {
            s.kites.sort_by_key(|&i| kites[i].node);
            s.links.clear();
            s.links.reserve(s.kites.len());
            s.arm_max_m = s
                .kites
                .iter()
                .map(|&i| kites[i].bridle_b.length())
                .fold(0.0, f32::max);
        }
    }

    /// Adds a pilot's table-aerodynamics kite on a line of its own (20 m, 1 m segments), its hand
    /// 6 m beside the others across the wind.
    pub fn add_pilot_kite(&mut self, name: &str, color: &str) -> KiteId {
        let across = Vec3::Y.cross(self.wind.direction()).normalize_or_zero();
        let side = self
            .lines
            .iter()
            .map(|l| l.hand_launch.dot(across))
            .fold(f32::MIN, f32::max);
        let side = if side == f32::MIN { 0.0 } else { side + 6.0 };
        let hand = across * side + Vec3::Y;
        self.add_pilot_kite_at(name, color, hand, 20.0)
    }

    /// A pilot's kite on a new line of `length_m` from `hand`, launched at 50 degrees downwind
    /// (a festival pilot taking a server kite's place).
    pub fn add_pilot_kite_at(
        &mut self,
        name: &str,
        color: &str,
        hand: Vec3,
        length_m: f32,
    ) -> KiteId {
        let elevation = 50f32.to_radians();
        let toward =
            hand + (self.wind.direction() * elevation.cos() + Vec3::Y * elevation.sin()) * length_m;
        let line_name = format!("pilot-{}", self.next_id);
        let spec: LineSpec = toml::from_str(&format!(
            "name = \"{line_name}\"\nhand = [{}, {}, {}]\ntoward = [{}, {}, {}]\nlength_m = {length_m:?}\nsegment_length_m = 1.0\n",
            hand.x, hand.y, hand.z, toward.x, toward.y, toward.z
        ))
        .expect("pilot line template parses");
        let line = self.add_line(&spec);
        let mut kite = KiteSpec::default_rectangle(name, color, &line_name);
        // a festival pilot's kite: position-based tails, a tenth of the mass-spring tails' cost
        kite.tails.model = super::kite::tail::TailModel::Pbd;
        self.attach_kite(&kite, line)
    }

    /// Removes a kite, and its line when no other kite is on it.
    pub fn remove_kite(&mut self, id: KiteId) {
        let Some(i) = self.kites.iter().position(|k| k.id == id) else {
            return;
        };
        let line = self.kites.remove(i).line;
        if !self.kites.iter().any(|k| k.line == line) {
            self.lines.remove(line);
            for k in &mut self.kites {
                if k.line > line {
                    k.line -= 1;
                }
            }
        }
        self.reindex();
    }

    pub fn dt(&self) -> f32 {
        self.dt_s
    }
    pub fn tick(&self) -> u64 {
        self.tick
    }
    pub fn time_s(&self) -> f64 {
        self.tick as f64 * self.dt_s as f64
    }
    /// Ambient wind at 10 m above the ground, m/s.
    pub fn wind_at_10m(&self) -> Vec3 {
        self.wind
            .velocity_at(Vec3::new(0.0, 10.0, 0.0), self.time_s() as f32)
    }
    /// Ambient wind at `p` now, m/s.
    pub fn wind_at(&self, p: Vec3) -> Vec3 {
        self.wind.velocity_at(p, self.time_s() as f32)
    }
    /// True when the scene has SPH wind (some kite has `aero = "sph"`).
    pub fn has_sph_wind(&self) -> bool {
        self.sph.is_some()
    }
    /// Positions of the SPH wind particles (empty without SPH).
    pub fn wind_particles(&self) -> &[Vec3] {
        self.sph.as_ref().map_or(&[], |w| w.positions())
    }
    /// Velocities of the SPH wind particles, m/s, in the order of [`Self::wind_particles`]
    /// (empty without SPH).
    pub fn wind_particle_velocities(&self) -> &[Vec3] {
        self.sph.as_ref().map_or(&[], |w| w.velocities())
    }
    /// What the SPH wind did in the last step (sub-steps, particles, crossings, timings).
    pub fn sph_stats(&self) -> Option<&StepStats> {
        self.sph.as_ref().map(|w| &w.last_stats)
    }
    /// The SPH wind itself (for tools and tests).
    /// Runs the SPH wind's pair loops with `isa` (nothing without SPH wind).
    pub fn set_sph_isa(&mut self, isa: super::wind::sph::pairs::PairIsa) {
        if let Some(w) = self.sph.as_mut() {
            w.set_isa(isa);
        }
    }

    /// The instruction set of the `vlm` kites' lattice solve (the same bits on every one).
    pub fn set_vlm_isa(&mut self, isa: super::wind::sph::pairs::PairIsa) {
        for k in &mut self.kites {
            k.set_vlm_isa(isa);
        }
    }

    pub fn sph_wind(&self) -> Option<&SphWind> {
        self.sph.as_ref()
    }

    /// Up to `max` sensor samples spread over all kites: (position, aerodynamic force), m and N.
    pub fn sensor_forces(&self, max: usize) -> Vec<(Vec3, Vec3)> {
        let total: usize = self.kites.iter().map(|k| k.sensor_force.len()).sum();
        if max == 0 || total == 0 {
            return Vec::new();
        }
        let stride = total.div_ceil(max);
        let mut out = Vec::with_capacity(max.min(total));
        let mut i = 0usize;
        for k in &self.kites {
            for (p, f) in k.sensor_positions().zip(k.sensor_forces_world()) {
                if i.is_multiple_of(stride) && out.len() < max {
                    out.push((p, f));
                }
                i += 1;
            }
        }
        out
    }

    pub fn drain_events(&mut self) -> Vec<SimEvent> {
        std::mem::take(&mut self.events)
    }

    pub fn kite_count(&self) -> usize {
        self.kites.len()
    }

    pub fn kite_ids(&self) -> Vec<KiteId> {
        self.kites.iter().map(|k| k.id).collect()
    }

    /// The rigid kites (sensor positions, velocities, masses and forces for the SPH coupling).
    pub fn kites(&self) -> &[Kite] {
        &self.kites
    }

    /// A kite, to set its state by hand (tools and tests): the quarantine checks it at the end
    /// of the next step like any state the physics made.
    pub fn kite_mut(&mut self, id: KiteId) -> Option<&mut Kite> {
        self.kites.iter_mut().find(|k| k.id == id)
    }

    /// How close the last step came to the quarantine's physical bounds (1 = a reset): the
    /// largest share of each bound over every line and kite (healthy flight stays far below 1).
    pub fn invariant_headroom(&self) -> Headroom {
        self.headroom
    }

    /// Per-stage wall times (`kitefest bench step` prints their shares).
    pub fn stage_timings(&self) -> &StageTimings {
        &self.timings
    }

    pub fn kite_views(&self) -> Vec<KiteView> {
        self.kites
            .iter()
            .map(|k| {
                let slot = &self.lines[k.line];
                KiteView {
                    id: k.id,
                    name: k.name.clone(),
                    color: k.color.clone(),
                    faces: k.faces.iter().map(|f| f.outline_b.to_vec()).collect(),
                    position: k.state.position,
                    orientation: k.state.orientation,
                    velocity: k.state.velocity,
                    hand: slot.line.positions[0],
                    line_points: slot.line.positions[..=k.node.min(slot.line.positions.len() - 1)]
                        .to_vec(),
                    line_length_m: slot.line.length_m(),
                    tension_hand_n: slot.line.tension_hand_n,
                    tension_kite_n: k.tension_n,
                    tails: k.tails.iter().map(|t| t.positions().to_vec()).collect(),
                }
            })
            .collect()
    }

    /// Calls `f` with what a snapshot needs of each kite, borrowed from the world: the
    /// snapshot path copies no names, colours or outlines (which [`World::kite_views`] does)
    /// and allocates nothing here.
    pub fn for_each_kite_pose(&self, mut f: impl FnMut(KitePose<'_>)) {
        for k in &self.kites {
            let line = &self.lines[k.line].line;
            f(KitePose {
                id: k.id,
                position: k.state.position,
                orientation: k.state.orientation,
                hand: line.positions[0],
                line_points: &line.positions[..=k.node.min(line.positions.len() - 1)],
                line_length_m: line.length_m(),
                tension_hand_n: line.tension_hand_n,
                tails: &k.tails,
            });
        }
    }

    pub fn line_views(&self) -> Vec<LineView> {
        self.lines
            .iter()
            .map(|s| LineView {
                name: s.name.clone(),
                method: s.line.params.method,
                points: s.line.positions.clone(),
                length_m: s.line.length_m(),
                tension_hand_n: s.line.tension_hand_n,
                tension_kite_n: s
                    .kites
                    .last()
                    .map(|&i| self.kites[i].tension_n)
                    .unwrap_or(s.line.tension_end_n),
                kites: s.kites.iter().map(|&i| self.kites[i].id).collect(),
            })
            .collect()
    }

    /// Advances the world by one fixed step with the pilots' inputs.
    pub fn step(&mut self, inputs: &[(KiteId, PilotInput)]) {
        let dt = self.dt_s;
        let mut clock = Instant::now();
        let mut lap = |timings: &mut StageTimings, stage: usize| {
            let now = Instant::now();
            let ns = (now - clock).as_nanos() as u64;
            clock = now;
            timings.last_ns[stage] = ns;
            timings.total_ns[stage] += ns;
        };
        self.inputs(inputs, dt);
        lap(&mut self.timings, 0);
        self.aero_table();
        lap(&mut self.timings, 1);
        self.wind_sph(dt);
        lap(&mut self.timings, 2);
        self.kites_predict(dt);
        lap(&mut self.timings, 3);
        self.lines_solve(dt);
        lap(&mut self.timings, 4);
        self.kites_apply(dt);
        lap(&mut self.timings, 5);
        self.tails(dt);
        lap(&mut self.timings, 6);
        self.quarantine();
        lap(&mut self.timings, 7);
        self.timings.steps += 1;
        self.tick += 1;
    }

    /// Whether a stage is worth spreading over threads: waking rayon's workers costs some
    /// microseconds (more on a loaded machine), so only a world with several kites and lines
    /// goes parallel, and only in the stages that carry real work (aerodynamics, lines, tails).
    fn parallel(&self) -> bool {
        self.lines.len() >= 4
    }

    /// Stage 1: hands, reels and tugs; the gusts of this step.
    fn inputs(&mut self, inputs: &[(KiteId, PilotInput)], dt: f32) {
        self.wind.set_time(self.time_s() as f32);
        for (id, input) in inputs {
            let Some(&k) = self.index_of.get(id) else {
                continue;
            };
            let li = self.kites[k].line;
            let slot = &mut self.lines[li];
            if let Some(target) = input.hand_target.filter(|t| t.is_finite()) {
                slot.hand += (target - slot.hand).clamp_length_max(HAND_SPEED_MAX_M_S * dt);
            } else if let Some(v) = input.hand_velocity.filter(|v| v.is_finite()) {
                slot.hand += v.clamp_length_max(HAND_SPEED_MAX_M_S) * dt;
            }
            slot.hand.y = slot.hand.y.max(0.0);
            if input.tug.is_finite() && input.tug > 0.0 && slot.tug.is_none() {
                slot.tug = Some((0.0, input.tug.min(1.0)));
            }
            let rate = if input.reel_rate_m_s.is_finite() {
                input
                    .reel_rate_m_s
                    .clamp(-REEL_RATE_MAX_M_S, REEL_RATE_MAX_M_S)
            } else {
                0.0
            };
            if rate != 0.0 {
                // never reel a kite into the hand: the line keeps two nodes before its first kite
                let first_node = slot.kites.first().map(|&i| self.kites[i].node);
                let shift = slot.line.reel_with_body(rate * dt, first_node);
                if shift != 0 {
                    for &i in &slot.kites {
                        self.kites[i].node = (self.kites[i].node as isize + shift) as usize;
                    }
                }
            }
        }
        for slot in &mut self.lines {
            if let Some((t, s)) = slot.tug {
                slot.tug = if t + dt >= TUG_DURATION_S {
                    None
                } else {
                    Some((t + dt, s))
                };
            }
        }
    }

    /// Stage 2: per-panel aerodynamics of the `plate` and `okamoto` kites (each face's table), in
    /// the wind at each kite, and the vortex lattice of the `vlm` kites, each in the ambient wind
    /// at its centre of gravity with the wind's vertical gradient there, and in the wakes the
    /// other `vlm` kites of its line left last step (one step of lag keeps the kites independent
    /// of each other within the stage).
    fn aero_table(&mut self) {
        let wind = &self.wind;
        let t = self.time_s() as f32;
        let par = self.parallel();
        let mut wakes: Vec<(usize, u32, Wake)> = Vec::new();
        for slot in &self.lines {
            let on_vlm = |&&i: &&usize| self.kites[i].vlm.is_some();
            if slot.kites.iter().filter(on_vlm).count() >= 2 {
                for &i in slot.kites.iter().filter(on_vlm) {
                    let k = &self.kites[i];
                    let w = &k.vlm.as_ref().expect("a vlm kite").wake;
                    wakes.push((k.line, k.id, w.clone()));
                }
            }
        }
        let wakes = &wakes;
        for_each_mut(&mut self.kites, par, |k| {
            if !k.build.aero.is_per_panel() {
                return;
            }
            let p = k.state.position;
            let w = wind.velocity_at(p, t);
            if k.vlm.is_some() {
                let up = 0.5 * Vec3::Y;
                let grad = wind.velocity_at(p + up, t) - wind.velocity_at(p - up, t);
                let others: Vec<&Wake> = wakes
                    .iter()
                    .filter(|(l, id, _)| *l == k.line && *id != k.id)
                    .map(|(_, _, w)| w)
                    .collect();
                k.aero_vlm(w, grad, AIR_DENSITY_KG_M3, &others);
            } else {
                k.aero_table(w, AIR_DENSITY_KG_M3);
            }
        });
    }

    /// Stage 3: SPH wind on the `sph` kites (thesis ch. 5): their sensors (positions, velocities,
    /// masses, face normals) go into one [`SensorSet`], the wind steps with the emitter following
    /// the kites, and each sensor's force comes back into `Kite::sensor_force`, summed into the
    /// kite's force and moment (6.2, 6.3) by `Kite::aero_from_sensor_forces`. The forces are
    /// explicit (no implicit aerodynamic damping for these kites): the wind itself carries the
    /// kite's motion back as relative velocity.
    fn wind_sph(&mut self, dt: f32) {
        let t = self.time_s() as f32;
        let Some(sph) = self.sph.as_mut() else { return };
        let sensors = &mut self.sph_sensors;
        sensors.clear();
        self.sph_focus.clear();
        for (ki, k) in self.kites.iter().enumerate() {
            // A non-finite kite is reset by the quarantine; it takes no part in the wind.
            if k.build.aero != AeroModel::Sph
                || !k.state.position.is_finite()
                || !k.state.velocity.is_finite()
                || !k.state.omega.is_finite()
                || !k.state.orientation.is_finite()
            {
                continue;
            }
            self.sph_focus.push(k.state.position);
            for face in &k.faces {
                let n = k.state.orientation * face.normal_b;
                let (p, v) = (
                    k.sensor_positions().skip(face.first),
                    k.sensor_velocities().skip(face.first),
                );
                for ((p, v), m) in p
                    .zip(v)
                    .zip(&k.sensor_mass_kg[face.first..])
                    .take(face.count)
                {
                    sensors.push(p, v, *m, n, ki as u32);
                }
            }
        }
        sph.set_focus(&self.sph_focus);
        sph.step(dt, &self.wind, t, sensors);
        let mut s = 0;
        for (ki, k) in self.kites.iter_mut().enumerate() {
            if k.build.aero != AeroModel::Sph {
                continue;
            }
            k.aero_damping_lin_b = glam::Mat3::ZERO;
            k.aero_damping_ang_b = glam::Mat3::ZERO;
            if s < sensors.len() && sensors.owner[s] == ki as u32 {
                for face in &k.faces {
                    k.sensor_force[face.first..face.first + face.count]
                        .copy_from_slice(&sensors.forces[s..s + face.count]);
                    s += face.count;
                }
            } else {
                k.sensor_force.iter_mut().for_each(|f| *f = Vec3::ZERO);
            }
            k.aero_from_sensor_forces();
        }
    }

    /// Stage 4: forces and moments about the centre of gravity, predicted poses and links.
    fn kites_predict(&mut self, dt: f32) {
        let g = Vec3::NEG_Y * GRAVITY_M_S2;
        // a few hundred nanoseconds per kite: cheaper serial than woken threads
        for k in &mut self.kites {
            k.pending_link = k.predict(dt, g);
        }
        let kites = &self.kites;
        for slot in &mut self.lines {
            slot.links.clear();
            slot.links
                .extend(slot.kites.iter().map(|&i| kites[i].pending_link));
        }
    }

    /// Stage 5: every line solves with its hand and its kites as bodies.
    fn lines_solve(&mut self, dt: f32) {
        // a free function of two fields, so that `self.lines`/`self.kites` can be borrowed mutably
        let env = line_env(&self.wind, self.time_s() as f32);
        let par = self.parallel();
        for_each_mut(&mut self.lines, par, |slot| {
            let hand = slot.hand_now();
            slot.line.step(dt, &env, hand, &mut slot.links);
        });
    }

    /// Stage 6: kites take their line's impulses.
    fn kites_apply(&mut self, dt: f32) {
        for slot in &self.lines {
            for (j, &i) in slot.kites.iter().enumerate() {
                self.kites[i].pending_link = slot.links[j];
            }
        }
        for k in &mut self.kites {
            let link = k.pending_link;
            k.apply_link(&link, dt);
        }
        // a kite the ground held up takes its line's node with it: the node is where the
        // kite's bridle point is, not below the grass where the line's solve left it
        for slot in &mut self.lines {
            for &i in &slot.kites {
                let k = &self.kites[i];
                if k.grounded && k.node < slot.line.positions.len() {
                    let s = k.state;
                    slot.line.positions[k.node] = s.position + s.orientation * k.bridle_b;
                }
            }
        }
    }

    /// Stage 7: tails from the kites' new poses.
    fn tails(&mut self, dt: f32) {
        // a free function of two fields, so that `self.lines`/`self.kites` can be borrowed mutably
        let env = line_env(&self.wind, self.time_s() as f32);
        let par = self.parallel();
        for_each_mut(&mut self.kites, par, |k| {
            if !k.tails.is_empty() {
                let w = env.wind.velocity_at(k.state.position, env.time_s);
                k.step_tails(dt, &env, w);
            }
        });
    }

    /// Stage 8: a kite or line that is non-finite or breaks an invariant goes back to its launch
    /// pose with its line (and the line's other kites), an event per kite reset, or one for the
    /// line when it has no kite.
    fn quarantine(&mut self) {
        let mut headroom = Headroom::default();
        for li in 0..self.lines.len() {
            let (found, room) = self.check_line(li);
            headroom = headroom.max(room);
            let Some((v, culprits)) = found else { continue };
            let slot = &mut self.lines[li];
            slot.line = slot.launch.clone();
            slot.hand = slot.hand_launch;
            slot.tug = None;
            if slot.kites.is_empty() {
                self.events.push(SimEvent::LineReset {
                    line: slot.name.clone(),
                    cause: v.cause,
                    reason: v.reason,
                });
                continue;
            }
            for &i in &slot.kites {
                let k = &mut self.kites[i];
                k.reset();
                k.node = k.launch_node;
                let reason = match culprits.iter().find(|(c, _)| *c == i) {
                    Some((_, r)) => r.clone(),
                    None => format!("its line was reset: {}", v.reason),
                };
                self.events.push(SimEvent::KiteReset {
                    kite: k.id,
                    cause: v.cause,
                    reason,
                });
            }
        }
        self.headroom = headroom;
    }

    /// Line `li` and its kites against the quarantine's checks: the first violation and the kites
    /// at fault with their reasons (every kite when the line itself is), and the headroom.
    fn check_line(&self, li: usize) -> (Option<Culprits>, Headroom) {
        let slot = &self.lines[li];
        let all = |r: &str| slot.kites.iter().map(|&i| (i, r.to_string())).collect();
        // non-finite first: the bounds below mean nothing for a NaN
        if let Some(r) = quarantine::line_non_finite(&slot.line) {
            let r = format!("line `{}`: {r}", slot.name);
            let v = Violation {
                cause: ResetCause::NonFinite,
                reason: r.clone(),
            };
            return (Some((v, all(&r))), Headroom::default());
        }
        let bad: Vec<(usize, String)> = slot
            .kites
            .iter()
            .filter_map(|&i| {
                let k = &self.kites[i];
                quarantine::kite_non_finite(k).map(|r| (i, format!("kite `{}`: {r}", k.name)))
            })
            .collect();
        if let Some((_, r)) = bad.first() {
            let v = Violation {
                cause: ResetCause::NonFinite,
                reason: r.clone(),
            };
            return (Some((v, bad)), Headroom::default());
        }
        // finite nonsense
        let hand = slot.line.positions[0];
        let top_m = hand.y + slot.line.length_m() + slot.arm_max_m;
        let wind = self
            .wind
            .velocity_at(Vec3::new(hand.x, top_m, hand.z), self.time_s() as f32)
            .length();
        let b = Bounds::new(&slot.line, top_m, wind);
        let (line_v, mut room) = quarantine::line_invariants(&slot.line, &slot.name, &b);
        if let Some(v) = line_v {
            let r = v.reason.clone();
            return (Some((v, all(&r))), room);
        }
        let mut first: Option<Violation> = None;
        let mut culprits = Vec::new();
        for &i in &slot.kites {
            let (v, r) = quarantine::kite_invariants(&self.kites[i], &slot.line, &b);
            room = room.max(r);
            if let Some(v) = v {
                culprits.push((i, v.reason.clone()));
                first.get_or_insert(v);
            }
        }
        (first.map(|v| (v, culprits)), room)
    }

    /// Test hook: poisons one kite's state with a NaN, as a blow-up would.
    #[doc(hidden)]
    pub fn inject_nan(&mut self, id: KiteId) {
        if let Some(k) = self.kites.iter_mut().find(|k| k.id == id) {
            k.state.velocity.x = f32::NAN;
        }
    }

    /// Test hook: poisons line `line`'s node velocities with a NaN, as a blow-up would.
    #[doc(hidden)]
    pub fn inject_line_nan(&mut self, line: usize) {
        if let Some(v) = self
            .lines
            .get_mut(line)
            .and_then(|s| s.line.velocities.last_mut())
        {
            v.y = f32::NAN;
        }
    }

    /// Parameters of a line (for tools).
    pub fn line_params(&self, line: usize) -> Option<&LineParams> {
        self.lines.get(line).map(|s| &s.line.params)
    }
}

/// A line's first broken invariant and the kites at fault (index in `World::kites`, reason).
type Culprits = (Violation, Vec<(usize, String)>);

/// Gravity, air and wind as lines and tails feel them at `time_s`.
fn line_env(wind: &AmbientWind, time_s: f32) -> LineEnv<'_> {
    LineEnv {
        gravity: Vec3::NEG_Y * GRAVITY_M_S2,
        air_density_kg_m3: AIR_DENSITY_KG_M3,
        wind,
        time_s,
        ground_y_m: Some(crate::sim::ground::GROUND_Y_M),
    }
}
