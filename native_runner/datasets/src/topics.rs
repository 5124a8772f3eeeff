//! Which MCAP topic is what: the robot state, the commanded targets, the gripper, the cameras
//! (and whether each is fixed or on the wrist), and the episode marker.
//!
//! Detection goes by schema first (joint states, images) and by topic name second (a command
//! topic says `command`, `cmd`, `target` or `desired`; a wrist camera says `wrist`, `hand`,
//! `gripper` or `eye_in_hand`). Everything can be overridden with `--topics` and
//! `--camera-role`. Topics under `/volt/` are the ones VOLT itself writes.

use volt_core::episode::CameraRole;

use super::messages::{Carries, Codec};

/// The topic VOLT writes the training action (the next kept state) to.
pub const ACTION_TOPIC: &str = "/volt/action";
/// The topic VOLT writes one `foxglove.Event` per labelled segment to.
pub const SEGMENTS_TOPIC: &str = "/volt/segments";
/// The marker topic VOLT writes when one output file holds several episodes.
pub const MARKER_TOPIC: &str = "/volt/episode_start";

/// One channel of an MCAP file, as the reader saw it.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelInfo {
    pub id: u16,
    pub topic: String,
    pub schema_name: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    /// The schema itself (e.g. the ros2msg text), written back unchanged.
    pub schema_data: Vec<u8>,
    pub codec: Option<Codec>,
    pub messages: u64,
}

/// One camera: its name in the episode, its topic and its role.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraTopic {
    pub name: String,
    pub topic: String,
    pub role: CameraRole,
}

/// The meaning of the topics of one file.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicMap {
    pub state: String,
    pub gripper: Option<String>,
    pub commanded: Option<String>,
    /// VOLT's own action topic, in files VOLT wrote.
    pub action: Option<String>,
    pub cameras: Vec<CameraTopic>,
    pub marker: Option<String>,
}

impl TopicMap {
    /// Every mapped topic.
    pub fn topics(&self) -> Vec<&str> {
        let mut topics = vec![self.state.as_str()];
        topics.extend(self.gripper.as_deref());
        topics.extend(self.commanded.as_deref());
        topics.extend(self.action.as_deref());
        topics.extend(self.cameras.iter().map(|c| c.topic.as_str()));
        topics.extend(self.marker.as_deref());
        topics
    }
}

/// What the user said on the command line: `--topics state=/a,camera.front=/b,marker=none`
/// and `--camera-role front=fixed,hand=wrist`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TopicOverrides {
    pub entries: Vec<(String, String)>,
    pub roles: Vec<(String, CameraRole)>,
}

impl TopicOverrides {
    pub fn parse(topics: Option<&str>, roles: Option<&str>) -> Result<Self, String> {
        let mut out = TopicOverrides::default();
        for item in topics.unwrap_or("").split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (key, topic) = item.split_once('=').ok_or_else(|| {
                format!("--topics: {item:?} is not KEY=TOPIC (keys: state, gripper, action, camera.NAME, marker)")
            })?;
            let key = key.trim();
            let known = ["state", "gripper", "action", "marker"].contains(&key) || key.starts_with("camera.");
            if !known || key == "camera." {
                return Err(format!(
                    "--topics: unknown key {key:?} (keys: state, gripper, action, camera.NAME, marker)"
                ));
            }
            out.entries.push((key.to_string(), topic.trim().to_string()));
        }
        for item in roles.unwrap_or("").split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (name, role) =
                item.split_once('=').ok_or_else(|| format!("--camera-role: {item:?} is not NAME=fixed|wrist"))?;
            let role = match role.trim() {
                "fixed" => CameraRole::Fixed,
                "wrist" => CameraRole::Wrist,
                other => return Err(format!("--camera-role: role {other:?} must be fixed or wrist")),
            };
            out.roles.push((name.trim().to_string(), role));
        }
        Ok(out)
    }

    fn get(&self, key: &str) -> Option<&str> {
        self.entries.iter().rev().find(|(k, _)| k == key).map(|(_, t)| t.as_str())
    }
}

/// The camera name of an image topic: `/cam_high/image_raw/compressed` → `cam_high`,
/// `/camera/front` → `front`.
pub fn camera_name(topic: &str) -> String {
    const NOISE: [&str; 8] = ["compressed", "image_raw", "image_rect", "image", "color", "rgb", "camera", "cameras"];
    let parts: Vec<&str> = topic.split('/').filter(|p| !p.is_empty()).collect();
    let meaningful: Vec<&str> = parts.iter().copied().filter(|p| !NOISE.contains(p)).collect();
    match meaningful.as_slice() {
        [] => parts.first().copied().unwrap_or("camera").to_string(),
        names => names.join("_"),
    }
}

/// A camera on the hand names itself so; everything else is taken as fixed.
pub fn guess_role(name: &str) -> CameraRole {
    let lower = name.to_ascii_lowercase();
    if ["wrist", "hand", "gripper", "eye_in_hand", "ee_cam"].iter().any(|w| lower.contains(w)) {
        CameraRole::Wrist
    } else {
        CameraRole::Fixed
    }
}

fn is_command(topic: &str) -> bool {
    let lower = topic.to_ascii_lowercase();
    ["command", "cmd", "target", "desired", "action", "goal"].iter().any(|w| lower.contains(w))
}

fn is_marker(topic: &str) -> bool {
    let lower = topic.to_ascii_lowercase();
    lower.contains("episode") && ["start", "begin", "marker", "boundary", "new"].iter().any(|w| lower.contains(w))
}

/// Works out the topic map of a file from its channels and the user's overrides.
pub fn detect(channels: &[ChannelInfo], overrides: &TopicOverrides) -> Result<TopicMap, String> {
    let listing = || {
        channels
            .iter()
            .map(|c| format!("{} ({})", c.topic, if c.schema_name.is_empty() { "no schema" } else { &c.schema_name }))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let find = |topic: &str, want: Carries, key: &str| -> Result<String, String> {
        let channel = channels
            .iter()
            .find(|c| c.topic == topic)
            .ok_or_else(|| format!("--topics {key}={topic}: there is no such topic (topics: {})", listing()))?;
        match &channel.codec {
            Some(codec) if codec.carries() == want => Ok(topic.to_string()),
            _ => Err(format!(
                "--topics {key}={topic}: schema {:?} in {:?} cannot be read as {} (supported: sensor_msgs/msg/JointState and sensor_msgs/msg/CompressedImage in CDR; foxglove.JointState, foxglove.CompressedImage and foxglove.RawImage in JSON)",
                channel.schema_name,
                channel.message_encoding,
                if want == Carries::Joints { "joint states" } else { "images" }
            )),
        }
    };
    let joint_topics: Vec<&str> = channels
        .iter()
        .filter(|c| c.codec.as_ref().map(Codec::carries) == Some(Carries::Joints) && c.topic != ACTION_TOPIC)
        .map(|c| c.topic.as_str())
        .collect();

    let state = match overrides.get("state") {
        Some(topic) => find(topic, Carries::Joints, "state")?,
        None => {
            let candidates: Vec<&str> = joint_topics
                .iter()
                .copied()
                .filter(|t| !is_command(t) && !t.to_ascii_lowercase().contains("gripper"))
                .collect();
            let preferred = candidates.iter().find(|t| t.ends_with("joint_states")).or(candidates.first());
            match preferred {
                Some(topic) => topic.to_string(),
                None => {
                    return Err(format!(
                        "no joint state topic found (topics: {}); VOLT reads sensor_msgs/msg/JointState (CDR) and foxglove.JointState (JSON): name one with --topics state=TOPIC",
                        listing()
                    ))
                }
            }
        }
    };
    let optional = |key: &str, guess: &dyn Fn(&str) -> bool| -> Result<Option<String>, String> {
        match overrides.get(key) {
            Some("none") => Ok(None),
            Some(topic) => find(topic, Carries::Joints, key).map(Some),
            None => Ok(joint_topics.iter().find(|t| **t != state && guess(t)).map(|t| t.to_string())),
        }
    };
    let commanded = optional("action", &is_command)?;
    let gripper = optional("gripper", &|t: &str| t.to_ascii_lowercase().contains("gripper") && !is_command(t))?;
    let action = channels.iter().find(|c| c.topic == ACTION_TOPIC && c.codec.is_some()).map(|c| c.topic.clone());

    let mut cameras = Vec::new();
    let explicit: Vec<&(String, String)> = overrides.entries.iter().filter(|(k, _)| k.starts_with("camera.")).collect();
    if explicit.is_empty() {
        for channel in channels.iter().filter(|c| c.codec.as_ref().map(Codec::carries) == Some(Carries::Image)) {
            let name = camera_name(&channel.topic);
            cameras.push(CameraTopic { role: guess_role(&name), name, topic: channel.topic.clone() });
        }
    } else {
        for (key, topic) in explicit {
            let name = key.trim_start_matches("camera.").to_string();
            find(topic, Carries::Image, key)?;
            cameras.push(CameraTopic { role: guess_role(&name), name, topic: topic.clone() });
        }
    }
    let mut seen = std::collections::BTreeSet::new();
    if let Some(dup) = cameras.iter().find(|c| !seen.insert(c.name.clone())) {
        return Err(format!(
            "two image topics give the camera name {:?}; name them with --topics camera.NAME=TOPIC",
            dup.name
        ));
    }
    for (name, role) in &overrides.roles {
        let names: Vec<String> = cameras.iter().map(|c| c.name.clone()).collect();
        let camera = cameras
            .iter_mut()
            .find(|c| &c.name == name)
            .ok_or_else(|| format!("--camera-role: there is no camera {name:?} (cameras: {})", names.join(", ")))?;
        camera.role = *role;
    }

    let marker = match overrides.get("marker") {
        Some("none") => None,
        Some(topic) => {
            channels
                .iter()
                .find(|c| c.topic == topic)
                .ok_or_else(|| format!("--topics marker={topic}: there is no such topic (topics: {})", listing()))?;
            Some(topic.to_string())
        }
        None => channels.iter().find(|c| c.topic == MARKER_TOPIC || is_marker(&c.topic)).map(|c| c.topic.clone()),
    };
    Ok(TopicMap { state, gripper, commanded, action, cameras, marker })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn channel(id: u16, topic: &str, schema: &str, encoding: &str) -> ChannelInfo {
        ChannelInfo {
            id,
            topic: topic.into(),
            schema_name: schema.into(),
            schema_encoding: "ros2msg".into(),
            message_encoding: encoding.into(),
            schema_data: Vec::new(),
            codec: Codec::detect(schema, encoding, &[]),
            messages: 10,
        }
    }

    fn bag() -> Vec<ChannelInfo> {
        vec![
            channel(1, "/fr3/joint_command", "sensor_msgs/msg/JointState", "cdr"),
            channel(2, "/fr3/joint_states", "sensor_msgs/msg/JointState", "cdr"),
            channel(3, "/cam_high/image_raw/compressed", "sensor_msgs/msg/CompressedImage", "cdr"),
            channel(4, "/wrist_cam/image_raw/compressed", "sensor_msgs/msg/CompressedImage", "cdr"),
            channel(5, "/episode_start", "std_msgs/msg/Empty", "cdr"),
            channel(6, "/tf", "tf2_msgs/msg/TFMessage", "cdr"),
        ]
    }

    #[test]
    fn detects_non_standard_names() {
        let map = detect(&bag(), &TopicOverrides::default()).unwrap();
        assert_eq!(map.state, "/fr3/joint_states");
        assert_eq!(map.commanded.as_deref(), Some("/fr3/joint_command"));
        assert_eq!(map.marker.as_deref(), Some("/episode_start"));
        let cams: Vec<(&str, CameraRole)> = map.cameras.iter().map(|c| (c.name.as_str(), c.role)).collect();
        assert_eq!(cams, vec![("cam_high", CameraRole::Fixed), ("wrist_cam", CameraRole::Wrist)]);
    }

    #[test]
    fn overrides_replace_detection() {
        let o = TopicOverrides::parse(
            Some("state=/fr3/joint_command,action=none,camera.top=/cam_high/image_raw/compressed,marker=none"),
            Some("top=wrist"),
        )
        .unwrap();
        let map = detect(&bag(), &o).unwrap();
        assert_eq!(map.state, "/fr3/joint_command");
        assert_eq!(map.commanded, None);
        assert_eq!(map.marker, None);
        assert_eq!(
            map.cameras,
            vec![CameraTopic {
                name: "top".into(),
                topic: "/cam_high/image_raw/compressed".into(),
                role: CameraRole::Wrist
            }]
        );
    }

    #[test]
    fn bad_overrides_say_what_exists() {
        let e = detect(&bag(), &TopicOverrides::parse(Some("state=/nope"), None).unwrap()).unwrap_err();
        assert!(e.contains("no such topic") && e.contains("/fr3/joint_states"), "{e}");
        let e = detect(&bag(), &TopicOverrides::parse(Some("state=/tf"), None).unwrap()).unwrap_err();
        assert!(e.contains("tf2_msgs/msg/TFMessage"), "{e}");
        assert!(TopicOverrides::parse(Some("camera=/x"), None).is_err());
        assert!(TopicOverrides::parse(None, Some("front=side")).is_err());
        let e = detect(&bag()[2..], &TopicOverrides::default()).unwrap_err();
        assert!(e.contains("--topics state=TOPIC"), "{e}");
    }

    #[test]
    fn camera_names_and_roles() {
        assert_eq!(camera_name("/cam_high/image_raw/compressed"), "cam_high");
        assert_eq!(camera_name("/camera/front"), "front");
        assert_eq!(camera_name("/camera/hand_eye"), "hand_eye");
        assert_eq!(camera_name("/camera/image"), "camera");
        assert_eq!(guess_role("hand_eye"), CameraRole::Wrist);
        assert_eq!(guess_role("eye_in_hand_rgb"), CameraRole::Wrist);
        assert_eq!(guess_role("cam_high"), CameraRole::Fixed);
    }
}
