"""Finding the corrosion in vessels no training saw: the default mission flown in the
held-out vessels (seeds 1000–1009, reserved by ``sim dataset``), the detector run on every
fifth frame, its detections fused into defects, scored against the patches.

Issue 22's rules: a patch is *in view* when, from the true camera pose, it is unoccluded
(≥ half of its in-frame pixels visible, MuJoCo's segmentation) with a box side ≥ 24 px
within 2.5 m, in ≥ 3 of the detector's frames; a defect *matches* a patch within 0.15 m.
Per mission: the share of patches in view found, class agreement of the matched ones,
false defects (defects matching no patch; one on a patch the rules do not count as in view
is neither found nor false, and counted apart — until session 45 it counted as false; and
how many of the false were confirmed, seen in ≥ 3 frames, ``CONFIRM_FRAMES``),
mean position error, size error (the defect's width against the patch's extent along the
same axis, as a share of it), and detection mAP@0.5 on the detector's frames against the
visible-pixel boxes (``map50``); beside it, as COCO and KITTI score a detector,
``map50_labelled``, where the boxes the training views leave unlabelled (under
``DatasetConfig.min_visible`` visible or ``min_side`` px a side) are ignore regions (crowd:
neither missed nor wrong when boxed), and that by COCO's areas (small under 32² px,
medium to 96², large). Gates: found ≥ 90 %, class ≥ 80 %, false ≤ 1 a
mission, position ≤ 5 cm, size ≤ 25 %, mAP@0.5 ≥ 0.6 (``map50``).

Its anchor is the same run with the checkpoint ``--baseline`` (by default the one shipped
before the simulator's dataset: ``amcd_synth.pt``), so each number is printed beside it.
``--classifier CKPT`` names each of the model's boxes by the crop classifier
(:mod:`aeroinspect.detect.classify`) on the full-resolution frame, its score the
detector's times the classifier's probability (the anchor keeps the detector's classes:
``--baseline`` the same checkpoint compares the two; ``--baseline-classifier`` names the
anchor's boxes too, to compare two detector-and-classifier pairs).

    python benchmarks/find_corrosion.py --model src/aeroinspect/detect/weights/amcd_vessel.pt
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table
from torchvision.ops import box_iou

from aeroinspect.detect.classify import load_classifier, reclassify
from aeroinspect.detect.evaluate import Evaluator
from aeroinspect.detect.localise import Detection, merge, place
from aeroinspect.detect.predict import detect
from aeroinspect.detect.train import load_model
from aeroinspect.enhance import enhance
from aeroinspect.features import FRONTENDS
from aeroinspect.sim.dataset import HELD_OUT, DatasetConfig, label_view
from aeroinspect.sim.loop import FlightConfig, fly
from aeroinspect.sim.mission import load_mission
from aeroinspect.sim.scene import Simulation
from aeroinspect.sim.vehicle import StereoRig
from aeroinspect.sim.world import PLATES, VesselConfig

WEIGHTS = Path(__file__).resolve().parents[1] / "src/aeroinspect/detect/weights"
GATES = {"found_share": (">=", 0.9), "class_agreement": (">=", 0.8),
         "false_defects": ("<=", 1.0), "position_error_m": ("<=", 0.05),
         "size_error": ("<=", 0.25), "map50": (">=", 0.6)}  # fmt: skip


def fly_and_detect(seed: int, models: dict, light: float, every: int = 5,
                   classifiers: dict | None = None, plates: str = PLATES[0]) -> dict:  # fmt: skip
    """One mission in vessel ``seed``: per model its detections (named by its crop
    classifier in ``classifiers``, when it has one), and the frames' poses."""
    classifiers = classifiers or {}
    import cv2

    config = FlightConfig(vessel=VesselConfig(seed=seed, plates=plates), light=light)
    enhancer = FRONTENDS[config.frontend].enhancer
    frames: list[dict] = []
    found = {name: [] for name in models}

    def on_frame(record, images) -> None:
        if record.index % every or images.stereo is None:
            return
        bgr = enhance(cv2.cvtColor(images.rgb, cv2.COLOR_RGB2BGR), enhancer)
        frames.append({"index": record.index, "time": record.time,
                       "true_cam": record.true_cam, "vo_cam": record.vo_cam})  # fmt: skip
        for name, model in models.items():
            det = detect(model, bgr, conf=0.01)
            detector_score = det[:, 4].copy()  # its threshold is the detector's
            if name in classifiers:
                det, detector_score = reclassify(classifiers[name], bgr, det)
            found[name].append((record, images.stereo, det, detector_score))

    result = fly(load_mission("default"), config, on_frame)
    return {"result": result, "frames": frames, "found": found}


def truth_per_frame(
    seed: int, light: float, frames: list[dict], plates: str = PLATES[0]
) -> tuple[list[list], list]:
    """The patches each detector frame sees from its true pose (visible-pixel labels of
    every patch with a pixel in sight, with its distance)."""
    out = []
    with Simulation(VesselConfig(seed=seed, light=light, plates=plates)) as sim:
        T_cam_body = np.linalg.inv(sim.world.rig.T_body_cam())
        patches = sim.world.patches
        for f in frames:
            sim.set_pose(f["true_cam"] @ T_cam_body)
            labels = label_view(sim, min_visible=0.0, min_side=0.0)  # every patch in sight
            cam = f["true_cam"][:3, 3]
            out.append([(lb, float(np.linalg.norm(patches[lb.index].centre - cam)))
                        for lb in labels])  # fmt: skip
    return out, patches


def score(seed, flown, truth, patches, name, model, conf: float) -> dict:
    names = tuple(model.config.names)
    ev, ev_labelled = Evaluator(names), Evaluator(names)
    rules = DatasetConfig()  # what the training views label: the rest is a crowd region
    dets: list[Detection] = []
    counts: dict[int, int] = {}
    boxed: dict[int, int] = {}  # frames in which a confident box covers the patch (IoU ≥ 0.5)
    rig = StereoRig()
    for (record, stereo, det, detector_score), labels in zip(flown["found"][name], truth,
                                                              strict=True):  # fmt: skip
        preds = [torch.from_numpy(det).float()]
        sides = [min(lb.box[2] - lb.box[0], lb.box[3] - lb.box[1]) for lb, _ in labels]
        gt = [(names.index(lb.kind), *lb.box) for lb, _ in labels]
        every = torch.tensor(gt, dtype=torch.float32).reshape(-1, 5)
        seen = torch.tensor([lb.visible >= 0.5 for lb, _ in labels], dtype=torch.bool)
        ev.update(preds, [every[seen]])
        ignore = [lb.visible < rules.min_visible or side < rules.min_side
                  for (lb, _), side in zip(labels, sides, strict=True)]  # fmt: skip
        ev_labelled.update(preds, [every], [torch.tensor(ignore, dtype=torch.bool)])
        confident = det[detector_score >= conf]
        iou = box_iou(every[:, 1:5], torch.from_numpy(confident[:, :4]).float())
        covered = (iou >= 0.5).any(dim=1)
        for (lb, dist), side, hit in zip(labels, sides, covered.tolist(), strict=True):
            if lb.visible >= 0.5 and side >= 24 and dist <= 2.5:
                counts[lb.index] = counts.get(lb.index, 0) + 1
                boxed[lb.index] = boxed.get(lb.index, 0) + int(hit)
        for x1, y1, x2, y2, s, cls in confident:
            box = (float(x1), float(y1), float(x2), float(y2))
            at = place(box, stereo, rig.K, record.vo_cam, rig.baseline)
            if at is not None:
                kind, t = names[int(cls)], record.time
                dets.append(Detection(record.index, t, kind, float(s), box, at.position,
                                      at.width_m, at.covariance, at.height_m))  # fmt: skip
    in_view = sorted(i for i, n in counts.items() if n >= 3)
    labelled = ev_labelled.result()
    defects = merge(dets)
    used, found, errors, sizes, agree = set(), set(), [], [], 0
    for i in in_view:
        p = patches[i]
        near = [(float(np.linalg.norm(d.position - p.centre)), k) for k, d in enumerate(defects)
                if k not in used]  # fmt: skip
        near = [c for c in near if c[0] <= 0.15]
        if not near:
            continue
        dist, k = min(near)
        used.add(k)
        found.add(i)
        errors.append(dist)
        agree += defects[k].kind == p.kind
        extent = 2 * max(p.half)  # the patch's larger side (boxes are axis-aligned)
        sizes.append(abs(max(defects[k].width_m, defects[k].height_m) - extent) / extent)
    # a defect on a patch the rules do not count as in view (seen too far, too small or in
    # too few frames) is right, though not scored as found: false ones match no patch at all
    beyond, claimed = set(), set(found)  # one defect a patch: a second is a duplicate
    for k, d in enumerate(defects):
        if k in used:
            continue
        near = [(float(np.linalg.norm(d.position - q.centre)), i) for i, q in enumerate(patches)
                if i not in claimed]  # fmt: skip
        if near and min(near)[0] <= 0.15:
            beyond.add(k)
            claimed.add(min(near)[1])
    false = [d for k, d in enumerate(defects) if k not in used and k not in beyond]
    # why each patch in view was not found: never boxed, or boxed and placed off
    missed = [{"patch": i, "kind": patches[i].kind, "in_view_frames": counts[i],
               "boxed_frames": boxed.get(i, 0),
               "nearest_defect_m": min((float(np.linalg.norm(d.position - patches[i].centre))
                                        for d in defects), default=None)}
              for i in in_view if i not in found]  # fmt: skip
    return {
        "seed": seed, "model": name, "patches_in_view": len(in_view),
        "found": len(errors), "found_share": len(errors) / len(in_view) if in_view else None,
        "class_agreement": agree / len(errors) if errors else None,
        "false_defects": len(false),
        "found_beyond_view": len(beyond),
        "false_confirmed": sum(d.confirmed for d in false),
        "unconfirmed": sum(not d.confirmed for d in defects),
        "position_error_m": float(np.mean(errors)) if errors else None,
        "size_error": float(np.mean(sizes)) if sizes else None,
        "map50": ev.result().map50, "map50_labelled": labelled.map50,
        "map50_by_size": labelled.by_size,
        "detector_frames": len(truth), "missed": missed,
        "outcome": flown["result"].outcome,
    }  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=WEIGHTS / "amcd_vessel.pt")
    parser.add_argument(
        "--baseline",
        default=str(WEIGHTS / "amcd_synth.pt"),
        help="the anchor checkpoint, or 'none'",
    )
    parser.add_argument("--seeds", type=int, default=10, help="vessels from --first-seed")
    parser.add_argument("--first-seed", type=int, default=HELD_OUT.start,
                        help="the first vessel (default the held-out 1000; a seed outside "
                             "1000–1099 and the training seeds validates a change before "
                             "the held-out vessels judge it)")  # fmt: skip
    parser.add_argument("--light", type=float, default=1.0)
    parser.add_argument("--conf", type=float, default=0.25)
    parser.add_argument("--classifier", type=Path, help="a crop classifier for the model's boxes")
    parser.add_argument("--baseline-classifier", type=Path,
                        help="a crop classifier for the anchor's boxes")  # fmt: skip
    parser.add_argument("--plates", choices=PLATES, default=PLATES[0],
                        help="the vessels' steel texture (VesselConfig.plates)")  # fmt: skip
    parser.add_argument("--json", type=Path)
    parser.add_argument("--from", dest="saved", type=Path,
                        help="print the README row of a saved --json; run nothing")  # fmt: skip
    args = parser.parse_args()
    if args.saved is not None:
        print(readme_row(json.loads(args.saved.read_text())))
        return
    console = Console(width=140)
    models = {"model": load_model(args.model)}
    if args.baseline != "none":
        args.baseline = Path(args.baseline)
        models["baseline"] = load_model(args.baseline)
    classifiers = {name: load_classifier(path) for name, path in
                   (("model", args.classifier), ("baseline", args.baseline_classifier))
                   if path is not None and name in models}  # fmt: skip
    rows = []
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    for seed in seeds:
        t0 = time.perf_counter()
        flown = fly_and_detect(seed, models, args.light, classifiers=classifiers,
                               plates=args.plates)  # fmt: skip
        truth, patches = truth_per_frame(seed, args.light, flown["frames"], args.plates)
        for name, model in models.items():
            rows.append(score(seed, flown, truth, patches, name, model, args.conf))
        console.log(f"vessel {seed}: {flown['result'].outcome}, {len(truth)} detector frames, "
                    f"{time.perf_counter() - t0:.0f} s; " + "; ".join(
                        f"{r['model']} {r['found']}/{r['patches_in_view']} found, "
                        f"{r['false_defects']} false, mAP {r['map50']:.3f}"
                        for r in rows[-len(models):]))  # fmt: skip
    kind = "held-out vessels" if all(s in HELD_OUT for s in seeds) else "vessels"
    table = Table(title=f"{kind} {seeds[0]}–{seeds[-1]}, "
                        f"default mission, light {args.light:g}")  # fmt: skip
    table.add_column("")
    for name in models:
        table.add_column((args.model if name == "model" else args.baseline).name, justify="right")
    table.add_column("gate")
    summary = {}
    for key in [*GATES, "map50_labelled"]:
        means = {}
        for name in models:
            vals = [r[key] for r in rows if r["model"] == name and r[key] is not None]
            means[name] = float(np.mean(vals)) if vals else None
        summary[key] = means
        if key not in GATES:
            table.add_row(key, *(f"{means[n]:.3f}" for n in models), "reported")
            continue
        op, bound = GATES[key]
        ok = means["model"] is not None and (
            means["model"] >= bound if op == ">=" else means["model"] <= bound
        )
        table.add_row(key, *(f"{means[n]:.3f}" if means[n] is not None else "–" for n in models),
                      f"{op} {bound:g} {'holds' if ok else 'NOT met'}")  # fmt: skip
    for size in ("small", "medium", "large"):  # COCO's areas, missions with such boxes
        means = {}
        for name in models:
            vals = [r["map50_by_size"][size] for r in rows
                    if r["model"] == name and r["map50_by_size"][size] >= 0]  # fmt: skip
            means[name] = float(np.mean(vals)) if vals else None
        summary[f"map50_{size}"] = means
        table.add_row(f"map50_{size}", *(f"{means[n]:.3f}" if means[n] is not None else "–"
                                         for n in models), "reported")  # fmt: skip
    console.print(table)
    if args.json:
        payload = {"rows": rows, "summary": summary, "model": str(args.model),
                   "light": args.light, "baseline": str(args.baseline), "plates": args.plates,
                   "classifier": args.classifier and str(args.classifier),
                   "baseline_classifier": args.baseline_classifier
                   and str(args.baseline_classifier)}  # fmt: skip
        args.json.write_text(json.dumps(payload, indent=2, default=str))
    print(readme_row({"rows": rows, "summary": summary, "light": args.light,
                      "plates": args.plates}))  # fmt: skip


def readme_row(payload: dict) -> str:
    """The README's numbers of a run: the model's means against the gates, the anchor's
    beside them."""
    summary, rows = payload["summary"], payload["rows"]
    seeds = sorted({r["seed"] for r in rows})
    units = {"found_share": ("{:.1%}", 1), "class_agreement": ("{:.1%}", 1),
             "false_defects": ("{:.1f}", 1), "position_error_m": ("{:.1f} cm", 100),
             "size_error": ("{:.0%}", 1), "map50": ("{:.3f}", 1)}  # fmt: skip
    parts = []
    for key, (op, bound) in GATES.items():
        fmt, k = units[key]
        model, base = summary[key].get("model"), summary[key].get("baseline")
        ok = model is not None and (model >= bound if op == ">=" else model <= bound)
        text = "–" if model is None else fmt.format(model * k)
        anchor = "" if base is None else f" (anchor {fmt.format(base * k)})"
        parts.append(f"{key.replace('_', ' ')} {text}{anchor}: {'holds' if ok else 'not met'}")
    mine = [r for r in rows if r["model"] == "model"]
    labelled = summary.get("map50_labelled", {}).get("model")  # runs since session 44
    if labelled is not None:
        parts.append(f"mAP with the unlabelled boxes ignored {labelled:.3f}")
    outcomes = sorted({r["outcome"] for r in rows})
    plates = payload.get("plates", "tiled")  # runs before the key was written: tiled
    confirmed = np.mean([r["false_confirmed"] for r in mine])
    tail = f"; confirmed false defects (≥ 3 frames) {confirmed:.1f} a mission"
    if "unconfirmed" in mine[0]:  # runs since session 45
        tail += (
            f"; defects on patches not counted in view (neither found nor false) "
            f"{np.mean([r['found_beyond_view'] for r in mine]):.1f} a mission; "
            f"unconfirmed defects (candidates) {np.mean([r['unconfirmed'] for r in mine]):.1f}"
        )
    return (
        f"vessels {seeds[0]}–{seeds[-1]} ({len(seeds)}), {plates} plates, "
        f"light {payload['light']:g}, "
        f"missions {'/'.join(outcomes)}: " + "; ".join(parts) + tail
    )


if __name__ == "__main__":
    main()
