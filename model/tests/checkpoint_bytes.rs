//! Saved weights are reproducible: the same parameters give the same safetensors bytes (a
//! run's checkpoints are compared byte for byte by the end-to-end determinism test), and the
//! sorted header still loads back to the same values.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use lingo_model::burn::nn::{Linear, LinearConfig};
use lingo_model::burn::tensor::Device;
use lingo_model::checkpoint::{load_weights, save_weights, weights_bytes};

#[test]
fn the_same_weights_give_the_same_bytes_and_load_back() {
    let device = Device::flex();
    let layer: Linear = LinearConfig::new(3, 2).init(&device);
    let first = weights_bytes(&layer).unwrap();
    // burn-store keeps the header's metadata (three keys) in a HashMap, ordered anew per save.
    for i in 0..8 {
        assert!(weights_bytes(&layer).unwrap() == first, "save {i} differs from the first");
    }
    let len = u64::from_le_bytes(first[..8].try_into().unwrap()) as usize;
    assert_eq!(len % 8, 0, "the header is padded to 8 bytes");
    let header: serde_json::Value = serde_json::from_slice(&first[8..8 + len]).unwrap();
    assert_eq!(header["__metadata__"]["format"], "lingo-model", "{header}");

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("w.safetensors");
    save_weights(&layer, &path).unwrap();
    let fresh: Linear = LinearConfig::new(3, 2).init(&device);
    let loaded = load_weights(fresh, &path).unwrap();
    let values = |l: &Linear| l.weight.val().into_data().try_to_vec::<f32>().unwrap();
    assert_eq!(values(&loaded), values(&layer));
}
