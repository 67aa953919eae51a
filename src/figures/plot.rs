//! A small SVG plotting kit: a canvas of hand-written SVG elements, panels
//! with linear or logarithmic axes and ticks, lines, shaded areas, markers,
//! legends, heatmap cells with a colour bar, and grid cells.
//!
//! Coordinates are written with two decimals, so that the same numbers give
//! the same bytes (the committed figures are compared with fresh ones).

use std::fmt::Write;

/// Colours of successive series (colour-blind-safe, Okabe–Ito order).
pub const PALETTE: [&str; 7] = [
    "#0072b2", "#e69f00", "#009e73", "#d55e00", "#cc79a7", "#56b4e9", "#000000",
];

/// Escapes text for an XML text node or attribute value.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            _ => out.push(c),
        }
    }
    out
}

/// A number as written in coordinates: two decimals, no negative zero.
fn num(x: f64) -> String {
    let s = format!("{x:.2}");
    if s == "-0.00" {
        "0.00".to_string()
    } else {
        s
    }
}

/// Horizontal anchoring of text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// Text starts at x.
    Start,
    /// Text is centred on x.
    Middle,
    /// Text ends at x.
    End,
}

impl Anchor {
    fn as_str(self) -> &'static str {
        match self {
            Anchor::Start => "start",
            Anchor::Middle => "middle",
            Anchor::End => "end",
        }
    }
}

/// Stroke of a line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stroke<'a> {
    /// Colour.
    pub color: &'a str,
    /// Width in pixels.
    pub width: f64,
    /// Dash pattern (`stroke-dasharray`), if dashed.
    pub dash: Option<&'a str>,
}

impl<'a> Stroke<'a> {
    /// A solid line.
    pub fn solid(color: &'a str, width: f64) -> Stroke<'a> {
        Stroke {
            color,
            width,
            dash: None,
        }
    }

    /// A dashed line.
    pub fn dashed(color: &'a str, width: f64) -> Stroke<'a> {
        Stroke {
            color,
            width,
            dash: Some("5 3"),
        }
    }

    fn attributes(&self) -> String {
        let mut a = format!(
            "fill=\"none\" stroke=\"{}\" stroke-width=\"{}\"",
            self.color,
            num(self.width)
        );
        if let Some(d) = self.dash {
            let _ = write!(a, " stroke-dasharray=\"{d}\"");
        }
        a
    }
}

/// An SVG document being written.
#[derive(Debug, Clone)]
pub struct Canvas {
    width: f64,
    height: f64,
    defs: String,
    body: String,
    clips: usize,
}

impl Canvas {
    /// An empty white canvas of this size in pixels.
    pub fn new(width: f64, height: f64) -> Canvas {
        let mut c = Canvas {
            width,
            height,
            defs: String::new(),
            body: String::new(),
            clips: 0,
        };
        c.rect(0.0, 0.0, width, height, "#ffffff", None);
        c
    }

    /// The finished document.
    pub fn finish(self) -> String {
        let mut s = String::new();
        s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
        let _ = writeln!(
            s,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" \
             viewBox=\"0 0 {w} {h}\" font-family=\"DejaVu Sans, Helvetica, Arial, sans-serif\">",
            w = num(self.width),
            h = num(self.height)
        );
        if !self.defs.is_empty() {
            let _ = write!(s, "<defs>\n{}</defs>\n", self.defs);
        }
        s.push_str(&self.body);
        s.push_str("</svg>\n");
        s
    }

    /// A new clip rectangle; returns its id.
    pub fn clip_rect(&mut self, x: f64, y: f64, w: f64, h: f64) -> String {
        self.clips += 1;
        let id = format!("clip{}", self.clips);
        let _ = writeln!(
            self.defs,
            "<clipPath id=\"{id}\"><rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"/></clipPath>",
            num(x),
            num(y),
            num(w),
            num(h)
        );
        id
    }

    /// Opens a group clipped to the clip path `id`.
    pub fn begin_clip(&mut self, id: &str) {
        let _ = writeln!(self.body, "<g clip-path=\"url(#{id})\">");
    }

    /// Closes the group opened by [`Canvas::begin_clip`].
    pub fn end_clip(&mut self) {
        self.body.push_str("</g>\n");
    }

    /// A filled rectangle, optionally outlined.
    pub fn rect(&mut self, x: f64, y: f64, w: f64, h: f64, fill: &str, stroke: Option<&str>) {
        let outline = stroke.map_or(String::new(), |s| {
            format!(" stroke=\"{s}\" stroke-width=\"1\"")
        });
        let _ = writeln!(
            self.body,
            "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"{fill}\"{outline}/>",
            num(x),
            num(y),
            num(w),
            num(h)
        );
    }

    /// A straight segment.
    pub fn line(&mut self, x1: f64, y1: f64, x2: f64, y2: f64, stroke: Stroke<'_>) {
        let _ = writeln!(
            self.body,
            "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" {}/>",
            num(x1),
            num(y1),
            num(x2),
            num(y2),
            stroke.attributes()
        );
    }

    /// A polyline through `points` (pixels).
    pub fn polyline(&mut self, points: &[(f64, f64)], stroke: Stroke<'_>) {
        if points.len() < 2 {
            return;
        }
        let _ = writeln!(
            self.body,
            "<polyline points=\"{}\" stroke-linejoin=\"round\" stroke-linecap=\"round\" {}/>",
            point_list(points),
            stroke.attributes()
        );
    }

    /// A filled polygon (pixels).
    pub fn polygon(&mut self, points: &[(f64, f64)], fill: &str, opacity: f64) {
        if points.len() < 3 {
            return;
        }
        let _ = writeln!(
            self.body,
            "<polygon points=\"{}\" fill=\"{fill}\" fill-opacity=\"{}\" stroke=\"none\"/>",
            point_list(points),
            num(opacity)
        );
    }

    /// A filled circle.
    pub fn circle(&mut self, x: f64, y: f64, r: f64, fill: &str, stroke: Option<&str>) {
        let outline = stroke.map_or(String::new(), |s| {
            format!(" stroke=\"{s}\" stroke-width=\"1\"")
        });
        let _ = writeln!(
            self.body,
            "<circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"{fill}\"{outline}/>",
            num(x),
            num(y),
            num(r)
        );
    }

    /// Text at (x, y) (y is the baseline), rotated by `rotate` degrees about
    /// that point.
    pub fn text(&mut self, x: f64, y: f64, text: &str, size: f64, anchor: Anchor, rotate: f64) {
        let turn = if rotate == 0.0 {
            String::new()
        } else {
            format!(
                " transform=\"rotate({} {} {})\"",
                num(rotate),
                num(x),
                num(y)
            )
        };
        let _ = writeln!(
            self.body,
            "<text x=\"{}\" y=\"{}\" font-size=\"{}\" text-anchor=\"{}\"{turn}>{}</text>",
            num(x),
            num(y),
            num(size),
            anchor.as_str(),
            escape(text)
        );
    }

    /// Bold text, for titles.
    pub fn title(&mut self, x: f64, y: f64, text: &str, size: f64, anchor: Anchor) {
        let _ = writeln!(
            self.body,
            "<text x=\"{}\" y=\"{}\" font-size=\"{}\" font-weight=\"bold\" text-anchor=\"{}\">{}</text>",
            num(x),
            num(y),
            num(size),
            anchor.as_str(),
            escape(text)
        );
    }
}

fn point_list(points: &[(f64, f64)]) -> String {
    let mut s = String::new();
    for (i, (x, y)) in points.iter().enumerate() {
        if i > 0 {
            s.push(' ');
        }
        let _ = write!(s, "{},{}", num(*x), num(*y));
    }
    s
}

/// How an axis maps data to pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    /// Linear.
    Linear,
    /// Logarithmic (base 10); the range must be positive.
    Log,
}

/// One axis: its data range, scale, label and ticks.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// Data value at the low end.
    pub lo: f64,
    /// Data value at the high end.
    pub hi: f64,
    /// Scale.
    pub scale: Scale,
    /// Label.
    pub label: String,
    /// Tick positions (data values) and their labels.
    pub ticks: Vec<(f64, String)>,
}

impl Axis {
    /// A linear axis over `[lo, hi]` with about five "nice" ticks.
    pub fn linear(lo: f64, hi: f64, label: &str) -> Axis {
        Axis {
            lo,
            hi,
            scale: Scale::Linear,
            label: label.to_string(),
            ticks: nice_ticks(lo, hi, 5),
        }
    }

    /// A logarithmic axis over `[lo, hi]` (both > 0) with ticks at 1, 2, 5
    /// times powers of ten.
    pub fn log(lo: f64, hi: f64, label: &str) -> Axis {
        Axis {
            lo,
            hi,
            scale: Scale::Log,
            label: label.to_string(),
            ticks: log_ticks(lo, hi),
        }
    }

    /// Replaces the ticks.
    pub fn with_ticks(mut self, ticks: &[f64]) -> Axis {
        self.ticks = ticks.iter().map(|&t| (t, tick_label(t))).collect();
        self
    }

    /// Position of `v` along the axis, 0 at `lo` and 1 at `hi`.
    pub fn fraction(&self, v: f64) -> f64 {
        match self.scale {
            Scale::Linear => (v - self.lo) / (self.hi - self.lo),
            Scale::Log => (v.ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln()),
        }
    }
}

/// A tick label: integers without decimals, others with as few as needed.
pub fn tick_label(t: f64) -> String {
    if t == t.round() && t.abs() < 1e9 {
        format!("{}", t as i64)
    } else {
        let mut s = format!("{t:.6}");
        while s.ends_with('0') {
            s.pop();
        }
        if s.ends_with('.') {
            s.pop();
        }
        s
    }
}

/// About `count` ticks at multiples of 1, 2 or 5 times a power of ten.
pub fn nice_ticks(lo: f64, hi: f64, count: usize) -> Vec<(f64, String)> {
    let span = hi - lo;
    if span.is_nan() || span <= 0.0 || count == 0 {
        return Vec::new();
    }
    let raw = span / count as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= count as f64 + 0.5)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last)
        .map(|i| {
            let t = i as f64 * step;
            // Round away binary noise (0.30000000000000004).
            let t = (t / step).round() * step;
            let t = (t * 1e9).round() / 1e9;
            (t, tick_label(t))
        })
        .collect()
}

/// Ticks at 1, 2, 5 × 10ⁿ inside `[lo, hi]`; only powers of ten when the
/// range spans more than three decades.
pub fn log_ticks(lo: f64, hi: f64) -> Vec<(f64, String)> {
    if !(lo > 0.0 && hi > lo) {
        return Vec::new();
    }
    let decades = hi.log10() - lo.log10();
    let mults: &[f64] = if decades > 3.0 {
        &[1.0]
    } else {
        &[1.0, 2.0, 5.0]
    };
    let mut out = Vec::new();
    let mut p = lo.log10().floor() as i32;
    while 10f64.powi(p) <= hi * (1.0 + 1e-12) {
        for m in mults {
            let t = m * 10f64.powi(p);
            if t >= lo * (1.0 - 1e-12) && t <= hi * (1.0 + 1e-12) {
                out.push((t, tick_label(t)));
            }
        }
        p += 1;
    }
    out
}

/// A rectangle of the canvas with an x and a y axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Left edge (pixels).
    pub left: f64,
    /// Top edge (pixels).
    pub top: f64,
    /// Width (pixels).
    pub width: f64,
    /// Height (pixels).
    pub height: f64,
    /// The horizontal axis.
    pub x: Axis,
    /// The vertical axis.
    pub y: Axis,
}

/// Where a legend goes inside a panel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Corner {
    /// Top left.
    TopLeft,
    /// Top right.
    TopRight,
    /// Bottom right.
    BottomRight,
}

/// One legend entry: label and how its series is drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry<'a> {
    /// Label.
    pub label: String,
    /// Stroke of the series' line (a filled swatch when `swatch` is true).
    pub stroke: Stroke<'a>,
    /// Draw a filled square rather than a line.
    pub swatch: bool,
}

impl<'a> Entry<'a> {
    /// A line entry.
    pub fn line(label: impl Into<String>, stroke: Stroke<'a>) -> Entry<'a> {
        Entry {
            label: label.into(),
            stroke,
            swatch: false,
        }
    }
}

const FONT: f64 = 12.0;

impl Panel {
    /// A panel at `(left, top)` of size `width × height` pixels.
    pub fn new(left: f64, top: f64, width: f64, height: f64, x: Axis, y: Axis) -> Panel {
        Panel {
            left,
            top,
            width,
            height,
            x,
            y,
        }
    }

    /// Pixel x of data x.
    pub fn px(&self, x: f64) -> f64 {
        self.left + self.x.fraction(x) * self.width
    }

    /// Pixel y of data y.
    pub fn py(&self, y: f64) -> f64 {
        self.top + (1.0 - self.y.fraction(y)) * self.height
    }

    /// The frame, light grid lines, ticks, tick labels, axis labels and a
    /// title above the panel.
    pub fn frame(&self, c: &mut Canvas, title: &str) {
        let grid = Stroke::solid("#e6e6e6", 1.0);
        let ink = Stroke::solid("#333333", 1.0);
        let bottom = self.top + self.height;
        let right = self.left + self.width;
        for (t, label) in &self.x.ticks {
            let x = self.px(*t);
            c.line(x, self.top, x, bottom, grid);
            c.line(x, bottom, x, bottom + 5.0, ink);
            c.text(x, bottom + 18.0, label, FONT - 1.0, Anchor::Middle, 0.0);
        }
        for (t, label) in &self.y.ticks {
            let y = self.py(*t);
            c.line(self.left, y, right, y, grid);
            c.line(self.left - 5.0, y, self.left, y, ink);
            c.text(
                self.left - 8.0,
                y + 4.0,
                label,
                FONT - 1.0,
                Anchor::End,
                0.0,
            );
        }
        c.rect(
            self.left,
            self.top,
            self.width,
            self.height,
            "none",
            Some("#333333"),
        );
        c.text(
            self.left + self.width / 2.0,
            bottom + 38.0,
            &self.x.label,
            FONT,
            Anchor::Middle,
            0.0,
        );
        let yl = self.left - 46.0;
        let ym = self.top + self.height / 2.0;
        c.text(yl, ym, &self.y.label, FONT, Anchor::Middle, -90.0);
        if !title.is_empty() {
            c.title(self.left, self.top - 10.0, title, FONT + 1.0, Anchor::Start);
        }
    }

    /// A clip path for the panel's inside; draw between
    /// [`Canvas::begin_clip`] and [`Canvas::end_clip`].
    pub fn clip(&self, c: &mut Canvas) -> String {
        c.clip_rect(self.left, self.top, self.width, self.height)
    }

    fn pixels(&self, points: &[(f64, f64)]) -> Vec<(f64, f64)> {
        points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|&(x, y)| (self.px(x), self.py(y)))
            .collect()
    }

    /// A data series as a line.
    pub fn line(&self, c: &mut Canvas, points: &[(f64, f64)], stroke: Stroke<'_>) {
        c.polyline(&self.pixels(points), stroke);
    }

    /// The area between a data series and y = `base`, shaded.
    pub fn area(&self, c: &mut Canvas, points: &[(f64, f64)], base: f64, fill: &str, opacity: f64) {
        let (Some(first), Some(last)) = (points.first(), points.last()) else {
            return;
        };
        let mut poly = vec![(self.px(first.0), self.py(base))];
        poly.extend(self.pixels(points));
        poly.push((self.px(last.0), self.py(base)));
        c.polygon(&poly, fill, opacity);
    }

    /// A vertical line across the panel at data x.
    pub fn vline(&self, c: &mut Canvas, x: f64, stroke: Stroke<'_>) {
        let px = self.px(x);
        c.line(px, self.top, px, self.top + self.height, stroke);
    }

    /// A horizontal line across the panel at data y.
    pub fn hline(&self, c: &mut Canvas, y: f64, stroke: Stroke<'_>) {
        let py = self.py(y);
        c.line(self.left, py, self.left + self.width, py, stroke);
    }

    /// A round marker at a data point.
    pub fn marker(&self, c: &mut Canvas, x: f64, y: f64, r: f64, fill: &str) {
        c.circle(self.px(x), self.py(y), r, fill, Some("#ffffff"));
    }

    /// Text at a data point.
    pub fn label(&self, c: &mut Canvas, x: f64, y: f64, text: &str, anchor: Anchor) {
        c.text(self.px(x), self.py(y), text, FONT - 1.0, anchor, 0.0);
    }

    /// A legend box in a corner of the panel.
    pub fn legend(&self, c: &mut Canvas, entries: &[Entry<'_>], corner: Corner) {
        let row = 17.0;
        let longest = entries
            .iter()
            .map(|e| e.label.chars().count())
            .max()
            .unwrap_or(0) as f64;
        let w = 40.0 + longest * 6.6;
        let h = 8.0 + row * entries.len() as f64;
        let (x0, y0) = match corner {
            Corner::TopLeft => (self.left + 8.0, self.top + 8.0),
            Corner::TopRight => (self.left + self.width - w - 8.0, self.top + 8.0),
            Corner::BottomRight => (
                self.left + self.width - w - 8.0,
                self.top + self.height - h - 8.0,
            ),
        };
        c.rect(x0, y0, w, h, "#ffffff", Some("#bbbbbb"));
        for (i, e) in entries.iter().enumerate() {
            let y = y0 + 4.0 + row * (i as f64 + 0.5);
            if e.swatch {
                c.rect(x0 + 8.0, y - 5.0, 18.0, 10.0, e.stroke.color, None);
            } else {
                c.line(x0 + 6.0, y, x0 + 28.0, y, e.stroke);
            }
            c.text(x0 + 34.0, y + 4.0, &e.label, FONT - 1.0, Anchor::Start, 0.0);
        }
    }
}

/// The viridis colour map at `t ∈ [0, 1]` (piecewise linear through nine
/// of its colours).
pub fn viridis(t: f64) -> String {
    const STOPS: [(f64, f64, f64); 9] = [
        (68.0, 1.0, 84.0),
        (71.0, 44.0, 122.0),
        (59.0, 81.0, 139.0),
        (44.0, 113.0, 142.0),
        (33.0, 144.0, 141.0),
        (39.0, 173.0, 129.0),
        (92.0, 200.0, 99.0),
        (170.0, 220.0, 50.0),
        (253.0, 231.0, 37.0),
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
    let mix = |u: f64, v: f64| (u + (v - u) * f).round() as u8;
    format!(
        "#{:02x}{:02x}{:02x}",
        mix(a.0, b.0),
        mix(a.1, b.1),
        mix(a.2, b.2)
    )
}

/// Heatmap cells: `values[row][col]` in `[0, 1]` (rows up the y axis, from
/// `y_values[0]`), each cell centred on its (x, y) data value.
pub fn heatmap(
    c: &mut Canvas,
    panel: &Panel,
    x_values: &[f64],
    y_values: &[f64],
    values: &[Vec<f64>],
) {
    let cw = panel.width / x_values.len().max(1) as f64;
    let ch = panel.height / y_values.len().max(1) as f64;
    for (r, row) in values.iter().enumerate() {
        for (col, v) in row.iter().enumerate() {
            let x = panel.left + cw * col as f64;
            let y = panel.top + panel.height - ch * (r as f64 + 1.0);
            // A hair wider than the cell, so that no seams show.
            c.rect(x, y, cw + 0.3, ch + 0.3, &viridis(*v), None);
        }
    }
}

/// A vertical colour bar for values in `[0, 1]` at `(left, top)`.
pub fn colorbar(c: &mut Canvas, left: f64, top: f64, width: f64, height: f64, label: &str) {
    let steps = 50;
    let h = height / steps as f64;
    for i in 0..steps {
        let t = (i as f64 + 0.5) / steps as f64;
        let y = top + height - h * (i as f64 + 1.0);
        c.rect(left, y, width, h + 0.3, &viridis(t), None);
    }
    c.rect(left, top, width, height, "none", Some("#333333"));
    for (t, label) in nice_ticks(0.0, 1.0, 5) {
        let y = top + height * (1.0 - t);
        c.line(
            left + width,
            y,
            left + width + 4.0,
            y,
            Stroke::solid("#333333", 1.0),
        );
        c.text(
            left + width + 7.0,
            y + 4.0,
            &label,
            FONT - 1.0,
            Anchor::Start,
            0.0,
        );
    }
    c.text(
        left + width + 44.0,
        top + height / 2.0,
        label,
        FONT,
        Anchor::Middle,
        -90.0,
    );
}

/// A gridworld drawn as square cells of `size` pixels from `(left, top)`:
/// free cells white, walls dark, other cells filled by `fill(row, col)`
/// when it gives a colour, each optionally labelled in its top-left corner.
pub fn grid_cells(
    c: &mut Canvas,
    left: f64,
    top: f64,
    size: f64,
    map: &[String],
    fill: &dyn Fn(usize, usize, char) -> Option<(String, String)>,
) {
    for (r, line) in map.iter().enumerate() {
        for (col, ch) in line.chars().enumerate() {
            let x = left + size * col as f64;
            let y = top + size * r as f64;
            match (ch, fill(r, col, ch)) {
                ('#', _) => c.rect(x, y, size, size, "#4d4d4d", Some("#4d4d4d")),
                (_, Some((color, label))) => {
                    c.rect(x, y, size, size, &color, Some("#999999"));
                    if !label.is_empty() {
                        c.text(x + 3.0, y + 12.0, &label, FONT - 2.0, Anchor::Start, 0.0);
                    }
                }
                _ => c.rect(x, y, size, size, "#ffffff", Some("#d0d0d0")),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_numbers_inside_the_range() {
        let t: Vec<f64> = nice_ticks(0.0, 1.0, 5).iter().map(|t| t.0).collect();
        assert_eq!(t, vec![0.0, 0.2, 0.4, 0.6, 0.8, 1.0]);
        let t: Vec<f64> = nice_ticks(0.0, 50.0, 5).iter().map(|t| t.0).collect();
        assert_eq!(t, vec![0.0, 10.0, 20.0, 30.0, 40.0, 50.0]);
        let t: Vec<f64> = log_ticks(1.0, 256.0).iter().map(|t| t.0).collect();
        assert_eq!(t, vec![1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0]);
        assert_eq!(tick_label(0.2), "0.2");
        assert_eq!(tick_label(40.0), "40");
    }

    #[test]
    fn axes_map_their_ends_to_the_panel_edges() {
        let p = Panel::new(
            10.0,
            20.0,
            100.0,
            50.0,
            Axis::log(1.0, 100.0, "x"),
            Axis::linear(0.0, 1.0, "y"),
        );
        assert!((p.px(1.0) - 10.0).abs() < 1e-12);
        assert!((p.px(10.0) - 60.0).abs() < 1e-9);
        assert!((p.py(0.0) - 70.0).abs() < 1e-12);
        assert!((p.py(1.0) - 20.0).abs() < 1e-12);
    }

    #[test]
    fn text_is_escaped() {
        assert_eq!(escape("a < b & c"), "a &lt; b &amp; c");
        assert_eq!(viridis(0.0), "#440154");
        assert_eq!(viridis(1.0), "#fde725");
    }
}
