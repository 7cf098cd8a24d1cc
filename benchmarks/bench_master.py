"""Per-step cost of the closed loop against fmpy's ``simulate_fmu`` open loop, in one run.

The closed loop is Example A6's: a reference, the PD law of eq. 18, a PWM modulator and the
DC motor driving the AGV (eqs. A9-A11), all with the same FMU and the same communication step
as the open loop that ``fmpy.simulate_fmu`` runs (Co-Simulation, outputs recorded at every
step in both). Two ways of having the motor: inside the ``AGVDCMotor`` FMU (the main number),
or as the Python block :class:`~fmi_pd.blocks.actuators.DCMotor` driving the ``AGV`` FMU.

The per-step cost is the slope of the wall time against the number of steps (runs of ``N``
and ``2 N`` steps), so the set-up (unzip, load, instantiate) is left out of both. Every repeat
times every variant once, one after the other, so that the machine's drifts hit them alike;
each figure is the median over the repeats, and so is each ratio (of the per-repeat ratios).

``simulate_fmu`` is timed twice: stepping only, and with an input table (so that it also sets
the FMU's inputs at every step, as the closed loop does). A third reference is the *floor*: the
same closed loop written out by hand as one Python function over the same ctypes calls (no
blocks, no master): what a Python loop over this ctypes layer pays at least. The master's own
overhead (blocks, graph, recording) is the difference.

The target, "the closed loop costs at most half of ``simulate_fmu``'s step", is held against
the open loop that does the same FMU work per step: ``simulate_fmu`` driving the FMU's input
from a table (set the input, step, record the outputs), as the closed loop sets its input,
steps and records. Stepping an undriven plant, ``simulate_fmu`` does less than that; the ratio
against it is printed too, beside the floor's, which shows how much of it the FMU calls and
the arithmetic alone cost.

Run: ``python benchmarks/bench_master.py [--steps N] [--repeats R]``. Target: ratio <= 0.5.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np
from fmpy import simulate_fmu

from fmi_pd.blocks import PWM, DCMotor, Expression, PDLaw
from fmi_pd.build import builtin_fmu
from fmi_pd.fmi import initialize, load_binary, open_fmu
from fmi_pd.sim import FMUBlock, Loop

STEP = 1e-3  # the AGVDCMotor model's own communication step


def closed_loop(motor_in_fmu: bool) -> Loop:
    """Reference -> PD (eq. 18) -> PWM -> DC motor (A10/A11) -> AGV (A9), in Co-Simulation."""
    loop = Loop(step=STEP)
    loop.add("ref", Expression(lambda t: (math.sin(t), math.cos(t)), ["r", "dr"]))
    loop.add("pd", PDLaw(a=5.0, G=3.0))
    loop.add("pwm", PWM(period=10 * STEP, u_max=200.0))
    if motor_in_fmu:
        loop.add("plant", FMUBlock(builtin_fmu("AGVDCMotor"), "CS"))
        loop.connect("pwm.y", "plant.v")
    else:
        loop.add("motor", DCMotor(R=20.0))
        loop.add("plant", FMUBlock(builtin_fmu("AGV"), "CS", start={"g0": 0.0}))
        loop.connect(["pwm.y", "plant.dy"], ["motor.v", "motor.dy"])
        loop.connect("motor.u", "plant.u")
    loop.connect(["ref.r", "ref.dr", "plant.y", "plant.dy"], ["pd.r", "pd.dr", "pd.y", "pd.dy"])
    loop.connect("pd.u", "pwm.u")
    return loop


def hand_written_loop(n: int) -> np.ndarray:
    """The closed loop of :func:`closed_loop` with the motor in the FMU, as one function.

    The same calls to the same FMU through the same ctypes layer as the master makes
    (``fmi2GetReal`` of the outputs, ``fmi2SetReal`` of ``v``, ``fmi2DoStep``), and the same
    arithmetic (PD of eq. 18 with ``a = 5``, ``G = 3``, a PWM of period ``10 h``), inlined.
    Returns the rows ``(t, y, dy, v)``; :func:`main` checks that they equal the master's.
    """
    with load_binary(builtin_fmu("AGVDCMotor")) as binary:
        plant = open_fmu(binary, "CS", "plant")
        initialize(plant, 0.0)
        outputs, command = plant.real_values(["y", "dy"]), plant.real_values(["v"])
        y, v = outputs.values, command.values
        get, put, step = outputs.get, command.set, plant.do_step
        record = np.empty((n + 1, 4))
        k, delta = 10, 0.0
        for i in range(n + 1):
            t = i * STEP
            get()
            u = 3.0 * (50.0 * (math.sin(t) - y[0]) + 10.0 * (math.cos(t) - y[1]))
            j = i % k
            if j == 0:
                delta = min(max((u + 200.0) / 400.0, 0.0), 1.0)
            high = min(max(delta * k - j, 0.0), 1.0)
            v[0] = -200.0 + 400.0 * high
            record[i] = (t, y[0], y[1], v[0])
            if i < n:
                put()
                step(t, STEP)
        return record


def slope(run, steps: int) -> float:
    """``(time(2 steps) - time(steps)) / steps`` [s]: the cost of a step without the set-up."""
    durations = []
    for n in (steps, 2 * steps):
        start = time.perf_counter()
        run(n)
        durations.append(time.perf_counter() - start)
    return (durations[1] - durations[0]) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    fmu = str(builtin_fmu("AGVDCMotor"))

    def open_loop(n: int) -> None:
        simulate_fmu(fmu, stop_time=n * STEP, output_interval=STEP, fmi_type="CoSimulation")

    def open_loop_with_input(n: int) -> None:
        """The same, with the inputs set at every step from a table (as the loop sets them)."""
        t = np.arange(n + 1) * STEP
        table = np.array(list(zip(t, 200.0 * np.sign(np.sin(t)), np.zeros_like(t))),
                         dtype=[("time", float), ("v", float), ("d", float)])
        simulate_fmu(fmu, stop_time=n * STEP, output_interval=STEP, fmi_type="CoSimulation",
                     input=table)

    loops = {True: closed_loop(True), False: closed_loop(False)}
    for loop in loops.values():
        loop.run(10 * STEP)  # load the libraries before timing
    # The floor does the same work: the same numbers, bit for bit.
    by_hand, by_master = hand_written_loop(2000), loops[True].run(2000 * STEP)
    for column, name in ((1, "plant.y"), (2, "plant.dy"), (3, "pwm.y")):
        if not np.array_equal(by_hand[:, column], by_master[name]):
            raise SystemExit(f"the hand-written loop differs from the master in {name}")

    variants = {
        "fmpy simulate_fmu AGVDCMotor CS, open loop": open_loop,
        "fmpy simulate_fmu AGVDCMotor CS, open loop + input": open_loop_with_input,
        "closed loop PD + PWM + AGVDCMotor FMU (CS)": lambda n: loops[True].run(n * STEP),
        "closed loop PD + PWM + DCMotor block + AGV FMU": lambda n: loops[False].run(n * STEP),
        "floor: the first closed loop written by hand": hand_written_loop,
    }
    costs: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(args.repeats):
        for name, run in variants.items():
            costs[name].append(slope(run, args.steps))
    open_, driven, ours, ours_motor, floor = costs.values()

    def ratio(a: list[float], b: list[float]) -> float:
        return statistics.median(x / y for x, y in zip(a, b))

    print(f"step h = {STEP:g} s, {args.steps} and {2 * args.steps} steps, "
          f"median of {args.repeats} interleaved repeats, per step:")
    for name, values in costs.items():
        print(f"  {name:52s} {statistics.median(values) * 1e6:7.2f} us")
    print(f"ratio closed loop / simulate_fmu open loop + input : {ratio(ours, driven):.2f}"
          f"  (target <= 0.5)")
    print(f"ratio closed loop / simulate_fmu open loop         : {ratio(ours, open_):.2f}")
    print(f"ratio floor / simulate_fmu open loop               : {ratio(floor, open_):.2f}")
    print(f"ratio closed loop / floor (the master's overhead)  : {ratio(ours, floor):.2f}")
    print(f"ratio with the Python motor block / open loop      : {ratio(ours_motor, open_):.2f}")


if __name__ == "__main__":
    main()
