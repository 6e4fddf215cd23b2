//! Frame sources: where stereo pairs come from (v4l cameras on the robot, replayed pairs here), behind
//! one trait so the live loop, the evaluation and the tests share everything after capture.
//!
//! Every source writes into caller-owned [`StereoFrame`] buffers sized once at start; errors say what
//! the loop should do next ([`CaptureError::recovery`]) and no input makes a source panic.

pub mod decode;
pub mod fault;
pub mod format;
pub mod latest;
pub mod memory;
pub mod pairing;
pub mod reconnect;
pub mod replay;
pub mod spec;
pub mod v4l;
pub mod yuyv;

use crate::image::RgbImage;
use std::fmt;
use std::path::PathBuf;
use std::time::Duration;
use thiserror::Error;

/// A source of time-stamped stereo pairs.
pub trait FrameSource {
    /// Blocks until the next stereo pair is ready and writes it into `out`, whose buffers were sized
    /// at start with [`FrameSource::dimensions`].
    fn next_pair(&mut self, out: &mut StereoFrame) -> Result<(), CaptureError>;

    /// Counters and state for monitoring; cheap, never blocks.
    fn health(&self) -> SourceHealth;

    /// Width and height of the frames this source yields, to size [`StereoFrame`] buffers.
    fn dimensions(&self) -> (u32, u32);

    /// Whether frame timestamps are real capture times on the monotonic clock. An unpaced replay
    /// stamps frames on its own virtual timeline (frame k at start + k / fps), on which a
    /// frame's age says nothing: the live loop then applies no freshness bound.
    fn is_live(&self) -> bool {
        true
    }

    /// Whether `next_pair` returns at once, never waiting for a camera: an unpaced replay, or
    /// a bench's camera that always has a frame. The overlapped loop then reads the next pair
    /// ahead, on the worker that has just sent a frame. Read ahead from a real camera, a pair
    /// would wait in hand for a turn instead of being the newest when it is due.
    fn never_waits(&self) -> bool {
        !self.is_live()
    }

    /// Whether a pair (or an error) is waiting now, so that `next_pair` would return without
    /// waiting for a capture. The overlapped loop finishes a frame on both workers before it
    /// waits for the next pair when none is there yet, and overlaps the two only when one is:
    /// a camera slower than the loop then gets each result as soon as frames in turn would give
    /// it. A source that cannot tell says no.
    fn pair_ready(&self) -> bool {
        self.never_waits()
    }
}

impl<S: FrameSource + ?Sized> FrameSource for Box<S> {
    fn next_pair(&mut self, out: &mut StereoFrame) -> Result<(), CaptureError> {
        (**self).next_pair(out)
    }
    fn health(&self) -> SourceHealth {
        (**self).health()
    }
    fn dimensions(&self) -> (u32, u32) {
        (**self).dimensions()
    }
    fn is_live(&self) -> bool {
        (**self).is_live()
    }
    fn never_waits(&self) -> bool {
        (**self).never_waits()
    }
    fn pair_ready(&self) -> bool {
        (**self).pair_ready()
    }
}

/// One stereo pair. The left camera is the reference of the rig, so its capture time stamps the pair.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StereoFrame {
    pub left: RgbImage,
    pub right: RgbImage,
    /// Capture time of the left image, µs on the monotonic clock ([`crate::clock::monotonic_us`]).
    pub timestamp_us: u64,
    /// Right capture time minus left, µs: how far apart the two exposures were.
    pub skew_us: i64,
    /// Counts the pairs this source has delivered, from 0; never repeats except for a duplicated
    /// frame, so gaps and repeats are visible downstream.
    pub sequence: u64,
    /// Position in the recording for replay (to look up per-frame truth); equals `sequence` for cameras.
    pub frame_index: u64,
}

impl StereoFrame {
    /// Black buffers for `width`×`height` pairs: allocate once, reuse for every frame.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            left: RgbImage::new(width, height),
            right: RgbImage::new(width, height),
            timestamp_us: 0,
            skew_us: 0,
            sequence: 0,
            frame_index: 0,
        }
    }

    /// Buffers sized for `source`.
    pub fn for_source(source: &(impl FrameSource + ?Sized)) -> Self {
        let (w, h) = source.dimensions();
        Self::new(w, h)
    }

    /// Copies `other` into this frame's existing buffers (no allocation); `FrameTooLarge`,
    /// naming the eye, when they cannot hold it.
    pub fn copy_from(&mut self, other: &StereoFrame) -> Result<(), CaptureError> {
        copy_image(&mut self.left, &other.left, Eye::Left)?;
        copy_image(&mut self.right, &other.right, Eye::Right)?;
        self.timestamp_us = other.timestamp_us;
        self.skew_us = other.skew_us;
        self.sequence = other.sequence;
        self.frame_index = other.frame_index;
        Ok(())
    }

    /// Pixels each image can hold without reallocating.
    pub fn capacity_pixels(&self) -> usize {
        self.left.capacity_pixels().min(self.right.capacity_pixels())
    }
}

/// Reshapes one eye's buffer for a `width`×`height` frame: the one place sources build
/// `FrameTooLarge`.
pub fn reshape_eye(image: &mut RgbImage, eye: Eye, width: u32, height: u32) -> Result<(), CaptureError> {
    image
        .reshape(width, height)
        .map_err(|_| CaptureError::FrameTooLarge {
            eye,
            width,
            height,
            capacity: image.capacity_pixels(),
        })
}

fn copy_image(dst: &mut RgbImage, src: &RgbImage, eye: Eye) -> Result<(), CaptureError> {
    reshape_eye(dst, eye, src.width(), src.height())?;
    dst.as_raw_mut().copy_from_slice(src.as_raw());
    Ok(())
}

/// Which camera of the pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Eye {
    Left,
    Right,
}

impl fmt::Display for Eye {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Eye::Left => "left",
            Eye::Right => "right",
        })
    }
}

/// What a source has seen so far. Every counter only grows; sources leave the ones that do not apply
/// to them at zero.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SourceHealth {
    /// Pairs handed out.
    pub delivered: u64,
    /// Frames thrown away before reaching the caller: no partner within the pairing tolerance,
    /// overwritten by a newer pair, lost by a camera's driver (a gap in its sequence numbers), or
    /// dropped by a fault injector.
    pub dropped: u64,
    /// Replay files whose partner (`_r` for an `_l`) is missing; skipped at scan time.
    pub missing_partners: u64,
    pub corrupt: u64,
    pub truncated: u64,
    pub timeouts: u64,
    pub disconnects: u64,
    /// Successful reopenings after a disconnect.
    pub reconnects: u64,
    /// Whether the source is currently able to deliver (camera open, replay not finished).
    pub connected: bool,
}

impl SourceHealth {
    /// Counts `error` in the matching counter.
    pub fn count(&mut self, error: &CaptureError) {
        match error {
            CaptureError::Corrupt { .. } | CaptureError::FrameTooLarge { .. } | CaptureError::Io { .. } => {
                self.corrupt += 1
            }
            CaptureError::Truncated { .. } => self.truncated += 1,
            CaptureError::Timeout { .. } => self.timeouts += 1,
            CaptureError::Disconnected { .. } => self.disconnects += 1,
            _ => {}
        }
    }
}

/// What the loop should do after an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recovery {
    /// Drop this frame, count it, ask for the next one.
    Skip,
    /// The camera is gone: ask again; a [`reconnect::Reconnect`] source reopens it with backoff.
    Reconnect,
    /// The recording is over.
    End,
    /// Configuration or environment is wrong; retrying will not help.
    Fatal,
}

#[derive(Debug, Error)]
pub enum CaptureError {
    #[error("{}: camera unavailable", path.display())]
    Disconnected {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: not a V4L2 capture device ({reason})", path.display())]
    NotACamera { path: PathBuf, reason: String },
    /// The camera or recording exists but cannot be used (permission, busy, refused a setting).
    #[error("{}: cannot open", path.display())]
    Open {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// One recorded file could not be read.
    #[error("cannot read {}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: no usable capture format", path.display())]
    Format {
        path: PathBuf,
        #[source]
        source: format::FormatError,
    },
    #[error("{eye} frame is corrupt: {detail}")]
    Corrupt { eye: Eye, detail: String },
    #[error("{eye} frame is truncated ({bytes} bytes)")]
    Truncated { eye: Eye, bytes: usize },
    #[error("{eye} frame of {width}×{height} does not fit the buffers sized for {capacity} pixels")]
    FrameTooLarge {
        eye: Eye,
        width: u32,
        height: u32,
        capacity: usize,
    },
    #[error("no frame within {after:?}")]
    Timeout { after: Duration },
    #[error("end of stream")]
    EndOfStream,
    #[error("{}: no stereo pairs (`*_l.png|jpg` with a matching `*_r.*`); {missing} files without a partner", dir.display())]
    NoPairs { dir: PathBuf, missing: u64 },
    /// Every pair found is damaged (no PNG/JPEG header, unreadable, or failing to decode).
    #[error("{}: none of the {pairs} stereo pairs can be decoded", dir.display())]
    Unreadable { dir: PathBuf, pairs: usize },
}

impl CaptureError {
    pub fn recovery(&self) -> Recovery {
        match self {
            CaptureError::Corrupt { .. }
            | CaptureError::Truncated { .. }
            | CaptureError::FrameTooLarge { .. }
            | CaptureError::Timeout { .. }
            | CaptureError::Io { .. } => Recovery::Skip,
            CaptureError::Disconnected { .. } => Recovery::Reconnect,
            CaptureError::EndOfStream => Recovery::End,
            CaptureError::NotACamera { .. }
            | CaptureError::Open { .. }
            | CaptureError::Format { .. }
            | CaptureError::NoPairs { .. }
            | CaptureError::Unreadable { .. } => Recovery::Fatal,
        }
    }
}
