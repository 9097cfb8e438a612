//! SPH smoothing kernels (thesis 5.1, eqs. 5.7-5.12; Mueller et al. 2003), 3D, support radius `h`.
//!
//! - [`Kernels::poly6`], [`Kernels::poly6_grad`], [`Kernels::poly6_lap`]: the thesis' Poly6
//!   kernel exactly as eqs. 5.7-5.12 give it (3D constants). The density (5.4, 5.14) and the
//!   sensor volumes (5.13) use Poly6.
//! - [`Kernels::spiky_grad`]: the pressure gradient. The Poly6 gradient (5.9) vanishes as
//!   r -> 0, so two particles that come close feel almost no pressure repulsion and clump; Mueller
//!   2003 (sec. 3.5) use the Spiky kernel for pressure for that reason, and so do we (for the
//!   fluid pressure 5.5 and the sensor pressure 5.15).
//! - [`Kernels::viscosity_lap`]: the viscosity Laplacian. The Poly6 Laplacian (5.11) is negative
//!   for r < 0.65 h, so eq. 5.6 with it would *increase* velocity differences between close
//!   particles (anti-diffusion, unstable). Mueller 2003 (sec. 3.6) design their viscosity kernel
//!   with a Laplacian positive everywhere: 45 / (pi h^6) (h - r).
//!
//! Gradients take the vector `r = x_i - x_j` and return the gradient with respect to `x_i`.

use glam::Vec3;
use std::f32::consts::PI;

/// The kernels of one support radius, with their constants precomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kernels {
    /// Support radius h, m.
    pub h_m: f32,
    /// h^2, m^2.
    pub h2: f32,
    /// alpha_1 = 315 / (64 pi h^9) (eq. 5.8, 3D).
    pub poly6_alpha1: f32,
    /// alpha_2 = -945 / (32 pi h^9) (eq. 5.10, 3D).
    pub poly6_alpha2: f32,
    /// alpha_3 = -945 / (32 pi h^9) (eq. 5.12, 3D).
    pub poly6_alpha3: f32,
    /// -45 / (pi h^6): Spiky gradient constant.
    pub spiky_grad_c: f32,
    /// 15 / (pi h^6): Spiky kernel constant.
    pub spiky_c: f32,
    /// 45 / (pi h^6): viscosity-kernel Laplacian constant.
    pub visc_lap_c: f32,
}

impl Kernels {
    pub fn new(h_m: f32) -> Self {
        assert!(
            h_m > 0.0 && h_m.is_finite(),
            "kernel support radius must be positive, got {h_m}"
        );
        let h9 = h_m.powi(9);
        let h6 = h_m.powi(6);
        Self {
            h_m,
            h2: h_m * h_m,
            poly6_alpha1: 315.0 / (64.0 * PI * h9),
            poly6_alpha2: -945.0 / (32.0 * PI * h9),
            poly6_alpha3: -945.0 / (32.0 * PI * h9),
            spiky_grad_c: -45.0 / (PI * h6),
            spiky_c: 15.0 / (PI * h6),
            visc_lap_c: 45.0 / (PI * h6),
        }
    }

    /// W_poly6 (eq. 5.7) from the squared distance r^2, 1/m^3.
    #[inline(always)]
    pub fn poly6_r2(&self, r2: f32) -> f32 {
        if r2 >= self.h2 {
            return 0.0;
        }
        let d = self.h2 - r2;
        self.poly6_alpha1 * d * d * d
    }

    /// W_poly6 (eq. 5.7) of the offset `r`, 1/m^3.
    #[inline(always)]
    pub fn poly6(&self, r: Vec3) -> f32 {
        self.poly6_r2(r.length_squared())
    }

    /// grad W_poly6 (eq. 5.9), 1/m^4.
    #[inline(always)]
    pub fn poly6_grad(&self, r: Vec3) -> Vec3 {
        let r2 = r.length_squared();
        if r2 >= self.h2 {
            return Vec3::ZERO;
        }
        let d = self.h2 - r2;
        r * (self.poly6_alpha2 * d * d)
    }

    /// Laplacian of W_poly6 (eq. 5.11), 1/m^5.
    #[inline(always)]
    pub fn poly6_lap(&self, r: Vec3) -> f32 {
        let r2 = r.length_squared();
        if r2 >= self.h2 {
            return 0.0;
        }
        let d = self.h2 - r2;
        self.poly6_alpha3 * (3.0 * d * d - 4.0 * r2 * d)
    }

    /// W_spiky = 15 / (pi h^6) (h - r)^3 (Mueller 2003 eq. 21), 1/m^3; only its gradient is used
    /// in the step, the kernel itself is here so its normalisation can be checked.
    #[inline(always)]
    pub fn spiky(&self, r: Vec3) -> f32 {
        let r = r.length();
        if r >= self.h_m {
            return 0.0;
        }
        let d = self.h_m - r;
        self.spiky_c * d * d * d
    }

    /// grad W_spiky = -45 / (pi h^6) (h - r)^2 r / |r|, given `r` and its length `len` (> 0).
    #[inline(always)]
    pub fn spiky_grad_len(&self, r: Vec3, len: f32) -> Vec3 {
        if len >= self.h_m || len <= 1e-9 {
            return Vec3::ZERO;
        }
        let d = self.h_m - len;
        r * (self.spiky_grad_c * d * d / len)
    }

    /// grad W_spiky of the offset `r`, 1/m^4.
    #[inline(always)]
    pub fn spiky_grad(&self, r: Vec3) -> Vec3 {
        self.spiky_grad_len(r, r.length())
    }

    /// Laplacian of the viscosity kernel, 45 / (pi h^6) (h - r) (Mueller 2003 eq. 22), 1/m^5.
    #[inline(always)]
    pub fn viscosity_lap_len(&self, len: f32) -> f32 {
        if len >= self.h_m {
            return 0.0;
        }
        self.visc_lap_c * (self.h_m - len)
    }
}
