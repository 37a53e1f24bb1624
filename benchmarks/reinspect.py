"""Re-inspection (issue 23): the default mission flown in the simulated vessel, then again
in the same vessel with two of the patches it found grown by half and one patch added,
from another start (the default mission's waypoints from ``SECOND_START``: the take-off
pose is known to both flights, as a surveyed pad or a fiducial would make it);
`aeroinspect report compare` between the two, checked against the truth: the added patch
must be called new, the grown ones grown, and the unchanged ones matched within 5 cm.

With ``--via-map`` the take-off pose is known to the first flight only: it saves its
map (``sim run --save-map``, in the vessel's frame) and the second flies in it
(``--load-map``), hovering until it has localised.

    python benchmarks/reinspect.py [--via-map --keep DIR --json out.json]  # DIR/first, second
    python benchmarks/reinspect.py --from out.json                         # the README row
"""

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from aeroinspect.sim.world import PLATES, PatchSpec, VesselConfig, patch_layout

GROW = ((7, 1.5), (8, 1.5))  # two patches the default mission finds
ADD = ("nubby", 4.55, -115.0, 10.0)  # class, x (m), angle round the axis (deg), half (cm)
SECOND_START = ((1.6, 0.3, 0.1), 15.0)  # m, deg: the second flight's take-off pose


def second_mission(path: Path) -> Path:
    """The default mission's waypoints from the second start, as a mission file."""
    from aeroinspect.sim.mission import square_then_helix

    m = square_then_helix()
    (x, y, z), yaw = SECOND_START
    lines = [f"start: [{x}, {y}, {z}]", f"start_yaw: {yaw}", "waypoints:"]
    lines += [f"  - [{w.position[0]:.4f}, {w.position[1]:.4f}, {w.position[2]:.4f}, "
              f"{np.degrees(w.yaw):.3f}]" for w in m.waypoints]  # fmt: skip
    path.write_text("\n".join(lines) + "\n")
    return path


def _fly(folder: Path, extra: list[str]) -> None:
    if (folder / "summary.json").is_file():
        return
    cmd = [sys.executable, "-m", "aeroinspect", "sim", "run", "-o", str(folder), "--no-video",
           "--allow-fail", *extra]  # fmt: skip
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def _nearest(position: list[float], centres: np.ndarray) -> tuple[int, float]:
    d = np.linalg.norm(centres - np.asarray(position), axis=1)
    return int(np.argmin(d)), float(d.min())


def evaluate(compare: dict) -> dict:
    """Each change against the true patches of the second vessel."""
    kind, x, angle, half = ADD
    added = PatchSpec(kind, x, float(np.radians(angle)), (half / 100, half / 100))
    later = patch_layout(VesselConfig(grow=GROW, add=(added,)))
    centres = np.array([p.centre for p in later])
    new_index, grown = len(later) - 1, {i for i, _ in GROW}
    rows = []
    for c in compare["changes"]:
        side = c["after"] if c["after"]["id"] is not None else c["before"]
        patch, off = _nearest(side["position_m"], centres)
        truth = "new" if patch == new_index else "grown" if patch in grown else "unchanged"
        if off > 0.15:
            truth = "no patch"
        rows.append({"status": c["status"], "truth": truth, "patch": patch, "off_m": off,
                     "moved_m": c["moved_m"], "growth": c["growth"]})  # fmt: skip
    unchanged = [r["moved_m"] for r in rows if r["status"] == "unchanged"]
    return {
        "changes": rows,
        # a place the other flight did not inspect is rightly "not seen" if a patch is there
        "right": sum(
            r["status"] == r["truth"]
            or (r["status"].startswith("not seen") and r["truth"] != "no patch")
            for r in rows
        ),
        "new_found": any(r["status"] == "new" and r["truth"] == "new" for r in rows),
        "grown_found": sum(r["status"] == "grown" and r["truth"] == "grown" for r in rows),
        "unchanged_max_moved_m": max(unchanged) if unchanged else None,
    }


def readme_row(result: dict) -> str:
    tiled = result.get("plates", "tiled") == "tiled"  # runs before the key was written: tiled
    where = " in the vessel of identical plates" if tiled else ""
    flag = " --plates tiled" if tiled else ""
    if result.get("outcome", "completed") != "completed":
        start = ", ".join(f"{v:g}" for v in result["second_start"][0])
        return (f"| re-inspection, the second flight localising in the first one's saved map "
                f"(`--save-map` / `--load-map`), from ({start} m, {result['second_start'][1]:g}°)"
                f" | the second flight {result['outcome']}: {result['reason']} (gate **not met**"
                f" this way) | `python benchmarks/reinspect.py --via-map{flag}` |")  # fmt: skip
    ev = result["evaluation"]
    counts = result["compare"]["counts"]
    held = ev["new_found"] and ev["grown_found"] == len(GROW) and ev["right"] == len(
        ev["changes"]) and (ev["unchanged_max_moved_m"] or 0) <= 0.05  # fmt: skip
    moved = ", ".join(f"{100 * r['moved_m']:.1f}" for r in ev["changes"]
                      if r["status"] == "unchanged")  # fmt: skip
    grown = ", ".join(f"+{100 * r['growth']:.0f} %" for r in ev["changes"]
                      if r["status"] == "grown")  # fmt: skip
    how = ("the second flight localising in the first one's saved map (`--save-map` / "
           "`--load-map`; localised "
           f"{result['localised_at_s']:.1f} s after take-off)") if result.get("via_map") else (
           "both flights knowing their take-off pose")  # fmt: skip
    command = "python benchmarks/reinspect.py" + (" --via-map" if result.get("via_map") else "")
    unseen = "".join(f" (and {counts[s]} {s}: a place the other flight did not inspect)"
                     for s in ("not seen before", "not seen again") if counts.get(s))  # fmt: skip
    return (
        f"| re-inspection{where}, {how}: the default mission, then again from another start "
        f"({', '.join(f'{v:g}' for v in result['second_start'][0])} m, "
        f"{result['second_start'][1]:g}°) with patches "
        f"{' and '.join(str(i) for i, _ in GROW)} grown × 1.5 and a {ADD[0]} added "
        f"(`sim run --grow --add`), `report compare`: new / grown / unchanged / gone; "
        f"called as the truth is; unchanged pairs' position difference "
        f"| {counts['new']} / {counts['grown']} / {counts['unchanged']} / {counts['gone']}"
        f"{unseen}; "
        f"{ev['right']}/{len(ev['changes'])} (grown {grown}); {moved} cm (gates: the added "
        f"new, the grown grown, unchanged ≤ 5 cm: **{'hold' if held else 'not met'}**) "
        f"| `{command}{flag}` |"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--from", dest="source", type=Path, help="the README row of a saved run")
    parser.add_argument("--keep", type=Path, help="fly into DIR/first and DIR/second (reused)")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--via-map", action="store_true",
                        help="the second flight localises in the first's saved map")  # fmt: skip
    parser.add_argument("--plates", choices=PLATES, default=PLATES[0],
                        help="the vessel's steel texture (VesselConfig.plates)")  # fmt: skip
    args = parser.parse_args()
    if args.source:
        print(readme_row(json.loads(args.source.read_text())))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp)
        first, second = root / "first", root / "second"
        saved = root / "first.aimap"
        plates = ["--plates", args.plates]
        _fly(first, plates + (["--save-map", str(saved)] if args.via_map else []))
        changes = plates + (["--load-map", str(saved)] if args.via_map else [])
        changes += [a for i, f in GROW for a in ("--grow", f"{i}:{f}")]
        changes += ["--add", ":".join(f"{v:g}" if not isinstance(v, str) else v for v in ADD)]
        changes += ["--mission", str(second_mission(root / "second.yaml"))]
        _fly(second, changes)
        flown = json.loads((second / "summary.json").read_text())
        if flown["outcome"] != "completed":
            result = {"second_start": SECOND_START, "via_map": args.via_map,
                      "plates": args.plates, "outcome": flown["outcome"],
                      "reason": flown["reason"]}  # fmt: skip
            print(readme_row(result))
            if args.json is not None:
                args.json.write_text(json.dumps(result, indent=1) + "\n")
            return 1
        out = root / "compare.json"
        subprocess.run([sys.executable, "-m", "aeroinspect", "report", "compare", str(first),
                        str(second), "-o", str(root / "compare.html"), "--json", str(out)],
                       check=True)  # fmt: skip
        compare = json.loads(out.read_text())
    result = {"grow": GROW, "add": ADD, "second_start": SECOND_START, "compare": compare,
              "evaluation": evaluate(compare), "via_map": args.via_map, "plates": args.plates,
              "localised_at_s": flown.get("localised_at_s")}  # fmt: skip
    print(readme_row(result))
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
