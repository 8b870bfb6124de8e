//! Batch jobs that turn raw takes into the Parquet store: marker clean-up, SMPL-X fitting,
//! object binding, clip segmentation, mirroring and text augmentation.
//!
//! The flow of one take ([`pipeline::Pipeline`]): [`takes`] reads the raw take, [`frames`]
//! puts the layout's markers on a regular grid in the canonical world (Y up, metres),
//! [`cleanup`] repairs them, [`frames`] resamples them to 30 fps, [`fit`] fits the body,
//! [`objects`] binds grasped objects to hands, [`clips`] cuts clips at instruction advances,
//! [`text`] adds paraphrases, [`mirror`] doubles everything left/right, and [`store`] writes
//! it; [`reader`] is the training side. [`import`] writes the same store from the LINGO release,
//! AMASS (with HumanML3D texts) and BVH files. The store layout is documented in `STORE.md`.

pub mod cleanup;
pub mod clips;
pub mod events;
pub mod fit;
pub mod frames;
pub mod import;
pub mod mirror;
pub mod objects;
pub mod pipeline;
pub mod reader;
pub mod store;
pub mod takes;
pub mod text;
