//! One check of every number a user gives, in a flag or in a file field:
//! a [`Limits`] names the closed range the value must fall in and its
//! unit, and [`Limits::check`] refuses NaN, the infinities and anything
//! outside the range with a message that says what was allowed. The
//! command line's flags parse through it (`src/cli/numbers.rs`), and the
//! files' fields (a rig's radius, width, centre, zero offset) are checked
//! by it once read.

/// The closed range `min..=max` a number must fall in, with its unit
/// (`"m"`, `"degrees"`, or `""`) for the messages.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// The smallest value allowed.
    pub min: f64,
    /// The largest value allowed.
    pub max: f64,
    /// The unit the value is given in, for the messages.
    pub unit: &'static str,
}

/// Why a number was refused; the message says what was allowed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum NumberError {
    /// The text is no number.
    #[error("{text:?} is not a number")]
    NotNumber {
        /// The text given.
        text: String,
    },
    /// NaN or an infinity.
    #[error("{} is not a finite number (expected {})", shown(*value), range_text(limits))]
    NotFinite {
        /// The value given.
        value: f64,
        /// What was allowed.
        limits: Limits,
    },
    /// A finite value outside the range.
    #[error("{} is outside {}", shown(*value), range_text(limits))]
    OutOfRange {
        /// The value given.
        value: f64,
        /// What was allowed.
        limits: Limits,
    },
}

/// A value as the messages write it: `1e300`, not three hundred digits.
pub fn shown(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && a.is_finite() && !(1e-4..1e7).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// A bound as the messages write it: a few digits of one such as 2 pi.
fn bound(v: f64) -> String {
    let s = shown(v);
    if s.len() <= 10 {
        return s;
    }
    let short = format!("{v:.4}");
    short.trim_end_matches('0').trim_end_matches('.').to_string()
}

fn range_text(l: &Limits) -> String {
    let unit = if l.unit.is_empty() { String::new() } else { format!(" {}", l.unit) };
    format!("{} to {}{unit}", bound(l.min), bound(l.max))
}

impl Limits {
    /// The range `min..=max` in `unit`.
    pub const fn new(min: f64, max: f64, unit: &'static str) -> Self {
        Limits { min, max, unit }
    }

    /// `value` when it is finite and within the range.
    ///
    /// # Errors
    /// [`NumberError::NotFinite`] for NaN and the infinities,
    /// [`NumberError::OutOfRange`] for a finite value outside the range.
    pub fn check(&self, value: f64) -> Result<f64, NumberError> {
        if !value.is_finite() {
            return Err(NumberError::NotFinite { value, limits: *self });
        }
        if !(self.min..=self.max).contains(&value) {
            return Err(NumberError::OutOfRange { value, limits: *self });
        }
        Ok(value)
    }

    /// Parses `text` (surrounding white space allowed) and checks it.
    ///
    /// # Errors
    /// [`NumberError::NotNumber`] when the text is no number, else as [`Limits::check`].
    pub fn parse(&self, text: &str) -> Result<f64, NumberError> {
        let value = text.trim().parse::<f64>().map_err(|_| NumberError::NotNumber { text: text.to_string() })?;
        self.check(value)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_refuse_what_is_not_finite_or_outside() {
        let l = Limits::new(1e-3, 10.0, "m");
        assert_eq!(l.check(0.055), Ok(0.055));
        assert_eq!(l.check(10.0), Ok(10.0));
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, 1e-300, 0.0, -1.0] {
            assert!(l.check(v).is_err(), "{v}");
        }
        assert_eq!(l.check(1e300).unwrap_err().to_string(), "1e300 is outside 0.001 to 10 m");
        assert!(l.parse("NaN").unwrap_err().to_string().contains("not a finite number"));
        assert!(l.parse("abc").unwrap_err().to_string().contains("not a number"));
        assert_eq!(l.parse(" 2 "), Ok(2.0));
        let turn = Limits::new(-std::f64::consts::TAU, std::f64::consts::TAU, "radians");
        assert_eq!(turn.check(7.0).unwrap_err().to_string(), "7 is outside -6.2832 to 6.2832 radians");
    }
}
