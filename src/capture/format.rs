//! Choosing the camera format: which pixel format, size and frame rate to ask a device for, from
//! what it says it offers. Pure, so it is tested against fake capability lists.
//!
//! The size must match exactly (the calibration holds for one resolution); the rate within 1 %
//! (UVC reports intervals in 100 ns units, so 30 fps is 333333/10000000 s).

use std::fmt::{self, Write};
use thiserror::Error;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PixelFormat {
    /// Motion JPEG: small frames, so two cameras fit one USB 2 bus at 720p30.
    Mjpeg,
    /// Packed 4:2:2 Y′CbCr: no decode cost, but ~55 MB/s per camera at 720p30.
    Yuyv,
}

impl PixelFormat {
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            PixelFormat::Mjpeg => *b"MJPG",
            PixelFormat::Yuyv => *b"YUYV",
        }
    }

    pub fn from_fourcc(fourcc: [u8; 4]) -> Option<Self> {
        match &fourcc {
            b"MJPG" | b"JPEG" => Some(PixelFormat::Mjpeg),
            b"YUYV" => Some(PixelFormat::Yuyv),
            _ => None,
        }
    }
}

impl fmt::Display for PixelFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            PixelFormat::Mjpeg => "MJPEG",
            PixelFormat::Yuyv => "YUYV",
        })
    }
}

/// A frame interval, seconds = num/den.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Interval {
    pub num: u32,
    pub den: u32,
}

impl Interval {
    pub fn fps(self) -> f64 {
        if self.num == 0 {
            0.0
        } else {
            self.den as f64 / self.num as f64
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SizeOffer {
    Discrete {
        width: u32,
        height: u32,
    },
    /// A range; also how drivers report continuous sizes (step 1).
    Stepwise {
        min: (u32, u32),
        max: (u32, u32),
        step: (u32, u32),
    },
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RateOffer {
    Discrete(Interval),
    /// Intervals from `min` (fastest) to `max` (slowest).
    Stepwise {
        min: Interval,
        max: Interval,
    },
}

/// What a device offers for one pixel format at one size.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SizeRates {
    pub size: SizeOffer,
    pub rates: Vec<RateOffer>,
}

/// What a device offers for one pixel format.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FormatOffer {
    pub fourcc: [u8; 4],
    pub sizes: Vec<SizeRates>,
}

/// Frame rates a source may be asked for (frames per second): `--source` rates and the rate a
/// replay's `stream.json` declares; the same range bounds `bench pipeline --rate`.
pub const FPS_RANGE: std::ops::RangeInclusive<f64> = 0.1..=1000.0;

/// The request: `format: None` prefers MJPEG and falls back to YUYV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FormatRequest {
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    pub format: Option<PixelFormat>,
}

/// What to set on the device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Negotiated {
    pub format: PixelFormat,
    pub width: u32,
    pub height: u32,
    pub interval: Interval,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum FormatError {
    #[error("offers neither MJPEG nor YUYV; it offers {offered}")]
    NoUsableFormat { offered: String },
    #[error("does not offer {format}; it offers {offered}")]
    FormatMissing { format: PixelFormat, offered: String },
    #[error("does not offer {width}x{height} in {format}; it offers {offered}")]
    SizeMissing {
        format: PixelFormat,
        width: u32,
        height: u32,
        offered: String,
    },
    #[error("does not offer {fps} fps at {width}x{height} in {format}; it offers {offered}")]
    RateMissing {
        format: PixelFormat,
        width: u32,
        height: u32,
        fps: f64,
        offered: String,
    },
    #[error("was asked for {asked} and set {got}")]
    NotApplied { asked: String, got: String },
}

/// Picks the format to set, or says what the device offers instead.
pub fn negotiate(offers: &[FormatOffer], req: &FormatRequest) -> Result<Negotiated, FormatError> {
    let candidates: &[PixelFormat] = match &req.format {
        Some(f) => std::slice::from_ref(f),
        None => &[PixelFormat::Mjpeg, PixelFormat::Yuyv],
    };
    let usable: Vec<(PixelFormat, &FormatOffer)> = candidates
        .iter()
        .filter_map(|&f| {
            offers
                .iter()
                .find(|o| PixelFormat::from_fourcc(o.fourcc) == Some(f))
                .map(|o| (f, o))
        })
        .collect();
    if usable.is_empty() {
        let offered = list_fourccs(offers);
        return Err(match req.format {
            Some(format) => FormatError::FormatMissing { format, offered },
            None => FormatError::NoUsableFormat { offered },
        });
    }
    let mut first_error = None;
    for (format, offer) in usable {
        match negotiate_one(format, offer, req) {
            Ok(n) => return Ok(n),
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    Err(first_error.expect("at least one usable format was tried"))
}

fn negotiate_one(
    format: PixelFormat,
    offer: &FormatOffer,
    req: &FormatRequest,
) -> Result<Negotiated, FormatError> {
    let sizes: Vec<&SizeRates> = offer
        .sizes
        .iter()
        .filter(|s| size_matches(&s.size, req.width, req.height))
        .collect();
    if sizes.is_empty() {
        return Err(FormatError::SizeMissing {
            format,
            width: req.width,
            height: req.height,
            offered: list_sizes(offer),
        });
    }
    let rates: Vec<&RateOffer> = sizes.iter().flat_map(|s| &s.rates).collect();
    rates
        .iter()
        .find_map(|r| rate_matches(r, req.fps))
        .map(|interval| Negotiated {
            format,
            width: req.width,
            height: req.height,
            interval,
        })
        .ok_or_else(|| FormatError::RateMissing {
            format,
            width: req.width,
            height: req.height,
            fps: req.fps,
            offered: list_rates(&rates),
        })
}

/// Checks what the driver actually set (drivers silently adjust requests they cannot meet).
pub fn check_applied(want: &Negotiated, fourcc: [u8; 4], width: u32, height: u32) -> Result<(), FormatError> {
    if fourcc == want.format.fourcc() && width == want.width && height == want.height {
        return Ok(());
    }
    Err(FormatError::NotApplied {
        asked: format!("{}x{} {}", want.width, want.height, want.format),
        got: format!("{width}x{height} {}", fourcc_str(fourcc)),
    })
}

fn size_matches(size: &SizeOffer, w: u32, h: u32) -> bool {
    match *size {
        SizeOffer::Discrete { width, height } => (width, height) == (w, h),
        SizeOffer::Stepwise { min, max, step } => {
            let on_grid =
                |v: u32, lo: u32, hi: u32, st: u32| v >= lo && v <= hi && (v - lo).is_multiple_of(st.max(1));
            on_grid(w, min.0, max.0, step.0) && on_grid(h, min.1, max.1, step.1)
        }
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 0.01 * b
}

fn rate_matches(rate: &RateOffer, fps: f64) -> Option<Interval> {
    match *rate {
        RateOffer::Discrete(i) => close(i.fps(), fps).then_some(i),
        // the slowest interval `max` is the lowest rate
        RateOffer::Stepwise { min, max } => {
            (fps >= max.fps() * 0.99 && fps <= min.fps() * 1.01).then(|| Interval {
                num: 1_000_000,
                den: (fps * 1e6).round() as u32,
            })
        }
    }
}

fn fourcc_str(fourcc: [u8; 4]) -> String {
    fourcc
        .iter()
        .map(|&b| if b.is_ascii_graphic() { b as char } else { '?' })
        .collect()
}

fn list_fourccs(offers: &[FormatOffer]) -> String {
    if offers.is_empty() {
        return "no formats".into();
    }
    offers
        .iter()
        .map(|o| fourcc_str(o.fourcc))
        .collect::<Vec<_>>()
        .join(", ")
}

fn list_sizes(offer: &FormatOffer) -> String {
    let mut s = String::new();
    for (i, size) in offer.sizes.iter().enumerate() {
        if i > 0 {
            s.push_str(", ");
        }
        let _ = match size.size {
            SizeOffer::Discrete { width, height } => write!(s, "{width}x{height}"),
            SizeOffer::Stepwise { min, max, step } => {
                write!(
                    s,
                    "{}x{} to {}x{} in steps of {}x{}",
                    min.0, min.1, max.0, max.1, step.0, step.1
                )
            }
        };
    }
    if s.is_empty() {
        s.push_str("no sizes");
    }
    s
}

fn list_rates(rates: &[&RateOffer]) -> String {
    let mut s = String::new();
    for (i, rate) in rates.iter().enumerate() {
        if i > 0 {
            s.push_str(", ");
        }
        let _ = match **rate {
            RateOffer::Discrete(iv) => write!(s, "{} fps", trim(iv.fps())),
            RateOffer::Stepwise { min, max } => {
                write!(s, "{} to {} fps", trim(max.fps()), trim(min.fps()))
            }
        };
    }
    if s.is_empty() {
        s.push_str("no frame rates");
    }
    s
}

/// 30.0003 → "30", 7.5 → "7.5".
fn trim(fps: f64) -> String {
    let r = (fps * 100.0).round() / 100.0;
    format!("{r}")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uvc(n: u32) -> RateOffer {
        // UVC: interval in 100 ns units
        RateOffer::Discrete(Interval {
            num: 10_000_000 / n,
            den: 10_000_000,
        })
    }

    fn size(width: u32, height: u32, fps: &[u32]) -> SizeRates {
        SizeRates {
            size: SizeOffer::Discrete { width, height },
            rates: fps.iter().map(|&f| uvc(f)).collect(),
        }
    }

    /// A typical UVC webcam: MJPEG up to 1080p30, YUYV only 640x480 at 30 and 720p at 10.
    fn webcam() -> Vec<FormatOffer> {
        vec![
            FormatOffer {
                fourcc: *b"YUYV",
                sizes: vec![size(640, 480, &[30, 15]), size(1280, 720, &[10, 5])],
            },
            FormatOffer {
                fourcc: *b"MJPG",
                sizes: vec![
                    size(640, 480, &[30]),
                    size(1280, 720, &[30, 15]),
                    size(1920, 1080, &[30]),
                ],
            },
        ]
    }

    fn req(width: u32, height: u32, fps: f64, format: Option<PixelFormat>) -> FormatRequest {
        FormatRequest {
            width,
            height,
            fps,
            format,
        }
    }

    #[test]
    fn prefers_mjpeg_and_keeps_the_drivers_interval() {
        let n = negotiate(&webcam(), &req(1280, 720, 30.0, None)).unwrap();
        assert_eq!(n.format, PixelFormat::Mjpeg);
        assert_eq!((n.width, n.height), (1280, 720));
        assert_eq!(
            n.interval,
            Interval {
                num: 333_333,
                den: 10_000_000
            }
        );
    }

    #[test]
    fn falls_back_to_yuyv_when_only_yuyv_has_the_mode() {
        let cam = vec![webcam()[0].clone()];
        let n = negotiate(&cam, &req(640, 480, 15.0, None)).unwrap();
        assert_eq!(n.format, PixelFormat::Yuyv);
    }

    #[test]
    fn missing_size_names_the_sizes_on_offer() {
        let e = negotiate(&webcam(), &req(800, 600, 30.0, Some(PixelFormat::Mjpeg))).unwrap_err();
        assert_eq!(
            e.to_string(),
            "does not offer 800x600 in MJPEG; it offers 640x480, 1280x720, 1920x1080"
        );
    }

    #[test]
    fn missing_rate_names_the_rates_at_that_size() {
        let e = negotiate(&webcam(), &req(1280, 720, 30.0, Some(PixelFormat::Yuyv))).unwrap_err();
        assert_eq!(
            e.to_string(),
            "does not offer 30 fps at 1280x720 in YUYV; it offers 10 fps, 5 fps"
        );
    }

    #[test]
    fn with_no_preference_the_first_error_is_mjpegs() {
        let e = negotiate(&webcam(), &req(1280, 720, 60.0, None)).unwrap_err();
        assert!(
            e.to_string().contains("in MJPEG; it offers 30 fps, 15 fps"),
            "{e}"
        );
    }

    #[test]
    fn unusable_devices_list_their_fourccs() {
        let grey = vec![FormatOffer {
            fourcc: *b"GREY",
            sizes: vec![size(640, 480, &[30])],
        }];
        let e = negotiate(&grey, &req(640, 480, 30.0, None)).unwrap_err();
        assert_eq!(e.to_string(), "offers neither MJPEG nor YUYV; it offers GREY");
        let e = negotiate(&webcam()[..1], &req(640, 480, 30.0, Some(PixelFormat::Mjpeg))).unwrap_err();
        assert_eq!(e.to_string(), "does not offer MJPEG; it offers YUYV");
        let e = negotiate(&[], &req(640, 480, 30.0, None)).unwrap_err();
        assert!(e.to_string().ends_with("it offers no formats"));
    }

    #[test]
    fn stepwise_sizes_and_rates_match_on_their_grid() {
        let cam = vec![FormatOffer {
            fourcc: *b"YUYV",
            sizes: vec![SizeRates {
                size: SizeOffer::Stepwise {
                    min: (320, 240),
                    max: (1920, 1080),
                    step: (16, 8),
                },
                rates: vec![RateOffer::Stepwise {
                    min: Interval { num: 1, den: 60 },
                    max: Interval { num: 1, den: 5 },
                }],
            }],
        }];
        let n = negotiate(&cam, &req(1280, 720, 25.0, None)).unwrap();
        assert_eq!(n.interval.fps(), 25.0);
        let e = negotiate(&cam, &req(1283, 720, 25.0, None)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "does not offer 1283x720 in YUYV; it offers 320x240 to 1920x1080 in steps of 16x8"
        );
        let e = negotiate(&cam, &req(1280, 720, 90.0, None)).unwrap_err();
        assert!(e.to_string().ends_with("it offers 5 to 60 fps"), "{e}");
    }

    #[test]
    fn an_adjusted_format_is_reported() {
        let want = negotiate(&webcam(), &req(1280, 720, 30.0, None)).unwrap();
        assert!(check_applied(&want, *b"MJPG", 1280, 720).is_ok());
        let e = check_applied(&want, *b"YUYV", 640, 480).unwrap_err();
        assert_eq!(e.to_string(), "was asked for 1280x720 MJPEG and set 640x480 YUYV");
    }
}
