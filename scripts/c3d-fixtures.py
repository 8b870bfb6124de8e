#!/usr/bin/env python3
"""Writes C3D fixtures and ezc3d's reading of each, for capture/tests/c3d_ezc3d.rs.

    python3 scripts/c3d-fixtures.py [--no-reference] OUTDIR [REAL.c3d ...]

For every case it writes OUTDIR/NAME.c3d and OUTDIR/NAME.json, the JSON being what ezc3d (an
independent reader, PyPI `ezc3d`) reads back: labels, rate, first frame (1-based), units, the
POINT:X_SCREEN/Y_SCREEN axes, EVENT contexts/labels/times and every point (null where ezc3d
reports the point invalid). Cases ezc3d's writer can write (Intel float files) are written with
it; the others (DEC and MIPS processors, integer storage, zero-dimension and byte-typed
parameters, residual words with the low byte >= 128, more than 255 points, analog data) are
written by the small writer below, made from the C3D file format specification (C3D.ORG, "The
C3D File Format User Guide"). ezc3d cannot read MIPS files: their reference is ezc3d's reading
of the Intel twin of the same case. Files given on the command line are dumped as they are.
OUTDIR/cases.txt lists the case names written. With --no-reference only our own writer's cases
are written, without JSON, and ezc3d is not needed (for tests of what is done with the files).
"""

import json
import math
import os
import struct
import sys

try:
    import ezc3d
    import numpy as np
except ImportError:  # only --no-reference works without them
    ezc3d = np = None

INTEL, DEC, MIPS = 84, 85, 86


def i16(proc, v):
    return struct.pack(">h" if proc == MIPS else "<h", v)


def f32(proc, v):
    """A float in the processor's format; DEC is VAX F-float (word-swapped, exponent + 2)."""
    if proc == MIPS:
        return struct.pack(">f", v)
    if proc == INTEL or v == 0.0:
        return struct.pack("<f", v)
    b = struct.pack("<f", v * 4.0)
    return bytes([b[2], b[3], b[0], b[1]])


class Param:
    """One parameter: kind -1 char, 1 byte, 2 int16, 4 float; dims as stored; values flat."""

    def __init__(self, name, kind, dims, values):
        self.name, self.kind, self.dims, self.values = name, kind, dims, values

    def data(self, proc):
        if self.kind == -1:
            return b"".join(v.encode() if isinstance(v, str) else bytes([v]) for v in self.values)
        if self.kind == 1:
            return bytes(v & 0xFF for v in self.values)
        if self.kind == 2:
            return b"".join(i16(proc, v) for v in self.values)
        return b"".join(f32(proc, v) for v in self.values)


def chars(name, strings, width=None):
    """A character parameter holding `strings`, each padded to the longest (or `width`)."""
    width = width or max([len(s) for s in strings] + [1])
    padded = "".join(s.ljust(width) for s in strings)
    if len(strings) == 1:
        return Param(name, -1, [width], list(padded))
    return Param(name, -1, [width, len(strings)], list(padded))


def record(proc, name, group_id, body, last):
    """A group or parameter record: name, id, offset to the next record, body."""
    out = bytes([len(name), group_id & 0xFF]) + name.encode()
    offset = 0 if last else 2 + len(body)
    return out + i16(proc, offset) + body


def parameter_section(proc, groups):
    """groups: [(name, id, [Param])] -> the parameter section, padded to whole blocks."""
    records = []
    for gname, gid, params in groups:
        records.append((gname, -gid, bytes([0])))
        for p in params:
            body = bytes([p.kind & 0xFF, len(p.dims)]) + bytes(p.dims) + p.data(proc) + bytes([0])
            records.append((p.name, gid, body))
    out = b""
    for i, (name, gid, body) in enumerate(records):
        out += record(proc, name, gid, body, i == len(records) - 1)
    blocks = (len(out) + 4 + 511) // 512
    return bytes([1, 0x50, blocks, proc]) + out + bytes(blocks * 512 - 4 - len(out))


def write_c3d(path, proc, points, rate, first_frame, scale, extra_groups=(), units="mm",
              x_screen="+X", y_screen="+Z", words4=None, analog=0, point_params=None,
              labels=None):
    """Writes a C3D file. points[f][p] = (x, y, z) or None (invalid); words4[f][p] overrides
    the fourth word (camera mask << 8 | residual byte) of a valid point; `analog` channels of
    one sample a frame follow the points (their values are never read back)."""
    nf, n = len(points), len(points[0])
    labels = labels or ["M%03d" % i for i in range(n)]
    point_group = point_params or []
    names = {p.name for p in point_group}
    point_group = list(point_group)

    def default(p):
        if p.name not in names:
            point_group.append(p)

    default(Param("USED", 2, [], [n]))
    default(Param("SCALE", 4, [], [scale]))
    default(Param("RATE", 4, [], [rate]))
    # past 65,535 frames the count is a float, as c3d.org's note on the frame count advises
    default(Param("FRAMES", 4, [], [float(nf)]) if nf > 0xFFFF else Param("FRAMES", 2, [], [nf]))
    default(chars("UNITS", [units]))
    default(chars("X_SCREEN", [x_screen]))
    default(chars("Y_SCREEN", [y_screen]))
    default(chars("LABELS", labels[:255]))
    for k in range(1, (n + 254) // 255):
        default(chars("LABELS%d" % (k + 1), labels[255 * k:255 * (k + 1)]))
    analog_group = [Param("USED", 2, [], [analog]), Param("RATE", 4, [], [rate]),
                    Param("SCALE", 4, [analog], [1.0] * analog),
                    Param("GEN_SCALE", 4, [], [1.0]),
                    Param("OFFSET", 2, [analog], [0] * analog)]
    groups = [("POINT", 1, point_group), ("ANALOG", 2, analog_group)] + list(extra_groups)
    # DATA_START depends on the section's size: write it once to measure, then for real.
    point_group.append(Param("DATA_START", 2, [], [0]))
    params = parameter_section(proc, groups)
    data_start = 2 + len(params) // 512
    point_group[-1] = Param("DATA_START", 2, [], [data_start])
    params = parameter_section(proc, groups)

    header = bytearray(512)
    header[0], header[1] = 2, 0x50
    # the header's 16-bit range is written as first to 65,535 for a longer file
    words = [(2, n), (3, analog), (4, first_frame), (5, min(first_frame + nf - 1, 0xFFFF)), (6, 10),
             (9, data_start), (10, 1 if analog else 0)]
    for w, v in words:
        header[2 * (w - 1):2 * w] = struct.pack(">H" if proc == MIPS else "<H", v)
    header[12:16] = f32(proc, scale)
    header[20:24] = f32(proc, rate)

    data = bytearray()
    is_float = scale < 0
    for f in range(nf):
        for p in range(n):
            xyz = points[f][p]
            word4 = -1 if xyz is None else (words4[f][p] if words4 else 0)
            xyz = xyz or (0.0, 0.0, 0.0)
            if is_float:
                data += b"".join(f32(proc, v) for v in xyz) + f32(proc, float(word4))
            else:
                data += b"".join(i16(proc, round(v / scale)) for v in xyz) + i16(proc, word4)
        for a in range(analog):
            data += f32(proc, 0.5 * a) if is_float else i16(proc, a)
    data += bytes(-len(data) % 512)
    with open(path, "wb") as out:
        out.write(bytes(header) + params + bytes(data))


def motion(nf, n, occluded=(), unit_scale=1.0):
    """A smooth point cloud, millimetres times `unit_scale`; (frame, point) in `occluded` invalid."""
    return [[None if (f, p) in occluded else
             (unit_scale * (100.0 * p + 1.5 * f + 0.25),
              unit_scale * (-20.0 * p + 3.0 * math.sin(f)),
              unit_scale * (900.0 + 7.0 * p - 2.0 * f))
             for p in range(n)] for f in range(nf)]


def event_group(contexts, labels, times):
    return ("EVENT", 4, [Param("USED", 2, [], [len(labels)]),
                         chars("CONTEXTS", contexts), chars("LABELS", labels),
                         Param("TIMES", 4, [2, len(times)],
                               [v for t in times for v in (0.0, t)])])


def nexus_empty_params():
    """Vicon Nexus style: zero-dimension and empty parameters, byte-typed FORCE_PLATFORM:USED."""
    return [("FORCE_PLATFORM", 3, [Param("USED", 1, [], [0]),
                                   Param("TYPE", 2, [0], []),
                                   Param("CORNERS", 4, [3, 4, 0], [])]),
            ("ANALYSIS", 5, [Param("USED", 2, [], [0]), Param("NAMES", -1, [0, 0], []),
                             Param("VALUES", 4, [0], [])])]


# Cases ezc3d refuses to read (MIPS files; parameters of a type it insists on, such as an integer
# POINT:RATE) are checked against its reading of a twin: the same content written the way it
# reads (Intel byte order; standard types).
def long_trial_group(first, nf):
    """TRIAL:ACTUAL_START_FIELD / ACTUAL_END_FIELD: two 16-bit words each, low word first."""
    def words(v):
        lo, hi = v & 0xFFFF, v >> 16
        return [lo - 0x10000 if lo > 0x7FFF else lo, hi]
    return ("TRIAL", 7, [Param("ACTUAL_START_FIELD", 2, [2], words(first)),
                         Param("ACTUAL_END_FIELD", 2, [2], words(first + nf - 1))])


def as_stored(points):
    """The points as a float-storage Intel file holds them (rounded to float32)."""
    f = lambda v: struct.unpack("<f", struct.pack("<f", v))[0]
    return [[None if xyz is None else [f(v) for v in xyz] for xyz in row] for row in points]


# Cases whose reference is what our writer stored, because ezc3d 1.7.2 cannot read them: it
# reads only the header's 65,535 frames of a longer file.
ANALYTIC = {}

TWINS = {"mips_float": "intel_float", "mips_int": "intel_int", "odd_types": "odd_types_twin"}


def own_cases(out):
    """The cases written by our own writer: name -> path."""
    cases = {}

    def case(name, **kw):
        path = os.path.join(out, name + ".c3d")
        kw.setdefault("first_frame", 1)
        kw.setdefault("rate", 100.0)
        write_c3d(path, **kw)
        cases[name] = path

    occl = {(1, 0), (3, 2)}
    for pname, proc in (("intel", INTEL), ("dec", DEC), ("mips", MIPS)):
        case(pname + "_float", proc=proc, points=motion(6, 3, occl), scale=-0.1)
        case(pname + "_int", proc=proc, points=motion(6, 3, occl), scale=0.05)
    resid = [[247 | (0x03 << 8)] * 3 for _ in range(5)]
    case("residual_247_float", proc=INTEL, points=motion(5, 3), scale=-1.0, words4=resid)
    case("residual_247_int", proc=INTEL, points=motion(5, 3), scale=0.1, words4=resid)
    case("nexus_empty_params", proc=INTEL, points=motion(4, 2), scale=-0.1,
         extra_groups=nexus_empty_params()
         + [("TRIAL", 6, [Param("MOVIE_DELAY", 4, [0], []), chars("CAMERA_RATE", [""])])])
    case("byte_force_platform_used", proc=INTEL, points=motion(4, 2), scale=-0.1,
         extra_groups=[("FORCE_PLATFORM", 3, [Param("USED", 1, [], [0])])])
    case("all_occluded", proc=INTEL, points=motion(4, 2, {(f, p) for f in range(4) for p in range(2)}),
         scale=-0.1)
    case("subject_prefix", proc=INTEL, points=motion(3, 4), scale=-0.1,
         labels=["Ann:LASI", "Ann:RASI", "Ann:C7", "Bob:LASI"])
    case("odd_types", proc=INTEL, points=motion(4, 2), scale=-0.1, rate=120.0,
         point_params=[Param("USED", 1, [], [2]), Param("RATE", 2, [], [120]),
                       Param("FRAMES", 4, [], [4.0]), chars("UNITS", ["mm"], width=4)])
    case("odd_types_twin", proc=INTEL, points=motion(4, 2), scale=-0.1, rate=120.0)
    case("points_300", proc=INTEL, points=motion(3, 300, {(0, 299), (2, 256)}), scale=-0.1)
    case("metres_y_up", proc=INTEL, points=motion(4, 2, unit_scale=0.001), scale=-0.0001,
         units="m", x_screen="+X", y_screen="+Y")
    case("cm_negative_z", proc=INTEL, points=motion(4, 2, unit_scale=0.1), scale=-0.01,
         units="cm", x_screen="-X", y_screen="-Z")
    case("analog_events", proc=INTEL, points=motion(8, 2, {(5, 1)}), scale=-0.1, analog=3,
         first_frame=21,
         extra_groups=[event_group(["Left", "Right"], ["Foot Strike", "Foot Off"],
                                   [0.25, 0.31])])
    long = motion(70000, 2, {(66000, 1), (69999, 0)})
    case("frames_70000", proc=INTEL, points=long, scale=-0.1, first_frame=3,
         extra_groups=[long_trial_group(3, len(long))])
    ANALYTIC["frames_70000"] = {
        "labels": ["M000", "M001"], "rate": 100.0, "first_frame": 3, "units": "mm",
        "x_screen": "+X", "y_screen": "+Z", "event_contexts": [], "event_labels": [],
        "event_times": [], "points": as_stored(long),
    }
    case("analog_events_dec", proc=DEC, points=motion(8, 2, {(5, 1)}), scale=2.0 / 3, analog=2,
         first_frame=21,
         extra_groups=[event_group(["General"], ["Event"], [0.24])])
    return cases


def ezc3d_cases(out):
    """Intel float files written by ezc3d's own writer."""
    cases = {}
    for name, n, nf in (("ezc3d_basic", 4, 10), ("ezc3d_points_300", 300, 2)):
        c = ezc3d.c3d()
        c["parameters"]["POINT"]["RATE"]["value"] = [240.0]
        c["parameters"]["POINT"]["LABELS"]["value"] = ["P%d" % i for i in range(n)]
        pts = np.array(motion(nf, n), dtype=float).transpose(2, 1, 0)
        data = np.ones((4, n, nf))
        data[:3] = pts
        data[:3, 1 % n, 3 % nf] = np.nan
        c["data"]["points"] = data
        path = os.path.join(out, name + ".c3d")
        c.write(path)
        cases[name] = path
    return cases


def values(params, group, name):
    try:
        return list(params[group][name]["value"])
    except KeyError:
        return None


def dump(path):
    """ezc3d's reading of a file, as JSON-friendly values."""
    c = ezc3d.c3d(path)
    params = c["parameters"]
    pts = c["data"]["points"]
    frames = []
    for f in range(pts.shape[2]):
        row = []
        for p in range(pts.shape[1]):
            xyz = pts[:3, p, f]
            row.append(None if np.isnan(xyz).any() else [float(v) for v in xyz])
        frames.append(row)
    labels = []
    for key in ["LABELS"] + ["LABELS%d" % k for k in range(2, 100)]:
        more = values(params, "POINT", key)
        if more is None:
            break
        labels += [s.strip() for s in more]
    times = values(params, "EVENT", "TIMES")
    return {
        "labels": labels[:pts.shape[1]],
        "rate": float(c["header"]["points"]["frame_rate"]),
        "first_frame": int(c["header"]["points"]["first_frame"]) + 1,
        "units": (values(params, "POINT", "UNITS") or [""])[0].strip(),
        "x_screen": (values(params, "POINT", "X_SCREEN") or [""])[0].strip(),
        "y_screen": (values(params, "POINT", "Y_SCREEN") or [""])[0].strip(),
        "event_contexts": [s.strip() for s in values(params, "EVENT", "CONTEXTS") or []],
        "event_labels": [s.strip() for s in values(params, "EVENT", "LABELS") or []],
        "event_times": [] if times is None else
        [float(m) * 60.0 + float(s) for m, s in np.array(times, dtype=float).reshape(2, -1).T],
        "points": frames,
    }


def main():
    args = sys.argv[1:]
    reference = "--no-reference" not in args
    args = [a for a in args if a != "--no-reference"]
    out = args[0]
    os.makedirs(out, exist_ok=True)
    cases = own_cases(out)
    if not reference:
        with open(os.path.join(out, "cases.txt"), "w") as f:
            f.write("\n".join(cases) + "\n")
        return
    cases.update(ezc3d_cases(out))
    for i, real in enumerate(args[1:]):
        cases["real_%d" % i] = real
    for name, path in cases.items():
        ref = ANALYTIC.get(name) or dump(cases.get(TWINS.get(name), path))
        ref["file"] = path
        with open(os.path.join(out, name + ".json"), "w") as f:
            json.dump(ref, f)
    with open(os.path.join(out, "cases.txt"), "w") as f:
        f.write("\n".join(cases) + "\n")


if __name__ == "__main__":
    main()
