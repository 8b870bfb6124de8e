//! The control server for the consoles: authentication by role token ([`auth`]) and the
//! WebSocket server ([`server`]) that speaks the protocol of `lingo_schemas::control`.

pub mod auth;
pub mod dedupe;
pub mod limits;
pub mod oversize;
pub mod server;

pub use auth::{AuthError, Tokens};
pub use limits::ServerLimits;
pub use server::{ServerShared, serve};
