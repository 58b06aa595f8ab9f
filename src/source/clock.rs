//! Frame times and numbers from the source's own clock: a video's
//! container timestamps (each decoded frame's best-effort timestamp, FFmpeg's),
//! a V4L2 device's buffer timestamps, and the wall-clock time a run's frame
//! times start at ([`Timebase`], for MCAP log times and live viewers).
//!
//! A frame's `time_s` is its timestamp (seconds from the start of the
//! stream); its number (`frame` in the readings) is that time in frame
//! intervals, rounded, so a frame the container holds but the decoder lost
//! leaves a gap in the numbers and the frames after it keep their own
//! numbers (docs/design.md, "Frames and times").

/// Frames read before the first is handed on, to find a video's frame
/// interval from its timestamps (a variable-frame-rate file states its
/// average rate, not the rate its timestamps are counted in).
pub const INTERVAL_LOOKAHEAD: usize = 8;

/// How far a timestamp step may be from a whole number of the smallest step
/// (as a fraction of it) for the smallest step to count as the frame
/// interval: the container's millisecond rounding (33, 67 ms at 30 fps) is
/// 1.5% of it.
const WHOLE_STEP_TOLERANCE: f64 = 0.1;

/// The frame interval (seconds) of a stream that states `fps` and whose
/// first frames carry the timestamps `times_s`: the stated interval, unless
/// the timestamps step by a shorter one of which every step is a whole
/// multiple (frames dropped from a constant-rate stream, whose container
/// states the average rate). `1 / 30` when neither says anything.
pub fn frame_interval(fps: f64, times_s: &[f64]) -> f64 {
    let stated = (fps.is_finite() && fps > 0.0).then(|| 1.0 / fps);
    let steps: Vec<f64> = times_s.windows(2).map(|w| w[1] - w[0]).filter(|d| d.is_finite() && *d > 1e-6).collect();
    let smallest = steps.iter().copied().fold(f64::INFINITY, f64::min);
    let whole = smallest.is_finite()
        && steps.iter().all(|d| {
            let k = (d / smallest).round();
            (d - k * smallest).abs() <= WHOLE_STEP_TOLERANCE * smallest
        });
    match stated {
        Some(s) if whole && smallest < s * (1.0 - WHOLE_STEP_TOLERANCE) => smallest,
        Some(s) => s,
        None if smallest.is_finite() => smallest,
        None => 1.0 / 30.0,
    }
}

/// How close a timestamp must be to its frame's nominal time (number /
/// rate) to be taken as it: the container's timestamps are rationals that
/// OpenCV hands over as float milliseconds.
const NOMINAL_SNAP_S: f64 = 1e-6;

/// A frame's place in the stream.
#[derive(Clone, Debug, PartialEq)]
pub struct Stamp {
    /// The frame's number: its time in frame intervals, rounded, and always
    /// after the number of the frame before.
    pub index: u64,
    /// Seconds from the start of the stream.
    pub time_s: f64,
    /// Said once per stream: the timestamp was missing or not after the one
    /// before, and the frame was timed one interval after it.
    pub warning: Option<String>,
}

/// Turns each frame's timestamp into its number and time, falling back to
/// one frame interval after the frame before when a timestamp is missing or
/// does not move forward (said once).
#[derive(Clone, Debug)]
pub struct FrameClock {
    interval_s: f64,
    origin_s: Option<f64>,
    count_from_first: bool,
    last: Option<(u64, f64)>,
    warned: bool,
}

impl FrameClock {
    /// A clock of frames `interval_s` apart whose numbers count from the
    /// stream's zero time (a file: its first frame is at 0 unless the
    /// container says otherwise).
    pub fn new(interval_s: f64) -> Self {
        let interval_s = if interval_s.is_finite() && interval_s > 0.0 { interval_s } else { 1.0 / 30.0 };
        FrameClock { interval_s, origin_s: Some(0.0), count_from_first: false, last: None, warned: false }
    }

    /// A clock whose first frame is number 0 whatever its time (a live
    /// device, timed from when it was opened).
    pub fn counting_from_first(interval_s: f64) -> Self {
        FrameClock { origin_s: None, count_from_first: true, ..FrameClock::new(interval_s) }
    }

    /// The frame interval in seconds.
    pub fn interval_s(&self) -> f64 {
        self.interval_s
    }

    /// The number and time of the next frame, whose timestamp is `raw_s`
    /// (seconds; `None` or not finite when the source gave none).
    pub fn stamp(&mut self, raw_s: Option<f64>) -> Stamp {
        let raw = raw_s.filter(|t| t.is_finite() && *t >= 0.0);
        let (index, time_s, problem) = match (self.last, raw) {
            (None, Some(t)) => {
                if self.count_from_first {
                    self.origin_s = Some(t);
                }
                (self.number(t), t, None)
            }
            (None, None) => (0, 0.0, Some("has no timestamp".to_string())),
            (Some((li, lt)), Some(t)) if t > lt + 1e-9 => (self.number(t).max(li + 1), t, None),
            (Some((li, lt)), _) => {
                let why = match raw {
                    Some(t) => format!("has a timestamp ({t:.3} s) not after the frame before's ({lt:.3} s)"),
                    None => "has no timestamp".to_string(),
                };
                (li + 1, lt + self.interval_s, Some(why))
            }
        };
        // A timestamp within a microsecond of its frame's nominal time (the
        // container's rational time, rounded to ms) is that time exactly.
        let nominal = index as f64 / (1.0 / self.interval_s);
        let time_s = if problem.is_none() && (time_s - nominal).abs() < NOMINAL_SNAP_S { nominal } else { time_s };
        self.last = Some((index, time_s));
        let warning = problem.filter(|_| !std::mem::replace(&mut self.warned, true)).map(|why| {
            format!(
                "frame {index} {why}; it and any such frame after it are timed one frame interval ({:.1} ms) after the frame before",
                self.interval_s * 1000.0
            )
        });
        Stamp { index, time_s, warning }
    }

    fn number(&self, t: f64) -> u64 {
        let from = t - self.origin_s.unwrap_or(0.0);
        (from / self.interval_s).round().max(0.0) as u64
    }
}

/// Where the time of a live frame came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LiveClock {
    /// The driver's buffer timestamp on the monotonic clock (V4L2's usual
    /// `V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC`), carried over to the wall clock.
    BufferMonotonic,
    /// The driver's buffer timestamp, already on the wall clock.
    BufferWall,
    /// The wall clock when the frame was taken from the driver (no usable
    /// buffer timestamp).
    Capture,
}

/// How far a buffer timestamp may lie from "now" on its clock and still be
/// taken as that clock's: a frame waits in the driver's queue a few frame
/// intervals at most.
const BUFFER_CLOCK_WINDOW_NS: i128 = 5_000_000_000;

/// The wall-clock time (ns since the Unix epoch) of a live frame whose
/// buffer timestamp is `buffer_ms` (the V4L2 driver's `timestamp` in ms, as
/// libavdevice gives it with `timestamps=default`; 0 when there is none), taken when the
/// monotonic clock read `monotonic_now_ns` and the wall clock
/// `wall_now_ns`; and which clock it came from.
pub fn live_frame_time(buffer_ms: f64, monotonic_now_ns: u64, wall_now_ns: u64) -> (u64, LiveClock) {
    if buffer_ms.is_finite() && buffer_ms > 0.0 {
        let buffer_ns = (buffer_ms * 1e6).round() as i128;
        let age = i128::from(monotonic_now_ns) - buffer_ns;
        // A frame is stamped before it is read, give or take the clocks' reading order.
        if (-1_000_000..BUFFER_CLOCK_WINDOW_NS).contains(&age) {
            let ns = (i128::from(wall_now_ns) - age.max(0)).max(0);
            return (ns as u64, LiveClock::BufferMonotonic);
        }
        if (i128::from(wall_now_ns) - buffer_ns).abs() < BUFFER_CLOCK_WINDOW_NS {
            return (buffer_ns as u64, LiveClock::BufferWall);
        }
    }
    (wall_now_ns, LiveClock::Capture)
}

/// The monotonic clock (`CLOCK_MONOTONIC`, the clock of V4L2 buffer
/// timestamps), ns.
pub fn monotonic_now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return 0;
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The wall clock, ns since the Unix epoch.
pub fn wall_now_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// The wall-clock time at which a run's frame times (`time_s`) start: the
/// one function MCAP log times, ROS header stamps and live viewers take a
/// frame's absolute time from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Timebase {
    /// ns since the Unix epoch at `time_s = 0`.
    pub start_ns: u64,
    /// Where the start came from.
    pub origin: StartOrigin,
}

/// Where a [`Timebase`]'s start came from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StartOrigin {
    /// Nothing said: the Unix epoch (a file without a creation time).
    #[default]
    Zero,
    /// The container's creation time.
    Container,
    /// Given by the user (`read --start-time`).
    Given,
    /// The wall clock when a live device was opened.
    Live,
}

impl Timebase {
    /// A timebase starting at `start_ns` (ns since the Unix epoch).
    pub fn new(start_ns: u64, origin: StartOrigin) -> Self {
        Timebase { start_ns, origin }
    }

    /// The time of the frame at `time_s` (seconds from the start of the
    /// stream) in ns since the Unix epoch; times before the start clamp to it.
    pub fn epoch_ns(&self, time_s: f64) -> u64 {
        let offset = if time_s.is_finite() { (time_s.max(0.0) * 1e9).round() } else { 0.0 };
        self.start_ns.saturating_add(offset as u64)
    }

    /// Says where the start came from, for the summary.
    pub fn describe(&self) -> String {
        let at = format_rfc3339(self.start_ns);
        match self.origin {
            StartOrigin::Zero => format!("log times from {at} (the file holds no creation time; --start-time sets it)"),
            StartOrigin::Container => format!("log times from {at} (the file's creation time)"),
            StartOrigin::Given => format!("log times from {at} (--start-time)"),
            StartOrigin::Live => format!("log times from {at} (the wall clock)"),
        }
    }
}

/// Days from 1970-01-01 to the date (proleptic Gregorian; Howard Hinnant's
/// `days_from_civil`).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

/// `ns` since the Unix epoch as RFC 3339 UTC (`2024-05-01T12:00:00.000Z`).
pub fn format_rfc3339(ns: u64) -> String {
    let secs = (ns / 1_000_000_000) as i64;
    let (y, m, d) = civil_from_days(secs.div_euclid(86_400));
    let s = secs.rem_euclid(86_400);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{:03}Z", s / 3600, s / 60 % 60, s % 60, ns % 1_000_000_000 / 1_000_000)
}

/// A start time as given on the command line: RFC 3339
/// (`2024-05-01T12:00:00Z`, `2024-05-01 12:00:00.25+02:00`) or Unix
/// seconds (`1714564800`, `1714564800.5`); ns since the Unix epoch.
///
/// # Errors
/// When `text` is neither, lies before 1970, or after [`MAX_START_S`].
pub fn parse_start_time(text: &str) -> std::result::Result<u64, String> {
    let ns = parse_time(text)?;
    if ns / 1_000_000_000 > MAX_START_S {
        return Err(format!(
            "{text:?}: after {}, the latest time a ROS Time stamp holds (its seconds an i32; MCAP and ROS 2 messages carry it)",
            format_rfc3339(MAX_START_S * 1_000_000_000).replace(".000Z", "Z")
        ));
    }
    Ok(ns)
}

/// The latest start time taken, seconds since the Unix epoch: ROS Time's
/// `sec` is an `i32`, so its stamps end at 2038-01-19T03:14:07Z (MCAP's
/// own u64 nanoseconds would hold until 2554).
pub const MAX_START_S: u64 = i32::MAX as u64;

fn parse_time(text: &str) -> std::result::Result<u64, String> {
    let t = text.trim();
    let bad =
        || format!("{text:?}: expected RFC 3339 (e.g. 2024-05-01T12:00:00Z, or with an offset +02:00) or Unix seconds (e.g. 1714564800.5)");
    if let Ok(s) = t.parse::<f64>() {
        if !(0.0..1e10).contains(&s) {
            return Err(format!("{text:?}: Unix seconds must lie between 0 and 1e10"));
        }
        return Ok((s * 1e9).round() as u64);
    }
    let b = t.as_bytes();
    let digits = |r: std::ops::Range<usize>| -> Option<i64> {
        let s = t.get(r)?;
        s.bytes().all(|c| c.is_ascii_digit()).then(|| s.parse().ok())?
    };
    if b.len() < 20 || b[4] != b'-' || b[7] != b'-' || !matches!(b[10], b'T' | b't' | b' ') || b[13] != b':' || b[16] != b':' {
        return Err(bad());
    }
    let (y, mo, d, h, mi, s) = match (digits(0..4), digits(5..7), digits(8..10), digits(11..13), digits(14..16), digits(17..19)) {
        (Some(y), Some(mo), Some(d), Some(h), Some(mi), Some(s)) => (y, mo, d, h, mi, s),
        _ => return Err(bad()),
    };
    let mut at = 19;
    let mut frac_ns = 0i64;
    if b.get(at) == Some(&b'.') {
        let start = at + 1;
        at = start;
        while at < b.len() && b[at].is_ascii_digit() {
            at += 1;
        }
        let frac = &t[start..at];
        if frac.is_empty() {
            return Err(bad());
        }
        let padded: String = frac.chars().chain(std::iter::repeat('0')).take(9).collect();
        frac_ns = padded.parse().map_err(|_| bad())?;
    }
    let offset_s = match &t[at..] {
        "Z" | "z" => 0,
        zone if zone.len() == 6 && matches!(zone.as_bytes()[0], b'+' | b'-') && zone.as_bytes()[3] == b':' => {
            let (Some(oh), Some(om)) = (digits(at + 1..at + 3), digits(at + 4..at + 6)) else { return Err(bad()) };
            let sign = if zone.starts_with('-') { -1 } else { 1 };
            sign * (oh * 3600 + om * 60)
        }
        _ => return Err(format!("{text:?}: RFC 3339 needs a time zone: Z or an offset such as +02:00")),
    };
    let month_days = [31, if y % 4 == 0 && (y % 100 != 0 || y % 400 == 0) { 29 } else { 28 }, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31];
    if !(1..=12).contains(&mo) || d < 1 || d > month_days[(mo - 1) as usize] || h > 23 || mi > 59 || s > 60 {
        return Err(format!("{text:?}: no such date or time"));
    }
    let secs = days_from_civil(y, mo, d) * 86_400 + h * 3600 + mi * 60 + s - offset_s;
    if secs < 0 {
        return Err(format!("{text:?}: before 1970"));
    }
    // Past u64 nanoseconds (year 2554) is past any limit: saturate, do not wrap.
    Ok((secs as u64).saturating_mul(1_000_000_000).saturating_add(frac_ns as u64))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interval_is_the_stated_one_unless_the_timestamps_step_by_a_whole_fraction_of_it() {
        // Constant rate, the container's milliseconds rounded: the stated rate.
        assert_eq!(frame_interval(30.0, &[0.0, 0.033, 0.067, 0.1]), 1.0 / 30.0);
        // Every third frame dropped, the file stating the average rate (20.3 fps).
        let vfr = [0.0, 1.0 / 30.0, 3.0 / 30.0, 4.0 / 30.0, 6.0 / 30.0];
        assert!((frame_interval(20.339, &vfr) - 1.0 / 30.0).abs() < 1e-9);
        // Jittery steps (a phone) are not whole multiples of the smallest: the stated rate.
        assert_eq!(frame_interval(30.0, &[0.0, 0.030, 0.066, 0.099, 0.134]), 1.0 / 30.0);
        // No rate stated: the smallest step; nothing at all: 30 fps.
        assert!((frame_interval(0.0, &[0.0, 0.04, 0.08]) - 0.04).abs() < 1e-12);
        assert_eq!(frame_interval(f64::NAN, &[0.0]), 1.0 / 30.0);
    }

    #[test]
    fn numbers_follow_the_timestamps_and_gaps_stay_gaps() {
        let mut c = FrameClock::new(1.0 / 30.0);
        let got: Vec<(u64, f64)> =
            [0.0, 0.033, 0.067, 0.767, 1.2, 1.233].iter().map(|&t| c.stamp(Some(t))).map(|s| (s.index, s.time_s)).collect();
        assert_eq!(got.iter().map(|g| g.0).collect::<Vec<_>>(), [0, 1, 2, 23, 36, 37]);
        assert_eq!(got[4].1, 1.2);
        // Float milliseconds of a frame's exact time give that time (23 / 30 s), the
        // container's rounded milliseconds stay as they are.
        assert_eq!(got[1].1, 0.033);
        let mut c = FrameClock::new(1.0 / 30.0);
        c.stamp(Some(0.0));
        assert_eq!(c.stamp(Some(766.6666666666666 / 1000.0)).time_s, 23.0 / 30.0);
        // Two timestamps within one interval still get numbers one apart.
        let mut c = FrameClock::new(0.1);
        assert_eq!((c.stamp(Some(0.0)).index, c.stamp(Some(0.01)).index), (0, 1));
    }

    #[test]
    fn a_timestamp_that_goes_back_or_is_missing_falls_back_once_said() {
        let mut c = FrameClock::new(0.1);
        assert!(c.stamp(Some(0.0)).warning.is_none());
        assert!(c.stamp(Some(0.1)).warning.is_none());
        let back = c.stamp(Some(0.05));
        assert_eq!(back.index, 2);
        assert!((back.time_s - 0.2).abs() < 1e-12);
        let w = back.warning.expect("said");
        assert!(w.contains("frame 2") && w.contains("not after"), "{w}");
        let none = c.stamp(None);
        assert_eq!(none.index, 3);
        assert!((none.time_s - 0.3).abs() < 1e-12);
        assert!(none.warning.is_none(), "said once");
        // Forward again: the timestamp rules.
        let on = c.stamp(Some(0.7));
        assert_eq!((on.index, on.time_s), (7, 0.7));
        // A stream with no timestamps at all (every one 0) counts on at the interval.
        let mut c = FrameClock::new(0.5);
        let t: Vec<f64> = (0..4).map(|_| c.stamp(Some(0.0)).time_s).collect();
        assert_eq!(t, [0.0, 0.5, 1.0, 1.5]);
    }

    #[test]
    fn a_live_clock_counts_from_its_first_frame() {
        let mut c = FrameClock::counting_from_first(0.1);
        assert_eq!(c.stamp(Some(12.34)).index, 0);
        assert_eq!(c.stamp(Some(12.44)).index, 1);
        assert_eq!(c.stamp(Some(12.74)).index, 4);
    }

    #[test]
    fn live_frames_take_the_buffer_timestamp_on_whichever_clock_it_is() {
        let (mono, wall) = (1_000_000_000_000u64, 1_714_564_800_000_000_000u64);
        // Monotonic buffer stamp 40 ms old: the wall clock 40 ms ago.
        assert_eq!(live_frame_time((mono - 40_000_000) as f64 / 1e6, mono, wall), (wall - 40_000_000, LiveClock::BufferMonotonic));
        // A wall-clock buffer stamp is taken as it is.
        assert_eq!(live_frame_time((wall - 30_000_000) as f64 / 1e6, mono, wall).1, LiveClock::BufferWall);
        // No stamp (0 before the first frame), or one on no clock we know: the capture time.
        assert_eq!(live_frame_time(0.0, mono, wall), (wall, LiveClock::Capture));
        assert_eq!(live_frame_time(-1.0, mono, wall), (wall, LiveClock::Capture));
        assert_eq!(live_frame_time(123.0, mono, wall), (wall, LiveClock::Capture));
        assert_eq!(live_frame_time(f64::NAN, mono, wall), (wall, LiveClock::Capture));
        // The machine's monotonic clock runs and is the one V4L2 stamps with.
        let (a, b) = (monotonic_now_ns(), monotonic_now_ns());
        assert!(a > 0 && b >= a);
    }

    #[test]
    fn start_times_parse_as_rfc3339_or_unix_seconds() {
        assert_eq!(parse_start_time("2024-05-01T12:00:00Z"), Ok(1_714_564_800_000_000_000));
        assert_eq!(parse_start_time("2024-05-01T14:00:00.25+02:00"), Ok(1_714_564_800_250_000_000));
        assert_eq!(parse_start_time("2024-05-01 07:30:00-04:30"), Ok(1_714_564_800_000_000_000));
        assert_eq!(parse_start_time("1714564800.5"), Ok(1_714_564_800_500_000_000));
        assert_eq!(parse_start_time("0"), Ok(0));
        for bad in ["2024-05-01T12:00:00", "2024-02-30T00:00:00Z", "yesterday", "-5", "2024-05-01T25:00:00Z", "1e300"] {
            assert!(parse_start_time(bad).is_err(), "{bad}");
        }
        assert_eq!(format_rfc3339(1_714_564_800_250_000_000), "2024-05-01T12:00:00.250Z");
        assert_eq!(format_rfc3339(0), "1970-01-01T00:00:00.000Z");
        let tb = Timebase::new(1_000_000_000, StartOrigin::Given);
        assert_eq!((tb.epoch_ns(0.5), tb.epoch_ns(-1.0), tb.epoch_ns(f64::NAN)), (1_500_000_000, 1_000_000_000, 1_000_000_000));
    }
}
