//! Writing a dataset directory so that it is complete or absent, never half there.
//!
//! Everything is written into a hidden sibling `.<name>.partial-<pid>` without a manifest;
//! the manifest goes in last (itself through a temporary name) and then the directory is
//! renamed into place. An interrupted run leaves only the hidden directory, which does not
//! read as a dataset.

use anyhow::{Context, bail};
use std::path::{Path, PathBuf};

/// Writes a single file through a temporary name beside it, then renames it into place.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let tmp = path.with_extension("partial");
    std::fs::write(&tmp, bytes).with_context(|| format!("{}: cannot write", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot rename", path.display()))
}

/// A dataset directory being written.
pub struct PendingDir {
    out: PathBuf,
    tmp: PathBuf,
    force: bool,
    committed: bool,
}

impl PendingDir {
    /// Starts writing the dataset that will live at `out`. Fails if `out` exists, unless
    /// `force`, in which case it is replaced only once the new one is complete.
    pub fn create(out: &Path, force: bool) -> anyhow::Result<Self> {
        if out.exists() && !force {
            bail!(
                "{}: already exists (pass --force to replace it)",
                out.display()
            );
        }
        let name = out
            .file_name()
            .ok_or_else(|| anyhow::anyhow!("{}: not a directory name", out.display()))?;
        let parent = out
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        if !parent.is_dir() {
            bail!("{}: parent directory does not exist", out.display());
        }
        let tmp = parent.join(format!(
            ".{}.partial-{}",
            name.to_string_lossy(),
            std::process::id()
        ));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp)
                .with_context(|| format!("{}: cannot clear", tmp.display()))?;
        }
        std::fs::create_dir(&tmp).with_context(|| format!("{}: cannot create", tmp.display()))?;
        Ok(Self {
            out: out.to_path_buf(),
            tmp,
            force,
            committed: false,
        })
    }

    /// Where files go while writing.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Writes `bytes` to `name` inside the pending directory through a temporary name.
    pub fn write_file(&self, name: &str, bytes: &[u8]) -> anyhow::Result<()> {
        let path = self.tmp.join(name);
        let partial = self.tmp.join(format!("{name}.partial"));
        std::fs::write(&partial, bytes)
            .with_context(|| format!("{}: cannot write", partial.display()))?;
        std::fs::rename(&partial, &path)
            .with_context(|| format!("{}: cannot rename", path.display()))
    }

    /// Moves the finished directory into place, replacing an old one when forced.
    pub fn commit(mut self) -> anyhow::Result<()> {
        if self.out.exists() {
            if !self.force {
                bail!(
                    "{}: appeared while writing; not replacing it",
                    self.out.display()
                );
            }
            let old = self.tmp.with_extension("old");
            std::fs::rename(&self.out, &old).with_context(|| {
                format!("{}: cannot move the old dataset aside", self.out.display())
            })?;
            std::fs::rename(&self.tmp, &self.out).with_context(|| {
                format!("{}: cannot move the new dataset in", self.out.display())
            })?;
            std::fs::remove_dir_all(&old)
                .with_context(|| format!("{}: cannot remove", old.display()))?;
        } else {
            std::fs::rename(&self.tmp, &self.out).with_context(|| {
                format!("{}: cannot move the new dataset in", self.out.display())
            })?;
        }
        self.committed = true;
        Ok(())
    }
}

impl Drop for PendingDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}
