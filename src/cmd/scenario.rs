use anyhow::Result;
use clap::Subcommand;
use gsg_core::Scenario;

#[derive(Subcommand)]
pub enum Command {
    /// Print a scenario with every field resolved (TOML), and its density map.
    Show {
        /// A preset (`ss-15`, ...) or a TOML file.
        scenario: String,
    },
    /// Check a scenario; prints `ok` or the first broken rule, naming file and field.
    Validate { scenario: String },
    /// List the presets.
    List,
}

pub fn run(a: Command) -> Result<()> {
    match a {
        Command::Show { scenario } => {
            let l = super::common::load_scenario(&scenario, None, None)?;
            let mut s = l.scenario.clone();
            s.patrol.steps = Some(s.horizon());
            println!("# scenario {} (T resolved to {})", l.origin, s.horizon());
            print!("{}", toml::to_string(&s)?);
            println!("\n# density (rows top to bottom, max-normalised)");
            for row in l.density.rows() {
                let cells: Vec<String> = row.iter().map(|v| format!("{v:.2}")).collect();
                println!("# {}", cells.join(" "));
            }
        }
        Command::Validate { scenario } => {
            let l = super::common::load_scenario(&scenario, None, None)?;
            println!(
                "ok: {} ({}x{}, {} drones, {} rangers, {} attackers, T = {})",
                l.origin,
                l.game.n(),
                l.game.n(),
                l.game.n_drones(),
                l.game.n_rangers(),
                l.game.n_attackers(),
                l.game.horizon()
            );
        }
        Command::List => {
            for p in Scenario::PRESETS {
                let s = Scenario::preset(p).expect("preset");
                println!(
                    "{p}\t{0}x{0}\t{1:?} density\t{2} drones, {3} rangers, {4} attacker(s)\tT = {5}",
                    s.park.grid,
                    s.park.density,
                    s.agents.drones,
                    s.agents.rangers,
                    s.agents.attackers,
                    s.horizon()
                );
            }
        }
    }
    Ok(())
}
