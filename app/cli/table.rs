//! Arguments every tabletop command shares: which families, which blocks, how noisy.

use clap::Args;
use groot_core::env::tabletop::blocks::BlockSet;
use groot_core::env::tabletop::oracle::OracleConfig;
use groot_core::env::tabletop::tasks::Family;

/// Every family, as the default for `--families`.
const ALL_FAMILIES: &str = "block_to_block,block_to_absolute_location,block_to_relative_location,block_to_block_relative_location,separate";

#[derive(Args, Debug)]
pub struct TableArgs {
    /// Task families, comma-separated (episodes take them in turn).
    #[arg(long, default_value = ALL_FAMILIES)]
    families: String,
    /// Standard deviation of the oracle's action noise, metres.
    #[arg(long, default_value_t = OracleConfig::default().noise)]
    noise: f32,
    /// Which blocks are on the table.
    #[arg(long, value_enum, default_value = "eight")]
    block_set: BlockSetArg,
}

/// `--block-set` values.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum BlockSetArg {
    /// All eight blocks.
    Eight,
    /// One block per colour and shape.
    Four,
}

impl TableArgs {
    /// The families, parsed.
    pub fn families(&self) -> anyhow::Result<Vec<Family>> {
        self.families
            .split(',')
            .map(|name| Family::from_name(name.trim()))
            .collect::<anyhow::Result<_>>()
            .map_err(|e| anyhow::anyhow!("--families: {e}"))
    }

    /// The oracle's settings, checked.
    pub fn oracle(&self) -> anyhow::Result<OracleConfig> {
        anyhow::ensure!(
            self.noise >= 0.0 && self.noise.is_finite(),
            "--noise must be a non-negative number, got {}",
            self.noise
        );
        Ok(OracleConfig { noise: self.noise })
    }

    /// The blocks on the table.
    pub fn block_set(&self) -> BlockSet {
        match self.block_set {
            BlockSetArg::Eight => BlockSet::Eight,
            BlockSetArg::Four => BlockSet::Four,
        }
    }
}
