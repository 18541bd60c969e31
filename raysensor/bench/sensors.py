"""``raysensor bench sensors``: the cost per step of sensors declared in the model."""

from __future__ import annotations

import argparse
from collections.abc import Callable

import mujoco

from .common import best_times, format_table


def sensors(args: argparse.Namespace) -> int:
    """Cost per step of sensors declared in the model (:func:`raysensor.attach`): ``mj_step`` with them
    attached against ``mj_step`` of an identical model without them plus the same sensors called by hand
    (writing the same sensordata), and ``mj_step`` alone; the demo scene's robot drives, so every step
    casts against a new pose."""
    from .. import effects as fx
    from .. import mjcf
    from .models import DEMO_XML

    repeat, steps = (3, 5) if args.quick else (args.repeat, 20)
    samples, (width, height) = (360, (64, 48)) if args.quick else (1800, (160, 120))
    rows = []
    for variant, effects in (("no effects", []), ("RangeNoise + Dropout", [fx.RangeNoise(0.01), fx.Dropout(0.02)])):
        spec = mujoco.MjSpec.from_string(DEMO_XML)
        mjcf.add_lidar(spec, "lidar", body="robot", pos=(0, 0, 0.3), pattern="vlp16", horizontal_samples=samples,
                       effects=effects)
        mjcf.add_depth_camera(spec, "depth", camera="depth", width=width, height=height, effects=effects)
        attached_model, hand_model = spec.compile(), spec.compile()
        declared = mjcf.declarations(hand_model)
        by_hand = {name: d.make(hand_model) for name, d in declared.items()}
        worlds = {}
        for name, m in (("attached", attached_model), ("hand", hand_model)):
            worlds[name] = mujoco.MjData(m)
            worlds[name].qvel[0] = 0.5  # the robot's slide joint

        def stepped(kind: str, fill: bool = False) -> Callable[[], None]:
            m, d = (attached_model if kind == "attached" else hand_model), worlds[kind]

            def run() -> None:
                for _ in range(steps):
                    mujoco.mj_step(m, d)
                    if fill:  # what the callback does, by hand after the step (the poses are the same)
                        for name, decl in declared.items():
                            sensor = by_hand[name]
                            sensor.frame = mjcf.step_of(m, d)
                            result = sensor.scan(d) if decl.kind == "lidar" else sensor.render(d)
                            d.sensordata[decl.adr:decl.adr + decl.dim] = mjcf.values(decl, result)
            return run

        with mjcf.attach(attached_model):
            times = best_times({"mj_step alone": stepped("hand"),
                                "mj_step + the sensors by hand": stepped("hand", True),
                                "mj_step, sensors attached": stepped("attached")}, repeat)
        by_hand_time = times["mj_step + the sensors by hand"]
        bare_by_hand = by_hand_time if not effects else bare_by_hand
        for name, t in times.items():
            rows.append([variant, name, f"{t / steps * 1e3:.3f}",
                         f"{(t - by_hand_time) / steps * 1e6:+.0f} us ({(t / by_hand_time - 1) * 100:+.1f}%)"])
    rows += _rated(samples, width, height, repeat, bare_by_hand / steps)
    print(f"raysensor bench sensors: the demo scene with a declared VLP-16 lidar (16 x {samples} rays, on the robot "
          f"body) and a {width} x {height} depth camera; {steps} mj_step per timing, best of {repeat} interleaved "
          "rounds; with interval=0.1 (10 Hz), mj_step over whole periods and mj_forward between ticks\n")
    print(format_table(["sensors", "per step", "ms", "vs by hand"], rows))
    return 0


def _rated(samples: int, width: int, height: int, repeat: int, by_hand: float) -> list[list[str]]:
    """Rows of :func:`sensors` for the same sensors (no effects) at ``interval=0.1``: ``mj_step`` per
    step over whole periods (one cast each), and ``mj_forward`` between ticks (none), against
    ``by_hand`` (seconds per step of mj_step + the sensors without effects, every step); and
    ``mj_forward`` of the model without sensors."""
    from .. import mjcf
    from .models import DEMO_XML

    spec = mujoco.MjSpec.from_string(DEMO_XML)
    mjcf.add_lidar(spec, "lidar", body="robot", pos=(0, 0, 0.3), pattern="vlp16", horizontal_samples=samples,
                   interval=(0.1, 0))
    mjcf.add_depth_camera(spec, "depth", camera="depth", width=width, height=height, interval=(0.1, 0))
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qvel[0] = 0.5
    period = max(1, round(0.1 / model.opt.timestep))

    def step() -> None:
        for _ in range(period):
            mujoco.mj_step(model, data)

    def forward() -> None:
        for _ in range(period):
            mujoco.mj_forward(model, data)

    with mjcf.attach(model):
        stepped = best_times({"mj_step": step}, repeat)["mj_step"] / period
        mujoco.mj_forward(model, data)  # the tick that is due now, if any
        forwarded = best_times({"mj_forward": forward}, repeat)["mj_forward"] / period
    bare = mujoco.MjModel.from_xml_string(DEMO_XML)
    bare_data = mujoco.MjData(bare)
    alone = best_times({"mj_forward": lambda: [mujoco.mj_forward(bare, bare_data) for _ in range(period)]},
                       repeat)["mj_forward"] / period
    named = ((f"mj_step, sensors attached (per step over {period} steps)", stepped),
             ("mj_forward between ticks, sensors attached", forwarded), ("mj_forward alone", alone))
    return [["interval 0.1 s", name, f"{t * 1e3:.3f}", f"{(t - by_hand) * 1e6:+.0f} us ({(t / by_hand - 1) * 100:+.1f}%)"]
            for name, t in named]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``raysensor bench sensors``."""
    parser.add_argument("--repeat", type=int, default=15, help="rounds (default 15)")
    parser.add_argument("--quick", action="store_true", help="a tiny run: 16x360 lidar, 64x48 camera, 5 steps")
