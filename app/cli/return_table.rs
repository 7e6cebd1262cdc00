//! The Markdown table of an Atari return evaluation (from `groot eval` or its JSON).

use groot_core::eval::returns::{ReturnColumn, ReturnInstruction};

/// One Markdown table: a row per game and target, a column per instruction, each cell
/// `TargetResult::summary` (`none`, which has no target, in every row of its game); then
/// Spearman's correlation per game, with its 95% bootstrap interval in brackets.
pub fn markdown(columns: &[ReturnColumn]) -> String {
    let targets: Vec<f64> = columns
        .iter()
        .find(|c| c.instruction != ReturnInstruction::None)
        .and_then(|c| c.games.first())
        .map(|g| g.targets.iter().filter_map(|t| t.target).collect())
        .unwrap_or_default();
    let Some(first) = columns.first() else {
        return String::new();
    };
    let mut out = "| game | target |".to_string();
    for c in columns {
        out += &format!(" {} |", c.instruction.name());
    }
    out += "\n|---|---:|";
    out += &"---:|".repeat(columns.len());
    out += "\n";
    for (g, game) in first.games.iter().map(|g| g.game).enumerate() {
        let rows = if targets.is_empty() {
            vec![None]
        } else {
            targets.iter().map(Some).collect()
        };
        for (t, target) in rows.iter().enumerate() {
            let target = target.map_or("—".into(), |v| format!("{v:+.1}"));
            out += &format!("| {} | {target} |", game.name());
            for c in columns {
                let cells = &c.games[g].targets;
                let cell = cells.get(t).unwrap_or(&cells[0]); // `none` has one row
                out += &format!(" {} |", cell.summary());
            }
            out += "\n";
        }
        out += &format!("| {} | Spearman |", game.name());
        for c in columns {
            out += &match (c.games[g].spearman, c.games[g].spearman_interval()) {
                (Some(rho), Some([lo, hi])) => format!(" {rho:+.2} [{lo:+.2}, {hi:+.2}] |"),
                (Some(rho), None) => format!(" {rho:+.2} |"),
                _ => " — |".into(),
            };
        }
        out += "\n";
    }
    out
}
