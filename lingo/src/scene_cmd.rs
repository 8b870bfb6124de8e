//! `lingo scene …`: list, inspect, voxelize, plan walks in and compose scenes.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Subcommand;
use lingo_scene::path::{PathOptions, WalkPath, find_path};
use lingo_scene::preview::{self, TopDownOverlay};
use lingo_scene::walkable::WalkableParams;
use lingo_scene::{
    DualVoxels, Mobility, OccupancyGrid, Scene, VoxelStage, WalkableMap, builtin, dual_voxels,
};
use serde::Serialize;

use crate::files::{write_npy_u8, write_png_rgb};

/// Edge of the precomputed scene occupancy cells, metres.
pub const GRID_CELL: f32 = lingo_scene::grid::DEFAULT_CELL;

/// How far `lingo scene path` moves a blocked start or goal to the nearest walkable cell.
const SNAP_RADIUS: f32 = 0.6;

/// Subcommands of `lingo scene`.
#[derive(Debug, Subcommand)]
pub enum SceneCommand {
    /// Print the names of the built-in rooms, one a line.
    List,
    /// Summarise a scene: meshes, bounds, objects, what they afford and their anchors.
    Info {
        /// A built-in room name or a .glb/.gltf/.obj path (spec beside it as <stem>.spec.json).
        scene: String,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Write the dual 32³ voxel grids (current, predictive) around a body as one .npy, plus
    /// PNG previews for a person to look at.
    ///
    /// The .npy holds uint8 of shape (2, 32, 32, 32): [grid][height][forward][lateral], grid 0
    /// the current and 1 the predictive one; 1 = occupied or outside the scene. Each grid spans
    /// 1.2 m × 1.2 m about its centre, turned to the heading, and 0.1–1.2 m above the floor;
    /// lateral index 31 is the body's left. The predictive grid sits 0.8 m towards --goal
    /// (locomotion), on --object (a static object), or repeats the current grid (a hand-held
    /// --object, or neither option). Next to FILE it writes <stem>.png (height slices, low to
    /// high, forward up) and <stem>_top.png (top-down map with both boxes).
    ///
    /// Example: lingo scene voxelize living_room --at 0,0.9,0 --heading 90 --goal 2,0,1 --out vox.npy
    Voxelize {
        /// A built-in room name or a scene path.
        scene: String,
        /// Pelvis position X,Y,Z in metres (x and z place the grids; y is not used).
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
        at: [f32; 3],
        /// Body heading in degrees about +Y (0 faces +Z, 90 faces +X).
        #[arg(long, allow_hyphen_values = true)]
        heading: f32,
        /// Locomotion goal X,Y,Z: the predictive grid sits 0.8 m towards it.
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, conflicts_with = "object")]
        goal: Option<[f32; 3]>,
        /// Object id from the scene spec (see `lingo scene info`) for an interaction.
        #[arg(long)]
        object: Option<String>,
        /// Output .npy path.
        #[arg(long)]
        out: PathBuf,
    },
    /// Plan a walk with A* on the walkable map (floor free up to 1.9 m, dilated by 0.25 m).
    Path {
        /// A built-in room name or a scene path.
        scene: String,
        /// Start X,Z in metres.
        #[arg(long, value_parser = parse_vec2, allow_hyphen_values = true)]
        from: [f32; 2],
        /// Goal X,Z in metres.
        #[arg(long, value_parser = parse_vec2, allow_hyphen_values = true)]
        to: [f32; 2],
        /// Body radius in metres.
        #[arg(long, default_value_t = 0.25)]
        radius: f32,
        /// Also write a top-down PNG with the path.
        #[arg(long)]
        png: Option<PathBuf>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Compose a room GLB and its interaction spec from a Sweet Home 3D furniture library and a
    /// layout file (see scene/assets/layouts/living_room.json for the format).
    Compose {
        /// The .sh3f furniture library.
        #[arg(long, default_value = lingo_scene::furniture::DEFAULT_LIBRARY)]
        catalog: PathBuf,
        /// Layout JSON: room size, walls, placed items.
        #[arg(long)]
        layout: PathBuf,
        /// Output .glb; the spec is written beside it as <stem>.spec.json.
        #[arg(long)]
        out: PathBuf,
    },
}

/// Runs a `lingo scene` subcommand.
pub fn run(cmd: SceneCommand) -> Result<()> {
    match cmd {
        SceneCommand::List => {
            for name in builtin::names() {
                println!("{name}");
            }
            Ok(())
        }
        SceneCommand::Info { scene, json } => {
            let scene = resolve(&scene)?;
            let info = SceneInfo::of(&scene);
            if json {
                println!("{}", serde_json::to_string_pretty(&info)?);
            } else {
                print!("{}", info.text());
            }
            Ok(())
        }
        SceneCommand::Voxelize { scene, at, heading, goal, object, out } => {
            let scene = resolve(&scene)?;
            let grid = precompute(&scene)?;
            let stage = stage_for(&scene, goal, object.as_deref())?;
            let written = voxelize(&grid, at, heading, stage, &out)?;
            for line in written.describe() {
                println!("{line}");
            }
            Ok(())
        }
        SceneCommand::Path { scene, from, to, radius, png, json } => {
            let scene = resolve(&scene)?;
            let grid = precompute(&scene)?;
            let params = WalkableParams { body_radius: radius, ..WalkableParams::default() };
            let map = WalkableMap::from_grid(&grid, params);
            let walk = plan_walk(&map, from, to)?;
            if let Some(png) = &png {
                let overlay = TopDownOverlay {
                    path: &walk.path.waypoints,
                    goal: walk.path.waypoints.last().copied(),
                    ..TopDownOverlay::default()
                };
                let img = preview::top_down(&grid, Some(&map), &overlay, 2);
                write_png_rgb(png, img.width as u32, img.height as u32, &img.rgb)?;
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&walk)?);
            } else {
                for note in &walk.notes {
                    println!("note: {note}");
                }
                println!(
                    "path: {} waypoints, {:.2} m",
                    walk.path.waypoints.len(),
                    walk.path.length
                );
                for w in &walk.path.waypoints {
                    println!("  {:.3}, {:.3}", w[0], w[2]);
                }
            }
            if let Some(png) = png {
                println!("wrote {}", png.display());
            }
            Ok(())
        }
        SceneCommand::Compose { catalog, layout, out } => {
            let (meshes, spec) = lingo_scene::compose::compose_from_layout(&catalog, &layout)
                .with_context(|| format!("composing {}", layout.display()))?;
            let spec_path = lingo_scene::compose::write_room(&out, &meshes, &spec)
                .with_context(|| format!("writing {}", out.display()))?;
            println!("wrote {} ({} meshes)", out.display(), meshes.len());
            println!("wrote {} ({} objects)", spec_path.display(), spec.objects.len());
            Ok(())
        }
    }
}

/// Resolves SCENE: a built-in name or a scene path.
pub fn resolve(scene: &str) -> Result<Scene> {
    builtin::resolve(scene).with_context(|| format!("loading scene '{scene}'"))
}

/// The precomputed 2 cm occupancy of a scene's static geometry (hand-held objects move, so
/// they are left out, as the paper represents them apart from the voxels).
pub fn precompute(scene: &Scene) -> Result<OccupancyGrid> {
    scene
        .static_occupancy_grid(GRID_CELL)
        .with_context(|| format!("precomputing the occupancy grid of '{}'", scene.id))
}

/// The voxel stage from the command line's --goal / --object.
pub fn stage_for(
    scene: &Scene,
    goal: Option<[f32; 3]>,
    object: Option<&str>,
) -> Result<VoxelStage> {
    if let Some(goal) = goal {
        return Ok(VoxelStage::Locomotion { goal });
    }
    let Some(id) = object else {
        return Ok(VoxelStage::HandHeld);
    };
    let Some(obj) = scene.spec.object(id) else {
        let known: Vec<&str> = scene.spec.objects.iter().map(|o| o.id.as_str()).collect();
        bail!("scene '{}' has no object '{id}'; its objects are: {}", scene.id, known.join(", "));
    };
    Ok(match obj.mobility {
        Mobility::Static => VoxelStage::SceneInteraction { object_center: obj.aabb.center() },
        Mobility::HandHeld => VoxelStage::HandHeld,
    })
}

/// What `voxelize` wrote.
pub struct Voxelized {
    /// The dual grids.
    pub dual: DualVoxels,
    /// The .npy path.
    pub npy: PathBuf,
    /// The height-slice preview.
    pub slices_png: PathBuf,
    /// The top-down preview.
    pub top_png: PathBuf,
}

impl Voxelized {
    /// Lines for the terminal.
    pub fn describe(&self) -> Vec<String> {
        vec![
            format!(
                "wrote {} (uint8, shape (2, 32, 32, 32); occupied: current {}, predictive {})",
                self.npy.display(),
                self.dual.current.count(),
                self.dual.predictive.count()
            ),
            format!("wrote {} (height slices, low to high)", self.slices_png.display()),
            format!("wrote {} (top-down map with both grid boxes)", self.top_png.display()),
        ]
    }
}

/// Computes the dual grids at `at`/`heading` and writes the .npy and both PNGs.
pub fn voxelize(
    grid: &OccupancyGrid,
    at: [f32; 3],
    heading: f32,
    stage: VoxelStage,
    out: &Path,
) -> Result<Voxelized> {
    anyhow::ensure!(heading.is_finite(), "--heading must be a finite number of degrees");
    let dual = dual_voxels(grid, at, heading, stage);
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut data = Vec::with_capacity(2 * dual.current.data.len());
    data.extend_from_slice(&dual.current.data);
    data.extend_from_slice(&dual.predictive.data);
    write_npy_u8(out, &[2, 32, 32, 32], &data)?;

    let stem = out.file_stem().and_then(|s| s.to_str()).unwrap_or("voxels");
    let slices_png = out.with_file_name(format!("{stem}.png"));
    let tiles = preview::voxel_tiles(&dual);
    write_png_rgb(&slices_png, tiles.width as u32, tiles.height as u32, &tiles.rgb)?;

    let goal = match stage {
        VoxelStage::Locomotion { goal } => Some(goal),
        VoxelStage::SceneInteraction { object_center } => Some(object_center),
        VoxelStage::HandHeld => None,
    };
    let overlay =
        TopDownOverlay { dual: Some(&dual), pelvis: Some((at, heading)), goal, path: &[] };
    let top = preview::top_down(grid, None, &overlay, 2);
    let top_png = out.with_file_name(format!("{stem}_top.png"));
    write_png_rgb(&top_png, top.width as u32, top.height as u32, &top.rgb)?;
    Ok(Voxelized { dual, npy: out.to_path_buf(), slices_png, top_png })
}

/// A planned walk and what was adjusted to find it.
#[derive(Debug, Serialize)]
pub struct Walk {
    /// The path.
    #[serde(serialize_with = "ser_path")]
    pub path: WalkPath,
    /// Adjustments made (an end moved off an obstacle).
    pub notes: Vec<String>,
}

fn ser_path<S: serde::Serializer>(p: &WalkPath, s: S) -> Result<S::Ok, S::Error> {
    #[derive(Serialize)]
    struct P<'a> {
        waypoints: &'a [[f32; 3]],
        length_m: f32,
    }
    P { waypoints: &p.waypoints, length_m: p.length }.serialize(s)
}

/// A* from `from` to `to` (x, z), moving a blocked end to the nearest walkable cell.
pub fn plan_walk(map: &WalkableMap, from: [f32; 2], to: [f32; 2]) -> Result<Walk> {
    let mut notes = Vec::new();
    let mut snap = |what: &str, p: [f32; 2]| -> Result<[f32; 2]> {
        if map.is_walkable(p[0], p[1]) {
            return Ok(p);
        }
        match map.nearest_walkable(p[0], p[1], SNAP_RADIUS) {
            Some(q) => {
                notes.push(format!(
                    "{what} ({:.2}, {:.2}) is blocked; moved to ({:.2}, {:.2})",
                    p[0], p[1], q[0], q[1]
                ));
                Ok(q)
            }
            None => bail!(
                "{what} ({:.2}, {:.2}) is not walkable and no walkable floor lies within {SNAP_RADIUS} m",
                p[0],
                p[1]
            ),
        }
    };
    let a = snap("start", from)?;
    let b = snap("goal", to)?;
    let path = find_path(map, [a[0], 0.0, a[1]], [b[0], 0.0, b[1]], PathOptions { simplify: true })
        .with_context(|| {
            format!(
                "no walkable path from ({:.2}, {:.2}) to ({:.2}, {:.2})",
                a[0], a[1], b[0], b[1]
            )
        })?;
    Ok(Walk { path, notes })
}

/// The summary that `lingo scene info` prints.
#[derive(Debug, Serialize)]
pub struct SceneInfo {
    id: String,
    meshes: usize,
    triangles: usize,
    bounds: lingo_scene::Aabb,
    floor_y: f32,
    objects: Vec<ObjectInfo>,
}

#[derive(Debug, Serialize)]
struct ObjectInfo {
    id: String,
    category: String,
    mobility: Mobility,
    size_m: [f32; 3],
    center: [f32; 3],
    affordances: Vec<String>,
    anchors: usize,
}

impl SceneInfo {
    /// Summarises `scene`.
    pub fn of(scene: &Scene) -> SceneInfo {
        let objects = scene
            .spec
            .objects
            .iter()
            .map(|o| ObjectInfo {
                id: o.id.clone(),
                category: o.category.clone(),
                mobility: o.mobility,
                size_m: [0, 1, 2].map(|i| o.aabb.max[i] - o.aabb.min[i]),
                center: o.aabb.center(),
                affordances: o
                    .interactions
                    .iter()
                    .map(|i| {
                        serde_json::to_value(i.affordance)
                            .ok()
                            .and_then(|v| v.as_str().map(str::to_string))
                            .unwrap_or_else(|| format!("{:?}", i.affordance))
                    })
                    .collect(),
                anchors: o.interactions.iter().map(|i| i.anchors.len()).sum(),
            })
            .collect();
        SceneInfo {
            id: scene.id.clone(),
            meshes: scene.meshes.len(),
            triangles: scene.meshes.iter().map(|m| m.triangles.len()).sum(),
            bounds: scene.bounds(),
            floor_y: scene.spec.floor_y,
            objects,
        }
    }

    fn text(&self) -> String {
        let b = &self.bounds;
        let mut s = format!(
            "scene:     {}\nmeshes:    {} ({} triangles)\nbounds:    x {:.2}..{:.2}, y {:.2}..{:.2}, z {:.2}..{:.2} m\nfloor:     y = {:.2} m\nobjects:   {}\n",
            self.id,
            self.meshes,
            self.triangles,
            b.min[0],
            b.max[0],
            b.min[1],
            b.max[1],
            b.min[2],
            b.max[2],
            self.floor_y,
            self.objects.len()
        );
        for o in &self.objects {
            let mobility = match o.mobility {
                Mobility::Static => "static",
                Mobility::HandHeld => "hand-held",
            };
            s.push_str(&format!(
                "  {:<14} {:<12} {:<9} at ({:5.2}, {:4.2}, {:5.2})  {:.2}×{:.2}×{:.2} m  {} ({} anchors)\n",
                o.id,
                o.category,
                mobility,
                o.center[0],
                o.center[1],
                o.center[2],
                o.size_m[0],
                o.size_m[1],
                o.size_m[2],
                o.affordances.join(", "),
                o.anchors
            ));
        }
        s
    }
}

/// Parses "X,Y,Z" (metres) for the command line.
pub fn parse_vec3(s: &str) -> Result<[f32; 3], String> {
    parse_floats::<3>(s)
}

/// Parses "X,Z" (metres) for the command line.
pub fn parse_vec2(s: &str) -> Result<[f32; 2], String> {
    parse_floats::<2>(s)
}

fn parse_floats<const N: usize>(s: &str) -> Result<[f32; N], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(format!("expected {N} comma-separated numbers, got '{s}'"));
    }
    let mut out = [0.0f32; N];
    for (o, p) in out.iter_mut().zip(&parts) {
        let v: f32 = p.parse().map_err(|_| format!("'{p}' in '{s}' is not a number"))?;
        if !v.is_finite() {
            return Err(format!("'{p}' in '{s}' is not finite"));
        }
        *o = v;
    }
    Ok(out)
}
