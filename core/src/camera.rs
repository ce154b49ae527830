//! Pinhole depth-camera intrinsics.
//!
//! The camera frame is the depth camera's own: x to the image right, y down, z away from the camera,
//! millimetres. Depth images hold z (planar depth), not range, exactly as a Kinect does.

use std::fmt;
use std::str::FromStr;

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

use crate::error::Error;

/// Pinhole intrinsics of a depth camera, in pixels, with the image size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
}

impl Intrinsics {
    /// Kinect v1 at 640x480 as in Biwi's `depth.cal` (OpenNI's nominal values, not a per-device
    /// calibration: f = ZPD / ZPPS / 2 = 575.816 px).
    pub const KINECT_V1: Intrinsics = Intrinsics {
        fx: 575.816,
        fy: 575.816,
        cx: 320.0,
        cy: 240.0,
        width: 640,
        height: 480,
    };
    /// ICT-3DHP's depth registered to the colour camera, with the intrinsics its evaluation
    /// scripts (OpenFace / CLM) use.
    pub const ICT3DHP: Intrinsics = Intrinsics {
        fx: 535.0,
        fy: 536.0,
        cx: 327.0,
        cy: 241.0,
        width: 640,
        height: 480,
    };
    /// Kinect v2 (time of flight) at its native 512x424, nominal factory-like values.
    pub const KINECT_V2: Intrinsics = Intrinsics {
        fx: 365.5,
        fy: 365.5,
        cx: 256.0,
        cy: 212.0,
        width: 512,
        height: 424,
    };

    /// Pixel coordinates of a camera-frame point (mm). `None` behind the camera.
    pub fn project(&self, p: DVec3) -> Option<DVec2> {
        (p.z > 0.0)
            .then(|| DVec2::new(self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// Camera-frame point (mm) seen at pixel `(u, v)` with planar depth `z` (mm).
    pub fn backproject(&self, u: f64, v: f64, z: f64) -> DVec3 {
        DVec3::new((u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z)
    }

    /// Same intrinsics for an image scaled by `s` in both directions (pixel centres kept aligned).
    pub fn scaled(&self, s: f64) -> Intrinsics {
        let w = (self.width as f64 * s).round().max(1.0) as u32;
        let h = (self.height as f64 * s).round().max(1.0) as u32;
        let (sx, sy) = (w as f64 / self.width as f64, h as f64 / self.height as f64);
        Intrinsics {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
            width: w,
            height: h,
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        let finite = [self.fx, self.fy, self.cx, self.cy]
            .iter()
            .all(|v| v.is_finite());
        if !finite || self.fx <= 0.0 || self.fy <= 0.0 {
            return Err("focal lengths must be finite and positive".into());
        }
        if self.width == 0 || self.height == 0 || self.width > 8192 || self.height > 8192 {
            return Err(format!(
                "image size {}x{} must be between 1 and 8192",
                self.width, self.height
            ));
        }
        Ok(())
    }
}

/// A named camera, as given on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CameraPreset {
    /// Kinect v1, Biwi `depth.cal`: 640x480, fx = fy = 575.816, c = (320, 240).
    KinectV1,
    /// ICT-3DHP registered camera: 640x480, fx 535, fy 536, c = (327, 241).
    Ict3dhp,
    /// Kinect v2: 512x424, fx = fy = 365.5, c = (256, 212).
    KinectV2,
    /// Anything else: `custom:fx,fy,cx,cy,width,height`.
    Custom(Intrinsics),
}

impl CameraPreset {
    pub fn intrinsics(&self) -> Intrinsics {
        match self {
            CameraPreset::KinectV1 => Intrinsics::KINECT_V1,
            CameraPreset::Ict3dhp => Intrinsics::ICT3DHP,
            CameraPreset::KinectV2 => Intrinsics::KINECT_V2,
            CameraPreset::Custom(k) => *k,
        }
    }
}

impl fmt::Display for CameraPreset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CameraPreset::KinectV1 => write!(f, "kinect-v1"),
            CameraPreset::Ict3dhp => write!(f, "ict3dhp"),
            CameraPreset::KinectV2 => write!(f, "kinect-v2"),
            CameraPreset::Custom(k) => write!(
                f,
                "custom:{},{},{},{},{},{}",
                k.fx, k.fy, k.cx, k.cy, k.width, k.height
            ),
        }
    }
}

impl FromStr for CameraPreset {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = |why: &str| Error::BadCamera(s.to_string(), why.to_string());
        match s {
            "kinect-v1" | "kinect" | "biwi" => Ok(CameraPreset::KinectV1),
            "ict3dhp" | "ict-3dhp" => Ok(CameraPreset::Ict3dhp),
            "kinect-v2" => Ok(CameraPreset::KinectV2),
            _ => {
                let Some(rest) = s.strip_prefix("custom:") else {
                    return Err(bad(
                        "expected kinect-v1, ict3dhp, kinect-v2 or custom:fx,fy,cx,cy,width,height",
                    ));
                };
                let parts: Vec<&str> = rest.split(',').map(str::trim).collect();
                if parts.len() != 6 {
                    return Err(bad("custom needs six numbers: fx,fy,cx,cy,width,height"));
                }
                let num = |i: usize| {
                    parts[i]
                        .parse::<f64>()
                        .map_err(|_| bad(&format!("`{}` is not a number", parts[i])))
                };
                let int = |i: usize| {
                    parts[i]
                        .parse::<u32>()
                        .map_err(|_| bad(&format!("`{}` is not a whole pixel count", parts[i])))
                };
                let k = Intrinsics {
                    fx: num(0)?,
                    fy: num(1)?,
                    cx: num(2)?,
                    cy: num(3)?,
                    width: int(4)?,
                    height: int(5)?,
                };
                k.validate().map_err(|e| bad(&e))?;
                Ok(CameraPreset::Custom(k))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_parse_and_print_back() {
        for s in [
            "kinect-v1",
            "ict3dhp",
            "kinect-v2",
            "custom:500,501,320.5,240,640,480",
        ] {
            let p: CameraPreset = s.parse().unwrap();
            assert_eq!(p.to_string(), s);
        }
        assert!("custom:1,2,3".parse::<CameraPreset>().is_err());
        assert!("custom:-1,2,3,4,5,6".parse::<CameraPreset>().is_err());
        assert!("webcam".parse::<CameraPreset>().is_err());
    }

    #[test]
    fn biwi_pose_txt_centre_projects_as_documented() {
        // datasets.md 1.5: seq 12 frame 00003 centre projects to (347.558, 220.505).
        let uv = Intrinsics::KINECT_V1
            .project(DVec3::new(43.4019, -30.7038, 906.864))
            .unwrap();
        assert!(
            (uv.x - 347.558).abs() < 1e-3 && (uv.y - 220.505).abs() < 1e-3,
            "{uv}"
        );
    }

    #[test]
    fn backprojection_inverts_projection() {
        let k = Intrinsics::ICT3DHP;
        let p = DVec3::new(-120.0, 45.5, 1234.0);
        let uv = k.project(p).unwrap();
        assert!((k.backproject(uv.x, uv.y, p.z) - p).length() < 1e-9);
    }
}
