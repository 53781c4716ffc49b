"""`jaxrail plot`: figures (PNG and PDF) drawn from saved results alone.

Reads a `sweep.nc` / `run.nc` written by `jaxrail sweep` / `jaxrail run` (or any NetCDF
file of that layout: grid axes as dimensions, per-case metrics marked `kind = "metric"`,
histories over `time`) and draws, with units from the file's attributes:

- each metric against the first grid axis, one line per value of the second (other axes
  at their first value, said in the title);
- the first saved history (the contact force when there is one) against time for a few
  cases spread over the grid.

The folders of the analysis commands are drawn from their CSV files: `jaxrail stability`
(`root_locus.csv`, `critical_speeds.csv`: Re λ of every mode against speed per case, the
critical speeds marked), `jaxrail comfort` (`comfort.csv`: N_MV against speed per floor
point, one panel per track case, the EN 12299 class bounds) and `jaxrail optimise`
(`trajectory.csv`: the objective and the parameters, relative to their start, per step).

Cases whose solve failed are left out of the lines and counted in the titles. Limit lines
(Y/Q, Prud'homme's track-shift force, the EN 12299 comfort classes) are drawn on a metric
or history whose name or `limit` attribute `jaxrail.metrics.limit_lines` recognises, from
the same values the studies check against; a Prud'homme line needs the static axle load in
N as a `static_axle_load_N` attribute of the variable or the file.
"""

import textwrap
from pathlib import Path
from typing import Any

import numpy as np

MAX_LINES = 8
MAX_PANELS = 4


NETCDF_NAMES = ("sweep.nc", "run.nc")


def _find(path: Path) -> Path:
    if path.is_file():
        return path
    for name in NETCDF_NAMES:
        if (path / name).exists():
            return path / name
    raise FileNotFoundError(
        f"{path}: no sweep.nc or run.nc, nor an analysis command's "
        f"{', '.join(CSV_FIGURES)} (give the results folder or a file)"
    )


def _label(ds, name: str) -> str:
    unit = ds[name].attrs.get("units", "")
    return f"{name} ({unit})" if unit and unit != "-" else name


def _pick_extra(da, keep: tuple[str, ...]):
    """Reduce the extra axes of `da` (beyond `keep`) to the label with the largest value."""
    note = []
    for dim in [d for d in da.dims if d not in keep]:
        peak = np.abs(da).max(dim=[d for d in da.dims if d != dim])
        i = int(np.nanargmax(peak.values))
        label = da[dim].values[i] if dim in da.coords else i
        da = da.isel({dim: i})
        note.append(f"{dim} {label}")
    return da, note


def draw_limits(ax, ds, name: str, scale: float = 1.0) -> list:
    """Draw the limit lines of variable `name` of `ds` on `ax` (values times `scale`, the
    factor the data were drawn with); returns the `Line2D`s, each with gid `limit`."""
    from .metrics import limit_lines

    attrs = {k: ds.attrs[k] for k in ("static_axle_load_N",) if k in ds.attrs}
    attrs.update(ds[name].attrs)
    drawn = []
    for k, line in enumerate(limit_lines(name, attrs)):
        # safety limits dashed (the first, the binding one, in red); class boundaries dotted
        boundary = line.kind == "nmv_comfort_classes"
        colour = "0.45" if boundary or k > 0 else "C3"
        drawn.append(
            ax.axhline(
                line.value * scale, color=colour, ls=":" if boundary else "--", lw=0.9,
                label=line.label, gid="limit",
            )
        )  # fmt: skip
    return drawn


def _save(fig, out: Path, stem: str) -> list[Path]:
    paths = [out / f"{stem}.png", out / f"{stem}.pdf"]
    fig.savefig(paths[0], dpi=150)
    fig.savefig(paths[1])
    return paths


def plot_results(results: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Draw the figures of a results folder (or NetCDF file) into `out_dir` (default:
    `<results>/figures`); returns the files written (a PNG and a PDF per figure)."""
    import xarray as xr

    folder = Path(results)
    drawers = [(name, draw) for name, draw in CSV_FIGURES.items() if (folder / name).is_file()]
    if folder.is_dir() and drawers and not any((folder / n).exists() for n in NETCDF_NAMES):
        out = Path(out_dir) if out_dir is not None else folder / "figures"
        out.mkdir(parents=True, exist_ok=True)
        written: list[Path] = []
        for name, draw in drawers:
            stem, fig = draw(folder, _read_csv(folder / name))
            written += _save(fig, out, stem)
        return written
    source = _find(folder)
    out = Path(out_dir) if out_dir is not None else source.parent / "figures"
    out.mkdir(parents=True, exist_ok=True)
    ds = xr.load_dataset(source, engine="h5netcdf")
    title = ds.attrs.get("config_name") or ds.attrs.get("model", source.stem)
    written: list[Path] = []
    for name, fig in metric_figures(ds, title).items():
        written += _save(fig, out, name)
    history = history_figure(ds, title)
    if history is not None:
        written += _save(history[1], out, f"history_{history[0]}")
    return written


def _failed(ds) -> tuple[tuple[str, ...], np.ndarray, str]:
    axes = tuple(ds["solver_result"].dims)
    failed = np.asarray(ds["solver_result"].values) != 0
    n_failed = int(failed.sum())
    return axes, failed, (f"; {n_failed} failed cases not drawn" if n_failed else "")


def metric_figures(ds, title: str = "") -> dict[str, Any]:
    """One `matplotlib.figure.Figure` per metric (`kind = "metric"`) of the results `ds`,
    by metric name: the metric against the first grid axis, with its limit lines."""
    import xarray as xr
    from matplotlib.figure import Figure

    axes, failed, failed_note = _failed(ds)
    varying = [a for a in axes if ds.sizes[a] > 1]
    numeric = [a for a in varying if np.issubdtype(ds[a].dtype, np.number)]
    x_axis = numeric[0] if numeric else (varying[0] if varying else None)
    others = [a for a in varying if a != x_axis]
    line_axis = others[0] if others else None
    panel_axis = others[1] if len(others) > 1 and ds.sizes[others[1]] <= MAX_PANELS else None
    fixed = {a: 0 for a in axes if a not in (x_axis, line_axis, panel_axis)}
    fixed_note = ", ".join(f"{a} = {_fmt(ds[a].values[0])}" for a in fixed if ds.sizes[a] > 1)
    figures: dict[str, Any] = {}
    if x_axis is None:
        return figures
    mask = xr.DataArray(~failed, dims=axes)
    panels = range(ds.sizes[panel_axis]) if panel_axis else [None]
    for name in [v for v in ds.data_vars if ds[v].attrs.get("kind") == "metric"]:
        da, note = _pick_extra(ds[name].where(mask), axes)
        da = da.isel(fixed)
        fig = Figure(figsize=(4.2 * len(panels) + 1.0, 4.2), layout="constrained")
        for p, panel in enumerate(panels):
            ax = fig.add_subplot(1, len(panels), p + 1)
            part = da.isel({panel_axis: panel}) if panel_axis else da
            lines = range(ds.sizes[line_axis]) if line_axis else [None]
            for k in list(lines)[:MAX_LINES]:
                line = part.isel({line_axis: k}) if line_axis else part
                label = f"{line_axis} = {_fmt(ds[line_axis].values[k])}" if line_axis else None
                ax.plot(ds[x_axis].values, line.values, "o-", ms=3, label=label)
            limits = draw_limits(ax, ds, name)
            ax.set_xlabel(_label(ds, x_axis))
            ax.set_ylabel(_label(ds, name))
            if panel_axis:
                ax.set_title(f"{panel_axis} = {_fmt(ds[panel_axis].values[panel])}", fontsize=9)
            if line_axis or limits:
                ax.legend(fontsize=7)
            ax.grid(alpha=0.3)
        extra = "; ".join([*note, fixed_note] if fixed_note else note)
        heading = f"{title}: {name}" + (f" ({extra})" if extra else "") + failed_note
        fig.suptitle(textwrap.fill(heading, 90), fontsize=9)
        figures[name] = fig
    return figures


def history_figure(ds, title: str = "") -> tuple[str, Any] | None:
    """`(name, Figure)` of the first saved history of `ds` (the contact force when there is
    one) against time for a few cases spread over the grid, with its limit lines; `None`
    when nothing was saved over time."""
    from matplotlib.figure import Figure

    axes, failed, failed_note = _failed(ds)
    histories = [v for v in ds.data_vars if "time" in ds[v].dims]
    if not histories:
        return None
    name = "contact_force" if "contact_force" in histories else histories[0]
    unit = ds[name].attrs.get("units", "")
    scale, unit = (1e-3, "kN") if unit == "N" else (1.0, unit)
    flat_cases = [
        i
        for i in range(int(np.prod([ds.sizes[a] for a in axes], dtype=int)))
        if not failed.reshape(-1)[i]
    ]
    chosen = (
        [
            flat_cases[int(round(j))]
            for j in np.linspace(0, len(flat_cases) - 1, min(6, len(flat_cases)))
        ]
        if flat_cases
        else []
    )
    fig = Figure(figsize=(6.0, 4.2), layout="constrained")
    ax = fig.add_subplot()
    note: list[str] = []
    for i in dict.fromkeys(chosen):
        index = (
            dict(zip(axes, np.unravel_index(i, tuple(ds.sizes[a] for a in axes)), strict=True))
            if axes
            else {}
        )
        da, note = _pick_extra(ds[name].isel(index), ("time",))
        label = ", ".join(f"{a} = {_fmt(ds[a].values[j])}" for a, j in index.items())
        ax.plot(ds["time"].values * 1e3, da.values * scale, lw=1, label=label or None)
    limits = draw_limits(ax, ds, name, scale)
    ax.set_xlabel("time (ms)")
    ax.set_ylabel(f"{name} ({unit})" if unit else name)
    heading = f"{title}: {name}" + (f" ({'; '.join(note)})" if note else "") + failed_note
    ax.set_title(textwrap.fill(heading, 80), fontsize=9)
    if axes or limits:
        ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return name, fig


def _fmt(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float | np.floating) else str(value)


# --- the analysis commands' CSV files ------------------------------------------------------


def _read_csv(path: Path) -> list[dict[str, str]]:
    import csv

    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _float(text: str | None) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return float("nan")


def _case_label(row: dict[str, str], skip: tuple[str, ...]) -> str:
    """The grid values of a row (the columns before `skip`'s first), or `case N`."""
    keys = list(row)
    grid = keys[1 : keys.index(skip[0])] if skip[0] in keys else []
    text = ", ".join(f"{k} {row[k]}" for k in grid)
    return text or f"case {row.get('case', '')}"


def root_locus_figure(folder: Path, rows: list[dict[str, str]]):
    """Re λ of every mode against speed, a colour per case, each case's critical speed a
    dashed vertical line (from `critical_speeds.csv` when present)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    cases = list(dict.fromkeys(r["case"] for r in rows))[:MAX_LINES]
    critical = {}
    if (folder / "critical_speeds.csv").is_file():
        critical = {r["case"]: r for r in _read_csv(folder / "critical_speeds.csv")}
    for k, case in enumerate(cases):
        mine = [r for r in rows if r["case"] == case]
        label = _case_label(mine[0], ("speed_kmh",))
        ax.plot([_float(r["speed_kmh"]) for r in mine], [_float(r["real_per_s"]) for r in mine],
                ".", ms=2.5, color=f"C{k}", label=label)  # fmt: skip
        v_cr = _float(critical.get(case, {}).get("critical_speed_kmh"))
        if np.isfinite(v_cr):
            ax.axvline(v_cr, color=f"C{k}", ls="--", lw=0.9, label=f"V_cr {v_cr:.1f} km/h")
    ax.axhline(0.0, color="0.3", lw=0.8)
    ax.set_xlabel("speed (km/h)")
    ax.set_ylabel("Re λ (1/s)")
    real = np.array([_float(r["real_per_s"]) for r in rows]) if rows else np.zeros(1)
    # the stiff modes (Re λ of −10³ 1/s and below) would hide the crossing
    low, high = max(np.nanmin(real), -20.0), np.nanmax(real)
    ax.set_ylim(low, high + 0.1 * (high - low))
    ax.set_title("root locus: growth rate of every mode")
    ax.legend(fontsize=7)
    return "root_locus", fig


def comfort_figure(folder: Path, rows: list[dict[str, str]]):
    """EN 12299 N_MV against speed per floor point, one panel per track case, with the
    comfort-class bounds of `jaxrail.metrics` (failed cases left out)."""
    import matplotlib.pyplot as plt

    from .metrics import limit_lines

    track_cases = list(dict.fromkeys(r["case"] for r in rows))[:MAX_PANELS]
    fig, axes = plt.subplots(
        1, len(track_cases), figsize=(4.2 * len(track_cases), 4), squeeze=False,
        layout="constrained", sharey=True,
    )  # fmt: skip
    failed = {(r["case"], r["speed_kmh"]) for r in rows if r.get("status", "ok") != "ok"}
    for ax, track_case in zip(axes[0], track_cases, strict=False):
        mine = [r for r in rows if r["case"] == track_case and r.get("status", "ok") == "ok"]
        for k, position in enumerate(dict.fromkeys(r["position"] for r in mine)):
            points = sorted(
                (_float(r["speed_kmh"]), _float(r["nmv"]))
                for r in mine
                if r["position"] == position
            )
            ax.plot(*zip(*points, strict=True), "o-", ms=3, color=f"C{k}", label=position)
        for line in limit_lines("nmv", {"limit": "nmv_comfort_classes"}):
            ax.axhline(line.value, color="0.45", ls=":", lw=0.9, gid="limit")
        lost = sum(1 for c, _ in failed if c == track_case)
        ax.set_title(f"{track_case}" + (f" ({lost} failed cases left out)" if lost else ""))
        ax.set_xlabel("speed (km/h)")
    axes[0, 0].set_ylabel("N_MV (-)")
    axes[0, 0].legend(fontsize=7)
    return "nmv", fig


def trajectory_figure(folder: Path, rows: list[dict[str, str]]):
    """The optimisation's objective and its parameters (relative to their start) per step."""
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, layout="constrained")
    steps = [_float(r["step"]) for r in rows]
    top.plot(steps, [_float(r["objective_nmv"]) for r in rows], "o-", ms=3)
    top.set_ylabel("objective N_MV (-)")
    skip = ("step", "objective_nmv", "lagrangian", "wall_s")
    parameters = [
        k for k in rows[0] if k not in skip and not k.startswith(("g_", "multiplier_"))
    ] if rows else []  # fmt: skip
    for k, name in enumerate(p for p in parameters if "_per_" in p):  # kN/m, kN s/m
        values = np.array([_float(r[name]) for r in rows])
        bottom.plot(steps, values / values[0], "-", color=f"C{k}", label=name)
    bottom.set_xlabel("step")
    bottom.set_ylabel("parameter / start value")
    bottom.legend(fontsize=7)
    return "trajectory", fig


CSV_FIGURES = {
    "root_locus.csv": root_locus_figure,
    "comfort.csv": comfort_figure,
    "trajectory.csv": trajectory_figure,
}
