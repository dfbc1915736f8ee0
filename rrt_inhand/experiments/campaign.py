"""Monte Carlo campaigns: execute one plan on the simulated robot over its uncertainty box.

``run_campaign(plan_dict, out_dir, CampaignConfig(draws=N, engine="local"|"dask", ...))``
draws the true parameters of the plan's scenario from its uncertainty box
(:func:`contact_modes.cones.uncertainty_dims`, :func:`contact_modes.cones.param_batch`): first
the ``2^D`` vertices (in :func:`contact_modes.cones.box_vertices` order), then uniform draws,
executes the plan on the MuJoCo robot for each and writes

- ``draws.parquet`` (``draws.csv`` without pyarrow): one row per draw (:data:`ROW_DOC`);
- ``summary.json``: engine, draws, success rate, counts by outcome, wall time, draws/s,
  package versions, whether the run was interrupted;
- ``success_box.png``: success over the box, one panel per pair of box dimensions.

Draw ``i`` depends only on ``(seed, i)``: its generator is child ``i`` of
``numpy.random.SeedSequence(seed).spawn(draws)`` (child ``i`` is the same for any ``draws``), so
the rows are identical for either engine, any worker count and any completion order. Workers
get only plain dicts (the plan JSON dict and one draw's parameters) and rebuild the scenario and
the MuJoCo model themselves.

Finished rows are appended to ``draws.partial.jsonl`` as they arrive; a ``KeyboardInterrupt``
(Ctrl-C) cancels the pending draws (and, for the dask engine, shuts the cluster down) and the
finished rows are written as on a complete run, with ``"interrupted": true`` in the summary.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import platform
import signal
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contact_modes.cones import param_batch, uncertainty_dims
from contact_modes.errors import ContactModesError
from contact_modes.geometry import rot
from contact_modes.kinematics import solve_origin
from rrt_inhand.errors import RobotError, RrtInhandError, UsageError
from rrt_inhand.formats.files import atomic_write
from rrt_inhand.formats.scenario import scenario_from_dict

__all__ = [
    "ENGINES",
    "MAX_DRAWS",
    "MAX_WORKERS",
    "CampaignConfig",
    "DrawSpec",
    "draw_spec",
    "draw_specs",
    "read_rows",
    "run_campaign",
    "mode_kept",
    "run_draw",
    "sim_parameters",
]

ENGINES = ("local", "dask")
MAX_DRAWS = 100_000  # rows are kept in memory until the end (about 1 kB each)
MAX_WORKERS = 64
ROBOTS = ("sim",)
SCHEDULER_TIMEOUT = "10s"  # connecting to a running scheduler
DASK_WINDOW_MIN, DASK_WINDOW_PER_WORKER = 64, 8  # draws in flight: max(MIN, PER * workers)

ROW_DOC = {
    "draw": "draw index (0 .. draws-1; the first 2^D are the box vertices)",
    "kind": "'vertex' or 'uniform'",
    "seed": "first 32-bit word of the draw's SeedSequence state (a fingerprint: the draw "
            "itself is SeedSequence(campaign seed, spawn_key=(draw,)))",
    "z.<key>[<i>]": "box coordinate in [-1, 1] of each uncertain parameter component",
    "true.<key>[<i>]": "the simulated (true) value of that component (SI: m, kg, N, -)",
    "outcome": "the executor's outcome (success, mode_broken, fault, ...; 'error' if the draw "
               "raised something else)",
    "reason": "the executor's reason (one line)",
    "contact_slip_m": "largest slip of an environment contact against the plan (m)",
    "separation_m": "largest gap of an environment contact (m, > 0 apart)",
    "angle_error_deg": "final object angle minus the planned one (deg)",
    "in_hand_slip_x_m, in_hand_slip_y_m": "measured in-hand slip of the grasp, object frame (m)",
    "in_hand_slip_error_m": "|measured - planned in-hand slip| (m)",
    "setpoints_sent, setpoints_total": "setpoints streamed before the end or the stop; in all",
    "mode_kept": "the mode held over the whole plan (mode_kept(); None: object not observed)",
}

Progress = Callable[[int, int, str], None]


@dataclass(frozen=True)
class CampaignConfig:
    """What to run: ``draws`` (1 .. MAX_DRAWS), ``engine`` ("local" in-process or "dask"),
    ``workers`` (dask LocalCluster worker processes, 1 thread each; 1 .. MAX_WORKERS),
    ``scheduler`` (address of a running dask scheduler, e.g. ``tcp://10.0.0.5:8786``; then no
    LocalCluster is started), ``seed`` (0 .. 2^32-1), ``robot`` ("sim")."""

    draws: int
    engine: str = "local"
    workers: int = 1
    scheduler: str | None = None
    seed: int = 0
    robot: str = "sim"

    def __post_init__(self) -> None:
        if not (isinstance(self.draws, int) and 1 <= self.draws <= MAX_DRAWS):
            raise UsageError(f"draws must be a whole number in [1, {MAX_DRAWS}], got {self.draws!r}")
        if self.engine not in ENGINES:
            raise UsageError(f"engine must be one of {ENGINES}, got {self.engine!r}")
        if not (isinstance(self.workers, int) and 1 <= self.workers <= MAX_WORKERS):
            raise UsageError(f"workers must be in [1, {MAX_WORKERS}], got {self.workers!r}")
        if self.scheduler is not None and self.engine != "dask":
            raise UsageError("a scheduler address needs engine 'dask'")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**32):
            raise UsageError(f"seed must be in [0, 2^32 - 1], got {self.seed!r}")
        if self.robot not in ROBOTS:
            raise UsageError(f"robot must be one of {ROBOTS}, got {self.robot!r}")


@dataclass(frozen=True)
class DrawSpec:
    """One draw: its index, kind, box coordinates ``z`` (each in [-1, 1]) and seed word."""

    index: int
    kind: str
    z: tuple[float, ...]
    seed: int

    def __post_init__(self) -> None:
        if self.kind not in ("vertex", "uniform"):
            raise ValueError(f"DrawSpec.kind must be 'vertex' or 'uniform', got {self.kind!r}")
        if any(not (-1.0 <= v <= 1.0) for v in self.z):
            raise ValueError(f"DrawSpec.z must lie in [-1, 1], got {self.z}")

    def to_dict(self) -> dict:
        return {"index": self.index, "kind": self.kind, "z": list(self.z), "seed": self.seed}


def dim_names(scenario: Mapping) -> list[str]:
    """``"<key>[<i>]"`` for every dimension of the scenario dict's uncertainty box."""
    return [f"{d.key}[{d.index}]" for d in uncertainty_dims(scenario_from_dict(scenario))]


def draw_spec(n_dims: int, index: int, seed: int) -> DrawSpec:
    """Draw ``index`` of a campaign over a ``n_dims``-D box: vertex ``index`` while
    ``index < 2^n_dims``, else uniform from child ``index`` of ``SeedSequence(seed)``
    (``SeedSequence(seed, spawn_key=(index,))`` is ``SeedSequence(seed).spawn(N)[index]`` for
    any ``N > index``)."""
    ss = np.random.SeedSequence(seed, spawn_key=(index,))
    word = int(ss.generate_state(1)[0])
    if n_dims > 0 and index < 2**n_dims:
        # box_vertices order (itertools.product over (-1, +1)): bit d of index, MSB first
        z = tuple(1.0 if (index >> (n_dims - 1 - d)) & 1 else -1.0 for d in range(n_dims))
        return DrawSpec(index, "vertex", z, word)
    z = np.random.default_rng(ss).uniform(-1.0, 1.0, n_dims)
    return DrawSpec(index, "uniform", tuple(float(v) for v in z), word)


def draw_specs(n_dims: int, draws: int, seed: int) -> list[DrawSpec]:
    """The campaign's draws: the ``2^n_dims`` box vertices first, then uniform draws, each
    from its own child of ``SeedSequence(seed).spawn(draws)`` (:func:`draw_spec`)."""
    return [draw_spec(n_dims, i, seed) for i in range(draws)]


def sim_parameters(scenario: Mapping, start: Mapping, z) -> tuple[dict, dict, dict]:
    """The true parameters at box coordinates ``z`` of the plan's scenario dict:
    (SimOptions keyword arguments, the true scenario dict for the simulator, the true value of
    every box component by :func:`dim_names`). ``start`` is the plan's start (``angle`` rad,
    ``grasp`` and ``gripper_world`` m): grasp offsets are added to its grasp estimate (object
    frame); grip-force and object-vertex uncertainty change the scenario handed to the
    simulator, and a moved vertex re-seats the object on the start mode's contacts
    (:func:`_object_shift`, SimOptions ``object_shift``)."""
    start_grasp = start["grasp"]
    scn = scenario_from_dict(scenario)
    dims = uncertainty_dims(scn)
    pb = param_batch(scn, np.asarray(z, dtype=float).reshape(1, len(dims)))
    names = dim_names(scenario)
    grasp = np.asarray(start_grasp, dtype=float) + pb.grasp_off[0]
    options: dict = {"true_grasp": (float(grasp[0]), float(grasp[1])),
                     "true_com": (float(pb.com[0, 0]), float(pb.com[0, 1])),
                     "true_mass": float(pb.mass[0])}
    friction = {s.name: float(pb.surf_mu[0, k]) for k, s in enumerate(scn.surfaces)}
    friction.update({c.name: float(pb.corner_mu[0, k]) for k, c in enumerate(scn.corners)})
    true_scn = json.loads(json.dumps(scenario))
    values: dict = {}
    for j, d in enumerate(dims):
        dz = float(z[j]) * d.half_width
        if d.key == "grasp.position":
            values[names[j]] = float(grasp[d.index])
        elif d.key == "object.com":
            values[names[j]] = float(pb.com[0, d.index])
        elif d.key == "object.mass":
            values[names[j]] = float(pb.mass[0])
        elif d.key == "grasp.friction":
            friction["grasp"] = max(scn.grasp.friction + dz, 0.0)
            values[names[j]] = friction["grasp"]
        elif d.key == "grasp.force":
            true_scn["grasp"]["force"] = max(scn.grasp.force + dz, 1e-9)
            values[names[j]] = true_scn["grasp"]["force"]
        elif d.key.startswith("object.vertices."):
            v = int(d.key.split(".")[2])
            true_scn["object"]["vertices"][v][d.index] = float(pb.verts[0, v, d.index])
            values[names[j]] = true_scn["object"]["vertices"][v][d.index]
        elif d.key.startswith(("surfaces.", "corners.")):
            values[names[j]] = friction[d.key.split(".")[1]]
        else:  # pragma: no cover - param_batch knows no other keys either
            raise UsageError(f"uncertainty.{d.key}: the campaign cannot simulate this parameter")
    options["true_friction"] = friction
    if true_scn["object"]["vertices"] != scenario["object"]["vertices"]:
        options["object_shift"] = _object_shift(scn, scenario_from_dict(true_scn), start)
    return options, true_scn, values


def _object_shift(scn, true_scn, start: Mapping) -> tuple[float, float]:
    """World shift (m) of the object's start origin when its polygon is ``true_scn``'s instead
    of the plan's: both origins solved against the start mode's contacts at the start angle,
    from the plan's origin (the gripper minus the rotated grasp estimate) as the guess for what
    the contacts leave free. The palm moves with the object (it holds it at the true grasp),
    so the gripper's offset from the robot's belief grows by the same shift."""
    a = float(start["angle"])
    o_plan = np.asarray(start["gripper_world"], dtype=float) - rot(a) @ np.asarray(
        start["grasp"], dtype=float)
    guess = (float(o_plan[0]), float(o_plan[1]))
    d = solve_origin(true_scn, a, scn.mode, guess) - solve_origin(scn, a, scn.mode, guess)
    return float(d[0]), float(d[1])


def _opt(v, scale: float = 1.0):
    return None if v is None or not math.isfinite(v) else float(v) * scale


def _row(spec: DrawSpec, names: list[str], values: dict, report, outcome: str,
         reason: str) -> dict:
    row: dict = {"draw": spec.index, "kind": spec.kind, "seed": spec.seed}
    for name, zj in zip(names, spec.z, strict=True):
        row[f"z.{name}"] = zj
    for name in names:
        row[f"true.{name}"] = values.get(name)
    row["outcome"] = outcome
    row["reason"] = reason.splitlines()[0] if reason else ""
    r = report
    row["contact_slip_m"] = _opt(getattr(r, "max_slip", None))
    row["separation_m"] = _opt(getattr(r, "max_gap", None))
    row["angle_error_deg"] = _opt(getattr(r, "angle_error", None), 180.0 / math.pi)
    slip = getattr(r, "in_hand_slip", None)
    planned = getattr(r, "planned_in_hand_slip", None)
    row["in_hand_slip_x_m"] = None if slip is None else float(slip[0])
    row["in_hand_slip_y_m"] = None if slip is None else float(slip[1])
    row["in_hand_slip_error_m"] = (None if slip is None or planned is None else
                                   float(math.dist(slip, planned)))
    row["setpoints_sent"] = int(getattr(r, "setpoints_sent", 0) or 0)
    row["setpoints_total"] = int(getattr(r, "setpoints_total", 0) or 0)
    row["mode_kept"] = mode_kept(row)
    return row


def mode_kept(row: Mapping) -> bool | None:
    """Did the contact mode hold over the whole plan? True when every setpoint was sent, the
    object was observed and the outcome is not ``mode_broken`` (whatever the executor then
    says about the task: ``success``, ``task_missed``, ...); None when the robot observed no
    object; False otherwise (broken, stopped, refused, faulted)."""
    if row["outcome"] == "mode_broken":
        return False
    if row["setpoints_total"] == 0 or row["setpoints_sent"] < row["setpoints_total"]:
        return False
    if row["separation_m"] is None:
        return None
    return True


def run_draw(plan: Mapping, draw: Mapping, robot: str = "sim") -> dict:
    """Execute the plan dict ``plan`` for one draw (:meth:`DrawSpec.to_dict`) on a freshly
    built simulated robot; the row (:data:`ROW_DOC`). Plain dicts in and out: this is what
    a dask worker runs."""
    from rrt_inhand.execution import execute, open_driver

    spec = DrawSpec(int(draw["index"]), str(draw["kind"]), tuple(draw["z"]), int(draw["seed"]))
    scenario = plan["scenario"]
    names = dim_names(scenario)
    options, true_scn, values = sim_parameters(scenario, plan["start"], spec.z)
    if robot != "sim":
        raise UsageError(f"robot must be 'sim', got {robot!r}")
    driver = open_driver("sim", **options)
    try:
        # check=False: run_campaign ran the pre-flight check once for all draws
        report = execute(plan, true_scn, driver, check=False)
        return _row(spec, names, values, report, str(report.outcome), report.reason)
    except RrtInhandError as exc:  # a fault (RobotError), a refused plan, ...: its report
        rep = getattr(exc, "report", None)
        outcome = getattr(rep, "outcome", None) or (
            "fault" if isinstance(exc, RobotError) else "error")
        return _row(spec, names, values, rep, str(outcome), str(exc))
    except (ContactModesError, ValueError, ArithmeticError,
            LookupError) as exc:  # a draw the simulator cannot build, or a bug: keep going
        return _row(spec, names, values, None, "error", f"{type(exc).__name__}: {exc}")
    finally:
        driver.close()


# ------------------------------------------------------------------------------------------
# engines: iterators of finished rows, in completion order
# ------------------------------------------------------------------------------------------

def _local(plan: dict, specs: Iterable[DrawSpec], cfg: CampaignConfig) -> Iterator[dict]:
    for s in specs:
        yield run_draw(plan, s.to_dict(), cfg.robot)


@contextlib.contextmanager
def _workers_ignore_sigint():
    """Start worker processes with SIGINT ignored (they inherit the disposition): Ctrl-C in a
    terminal signals the whole process group, and the campaign (this process) is what handles
    it, by cancelling the draws and closing the cluster."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


@contextlib.contextmanager
def _dask_client(cfg: CampaignConfig, info: dict):
    """A dask Client: on a new LocalCluster of ``cfg.workers`` processes on 127.0.0.1, or on
    the scheduler at ``cfg.scheduler``; closed (and the cluster shut down) on exit."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise UsageError("engine 'dask' needs dask[distributed] (pip install "
                         "'rrt-inhand[campaign]')") from None
    import logging

    t0 = time.perf_counter()
    cluster = client = None
    try:
        if cfg.scheduler is None:
            with _workers_ignore_sigint(), warnings.catch_warnings():
                # the scheduler's HTTP server (health, metrics; the dashboard is off) moves to
                # a free port when 8787 is taken, and says so: not the user's concern
                warnings.filterwarnings("ignore", message=r"Port \d+ is already in use")
                cluster = LocalCluster(n_workers=cfg.workers, threads_per_worker=1,
                                       processes=True, host="127.0.0.1", dashboard_address=None,
                                       silence_logs=logging.ERROR)
            client = Client(cluster)
        else:
            try:
                client = Client(cfg.scheduler, timeout=SCHEDULER_TIMEOUT)
            except (OSError, TimeoutError) as exc:
                raise UsageError(f"--scheduler {cfg.scheduler!r}: cannot connect "
                                 f"({type(exc).__name__}: {exc})") from None
        info["workers"] = len(client.scheduler_info().get("workers", {}))
        info["startup_s"] = time.perf_counter() - t0
        yield client
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def _dask_rows(client, plan: dict, specs: Iterable[DrawSpec],
               cfg: CampaignConfig) -> Iterator[dict]:
    """One task per draw (the plan dict is scattered once), a bounded number in flight; rows
    as they finish. Closing the iterator cancels the draws not yet finished."""
    from dask.distributed import as_completed

    futures: dict = {}  # future -> draw index, at most `window` in flight
    try:
        plan_f = client.scatter(plan, broadcast=True)
        tag = f"{os.getpid()}-{time.time_ns()}"
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        window = max(DASK_WINDOW_MIN, DASK_WINDOW_PER_WORKER * n_workers)
        pending = iter(specs)

        def submit() -> object | None:
            s = next(pending, None)
            if s is None:
                return None
            f = client.submit(run_draw, plan_f, s.to_dict(), cfg.robot, pure=False,
                              key=f"campaign-draw-{s.index}-{tag}")
            futures[f] = s.index
            return f

        ac = as_completed([f for f in (submit() for _ in range(window)) if f is not None])
        for fut in ac:
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 - the worker's failure, named in one line
                raise RrtInhandError(
                    f"a dask worker failed on draw {futures.get(fut)}: {type(exc).__name__}: "
                    f"{exc} (workers need rrt-inhand with the 'sim' extra, the same version as "
                    "here)") from None
            del futures[fut]
            nxt = submit()
            if nxt is not None:
                ac.add(nxt)
            yield row
    finally:
        if futures:
            client.cancel(list(futures))


@contextlib.contextmanager
def _engine(cfg: CampaignConfig, info: dict):
    """A function ``(plan, specs) -> iterator of rows`` for the configured engine."""
    if cfg.engine == "local":
        yield lambda plan, specs: _local(plan, specs, cfg)
        return
    with _dask_client(cfg, info) as client:
        yield lambda plan, specs: _dask_rows(client, plan, specs, cfg)


# ------------------------------------------------------------------------------------------
# outputs
# ------------------------------------------------------------------------------------------

def _versions() -> dict:
    from importlib import metadata

    out = {"python": platform.python_version()}
    for pkg in ("rrt-inhand", "numpy", "mujoco", "dask", "distributed", "pyarrow", "matplotlib"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    return out


def _write_rows(out: Path, rows: list[dict]) -> Path:
    """``draws.parquet`` (pyarrow) or ``draws.csv``; the file written."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        pa = None
    if pa is not None:
        path = out / "draws.parquet"
        tmp = out / ".draws.parquet.tmp"
        table = pa.Table.from_pylist(rows) if rows else pa.table({"draw": pa.array([], pa.int64())})
        pq.write_table(table, tmp)
        os.replace(tmp, path)
        return path
    import csv
    import io

    path = out / "draws.csv"
    buf = io.StringIO()
    if rows:
        w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    atomic_write(path, buf.getvalue())
    return path


def read_rows(out_dir: str | Path) -> list[dict]:
    """The rows of a campaign's ``draws.parquet`` (or ``draws.csv``, values as strings)."""
    out = Path(out_dir)
    if (out / "draws.parquet").exists():
        import pyarrow.parquet as pq

        return pq.read_table(out / "draws.parquet").to_pylist()
    import csv

    with open(out / "draws.csv", newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def check_out_dir(out: Path) -> None:
    """Refuse an output directory that is a file or already holds a campaign."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} exists and is not a directory")
    for name in ("draws.parquet", "draws.csv", "summary.json", "draws.partial.jsonl"):
        if (out / name).exists():
            raise UsageError(f"--out {str(out)!r} already holds a campaign ({name}); "
                             "choose a new directory")
    parent = out if out.exists() else out.parent
    while not parent.exists():
        parent = parent.parent
    if not os.access(parent, os.W_OK):
        raise UsageError(f"--out {str(out)!r}: {str(parent)!r} is not writable")


def run_campaign(plan: Mapping, out_dir: str | Path, cfg: CampaignConfig,
                 progress: Progress | None = None) -> dict:
    """Run the campaign of ``plan`` (the plan JSON dict) and write ``out_dir``; the summary
    (also ``summary.json``). Ctrl-C stops it early and keeps the finished rows."""
    from rrt_inhand.execution.check import check_plan
    from rrt_inhand.formats.plan import plan_from_dict

    parsed = plan_from_dict(plan)
    out = Path(out_dir)
    check_out_dir(out)
    check_plan(parsed)  # the executor's pre-flight check, once: PlanRefused before any work
    plan = parsed.to_dict()  # plain JSON types only
    names = dim_names(plan["scenario"])
    if not names:
        raise UsageError("the plan's scenario has no uncertainty box ([uncertainty] is empty): "
                         "every draw would be the nominal one")
    specs = (draw_spec(len(names), i, cfg.seed) for i in range(cfg.draws))
    info: dict = {"workers": 1 if cfg.engine == "local" else cfg.workers}
    cb = progress or (lambda i, n, detail="": None)
    t0 = time.perf_counter()
    cb(0, cfg.draws, "starting")
    with _engine(cfg, info) as rows_of:
        out.mkdir(parents=True, exist_ok=True)
        journal = out / "draws.partial.jsonl"
        rows, counts, stop = _collect(rows_of(plan, specs), journal, cfg.draws, cb, t0)
        wall = time.perf_counter() - t0  # to the last row (not the cluster's shutdown)
        # written before the cluster shuts down: a second Ctrl-C there loses no rows
        summary = _finish(out, plan, cfg, names, rows, counts, stop, wall, info)
    if stop is not None and not isinstance(stop, KeyboardInterrupt):
        raise stop
    return summary


def _finish(out: Path, plan: dict, cfg: CampaignConfig, names: list[str], rows: list[dict],
            counts: dict[str, int], stop: BaseException | None, wall: float,
            info: dict) -> dict:
    """Write the rows, the figure and ``summary.json`` (removing the journal); the summary."""
    rows.sort(key=lambda r: r["draw"])
    rows_file = _write_rows(out, rows)
    half_widths = _half_widths(plan["scenario"])
    summary = {
        "engine": cfg.engine, "workers": info.get("workers"), "scheduler": cfg.scheduler,
        "robot": cfg.robot, "seed": cfg.seed, "draws": len(rows), "draws_requested": cfg.draws,
        "interrupted": isinstance(stop, KeyboardInterrupt),
        "failed": None if isinstance(stop, KeyboardInterrupt | None) else str(stop),
        "success_rate": (counts.get("success", 0) / len(rows)) if rows else None,
        "mode_kept_rate": (sum(r["mode_kept"] is True for r in rows) / len(rows)) if rows else None,
        "counts": dict(sorted(counts.items())),
        "vertex_draws": sum(1 for r in rows if r["kind"] == "vertex"),
        "box": dict(zip(names, half_widths, strict=True)),
        "wall_time_s": wall, "draws_per_s": len(rows) / wall if wall > 0 else None,
        "startup_s": info.get("startup_s", 0.0),
        "plan_robust": bool(plan.get("robust")), "scenario": plan["scenario"].get("name"),
        "rows_file": rows_file.name, "versions": _versions(),
        "figure": _figure(out, rows, names, half_widths),
    }
    atomic_write(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    (out / "draws.partial.jsonl").unlink(missing_ok=True)
    return summary


def _collect(rows_iter: Iterator[dict], journal: Path, n: int, cb: Progress,
             t0: float) -> tuple[list[dict], dict[str, int], BaseException | None]:
    """Gather the rows (appended to ``journal`` as they come) until the end, Ctrl-C or an
    engine failure; (rows, counts by outcome, the interrupt or failure or None)."""
    rows: list[dict] = []
    counts: dict[str, int] = {}
    stop: BaseException | None = None
    try:
        with open(journal, "a", encoding="utf-8") as fh:
            for row in rows_iter:
                rows.append(row)
                fh.write(json.dumps(row) + "\n")
                fh.flush()
                counts[row["outcome"]] = counts.get(row["outcome"], 0) + 1
                dt = time.perf_counter() - t0
                rate = len(rows) / dt if dt > 0 else 0.0
                eta = (n - len(rows)) / rate if rate > 0 else math.inf
                cb(len(rows), n, f"{_bar(len(rows), n)} success {counts.get('success', 0)}/"
                   f"{len(rows)}  {rate:.2f} draws/s  eta {eta:.0f} s")
    except (KeyboardInterrupt, RrtInhandError) as exc:
        stop = exc
    finally:
        close = getattr(rows_iter, "close", None)
        if close is not None:
            close()
    return rows, counts, stop


def _half_widths(scenario: Mapping) -> list[float]:
    return [d.half_width for d in uncertainty_dims(scenario_from_dict(scenario))]


def _bar(i: int, n: int, width: int = 20) -> str:
    k = int(width * i / n) if n else width
    return "[" + "#" * k + "." * (width - k) + "]"


def _figure(out: Path, rows: list[dict], names: list[str], half_widths: list[float]) -> str | None:
    """``success_box.png`` (see :mod:`.campaign_figure`); None without matplotlib or rows."""
    if not rows or len(names) < 1:
        return None
    try:
        from rrt_inhand.experiments.campaign_figure import success_figure
    except ImportError:
        return None
    fig = success_figure(rows, names, half_widths=half_widths)
    fig.savefig(out / "success_box.png", dpi=100)
    return "success_box.png"
