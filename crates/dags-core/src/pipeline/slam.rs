//! One frame through the whole engine, serially: tracking → (at a keyframe) free-space carving
//! → MP update and insertion ([`MpLoop`]) → mapping ([`MappingLoop`]), all on one
//! [`SlamMap`]. This is the deterministic order the threaded pipeline must reproduce; the
//! Python `Tracker` and the CLI commands drive it.
//!
//! Per keyframe (docs/mapping.md; [`super::mapping_loop`], step 0):
//! 1. carving runs before the MP update, with τ of the last update;
//! 2. the MP loop updates M and seeds Gaussians; its τ becomes the pipeline's;
//! 3. mapping optimises the window when the MP loop succeeded.
//!
//! An MP-loop or mapping error does not lose the frame: the tracked result is returned with
//! the error beside it ([`FrameOutcome`]). Only a tracking error fails the call.

use crate::error::CoreResult;
use crate::geometry::camera::PinholeCamera;
use crate::map::{FeatureMpSource, MapConfig, SlamMap};
use crate::mapping::config::StaticWeighting;
use crate::mapping::MappingConfig;
use crate::mp::MpConfig;
use crate::raster::{CpuRasterizer, Gaussians};
use crate::tracking::{FrameInput, FrameResult, Tracker, TrackingConfig};

use super::{static_gaussians, KeyframeReport, MappingLoop, MappingReport, MpLoop};

/// What one frame did.
#[derive(Debug)]
pub struct FrameOutcome {
    pub tracking: FrameResult,
    /// The MP loop's report at a keyframe (when the loop runs).
    pub mp: Option<CoreResult<KeyframeReport>>,
    /// Mapping's report at a keyframe (when mapping runs); a carving error lands here too.
    pub mapping: Option<CoreResult<MappingReport>>,
}

/// Tracker, map, MP loop and mapping back-end of one run.
pub struct SlamPipeline {
    tracker: Tracker,
    map: SlamMap,
    mp_loop: Option<MpLoop>,
    mapping: Option<MappingLoop>,
    /// τ of the MP engine's last update (the static map is M ≤ τ).
    tau: f32,
    /// The MP configuration (class priors and scheduler for the system, also without a loop).
    mp_config: MpConfig,
}

/// A pipeline taken apart for the threaded system: tracker, map, MP loop, mapping, τ and the
/// MP configuration.
pub type PipelineParts = (
    Tracker,
    SlamMap,
    Option<MpLoop>,
    Option<MappingLoop>,
    f32,
    MpConfig,
);

impl SlamPipeline {
    /// The MP loop runs when the map reads feature MP from the Gaussians or mapping runs
    /// (`mapping: None` = tracking and the map model only). CPU rasterisers throughout.
    pub fn new(
        camera: PinholeCamera,
        tracking: TrackingConfig,
        map: MapConfig,
        mp: MpConfig,
        mapping: Option<MappingConfig>,
    ) -> CoreResult<Self> {
        let tracker = Tracker::new(camera, tracking)?;
        let map = SlamMap::new(map)?;
        let mapping = mapping.map(MappingLoop::new).transpose()?;
        mp.validate()?;
        let mp_config = mp.clone();
        let mp_loop = if map.config().feature_mp != FeatureMpSource::Prior || mapping.is_some() {
            let mut l = MpLoop::new(mp, Box::new(CpuRasterizer::new()))?;
            l.set_exclude_instances(
                mapping
                    .as_ref()
                    .is_some_and(|m| m.config().loss.weighting == StaticWeighting::HardMask),
            );
            Some(l)
        } else {
            None
        };
        Ok(Self {
            tracker,
            map,
            mp_loop,
            mapping,
            tau: 0.5,
            mp_config,
        })
    }

    /// The parts, for [`crate::system::System`].
    pub fn into_parts(self) -> PipelineParts {
        (
            self.tracker,
            self.map,
            self.mp_loop,
            self.mapping,
            self.tau,
            self.mp_config,
        )
    }

    /// Reassembles [`Self::into_parts`]' parts.
    pub fn from_parts(
        tracker: Tracker,
        map: SlamMap,
        mp_loop: Option<MpLoop>,
        mapping: Option<MappingLoop>,
        tau: f32,
        mp_config: MpConfig,
    ) -> Self {
        Self {
            tracker,
            map,
            mp_loop,
            mapping,
            tau,
            mp_config,
        }
    }

    /// The MP configuration.
    pub fn mp_config(&self) -> &MpConfig {
        &self.mp_config
    }

    /// Tracks one frame and, at a keyframe, runs carving, the MP loop and mapping (module
    /// header). Errors only when tracking does.
    pub fn process(&mut self, input: &FrameInput<'_>) -> CoreResult<FrameOutcome> {
        let tracking = self.tracker.track(&mut self.map, input)?;
        let Some(packet) = tracking.keyframe.as_ref() else {
            return Ok(FrameOutcome {
                tracking,
                mp: None,
                mapping: None,
            });
        };
        let camera = *self.tracker.camera();
        let carved = self
            .mapping
            .as_mut()
            .map(|m| m.carve(&mut self.map, &camera, packet.keyframe, self.tau));
        let mp = self
            .mp_loop
            .as_mut()
            .map(|l| l.on_keyframe(&mut self.map, &camera, packet));
        if let Some(Ok(r)) = &mp {
            self.tau = r.update.tau;
        }
        let mapping = match (self.mapping.as_mut(), &mp, carved) {
            (_, _, Some(Err(e))) => Some(Err(e)),
            (Some(m), Some(Ok(_)), _) => Some(m.on_keyframe(
                &mut self.map,
                &camera,
                packet.keyframe,
                packet.inconsistency,
                self.tau,
            )),
            _ => None,
        };
        Ok(FrameOutcome {
            tracking,
            mp,
            mapping,
        })
    }

    /// The closing refinement ([`MappingLoop::refine`]); `None` without a mapping back-end.
    pub fn refine_map(&mut self, iterations: usize) -> Option<CoreResult<MappingReport>> {
        let camera = *self.tracker.camera();
        self.mapping
            .as_mut()
            .map(|m| m.refine(&mut self.map, &camera, iterations))
    }

    /// The map's Gaussians with their M; with `static_only` the static map
    /// ([`static_gaussians`]).
    pub fn map_gaussians(&self, static_only: bool) -> Gaussians {
        let weighting = self
            .mapping
            .as_ref()
            .map_or(StaticWeighting::Mp, |m| m.config().loss.weighting);
        static_gaussians(&self.map, self.tau, weighting, static_only)
    }

    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    pub fn map(&self) -> &SlamMap {
        &self.map
    }

    /// The map, for external edits (pose write-back, MP from another source).
    pub fn map_mut(&mut self) -> &mut SlamMap {
        &mut self.map
    }

    pub fn mapping(&self) -> Option<&MappingLoop> {
        self.mapping.as_ref()
    }

    pub fn mp_loop(&self) -> Option<&MpLoop> {
        self.mp_loop.as_ref()
    }

    /// τ of the MP engine's last update.
    pub fn tau(&self) -> f32 {
        self.tau
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;
    use crate::tracking::test_scene::{render, small_camera, small_path};

    fn camera() -> PinholeCamera {
        small_camera().unwrap()
    }

    fn path(i: usize) -> Pose {
        small_path(i)
    }

    /// Runs `frames` frames (tracked, not given poses) and returns every pose, the keyframes
    /// with a mapping report and the final Gaussian means.
    fn run(frames: usize) -> (Vec<Pose>, usize, Vec<[f32; 3]>) {
        let mapping = MappingConfig {
            iterations: 4,
            ..MappingConfig::default()
        };
        let mut p = SlamPipeline::new(
            camera(),
            TrackingConfig::default(),
            MapConfig::default(),
            MpConfig::default(),
            Some(mapping),
        )
        .unwrap();
        let (mut poses, mut mapped) = (Vec::new(), 0);
        for i in 0..frames {
            let r = render(&camera(), &path(i), None);
            let out = p
                .process(&FrameInput::new(i as f64 / 30.0, &r.rgb, &r.depth))
                .unwrap();
            if out.tracking.keyframe.is_some() {
                assert!(matches!(out.mp, Some(Ok(_))), "frame {i}: {:?}", out.mp);
                assert!(
                    matches!(out.mapping, Some(Ok(_))),
                    "frame {i}: {:?}",
                    out.mapping
                );
                mapped += 1;
            } else {
                assert!(out.mp.is_none() && out.mapping.is_none());
            }
            poses.push(out.tracking.camera_from_world);
        }
        assert_eq!(mapped, p.map().keyframes.len());
        assert!(p.refine_map(2).is_some_and(|r| r.is_ok()));
        (poses, mapped, p.map().gaussians.params().means.clone())
    }

    #[test]
    fn every_keyframe_is_mapped_and_repeated_runs_are_bit_identical() {
        let (poses, keyframes, means) = run(10);
        assert!(keyframes >= 2, "{keyframes} keyframes");
        assert!(!means.is_empty());
        // Tracked against the rendered scene (160×120: a coarse check that tracking ran; its
        // accuracy is the tracker's tests' business).
        for (i, pose) in poses.iter().enumerate() {
            let err =
                (pose.inverse().translation.vector - path(i).inverse().translation.vector).norm();
            assert!(err < 0.03, "frame {i}: {err} m");
        }
        let again = run(10);
        assert_eq!(poses, again.0, "trajectory differs between runs");
        assert_eq!(means, again.2, "map differs between runs");
    }
}
