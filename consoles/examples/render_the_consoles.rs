//! The consoles on their own, with no daemon and no window: each of the three consoles is fed
//! a sample session (the server messages a daemon would send) and drawn by the crate's
//! software renderer to a PNG. Run with
//! `cargo run --release -p lingo-consoles --example render_the_consoles [OUT_DIR]`;
//! to open a real console against a running daemon use `lingo console actor`.

use lingo_consoles::screenshot::{DEFAULT_SIZE, render_console, sample_console};
use lingo_schemas::Role;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args_os()
        .nth(1)
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("lingo-consoles-example"));
    std::fs::create_dir_all(&out)?;
    let spec = lingo_scene::builtin::spec("living_room")?;
    for role in [Role::Actor, Role::Controller, Role::Assistant] {
        let mut console = sample_console(role, &spec);
        let image = render_console(&mut console, DEFAULT_SIZE);
        let path = out.join(format!("{role:?}.png").to_lowercase());
        image.write_png(&path)?;
        println!("{role:?} console: {}", path.display());
    }
    Ok(())
}
