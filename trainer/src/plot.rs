//! Minimal line and bar charts drawn with the `image` crate and an 8x8 bitmap font (no system
//! fonts, no native libraries).

use std::path::Path;

use anyhow::{Context, Result};
use image::{Rgb, RgbImage};

pub const COLORS: [Rgb<u8>; 4] = [
    Rgb([214, 39, 40]),
    Rgb([31, 119, 180]),
    Rgb([44, 160, 44]),
    Rgb([148, 103, 189]),
];
const BLACK: Rgb<u8> = Rgb([0, 0, 0]);
const GREY: Rgb<u8> = Rgb([220, 220, 220]);
const WHITE: Rgb<u8> = Rgb([255, 255, 255]);

pub fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// A straight line (Bresenham), `thick` pixels wide.
pub fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: Rgb<u8>, thick: i64) {
    let (x0, y0) = (a.0.round() as i64, a.1.round() as i64);
    let (x1, y1) = (b.0.round() as i64, b.1.round() as i64);
    let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
    let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
    let (mut x, mut y, mut err) = (x0, y0, dx + dy);
    let r = thick / 2;
    let mut steps = 0;
    loop {
        for oy in -r..=r {
            for ox in -r..=r {
                put(img, x + ox, y + oy, c);
            }
        }
        if (x == x1 && y == y1) || steps > 100_000 {
            break;
        }
        steps += 1;
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

/// A closed outline through `corners`, in order.
pub fn polygon(img: &mut RgbImage, corners: &[[f64; 2]], c: Rgb<u8>, thick: i64) {
    for (i, a) in corners.iter().enumerate() {
        let b = corners[(i + 1) % corners.len()];
        line(img, (a[0], a[1]), (b[0], b[1]), c, thick);
    }
}

pub fn fill(img: &mut RgbImage, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb<u8>) {
    for y in y0.min(y1)..y0.max(y1) {
        for x in x0.min(x1)..x0.max(x1) {
            put(img, x, y, c);
        }
    }
}

/// Text with the 8x8 font, top-left at (x, y).
pub fn text(img: &mut RgbImage, x: i64, y: i64, s: &str, c: Rgb<u8>) {
    for (i, ch) in s.chars().enumerate() {
        let code = ch as usize;
        let glyph = font8x8::legacy::BASIC_LEGACY[if code < 128 { code } else { b'?' as usize }];
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits & (1 << col) != 0 {
                    put(img, x + i as i64 * 8 + col, y + row as i64, c);
                }
            }
        }
    }
}

/// One series of a line chart.
pub struct Series<'a> {
    pub name: &'a str,
    pub points: Vec<(f64, f64)>,
}

/// A panel: title, axes with min/max tick labels, series as lines (or dots when `dots`).
pub struct Panel<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub series: Vec<Series<'a>>,
    pub log_y: bool,
    pub dots: bool,
    /// Bars instead of lines: each point is a bar centred at x, of width `bar_width`.
    pub bar_width: Option<f64>,
}

fn nice(v: f64) -> String {
    if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

fn draw_panel(img: &mut RgbImage, p: &Panel, ox: i64, oy: i64, w: i64, h: i64) {
    let (l, r, t, b) = (ox + 70, ox + w - 15, oy + 30, oy + h - 40);
    text(img, ox + 70, oy + 8, p.title, BLACK);
    let tf = |y: f64| if p.log_y { y.max(1e-12).log10() } else { y };
    let pts = p.series.iter().flat_map(|s| s.points.iter());
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        if !x.is_finite() || !y.is_finite() {
            continue;
        }
        let half = p.bar_width.unwrap_or(0.0) / 2.0;
        xmin = xmin.min(x - half);
        xmax = xmax.max(x + half);
        ymin = ymin.min(tf(y));
        ymax = ymax.max(tf(y));
    }
    if xmin > xmax {
        (xmin, xmax, ymin, ymax) = (0.0, 1.0, 0.0, 1.0);
    }
    if p.bar_width.is_some() && !p.log_y {
        ymin = ymin.min(0.0);
    }
    if (xmax - xmin).abs() < 1e-12 {
        xmax = xmin + 1.0;
    }
    if (ymax - ymin).abs() < 1e-12 {
        ymax = ymin + 1.0;
    }
    let sx = |x: f64| l as f64 + (x - xmin) / (xmax - xmin) * (r - l) as f64;
    let sy = |y: f64| b as f64 - (tf(y) - ymin) / (ymax - ymin) * (b - t) as f64;
    for i in 0..=4 {
        let yy = t + (b - t) * i / 4;
        line(img, (l as f64, yy as f64), (r as f64, yy as f64), GREY, 1);
        let v = ymax - (ymax - ymin) * i as f64 / 4.0;
        let v = if p.log_y { 10f64.powf(v) } else { v };
        text(img, ox + 2, yy - 4, &nice(v), BLACK);
    }
    line(img, (l as f64, b as f64), (r as f64, b as f64), BLACK, 1);
    line(img, (l as f64, t as f64), (l as f64, b as f64), BLACK, 1);
    text(img, l, b + 6, &nice(xmin), BLACK);
    let xs = nice(xmax);
    text(img, r - 8 * xs.len() as i64, b + 6, &xs, BLACK);
    text(
        img,
        (l + r) / 2 - 4 * p.x_label.len() as i64,
        b + 20,
        p.x_label,
        BLACK,
    );
    let n = p.series.len().max(1) as f64;
    for (si, s) in p.series.iter().enumerate() {
        let c = COLORS[si % COLORS.len()];
        text(img, r - 150, t + 4 + 12 * si as i64, s.name, c);
        if let Some(bw) = p.bar_width {
            for &(x, y) in &s.points {
                if !y.is_finite() {
                    continue;
                }
                let x0 = x - bw / 2.0 + bw * si as f64 / n;
                let x1 = x0 + bw / n * 0.9;
                fill(
                    img,
                    sx(x0) as i64,
                    sy(y) as i64,
                    sx(x1) as i64,
                    sy(if p.log_y { 1e-12f64 } else { 0.0f64 }.max(ymin)) as i64,
                    c,
                );
            }
        } else if p.dots {
            for &(x, y) in &s.points {
                if y.is_finite() {
                    let (px, py) = (sx(x) as i64, sy(y) as i64);
                    put(img, px, py, c);
                    put(img, px + 1, py, c);
                }
            }
        } else {
            for w in s.points.windows(2) {
                if w[0].1.is_finite() && w[1].1.is_finite() {
                    line(
                        img,
                        (sx(w[0].0), sy(w[0].1)),
                        (sx(w[1].0), sy(w[1].1)),
                        c,
                        2,
                    );
                }
            }
            if s.points.len() == 1 {
                let (x, y) = s.points[0];
                fill(
                    img,
                    sx(x) as i64 - 2,
                    sy(y) as i64 - 2,
                    sx(x) as i64 + 3,
                    sy(y) as i64 + 3,
                    c,
                );
            }
        }
    }
}

/// Panels stacked in a grid of `cols` columns, saved as a PNG.
pub fn save_panels(path: &Path, panels: &[Panel], cols: usize, pw: u32, ph: u32) -> Result<()> {
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols).max(1);
    let mut img = RgbImage::from_pixel(pw * cols as u32, ph * rows as u32, WHITE);
    for (i, p) in panels.iter().enumerate() {
        let (cx, cy) = ((i % cols) as i64, (i / cols) as i64);
        draw_panel(
            &mut img,
            p,
            cx * pw as i64,
            cy * ph as i64,
            pw as i64,
            ph as i64,
        );
    }
    img.save(path)
        .with_context(|| format!("writing plot {}", path.display()))
}
