//! Prompts from a directory laid out like `prompts/`: `system.md`, `user.md` and optionally
//! `examples/*.json`. They replace the embedded ones for one run.

use std::path::Path;

use volt_core::vlm::prompts::{builtin_examples, Example, PromptSet};

use crate::VlmError;

/// The prompt set in `dir`.
pub fn load_prompt_set(dir: &Path) -> Result<PromptSet, VlmError> {
    let read = |name: &str| {
        let path = dir.join(name);
        std::fs::read_to_string(&path).map_err(|e| VlmError::file(&path, format!("cannot read: {e}")))
    };
    let (system, user) = (read("system.md")?, read("user.md")?);
    PromptSet::from_texts(&dir.display().to_string(), &system, &user).map_err(|e| VlmError::Invalid(e.to_string()))
}

/// The videos of the bundled examples (`prompts/examples/*.mp4`), by file name: kept out of
/// `volt-core` so the browser app does not carry them.
pub fn bundled_video(file: &str) -> Option<&'static [u8]> {
    let videos: [(&str, &[u8]); 4] = [
        ("pick-and-place-0000.mp4", include_bytes!("../../../prompts/examples/pick-and-place-0000.mp4")),
        ("plug-insertion-0000.mp4", include_bytes!("../../../prompts/examples/plug-insertion-0000.mp4")),
        ("push-cup-0000.mp4", include_bytes!("../../../prompts/examples/push-cup-0000.mp4")),
        ("tower-transfer-0000.mp4", include_bytes!("../../../prompts/examples/tower-transfer-0000.mp4")),
    ];
    videos.iter().find(|(name, _)| *name == file).map(|(_, bytes)| *bytes)
}

/// The examples in `dir/examples/` (sorted by file name), or the embedded ones when `dir` is
/// `None` or has no `examples/` folder.
pub fn load_examples(dir: Option<&Path>) -> Result<Vec<(String, Example)>, VlmError> {
    let Some(folder) = dir.map(|d| d.join("examples")).filter(|f| f.is_dir()) else {
        return Ok(builtin_examples());
    };
    let entries = std::fs::read_dir(&folder).map_err(|e| VlmError::file(&folder, format!("cannot list: {e}")))?;
    let mut paths: Vec<_> = entries
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    paths.sort();
    paths
        .iter()
        .map(|path| {
            let text = std::fs::read_to_string(path).map_err(|e| VlmError::file(path, format!("cannot read: {e}")))?;
            let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
            Example::from_json(&path.display().to_string(), &text)
                .map(|e| (name, e))
                .map_err(|e| VlmError::Invalid(e.to_string()))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_directory_replaces_the_embedded_prompts() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("system.md"), "Segment it.").unwrap();
        std::fs::write(dir.path().join("user.md"), "{task} in {video_length}").unwrap();
        let set = load_prompt_set(dir.path()).unwrap();
        assert_eq!(set.render_user("Push", 3.0), "Push in 00:03.00");
        assert_eq!(load_examples(Some(dir.path())).unwrap().len(), builtin_examples().len());
        std::fs::create_dir(dir.path().join("examples")).unwrap();
        std::fs::write(dir.path().join("examples/bad.json"), "{}").unwrap();
        let err = load_examples(Some(dir.path())).unwrap_err().to_string();
        assert!(err.contains("bad.json"), "{err}");
        std::fs::write(dir.path().join("user.md"), "{task}").unwrap();
        assert!(load_prompt_set(dir.path()).unwrap_err().to_string().contains("{video_length}"));
    }
}
