//! Scene files (TOML) into a [`super::World`]. See `docs/scenes.md` for every field.
//!
//! Unknown fields are refused (`deny_unknown_fields`); every value is range-checked in
//! [`Scene::validate`]; errors name the field (`kites[0].bridle.chord_fraction`) and the problem.

use serde::{Deserialize, Serialize};

use super::kite::tail::TailSpec;
use super::kite::{AeroModel, BridleParams, KiteBuild, KiteShape};
use super::limits::{SENSORS_PER_SIDE_MAX, SENSORS_PER_SIDE_MIN};

use super::line::{
    CsmParams, KiteEnd, LineEnd, LineMethod, LineParams, MassSpringParams, XpbdParams,
};
use super::wind::ambient::{WindParams, WindProfile};

/// A refused scene: which field, and what is wrong with it.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("cannot read scene file {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    /// TOML syntax or a field of the wrong type or name; the message names the field.
    #[error("scene {name}: {message}")]
    Parse { name: String, message: String },
    /// A value outside its valid range.
    #[error("scene {name}: field `{field}`: {problem}")]
    Invalid {
        name: String,
        field: String,
        problem: String,
    },
}

/// A whole scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Seed of every random choice (gusts, emitter jitter).
    #[serde(default)]
    pub seed: u64,
    /// Physics time step, s.
    #[serde(default = "default_dt")]
    pub dt_s: f32,
    #[serde(default)]
    pub wind: WindParams,
    #[serde(default)]
    pub kites: Vec<KiteSpec>,
    #[serde(default)]
    pub lines: Vec<LineSpec>,
    /// SPH wind of the `aero = "sph"` kites (thesis ch. 5); default the thesis' preset.
    #[serde(default)]
    pub sph: super::wind::sph::SphParams,
}

fn default_dt() -> f32 {
    1.0 / 60.0
}

/// One kite.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KiteSpec {
    pub name: String,
    #[serde(default = "default_color")]
    pub color: String,
    /// Name of the line it sits on.
    pub line: String,
    /// Node of that line it sits on; default the last (a train puts its sub-kites on inner nodes).
    #[serde(default)]
    pub line_node: Option<usize>,
    #[serde(default)]
    pub shape: KiteShape,
    /// Span, m (a box kite: its square section's side).
    #[serde(default = "default_width")]
    pub width_m: f32,
    /// Chord, m (a box kite: its length along the wind).
    #[serde(default = "default_height")]
    pub height_m: f32,
    /// Sail mass per area, kg/m^2 (predecessor code: 0.2).
    #[serde(default = "default_areal_density")]
    pub areal_density_kg_m2: f32,
    /// Spar mass per length, kg/m: a cross of two spars on a flat kite, four longerons on a box.
    #[serde(default = "default_spar")]
    pub spar_mass_per_length_kg_m: f32,
    /// Sensor grid per face, n x n (thesis: 13 x 13 = 169).
    #[serde(default = "default_sensors")]
    pub sensors_per_side: usize,
    #[serde(default)]
    pub bridle: BridleParams,
    #[serde(default)]
    pub tails: TailSpec,
    /// `plate` (flat-plate theory per panel, the default), `okamoto` (Okamoto's coefficient
    /// tables; `table` is its older name), `vlm` (a vortex lattice over the kite's faces, with the
    /// plate's edge vortices and post-stall; the same aspect ratios as `plate`) or `sph` (SPH
    /// wind).
    #[serde(default)]
    pub aero: AeroModel,
}

/// Face aspect ratios the `plate` model is meant for (span / chord): its side-edge vortex constant
/// is published for 0.05 to 1 and extrapolated beyond (see `aero/plate.rs`; the vortex-lift
/// decomposition was checked on data of 0.5 to 3), and its normal-force slope stays within the
/// kite's implicit damping bound (2.0) up to about 3; outside, a scene is refused.
pub const PLATE_ASPECT_RATIO: (f32, f32) = (0.2, 3.0);

fn default_color() -> String {
    "#e03c31".into()
}
fn default_width() -> f32 {
    0.8
}
fn default_height() -> f32 {
    1.2
}
fn default_areal_density() -> f32 {
    0.2
}
fn default_spar() -> f32 {
    0.01
}
fn default_sensors() -> usize {
    13
}

impl KiteSpec {
    /// A rectangle kite with the predecessor code's defaults, on the default aerodynamics.
    pub fn default_rectangle(name: &str, color: &str, line: &str) -> KiteSpec {
        KiteSpec {
            name: name.into(),
            color: color.into(),
            line: line.into(),
            line_node: None,
            shape: KiteShape::Rectangle,
            width_m: default_width(),
            height_m: default_height(),
            areal_density_kg_m2: default_areal_density(),
            spar_mass_per_length_kg_m: default_spar(),
            sensors_per_side: default_sensors(),
            bridle: BridleParams::default(),
            tails: TailSpec::default(),
            aero: AeroModel::default(),
        }
    }

    pub fn build(&self) -> KiteBuild {
        KiteBuild {
            shape: self.shape,
            width_m: self.width_m,
            height_m: self.height_m,
            areal_density_kg_m2: self.areal_density_kg_m2,
            spar_mass_per_length_kg_m: self.spar_mass_per_length_kg_m,
            sensors_per_side: self.sensors_per_side,
            bridle: self.bridle,
            tails: self.tails,
            aero: self.aero,
        }
    }
}

/// One line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LineSpec {
    pub name: String,
    #[serde(default = "default_method")]
    pub method: LineMethod,
    /// Hand position, m.
    #[serde(default = "default_hand")]
    pub hand: [f32; 3],
    /// Where the line points at launch (its far end for a straight line), m.
    pub toward: [f32; 3],
    pub length_m: f32,
    #[serde(default = "default_segment")]
    pub segment_length_m: f32,
    #[serde(default = "default_mass_per_length")]
    pub mass_per_length_kg_m: f32,
    #[serde(default = "default_diameter")]
    pub diameter_m: f32,
    #[serde(default = "default_line_cd")]
    pub drag_coefficient: f32,
    #[serde(default = "default_kite_end")]
    pub kite_end: KiteEnd,
    #[serde(default = "default_end")]
    pub end: LineEnd,
    #[serde(default)]
    pub csm: CsmParams,
    #[serde(default)]
    pub xpbd: XpbdParams,
    #[serde(default)]
    pub mass_spring: MassSpringParams,
}

fn default_method() -> LineMethod {
    LineMethod::Csm
}
fn default_hand() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}
fn default_segment() -> f32 {
    0.1
}
fn default_mass_per_length() -> f32 {
    0.0015
}
fn default_diameter() -> f32 {
    0.001
}
fn default_line_cd() -> f32 {
    1.1
}
fn default_kite_end() -> KiteEnd {
    KiteEnd::Constraint
}
fn default_end() -> LineEnd {
    LineEnd::Free
}

impl LineSpec {
    pub fn params(&self) -> LineParams {
        LineParams {
            method: self.method,
            segment_length_m: self.segment_length_m,
            mass_per_length_kg_m: self.mass_per_length_kg_m,
            diameter_m: self.diameter_m,
            drag_coefficient: self.drag_coefficient,
            kite_end: self.kite_end,
            csm: self.csm,
            xpbd: self.xpbd,
            mass_spring: self.mass_spring,
        }
    }
}

impl Scene {
    /// Parses a scene from TOML text; `name` is used in messages (usually the file name).
    pub fn from_toml(name: &str, text: &str) -> Result<Scene, SceneError> {
        let scene: Scene = toml::from_str(text).map_err(|e| SceneError::Parse {
            name: name.into(),
            message: e.to_string(),
        })?;
        scene.validate(name)?;
        Ok(scene)
    }

    pub fn from_file(path: &std::path::Path) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml(&path.display().to_string(), &text)
    }

    /// Range checks; the first problem found is returned, naming its field.
    pub fn validate(&self, name: &str) -> Result<(), SceneError> {
        let c = Check { scene: name };
        if !(self.dt_s > 0.0 && self.dt_s <= 0.05) {
            return Err(c.bad(
                "dt_s".into(),
                format!("must be in (0, 0.05] seconds, got {}", self.dt_s),
            ));
        }
        self.validate_wind(&c)?;
        self.validate_sph(&c)?;
        for (i, l) in self.lines.iter().enumerate() {
            self.validate_line(&c, i, l)?;
        }
        for (i, k) in self.kites.iter().enumerate() {
            self.validate_kite(&c, i, k)?;
        }
        Ok(())
    }

    fn validate_wind(&self, c: &Check) -> Result<(), SceneError> {
        c.range("wind.speed_m_s".into(), self.wind.speed_m_s, 0.0, 40.0)?;
        c.range(
            "wind.direction_deg".into(),
            self.wind.direction_deg,
            -360.0,
            360.0,
        )?;
        c.positive(
            "wind.reference_height_m".into(),
            self.wind.reference_height_m,
        )?;
        match self.wind.profile {
            WindProfile::Uniform => {}
            WindProfile::Power { exponent } => {
                c.range("wind.profile.exponent".into(), exponent, 0.0, 0.6)?
            }
            WindProfile::Log { roughness_m } => {
                c.range("wind.profile.roughness_m".into(), roughness_m, 1e-4, 2.0)?
            }
        }
        if let Some(g) = self.wind.gusts {
            c.range("wind.gusts.intensity".into(), g.intensity, 0.0, 0.5)?;
            c.range(
                "wind.gusts.direction_deg".into(),
                g.direction_deg,
                0.0,
                45.0,
            )?;
        }
        Ok(())
    }

    fn validate_line(&self, c: &Check, i: usize, l: &LineSpec) -> Result<(), SceneError> {
        let f = |s: &str| format!("lines[{i}].{s}");
        if self.lines[..i].iter().any(|o| o.name == l.name) {
            return Err(c.bad(f("name"), format!("a second line named `{}`", l.name)));
        }
        c.positive(f("length_m"), l.length_m)?;
        c.positive(f("segment_length_m"), l.segment_length_m)?;
        if l.length_m / l.segment_length_m > 10_000.0 {
            return Err(c.bad(f("segment_length_m"), "more than 10000 segments".into()));
        }
        if l.length_m / l.segment_length_m < 1.5 {
            return Err(c.bad(
                f("segment_length_m"),
                "a line needs at least 2 segments".into(),
            ));
        }
        c.positive(f("mass_per_length_kg_m"), l.mass_per_length_kg_m)?;
        c.range(f("diameter_m"), l.diameter_m, 0.0, 0.05)?;
        c.range(f("drag_coefficient"), l.drag_coefficient, 0.0, 3.0)?;
        if !l.hand.iter().chain(&l.toward).all(|x| x.is_finite()) {
            return Err(c.bad(f("hand"), "not finite".into()));
        }
        if l.hand == l.toward {
            return Err(c.bad(f("toward"), "must differ from `hand`".into()));
        }
        if let KiteEnd::Spring { k_n_per_m } = l.kite_end {
            c.positive(f("kite_end.k_n_per_m"), k_n_per_m)?;
        }
        match l.end {
            LineEnd::Free => {}
            LineEnd::Fixed { position } => {
                if !position.iter().all(|x| x.is_finite()) {
                    return Err(c.bad(f("end.position"), "not finite".into()));
                }
            }
            LineEnd::Mass { mass_kg } => c.range(f("end.mass_kg"), mass_kg, 1e-6, 1000.0)?,
        }
        c.range(f("csm.alpha"), l.csm.alpha, 0.0, 1.0)?;
        c.range(f("csm.beta"), l.csm.beta, 0.0, 1.0)?;
        // a chain region spans 2 w + 1 nodes: it needs one neighbour on each side at least
        c.count(f("csm.half_width"), l.csm.half_width, 1, 50)?;
        c.range(f("csm.max_strain"), l.csm.max_strain, 0.0, 1.0)?;
        c.count(f("xpbd.iterations"), l.xpbd.iterations, 1, 1000)?;
        // sub-steps multiply the line's cost: 1000 of 100 segments is some 0.1 s a step
        c.count(f("xpbd.substeps"), l.xpbd.substeps, 1, 1000)?;
        c.range(
            f("xpbd.compliance_m_per_n"),
            l.xpbd.compliance_m_per_n,
            0.0,
            1.0,
        )?;
        c.positive(f("mass_spring.k_n_per_m"), l.mass_spring.k_n_per_m)?;
        c.range(
            f("mass_spring.damping_n_s_per_m"),
            l.mass_spring.damping_n_s_per_m,
            0.0,
            1e4,
        )
    }

    /// The SPH wind's preset, checked whether or not a kite uses it (a room may switch a kite
    /// to SPH later). Bounds on what multiplies cost: particles, sub-steps, the emitter's layer.
    fn validate_sph(&self, c: &Check) -> Result<(), SceneError> {
        let p = &self.sph;
        c.count("sph.max_particles".into(), p.max_particles, 1, 200_000)?;
        c.range("sph.spacing_m".into(), p.spacing_m, 0.01, 1.0)?;
        c.range(
            "sph.support_over_spacing".into(),
            p.support_over_spacing,
            1.0,
            4.0,
        )?;
        c.positive("sph.air_density_kg_m3".into(), p.air_density_kg_m3)?;
        c.range("sph.sound_speed_m_s".into(), p.sound_speed_m_s, 0.1, 1000.0)?;
        c.range("sph.exponent".into(), p.exponent, 1.0, 7.0)?;
        c.range("sph.viscosity".into(), p.viscosity, 0.0, 10.0)?;
        c.range(
            "sph.artificial_viscosity".into(),
            p.artificial_viscosity,
            0.0,
            10.0,
        )?;
        c.range("sph.sensor_friction".into(), p.sensor_friction, 0.0, 10.0)?;
        c.range(
            "sph.friction_sound_speed_m_s".into(),
            p.friction_sound_speed_m_s,
            0.0,
            1000.0,
        )?;
        c.range("sph.cfl".into(), p.cfl, 1e-3, 1.0)?;
        c.range("sph.flow_courant".into(), p.flow_courant, 1e-3, 1.0)?;
        c.count("sph.max_substeps".into(), p.max_substeps as usize, 1, 256)?;
        c.range("sph.emitter_side_m".into(), p.emitter_side_m, 0.05, 20.0)?;
        c.range(
            "sph.emitter_upstream_m".into(),
            p.emitter_upstream_m,
            0.0,
            50.0,
        )?;
        c.range("sph.inflow_buffer_m".into(), p.inflow_buffer_m, 0.0, 10.0)?;
        c.range(
            "sph.region_downstream_m".into(),
            p.region_downstream_m,
            0.1,
            200.0,
        )?;
        c.range(
            "sph.active_downstream_m".into(),
            p.active_downstream_m,
            0.0,
            200.0,
        )?;
        c.range("sph.region_margin_m".into(), p.region_margin_m, 0.0, 20.0)?;
        c.range("sph.jitter".into(), p.jitter, 0.0, 0.5)?;
        c.range("sph.box_upstream_m".into(), p.box_upstream_m, 0.0, 50.0)?;
        c.range("sph.box_downstream_m".into(), p.box_downstream_m, 0.0, 50.0)?;
        c.range("sph.box_half_width_m".into(), p.box_half_width_m, 0.0, 50.0)?;
        c.range(
            "sph.box_half_height_m".into(),
            p.box_half_height_m,
            0.0,
            50.0,
        )?;
        c.range(
            "sph.background_pressure".into(),
            p.background_pressure,
            0.0,
            10.0,
        )?;
        if p.formulation == super::wind::sph::Formulation::Box {
            // the buffers are a kernel support thick on each face: the interior needs room
            let h = p.support_m();
            for (field, extent) in [
                ("sph.box_upstream_m", p.box_upstream_m + p.box_downstream_m),
                ("sph.box_half_width_m", 2.0 * p.box_half_width_m),
                ("sph.box_half_height_m", 2.0 * p.box_half_height_m),
            ] {
                if extent < 4.0 * h {
                    return Err(c.bad(
                        field.into(),
                        format!(
                            "the box is {extent} m across there, less than 4 kernel supports \
                             ({} m): no interior is left between its buffers",
                            4.0 * h
                        ),
                    ));
                }
            }
            // the box is filled at rest density: its lattice must fit the particle cap
            let fill = p.box_particles();
            if fill > p.max_particles as f64 {
                return Err(c.bad(
                    "sph.box_half_width_m".into(),
                    format!(
                        "the box holds {fill:.0} particles at sph.spacing_m = {} m, more than \
                         sph.max_particles ({})",
                        p.spacing_m, p.max_particles
                    ),
                ));
            }
        }
        // one emitted layer must leave room for the stream: at 1 mm spacing a 1.6 m square is
        // 2.6 M particles a layer, and a 30 000-particle wind would emit nothing
        let per_layer = (p.emitter_side_m / p.spacing_m).ceil().powi(2);
        if per_layer > 0.25 * p.max_particles as f32 {
            return Err(c.bad(
                "sph.spacing_m".into(),
                format!(
                    "the {} m emitter square needs {per_layer} particles a layer at {} m, \
                     more than a quarter of sph.max_particles ({})",
                    p.emitter_side_m, p.spacing_m, p.max_particles
                ),
            ));
        }
        Ok(())
    }

    fn validate_kite(&self, c: &Check, i: usize, k: &KiteSpec) -> Result<(), SceneError> {
        let f = |s: &str| format!("kites[{i}].{s}");
        if self.kites[..i].iter().any(|o| o.name == k.name) {
            return Err(c.bad(f("name"), format!("a second kite named `{}`", k.name)));
        }
        let Some(line) = self.lines.iter().find(|l| l.name == k.line) else {
            return Err(c.bad(f("line"), format!("no line named `{}`", k.line)));
        };
        if let Some(node) = k.line_node {
            let nodes = (line.length_m / line.segment_length_m).round().max(1.0) as usize + 1;
            if node < 2 || node >= nodes {
                return Err(c.bad(
                    f("line_node"),
                    format!(
                        "must be in 2..{nodes} (the nodes of line `{}`), got {node}",
                        k.line
                    ),
                ));
            }
        }
        if self.kites[..i]
            .iter()
            .any(|o| o.line == k.line && o.line_node == k.line_node)
        {
            return Err(c.bad(
                f("line_node"),
                format!(
                    "another kite already sits on that node of line `{}`",
                    k.line
                ),
            ));
        }
        c.range(f("width_m"), k.width_m, 0.05, 20.0)?;
        c.range(f("height_m"), k.height_m, 0.05, 20.0)?;
        if matches!(k.aero, AeroModel::Plate | AeroModel::Vlm) {
            // each face of a flat or box kite is width_m (span) by height_m (chord)
            let ar = k.width_m / k.height_m;
            if !(PLATE_ASPECT_RATIO.0..=PLATE_ASPECT_RATIO.1).contains(&ar) {
                return Err(c.bad(
                    f("aero"),
                    format!(
                        "`{}` covers faces of aspect ratio (width_m / height_m) {} to {}, \
                         this kite's is {ar:.3}; use `okamoto` or change the kite's size",
                        k.aero.name(),
                        PLATE_ASPECT_RATIO.0,
                        PLATE_ASPECT_RATIO.1
                    ),
                ));
            }
        }
        c.positive(f("areal_density_kg_m2"), k.areal_density_kg_m2)?;
        c.range(
            f("spar_mass_per_length_kg_m"),
            k.spar_mass_per_length_kg_m,
            0.0,
            1.0,
        )?;
        c.count(
            f("sensors_per_side"),
            k.sensors_per_side,
            SENSORS_PER_SIDE_MIN,
            SENSORS_PER_SIDE_MAX,
        )?;
        c.range(
            f("bridle.chord_fraction"),
            k.bridle.chord_fraction,
            0.0,
            1.0,
        )?;
        c.range(
            f("bridle.standoff_m"),
            k.bridle.standoff_m,
            0.0,
            5.0 * k.height_m,
        )?;
        if k.tails.count > 8 {
            return Err(c.bad(
                f("tails.count"),
                format!("at most 8, got {}", k.tails.count),
            ));
        }
        if k.tails.count == 0 {
            return Ok(());
        }
        let t = &k.tails;
        c.count(f("tails.segments"), t.segments, 1, 200)?;
        c.positive(f("tails.segment_length_m"), t.segment_length_m)?;
        c.positive(f("tails.mass_per_length_kg_m"), t.mass_per_length_kg_m)?;
        c.positive(f("tails.k_n_per_m"), t.k_n_per_m)?;
        c.range(
            f("tails.damping_n_s_per_m"),
            t.damping_n_s_per_m,
            0.0,
            100.0,
        )?;
        c.range(f("tails.width_m"), t.width_m, 0.0, 1.0)?;
        c.range(f("tails.drag_coefficient"), t.drag_coefficient, 0.0, 3.0)
    }
}

/// The checks of [`Scene::validate`]: each error names the scene, the field and the problem.
struct Check<'a> {
    scene: &'a str,
}

impl Check<'_> {
    fn bad(&self, field: String, problem: String) -> SceneError {
        SceneError::Invalid {
            name: self.scene.into(),
            field,
            problem,
        }
    }

    fn positive(&self, field: String, v: f32) -> Result<(), SceneError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.bad(field, format!("must be positive, got {v}")))
        }
    }

    fn range(&self, field: String, v: f32, lo: f32, hi: f32) -> Result<(), SceneError> {
        if v.is_finite() && v >= lo && v <= hi {
            Ok(())
        } else {
            Err(self.bad(field, format!("must be in [{lo}, {hi}], got {v}")))
        }
    }

    /// A whole number in `lo..=hi`.
    fn count(&self, field: String, v: usize, lo: usize, hi: usize) -> Result<(), SceneError> {
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(self.bad(field, format!("must be in {lo}..={hi}, got {v}")))
        }
    }
}
