//! `gsg bag info|repair|dump|replay` and `gsg render`: recorded patrols (rosbag2, MCAP storage).

use std::io::Write as _;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Args as ClapArgs, Subcommand};

#[derive(Subcommand)]
pub enum Command {
    /// Like `ros2 bag info`: files, size, duration, and per topic its type and message count.
    Info {
        /// A bag folder (or its .mcap file).
        bag: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Mend a bag whose recorder was killed: keep every finished chunk, rewrite the summary and
    /// metadata.yaml (the damaged file is kept as <name>.damaged).
    Repair { bag: PathBuf },
    /// Every message as JSON Lines: {"topic", "type", "log_time", "msg"}.
    Dump {
        bag: PathBuf,
        /// Only these topics (comma separated).
        #[arg(long, value_delimiter = ',')]
        topic: Vec<String>,
        /// Write here instead of stdout.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Publish a bag again over DDS (like `ros2 bag play`), e.g. for a dashboard.
    Replay {
        bag: PathBuf,
        /// Playback speed (2 = twice as fast).
        #[arg(long, default_value_t = 1.0)]
        rate: f64,
        /// Wait up to this long for a subscriber on every topic before starting.
        #[arg(long, default_value_t = 3.0)]
        wait_s: f64,
    },
}

pub fn run(a: Command) -> Result<()> {
    match a {
        Command::Info { bag, json } => {
            let info = gsg_bag::info(&bag).with_context(|| format!("reading bag {}", bag.display()))?;
            if json {
                println!("{}", serde_json::to_string_pretty(&info)?);
            } else {
                print!("{info}");
            }
            Ok(())
        }
        Command::Repair { bag } => {
            let r = gsg_bag::repair(&bag).with_context(|| format!("repairing bag {}", bag.display()))?;
            if r.rebuilt_mcap {
                println!(
                    "repaired {}: {} messages kept{}; the damaged file is kept as {}",
                    bag.display(),
                    r.recovered_messages,
                    r.stopped_at.map(|s| format!(" (the scan stopped at: {s})")).unwrap_or_default(),
                    r.damaged_copy.map(|p| p.display().to_string()).unwrap_or_default()
                );
            } else {
                println!("{} was complete ({} messages); metadata.yaml rewritten", bag.display(), r.recovered_messages);
            }
            Ok(())
        }
        Command::Dump { bag, topic, out } => {
            let c = gsg_bag::read_bag(&bag).with_context(|| format!("reading bag {}", bag.display()))?;
            for t in &topic {
                if !c.topics.iter().any(|x| &x.name == t) {
                    bail!(
                        "--topic {t}: not in {} (topics: {})",
                        bag.display(),
                        c.topics.iter().map(|x| x.name.as_str()).collect::<Vec<_>>().join(", ")
                    );
                }
            }
            let mut w: Box<dyn std::io::Write> = match &out {
                Some(p) => Box::new(std::io::BufWriter::new(
                    std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
                )),
                None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
            };
            for (i, m) in c.messages.iter().enumerate() {
                let t = &c.topics[m.topic];
                if !topic.is_empty() && !topic.contains(&t.name) {
                    continue;
                }
                let msg = match gsg_bag::decode_json(&t.ros_type, &m.data) {
                    Some(Ok(v)) => v,
                    Some(Err(e)) => bail!("{}: message {i} on {}: {e}", bag.display(), t.name),
                    None => serde_json::Value::Null,
                };
                let line = serde_json::json!({"topic": t.name, "type": t.ros_type, "log_time": m.log_time, "msg": msg});
                writeln!(w, "{line}")?;
            }
            w.flush()?;
            Ok(())
        }
        Command::Replay { bag, rate, wait_s } => {
            gsg_nodes::cli::install_stop_handlers();
            if !(wait_s.is_finite() && wait_s >= 0.0) {
                bail!("--wait-s {wait_s}: give seconds >= 0");
            }
            gsg_nodes::replay::run(gsg_nodes::replay::ReplayConfig {
                bag,
                rate,
                wait_for_subscribers: Duration::from_secs_f64(wait_s),
            })?;
            gsg_nodes::common::print_published();
            Ok(())
        }
    }
}

#[derive(ClapArgs)]
pub struct RenderArgs {
    /// A recorded bag (folder or .mcap).
    bag: PathBuf,
    /// The episode to draw.
    #[arg(long, default_value_t = 0)]
    episode: u64,
    /// FILE.gif (one frame per step) or FILE.png (every step on one sheet).
    #[arg(long)]
    out: PathBuf,
    /// Milliseconds per GIF frame.
    #[arg(long, default_value_t = 400)]
    frame_ms: u32,
    /// Instead: an attack heatmap over every recorded episode beside the density map (PNG).
    #[arg(long)]
    heatmap: bool,
}

pub fn render(a: RenderArgs) -> Result<()> {
    if a.heatmap {
        let counts = crate::render::attack_heatmap(&a.bag, &a.out)?;
        println!("wrote {} ({} attacker-steps)", a.out.display(), counts.iter().sum::<f64>());
    } else {
        let frames = crate::render::render_episode(&a.bag, a.episode, &a.out, a.frame_ms)?;
        println!("wrote {} ({frames} frames of episode {})", a.out.display(), a.episode);
    }
    Ok(())
}
