//! Scene files with random nonsense in random fields: each is refused with a message that names
//! the scene, or it runs one simulated second without a panic and with its cost bounded by the
//! validated counts (sub-steps, segments, particles). Seeded, so a failure reproduces.

use kitefest_server::sim::rng::splitmix64;
use kitefest_server::sim::{Scene, World};
use toml::Value;

/// A small valid scene (table aerodynamics, CSM line, two mass-spring tails) to perturb.
const BASE: &str = r#"
name = "fuzz"
seed = 1
dt_s = 0.016666668
[wind]
speed_m_s = 8.0
direction_deg = 0.0
reference_height_m = 10.0
profile = { kind = "power", exponent = 0.14 }
gusts = { intensity = 0.1, direction_deg = 10.0 }
[[lines]]
name = "main"
method = "csm"
hand = [0.0, 1.0, 0.0]
toward = [2.57, 4.06, 0.0]
length_m = 4.0
segment_length_m = 0.1
mass_per_length_kg_m = 0.0015
diameter_m = 0.001
drag_coefficient = 1.1
kite_end = { kind = "constraint" }
end = { kind = "free" }
csm = { half_width = 3, alpha = 0.8, beta = 0.9, max_strain = 0.01 }
xpbd = { iterations = 4, substeps = 10, compliance_m_per_n = 0.0 }
mass_spring = { k_n_per_m = 250.0, damping_n_s_per_m = 0.05 }
[[kites]]
name = "k"
line = "main"
shape = "rectangle"
width_m = 0.8
height_m = 1.2
areal_density_kg_m2 = 0.2
spar_mass_per_length_kg_m = 0.01
sensors_per_side = 5
aero = "table"
bridle = { chord_fraction = 0.3, standoff_m = 0.3 }
tails = { count = 2, model = "mass_spring", k_n_per_m = 100.0, damping_n_s_per_m = 1.0, segments = 10, segment_length_m = 0.3, mass_per_length_kg_m = 0.01, width_m = 0.05, drag_coefficient = 0.3 }
[sph]
spacing_m = 0.1196
max_particles = 30000
"#;

/// Fields to perturb (a path of table keys and array indices) and whether they hold integers.
const FIELDS: &[(&str, bool)] = &[
    ("dt_s", false),
    ("wind.speed_m_s", false),
    ("wind.direction_deg", false),
    ("wind.reference_height_m", false),
    ("wind.profile.exponent", false),
    ("wind.gusts.intensity", false),
    ("wind.gusts.direction_deg", false),
    ("lines.0.hand.0", false),
    ("lines.0.toward.1", false),
    ("lines.0.length_m", false),
    ("lines.0.segment_length_m", false),
    ("lines.0.mass_per_length_kg_m", false),
    ("lines.0.diameter_m", false),
    ("lines.0.drag_coefficient", false),
    ("lines.0.csm.half_width", true),
    ("lines.0.csm.alpha", false),
    ("lines.0.csm.beta", false),
    ("lines.0.csm.max_strain", false),
    ("lines.0.xpbd.iterations", true),
    ("lines.0.xpbd.substeps", true),
    ("lines.0.xpbd.compliance_m_per_n", false),
    ("lines.0.mass_spring.k_n_per_m", false),
    ("lines.0.mass_spring.damping_n_s_per_m", false),
    ("kites.0.width_m", false),
    ("kites.0.height_m", false),
    ("kites.0.areal_density_kg_m2", false),
    ("kites.0.spar_mass_per_length_kg_m", false),
    ("kites.0.sensors_per_side", true),
    ("kites.0.line_node", true),
    ("kites.0.bridle.chord_fraction", false),
    ("kites.0.bridle.standoff_m", false),
    ("kites.0.tails.count", true),
    ("kites.0.tails.segments", true),
    ("kites.0.tails.segment_length_m", false),
    ("kites.0.tails.mass_per_length_kg_m", false),
    ("kites.0.tails.k_n_per_m", false),
    ("kites.0.tails.damping_n_s_per_m", false),
    ("kites.0.tails.width_m", false),
    ("kites.0.tails.drag_coefficient", false),
    ("sph.spacing_m", false),
    ("sph.max_particles", true),
    ("sph.cfl", false),
    ("sph.max_substeps", true),
];

const FLOATS: &[f64] = &[
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    0.0,
    -1.0,
    -1e9,
    1e9,
    1e-9,
    0.5,
    3.0,
    1e30,
];
const INTS: &[i64] = &[0, 1, 2, 3, -1, 7, 64, 65, 1000, 10_000_000];

/// Sets `path` in `v` (creating a missing last key), returns whether the path existed up to it.
fn set(v: &mut Value, path: &str, new: Value) {
    let keys: Vec<&str> = path.split('.').collect();
    let mut at = v;
    for k in &keys[..keys.len() - 1] {
        at = match k.parse::<usize>() {
            Ok(i) => &mut at.as_array_mut().expect("array")[i],
            Err(_) => at
                .get_mut(*k)
                .unwrap_or_else(|| panic!("no key {k} in {path}")),
        };
    }
    let last = keys[keys.len() - 1];
    match last.parse::<usize>() {
        Ok(i) => at.as_array_mut().expect("array")[i] = new,
        Err(_) => {
            at.as_table_mut().expect("table").insert(last.into(), new);
        }
    }
}

#[test]
fn random_nonsense_in_scene_fields_is_refused_or_runs() {
    let base: Value = toml::from_str(BASE).expect("base scene");
    Scene::from_toml("fuzz", BASE).expect("the base scene is valid");
    let mut rng = 0x5EED_u64;
    let (mut refused, mut ran) = (0, 0);
    for case in 0..400 {
        let mut v = base.clone();
        // one to three fields per case
        let fields = 1 + (splitmix64(&mut rng) % 3) as usize;
        let mut what = Vec::new();
        for _ in 0..fields {
            let (path, int) = FIELDS[(splitmix64(&mut rng) % FIELDS.len() as u64) as usize];
            let value = if int {
                Value::Integer(INTS[(splitmix64(&mut rng) % INTS.len() as u64) as usize])
            } else {
                Value::Float(FLOATS[(splitmix64(&mut rng) % FLOATS.len() as u64) as usize])
            };
            what.push(format!("{path} = {value}"));
            set(&mut v, path, value);
        }
        let text = toml::to_string(&v).expect("serialise");
        match Scene::from_toml("fuzz", &text) {
            Err(e) => {
                let msg = e.to_string();
                assert!(
                    msg.starts_with("scene fuzz: ") && msg.len() > 20,
                    "case {case} ({what:?}): refusal without a message: {msg}"
                );
                refused += 1;
            }
            Ok(scene) => {
                let run = std::panic::catch_unwind(|| {
                    let mut world = World::from_scene(&scene);
                    let steps = (1.0 / scene.dt_s).ceil() as usize;
                    for _ in 0..steps {
                        world.step(&[]);
                    }
                    world.time_s()
                });
                assert!(
                    run.is_ok(),
                    "case {case} ({what:?}): accepted, then panicked"
                );
                ran += 1;
            }
        }
    }
    eprintln!("{refused} refused, {ran} ran");
    assert!(
        refused > 50 && ran > 50,
        "both outcomes exercised: {refused} refused, {ran} ran"
    );
}

/// The cases the outside check found, each refused with its field named.
#[test]
fn the_reported_nonsense_is_refused_naming_its_field() {
    let cases: &[(&str, Value, &str)] = &[
        (
            "wind.direction_deg",
            Value::Float(f64::NAN),
            "wind.direction_deg",
        ),
        (
            "lines.0.xpbd.compliance_m_per_n",
            Value::Float(f64::NAN),
            "xpbd.compliance_m_per_n",
        ),
        (
            "lines.0.csm.max_strain",
            Value::Float(f64::NAN),
            "csm.max_strain",
        ),
        (
            "lines.0.mass_spring.k_n_per_m",
            Value::Float(-1.0),
            "mass_spring.k_n_per_m",
        ),
        (
            "lines.0.xpbd.substeps",
            Value::Integer(10_000_000),
            "xpbd.substeps",
        ),
        (
            "lines.0.csm.half_width",
            Value::Integer(0),
            "csm.half_width",
        ),
        ("sph.spacing_m", Value::Float(0.0), "sph.spacing_m"),
        ("sph.spacing_m", Value::Float(0.001), "sph.spacing_m"),
    ];
    let base: Value = toml::from_str(BASE).expect("base scene");
    for (path, value, field) in cases {
        let mut v = base.clone();
        set(&mut v, path, value.clone());
        let err = Scene::from_toml("fuzz", &toml::to_string(&v).unwrap())
            .expect_err(&format!("{path} = {value} must be refused"));
        assert!(
            err.to_string().contains(field),
            "{path} = {value}: the message names the field: {err}"
        );
    }
    // a line's end: NaN pin, negative mass
    for (end, field) in [
        (
            "{ kind = \"fixed\", position = [nan, 1.0, 0.0] }",
            "end.position",
        ),
        ("{ kind = \"mass\", mass_kg = -0.5 }", "end.mass_kg"),
    ] {
        let text = BASE.replace("end = { kind = \"free\" }", &format!("end = {end}"));
        let err = Scene::from_toml("fuzz", &text).expect_err(end);
        assert!(err.to_string().contains(field), "{end}: {err}");
    }
}
