//! Rigid kites (thesis ch. 6): sensor particles on the faces, mass and inertia from them and the
//! frame, quaternion orientation, forces and moments about the centre of gravity (eq. 6.2, 6.3),
//! the line's pull at the bridle point through [`BodyLink`], and tails.
//!
//! ## Body frame
//! Origin at the centre of gravity. For a flat kite the sail lies in the x-y plane: x along the
//! span, y along the chord from the trailing (bottom) to the leading (top) edge, z the sail normal
//! on the bridle side (towards the pilot in flight). A box kite's axis is y; its four faces stand at
//! x = +-w/2 (fins) and z = +-w/2 (the lifting faces), its ends are open as a real box kite's.
//!
//! ## What keeps a kite stable (instead of the thesis' "weakened rotation")
//! - **Trim in pitch**: the centre of pressure moves aft with angle of attack (see
//!   [`cp_chord_fraction`]), so the kite settles where the centre of pressure meets the bridle
//!   point's chord position; a kite that pitches up moves its centre of pressure aft and is pushed
//!   back. Moving the bridle point aft therefore trims at a larger angle: a more upright, lower
//!   flight (thesis Fig. 7.3).
//! - **Sideslip**: the same law along the span. Air crossing the sail sideways moves the centre of
//!   pressure towards the upwind side edge, off the bridle's centre line; the moment banks the sail
//!   so its force leans back towards the middle of the wind window. Without it (the chordwise law
//!   alone) the flat kite of the thesis scenes diverged sideways within 30 s (measured).
//! - **Bridle standoff**: the tow point stands in front of the sail (a real bridle's legs meet
//!   there), so the sail's in-plane force has a lever about it; the trim balances it against the
//!   normal force's. A longer standoff alone (0.3 to 0.6 m) did not steady a flat kite (measured).
//! - **Aerodynamic damping**: every panel sees its own relative wind, including `omega x r`, so a
//!   rotating kite meets more air on its advancing side: pitch, roll and yaw rates are damped by the
//!   aerodynamics itself. It is stiff, and taken implicitly (see [`Kite::predict`]).
//! - **Tails** hang from the trailing corners; their drag pulls the trailing edge downwind like a
//!   weathervane's tail, turning the sail's heading back into the wind and damping roll and yaw.
//!   1 m tails were too weak for the flat kite; 3 m tails (2.5 kite lengths) fly it.
//! - **Line drag** and line weight act on the line (see `line.rs`).
//!
//! ## Eq. 6.3 in its physical form
//! The thesis sums `F~ x r`, with `F~` the component of each force normal to the sail. We use the
//! moment of the full force, `r x F` (the thesis' product order is also reversed): the line's and
//! the tails' pulls lie mostly in the sail's plane direction or off it, and dropping their in-plane
//! parts would drop exactly the bridle's restoring moment.

use glam::{Mat3, Quat, Vec3, Vec4};
use serde::{Deserialize, Serialize};

use super::aero::plate::PlatePolar;
use super::aero::table::{AeroTable, Vec3x4};
use super::limits::{SENSORS_PER_SIDE_MAX, SENSORS_PER_SIDE_MIN};
use super::line::{BodyLink, LineEnv};
use super::quarantine::all_finite;

pub mod tail;
pub mod vortex;

use tail::{TailBody, TailSpec};

/// Which aerodynamics gives a kite its sensor forces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AeroModel {
    /// Okamoto 2009's coefficient tables per sensor panel (`"okamoto"`; `"table"`, its name
    /// before the plate model, is still read).
    #[serde(alias = "table")]
    Okamoto,
    /// A thin flat plate's coefficients from theory per sensor panel (Helmbold, Polhamus and
    /// Lamar, Hoerner: [`super::aero::plate`]); RMS (CL, CD) 0.018 from the AR 1 wind tunnel
    /// against Okamoto's 0.119.
    #[default]
    Plate,
    /// A vortex lattice over the kite's faces, with the plate's side-edge vortex lift and its
    /// post-stall beyond the stall ([`super::aero::vlm`]): the faces of a kite and the kites of
    /// a train see each other.
    Vlm,
    /// SPH wind particles on the sensors (thesis ch. 5).
    Sph,
}

impl AeroModel {
    /// Whether the kite's sensor forces come from coefficients per panel (the `aero_panels`
    /// stage), not from the SPH wind.
    pub fn is_per_panel(self) -> bool {
        matches!(self, AeroModel::Okamoto | AeroModel::Plate | AeroModel::Vlm)
    }

    /// The name a scene file gives it.
    pub fn name(self) -> &'static str {
        match self {
            AeroModel::Okamoto => "okamoto",
            AeroModel::Plate => "plate",
            AeroModel::Vlm => "vlm",
            AeroModel::Sph => "sph",
        }
    }

    /// The coefficient table of one face of aspect ratio `ar` (span / chord): Okamoto's or the
    /// plate model's (a `vlm` kite's post-stall). An SPH kite keeps Okamoto's (unused unless the
    /// kite is moved to a table).
    pub fn face_table(self, ar: f32) -> AeroTable {
        match self {
            AeroModel::Plate | AeroModel::Vlm => PlatePolar::for_aspect_ratio(ar).table(),
            AeroModel::Okamoto | AeroModel::Sph => AeroTable::for_aspect_ratio(ar),
        }
    }
}

/// The kite's geometry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum KiteShape {
    /// A flat rectangle `width_m` (span) by `height_m` (chord) (thesis Fig. 6.1).
    #[default]
    Rectangle,
    /// A box kite `width_m` square in section and `height_m` long, sensors on its four side faces
    /// (thesis Fig. 7.8); a cube when the two are equal.
    Box,
}

/// Where the line meets the kite.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridleParams {
    /// Chord position of the tow point from the leading edge, as a fraction of the chord
    /// (predecessor code: 0.3).
    pub chord_fraction: f32,
    /// How far in front of the sail the bridle legs meet, m.
    pub standoff_m: f32,
}

impl Default for BridleParams {
    fn default() -> Self {
        Self {
            chord_fraction: 0.3,
            standoff_m: 0.3,
        }
    }
}

/// Everything that describes a kite body but its state (built from the scene's kite entry).
#[derive(Debug, Clone, PartialEq)]
pub struct KiteBuild {
    pub shape: KiteShape,
    pub width_m: f32,
    pub height_m: f32,
    pub areal_density_kg_m2: f32,
    pub spar_mass_per_length_kg_m: f32,
    pub sensors_per_side: usize,
    pub bridle: BridleParams,
    pub tails: TailSpec,
    pub aero: AeroModel,
}

/// Centre of pressure of a flat plate, fraction of the chord from the leading edge, at angle of
/// attack `alpha_deg` in [0, 90]: linear from 1/4 (thin-aerofoil theory for attached flow) to 1/2
/// (a plate normal to the flow, by symmetry), close to the classic flat-plate measurements
/// (Joessel; Hoerner, Fluid-Dynamic Lift ch. 3).
#[inline]
pub fn cp_chord_fraction(alpha_deg: f32) -> f32 {
    0.25 + 0.25 * (alpha_deg.clamp(0.0, 90.0) / 90.0)
}

/// How far a face's centre of pressure moves from its thin-plate place towards the leading
/// edges, for a face meeting the relative wind `vc` (body axes): `b` 0 at small angles (the thin
/// plate's weights) to 1 at 90 degrees (uniform), and the in-plane wind's chordwise and spanwise
/// parts `uc`, `us` (which edge leads, and how much). Shared by the per-panel rungs' weights
/// (`Kite::aero_table`) and the vortex lattice's spanwise law (`vortex`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct CpShift {
    pub b: f32,
    pub uc: f32,
    pub us: f32,
}

impl Face {
    #[inline(always)]
    pub(crate) fn cp_shift(&self, vc: Vec3) -> CpShift {
        let speed = vc.length();
        let normal_part = self.normal_b.dot(vc);
        let sin_a = if speed > 1e-6 {
            (normal_part / speed).abs().min(1.0)
        } else {
            0.0
        };
        let x_cp = cp_chord_fraction(sin_a.asin().to_degrees());
        let b = ((x_cp - self.thin_cp) / (0.5 - self.thin_cp)).clamp(0.0, 1.0);
        let in_plane = (vc - self.normal_b * normal_part).normalize_or_zero();
        CpShift {
            b,
            uc: in_plane.dot(self.chord_b),
            us: in_plane.dot(self.span_b),
        }
    }
}

/// One face of the kite: a flat grid of sensor panels.
#[derive(Debug, Clone)]
pub struct Face {
    pub normal_b: Vec3,
    /// Unit chord direction from the nominal leading edge to the trailing edge, body axes.
    pub chord_b: Vec3,
    pub centre_b: Vec3,
    /// Its sensors: `first..first + count` in the kite's sensor arrays.
    pub first: usize,
    pub count: usize,
    pub table: AeroTable,
    /// Unit span direction, body axes (sensor column 0 at its negative end).
    pub span_b: Vec3,
    /// Sensors per side: row j (along the chord), column i (along the span) is sensor
    /// `first + j n + i`.
    pub n: usize,
    /// Thin-aerofoil load weight of row (or column) k counted from the leading edge, mean 1.
    thin_w: Vec<f32>,
    /// Centre of pressure of that distribution on this grid, fraction from the leading edge.
    thin_cp: f32,
    /// Outline in body axes for drawing.
    pub outline_b: [Vec3; 4],
    /// Aerodynamic damping per unit of `rho |v|`, body axes: `A n n^T` for translation and
    /// `sum A_i (r_i x n)(r_i x n)^T` about the centre of gravity for rotation (see
    /// [`Kite::predict`]).
    damping_lin_b: Mat3,
    damping_ang_b: Mat3,
    /// Its sensors' body positions and areas as lanes (`x`, `y`, `z`, `area`), padded with zeros
    /// to whole groups of four for [`AeroTable::panel_force_x4`]: the sensors do not move on the
    /// body, so these are fixed with `Kite::sensor_pos_b`.
    lanes: [Vec<f32>; 4],
}

/// Upper bound of `dF_n / dv_n / (rho A |v|)` of the tables (Okamoto's: about 1.4 near stall,
/// 1.17 at 90 degrees; the plate model's: 1.6 at AR 1, 1.8 at AR 0.67, 2.0 at AR 2 and 0.5 near
/// its stall), with room for the centre-of-pressure weights on Okamoto's.
const DAMPING_BOUND: f32 = 2.0;

/// Lowest the centre of gravity goes: a kite on the ground, m.
const GROUND_CLEARANCE_M: f32 = 0.2;

/// Rigid-body pose and motion; `position` is the centre of gravity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KiteState {
    pub position: Vec3,
    pub orientation: Quat,
    pub velocity: Vec3,
    /// Angular velocity, world axes, rad/s.
    pub omega: Vec3,
}

/// A rigid kite.
#[derive(Debug, Clone)]
pub struct Kite {
    pub id: u32,
    pub name: String,
    pub color: String,
    pub build: KiteBuild,
    pub faces: Vec<Face>,
    /// Sensor positions in body axes, m (struct of arrays with the following).
    pub sensor_pos_b: Vec<Vec3>,
    /// Farthest sensor, tail attachment or bridle point from the centre of gravity, m (below
    /// this height the kite may touch the ground).
    pub reach_m: f32,
    /// Whether the ground held the kite up in its last step.
    pub grounded: bool,
    pub sensor_area_m2: Vec<f32>,
    pub sensor_mass_kg: Vec<f32>,
    /// Aerodynamic force on each sensor, world axes, N: written by the table stage, or by the SPH
    /// stage for `aero = "sph"` kites.
    pub sensor_force: Vec<Vec3>,
    /// The table stage's per-sensor forces in body axes (rotated only when someone looks).
    sensor_force_b: Vec<Vec3>,
    /// Whether the latest sensor forces are `sensor_force_b` (table) or `sensor_force` (SPH).
    forces_in_body: bool,
    pub mass_kg: f32,
    pub inertia_b: Mat3,
    pub inv_inertia_b: Mat3,
    pub bridle_b: Vec3,
    pub tail_attach_b: Vec<Vec3>,
    pub state: KiteState,
    pub launch: KiteState,
    pub tails: Vec<TailBody>,
    tails_launch: Vec<TailBody>,
    /// Sum of the sensor forces and their moment about the centre of gravity, world axes.
    pub aero_force: Vec3,
    pub aero_moment: Vec3,
    /// Linearised aerodynamic damping (force per velocity, moment per angular velocity), body
    /// axes: taken implicitly in [`Kite::predict`]. Zero for kites whose forces come from SPH.
    pub aero_damping_lin_b: Mat3,
    pub aero_damping_ang_b: Mat3,
    /// Explicit force the line reported last step (end spring, explicit line), N.
    pub line_force: Vec3,
    /// Each tail's pull on the kite from the last tail step, N.
    pub tail_force: Vec<Vec3>,
    /// Line and node the bridle sits on.
    pub line: usize,
    pub node: usize,
    pub tension_n: f32,
    /// Node it sat on at launch (the line's node count changes while reeling).
    pub launch_node: usize,
    /// The link this step's prediction hands to the line, and the line hands back.
    pub pending_link: BodyLink,
    predicted: KiteState,
    /// This step's effective inverse mass, world axes: `(m + dt D)^-1`, and the direction the line
    /// pulled last step (along which the line is told the scalar inverse mass).
    inv_mass_eff: Mat3,
    pull_dir: Vec3,
    /// Scratch of the table stage: one face's panel weights (the largest face, padded).
    panel_weight: Vec<f32>,
    /// The vortex lattice and its state, for a kite on `vlm`.
    pub vlm: Option<vortex::VlmState>,
}

fn thin_aerofoil_primitive(s: f32) -> f32 {
    // integral of sqrt((1 - s) / s) ds: the flat plate's attached-flow chordwise loading
    let s = s.clamp(0.0, 1.0);
    (s * (1.0 - s)).sqrt() + s.sqrt().asin()
}

/// Where a new kite sits: its line and node, its bridle point in the world and the direction its
/// sail faces (towards the hand).
#[derive(Debug, Clone, Copy)]
pub struct KiteMount {
    /// Index of the kite's line in the world and of the line node that carries it.
    pub line: usize,
    pub node: usize,
    /// Where the bridle point starts, m.
    pub bridle_world: Vec3,
    /// The sail's normal at launch, towards the hand.
    pub toward_hand: Vec3,
}

impl KiteMount {
    /// Node 0 of line 0, the bridle point at the origin, the sail facing -x (into a wind
    /// along +x): for a kite measured on its own, off any world.
    pub fn at_origin() -> KiteMount {
        KiteMount {
            line: 0,
            node: 0,
            bridle_world: Vec3::ZERO,
            toward_hand: -Vec3::X,
        }
    }
}

/// A kite's shape in its build frame, before it is centred on its centre of gravity: sensor
/// faces, the spars' point masses, the bridle point and the tails' attachments.
struct Geometry {
    faces: Vec<Face>,
    /// Sensor positions and panel areas, face after face.
    pos: Vec<Vec3>,
    area: Vec<f32>,
    /// Point masses along the spars: (position, mass).
    frame: Vec<(Vec3, f32)>,
    bridle: Vec3,
    tails: Vec<Vec3>,
    /// Which coefficients each face's table holds.
    aero: AeroModel,
}

impl Geometry {
    fn of(build: &KiteBuild) -> Geometry {
        let mut g = Geometry {
            faces: Vec::new(),
            pos: Vec::new(),
            area: Vec::new(),
            frame: Vec::new(),
            bridle: Vec3::ZERO,
            tails: Vec::new(),
            aero: build.aero,
        };
        match build.shape {
            KiteShape::Rectangle => g.rectangle(build),
            KiteShape::Box => g.box_kite(build),
        }
        g
    }

    /// The thesis' flat rectangle: one face, a vertical and a horizontal spar, tails spread
    /// along the trailing edge.
    fn rectangle(&mut self, build: &KiteBuild) {
        let (w, h, n) = (build.width_m, build.height_m, build.sensors_per_side);
        let chord = Vec3::new(0.0, -h, 0.0); // leading (top) to trailing edge
        self.add_face(Vec3::ZERO, Vec3::new(w, 0.0, 0.0), chord, n);
        self.spar(
            build,
            Vec3::new(0.0, -h / 2.0, 0.0),
            Vec3::new(0.0, h / 2.0, 0.0),
        );
        self.spar(
            build,
            Vec3::new(-w / 2.0, 0.0, 0.0),
            Vec3::new(w / 2.0, 0.0, 0.0),
        );
        self.bridle = Vec3::new(
            0.0,
            h / 2.0 - build.bridle.chord_fraction * h,
            build.bridle.standoff_m,
        );
        self.tails = match build.tails.count {
            0 => vec![],
            1 => vec![Vec3::new(0.0, -h / 2.0, 0.0)],
            c => (0..c)
                .map(|i| Vec3::new(-w / 2.0 + w * i as f32 / (c - 1) as f32, -h / 2.0, 0.0))
                .collect(),
        };
    }

    /// The thesis' box kite (Fig. 7.8): two lifting faces and two fins around four spars.
    fn box_kite(&mut self, build: &KiteBuild) {
        let (w, h, n) = (build.width_m, build.height_m, build.sensors_per_side);
        let chord = Vec3::new(0.0, -h, 0.0);
        let a = w / 2.0;
        // lifting faces (normal z), then fins (normal x); the span vectors are chosen so each
        // face's normal points outwards
        self.add_face(Vec3::new(0.0, 0.0, a), Vec3::new(w, 0.0, 0.0), chord, n);
        self.add_face(Vec3::new(0.0, 0.0, -a), Vec3::new(-w, 0.0, 0.0), chord, n);
        self.add_face(Vec3::new(a, 0.0, 0.0), Vec3::new(0.0, 0.0, -w), chord, n);
        self.add_face(Vec3::new(-a, 0.0, 0.0), Vec3::new(0.0, 0.0, w), chord, n);
        for (x, z) in [(-a, -a), (a, -a), (a, a), (-a, a)] {
            self.spar(build, Vec3::new(x, -h / 2.0, z), Vec3::new(x, h / 2.0, z));
        }
        self.bridle = Vec3::new(
            0.0,
            h / 2.0 - build.bridle.chord_fraction * h,
            a + build.bridle.standoff_m,
        );
        let count = build.tails.count;
        self.tails = (0..count)
            .map(|i| {
                let x = if count == 1 {
                    0.0
                } else {
                    -a + w * i as f32 / (count - 1) as f32
                };
                Vec3::new(x, -h / 2.0, a)
            })
            .collect();
    }

    /// A spar from `a` to `b` as point masses, one per sensor row.
    fn spar(&mut self, build: &KiteBuild, a: Vec3, b: Vec3) {
        let n = build.sensors_per_side;
        let m = build.spar_mass_per_length_kg_m * (b - a).length() / n as f32;
        for k in 0..n {
            self.frame
                .push((a + (b - a) * ((k as f32 + 0.5) / n as f32), m));
        }
    }

    /// Adds a face of `n x n` sensors spanning `span_b` (full length vector) and `chord_b` (full
    /// length vector, leading to trailing edge) around `centre_b`.
    fn add_face(&mut self, centre_b: Vec3, span_b: Vec3, chord_b: Vec3, n: usize) {
        let first = self.pos.len();
        let panel_area = span_b.length() * chord_b.length() / (n * n) as f32;
        let w_row: Vec<f32> = (0..n)
            .map(|j| {
                let (a, b) = (j as f32 / n as f32, (j + 1) as f32 / n as f32);
                n as f32 * (thin_aerofoil_primitive(b) - thin_aerofoil_primitive(a))
                    / std::f32::consts::FRAC_PI_2
            })
            .collect();
        let thin_cp = (0..n)
            .map(|j| w_row[j] * (j as f32 + 0.5) / n as f32)
            .sum::<f32>()
            / n as f32;
        for j in 0..n {
            let s = (j as f32 + 0.5) / n as f32; // from the leading edge
            for i in 0..n {
                let u = (i as f32 + 0.5) / n as f32 - 0.5;
                self.pos.push(centre_b + span_b * u + chord_b * (s - 0.5));
                self.area.push(panel_area);
            }
        }
        let (h, c) = (span_b * 0.5, chord_b * 0.5);
        let ar = span_b.length() / chord_b.length();
        self.faces.push(Face {
            normal_b: span_b.cross(-chord_b).normalize(),
            chord_b: chord_b.normalize(),
            span_b: span_b.normalize(),
            n,
            thin_w: w_row,
            centre_b,
            first,
            count: n * n,
            table: self.aero.face_table(ar),
            thin_cp,
            damping_lin_b: Mat3::ZERO,
            damping_ang_b: Mat3::ZERO,
            lanes: Default::default(),
            outline_b: [
                centre_b - h - c,
                centre_b + h - c,
                centre_b + h + c,
                centre_b - h + c,
            ],
        });
    }

    /// Mass, centre of gravity and inertia of the sensors (`sensor_mass`) and the spars; moves
    /// every point of the geometry so that the centre of gravity is the origin. Returns
    /// (mass kg, centre of gravity in the build frame, inertia about it).
    fn centre_on_cg(&mut self, sensor_mass: &[f32]) -> (f32, Vec3, Mat3) {
        let (pos, frame) = (&mut self.pos, &self.frame);
        let mass_kg: f32 = sensor_mass.iter().sum::<f32>() + frame.iter().map(|f| f.1).sum::<f32>();
        assert!(mass_kg > 0.0, "a kite needs mass");
        let cg = (pos
            .iter()
            .zip(sensor_mass)
            .map(|(p, m)| *p * *m)
            .sum::<Vec3>()
            + frame.iter().map(|(p, m)| *p * *m).sum::<Vec3>())
            / mass_kg;
        for p in pos.iter_mut() {
            *p -= cg;
        }
        for f in &mut self.faces {
            f.centre_b -= cg;
            for o in &mut f.outline_b {
                *o -= cg;
            }
        }
        let mut inertia_b = Mat3::ZERO;
        let mut add_inertia = |r: Vec3, m: f32| {
            inertia_b += (Mat3::IDENTITY * r.length_squared()
                - Mat3::from_cols(r * r.x, r * r.y, r * r.z))
                * m;
        };
        for (p, m) in pos.iter().zip(sensor_mass) {
            add_inertia(*p, *m);
        }
        for (p, m) in frame {
            add_inertia(*p - cg, *m);
        }
        (mass_kg, cg, inertia_b)
    }

    /// Each face's aerodynamic damping matrices and its sensors as padded SIMD lanes (x, y, z,
    /// area), from the centred sensor positions.
    fn finish_faces(&mut self) {
        let (pos, area) = (&self.pos, &self.area);
        for f in &mut self.faces {
            let nn = f.normal_b;
            f.damping_lin_b = Mat3::from_cols(nn * nn.x, nn * nn.y, nn * nn.z)
                * area[f.first..f.first + f.count].iter().sum::<f32>();
            f.damping_ang_b = pos[f.first..f.first + f.count]
                .iter()
                .zip(&area[f.first..f.first + f.count])
                .map(|(r, a)| {
                    let u = r.cross(nn);
                    Mat3::from_cols(u * u.x, u * u.y, u * u.z) * *a
                })
                .fold(Mat3::ZERO, |acc, m| acc + m);
            let padded = f.count.next_multiple_of(4);
            f.lanes = std::array::from_fn(|c| {
                (0..padded)
                    .map(|k| match (c, k < f.count) {
                        (_, false) => 0.0,
                        (3, true) => area[f.first + k],
                        (c, true) => pos[f.first + k][c],
                    })
                    .collect()
            });
        }
    }
}

/// Orientation of a kite whose sail faces `toward_hand` (its normal) with its leading edge up.
pub fn launch_orientation(toward_hand: Vec3) -> Quat {
    let z = toward_hand.try_normalize().unwrap_or(-Vec3::X);
    let y = (Vec3::Y - z * z.dot(Vec3::Y))
        .try_normalize()
        .unwrap_or(Vec3::X);
    let x = y.cross(z);
    Quat::from_mat3(&Mat3::from_cols(x, y, z)).normalize()
}

impl Kite {
    /// A kite at rest whose bridle point sits at `mount.bridle_world`, facing
    /// `mount.toward_hand`.
    pub fn new(id: u32, name: &str, color: &str, build: KiteBuild, mount: KiteMount) -> Kite {
        assert!(
            (SENSORS_PER_SIDE_MIN..=SENSORS_PER_SIDE_MAX).contains(&build.sensors_per_side),
            "a kite needs {SENSORS_PER_SIDE_MIN} x {SENSORS_PER_SIDE_MIN} to {SENSORS_PER_SIDE_MAX} x {SENSORS_PER_SIDE_MAX} sensors per face"
        );
        let KiteMount {
            line,
            node,
            bridle_world,
            toward_hand,
        } = mount;
        let mut geo = Geometry::of(&build);
        let sensor_mass: Vec<f32> = geo
            .area
            .iter()
            .map(|a| a * build.areal_density_kg_m2)
            .collect();
        let (mass_kg, cg, inertia_b) = geo.centre_on_cg(&sensor_mass);
        geo.finish_faces();
        let inv_inertia_b = inertia_b.inverse();
        assert!(inv_inertia_b.is_finite(), "kite inertia is singular");
        let bridle_b = geo.bridle - cg;
        let tail_attach_b: Vec<Vec3> = geo.tails.iter().map(|t| *t - cg).collect();
        let Geometry {
            faces, pos, area, ..
        } = geo;

        let orientation = launch_orientation(toward_hand);
        let position = bridle_world - orientation * bridle_b;
        let state = KiteState {
            position,
            orientation,
            velocity: Vec3::ZERO,
            omega: Vec3::ZERO,
        };
        let down_wind = -toward_hand.try_normalize().unwrap_or(-Vec3::X);
        let tails: Vec<TailBody> = tail_attach_b
            .iter()
            .map(|a| {
                TailBody::new(
                    &build.tails,
                    position + orientation * *a,
                    (down_wind - Vec3::Y).normalize(),
                )
            })
            .collect();
        let n_s = pos.len();
        let reach_m = pos
            .iter()
            .chain(&tail_attach_b)
            .chain(std::iter::once(&bridle_b))
            .map(|p| p.length())
            .fold(0.0, f32::max);
        let vlm = (build.aero == AeroModel::Vlm)
            .then(|| vortex::VlmState::new(build.shape, &faces, &pos));
        let max_lanes = faces.iter().map(|f| f.lanes[0].len()).max().unwrap_or(0);
        Kite {
            id,
            name: name.into(),
            color: color.into(),
            build,
            faces,
            sensor_pos_b: pos,
            reach_m,
            grounded: false,
            sensor_area_m2: area,
            sensor_mass_kg: sensor_mass,
            sensor_force: vec![Vec3::ZERO; n_s],
            sensor_force_b: vec![Vec3::ZERO; n_s],
            forces_in_body: false,
            mass_kg,
            inertia_b,
            inv_inertia_b,
            bridle_b,
            tail_attach_b,
            state,
            launch: state,
            tail_force: vec![Vec3::ZERO; tails.len()],
            tails_launch: tails.clone(),
            tails,
            aero_force: Vec3::ZERO,
            aero_moment: Vec3::ZERO,
            line_force: Vec3::ZERO,
            aero_damping_lin_b: Mat3::ZERO,
            aero_damping_ang_b: Mat3::ZERO,
            line,
            node,
            tension_n: 0.0,
            launch_node: node,
            pending_link: BodyLink {
                node,
                position: bridle_world,
                velocity: Vec3::ZERO,
                inv_mass: 0.0,
                inv_inertia_world: Mat3::ZERO,
                arm: Vec3::ZERO,
                positional_impulse: Vec3::ZERO,
                force: Vec3::ZERO,
                tension_n: 0.0,
            },
            predicted: state,
            inv_mass_eff: Mat3::IDENTITY / mass_kg,
            pull_dir: toward_hand.normalize_or_zero(),
            panel_weight: vec![0.0; max_lanes],
            vlm,
        }
    }

    /// Per-panel aerodynamics (each face's table: Okamoto 2009's or the plate model's) on every
    /// sensor panel in the ambient wind `wind` (taken at the centre of gravity: the profile changes
    /// little over a kite). Each panel sees its own relative wind `wind - (v + omega x r)`.
    ///
    /// Each panel's force is weighted so that the face's centre of pressure follows
    /// [`cp_chord_fraction`] along the direction the air crosses the face: from its upwind edge, the
    /// weights blend the thin-aerofoil load (centre of pressure near 1/4) with a uniform one (1/2),
    /// split along chord and span by the in-plane flow's direction cosines (a separable product, so
    /// the two shifts are independent). A face in sideslip thus has its centre of pressure moved
    /// towards its upwind side edge, which banks the kite back towards the middle of the wind
    /// window (with the bridle on the centre line). The weights have mean 1, so the total force is
    /// the panels' sum.
    pub fn aero_table(&mut self, wind: Vec3, rho: f32) {
        #[cfg(target_arch = "x86_64")]
        if is_x86_feature_detected!("avx") {
            // SAFETY: this CPU has AVX (checked just above).
            return unsafe { self.aero_table_avx(wind, rho) };
        }
        self.aero_table_in(wind, rho)
    }

    /// [`Kite::aero_table`] compiled for AVX: the same operations (no fused multiply-adds), so the
    /// same bits (tested on a flying kite), in the three-operand encoding, which spares the SSE2
    /// code's register copies.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn aero_table_avx(&mut self, wind: Vec3, rho: f32) {
        self.aero_table_in(wind, rho)
    }

    #[inline(always)]
    fn aero_table_in(&mut self, wind: Vec3, rho: f32) {
        let rot = Mat3::from_quat(self.state.orientation);
        let rot_t = rot.transpose();
        let rel_b = rot_t * (wind - self.state.velocity);
        let omega_b = rot_t * self.state.omega;
        let mut f_sum = Vec3::ZERO;
        let mut m_sum = Vec3::ZERO;
        let mut w_chord = [0f32; SENSORS_PER_SIDE_MAX];
        let mut w_span = [0f32; SENSORS_PER_SIDE_MAX];
        let (mut damp_lin, mut damp_ang) = (Mat3::ZERO, Mat3::ZERO);
        for face in &self.faces {
            let n = face.n;
            let vc = rel_b - omega_b.cross(face.centre_b);
            let speed = vc.length();
            damp_lin += face.damping_lin_b * (DAMPING_BOUND * rho * speed);
            damp_ang += face.damping_ang_b * (DAMPING_BOUND * rho * speed);
            let CpShift { b, uc, us } = face.cp_shift(vc);
            for k in 0..n {
                // the edge the air meets first leads
                let kc = if uc >= 0.0 { k } else { n - 1 - k };
                let ks = if us >= 0.0 { k } else { n - 1 - k };
                w_chord[k] = 1.0 + uc.abs() * ((1.0 - b) * face.thin_w[kc] + b - 1.0);
                w_span[k] = 1.0 + us.abs() * ((1.0 - b) * face.thin_w[ks] + b - 1.0);
            }
            // one weight per panel, row by row, as `wc * ws` (padding lanes weigh nothing)
            let weight = &mut self.panel_weight[..face.lanes[0].len()];
            for (row, wc) in weight.chunks_exact_mut(n).zip(&w_chord[..n]) {
                for (w, ws) in row.iter_mut().zip(&w_span[..n]) {
                    *w = wc * ws;
                }
            }
            // four panels at a time, each lane with the operations of the single-panel form
            // (`rel_b - omega_b x p`, `panel_force`, the weight, `p x f`), the sums in panel order
            let splat = Vec4::splat;
            let (ox, oy, oz) = (splat(omega_b.x), splat(omega_b.y), splat(omega_b.z));
            let out = &mut self.sensor_force_b[face.first..face.first + face.count];
            let [lx, ly, lz, la] = &face.lanes;
            for (g, ((((px, py), pz), a), w)) in lx
                .chunks_exact(4)
                .zip(ly.chunks_exact(4))
                .zip(lz.chunks_exact(4))
                .zip(la.chunks_exact(4))
                .zip(weight.chunks_exact(4))
                .enumerate()
            {
                let (px, py, pz) = (
                    Vec4::from_slice(px),
                    Vec4::from_slice(py),
                    Vec4::from_slice(pz),
                );
                let v = Vec3x4 {
                    x: rel_b.x - (oy * pz - py * oz),
                    y: rel_b.y - (oz * px - pz * ox),
                    z: rel_b.z - (ox * py - px * oy),
                };
                let f = face
                    .table
                    .panel_force_x4(v, face.normal_b, Vec4::from_slice(a), rho);
                let w = Vec4::from_slice(w);
                let (fx, fy, fz) = (f.x * w, f.y * w, f.z * w);
                let (mx, my, mz) = (py * fz - fy * pz, pz * fx - fz * px, px * fy - fx * py);
                let (fx, fy, fz) = (fx.to_array(), fy.to_array(), fz.to_array());
                let (mx, my, mz) = (mx.to_array(), my.to_array(), mz.to_array());
                for (l, out) in out[4 * g..].iter_mut().take(4).enumerate() {
                    let f = Vec3::new(fx[l], fy[l], fz[l]);
                    f_sum += f;
                    m_sum += Vec3::new(mx[l], my[l], mz[l]);
                    *out = f;
                }
            }
        }
        self.forces_in_body = true;
        self.aero_force = rot * f_sum;
        self.aero_moment = rot * m_sum;
        self.aero_damping_lin_b = damp_lin;
        self.aero_damping_ang_b = damp_ang;
    }

    /// Sums the sensor forces (written by another stage, e.g. SPH) into the force and moment
    /// about the centre of gravity.
    pub fn aero_from_sensor_forces(&mut self) {
        self.forces_in_body = false;
        self.aero_damping_lin_b = Mat3::ZERO;
        self.aero_damping_ang_b = Mat3::ZERO;
        let rot = Mat3::from_quat(self.state.orientation);
        let mut f_sum = Vec3::ZERO;
        let mut m_sum = Vec3::ZERO;
        for (p, f) in self.sensor_pos_b.iter().zip(&self.sensor_force) {
            f_sum += *f;
            m_sum += (rot * *p).cross(*f);
        }
        self.aero_force = f_sum;
        self.aero_moment = m_sum;
    }

    /// The latest aerodynamic force on each sensor, world axes, N.
    pub fn sensor_forces_world(&self) -> impl Iterator<Item = Vec3> + '_ {
        let q = self.state.orientation;
        let body = self.forces_in_body;
        self.sensor_force_b
            .iter()
            .zip(&self.sensor_force)
            .map(move |(b, w)| if body { q * *b } else { *w })
    }

    /// World positions of the sensors.
    pub fn sensor_positions(&self) -> impl Iterator<Item = Vec3> + '_ {
        let s = self.state;
        self.sensor_pos_b
            .iter()
            .map(move |p| s.position + s.orientation * *p)
    }

    /// World velocities of the sensors.
    pub fn sensor_velocities(&self) -> impl Iterator<Item = Vec3> + '_ {
        let s = self.state;
        self.sensor_pos_b
            .iter()
            .map(move |p| s.velocity + s.omega.cross(s.orientation * *p))
    }

    /// Gathers the forces and moments of eq. 6.2 and 6.3 about the centre of gravity, integrates
    /// them over `dt` (symplectic Euler, with the gyroscopic term), and returns the predicted
    /// bridle point for the line's solve.
    ///
    /// Aerodynamic damping is stiff: a light sail in fast air has `dt rho A |v| / m` of order one
    /// at 60 Hz, where an explicit step diverges (measured: festival kites blew up at 30 m/s). So the
    /// velocity update is linearly implicit in the damping the aerodynamics reported,
    /// `(m + dt D) dv = dt F` and `(I + dt C) dw = dt (M - w x I w)`: first-order accurate like the
    /// explicit step, and stable whatever the airspeed.
    pub fn predict(&mut self, dt: f32, gravity: Vec3) -> BodyLink {
        let s = self.state;
        let rot = Mat3::from_quat(s.orientation);
        let arm = rot * self.bridle_b;
        let mut force = self.aero_force + gravity * self.mass_kg + self.line_force;
        let mut moment = self.aero_moment + arm.cross(self.line_force);
        for (a, f) in self.tail_attach_b.iter().zip(&self.tail_force) {
            force += *f;
            moment += (rot * *a).cross(*f);
        }
        let rot_t = rot.transpose();
        let lin = Mat3::IDENTITY * self.mass_kg + self.aero_damping_lin_b * dt;
        self.inv_mass_eff = rot * lin.inverse() * rot_t;
        let velocity = s.velocity + self.inv_mass_eff * (force * dt);
        let w_b = rot_t * s.omega;
        let m_b = rot_t * moment;
        let inv_ang = (self.inertia_b + self.aero_damping_ang_b * dt).inverse();
        let w_b = w_b + inv_ang * (dt * (m_b - w_b.cross(self.inertia_b * w_b)));
        let omega = rot * w_b;
        let position = s.position + dt * velocity;
        let orientation = (Quat::from_scaled_axis(omega * dt) * s.orientation).normalize();
        self.predicted = KiteState {
            position,
            orientation,
            velocity,
            omega,
        };
        let rot_p = Mat3::from_quat(orientation);
        let arm = rot_p * self.bridle_b;
        BodyLink {
            node: self.node,
            position: position + arm,
            velocity: velocity + omega.cross(arm),
            // The line must see the body it moves: the damped effective masses, so that in a
            // steady pull its impulse balances the whole force (with the bare masses a damped
            // kite would report a fraction of its pull).
            inv_mass: self
                .pull_dir
                .dot(self.inv_mass_eff * self.pull_dir)
                .max(1e-9),
            inv_inertia_world: rot_p * inv_ang * rot_p.transpose(),
            arm,
            positional_impulse: Vec3::ZERO,
            force: Vec3::ZERO,
            tension_n: 0.0,
        }
    }

    /// Moves the predicted kite by the line's positional impulse (translation `p / m`, rotation
    /// `I^-1 (r x p)`), then derives the velocities from the old and new poses.
    pub fn apply_link(&mut self, link: &BodyLink, dt: f32) {
        let p = link.positional_impulse;
        let pr = self.predicted;
        let mut position = pr.position + self.inv_mass_eff * p;
        // the ground: a crashed kite lies on it instead of falling through
        let clearance = GROUND_CLEARANCE_M;
        if position.y < clearance {
            position.y = clearance;
        }
        if let Some(d) = p.try_normalize() {
            self.pull_dir = d;
        }
        // The line found its impulse with the kite in its predicted pose, turned by the step's
        // free rotation `turn` from where it was. Turning the kite by it as found would balance
        // the moments with the pull's direction turned back by `turn` against the sail, and under
        // strong aerodynamic damping that turn is `dt M / D` (first order in dt, not dt^2): the
        // trim then moved with the step (thesis-single-table on Okamoto's table, 32.7 N and
        // 61.1 degrees at 1/30 s, 40.2 N and 59.3 degrees at 1/240 s). Expressed in the pose the
        // step started from (`turn p`), the moments balance at the kite's own orientation when it
        // is steady, whatever dt: `I^-1 (r x turn p)` in the predicted pose is
        // `R_p I_b^-1 (b x R^T p)`.
        let turn = pr.orientation * self.state.orientation.conjugate();
        let dtheta = link.inv_inertia_world * link.arm.cross(turn * p);
        let orientation = (Quat::from_scaled_axis(dtheta) * pr.orientation).normalize();
        let old = self.state;
        let mut grounded = false;
        // the kite on the ground (sim::ground): its lowest point (a sensor of the sail, a tail
        // attachment or the bridle point, where the line meets it), where it reaches below, is
        // put on the ground and the kite's slide held back by the grass
        if position.y < self.reach_m {
            let lowest = self
                .sensor_pos_b
                .iter()
                .chain(&self.tail_attach_b)
                .chain(std::iter::once(&self.bridle_b))
                .map(|s| (orientation * *s).y)
                .fold(f32::INFINITY, f32::min);
            if position.y + lowest < crate::sim::ground::GROUND_Y_M {
                let mut low = position + Vec3::Y * lowest;
                let low_prev = old.position + Vec3::Y * lowest;
                crate::sim::ground::contact(
                    &mut low,
                    low_prev,
                    Some(crate::sim::ground::GROUND_Y_M),
                );
                position = low - Vec3::Y * lowest;
                grounded = true;
            }
        }
        let mut dq = orientation * old.orientation.conjugate();
        if dq.w < 0.0 {
            dq = -dq;
        }
        self.state = KiteState {
            position,
            orientation,
            velocity: (position - old.position) / dt,
            omega: dq.to_scaled_axis() / dt,
        };
        self.grounded = grounded;
        self.line_force = link.force;
        self.tension_n = link.tension_n;
        self.node = link.node;
    }

    /// Steps the tails from their attachment points on the kite's new pose; `wind` is the ambient
    /// wind at the kite (the position-based tail uses it for all its nodes).
    pub fn step_tails(&mut self, dt: f32, env: &LineEnv, wind: Vec3) {
        let s = self.state;
        for ((tail, a), f) in self
            .tails
            .iter_mut()
            .zip(&self.tail_attach_b)
            .zip(&mut self.tail_force)
        {
            let r = s.orientation * *a;
            *f = tail.step(dt, env, wind, s.position + r, s.velocity + s.omega.cross(r));
        }
    }

    /// True when every state value of the kite and its tails is finite.
    pub fn is_finite(&self) -> bool {
        let s = &self.state;
        all_finite(&[
            s.position,
            s.velocity,
            s.omega,
            s.orientation.xyz(),
            Vec3::splat(s.orientation.w),
            self.aero_force,
            self.aero_moment,
            self.line_force,
        ]) && all_finite(&self.tail_force)
            && self.tails.iter().all(|t| t.is_finite())
    }

    /// Back to the launch pose, at rest.
    pub fn reset(&mut self) {
        if let Some(v) = &mut self.vlm {
            v.wake.horseshoes.clear();
        }
        self.state = self.launch;
        self.predicted = self.launch;
        self.tails = self.tails_launch.clone();
        self.tail_force.iter_mut().for_each(|f| *f = Vec3::ZERO);
        self.sensor_force.iter_mut().for_each(|f| *f = Vec3::ZERO);
        self.sensor_force_b.iter_mut().for_each(|f| *f = Vec3::ZERO);
        self.aero_force = Vec3::ZERO;
        self.aero_moment = Vec3::ZERO;
        self.line_force = Vec3::ZERO;
        self.tension_n = 0.0;
    }

    /// Angle of attack of face 0 in the wind `wind`, degrees (for summaries and tests).
    pub fn angle_of_attack_deg(&self, wind: Vec3) -> f32 {
        let rel = wind - self.state.velocity;
        let n = self.state.orientation * self.faces[0].normal_b;
        let sp = rel.length();
        if sp < 1e-6 {
            return 0.0;
        }
        (n.dot(rel) / sp).abs().min(1.0).asin().to_degrees()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn build() -> KiteBuild {
        KiteBuild {
            shape: KiteShape::Rectangle,
            width_m: 0.8,
            height_m: 1.2,
            areal_density_kg_m2: 0.2,
            spar_mass_per_length_kg_m: 0.0,
            sensors_per_side: 13,
            bridle: BridleParams::default(),
            tails: TailSpec {
                count: 0,
                ..Default::default()
            },
            aero: AeroModel::Okamoto,
        }
    }

    #[test]
    fn mass_and_inertia_of_a_plate() {
        let k = Kite::new(1, "k", "#fff", build(), KiteMount::at_origin());
        assert!((k.mass_kg - 0.192).abs() < 1e-5);
        // discrete plate: I_xx = m (h^2 / 12) (1 - 1/n^2) about the span axis
        let n2 = 169.0;
        let ixx = k.mass_kg * 1.44 / 12.0 * (1.0 - 1.0 / n2);
        let iyy = k.mass_kg * 0.64 / 12.0 * (1.0 - 1.0 / n2);
        assert!((k.inertia_b.x_axis.x - ixx).abs() < 1e-5 * ixx.max(1.0));
        assert!((k.inertia_b.y_axis.y - iyy).abs() < 1e-5);
        assert!((k.inertia_b.z_axis.z - ixx - iyy).abs() < 1e-5);
    }

    #[test]
    fn centre_of_pressure_follows_the_law() {
        // kite still, wind at angle alpha onto the front face from the leading edge side
        for alpha in [10.0f32, 30.0, 60.0, 85.0] {
            let mut k = Kite::new(1, "k", "#fff", build(), KiteMount::at_origin());
            let q = Quat::IDENTITY;
            k.state.orientation = q; // body = world: sail in x-y, normal +z, leading edge +y
            let a = alpha.to_radians();
            // the air comes from the top edge (+y) and meets the front (+z) face
            let wind = Vec3::new(0.0, -a.cos(), -a.sin()) * 8.0;
            k.aero_table(wind, 1.21);
            // moment about the span axis (x) over the normal force gives the CP's chord position
            let n_force = -k.aero_force.z;
            let t_force = k.aero_force.y;
            // m_x = y F_z - z F_y, with all panels at z = 0
            let y_cp = k.aero_moment.x / k.aero_force.z;
            let expect_y = 0.6 - cp_chord_fraction(alpha) * 1.2;
            assert!(n_force > 0.0 && t_force.abs() < n_force, "alpha {alpha}");
            assert!(
                (y_cp - expect_y).abs() < 0.01,
                "alpha {alpha}: cp at y {y_cp}, law {expect_y}"
            );
        }
    }

    /// The AVX build of the table aerodynamics (`aero_table_avx`, what `aero_table` runs on a CPU
    /// with AVX, `panel_force_x4` inlined into it) gives the portable body's bits, every output:
    /// thesis-single-table's kite at each step of its first 3 s of flight, in the wind it flies
    /// in and in a stronger gust from the side.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx_table_aerodynamics_gives_the_scalar_bits() {
        if !is_x86_feature_detected!("avx") {
            eprintln!("skipped: this CPU lacks AVX");
            return;
        }
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenes/thesis-single-table.toml");
        let scene = crate::sim::Scene::from_file(&path).expect("thesis-single-table");
        let mut world = crate::sim::World::from_scene(&scene);
        let bits = |k: &Kite| {
            let mut v = vec![k.forces_in_body as u32];
            let mats = [k.aero_damping_lin_b, k.aero_damping_ang_b];
            let vecs = [k.aero_force, k.aero_moment].into_iter();
            v.extend(
                mats.iter()
                    .flat_map(|m| m.to_cols_array())
                    .map(f32::to_bits),
            );
            v.extend(
                vecs.chain(k.sensor_force_b.iter().copied())
                    .flat_map(|f| f.to_array().map(f32::to_bits)),
            );
            v
        };
        for step in 0..300 {
            world.step(&[]);
            let kite = &world.kites()[0];
            let wind = world.wind_at(kite.state.position);
            for w in [wind, 1.4 * wind + Vec3::new(0.0, 0.8, 3.0)] {
                let (mut a, mut b) = (kite.clone(), kite.clone());
                a.aero_table_in(w, crate::sim::AIR_DENSITY_KG_M3);
                // SAFETY: this CPU has AVX (checked above).
                unsafe { b.aero_table_avx(w, crate::sim::AIR_DENSITY_KG_M3) };
                assert!(a.aero_force.length() > 1.0, "step {step}: the kite flies");
                assert_eq!(bits(&a), bits(&b), "step {step}, wind {w}");
            }
        }
    }

    #[test]
    fn rotation_is_damped_by_the_panels() {
        let mut k = Kite::new(1, "k", "#fff", build(), KiteMount::at_origin());
        k.state.orientation = Quat::IDENTITY;
        k.state.omega = Vec3::new(0.0, 2.0, 0.0); // yawing about the chord axis
        k.aero_table(Vec3::new(0.0, -2.0, -8.0), 1.21);
        assert!(
            k.aero_moment.y < 0.0,
            "a yawing kite meets a moment against its rate: {}",
            k.aero_moment
        );
    }
}
