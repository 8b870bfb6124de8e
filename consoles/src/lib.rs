//! The actor, controller and assistant consoles (egui) of a capture session, clients of the
//! capture daemon's control server (`lingo_schemas::control`).
//!
//! * [`client`]: the WebSocket client (ids queued until acknowledged, resend after reconnect,
//!   reconnect with backoff, connection state);
//! * [`model`]: what a console knows, built only from server messages;
//! * [`console`]: one console (model + client + the view of its role), with [`actor`],
//!   [`controller`] and [`assistant`] views, the top-down [`minimap`] and the [`theme`];
//! * [`app`]: the native window (eframe, glow);
//! * [`render`] and [`screenshot`]: offscreen software rendering to PNG, no GPU needed.

pub mod actor;
pub mod app;
pub mod assistant;
pub mod client;
pub mod console;
pub mod controller;
pub mod minimap;
pub mod model;
pub mod render;
pub mod screenshot;
pub mod theme;

pub use app::{ConsoleError, LaunchOptions};
pub use client::{Client, ClientConfig, Connection, TokenSource};
pub use console::Console;
pub use model::ConsoleModel;
