//! Reading config files: a bundled config by name (assets/configs), a TOML file, or either
//! with a `base` it starts from and `--set SECTION.KEY=VALUE` assignments laid over it.

use std::path::{Path, PathBuf};

use anyhow::{Context, ensure};

use super::config::{Config, one_line};

impl Config {
    /// Reads and checks a TOML config; a `base` it names is a bundled config or a file
    /// beside this one.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let dir = path.parent().unwrap_or(Path::new("."));
        let table = read_table(path)
            .and_then(|t| with_base(t, dir, 0))
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        Self::from_table(table).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
    }

    /// Parses and checks TOML text; a `base` it names must be a bundled config.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        Self::from_table(with_base(parse_table(text)?, Path::new(""), 0)?)
    }

    /// A bundled config by name, or a config file, with `SECTION.KEY=VALUE` assignments
    /// laid over it (`--set train.lr=5e-4`; a VALUE that is not TOML is a string).
    pub fn resolve(arg: &str, sets: &[String]) -> anyhow::Result<Self> {
        let mut table = match bundled(arg) {
            Some(text) => with_base(parse_table(text)?, Path::new(""), 0)
                .map_err(|e| anyhow::anyhow!("--config {arg}: {e}"))?,
            None => {
                let path = Path::new(arg);
                let dir = path.parent().unwrap_or(Path::new("."));
                read_table(path)
                    .and_then(|t| with_base(t, dir, 0))
                    .map_err(|e| anyhow::anyhow!("{arg}: {e}"))?
            }
        };
        for assignment in sets {
            set(&mut table, assignment).map_err(|e| anyhow::anyhow!("--set {assignment}: {e}"))?;
        }
        let what = if sets.is_empty() {
            ""
        } else {
            " with its --set"
        };
        Self::from_table(table).map_err(|e| anyhow::anyhow!("--config {arg}{what}: {e}"))
    }

    fn from_table(table: toml::Table) -> anyhow::Result<Self> {
        let config: Config = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| anyhow::anyhow!("{}", one_line(&e.to_string())))?;
        config.check()?;
        Ok(config)
    }
}

/// The configs in assets/configs, by the name `--config` and `base` accept.
pub const BUNDLED: [(&str, &str); 8] = [
    ("cpu", include_str!("../../assets/configs/cpu.toml")),
    (
        "cpu_no_heads",
        include_str!("../../assets/configs/cpu_no_heads.toml"),
    ),
    (
        "cpu_continue",
        include_str!("../../assets/configs/cpu_continue.toml"),
    ),
    (
        "cpu_third",
        include_str!("../../assets/configs/cpu_third.toml"),
    ),
    ("tiny", include_str!("../../assets/configs/tiny.toml")),
    ("paper", include_str!("../../assets/configs/paper.toml")),
    ("atari", include_str!("../../assets/configs/atari.toml")),
    (
        "atari-init",
        include_str!("../../assets/configs/atari-init.toml"),
    ),
];

/// A bundled config's TOML text.
pub fn bundled(name: &str) -> Option<&'static str> {
    BUNDLED
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, text)| *text)
}

/// Deepest chain of `base`s followed: a cycle is an error, not a hang.
const MAX_BASE_DEPTH: usize = 8;

fn parse_table(text: &str) -> anyhow::Result<toml::Table> {
    text.parse::<toml::Table>()
        .map_err(|e| anyhow::anyhow!("{}", one_line(&e.to_string())))
}

fn read_table(path: &Path) -> anyhow::Result<toml::Table> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read config", path.display()))?;
    parse_table(&text)
}

/// `table` laid over the config its `base` names (a bundled name, else a file relative to
/// `dir`): each of its tables replaces only the keys it gives, so a config says only what
/// it changes.
fn with_base(mut table: toml::Table, dir: &Path, depth: usize) -> anyhow::Result<toml::Table> {
    let Some(base) = table.remove("base") else {
        return Ok(table);
    };
    let name = base
        .as_str()
        .ok_or_else(|| anyhow::anyhow!("base must be a config name or file, got {base}"))?;
    ensure!(
        depth < MAX_BASE_DEPTH,
        "more than {MAX_BASE_DEPTH} nested bases (a cycle?)"
    );
    let (mut merged, base_dir) = match bundled(name) {
        Some(text) => (parse_table(text)?, PathBuf::new()),
        None if dir.as_os_str().is_empty() => {
            anyhow::bail!(
                "base {name:?} is not a bundled config ({})",
                bundled_names()
            )
        }
        None => {
            let path = dir.join(name);
            let parent = path.parent().unwrap_or(dir).to_path_buf();
            (read_table(&path)?, parent)
        }
    };
    merged =
        with_base(merged, &base_dir, depth + 1).map_err(|e| anyhow::anyhow!("base {name}: {e}"))?;
    for (key, value) in table {
        match (merged.get_mut(&key), value) {
            (Some(toml::Value::Table(into)), toml::Value::Table(from)) => into.extend(from),
            (_, value) => {
                merged.insert(key, value);
            }
        }
    }
    Ok(merged)
}

/// `SECTION.KEY=VALUE` into `table`; the key is checked when the table becomes a config.
fn set(table: &mut toml::Table, assignment: &str) -> anyhow::Result<()> {
    let (path, value) = assignment
        .split_once('=')
        .ok_or_else(|| anyhow::anyhow!("expected SECTION.KEY=VALUE"))?;
    let (section, key) = path
        .trim()
        .split_once('.')
        .ok_or_else(|| anyhow::anyhow!("expected SECTION.KEY=VALUE, e.g. train.lr=5e-4"))?;
    let value = value.trim();
    let parsed = format!("v = {value}").parse::<toml::Table>().ok();
    let value = match parsed {
        Some(mut t) if t.len() == 1 => t.remove("v").expect("one key, v"),
        _ => toml::Value::String(value.to_string()),
    };
    match table
        .entry(section.to_string())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
    {
        toml::Value::Table(t) => {
            t.insert(key.trim().to_string(), value);
            Ok(())
        }
        _ => anyhow::bail!("{section} is not a section"),
    }
}

/// The bundled configs' names, for errors.
pub fn bundled_names() -> String {
    BUNDLED
        .iter()
        .map(|(n, _)| *n)
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Objective;

    const TINY: &str = include_str!("../../assets/configs/tiny.toml");

    #[test]
    fn every_bundled_config_parses() {
        for (name, text) in BUNDLED {
            Config::parse(text).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }

    #[test]
    fn a_base_is_overridden_key_by_key() {
        let cpu = Config::resolve("cpu", &[]).unwrap();
        let no_heads = Config::resolve("cpu_no_heads", &[]).unwrap();
        assert!(cpu.model.goal_head && cpu.model.block_head);
        assert!(!no_heads.model.goal_head && !no_heads.model.block_head);
        let mut expected = cpu.clone();
        (expected.model.goal_head, expected.model.block_head) = (false, false);
        assert_eq!(no_heads, expected);
        // The demo's third stage as its run directory recorded it, key for key.
        let demo = Config::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../assets/demo/run/config.toml"
        )))
        .unwrap();
        assert_eq!(Config::resolve("cpu_third", &[]).unwrap(), demo);
    }

    #[test]
    fn a_base_file_is_found_beside_its_config_and_a_cycle_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let write = |name: &str, text: &str| std::fs::write(dir.path().join(name), text).unwrap();
        write("a.toml", "base = \"b.toml\"\n[train]\nlr = 0.5\n");
        write("b.toml", "base = \"tiny\"\n[train]\nlr = 0.25\nbatch = 3\n");
        let a = Config::load(&dir.path().join("a.toml")).unwrap();
        assert_eq!((a.train.lr, a.train.batch), (0.5, 3));
        assert_eq!(a.model, Config::parse(TINY).unwrap().model);
        write("b.toml", "base = \"a.toml\"\n");
        let err = Config::load(&dir.path().join("a.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("a.toml") && err.contains("nested bases"),
            "{err}"
        );
        let err = Config::parse("base = \"nope\"").unwrap_err().to_string();
        assert!(err.contains("not a bundled config"), "{err}");
    }

    #[test]
    fn set_overrides_one_key_and_names_a_bad_one() {
        let sets = [
            "model.goal_head=false".to_string(),
            "train.objective=no_l_lab".into(),
        ];
        let c = Config::resolve("tiny", &sets).unwrap();
        assert!(!c.model.goal_head);
        assert_eq!(c.train.objective, Objective::NoLLab);
        let mut expected = Config::parse(TINY).unwrap();
        expected.model.goal_head = false;
        expected.train.objective = Objective::NoLLab;
        assert_eq!(c, expected);
        let err = Config::resolve("tiny", &["model.goal_heads=false".into()]).unwrap_err();
        assert!(format!("{err:#}").contains("goal_heads"), "{err:#}");
        let err = Config::resolve("tiny", &["lr=1".into()]).unwrap_err();
        assert!(err.to_string().contains("SECTION.KEY=VALUE"), "{err}");
    }
}
