//! The balancing wag of the paper's eq. 1, a body-frame offset added to every foot.
//!
//! With τ = t/T the position in the gait cycle and the wag phase φ in radians (the paper's table gives
//! its range as ±π/2), eq. 1 reads
//!
//! ```text
//! Wx = Ax/2 · tanh(3·sin(2π·τ + φ))
//! Wy = Ay/2 · tanh(3·sin(2π·2τ + φ + 2π·0.43))
//! ```
//!
//! which is the paper's `2π(t + Wφ·T)/T` and `2π(t + (Wφ + 0.43)·T/2)/(T/2)` with `Wφ = φ/2π`, the
//! phase as a fraction of each axis's own period. Wx is along the body's x axis (to the robot's right,
//! as in the URDF), Wy forward. With φ = 0 and dyret's cycle convention (stance first, swing at the
//! end of each leg's cycle) the feet shift towards the lifted leg, so the body leans away from it.

use core::f64::consts::TAU;

/// The paper's offset between the two wag axes, in cycles of the y axis.
pub const Y_AXIS_OFFSET_CYCLES: f64 = 0.43;

/// Wag parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wag {
    /// Peak-to-peak sideways amplitude Ax, mm.
    pub amplitude_x_mm: f64,
    /// Peak-to-peak forward amplitude Ay, mm.
    pub amplitude_y_mm: f64,
    /// Phase offset φ, rad.
    pub phase_rad: f64,
}

impl Wag {
    /// The body-frame foot offset `(x right, y forward)` in mm at cycle position `tau = t/T`.
    pub fn offset_mm(&self, tau: f64) -> (f64, f64) {
        let x = (TAU * tau + self.phase_rad).sin();
        let y = (TAU * 2.0 * tau + self.phase_rad + TAU * Y_AXIS_OFFSET_CYCLES).sin();
        (
            self.amplitude_x_mm / 2.0 * (3.0 * x).tanh(),
            self.amplitude_y_mm / 2.0 * (3.0 * y).tanh(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eq. 1 exactly as printed in the paper, with t and T in seconds and Wφ in cycles.
    fn paper_eq1(ax: f64, ay: f64, w_phi: f64, t: f64, period: f64) -> (f64, f64) {
        use core::f64::consts::PI;
        let wx = ax / 2.0 * (3.0 * (2.0 * PI * (t + w_phi * period) / period).sin()).tanh();
        let half = period / 2.0;
        let wy = ay / 2.0 * (3.0 * (2.0 * PI * (t + (w_phi + 0.43) * half) / half).sin()).tanh();
        (wx, wy)
    }

    #[test]
    fn matches_eq1_with_the_phase_converted_to_cycles() {
        for &(ax, ay, phi, period) in &[
            (10.0, 20.0, 0.0, 1.0),
            (50.0, 5.0, 1.2, 0.8),
            (3.0, 40.0, -1.5, 4.0),
        ] {
            let wag = Wag {
                amplitude_x_mm: ax,
                amplitude_y_mm: ay,
                phase_rad: phi,
            };
            for k in 0..=1000 {
                let t = k as f64 * period / 500.0;
                let (x, y) = wag.offset_mm(t / period);
                let (px, py) = paper_eq1(ax, ay, phi / TAU, t, period);
                assert!((x - px).abs() < 1e-9 && (y - py).abs() < 1e-9, "t={t}");
            }
        }
    }

    #[test]
    fn bounded_by_half_the_amplitude_and_periodic() {
        let wag = Wag {
            amplitude_x_mm: 30.0,
            amplitude_y_mm: 12.0,
            phase_rad: 0.7,
        };
        let mut max = (0.0f64, 0.0f64);
        for k in 0..10_000 {
            let tau = k as f64 / 10_000.0;
            let (x, y) = wag.offset_mm(tau);
            let (x1, y1) = wag.offset_mm(tau + 1.0);
            assert!((x - x1).abs() < 1e-9 && (y - y1).abs() < 1e-9);
            max = (max.0.max(x.abs()), max.1.max(y.abs()));
        }
        assert!(max.0 <= 15.0 && max.0 > 14.8, "{max:?}");
        assert!(max.1 <= 6.0 && max.1 > 5.9, "{max:?}");
        // The y axis runs at twice the gait frequency.
        let (_, y0) = wag.offset_mm(0.1);
        let (_, y_half) = wag.offset_mm(0.6);
        assert!((y0 - y_half).abs() < 1e-9);
    }
}
