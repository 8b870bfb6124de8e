//! `lingo console`: the actor, controller and assistant consoles (windows), their offscreen
//! screenshots, and a whole session on one machine (daemon with the simulated actor plus the
//! three consoles).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use lingo_capture::daemon::{Daemon, DaemonConfig};
use lingo_consoles::LaunchOptions;
use lingo_schemas::Role;

/// Arguments of `lingo console`.
#[derive(Debug, Args)]
pub struct ConsoleArgs {
    #[command(subcommand)]
    cmd: ConsoleCmd,
}

#[derive(Debug, Subcommand)]
enum ConsoleCmd {
    /// The actor's console: the instruction in large text, the next step, progress and, for
    /// walks, a mini-map with the goal. Example:
    /// `lingo console actor --connect ws://127.0.0.1:7000 --token-file takes/tokens/actor.token`
    Actor(ConnectArgs),
    /// The controller's console: takes (F5 start, F8 stop), next instruction (N), locomotion
    /// hints (arrow keys, Q/E turn, X stop), live status, alerts and the top-down view.
    Controller(ConnectArgs),
    /// The assistant's console: grasp/release per hand (left Q/A, right P/L), the object
    /// nearest that hand first, per-hand log, undo of the last mark within 5 s (Backspace).
    Assistant(ConnectArgs),
    /// Renders each console showing a sample session offscreen (software, no GPU) to
    /// `<out>/actor.png`, `controller.png` and `assistant.png`.
    Screenshot(ScreenshotArgs),
    /// Starts the daemon with the simulated actor (sim markers and headset) and opens the
    /// three consoles on this machine; Ctrl-C or closing every console ends it.
    Session(SessionArgs),
}

#[derive(Debug, Args)]
struct ConnectArgs {
    /// The daemon's control server, as `lingo capture serve` prints it (`listening ws://…`).
    #[arg(long, value_name = "ws://HOST:PORT")]
    connect: String,
    /// This role's tokens file, `ROLE.token` in the daemon's tokens directory (`tokens DIR` in
    /// its output; default `<takes_dir>/tokens`), or that directory (only `ROLE.token` is
    /// read). A combined tokens.json of an older daemon still works (only this role's entry
    /// is read). Read again on every reconnect.
    #[arg(long, value_name = "FILE")]
    token_file: PathBuf,
    /// Scene for the map and the assistant's objects: a built-in room (`living_room`) or a
    /// `.glb`/`.obj`/`.spec.json` path. Without it the map shows only the actor.
    #[arg(long, value_name = "SCENE")]
    scene: Option<String>,
    /// Client id (default `<role>-<random>`, fresh each start). Message ids restart at 1 with
    /// every console start, so reusing an id makes the daemon take new messages for resends
    /// of answered ones (it remembers answers for hours, and across its restarts).
    #[arg(long)]
    client_id: Option<String>,
    /// Window size in points, `WxH`.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    size: [u32; 2],
}

#[derive(Debug, Args)]
struct ScreenshotArgs {
    /// Directory for the PNGs (created).
    #[arg(long, default_value = "out/consoles")]
    out: PathBuf,
    /// Scene of the sample session (built-in name or path).
    #[arg(long, default_value = lingo_scene::builtin::DEFAULT)]
    scene: String,
    /// Image size in pixels, `WxH`.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    size: [u32; 2],
}

/// Arguments of `lingo console session` (also `lingo demo --with-consoles`).
#[derive(Debug, Clone, Args)]
pub struct SessionArgs {
    /// Built-in room or scene path the simulated actor performs in.
    #[arg(long, default_value = lingo_scene::builtin::DEFAULT)]
    pub scene: String,
    /// Directory of the takes (and the tokens file).
    #[arg(long, default_value = "out/session/takes")]
    pub takes: PathBuf,
    /// Seed of the simulated actor's plan.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

fn parse_size(text: &str) -> Result<[u32; 2], String> {
    let (w, h) = text.split_once(['x', 'X']).ok_or("expected WxH, e.g. 1280x720")?;
    let p = |s: &str| s.trim().parse::<u32>().ok().filter(|v| (64..=8192).contains(v));
    match (p(w), p(h)) {
        (Some(w), Some(h)) => Ok([w, h]),
        _ => Err(format!("'{text}': expected WxH with each side 64..8192 pixels")),
    }
}

/// Runs `lingo console`.
pub fn run(args: &ConsoleArgs) -> Result<()> {
    match &args.cmd {
        ConsoleCmd::Actor(a) => window(Role::Actor, a),
        ConsoleCmd::Controller(a) => window(Role::Controller, a),
        ConsoleCmd::Assistant(a) => window(Role::Assistant, a),
        ConsoleCmd::Screenshot(a) => screenshot(a),
        ConsoleCmd::Session(a) => run_session(a),
    }
}

fn window(role: Role, a: &ConnectArgs) -> Result<()> {
    let opts = LaunchOptions {
        role,
        url: a.connect.clone(),
        token_file: a.token_file.clone(),
        scene: a.scene.clone(),
        client_id: a.client_id.clone(),
        size: [a.size[0] as f32, a.size[1] as f32],
    };
    lingo_consoles::app::run(opts).with_context(|| format!("{} console", role.as_str()))
}

fn screenshot(a: &ScreenshotArgs) -> Result<()> {
    let spec = lingo_consoles::app::load_spec(&a.scene)?;
    let files = lingo_consoles::screenshot::write_screenshots(&a.out, &spec, a.size)?;
    for f in files {
        println!("wrote {}", f.display());
    }
    Ok(())
}

/// Starts the daemon with the simulated actor and the three console windows (child
/// processes of this program); ends on Ctrl-C or when every console is closed.
pub fn run_session(a: &SessionArgs) -> Result<()> {
    let exe = std::env::current_exe().context("finding this program to start the consoles")?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    rt.block_on(async {
        let cfg = DaemonConfig {
            markers: format!("sim:{}", a.scene),
            headset: "sim".into(),
            takes_dir: a.takes.clone(),
            sim_seed: a.seed,
            ..DaemonConfig::default()
        };
        let daemon = Daemon::start(cfg).await?;
        let url = format!("ws://{}", daemon.addr());
        println!("listening {url}");
        println!("tokens {}", daemon.token_dir().display());
        let mut children = Vec::new();
        for role in Role::ALL {
            let child = std::process::Command::new(&exe)
                .args(["console", role.as_str(), "--connect", &url, "--token-file"])
                .arg(daemon.token_file(role))
                // Each console's own random client id: message ids restart at 1 with every
                // console, and a fixed id would match answers the daemon recovered from the
                // last take's log (a new start_take taken for a resend).
                .args(["--scene", &a.scene])
                .spawn()
                .with_context(|| format!("starting the {} console", role.as_str()))?;
            println!("started the {} console (pid {})", role.as_str(), child.id());
            children.push(child);
        }
        println!("controller: F5 starts a take, N advances; Ctrl-C here ends the session");
        let all_closed = async {
            loop {
                tokio::time::sleep(Duration::from_millis(500)).await;
                if children.iter_mut().all(|c| matches!(c.try_wait(), Ok(Some(_)))) {
                    break;
                }
            }
        };
        let report = daemon
            .run(async {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    () = all_closed => println!("every console closed"),
                }
            })
            .await;
        for c in &mut children {
            // Consoles of an ended session would only keep reconnecting.
            let _ = c.kill();
            let _ = c.wait();
        }
        let report = report?;
        for t in &report.takes {
            println!("recorded {} {}", t.take_id, t.dir.display());
        }
        anyhow::Ok(())
    })?;
    Ok(())
}
