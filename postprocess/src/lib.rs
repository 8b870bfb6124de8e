//! Batch jobs that turn raw takes into the Parquet store: marker clean-up, SMPL-X fitting,
//! object binding, clip segmentation, mirroring and text augmentation.

pub mod fit;
