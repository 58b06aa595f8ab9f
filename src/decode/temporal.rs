//! Temporal filtering of a wheel's angle over the frames of a video: a
//! forward hidden-Markov filter over the decoder's shifts (issue 4, "past
//! the paper"). The state is the wheel angle on the decoder's grid of `p K`
//! bins; each frame's correlation scores become a log-likelihood over the
//! bins ([`crate::decode::Decoder::log_likelihood`]); between frames the
//! angle moves by the wheel's recent rate, give or take what the wheel can
//! accelerate in a frame. The update is max-product (the forward pass of
//! Viterbi), so the estimate of each frame uses only the frames before it
//! and works live.
//!
//! When the frames are unrelated (a shuffled image set, a robot that was
//! out of view for long) the motion model is wrong; [`AngleFilter::reset`]
//! forgets, and the pipeline resets a wheel's filter whenever its robot is
//! lost.

/// Log-posterior values kept below the maximum: older evidence is capped
/// here so that a filter locked on a wrong angle can still be pulled off it.
const FLOOR: f32 = 40.0;

/// A wheel-angle filter on a grid of `bins` bins a turn.
#[derive(Clone, Debug)]
pub struct AngleFilter {
    bins: usize,
    /// Largest movement between frames while the rate is unknown (bins).
    max_step: usize,
    /// Largest change of the per-frame movement between frames (bins).
    max_accel: usize,
    log_post: Vec<f32>,
    prior: Vec<f32>,
    /// The prediction's buffer ([`window_max`]).
    block: Vec<f32>,
    last: Option<f64>,
    rate: Option<f64>,
    /// The last update's estimate left the motion's prediction.
    jumped: bool,
}

impl AngleFilter {
    /// A filter of `bins` bins a turn allowing `max_step` bins of movement
    /// between frames before the rate is known, and `max_accel` bins of
    /// change of movement after.
    pub fn new(bins: usize, max_step: usize, max_accel: usize) -> Self {
        AngleFilter {
            bins: bins.max(1),
            max_step,
            max_accel,
            log_post: Vec::new(),
            prior: Vec::new(),
            block: Vec::new(),
            last: None,
            rate: None,
            jumped: false,
        }
    }

    /// Forgets everything (the next frame starts afresh).
    pub fn reset(&mut self) {
        self.log_post.clear();
        self.last = None;
        self.rate = None;
        self.jumped = false;
    }

    /// Whether the last update's estimate left the motion's prediction
    /// (the frame's evidence overruled it): the estimate and the motion
    /// cannot both be right, so a reading there is not to be trusted.
    pub fn jumped(&self) -> bool {
        self.jumped
    }

    /// The wheel's movement between the last two frames (bins a frame,
    /// smoothed), once the filter has followed it.
    pub fn rate(&self) -> Option<f64> {
        self.rate
    }

    /// Where the wheel is expected in the next frame (bins): the last
    /// estimate moved on by the rate, once the filter follows the wheel.
    pub fn predicted(&self) -> Option<f64> {
        let last = self.last.filter(|_| self.is_tracking())?;
        Some((last + self.rate.unwrap_or(0.0)).rem_euclid(self.bins as f64))
    }

    /// Whether the filter has evidence from earlier frames.
    pub fn is_tracking(&self) -> bool {
        !self.log_post.is_empty()
    }

    /// Adds one frame's log-likelihood over the bins (bin `i` is the angle
    /// `2 pi i / bins`) and returns the filtered angle in bins, refined
    /// between bins, with a confidence in `[0, 1]` (the posterior margin to
    /// the best bin more than `bins / K`-ish away, scaled like the decoder's).
    /// `None`, the filter unchanged, when `log_likelihood` does not hold one
    /// value a bin.
    pub fn update(&mut self, log_likelihood: &[f32]) -> Option<(f64, f64)> {
        let n = self.bins;
        if log_likelihood.len() != n {
            return None;
        }
        if self.log_post.is_empty() {
            self.log_post = log_likelihood.to_vec();
        } else {
            // Prediction: the best predecessor within the motion window.
            let (centre, half) = match self.rate {
                Some(r) => (r.round() as i64, self.max_accel as i64),
                None => (0, self.max_step as i64),
            };
            window_max(
                &self.log_post,
                (-centre - half).rem_euclid(n as i64) as usize,
                (2 * half + 1) as usize,
                &mut self.prior,
                &mut self.block,
            );
            for ((p, prior), ll) in self.log_post.iter_mut().zip(&self.prior).zip(log_likelihood) {
                *p = prior + ll;
            }
        }
        let top = self.log_post.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        self.log_post.iter_mut().for_each(|v| *v = (*v - top).max(-FLOOR));
        let (best, _) = self.log_post.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap_or((0, &0.0));
        let (l, c, r) = (self.log_post[(best + n - 1) % n], self.log_post[best], self.log_post[(best + 1) % n]);
        let denom = l - 2.0 * c + r;
        let delta = if denom < 0.0 { f64::from((0.5 * (l - r) / denom).clamp(-0.5, 0.5)) } else { 0.0 };
        let estimate = (best as f64 + delta).rem_euclid(n as f64);
        // Confidence: how far below the peak the best distant bin lies, on a
        // scale where 10 nats (e^-10) counts as certain.
        let near = (n / 40).max(2);
        let far = super::max_beyond(&self.log_post, best, near);
        let confidence = f64::from((-far / 10.0).clamp(0.0, 1.0));
        let predicted = self.predicted();
        self.jumped = predicted.is_some_and(|p| {
            let off = (estimate - p).rem_euclid(n as f64);
            let reach = if self.rate.is_some() { self.max_accel } else { self.max_step };
            off.min(n as f64 - off) > (reach + 1) as f64
        });
        if let Some(last) = self.last {
            // The rate from steps the motion model allows; a jump (the
            // evidence overruled the prediction) says nothing about it.
            let step = (estimate - last + n as f64 / 2.0).rem_euclid(n as f64) - n as f64 / 2.0;
            if step.abs() <= self.max_step as f64 {
                self.rate = Some(match self.rate {
                    Some(r) => 0.5 * r + 0.5 * step,
                    None => step,
                });
            } else {
                self.rate = None;
            }
        }
        self.last = Some(estimate);
        Some((estimate, confidence))
    }
}

/// The maximum of every `width` cyclically consecutive values of `v`,
/// the window of `out[b]` starting at `v[(b + start) % n]` (every value's
/// maximum for a window of `n` or more), into `out`. Van Herk's and Gil and
/// Werman's running maxima over blocks of `width` (`block` holds the
/// backward ones): three comparisons a value, whatever the width, where a
/// window's own scan takes `width`; the maximum is exact, so the values are
/// the scan's.
fn window_max(v: &[f32], start: usize, width: usize, out: &mut Vec<f32>, block: &mut Vec<f32>) {
    let n = v.len();
    out.clear();
    if n == 0 {
        return;
    }
    if width >= n {
        let top = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        out.resize(n, top);
        return;
    }
    let width = width.max(1);
    // The values from `start` on, cyclically, long enough for the last
    // window: value `i` is `v[(i + start) % n]`, its index kept by wrapping.
    let len = n + width - 1;
    // Backward maxima within each block: from `i` to its block's end.
    block.clear();
    block.resize(len, f32::NEG_INFINITY);
    let mut j = (len - 1 + start) % n;
    for i in (0..len).rev() {
        let end = i % width == width - 1 || i == len - 1;
        block[i] = if end { v[j] } else { v[j].max(block[i + 1]) };
        j = if j == 0 { n - 1 } else { j - 1 };
    }
    // Forward maxima, from a block's start to `i`, met with the backward
    // ones: the window `b..b + width` is the end of one block and the start
    // of the next.
    let mut forward = f32::NEG_INFINITY;
    out.reserve(n);
    let mut j = start % n;
    for i in 0..len {
        forward = if i.is_multiple_of(width) { v[j] } else { forward.max(v[j]) };
        j = if j + 1 == n { 0 } else { j + 1 };
        if i + 1 >= width {
            let b = i + 1 - width;
            out.push(if b.is_multiple_of(width) { block[b] } else { block[b].max(forward) });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A peaked log-likelihood at `at` with a decoy at `decoy` (height `h`).
    fn ll(n: usize, at: f64, decoy: Option<(usize, f32)>) -> Vec<f32> {
        (0..n)
            .map(|b| {
                let d = (b as f64 - at + n as f64 / 2.0).rem_euclid(n as f64) - n as f64 / 2.0;
                let mut v = (-d * d / 2.0) as f32 * 2.0;
                if let Some((c, h)) = decoy {
                    let e = b as i64 - c as i64;
                    v = v.max(h - (e * e) as f32);
                }
                v
            })
            .collect()
    }

    #[test]
    fn the_confidence_is_the_margin_to_the_best_bin_more_than_a_fortieth_away() {
        // Against every bin's cyclic distance from the peak, with the peak
        // at each end of the turn and in the middle, and turns too short
        // to leave any bin far enough.
        let mut state = 11u64;
        for (n, peak) in [(510, 0), (510, 509), (510, 255), (120, 3), (5, 2), (4, 0), (1, 0)] {
            let ll: Vec<f32> = (0..n)
                .map(|b| {
                    state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    if b == peak {
                        0.0
                    } else {
                        -1.0 - (state >> 40) as f32 / 1e6
                    }
                })
                .collect();
            let mut filter = AngleFilter::new(n, 8, 1);
            let (_, confidence) = filter.update(&ll).unwrap();
            let near = (n / 40).max(2);
            let far = (0..n)
                .filter(|&b| {
                    let d = (b + n - peak) % n;
                    d.min(n - d) > near
                })
                .map(|b| ll[b].max(-FLOOR))
                .fold(f32::NEG_INFINITY, f32::max);
            assert_eq!(confidence, f64::from((-far / 10.0).clamp(0.0, 1.0)), "{n} bins, peak {peak}");
        }
    }

    #[test]
    fn the_running_window_maximum_is_every_windows_own_scan() {
        // Against the scan of each window, for windows shorter than a
        // block, as long as one, longer, and past the whole turn.
        let mut state = 7u64;
        let v: Vec<f32> = (0..97)
            .map(|_| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (state >> 40) as f32 / 1e3 - 8.0
            })
            .collect();
        let n = v.len();
        let (mut out, mut block) = (Vec::new(), Vec::new());
        for width in [1, 2, 3, 7, 49, 96, 97, 200] {
            for start in [0, 1, 5, 50, 96, 300] {
                window_max(&v, start, width, &mut out, &mut block);
                let want: Vec<f32> =
                    (0..n).map(|b| (0..width.min(n)).map(|d| v[(b + start + d) % n]).fold(f32::NEG_INFINITY, f32::max)).collect();
                assert_eq!(out, want, "width {width}, start {start}");
            }
        }
    }

    #[test]
    fn a_likelihood_of_the_wrong_length_is_refused_and_changes_nothing() {
        let mut f = AngleFilter::new(850, 8, 1);
        assert!(f.update(&[0.0; 10]).is_none());
        assert!(!f.is_tracking());
    }

    #[test]
    fn follows_a_turning_wheel_through_decoys() {
        let n = 510;
        let mut f = AngleFilter::new(n, 30, 4);
        let mut angle = 100.0;
        for frame in 0..40 {
            angle = (angle + 4.5f64).rem_euclid(n as f64);
            // Every third frame a decoy far away scores higher than the truth.
            let decoy = (frame % 3 == 2).then_some((((angle as usize) + 200) % n, 6.0));
            let (est, conf) = f.update(&ll(n, angle, decoy)).unwrap();
            let err = (est - angle + n as f64 / 2.0).rem_euclid(n as f64) - n as f64 / 2.0;
            if frame >= 2 {
                assert!(err.abs() < 1.0, "frame {frame}: estimate {est} for {angle}");
                assert!(conf > 0.5, "frame {frame}: confidence {conf}");
            }
        }
    }

    #[test]
    fn a_single_frame_is_its_own_likelihood_and_reset_forgets() {
        let n = 100;
        let mut f = AngleFilter::new(n, 10, 2);
        let (est, _) = f.update(&ll(n, 42.3, None)).unwrap();
        assert!((est - 42.3).abs() < 0.1, "{est}");
        assert!(f.is_tracking());
        f.reset();
        assert!(!f.is_tracking());
        // After a reset a far jump is taken at once.
        let (est, _) = f.update(&ll(n, 90.0, None)).unwrap();
        assert!((est - 90.0).abs() < 0.1, "{est}");
    }

    #[test]
    fn a_wrong_lock_is_left_when_the_evidence_insists() {
        let n = 200;
        let mut f = AngleFilter::new(n, 5, 2);
        for _ in 0..5 {
            f.update(&ll(n, 50.0, None));
        }
        // The wheel was really elsewhere (a slip the model does not allow).
        let mut last = 0.0;
        for _ in 0..30 {
            last = f.update(&ll(n, 150.0, None)).unwrap().0;
        }
        assert!((last - 150.0).abs() < 1.0, "{last}");
    }
}
