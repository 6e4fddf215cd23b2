//! One frame through every stage: faces in both eyes → landmarks ([`super::perceive`]), then
//! head pose → right eye by match beside the gaze → triangulated head point → ray ∩ table →
//! smoothed cell ([`super::estimate`]). `GazePipeline` builds the two halves and runs them in
//! turn. No heap allocation per frame; the networks allocate inside their engine, tract or
//! rten (docs/PERFORMANCE.md).

use super::{
    config::PipelineConfig,
    estimate::Estimator,
    models::ModelSet,
    outcome::FrameOutcome,
    perceive::Perceiver,
    perception::ViewPerception,
    scout::{FramesInFlight, Scout},
};
use crate::calib::Calibration;
use crate::image::RgbImage;
use crate::infer::{InferError, Pool};
use crate::vision::{gaze::GazeEstimator, head_pose::FaceModel};

/// A frame's two halves, each with the state it alone keeps: the perception of the face in
/// both views, and the estimation of everything after it. [`GazePipeline::process`] runs them
/// in turn; the live loop may run one frame's estimation beside the next frame's perception
/// (`PipelineConfig::overlap_frames`).
pub struct GazePipeline {
    config: PipelineConfig,
    front: Perceiver,
    back: Estimator,
    workers: std::sync::Arc<rayon::ThreadPool>,
    /// Frames between their start and their result: the scout scans only in the gaps.
    in_flight: FramesInFlight,
}

impl GazePipeline {
    /// Builds the pipeline with its two worker threads (one per eye).
    pub fn new(config: PipelineConfig, calib: Calibration, models: ModelSet) -> Result<Self, std::io::Error> {
        let ModelSet {
            detectors: [dl, dr],
            scouts,
            meshes: [ml, mr],
            mut gaze,
            face_model,
        } = models;
        let in_flight = FramesInFlight::default();
        let scout = scouts
            .map(|detectors| Scout::spawn(detectors, in_flight.clone()))
            .transpose()?;
        let workers = std::sync::Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(config.workers.max(1))
                .thread_name(|i| format!("nico-gaze-eye-{i}"))
                .start_handler(|_| crate::alloc_count::set_thread_scope(crate::alloc_count::Scope::Ours))
                .build()
                .map_err(std::io::Error::other)?,
        );
        if config.parallel_gaze && config.workers > 1 {
            // The gaze network splits over the workers (tract) or a pool of its engine's (rten,
            // its threads charged to the engine by the counting allocator) if that pays; else
            // it keeps one thread.
            let pool = gaze
                .network()
                .pool_beside(&workers)
                .map_err(std::io::Error::other)?;
            let pays = threads_pay(&mut gaze, &pool);
            gaze.network_mut()
                .use_pool(pays.then_some(&pool))
                .map_err(std::io::Error::other)?;
        }
        let views = [ViewPerception::new(dl, ml), ViewPerception::new(dr, mr)];
        Ok(Self {
            front: Perceiver::new(config.clone(), calib.rig.clone(), views, scout),
            back: Estimator::new(config.clone(), calib, gaze, face_model),
            config,
            workers,
            in_flight,
        })
    }

    /// Runs `f` on the pipeline's worker threads. Call [`GazePipeline::process`] inside it: the
    /// two eyes then split across the workers without touching rayon's global queue, which
    /// allocates as it grows. (Outside it, `process` still works, on the global pool.)
    pub fn with_workers<R: Send>(&mut self, f: impl FnOnce(&mut GazePipeline) -> R + Send) -> R {
        let workers = std::sync::Arc::clone(&self.workers);
        workers.install(|| f(self))
    }

    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }

    pub fn calibration(&self) -> &Calibration {
        self.back.calibration()
    }

    pub fn gaze_model(&self) -> &str {
        self.back.gaze().name()
    }

    /// Threads the gaze network runs on (see `PipelineConfig::parallel_gaze`).
    pub fn gaze_threads(&self) -> usize {
        self.back.gaze().network().threads()
    }

    /// Whether the live loop overlaps consecutive frames ([`PipelineConfig::overlaps_frames`]
    /// for where this gaze network's threads come from).
    pub fn overlaps_frames(&self) -> bool {
        let network = self.back.gaze().network();
        self.config
            .overlaps_frames(network.threads() > 1 && !network.on_lent_pool())
    }

    /// Head pose (face model → left camera) of the last frame that got one; `None` after
    /// [`Self::reset`] or a frame without one. Lets the evaluation run other gaze models on the
    /// same landmarks.
    pub fn head_pose(&self) -> Option<&crate::geometry::Pose> {
        self.back.head_pose()
    }

    /// A per-person correction fitted from a few fixations (`nico-gaze report --save-user-calib`),
    /// applied to every gaze direction before the ray is cut with the table.
    pub fn set_user_calibration(&mut self, calibration: Option<crate::calib::UserCalibration>) {
        self.back.set_user_calibration(calibration);
    }

    pub fn face_model(&self) -> &FaceModel {
        self.back.face_model()
    }

    /// Forgets the tracked face and the temporal state (e.g. after a camera reconnect).
    pub fn reset(&mut self) {
        self.front.forget_face();
        self.back.reset();
    }

    /// The two halves, to run on consecutive frames at once (the live loop's overlap).
    pub(crate) fn halves(&mut self) -> (&mut Perceiver, &mut Estimator) {
        (&mut self.front, &mut self.back)
    }

    /// The count of frames in flight, for a loop that runs the halves itself to keep.
    pub(crate) fn frames_in_flight(&self) -> FramesInFlight {
        self.in_flight.clone()
    }

    /// Processes one stereo pair captured at `timestamp_us`.
    pub fn process(
        &mut self,
        left: &RgbImage,
        right: &RgbImage,
        timestamp_us: u64,
    ) -> Result<FrameOutcome, InferError> {
        let _span = tracing::debug_span!("frame").entered();
        let _in_flight = self.in_flight.begin();
        let mut out = FrameOutcome {
            timestamp_us,
            ..FrameOutcome::default()
        };
        let seen = self.front.perceive(left, right, &mut out)?;
        if !self.back.conclude(seen.as_ref(), left, right, &mut out)? {
            self.front.lose_right_view();
        }
        Ok(out)
    }
}

/// Single-thread run time below which the gaze network is never split (see [`threads_pay`]).
const MIN_PARALLEL_MS: f64 = 10.0;

/// Single-thread run time from which any gain of the pool takes it (see [`threads_pay`]).
const SLOW_NETWORK_MS: f64 = 25.0;

/// The start-up probe: whether the gaze network should split its runs over `pool`. On the
/// workers' own threads (tract's, `Network::pool_beside`) it does whenever it is not small: the
/// split parts wait for a worker that has nothing else to do, so the next frame's perception
/// keeps its core, and a back-to-back comparison there only measures the host's noise (it said
/// one thread in 2 of 12 runs, and then at 20 Hz p50 went 38 → 91 ms: one thread overlapped
/// behind a 46 ms network). On a pool of its own (rten's) it must be faster by a fifth at
/// least, for one thread leaves the other core to the next frame's perception
/// ([`PipelineConfig::overlaps_frames`]): rten's ETH-XGaze gains 27 % on two; a network of
/// [`SLOW_NETWORK_MS`] or more on one thread takes it for any gain, for it holds its worker
/// for half a 20 Hz frame or more and overlapped frames would queue behind it. Medians of 11
/// interleaved runs each, after a warm-up; decided once, logged. Networks under
/// [`MIN_PARALLEL_MS`] stay on one thread whatever a back-to-back probe says: in the loop the
/// pool's threads have gone to sleep between frames, and waking them costs more than a small
/// network gains. A failing run says no: the same error then surfaces from the first frame.
fn threads_pay(gaze: &mut GazeEstimator, pool: &Pool) -> bool {
    const PAIRS: usize = 11;
    // Interleaved, so a stall of the (shared) machine hits both sides alike.
    let mut run = |pool: Option<&Pool>| -> Result<f64, InferError> {
        gaze.network_mut().use_pool(pool)?;
        gaze.time_network_ms()
    };
    let (mut single, mut split) = ([0.0f64; PAIRS], [0.0f64; PAIRS]);
    let probed = (|| -> Result<(), InferError> {
        run(None)?;
        run(Some(pool))?;
        for (one, many) in single.iter_mut().zip(&mut split) {
            *one = run(None)?;
            *many = run(Some(pool))?;
        }
        Ok(())
    })();
    let [one, many] = [single, split].map(|mut t| {
        t.sort_by(f64::total_cmp);
        t[PAIRS / 2]
    });
    let faster = pool.lent() || many < one * 0.8 || (one >= SLOW_NETWORK_MS && many < one);
    let pays = probed.is_ok() && one >= MIN_PARALLEL_MS && faster;
    tracing::info!(
        gaze = gaze.name(),
        one_thread_ms = one,
        pool_ms = many,
        pays,
        "gaze network threads probed"
    );
    pays
}
