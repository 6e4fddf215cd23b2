#!/usr/bin/env python3
"""Measures the face mesh (468 points) and both irises of a face photo with the repo's ONNX models.

Runs, with onnxruntime on CPU and the input conventions of models/*.toml:
  1. BlazeFace short range (models/blazeface_short_128.onnx; full range 192 as fallback) on the
     letterboxed photo: the face box and its eye keypoints;
  2. the face mesh (models/face_mesh_192.onnx) on the detection ROI (box centre, side 1.5 x the
     long side, rotated so the eye keypoints are level), then again on the ROI MediaPipe's
     tracking takes from the previous mesh (landmark bounding box centre, side 1.5 x its long
     side, rotated so landmarks 33 -> 263 are level), until no landmark moves 0.5 px (at most 5
     passes); the last pass is the result;
  3. the iris model (models/iris_64.onnx) on each eye: ROI centred between the mesh eye corners
     (33/133 and 362/263), side 2.3 x the long side of their box, rotated so they are level; the
     362/263 eye is mirrored before the model and its x mirrored back.
Cross-checks: the mean of the 4 iris boundary points, OpenCV's Haar eye cascade (box centres), and
the face mesh's own eye (mean of the 16 eyelid contour points).

Coordinates are photo pixels with pixel centres at integer coordinates (pixel (0, 0) spans
[-0.5, 0.5]); the models work with corner-based normalised coordinates, converted by -0.5.

    python scripts/measure_photo_landmarks.py tests/data/NAME.jpg [--toml] [--json-out PATH]

writes tests/data/NAME.mesh.json (and, with --toml, tests/data/NAME.toml) next to the photo and
prints a one-line summary as JSON.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import pathlib
import re
import sys

import cv2
import numpy as np
import onnxruntime as ort

ROOT = pathlib.Path(__file__).resolve().parent.parent
MODELS = ROOT / "models"

SSD = {
    "short": dict(file="blazeface_short_128.onnx", size=128, num_layers=4, strides=[8, 16, 16, 16],
                  interp=1.0, min_score=0.5, outputs=("regressors", "classificators")),
    "full": dict(file="blazeface_full_192.onnx", size=192, num_layers=1, strides=[4],
                 interp=0.0, min_score=0.6, outputs=("reshaped_regressor_face_4", "reshaped_classifier_face_4")),
}
# MediaPipe eyelid contours (face_mesh connections FACEMESH_LEFT_EYE / FACEMESH_RIGHT_EYE), 16 points each
EYE_A_CONTOUR = [33, 7, 163, 144, 145, 153, 154, 155, 133, 173, 157, 158, 159, 160, 161, 246]
EYE_B_CONTOUR = [263, 249, 390, 373, 374, 380, 381, 382, 362, 398, 384, 385, 386, 387, 388, 466]

_sessions: dict = {}


def session(name: str) -> ort.InferenceSession:
    if name not in _sessions:
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        _sessions[name] = ort.InferenceSession(str(MODELS / name), opts, providers=["CPUExecutionProvider"])
    return _sessions[name]


def sha256(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ---------------------------------------------------------------- detection
def anchors(size: int, num_layers: int, strides: list, interp: float, **_) -> np.ndarray:
    out = []
    layer = 0
    while layer < num_layers:
        last, per_cell = layer, 0
        while last < num_layers and strides[last] == strides[layer]:
            per_cell += 1 + (1 if interp > 0 else 0)
            last += 1
        fm = int(math.ceil(size / strides[layer]))
        for y in range(fm):
            for x in range(fm):
                out.extend([((x + 0.5) / fm, (y + 0.5) / fm)] * per_cell)
        layer = last
    return np.asarray(out, np.float64)


def detect(rgb: np.ndarray, variant: str) -> dict | None:
    o = SSD[variant]
    size = o["size"]
    h, w = rgb.shape[:2]
    s = size / max(w, h)
    nw, nh = int(round(w * s)), int(round(h * s))
    px, py = (size - nw) // 2, (size - nh) // 2
    lb = np.zeros((size, size, 3), np.uint8)
    lb[py:py + nh, px:px + nw] = cv2.resize(rgb, (nw, nh), interpolation=cv2.INTER_AREA)
    x = (lb.astype(np.float32) / 127.5 - 1.0).transpose(2, 0, 1)[None]
    sess = session(o["file"])
    reg, cls = sess.run(list(o["outputs"]), {sess.get_inputs()[0].name: x})
    reg = reg.reshape(-1, 16).astype(np.float64)
    score = 1 / (1 + np.exp(-np.clip(cls.reshape(-1).astype(np.float64), -100, 100)))
    anc = anchors(**o)
    best = int(np.argmax(score))
    if score[best] < o["min_score"]:
        return None
    # weighted NMS around the best anchor (IoU > 0.3), as MediaPipe's weighted suppression
    def box(i):
        cx, cy = reg[i, 0] / size + anc[i, 0], reg[i, 1] / size + anc[i, 1]
        bw, bh = reg[i, 2] / size, reg[i, 3] / size
        return np.array([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2])
    b0 = box(best)
    group, weights = [], []
    for i in np.where(score >= o["min_score"])[0]:
        b = box(i)
        iw = max(0.0, min(b0[2], b[2]) - max(b0[0], b[0]))
        ih = max(0.0, min(b0[3], b[3]) - max(b0[1], b[1]))
        inter = iw * ih
        union = (b0[2] - b0[0]) * (b0[3] - b0[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
        if inter / union > 0.3:
            kp = reg[i, 4:].reshape(6, 2) / size + anc[i]
            group.append(np.concatenate([b, kp.reshape(-1)]))
            weights.append(score[i])
    g = (np.asarray(group) * np.asarray(weights)[:, None]).sum(0) / sum(weights)
    # letterboxed-normalised -> photo corner-based pixels
    pts = g.reshape(-1, 2) * size
    pts = (pts - [px, py]) / s
    return {"variant": variant, "score": float(score[best]), "box": pts[:2].reshape(-1), "keypoints": pts[2:]}


# ---------------------------------------------------------------- rotated square crops
def roi_affine(cx: float, cy: float, side: float, angle: float, n: int) -> np.ndarray:
    """2x3 map from crop pixel centres (centre-based) to photo pixel centres (centre-based).
    ROI centre (cx, cy) and side are corner-based photo pixels; angle (radians, y down) is the
    direction of the crop's x axis in the photo."""
    c, s = math.cos(angle), math.sin(angle)
    lin = (side / n) * np.array([[c, -s], [s, c]])
    off = np.array([cx, cy]) - 0.5 + lin @ np.array([0.5 - n / 2, 0.5 - n / 2])
    return np.hstack([lin, off[:, None]])


def crop(rgb: np.ndarray, roi, n: int, flip: bool = False) -> np.ndarray:
    a = roi_affine(*roi, n)
    out = cv2.warpAffine(rgb, a, (n, n), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return out[:, ::-1] if flip else out


def to_photo(pts: np.ndarray, roi, n: int, flip: bool = False) -> np.ndarray:
    """Model output (x, y[, z]) in crop pixels 0..n (corner-based) -> photo pixels (centre-based);
    z scaled by the same factor as x."""
    pts = np.asarray(pts, np.float64).copy()
    if flip:
        pts[:, 0] = n - pts[:, 0]
    cx, cy, side, angle = roi
    c, s = math.cos(angle), math.sin(angle)
    u = pts[:, 0] / n - 0.5
    v = pts[:, 1] / n - 0.5
    x = cx + side * (c * u - s * v) - 0.5
    y = cy + side * (s * u + c * v) - 0.5
    out = [x, y]
    if pts.shape[1] > 2:
        out.append(pts[:, 2] / n * side)
    return np.stack(out, 1)


# ---------------------------------------------------------------- mesh and iris
MESH_PASSES = 5  # detection ROI, then ROIs from the previous mesh until it moves < 0.5 px


def run_mesh(rgb: np.ndarray, roi) -> tuple[np.ndarray, float, float]:
    x = (crop(rgb, roi, 192).astype(np.float32) / 255.0).transpose(2, 0, 1)[None]
    sess = session("face_mesh_192.onnx")
    lm, flag = sess.run(["conv2d_20", "conv2d_30"], {"input_1": x})
    logit = float(flag.reshape(-1)[0])
    return to_photo(lm.reshape(468, 3), roi, 192), 1 / (1 + math.exp(-logit)), logit


def roi_from_detection(det: dict) -> tuple:
    x0, y0, x1, y1 = det["box"]
    (ax, ay), (bx, by) = det["keypoints"][0], det["keypoints"][1]
    return ((x0 + x1) / 2, (y0 + y1) / 2, 1.5 * max(x1 - x0, y1 - y0), math.atan2(by - ay, bx - ax))


def roi_from_mesh(mesh: np.ndarray) -> tuple:
    p = mesh[:, :2] + 0.5  # corner-based
    (ax, ay), (bx, by) = p[33], p[263]
    x0, y0 = p.min(0)
    x1, y1 = p.max(0)
    return ((x0 + x1) / 2, (y0 + y1) / 2, 1.5 * max(x1 - x0, y1 - y0), math.atan2(by - ay, bx - ax))


def run_iris(rgb: np.ndarray, mesh: np.ndarray, corners: tuple, flip: bool,
             shift=(0.0, 0.0), scale: float = 1.0) -> dict:
    pa, pb = mesh[corners[0], :2] + 0.5, mesh[corners[1], :2] + 0.5
    side = 2.3 * float(np.max(np.abs(pb - pa))) * scale
    c = (pa + pb) / 2 + np.asarray(shift) * side
    roi = (float(c[0]), float(c[1]), side, math.atan2(pb[1] - pa[1], pb[0] - pa[0]))
    x = (np.ascontiguousarray(crop(rgb, roi, 64, flip)).astype(np.float32) / 255.0).transpose(2, 0, 1)[None]
    sess = session("iris_64.onnx")
    eye, iris = sess.run(["output_eyes_contours_and_brows", "output_iris"], {"input_1": x})
    iris_px = to_photo(iris.reshape(5, 3), roi, 64, flip)
    eye_px = to_photo(eye.reshape(71, 3), roi, 64, flip)
    return {"roi": roi, "iris": iris_px, "eye": eye_px}


def haar_eyes(bgr: np.ndarray, face_box, expect: list) -> list:
    """Haar eye cascade inside the face box; for each expected iris centre, the centre of the
    nearest detection (None if none within 0.6 x the eye distance)."""
    grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    x0, y0, x1, y1 = [int(round(v)) for v in face_box]
    x0, y0 = max(x0, 0), max(y0, 0)
    sub = grey[y0:y1, x0:x1]
    casc = cv2.CascadeClassifier(cv2.data.haarcascades + "haarcascade_eye.xml")
    boxes = casc.detectMultiScale(sub, scaleFactor=1.05, minNeighbors=3, minSize=(max(8, sub.shape[1] // 12),) * 2)
    centres = [(x0 + bx + (bw - 1) / 2, y0 + by + (bh - 1) / 2) for bx, by, bw, bh in boxes]
    d = float(np.hypot(*(np.asarray(expect[1]) - expect[0])))
    out = []
    for e in expect:
        best = min(centres, key=lambda c: np.hypot(c[0] - e[0], c[1] - e[1]), default=None)
        out.append(best if best is not None and np.hypot(best[0] - e[0], best[1] - e[1]) < 0.6 * d else None)
    return out


def r(v, nd=2):
    return [round(float(x), nd) for x in v]


def measure(photo: pathlib.Path) -> dict:
    bgr = cv2.imread(str(photo), cv2.IMREAD_COLOR)
    if bgr is None:
        sys.exit(f"cannot read {photo}")
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    det = detect(rgb, "short") or detect(rgb, "full")
    if det is None:
        sys.exit(f"{photo}: no face detected")
    mesh, presence, logit = run_mesh(rgb, roi_from_detection(det))
    pres1 = presence
    for _ in range(MESH_PASSES - 1):
        roi2 = roi_from_mesh(mesh)
        prev = mesh
        mesh, presence, logit = run_mesh(rgb, roi2)
        shift = float(np.abs(mesh[:, :2] - prev[:, :2]).max())
        if shift < 0.5:
            break
    eye_a = run_iris(rgb, mesh, (33, 133), flip=False)   # the eye on the image's left
    eye_b = run_iris(rgb, mesh, (362, 263), flip=True)   # the eye on the image's right
    centres = [eye_a["iris"][0, :2], eye_b["iris"][0, :2]]
    ring = [eye_a["iris"][1:, :2].mean(0), eye_b["iris"][1:, :2].mean(0)]
    lids = [mesh[EYE_A_CONTOUR, :2].mean(0), mesh[EYE_B_CONTOUR, :2].mean(0)]
    haar = haar_eyes(bgr, (det["box"] - 0.5).tolist(), centres)
    # stability: the iris model re-run on ROIs shifted by 5 % of their side and scaled by 0.9 / 1.1
    jitter = [0.0, 0.0]
    for k, (corners, flip) in enumerate((((33, 133), False), ((362, 263), True))):
        for sh, sc in (((0.05, 0), 1), ((-0.05, 0), 1), ((0, 0.05), 1), ((0, -0.05), 1), ((0, 0), 0.9), ((0, 0), 1.1)):
            c = run_iris(rgb, mesh, corners, flip, sh, sc)["iris"][0, :2]
            jitter[k] = max(jitter[k], float(np.hypot(*(c - centres[k]))))
    radius = [float(np.mean(np.hypot(*(e["iris"][1:, :2] - e["iris"][0, :2]).T))) for e in (eye_a, eye_b)]
    dist = lambda a, b: None if b is None else round(float(np.hypot(a[0] - b[0], a[1] - b[1])), 2)
    return {
        "photo": photo.name,
        "photo_sha256": sha256(photo),
        "photo_size": [int(bgr.shape[1]), int(bgr.shape[0])],
        "detection": {"model": SSD[det["variant"]]["file"], "score": round(det["score"], 4),
                      "box_x0y0x1y1": r(det["box"] - 0.5), "keypoints": [r(k - 0.5) for k in det["keypoints"]]},
        "mesh_presence": round(presence, 4),
        "mesh_presence_first_pass": round(pres1, 4),
        "mesh_roi_cx_cy_side_angle_deg": r([roi2[0] - 0.5, roi2[1] - 0.5, roi2[2], math.degrees(roi2[3])]),
        "mesh_presence_logit": round(logit, 2),
        "mesh_last_pass_shift_px": round(shift, 2),
        "mesh": mesh,
        "eye_a": eye_a, "eye_b": eye_b,
        "iris_centres": centres,
        "iris_radius_px": radius,
        "outer_eye_corner_distance_px": round(float(np.hypot(*(mesh[263, :2] - mesh[33, :2]))), 1),
        "check": {
            "ring_mean_minus_centre_px": [dist(c, m) for c, m in zip(centres, ring)],
            "roi_jitter_max_shift_px": r(jitter),
            "haar_box_centre_minus_iris_px": [dist(c, h) for c, h in zip(centres, haar)],
            "haar_box_centres": [None if h is None else r(h) for h in haar],
            "mesh_eyelid_mean_minus_iris_px": [dist(c, m) for c, m in zip(centres, lids)],
        },
    }


MESH_NOTE = ("Photo pixels, pixel centres at integer coordinates (pixel (0, 0) spans [-0.5, 0.5]); x right, "
             "y down. mesh: MediaPipe face mesh 468 landmarks (models/face_mesh_192.onnx, canonical MediaPipe "
             "indices) as [x, y, z]; z is the model's relative depth scaled by the same factor as x (photo "
             "pixels), smaller = nearer the camera, origin arbitrary (roughly the face's mid-depth), not metric. "
             "iris: MediaPipe iris model (models/iris_64.onnx) 5 landmarks [centre, then 4 boundary points], "
             "[x, y, z] with z relative to the eye ROI; eye_contour_71: the same model's 71 eyelid/brow points. "
             "image_left = the eye on the image's left (the subject's right eye, mesh 33/133), image_right = "
             "mesh 362/263.")


def write(photo: pathlib.Path, m: dict, toml: bool, json_out: pathlib.Path | None) -> None:
    j = {
        "note": MESH_NOTE,
        "photo": m["photo"],
        "photo_sha256": m["photo_sha256"],
        "photo_size": m["photo_size"],
        "script": "scripts/measure_photo_landmarks.py",
        "models": {k: sha256(MODELS / k) for k in ("blazeface_short_128.onnx", "face_mesh_192.onnx", "iris_64.onnx")},
        "onnxruntime": ort.__version__,
        "detection": m["detection"],
        "mesh_presence": m["mesh_presence"],
        "mesh_presence_logit": m["mesh_presence_logit"],
        "mesh_roi_cx_cy_side_angle_deg": m["mesh_roi_cx_cy_side_angle_deg"],
        "mesh": [r(p) for p in m["mesh"]],
        "iris": {
            "image_left": {"centre": r(m["iris_centres"][0]), "contour": [r(p) for p in m["eye_a"]["iris"]],
                           "eye_contour_71": [r(p) for p in m["eye_a"]["eye"]]},
            "image_right": {"centre": r(m["iris_centres"][1]), "contour": [r(p) for p in m["eye_b"]["iris"]],
                            "eye_contour_71": [r(p) for p in m["eye_b"]["eye"]]},
        },
        "iris_radius_px": r(m["iris_radius_px"]),
        "outer_eye_corner_distance_px": m["outer_eye_corner_distance_px"],
        "check": m["check"],
    }
    out = json_out or photo.with_suffix(".mesh.json")
    text = json.dumps(j, indent=1)
    # one landmark (innermost list of numbers) per line keeps the file short and diffs readable
    text = re.sub(r"\[\s*([-0-9.eE]+(?:,\s*[-0-9.eE]+)*)\s*\]",
                  lambda mt: "[" + ", ".join(v.strip() for v in mt.group(1).split(",")) + "]", text)
    out.write_text(text + "\n")
    if toml:
        a, b = m["iris_centres"]
        c = m["check"]
        photo.with_suffix(".toml").write_text(
            f"# Iris centres in {photo.name} (pixels, pixel centres at integer coordinates), measured by the\n"
            f"# MediaPipe face mesh + iris models (models/face_mesh_192.onnx, models/iris_64.onnx) with\n"
            f"# scripts/measure_photo_landmarks.py; cross-checks: mean of the 4 iris boundary points\n"
            f"# {c['ring_mean_minus_centre_px']} px away, iris re-run on ROIs moved 5 % / scaled 10 %: centres within\n"
            f"# {c['roi_jitter_max_shift_px']} px, OpenCV Haar eye box centres {c['haar_box_centre_minus_iris_px']} px away.\n"
            f"photo = \"{photo.name}\"\n"
            f"image_left_eye_px = [{a[0]:.1f}, {a[1]:.1f}]   # the eye on the image's left (the subject's right eye)\n"
            f"image_right_eye_px = [{b[0]:.1f}, {b[1]:.1f}]\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("photos", nargs="+", type=pathlib.Path)
    ap.add_argument("--toml", action="store_true", help="also write NAME.toml with the iris centres")
    ap.add_argument("--json-out", type=pathlib.Path, help="mesh JSON path (one photo only)")
    ap.add_argument("--no-write", action="store_true", help="only print the summary")
    args = ap.parse_args()
    for photo in args.photos:
        m = measure(photo)
        if not args.no_write:
            write(photo, m, args.toml, args.json_out)
        summary = {"photo": m["photo"], "size": m["photo_size"], "det": m["detection"]["score"],
                   "presence": m["mesh_presence"], "left": r(m["iris_centres"][0]), "right": r(m["iris_centres"][1]),
                   "outer_corners_px": m["outer_eye_corner_distance_px"], "iris_r": r(m["iris_radius_px"]),
                   "logit": m["mesh_presence_logit"], "last_pass_shift": m["mesh_last_pass_shift_px"], **m["check"]}
        print(json.dumps(summary))


if __name__ == "__main__":
    main()
