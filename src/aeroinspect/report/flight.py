"""The flight report: figures of a simulated inspection and one self-contained HTML page
(images embedded, no network needed to open it)."""

import base64
import html
import io
from collections.abc import Mapping, Sequence

import cv2
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure


def figure_png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def trajectory_figures(
    plan: np.ndarray,
    truth: np.ndarray,
    vo: np.ndarray,
    vessel: tuple[float, float],
    pipes: Sequence[tuple[float, float]],
    patches: np.ndarray,
    lost_at: np.ndarray | None = None,
) -> dict[str, bytes]:
    """3-D view and top view: the plan, the true path, the VO path (NaN rows: not
    tracking), the vessel outline, pipes and corrosion patch centres."""
    length, radius = vessel
    out = {}
    fig = plt.figure(figsize=(8, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*plan.T, "k--", lw=1, label="plan")
    ax.plot(*truth.T, "C2", lw=1.2, label="ground truth")
    ax.plot(*vo.T, "C0", lw=1.0, label="VO")
    if len(patches):
        ax.scatter(*patches.T, c="C1", marker="s", s=12, label="corrosion patches")
    if lost_at is not None:
        ax.scatter(*lost_at, c="r", marker="x", s=60, label="tracking lost")
    ax.set_xlim(0, length)
    ax.set_ylim(-radius, radius)
    ax.set_zlim(-radius, radius)
    ax.set_box_aspect((length, 2 * radius, 2 * radius))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", fontsize=7)
    out["trajectory_3d"] = figure_png(fig)
    fig, ax = plt.subplots(figsize=(9, 3.6))
    ax.add_patch(plt.Rectangle((0, -radius), length, 2 * radius, fill=False, color="0.5"))
    for x, y in pipes:
        ax.add_patch(plt.Circle((x, y), 0.05, color="0.3"))
    ax.plot(plan[:, 0], plan[:, 1], "k--", lw=1, label="plan")
    ax.plot(truth[:, 0], truth[:, 1], "C2", lw=1.2, label="ground truth")
    ax.plot(vo[:, 0], vo[:, 1], "C0", lw=1.0, label="VO")
    if len(patches):
        ax.scatter(patches[:, 0], patches[:, 1], c="C1", marker="s", s=12, label="patches")
    if lost_at is not None:
        ax.scatter(lost_at[0], lost_at[1], c="r", marker="x", s=60, label="tracking lost")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("top view")
    ax.legend(loc="upper right", fontsize=7, ncol=5)
    fig.tight_layout()
    out["top_view"] = figure_png(fig)
    return out


def series_figure(t: np.ndarray, panels: Mapping[str, Mapping[str, np.ndarray]]) -> bytes:
    """One panel per entry, each with named series against time (NaN: no sample)."""
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.3 * len(panels)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, (title, series) in zip(axes, panels.items(), strict=True):
        for name, values in series.items():
            ok = np.isfinite(values)
            ax.plot(t[ok], values[ok], lw=1, label=name)
        ax.set_title(title, fontsize=9)
        ax.legend(loc="upper right", fontsize=7)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    return figure_png(fig)


def sample_strip(samples: Sequence[tuple[float, np.ndarray, np.ndarray]]) -> bytes:
    """Rows of (raw, enhanced) frames with their times, as one PNG."""
    rows = []
    for t, raw, enhanced in samples:
        pair = np.hstack([raw, enhanced])
        pair = cv2.resize(pair, (pair.shape[1] // 2, pair.shape[0] // 2))
        pair = cv2.cvtColor(pair, cv2.COLOR_GRAY2BGR) if pair.ndim == 2 else pair
        cv2.putText(pair, f"t = {t:.1f} s  raw | enhanced", (8, 18), cv2.FONT_HERSHEY_SIMPLEX,
                    0.5, (0, 255, 255), 1, cv2.LINE_AA)  # fmt: skip
        rows.append(pair)
    ok, buf = cv2.imencode(".png", np.vstack(rows))
    return buf.tobytes() if ok else b""


def defect_figure(patches, seen: set[int], defects, vessel: tuple[float, float]) -> bytes:
    """The defect map: the vessel unrolled (x along it, angle around it), true patches
    (filled: seen by the camera) and the merged defects, by class (a ``+``: a candidate,
    seen in too few frames to be confirmed; defects without the flag count as confirmed)."""
    length, _ = vessel
    kinds = sorted({p.kind for p in patches} | {d.kind for d in defects})
    colour = {k: f"C{i}" for i, k in enumerate(kinds)}
    fig, ax = plt.subplots(figsize=(9, 4))
    for i, p in enumerate(patches):
        ang = np.degrees(np.arctan2(p.centre[2], p.centre[1]))
        ax.scatter(p.centre[0], ang, s=80, marker="s", edgecolors=colour[p.kind],
                   facecolors=colour[p.kind] if i in seen else "none", linewidths=1.5)  # fmt: skip
    for d in defects:
        ang = np.degrees(np.arctan2(d.position[2], d.position[1]))
        confirmed = getattr(d, "confirmed", True)
        ax.scatter(d.position[0], ang, s=60 if confirmed else 40, marker="x" if confirmed else "+",
                   c=colour[d.kind])  # fmt: skip
    for k in kinds:
        ax.scatter([], [], marker="s", c=colour[k], label=f"{k} (patch)")
    ax.scatter([], [], marker="x", c="k", label="defect found")
    if any(not getattr(d, "confirmed", True) for d in defects):
        ax.scatter([], [], marker="+", c="k", label="candidate (unconfirmed)")
    ax.set_xlim(0, length)
    ax.set_ylim(-180, 180)
    ax.set_xlabel("x along the vessel [m]")
    ax.set_ylabel("angle around the axis [deg] (0: +y wall, 90: top)")
    ax.set_title("defect map (open squares: never in view)")
    ax.legend(fontsize=7, loc="upper right", ncol=3)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return figure_png(fig)


def image_strip(images: Sequence[np.ndarray]) -> bytes:
    """Images side by side (half size), as one PNG."""
    row = np.hstack([cv2.resize(im, (im.shape[1] // 2, im.shape[0] // 2)) for im in images])
    ok, buf = cv2.imencode(".png", row)
    return buf.tobytes() if ok else b""


def _uri(data: bytes) -> str:
    return f"data:image/png;base64,{base64.b64encode(data).decode()}"


def _defect_table(defects: Sequence[Mapping[str, object]], heading: str = "Defects") -> str:
    """A table of defects; an entry of PNG bytes (``thumbnail``: the best view; any other
    key likewise, such as a re-inspection's ``before`` and ``after``) becomes an embedded
    image."""
    if not defects:
        return "<p>No defects detected.</p>"
    images = [k for k in defects[0] if k == "thumbnail" or any(
        isinstance(d.get(k), bytes) for d in defects)]  # fmt: skip
    keys = [k for k in defects[0] if k not in images]
    head = "".join(f"<th>{html.escape(label(k))}</th>" for k in keys)
    head += "".join(
        "<th>best view</th>" if k == "thumbnail" else f"<th>{html.escape(label(k))}</th>"
        for k in images
    )
    body = ""
    for d in defects:
        cells = "".join(f"<td>{format_value(k, d[k])}</td>" for k in keys)
        for k in images:
            data = d.get(k)
            cells += (
                f'<td><img class="thumb" src="{_uri(data)}" alt="{html.escape(k)}"></td>'
                if data
                else "<td>–</td>"
            )
        body += f"<tr>{cells}</tr>"
    return f"<h2>{html.escape(heading)}</h2><table><tr>{head}</tr>{body}</table>"


# a key's last word names its unit (``position_error_m``: metres)
UNITS = {"m": "m", "mm": "mm", "cm": "cm", "ms": "ms", "s": "s", "hz": "Hz", "fps": "fps",
         "mb": "MB", "deg": "°", "px": "px", "m2": "m²"}  # fmt: skip
SHARES = ("share", "agreement", "ratio", "fraction", "rate")


def label(key: str) -> str:
    """``position_error_mean_m`` → ``position error mean (m)``."""
    words = str(key).split("_")
    unit = UNITS.get(words[-1].lower()) if len(words) > 1 else None
    text = " ".join(words[:-1] if unit else words)
    return f"{text} ({unit})" if unit else text


def format_value(key: str, value: object) -> str:
    """A summary value as a reader wants it, as HTML: numbers rounded (to 3 significant
    figures, shares as per cent), a mapping as a small table (per-class AP), a long list
    shortened, nothing as a dash."""
    name = str(key).lower()
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float | np.floating):
        v = float(value)
        if not np.isfinite(v):
            return html.escape(str(v))
        if any(w in name for w in SHARES) and 0.0 <= v <= 1.0:
            return f"{100 * v:.1f} %"
        if v != 0 and (abs(v) >= 1e4 or abs(v) < 1e-3):
            return f"{v:.3g}"
        return f"{v:.4g}" if abs(v) >= 100 else f"{v:.3g}" if abs(v) >= 1 else f"{v:.3f}"
    if isinstance(value, Mapping):
        cells = "".join(
            f"<tr><th>{html.escape(label(k))}</th><td>{format_value(k, v)}</td></tr>"
            for k, v in value.items()
        )
        return f'<table class="inner">{cells}</table>'
    if isinstance(value, list | tuple):
        shown = ", ".join(format_value(key, v) for v in value[:8])
        return f"{shown}, … ({len(value)} in all)" if len(value) > 8 else shown
    return html.escape(str(value))


def html_report(
    title: str,
    summary: Mapping[str, object],
    images: Mapping[str, bytes],
    defects: Sequence[Mapping[str, object]] | None = None,
    heading: str = "Defects",
) -> str:
    """A self-contained HTML page: a summary table (values rounded, with units:
    :func:`format_value`), optionally a table of defects (under ``heading``) with
    thumbnails, and the images, all embedded as data URIs."""
    rows = "".join(
        f"<tr><th>{html.escape(label(k))}</th><td>{format_value(k, v)}</td></tr>"
        for k, v in summary.items()
    )
    figures = "".join(
        f'<figure><img src="{_uri(data)}"'
        f' alt="{html.escape(name)}"><figcaption>{html.escape(name.replace("_", " "))}'
        "</figcaption></figure>"
        for name, data in images.items()
        if data
    )
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: sans-serif; margin: 2em; max-width: 1000px; color: #222; }}
table {{ border-collapse: collapse; margin-bottom: 2em; }}
th, td {{ border: 1px solid #ccc; padding: 4px 10px; text-align: left; }}
th {{ background: #f3f3f3; font-weight: normal; }}
figure {{ margin: 0 0 2em 0; }} img {{ max-width: 100%; }}
figcaption {{ color: #555; font-size: 0.9em; }} img.thumb {{ max-width: 160px; }}
table.inner {{ margin: 0; }} table.inner th, table.inner td {{ padding: 1px 6px; }}
</style></head>
<body><h1>{html.escape(title)}</h1>
<table>{rows}</table>
{"" if defects is None else _defect_table(defects, heading)}
{figures}
</body></html>
"""
