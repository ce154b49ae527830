//! Scene (WIP)
#[cfg(test)]
mod tests {
    use crate::default_head;
    use crate::ict::IctModel;
    use std::path::PathBuf;

    fn stats(name: &str, p: &[glam::Vec3], tris: &[[u32; 3]], mats: &[crate::mesh::Material]) {
        let (mut lo, mut hi) = (glam::Vec3::splat(1e9), glam::Vec3::splat(-1e9));
        for v in p {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        println!(
            "{name}: {} verts {} tris bounds {lo} {hi}",
            p.len(),
            tris.len()
        );
        for y in (60..=260).step_by(20) {
            let band: Vec<_> = p.iter().filter(|v| (v.y - y as f32).abs() < 5.0).collect();
            if band.is_empty() {
                continue;
            }
            let n = band.len() as f32;
            let c = band.iter().fold(glam::Vec3::ZERO, |a, v| a + **v) / n;
            let (mut x0, mut x1, mut z0, mut z1) = (1e9f32, -1e9f32, 1e9f32, -1e9f32);
            for v in &band {
                x0 = x0.min(v.x);
                x1 = x1.max(v.x);
                z0 = z0.min(v.z);
                z1 = z1.max(v.z);
            }
            println!("  y={y}: n={} c={c} x {x0}..{x1} z {z0}..{z1}", band.len());
        }
        // boundary edges
        let mut e = std::collections::HashMap::new();
        for t in tris {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *e.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        let bnd: Vec<_> = e
            .iter()
            .filter(|(_, c)| **c == 1)
            .map(|(k, _)| *k)
            .collect();
        let ys: Vec<f32> = bnd.iter().map(|(a, _)| p[*a as usize].y).collect();
        let maxy = ys.iter().cloned().fold(-1e9, f32::max);
        println!(
            "  boundary edges {} ; with y>150: {} maxy {maxy}",
            bnd.len(),
            ys.iter().filter(|y| **y > 150.0).count()
        );
        let mut m = std::collections::HashMap::new();
        for x in mats {
            *m.entry(*x as u8).or_insert(0) += 1;
        }
        println!("  materials {m:?}");
        // face landmarks: min z
        let nose = p.iter().min_by(|a, b| a.z.total_cmp(&b.z)).unwrap();
        println!("  nose {nose}");
        // hair material region
        let hv: Vec<_> = tris
            .iter()
            .zip(mats)
            .filter(|(_, m)| **m == crate::mesh::Material::Hair)
            .map(|(t, _)| p[t[0] as usize])
            .collect();
        if !hv.is_empty() {
            let (mut lo, mut hi) = (glam::Vec3::splat(1e9), glam::Vec3::splat(-1e9));
            for v in &hv {
                lo = lo.min(*v);
                hi = hi.max(*v);
            }
            println!("  hair bounds {lo} {hi}");
        }
    }

    #[test]
    #[ignore]
    fn explore_biwi() {
        let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/biwi/fanelli_demo");
        let k = headpose_core::Intrinsics::KINECT_V1;
        for f in [100, 200, 300] {
            let img = headpose_realdata::biwi::read_depth_bin(d.join(format!("frame_{f:05}_depth.bin"))).unwrap();
            let (c, e) = headpose_realdata::biwi::read_pose_bin(d.join(format!("frame_{f:05}_pose.bin"))).unwrap();
            let uv = k.project(c).unwrap();
            println!("frame {f}: c {c} e {e:?} uv {uv}");
            let (u, v) = (uv.x as i64, uv.y as i64);
            for dv in (-120..240).step_by(10) {
                let y = v + dv;
                if y < 0 || y >= 480 { continue; }
                let mut row = String::new();
                for du in (-200..=200).step_by(20) {
                    let x = u + du;
                    let z = if (0..640).contains(&x) { img.get(x as u32, y as u32) } else { 0 };
                    row += &format!("{:5}", z);
                }
                let mm = dv as f64 * c.z / k.fy;
                println!("  {dv:4} ({mm:5.0}mm) {row}");
            }
        }
    }

    #[test]
    #[ignore]
    fn explore() {
        let m = default_head::build(0);
        stats("default", &m.positions, &m.triangles, &m.materials);
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/meshes/ict-facekit");
        let ict = IctModel::load(&dir).unwrap();
        let n = &ict.neutral;
        stats("ict", &n.positions, &n.triangles, &n.materials);
    }
}
