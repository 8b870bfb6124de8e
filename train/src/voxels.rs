//! The dual voxel grids of every window, computed once (in parallel over the cores) and kept
//! as packed bits, with a cache file beside the run so that a resumed run does not redo them.
//! A mirrored window's grids come from the mirrored scene.

use std::collections::HashMap;
use std::path::Path;

use lingo_model::ModelConfig;
use lingo_postprocess::store::{NO_SCENE, SCENE_GRID_FILE};
use lingo_scene::grid::{DEFAULT_CELL, OccupancyGrid};
use lingo_scene::scene::Scene;
use lingo_scene::voxel::{DualVoxels, VOXEL_RES, VoxelStage, dual_voxels};

use crate::error::TrainError;
use crate::windows::Window;

/// Bytes of one packed 32³ grid.
const GRID_BYTES: usize = VOXEL_RES * VOXEL_RES * VOXEL_RES / 8;

/// Occupancy grids by (scene, mirrored), with the scenes' object centres.
pub struct SceneGrids {
    grids: HashMap<(String, bool), OccupancyGrid>,
    objects: HashMap<(String, String), [f32; 3]>,
}

impl SceneGrids {
    /// Loads every scene the windows use from `STORE/scenes/<id>/` (or the built-in rooms).
    pub fn load(store_root: &Path, windows: &[Window]) -> Result<SceneGrids, TrainError> {
        let mut grids = HashMap::new();
        let mut objects = HashMap::new();
        let mut ids: Vec<&str> = windows.iter().map(|w| w.scene_id.as_str()).collect();
        ids.sort_unstable();
        ids.dedup();
        for id in ids {
            let grid = match stored_grid(store_root, id, windows)? {
                Some(grid) => grid,
                None => {
                    let scene = load_scene(store_root, id)?;
                    scene_objects(id, &scene, &mut objects);
                    scene.static_occupancy_grid(DEFAULT_CELL).map_err(|e| TrainError::Scene {
                        scene: id.to_string(),
                        message: e.to_string(),
                    })?
                }
            };
            grids.insert((id.to_string(), true), grid.mirrored_x());
            grids.insert((id.to_string(), false), grid);
        }
        Ok(SceneGrids { grids, objects })
    }

    /// The grid of a scene, mirrored or not.
    pub fn grid(&self, scene: &str, mirrored: bool) -> Option<&OccupancyGrid> {
        self.grids.get(&(scene.to_string(), mirrored))
    }

    /// The dual grids of one window.
    pub fn window_voxels(&self, w: &Window) -> Result<DualVoxels, TrainError> {
        let grid = self.grid(&w.scene_id, w.mirrored).ok_or_else(|| TrainError::Scene {
            scene: w.scene_id.clone(),
            message: "not loaded".into(),
        })?;
        let stage = match (w.voxel_stage, &w.object_id) {
            (VoxelStage::SceneInteraction { .. }, Some(obj)) => {
                let key = if w.mirrored { format!("{obj}#m") } else { obj.clone() };
                match self.objects.get(&(w.scene_id.clone(), key)) {
                    Some(&object_center) => VoxelStage::SceneInteraction { object_center },
                    None => w.voxel_stage,
                }
            }
            (s, _) => s,
        };
        Ok(dual_voxels(grid, w.pelvis, w.canonical.heading_deg, stage))
    }
}

/// The object centres of a mesh scene's spec, and their mirrors (`<id>#m`).
fn scene_objects(id: &str, scene: &Scene, objects: &mut HashMap<(String, String), [f32; 3]>) {
    for o in &scene.spec.objects {
        let c = [0, 1, 2].map(|i| 0.5 * (o.aabb.min[i] + o.aabb.max[i]));
        objects.insert((id.to_string(), o.id.clone()), c);
        objects.insert((id.to_string(), format!("{}#m", o.id)), [-c[0], c[1], c[2]]);
    }
}

/// A scene given as a grid rather than a mesh: free space around the windows for motion
/// without a scene ([`NO_SCENE`]), or `scenes/<id>/occupancy.grid` (the LINGO release's
/// occupancy, as imported). `None` for a mesh scene.
fn stored_grid(
    store_root: &Path,
    id: &str,
    windows: &[Window],
) -> Result<Option<OccupancyGrid>, TrainError> {
    let err = |e: lingo_scene::SceneError| TrainError::Scene {
        scene: id.to_string(),
        message: e.to_string(),
    };
    if id == NO_SCENE {
        return free_grid(windows.iter().filter(|w| w.scene_id == id)).map(Some).map_err(err);
    }
    let path = store_root.join("scenes").join(id).join(SCENE_GRID_FILE);
    if path.is_file() { OccupancyGrid::load(&path).map(Some).map_err(err) } else { Ok(None) }
}

/// An empty grid (coarse cells: nothing to resolve) with the floor at y = 0, 4 m beyond every
/// window's pelvis either way, and its x mirror (the mirrored windows) included.
fn free_grid<'a>(
    windows: impl Iterator<Item = &'a Window>,
) -> Result<OccupancyGrid, lingo_scene::SceneError> {
    let (mut x, mut z) = (0.0f32, (0.0f32, 0.0f32));
    for w in windows {
        x = x.max(w.pelvis[0].abs());
        z = (z.0.min(w.pelvis[2]), z.1.max(w.pelvis[2]));
    }
    let (lo, hi) = ([-x - 4.0, 0.0, z.0 - 4.0], [x + 4.0, 3.0, z.1 + 4.0]);
    OccupancyGrid::empty(lingo_scene::Aabb { min: lo, max: hi }, 0.0, 0.25)
}

/// A store scene: `scenes/<id>/scene.glb` with its `spec.json`, else the built-in room.
pub fn load_scene(store_root: &Path, id: &str) -> Result<Scene, TrainError> {
    let dir = store_root.join("scenes").join(id);
    let (glb, spec) = (dir.join("scene.glb"), dir.join("spec.json"));
    if glb.is_file() && spec.is_file() {
        return Scene::load(&glb, &spec)
            .map_err(|e| TrainError::Scene { scene: id.to_string(), message: e.to_string() });
    }
    lingo_scene::builtin::load(id).map_err(|_| TrainError::Scene {
        scene: id.to_string(),
        message: format!("no {} and no built-in room of that name", glb.display()),
    })
}

/// Packed voxels of all windows: current then predictive grid, each [`GRID_BYTES`].
pub struct VoxelCache {
    bits: Vec<u8>,
    per_window: usize,
}

fn pack(grid: &[u8], out: &mut Vec<u8>) {
    for chunk in grid.chunks(8) {
        out.push(chunk.iter().enumerate().fold(0u8, |b, (i, &v)| b | ((v & 1) << i)));
    }
}

impl VoxelCache {
    /// Computes every window's grids on `threads` threads.
    pub fn compute(
        grids: &SceneGrids,
        windows: &[Window],
        threads: usize,
    ) -> Result<VoxelCache, TrainError> {
        let per_window = 2 * GRID_BYTES;
        let threads = threads.clamp(1, 16);
        let chunk = windows.len().div_ceil(threads).max(1);
        let parts: Vec<Result<Vec<u8>, TrainError>> = std::thread::scope(|s| {
            let handles: Vec<_> = windows
                .chunks(chunk)
                .map(|ws| {
                    s.spawn(move || {
                        let mut out = Vec::with_capacity(ws.len() * per_window);
                        for w in ws {
                            let d = grids.window_voxels(w)?;
                            pack(&d.current.data, &mut out);
                            pack(&d.predictive.data, &mut out);
                        }
                        Ok(out)
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|_| Err(TrainError::Worker)))
                .collect()
        });
        let mut bits = Vec::with_capacity(windows.len() * per_window);
        for p in parts {
            bits.extend(p?);
        }
        Ok(VoxelCache { bits, per_window })
    }

    /// Reads a cache file written by [`VoxelCache::save`] for `n` windows, if it matches.
    pub fn load(path: &Path, key: &str, n: usize) -> Option<VoxelCache> {
        let bytes = std::fs::read(path).ok()?;
        let (head, bits) = bytes.split_at(bytes.iter().position(|&b| b == b'\n')? + 1);
        let per_window = 2 * GRID_BYTES;
        (head == format!("{key}\n").as_bytes() && bits.len() == n * per_window)
            .then(|| VoxelCache { bits: bits.to_vec(), per_window })
    }

    /// Writes the cache with a key line (store manifest hash and window count).
    pub fn save(&self, path: &Path, key: &str) -> Result<(), TrainError> {
        let mut bytes = format!("{key}\n").into_bytes();
        bytes.extend_from_slice(&self.bits);
        lingo_model::checkpoint::write_atomic(path, &bytes).map_err(TrainError::Model)
    }

    /// Window `i`'s voxel image as `C × 32 × 32` floats: heights as channels (current grid,
    /// then predictive when `dual`), rows forward, columns lateral.
    pub fn image(&self, i: usize, dual: bool, out: &mut Vec<f32>) {
        let bytes = &self.bits[i * self.per_window..(i + 1) * self.per_window];
        let n = if dual { 2 * GRID_BYTES } else { GRID_BYTES };
        for &b in &bytes[..n] {
            for k in 0..8 {
                out.push(((b >> k) & 1) as f32);
            }
        }
    }

    /// Unpacked 0/1 values of window `i`'s grid (0 current, 1 predictive).
    pub fn grid(&self, i: usize, which: usize) -> Vec<u8> {
        let start = i * self.per_window + which * GRID_BYTES;
        self.bits[start..start + GRID_BYTES]
            .iter()
            .flat_map(|&b| (0..8).map(move |k| (b >> k) & 1))
            .collect()
    }
}

/// Channels of the voxel image for a config.
pub fn channels(cfg: &ModelConfig) -> usize {
    cfg.voxel_channels()
}
