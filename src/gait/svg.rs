//! Side-view drawings of foot trajectories, like the paper's Fig. 5: one panel per gait, the front of
//! the robot to the left, the control points, and red boxes for the ranges they may take at the gait's
//! complexity. Pure string building (no I/O); not used by the control loop.

use core::fmt::Write;

use super::generator::Gait;
use super::params::gene;

const SCALE_PX_PER_MM: f64 = 2.0;
const Y_MIN_MM: f64 = -160.0;
const Y_MAX_MM: f64 = 160.0;
const Z_MIN_MM: f64 = -15.0;
const Z_MAX_MM: f64 = 95.0;
const MARGIN_LEFT_PX: f64 = 50.0;
const MARGIN_RIGHT_PX: f64 = 20.0;
const TITLE_PX: f64 = 28.0;
const AXIS_PX: f64 = 30.0;
const SWING_SAMPLES: usize = 240;

fn panel_width_px() -> f64 {
    MARGIN_LEFT_PX + (Y_MAX_MM - Y_MIN_MM) * SCALE_PX_PER_MM + MARGIN_RIGHT_PX
}

fn panel_height_px() -> f64 {
    TITLE_PX + (Z_MAX_MM - Z_MIN_MM) * SCALE_PX_PER_MM + AXIS_PX
}

/// Maps trajectory-frame (y, z) in mm to pixels inside one panel.
struct Panel {
    top_px: f64,
}

impl Panel {
    // Front (larger y) to the left.
    fn x(&self, y_mm: f64) -> f64 {
        MARGIN_LEFT_PX + (Y_MAX_MM - y_mm) * SCALE_PX_PER_MM
    }

    fn y(&self, z_mm: f64) -> f64 {
        self.top_px + TITLE_PX + (Z_MAX_MM - z_mm) * SCALE_PX_PER_MM
    }
}

/// An SVG document with one side-view panel per gait, stacked top to bottom.
pub fn side_view(gaits: &[Gait]) -> String {
    let width = panel_width_px();
    let height = panel_height_px() * gaits.len().max(1) as f64;
    let mut s = String::new();
    // Writing to a String cannot fail; the results are ignored deliberately.
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    for (i, gait) in gaits.iter().enumerate() {
        panel(
            &mut s,
            gait,
            &Panel {
                top_px: i as f64 * panel_height_px(),
            },
        );
    }
    s.push_str("</svg>\n");
    s
}

fn panel(s: &mut String, gait: &Gait, p: &Panel) {
    let params = gait.params();
    let c = params.complexity.value();
    let t = gait.trajectory();
    let _ = writeln!(
        s,
        r#"<text x="{:.1}" y="{:.1}" font-size="14">complexity {:.0} % (side view, front of the robot to the left; mm)</text>"#,
        MARGIN_LEFT_PX,
        p.top_px + 18.0,
        c * 100.0
    );
    // Axes: ground line, grid and labels.
    let (x0, x1) = (p.x(Y_MAX_MM), p.x(Y_MIN_MM));
    for k in 0..=6 {
        let y_mm = Y_MIN_MM + 10.0 + 50.0 * k as f64;
        let x = p.x(y_mm);
        let _ = writeln!(
            s,
            r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#ddd"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{y_mm:.0}</text>"##,
            p.y(Z_MAX_MM),
            p.y(Z_MIN_MM),
            p.y(Z_MIN_MM) + 16.0
        );
    }
    for k in 0..=4 {
        let z_mm = 20.0 * k as f64;
        let y = p.y(z_mm);
        let _ = writeln!(
            s,
            r##"<line x1="{x0:.1}" y1="{y:.1}" x2="{x1:.1}" y2="{y:.1}" stroke="{}"/><text x="{:.1}" y="{:.1}" text-anchor="end">{z_mm:.0}</text>"##,
            if k == 0 { "#888" } else { "#ddd" },
            x0 - 6.0,
            y + 4.0
        );
    }
    // Allowed ranges: ground points vary in y only, air points in y and z.
    let mut boxes: [(f64, f64, f64, f64); 5] = [(0.0, 0.0, 0.0, 0.0); 5];
    for (k, g) in [gene::GROUND_FRONT_Y, gene::GROUND_BACK_Y]
        .into_iter()
        .enumerate()
    {
        let pv = params.gait[g];
        boxes[k] = (pv.lo, pv.hi, 0.0, 0.0);
    }
    for k in 0..3 {
        let base = gene::AIR1_X + 3 * k;
        let (py, pz) = (params.gait[base + 1], params.gait[base + 2]);
        boxes[2 + k] = (py.lo, py.hi, pz.lo, pz.hi);
    }
    for (y_lo, y_hi, z_lo, z_hi) in boxes {
        let (left, right) = (p.x(y_hi), p.x(y_lo));
        let (top, bottom) = (p.y(z_hi), p.y(z_lo));
        let _ = writeln!(
            s,
            r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="#e00" fill-opacity="0.08" stroke="#d00" stroke-width="1.5"/>"##,
            left - 1.0,
            top - 1.0,
            right - left + 2.0,
            bottom - top + 2.0
        );
    }
    // The trajectory: stance line, then the swing by arc length.
    let pts = t.control_points();
    let mut d = format!("M{:.2},{:.2}", p.x(pts[0][1]), p.y(pts[0][2]));
    let _ = write!(d, " L{:.2},{:.2}", p.x(pts[1][1]), p.y(pts[1][2]));
    for k in 1..=SWING_SAMPLES {
        let q = t.swing().point_at_fraction(k as f64 / SWING_SAMPLES as f64);
        let _ = write!(d, " L{:.2},{:.2}", p.x(q[1]), p.y(q[2]));
    }
    let _ = writeln!(
        s,
        r##"<path d="{d}" fill="none" stroke="#1f4fbf" stroke-width="2"/>"##
    );
    // Control points, labelled by their gene names (ground points after sorting: front, back).
    let order = t.air_order();
    let labels = [
        "front".to_string(),
        "back".to_string(),
        format!("air {}", order[0] + 1),
        format!("air {}", order[1] + 1),
        format!("air {}", order[2] + 1),
    ];
    for (q, label) in pts.iter().zip(labels) {
        let (x, y) = (p.x(q[1]), p.y(q[2]));
        let _ = writeln!(
            s,
            r##"<circle cx="{x:.2}" cy="{y:.2}" r="4" fill="#000"/><text x="{:.1}" y="{:.1}" font-size="11">{label}</text>"##,
            x + 6.0,
            y - 6.0
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::{Complexity, Genotype, LegExtensions};

    #[test]
    fn one_panel_per_gait_with_five_points_and_boxes() {
        let gaits: Vec<Gait> = [0.0, 0.5, 1.0]
            .iter()
            .map(|&c| {
                Gait::new(
                    &Genotype::uniform(0.3).unwrap(),
                    Complexity::new(c).unwrap(),
                    LegExtensions::default(),
                )
            })
            .collect();
        let svg = side_view(&gaits);
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"));
        assert_eq!(svg.matches("<circle").count(), 15);
        assert_eq!(svg.matches("stroke=\"#d00\"").count(), 15);
        assert_eq!(svg.matches("<path").count(), 3);
        assert!(svg.contains("complexity 50 %"));
        assert!(!svg.contains("NaN"));
    }
}
