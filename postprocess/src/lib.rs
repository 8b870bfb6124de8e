//! Batch jobs that turn raw takes into the Parquet store: marker clean-up, SMPL-X fitting,
//! object binding, clip segmentation, mirroring and text augmentation.
//!
//! Not built yet: the post-processing issue fills this crate.
