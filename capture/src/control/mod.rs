//! The control server for the consoles: authentication by role token ([`auth`]) and the
//! WebSocket server ([`server`]) that speaks the protocol of `lingo_schemas::control`.

pub mod auth;
pub mod oversize;
pub mod server;

pub use auth::{AuthError, Tokens};
pub use server::{ServerShared, serve};
