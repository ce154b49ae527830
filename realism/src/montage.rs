//! PNG montages of depth frames side by side: false-colour depth (turbo, near = red, far = blue)
//! over a range around each frame's head depth, holes inside the person in magenta, the rest of
//! the invalid pixels black, each tile cropped around the head centre to a common size, with an
//! optional title strip.

use std::path::{Path, PathBuf};

use headpose_core::DepthImage;

use crate::stats::{person_mask, valid_mask};

/// Errors of [`write_montage`].
#[derive(Debug, thiserror::Error)]
pub enum MontageError {
    #[error("a montage needs at least one tile")]
    NoTiles,
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: PNG encoding failed: {source}")]
    Png {
        path: PathBuf,
        source: png::EncodingError,
    },
}

/// Layout and colouring of a montage.
#[derive(Debug, Clone, PartialEq)]
pub struct MontageOptions {
    /// Crop size around the head centre, source pixels.
    pub tile_width: u32,
    pub tile_height: u32,
    /// Colour range: from `near_mm` in front of to `far_mm` behind the head's surface depth
    /// (the median valid depth within 10 px of the head centre).
    pub near_mm: f64,
    pub far_mm: f64,
    /// Tiles a row (`None`: all in one row).
    pub columns: Option<usize>,
    /// Integer magnification of every tile.
    pub scale: u32,
    /// Draw each tile's label in a strip above it.
    pub titles: bool,
    /// Mark the head centre with a small white cross.
    pub mark_center: bool,
}

impl Default for MontageOptions {
    fn default() -> Self {
        MontageOptions {
            tile_width: 200,
            tile_height: 240,
            near_mm: 120.0,
            far_mm: 220.0,
            columns: None,
            scale: 1,
            titles: true,
            mark_center: true,
        }
    }
}

/// Colour of invalid pixels outside the person.
pub const BACKGROUND: [u8; 3] = [0, 0, 0];
/// Colour of holes (invalid pixels inside the person mask `P`).
pub const HOLE: [u8; 3] = [255, 0, 255];
/// Colour of the crop where it leaves the image, and of the gaps between tiles.
pub const OUTSIDE: [u8; 3] = [48, 48, 48];
const TITLE_BG: [u8; 3] = [24, 24, 24];
const TITLE_FG: [u8; 3] = [230, 230, 230];
const GAP: u32 = 4;

/// An 8-bit RGB image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl RgbImage {
    pub fn new(width: u32, height: u32, fill: [u8; 3]) -> RgbImage {
        RgbImage {
            width,
            height,
            data: fill.repeat(width as usize * height as usize),
        }
    }

    pub fn get(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    pub fn put(&mut self, x: u32, y: u32, c: [u8; 3]) {
        if x < self.width && y < self.height {
            let i = 3 * (y as usize * self.width as usize + x as usize);
            self.data[i..i + 3].copy_from_slice(&c);
        }
    }

    fn fill_rect(&mut self, x0: u32, y0: u32, w: u32, h: u32, c: [u8; 3]) {
        for y in y0..y0 + h {
            for x in x0..x0 + w {
                self.put(x, y, c);
            }
        }
    }

    /// Encode as an 8-bit RGB PNG.
    pub fn write_png(&self, path: &Path) -> Result<(), MontageError> {
        let f = std::fs::File::create(path).map_err(|source| MontageError::Io {
            path: path.into(),
            source,
        })?;
        let png_err = |source| MontageError::Png {
            path: path.into(),
            source,
        };
        let mut enc = png::Encoder::new(std::io::BufWriter::new(f), self.width, self.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(png_err)?;
        w.write_image_data(&self.data).map_err(png_err)?;
        w.finish().map_err(png_err)
    }
}

/// The turbo colormap (Mikhail, Google 2019), polynomial approximation; `t` in [0, 1].
pub fn turbo(t: f64) -> [u8; 3] {
    let x = t.clamp(0.0, 1.0);
    let (x2, x3) = (x * x, x * x * x);
    let (x4, x5) = (x3 * x, x3 * x2);
    let r = 0.13572138 + 4.61539260 * x - 42.66032258 * x2 + 132.13108234 * x3 - 152.94239396 * x4
        + 59.28637943 * x5;
    let g = 0.09140261 + 2.19418839 * x + 4.84296658 * x2 - 14.18503333 * x3
        + 4.27729857 * x4
        + 2.82956604 * x5;
    let b = 0.10667330 + 12.64194608 * x - 60.58204836 * x2 + 110.36276771 * x3 - 89.90310912 * x4
        + 27.34824973 * x5;
    let q = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    [q(r), q(g), q(b)]
}

/// Median valid depth within `radius` px of `(u, v)`, else over the whole image; `None` if empty.
fn head_depth(depth: &DepthImage, u: f64, v: f64, radius: f64) -> Option<f64> {
    let (w, h) = (depth.width as i64, depth.height as i64);
    let mut near: Vec<u16> = Vec::new();
    let (cx, cy) = (u.round() as i64, v.round() as i64);
    let r = radius.ceil() as i64;
    for y in (cy - r).max(0)..=(cy + r).min(h - 1) {
        for x in (cx - r).max(0)..=(cx + r).min(w - 1) {
            let z = depth.data[(y * w + x) as usize];
            let (dx, dy) = (x as f64 - u, y as f64 - v);
            if z > 0 && dx * dx + dy * dy <= radius * radius {
                near.push(z);
            }
        }
    }
    if near.is_empty() {
        near = depth.data.iter().copied().filter(|&z| z > 0).collect();
    }
    if near.is_empty() {
        return None;
    }
    near.sort_unstable();
    Some(near[near.len() / 2] as f64)
}

/// Render one tile (unscaled, `tile_width x tile_height`).
fn render_tile(depth: &DepthImage, center: [f64; 2], opts: &MontageOptions) -> RgbImage {
    let (tw, th) = (opts.tile_width, opts.tile_height);
    let mut img = RgbImage::new(tw, th, OUTSIDE);
    let valid = valid_mask(depth);
    let person = person_mask(&valid);
    let zc = head_depth(depth, center[0], center[1], 10.0);
    let (lo, hi) = zc.map_or((0.0, 1.0), |z| (z - opts.near_mm, z + opts.far_mm));
    let x0 = center[0].round() as i64 - tw as i64 / 2;
    let y0 = center[1].round() as i64 - th as i64 / 2;
    for ty in 0..th {
        for tx in 0..tw {
            let (x, y) = (x0 + tx as i64, y0 + ty as i64);
            if x < 0 || y < 0 || x >= depth.width as i64 || y >= depth.height as i64 {
                continue;
            }
            let i = (y * depth.width as i64 + x) as usize;
            let z = depth.data[i];
            let c = if z > 0 {
                turbo((hi - z as f64) / (hi - lo))
            } else if person.data[i] != 0 {
                HOLE
            } else {
                BACKGROUND
            };
            img.put(tx, ty, c);
        }
    }
    if opts.mark_center {
        let (cx, cy) = (
            (center[0].round() as i64 - x0) as u32,
            (center[1].round() as i64 - y0) as u32,
        );
        for d in 0..=6u32 {
            img.put((cx + d).saturating_sub(3), cy, [255, 255, 255]);
            img.put(cx, (cy + d).saturating_sub(3), [255, 255, 255]);
        }
    }
    img
}

/// Height of the title strip at magnification 1.
const TITLE_H: u32 = 11;

/// Render the montage of `tiles` (depth, head centre in pixels, label) into an image.
pub fn render_montage(tiles: &[(DepthImage, [f64; 2], String)], opts: &MontageOptions) -> RgbImage {
    let s = opts.scale.max(1);
    let cols = opts
        .columns
        .unwrap_or(tiles.len())
        .clamp(1, tiles.len().max(1));
    let rows = tiles.len().div_ceil(cols).max(1);
    let title_h = if opts.titles { TITLE_H * s } else { 0 };
    let (cell_w, cell_h) = (opts.tile_width * s, opts.tile_height * s + title_h);
    let width = cols as u32 * cell_w + (cols as u32 + 1) * GAP;
    let height = rows as u32 * cell_h + (rows as u32 + 1) * GAP;
    let mut out = RgbImage::new(width, height, OUTSIDE);
    for (n, (depth, center, label)) in tiles.iter().enumerate() {
        let (col, row) = ((n % cols) as u32, (n / cols) as u32);
        let ox = GAP + col * (cell_w + GAP);
        let oy = GAP + row * (cell_h + GAP);
        if opts.titles {
            out.fill_rect(ox, oy, cell_w, title_h, TITLE_BG);
            draw_text(&mut out, ox + 2 * s, oy + 2 * s, s, label, cell_w - 2 * s);
        }
        let tile = render_tile(depth, *center, opts);
        for y in 0..tile.height * s {
            for x in 0..tile.width * s {
                out.put(ox + x, oy + title_h + y, tile.get(x / s, y / s));
            }
        }
    }
    out
}

/// Write the montage of `tiles` (depth, head centre in pixels, label) as a PNG with the default
/// [`MontageOptions`]: 200x240 crops side by side, titled.
pub fn write_montage(
    tiles: &[(DepthImage, [f64; 2], String)],
    path: &Path,
) -> Result<(), MontageError> {
    write_montage_with(tiles, path, &MontageOptions::default())
}

/// [`write_montage`] with explicit options.
pub fn write_montage_with(
    tiles: &[(DepthImage, [f64; 2], String)],
    path: &Path,
    opts: &MontageOptions,
) -> Result<(), MontageError> {
    if tiles.is_empty() {
        return Err(MontageError::NoTiles);
    }
    render_montage(tiles, opts).write_png(path)
}

/// Draw `text` in a 5x7 pixel font (upper case; unknown characters as `?`), clipped to `max_w`.
fn draw_text(img: &mut RgbImage, x0: u32, y0: u32, s: u32, text: &str, max_w: u32) {
    let mut x = x0;
    for ch in text.chars() {
        if x + 5 * s > x0 + max_w {
            break;
        }
        let g = glyph(ch.to_ascii_uppercase());
        for (row, bits) in g.iter().enumerate() {
            for col in 0..5u32 {
                if bits >> (4 - col) & 1 == 1 {
                    for dy in 0..s {
                        for dx in 0..s {
                            img.put(x + col * s + dx, y0 + row as u32 * s + dy, TITLE_FG);
                        }
                    }
                }
            }
        }
        x += 6 * s;
    }
}

/// Rows (top first, bit 4 = leftmost column) of a 5x7 glyph.
fn glyph(c: char) -> [u8; 7] {
    match c {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        ' ' => [0; 7],
        '.' => [0, 0, 0, 0, 0, 0x0C, 0x0C],
        ',' => [0, 0, 0, 0, 0x0C, 0x04, 0x08],
        ':' => [0, 0x0C, 0x0C, 0, 0x0C, 0x0C, 0],
        '-' => [0, 0, 0, 0x1F, 0, 0, 0],
        '_' => [0, 0, 0, 0, 0, 0, 0x1F],
        '+' => [0, 0x04, 0x04, 0x1F, 0x04, 0x04, 0],
        '=' => [0, 0, 0x1F, 0, 0x1F, 0, 0],
        '/' => [0x01, 0x01, 0x02, 0x04, 0x08, 0x10, 0x10],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '#' => [0x0A, 0x0A, 0x1F, 0x0A, 0x1F, 0x0A, 0x0A],
        '%' => [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03],
        _ => [0x0E, 0x11, 0x01, 0x02, 0x04, 0, 0x04],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn head_frame() -> DepthImage {
        // A disc of depth 900 with a 3x3 hole and a far annulus, on a 160x120 image.
        let mut d = DepthImage::new(160, 120);
        for y in 0..120u32 {
            for x in 0..160u32 {
                let r2 = (x as f64 - 80.0).powi(2) + (y as f64 - 60.0).powi(2);
                let z = if r2 < 30.0f64.powi(2) {
                    900
                } else if r2 < 50.0f64.powi(2) {
                    1000
                } else {
                    0
                };
                d.data[(y * 160 + x) as usize] = z;
            }
        }
        for y in 69..72 {
            for x in 69..72 {
                d.data[y * 160 + x] = 0;
            }
        }
        d
    }

    #[test]
    fn tiles_are_cropped_coloured_and_holes_marked() {
        let d = head_frame();
        let opts = MontageOptions {
            tile_width: 120,
            tile_height: 100,
            titles: true,
            mark_center: false,
            ..MontageOptions::default()
        };
        let tiles = vec![
            (d.clone(), [80.0, 60.0], "real 00100".to_string()),
            (d, [80.0, 60.0], "synthetic #1".to_string()),
        ];
        let img = render_montage(&tiles, &opts);
        assert_eq!(img.width, 2 * 120 + 3 * GAP);
        assert_eq!(img.height, 100 + TITLE_H + 2 * GAP);
        let at =
            |tile: u32, x: u32, y: u32| img.get(GAP + tile * (120 + GAP) + x, GAP + TITLE_H + y);
        // Tile pixel (60, 50) is the centre (80, 60); the hole (69..72, 69..72) is at (49..52, 59..62).
        assert_eq!(at(0, 50, 59), HOLE);
        assert_eq!(at(1, 51, 61), HOLE);
        assert_eq!(at(0, 0, 0), BACKGROUND, "corner outside the person");
        let near = at(0, 60, 50);
        let far = at(0, 60, 10);
        assert_ne!(near, far);
        assert!(
            near[0] > near[2] && far[2] > far[0],
            "near red, far blue: {near:?} {far:?}"
        );
        // The title strip has text pixels.
        let strip = (0..120).any(|x| img.get(GAP + x, GAP + 4) == TITLE_FG);
        assert!(strip);
    }

    #[test]
    fn crop_outside_the_image_and_png_file() {
        let d = head_frame();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.png");
        let tiles = vec![(d, [5.0, 5.0], "corner".to_string())];
        write_montage(&tiles, &path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let dec = png::Decoder::new(std::io::Cursor::new(bytes));
        let reader = dec.read_info().unwrap();
        let info = reader.info();
        assert_eq!(info.width, 200 + 2 * GAP);
        assert_eq!(info.height, 240 + TITLE_H + 2 * GAP);
        let img = render_montage(&tiles, &MontageOptions::default());
        assert_eq!(img.get(GAP + 1, GAP + TITLE_H + 1), OUTSIDE);
        assert!(matches!(
            write_montage(&[], &path),
            Err(MontageError::NoTiles)
        ));
    }

    #[test]
    fn turbo_endpoints() {
        let (a, b) = (turbo(0.1), turbo(0.9));
        assert!(a[2] > a[0], "blue end {a:?}");
        assert!(b[0] > b[2], "red end {b:?}");
        assert_eq!(turbo(-1.0), turbo(0.0));
        assert_eq!(turbo(2.0), turbo(1.0));
    }
}
