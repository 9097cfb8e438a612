//! The `box` formulation of the SPH wind (`[sph] formulation = "box"`): a wind box filled at rest
//! density with inflow, lateral and outflow buffers and a background pressure. Its mass stays
//! bounded and at rest density, no particle crosses the held plate, 1 and 2 threads give the same
//! state, and the held plate's lift at 20 degrees is well above the jet's (whose clamped pressure
//! gives its lee no suction).

use glam::{Mat3, Vec3};
use kitefest_server::experiments::aero_exp::{self, plate_kite, PlateSpec, SphRun};
use kitefest_server::sim::kite::AeroModel;
use kitefest_server::sim::wind::ambient::{AmbientWind, WindParams};
use kitefest_server::sim::wind::sph::akinci::SensorSet;
use kitefest_server::sim::wind::sph::{Formulation, SphParams, SphWind};

const DT: f32 = 1.0 / 60.0;

fn spec(alpha_deg: f64) -> PlateSpec {
    PlateSpec {
        alpha_deg,
        aspect_ratio: 1.0,
        wind_m_s: 8.0,
        sensors_per_side: 13,
    }
}

fn box_params() -> SphParams {
    SphParams {
        formulation: Formulation::Box,
        ..SphParams::thesis()
    }
}

/// The held plate of `bench aero` at `alpha_deg`: its sensors and the kite's centre.
fn plate_sensors(alpha_deg: f64) -> (SensorSet, Vec3) {
    let k = plate_kite(&spec(alpha_deg), AeroModel::Sph);
    let rot = Mat3::from_quat(k.state.orientation);
    let pos: Vec<Vec3> = k.sensor_positions().collect();
    let mut sensors = SensorSet::new();
    for f in &k.faces {
        let n = rot * f.normal_b;
        let range = f.first..f.first + f.count;
        for (x, m) in pos[range.clone()].iter().zip(&k.sensor_mass_kg[range]) {
            sensors.push(*x, Vec3::ZERO, *m, n, 0);
        }
    }
    (sensors, k.state.position)
}

fn wind8() -> AmbientWind {
    AmbientWind::new(WindParams {
        speed_m_s: 8.0,
        ..WindParams::default()
    })
}

/// The box around the plate at 20 degrees for 10 s: its particle count stays within the cap and
/// within 10 % of the box's volume over d^3, the mean density of its interior within 2 % of rest
/// at every sample, and no particle crosses the plate.
#[test]
fn the_box_keeps_its_mass_and_no_particle_crosses_the_plate() {
    let p = box_params();
    let (mut sensors, centre) = plate_sensors(20.0);
    let mut wind = SphWind::new(p.clone(), 1);
    wind.set_focus(&[centre]);
    let ambient = wind8();
    let expected = p.box_particles();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut n_lo, mut n_hi) = (usize::MAX, 0usize);
    let mut crossings = 0;
    for s in 0..600 {
        let st = wind.step(DT, &ambient, s as f32 * DT, &mut sensors);
        crossings += st.crossings;
        assert!(
            st.particles <= p.max_particles,
            "{} particles, cap {}",
            st.particles,
            p.max_particles
        );
        if s >= 6 {
            n_lo = n_lo.min(st.particles);
            n_hi = n_hi.max(st.particles);
        }
        if s % 30 == 29 {
            let (rho, n) = wind.box_interior_density().expect("a box");
            assert!(n > 1000, "{n} interior particles");
            lo = lo.min(rho);
            hi = hi.max(rho);
        }
    }
    println!(
        "box of {expected:.0} lattice nodes: {n_lo}..{n_hi} particles, interior density \
         {lo:.4}..{hi:.4} rho_0 over 10 s, {crossings} crossings"
    );
    assert!(
        (n_lo as f64) > 0.9 * expected && (n_hi as f64) < 1.1 * expected,
        "particles {n_lo}..{n_hi} against the box's {expected:.0}"
    );
    assert!(
        lo > 0.98 && hi < 1.02,
        "interior density {lo:.4}..{hi:.4} of rest"
    );
    assert_eq!(crossings, 0, "wind particles crossed the plate");
}

#[test]
fn the_box_is_deterministic_across_thread_counts() {
    let hash = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool")
            .install(|| {
                let (mut sensors, centre) = plate_sensors(20.0);
                let mut wind = SphWind::new(box_params(), 1);
                wind.set_focus(&[centre]);
                let ambient = wind8();
                for s in 0..30 {
                    wind.step(DT, &ambient, s as f32 * DT, &mut sensors);
                }
                wind.state_hash()
            })
    };
    let (h1, h2) = (hash(1), hash(2));
    println!("box state hash after 0.5 s: 1 thread {h1:016x}, 2 threads {h2:016x}");
    assert_eq!(h1, h2, "box state differs between 1 and 2 threads");
}

/// The jet's lee feels no suction (its pressure is clamped at zero), so its plate lifts about
/// Newtonian impact; the box's gauge pressure goes negative on the lee. At 20 degrees the box's
/// CL is at least three times the jet's.
#[test]
fn the_box_lifts_a_plate_at_20_degrees_three_times_the_jet() {
    let run = SphRun {
        sim_s: 1.0,
        average_from_s: 0.4,
        ..SphRun::default()
    };
    let jet = aero_exp::plate_sph(spec(20.0), SphParams::thesis(), run, 1);
    let bx = aero_exp::plate_sph(spec(20.0), box_params(), run, 1);
    println!(
        "plate at 20 deg: jet CL {:.3} CD {:.3}; box CL {:.3} CD {:.3} (wind tunnel 0.70, 0.28)",
        jet.cl, jet.cd, bx.cl, bx.cd
    );
    assert!(jet.finite && bx.finite, "non-finite force");
    assert_eq!(bx.crossings, 0, "wind particles crossed the plate");
    assert!(
        bx.cl >= 3.0 * jet.cl,
        "box CL {:.3} against 3 x the jet's {:.3}",
        bx.cl,
        jet.cl
    );
}
