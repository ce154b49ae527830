//! Depth images in millimetres, 0 = no data, and their 16-bit grayscale PNG form (the ecosystem's
//! convention: OpenNI, ROS and most RGB-D datasets store depth this way).

use std::io::{BufWriter, Write};
use std::path::Path;

use crate::error::{Error, Result};

/// A depth image: row-major, `data[y * width + x]`, millimetres, 0 where there is no measurement.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DepthImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u16>,
}

/// How hard the PNG encoder works. `Fast` is what dataset generation uses: depth frames are mostly
/// zero and compress well even at the fastest setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PngSpeed {
    Fast,
    Default,
}

impl DepthImage {
    pub fn new(width: u32, height: u32) -> Self {
        DepthImage {
            width,
            height,
            data: vec![0; width as usize * height as usize],
        }
    }

    pub fn get(&self, x: u32, y: u32) -> u16 {
        self.data[y as usize * self.width as usize + x as usize]
    }

    pub fn valid_count(&self) -> usize {
        self.data.iter().filter(|&&d| d > 0).count()
    }

    /// Encode as a 16-bit grayscale PNG into `out`.
    pub fn encode_png<W: Write>(
        &self,
        out: W,
        speed: PngSpeed,
    ) -> std::result::Result<(), png::EncodingError> {
        let mut enc = png::Encoder::new(out, self.width, self.height);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Sixteen);
        match speed {
            PngSpeed::Fast => {
                enc.set_compression(png::Compression::Fast);
                enc.set_filter(png::FilterType::Up);
            }
            PngSpeed::Default => enc.set_compression(png::Compression::Default),
        }
        let mut w = enc.write_header()?;
        // Big-endian samples (a vectorised byte swap).
        let mut bytes = vec![0u8; self.data.len() * 2];
        for (b, d) in bytes.chunks_exact_mut(2).zip(&self.data) {
            b.copy_from_slice(&d.to_be_bytes());
        }
        w.write_image_data(&bytes)?;
        w.finish()
    }

    pub fn to_png_bytes(&self, speed: PngSpeed) -> Vec<u8> {
        let mut v = Vec::new();
        self.encode_png(&mut v, speed)
            .expect("encoding into memory cannot fail");
        v
    }

    /// Write a PNG file (not atomically; dataset writers rename a temporary file themselves).
    pub fn write_png(&self, path: &Path) -> Result<()> {
        let f = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
        let mut w = BufWriter::new(f);
        self.encode_png(&mut w, PngSpeed::Default)
            .map_err(|e| Error::BadPng {
                path: path.into(),
                reason: e.to_string(),
            })?;
        w.flush().map_err(|e| Error::io(path, e))
    }

    /// Decode a PNG depth image. 16-bit grayscale is read as millimetres; 8-bit grayscale is
    /// refused (it cannot hold millimetres), as are colour images.
    pub fn decode_png(bytes: &[u8], path: &Path) -> Result<DepthImage> {
        let bad = |reason: String| Error::BadPng {
            path: path.into(),
            reason,
        };
        let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
        dec.set_transformations(png::Transformations::IDENTITY);
        let mut reader = dec.read_info().map_err(|e| bad(e.to_string()))?;
        let info = reader.info();
        let (w, h) = (info.width, info.height);
        if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Sixteen
        {
            return Err(bad(format!(
                "found {:?} at {:?} bits; depth must be 16-bit grayscale in millimetres",
                info.color_type, info.bit_depth
            )));
        }
        let mut buf = vec![0u8; reader.output_buffer_size()];
        let frame = reader
            .next_frame(&mut buf)
            .map_err(|e| bad(e.to_string()))?;
        let bytes = &buf[..frame.buffer_size()];
        let data = bytes
            .chunks_exact(2)
            .map(|c| u16::from_be_bytes([c[0], c[1]]))
            .collect::<Vec<_>>();
        if data.len() != w as usize * h as usize {
            return Err(bad("pixel data does not match the image size".into()));
        }
        Ok(DepthImage {
            width: w,
            height: h,
            data,
        })
    }

    pub fn read_png(path: &Path) -> Result<DepthImage> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::decode_png(&bytes, path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn png_round_trip(w in 1u32..40, h in 1u32..40, seed in any::<u64>()) {
            let mut img = DepthImage::new(w, h);
            let mut s = seed;
            for d in img.data.iter_mut() {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                *d = (s >> 48) as u16;
            }
            for speed in [PngSpeed::Fast, PngSpeed::Default] {
                let bytes = img.to_png_bytes(speed);
                let back = DepthImage::decode_png(&bytes, Path::new("mem.png")).unwrap();
                prop_assert_eq!(&back, &img);
            }
        }

        #[test]
        fn corrupt_png_is_an_error_not_a_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
            let _ = DepthImage::decode_png(&bytes, Path::new("junk.png"));
        }
    }

    #[test]
    fn eight_bit_png_is_refused_with_a_reason() {
        let mut v = Vec::new();
        let mut enc = png::Encoder::new(&mut v, 2, 2);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header()
            .unwrap()
            .write_image_data(&[1, 2, 3, 4])
            .unwrap();
        let err = DepthImage::decode_png(&v, Path::new("x.png")).unwrap_err();
        assert!(err.to_string().contains("16-bit"), "{err}");
    }
}
