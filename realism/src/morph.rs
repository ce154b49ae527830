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
        let ry = (dy..=r)
            .take_while(|&d| half_width(d) >= rx)
            .last()
            .unwrap_or(dy);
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
        assert!(
            x0 + w <= self.width && y0 + h <= self.height,
            "crop outside"
        );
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

    /// Dilation (outside = 0) by the union of the rectangles.
    pub fn dilate(&self, se: &[Rect]) -> Mask {
        Bits::from_mask(self).dilate(se).to_mask()
    }

    /// Erosion (outside = 0, as scipy's `border_value = 0`) by the union of the rectangles.
    pub fn erode(&self, se: &[Rect]) -> Mask {
        Bits::from_mask(self).erode(se).to_mask()
    }

    /// Dilation then erosion (scipy `binary_closing`).
    pub fn closing(&self, se: &[Rect]) -> Mask {
        Bits::from_mask(self).dilate(se).erode(se).to_mask()
    }

    /// Erosion then dilation (scipy `binary_opening`).
    pub fn opening(&self, se: &[Rect]) -> Mask {
        Bits::from_mask(self).erode(se).dilate(se).to_mask()
    }

    /// Opening then closing by the same element, in one go.
    pub fn open_close(&self, se: &[Rect]) -> Mask {
        Bits::from_mask(self)
            .erode(se)
            .dilate(se)
            .dilate(se)
            .erode(se)
            .to_mask()
    }

    /// Horizontal runs of pixels equal to `value`, in raster order.
    fn runs(&self, value: u8) -> Vec<Run> {
        let mut runs = Vec::new();
        for y in 0..self.height {
            let row = &self.data[y * self.width..(y + 1) * self.width];
            let mut x = 0;
            while x < row.len() {
                if row[x] != value {
                    x += 1;
                    continue;
                }
                let x0 = x;
                while x < row.len() && row[x] == value {
                    x += 1;
                }
                runs.push(Run { y, x0, x1: x });
            }
        }
        runs
    }

    /// scipy `binary_fill_holes`: background not 4-connected to the image border becomes foreground.
    pub fn fill_holes(&self) -> Mask {
        let (w, h) = (self.width, self.height);
        let runs = self.runs(0);
        let mut uf = label_runs(&runs, false);
        let mut open = vec![false; runs.len()];
        for (i, r) in runs.iter().enumerate() {
            if r.y == 0 || r.y + 1 == h || r.x0 == 0 || r.x1 == w {
                let root = uf.find(i);
                open[root] = true;
            }
        }
        let mut out = self.clone();
        for (i, r) in runs.iter().enumerate() {
            if !open[uf.find(i)] {
                out.data[r.y * w + r.x0..r.y * w + r.x1].fill(1);
            }
        }
        out
    }

    /// 8-connected components as runs: each run's component (0-based, numbered in raster order of
    /// the component's first pixel) and the component sizes.
    fn component_runs(&self) -> (Vec<Run>, Vec<usize>, Vec<usize>) {
        let runs = self.runs(1);
        let mut uf = label_runs(&runs, true);
        let mut id_of_root = vec![usize::MAX; runs.len()];
        let mut comp = Vec::with_capacity(runs.len());
        let mut sizes = Vec::new();
        for (i, r) in runs.iter().enumerate() {
            let root = uf.find(i);
            if id_of_root[root] == usize::MAX {
                id_of_root[root] = sizes.len();
                sizes.push(0);
            }
            let c = id_of_root[root];
            sizes[c] += r.x1 - r.x0;
            comp.push(c);
        }
        (runs, comp, sizes)
    }

    /// Sizes of the 8-connected components, in raster order of their first pixel.
    pub fn component_sizes8(&self) -> Vec<usize> {
        self.component_runs().2
    }

    /// 8-connected components: a label per pixel (0 = background, components 1..=n in raster order
    /// of their first pixel) and the size of each (index `label - 1`).
    pub fn components8(&self) -> (Vec<u32>, Vec<usize>) {
        let (runs, comp, sizes) = self.component_runs();
        let mut labels = vec![0u32; self.width * self.height];
        for (r, &c) in runs.iter().zip(&comp) {
            let row = r.y * self.width;
            labels[row + r.x0..row + r.x1].fill(c as u32 + 1);
        }
        (labels, sizes)
    }

    /// The union of the 8-connected components of at least `min_size` pixels; when there is none,
    /// the largest component if `or_largest` (the first in raster order among equals), else empty.
    pub fn keep_large_components(&self, min_size: usize, or_largest: bool) -> Mask {
        let (runs, comp, sizes) = self.component_runs();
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
        let mut out = Mask::new(self.width, self.height);
        for (r, &c) in runs.iter().zip(&comp) {
            if keep[c] {
                let row = r.y * self.width;
                out.data[row + r.x0..row + r.x1].fill(1);
            }
        }
        out
    }

    /// Number of 4-adjacent pixel edges between foreground and background, the image border
    /// counting as background.
    pub fn perimeter(&self) -> u64 {
        let (w, h) = (self.width, self.height);
        let mut p = 0u64;
        let row = |y: usize| &self.data[y * w..(y + 1) * w];
        for y in 0..h {
            let r = row(y);
            // Left/right edges: transitions along the row, the borders counting as background.
            let inner: u64 = r.windows(2).map(|p| (p[0] != p[1]) as u64).sum();
            p += inner + r.first().map_or(0, |&v| v as u64) + r.last().map_or(0, |&v| v as u64);
            // Top edges: against the row above (or the border).
            p += if y == 0 {
                r.iter().map(|&v| v as u64).sum::<u64>()
            } else {
                r.iter()
                    .zip(row(y - 1))
                    .map(|(&a, &b)| (a != b) as u64)
                    .sum()
            };
        }
        if h > 0 {
            p += row(h - 1).iter().map(|&v| v as u64).sum::<u64>();
        }
        p
    }
}

/// A horizontal run `x0..x1` of row `y`.
#[derive(Debug, Clone, Copy)]
struct Run {
    y: usize,
    x0: usize,
    x1: usize,
}

struct UnionFind(Vec<usize>);

impl UnionFind {
    fn find(&mut self, mut i: usize) -> usize {
        while self.0[i] != i {
            self.0[i] = self.0[self.0[i]];
            i = self.0[i];
        }
        i
    }
    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            // The smaller index stays root: roots are then the first run of their component.
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            self.0[hi] = lo;
        }
    }
}

/// Union-find over raster-ordered runs joining runs of neighbouring rows that touch
/// (sharing a column, or also diagonally when `conn8`).
fn label_runs(runs: &[Run], conn8: bool) -> UnionFind {
    let mut uf = UnionFind((0..runs.len()).collect());
    let e = conn8 as usize;
    let mut prev = 0..0; // runs of the previous row
    let mut i = 0;
    while i < runs.len() {
        let y = runs[i].y;
        let start = i;
        while i < runs.len() && runs[i].y == y {
            i += 1;
        }
        let cur = start..i;
        if prev.end > prev.start && runs[prev.start].y + 1 == y {
            let (mut a, mut b) = (prev.start, cur.start);
            while a < prev.end && b < cur.end {
                let (ra, rb) = (runs[a], runs[b]);
                if ra.x0 < rb.x1 + e && rb.x0 < ra.x1 + e {
                    uf.union(a, b);
                }
                if ra.x1 < rb.x1 {
                    a += 1;
                } else {
                    b += 1;
                }
            }
        }
        prev = cur;
    }
    uf
}

/// Pack up to 64 bytes (each 0 or 1) into a word, byte `i` to bit `i`.
#[inline]
fn pack64(bytes: &[u8]) -> u64 {
    let mut word = 0u64;
    let mut chunks = bytes.chunks_exact(8);
    for (k, c) in chunks.by_ref().enumerate() {
        let x = u64::from_le_bytes(c.try_into().expect("8 bytes")) & 0x0101_0101_0101_0101;
        // Multiplying gathers the low bit of byte j into bit 56 + j.
        word |= (x.wrapping_mul(0x0102_0408_1020_4080) >> 56) << (8 * k);
    }
    let base = bytes.len() - chunks.remainder().len();
    for (b, &v) in chunks.remainder().iter().enumerate() {
        word |= ((v & 1) as u64) << (base + b);
    }
    word
}

/// Unpack the low `out.len()` bits of `word` into bytes 0/1.
#[inline]
fn unpack64(word: u64, out: &mut [u8]) {
    let n = out.len();
    let mut chunks = out.chunks_exact_mut(8);
    for (k, c) in chunks.by_ref().enumerate() {
        let byte = ((word >> (8 * k)) as u8).reverse_bits() as u64;
        // Spreads bit 7 - j of the reversed byte to the top bit of byte j.
        let spread = (byte.wrapping_mul(0x8040_2010_0804_0201) & 0x8080_8080_8080_8080) >> 7;
        c.copy_from_slice(&spread.to_le_bytes());
    }
    let rem = chunks.into_remainder();
    let base = n - rem.len();
    for (b, v) in rem.iter_mut().enumerate() {
        *v = ((word >> (base + b)) & 1) as u8;
    }
}

/// A bit-packed mask (64 pixels a word, bits past the width kept 0) for fast morphology.
struct Bits {
    w: usize,
    h: usize,
    wpr: usize,
    d: Vec<u64>,
}

impl Bits {
    fn from_mask(m: &Mask) -> Bits {
        let wpr = m.width.div_ceil(64);
        let mut d = vec![0u64; wpr * m.height];
        for y in 0..m.height {
            let row = &m.data[y * m.width..(y + 1) * m.width];
            for (i, chunk) in row.chunks(64).enumerate() {
                d[y * wpr + i] = pack64(chunk);
            }
        }
        Bits {
            w: m.width,
            h: m.height,
            wpr,
            d,
        }
    }

    fn to_mask(&self) -> Mask {
        let mut m = Mask::new(self.w, self.h);
        for y in 0..self.h {
            let row = &mut m.data[y * self.w..(y + 1) * self.w];
            for (i, chunk) in row.chunks_mut(64).enumerate() {
                unpack64(self.d[y * self.wpr + i], chunk);
            }
        }
        m
    }

    fn clear_pad(&mut self) {
        let rem = self.w % 64;
        if rem == 0 || self.wpr == 0 {
            return;
        }
        let keep = (1u64 << rem) - 1;
        for y in 0..self.h {
            self.d[y * self.wpr + self.wpr - 1] &= keep;
        }
    }

    /// Word `i` of `row` shifted so that output bit x is input bit x + s (0 outside).
    #[inline]
    fn shifted(row: &[u64], i: usize, s: isize) -> u64 {
        match s {
            0 => row[i],
            s if s > 0 => {
                let s = s as u32;
                let hi = if i + 1 < row.len() {
                    row[i + 1] << (64 - s)
                } else {
                    0
                };
                (row[i] >> s) | hi
            }
            s => {
                let t = (-s) as u32;
                let lo = if i > 0 { row[i - 1] >> (64 - t) } else { 0 };
                (row[i] << t) | lo
            }
        }
    }

    fn rect(&self, r: Rect, erode: bool) -> Bits {
        assert!(r.rx < 64, "rectangle too wide");
        let (wpr, h) = (self.wpr, self.h);
        let rx = r.rx as isize;
        let mut tmp = vec![0u64; wpr * h];
        for y in 0..h {
            let row = &self.d[y * wpr..(y + 1) * wpr];
            for i in 0..wpr {
                let mut acc = if erode { u64::MAX } else { 0 };
                for s in -rx..=rx {
                    let v = Self::shifted(row, i, s);
                    acc = if erode { acc & v } else { acc | v };
                }
                tmp[y * wpr + i] = acc;
            }
        }
        let mut out = vec![0u64; wpr * h];
        for y in 0..h {
            let (ya, yb) = (y as isize - r.ry as isize, y + r.ry);
            if erode && (ya < 0 || yb >= h) {
                continue; // the window leaves the image: all 0
            }
            let (ya, yb) = (ya.max(0) as usize, yb.min(h - 1));
            let o = &mut out[y * wpr..(y + 1) * wpr];
            o.copy_from_slice(&tmp[ya * wpr..(ya + 1) * wpr]);
            for yy in ya + 1..=yb {
                for (o, &v) in o.iter_mut().zip(&tmp[yy * wpr..(yy + 1) * wpr]) {
                    *o = if erode { *o & v } else { *o | v };
                }
            }
        }
        let mut b = Bits {
            w: self.w,
            h,
            wpr,
            d: out,
        };
        b.clear_pad();
        b
    }

    fn combine(&self, se: &[Rect], erode: bool) -> Bits {
        let mut it = se.iter().map(|&r| self.rect(r, erode));
        let mut acc = it.next().expect("empty structuring element");
        for b in it {
            for (a, v) in acc.d.iter_mut().zip(&b.d) {
                *a = if erode { *a & v } else { *a | v };
            }
        }
        acc
    }

    fn dilate(&self, se: &[Rect]) -> Bits {
        self.combine(se, false)
    }

    fn erode(&self, se: &[Rect]) -> Bits {
        self.combine(se, true)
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
    fn pack_and_unpack_round_trip() {
        for len in [0usize, 1, 7, 8, 9, 33, 63, 64] {
            for seed in 1..20u64 {
                let m = random_mask(len, 1, seed * 7919, 50);
                let word = pack64(&m.data);
                for (i, &v) in m.data.iter().enumerate() {
                    assert_eq!((word >> i) & 1, v as u64);
                }
                if len < 64 {
                    assert_eq!(word >> len, 0, "no bits past len");
                }
                let mut back = vec![9u8; len];
                unpack64(word, &mut back);
                assert_eq!(back, m.data);
            }
        }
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
            (1..=5).contains(&x)
                && (1..=5).contains(&y)
                && !(x == 3 && y == 3)
                && !(x == 1 && y == 3)
        });
        let f = m.fill_holes();
        assert!(f.get(3, 3), "enclosed pixel filled");
        assert!(!f.get(1, 3), "a notch open to the outside stays background");
        let open = Mask::from_fn(5, 5, |x, y| {
            x >= 1 && !(x == 2 && y == 2) && !(x == 1 && y == 2)
        });
        let f = open.fill_holes();
        assert!(
            !f.get(2, 2) && !f.get(1, 2),
            "hole connected to the border stays"
        );
        // Diagonal-only connection to the outside does not count (4-connected background).
        let diag = Mask::from_fn(3, 3, |x, y| (x, y) != (1, 1) && (x, y) != (0, 0));
        let f = diag.fill_holes();
        assert!(f.get(1, 1) && !f.get(0, 0));
    }

    #[test]
    fn components_and_perimeter() {
        let m = Mask::from_fn(6, 4, |x, y| {
            (x < 2 && y < 2) || (x == 2 && y == 2) || x == 5
        });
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
