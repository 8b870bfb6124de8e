#!/usr/bin/env python3
"""Checks a `lingo eval` report.json as a reader of it would: every protocol present, every
metric of each with a finite mean and interval, and the interaction rows (run, held-out truth,
retrieval). Precision/recall may be absent only where the report notes too few held-out clips."""
import json
import math
import sys

SCENE = ["pene_vertex_pct", "pene_frames_pct", "pene_mean", "pene_max", "foot_sliding_m_s",
         "error_m", "success_pct", "time_s"]
DIST = ["fid", "diversity", "multimodality", "r_precision_top1", "r_precision_top2",
        "r_precision_top3", "precision", "recall", "f1"]


def finite(fig):
    return math.isfinite(fig["mean"]) and math.isfinite(fig["ci95"]) and fig["n"] >= 1


def main(path):
    r = json.load(open(path))
    errors = []
    got = {p["protocol"]: dict(p["figures"]) for p in r["protocols"]}
    for proto in ("locomotion", "reaching"):
        figs = got.get(proto)
        if figs is None:
            errors.append(f"{proto}: missing")
            continue
        errors += [f"{proto}: {m} missing or not finite" for m in SCENE
                   if m not in figs or not finite(figs[m])]
    inter = r.get("interaction")
    if not inter:
        errors.append("interaction: missing")
    else:
        names = [row.get("name", row.get("label", "")) for row in inter["rows"]]
        if len(inter["rows"]) != 3:
            errors.append(f"interaction: {len(inter['rows'])} rows, expected run, truth, retrieval")
        few = any("precision/recall need" in n for n in inter.get("notes", []))
        run = dict(inter["rows"][0]["figures"]) if inter["rows"] else {}
        for m in DIST:
            if m in run and finite(run[m]):
                continue
            if m in ("precision", "recall", "f1") and few:
                continue
            errors.append(f"interaction: {m} missing or not finite ({names})")
    if errors:
        sys.exit(f"{path}: " + "; ".join(errors))
    print(f"{path}: every protocol and metric present")


if __name__ == "__main__":
    main(sys.argv[1])
