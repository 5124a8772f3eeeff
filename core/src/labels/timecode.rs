//! Time codes and the one rule that turns a time into a frame index.
//!
//! The VLM speaks in `mm:ss.ff` (minutes, seconds, hundredths); the data speaks in frames.
//! [`parse_timecode`] reads the canonical form and the forms VLMs actually write;
//! [`format_timecode`] writes the canonical one; [`time_to_frame`] and [`frame_to_time`]
//! convert at any frame rate.
//!
//! **Rounding rule.** Frame `k` is stamped `k / fps`. A time maps to the frame whose stamp is
//! nearest; a time exactly half-way between two stamps goes to the earlier frame. A segment's
//! start and end times both map this way, and both frames are inclusive. Formatting a frame's
//! stamp to hundredths and reading it back gives the same frame for any rate below 100 fps.

use std::fmt;

/// The control rate of the paper's demonstrations (GELLO teleoperation of a Franka).
pub const DEFAULT_FPS: f64 = 20.0;

/// How a time code was written. Everything but [`TimeForm::ColonHundredths`] and
/// [`TimeForm::FrameNumber`] is unambiguous.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeForm {
    /// `mm:ss.ff`, or `m:ss.f` and other digit counts.
    MinutesSeconds,
    /// `hh:mm:ss.ff`.
    HoursMinutesSeconds,
    /// `mm:ss:ff`: a colon where the decimal point belongs (read as hundredths).
    ColonHundredths,
    /// `ss.ff` or a plain number of seconds.
    Seconds,
    /// `frame 45`, `f45` or `#45`: a frame number, not a time.
    FrameNumber,
}

/// A parsed time code: seconds, or a frame number when the text named a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParsedTime {
    /// Seconds from the start of the video; for [`TimeForm::FrameNumber`] the frame number.
    pub value: f64,
    /// How it was written.
    pub form: TimeForm,
}

/// A time code that could not be read.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TimecodeError {
    /// The text as given.
    pub text: String,
    /// Why it could not be read.
    pub reason: String,
}

impl fmt::Display for TimecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "cannot read time \"{}\": {} (expected mm:ss.ff, e.g. 01:05.25)", self.text, self.reason)
    }
}

impl std::error::Error for TimecodeError {}

fn fail(text: &str, reason: impl Into<String>) -> TimecodeError {
    TimecodeError { text: text.to_string(), reason: reason.into() }
}

/// Reads a time code.
///
/// Accepted: `mm:ss.ff` (canonical), `m:ss.f`, `ss.ff`, plain seconds (`12`, `12.5`, `12.5s`),
/// `hh:mm:ss.ff`, `mm:ss:ff` (read as hundredths), and frame numbers (`frame 45`, `f45`, `#45`).
///
/// ```
/// use volt_core::labels::timecode::{parse_timecode, TimeForm};
/// let t = parse_timecode("01:05.25").unwrap();
/// assert_eq!((t.value, t.form), (65.25, TimeForm::MinutesSeconds));
/// assert_eq!(parse_timecode("00:03:50").unwrap().value, 3.5);
/// ```
pub fn parse_timecode(text: &str) -> Result<ParsedTime, TimecodeError> {
    let trimmed = text.trim();
    if trimmed.is_empty() {
        return Err(fail(text, "it is empty"));
    }
    let lower = trimmed.to_ascii_lowercase();
    if let Some(number) = frame_number_text(&lower) {
        let frame: u64 = number.trim().parse().map_err(|_| fail(text, "a frame number must be a whole number"))?;
        return Ok(ParsedTime { value: frame as f64, form: TimeForm::FrameNumber });
    }
    let body = strip_seconds_suffix(&lower);
    let fields: Vec<&str> = body.split(':').map(str::trim).collect();
    match fields.as_slice() {
        [seconds] => Ok(ParsedTime { value: seconds_field(text, seconds, false)?, form: TimeForm::Seconds }),
        [minutes, seconds] => Ok(ParsedTime {
            value: whole_field(text, minutes, "minutes")? * 60.0 + seconds_field(text, seconds, true)?,
            form: TimeForm::MinutesSeconds,
        }),
        [first, second, third] if third.contains('.') => Ok(ParsedTime {
            value: whole_field(text, first, "hours")? * 3600.0
                + below_sixty(text, whole_field(text, second, "minutes")?, "minutes")? * 60.0
                + seconds_field(text, third, true)?,
            form: TimeForm::HoursMinutesSeconds,
        }),
        [minutes, seconds, hundredths] => {
            if hundredths.is_empty() || hundredths.len() > 2 || !hundredths.bytes().all(|b| b.is_ascii_digit()) {
                return Err(fail(text, "the last field of mm:ss:ff must be one or two digits"));
            }
            let fraction: f64 = format!("0.{hundredths}").parse().map_err(|_| fail(text, "bad fraction"))?;
            Ok(ParsedTime {
                value: whole_field(text, minutes, "minutes")? * 60.0
                    + below_sixty(text, whole_field(text, seconds, "seconds")?, "seconds")?
                    + fraction,
                form: TimeForm::ColonHundredths,
            })
        }
        _ => Err(fail(text, "too many ':' fields")),
    }
}

fn frame_number_text(lower: &str) -> Option<&str> {
    for prefix in ["frame:", "frame", "#", "f"] {
        if let Some(rest) = lower.strip_prefix(prefix) {
            let rest = rest.trim_start();
            if !rest.is_empty() && rest.bytes().all(|b| b.is_ascii_digit()) {
                return Some(rest);
            }
        }
    }
    None
}

fn strip_seconds_suffix(lower: &str) -> &str {
    for suffix in ["seconds", "second", "secs", "sec", "s"] {
        if let Some(rest) = lower.strip_suffix(suffix) {
            if rest.trim_end().ends_with(|c: char| c.is_ascii_digit()) {
                return rest.trim_end();
            }
        }
    }
    lower
}

fn whole_field(text: &str, field: &str, name: &str) -> Result<f64, TimecodeError> {
    if field.is_empty() || !field.bytes().all(|b| b.is_ascii_digit()) {
        return Err(fail(text, format!("the {name} field \"{field}\" is not a whole number")));
    }
    field.parse::<f64>().map_err(|_| fail(text, format!("the {name} field is not a number")))
}

fn below_sixty(text: &str, value: f64, name: &str) -> Result<f64, TimecodeError> {
    if value >= 60.0 {
        return Err(fail(text, format!("{name} must be below 60")));
    }
    Ok(value)
}

/// Seconds with an optional fraction. After a minutes field the value must be below 60.
fn seconds_field(text: &str, field: &str, after_minutes: bool) -> Result<f64, TimecodeError> {
    let well_formed = !field.is_empty()
        && field.bytes().all(|b| b.is_ascii_digit() || b == b'.')
        && field.bytes().filter(|&b| b == b'.').count() <= 1
        && field.bytes().any(|b| b.is_ascii_digit());
    if !well_formed {
        return Err(fail(text, format!("\"{field}\" is not a number of seconds")));
    }
    let value: f64 = field.parse().map_err(|_| fail(text, "not a number"))?;
    if after_minutes {
        below_sixty(text, value, "seconds")
    } else {
        Ok(value)
    }
}

/// Writes `seconds` as `mm:ss.ff`, rounded to the nearest hundredth. Minutes grow past 59
/// rather than switching to hours (`75:00.00`), so the form stays the one the prompt asks for.
/// Negative or non-finite input is written as `00:00.00`.
///
/// ```
/// assert_eq!(volt_core::labels::timecode::format_timecode(65.254), "01:05.25");
/// ```
pub fn format_timecode(seconds: f64) -> String {
    let hundredths = if seconds.is_finite() && seconds > 0.0 { (seconds * 100.0).round() as u64 } else { 0 };
    format!("{:02}:{:02}.{:02}", hundredths / 6000, (hundredths % 6000) / 100, hundredths % 100)
}

/// The frame whose stamp is nearest to `seconds` (ties go to the earlier frame). Not clamped
/// to the episode: the caller decides what an out-of-range time means. Negative times give 0.
///
/// ```
/// use volt_core::labels::timecode::time_to_frame;
/// assert_eq!(time_to_frame(3.5, 20.0), 70);
/// assert_eq!(time_to_frame(0.07, 15.0), 1); // stamp of frame 1 is 0.0667 s
/// assert_eq!(time_to_frame(0.025, 20.0), 0); // exactly half-way: the earlier frame
/// ```
pub fn time_to_frame(seconds: f64, fps: f64) -> u64 {
    nearest_frame(seconds * fps)
}

/// The frame nearest to a fractional frame position, ties to the earlier frame; negative or
/// non-finite positions give 0.
pub fn nearest_frame(position: f64) -> u64 {
    if !position.is_finite() || position <= 0.5 {
        return 0;
    }
    // ceil(x - 0.5) is "nearest, ties down"; the epsilon keeps float noise from breaking ties.
    (position - 0.5 - 1e-9).ceil() as u64
}

/// The stamp of frame `frame` in seconds.
pub fn frame_to_time(frame: u64, fps: f64) -> f64 {
    frame as f64 / fps
}

/// The `mm:ss.ff` stamp of a frame.
pub fn format_frame(frame: u64, fps: f64) -> String {
    format_timecode(frame_to_time(frame, fps))
}

#[cfg(test)]
mod tests {
    use super::*;
    use wasm_bindgen_test::wasm_bindgen_test;

    fn seconds(text: &str) -> f64 {
        parse_timecode(text).unwrap_or_else(|e| panic!("{e}")).value
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn reads_every_accepted_form() {
        let cases = [
            ("00:00.00", 0.0, TimeForm::MinutesSeconds),
            ("01:05.25", 65.25, TimeForm::MinutesSeconds),
            ("1:05.2", 65.2, TimeForm::MinutesSeconds),
            ("0:07", 7.0, TimeForm::MinutesSeconds),
            ("12.75", 12.75, TimeForm::Seconds),
            ("12", 12.0, TimeForm::Seconds),
            ("12.5s", 12.5, TimeForm::Seconds),
            (" 3.25 sec ", 3.25, TimeForm::Seconds),
            ("01:02:03.50", 3723.5, TimeForm::HoursMinutesSeconds),
            ("00:03:50", 3.5, TimeForm::ColonHundredths),
            ("00:12:5", 12.5, TimeForm::ColonHundredths),
            ("frame 45", 45.0, TimeForm::FrameNumber),
            ("Frame: 7", 7.0, TimeForm::FrameNumber),
            ("f12", 12.0, TimeForm::FrameNumber),
            ("#3", 3.0, TimeForm::FrameNumber),
        ];
        for (text, value, form) in cases {
            let parsed = parse_timecode(text).unwrap_or_else(|e| panic!("{text}: {e}"));
            assert!((parsed.value - value).abs() < 1e-9, "{text}: {} != {value}", parsed.value);
            assert_eq!(parsed.form, form, "{text}");
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn rejects_nonsense_with_a_reason() {
        for text in ["", "soon", "1:2:3:4", "00:75.00", "-1", "1.2.3", "00:05:123", "frame 1.5", "1:60:00.0"] {
            let err = parse_timecode(text).expect_err(text);
            assert!(err.to_string().contains("mm:ss.ff"), "{err}");
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn formats_to_hundredths() {
        assert_eq!(format_timecode(0.0), "00:00.00");
        assert_eq!(format_timecode(3.456), "00:03.46");
        assert_eq!(format_timecode(59.999), "01:00.00");
        assert_eq!(format_timecode(4500.0), "75:00.00");
        assert_eq!(format_timecode(-2.0), "00:00.00");
        assert_eq!(format_timecode(f64::NAN), "00:00.00");
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn frame_round_trip_at_common_rates() {
        for fps in [20.0, 15.0, 30.0, 29.97, 60.0, 99.0] {
            for frame in 0..20_000u64 {
                let text = format_frame(frame, fps);
                assert_eq!(time_to_frame(seconds(&text), fps), frame, "fps {fps} frame {frame} ({text})");
            }
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn nearest_frame_with_ties_to_the_earlier() {
        assert_eq!(time_to_frame(0.0, 20.0), 0);
        assert_eq!(time_to_frame(0.024, 20.0), 0);
        assert_eq!(time_to_frame(0.025, 20.0), 0);
        assert_eq!(time_to_frame(0.026, 20.0), 1);
        assert_eq!(time_to_frame(0.13, 15.0), 2);
        assert_eq!(time_to_frame(1.0, 29.97), 30);
        assert_eq!(time_to_frame(-3.0, 20.0), 0);
        assert_eq!(time_to_frame(20.0, 20.0), 400);
    }
}
