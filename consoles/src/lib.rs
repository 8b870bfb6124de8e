//! The actor, controller and assistant consoles (egui), clients of the capture control server.
//!
//! Not built yet: the consoles issue fills this crate.
