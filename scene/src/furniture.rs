//! Sweet Home 3D furniture libraries (`.sh3f`): the catalogue and its OBJ models.
//!
//! A `.sh3f` file is a zip holding `PluginFurnitureCatalog.properties` (Java properties with
//! keys `id#N`, `name#N`, `category#N`, `model#N`, `width#N`, `depth#N`, `height#N` in cm,
//! optional `modelRotation#N`, `creator#N`, `license#N`) and the OBJ/MTL files. Sweet Home 3D
//! turns each model upright with `modelRotation`, then scales its bounding box to
//! width (x) × height (y) × depth (z); the model's front faces +z. [`Catalog::load_model`]
//! does the same and returns metres, the bottom centre at the origin.

use std::collections::BTreeMap;
use std::io::{Cursor, Read};
use std::path::{Path, PathBuf};

use crate::mesh::{Aabb, TriMesh};

/// Where Debian's `sweethome3d-furniture` package installs the CC0 Blend Swap library.
pub const DEFAULT_LIBRARY: &str = "/usr/share/sweethome3d/furniture/BlendSwap-CC-0.sh3f";

/// Name of the catalogue file inside a `.sh3f` zip.
pub const CATALOG_PROPERTIES: &str = "PluginFurnitureCatalog.properties";

/// Errors reading a furniture library; each names the library file, entry or zip member.
#[derive(Debug, thiserror::Error)]
pub enum CatalogError {
    /// The library file could not be opened or read.
    #[error("{}: reading furniture library: {source}", file.display())]
    Io {
        /// The `.sh3f` file.
        file: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The library is not a readable zip, or a member is missing or unreadable.
    #[error("{}: zip member '{member}': {source}", file.display())]
    Zip {
        /// The `.sh3f` file.
        file: PathBuf,
        /// The member path inside the zip.
        member: String,
        /// The zip crate's error.
        source: zip::result::ZipError,
    },
    /// The properties text is malformed (bad escape, missing or non-numeric key).
    #[error("{file}: line {line}: {what}")]
    Properties {
        /// The library file (or a label for in-memory text).
        file: String,
        /// 1-based line number.
        line: usize,
        /// What was wrong and what was expected.
        what: String,
    },
    /// An entry lacks a required key or has a bad value.
    #[error("{file}: entry #{index} key '{key}': {what}")]
    Entry {
        /// The library file (or label).
        file: String,
        /// The entry number N of `key#N`.
        index: u32,
        /// The key at fault, e.g. `width`.
        key: String,
        /// What was wrong and what was expected.
        what: String,
    },
    /// No entry has this id or name, or a name matches several entries.
    #[error("{}: furniture '{query}': {what}", file.display())]
    Lookup {
        /// The `.sh3f` file.
        file: PathBuf,
        /// The id or name asked for.
        query: String,
        /// Why it did not resolve to exactly one entry.
        what: String,
    },
    /// The entry's OBJ model does not parse or holds no triangles.
    #[error("{}: entry '{entry}' model '{member}': {what}", file.display())]
    Model {
        /// The `.sh3f` file.
        file: PathBuf,
        /// The entry id.
        entry: String,
        /// The OBJ member path.
        member: String,
        /// What was wrong.
        what: String,
    },
}

/// One piece of furniture as the catalogue describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct CatalogEntry {
    /// The entry number N of the `key#N` keys.
    pub index: u32,
    /// Catalogue id, e.g. `Blend Swap CC-0#sofa2`.
    pub id: String,
    /// Display name, e.g. `Sofa`.
    pub name: String,
    /// Category, e.g. `Living room`.
    pub category: String,
    /// Path of the OBJ model inside the zip (without a leading `/`).
    pub model: String,
    /// Width (x), cm.
    pub width_cm: f32,
    /// Depth (z), cm.
    pub depth_cm: f32,
    /// Height (y), cm.
    pub height_cm: f32,
    /// Row-major 3×3 rotation that turns the model upright (`v' = R v`), if given.
    pub model_rotation: Option<[[f32; 3]; 3]>,
    /// Elevation above the floor at which Sweet Home 3D drops the piece, cm.
    pub elevation_cm: Option<f32>,
    /// Height at which items dropped on this piece rest (seat, mattress), cm; negative = none.
    pub drop_on_top_elevation_cm: Option<f32>,
    /// Model author, as the catalogue credits them.
    pub creator: Option<String>,
    /// Licence of this entry, or the catalogue-wide licence when the entry has none.
    pub license: Option<String>,
}

impl CatalogEntry {
    /// Catalogue dimensions in metres, `[width, height, depth]` (x, y, z).
    pub fn size_m(&self) -> [f32; 3] {
        [self.width_cm / 100.0, self.height_cm / 100.0, self.depth_cm / 100.0]
    }
}

/// One material part of a loaded model: its triangles and a base colour.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelPart {
    /// Material name from the MTL file (or `default`).
    pub material: String,
    /// Linear RGBA base colour: MTL `Kd` (times the mean colour of its `map_Kd` JPEG texture,
    /// if any) with dissolve `d` as alpha.
    pub rgba: [f32; 4],
    /// Triangles in the model frame: metres, bottom centre at the origin, front towards +z.
    pub mesh: TriMesh,
}

/// A loaded furniture model, scaled to its catalogue dimensions.
#[derive(Debug, Clone, PartialEq)]
pub struct FurnitureModel {
    /// The catalogue entry it came from.
    pub entry: CatalogEntry,
    /// One part per material, in order of first use in the OBJ.
    pub parts: Vec<ModelPart>,
}

impl FurnitureModel {
    /// Bounding box over all parts, model frame.
    pub fn aabb(&self) -> Aabb {
        self.parts.iter().fold(Aabb::EMPTY, |b, p| b.union(&p.mesh.aabb()))
    }
}

/// A furniture library: where it is and what it lists.
#[derive(Debug, Clone)]
pub struct Catalog {
    /// The `.sh3f` file.
    pub path: PathBuf,
    /// Catalogue-wide licence (`license=`), if any.
    pub license: Option<String>,
    /// Entries in catalogue order.
    pub entries: Vec<CatalogEntry>,
}

impl Catalog {
    /// Opens a `.sh3f` library and parses its catalogue.
    pub fn open(path: &Path) -> Result<Catalog, CatalogError> {
        let mut zip = open_zip(path)?;
        let text = read_member(&mut zip, path, CATALOG_PROPERTIES)?;
        let label = path.display().to_string();
        let props = parse_properties(&latin1(&text), &label)?;
        let (license, entries) = entries_from_properties(&props, &label)?;
        Ok(Catalog { path: path.to_path_buf(), license, entries })
    }

    /// The entry whose id equals `query`, else the only entry whose name equals it.
    pub fn find(&self, query: &str) -> Result<&CatalogEntry, CatalogError> {
        if let Some(e) = self.entries.iter().find(|e| e.id == query) {
            return Ok(e);
        }
        let by_name: Vec<&CatalogEntry> = self.entries.iter().filter(|e| e.name == query).collect();
        match by_name.as_slice() {
            [one] => Ok(one),
            [] => Err(self.lookup_error(query, "no entry has this id or name".into())),
            many => {
                let ids: Vec<&str> = many.iter().map(|e| e.id.as_str()).collect();
                Err(self.lookup_error(
                    query,
                    format!("name is ambiguous, use one of the ids {}", ids.join(", ")),
                ))
            }
        }
    }

    fn lookup_error(&self, query: &str, what: String) -> CatalogError {
        CatalogError::Lookup { file: self.path.clone(), query: query.to_string(), what }
    }

    /// Loads an entry's OBJ (and MTL colours) from the zip: rotated upright, bottom centred
    /// at the origin and scaled to the catalogue's width × height × depth in metres.
    pub fn load_model(&self, entry: &CatalogEntry) -> Result<FurnitureModel, CatalogError> {
        let mut zip = open_zip(&self.path)?;
        let obj_bytes = read_member(&mut zip, &self.path, &entry.model)?;
        let dir = match entry.model.rfind('/') {
            Some(i) => entry.model[..=i].to_string(),
            None => String::new(),
        };
        // Material libraries are read up front so that tobj's loader closure needs no zip.
        let mut mtl_files: BTreeMap<String, Vec<u8>> = BTreeMap::new();
        for line in latin1(&obj_bytes).lines() {
            if let Some(rest) = line.trim_start().strip_prefix("mtllib") {
                for name in rest.split_whitespace() {
                    let member = format!("{dir}{name}");
                    if let Ok(bytes) = read_member(&mut zip, &self.path, &member) {
                        mtl_files.insert(name.to_string(), bytes);
                    }
                }
            }
        }
        let model_err = |what: String| CatalogError::Model {
            file: self.path.clone(),
            entry: entry.id.clone(),
            member: entry.model.clone(),
            what,
        };
        let opts =
            tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
        let (models, materials) =
            tobj::load_obj_buf(&mut Cursor::new(&obj_bytes), &opts, |p: &Path| {
                let key = p.to_string_lossy().replace('\\', "/");
                match mtl_files.get(&key) {
                    Some(bytes) => tobj::load_mtl_buf(&mut Cursor::new(bytes)),
                    None => Err(tobj::LoadError::OpenFileFailed),
                }
            })
            .map_err(|e| model_err(format!("invalid OBJ: {e}")))?;
        // A missing or broken MTL leaves the model grey rather than failing it.
        let materials = materials.unwrap_or_default();
        // Textures are not carried into the GLB; their mean colour tints the material instead.
        let tints: Vec<Option<[f32; 3]>> = materials
            .iter()
            .map(|m| {
                let tex = m.diffuse_texture.as_ref()?;
                let member = format!("{dir}{}", tex.replace('\\', "/"));
                let bytes = read_member(&mut zip, &self.path, &member).ok()?;
                mean_jpeg_colour(&bytes)
            })
            .collect();
        build_model(entry, &models, &materials, &tints).map_err(model_err)
    }
}

fn open_zip(path: &Path) -> Result<zip::ZipArchive<std::fs::File>, CatalogError> {
    let file = std::fs::File::open(path)
        .map_err(|source| CatalogError::Io { file: path.to_path_buf(), source })?;
    zip::ZipArchive::new(file).map_err(|source| CatalogError::Zip {
        file: path.to_path_buf(),
        member: "(zip directory: expected a .sh3f zip archive)".to_string(),
        source,
    })
}

fn read_member(
    zip: &mut zip::ZipArchive<std::fs::File>,
    path: &Path,
    member: &str,
) -> Result<Vec<u8>, CatalogError> {
    let name = member.trim_start_matches('/');
    let zip_err =
        |source| CatalogError::Zip { file: path.to_path_buf(), member: name.to_string(), source };
    let mut f = zip.by_name(name).map_err(zip_err)?;
    let mut bytes = Vec::new();
    f.read_to_end(&mut bytes).map_err(|e| zip_err(zip::result::ZipError::Io(e)))?;
    Ok(bytes)
}

/// Decodes ISO-8859-1 bytes (the encoding of Java properties files) to a string.
fn latin1(bytes: &[u8]) -> String {
    bytes.iter().map(|&b| char::from(b)).collect()
}

/// One material group of triangles while a model is assembled.
struct Group {
    material: String,
    rgba: [f32; 4],
    vertices: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
}

/// Mean linear RGB of a JPEG image (sRGB pixels decoded to linear first); `None` when the
/// bytes are not a decodable JPEG (a PNG texture, say), so the caller keeps the plain `Kd`.
pub fn mean_jpeg_colour(bytes: &[u8]) -> Option<[f32; 3]> {
    use zune_jpeg::zune_core::bytestream::ZCursor;
    use zune_jpeg::zune_core::colorspace::ColorSpace;
    use zune_jpeg::zune_core::options::DecoderOptions;
    let opts = DecoderOptions::default().jpeg_set_out_colorspace(ColorSpace::RGB);
    let mut dec = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(bytes), opts);
    let pixels = dec.decode().ok()?;
    if dec.output_colorspace() != Some(ColorSpace::RGB) || pixels.len() < 3 {
        return None;
    }
    let mut lut = [0.0f64; 256];
    for (i, l) in lut.iter_mut().enumerate() {
        let c = i as f64 / 255.0;
        *l = if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) };
    }
    let mut sum = [0.0f64; 3];
    for px in pixels.chunks_exact(3) {
        for k in 0..3 {
            sum[k] += lut[px[k] as usize];
        }
    }
    let n = (pixels.len() / 3) as f64;
    Some(sum.map(|s| (s / n) as f32))
}

/// Builds a catalogue model from its OBJ objects: one part per material, scaled to the
/// catalogue size.
fn build_model(
    entry: &CatalogEntry,
    models: &[tobj::Model],
    materials: &[tobj::Material],
    tints: &[Option<[f32; 3]>],
) -> Result<FurnitureModel, String> {
    let mut groups: Vec<(Option<usize>, Group)> = Vec::new();
    for m in models {
        let mesh = &m.mesh;
        if !mesh.positions.len().is_multiple_of(3) || !mesh.indices.len().is_multiple_of(3) {
            return Err(format!(
                "object '{}': position or index count not a multiple of 3",
                m.name
            ));
        }
        if mesh.indices.is_empty() {
            continue;
        }
        let gi = match groups.iter().position(|(id, _)| *id == mesh.material_id) {
            Some(i) => i,
            None => {
                let (material, rgba) = material_colour(mesh.material_id, materials, tints);
                groups.push((
                    mesh.material_id,
                    Group { material, rgba, vertices: Vec::new(), triangles: Vec::new() },
                ));
                groups.len() - 1
            }
        };
        append_object(&mut groups[gi].1, m, entry.model_rotation)?;
    }
    let parts = fit_to_size(entry, groups)?;
    Ok(FurnitureModel { entry: entry.clone(), parts })
}

/// The name and linear RGBA of material `id`: its diffuse colour times its tint, with its
/// opacity; a light grey `default` where the object has no material.
fn material_colour(
    id: Option<usize>,
    materials: &[tobj::Material],
    tints: &[Option<[f32; 3]>],
) -> (String, [f32; 4]) {
    match id.and_then(|i| materials.get(i)) {
        Some(mat) => {
            let mut kd = mat.diffuse.unwrap_or([0.8, 0.8, 0.8]);
            if let Some(Some(t)) = id.map(|i| tints.get(i).copied().flatten()) {
                kd = [kd[0] * t[0], kd[1] * t[1], kd[2] * t[2]];
            }
            let a = mat.dissolve.unwrap_or(1.0).clamp(0.0, 1.0);
            (mat.name.clone(), [kd[0], kd[1], kd[2], a])
        }
        None => ("default".to_string(), [0.8, 0.8, 0.8, 1.0]),
    }
}

/// Appends object `m`'s vertices (turned by the catalogue's model rotation) and triangles
/// to its material group; fails on a face index past the object's vertices.
fn append_object(g: &mut Group, m: &tobj::Model, rot: Option<[[f32; 3]; 3]>) -> Result<(), String> {
    let mesh = &m.mesh;
    let n = mesh.positions.len() / 3;
    let base = u32::try_from(g.vertices.len()).map_err(|_| "more than 2^32 vertices")?;
    for p in mesh.positions.chunks_exact(3) {
        let v = [p[0], p[1], p[2]];
        g.vertices.push(match rot {
            Some(r) => [
                r[0][0] * v[0] + r[0][1] * v[1] + r[0][2] * v[2],
                r[1][0] * v[0] + r[1][1] * v[1] + r[1][2] * v[2],
                r[2][0] * v[0] + r[2][1] * v[1] + r[2][2] * v[2],
            ],
            None => v,
        });
    }
    for t in mesh.indices.chunks_exact(3) {
        if t.iter().any(|&i| i as usize >= n) {
            return Err(format!("object '{}': face index out of range ({n} vertices)", m.name));
        }
        g.triangles.push([base + t[0], base + t[1], base + t[2]]);
    }
    Ok(())
}

/// Scales the groups to the catalogue size with the bottom centre at the origin, one part
/// per group; fails where there are no vertices at all.
fn fit_to_size(
    entry: &CatalogEntry,
    groups: Vec<(Option<usize>, Group)>,
) -> Result<Vec<ModelPart>, String> {
    let mut bb = Aabb::EMPTY;
    for (_, g) in &groups {
        for v in &g.vertices {
            bb.include(*v);
        }
    }
    if bb.is_empty() {
        return Err("no triangles".into());
    }
    let size = entry.size_m();
    let mut scale = [1.0f32; 3];
    for i in 0..3 {
        let ext = bb.max[i] - bb.min[i];
        // A flat model keeps its (zero) extent on that axis.
        if ext > 1e-9 {
            scale[i] = size[i] / ext;
        }
    }
    let c = bb.center();
    let origin = [c[0], bb.min[1], c[2]];
    let parts = groups
        .into_iter()
        .map(|(_, g)| {
            let vertices = g
                .vertices
                .iter()
                .map(|v| {
                    [
                        (v[0] - origin[0]) * scale[0],
                        (v[1] - origin[1]) * scale[1],
                        (v[2] - origin[2]) * scale[2],
                    ]
                })
                .collect();
            ModelPart {
                mesh: TriMesh::new(g.material.clone(), vertices, g.triangles),
                material: g.material,
                rgba: g.rgba,
            }
        })
        .collect();
    Ok(parts)
}

/// Parses Java properties text (`key=value`, `key: value` or `key value`; `#`/`!` comments;
/// backslash line continuations; `\uXXXX`, `\t`, `\n`, `\r`, `\f` escapes) into key/value
/// pairs in file order. `label` names the source in errors.
pub fn parse_properties(text: &str, label: &str) -> Result<Vec<(String, String)>, CatalogError> {
    let mut out = Vec::new();
    let lines: Vec<&str> = text.split('\n').map(|l| l.strip_suffix('\r').unwrap_or(l)).collect();
    let mut i = 0;
    while i < lines.len() {
        let start_line = i + 1;
        let first = lines[i].trim_start_matches([' ', '\t', '\u{c}']);
        i += 1;
        if first.is_empty() || first.starts_with('#') || first.starts_with('!') {
            continue;
        }
        // Join continuation lines: a line ending in an odd number of backslashes continues.
        let mut logical = String::from(first);
        while ends_with_odd_backslashes(&logical) {
            logical.pop();
            match lines.get(i) {
                Some(next) => {
                    logical.push_str(next.trim_start_matches([' ', '\t', '\u{c}']));
                    i += 1;
                }
                None => break,
            }
        }
        let (key, value) = split_key_value(&logical);
        let err = |what: String| CatalogError::Properties {
            file: label.to_string(),
            line: start_line,
            what,
        };
        out.push((unescape(key).map_err(err)?, unescape(value).map_err(err)?));
    }
    Ok(out)
}

fn ends_with_odd_backslashes(s: &str) -> bool {
    s.chars().rev().take_while(|&c| c == '\\').count() % 2 == 1
}

/// Splits a logical line at the first unescaped `=`, `:` or whitespace.
fn split_key_value(line: &str) -> (&str, &str) {
    let bytes = line.as_bytes();
    let mut j = 0;
    while j < bytes.len() {
        match bytes[j] {
            b'\\' => j += 2,
            b'=' | b':' | b' ' | b'\t' | b'\x0c' => break,
            _ => j += 1,
        }
    }
    let j = j.min(bytes.len());
    let key = &line[..j];
    let mut rest = line[j..].trim_start_matches([' ', '\t', '\u{c}']);
    if let Some(r) = rest.strip_prefix(['=', ':']) {
        rest = r.trim_start_matches([' ', '\t', '\u{c}']);
    }
    (key, rest)
}

fn unescape(s: &str) -> Result<String, String> {
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c != '\\' {
            out.push(c);
            continue;
        }
        match chars.next() {
            Some('t') => out.push('\t'),
            Some('n') => out.push('\n'),
            Some('r') => out.push('\r'),
            Some('f') => out.push('\u{c}'),
            Some('u') => {
                let hex: String = chars.by_ref().take(4).collect();
                let code = (hex.len() == 4)
                    .then(|| u32::from_str_radix(&hex, 16).ok())
                    .flatten()
                    .ok_or_else(|| {
                    format!("bad \\u escape '\\u{hex}', expected 4 hex digits")
                })?;
                // Surrogate halves (non-BMP characters) become U+FFFD rather than failing.
                out.push(char::from_u32(code).unwrap_or('\u{fffd}'));
            }
            Some(other) => out.push(other),
            None => {}
        }
    }
    Ok(out)
}

/// Groups `key#N` properties into catalogue entries; returns the catalogue-wide licence too.
pub fn entries_from_properties(
    props: &[(String, String)],
    label: &str,
) -> Result<(Option<String>, Vec<CatalogEntry>), CatalogError> {
    let mut global_license = None;
    let mut by_index: BTreeMap<u32, BTreeMap<&str, &str>> = BTreeMap::new();
    for (k, v) in props {
        match k.split_once('#') {
            // Catalogue-level keys (`id=`, `license=`) have no `#`; the id value itself has one.
            None => {
                if k == "license" {
                    global_license = Some(v.clone());
                }
            }
            Some((name, n)) => {
                if let Ok(n) = n.parse::<u32>() {
                    by_index.entry(n).or_default().insert(name, v.as_str());
                }
            }
        }
    }
    let mut entries = Vec::with_capacity(by_index.len());
    for (index, kv) in by_index {
        let err = |key: &str, what: String| CatalogError::Entry {
            file: label.to_string(),
            index,
            key: key.to_string(),
            what,
        };
        let text = |key: &str| -> Result<String, CatalogError> {
            kv.get(key).map(|s| s.to_string()).ok_or_else(|| err(key, "missing".into()))
        };
        let number = |key: &str| -> Result<Option<f32>, CatalogError> {
            match kv.get(key) {
                None => Ok(None),
                Some(s) => s
                    .trim()
                    .parse::<f32>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .map(Some)
                    .ok_or_else(|| err(key, format!("'{s}' is not a number"))),
            }
        };
        let positive = |key: &str| -> Result<f32, CatalogError> {
            match number(key)? {
                Some(x) if x > 0.0 => Ok(x),
                Some(x) => Err(err(key, format!("{x} cm, expected a positive size"))),
                None => Err(err(key, "missing".into())),
            }
        };
        let model_rotation = match kv.get("modelRotation") {
            None => None,
            Some(s) => {
                let vals: Vec<f32> = s.split_whitespace().filter_map(|t| t.parse().ok()).collect();
                if vals.len() != 9 || s.split_whitespace().count() != 9 {
                    return Err(err("modelRotation", format!("'{s}', expected 9 numbers")));
                }
                Some([
                    [vals[0], vals[1], vals[2]],
                    [vals[3], vals[4], vals[5]],
                    [vals[6], vals[7], vals[8]],
                ])
            }
        };
        entries.push(CatalogEntry {
            index,
            id: text("id")?,
            name: text("name")?,
            category: text("category")?,
            model: text("model")?.trim_start_matches('/').to_string(),
            width_cm: positive("width")?,
            depth_cm: positive("depth")?,
            height_cm: positive("height")?,
            model_rotation,
            elevation_cm: number("elevation")?,
            drop_on_top_elevation_cm: number("dropOnTopElevation")?,
            creator: kv.get("creator").map(|s| s.to_string()),
            license: kv.get("license").map(|s| s.to_string()).or_else(|| global_license.clone()),
        });
    }
    Ok((global_license, entries))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn properties_escapes_and_continuations() {
        let text = "# comment\n! also\nname#1=Caf\\u00e9 \\\n    cr\\u00e8me\nkey\\=x : v\\tw\n";
        let p = parse_properties(text, "t").unwrap();
        assert_eq!(p[0], ("name#1".to_string(), "Café crème".to_string()));
        assert_eq!(p[1], ("key=x".to_string(), "v\tw".to_string()));
    }

    #[test]
    fn bad_unicode_escape_names_line() {
        let e = parse_properties("a=1\nb=\\u12g4\n", "lib").unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
    }

    #[test]
    fn entry_missing_width_is_an_error() {
        let props =
            parse_properties("id#3=x\nname#3=X\ncategory#3=C\nmodel#3=/a.obj\n", "t").unwrap();
        let e = entries_from_properties(&props, "t").unwrap_err();
        assert!(e.to_string().contains("#3") && e.to_string().contains("width"), "{e}");
    }
}
