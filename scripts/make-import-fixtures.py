#!/usr/bin/env python3
"""Writes miniature datasets in the exact layouts `lingo import` reads, good and bad, into OUT.

    python3 scripts/make-import-fixtures.py OUT

OUT/lingo-release/        a LINGO release: 2 sequences (60 and 72 frames) in scenes sceneA and
                          sceneB, the language dict, text_aug.pkl, Scene/ occupancy grids
OUT/lingo-release-bad/    the same with a malicious text_aug.pkl (os.system would create
                          OUT/PWNED if it ran) and a truncated Scene/sceneB.npy
OUT/lingo-release-shape/  the same with human_pose.npy of shape (N, 62)
OUT/amass/                walk_poses.npz (SMPL-H, 156, 60 fps, mocap_framerate) and
                          sub/jump_poses.npz (SMPL-X, 165, 30 fps, mocap_frame_rate)
OUT/amass-mixed/          those two plus truncated.npz (a cut npy member), no_trans.npz (no
                          `trans`) and bad_shape.npz (poses N x 100)
OUT/humanml3d/texts/      walk_poses.txt (two whole-motion lines, one span) and jump_poses.txt
OUT/humanml3d-bad/texts/  walk_poses.txt with a line of three fields
Only numpy and the standard library are used; the motion is analytic (see each writer).
"""
import io
import os
import pickle
import shutil
import sys
import zipfile

import numpy as np

WALK_FPS = 60.0
WALK_FRAMES = 121  # 2 s at 60 fps
# AMASS walk: Z up, the root yawed 90 degrees about z, the body moving along +y at 1 m/s
WALK_YAW = np.pi / 2


def walk_arrays():
    t = np.arange(WALK_FRAMES) / WALK_FPS
    poses = np.zeros((WALK_FRAMES, 156))
    poses[:, 2] = WALK_YAW  # root axis-angle about z
    poses[:, 3 * 18 + 1] = 0.3 * np.sin(2 * np.pi * t)  # left elbow swings (body joint 18)
    trans = np.stack([np.zeros_like(t), t * 1.0, np.full_like(t, 0.9)], axis=1)
    return poses, trans


def write_amass(root):
    os.makedirs(os.path.join(root, "sub"), exist_ok=True)
    poses, trans = walk_arrays()
    np.savez(os.path.join(root, "walk_poses.npz"), poses=poses, trans=trans,
             betas=np.zeros(16), gender=np.array("neutral"),
             mocap_framerate=np.array(WALK_FPS))
    n = 90
    jp = np.zeros((n, 165))
    jp[:, 0] = 0.1  # a small pitch of the root
    jt = np.stack([np.zeros(n), np.zeros(n), 0.9 + 0.2 * np.sin(np.linspace(0, np.pi, n))], 1)
    np.savez(os.path.join(root, "sub", "jump_poses.npz"), poses=jp, trans=jt,
             betas=np.zeros(10), gender=np.array("female"), mocap_frame_rate=np.array(30.0))


def write_amass_mixed(root, good):
    shutil.copytree(good, root, dirs_exist_ok=True)
    poses, trans = walk_arrays()
    # an npz whose poses member is cut short (stored, not deflated, so the cut is in the data)
    buf = io.BytesIO()
    np.save(buf, poses)
    raw = buf.getvalue()
    with zipfile.ZipFile(os.path.join(root, "truncated.npz"), "w", zipfile.ZIP_STORED) as z:
        z.writestr("poses.npy", raw[: len(raw) // 2])
        for k, v in {"trans": trans, "betas": np.zeros(16), "mocap_framerate": np.array(60.0)}.items():
            b = io.BytesIO()
            np.save(b, v)
            z.writestr(k + ".npy", b.getvalue())
    np.savez(os.path.join(root, "no_trans.npz"), poses=poses, betas=np.zeros(16),
             mocap_framerate=np.array(60.0))
    np.savez(os.path.join(root, "bad_shape.npz"), poses=np.zeros((10, 100)), trans=np.zeros((10, 3)),
             betas=np.zeros(16), mocap_framerate=np.array(60.0))


def write_texts(root, bad=False):
    d = os.path.join(root, "texts")
    os.makedirs(d, exist_ok=True)
    walk = [
        "a person walks forward.#a/DET person/NOUN walk/VERB forward/ADV#0.0#0.0",
        "someone strolls ahead.#someone/PRON stroll/VERB ahead/ADV#0.0#0.0",
        "the person takes a few steps.#the/DET person/NOUN take/VERB step/NOUN#0.0#1.6",
    ]
    if bad:
        walk.append("a line without its span#a/DET line/NOUN#0.0")
    with open(os.path.join(d, "walk_poses.txt"), "w") as f:
        f.write("\n".join(walk) + "\n")
    if not bad:
        with open(os.path.join(d, "jump_poses.txt"), "w") as f:
            f.write("a person jumps up.#a/DET person/NOUN jump/VERB up/ADV#0.0#0.0\n")


SEQS = [(0, 60, "sceneA"), (60, 132, "sceneB")]
N = 132


def release_joints():
    """28 joints a frame: the pelvis walks along +x at 0.5 m/s, the others at fixed offsets."""
    t = np.arange(N) / 30.0
    pelvis = np.stack([-1.0 + 0.5 * t, np.full(N, 0.9), np.zeros(N)], 1)
    offsets = np.array([[0.02 * (j % 5) - 0.04, 0.05 * j - 0.6, 0.01 * (j % 3)] for j in range(28)])
    offsets[0] = 0.0
    return pelvis[:, None, :] + offsets[None, :, :], pelvis


def segment_dict():
    seg = {k: [] for k in ["start_idx", "end_idx", "text", "end_range", "need_scene",
                           "need_pelvis_dir", "pi", "need_pi", "left_hand_inter_frame",
                           "right_hand_inter_frame"]}

    def add(s, text, end_range=-1, scene=False, pelvis=False, left=-1, right=-1):
        for k, v in [("start_idx", s), ("end_idx", s + 48), ("text", [text]),
                     ("end_range", end_range if end_range >= 0 else s + 47),
                     ("need_scene", scene), ("need_pelvis_dir", pelvis), ("pi", 0),
                     ("need_pi", False), ("left_hand_inter_frame", left),
                     ("right_hand_inter_frame", right)]:
            seg[k].append(v)

    for s in (0, 6, 12):  # overlapping windows of one walk: merged into clip 0..60
        add(s, "walk forward", pelvis=True)
    add(60, "pick up the cup", scene=True, left=100)
    add(72, "pick up the cup", scene=True, left=100)  # merged with the previous: 60..120
    add(84, "sit down on the chair", scene=True, pelvis=True, end_range=125)
    return seg


def write_release(root):
    os.makedirs(os.path.join(root, "Scene"), exist_ok=True)
    os.makedirs(os.path.join(root, "language_motion_dict"), exist_ok=True)
    joints, pelvis = release_joints()
    pose = np.zeros((N, 63))
    pose[:, 3 * 17 + 2] = 0.2  # left elbow (body joint 18 -> index 17 of the 21)
    orient = np.zeros((N, 3))
    orient[:, 1] = 0.5
    np.save(os.path.join(root, "human_pose.npy"), pose.astype(np.float32))
    np.save(os.path.join(root, "human_orient.npy"), orient.astype(np.float32))
    np.save(os.path.join(root, "transl_aligned.npy"), (pelvis - [0.0, 0.3, 0.0]).astype(np.float32))
    np.save(os.path.join(root, "human_joints_aligned.npy"), joints.astype(np.float32))
    np.save(os.path.join(root, "start_idx.npy"), np.array([s for s, _, _ in SEQS], dtype=np.int64))
    np.save(os.path.join(root, "end_idx.npy"), np.array([e for _, e, _ in SEQS], dtype=np.int64))
    left = np.full(N, -1, dtype=np.int64)
    left[100:120] = 100
    np.save(os.path.join(root, "left_hand_inter_frame.npy"), left)
    np.save(os.path.join(root, "right_hand_inter_frame.npy"), np.full(N, -1, dtype=np.int64))
    names = [name for s, e, name in SEQS for _ in range(s, e)]
    with open(os.path.join(root, "scene_name.pkl"), "wb") as f:
        pickle.dump(names, f)
    with open(os.path.join(root, "text_aug.pkl"), "wb") as f:
        pickle.dump({"walk forward": ["move ahead", "go forward"]}, f)
    with open(os.path.join(root, "language_motion_dict",
                           "language_motion_dict__inter_and_loco__16.pkl"), "wb") as f:
        pickle.dump(segment_dict(), f)
    for name, (x0, x1) in [("sceneA", (200, 220)), ("sceneB", (100, 150))]:
        g = np.zeros((300, 100, 400), dtype=bool)
        g[x0:x1, 0:40, 180:220] = True  # a box: x cells -> -3 + 0.02 i m, y 0..0.8 m
        np.save(os.path.join(root, "Scene", name + ".npy"), g)


class Evil:
    """Pickles as a call of os.system: a safe reader must refuse it without running it."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, ("touch " + self.marker,))


def copy_release(src, dst):
    """A copy whose big files are hard links (the variants change only small files)."""
    shutil.copytree(src, dst, copy_function=os.link, dirs_exist_ok=True)


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    write_amass(os.path.join(out, "amass"))
    write_amass_mixed(os.path.join(out, "amass-mixed"), os.path.join(out, "amass"))
    write_texts(os.path.join(out, "humanml3d"))
    write_texts(os.path.join(out, "humanml3d-bad"), bad=True)
    rel = os.path.join(out, "lingo-release")
    write_release(rel)
    bad = os.path.join(out, "lingo-release-bad")
    copy_release(rel, bad)
    os.remove(os.path.join(bad, "text_aug.pkl"))
    with open(os.path.join(bad, "text_aug.pkl"), "wb") as f:
        pickle.dump(Evil(os.path.join(out, "PWNED")), f, protocol=2)
    scene_b = os.path.join(bad, "Scene", "sceneB.npy")
    data = open(scene_b, "rb").read()
    os.remove(scene_b)
    with open(scene_b, "wb") as f:
        f.write(data[: len(data) // 3])
    shape = os.path.join(out, "lingo-release-shape")
    copy_release(rel, shape)
    os.remove(os.path.join(shape, "human_pose.npy"))
    np.save(os.path.join(shape, "human_pose.npy"), np.zeros((N, 62), dtype=np.float32))


if __name__ == "__main__":
    main()
