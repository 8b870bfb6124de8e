#!/usr/bin/env python3
"""Writes body/assets/landmarks.json and the landmark-based layouts body/assets/layouts/*.json.

Landmarks are points on the built-in body's rest pose (Y up, +X the body's left, +Z forward,
metres), stored relative to a joint's rest position so that they follow the proportions of
whatever body is fitted. Left landmarks are written once (`left_*`); the body crate mirrors
them. Run from the repository root: python3 scripts/marker-layouts.py
"""
import json
import pathlib

# Rest joints of the built-in body (body/src/default_body.rs LEFT_AND_MID), left and middle.
JOINTS = {
    "pelvis": [0.0, -0.35, 0.01], "left_hip": [0.075, -0.44, 0.0], "spine1": [0.0, -0.24, -0.01],
    "left_knee": [0.09, -0.83, 0.005], "spine2": [0.0, -0.11, -0.005],
    "left_ankle": [0.085, -1.23, -0.035], "spine3": [0.0, -0.05, 0.01],
    "left_foot": [0.10, -1.30, 0.085], "neck": [0.0, 0.11, -0.02],
    "left_collar": [0.075, 0.03, -0.01], "head": [0.0, 0.28, 0.0],
    "left_shoulder": [0.17, 0.08, -0.02], "left_elbow": [0.42, 0.05, -0.04],
    "left_wrist": [0.67, 0.04, -0.04], "left_thumb2": [0.72, 0.029, 0.012],
}

# name: (joint, point on the built-in body). The first block is the built-in CSM layout's
# design targets (default_body.rs MARKER_TARGETS); the rest are placed by anatomy.
LANDMARKS = {
    "left_front_head": ("head", [0.045, 0.39, 0.14]),
    "left_back_head": ("head", [0.045, 0.37, -0.12]),
    "c7": ("neck", [0.0, 0.15, -0.13]),
    "t10": ("spine2", [0.0, -0.12, -0.16]),
    "clavicle": ("spine3", [0.0, 0.12, 0.12]),
    "sternum": ("spine3", [0.0, -0.03, 0.16]),
    "left_scapula": ("spine3", [0.08, 0.0, -0.16]),
    "left_acromion": ("left_collar", [0.18, 0.19, -0.02]),
    "left_upper_arm": ("left_shoulder", [0.30, 0.14, -0.06]),
    "left_lateral_elbow": ("left_elbow", [0.42, 0.13, -0.04]),
    "left_forearm": ("left_elbow", [0.55, 0.11, -0.05]),
    "left_wrist_radial": ("left_wrist", [0.665, 0.04, 0.03]),
    "left_wrist_ulnar": ("left_wrist", [0.665, 0.04, -0.11]),
    "left_finger": ("left_wrist", [0.75, 0.09, -0.02]),
    "left_asis": ("pelvis", [0.10, -0.33, 0.16]),
    "left_psis": ("pelvis", [0.05, -0.33, -0.17]),
    "left_iliac_crest": ("pelvis", [0.20, -0.34, -0.01]),
    "left_thigh": ("left_hip", [0.20, -0.63, 0.0]),
    "left_lateral_knee": ("left_knee", [0.18, -0.83, 0.005]),
    "left_shin": ("left_knee", [0.14, -1.03, 0.06]),
    "left_lateral_ankle": ("left_ankle", [0.16, -1.23, -0.035]),
    "left_heel": ("left_ankle", [0.085, -1.285, -0.20]),
    "left_toe": ("left_foot", [0.10, -1.22, 0.11]),
    "left_mt5": ("left_foot", [0.18, -1.30, 0.06]),
    # anatomy beyond the CSM set
    "head_top": ("head", [0.0, 0.47, -0.01]),
    "head_front": ("head", [0.0, 0.38, 0.15]),
    "left_head_side": ("head", [0.10, 0.36, 0.0]),
    "left_shoulder_back": ("left_collar", [0.15, 0.12, -0.10]),
    "left_shoulder_front": ("left_collar", [0.15, 0.12, 0.07]),
    "left_medial_elbow": ("left_elbow", [0.42, -0.03, -0.04]),
    "left_hand_out": ("left_wrist", [0.76, 0.04, -0.09]),
    "left_thumb": ("left_thumb2", [0.75, 0.03, 0.04]),
    "left_medial_knee": ("left_knee", [0.03, -0.83, 0.01]),
    "left_mt1": ("left_foot", [0.06, -1.30, 0.08]),
    "left_toe_tip": ("left_foot", [0.10, -1.30, 0.20]),
    "left_back_lower": ("spine2", [0.09, -0.07, -0.15]),
    "chest": ("spine3", [0.0, 0.05, 0.15]),
    "sacrum": ("pelvis", [0.0, -0.33, -0.17]),
    "front_waist": ("pelvis", [0.0, -0.33, 0.14]),
    "t2": ("spine3", [0.0, 0.11, -0.14]),
    "t12": ("spine1", [0.0, -0.18, -0.15]),
    "left_hand_index": ("left_wrist", [0.76, 0.065, -0.005]),
    "left_thigh_front_low": ("left_knee", [0.10, -0.72, 0.08]),
    "left_shin_front_high": ("left_knee", [0.10, -0.92, 0.06]),
}

OFFSET = 0.0095  # skin to marker centre: a 14 mm marker on a 2.5 mm base


def side(names_left, mid, right_only=()):
    """(marker, landmark) pairs: `L` markers and their `R` mirrors, then midline ones."""
    out = []
    for marker, lm in names_left:
        out.append((marker, lm))
    for marker, lm in names_left:
        if marker.startswith("L") and lm.startswith("left_"):
            out.append(("R" + marker[1:], "right_" + lm[5:]))
    return out + list(mid) + list(right_only)


PIG_LEFT = [
    ("LFHD", "left_front_head"), ("LBHD", "left_back_head"), ("LSHO", "left_acromion"),
    ("LUPA", "left_upper_arm"), ("LELB", "left_lateral_elbow"), ("LFRM", "left_forearm"),
    ("LWRA", "left_wrist_radial"), ("LWRB", "left_wrist_ulnar"), ("LFIN", "left_finger"),
    ("LASI", "left_asis"), ("LPSI", "left_psis"), ("LTHI", "left_thigh"),
    ("LKNE", "left_lateral_knee"), ("LTIB", "left_shin"), ("LANK", "left_lateral_ankle"),
    ("LHEE", "left_heel"), ("LTOE", "left_toe"),
]
PIG_MID = [("C7", "c7"), ("T10", "t10"), ("CLAV", "clavicle"), ("STRN", "sternum"),
           ("RBAK", "right_scapula")]
PIG_EXTRA = [("LMT5", "left_mt5"), ("RMT5", "right_mt5")]

MOSH_LEFT = [
    ("LANK", "left_lateral_ankle"), ("LBHD", "left_back_head"), ("LBSH", "left_shoulder_back"),
    ("LBWT", "left_psis"), ("LELB", "left_lateral_elbow"), ("LELBIN", "left_medial_elbow"),
    ("LFHD", "left_front_head"), ("LFIN", "left_finger"), ("LFRM", "left_forearm"),
    ("LFSH", "left_shoulder_front"), ("LFWT", "left_asis"), ("LHEE", "left_heel"),
    ("LIWR", "left_wrist_radial"), ("LKNE", "left_lateral_knee"), ("LKNI", "left_medial_knee"),
    ("LMT1", "left_mt1"), ("LMT5", "left_mt5"), ("LOWR", "left_wrist_ulnar"),
    ("LSHN", "left_shin"), ("LTHI", "left_thigh"), ("LTHMB", "left_thumb"),
    ("LTOE", "left_toe"), ("LUPA", "left_upper_arm"),
]
MOSH_MID = [("ARIEL", "head_top"), ("C7", "c7"), ("CLAV", "clavicle"), ("MBWT", "sacrum"),
            ("MFWT", "front_waist"), ("STRN", "sternum"), ("T10", "t10")]

# The Qualisys Sports marker set (41), with the spelling of QTM's marker names.
QTM_MID = [("HeadFront", "head_front"), ("HeadL", "left_head_side"), ("HeadR", "right_head_side"),
           ("Chest", "chest"), ("SpineThoracic2", "t2"), ("SpineThoracic12", "t12"),
           ("WaistBack", "sacrum")]
QTM_LEFT = [
    ("LShoulderTop", "left_acromion"), ("WaistLFront", "left_asis"),
    ("WaistL", "left_iliac_crest"), ("LArm", "left_upper_arm"),
    ("LElbowOut", "left_lateral_elbow"), ("LElbowIn", "left_medial_elbow"),
    ("LWristIn", "left_wrist_radial"), ("LWristOut", "left_wrist_ulnar"),
    ("LHand2", "left_hand_index"), ("LThighFrontLow", "left_thigh_front_low"),
    ("LKneeOut", "left_lateral_knee"), ("LKneeIn", "left_medial_knee"),
    ("LShinFrontHigh", "left_shin_front_high"), ("LHeelBack", "left_heel"),
    ("LAnkleOut", "left_lateral_ankle"), ("LForefoot5", "left_mt5"), ("LForefoot2", "left_toe"),
]


def qualisys_right(marker):
    """The right-side name of a left Qualisys marker: the first side letter swapped."""
    k = 0 if marker.startswith("L") else marker.index("L")
    return marker[:k] + "R" + marker[k + 1:]


def layout(name, description, pairs):
    return {
        "name": name,
        "model": "",
        "description": description,
        "markers": [{"name": m, "landmark": lm, "offset": OFFSET} for m, lm in pairs],
    }


def main():
    root = pathlib.Path("body/assets")
    lms = []
    for name, (joint, p) in LANDMARKS.items():
        j = JOINTS[joint]
        at = [round(p[k] - j[k], 4) for k in range(3)]
        lms.append({"name": name, "joint": joint, "at": at})
    (root / "landmarks.json").write_text(json.dumps({"landmarks": lms}, indent=2) + "\n")
    out = root / "layouts"
    out.mkdir(exist_ok=True)
    pig = side(PIG_LEFT, PIG_MID) + PIG_EXTRA
    qtm = QTM_MID + [p for m, lm in QTM_LEFT
                     for p in ((m, lm), (qualisys_right(m), "right_" + lm[5:]))]
    sets = {
        "plug-in-gait": layout(
            "plug-in-gait",
            "Vicon Plug-in Gait full body with the current Nexus names: the 39 standard "
            "markers, then LMT5/RMT5 as extras",
            pig),
        "mosh-53": layout(
            "mosh-53",
            "the 53-marker set of MoSh++/SOMA SMPL-X captures (CMU-style names)",
            side(MOSH_LEFT, MOSH_MID)),
        "qualisys-sports": layout(
            "qualisys-sports",
            "the Qualisys Sports full-body marker set (41 markers, QTM's names)",
            qtm),
    }
    for name, l in sets.items():
        (out / f"{name}.json").write_text(json.dumps(l, indent=2) + "\n")
        print(name, len(l["markers"]))


main()
