//! The README's commands table, run as written on the tiny config: every cheap line of its
//! tabletop block is run in order in a fresh directory (sizes shrunk, the tiny config for
//! cpu's, optional flags dropped), so the table cannot drift from the binary.

use std::path::Path;

mod common;
use common::groot_command;

/// The tabletop commands block: the first `sh` block after "## Commands".
fn commands(readme: &str) -> Vec<String> {
    let section = readme
        .split("## Commands")
        .nth(1)
        .expect("a Commands section");
    let block = section.split("```sh").nth(1).expect("an sh block");
    let block = block.split("```").next().unwrap_or_default();
    block
        .lines()
        .map(|l| l.split(" # ").next().unwrap_or_default().trim().to_string())
        .filter(|l| l.starts_with("groot "))
        .collect()
}

/// Lines that need a window, a viewer, a GPU, an hour or a file the table does not make.
fn skipped(line: &str) -> bool {
    ["inspect", "screenshot", "bench", "--connect", "\"...\""]
        .iter()
        .any(|s| line.contains(s))
        || (line.starts_with("groot experiment") && !line.contains("--list"))
}

/// The line as the test runs it: `[optional]` flags dropped, the first of `a|b` choices, and
/// sizes a test can afford.
fn shrunk(line: &str) -> Vec<String> {
    let mut words = Vec::new();
    let mut depth = 0;
    for word in line.split_whitespace().skip(1) {
        if word.starts_with('[') {
            depth += 1;
        }
        if depth == 0 {
            words.push(word.split('|').next().unwrap_or(word).to_string());
        }
        if word.ends_with(']') {
            depth -= 1;
        }
    }
    let command = words[0].clone();
    for i in 1..words.len() {
        let flag = words[i - 1].clone();
        let value = &mut words[i];
        match (flag.as_str(), value.as_str()) {
            ("--config", "cpu" | "cpu_continue") => *value = "tiny".into(),
            ("--episodes", "1000") => *value = "30".into(),
            ("--episodes", _) if command != "gen" => *value = "2".into(),
            ("--image-size", _) => *value = "16".into(),
            ("--data", "data100k") => *value = "data/t1k".into(),
            _ => {}
        }
    }
    if command == "embed" {
        words.extend(["--perplexity", "3"].map(String::from));
    }
    let costly = ["train", "state-policy"].contains(&words[0].as_str());
    if costly && !words.iter().any(|w| w == "--steps") {
        words.extend(["--steps".into(), "3".into()]);
    }
    if words[0] == "state-policy" {
        words.extend(["--episodes", "1", "--seeds", "0"].map(String::from));
    }
    words
}

#[test]
fn the_readme_commands_run_as_written_on_the_tiny_config() {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let lines: Vec<String> = commands(&readme)
        .into_iter()
        .filter(|l| !skipped(l))
        .collect();
    assert!(lines.len() >= 20, "{lines:?}");
    let dir = tempfile::tempdir().unwrap();
    // A line may need what a later one makes (a slice of a run's held-out episodes comes
    // before the run): failures get a second try after every other line.
    let mut failed = Vec::new();
    for pass in 0..2 {
        let todo = if pass == 0 {
            lines.clone()
        } else {
            std::mem::take(&mut failed)
        };
        for line in todo {
            let args = shrunk(&line);
            let out = groot_command()
                .args(&args)
                .current_dir(dir.path())
                .output()
                .unwrap();
            if !out.status.success() {
                let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
                failed.push(if pass == 0 {
                    line
                } else {
                    format!("{line}: {err}")
                });
            }
        }
    }
    assert!(
        failed.is_empty(),
        "README lines that fail:\n{}",
        failed.join("\n")
    );
}
