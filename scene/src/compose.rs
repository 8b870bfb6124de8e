//! Composing a room from a layout file: floor, walls with doorways, and catalogue furniture,
//! plus the interaction spec whose anchors are computed from the placed geometry.
//!
//! The room interior is centred on the origin: x in `[-sx/2, sx/2]`, z in `[-sz/2, sz/2]`,
//! floor at y = 0. Walls are `north` (−z), `south` (+z), `west` (−x) and `east` (+x).
//! An item's heading is degrees about +Y; at 0 its front (Sweet Home 3D's +z) faces +Z.
//! An item is a catalogue model or a procedural `box` (small props such as a TV remote).
//!
//! Anchor rules (all heights relative to the floor, `stand` anchors lie on the floor):
//! - `sit`: pelvis 0.10 m above the seat (the catalogue's `dropOnTopElevation`, or the
//!   layout's `seat_height`), 0.25 m behind the front edge, facing out of the seat; sofas
//!   get one seat per 0.55 m of width. Beds are sat on from their long sides.
//! - `lie`: pelvis 0.10 m above the mattress, 1.0 m from the head end, heading towards the head.
//! - `put_down`: hand anchors 0.02 m above the top at the centre (and quarter points on
//!   tops wider than 0.6 m).
//! - `watch`: a stand anchor `watch_distance` (1.5 m) in front, facing the object.
//! - hand-held affordances: a hand anchor at the object's box centre.
//! - every interaction of a static object gets stand anchors 0.35 m outside its edges,
//!   facing it; hand-held objects get them around their support. Stand anchors closer than
//!   0.3 m to a wall or within 0.3 m of another floor-standing object are dropped (a body
//!   of radius 0.25 m must fit there).

use std::path::{Path, PathBuf};

use nalgebra::{Matrix4, Vector3};
use serde::{Deserialize, Serialize};

use crate::furniture::{Catalog, CatalogError};
use crate::glb::GlbError;
use crate::mesh::{Aabb, TriMesh};
use crate::spec::{
    Affordance, Anchor, AnchorKind, Interaction, InteractionSpec, Mobility, SPEC_VERSION,
    SceneObject,
};

/// Errors composing a room; each names the layout file and the item or field at fault.
#[derive(Debug, thiserror::Error)]
pub enum ComposeError {
    /// The layout file could not be read.
    #[error("{}: reading layout: {source}", file.display())]
    Io {
        /// The layout file.
        file: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The layout JSON does not parse into a [`Layout`].
    #[error("{}: invalid layout JSON: {source}", file.display())]
    Json {
        /// The layout file.
        file: PathBuf,
        /// serde_json's error, with line and column.
        source: serde_json::Error,
    },
    /// A layout value is out of range or inconsistent.
    #[error("{file}: {field}: {what}")]
    Layout {
        /// The layout file (or label).
        file: String,
        /// The field, e.g. `items[3].on`.
        field: String,
        /// What was wrong and what was expected.
        what: String,
    },
    /// The furniture library failed.
    #[error(transparent)]
    Catalog(#[from] CatalogError),
    /// Writing the GLB failed.
    #[error(transparent)]
    Glb(#[from] GlbError),
    /// Writing the spec failed.
    #[error("{}: writing interaction spec: {source}", file.display())]
    WriteSpec {
        /// The spec path.
        file: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

/// A room layout as stored in `scene/assets/layouts/*.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Layout {
    /// Scene id written to the spec.
    pub scene: String,
    /// The room shell.
    pub room: RoomLayout,
    /// Placed furniture and objects, in output order.
    pub items: Vec<ItemLayout>,
}

/// Size and look of the room shell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoomLayout {
    /// Interior size `[x, height, z]`, metres.
    pub size: [f32; 3],
    /// Wall thickness, metres (outside the interior).
    #[serde(default = "default_wall_thickness")]
    pub wall_thickness: f32,
    /// Floor colour, linear RGBA.
    #[serde(default = "default_floor_rgba")]
    pub floor_rgba: [f32; 4],
    /// Wall colour, linear RGBA.
    #[serde(default = "default_wall_rgba")]
    pub wall_rgba: [f32; 4],
    /// Doorways cut into the walls.
    #[serde(default)]
    pub doors: Vec<Door>,
}

fn default_wall_thickness() -> f32 {
    0.1
}
fn default_floor_rgba() -> [f32; 4] {
    [0.45, 0.33, 0.22, 1.0]
}
fn default_wall_rgba() -> [f32; 4] {
    [0.85, 0.84, 0.80, 1.0]
}

/// Which wall of the room.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Wall {
    /// The −z wall.
    North,
    /// The +z wall.
    South,
    /// The −x wall.
    West,
    /// The +x wall.
    East,
}

/// A doorway: a gap in a wall from the floor to `height`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Door {
    /// The wall it is in.
    pub wall: Wall,
    /// Extent along the wall: x for north/south walls, z for east/west walls, metres.
    pub span: [f32; 2],
    /// Height of the opening, metres.
    #[serde(default = "default_door_height")]
    pub height: f32,
}

fn default_door_height() -> f32 {
    2.1
}

/// One placed catalogue model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ItemLayout {
    /// Object id in the spec, e.g. `sofa_0`; also the prefix of its mesh names.
    pub id: String,
    /// Category in the spec, e.g. `sofa`, `bed`, `cup`.
    pub category: String,
    /// Catalogue id (`Blend Swap CC-0#sofa2`) or unique name; empty for a procedural box.
    #[serde(default)]
    pub catalog: String,
    /// A procedural box instead of a catalogue model (small props such as a TV remote).
    #[serde(default, rename = "box")]
    pub procedural_box: Option<BoxLayout>,
    /// Position of the model's bottom centre on the floor plan, `[x, z]`, metres.
    pub position: [f32; 2],
    /// Heading, degrees about +Y (0: front faces +Z, 90: +X).
    #[serde(default)]
    pub heading_deg: f32,
    /// Static furniture or a hand-held object.
    #[serde(default = "default_mobility")]
    pub mobility: Mobility,
    /// Id of an earlier item to stand on: the bottom goes on top of its box.
    #[serde(default)]
    pub on: Option<String>,
    /// Explicit elevation of the bottom above the floor, metres (ignored with `on`).
    #[serde(default)]
    pub elevation: Option<f32>,
    /// Id of an item this one is grouped with (a chair at its table, a TV on its stand);
    /// the layout's walk-space rule does not apply between the two.
    #[serde(default)]
    pub with: Option<String>,
    /// Affordances to emit, with anchors computed from the placed model.
    #[serde(default)]
    pub interactions: Vec<Affordance>,
    /// Number of seats along the width for `sit` (default: one per 0.55 m).
    #[serde(default)]
    pub seats: Option<u32>,
    /// Seat (or mattress) height above the model's bottom, metres, overriding the catalogue.
    #[serde(default)]
    pub seat_height: Option<f32>,
    /// Distance of the `watch` stand anchor in front of the object, metres.
    #[serde(default)]
    pub watch_distance: Option<f32>,
}

/// A procedural box item: its size in the model frame and its colour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxLayout {
    /// Size `[w, h, d]` (model x, y, z), metres; the bottom centre sits at the item position.
    pub size: [f32; 3],
    /// Base colour, linear RGBA.
    #[serde(default = "default_box_rgba")]
    pub rgba: [f32; 4],
}

fn default_box_rgba() -> [f32; 4] {
    [0.08, 0.08, 0.09, 1.0]
}

fn default_mobility() -> Mobility {
    Mobility::Static
}

impl Layout {
    /// Reads a layout JSON file.
    pub fn read(path: &Path) -> Result<Layout, ComposeError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ComposeError::Io { file: path.to_path_buf(), source })?;
        serde_json::from_str(&text)
            .map_err(|source| ComposeError::Json { file: path.to_path_buf(), source })
    }
}

/// Meshes with their base colours, as [`crate::glb::write_glb`] takes them.
pub type ColouredMeshes = Vec<(TriMesh, [f32; 4])>;

/// Composes the room described by the layout file at `layout`, with furniture from the
/// `.sh3f` library at `catalog`. Deterministic: same inputs, same meshes and spec.
pub fn compose_from_layout(
    catalog: &Path,
    layout: &Path,
) -> Result<(ColouredMeshes, InteractionSpec), ComposeError> {
    let lay = Layout::read(layout)?;
    let cat = Catalog::open(catalog)?;
    compose(&cat, &lay, &layout.display().to_string())
}

/// Writes a composed room: the GLB at `glb_path` and the spec at `<stem>.spec.json` beside it.
pub fn write_room(
    glb_path: &Path,
    meshes: &[(TriMesh, [f32; 4])],
    spec: &InteractionSpec,
) -> Result<PathBuf, ComposeError> {
    crate::glb::write_glb(glb_path, meshes)?;
    let spec_path = spec_path_for(glb_path);
    std::fs::write(&spec_path, spec_json(spec))
        .map_err(|source| ComposeError::WriteSpec { file: spec_path.clone(), source })?;
    Ok(spec_path)
}

/// `<dir>/<stem>.spec.json` for a scene mesh at `<dir>/<stem>.<ext>`.
pub fn spec_path_for(mesh_path: &Path) -> PathBuf {
    let stem = mesh_path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    mesh_path.with_file_name(format!("{stem}.spec.json"))
}

/// The spec as written to disk: pretty JSON with a final newline.
pub fn spec_json(spec: &InteractionSpec) -> String {
    // Serialising plain structs of numbers, strings and enums to a String cannot fail.
    let mut s = serde_json::to_string_pretty(spec).unwrap_or_default();
    s.push('\n');
    s
}

/// One item after placement.
struct Placed {
    id: String,
    category: String,
    mobility: Mobility,
    heading_deg: f32,
    origin: [f32; 3],
    /// Catalogue size `[w, h, d]` in metres (model frame extents).
    size: [f32; 3],
    seat_height: Option<f32>,
    aabb: Aabb,
    mesh_names: Vec<String>,
    on: Option<usize>,
}

impl Placed {
    /// Model-frame point to world.
    fn world(&self, local: [f32; 3]) -> [f32; 3] {
        let h = self.heading_deg.to_radians();
        let (s, c) = h.sin_cos();
        [
            self.origin[0] + c * local[0] + s * local[2],
            self.origin[1] + local[1],
            self.origin[2] - s * local[0] + c * local[2],
        ]
    }

    /// World heading of a model-frame heading.
    fn heading(&self, local_deg: f32) -> f32 {
        (self.heading_deg + local_deg).rem_euclid(360.0)
    }

    /// A stand anchor at model-frame floor point (x, z), facing local heading `deg`.
    fn stand(&self, x: f32, z: f32, deg: f32) -> Anchor {
        let mut p = self.world([x, 0.0, z]);
        p[1] = 0.0;
        Anchor { kind: AnchorKind::Stand, position: p, heading_deg: Some(self.heading(deg)) }
    }

    /// Stand anchors 0.35 m outside the front, right, back and left edges, facing the object.
    fn stands_around(&self) -> Vec<Anchor> {
        let [w, _, d] = self.size;
        vec![
            self.stand(0.0, d / 2.0 + STAND_GAP, 180.0),
            self.stand(w / 2.0 + STAND_GAP, 0.0, 270.0),
            self.stand(0.0, -d / 2.0 - STAND_GAP, 0.0),
            self.stand(-w / 2.0 - STAND_GAP, 0.0, 90.0),
        ]
    }
}

/// Distance of stand anchors outside an object's edge, metres.
const STAND_GAP: f32 = 0.35;
/// Pelvis height above a seat or mattress surface, metres.
const PELVIS_ABOVE_SEAT: f32 = 0.10;
/// Clearance kept between a stand anchor and a wall, metres.
const WALL_CLEARANCE: f32 = 0.3;
/// Clearance kept between a stand anchor and another floor-standing object, metres.
const OBJECT_CLEARANCE: f32 = 0.3;

/// Composes a room from a parsed layout; `label` names the layout in errors.
pub fn compose(
    catalog: &Catalog,
    layout: &Layout,
    label: &str,
) -> Result<(ColouredMeshes, InteractionSpec), ComposeError> {
    let bounds = room_bounds(layout, label)?;
    let mut meshes = room_shell(layout, label)?;

    let mut placed: Vec<Placed> = Vec::with_capacity(layout.items.len());
    for (k, item) in layout.items.iter().enumerate() {
        let p = place_item(catalog, layout, label, k, &placed, &mut meshes)?;
        placed.push(p);
        check_inside(&placed[placed.len() - 1], item, k, &bounds, label)?;
    }

    let mut objects = Vec::with_capacity(placed.len());
    for (k, (p, item)) in placed.iter().zip(&layout.items).enumerate() {
        objects.push(scene_object(p, item, k, &placed, &bounds, label)?);
    }
    let spec = InteractionSpec {
        version: SPEC_VERSION,
        scene: layout.scene.clone(),
        bounds,
        floor_y: 0.0,
        objects,
    };
    Ok((meshes, spec))
}

/// A [`ComposeError::Layout`] for `field` of the layout named `label`.
fn layout_error(label: &str, field: String, what: String) -> ComposeError {
    ComposeError::Layout { file: label.to_string(), field, what }
}

/// Checks the room's size and wall thickness; returns the interior box (floor at y = 0).
fn room_bounds(layout: &Layout, label: &str) -> Result<Aabb, ComposeError> {
    let lerr = |field: String, what: String| layout_error(label, field, what);
    let [sx, sy, sz] = layout.room.size;
    if !(sx > 0.5 && sy > 0.5 && sz > 0.5 && sx.is_finite() && sy.is_finite() && sz.is_finite()) {
        return Err(lerr(
            "room.size".into(),
            format!("{:?}, expected three sizes > 0.5 m", layout.room.size),
        ));
    }
    let t = layout.room.wall_thickness;
    if !(t > 0.0 && t.is_finite()) {
        return Err(lerr("room.wall_thickness".into(), format!("{t}, expected > 0")));
    }
    Ok(Aabb { min: [-sx / 2.0, 0.0, -sz / 2.0], max: [sx / 2.0, sy, sz / 2.0] })
}

/// An item's model parts (mesh, colour, material name) in its model frame.
type ItemParts = Vec<(TriMesh, [f32; 4], String)>;

/// Places item `k` after the `placed` ones: checks its fields, loads its model, and appends
/// its meshes, moved into the room, to `meshes`.
fn place_item(
    catalog: &Catalog,
    layout: &Layout,
    label: &str,
    k: usize,
    placed: &[Placed],
    meshes: &mut ColouredMeshes,
) -> Result<Placed, ComposeError> {
    let item = &layout.items[k];
    let lerr = |field: String, what: String| layout_error(label, field, what);
    let field = |f: &str| format!("items[{k}].{f}");
    if placed.iter().any(|p| p.id == item.id) || item.id.is_empty() {
        return Err(lerr(field("id"), format!("'{}' is empty or not unique", item.id)));
    }
    if !item.heading_deg.is_finite() || item.position.iter().any(|c| !c.is_finite()) {
        return Err(lerr(field("position"), "expected finite position and heading".into()));
    }
    let (parts, size, drop_on_top) = item_parts(catalog, item, k, label)?;
    let (on, base_y) = match &item.on {
        Some(other) => {
            let i = placed
                .iter()
                .position(|p| &p.id == other)
                .ok_or_else(|| lerr(field("on"), format!("'{other}' is not an earlier item id")))?;
            (Some(i), placed[i].aabb.max[1])
        }
        None => (None, item.elevation.unwrap_or(0.0)),
    };
    if let Some(w) = &item.with
        && !layout.items.iter().any(|o| &o.id == w)
    {
        return Err(lerr(field("with"), format!("'{w}' is no item id")));
    }
    let seat_height =
        item.seat_height.or_else(|| drop_on_top.filter(|&e| e > 0.0).map(|e| e / 100.0));
    let h = item.heading_deg.to_radians();
    let m = Matrix4::new_translation(&Vector3::new(item.position[0], base_y, item.position[1]))
        * Matrix4::from_axis_angle(&Vector3::y_axis(), h);
    let (aabb, mesh_names) = push_item_meshes(item, parts, &m, meshes);
    Ok(Placed {
        id: item.id.clone(),
        category: item.category.clone(),
        mobility: item.mobility,
        heading_deg: item.heading_deg,
        origin: [item.position[0], base_y, item.position[1]],
        size,
        seat_height,
        aabb,
        mesh_names,
        on,
    })
}

/// Item `k`'s parts, size and catalogue drop-on-top elevation (cm), from its procedural
/// box or its catalogue model (exactly one of the two).
fn item_parts(
    catalog: &Catalog,
    item: &ItemLayout,
    k: usize,
    label: &str,
) -> Result<(ItemParts, [f32; 3], Option<f32>), ComposeError> {
    let lerr = |field: String, what: String| layout_error(label, field, what);
    let field = |f: &str| format!("items[{k}].{f}");
    match (&item.procedural_box, item.catalog.is_empty()) {
        (Some(b), true) => {
            let [w, h, d] = b.size;
            if !b.size.iter().all(|c| c.is_finite() && *c > 0.0) {
                return Err(lerr(
                    field("box.size"),
                    format!("{:?}, expected three sizes > 0", b.size),
                ));
            }
            let mesh = TriMesh::cuboid("box", [-w / 2.0, 0.0, -d / 2.0], [w / 2.0, h, d / 2.0]);
            Ok((vec![(mesh, b.rgba, String::from("box"))], b.size, None))
        }
        (None, false) => {
            let entry = catalog.find(&item.catalog)?;
            let model = catalog.load_model(entry)?;
            let parts = model.parts.into_iter().map(|p| (p.mesh, p.rgba, p.material)).collect();
            Ok((parts, entry.size_m(), entry.drop_on_top_elevation_cm))
        }
        _ => Err(lerr(
            field("catalog"),
            "expected exactly one of a catalogue id and a procedural box".into(),
        )),
    }
}

/// Moves the item's parts by `m`, names them (the item id, or `id/<i>_<material>` for
/// several parts) and appends them to `meshes`; returns their box and names.
fn push_item_meshes(
    item: &ItemLayout,
    parts: ItemParts,
    m: &Matrix4<f32>,
    meshes: &mut ColouredMeshes,
) -> (Aabb, Vec<String>) {
    let mut aabb = Aabb::EMPTY;
    let mut mesh_names = Vec::new();
    let single = parts.len() == 1;
    for (pi, (part_mesh, rgba, material)) in parts.into_iter().enumerate() {
        let name = if single {
            item.id.clone()
        } else {
            format!("{}/{pi}_{}", item.id, sanitize(&material))
        };
        let mut mesh = part_mesh.transformed(m);
        mesh.name = name.clone();
        aabb = aabb.union(&mesh.aabb());
        mesh_names.push(name);
        meshes.push((mesh, rgba));
    }
    (aabb, mesh_names)
}

/// Fails unless the placed item's box lies inside the room (walls and ceiling).
fn check_inside(
    p: &Placed,
    item: &ItemLayout,
    k: usize,
    bounds: &Aabb,
    label: &str,
) -> Result<(), ComposeError> {
    let b = &p.aabb;
    let inside_xz = b.min[0] >= bounds.min[0] - 1e-4
        && b.max[0] <= bounds.max[0] + 1e-4
        && b.min[2] >= bounds.min[2] - 1e-4
        && b.max[2] <= bounds.max[2] + 1e-4
        && b.max[1] <= bounds.max[1];
    if !inside_xz {
        return Err(layout_error(
            label,
            format!("items[{k}].position"),
            format!("'{}' box {:?}..{:?} leaves the room interior", item.id, b.min, b.max),
        ));
    }
    Ok(())
}

/// The spec object of placed item `k`, with the anchors of each of its interactions; fails
/// where walls or furniture leave an interaction no usable anchor.
fn scene_object(
    p: &Placed,
    item: &ItemLayout,
    k: usize,
    placed: &[Placed],
    bounds: &Aabb,
    label: &str,
) -> Result<SceneObject, ComposeError> {
    let lerr = |field: String, what: String| layout_error(label, field, what);
    let mut interactions = Vec::new();
    for (ai, &aff) in item.interactions.iter().enumerate() {
        let anchors = anchors_for(p, item, aff, placed, k, bounds);
        if anchors.iter().all(|a| a.kind == AnchorKind::Stand) && !anchors.is_empty() {
            // Only approach points survived; fine for `watch`, which needs nothing else.
            if aff != Affordance::Watch {
                return Err(lerr(
                    format!("items[{k}].interactions[{ai}]"),
                    format!("'{}': no usable anchor for {aff:?}", p.id),
                ));
            }
        }
        if anchors.is_empty() {
            return Err(lerr(
                format!("items[{k}].interactions[{ai}]"),
                format!("'{}': every anchor for {aff:?} is blocked by walls or furniture", p.id),
            ));
        }
        interactions.push(Interaction { affordance: aff, anchors });
    }
    Ok(SceneObject {
        id: p.id.clone(),
        category: p.category.clone(),
        meshes: p.mesh_names.clone(),
        mobility: p.mobility,
        aabb: p.aabb,
        interactions,
    })
}

/// Mesh-name-safe form of a material name.
fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '_' || c == '-' { c } else { '_' })
        .collect()
}

/// Floor slab and walls (split around doorways, with a lintel above each).
fn room_shell(layout: &Layout, label: &str) -> Result<ColouredMeshes, ComposeError> {
    let [sx, sy, sz] = layout.room.size;
    let t = layout.room.wall_thickness;
    let (hx, hz) = (sx / 2.0, sz / 2.0);
    let floor = layout.room.floor_rgba;
    let wall = layout.room.wall_rgba;
    let mut out =
        vec![(TriMesh::cuboid("floor", [-hx - t, -0.05, -hz - t], [hx + t, 0.0, hz + t]), floor)];
    // (wall, name, along-axis range, fixed-axis range); along = x for north/south, z for east/west.
    let walls = [
        (Wall::North, "wall_north", (-hx - t, hx + t), (-hz - t, -hz)),
        (Wall::South, "wall_south", (-hx - t, hx + t), (hz, hz + t)),
        (Wall::West, "wall_west", (-hz, hz), (-hx - t, -hx)),
        (Wall::East, "wall_east", (-hz, hz), (hx, hx + t)),
    ];
    for (side, name, along, fixed) in walls {
        let mut doors: Vec<&Door> = layout.room.doors.iter().filter(|d| d.wall == side).collect();
        doors.sort_by(|a, b| a.span[0].total_cmp(&b.span[0]));
        let mut cursor = along.0;
        let mut pieces: Vec<(f32, f32, f32, f32)> = Vec::new(); // (a0, a1, y0, y1)
        for (di, d) in doors.iter().enumerate() {
            let [a0, a1] = d.span;
            if !(a0 < a1 && a0 >= cursor && a1 <= along.1 && d.height > 0.0 && d.height <= sy) {
                return Err(ComposeError::Layout {
                    file: label.to_string(),
                    field: format!("room.doors ({name} #{di})"),
                    what: format!(
                        "span {:?} height {}: expected inside the wall, not overlapping",
                        d.span, d.height
                    ),
                });
            }
            if a0 > cursor {
                pieces.push((cursor, a0, 0.0, sy));
            }
            if d.height < sy {
                pieces.push((a0, a1, d.height, sy));
            }
            cursor = a1;
        }
        if cursor < along.1 {
            pieces.push((cursor, along.1, 0.0, sy));
        }
        let n = pieces.len();
        for (pi, (a0, a1, y0, y1)) in pieces.into_iter().enumerate() {
            let piece_name = if n == 1 { name.to_string() } else { format!("{name}_{pi}") };
            let (min, max) = match side {
                Wall::North | Wall::South => ([a0, y0, fixed.0], [a1, y1, fixed.1]),
                Wall::West | Wall::East => ([fixed.0, y0, a0], [fixed.1, y1, a1]),
            };
            out.push((TriMesh::cuboid(piece_name, min, max), wall));
        }
    }
    Ok(out)
}

/// True when a stand anchor at floor point `p` has room: clear of the walls and of every
/// floor-standing static object (its box grown by the clearance).
fn stand_is_free(p: [f32; 3], placed: &[Placed], bounds: &Aabb) -> bool {
    let in_room = p[0] >= bounds.min[0] + WALL_CLEARANCE
        && p[0] <= bounds.max[0] - WALL_CLEARANCE
        && p[2] >= bounds.min[2] + WALL_CLEARANCE
        && p[2] <= bounds.max[2] - WALL_CLEARANCE;
    in_room
        && placed.iter().filter(|o| o.mobility == Mobility::Static && o.aabb.min[1] < 1.0).all(
            |o| {
                p[0] < o.aabb.min[0] - OBJECT_CLEARANCE
                    || p[0] > o.aabb.max[0] + OBJECT_CLEARANCE
                    || p[2] < o.aabb.min[2] - OBJECT_CLEARANCE
                    || p[2] > o.aabb.max[2] + OBJECT_CLEARANCE
            },
        )
}

/// The anchors for affordance `aff` of placed item `p` (index `self_index`), leaving out
/// stand anchors that walls or other objects block.
fn anchors_for(
    p: &Placed,
    item: &ItemLayout,
    aff: Affordance,
    placed: &[Placed],
    self_index: usize,
    bounds: &Aabb,
) -> Vec<Anchor> {
    let d = p.size[2];
    let free = |a: &Anchor| stand_is_free(a.position, placed, bounds);
    let hand_at_centre =
        || Anchor { kind: AnchorKind::Hand, position: p.aabb.center(), heading_deg: None };
    match aff {
        Affordance::Sit if p.category == "bed" => bed_sit_anchors(p, &free),
        Affordance::Sit => seat_anchors(p, item, &free),
        Affordance::Lie => lie_anchors(p, &free),
        Affordance::PutDown => put_down_anchors(p, &free),
        Affordance::Watch => {
            let dist = item.watch_distance.unwrap_or(1.5);
            let stand = p.stand(0.0, d / 2.0 + dist, 180.0);
            if free(&stand) { vec![stand] } else { Vec::new() }
        }
        _ if p.mobility == Mobility::HandHeld => {
            let mut out = vec![hand_at_centre()];
            if aff == Affordance::PickUp {
                out.extend(hand_held_stands(p, placed, self_index, bounds));
            }
            out
        }
        _ => {
            let c = p.aabb.center();
            let mut out = vec![Anchor {
                kind: AnchorKind::Hand,
                position: [c[0], p.aabb.max[1], c[2]],
                heading_deg: None,
            }];
            out.extend(p.stands_around().into_iter().filter(|a| free(a)));
            out
        }
    }
}

/// Sitting on a bed: a pelvis anchor near each long edge with its stand beside the bed,
/// for each side whose stand is free.
fn bed_sit_anchors(p: &Placed, free: &dyn Fn(&Anchor) -> bool) -> Vec<Anchor> {
    let [w, _, d] = p.size;
    let top = p.aabb.max[1] - p.origin[1];
    let mut out = Vec::new();
    let seat = p.seat_height.unwrap_or(0.5 * top) + PELVIS_ABOVE_SEAT;
    for (side, facing) in [(1.0f32, 90.0f32), (-1.0, 270.0)] {
        let stand = p.stand(side * (w / 2.0 + STAND_GAP), d * 0.15, facing + 180.0);
        if free(&stand) {
            out.push(Anchor {
                kind: AnchorKind::Pelvis,
                position: p.world([side * (w / 2.0 - 0.25), seat, d * 0.15]),
                heading_deg: Some(p.heading(facing)),
            });
            out.push(stand);
        }
    }
    out
}

/// Sitting on a chair or sofa: one pelvis anchor per seat along the width, each with the
/// first free approach (front, or a single seat's sides); seats with none are left out.
fn seat_anchors(p: &Placed, item: &ItemLayout, free: &dyn Fn(&Anchor) -> bool) -> Vec<Anchor> {
    let [w, _, d] = p.size;
    let mut out = Vec::new();
    let seat = p.seat_height.unwrap_or(0.45) + PELVIS_ABOVE_SEAT;
    let n = item.seats.unwrap_or(((w / 0.55).floor() as u32).max(1)).max(1);
    let back = 0.25f32.min(0.45 * d);
    for i in 0..n {
        let x = -w / 2.0 + w * (i as f32 + 0.5) / n as f32;
        // Approach from the front; a chair at a table is approached from its sides.
        let candidates = [
            p.stand(x, d / 2.0 + STAND_GAP, 180.0),
            p.stand(w / 2.0 + STAND_GAP, 0.0, 270.0),
            p.stand(-w / 2.0 - STAND_GAP, 0.0, 90.0),
        ];
        let stand = if n == 1 {
            candidates.iter().find(|a| free(a)).copied()
        } else {
            Some(candidates[0]).filter(|a| free(a))
        };
        if let Some(stand) = stand {
            out.push(Anchor {
                kind: AnchorKind::Pelvis,
                position: p.world([x, seat, d / 2.0 - back]),
                heading_deg: Some(p.heading(0.0)),
            });
            out.push(stand);
        }
    }
    out
}

/// Lying down: a pelvis anchor along the bed's axis and the free stands at either side.
fn lie_anchors(p: &Placed, free: &dyn Fn(&Anchor) -> bool) -> Vec<Anchor> {
    let [w, _, d] = p.size;
    let top = p.aabb.max[1] - p.origin[1];
    let mut out = Vec::new();
    let y = p.seat_height.unwrap_or(0.5 * top) + PELVIS_ABOVE_SEAT;
    let z = (-d / 2.0 + 1.0).min(d / 2.0 - 0.3);
    out.push(Anchor {
        kind: AnchorKind::Pelvis,
        position: p.world([0.0, y, z]),
        heading_deg: Some(p.heading(180.0)),
    });
    for (side, facing) in [(1.0f32, 270.0f32), (-1.0, 90.0)] {
        let stand = p.stand(side * (w / 2.0 + STAND_GAP), z, facing);
        if free(&stand) {
            out.push(stand);
        }
    }
    out
}

/// Putting down: a hand anchor just above the top's centre (and its quarter points on a
/// large top), with the free stands around the object.
fn put_down_anchors(p: &Placed, free: &dyn Fn(&Anchor) -> bool) -> Vec<Anchor> {
    let [w, _, d] = p.size;
    let mut out = Vec::new();
    let y = p.aabb.max[1] + 0.02;
    let c = p.aabb.center();
    out.push(Anchor { kind: AnchorKind::Hand, position: [c[0], y, c[2]], heading_deg: None });
    if w > 0.6 && d > 0.6 {
        for (qx, qz) in [(1.0f32, 1.0f32), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0)] {
            let mut q = p.world([qx * w / 4.0, 0.0, qz * d / 4.0]);
            q[1] = y;
            out.push(Anchor { kind: AnchorKind::Hand, position: q, heading_deg: None });
        }
    }
    out.extend(p.stands_around().into_iter().filter(|a| free(a)));
    out
}

/// Stand anchors for picking up a hand-held object: just outside its support's box on each
/// side, in line with the object, facing it; nearest first.
fn hand_held_stands(
    p: &Placed,
    placed: &[Placed],
    self_index: usize,
    bounds: &Aabb,
) -> Vec<Anchor> {
    let support = p.on.map(|i| &placed[i].aabb).unwrap_or(&placed[self_index].aabb);
    let c = p.aabb.center();
    let g = STAND_GAP;
    // (position, heading towards the object: 0 = +Z, 90 = +X)
    let mut cands = [
        ([support.max[0] + g, 0.0, c[2]], 270.0f32),
        ([support.min[0] - g, 0.0, c[2]], 90.0),
        ([c[0], 0.0, support.max[2] + g], 180.0),
        ([c[0], 0.0, support.min[2] - g], 0.0),
    ]
    .into_iter()
    .filter(|(q, _)| stand_is_free(*q, placed, bounds))
    .map(|(q, h)| {
        let dist = (q[0] - c[0]).hypot(q[2] - c[2]);
        (dist, Anchor { kind: AnchorKind::Stand, position: q, heading_deg: Some(h) })
    })
    .collect::<Vec<_>>();
    cands.sort_by(|a, b| a.0.total_cmp(&b.0));
    cands.into_iter().map(|(_, a)| a).collect()
}
