//! The forces on a line's nodes that every method shares: gravity and cross-flow drag
//! lumped to the nodes ([`external_forces`]), one segment's drag ([`segment_drag`]) and a rope
//! spring's pull ([`spring_force`], the thesis' end spring of eq. 4.11, the explicit line and
//! the mass-spring tails of eq. 6.1).

use glam::{Vec3, Vec4};

use super::{Line, LineEnv, LineParams};

/// Explicit external forces on the nodes (gravity and line drag), lumped to nodes, N.
///
/// Each segment's drag (in the wind at its midpoint) goes half to each of its nodes; the gusts
/// are taken once for all segments ([`AmbientWind::at_time`](crate::sim::wind::ambient::AmbientWind::at_time)).
pub fn external_forces(line: &Line, env: &LineEnv) -> Vec<Vec3> {
    let mut f = Vec::new();
    external_forces_into(line, env, &mut f);
    f
}

/// [`external_forces`] into `f` (its allocation kept: the CSM step calls it every step).
pub fn external_forces_into(line: &Line, env: &LineEnv, f: &mut Vec<Vec3>) {
    #[cfg(target_arch = "x86_64")]
    if is_x86_feature_detected!("avx") {
        // SAFETY: this CPU has AVX (checked just above).
        return unsafe { external_forces_avx(line, env, f) };
    }
    external_forces_in(line, env, f)
}

/// [`external_forces`] compiled for AVX: the same operations (no fused multiply-adds), so the
/// same bits (tested on a flying line), in the three-operand encoding and with the f64 power law
/// four lanes wide.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn external_forces_avx(line: &Line, env: &LineEnv, f: &mut Vec<Vec3>) {
    external_forces_in(line, env, f)
}

#[inline(always)]
fn external_forces_in(line: &Line, env: &LineEnv, f: &mut Vec<Vec3>) {
    let n = line.positions.len();
    assert!(
        n >= 2 && line.velocities.len() == n && line.masses.len() == n,
        "a line has at least two nodes, each with a velocity and a mass"
    );
    let wind = env.wind.at_time(env.time_s);
    f.clear();
    f.extend(line.masses.iter().map(|m| env.gravity * *m));
    let (pos, vel) = (&line.positions[..n], &line.velocities[..n]);
    // f[0] takes the first segment's half alone; every later node adds its segments in order
    let mut half_before = Vec3::ZERO;
    let segments = n - 1;
    let lanes = segments - segments % 4;
    // Four segments at a time, each lane with `segment_drag`'s operations in its order (so the
    // same bits): `0.5 rho cd d len speed normal`, zero for a segment of no length. The wind's
    // power law comes from `speeds_at_x4`, within 1 ulp of `powf` (the same bits but for one
    // height in some two thousand); the last segments (fewer than four) take `velocity_at`.
    let p = &line.params;
    let k = 0.5 * env.air_density_kg_m3 * p.drag_coefficient * p.diameter_m;
    let (dir, half) = (wind.direction(), Vec4::splat(0.5));
    for i in (0..lanes).step_by(4) {
        // the five nodes of the four segments: one bounds check for each array
        let (pw, vw): (&[Vec3; 5], &[Vec3; 5]) = (
            pos[i..i + 5].try_into().expect("five nodes"),
            vel[i..i + 5].try_into().expect("five nodes"),
        );
        let lane = |v: &[Vec3; 5], o: usize, c: usize| {
            Vec4::new(v[o][c], v[o + 1][c], v[o + 2][c], v[o + 3][c])
        };
        let (ax, ay, az) = (lane(pw, 0, 0), lane(pw, 0, 1), lane(pw, 0, 2));
        let (bx, by, bz) = (lane(pw, 1, 0), lane(pw, 1, 1), lane(pw, 1, 2));
        let mid_y = half * (ay + by);
        let (vx, vy, vz) = (
            half * (lane(vw, 0, 0) + lane(vw, 1, 0)),
            half * (lane(vw, 0, 1) + lane(vw, 1, 1)),
            half * (lane(vw, 0, 2) + lane(vw, 1, 2)),
        );
        let speed = wind.speeds_at_x4(mid_y);
        let (wx, wy, wz) = (dir.x * speed, dir.y * speed, dir.z * speed);
        let (dx, dy, dz) = (bx - ax, by - ay, bz - az);
        let len = (dx * dx + dy * dy + dz * dz).sqrt();
        let (tx, ty, tz) = (dx / len, dy / len, dz / len);
        let (rx, ry, rz) = (wx - vx, wy - vy, wz - vz);
        let along = rx * tx + ry * ty + rz * tz;
        let (nx, ny, nz) = (rx - tx * along, ry - ty * along, rz - tz * along);
        let normal_speed = (nx * nx + ny * ny + nz * nz).sqrt();
        let scale = k * len * normal_speed;
        let none = len.cmple(Vec4::ZERO);
        let drag = |c: Vec4| (half * Vec4::select(none, Vec4::ZERO, scale * c)).to_array();
        let (hx, hy, hz) = (drag(nx), drag(ny), drag(nz));
        let fw: &mut [Vec3; 4] = (&mut f[i..i + 4]).try_into().expect("four nodes");
        for (l, fs) in fw.iter_mut().enumerate() {
            let h = Vec3::new(hx[l], hy[l], hz[l]);
            *fs = if i + l == 0 {
                *fs + h
            } else {
                *fs + half_before + h
            };
            half_before = h;
        }
    }
    for i in lanes..segments {
        let (a, b) = (pos[i], pos[i + 1]);
        let mid = 0.5 * (a + b);
        let v = 0.5 * (vel[i] + vel[i + 1]);
        let d = segment_drag(a, b, v, wind.velocity_at(mid), p, env.air_density_kg_m3);
        let half = 0.5 * d;
        f[i] = if i == 0 {
            f[i] + half
        } else {
            f[i] + half_before + half
        };
        half_before = half;
    }
    f[n - 1] += half_before;
}

/// The wind relative to a segment from `a` to `b` moving at `v_seg`, split along and across the
/// segment: (length m, along m/s, normal m/s); `None` for a segment of no length. Line drag and
/// the tails' ribbon drag both start here.
#[inline]
pub fn relative_wind_split(a: Vec3, b: Vec3, v_seg: Vec3, wind: Vec3) -> Option<(f32, Vec3, Vec3)> {
    let d = b - a;
    let len = d.length();
    if len <= 0.0 {
        return None;
    }
    let t = d / len;
    let rel = wind - v_seg;
    let along = t * rel.dot(t);
    Some((len, along, rel - along))
}

/// Aerodynamic drag on the segment from `a` to `b` moving at `v_seg`: cylinder cross-flow drag of
/// the relative wind's component normal to the segment (independence principle). Returns N.
pub fn segment_drag(
    a: Vec3,
    b: Vec3,
    v_seg: Vec3,
    wind: Vec3,
    params: &LineParams,
    air_density: f32,
) -> Vec3 {
    let Some((len, _, normal)) = relative_wind_split(a, b, v_seg, wind) else {
        return Vec3::ZERO;
    };
    let speed = normal.length();
    0.5 * air_density * params.drag_coefficient * params.diameter_m * len * speed * normal
}

/// Force on node `a` of a rope spring from `a` to `b` (rest length `rest_m`, stiffness
/// `k_n_per_m`, damping `c_n_s_per_m` along the spring), N. Pulls `a` towards `b` when
/// stretched; a rope never pushes, so a slack or closing spring gives no compression. Node `b`
/// feels the opposite force.
pub fn spring_force(
    a: Vec3,
    b: Vec3,
    va: Vec3,
    vb: Vec3,
    rest_m: f32,
    k_n_per_m: f32,
    c_n_s_per_m: f32,
) -> Vec3 {
    let d = b - a;
    let len = d.length();
    if len <= rest_m || len <= 0.0 {
        return Vec3::ZERO;
    }
    let n = d / len;
    let t = k_n_per_m * (len - rest_m) + c_n_s_per_m * (vb - va).dot(n);
    n * t.max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::line::LineEnd;
    use crate::sim::scene::Scene;
    use crate::sim::wind::ambient::{AmbientWind, GustParams, WindParams, WindProfile};
    use crate::sim::{AIR_DENSITY_KG_M3, GRAVITY_M_S2};

    /// The AVX build of the line's external forces (`external_forces_avx`, what
    /// `external_forces_into` runs on a CPU with AVX) gives the portable body's bits: a line of
    /// 100 segments of 0.1 m (and of 103, whose last three take the one-segment loop) from the hand
    /// to a point 8.5 m off, downwind and up, that holds it as a kite would, in a power-law wind
    /// (exponent 0.14) of 8 m/s at 10 m with gusts, at each step of 5 s of its motion by CSM.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx_line_drag_gives_the_scalar_bits() {
        if !is_x86_feature_detected!("avx") {
            eprintln!("skipped: this CPU lacks AVX");
            return;
        }
        let mut wind = AmbientWind::with_seed(
            WindParams {
                profile: WindProfile::Power { exponent: 0.14 },
                gusts: Some(GustParams::default()),
                ..Default::default()
            },
            11,
        );
        let text =
            "name = \"t\"\n[[lines]]\nname = \"l\"\ntoward = [1.0, 1.0, 0.0]\nlength_m = 1.0\n";
        let scene = Scene::from_toml("t", text).expect("a line scene");
        let dt = 1.0 / 60.0;
        for segments in [100, 103] {
            let mut p = scene.lines[0].params();
            p.segment_length_m = 0.1;
            let hand = Vec3::new(0.0, 1.0, 0.0);
            let end = LineEnd::Fixed {
                position: [6.0, 7.0, 1.0],
            };
            let mut line = Line::new(
                p,
                hand,
                Vec3::new(6.0, 7.0, 1.0),
                0.1 * segments as f32,
                end,
            );
            let (mut scalar, mut avx) = (Vec::new(), Vec::new());
            let mut moved = 0.0f32;
            for step in 0..300 {
                let time_s = step as f32 * dt;
                wind.set_time(time_s);
                let env = LineEnv {
                    gravity: Vec3::new(0.0, -GRAVITY_M_S2, 0.0),
                    air_density_kg_m3: AIR_DENSITY_KG_M3,
                    wind: &wind,
                    time_s,
                    ground_y_m: None,
                };
                external_forces_in(&line, &env, &mut scalar);
                // SAFETY: this CPU has AVX (checked above).
                unsafe { external_forces_avx(&line, &env, &mut avx) };
                let bits = |f: &[Vec3]| -> Vec<[u32; 3]> {
                    f.iter().map(|v| v.to_array().map(f32::to_bits)).collect()
                };
                assert_eq!(
                    bits(&scalar),
                    bits(&avx),
                    "{segments} segments, step {step}"
                );
                moved = moved.max(
                    line.velocities
                        .iter()
                        .map(|v| v.length())
                        .fold(0.0, f32::max),
                );
                line.step(dt, &env, hand, &mut []);
            }
            assert!(moved > 0.5, "the line moves in the wind ({moved} m/s)");
        }
    }
}
