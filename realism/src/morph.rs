//! Binary morphology on small masks, written for speed on 640x480 frames: rectangle filters are
//! separable running counts (O(1) per pixel whatever the size), a disk is a union of rectangles,
//! and flood fills and labelling use an explicit stack.
//!
//! Border conventions follow scipy.ndimage's defaults (`border_value = 0`): pixels outside the mask
//! are 0 for dilation *and* erosion, so an erosion removes foreground touching the border. The
//! statistics pad their masks before closing/opening, which makes that choice irrelevant there.

/// A binary image, row-major, one byte (0 or 1) a pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask {
    pub width: usize,
    pub height: usize,
    pub data: Vec<u8>,
}

/// An axis-aligned rectangle structuring element, `(2 rx + 1) x (2 ry + 1)`, centred.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    pub rx: usize,
    pub ry: usize,
}

/// The disk `{(dx, dy): dx^2 + dy^2 <= r^2}` (skimage `disk(r)`) as a union of centred rectangles.
/// Dilation by a union is the union of the dilations, erosion the intersection of the erosions.
pub fn disk_rects(r: usize) -> Vec<Rect> {
    let half_width = |dy: usize| ((r * r - dy * dy) as f64).sqrt().floor() as usize;
    let mut rects: Vec<Rect> = Vec::new();
    for dy in 0..=r {
        let rx = half_width(dy);
        // The tallest rectangle of this half-width: every row up to the last with width >= rx.
        let ry = (dy..=r).take_while(|&d| half_width(d) >= rx).last().unwrap_or(dy);
        let rect = Rect { rx, ry };
        if !rects.contains(&rect) {
            rects.push(rect);
        }
    }
    rects
}

impl Mask {
    pub fn new(width: usize, height: usize) -> Mask {
        Mask {
            width,
            height,
            data: vec![0; width * height],
        }
    }

    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> bool) -> Mask {
        let mut m = Mask::new(width, height);
        for y in 0..height {
            for x in 0..width {
                m.data[y * width + x] = f(x, y) as u8;
            }
        }
        m
    }

    #[inline]
    pub fn get(&self, x: usize, y: usize) -> bool {
        self.data[y * self.width + x] != 0
    }

    #[inline]
    pub fn set(&mut self, x: usize, y: usize, v: bool) {
        self.data[y * self.width + x] = v as u8;
    }

    pub fn count(&self) -> usize {
        self.data.iter().map(|&v| v as usize).sum()
    }

    /// Bounding box `(x0, y0, x1, y1)` (inclusive) of the foreground, `None` if empty.
    pub fn bbox(&self) -> Option<(usize, usize, usize, usize)> {
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for y in 0..self.height {
            let row = &self.data[y * self.width..(y + 1) * self.width];
            let Some(first) = row.iter().position(|&v| v != 0) else {
                continue;
            };
            let last = row.iter().rposition(|&v| v != 0).unwrap_or(first);
            x0 = x0.min(first);
            x1 = x1.max(last);
            y0 = y0.min(y);
            y1 = y;
        }
        (x0 != usize::MAX).then_some((x0, y0, x1, y1))
    }

    /// The mask with `p` background pixels added on every side.
    pub fn pad(&self, p: usize) -> Mask {
        let mut out = Mask::new(self.width + 2 * p, self.height + 2 * p);
        for y in 0..self.height {
            let dst = (y + p) * out.width + p;
            out.data[dst..dst + self.width]
                .copy_from_slice(&self.data[y * self.width..(y + 1) * self.width]);
        }
        out
    }

    /// The `w x h` sub-image whose top-left pixel is `(x0, y0)` (must lie inside).
    pub fn crop(&self, x0: usize, y0: usize, w: usize, h: usize) -> Mask {
        assert!(x0 + w <= self.width && y0 + h <= self.height, "crop outside");
        let mut out = Mask::new(w, h);
        for y in 0..h {
            let src = (y + y0) * self.width + x0;
            out.data[y * w..(y + 1) * w].copy_from_slice(&self.data[src..src + w]);
        }
        out
    }

    /// Pixel-wise AND.
    pub fn and(&self, other: &Mask) -> Mask {
        self.zip(other, |a, b| a & b)
    }

    /// Pixel-wise OR.
    pub fn or(&self, other: &Mask) -> Mask {
        self.zip(other, |a, b| a | b)
    }

    /// Pixel-wise `self & !other`.
    pub fn and_not(&self, other: &Mask) -> Mask {
        self.zip(other, |a, b| a & (b ^ 1))
    }

    fn zip(&self, other: &Mask, f: impl Fn(u8, u8) -> u8) -> Mask {
        assert_eq!(
            (self.width, self.height),
            (other.width, other.height),
            "mask sizes differ"
        );
        Mask {
            width: self.width,
            height: self.height,
            data: self
                .data
                .iter()
                .zip(&other.data)
                .map(|(&a, &b)| f(a, b))
                .collect(),
        }
    }

    /// Running-count filter with a `(2 rx + 1) x (2 ry + 1)` window, outside = 0. `erode` keeps a
    /// pixel when the whole window is foreground, otherwise (dilation) when any of it is.
    fn rect_filter(&self, r: Rect, erode: bool) -> Mask {
        let (w, h) = (self.width, self.height);
        // Horizontal pass into counts-then-threshold.
        let mut tmp = Mask::new(w, h);
        let full_x = (2 * r.rx + 1) as u32;
        let mut pre = vec![0u32; w + 1];
        for y in 0..h {
            let row = &self.data[y * w..(y + 1) * w];
            for x in 0..w {
                pre[x + 1] = pre[x] + row[x] as u32;
            }
            let out = &mut tmp.data[y * w..(y + 1) * w];
            for (x, o) in out.iter_mut().enumerate() {
                let c = pre[(x + r.rx + 1).min(w)] - pre[x.saturating_sub(r.rx)];
                *o = if erode { c == full_x } else { c > 0 } as u8;
            }
        }
        if r.ry == 0 {
            return tmp;
        }
        // Vertical pass with a running per-column count.
        let mut out = Mask::new(w, h);
        let full_y = (2 * r.ry + 1) as u32;
        let mut cnt = vec![0u32; w];
        // Window of row y is rows y-ry ..= y+ry; prime with rows 0..ry (the part of row 0's window).
        for yy in 0..r.ry.min(h) {
            for (c, &v) in cnt.iter_mut().zip(&tmp.data[yy * w..(yy + 1) * w]) {
                *c += v as u32;
            }
        }
        for y in 0..h {
            let add = y + r.ry;
            if add < h {
                for (c, &v) in cnt.iter_mut().zip(&tmp.data[add * w..(add + 1) * w]) {
                    *c += v as u32;
                }
            }
            if y > r.ry {
                let sub = y - r.ry - 1;
                for (c, &v) in cnt.iter_mut().zip(&tmp.data[sub * w..(sub + 1) * w]) {
                    *c -= v as u32;
                }
            }
            let o = &mut out.data[y * w..(y + 1) * w];
            for (o, &c) in o.iter_mut().zip(&cnt) {
                *o = if erode { c == full_y } else { c > 0 } as u8;
            }
        }
        out
    }

    pub fn dilate(&self, se: &[Rect]) -> Mask {
        let mut it = se.iter().map(|&r| self.rect_filter(r, false));
        let first = it.next().expect("empty structuring element");
        it.fold(first, |acc, m| acc.or(&m))
    }

    pub fn erode(&self, se: &[Rect]) -> Mask {
        let mut it = se.iter().map(|&r| self.rect_filter(r, true));
        let first = it.next().expect("empty structuring element");
        it.fold(first, |acc, m| acc.and(&m))
    }

    /// Dilation then erosion (scipy `binary_closing`).
    pub fn closing(&self, se: &[Rect]) -> Mask {
        self.dilate(se).erode(se)
    }

    /// Erosion then dilation (scipy `binary_opening`).
    pub fn opening(&self, se: &[Rect]) -> Mask {
        self.erode(se).dilate(se)
    }

    /// scipy `binary_fill_holes`: background not 4-connected to the image border becomes foreground.
    pub fn fill_holes(&self) -> Mask {
        let (w, h) = (self.width, self.height);
        // reached[i] = background connected to the border.
        let mut reached = vec![0u8; w * h];
        let mut stack: Vec<usize> = Vec::new();
        let mut seed = |i: usize, reached: &mut Vec<u8>, stack: &mut Vec<usize>| {
            if self.data[i] == 0 && reached[i] == 0 {
                reached[i] = 1;
                stack.push(i);
            }
        };
        for x in 0..w {
            seed(x, &mut reached, &mut stack);
            if h > 1 {
                seed((h - 1) * w + x, &mut reached, &mut stack);
            }
        }
        for y in 0..h {
            seed(y * w, &mut reached, &mut stack);
            if w > 1 {
                seed(y * w + w - 1, &mut reached, &mut stack);
            }
        }
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            let mut visit = |j: usize| {
                if self.data[j] == 0 && reached[j] == 0 {
                    reached[j] = 1;
                    stack.push(j);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < w {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - w);
            }
            if y + 1 < h {
                visit(i + w);
            }
        }
        Mask {
            width: w,
            height: h,
            data: reached.into_iter().map(|r| r ^ 1).collect(),
        }
    }

    /// 8-connected components: a label per pixel (0 = background, components 1..=n in raster order
    /// of their first pixel) and the size of each (index `label - 1`).
    pub fn components8(&self) -> (Vec<u32>, Vec<usize>) {
        let (w, h) = (self.width, self.height);
        let mut labels = vec![0u32; w * h];
        let mut sizes = Vec::new();
        let mut stack: Vec<usize> = Vec::new();
        for start in 0..w * h {
            if self.data[start] == 0 || labels[start] != 0 {
                continue;
            }
            let label = sizes.len() as u32 + 1;
            labels[start] = label;
            stack.push(start);
            let mut size = 0usize;
            while let Some(i) = stack.pop() {
                size += 1;
                let (x, y) = (i % w, i / w);
                let (xa, xb) = (x.saturating_sub(1), (x + 1).min(w - 1));
                let (ya, yb) = (y.saturating_sub(1), (y + 1).min(h - 1));
                for ny in ya..=yb {
                    for nx in xa..=xb {
                        let j = ny * w + nx;
                        if self.data[j] != 0 && labels[j] == 0 {
                            labels[j] = label;
                            stack.push(j);
                        }
                    }
                }
            }
            sizes.push(size);
        }
        (labels, sizes)
    }

    /// The union of the 8-connected components of at least `min_size` pixels; when there is none,
    /// the largest component if `or_largest` (the first in raster order among equals), else empty.
    pub fn keep_large_components(&self, min_size: usize, or_largest: bool) -> Mask {
        let (labels, sizes) = self.components8();
        let mut keep: Vec<bool> = sizes.iter().map(|&s| s >= min_size).collect();
        if or_largest && !keep.iter().any(|&k| k) {
            let mut best: Option<usize> = None;
            for (i, &s) in sizes.iter().enumerate() {
                if best.is_none_or(|b| s > sizes[b]) {
                    best = Some(i);
                }
            }
            if let Some(b) = best {
                keep[b] = true;
            }
        }
        Mask {
            width: self.width,
            height: self.height,
            data: labels
                .iter()
                .map(|&l| (l != 0 && keep[l as usize - 1]) as u8)
                .collect(),
        }
    }

    /// Number of 4-adjacent pixel edges between foreground and background, the image border
    /// counting as background.
    pub fn perimeter(&self) -> u64 {
        let (w, h) = (self.width, self.height);
        let mut p = 0u64;
        for y in 0..h {
            for x in 0..w {
                if !self.get(x, y) {
                    continue;
                }
                p += (x == 0 || !self.get(x - 1, y)) as u64;
                p += (x + 1 == w || !self.get(x + 1, y)) as u64;
                p += (y == 0 || !self.get(x, y - 1)) as u64;
                p += (y + 1 == h || !self.get(x, y + 1)) as u64;
            }
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Brute-force dilation/erosion by an arbitrary offset set, outside = 0.
    fn brute(m: &Mask, offsets: &[(i64, i64)], erode: bool) -> Mask {
        Mask::from_fn(m.width, m.height, |x, y| {
            let at = |dx: i64, dy: i64| {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                nx >= 0
                    && ny >= 0
                    && (nx as usize) < m.width
                    && (ny as usize) < m.height
                    && m.get(nx as usize, ny as usize)
            };
            if erode {
                offsets.iter().all(|&(dx, dy)| at(dx, dy))
            } else {
                offsets.iter().any(|&(dx, dy)| at(dx, dy))
            }
        })
    }

    fn disk_offsets(r: i64) -> Vec<(i64, i64)> {
        let mut v = Vec::new();
        for dy in -r..=r {
            for dx in -r..=r {
                if dx * dx + dy * dy <= r * r {
                    v.push((dx, dy));
                }
            }
        }
        v
    }

    fn random_mask(w: usize, h: usize, seed: u64, density: u64) -> Mask {
        let mut s = seed | 1;
        Mask::from_fn(w, h, |_, _| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s % 100 < density
        })
    }

    #[test]
    fn disk_of_radius_three_is_three_rectangles() {
        assert_eq!(
            disk_rects(3),
            vec![
                Rect { rx: 3, ry: 0 },
                Rect { rx: 2, ry: 2 },
                Rect { rx: 0, ry: 3 }
            ]
        );
        for r in 0..8 {
            let mut covered = Vec::new();
            for rect in disk_rects(r) {
                for dy in -(rect.ry as i64)..=rect.ry as i64 {
                    for dx in -(rect.rx as i64)..=rect.rx as i64 {
                        if !covered.contains(&(dx, dy)) {
                            covered.push((dx, dy));
                        }
                    }
                }
            }
            covered.sort();
            let mut want = disk_offsets(r as i64);
            want.sort();
            assert_eq!(covered, want, "r = {r}");
        }
    }

    #[test]
    fn fill_holes_fills_enclosed_background_only() {
        // A ring with a 4-connected hole and a notch open to the border.
        let m = Mask::from_fn(7, 7, |x, y| {
            (1..=5).contains(&x) && (1..=5).contains(&y) && !(x == 3 && y == 3) && !(x == 1 && y == 3)
        });
        let f = m.fill_holes();
        assert!(f.get(3, 3), "enclosed pixel filled");
        assert!(!f.get(1, 3), "a notch open to the outside stays background");
        let open = Mask::from_fn(5, 5, |x, y| x >= 1 && !(x == 2 && y == 2) && !(x == 1 && y == 2));
        let f = open.fill_holes();
        assert!(!f.get(2, 2) && !f.get(1, 2), "hole connected to the border stays");
        // Diagonal-only connection to the outside does not count (4-connected background).
        let diag = Mask::from_fn(3, 3, |x, y| !(x == 1 && y == 1) && !(x == 0 && y == 0));
        let f = diag.fill_holes();
        assert!(f.get(1, 1) && !f.get(0, 0));
    }

    #[test]
    fn components_and_perimeter() {
        let m = Mask::from_fn(6, 4, |x, y| (x < 2 && y < 2) || (x == 2 && y == 2) || x == 5);
        let (_, sizes) = m.components8();
        assert_eq!(sizes, vec![5, 4], "diagonal touch joins, column apart");
        assert_eq!(Mask::from_fn(3, 3, |_, _| true).perimeter(), 12);
        assert_eq!(Mask::from_fn(3, 3, |x, y| x == 1 && y == 1).perimeter(), 4);
        let kept = m.keep_large_components(5, true);
        assert_eq!(kept.count(), 5);
        let kept = m.keep_large_components(9, true);
        assert_eq!(kept.count(), 5, "largest when none is big enough");
        assert_eq!(m.keep_large_components(9, false).count(), 0);
    }

    proptest! {
        #[test]
        fn rect_and_disk_filters_match_brute_force(w in 1usize..24, h in 1usize..24, seed in any::<u64>(),
                                                   density in 10u64..90, rx in 0usize..4, ry in 0usize..4) {
            let m = random_mask(w, h, seed, density);
            let rect: Vec<(i64, i64)> = (-(ry as i64)..=ry as i64)
                .flat_map(|dy| (-(rx as i64)..=rx as i64).map(move |dx| (dx, dy)))
                .collect();
            let se = [Rect { rx, ry }];
            prop_assert_eq!(m.dilate(&se), brute(&m, &rect, false));
            prop_assert_eq!(m.erode(&se), brute(&m, &rect, true));
            let disk = disk_rects(3);
            let off = disk_offsets(3);
            prop_assert_eq!(m.dilate(&disk), brute(&m, &off, false));
            prop_assert_eq!(m.erode(&disk), brute(&m, &off, true));
        }

        #[test]
        fn components_partition_the_foreground(w in 1usize..30, h in 1usize..30, seed in any::<u64>(), density in 5u64..70) {
            let m = random_mask(w, h, seed, density);
            let (labels, sizes) = m.components8();
            prop_assert_eq!(sizes.iter().sum::<usize>(), m.count());
            // Neighbouring foreground pixels share a label.
            for y in 0..h {
                for x in 0..w {
                    let l = labels[y * w + x];
                    prop_assert_eq!(l != 0, m.get(x, y));
                    if l == 0 { continue; }
                    for (dx, dy) in [(1i64, 0i64), (0, 1), (1, 1), (-1, 1)] {
                        let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                        if nx >= 0 && (nx as usize) < w && (ny as usize) < h {
                            let j = ny as usize * w + nx as usize;
                            if labels[j] != 0 { prop_assert_eq!(labels[j], l); }
                        }
                    }
                }
            }
            // Filling holes never removes foreground and the result has no enclosed background.
            let f = m.fill_holes();
            prop_assert_eq!(f.and(&m), m.clone());
            prop_assert_eq!(f.fill_holes(), f);
        }
    }
}
