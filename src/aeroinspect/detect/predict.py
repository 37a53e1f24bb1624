"""Inference on images (BGR uint8 of any size): letterbox, run, undo the letterbox; draw;
and k-means anchors for a dataset."""

import cv2
import numpy as np
import torch

from aeroinspect.detect.data import letterbox
from aeroinspect.detect.deploy import unletterbox
from aeroinspect.detect.evaluate import postprocess
from aeroinspect.detect.loss import decode
from aeroinspect.detect.model import AMCD
from aeroinspect.detect.train import to_tensor

COLOURS = ((0, 200, 255), (0, 255, 0), (255, 128, 0), (255, 0, 255), (0, 0, 255), (255, 255, 0))


def detect(model: AMCD, image: np.ndarray, conf: float = 0.25, iou: float = 0.5) -> np.ndarray:
    """``(n, 6)`` rows (x1, y1, x2, y2, score, class) in the image's own pixels."""
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    boxed, _, transform = letterbox(image, np.zeros((0, 5)), model.config.input_size)
    with torch.no_grad():
        out = postprocess(decode(model.eval()(to_tensor([boxed])), model.config), conf, iou)[0]
    return unletterbox(out.numpy(), transform, image.shape)


def draw(image: np.ndarray, detections: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
    for x1, y1, x2, y2, score, cls in detections:
        colour = COLOURS[int(cls) % len(COLOURS)]
        cv2.rectangle(out, (int(x1), int(y1)), (int(x2), int(y2)), colour, 2)
        label = f"{names[int(cls)]} {score:.2f}"
        cv2.putText(out, label, (int(x1), max(int(y1) - 4, 10)), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    colour, 1, cv2.LINE_AA)  # fmt: skip
    return out
