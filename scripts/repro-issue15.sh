#!/usr/bin/env bash
# Black-box reproductions of issue 15's data-loss items against a `lingo` binary, through its
# command line only (loopback, temporary directories). Prints one line per item: PASS when
# the binary behaves as fixed, FAIL when the bug is present.
#
#   scripts/repro-issue15.sh path/to/lingo
#
#   2   a recorder whose writes the kernel refuses (`ulimit -f`, SIGXFSZ ignored) must leave a
#       take that `capture validate` rejects, even after `capture repair` has cut the partial
#       batch (the bug: "stopped cleanly", validate passes a 6 s take holding its first 1 s)
#   3   100 bytes flipped inside a markers batch must fail `capture validate`
#   3p  the same damage must fail that take in `postprocess` (the others still processed)
#   5   a cleanly stopped take whose tail is torn must validate after `capture repair`
#   7   the manifest must map host times to UTC (`host_epoch_unix_ns`)
#   8   not reproducible from the command line (it needs a stalled disk inside one take's
#       stop); see capture/tests/ctl_hardening.rs
#
# Needs python3 with pyarrow (to find batches inside a segment). Takes about 30 s.
# REPRO_KEEP=1 keeps the temporary takes and the daemon's log.
set -uo pipefail

if [ $# -ne 1 ] || [ ! -x "$1" ]; then
    echo "usage: $0 path/to/lingo" >&2
    exit 2
fi
bin=$(realpath "$1")
work=$(mktemp -d)
if [ -n "${REPRO_KEEP:-}" ]; then
    echo "takes and logs kept in $work" >&2
else
    trap 'rm -rf "$work"' EXIT
fi
log="$work/log"

# record TAKES NAME SECONDS [MARKERS] [HEADSET]: one take from the synthetic (or given)
# sources; prints its directory.
record() {
    "$bin" capture serve --takes "$1" --markers "${4:-synthetic:240}" --headset "${5:-none}" \
        --synthetic-seconds "$3" --take "$2" --exit-when-sources-end >>"$log" 2>&1
    ls -d "$1"/*-"$2" 2>/dev/null | head -n 1
}

# segment.py FILE flip|tear: flips the lowest bit of 100 bytes of batch 2 of a segment,
# starting at the first marker's x of the batch's middle frame (every value stays finite), or
# cuts the file in the middle of its last batch (a torn tail after the end-of-stream marker).
segment_py() {
    python3 - "$@" <<'EOF'
import struct, sys
import pyarrow as pa

path, what = sys.argv[1], sys.argv[2]
data = bytearray(open(path, "rb").read())
reader = pa.BufferReader(bytes(data))
schema, batches = None, []
while True:
    start = reader.tell()
    try:
        m = pa.ipc.read_message(reader)
    except Exception:
        break
    if m.type == "schema":
        schema = pa.ipc.read_schema(m)
    elif m.type == "record batch":
        batches.append((start, reader.tell(), m.body.size, pa.ipc.read_record_batch(m, schema)))
if what == "tear":
    start, end, _, _ = batches[-1]
    open(path, "r+b").truncate((start + end) // 2)
    sys.exit(0)
start, end, body, batch = batches[2]
row = batch.slice(batch.num_rows // 2, 1).to_pylist()[0]
x = struct.pack("<d", row["subjects"][0]["markers"][0]["xyz"][0])
at = data.find(x, end - body, end)
assert at >= 0 and at + 100 <= end, "marker value not found in batch 2"
for k in range(at, at + 100):
    data[k] ^= 0x01
open(path, "wb").write(data)
EOF
}

result() { # ITEM CONDITION-EXIT-STATUS TEXT
    if [ "$2" -eq 0 ]; then echo "$1 PASS: $3"; else echo "$1 FAIL: $3"; fi
}

# 2: writes refused by the kernel past 512 KiB per file.
takes="$work/t2"
mkdir -p "$takes"
bash -c "trap '' XFSZ; ulimit -f 512; exec \"\$0\" \"\$@\"" "$bin" capture serve \
    --takes "$takes" --markers synthetic:240 --headset none --synthetic-seconds 6 \
    --take full --exit-when-sources-end >>"$log" 2>&1
take=$(ls -d "$takes"/*-full | head -n 1)
# The write that crossed the limit left a partial batch: repair it first, as a user would.
"$bin" capture repair "$take" >>"$log" 2>&1
out=$("$bin" capture validate "$take" 2>&1)
status=$?
[ $status -ne 0 ] && grep -qi "recorder" <<<"$out"
result 2 $? "validate after repair of a take whose writes failed exits $status ($(grep -m1 -o 'frames .*' <<<"$out") of 1..=1440; failure noted: $(grep -q 'RECORDER FAILED' <<<"$out" && echo yes || echo no))"

# 3: flipped bytes in a batch.
take=$(record "$work/t3" flip 2)
segment_py "$take/markers-000.arrows" flip
out=$("$bin" capture validate "$take" 2>&1)
status=$?
[ $status -ne 0 ] && grep -qi "batch 2 .*damaged" <<<"$out"
result 3 $? "validate of a take with 100 flipped bytes exits $status"

# 3p: the same in postprocess, beside an undamaged take.
takes="$work/t3p"
record "$takes" good 3 sim:living_room sim >/dev/null
take=$(record "$takes" flip 3 sim:living_room sim)
segment_py "$take/markers-000.arrows" flip
out=$("$bin" postprocess --takes "$takes" --out "$work/store" 2>&1)
status=$?
[ $status -ne 0 ] && grep -q "batch 2 .*damaged" <<<"$out" && grep -q "1 processed" <<<"$out"
result 3p $? "postprocess of a good and a damaged take exits $status ($(grep -m1 'processed,' <<<"$out"))"

# 5: a torn tail after a clean stop, repaired.
take=$(record "$work/t5" torn 2)
segment_py "$take/markers-000.arrows" tear
"$bin" capture repair "$take" >>"$log" 2>&1
rstatus=$?
"$bin" capture validate "$take" >>"$log" 2>&1
status=$?
[ $rstatus -eq 0 ] && [ $status -eq 0 ]
result 5 $? "repair exits $rstatus, then validate exits $status"

# 7: host times to UTC.
take=$(record "$work/t7" epoch 1)
python3 - "$take" <<'EOF'
import json, sys
import pyarrow as pa
m = json.load(open(sys.argv[1] + "/take.json"))
epoch = m.get("host_epoch_unix_ns")
if not isinstance(epoch, int):
    sys.exit(1)
t = pa.ipc.open_stream(open(sys.argv[1] + "/markers-000.arrows", "rb")).read_all()
first = epoch + t.column("host_receive_ns")[0].as_py()
# the first frame is received after the take started, within a second
sys.exit(0 if 0 <= first - m["start_unix_ns"] < 1_000_000_000 else 1)
EOF
result 7 $? "take.json maps the first frame's host time to UTC after the take's start"

echo "8 SKIP: not reachable from the command line (capture/tests/ctl_hardening.rs)"
