//! Random room layouts for the simulated corpus: a room shell of random size with a door,
//! and a random furniture set from the Sweet Home 3D CC0 catalogue placed against the walls
//! (bed, sofa, TV stand, armchair, stool) or free-standing (a table with its chairs), with
//! hand-held objects on the supports.
//!
//! The draws come from the caller (`draw` gives uniform numbers in `[0, 1)`), so a seeded
//! generator gives the same layout every time. A layout that could not be placed is `None`
//! (the caller draws again); whether a composed room is walkable is for the caller to check.

use crate::compose::{BoxLayout, Door, ItemLayout, Layout, RoomLayout, Wall};
use crate::furniture::{Catalog, CatalogError};
use crate::spec::{Affordance, Mobility};

/// Prefix of the catalogue ids of the CC0 library.
const LIB: &str = "Blend Swap CC-0#";

/// Beds (lie, sit).
const BEDS: &[&str] = &["bed1", "bed2", "bed3", "bedWithTexture"];
/// Sofas (sit).
const SOFAS: &[&str] = &["sofa2", "couch", "couch2", "winchesterSofa"];
/// Tables (put down).
const TABLES: &[&str] = &["tableWithTablecloth", "oakTable"];
/// Chairs at the table.
const CHAIRS: &[&str] =
    &["plasticChair", "chair", "chair2", "thonet", "sillaBlanca", "osakaChair", "oakChair"];
/// Armchairs (category `chair`).
const ARMCHAIRS: &[&str] = &["armchair2", "modernArmchair", "winchesterArmchair"];
/// Stools.
const STOOLS: &[&str] = &["silla2", "stool2"];

/// A hand-held object kind: category, catalogue models (none: a procedural box) and its
/// affordances besides picking up.
struct HeldKind {
    category: &'static str,
    models: &'static [&'static str],
    uses: &'static [Affordance],
}

/// Something to drink from, one per room.
const DRINKS: &[HeldKind] = &[
    HeldKind {
        category: "cup",
        models: &["plasticCup", "caffe_final"],
        uses: &[Affordance::Drink],
    },
    HeldKind { category: "glass", models: &["beerGlass"], uses: &[Affordance::Drink] },
    HeldKind { category: "bottle", models: &["tetrapak"], uses: &[Affordance::Drink] },
];

/// The phone, in every room: it offers the most hand-held motion types.
const PHONE: HeldKind = HeldKind {
    category: "phone",
    models: &["iphone"],
    uses: &[
        Affordance::TalkOn,
        Affordance::TakePhoto,
        Affordance::Read,
        Affordance::Type,
        Affordance::ListenToMusic,
    ],
};

/// Extra objects, each present with probability one half.
const EXTRAS: &[HeldKind] = &[
    HeldKind { category: "remote", models: &[], uses: &[Affordance::TurnOn] },
    HeldKind {
        category: "headphones",
        models: &["headphones"],
        uses: &[Affordance::ListenToMusic],
    },
    HeldKind { category: "ball", models: &["basketball"], uses: &[Affordance::Toss] },
    HeldKind { category: "racket", models: &["tennisRacket"], uses: &[Affordance::Swing] },
];

/// Walk space kept between pieces that are not grouped, metres.
const WALKWAY: f32 = 0.7;
/// Gap between a piece's back and its wall, metres.
const WALL_GAP: f32 = 0.03;
/// Placement tries per piece before the layout is given up.
const TRIES: usize = 40;

/// A floor rectangle `[min_x, min_z, max_x, max_z]`.
type Rect = [f32; 4];

fn overlaps(a: &Rect, b: &Rect, grow: f32) -> bool {
    a[0] - grow < b[2] && b[0] < a[2] + grow && a[1] - grow < b[3] && b[1] < a[3] + grow
}

/// The layout being drawn: the draws, the catalogue, the room size and what is placed.
struct Draft<'a, D: FnMut() -> f64> {
    draw: &'a mut D,
    catalog: &'a Catalog,
    size: [f32; 2],
    items: Vec<ItemLayout>,
    /// Footprints of the floor-standing pieces, with the index of the group they belong to.
    rects: Vec<(Rect, usize)>,
}

impl<D: FnMut() -> f64> Draft<'_, D> {
    fn unit(&mut self) -> f32 {
        (self.draw)() as f32
    }

    fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    fn pick<T: Copy>(&mut self, from: &[T]) -> T {
        let i = ((self.unit() * from.len() as f32) as usize).min(from.len() - 1);
        from[i]
    }

    fn chance(&mut self, p: f32) -> bool {
        self.unit() < p
    }

    /// Catalogue size `[w, h, d]` of a library model, metres.
    fn model_size(&self, model: &str) -> Result<[f32; 3], CatalogError> {
        Ok(self.catalog.find(&format!("{LIB}{model}"))?.size_m())
    }

    /// Whether a footprint lies inside the room and keeps the walkway from every other group.
    fn is_free(&self, rect: &Rect, group: usize) -> bool {
        let [sx, sz] = self.size;
        let inside = rect[0] >= -sx / 2.0 && rect[2] <= sx / 2.0;
        let inside = inside && rect[1] >= -sz / 2.0 && rect[3] <= sz / 2.0;
        inside && self.rects.iter().all(|(r, g)| *g == group || !overlaps(rect, r, WALKWAY))
    }

    /// Places a piece with its back against a random wall; returns its index or `None`.
    fn against_wall(
        &mut self,
        id: &str,
        category: &str,
        model: &str,
        uses: &[Affordance],
    ) -> Result<Option<usize>, CatalogError> {
        let [w, _, d] = self.model_size(model)?;
        let group = self.items.len();
        for _ in 0..TRIES {
            let wall = self.pick(&[Wall::North, Wall::South, Wall::West, Wall::East]);
            let along = self.unit();
            let (pos, heading, rect) = wall_spot(self.size, wall, [w, d], along);
            if self.is_free(&rect, group) {
                self.push_static(id, category, model, pos, heading, uses, rect, group);
                return Ok(Some(group));
            }
        }
        Ok(None)
    }

    #[allow(clippy::too_many_arguments)] // one placed piece: what it is, where, and its group
    fn push_static(
        &mut self,
        id: &str,
        category: &str,
        model: &str,
        position: [f32; 2],
        heading_deg: f32,
        uses: &[Affordance],
        rect: Rect,
        group: usize,
    ) {
        let with = (group != self.items.len()).then(|| self.items[group].id.clone());
        self.items.push(ItemLayout {
            id: id.into(),
            category: category.into(),
            catalog: format!("{LIB}{model}"),
            procedural_box: None,
            position,
            heading_deg,
            mobility: Mobility::Static,
            on: None,
            elevation: None,
            with,
            interactions: uses.to_vec(),
            seats: None,
            seat_height: None,
            watch_distance: None,
        });
        self.rects.push((rect, group));
    }
}

/// Where a piece of footprint `[w, d]` stands with its back to `wall`, `along` (0..1) of the
/// way along it, facing into the room: position, heading and footprint.
fn wall_spot(size: [f32; 2], wall: Wall, [w, d]: [f32; 2], along: f32) -> ([f32; 2], f32, Rect) {
    let [sx, sz] = size;
    let slide = |len: f32, extent: f32| {
        let free = (len - extent - 0.1).max(0.0);
        -free / 2.0 + free * along
    };
    let (pos, heading, half) = match wall {
        Wall::North => ([slide(sx, w), -sz / 2.0 + d / 2.0 + WALL_GAP], 0.0, [w / 2.0, d / 2.0]),
        Wall::South => ([slide(sx, w), sz / 2.0 - d / 2.0 - WALL_GAP], 180.0, [w / 2.0, d / 2.0]),
        Wall::West => ([-sx / 2.0 + d / 2.0 + WALL_GAP, slide(sz, w)], 90.0, [d / 2.0, w / 2.0]),
        Wall::East => ([sx / 2.0 - d / 2.0 - WALL_GAP, slide(sz, w)], 270.0, [d / 2.0, w / 2.0]),
    };
    let rect = [pos[0] - half[0], pos[1] - half[1], pos[0] + half[0], pos[1] + half[1]];
    (pos, heading, rect)
}

/// Draws a random room layout named `scene` from `catalog`; `None` when a piece found no
/// place (draw again). Every room has a bed, a sofa, a table with a chair, something to
/// drink from and a phone; a TV on its stand, an armchair, a stool, a second chair, a
/// nightstand and the extra hand-held objects are drawn.
pub fn random_layout(
    catalog: &Catalog,
    scene: &str,
    draw: &mut impl FnMut() -> f64,
) -> Result<Option<Layout>, CatalogError> {
    let mut d = Draft { draw, catalog, size: [0.0; 2], items: Vec::new(), rects: Vec::new() };
    d.size = [d.uniform(5.0, 8.0), d.uniform(5.0, 8.0)];
    let door = door(&mut d);
    let door_rect = door_rect(d.size, &door);
    d.rects.push((door_rect, usize::MAX));
    if !place_furniture(&mut d)? {
        return Ok(None);
    }
    place_held(&mut d);
    let [sx, sz] = d.size;
    Ok(Some(Layout {
        scene: scene.to_string(),
        room: RoomLayout {
            size: [sx, 2.8, sz],
            wall_thickness: 0.1,
            floor_rgba: [d.uniform(0.3, 0.6), d.uniform(0.25, 0.45), d.uniform(0.15, 0.3), 1.0],
            wall_rgba: [0.85, 0.84, 0.80, 1.0],
            doors: vec![door],
        },
        items: d.items,
    }))
}

/// A doorway of 0.9 to 1.2 m in a random wall, away from the corners.
fn door<D: FnMut() -> f64>(d: &mut Draft<'_, D>) -> Door {
    let wall = d.pick(&[Wall::North, Wall::South, Wall::West, Wall::East]);
    let len = match wall {
        Wall::North | Wall::South => d.size[0],
        Wall::West | Wall::East => d.size[1],
    };
    let width = d.uniform(0.9, 1.2);
    let lo = d.uniform(-len / 2.0 + 0.4, len / 2.0 - 0.4 - width);
    Door { wall, span: [lo, lo + width], height: 2.1 }
}

/// The floor in front of a door (1 m deep) that furniture must keep clear of.
fn door_rect(size: [f32; 2], door: &Door) -> Rect {
    let [sx, sz] = size;
    let [a, b] = door.span;
    match door.wall {
        Wall::North => [a, -sz / 2.0, b, -sz / 2.0 + 1.0],
        Wall::South => [a, sz / 2.0 - 1.0, b, sz / 2.0],
        Wall::West => [-sx / 2.0, a, -sx / 2.0 + 1.0, b],
        Wall::East => [sx / 2.0 - 1.0, a, sx / 2.0, b],
    }
}

/// The static pieces; false when a required one found no place.
fn place_furniture<D: FnMut() -> f64>(d: &mut Draft<'_, D>) -> Result<bool, CatalogError> {
    let bed = d.pick(BEDS);
    let Some(bed_i) = d.against_wall("bed_0", "bed", bed, &[Affordance::Lie, Affordance::Sit])?
    else {
        return Ok(false);
    };
    if d.chance(0.7) {
        let bed_width = d.model_size(bed)?[0];
        nightstand(d, bed_i, bed_width)?;
    }
    let sofa = d.pick(SOFAS);
    if d.against_wall("sofa_0", "sofa", sofa, &[Affordance::Sit])?.is_none() {
        return Ok(false);
    }
    if d.chance(0.8) && d.against_wall("tv_stand_0", "tv_stand", "shelves", &[])?.is_some() {
        let stand = d.items.len() - 1;
        let tv = ItemLayout {
            id: "tv_0".into(),
            category: "tv".into(),
            catalog: format!("{LIB}led_tv"),
            on: Some("tv_stand_0".into()),
            with: Some("tv_stand_0".into()),
            mobility: Mobility::Static,
            interactions: vec![Affordance::Watch],
            ..held_item("", "", d.items[stand].position)
        };
        d.items.push(ItemLayout { heading_deg: d.items[stand].heading_deg, ..tv });
    }
    if !table_group(d)? {
        return Ok(false);
    }
    if d.chance(0.5) {
        let model = d.pick(ARMCHAIRS);
        d.against_wall("armchair_0", "chair", model, &[Affordance::Sit])?;
    }
    if d.chance(0.4) {
        let model = d.pick(STOOLS);
        d.against_wall("stool_0", "stool", model, &[Affordance::Sit])?;
    }
    Ok(true)
}

/// A nightstand against the bed's wall, beside the head end, grouped with the bed.
fn nightstand<D: FnMut() -> f64>(
    d: &mut Draft<'_, D>,
    bed: usize,
    bw: f32,
) -> Result<(), CatalogError> {
    let [nw, _, nd] = d.model_size("bedsideTable2")?;
    let b = &d.items[bed];
    let (heading, pos) = (b.heading_deg, b.position);
    let side = if d.chance(0.5) { 1.0 } else { -1.0 };
    let (s, c) = heading.to_radians().sin_cos();
    let bed_rect = d.rects.last().map_or([0.0; 4], |r| r.0);
    // Along the wall (the bed's local x), the nightstand's back on the same wall.
    let off = side * (bw / 2.0 + nw / 2.0 + 0.05);
    let back = match heading as i32 {
        0 => bed_rect[1],
        180 => bed_rect[3],
        90 => bed_rect[0],
        _ => bed_rect[2],
    };
    let depth_axis = if c.abs() > 0.5 { 1 } else { 0 };
    let mut p = [pos[0] + c * off, pos[1] - s * off];
    let inward = if heading as i32 == 0 || heading as i32 == 90 { 1.0 } else { -1.0 };
    p[depth_axis] = back + inward * nd / 2.0;
    let half = if depth_axis == 1 { [nw / 2.0, nd / 2.0] } else { [nd / 2.0, nw / 2.0] };
    let rect = [p[0] - half[0], p[1] - half[1], p[0] + half[0], p[1] + half[1]];
    if d.is_free(&rect, bed) {
        d.push_static(
            "nightstand_0",
            "nightstand",
            "bedsideTable2",
            p,
            heading,
            &[Affordance::PutDown],
            rect,
            bed,
        );
    }
    Ok(())
}

/// A free-standing table with one or two chairs facing it; false when it found no place.
fn table_group<D: FnMut() -> f64>(d: &mut Draft<'_, D>) -> Result<bool, CatalogError> {
    let table = d.pick(TABLES);
    let chair = d.pick(CHAIRS);
    let [tw, _, td] = d.model_size(table)?;
    let [cw, _, cd] = d.model_size(chair)?;
    let group = d.items.len();
    let [sx, sz] = d.size;
    // The chairs' depth beside the table (the walkway to other pieces is kept on top).
    let margin = cd + 0.25;
    for _ in 0..TRIES {
        let x = d.uniform(-sx / 2.0 + tw / 2.0 + margin, sx / 2.0 - tw / 2.0 - margin);
        let z = d.uniform(-sz / 2.0 + td / 2.0 + margin, sz / 2.0 - td / 2.0 - margin);
        let rect = [x - tw / 2.0, z - td / 2.0, x + tw / 2.0, z + td / 2.0];
        let group_rect = [rect[0] - margin, rect[1] - margin, rect[2] + margin, rect[3] + margin];
        let placeable = x.is_finite() && z.is_finite() && d.is_free(&group_rect, group);
        if !placeable {
            continue;
        }
        d.push_static("table_0", "table", table, [x, z], 0.0, &[Affordance::PutDown], rect, group);
        let chairs = if d.chance(0.5) { 2 } else { 1 };
        let first = d.pick(&[0usize, 1, 2, 3]);
        for k in 0..chairs {
            let (pos, heading) = chair_spot([x, z], [tw, td], cd, (first + 2 * k) % 4);
            let half =
                if heading % 180.0 == 0.0 { [cw / 2.0, cd / 2.0] } else { [cd / 2.0, cw / 2.0] };
            let r = [pos[0] - half[0], pos[1] - half[1], pos[0] + half[0], pos[1] + half[1]];
            let id = format!("chair_{k}");
            d.push_static(&id, "chair", chair, pos, heading, &[Affordance::Sit], r, group);
        }
        return Ok(true);
    }
    Ok(false)
}

/// A chair of depth `cd` at side `side` (0: +z, 1: +x, 2: -z, 3: -x) of a table at `c` of
/// size `[tw, td]`, its front towards the table.
fn chair_spot(c: [f32; 2], [tw, td]: [f32; 2], cd: f32, side: usize) -> ([f32; 2], f32) {
    // A hand's breadth between the seat's front and the table, as a chair is left.
    let gap = cd / 2.0 + 0.15;
    match side {
        0 => ([c[0], c[1] + td / 2.0 + gap], 180.0),
        1 => ([c[0] + tw / 2.0 + gap, c[1]], 270.0),
        2 => ([c[0], c[1] - td / 2.0 - gap], 0.0),
        _ => ([c[0] - tw / 2.0 - gap, c[1]], 90.0),
    }
}

/// A hand-held item at floor-plan point `position` (the caller sets what it stands on).
fn held_item(id: &str, category: &str, position: [f32; 2]) -> ItemLayout {
    ItemLayout {
        id: id.into(),
        category: category.into(),
        catalog: String::new(),
        procedural_box: None,
        position,
        heading_deg: 0.0,
        mobility: Mobility::HandHeld,
        on: None,
        elevation: None,
        with: None,
        interactions: Vec::new(),
        seats: None,
        seat_height: None,
        watch_distance: None,
    }
}

/// The hand-held objects, each on a support (the table, else the nightstand or TV stand),
/// spread over the support's top.
fn place_held<D: FnMut() -> f64>(d: &mut Draft<'_, D>) {
    let mut kinds: Vec<&HeldKind> = vec![&DRINKS[d.pick(&[0usize, 1, 2])], &PHONE];
    for extra in EXTRAS {
        if d.chance(0.5) {
            kinds.push(extra);
        }
    }
    // The table first: it is in every room.
    let mut supports: Vec<usize> = d
        .items
        .iter()
        .enumerate()
        .filter(|(_, i)| matches!(i.category.as_str(), "table" | "nightstand" | "tv_stand"))
        .map(|(k, _)| k)
        .collect();
    supports.sort_by_key(|&k| d.items[k].category != "table");
    let mut slot = vec![0usize; supports.len()];
    for (n, kind) in kinds.into_iter().enumerate() {
        // The first two go on the table (the first support), the rest anywhere.
        let s = if n < 2 { 0 } else { d.pick(&(0..supports.len()).collect::<Vec<_>>()) };
        let support = supports[s];
        let (rect, _) = d.rects[support_rect(d, support)];
        let k = slot[s];
        slot[s] += 1;
        // Quarter points of the top, then its centre, jittered a little.
        let q = [[-0.25f32, -0.25], [0.25, 0.25], [-0.25, 0.25], [0.25, -0.25], [0.0, 0.0]][k % 5];
        let (w, dz) = (rect[2] - rect[0], rect[3] - rect[1]);
        let x = 0.5 * (rect[0] + rect[2]) + q[0] * w + d.uniform(-0.05, 0.05) * w;
        let z = 0.5 * (rect[1] + rect[3]) + q[1] * dz + d.uniform(-0.05, 0.05) * dz;
        let sup_id = d.items[support].id.clone();
        let mut item = held_item(&format!("{}_0", kind.category), kind.category, [x, z]);
        item.heading_deg = d.uniform(0.0, 360.0);
        if kind.models.is_empty() {
            item.procedural_box =
                Some(BoxLayout { size: [0.05, 0.02, 0.17], rgba: [0.08, 0.08, 0.09, 1.0] });
        } else {
            item.catalog = format!("{LIB}{}", d.pick(kind.models));
        }
        item.on = Some(sup_id.clone());
        item.with = Some(sup_id);
        item.interactions =
            std::iter::once(Affordance::PickUp).chain(kind.uses.iter().copied()).collect();
        d.items.push(item);
    }
}

/// Index in the footprint list of static item `item` (footprints follow the static items in
/// order, after the door's).
fn support_rect<D: FnMut() -> f64>(d: &Draft<'_, D>, item: usize) -> usize {
    1 + d.items[..item].iter().filter(|i| i.mobility == Mobility::Static && i.on.is_none()).count()
}
