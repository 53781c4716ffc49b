"""Hunting sweep benchmark: 32 speeds × 10 s of the 31-DOF vehicle in one `jaxrail.sweep`
against a scipy `solve_ivp` loop over the same speeds, one process.

The case: R = 3000 m curve with cant, heuristic creep, every wheelset 3 mm off its steady
curving position, 32 speeds 150–450 km/h, rtol 1e-6 / atol 1e-9, the four wheelsets' lateral
displacement saved every 5 ms. scipy integrates the same equations with RK45 at the same
tolerances, its right-hand side being jaxrail's own vector field compiled with `jax.jit`
for one case (the way a scipy user would call a JAX model). Also: one 10 s run with
`jaxrail.simulate`, simulated-to-wall time ratio (target ≥ 20× real time).

The scipy loop is timed twice: in this process (two XLA CPU devices, not pinned), and in a
child process pinned to one core with one XLA device, where a jitted single-case field
is called fastest (docs/benchmarks.md, ride comfort).

    python benchmarks/hunting_sweep.py            # all 32 speeds on both sides
    python benchmarks/hunting_sweep.py --quick    # scipy on 4 of the speeds
"""

import argparse
import functools
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# the pinned scipy child: one core and one XLA device, set before jax is imported
CHILD = "--scipy-child" in sys.argv
if CHILD:
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "")
        + f" --xla_force_host_platform_device_count={1 if CHILD else os.cpu_count()}"
    )

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

import jaxrail  # noqa: E402
from jaxrail.presets import chapter5  # noqa: E402

T1, SAVE, RTOL, ATOL = 10.0, 5e-3, 1e-6, 1e-9


# 150–450 km/h: above about 460 km/h the curve has no steady state and the runs derail
SPEEDS = np.linspace(150.0, 450.0, 32) / 3.6
TS = np.arange(0.0, T1 + 1e-9, SAVE)


def build(speed):
    # no steady curving state above about 460 km/h: start from Newton's best
    return chapter5.hunting_system(speed, check_steady_state=False)


def chosen_cases(quick):
    n = SPEEDS.size
    return list(range(n)) if not quick else [int(i) for i in np.linspace(0, n - 1, 4)]


def scipy_loop(chosen):
    """RK45 on the jitted single-case field: wall time (s) and the leading wheelset's
    lateral displacement (m) at `TS` per case."""
    times, lateral = [], []
    for i in chosen:
        case = build(float(SPEEDS[i]))
        assembled = case.assemble()
        y0 = np.asarray(case.initial_state(assembled))
        rhs = jax.jit(functools.partial(type(case).vector_field, a=assembled))
        rhs(0.0, jnp.asarray(y0)).block_until_ready()

        def f(t, y, rhs=rhs):
            return np.asarray(rhs(t, y))

        start = time.perf_counter()
        sol = solve_ivp(f, (0.0, T1), y0, method="RK45", t_eval=TS, rtol=RTOL, atol=ATOL)
        times.append(time.perf_counter() - start)
        if not sol.success:
            raise RuntimeError(f"scipy failed at {SPEEDS[i] * 3.6:.0f} km/h: {sol.message}")
        lateral.append(sol.y[15])  # leading wheelset lateral in q (FullVehicle layout)
    return times, lateral


def scipy_pinned(quick):
    """`scipy_loop` in a child process pinned to one core, one XLA device."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "scipy.npz"
        command = [sys.executable, __file__, "--scipy-child", str(out)]
        subprocess.run(command + (["--quick"] if quick else []), check=True)
        data = np.load(out)
        return list(data["times"]), list(data["lateral"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="scipy on 4 speeds")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scipy-child", metavar="NPZ", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.scipy_child:
        times, lateral = scipy_loop(chosen_cases(args.quick))
        np.savez(args.scipy_child, times=times, lateral=lateral)
        return
    speeds, ts = SPEEDS, TS
    print(f"devices: {len(jax.devices())} x {jax.devices()[0].platform}, jax {jax.__version__}")
    print(f"load average at start: {os.getloadavg()}")

    def run():
        return jaxrail.sweep(
            build,
            {"speed": speeds},
            T1,
            ts=ts,
            outputs=["wheelset_lateral_displacement"],
            rtol=RTOL,
            atol=ATOL,
        )

    start = time.perf_counter()
    result = run()
    first = time.perf_counter() - start
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        result = run()
        times.append(time.perf_counter() - start)
    sim = result.simulation
    n = speeds.size
    per_case = min(times) / n
    print(
        f"jaxrail sweep: {n} cases, all ok {bool(np.all(np.asarray(sim.result) == 0))}, "
        f"steps mean {float(np.mean(sim.num_steps)):.0f} max {int(np.max(sim.num_steps))}; "
        f"first call {first:.1f} s, best {min(times):.2f} s, median "
        f"{statistics.median(times):.2f} s -> {per_case * 1e3:.1f} ms per case, "
        f"{per_case / T1 * 1e3:.2f} ms per simulated second per case"
    )
    lateral = np.asarray(sim.outputs["wheelset_lateral_displacement"])

    # one run with simulate: simulated-to-wall ratio
    system = chapter5.hunting_system(300 / 3.6)
    jaxrail.simulate(system, T1, ts=ts, outputs=["wheelset_lateral_displacement"])
    one = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        jaxrail.simulate(system, T1, ts=ts, outputs=["wheelset_lateral_displacement"])
        one.append(time.perf_counter() - start)
    print(
        f"one 10 s run at 300 km/h (jaxrail.simulate): best {min(one):.3f} s -> "
        f"{T1 / min(one):.1f}x real time"
    )

    # scipy: the same vector field, jitted for one case
    chosen = chosen_cases(args.quick)
    for where, (scipy_times, scipy_lateral) in (
        ("this process, 2 devices, not pinned", scipy_loop(chosen)),
        ("child process pinned to one core", scipy_pinned(args.quick)),
    ):
        diffs = [
            np.max(np.abs(y - lateral[i, :, 0])) for i, y in zip(chosen, scipy_lateral, strict=True)
        ]
        per_case_scipy = statistics.mean(scipy_times)
        print(
            f"scipy solve_ivp RK45 loop (jitted jaxrail vector field, {where}): "
            f"{len(scipy_times)} cases, mean {per_case_scipy:.2f} s per case (min "
            f"{min(scipy_times):.2f}, max {max(scipy_times):.2f}); max |Δy| leading "
            f"wheelset vs jaxrail {max(diffs) * 1e3:.3f} mm"
        )
        print(
            f"RATIO scipy / jaxrail per case ({where}): {per_case_scipy / per_case:.1f}x; "
            f"ms per simulated second per case: scipy {per_case_scipy / T1 * 1e3:.1f}, "
            f"jaxrail {per_case / T1 * 1e3:.2f}"
        )
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
