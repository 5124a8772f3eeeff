//! Writing outputs without ever leaving a half-written file: write a temporary file beside
//! the target, flush it to disk, then rename it over the target. Also the one reader of JSON
//! files, so every command names the file the same way when one is bad.

use std::io::Write;
use std::path::Path;

use crate::FileError;

/// The folder `path` would be written into (".", for a bare file name), refused when it does
/// not exist: a command checks its outputs with it before the work, `write_atomic` again.
pub fn output_folder(path: &Path) -> Result<&Path, FileError> {
    let directory = match path.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    };
    if !directory.is_dir() {
        return Err(FileError::new(path, format!("cannot write: the folder {} does not exist", directory.display())));
    }
    Ok(directory)
}

/// Writes `contents` to `path` atomically (same directory, temporary file, rename).
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), FileError> {
    let directory = output_folder(path)?;
    let mut temporary = tempfile::Builder::new()
        .prefix(".volt-")
        .suffix(".tmp")
        .tempfile_in(directory)
        .map_err(|e| FileError::new(path, format!("cannot write: {e}")))?;
    temporary
        .write_all(contents)
        .and_then(|()| temporary.as_file().sync_all())
        .map_err(|e| FileError::new(path, format!("cannot write: {e}")))?;
    // Temporary files are private; the output is an ordinary file.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = temporary.as_file().set_permissions(std::fs::Permissions::from_mode(0o644));
    }
    temporary.persist(path).map_err(|e| FileError::new(path, format!("cannot write: {}", e.error)))?;
    Ok(())
}

/// Reads a JSON file; an error names the file.
pub fn read_json(path: &Path) -> Result<serde_json::Value, FileError> {
    let text = std::fs::read_to_string(path).map_err(|e| FileError::new(path, format!("cannot read: {e}")))?;
    serde_json::from_str(&text).map_err(|e| FileError::new(path, format!("not JSON: {e}")))
}

/// Writes `value` as pretty-printed JSON to `path`, atomically.
pub fn write_json_atomic(path: &Path, value: &serde_json::Value) -> Result<(), FileError> {
    write_atomic(path, (serde_json::to_string_pretty(value).expect("JSON values serialise") + "\n").as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_replaces_without_leftovers() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.json");
        write_atomic(&target, b"one").unwrap();
        write_atomic(&target, b"two").unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        let missing = dir.path().join("no/such/out.json");
        assert!(write_atomic(&missing, b"x").unwrap_err().problem.contains("does not exist"));
    }
}
