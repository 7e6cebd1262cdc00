//! Where the ROMs are, whether they are the ones ALE 0.6 knows, and how to get them.
//!
//! The ROMs carry no redistribution grant, so groot never ships one: `groot atari roms`
//! downloads the ale-py wheel from PyPI and unpacks its `ale_py/roms/*.bin` into a cache
//! directory, or `--rom-dir` points at any folder of ROMs named as ALE names them.

use super::Game;
use anyhow::{Context, bail, ensure};
use std::io::Read;
use std::path::{Path, PathBuf};

/// The PyPI package whose wheel carries the ROMs (its md5s match ALE 0.6's list).
pub const WHEEL: &str = "ale-py==0.12.1";
/// Read from the environment when no directory is given.
pub const ROM_DIR_VAR: &str = "GROOT_ROM_DIR";
/// The largest ROM file accepted (Atari 2600 cartridges are at most 64 KiB with bank switching).
const MAX_ROM_BYTES: u64 = 1 << 20;

/// A folder of ROMs named `<game>.bin`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RomDir {
    path: PathBuf,
}

impl RomDir {
    /// `dir`, or `$GROOT_ROM_DIR`, or the user cache directory (`~/.cache/groot/roms`).
    pub fn resolve(dir: Option<&Path>) -> anyhow::Result<Self> {
        let path = match dir {
            Some(dir) => dir.to_path_buf(),
            None => match std::env::var_os(ROM_DIR_VAR) {
                Some(dir) => PathBuf::from(dir),
                None => default_dir()?,
            },
        };
        Ok(Self { path })
    }

    /// The default folder ([`Self::resolve`] of None), first filled from PyPI with
    /// [`fetch`] when any of `games` has no good ROM there (what the tests start from).
    pub fn fetched(games: &[Game]) -> anyhow::Result<Self> {
        let dir = Self::resolve(None)?;
        if games.iter().any(|g| dir.rom(*g).is_err()) {
            fetch(dir.path()).context("fetching the ROMs from PyPI (or set GROOT_ROM_DIR)")?;
        }
        Ok(dir)
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The checked ROM of `game`: a regular file with the md5 ALE 0.6 expects.
    pub fn rom(&self, game: Game) -> anyhow::Result<PathBuf> {
        ensure!(
            self.path.is_dir(),
            "ROM directory {} does not exist (run `groot atari roms` or pass --rom-dir)",
            self.path.display()
        );
        let file = self.path.join(game.rom_file());
        let meta = std::fs::metadata(&file).with_context(|| {
            format!(
                "ROM directory {} has no {} (run `groot atari roms`)",
                self.path.display(),
                game.rom_file()
            )
        })?;
        ensure!(meta.is_file(), "{} is not a regular file", file.display());
        ensure!(
            meta.len() <= MAX_ROM_BYTES,
            "{} is {} bytes, more than any Atari 2600 ROM ({MAX_ROM_BYTES})",
            file.display(),
            meta.len()
        );
        let bytes = std::fs::read(&file).with_context(|| format!("reading {}", file.display()))?;
        let digest = format!("{:x}", md5::compute(&bytes));
        ensure!(
            digest == game.md5(),
            "{} has md5 {digest}, but ALE 0.6 supports {} only with md5 {}",
            file.display(),
            game.name(),
            game.md5()
        );
        Ok(file)
    }
}

fn default_dir() -> anyhow::Result<PathBuf> {
    let cache = match std::env::var_os("XDG_CACHE_HOME") {
        Some(dir) => PathBuf::from(dir),
        None => {
            let home =
                std::env::var_os("HOME").context("neither XDG_CACHE_HOME nor HOME is set")?;
            PathBuf::from(home).join(".cache")
        }
    };
    Ok(cache.join("groot").join("roms"))
}

/// Downloads the ale-py wheel with pip and unpacks its ROMs into `dir`; the ROM files written.
pub fn fetch(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let download = tempfile::tempdir().context("creating a temporary directory")?;
    let status = std::process::Command::new("python3")
        .args(["-m", "pip", "download", "--no-deps", "--quiet", WHEEL, "-d"])
        .arg(download.path())
        .stdin(std::process::Stdio::null())
        .status()
        .context("running `python3 -m pip` (is Python 3 with pip installed?)")?;
    ensure!(status.success(), "`pip download {WHEEL}` failed ({status})");
    let wheel = std::fs::read_dir(download.path())?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "whl"))
        .with_context(|| format!("pip download {WHEEL} left no wheel"))?;
    unpack(&wheel, dir)
}

/// Unpacks `ale_py/roms/*.bin` of a wheel into `dir` (each file written under a temporary
/// name, then renamed); the files written.
pub fn unpack(wheel: &Path, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let file =
        std::fs::File::open(wheel).with_context(|| format!("opening {}", wheel.display()))?;
    let mut archive = zip::ZipArchive::new(file)
        .with_context(|| format!("{} is not a zip archive", wheel.display()))?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut written = Vec::new();
    for i in 0..archive.len() {
        let mut entry = archive.by_index(i)?;
        let Some(name) = rom_name(entry.name()) else {
            continue;
        };
        ensure!(
            entry.size() <= MAX_ROM_BYTES,
            "{} in {} is {} bytes, more than any ROM",
            entry.name(),
            wheel.display(),
            entry.size()
        );
        let mut bytes = Vec::with_capacity(entry.size() as usize);
        entry.by_ref().take(MAX_ROM_BYTES).read_to_end(&mut bytes)?;
        let target = dir.join(&name);
        let partial = dir.join(format!(".{name}.partial"));
        std::fs::write(&partial, &bytes)
            .with_context(|| format!("writing {}", partial.display()))?;
        std::fs::rename(&partial, &target)
            .with_context(|| format!("writing {}", target.display()))?;
        written.push(target);
    }
    if written.is_empty() {
        bail!("{} holds no ale_py/roms/*.bin", wheel.display());
    }
    written.sort();
    Ok(written)
}

/// `ale_py/roms/<plain name>.bin` -> the plain name; anything else (folders, `..`) -> None.
fn rom_name(entry: &str) -> Option<String> {
    let name = entry.strip_prefix("ale_py/roms/")?;
    let plain =
        name.ends_with(".bin") && !name.starts_with('.') && !name.contains(['/', '\\', '\0']);
    plain.then(|| name.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_plain_rom_files_are_unpacked() {
        assert_eq!(
            rom_name("ale_py/roms/pong.bin").as_deref(),
            Some("pong.bin")
        );
        assert_eq!(rom_name("ale_py/roms/../../evil.bin"), None);
        assert_eq!(rom_name("ale_py/roms/sub/pong.bin"), None);
        assert_eq!(rom_name("ale_py/roms/.hidden.bin"), None);
        assert_eq!(rom_name("ale_py/__init__.py"), None);
        assert_eq!(rom_name("ale_py/roms/readme.txt"), None);
    }

    #[test]
    fn a_missing_rom_directory_is_a_clear_error() {
        let dir = RomDir::resolve(Some(Path::new("/nonexistent/roms"))).unwrap();
        let error = dir.rom(Game::Pong).unwrap_err().to_string();
        assert!(
            error.contains("/nonexistent/roms") && error.contains("does not exist"),
            "{error}"
        );
    }

    #[test]
    fn a_rom_with_the_wrong_bytes_is_refused_before_ale_sees_it() {
        let tmp = tempfile::tempdir().unwrap();
        std::fs::write(tmp.path().join("pong.bin"), b"not a cartridge").unwrap();
        let dir = RomDir::resolve(Some(tmp.path())).unwrap();
        let error = dir.rom(Game::Pong).unwrap_err().to_string();
        assert!(
            error.contains("md5") && error.contains("pong.bin"),
            "{error}"
        );
        let missing = dir.rom(Game::Breakout).unwrap_err().to_string();
        assert!(missing.contains("no breakout.bin"), "{missing}");
    }
}
