#!/usr/bin/env python3
"""Writes the mAP reference fixtures under tests/fixtures/map/ with pycocotools.

Run by hand once (`pip install pycocotools numpy`, then `python3 tools/make_map_fixtures.py`);
CI never runs it, the Rust tests only read its output. Each fixture holds a ground-truth
set (COCO format), detections (COCO results format) and the reference figures:

- `coco`: COCOeval's stats[0] (mAP@[.5:.95]) and stats[1] (AP50), and per class the AP at
  IoU 0.5 with COCO's 101-point interpolation (-1 for a class without ground truth);
- `voc`: per class the AP at IoU 0.5 with all-point interpolation (the VOC 2010+ /
  MMDetection `eval_map` convention), computed from pycocotools' own matches (evalImgs), and
  their mean over classes with ground truth. Same matching, other interpolation: this is
  what aod's VOC-style AP must reproduce.
"""

import copy
import io
import json
import os
import contextlib

import numpy as np
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

OUT = os.path.join(os.path.dirname(__file__), "..", "tests", "fixtures", "map")
CATEGORIES = [{"id": 1, "name": "car"}, {"id": 2, "name": "van"}, {"id": 3, "name": "truck"}, {"id": 4, "name": "bus"}]
W, H = 160, 128


def image(i):
    return {"id": i, "file_name": f"{i}.png", "width": W, "height": H}


def clip_box(x, y, w, h):
    x0, y0 = max(0.0, x), max(0.0, y)
    x1, y1 = min(W, x + w), min(H, y + h)
    return [round(x0, 2), round(y0, 2), round(max(x1 - x0, 0.5), 2), round(max(y1 - y0, 0.5), 2)]


def random_case(rng, n_images, n_gt, classes, miss=0.2, fp=0.3, jitter=4.0):
    images, gts, dets = [], [], []
    for i in range(1, n_images + 1):
        images.append(image(i))
        for _ in range(rng.integers(0, n_gt + 1)):
            c = int(rng.choice(classes))
            w, h = rng.uniform(6, 40), rng.uniform(6, 40)
            box = clip_box(rng.uniform(0, W - w), rng.uniform(0, H - h), w, h)
            gts.append({"image_id": i, "category_id": c, "bbox": box})
            if rng.random() > miss:
                noisy = clip_box(*(np.array(box) + rng.normal(0, jitter, 4)))
                label = c if rng.random() > 0.1 else int(rng.choice(classes))
                dets.append({"image_id": i, "category_id": label, "bbox": noisy, "score": round(float(rng.uniform(0.3, 1.0)), 3)})
        for _ in range(rng.poisson(fp * n_gt)):
            w, h = rng.uniform(6, 40), rng.uniform(6, 40)
            box = clip_box(rng.uniform(0, W - w), rng.uniform(0, H - h), w, h)
            dets.append({"image_id": i, "category_id": int(rng.choice(classes)), "bbox": box, "score": round(float(rng.uniform(0.05, 0.7)), 3)})
    return images, gts, dets


def finish_gt(images, gts):
    anns = []
    for k, g in enumerate(gts, 1):
        a = dict(g)
        a["id"] = k
        a["area"] = round(a["bbox"][2] * a["bbox"][3], 4)
        a["iscrowd"] = 0
        anns.append(a)
    return {"images": images, "annotations": anns, "categories": CATEGORIES}


def evaluate(gt_json, dets):
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO()
        gt.dataset = copy.deepcopy(gt_json)
        gt.createIndex()
        if dets:
            dt = gt.loadRes(copy.deepcopy(dets))
        else:  # loadRes cannot take an empty list
            dt = COCO()
            dt.dataset = {"images": copy.deepcopy(gt_json["images"]), "categories": CATEGORIES, "annotations": []}
            dt.createIndex()
        ev = COCOeval(gt, dt, "bbox")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    p = ev.params
    a_all = p.areaRngLbl.index("all")
    m100 = p.maxDets.index(100)
    coco_per_class, voc_per_class = {}, {}
    for k, cat in enumerate(p.catIds):
        prec = ev.eval["precision"][0, :, k, a_all, m100]
        coco_per_class[str(cat)] = float(np.mean(prec[prec > -1])) if (prec > -1).any() else -1.0
        # All-point AP from pycocotools' matches at IoU 0.5 (same order as accumulate).
        n_img = len(p.imgIds)
        evals = [ev.evalImgs[k * len(p.areaRng) * n_img + a_all * n_img + i] for i in range(n_img)]
        evals = [e for e in evals if e is not None]
        if not evals:
            voc_per_class[str(cat)] = -1.0
            continue
        scores = np.concatenate([e["dtScores"][:100] for e in evals])
        order = np.argsort(-scores, kind="mergesort")
        matches = np.concatenate([e["dtMatches"][:, :100] for e in evals], axis=1)[0, order]
        ignore = np.concatenate([e["dtIgnore"][:, :100] for e in evals], axis=1)[0, order]
        npig = int(sum(np.count_nonzero(e["gtIgnore"] == 0) for e in evals))
        if npig == 0:
            voc_per_class[str(cat)] = -1.0
            continue
        tp = np.cumsum(np.logical_and(matches > 0, ~ignore.astype(bool)))
        fp = np.cumsum(np.logical_and(matches == 0, ~ignore.astype(bool)))
        rec = tp / npig
        prec = tp / np.maximum(tp + fp, np.finfo(np.float64).eps)
        mrec = np.concatenate([[0.0], rec, [1.0]])
        mpre = np.concatenate([[0.0], prec, [0.0]])
        for i in range(len(mpre) - 2, -1, -1):
            mpre[i] = max(mpre[i], mpre[i + 1])
        idx = np.where(mrec[1:] != mrec[:-1])[0]
        voc_per_class[str(cat)] = float(np.sum((mrec[idx + 1] - mrec[idx]) * mpre[idx + 1]))
    with_gt = [v for v in voc_per_class.values() if v >= 0]
    return {
        "coco": {"map": float(ev.stats[0]), "ap50": float(ev.stats[1]), "ap50_per_class": coco_per_class},
        "voc": {"map50": float(np.mean(with_gt)) if with_gt else -1.0, "ap50_per_class": voc_per_class},
    }


def write(name, description, gt_json, dets):
    ref = evaluate(gt_json, dets)
    doc = {"description": description, "gt": gt_json, "detections": dets, "reference": ref}
    os.makedirs(OUT, exist_ok=True)
    with open(os.path.join(OUT, f"{name}.json"), "w") as f:
        json.dump(doc, f, indent=1)
    print(f"{name}: coco map {ref['coco']['map']:.6f} ap50 {ref['coco']['ap50']:.6f} voc map50 {ref['voc']['map50']:.6f}")


def main():
    rng = np.random.default_rng(20261214)
    images, gts, dets = random_case(rng, 12, 6, [1, 2, 3, 4], jitter=1.5)
    write("random_set", "12 images, 4 classes, jittered detections with misses, label swaps and false positives", finish_gt(images, gts), dets)

    images, gts, _ = random_case(rng, 5, 5, [1, 2, 3, 4])
    write("empty_detections", "ground truth but not one detection", finish_gt(images, gts), [])

    images, gts, dets = random_case(rng, 6, 5, [1, 2, 3])
    dets += [{"image_id": 1 + i % 6, "category_id": 4, "bbox": [10.0 + i, 10.0, 20.0, 15.0], "score": 0.9} for i in range(5)]
    write("class_without_gt", "class 4 (bus) has detections and no ground truth: left out of the mean", finish_gt(images, gts), dets)

    # Ties: equal scores within an image and across images, true and false positives mixed.
    images = [image(i) for i in (1, 2, 3)]
    gts = [
        {"image_id": 1, "category_id": 1, "bbox": [10, 10, 30, 20]},
        {"image_id": 1, "category_id": 1, "bbox": [60, 40, 20, 20]},
        {"image_id": 2, "category_id": 1, "bbox": [5, 5, 40, 40]},
        {"image_id": 3, "category_id": 2, "bbox": [100, 60, 30, 30]},
    ]
    dets = [
        {"image_id": 1, "category_id": 1, "bbox": [90, 90, 20, 20], "score": 0.8},
        {"image_id": 1, "category_id": 1, "bbox": [11, 11, 30, 20], "score": 0.8},
        {"image_id": 2, "category_id": 1, "bbox": [120, 5, 20, 20], "score": 0.8},
        {"image_id": 2, "category_id": 1, "bbox": [6, 4, 40, 41], "score": 0.8},
        {"image_id": 3, "category_id": 1, "bbox": [100, 60, 30, 30], "score": 0.6},
        {"image_id": 1, "category_id": 1, "bbox": [61, 41, 20, 20], "score": 0.6},
        {"image_id": 3, "category_id": 2, "bbox": [101, 61, 30, 29], "score": 0.6},
        {"image_id": 3, "category_id": 2, "bbox": [10, 100, 20, 20], "score": 0.6},
    ]
    write("ties", "equal scores within and across images", finish_gt(images, gts), dets)

    # Crowded: a row of overlapping vehicles, detections shifted so a greedy match matters.
    images = [image(1), image(2)]
    gts, dets = [], []
    for i in range(8):
        gts.append({"image_id": 1, "category_id": 1, "bbox": [10 + 9 * i, 50, 14, 10]})
        dets.append({"image_id": 1, "category_id": 1, "bbox": [14 + 9 * i, 51, 14, 10], "score": round(0.95 - 0.05 * i, 3)})
        dets.append({"image_id": 1, "category_id": 1, "bbox": [8 + 9 * i, 49, 15, 11], "score": round(0.9 - 0.07 * i, 3)})
    for i in range(4):
        gts.append({"image_id": 2, "category_id": 3, "bbox": [20 + 12 * i, 30 + 3 * i, 30, 16]})
        dets.append({"image_id": 2, "category_id": 3, "bbox": [24 + 12 * i, 31 + 3 * i, 30, 16], "score": 0.7})
    dets.append({"image_id": 2, "category_id": 3, "bbox": [30, 33, 40, 20], "score": 0.99})
    write("crowded", "overlapping boxes where the greedy matching order decides", finish_gt(images, gts), dets)

    images, gts, dets = random_case(rng, 1, 7, [1, 2, 3, 4], jitter=3.0)
    write("single_image", "one image alone: an entry of the mAP matrix", finish_gt(images, gts), dets)

    # An image without ground truth among others: its detections are false positives.
    images, gts, dets = random_case(rng, 4, 4, [1, 2])
    images.append(image(99))
    dets += [{"image_id": 99, "category_id": 1, "bbox": [40, 40, 20, 20], "score": 0.95}, {"image_id": 99, "category_id": 2, "bbox": [70, 40, 20, 20], "score": 0.5}]
    write("image_without_gt", "one image has detections and no ground truth", finish_gt(images, gts), dets)


if __name__ == "__main__":
    main()
