"""Corrosion detections in the simulated flight: scored per frame against the projected
patch boxes, localised in 3-D from stereo depth and the VO pose, merged across frames into
one list of defects, and scored against the patches' true centres."""

import numpy as np

from aeroinspect.detect.localise import Defect, Detection, merge, place
from aeroinspect.sim.world import CorrosionPatch


def score_defects(
    defects: list[Defect], patches: list[CorrosionPatch], seen: set[int], max_dist: float = 0.5
) -> dict[str, object]:
    """Match each patch the camera saw (``seen``: patch indices) to the nearest defect
    within ``max_dist``; position errors, share found, class agreement (and on each
    patch's row whether its defect is confirmed), unmatched defects, and how many defects
    are unconfirmed (seen in too few frames: candidates, listed apart in the report)."""
    used: set[int] = set()
    errors, correct, rows = [], 0, []
    for i in sorted(seen):
        p = patches[i]
        cands = [
            (np.linalg.norm(d.position - p.centre), k)
            for k, d in enumerate(defects)
            if k not in used
        ]
        cands = [c for c in cands if c[0] < max_dist]
        if not cands:
            rows.append({"patch": p.name, "kind": p.kind, "found": False})
            continue
        dist, k = min(cands)
        used.add(k)
        errors.append(float(dist))
        correct += defects[k].kind == p.kind
        rows.append(
            {
                "patch": p.name,
                "kind": p.kind,
                "found": True,
                "error_m": float(dist),
                "class": defects[k].kind,
                "confirmed": defects[k].confirmed,
            }
        )
    return {
        "patches_seen": len(seen),
        "patches_found": len(errors),
        "found_share": len(errors) / len(seen) if seen else None,
        "position_error_mean_m": float(np.mean(errors)) if errors else None,
        "position_error_max_m": float(np.max(errors)) if errors else None,
        "class_agreement": correct / len(errors) if errors else None,
        "unmatched_defects": len(defects) - len(used),
        "unconfirmed": sum(not d.confirmed for d in defects),
        "per_patch": rows,
    }


def crop(image: np.ndarray, box, side: int = 128) -> np.ndarray:
    """The box with a quarter of its size around it, the box drawn, scaled so that its
    longer side is at most ``side`` px: a defect's picture in the report."""
    import cv2

    x1, y1, x2, y2 = box
    mx, my = 0.25 * (x2 - x1) + 4, 0.25 * (y2 - y1) + 4
    h, w = image.shape[:2]
    a, b = int(max(0, x1 - mx)), int(max(0, y1 - my))
    c, d = int(min(w, x2 + mx + 1)), int(min(h, y2 + my + 1))
    out = image[b:d, a:c].copy()
    cv2.rectangle(out, (int(x1) - a, int(y1) - b), (int(x2) - a, int(y2) - b), (0, 255, 0), 1)
    scale = min(1.0, side / max(out.shape[:2]))
    if scale < 1.0:
        out = cv2.resize(out, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return out


class DefectSurvey:
    """Runs the detector on every ``every``-th frame of a flight (on the enhanced colour
    frame), with the crop ``classifier`` naming each box's class when one is given; scores
    it against the patches projected with the *true* camera pose (visible corners ≥ half,
    nearer than ``max_range``, sides ≥ ``min_side`` px; occlusion ignored), and localises
    the detections with the VO pose."""

    def __init__(
        self,
        model,
        patches: list[CorrosionPatch],
        K: np.ndarray,
        size: tuple[int, int],
        enhancer: str,
        every: int = 5,
        conf: float = 0.25,
        max_range: float = 3.0,
        min_side: float = 12.0,
        baseline: float | None = None,
        classifier=None,
    ) -> None:
        from aeroinspect.detect.evaluate import Evaluator
        from aeroinspect.errors import ConfigError

        names = tuple(model.config.names)
        missing = {p.kind for p in patches} - set(names)
        if missing:
            raise ConfigError(f"the detector's classes {names} lack the vessel's {sorted(missing)}")
        self.model, self.patches, self.K, self.size = model, patches, K, size
        self.names, self.enhancer, self.every, self.conf = names, enhancer, every, conf
        self.max_range, self.min_side, self.baseline = max_range, min_side, baseline
        if classifier is not None and tuple(classifier.config.names) != names:
            raise ConfigError(
                f"the classifier's classes {tuple(classifier.config.names)} are not the "
                f"detector's {names}"
            )
        self.classifier = classifier
        self.evaluator = Evaluator(names)
        self.detections: list[Detection] = []
        self.seen: set[int] = set()
        self.best: list[tuple[float, int, np.ndarray]] = []  # (score, frame, drawn image)
        self.crops: dict[tuple[int, tuple[float, ...]], np.ndarray] = {}  # (frame, box) → BGR
        self.frames = 0

    def __call__(self, record, images) -> None:
        import cv2
        import torch

        from aeroinspect.detect.predict import detect, draw
        from aeroinspect.enhance import enhance
        from aeroinspect.sim.scene import project_patches

        if record.index % self.every:
            return
        self.frames += 1
        bgr = enhance(cv2.cvtColor(images.rgb, cv2.COLOR_RGB2BGR), self.enhancer)
        det = detect(self.model, bgr, conf=0.01)
        detector_score = det[:, 4]
        if self.classifier is not None:  # the second stage names the class
            from aeroinspect.detect.classify import reclassify

            det, detector_score = reclassify(self.classifier, bgr, det)
        truth = [
            p for p in project_patches(self.patches, record.true_cam, self.K, self.size)
            if p.fraction >= 0.5 and p.distance < self.max_range
            and min(p.box[2] - p.box[0], p.box[3] - p.box[1]) >= self.min_side
        ]  # fmt: skip
        self.seen.update(p.index for p in truth)
        gt = torch.tensor([[self.names.index(p.kind), *p.box] for p in truth], dtype=torch.float32)
        self.evaluator.update([torch.from_numpy(det).float()], [gt.reshape(-1, 5)])
        strong = det[detector_score >= self.conf]
        for x1, y1, x2, y2, score, cls in strong:
            box = (float(x1), float(y1), float(x2), float(y2))
            self.crops[(record.index, box)] = crop(bgr, box)
            at = place(box, images.stereo, self.K, record.vo_cam, self.baseline)
            self.detections.append(
                Detection(
                    record.index, record.time, self.names[int(cls)], float(score), box,
                    None if at is None else at.position, None if at is None else at.width_m,
                    None if at is None else at.covariance, None if at is None else at.height_m,
                )
            )  # fmt: skip
        if len(strong):
            top = float(strong[:, 4].max())
            if len(self.best) < 3 or top > self.best[-1][0]:
                self.best.append((top, record.index, draw(bgr, strong, self.names)))
                self.best = sorted(self.best, key=lambda b: -b[0])[:3]

    def summary(self) -> tuple[dict[str, object], list[Defect]]:
        result = self.evaluator.result()
        defects = merge(self.detections)
        scores = score_defects(defects, self.patches, self.seen)
        out = {
            "detection_frames": self.frames,
            "detection_map50": result.map50,
            "detection_ap50_per_class": result.per_class,
            "detections": len(self.detections),
            "detections_localised": sum(d.position is not None for d in self.detections),
            "defects": len(defects),
            **{f"defects_{k}": v for k, v in scores.items() if k != "per_patch"},
        }
        return out | {"defects_per_patch": scores["per_patch"]}, defects
