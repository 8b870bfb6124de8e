//! Training of the LINGO motion diffusion model and its stage scheduler from a store written
//! by `lingo postprocess`: windows in their canonical frames, a voxel cache, the split by
//! take, normalisation, the loop with AdamW, EMA and checkpoints, and exact resume.
//!
//! ```no_run
//! use std::sync::{Arc, atomic::AtomicBool};
//! let opts = lingo_train::TrainOptions {
//!     store: "out/demo/store".into(),
//!     config: lingo_model::ModelConfig::preset("tiny").unwrap(),
//!     config_given: true,
//!     out: "runs/tiny".into(),
//!     steps: Some(200),
//!     batch: None,
//!     seed: 0,
//!     device: lingo_model::DeviceKind::Cpu,
//!     resume: false,
//!     progress: true,
//!     threads: 2,
//!     stop: Arc::new(AtomicBool::new(false)),
//!     text_fallback: true,
//!     sources: Vec::new(),
//! };
//! let summary = lingo_train::train(&opts).unwrap();
//! println!("{} steps, validation loss {:?} -> {:?}", summary.steps, summary.val_before, summary.val_after);
//! ```

pub mod batch;
pub mod checkpoint;
pub mod error;
pub mod params;
pub mod prepare;
pub mod report;
pub mod split;
pub mod trainer;
pub mod voxels;
pub mod windows;

pub use error::TrainError;
pub use trainer::{TrainOptions, TrainSummary, learning_rate, train};
