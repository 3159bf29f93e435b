//! `gsg security keystore DIR`: the DDS Security keystore of a scenario's graph (SROS2's layout;
//! `gsg_nodes::security` has the rules and the documents; docs/ros2.md, "Security").

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Subcommand;

#[derive(Subcommand)]
pub enum Command {
    /// Create (or complete) a keystore: an identity CA and a permissions CA (kept when present),
    /// the governance, and one enclave per node of the scenario's graph (`enclaves/gsg/<node>`),
    /// each with its certificate, key and permissions. Use it with `gsg launch --secure DIR`.
    Keystore {
        /// The keystore folder (created if missing).
        dir: PathBuf,
        /// The scenario whose graph the enclaves are for (its agents' names).
        #[arg(long, default_value = "ss-15")]
        scenario: String,
        /// How long the certificates and permissions are valid (days).
        #[arg(long, default_value_t = 3650)]
        days: u32,
    },
}

pub fn run(a: Command) -> Result<()> {
    match a {
        Command::Keystore { dir, scenario, days } => {
            anyhow::ensure!((1..=36_500).contains(&days), "--days {days}: between 1 and 36500");
            let l = gsg_nodes::cli::load_scenario(&scenario, None, None)?;
            // Every node a launch of this scenario can start, the recorder, the bridge and the
            // team relay included.
            let options = gsg_nodes::plan::GraphOptions {
                scenario: scenario.clone(),
                record: Some(PathBuf::from("bag")),
                foxglove: Some(0),
                team: gsg_nodes::agent::TeamMode::Relay,
                ..Default::default()
            };
            let nodes = gsg_nodes::plan::graph(&l.game, &options);
            let now = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .context("the system clock is before 1970")?
                .as_secs() as i64;
            let r = gsg_nodes::security::create_keystore(&dir, &l.game, &nodes, days, now)
                .with_context(|| format!("creating the keystore {}", dir.display()))?;
            if r.cas_created.is_empty() {
                println!("keystore {}: CAs kept", dir.display());
            }
            for c in &r.cas_created {
                println!("created CA {}", c.display());
            }
            println!("{} enclaves for {scenario} in {}:", r.enclaves.len(), dir.join("enclaves").display());
            let names: Vec<&str> = r.enclaves.iter().map(|(n, _)| n.as_str()).collect();
            println!("  {}", names.join(", "));
            println!("run the graph secured: gsg launch --scenario {scenario} --secure {}", dir.display());
        }
    }
    Ok(())
}
