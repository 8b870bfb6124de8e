#!/usr/bin/env python3
"""Checks a lingo store with real clients (pyarrow and DuckDB), as postprocess/STORE.md
documents it: the tables and their columns and types, row counts against manifest.json,
Parquet settings (zstd, BYTE_STREAM_SPLIT floats, schema version metadata), and that every
clip's frames join back to its take.

    pip install pyarrow==26.0.1 duckdb==2.0.1
    python3 scripts/check-store.py STORE

Exits non-zero with a message naming what differs.
"""
import json
import pathlib
import sys

import duckdb
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

FRAME_COLUMNS = {
    "scene_id": pa.string(),
    "take_id": pa.string(),
    "frame_index": pa.uint32(),
    "time_s": pa.float64(),
    "poses": pa.list_(pa.field("item", pa.float32(), nullable=False), 165),
    "trans": pa.list_(pa.field("item", pa.float32(), nullable=False), 3),
    "betas": pa.list_(pa.field("item", pa.float32(), nullable=False)),
    "joints": pa.list_(pa.field("item", pa.float32(), nullable=False), 84),
    "objects": None,  # list<struct<object_id, translation[3], rotation_xyzw[4]>>, checked below
    "contact_left": pa.bool_(),
    "contact_right": pa.bool_(),
    "mirrored": pa.bool_(),
    "marker_rms_m": pa.float32(),
    "marker_flags": pa.list_(pa.field("item", pa.uint8(), nullable=False)),
    "marker_residual_m": pa.list_(pa.field("item", pa.float32(), nullable=False)),
}
CLIP_COLUMNS = {
    "clip_id": pa.string(),
    "scene_id": pa.string(),
    "take_id": pa.string(),
    "start_frame": pa.uint32(),
    "end_frame": pa.uint32(),
    "motion_type": pa.string(),
    "stage": pa.string(),
    "text": pa.string(),
    "text_variants": pa.list_(pa.field("item", pa.string(), nullable=False)),
    "goal": pa.list_(pa.field("item", pa.float32(), nullable=False), 3),
    "goal_kind": pa.string(),
    "object_id": pa.string(),
    "hand": pa.string(),
    "hand_contact_frame": pa.uint32(),
    "mirrored": pa.bool_(),
    "source_clip_id": pa.string(),
}


def fail(msg):
    print(f"check-store: FAILED: {msg}", file=sys.stderr)
    sys.exit(1)


def check_schema(name, schema, expected, partitions):
    names = [f.name for f in schema]
    want = list(expected) + partitions
    if names != want:
        fail(f"{name}: columns {names}, expected {want}")
    for col, typ in expected.items():
        if typ is not None and schema.field(col).type != typ:
            fail(f"{name}.{col}: type {schema.field(col).type}, expected {typ}")


def check_file(path, table):
    meta = pq.read_metadata(path)
    arrow_meta = pq.read_schema(path).metadata or {}
    if arrow_meta.get(b"lingo.table") != table.encode():
        fail(f"{path}: lingo.table metadata is {arrow_meta.get(b'lingo.table')}, expected {table}")
    if b"lingo.schema_version" not in arrow_meta:
        fail(f"{path}: no lingo.schema_version metadata")
    for rg in range(meta.num_row_groups):
        for c in range(meta.num_columns):
            col = meta.row_group(rg).column(c)
            if col.num_values and col.compression != "ZSTD":
                fail(f"{path}: column {col.path_in_schema} compressed {col.compression}")
            if col.physical_type in ("FLOAT", "DOUBLE") and col.num_values and "BYTE_STREAM_SPLIT" not in col.encodings:
                fail(f"{path}: float column {col.path_in_schema} encodings {col.encodings}")
    return arrow_meta[b"lingo.schema_version"].decode()


def main():
    if len(sys.argv) != 2:
        fail("usage: check-store.py STORE")
    root = pathlib.Path(sys.argv[1])
    manifest = json.loads((root / "manifest.json").read_text())
    version = manifest["schema_version"]
    stats = manifest["stats"]
    takes = {t["take_id"]: t for t in manifest["takes"]}
    if not takes:
        fail("manifest lists no takes")

    # pyarrow: Hive-partitioned datasets, schemas, counts
    frames = ds.dataset(root / "frames", format="parquet", partitioning="hive")
    clips = ds.dataset(root / "clips", format="parquet", partitioning="hive")
    check_schema("frames", frames.schema, FRAME_COLUMNS, ["scene", "take"])
    check_schema("clips", clips.schema, CLIP_COLUMNS, ["scene"])
    obj = frames.schema.field("objects").type
    if not pa.types.is_list(obj) or [f.name for f in obj.value_type] != ["object_id", "translation", "rotation_xyzw"]:
        fail(f"frames.objects: type {obj}")
    for f in frames.files + clips.files:
        v = check_file(f, "frames" if "/frames/" in f else "clips")
        if v != version:
            fail(f"{f}: schema version {v}, manifest says {version}")
    if frames.count_rows() != stats["frame_rows"]:
        fail(f"frames: {frames.count_rows()} rows, manifest says {stats['frame_rows']}")
    if clips.count_rows() != stats["clip_rows"]:
        fail(f"clips: {clips.count_rows()} rows, manifest says {stats['clip_rows']}")
    per_take = frames.to_table(columns=["take_id", "mirrored", "take", "scene", "scene_id"])
    for take_id, t in takes.items():
        copies = 2 if t["mirrored"] else 1
        n = pa.compute.sum(pa.compute.equal(per_take["take_id"], take_id)).as_py() or 0
        if n != t["frames"] * copies:
            fail(f"take {take_id}: {n} frame rows, manifest says {t['frames']} x {copies}")
    if per_take["take"].to_pylist() != per_take["take_id"].to_pylist():
        fail("frames: Hive partition 'take' differs from column take_id")
    if per_take["scene"].to_pylist() != per_take["scene_id"].to_pylist():
        fail("frames: Hive partition 'scene' differs from column scene_id")

    # DuckDB: SQL over the same files; every clip's frames join back to its take
    con = duckdb.connect()
    fglob = str(root / "frames" / "*" / "*" / "*.parquet")
    cglob = str(root / "clips" / "*" / "*.parquet")
    con.execute(f"CREATE VIEW frames AS SELECT * FROM read_parquet('{fglob}', hive_partitioning=true)")
    con.execute(f"CREATE VIEW clips AS SELECT * FROM read_parquet('{cglob}', hive_partitioning=true)")
    (nf,) = con.execute("SELECT count(*) FROM frames").fetchone()
    (nc,) = con.execute("SELECT count(*) FROM clips").fetchone()
    if (nf, nc) != (stats["frame_rows"], stats["clip_rows"]):
        fail(f"duckdb counts frames={nf} clips={nc}, manifest {stats['frame_rows']} / {stats['clip_rows']}")
    bad = con.execute(
        """
        SELECT c.clip_id, c.end_frame - c.start_frame AS want, count(f.frame_index) AS got
        FROM clips c LEFT JOIN frames f
          ON f.take_id = c.take_id AND f.scene_id = c.scene_id AND f.mirrored = c.mirrored
         AND f.frame_index >= c.start_frame AND f.frame_index < c.end_frame
        GROUP BY c.clip_id, c.start_frame, c.end_frame
        HAVING count(f.frame_index) <> c.end_frame - c.start_frame
        """
    ).fetchall()
    if bad:
        fail(f"clips whose frames do not join back to their take: {bad[:5]}")
    (orphans,) = con.execute(
        "SELECT count(*) FROM clips WHERE take_id NOT IN (SELECT DISTINCT take_id FROM frames)"
    ).fetchone()
    if orphans:
        fail(f"{orphans} clips name a take without frames")
    (mirrors,) = con.execute(
        """SELECT count(*) FROM clips m JOIN clips o ON m.source_clip_id = o.clip_id
           WHERE m.mirrored AND NOT o.mirrored"""
    ).fetchone()
    (nm,) = con.execute("SELECT count(*) FROM clips WHERE mirrored").fetchone()
    if mirrors != nm:
        fail(f"{nm - mirrors} mirrored clips without their original")
    example = con.execute(
        """SELECT c.clip_id, c.text, count(*), min(f.time_s), max(f.time_s)
           FROM clips c JOIN frames f ON f.take_id = c.take_id AND f.mirrored = c.mirrored
            AND f.frame_index >= c.start_frame AND f.frame_index < c.end_frame
           GROUP BY ALL ORDER BY c.clip_id LIMIT 1"""
    ).fetchone()
    print(
        f"check-store: ok: {len(takes)} takes, {nf} frame rows, {nc} clip rows, schema {version}; "
        f"e.g. clip {example[0]} '{example[1]}': {example[2]} frames, {example[3]:.2f}-{example[4]:.2f} s"
    )


if __name__ == "__main__":
    main()
