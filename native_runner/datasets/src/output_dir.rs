//! An output directory that appears complete or not at all: everything is written into a
//! temporary directory beside the target, which is renamed into place at the end. An existing
//! output is kept unless the caller asked to replace it (`--force`).

use std::path::{Path, PathBuf};

use crate::DatasetError;

/// A directory being written.
#[derive(Debug)]
pub struct OutputDir {
    target: PathBuf,
    temporary: tempfile::TempDir,
}

impl OutputDir {
    /// Starts writing `target`. Fails if it exists and `force` is not set.
    pub fn create(target: &Path, force: bool) -> Result<Self, DatasetError> {
        if target.exists() && !force {
            return Err(DatasetError::file(
                target,
                "already exists; choose another --out or pass --force to replace it",
            ));
        }
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        if !parent.is_dir() {
            return Err(DatasetError::file(
                target,
                format!("cannot write: the folder {} does not exist", parent.display()),
            ));
        }
        let temporary = tempfile::Builder::new()
            .prefix(".volt-out-")
            .tempdir_in(parent)
            .map_err(|e| DatasetError::file(target, format!("cannot write: {e}")))?;
        Ok(OutputDir { target: target.to_path_buf(), temporary })
    }

    /// Where to write the files now.
    pub fn path(&self) -> &Path {
        self.temporary.path()
    }

    /// The final location.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Moves the finished directory into place (replacing an old output, if allowed).
    pub fn commit(self) -> Result<PathBuf, DatasetError> {
        let fail = |e: std::io::Error| DatasetError::file(&self.target, format!("cannot write: {e}"));
        let written = self.temporary.keep();
        // Temporary directories are private; the output is an ordinary directory.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&written, std::fs::Permissions::from_mode(0o755));
        }
        if self.target.exists() {
            let old = written.with_extension("old");
            std::fs::rename(&self.target, &old).map_err(fail)?;
            std::fs::rename(&written, &self.target).map_err(fail)?;
            let _ = if old.is_dir() { std::fs::remove_dir_all(&old) } else { std::fs::remove_file(&old) };
        } else {
            std::fs::rename(&written, &self.target).map_err(fail)?;
        }
        Ok(self.target)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_appears_until_commit_and_old_outputs_need_force() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out");
        let out = OutputDir::create(&target, false).unwrap();
        std::fs::write(out.path().join("a"), "1").unwrap();
        assert!(!target.exists());
        out.commit().unwrap();
        assert_eq!(std::fs::read_to_string(target.join("a")).unwrap(), "1");
        assert!(OutputDir::create(&target, false).unwrap_err().to_string().contains("--force"));
        let out = OutputDir::create(&target, true).unwrap();
        std::fs::write(out.path().join("b"), "2").unwrap();
        drop(out); // abandoned: the old output stays
        assert!(target.join("a").exists());
        let out = OutputDir::create(&target, true).unwrap();
        std::fs::write(out.path().join("b"), "2").unwrap();
        out.commit().unwrap();
        assert!(!target.join("a").exists() && target.join("b").exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
