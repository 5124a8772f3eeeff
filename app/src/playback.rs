//! The playhead: where playback is, how fast it goes, frame steps, looping a selection, and
//! the accelerated preview (playing the steps a resampled dataset would keep, at the dataset's
//! frame rate, so a minute of demo plays in the resampled duration).

/// The playback speeds offered (×).
pub const SPEEDS: [f64; 5] = [0.25, 0.5, 1.0, 2.0, 4.0];

/// What the playhead runs over: every source frame, or the kept steps of a resampling plan.
#[derive(Clone, Debug, PartialEq)]
pub enum Timeline {
    Source {
        frames: u64,
    },
    /// The source position of each kept step (version 0 of the plan).
    Resampled {
        positions: Vec<f64>,
    },
}

impl Timeline {
    /// The number of playable positions.
    pub fn len(&self) -> u64 {
        match self {
            Timeline::Source { frames } => *frames,
            Timeline::Resampled { positions } => positions.len() as u64,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The source frame shown at playable position `index`.
    pub fn source_frame(&self, index: u64) -> u64 {
        match self {
            Timeline::Source { .. } => index,
            Timeline::Resampled { positions } => {
                positions.get(index as usize).or(positions.last()).map_or(0, |p| p.round().max(0.0) as u64)
            }
        }
    }

    /// The playable position showing source frame `frame` (the last kept step at or before it).
    pub fn index_of_source(&self, frame: u64) -> u64 {
        match self {
            Timeline::Source { frames } => frame.min(frames.saturating_sub(1)),
            Timeline::Resampled { positions } => {
                positions.partition_point(|p| *p <= frame as f64 + 1e-9).saturating_sub(1) as u64
            }
        }
    }
}

/// Playback state. `position` counts playable positions of the timeline (fractional while
/// playing).
#[derive(Clone, Debug, PartialEq)]
pub struct Playback {
    pub timeline: Timeline,
    pub position: f64,
    pub playing: bool,
    /// ×, one of [`SPEEDS`].
    pub speed: f64,
    /// A source-frame range played over and over, inclusive.
    pub looping: Option<(u64, u64)>,
}

impl Playback {
    pub fn new(frames: u64) -> Self {
        Playback { timeline: Timeline::Source { frames }, position: 0.0, playing: false, speed: 1.0, looping: None }
    }

    /// The playable position under the playhead.
    pub fn index(&self) -> u64 {
        (self.position.floor().max(0.0) as u64).min(self.timeline.len().saturating_sub(1))
    }

    /// The source frame under the playhead.
    pub fn source_frame(&self) -> u64 {
        self.timeline.source_frame(self.index())
    }

    /// Switches the timeline, keeping the playhead on the same source frame.
    pub fn set_timeline(&mut self, timeline: Timeline) {
        let frame = self.source_frame();
        self.timeline = timeline;
        self.position = self.timeline.index_of_source(frame) as f64;
    }

    /// Puts the playhead on source frame `frame`.
    pub fn seek_source(&mut self, frame: u64) {
        self.position = self.timeline.index_of_source(frame) as f64;
    }

    /// Moves by `steps` playable positions (negative: back), stopping at the ends.
    pub fn step(&mut self, steps: i64) {
        let last = self.timeline.len().saturating_sub(1) as i64;
        self.position = (self.index() as i64 + steps).clamp(0, last) as f64;
    }

    pub fn home(&mut self) {
        self.position = 0.0;
    }

    pub fn end(&mut self) {
        self.position = self.timeline.len().saturating_sub(1) as f64;
    }

    /// Advances a playing playhead by `dt_s` of wall time at `fps` positions per second (times
    /// the speed); at the end it stops, or jumps back to the loop's start.
    pub fn advance(&mut self, dt_s: f64, fps: f64) {
        if !self.playing || self.timeline.is_empty() {
            return;
        }
        self.position += dt_s * fps * self.speed;
        let last = self.timeline.len() - 1;
        if let Some((start, end)) = self.looping {
            let (first, last_looped) = (self.timeline.index_of_source(start), self.timeline.index_of_source(end));
            if self.position >= (last_looped + 1) as f64 || self.position < first as f64 {
                self.position = first as f64;
            }
        } else if self.position >= last as f64 {
            self.position = last as f64;
            self.playing = false;
        }
    }

    /// The next faster (`up`) or slower speed of [`SPEEDS`].
    pub fn change_speed(&mut self, up: bool) {
        let at = SPEEDS.iter().position(|s| (s - self.speed).abs() < 1e-9).unwrap_or(2);
        let next = if up { (at + 1).min(SPEEDS.len() - 1) } else { at.saturating_sub(1) };
        self.speed = SPEEDS[next];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wasm_bindgen_test::wasm_bindgen_test;

    #[wasm_bindgen_test(unsupported = test)]
    fn plays_steps_and_stops_at_the_end() {
        let mut p = Playback::new(100);
        p.advance(1.0, 20.0);
        assert_eq!(p.index(), 0, "paused playback does not move");
        p.playing = true;
        p.speed = 0.25;
        p.advance(1.0, 20.0);
        assert_eq!(p.index(), 5);
        p.change_speed(true);
        p.change_speed(true);
        assert_eq!(p.speed, 1.0);
        p.advance(10.0, 20.0);
        assert_eq!(p.index(), 99);
        assert!(!p.playing);
        p.step(-10);
        assert_eq!(p.index(), 89);
        p.step(50);
        assert_eq!(p.index(), 99);
        p.home();
        p.step(-1);
        assert_eq!(p.index(), 0);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn loops_a_selection() {
        let mut p = Playback::new(100);
        p.looping = Some((10, 19));
        p.playing = true;
        p.advance(0.0, 20.0);
        assert_eq!(p.index(), 10, "a playhead outside the loop jumps in");
        p.advance(0.45, 20.0);
        assert_eq!(p.index(), 19);
        p.advance(0.05, 20.0);
        assert_eq!(p.index(), 10);
        assert!(p.playing);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn preview_plays_kept_steps_and_keeps_the_frame() {
        let mut p = Playback::new(100);
        p.seek_source(42);
        let positions: Vec<f64> = (0..25).map(|k| k as f64 * 4.0).collect();
        p.set_timeline(Timeline::Resampled { positions });
        assert_eq!(p.index(), 10);
        assert_eq!(p.source_frame(), 40);
        p.step(1);
        assert_eq!(p.source_frame(), 44);
        p.set_timeline(Timeline::Source { frames: 100 });
        assert_eq!(p.index(), 44);
    }
}
