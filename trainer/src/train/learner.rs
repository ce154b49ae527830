//! What takes the training steps (`Learner`): burn's autodiff and optimiser, or the fast CPU
//! engine, behind one interface, with the batch both see alike: the augmented inputs, the
//! mirrored pairs and their targets in the loss space. Validation and checkpoints go through it
//! too, so the loop in [`super`] does not know which engine runs.

use std::path::Path;

use anyhow::{Context, Result};
use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::config::{LossReduction, TrainConfig};
use crate::data::{self, AugmentConfig, CropStore};
use crate::engine::{Example, Head, Optim, OptimState, Optimizer, Params, Trainee};
use crate::frames::{batch_tensor, mirror_mean, predict_frames, predict_frames_fast, unmirror};
use crate::model::{HeadPoseNet, HeadPoseNetConfig};
use crate::preprocess::{INPUT_SIZE, mirror_input};
use crate::run::{LAST, LAST_OPTIM, LAST_SECOND_MOMENT, LAST_VELOCITY, save_module};

/// Augmented network inputs of frames `idx` (`idx.len() x 64 x 64`), each frame's augmentation
/// seeded by `seed` and its place in the batch.
fn augmented(store: &CropStore, idx: &[usize], aug: &AugmentConfig, seed: u64) -> Vec<f32> {
    idx.par_iter()
        .enumerate()
        .flat_map_iter(|(k, &i)| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (k as u64).wrapping_mul(0x9E37_79B9));
            data::augment(&store.crop(i), aug, &mut rng)
        })
        .collect()
}

/// Training targets of frames `idx`: the pose as the crop sees it
/// ([`CropStore::view_angles`]), mirrored where `mirror` says ([`mirror_flags`]), in the loss
/// space ([`TrainConfig::loss_target`]).
fn target_rows(
    store: &CropStore,
    idx: &[usize],
    mirror: &[bool],
    cfg: &TrainConfig,
) -> Vec<[f32; 3]> {
    idx.iter()
        .zip(mirror)
        .map(|(&i, &m)| {
            let v = store.view_angles(i);
            cfg.loss_target(if m { unmirror(v) } else { v })
        })
        .collect()
}

/// Which places of a batch are flipped left-right ([`TrainConfig::mirror_prob`]), drawn from
/// the batch's seed. A Siamese pair is flipped as one, so its angle differences keep the
/// sizes the pair sampler chose them for.
fn mirror_flags(n: usize, prob: Option<f64>, seed: u64) -> Vec<bool> {
    match prob {
        Some(p) if p > 0.0 => {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x4D49_5252_4F52);
            (0..n).map(|_| rng.random_bool(p)).collect()
        }
        _ => vec![false; n],
    }
}

/// `inputs` (64x64 each) flipped left-right where `mirror` says.
fn mirror_rows(mut inputs: Vec<f32>, mirror: &[bool]) -> Vec<f32> {
    let px = INPUT_SIZE * INPUT_SIZE;
    for (x, _) in inputs.chunks_exact_mut(px).zip(mirror).filter(|(_, m)| **m) {
        let flipped = mirror_input(x, INPUT_SIZE);
        x.copy_from_slice(&flipped);
    }
    inputs
}

/// What takes the training steps: burn's autodiff and optimiser, or the fast CPU engine.
pub(super) enum Learner {
    Burn {
        net: HeadPoseNet,
        optim: burn::optim::ModuleOptimizer,
        /// The autodiff device the network trains on, and the plain one it validates on.
        ad: Device,
        device: Device,
    },
    Fast {
        t: Trainee,
        optim: Optim,
        state: OptimState,
        /// A network of the run's architecture to write the parameters into for saving.
        template: HeadPoseNet,
    },
}

impl Learner {
    /// One step on anchors `a` (and partners `p` in Siamese mode). `check` sees the batch's
    /// summed loss before the parameters change and can stop the step (a diverged loss).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn step(
        &mut self,
        cfg: &TrainConfig,
        store: &CropStore,
        a: &[usize],
        p: Option<&[usize]>,
        seed: u64,
        lr: f64,
        mut check: impl FnMut(f64) -> Result<()>,
    ) -> Result<()> {
        let n = a.len();
        let flip = mirror_flags(n, cfg.mirror_prob, seed);
        let x1 = mirror_rows(augmented(store, a, &cfg.augment, seed), &flip);
        let x2 =
            p.map(|p| mirror_rows(augmented(store, p, &cfg.augment, seed ^ 0xABCD_EF01), &flip));
        let t1 = target_rows(store, a, &flip, cfg);
        let t2 = p.map(|p| target_rows(store, p, &flip, cfg));
        let loss_scale = match cfg.loss_reduction {
            LossReduction::Sum => 1.0,
            LossReduction::Mean => 1.0 / n as f32,
        };
        match self {
            Learner::Fast {
                t, optim, state, ..
            } => {
                let px = INPUT_SIZE * INPUT_SIZE;
                let e1: Vec<Example<'_>> = x1.chunks_exact(px).zip(t1.iter().copied()).collect();
                let e2: Option<Vec<Example<'_>>> = match (&x2, &t2) {
                    (Some(x), Some(y)) => Some(x.chunks_exact(px).zip(y.iter().copied()).collect()),
                    _ => None,
                };
                let head = |y: [f32; 3]| cfg.loss_space(y);
                let head: Option<&Head<'_>> = cfg.loss_has_head().then_some(&head);
                let (g, loss) =
                    t.gradients_through(&e1, e2.as_deref(), loss_scale, head, cfg.penalty());
                check(loss.total)?;
                t.step(optim, lr as f32, g, state);
                Ok(())
            }
            Learner::Burn { net, optim, ad, .. } => {
                let device = &*ad;
                let tensor = |t: &[[f32; 3]]| {
                    Tensor::<2>::from_data(
                        TensorData::new(t.iter().flatten().copied().collect(), [t.len(), 3]),
                        device,
                    )
                };
                let (tt1, tt2) = (tensor(&t1), t2.as_deref().map(tensor));
                let y1 = net.forward(batch_tensor(x1, n, device));
                let d1 = y1.clone() - tt1.clone();
                let mut loss = (d1.clone() * d1).sum();
                if let (Some(x2), Some(tt2)) = (x2, tt2) {
                    let y2 = net.forward(batch_tensor(x2, n, device));
                    let d2 = y2.clone() - tt2.clone();
                    let ds = (y1 - y2) - (tt1 - tt2);
                    loss = loss + (d2.clone() * d2).sum() + (ds.clone() * ds).sum();
                }
                let lv: f32 = loss.clone().into_scalar::<f32>();
                check(lv as f64)?;
                let loss = loss.mul_scalar(loss_scale);
                let grads = GradientsParams::from_grads(loss.backward(), &*net);
                let old = std::mem::replace(net, net.clone());
                *net = optim.step(lr, old, grads);
                Ok(())
            }
        }
    }

    /// Validation predictions (degrees, the camera's axes) of frames `idx`; with
    /// `mirror_average`, each the mean of the plain and the mirrored one
    /// ([`mirror_mean`]).
    pub(super) fn predict(
        &self,
        cfg: &HeadPoseNetConfig,
        store: &CropStore,
        idx: &[usize],
        mirror_average: bool,
    ) -> Result<Vec<[f64; 3]>> {
        let view = |mirror: bool| -> Result<Vec<[f64; 3]>> {
            Ok(match self {
                Learner::Fast { t, .. } => {
                    predict_frames_fast(t.engine(), cfg, store, idx, mirror, None)
                }
                Learner::Burn { net, device, .. } => {
                    predict_frames(&net.valid(), cfg, store, idx, mirror, device, None)?
                }
            })
        };
        let mut pred = view(false)?;
        if mirror_average {
            for (p, m) in pred.iter_mut().zip(view(true)?) {
                *p = mirror_mean(*p, m);
            }
        }
        Ok(store.to_camera(idx, pred))
    }

    /// The weights as a burn network (for saving).
    pub(super) fn weights(&self) -> HeadPoseNet {
        match self {
            Learner::Fast { t, template, .. } => t.params.to_burn(template.clone()),
            Learner::Burn { net, .. } => net.valid(),
        }
    }

    /// Optimiser state into the run folder (beside last.bpk).
    pub(super) fn save_state(&self, out: &Path) -> Result<()> {
        match self {
            Learner::Fast {
                state, template, ..
            } => {
                let moments = [
                    (&state.first, LAST_VELOCITY),
                    (&state.second, LAST_SECOND_MOMENT),
                ];
                for (m, file) in moments {
                    if let Some(m) = m {
                        save_module(m.to_burn(template.clone()), &out.join(file))?;
                    }
                }
                Ok(())
            }
            Learner::Burn { optim, .. } => {
                let tmp = out.join("last-optim.bpk.tmp");
                optim
                    .save(&tmp)
                    .map_err(|e| anyhow::anyhow!("{e}"))
                    .with_context(|| format!("saving optimiser state {}", tmp.display()))?;
                std::fs::rename(&tmp, out.join(LAST_OPTIM))?;
                Ok(())
            }
        }
    }

    /// Resume: the last epoch's weights and optimiser state, after `steps` steps.
    pub(super) fn load_last(
        self,
        out: &Path,
        model: &HeadPoseNetConfig,
        steps: u64,
    ) -> Result<Self> {
        let load = |net: HeadPoseNet, f: &str| -> Result<HeadPoseNet> {
            net.try_load_file(out.join(f))
                .map_err(|e| anyhow::anyhow!("{e}"))
                .with_context(|| format!("resuming from {}", out.join(f).display()))
        };
        Ok(match self {
            Learner::Burn {
                net,
                optim,
                ad,
                device,
            } => Learner::Burn {
                net: load(net, LAST)?,
                optim: optim
                    .load(out.join(LAST_OPTIM))
                    .map_err(|e| anyhow::anyhow!("{e}"))
                    .with_context(|| format!("resuming from {}", out.join(LAST_OPTIM).display()))?,
                ad,
                device,
            },
            Learner::Fast {
                optim, template, ..
            } => {
                let params = Params::from_burn(&load(template.clone(), LAST)?, model)?;
                // At least one step was taken, so the moments must be there: starting them
                // again from zero would silently change the run.
                let moment = |f: &str| -> Result<Option<Params>> {
                    Ok(Some(Params::from_burn(&load(template.clone(), f)?, model)?))
                };
                let state = OptimState {
                    first: moment(LAST_VELOCITY)?,
                    second: match optim.kind {
                        Optimizer::Adam => moment(LAST_SECOND_MOMENT)?,
                        Optimizer::Sgd => None,
                    },
                    steps,
                };
                Learner::Fast {
                    t: Trainee::new(params)?,
                    optim,
                    state,
                    template,
                }
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::FrameMeta;

    #[test]
    fn mirror_flags_follow_the_probability_and_the_seed() {
        assert!(mirror_flags(64, None, 1).iter().all(|m| !m));
        assert!(mirror_flags(64, Some(0.0), 1).iter().all(|m| !m));
        assert!(mirror_flags(64, Some(1.0), 1).iter().all(|&m| m));
        let a = mirror_flags(10_000, Some(0.5), 7);
        assert_eq!(
            a,
            mirror_flags(10_000, Some(0.5), 7),
            "the same seed, the same flips"
        );
        assert_ne!(
            a,
            mirror_flags(10_000, Some(0.5), 8),
            "another batch, other flips"
        );
        let share = a.iter().filter(|&&m| m).count() as f64 / a.len() as f64;
        assert!((0.47..0.53).contains(&share), "{share}");
        let quarter = mirror_flags(10_000, Some(0.25), 7);
        let share = quarter.iter().filter(|&&m| m).count() as f64 / 1e4;
        assert!((0.22..0.28).contains(&share), "{share}");
    }

    #[test]
    fn a_flipped_input_gets_the_mirrored_label_and_the_others_stay() {
        let px = INPUT_SIZE * INPUT_SIZE;
        let angles = [[10.0, 40.0, -20.0], [-5.0, -60.0, 30.0], [25.0, 5.0, 45.0]];
        let store = CropStore {
            meta: angles
                .iter()
                .enumerate()
                .map(|(k, a)| FrameMeta {
                    dataset: 0,
                    id: k as u64,
                    identity: k as u32,
                    angles: *a,
                    center_offset_mm: 0.0,
                    ray: [0.0, 0.0],
                })
                .collect(),
            ..CropStore::default()
        };
        let idx = [0, 1, 2];
        let flip = [true, false, true];
        let cfg = TrainConfig::new();
        let t = target_rows(&store, &idx, &flip, &cfg);
        for (k, row) in t.iter().enumerate() {
            let a = store.view_angles(k);
            let want = if flip[k] { [a[0], -a[1], -a[2]] } else { a };
            assert_eq!(*row, cfg.loss_target(want), "frame {k}");
        }
        // Inputs: a left-right gradient per row, so a flip is visible everywhere.
        let x: Vec<f32> = (0..3 * px)
            .map(|i| ((i % INPUT_SIZE) as f32) + 100.0 * (i / px) as f32)
            .collect();
        let y = mirror_rows(x.clone(), &flip);
        for k in 0..3 {
            let (xk, yk) = (&x[k * px..(k + 1) * px], &y[k * px..(k + 1) * px]);
            if flip[k] {
                assert_eq!(
                    yk,
                    crate::preprocess::mirror_input(xk, INPUT_SIZE).as_slice()
                );
                assert_ne!(yk, xk);
            } else {
                assert_eq!(yk, xk);
            }
        }
        assert_eq!(
            mirror_rows(y, &flip),
            x,
            "flipping twice gives the inputs back"
        );
    }
}
