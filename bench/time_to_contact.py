"""When does the default preset stop for a person walking straight at the camera?

Renders generated scenes (``bbme.evaluation.scenes``) of one walker coming
head-on at a still camera, at several frame rates, speeds and starting
distances, and reports per scene the first frame whose true time to contact
(``-distance / radial`` of ``relative_motion``) is under the preset's
``stop_ttc_s`` with the walker in the straight-ahead band, the first frame the
detector's imminent-obstacle rule fires (a confirmed track ahead whose
``ttc_s`` is under the limit: the stop that skips the hysteresis), and the
true time to contact left at that frame. A stop well before the true second
is a false alarm the robot pays for; one after it, a late brake.

    python bench/time_to_contact.py [--seeds 0 1 2] [--markdown FILE]
"""

from __future__ import annotations

import argparse
import sys
import warnings

from tabulate import tabulate

import bbme
from bbme.evaluation.scene_spec import spec_from_dict, spec_to_dict
from bbme.evaluation.scene_suites import suite_specs
from bbme.evaluation.scenes import make_sequence, relative_motion
from bbme.presets import PRESETS
from bbme.stages.hysteresis import SteeringFilter
from bbme.steering import straight_band

#: (fps, starting distance m, speed m/s): a slow and a brisk walk, at the frame rates of common cameras.
APPROACHES = ((15, 5.0, 1.2), (24, 6.0, 1.4), (30, 6.0, 1.4), (30, 7.0, 1.8))
#: The walk ends this far from the camera (the renderer's near limit for a whole person is about here).
END_DISTANCE = 0.8
PATH_WIDTH = 0.3


def approach_spec(seed: int, fps: float, distance: float, speed: float):
    """The standard suite's static head-on scene of ``seed``, its walker set to the given approach."""
    name, base = next((n, s) for n, s in suite_specs("standard", seed=seed, width=None, height=None, frames=None)
                      if n.endswith("static-approaching-near"))
    data = spec_to_dict(base)
    data["fps"] = fps
    data["frames"] = int(fps * (distance - END_DISTANCE) / speed)
    data["walkers"][0].update(distance=distance, speed=speed, lateral=0.1)
    return spec_from_dict(data)


def run_one(spec) -> dict:
    preset = PRESETS["default"]
    motion = relative_motion(spec)
    sequence = make_sequence(spec)
    detector = bbme.Detector(preset="default", fps=spec.fps, path_width=PATH_WIDTH)
    rule = SteeringFilter(hold=1, path_width=PATH_WIDTH, margin=0.0, stop_ttc_s=preset.stop_ttc_s,
                          stop_ttc_frames=preset.stop_ttc_frames)
    first_true = first_stop = None
    ttc_at_stop = None
    for index, frame in enumerate(sequence.frames()):
        result = detector.process(frame)
        x0, x1 = straight_band(frame.shape[1], PATH_WIDTH)
        true_ttc = None
        for box in sequence.boxes(index):
            distance, radial, _ = motion[index][box.track_id]
            if radial < 0 and box.x1 > x0 and box.x0 < x1:
                true_ttc = -distance / radial
        if first_true is None and true_ttc is not None and true_ttc < preset.stop_ttc_s:
            first_true = index
        if first_stop is None and result is not None and rule.imminent(result.tracks, frame.shape[1]):
            first_stop, ttc_at_stop = index, true_ttc
    return {"frames": spec.frames, "first_true": first_true, "first_stop": first_stop, "ttc_at_stop": ttc_at_stop}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--markdown", help="also write the table as Markdown")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore", RuntimeWarning)  # the CPU fallback's one line, once per detector
    rows = []
    for seed in args.seeds:
        for fps, distance, speed in APPROACHES:
            r = run_one(approach_spec(seed, fps, distance, speed))
            rows.append([seed, fps, distance, speed, r["frames"], r["first_true"], r["first_stop"],
                         "-" if r["ttc_at_stop"] is None else f"{r['ttc_at_stop']:.2f}"])
            print(*rows[-1], flush=True, file=sys.stderr)
    headers = ["seed", "fps", "from m", "m/s", "frames", "first frame < 1 s", "first stop", "true s left at stop"]
    print(tabulate(rows, headers=headers))
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(tabulate(rows, headers=headers, tablefmt="github") + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
