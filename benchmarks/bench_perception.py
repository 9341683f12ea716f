"""Benchmark: B's camera in the loop. Per image: rendering B's view (MuJoCo offscreen, CPU
OpenGL here) at 320x240 and 640x480 px, the AprilTag detector and the colour-blob detector
(p50/p99 over ``--frames`` images of a slowly moving camera); per trial: the real-time factor of a
``--seconds`` simulated SHR trial with ideal vision and with the camera (25 Hz, tag) in the loop.

    MUJOCO_GL=egl python benchmarks/bench_perception.py [--frames 200] [--seconds 8]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np


def stats(seconds: list[float]) -> str:
    ms = np.array(seconds) * 1e3
    return f"p50 {np.percentile(ms, 50):6.2f} ms  p99 {np.percentile(ms, 99):6.2f} ms"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--seconds", type=float, default=8.0)
    args = parser.parse_args()
    import hsc
    from hsc.devices.sim_camera import render_calibration
    from hsc.perception.detectors import BlobDetector
    from hsc.perception.sim import BLOB_AREA, SimVision, scene_tag_detector
    from hsc.sim.plant import Plant
    from hsc.sim.render import backend, render
    from hsc.trial import run_trial

    system = hsc.paper_system()
    plant = Plant(system)
    plant.reset(*system.configuration("home"))
    tag, blob = scene_tag_detector(system.layout), BlobDetector(BLOB_AREA)
    print(f"B's camera, {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"MUJOCO_GL={backend()}, {args.frames} images each")
    qdot_b = np.array([0.02, 0.0, 0.0, 0.0, 0.0, 0.0])
    for width, height in ((320, 240), (640, 480)):
        calibration = render_calibration(plant.model, width, height)
        render(plant, "B_camera", width, height)  # context and first frame
        t_render, t_tag, t_blob, found = [], [], [], 0
        plant.reset(*system.configuration("home"))
        for _ in range(args.frames):
            plant.step(np.zeros(6), qdot_b, False)
            t0 = time.perf_counter()
            image = render(plant, "B_camera", width, height)
            t1 = time.perf_counter()
            d = tag.detect(image, calibration)
            t2 = time.perf_counter()
            blob.detect(image, calibration)
            t3 = time.perf_counter()
            t_render.append(t1 - t0)
            t_tag.append(t2 - t1)
            t_blob.append(t3 - t2)
            found += d.status.found
        print(f"  {width}x{height}: render {stats(t_render)} | tag {stats(t_tag)} ({found}/{args.frames} found) | "
              f"blob {stats(t_blob)}")
    run_trial("SHR", 0, 0, timeout=1.0, objects=SimVision("tag").source)  # warm-up (compiled kernels, GL context)
    for label, objects in (("ideal vision (plant truth)", None), ("camera in the loop, tag, 25 Hz 320x240",
                                                                  SimVision("tag").source),
                           ("camera in the loop, blob, 25 Hz 320x240", SimVision("blob").source)):
        result = run_trial("SHR", 0, 0, timeout=args.seconds, objects=objects)
        m = result.metrics
        print(f"  trial SHR {m['duration']:.1f} s simulated in {m['wall_time']:.2f} s wall: real-time factor "
              f"{m['duration'] / m['wall_time']:.2f}  [{label}]")


if __name__ == "__main__":
    main()
