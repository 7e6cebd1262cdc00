//! Writing files and directories so that each is complete or absent, never half there: a
//! file through a temporary name, flushed with its directory before the rename; a directory
//! (a dataset, a checkpoint) the same way as a whole.
//!
//! Everything of a directory is written into a hidden sibling `.<name>.partial-<pid>` without a manifest;
//! the manifest goes in last (itself through a temporary name) and then the directory is
//! renamed into place. An interrupted run leaves only the hidden directory, which does not
//! read as a dataset.

use anyhow::{Context, bail};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The environment variable that makes a writer abort (as a kill -9 would stop it) at its
/// N-th crash point, counting from 0: how the tests kill a write at every step.
pub const CRASH_AT: &str = "GROOT_CRASH_AT";

/// A point in a write sequence where a crash must leave the old or the new state readable.
/// Aborts the process here when `GROOT_CRASH_AT` counts down to it.
pub fn crash_point(what: &str) {
    static TARGET: OnceLock<Option<usize>> = OnceLock::new();
    static PASSED: AtomicUsize = AtomicUsize::new(0);
    let Some(target) = *TARGET.get_or_init(|| std::env::var(CRASH_AT).ok()?.parse().ok()) else {
        return;
    };
    if PASSED.fetch_add(1, Ordering::SeqCst) == target {
        eprintln!("{CRASH_AT}={target}: aborting {what}");
        std::process::abort();
    }
}

/// The mode of every file groot writes (before the umask).
pub const FILE_MODE: u32 = 0o644;

/// Writes a single file through a temporary name beside it, flushed to disk, then renames it
/// into place and flushes the directory: after a crash or a power loss the file is the old
/// one or the new one, never a mix.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let tmp = path.with_extension("partial");
    let written = write_synced(&tmp, bytes);
    move_into_place(&tmp, path, written)
}

/// Moves a finished file that another library wrote at `partial` into place at `path`, as
/// [`write_atomic`] does (mode, flush, rename, flush the directory); removes it on failure.
pub fn commit_file(partial: &Path, path: &Path) -> anyhow::Result<()> {
    let finished = std::fs::File::open(partial)
        .with_context(|| format!("{}: cannot open", partial.display()))
        .and_then(|file| finish_file(&file, partial));
    move_into_place(partial, path, finished)
}

/// Renames the flushed file `tmp` (when `ready` is Ok) to `path` and flushes the directory;
/// on any failure `tmp` is removed and nothing is left behind.
fn move_into_place(tmp: &Path, path: &Path, ready: anyhow::Result<()>) -> anyhow::Result<()> {
    let result = ready.and_then(|()| {
        crash_point("after writing a file's temporary copy");
        std::fs::rename(tmp, path).with_context(|| format!("{}: cannot rename", path.display()))
    });
    if result.is_err() {
        let _ = std::fs::remove_file(tmp);
    }
    result?;
    sync_dir(parent_of(path))
}

/// Writes `bytes` to `path` with [`FILE_MODE`] and flushes them to disk.
fn write_synced(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    use std::io::Write;
    let mut file = std::fs::File::create(path)
        .with_context(|| format!("{}: cannot create", path.display()))?;
    file.write_all(bytes)
        .with_context(|| format!("{}: cannot write", path.display()))?;
    finish_file(&file, path)
}

/// Sets [`FILE_MODE`] on an open file and flushes it to disk.
fn finish_file(file: &std::fs::File, path: &Path) -> anyhow::Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        file.set_permissions(std::fs::Permissions::from_mode(FILE_MODE))
            .with_context(|| format!("{}: cannot set its mode", path.display()))?;
    }
    file.sync_all()
        .with_context(|| format!("{}: cannot flush to disk", path.display()))
}

/// Gives every file under `dir` [`FILE_MODE`] and flushes it, then flushes `dir` itself:
/// files written by other libraries (safetensors shards, weights) before a rename.
pub fn sync_tree(dir: &Path) -> anyhow::Result<()> {
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("{}: cannot list", dir.display()))?;
    for entry in entries {
        let path = entry
            .with_context(|| format!("{}: cannot list", dir.display()))?
            .path();
        if path.is_dir() {
            sync_tree(&path)?;
        } else {
            let file = std::fs::File::open(&path)
                .with_context(|| format!("{}: cannot open", path.display()))?;
            finish_file(&file, &path)?;
        }
    }
    sync_dir(dir)
}

/// Flushes a directory's entries (the renames into it) to disk.
fn sync_dir(dir: &Path) -> anyhow::Result<()> {
    #[cfg(unix)]
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("{}: cannot flush to disk", dir.display()))?;
    Ok(())
}

/// The directory `path` is in (`.` for a bare name).
fn parent_of(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Refuses to let a forced write replace `out` unless it is what the writer makes (a
/// directory holding `marker`: a dataset's manifest, a run's config) or an empty directory.
/// A user's folder passed by mistake is never emptied.
fn check_replaceable(out: &Path, marker: &str, what: &str) -> anyhow::Result<()> {
    let empty = std::fs::read_dir(out).is_ok_and(|mut d| d.next().is_none());
    if out.exists() && !empty && !out.join(marker).is_file() {
        bail!(
            "{}: exists and is not a {what} (no {marker}); refusing to replace it",
            out.display()
        );
    }
    Ok(())
}

/// Where [`PendingDir::commit`] moves the directory it replaces: `.<name>.old` beside it.
pub fn aside(out: &Path) -> PathBuf {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    out.with_file_name(format!(".{name}.old"))
}

/// Removes `.<name>.partial-<pid>` directories left by processes that no longer run.
fn remove_stale_partials(parent: &Path, name: &str) {
    let prefix = format!(".{name}.partial-");
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for entry in entries.flatten() {
        let file = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = file
            .strip_prefix(&prefix)
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        let running = Path::new("/proc").join(pid.to_string()).exists();
        if !running && entry.path().is_dir() {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

/// A dataset directory being written.
pub struct PendingDir {
    out: PathBuf,
    tmp: PathBuf,
    force: bool,
    committed: bool,
}

impl PendingDir {
    /// Starts writing the directory that will live at `out` (a `what`, recognised by its
    /// `marker` file). Fails if `out` exists, unless `force`, in which case it is replaced
    /// only once the new one is complete, and only if it is a `what` or empty.
    pub fn create(out: &Path, force: bool, marker: &str, what: &str) -> anyhow::Result<Self> {
        check_replaceable(out, marker, what)?;
        if out.exists() && !force {
            bail!(
                "{}: already exists (pass --force to replace it)",
                out.display()
            );
        }
        let name = out
            .file_name()
            .ok_or_else(|| anyhow::anyhow!("{}: not a directory name", out.display()))?;
        let parent = parent_of(out);
        std::fs::create_dir_all(parent)
            .with_context(|| format!("{}: cannot create its parent directory", out.display()))?;
        let name = name.to_string_lossy();
        remove_stale_partials(parent, &name);
        let tmp = parent.join(format!(".{name}.partial-{}", std::process::id()));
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

    /// Writes `bytes` to `name` inside the pending directory through a temporary name (its
    /// mode and flush to disk come with the whole directory's, in [`PendingDir::commit`]).
    pub fn write_file(&self, name: &str, bytes: &[u8]) -> anyhow::Result<()> {
        let path = self.tmp.join(name);
        let partial = self.tmp.join(format!("{name}.partial"));
        std::fs::write(&partial, bytes)
            .with_context(|| format!("{}: cannot write", partial.display()))?;
        crash_point("after writing a file's temporary copy in a pending directory");
        std::fs::rename(&partial, &path)
            .with_context(|| format!("{}: cannot rename", path.display()))
    }

    /// Moves the finished directory into place, replacing an old one when forced: the old
    /// one is renamed to [`aside`] first, so that a crash between the two renames leaves a
    /// complete directory under one of the two names (readers look there, see
    /// `Run::checkpoint`), and a crash while removing it leaves a stale copy that the next
    /// commit clears.
    pub fn commit(mut self) -> anyhow::Result<()> {
        sync_tree(&self.tmp)?;
        crash_point("before committing a directory");
        let old = aside(&self.out);
        if self.out.exists() {
            if !self.force {
                bail!(
                    "{}: appeared while writing; not replacing it",
                    self.out.display()
                );
            }
            if old.exists() {
                std::fs::remove_dir_all(&old)
                    .with_context(|| format!("{}: cannot remove a stale copy", old.display()))?;
            }
            std::fs::rename(&self.out, &old).with_context(|| {
                format!("{}: cannot move the old dataset aside", self.out.display())
            })?;
            crash_point("after moving the old directory aside");
        }
        std::fs::rename(&self.tmp, &self.out)
            .with_context(|| format!("{}: cannot move the new dataset in", self.out.display()))?;
        sync_dir(parent_of(&self.out))?;
        crash_point("after moving the new directory in");
        if old.exists() {
            std::fs::remove_dir_all(&old)
                .with_context(|| format!("{}: cannot remove", old.display()))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn commit(out: &Path, marker: &str) -> anyhow::Result<()> {
        let pending = PendingDir::create(out, true, "marker", "test directory")?;
        pending.write_file("marker", marker.as_bytes())?;
        pending.commit()
    }

    fn marker(dir: &Path) -> String {
        std::fs::read_to_string(dir.join("marker")).unwrap()
    }

    #[test]
    fn a_folder_that_is_not_what_the_writer_makes_is_never_replaced() {
        let root = tempfile::tempdir().unwrap();
        let folder = root.path().join("photos");
        std::fs::create_dir(&folder).unwrap();
        std::fs::write(folder.join("cat.png"), b"x").unwrap();
        let err = check_replaceable(&folder, "manifest.json", "dataset").unwrap_err();
        assert!(err.to_string().contains("not a dataset"), "{err}");
        let file = root.path().join("notes.txt");
        std::fs::write(&file, b"x").unwrap();
        assert!(check_replaceable(&file, "manifest.json", "dataset").is_err());
        std::fs::write(folder.join("manifest.json"), b"{}").unwrap();
        check_replaceable(&folder, "manifest.json", "dataset").unwrap();
        check_replaceable(&root.path().join("new"), "manifest.json", "dataset").unwrap();
        std::fs::create_dir(root.path().join("empty")).unwrap();
        check_replaceable(&root.path().join("empty"), "manifest.json", "dataset").unwrap();
    }

    #[test]
    fn a_copy_left_aside_by_a_crash_is_found_and_then_cleared() {
        let root = tempfile::tempdir().unwrap();
        let out = root.path().join("checkpoint");
        commit(&out, "1").unwrap();
        // Killed between the two renames: only the aside copy exists.
        std::fs::rename(&out, aside(&out)).unwrap();
        assert_eq!(aside(&out), root.path().join(".checkpoint.old"));
        assert_eq!(marker(&aside(&out)), "1");
        commit(&out, "2").unwrap();
        assert_eq!(marker(&out), "2");
        assert!(!aside(&out).exists());
    }

    #[test]
    fn a_stale_copy_left_by_a_crash_while_removing_it_does_not_wedge_later_commits() {
        let root = tempfile::tempdir().unwrap();
        let out = root.path().join("checkpoint");
        commit(&out, "1").unwrap();
        std::fs::create_dir(aside(&out)).unwrap();
        std::fs::write(aside(&out).join("half-removed"), b"x").unwrap();
        commit(&out, "2").unwrap();
        assert_eq!(marker(&out), "2");
        assert!(!aside(&out).exists());
    }

    #[test]
    fn partial_directories_of_dead_processes_are_removed_and_live_ones_kept() {
        let root = tempfile::tempdir().unwrap();
        let dead = root.path().join(".data.partial-4000000000");
        let live = root.path().join(".data.partial-1"); // pid 1 always runs
        let other = root.path().join(".other.partial-4000000000");
        for d in [&dead, &live, &other] {
            std::fs::create_dir(d).unwrap();
        }
        let pending =
            PendingDir::create(&root.path().join("data"), false, "manifest.json", "dataset")
                .unwrap();
        let own = root
            .path()
            .join(format!(".data.partial-{}", std::process::id()));
        assert_eq!(pending.path(), own);
        assert!(
            !dead.exists(),
            "a dead writer's partial directory is cleared"
        );
        assert!(
            live.exists(),
            "a running writer's partial directory is kept"
        );
        assert!(
            other.exists(),
            "another name's partial directory is left alone"
        );
    }

    #[cfg(unix)]
    #[test]
    fn every_file_a_commit_or_an_atomic_write_leaves_has_one_mode() {
        use std::os::unix::fs::PermissionsExt;
        let root = tempfile::tempdir().unwrap();
        let out = root.path().join("data");
        let pending = PendingDir::create(&out, false, "marker", "test directory").unwrap();
        pending.write_file("marker", b"1").unwrap();
        // A file another library wrote privately, in a subfolder.
        std::fs::create_dir(pending.path().join("shards")).unwrap();
        let private = pending.path().join("shards/0.safetensors");
        std::fs::write(&private, b"x").unwrap();
        std::fs::set_permissions(&private, std::fs::Permissions::from_mode(0o600)).unwrap();
        pending.commit().unwrap();
        let single = root.path().join("metrics.jsonl");
        write_atomic(&single, b"{}").unwrap();
        for path in [out.join("marker"), out.join("shards/0.safetensors"), single] {
            let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, FILE_MODE, "{}", path.display());
        }
    }

    #[test]
    fn a_failed_atomic_write_leaves_nothing_behind() {
        let root = tempfile::tempdir().unwrap();
        let target = root.path().join("clip.gif");
        std::fs::create_dir(&target).unwrap(); // a directory where the file should go
        std::fs::write(target.join("keep"), b"x").unwrap();
        assert!(write_atomic(&target, b"GIF89a").is_err());
        let names: Vec<_> = std::fs::read_dir(root.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("clip.gif")]);
        assert!(target.join("keep").is_file());
    }
}
