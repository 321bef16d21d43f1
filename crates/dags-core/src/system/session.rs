//! Saved sessions: the whole state of a finished (drained) run in one file, read back to
//! continue it ([`super::System::resume`]). A deterministic run saved after frame k and
//! continued from the file gives the uninterrupted run's trajectory bit for bit.
//!
//! The state: the tracker's motion model and counters, the map (keyframe store with its
//! images and map points, Gaussians with M, MP state, origins, densification statistics and
//! Adam moments), the MP loop's τ, the mapping loop's targets, pose moments, counters and
//! random state, the scheduler with its decisions, the prior in force, Ū and the frames
//! tracked since the last keyframe. Rasterisers and scratch buffers are rebuilt. File: the 8-byte magic
//! `DAGSSESS`, a little-endian u32 format version (10), then the state in postcard (serde) encoding; floats are stored exactly.

use std::io::{Read, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, CoreResult};
use crate::map::SlamMap;
use crate::mp::MpConfig;
use crate::pipeline::{MappingLoop, MappingLoopState, MpLoop, MpLoopState, SlamPipeline};
use crate::raster::CpuRasterizer;
use crate::tracking::{Tracker, TrackerState};

use super::{Finished, FrontState, SystemStats};

const MAGIC: &[u8; 8] = b"DAGSSESS";
/// Bumped whenever the saved state's layout changes; older files are refused by name.
// 2: the front state keeps the scheduler's staleness signal; 3: map.mp_update and
// map.recovery.same_surface_m in the map config; 4: the run counters count re-rendered mapping
// iterations; 5: map.seeding.same_instance_observation in the map config; 6:
// map.seeding.mask_depth_margin_m; 7: map.seeding.dynamic_cover_needs_mask and
// mp.association.same_instance; 8: the front state keeps the frames tracked since the last
// keyframe (the deterministic runner's paced mapping budget); 9: mp.scheduler.warmup_keyframes
// and the scheduler's `Warmup` decision reason; 10: map.occlusion_hole_radius_px and
// map.observation_depth_margin_m.
const FORMAT_VERSION: u32 = 10;

/// A run's state between two runs of the system (module header).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Session {
    tracker: TrackerState,
    map: SlamMap,
    mp_loop: Option<MpLoopState>,
    mapping: Option<MappingLoopState>,
    tau: f32,
    mp_config: MpConfig,
    /// Scheduler, prior in force, Ū.
    pub front: FrontState,
    /// The counters of the run(s) saved so far.
    pub stats: SystemStats,
    /// The caller's own bytes, kept as they are (the Python front end's frame records).
    pub extra: Vec<u8>,
}

fn io_error(path: &Path, e: &std::io::Error) -> CoreError {
    CoreError::Io {
        path: path.display().to_string(),
        kind: e.kind(),
        reason: e.to_string(),
    }
}

fn format_error(path: &Path, reason: impl Into<String>) -> CoreError {
    CoreError::FileFormat {
        path: path.display().to_string(),
        reason: reason.into(),
    }
}

impl Session {
    /// The state of `finished` (copied: the run stays usable for queries).
    pub fn from_finished(finished: &Finished) -> Self {
        Self::from_pipeline(
            &finished.pipeline,
            finished.front.clone(),
            finished.stats.clone(),
        )
    }

    /// The state of a pipeline with the front's state beside it.
    pub fn from_pipeline(pipeline: &SlamPipeline, front: FrontState, stats: SystemStats) -> Self {
        Self {
            tracker: pipeline.tracker().state(),
            map: pipeline.map().clone(),
            mp_loop: pipeline.mp_loop().map(MpLoop::state),
            mapping: pipeline.mapping().map(MappingLoop::state),
            tau: pipeline.tau(),
            mp_config: pipeline.mp_config().clone(),
            front,
            stats,
            extra: Vec::new(),
        }
    }

    /// The pipeline to hand to [`super::System::resume`] with [`Self::front`]. The MP loop
    /// renders on the CPU (as [`SlamPipeline::new`] builds it); mapping rebuilds the backend
    /// its config names.
    pub fn into_pipeline(self) -> CoreResult<(SlamPipeline, FrontState, SystemStats)> {
        let tracker = Tracker::from_state(self.tracker)?;
        let mp_loop = self
            .mp_loop
            .map(|s| MpLoop::from_state(s, Box::new(CpuRasterizer::new())))
            .transpose()?;
        let mapping = self.mapping.map(MappingLoop::from_state).transpose()?;
        let pipeline = SlamPipeline::from_parts(
            tracker,
            self.map,
            mp_loop,
            mapping,
            self.tau,
            self.mp_config,
        );
        Ok((pipeline, self.front, self.stats))
    }

    /// Writes the session to `path` (module header's format), through a temporary file
    /// beside it, so an interrupted save leaves the previous file intact.
    pub fn write(&self, path: &Path) -> CoreResult<()> {
        let body = postcard::to_stdvec(self)
            .map_err(|e| format_error(path, format!("cannot encode the session: {e}")))?;
        let tmp = path.with_extension("partial");
        let result = (|| {
            let mut file = std::fs::File::create(&tmp)?;
            file.write_all(MAGIC)?;
            file.write_all(&FORMAT_VERSION.to_le_bytes())?;
            file.write_all(&body)?;
            file.sync_all()?;
            std::fs::rename(&tmp, path)
        })();
        result.map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            io_error(path, &e)
        })
    }

    /// Reads a session written by [`Self::write`]; a file of another kind, another format
    /// version, or truncated is a [`CoreError::FileFormat`] naming it.
    pub fn read(path: &Path) -> CoreResult<Self> {
        let mut bytes = Vec::new();
        std::fs::File::open(path)
            .and_then(|mut f| f.read_to_end(&mut bytes))
            .map_err(|e| io_error(path, &e))?;
        if bytes.len() < 12 || &bytes[..8] != MAGIC {
            return Err(format_error(
                path,
                "not a dags-slam session (no DAGSSESS header)",
            ));
        }
        let mut version = [0u8; 4];
        version.copy_from_slice(&bytes[8..12]);
        let version = u32::from_le_bytes(version);
        if version != FORMAT_VERSION {
            return Err(format_error(
                path,
                format!(
                    "session format version {version}; this build reads version {FORMAT_VERSION}"
                ),
            ));
        }
        let (session, rest): (Self, &[u8]) = postcard::take_from_bytes(&bytes[12..])
            .map_err(|e| format_error(path, format!("corrupt or truncated session: {e}")))?;
        if !rest.is_empty() {
            return Err(format_error(
                path,
                format!("{} unexpected bytes after the session", rest.len()),
            ));
        }
        Ok(session)
    }
}
