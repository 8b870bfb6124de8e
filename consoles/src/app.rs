//! The native window of a console (eframe with glow): `lingo console actor|controller|assistant`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use lingo_scene::InteractionSpec;
use lingo_schemas::Role;

use crate::client::{Client, ClientConfig, TokenSource};
use crate::console::Console;

/// Why a console could not start.
#[derive(Debug, thiserror::Error)]
pub enum ConsoleError {
    /// The scene (for the map and the object list) could not be loaded.
    #[error("scene '{scene}': {message}")]
    Scene {
        /// The scene named.
        scene: String,
        /// What failed.
        message: String,
    },
    /// The network thread could not start.
    #[error("starting the console's network thread: {0}")]
    Io(#[from] std::io::Error),
    /// The window could not open (no display, no GL).
    #[error(
        "opening the console window: {0} (is DISPLAY set? the consoles need X11 and OpenGL 2+)"
    )]
    Window(String),
}

/// How `lingo console <role>` starts.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    /// The console's role.
    pub role: Role,
    /// Server URL, `ws://HOST:PORT`.
    pub url: String,
    /// This role's tokens file (`<role>.token`) or the daemon's tokens directory.
    pub token_file: PathBuf,
    /// Scene: a built-in name or a `.glb`/`.gltf`/`.obj`/`.spec.json` path.
    pub scene: Option<String>,
    /// Stable client id (default: `<role>-<random>`).
    pub client_id: Option<String>,
    /// Window size, points.
    pub size: [f32; 2],
}

/// The interaction spec of a scene: a built-in room by name, a `.spec.json` file, or the
/// `<stem>.spec.json` beside a mesh file.
pub fn load_spec(scene: &str) -> Result<InteractionSpec, ConsoleError> {
    let fail = |message: String| ConsoleError::Scene { scene: scene.into(), message };
    if lingo_scene::builtin::names().contains(&scene) {
        return lingo_scene::builtin::spec(scene).map_err(|e| fail(e.to_string()));
    }
    let path = Path::new(scene);
    let spec_path = if scene.ends_with(".spec.json") {
        path.to_path_buf()
    } else {
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
        path.with_file_name(format!("{stem}.spec.json"))
    };
    lingo_scene::scene::read_spec(&spec_path).map_err(|e| {
        fail(format!(
            "{e} (expected a built-in scene ({}) or a scene file with its .spec.json)",
            lingo_scene::builtin::names().join(", ")
        ))
    })
}

/// A console connected to the daemon (its client starts connecting at once).
pub fn connect(opts: &LaunchOptions) -> Result<Console, ConsoleError> {
    let spec = opts.scene.as_deref().map(load_spec).transpose()?;
    let mut cfg =
        ClientConfig::new(opts.url.clone(), TokenSource::File(opts.token_file.clone()), opts.role);
    if let Some(id) = &opts.client_id {
        cfg.client_id = id.clone();
    }
    let client = Client::start(cfg)?;
    Ok(Console::new(opts.role, Some(client), spec))
}

struct ConsoleApp(Console);

impl eframe::App for ConsoleApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.0.ui(ui);
        // Server messages wake the UI through the client; this only keeps the connection
        // badge and undo countdown honest when nothing arrives.
        ui.ctx().request_repaint_after(Duration::from_millis(500));
    }
}

/// Opens the console's window and runs it until it is closed.
pub fn run(opts: LaunchOptions) -> Result<(), ConsoleError> {
    let console = connect(&opts)?;
    let title = format!("lingo {} console — {}", opts.role.as_str(), opts.url);
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size(opts.size).with_title(&title),
        ..Default::default()
    };
    eframe::run_native(
        &title,
        native,
        Box::new(move |cc| {
            console.wake_on_messages(&cc.egui_ctx);
            Ok(Box::new(ConsoleApp(console)))
        }),
    )
    .map_err(|e| ConsoleError::Window(e.to_string()))
}
