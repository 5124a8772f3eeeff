//! The in-memory episode, the meeting point of every reader, labeller and writer, and the
//! application of an index map to it.
//!
//! Arrays are row-major `frames × columns` ([`Series`]). Camera frames are references (the
//! reader knows how to fetch them); resampling only reorders references.

pub mod align;

use serde::{Deserialize, Serialize};

use crate::labels::timecode::nearest_frame;
use crate::resample::Version;

/// A named, row-major table of `f64`: one row per frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Series {
    pub names: Vec<String>,
    pub data: Vec<f64>,
}

impl Series {
    /// A table of `rows` given as vectors; every row must have `names.len()` values.
    pub fn from_rows(names: Vec<String>, rows: &[Vec<f64>]) -> Result<Self, String> {
        let width = names.len();
        if let Some((i, row)) = rows.iter().enumerate().find(|(_, r)| r.len() != width) {
            return Err(format!("row {i} has {} values, expected {width} ({})", row.len(), names.join(", ")));
        }
        Ok(Series { names, data: rows.iter().flatten().copied().collect() })
    }

    /// The first gripper-like column ("gripper" or "finger" in its name), if any.
    pub fn gripper_column(&self) -> Option<usize> {
        self.names.iter().position(|n| is_gripper_column(n))
    }

    pub fn width(&self) -> usize {
        self.names.len()
    }

    pub fn rows(&self) -> usize {
        self.data.len().checked_div(self.width()).unwrap_or(0)
    }

    pub fn row(&self, frame: usize) -> &[f64] {
        &self.data[frame * self.width()..(frame + 1) * self.width()]
    }

    /// The row at a fractional frame position, linearly interpolated (clamped to the ends).
    pub fn interpolated(&self, position: f64) -> Vec<f64> {
        interpolated_row(&self.data, self.width(), position)
    }

    /// The rows at the given fractional positions, interpolated.
    pub fn sampled(&self, positions: impl Iterator<Item = f64>) -> Series {
        Series { names: self.names.clone(), data: positions.flat_map(|p| self.interpolated(p)).collect() }
    }
}

/// Whether a camera is mounted in the scene or on the hand.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CameraRole {
    Fixed,
    Wrist,
}

/// One camera's frames, one reference per episode frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub name: String,
    pub role: CameraRole,
    /// Opaque to the core: what the reader needs to fetch the image (e.g. a message offset).
    pub frames: Vec<String>,
}

/// One demonstration in memory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub id: String,
    pub task: String,
    pub fps: f64,
    /// Stamp of each frame, seconds from the start.
    pub timestamps_s: Vec<f64>,
    /// Joint positions (rad) and gripper state, the robot state `x_t`.
    pub state: Series,
    /// Policy action targets: for a resampled episode the reached state at the next kept
    /// step. `None` in raw recordings.
    pub action: Option<Series>,
    /// The commanded targets `a_t` as recorded (teleoperation commands), when the source has
    /// them. Kept apart from `action`: the paper trains on reached poses, not commands.
    pub commanded: Option<Series>,
    /// The end-effector pose as recorded, `[x, y, z, qx, qy, qz, qw]` (m, unit quaternion),
    /// when the source has it (robomimic's `robot0_eef_pos` and `robot0_eef_quat`).
    pub tcp_pose: Option<Series>,
    pub cameras: Vec<Camera>,
    /// For a resampled episode, the source position of each step.
    pub source_position: Option<Vec<f64>>,
}

impl Episode {
    pub fn frame_count(&self) -> usize {
        self.timestamps_s.len()
    }

    /// Checks that every per-frame array has one entry per frame.
    pub fn check(&self) -> Result<(), String> {
        let n = self.frame_count();
        if n == 0 {
            return Err(format!("episode {}: no frames", self.id));
        }
        let mut lengths = vec![("state", self.state.rows())];
        lengths.extend(self.action.as_ref().map(|a| ("action", a.rows())));
        lengths.extend(self.commanded.as_ref().map(|c| ("commanded", c.rows())));
        lengths.extend(self.tcp_pose.as_ref().map(|p| ("tcp_pose", p.rows())));
        for camera in &self.cameras {
            lengths.push(("camera", camera.frames.len()));
        }
        match lengths.into_iter().find(|(_, len)| *len != n) {
            Some((what, len)) => {
                Err(format!("episode {}: {what} has {len} rows but there are {n} timestamps", self.id))
            }
            None => Ok(()),
        }
    }

    /// For a resampled episode, the source frame of each step (the nearest one, as its images
    /// are taken); empty for a recorded episode.
    pub fn source_frames(&self) -> Vec<usize> {
        self.source_position.iter().flatten().map(|p| nearest_frame(*p) as usize).collect()
    }

    /// The episode as one version of an index map would make it: observations at the kept
    /// positions, the state at the next kept position as the action, the commanded targets
    /// interpolated alongside, images from the nearest frame, and a fresh timeline at `fps`.
    pub fn resampled(&self, version: &Version) -> Episode {
        let positions = || version.steps.iter().map(|s| s.position);
        let last_frame = self.frame_count() - 1;
        let cameras = self
            .cameras
            .iter()
            .map(|camera| Camera {
                name: camera.name.clone(),
                role: camera.role,
                frames: positions()
                    .map(|p| camera.frames[(nearest_frame(p) as usize).min(last_frame)].clone())
                    .collect(),
            })
            .collect();
        Episode {
            id: self.id.clone(),
            task: self.task.clone(),
            fps: self.fps,
            timestamps_s: (0..version.steps.len()).map(|i| i as f64 / self.fps).collect(),
            state: self.state.sampled(positions()),
            action: Some(self.state.sampled(version.steps.iter().map(|s| s.action_position))),
            commanded: self.commanded.as_ref().map(|c| c.sampled(positions())),
            tcp_pose: self.tcp_pose.as_ref().map(|p| normalized_quaternions(p.sampled(positions()))),
            cameras,
            source_position: Some(positions().collect()),
        }
    }

    /// For one version of an index map, the commanded target that led to each step's action
    /// state: the command recorded one source frame before the action position (never before
    /// the step itself). None when the episode has no recorded commands.
    pub fn commanded_actions(&self, version: &Version) -> Option<Series> {
        let commanded = self.commanded.as_ref()?;
        Some(commanded.sampled(version.steps.iter().map(|s| (s.action_position - 1.0).max(s.position))))
    }
}

/// Whether a state or action column holds the gripper (its name says gripper or finger).
pub fn is_gripper_column(name: &str) -> bool {
    let lower = name.to_ascii_lowercase();
    lower.contains("gripper") || lower.contains("finger")
}

/// Row `position` (fractional) of a row-major table of `width` columns, linearly interpolated
/// between its neighbours and clamped to the ends.
pub fn interpolated_row(data: &[f64], width: usize, position: f64) -> Vec<f64> {
    let row = |r: usize| &data[r * width..(r + 1) * width];
    let last = data.len() / width - 1;
    let position = position.clamp(0.0, last as f64);
    let lower = (position + 1e-9).floor() as usize;
    let weight = position - lower as f64;
    if lower >= last || weight < 1e-9 {
        return row(lower.min(last)).to_vec();
    }
    row(lower).iter().zip(row(lower + 1)).map(|(a, b)| a + (b - a) * weight).collect()
}

/// Makes a quaternion unit again after linear interpolation between two frames shortened it;
/// a quaternion that is unit already is left bit for bit.
pub fn renormalize_quaternion(q: &mut [f64]) {
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if norm > 1e-12 && (norm - 1.0).abs() > 1e-12 {
        q.iter_mut().for_each(|v| *v /= norm);
    }
}

/// Pose rows `[x, y, z, qx, qy, qz, qw]` with their quaternions made unit again.
fn normalized_quaternions(mut poses: Series) -> Series {
    let width = poses.width();
    if width == 7 {
        poses.data.chunks_exact_mut(width).for_each(|row| renormalize_quaternion(&mut row[3..]));
    }
    poses
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::labels::schema::SegmentKind;
    use crate::resample::{demo_d, plan, Rates};
    use crate::test_support::labels;
    use wasm_bindgen_test::wasm_bindgen_test;

    fn episode(frames: usize) -> Episode {
        let rows: Vec<Vec<f64>> = (0..frames).map(|i| vec![i as f64, 10.0 * i as f64]).collect();
        Episode {
            id: "e".into(),
            task: "t".into(),
            fps: 20.0,
            timestamps_s: (0..frames).map(|i| i as f64 / 20.0).collect(),
            state: Series::from_rows(vec!["j1".into(), "gripper".into()], &rows).unwrap(),
            action: None,
            commanded: Some(Series::from_rows(vec!["j1".into(), "gripper".into()], &rows).unwrap()),
            tcp_pose: None,
            cameras: vec![Camera {
                name: "front".into(),
                role: CameraRole::Fixed,
                frames: (0..frames).map(|i| format!("img{i}")).collect(),
            }],
            source_position: None,
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn demo_d_pairs_observations_with_reached_states() {
        let e = episode(10);
        e.check().unwrap();
        let map = demo_d(10, 4, 20.0).unwrap();
        let r = e.resampled(&map.versions[1]);
        r.check().unwrap();
        assert_eq!(r.state.data, vec![1.0, 10.0, 5.0, 50.0, 9.0, 90.0]);
        assert_eq!(r.action.as_ref().unwrap().data, vec![5.0, 50.0, 9.0, 90.0, 9.0, 90.0]);
        assert_eq!(r.cameras[0].frames, vec!["img1", "img5", "img9"]);
        assert_eq!(r.source_frames(), vec![1, 5, 9]);
        assert!(e.source_frames().is_empty());
        assert_eq!(r.timestamps_s, vec![0.0, 0.05, 0.1]);
        // The commands that led to the reached states 5, 9 and (at the end) 9 again.
        let commanded = e.commanded_actions(&map.versions[1]).unwrap();
        assert_eq!(commanded.data, vec![4.0, 40.0, 8.0, 80.0, 9.0, 90.0]);
        let identity = demo_d(10, 1, 20.0).unwrap();
        let commanded = e.commanded_actions(&identity.versions[0]).unwrap();
        assert_eq!(&commanded.data[..4], &[0.0, 0.0, 1.0, 10.0], "×1: the command of the same frame");
        assert!(Episode { commanded: None, ..e }.commanded_actions(&map.versions[1]).is_none());
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn fractional_positions_interpolate_states_and_take_the_nearest_image() {
        let e = episode(10);
        let labels = labels(&[(0, 9, SegmentKind::SpeedUp)]);
        let map = plan(&labels, Rates { speed_up: 2.5, maintain_speed: 1.0 }, 0).unwrap();
        let r = e.resampled(&map.versions[0]);
        assert_eq!(r.state.data, vec![0.0, 0.0, 2.5, 25.0, 5.0, 50.0, 7.5, 75.0]);
        assert_eq!(r.cameras[0].frames, vec!["img0", "img2", "img5", "img7"]);
        assert_eq!(r.commanded.unwrap().data[2], 2.5);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn mismatched_lengths_are_reported() {
        let mut e = episode(5);
        e.cameras[0].frames.pop();
        assert!(e.check().unwrap_err().contains("camera has 4 rows"));
        assert!(Series::from_rows(vec!["a".into()], &[vec![1.0, 2.0]]).is_err());
    }
}
