//! Inputs of one MP update and the per-Gaussian MP state (structure of arrays).
//!
//! The input types are deliberately plain so that tracking (features, reprojection errors),
//! the semantic thread (instance prior) and the rasteriser (projected means, visibility) can
//! fill them without depending on this module's internals.

use crate::error::{CoreError, CoreResult};

/// A tracked feature of the current keyframe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureObservation {
    /// Keypoint position in level-0 pixels (pixel centres at integer coordinates).
    pub uv: [f32; 2],
    /// Pyramid level s the keypoint was detected at.
    pub level: u8,
    /// e(p) in pixels, as SPEC clarifies it: the reprojection error of p against its matched
    /// point in the co-visible keyframe t*, back-projected with t*'s depth (or the associated
    /// Gaussian's mean where the match has no depth) and moved by `camera_now_from_camera_tstar`.
    /// `None` when p has no match in t* (then p carries no geometric cue).
    pub reprojection_error: Option<f32>,
}

/// One detected instance: COCO class id (0-based, −1 = no class) and detector confidence c_k.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InstanceInfo {
    pub class_id: i32,
    pub confidence: f32,
}

/// Instance prior of a keyframe: a per-pixel instance-id image (0 = background, the
/// `masks/<stem>.png` format) plus the class and confidence of each id.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InstancePrior {
    width: usize,
    height: usize,
    /// width, height as floats (the per-Gaussian bounds test).
    width_f: f32,
    height_f: f32,
    /// Per pixel: 0 outside every mask, else 1 + index into `instances`.
    dense: Vec<u16>,
    instances: Vec<(u16, InstanceInfo)>,
}

impl InstancePrior {
    /// Heap bytes held (capacities).
    pub fn heap_bytes(&self) -> usize {
        crate::map::vec_bytes(&self.dense) + crate::map::vec_bytes(&self.instances)
    }

    /// Builds a prior from a row-major id image (`width × height`) and the table id → info.
    /// Every non-zero id in the image needs a table entry; confidences must lie in [0, 1].
    pub fn new(
        width: usize,
        height: usize,
        ids: &[u16],
        table: &[(u16, InstanceInfo)],
    ) -> CoreResult<Self> {
        if ids.len() != width * height {
            return Err(CoreError::Shape {
                what: "instance id image".into(),
                expected: format!("{width}×{height} = {} pixels", width * height),
                got: ids.len().to_string(),
            });
        }
        let mut lookup = vec![0u16; 65536];
        let mut instances = Vec::with_capacity(table.len());
        for &(id, info) in table {
            if id == 0 {
                return Err(CoreError::InvalidParameter {
                    what: "instance table".into(),
                    reason: "id 0 is the background and cannot have a class".into(),
                });
            }
            if !(info.confidence.is_finite() && (0.0..=1.0).contains(&info.confidence)) {
                return Err(CoreError::InvalidParameter {
                    what: format!("confidence of instance {id}"),
                    reason: format!("{} is outside [0, 1]", info.confidence),
                });
            }
            if !(-1..80).contains(&info.class_id) {
                return Err(CoreError::InvalidParameter {
                    what: format!("class of instance {id}"),
                    reason: format!(
                        "{} is not a 0-based COCO class id (0..=79) or -1",
                        info.class_id
                    ),
                });
            }
            if lookup[id as usize] != 0 {
                return Err(CoreError::InvalidParameter {
                    what: "instance table".into(),
                    reason: format!("id {id} listed twice"),
                });
            }
            instances.push((id, info));
            lookup[id as usize] = instances.len() as u16;
        }
        let mut dense = Vec::with_capacity(ids.len());
        for (i, &id) in ids.iter().enumerate() {
            let d = lookup[id as usize];
            if id != 0 && d == 0 {
                return Err(CoreError::InvalidParameter {
                    what: format!("instance id image pixel ({}, {})", i % width, i / width),
                    reason: format!("id {id} has no class entry"),
                });
            }
            dense.push(d);
        }
        Ok(Self {
            width,
            height,
            width_f: width as f32,
            height_f: height as f32,
            dense,
            instances,
        })
    }

    /// The same prior with the pixels where `drop(pixel index, instance index)` holds taken
    /// out of their masks (the instance table is kept, empty masks included).
    pub fn without_pixels(&self, drop: impl Fn(usize, usize) -> bool) -> Self {
        let dense = self
            .dense
            .iter()
            .enumerate()
            .map(|(i, &d)| {
                if d != 0 && drop(i, d as usize - 1) {
                    0
                } else {
                    d
                }
            })
            .collect();
        Self {
            dense,
            instances: self.instances.clone(),
            ..*self
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// The instances, in table order; [`Self::instance_at`] returns indices into this.
    pub fn instances(&self) -> &[(u16, InstanceInfo)] {
        &self.instances
    }

    /// Index of the instance whose mask covers the pixel nearest to `uv`, if any.
    #[inline]
    pub fn instance_at(&self, uv: [f32; 2]) -> Option<usize> {
        // Truncation equals floor for the non-negative values that pass the check (and, unlike
        // `f32::floor` on baseline x86-64, is not a libm call: this runs per Gaussian).
        let x = uv[0] + 0.5;
        let y = uv[1] + 0.5;
        // Bounds in floating point (trunc(x) < w ⇔ x < w for x ≥ 0), so that the conversions
        // below are plain truncations of in-range values.
        if !(x >= 0.0 && y >= 0.0 && x < self.width_f && y < self.height_f) {
            return None;
        }
        let (x, y) = (x as u32 as usize, y as u32 as usize);
        let d = self.dense[y * self.width + x];
        (d != 0).then(|| d as usize - 1)
    }
}

/// The Gaussians as the rasteriser sees them in the keyframe (structure of arrays, one entry per
/// Gaussian of the map): projected mean in level-0 pixels and SPEC's visibility flag (in front of
/// the camera, inside the image, summed blending weight > 0.5). Depth is not needed by the MP
/// update.
#[derive(Debug, Clone, Copy)]
pub struct GaussianViews<'a> {
    pub uv: &'a [[f32; 2]],
    pub visible: &'a [bool],
}

/// Per-Gaussian MP state stored beside the Gaussians (structure of arrays, index = Gaussian).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MpState {
    /// M ∈ [0, 1].
    pub motion_prob: Vec<f32>,
    /// The last instantaneous observation M̂ (NaN before the first).
    pub last_observation: Vec<f32>,
    /// Keyframe index of the last observation (`u32::MAX` = never observed).
    pub last_observed_keyframe: Vec<u32>,
    /// Ũ ∈ [0, 1] at the last keyframe the Gaussian was visible.
    pub uncertainty: Vec<f32>,
    /// α' used at the last observation.
    pub alpha: Vec<f32>,
    /// Dynamic label (M > τ) after the last update.
    pub dynamic: Vec<bool>,
    /// Visibility at the last update (for the flip ratio).
    pub(crate) visible_prev: Vec<bool>,
    /// Number of MP updates (keyframes) so far.
    pub keyframes: u32,
}

impl MpState {
    /// Heap bytes held (capacities).
    pub fn heap_bytes(&self) -> usize {
        crate::map::vec_bytes(&self.motion_prob)
            + crate::map::vec_bytes(&self.last_observation)
            + crate::map::vec_bytes(&self.last_observed_keyframe)
            + crate::map::vec_bytes(&self.uncertainty)
            + crate::map::vec_bytes(&self.alpha)
            + crate::map::vec_bytes(&self.dynamic)
            + crate::map::vec_bytes(&self.visible_prev)
    }

    /// State for `n` Gaussians, all with M = `initial_motion_prob` (which must lie in [0, 1]).
    pub fn new(n: usize, initial_motion_prob: f32) -> CoreResult<Self> {
        let mut s = Self {
            motion_prob: Vec::new(),
            last_observation: Vec::new(),
            last_observed_keyframe: Vec::new(),
            uncertainty: Vec::new(),
            alpha: Vec::new(),
            dynamic: Vec::new(),
            visible_prev: Vec::new(),
            keyframes: 0,
        };
        s.extend(n, initial_motion_prob)?;
        Ok(s)
    }

    pub fn len(&self) -> usize {
        self.motion_prob.len()
    }

    pub fn is_empty(&self) -> bool {
        self.motion_prob.is_empty()
    }

    /// Appends `n` new Gaussians (mapping densified) with M = `motion_prob`.
    pub fn extend(&mut self, n: usize, motion_prob: f32) -> CoreResult<()> {
        if !(0.0..=1.0).contains(&motion_prob) {
            return Err(CoreError::InvalidParameter {
                what: "motion_prob".into(),
                reason: format!("a probability must lie in [0, 1], got {motion_prob}"),
            });
        }
        let m = motion_prob;
        let len = self
            .len()
            .checked_add(n)
            .ok_or_else(|| CoreError::InvalidParameter {
                what: "n".into(),
                reason: format!("{n} more Gaussians overflow the count"),
            })?;
        self.motion_prob.resize(len, m);
        self.last_observation.resize(len, f32::NAN);
        self.last_observed_keyframe.resize(len, u32::MAX);
        self.uncertainty.resize(len, 0.0);
        self.alpha.resize(len, 0.0);
        self.dynamic.resize(len, false);
        self.visible_prev.resize(len, false);
        Ok(())
    }

    /// Keeps the Gaussians with `keep[i]` (mapping pruned), preserving order.
    pub fn retain(&mut self, keep: &[bool]) -> CoreResult<()> {
        if keep.len() != self.len() {
            return Err(CoreError::Shape {
                what: "MpState::retain mask".into(),
                expected: self.len().to_string(),
                got: keep.len().to_string(),
            });
        }
        fn filter<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut i = 0;
            v.retain(|_| {
                i += 1;
                keep[i - 1]
            });
        }
        filter(&mut self.motion_prob, keep);
        filter(&mut self.last_observation, keep);
        filter(&mut self.last_observed_keyframe, keep);
        filter(&mut self.uncertainty, keep);
        filter(&mut self.alpha, keep);
        filter(&mut self.dynamic, keep);
        filter(&mut self.visible_prev, keep);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERSON: InstanceInfo = InstanceInfo {
        class_id: 0,
        confidence: 0.9,
    };

    #[test]
    fn without_pixels_leaves_the_rest_and_the_table() {
        let ids = [0u16, 7, 7, 0, 3, 3];
        let p = InstancePrior::new(3, 2, &ids, &[(7, PERSON), (3, PERSON)]).unwrap();
        // Drop pixel 2 of instance 0 (id 7) and every pixel of instance 1 (id 3).
        let q = p.without_pixels(|i, k| k == 1 || i == 2);
        assert_eq!(q.instance_at([1.0, 0.0]), Some(0));
        assert_eq!(q.instance_at([2.0, 0.0]), None);
        assert_eq!(q.instance_at([1.0, 1.0]), None);
        assert_eq!(q.instances(), p.instances());
        assert_eq!((q.width(), q.height()), (3, 2));
        assert_eq!(p.without_pixels(|_, _| false), p);
    }

    #[test]
    fn instance_prior_lookup_and_errors() {
        let ids = [0u16, 7, 7, 0, 0, 3];
        let info = PERSON;
        let p = InstancePrior::new(3, 2, &ids, &[(7, info), (3, info)]).unwrap();
        assert_eq!(p.instance_at([1.0, 0.0]), Some(0));
        assert_eq!(p.instance_at([1.6, 0.4]), Some(0)); // nearest pixel (2, 0)
        assert_eq!(p.instance_at([2.2, 1.3]), Some(1));
        assert_eq!(p.instance_at([0.0, 0.0]), None);
        assert_eq!(p.instance_at([-0.6, 0.0]), None);
        assert_eq!(p.instance_at([f32::NAN, 0.0]), None);
        assert!(InstancePrior::new(3, 3, &ids, &[(7, info), (3, info)]).is_err());
        let err = InstancePrior::new(3, 2, &ids, &[(7, info)]).unwrap_err();
        assert!(err.to_string().contains("id 3"), "{err}");
        let bad = InstanceInfo {
            class_id: 0,
            confidence: f32::NAN,
        };
        assert!(InstancePrior::new(3, 2, &ids, &[(7, bad), (3, info)]).is_err());
    }

    #[test]
    fn state_extend_and_retain() {
        let mut s = MpState::new(3, 0.05).unwrap();
        s.motion_prob[1] = 0.7;
        s.extend(2, 0.5).unwrap();
        assert_eq!(s.len(), 5);
        s.retain(&[false, true, true, false, true]).unwrap();
        assert_eq!(s.motion_prob, vec![0.7, 0.05, 0.5]);
        assert!(s.retain(&[true]).is_err());
        for bad in [f32::NAN, -0.1, 1.5, f32::INFINITY] {
            let e = s.extend(1, bad).unwrap_err().to_string();
            assert!(e.contains("motion_prob") && e.contains("[0, 1]"), "{e}");
            assert!(MpState::new(1, bad).is_err());
        }
        assert_eq!(s.len(), 3, "a refused extend adds nothing");
    }
}
