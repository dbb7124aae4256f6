//! A small hand-written SVG chart: axes with round ticks, lines, bands, boxes, points, a legend.
//! Pure string building; text is SVG `<text>` (no fonts needed).

use core::fmt::Write;

/// Escapes text for XML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A colour along a viridis-like ramp, `t` in [0, 1].
pub fn ramp(t: f64) -> String {
    const STOPS: [(f64, f64, f64); 6] = [
        (68.0, 1.0, 84.0),
        (65.0, 68.0, 135.0),
        (42.0, 120.0, 142.0),
        (34.0, 168.0, 132.0),
        (122.0, 209.0, 81.0),
        (230.0, 200.0, 30.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let pos = t * (STOPS.len() - 1) as f64;
    let i = (pos.floor() as usize).min(STOPS.len() - 2);
    let f = pos - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    format!(
        "#{:02x}{:02x}{:02x}",
        mix(a.0, b.0),
        mix(a.1, b.1),
        mix(a.2, b.2)
    )
}

/// Categorical colours (for budgets).
pub fn category(i: usize) -> &'static str {
    const C: [&str; 8] = [
        "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
    ];
    C[i % C.len()]
}

/// Round tick positions covering [lo, hi].
pub fn ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

fn fmt_tick(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    } else {
        format!("{v:.1e}")
    }
}

/// One chart being drawn.
pub struct Chart {
    s: String,
    width: f64,
    height: f64,
    left: f64,
    right: f64,
    top: f64,
    bottom: f64,
    x: (f64, f64),
    y: (f64, f64),
    legend: Vec<(String, String)>,
}

/// Numbers the clip paths, so that several SVGs inlined in one page do not share ids.
static CLIP_IDS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Space around the plotting area, px.
#[derive(Debug, Clone, Copy)]
pub struct Margins {
    /// Left (y tick labels).
    pub left: f64,
    /// Right (the legend).
    pub right: f64,
    /// Top (the title).
    pub top: f64,
    /// Bottom (x tick labels and label).
    pub bottom: f64,
}

impl Margins {
    /// Room for a legend on the right.
    pub const LEGEND: Margins = Margins {
        left: 64.0,
        right: 150.0,
        top: 34.0,
        bottom: 46.0,
    };
    /// Small panels without a legend.
    pub const COMPACT: Margins = Margins {
        left: 48.0,
        right: 12.0,
        top: 26.0,
        bottom: 34.0,
    };
}

impl Chart {
    /// A chart of `width` × `height` px over the data ranges `x` and `y`, with its axes drawn.
    pub fn new(
        width: f64,
        height: f64,
        title: &str,
        x_label: &str,
        y_label: &str,
        x: (f64, f64),
        y: (f64, f64),
    ) -> Self {
        Self::with_margins(
            width,
            height,
            title,
            x_label,
            y_label,
            x,
            y,
            Margins::LEGEND,
        )
    }

    /// [`Chart::new`] with other margins.
    #[allow(clippy::too_many_arguments)]
    pub fn with_margins(
        width: f64,
        height: f64,
        title: &str,
        x_label: &str,
        y_label: &str,
        x: (f64, f64),
        y: (f64, f64),
        m: Margins,
    ) -> Self {
        let pad = |(a, b): (f64, f64)| {
            if (b - a).abs() < 1e-12 || !(a.is_finite() && b.is_finite()) {
                let a = if a.is_finite() { a } else { 0.0 };
                (a - 0.5, a + 0.5)
            } else {
                (a, b)
            }
        };
        let mut c = Chart {
            s: String::new(),
            width,
            height,
            left: m.left,
            right: m.right,
            top: m.top,
            bottom: m.bottom,
            x: pad(x),
            y: pad(y),
            legend: Vec::new(),
        };
        let _ = writeln!(
            c.s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}" font-family="sans-serif" font-size="12">"#
        );
        let _ = writeln!(c.s, r#"<rect width="100%" height="100%" fill="white"/>"#);
        let _ = writeln!(
            c.s,
            r#"<text x="{:.1}" y="20" text-anchor="middle" font-size="14" font-weight="bold">{}</text>"#,
            width / 2.0,
            esc(title)
        );
        let (x0, x1, y0, y1) = (c.left, width - c.right, c.top, height - c.bottom);
        for t in ticks(c.x.0, c.x.1, 6) {
            let px = c.px(t);
            let _ = writeln!(
                c.s,
                r##"<line x1="{px:.1}" y1="{y0:.1}" x2="{px:.1}" y2="{y1:.1}" stroke="#eee"/><text x="{px:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
                y1 + 15.0,
                fmt_tick(t)
            );
        }
        for t in ticks(c.y.0, c.y.1, 6) {
            let py = c.py(t);
            let _ = writeln!(
                c.s,
                r##"<line x1="{x0:.1}" y1="{py:.1}" x2="{x1:.1}" y2="{py:.1}" stroke="#eee"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
                x0 - 5.0,
                py + 4.0,
                fmt_tick(t)
            );
        }
        let _ = writeln!(
            c.s,
            r##"<rect x="{x0:.1}" y="{y0:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#444"/>"##,
            x1 - x0,
            y1 - y0
        );
        let _ = writeln!(
            c.s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            (x0 + x1) / 2.0,
            height - 8.0,
            esc(x_label)
        );
        let _ = writeln!(
            c.s,
            r#"<text x="14" y="{:.1}" text-anchor="middle" transform="rotate(-90 14 {:.1})">{}</text>"#,
            (y0 + y1) / 2.0,
            (y0 + y1) / 2.0,
            esc(y_label)
        );
        // Data is clipped to the plotting area.
        let id = CLIP_IDS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let _ = writeln!(
            c.s,
            r#"<clipPath id="dyret-clip-{id}"><rect x="{x0:.1}" y="{y0:.1}" width="{:.1}" height="{:.1}"/></clipPath><g clip-path="url(#dyret-clip-{id})">"#,
            x1 - x0,
            y1 - y0
        );
        c
    }

    /// Data x to pixels.
    pub fn px(&self, x: f64) -> f64 {
        self.left + (x - self.x.0) / (self.x.1 - self.x.0) * (self.width - self.left - self.right)
    }

    /// Data y to pixels.
    pub fn py(&self, y: f64) -> f64 {
        self.height
            - self.bottom
            - (y - self.y.0) / (self.y.1 - self.y.0) * (self.height - self.top - self.bottom)
    }

    /// Width of one data unit along x, in pixels.
    pub fn x_scale(&self) -> f64 {
        (self.width - self.left - self.right) / (self.x.1 - self.x.0)
    }

    fn points(&self, pts: &[(f64, f64)]) -> String {
        let mut p = String::new();
        for (x, y) in pts {
            let _ = write!(p, "{:.2},{:.2} ", self.px(*x), self.py(*y));
        }
        p
    }

    /// A polyline.
    pub fn line(&mut self, pts: &[(f64, f64)], color: &str, width: f64) {
        if pts.is_empty() {
            return;
        }
        let p = self.points(pts);
        let _ = writeln!(
            self.s,
            r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="{width}"/>"#,
            p.trim_end()
        );
    }

    /// A shaded band between `lo` and `hi` at the same xs.
    pub fn band(&mut self, xs: &[f64], lo: &[f64], hi: &[f64], color: &str) {
        if xs.is_empty() {
            return;
        }
        let mut pts: Vec<(f64, f64)> = xs.iter().copied().zip(hi.iter().copied()).collect();
        pts.extend(xs.iter().copied().zip(lo.iter().copied()).rev());
        let p = self.points(&pts);
        let _ = writeln!(
            self.s,
            r#"<polygon points="{}" fill="{color}" fill-opacity="0.2" stroke="none"/>"#,
            p.trim_end()
        );
    }

    /// Small circles.
    pub fn dots(&mut self, pts: &[(f64, f64)], color: &str, r: f64, opacity: f64) {
        for (x, y) in pts {
            let _ = writeln!(
                self.s,
                r#"<circle cx="{:.2}" cy="{:.2}" r="{r}" fill="{color}" fill-opacity="{opacity}"/>"#,
                self.px(*x),
                self.py(*y)
            );
        }
    }

    /// A vertical error bar from `lo` to `hi` at `x`.
    pub fn error_bar(&mut self, x: f64, lo: f64, hi: f64, color: &str) {
        let (px, a, b) = (self.px(x), self.py(lo), self.py(hi));
        let _ = writeln!(
            self.s,
            r#"<path d="M{px:.1},{a:.1}V{b:.1}M{:.1},{a:.1}h8M{:.1},{b:.1}h8" stroke="{color}" fill="none"/>"#,
            px - 4.0,
            px - 4.0
        );
    }

    /// A box plot at `x`, `half_width` data units wide each side: whiskers min–max, box q1–q3,
    /// median line, mean as a cross.
    #[allow(clippy::too_many_arguments)]
    pub fn boxplot(
        &mut self,
        x: f64,
        half_width: f64,
        min: f64,
        q1: f64,
        median: f64,
        q3: f64,
        max: f64,
        mean: f64,
        color: &str,
    ) {
        let (l, r, c) = (self.px(x - half_width), self.px(x + half_width), self.px(x));
        let (ymin, yq1, ymed, yq3, ymax, ymean) = (
            self.py(min),
            self.py(q1),
            self.py(median),
            self.py(q3),
            self.py(max),
            self.py(mean),
        );
        let _ = writeln!(
            self.s,
            r##"<path d="M{c:.1},{ymin:.1}V{yq1:.1}M{c:.1},{yq3:.1}V{ymax:.1}M{:.1},{ymin:.1}H{:.1}M{:.1},{ymax:.1}H{:.1}" stroke="#333" fill="none"/><rect x="{l:.1}" y="{yq3:.1}" width="{:.1}" height="{:.1}" fill="{color}" fill-opacity="0.6" stroke="#333"/><line x1="{l:.1}" y1="{ymed:.1}" x2="{r:.1}" y2="{ymed:.1}" stroke="black" stroke-width="2"/><path d="M{:.1},{:.1}l6,6M{:.1},{:.1}l6,-6" stroke="black"/>"##,
            (l + c) / 2.0,
            (r + c) / 2.0,
            (l + c) / 2.0,
            (r + c) / 2.0,
            (r - l).max(1.0),
            (yq1 - yq3).max(1.0),
            c - 3.0,
            ymean - 3.0,
            c - 3.0,
            ymean + 3.0,
        );
    }

    /// A filled rectangle between data corners (heat maps).
    pub fn cell(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, color: &str, opacity: f64) {
        let (a, b, c, d) = (self.px(x0), self.py(y1), self.px(x1), self.py(y0));
        let _ = writeln!(
            self.s,
            r#"<rect x="{a:.2}" y="{b:.2}" width="{:.2}" height="{:.2}" fill="{color}" fill-opacity="{opacity:.3}"/>"#,
            (c - a).max(0.5),
            (d - b).max(0.5)
        );
    }

    /// Adds a legend entry.
    pub fn legend(&mut self, label: &str, color: &str) {
        self.legend.push((label.to_string(), color.to_string()));
    }

    /// The finished SVG document.
    pub fn finish(mut self) -> String {
        self.s.push_str("</g>\n");
        let x = self.width - self.right + 10.0;
        for (i, (label, color)) in self.legend.iter().enumerate() {
            let y = self.top + 8.0 + 16.0 * i as f64;
            let _ = writeln!(
                self.s,
                r#"<rect x="{x:.1}" y="{:.1}" width="14" height="10" fill="{color}"/><text x="{:.1}" y="{:.1}">{}</text>"#,
                y - 9.0,
                x + 20.0,
                y,
                esc(label)
            );
        }
        self.s.push_str("</svg>\n");
        self.s
    }
}
