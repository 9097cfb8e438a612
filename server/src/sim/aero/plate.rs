//! Flat-plate aerodynamics from theory and published constants (`aero = "plate"`): lift and drag of
//! each sensor panel from its own angle of attack, like the table, but with the coefficients of a
//! thin rectangular plate of the face's aspect ratio `A` (span / chord) computed from:
//!
//! 1. **Potential lift** (Helmbold 1942, the lifting-surface slope of a low-aspect-ratio wing):
//!    `Kp = 2 pi A / (2 + sqrt(A^2 + 4))` per radian ([`helmbold_lift_slope`]).
//! 2. **Side-edge vortex lift** by the leading-edge-suction analogy (Polhamus, NASA TN D-3767,
//!    1966, and J. Aircraft 8(4), 1971): the suction force that potential flow puts on a sharp
//!    edge is turned normal to the plate by the separated edge vortex. In Polhamus' form the
//!    normal force is `CN = Kp sin a cos a + Kv sin^2 a` (so `CL = Kp sin a cos^2 a +
//!    Kv cos a sin^2 a` with the force normal to the plate). For a rectangle the vortices stand
//!    on the side edges (Lamar, NASA TR R-428, 1974): `Kv` is Lamar's side-edge constant,
//!    [`side_edge_vortex_constant`]. The leading edge's share (Polhamus' `Kp - Kp^2 / (pi A)`
//!    for an unswept edge) is left out: on unswept sharp-edged plates in steady flow it does not
//!    appear (Traub, Aerospace 10(7) 597, 2023: published data of AR 0.5 to 3 agree with Purvis'
//!    side-edge prediction when the leading-edge vortex's share is excluded), and the AR 1 wind
//!    tunnel agrees (with it, CL at 20 degrees would be 0.79 against 0.70).
//! 3. **Onset of the vortex lift**: the measured AR 1 plate (`flat_plate_ar1_windtunnel.csv`)
//!    follows the potential slope alone to 10 degrees, and the vortex term from about 15; the
//!    vortex term is switched on smoothly between [`VORTEX_ONSET_DEG`]. Fitted to that file.
//! 4. **Stall** where the centre section's effective angle reaches a thin plate's section stall:
//!    a section of the 2-D slope 2 pi that carries the wing's potential lift `Kp a` sees the
//!    effective angle `a_e = Kp a / (2 pi)` (the rest is the downwash of the trailing vortices), so
//!    a plate of aspect ratio `A` stalls at `a_s = a_2d 2 pi / Kp(A)`, with
//!    [`SECTION_STALL_DEG`] fitted to the AR 1 file (26 degrees there; 50 at AR 0.5, 15 at AR 2).
//!    This carries the stall's dependence on aspect ratio from the theory, not from the data.
//! 5. **Post-stall**, separated flow: the resultant stands normal to the plate (the data's
//!    CD/CL close to tan a); CN falls by [`STALL_NORMAL_FORCE_LOSS`] at the stall, then goes
//!    linearly in angle to CN(90) = 1.17, the square plate normal to the flow (Hoerner,
//!    Fluid-Dynamic Drag, 1965, ch. 3; the rectangles of the aspect ratios kites have lie within a
//!    few per cent of it, so one value serves them all). The two regimes are blended over
//!    [`STALL_BLEND_DEG`].
//! 6. **Drag** is the normal force's component along the wind plus skin friction along the chord,
//!    `CT = CD0 cos^2 a` (the in-plane dynamic pressure), [`SKIN_FRICTION_CD0`]:
//!    `CL = CN cos a - CT sin a`, `CD = CN sin a + CT cos a`.
//!
//! What is fitted to the AR 1 file: the onset band, the section stall angle, the stall's loss
//! and blend. Everything that changes with the aspect ratio (Kp, Kv, the stall angle) comes from
//! the theory above. RMS (CL, CD) distance to the AR 1 file over its 10 angles: 0.018 (Okamoto's
//! table: 0.119), from `kitefest bench aero --aero plate --aspect-ratio 1 --alpha A` at the file's
//! angles (`kitefest chart`, section 2; asserted below 0.05 in `tests/aero.rs`).
//!
//! The per-panel force goes through [`AeroTable`] (the model tabulated once per face), so the hot
//! path and its bits are those of the table rung.

use super::table::{AeroTable, CD_NORMAL_PLATE};

/// Helmbold's lift slope of a wing of aspect ratio `ar`, per radian (Helmbold 1942, the
/// low-aspect-ratio limit of lifting-line theory with the 2-D slope 2 pi):
/// `2 pi A / (2 + sqrt(A^2 + 4))`. Slender-wing theory's `pi A / 2` as A -> 0.
pub fn helmbold_lift_slope(ar: f32) -> f32 {
    let a = ar as f64;
    (2.0 * std::f64::consts::PI * a / (2.0 + (a * a + 4.0).sqrt())) as f32
}

/// How fast Lamar's side-edge constant falls with aspect ratio: `Kv,se = pi / (1 + k A)`.
/// Lamar and Gloss (NASA TN D-7921, 1975, table III, rectangular wings, M = 0) give Kv,se = 3.02,
/// 2.79, 2.72, 2.63, 2.13 at A = 0.1, 0.2, 0.3, 0.4, 1.0 (computed by Lamar's vortex-lattice
/// method of TR R-428, 1974), and TR R-428 the slender limit pi as A -> 0. This one-parameter form meets the limit and the A = 1 value exactly
/// (k = pi / 2.1255 - 1) and the other rows within 3 %; beyond A = 1 it is an extrapolation whose
/// 1/A decay is that of an edge effect on a growing span.
pub const LAMAR_SIDE_EDGE_DECAY: f64 = std::f64::consts::PI / 2.1255 - 1.0;

/// Lamar's side-edge vortex-lift constant Kv,se of a rectangular plate of aspect ratio `ar`
/// (see [`LAMAR_SIDE_EDGE_DECAY`]): pi at A -> 0, 2.13 at A = 1, 1.61 at A = 2.
pub fn side_edge_vortex_constant(ar: f32) -> f32 {
    (std::f64::consts::PI / (1.0 + LAMAR_SIDE_EDGE_DECAY * ar as f64)) as f32
}

/// Angles of attack between which the side-edge vortex lift is switched on (smoothstep), degrees.
/// Fitted to the AR 1 file: linear (potential) lift to 10 degrees, the vortex term from about 15.
pub const VORTEX_ONSET_DEG: (f32, f32) = (8.0, 16.0);

/// The section angle at which a thin flat plate's centre section stalls, degrees: fitted to the
/// AR 1 file (its lift peaks between 25 and 28 degrees).
pub const SECTION_STALL_DEG: f32 = 6.2;

/// Width of the blend from attached to separated flow, centred on the stall angle, degrees.
/// Fitted to the AR 1 file.
pub const STALL_BLEND_DEG: f32 = 4.0;

/// Fraction of the normal force lost at the stall (the centre section's lift). Fitted to the AR 1
/// file (its CN falls from 0.95 at 25 degrees to 0.93 at 28 while the attached model rises).
pub const STALL_NORMAL_FORCE_LOSS: f32 = 0.1;

/// Latest stall angle, degrees. For A below about 0.55 the section criterion puts the stall beyond
/// it; there we stop the attached-flow theory at 45 degrees, where the edge vortices of
/// low-aspect-ratio plates are burst. A bound we set, not a measured value.
pub const STALL_MAX_DEG: f32 = 45.0;

/// Skin friction of both faces, as a drag coefficient on the plate's area when the flow runs
/// along it: 2 x 0.074 Re^-1/5 (turbulent flat plate, Prandtl's 1/7-power law) at the AR 1 file's
/// chord Reynolds number 1.4e5, 0.0138 (the file's CD at 0 degrees: 0.015). At a kite's Reynolds
/// number (3e5 to 6e5) the law gives 0.011 to 0.012; the difference is below 0.003 in CD.
pub const SKIN_FRICTION_CD0: f32 = 0.0138;

/// The plate model of one aspect ratio.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatePolar {
    /// Span / chord.
    pub aspect_ratio: f32,
    /// Potential lift constant (Helmbold), per radian.
    pub kp: f32,
    /// Side-edge vortex lift constant (Lamar).
    pub kv: f32,
    /// Stall angle, degrees.
    pub stall_deg: f32,
}

/// `3 x^2 - 2 x^3` on [0, 1], clamped: the blends of this model and of the lattice's.
pub fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

impl PlatePolar {
    pub fn for_aspect_ratio(ar: f32) -> PlatePolar {
        assert!(
            ar.is_finite() && ar > 0.0,
            "aspect ratio must be positive, got {ar}"
        );
        let kp = helmbold_lift_slope(ar);
        let stall_deg = (SECTION_STALL_DEG * std::f32::consts::TAU / kp).min(STALL_MAX_DEG);
        PlatePolar {
            aspect_ratio: ar,
            kp,
            kv: side_edge_vortex_constant(ar),
            stall_deg,
        }
    }

    /// Normal force coefficient of attached flow with its edge vortices (Polhamus' form with the
    /// onset of the vortex term), at `alpha_deg`.
    fn cn_attached(&self, alpha_deg: f32) -> f32 {
        let a = alpha_deg.to_radians();
        let (s, c) = a.sin_cos();
        let (on0, on1) = VORTEX_ONSET_DEG;
        let onset = smoothstep((alpha_deg - on0) / (on1 - on0));
        self.kp * s * c + self.kv * s * s * onset
    }

    /// Normal force coefficient of separated flow past the stall: from the attached value at the
    /// stall less [`STALL_NORMAL_FORCE_LOSS`], linear in angle to Hoerner's 1.17 at 90 degrees.
    fn cn_separated(&self, alpha_deg: f32) -> f32 {
        let a_s = self.stall_deg;
        let cn_s = self.cn_attached(a_s) * (1.0 - STALL_NORMAL_FORCE_LOSS);
        let f = ((alpha_deg - a_s) / (90.0 - a_s)).max(0.0);
        cn_s + f * (CD_NORMAL_PLATE - cn_s)
    }

    /// (CN, CT): the normal and chordwise force coefficients at `alpha_deg` in [0, 90].
    pub fn normal_and_chordwise(&self, alpha_deg: f32) -> (f32, f32) {
        let a = alpha_deg.clamp(0.0, 90.0);
        let b = smoothstep((a - self.stall_deg) / STALL_BLEND_DEG + 0.5);
        let cn = (1.0 - b) * self.cn_attached(a) + b * self.cn_separated(a);
        let c = a.to_radians().cos();
        (cn, SKIN_FRICTION_CD0 * c * c)
    }

    /// (CL, CD) at `alpha_deg` in [0, 90].
    pub fn coefficients(&self, alpha_deg: f32) -> (f32, f32) {
        let (cn, ct) = self.normal_and_chordwise(alpha_deg);
        let (s, c) = alpha_deg.clamp(0.0, 90.0).to_radians().sin_cos();
        (cn * c - ct * s, cn * s + ct * c)
    }

    /// The model tabulated for the per-panel hot path.
    pub fn table(&self) -> AeroTable {
        AeroTable::tabulate(self.aspect_ratio, |deg| self.coefficients(deg))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_meet_their_sources() {
        // Helmbold at A = 1: 2 pi / (2 + sqrt 5)
        assert!((helmbold_lift_slope(1.0) - 1.4832).abs() < 1e-3);
        // slender-wing limit pi A / 2
        assert!((helmbold_lift_slope(0.01) / (std::f32::consts::PI * 0.005) - 1.0).abs() < 1e-3);
        // Lamar and Gloss' printed rows, within 3 %
        for (a, kv) in [
            (0.1, 3.0188),
            (0.2, 2.7913),
            (0.3, 2.7208),
            (0.4, 2.6341),
            (1.0, 2.1255),
        ] {
            let got = side_edge_vortex_constant(a);
            assert!((got / kv - 1.0).abs() < 0.03, "A {a}: {got} against {kv}");
        }
        assert!((side_edge_vortex_constant(1e-6) - std::f32::consts::PI).abs() < 1e-4);
    }

    #[test]
    fn stall_moves_with_aspect_ratio_as_the_theory_says() {
        let s = |a| PlatePolar::for_aspect_ratio(a).stall_deg;
        assert!(s(2.0) < s(1.0) && s(1.0) < s(0.6));
        assert!((s(1.0) - 26.3).abs() < 0.5, "AR 1 stall {}", s(1.0));
        assert_eq!(s(0.3), STALL_MAX_DEG);
    }

    #[test]
    fn normal_plate_and_edge_on_plate() {
        for ar in [0.3, 0.67, 1.0, 2.0, 4.0] {
            let p = PlatePolar::for_aspect_ratio(ar);
            let (cl, cd) = p.coefficients(90.0);
            assert!(
                cl.abs() < 1e-6 && (cd - CD_NORMAL_PLATE).abs() < 1e-5,
                "AR {ar}"
            );
            let (cl, cd) = p.coefficients(0.0);
            assert!(cl == 0.0 && (cd - SKIN_FRICTION_CD0).abs() < 1e-7);
            // the tabulated hot path gives the model
            let t = p.table();
            for d in [3.0, 12.5, 27.0, 61.0] {
                let (a, b) = (t.coefficients(d), p.coefficients(d));
                assert!((a.0 - b.0).abs() < 2e-3 && (a.1 - b.1).abs() < 2e-3);
            }
        }
    }
}
