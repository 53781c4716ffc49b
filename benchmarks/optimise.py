"""Suspension design (issue 7): the cost of the objective's gradient against finite
differences, a 6-parameter optimisation, and the memory of a 300-s time-domain gradient.

- `--part gradient`: one objective + gradient evaluation for the six secondary parameters
  (K_sz, K_sy, K_sx, C_sz, C_sy, C_yaw) against the same gradient by central differences
  (12 objective evaluations) and by forward differences (7), compiled, median of
  `--repeats`. Frequency domain: 300 km/h, combined case. Time domain: `--td-seconds` s
  (one block after the 5-s run-in by default), fixed step 1/1024 s, the checkpointed
  adjoint with 64 checkpoints and with one per step. Forward mode (`jax.jacfwd`) beside.
- `--part optimise`: the study's full problem (six parameters, 250/300/350 km/h × three
  cases, hunting margin and deflection limit), `--steps` Adam steps; wall time with and
  without compilation.
- `--part compile`: the first calls (compilation) of that problem's objective and
  constraints, in two threads as `optimise` runs them.
- `--part memory`: peak resident memory (`resource.getrusage` of a child process) of the
  time-domain gradient of a `--memory-seconds` run (default 305 s: sixty 5-s blocks after
  the run-in), and of the same run's forward pass alone.

The machine is shared: the load averages are printed beside each timing.

    .venv/bin/python benchmarks/optimise.py                 # all parts
    .venv/bin/python benchmarks/optimise.py --part gradient --repeats 5
    .venv/bin/python benchmarks/optimise.py --part gradient --domains frequency --repeats 15
"""

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import threading
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxrail import analysis as an
from jaxrail.presets import chapter6 as c6
from jaxrail.studies import _optimise as study

SPEED = 300 / 3.6  # m/s


def load():
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def timed(fn, repeats):
    out = fn()  # compile
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def gradient_costs(objective, space, repeats, label, forward_mode=True):
    x = jnp.asarray(space.initial_values())
    value = eqx.filter_jit(lambda obj, u: obj(space.apply(u)))
    vg = eqx.filter_jit(lambda obj, u: jax.value_and_grad(lambda w: obj(space.apply(w)))(u))
    fwd = eqx.filter_jit(lambda obj, u: jax.jacfwd(lambda w: obj(space.apply(w)))(u))
    h = 1e-4 * np.asarray(x)
    shifts = np.diag(h)
    # the perturbed inputs built beforehand: the loops time compiled calls only
    ups = [jnp.asarray(np.asarray(x) + d) for d in shifts]
    downs = [jnp.asarray(np.asarray(x) - d) for d in shifts]

    def central():
        return [(value(objective, u), value(objective, d)) for u, d in zip(ups, downs, strict=True)]

    def forward_differences():
        return [value(objective, x)] + [value(objective, u) for u in ups]

    t_value, _ = timed(lambda: jax.block_until_ready(value(objective, x)), repeats)
    t_grad, (_, grad) = timed(lambda: jax.block_until_ready(vg(objective, x)), repeats)
    t_central, pairs = timed(lambda: jax.block_until_ready(central()), max(1, repeats // 2))
    t_fd1, _ = timed(lambda: jax.block_until_ready(forward_differences()), max(1, repeats // 2))
    fd = np.array([(float(a) - float(b)) / (2 * hi) for (a, b), hi in zip(pairs, h, strict=True)])
    error = np.abs(np.asarray(grad) - fd) / np.abs(fd)
    print(f"\n{label} ({load()})")
    print(f"  objective alone                 {1e3 * t_value:9.1f} ms")
    print(f"  value + gradient (reverse)      {1e3 * t_grad:9.1f} ms")
    if forward_mode:
        t_fwd, jac = timed(lambda: jax.block_until_ready(fwd(objective, x)), repeats)
        err_fwd = np.max(np.abs(np.asarray(jac) - fd) / np.abs(fd))
        print(
            f"  gradient (forward, jacfwd)      {1e3 * t_fwd:9.1f} ms"
            f" (max rel. diff. {err_fwd:.1e})"
        )
    print(f"  central differences (12 evals)  {1e3 * t_central:9.1f} ms")
    print(f"  forward differences (7 evals)   {1e3 * t_fd1:9.1f} ms")
    print(f"  central / reverse: {t_central / t_grad:.2f}x; forward differences / reverse: "
          f"{t_fd1 / t_grad:.2f}x; reverse / objective: {t_grad / t_value:.2f}x")  # fmt: skip
    print("  reverse vs central differences, relative difference per parameter: "
          + ", ".join(f"{n} {e:.1e}" for n, e in zip(space.names, error, strict=True)))  # fmt: skip
    print(f"  ({load()})")


def part_gradient(args):
    space = study.design_space(study.FULL_PARAMETERS)
    if "frequency" in args.domains:
        fd_obj = study.comfort_objective([300.0], ["combined"])
        gradient_costs(fd_obj, space, args.repeats, "frequency domain, 6 parameters, 300 km/h")
    if "time" not in args.domains:
        return
    duration = args.td_seconds
    track, _ = c6.sampled_track("combined", SPEED, duration)
    steps = int(np.ceil(duration * 1024)) + 1
    for checkpoints in (64, steps):
        td_obj = an.TimeDomainComfort(
            [SPEED], [track], duration, run_in=min(5.0, duration - 5.0), checkpoints=checkpoints
        )
        gradient_costs(
            td_obj, space, max(1, args.repeats // 2),
            f"time domain, 6 parameters, {duration:g} s, {checkpoints} checkpoints",
            forward_mode=False,  # diffrax's checkpointed adjoint is reverse-only
        )  # fmt: skip


def part_optimise(args):
    space = study.design_space(study.FULL_PARAMETERS)
    problem = an.DesignProblem(
        space,
        study.comfort_objective(study.FULL_SPEEDS, study.FULL_CASES),
        (study.hunting_margin(), an.static_deflection_limit(study.DEFLECTION_LIMIT)),
    )
    print(f"\noptimisation, 6 parameters, {args.steps} steps ({load()})")
    start = time.perf_counter()
    result = an.optimise(
        problem, args.steps, learning_rate=study.LEARNING_RATE, decay=study.DECAY,
        progress=False,
    )  # fmt: skip
    wall = time.perf_counter() - start
    steady = result.log[-1]["wall_s"] - result.log[0]["wall_s"]
    per_step = steady / (args.steps - 1)
    print(f"  wall time {wall:.1f} s (compilation and first step included); steps 2–"
          f"{args.steps}: {steady:.1f} s, {per_step:.2f} s a step ({load()})")  # fmt: skip
    print(f"  objective {result.initial_objective:.4f} -> {result.objective:.4f}; feasible "
          f"{result.feasible}; constraints {json.dumps(result.constraints)}")  # fmt: skip


def part_compile(args):
    """First calls (compilation) of the study problem's objective and constraints, run in
    two threads as `optimise` does, then a second call of each."""
    space = study.design_space(study.FULL_PARAMETERS)
    problem = an.DesignProblem(
        space,
        study.comfort_objective(study.FULL_SPEEDS, study.FULL_CASES),
        (study.hunting_margin(), an.static_deflection_limit(study.DEFLECTION_LIMIT)),
    )
    x = np.asarray(space.initial_values())
    print(f"\nfirst calls, 6 parameters ({load()})")
    times = {}

    def first_constraints():
        start = time.perf_counter()
        problem.constraint_values(x)
        times["constraints"] = time.perf_counter() - start

    thread = threading.Thread(target=first_constraints)
    start = time.perf_counter()
    thread.start()
    problem.objective_and_gradient(x)
    times["objective"] = time.perf_counter() - start
    thread.join()
    both = time.perf_counter() - start
    again = {}
    for name, call in (("objective", problem.objective_and_gradient),
                       ("constraints", problem.constraint_values)):  # fmt: skip
        start = time.perf_counter()
        call(x)
        again[name] = time.perf_counter() - start
    print(f"  objective + gradient: first call {times['objective']:.1f} s, then "
          f"{again['objective']:.2f} s; constraints (hunting margin, deflection): first call "
          f"{times['constraints']:.1f} s, then {again['constraints']:.2f} s; both first "
          f"calls together {both:.1f} s ({load()})")  # fmt: skip


def memory_child(duration, gradient):
    """Run in a child process: one time-domain (value and) gradient, print peak RSS."""
    space = study.design_space(study.FULL_PARAMETERS)
    track, _ = c6.sampled_track("combined", SPEED, duration)
    objective = an.TimeDomainComfort([SPEED], [track], duration, checkpoints=1024)
    x = jnp.asarray(space.initial_values())
    if gradient:
        fn = eqx.filter_jit(lambda o, u: jax.value_and_grad(lambda w: o(space.apply(w)))(u))
    else:
        fn = eqx.filter_jit(lambda o, u: o(space.apply(u)))
    start = time.perf_counter()
    out = jax.block_until_ready(fn(objective, x))
    wall = time.perf_counter() - start
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2  # KiB on Linux
    value = out[0] if gradient else out
    print(json.dumps({"peak_rss_gib": rss, "wall_s": wall, "objective": float(value)}))


def part_memory(args):
    for gradient in (False, True):
        before = load()
        cmd = [sys.executable, __file__, "--part", "memory-child", "--memory-seconds",
               str(args.memory_seconds)] + (["--gradient"] if gradient else [])  # fmt: skip
        out = subprocess.run(cmd, capture_output=True, text=True, check=True)
        data = json.loads(out.stdout.strip().splitlines()[-1])
        what = "value + gradient" if gradient else "forward only"
        print(f"\ntime domain {args.memory_seconds:g} s, {what}, 1024 checkpoints ({before})")
        print(f"  peak RSS {data['peak_rss_gib']:.2f} GiB, wall {data['wall_s']:.1f} s "
              f"(compilation included), N_MV objective {data['objective']:.4f}")  # fmt: skip


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--part",
        choices=("all", "gradient", "optimise", "compile", "memory", "memory-child"),
        default="all",
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--td-seconds", type=float, default=10.0)
    parser.add_argument(
        "--domains", default="frequency,time", help="--part gradient: frequency, time or both"
    )
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--memory-seconds", type=float, default=305.0)
    parser.add_argument("--gradient", action="store_true")
    args = parser.parse_args()
    if args.part == "memory-child":
        memory_child(args.memory_seconds, args.gradient)
        return
    print(f"jax {jax.__version__}, {load()}")
    if args.part in ("all", "gradient"):
        part_gradient(args)
    if args.part in ("all", "optimise"):
        part_optimise(args)
    if args.part == "compile":
        part_compile(args)
    if args.part in ("all", "memory"):
        part_memory(args)


if __name__ == "__main__":
    main()
