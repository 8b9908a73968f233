"""Sweeps: a grid of configs, each point a run of its own, and one table of their numbers.

A sweep varies dotted config keys over lists of values (``--set jet.width=10,14,20``)
around a base config, times a list of seeds. Every point ``(values, seed)`` is a serial
``granjet run`` in ``OUT/<key=value,...>/seed-<s>/`` (``OUT/seed-<s>/`` when nothing
is varied: replicas), so a sweep is resumable exactly as a run is: running the same
command again skips the analysed points, resumes the stopped ones from their
checkpoints, and starts the rest. Up to ``jobs`` points run at once, one core each.

A point that fails does not stop the sweep: the others go on, the table lists it with
``status = "failed"`` and its log, and the command exits non-zero naming it.

The table, ``OUT/sweep.csv`` and ``OUT/sweep.json``, has one row per point (the swept
keys under their dotted names, ``seed``, ``status``, and the headline numbers of the
point's summary with their block errors, wall time and atom-steps), and ``sweep.json``
also one row per grid point averaged over its seeds (:func:`granjet.studies.replicas.combine`'s
rule: mean, seed-to-seed standard deviation, error of the mean).
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

from granjet import config as config_mod
from granjet import log
from granjet.config import plan as plan_mod
from granjet import rundir
from granjet.errors import ConfigError, EngineError, arg
from granjet.files import read_json, write_json_atomic, write_text_atomic
from granjet.analysis.numbers import as_float, in_table
from granjet.rundir import provenance
from granjet.rundir.lock import die_with_parent

@dataclass(frozen=True)
class Point:
    """One run of a sweep: dotted keys set to values, and a seed."""

    values: tuple[tuple[str, object], ...]
    seed: int

    @property
    def slug(self) -> str:
        return ",".join(f"{k}={_show(v)}" for k, v in self.values) or "base"

    def run_dir(self, out: Path) -> Path:
        """``OUT/<key=value,...>/seed-<s>``; ``OUT/seed-<s>`` if nothing is varied (the
        layout of replicas)."""
        if not self.values:
            return Path(out) / f"seed-{self.seed}"
        return Path(out) / self.slug / f"seed-{self.seed}"

    def config(self, base: config_mod.Config) -> config_mod.Config:
        return base.replace(seed=self.seed, **dict(self.values), **{"run.ranks": 1})

    def canonical(self, base: config_mod.Config) -> "Point":
        """The same run named by what it changes from ``base`` only, keys sorted: points
        of several studies that are one config share one run directory."""
        def at(key):  # the attribute, not to_dict: a setting at its default may be left out
            node = base
            for part in key.split("."):
                node = getattr(node, part)
            return node

        kept = tuple(sorted((k, v) for k, v in self.values if at(k) != v))
        return Point(kept, self.seed)


#: settings that change when a run checkpoints, not what it computes (a serial run resumed
#: from any checkpoint is the run never stopped, bit for bit): a run made with another
#: value is the same point of a sweep (e.g. a long run adopted into ``granjet paper``'s pool)
HOW_NOT_WHAT = ("output.checkpoint_interval",)


def same_run(a: config_mod.Config, b: config_mod.Config) -> bool:
    """Whether configs ``a`` and ``b`` make the same run (:data:`HOW_NOT_WHAT` aside)."""
    def key(cfg):
        data = cfg.to_dict()
        for dotted in HOW_NOT_WHAT:
            section, name = dotted.split(".")
            data[section].pop(name)
        return data
    return key(a) == key(b)


def _show(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _parse_value(text: str):
    text = text.strip()
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_set(text: str, base: config_mod.Config) -> tuple[str, list]:
    """``"jet.width=10,14"`` -> ``("jet.width", [10, 14])``, each value validated."""
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or not key or not values.strip():
        raise ConfigError(f"--set {text!r}: must be KEY=V1,V2,... (e.g. jet.width=10,14,20)")
    if key in ("seed", "run.ranks"):
        raise ConfigError(f"--set {key}: not a sweep key (seeds come from --seeds, and "
                          "every point runs on one rank)")
    parsed = [_parse_value(v) for v in values.split(",")]
    if len(set(map(repr, parsed))) != len(parsed):
        raise ConfigError(f"--set {text!r}: a value is listed twice")
    for value in parsed:
        try:
            base.replace(**{key: value})
        except KeyError:
            raise ConfigError(f"--set {key}: unknown setting; `granjet config` lists them") \
                from None
    return key, parsed


def grid(sets: dict[str, list], seeds: Iterable[int]) -> list[Point]:
    """The product of the value lists, times the seeds (the seeds vary fastest)."""
    keys = list(sets)
    return [Point(tuple(zip(keys, combo)), seed)
            for combo in itertools.product(*(sets[k] for k in keys)) for seed in seeds]


def status(point: Point, out: Path) -> str:
    """``done`` (analysed), ``stopped`` (has a run.json), ``failed`` or ``todo``."""
    return run_status(point.run_dir(out))


def run_status(run_dir: Path) -> str:
    """:func:`status` of the point whose run directory is ``run_dir``."""
    if rundir.ANALYSIS in rundir.read_summary(run_dir):
        return "done"
    if _beside(run_dir, ".failed").exists():
        return "failed"
    return "stopped" if (run_dir / rundir.RUN_FILE).exists() else "todo"


def _beside(run_dir: Path, suffix: str) -> Path:
    """``.../seed-<s>`` -> ``.../seed-<s><suffix>``: a point's files beside its run dir."""
    return Path(run_dir).parent / f"{Path(run_dir).name}{suffix}"


def plan(base: config_mod.Config, points: list[Point], out: Path,
         throughput: float = plan_mod.THROUGHPUT, jobs: int = 1) -> dict:
    """The points, their status and predicted cost, without running anything."""
    rows = []
    for p in points:
        est = plan_mod.estimate(p.config(base), throughput)
        rows.append({"point": p.slug, "seed": p.seed, "status": status(p, out), **est})
    left = sum(r["predicted_seconds"] for r in rows if r["status"] != "done")
    longest = max([r["predicted_seconds"] for r in rows if r["status"] != "done"] or [0.0])
    return {"points": rows, "atom_steps": sum(r["atom_steps"] for r in rows),
            "predicted_seconds": max(left / max(1, jobs), longest), "jobs": jobs,
            "throughput": throughput}


#: the command that runs granjet in a point's process (this Python, this granjet)
GRANJET = (sys.executable, "-m", "granjet.cli")


def log_file(point: Point, out: Path) -> Path:
    """Where a point's ``granjet run`` writes its output: ``seed-<s>.log`` beside its run
    directory."""
    return _beside(point.run_dir(out), ".log")


def failed_file(point: Point, out: Path) -> Path:
    """The mark of a point whose last run failed, ``seed-<s>.failed`` (it names the exit
    status and the log)."""
    return _beside(point.run_dir(out), ".failed")


def prepare_points(base: config_mod.Config, points: list[Point], out: Path,
                   ranks: int = 1) -> list[tuple[Point, list[str]]]:
    """Write each point's config (``seed-<s>.toml`` beside its run directory, on ``ranks``
    ranks), forget its last failure, and return the points not yet analysed with the
    ``granjet`` arguments that start or resume them.

    Raises
    ------
    ConfigError
        If a run directory holds a run of another config.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    todo = []
    for p in points:
        run_dir = p.run_dir(out)
        run_dir.parent.mkdir(parents=True, exist_ok=True)
        path = run_dir.parent / f"seed-{p.seed}.toml"
        cfg = p.config(base)
        if ranks != 1:
            cfg = cfg.replace(**{"run.ranks": ranks})
        if (run_dir / rundir.CONFIG_FILE).exists() and \
                not same_run(config_mod.load(run_dir / rundir.CONFIG_FILE), cfg):
            raise ConfigError(f"{arg('out')} {out}: {run_dir} holds a run of another config; "
                              f"pick another {arg('out')} for this sweep")
        write_text_atomic(path, cfg.to_toml())
        failed_file(p, out).unlink(missing_ok=True)
        if status(p, out) == "done":
            continue
        if (run_dir / rundir.RUN_FILE).exists():
            cmd = ["run", "--resume", str(run_dir)]
        else:
            cmd = ["run", str(path), "--out", str(run_dir)]
        todo.append((p, cmd))
    return todo


def run_order(base: config_mod.Config, points: list[Point]) -> list[Point]:
    """The points by seed (every point's first seed before any second seed), the costliest
    first within a seed."""
    return sorted(points, key=lambda p: (p.seed,
                                         -plan_mod.estimate(p.config(base))["atom_steps"]))


#: the section whose settings change only how a run's dumps are analysed, not the run
ANALYSIS_ONLY = "analysis."


def trajectory_of(point: Point, base: config_mod.Config) -> Point | None:
    """The point whose run is ``point``'s trajectory when ``point`` changes only how the
    dumps are analysed (``analysis.*``: the deck, the packing and every step are the
    same): ``point`` without those changes. None if it changes none of them, or if the
    fields are binned during the run (``output.fields`` other than dumps)."""
    kept = tuple((k, v) for k, v in point.values if not k.startswith(ANALYSIS_ONLY))
    if len(kept) == len(point.values) or point.config(base).output.fields != "dumps":
        return None
    return Point(kept, point.seed).canonical(base)


def share_trajectory(point: Point, source: Point, base: config_mod.Config, out: Path) -> None:
    """``point``'s run directory from ``source``'s finished run: its dumps, ledger, target
    record, energy probe and tiles hard-linked (copied across file systems), its config,
    run.json and summary (without the analysis) saying ``point``'s config and the run they
    came from. Then ``granjet run --resume`` only analyses it."""
    src, dst = source.run_dir(out), point.run_dir(out)
    cfg = point.config(base)
    skip = {rundir.CONFIG_FILE, rundir.SUMMARY_FILE, rundir.RUN_FILE, rundir.FIELDS_FILE}
    for f in sorted(src.rglob("*")):
        rel = f.relative_to(src)
        if f.is_dir() or rel.parts[0] in ("figures", rundir.CHECKPOINTS_DIR) or \
                str(rel) in skip or f.name.startswith("."):
            continue
        (dst / rel).parent.mkdir(parents=True, exist_ok=True)
        (dst / rel).unlink(missing_ok=True)  # linked by a share killed before its run.json
        try:
            os.link(f, dst / rel)
        except OSError:
            shutil.copy2(f, dst / rel)
    record = provenance.record(cfg)
    meta = read_json(src / rundir.RUN_FILE, "run file")
    meta["provenance"] = {**meta.get("provenance", {}), **{k: record[k] for k in
                                                           ("config", "config_toml", "seed")}}
    summary = rundir.read_summary(src)
    summary.pop(rundir.ANALYSIS, None)
    summary.update({k: record[k] for k in ("config", "config_toml", "seed")},
                   trajectory_of=str(src.resolve()))
    write_text_atomic(dst / rundir.CONFIG_FILE, cfg.to_toml())
    write_json_atomic(dst / rundir.SUMMARY_FILE, summary)
    write_json_atomic(dst / rundir.RUN_FILE, meta)  # last: the run directory is whole


def run_points(base: config_mod.Config, points: list[Point], out: Path, jobs: int = 1,
               progress: Callable[[str], None] = log.info,
               label: str = "point", longest_first: bool = True) -> list[tuple[Point, str]]:
    """Run every point not yet analysed, up to ``jobs`` at once; see the module.

    ``longest_first``: in :func:`run_order` (a sweep stopped part-way has every point at
    its first seeds; the last to finish is a short one); False keeps the order of
    ``points`` (a priority order). A point that changes only the analysis of another
    point's run (:func:`trajectory_of`; a bin-size study) is not simulated again: once
    that run is done, it is analysed from its dumps (:func:`share_trajectory`).

    Returns the points that failed with their log files (the others are done).
    """
    out = Path(out)
    later = shared_points(base, points, out)
    failed = _run_queue(base, [p for p in points if p not in later], out, jobs, progress,
                        label, longest_first)
    return failed + analyse_shared(base, later, out, jobs, progress, label, longest_first)


def shared_points(base: config_mod.Config, points: list[Point], out: Path
                  ) -> dict[Point, Point]:
    """The points of ``points`` that are analysed from another point's run
    (:func:`trajectory_of`) because that run is among ``points`` or done, each with it."""
    later = {}
    for p in points:
        source = trajectory_of(p, base)
        if source is not None and (source in points or status(source, Path(out)) == "done"):
            later[p] = source
    return later


def analyse_shared(base: config_mod.Config, later: dict[Point, Point], out: Path,
                   jobs: int = 1, progress: Callable[[str], None] = log.info,
                   label: str = "point", longest_first: bool = True
                   ) -> list[tuple[Point, str]]:
    """Analyse each point of ``later`` (:func:`shared_points`) from its trajectory's
    finished run (:func:`share_trajectory`, then ``granjet run --resume``); a point whose
    trajectory did not finish fails, naming it. Returns the failed points with their logs."""
    out = Path(out)
    failed, ready = [], []
    for p, source in later.items():
        if status(p, out) != "done" and not (p.run_dir(out) / rundir.RUN_FILE).exists():
            if status(source, out) != "done":
                failed_file(p, out).write_text(f"its trajectory's run ({source.slug} seed "
                                               f"{source.seed}) did not finish\n")
                failed.append((p, str(log_file(source, out))))
                continue
            share_trajectory(p, source, base, out)
        ready.append(p)
    return failed + _run_queue(base, ready, out, jobs, progress, label, longest_first)


def _run_queue(base, points, out, jobs, progress, label, longest_first):
    """:func:`run_points` for points that each need a ``granjet run`` of their own."""
    todo = [(p, [*GRANJET, *cmd]) for p, cmd in prepare_points(base, points, out)]
    if longest_first:
        rank = {p: i for i, p in enumerate(run_order(base, [p for p, _ in todo]))}
        todo.sort(key=lambda item: rank[item[0]])
    if todo:
        progress(f"{len(todo)} of {len(points)} {label}s to run, {min(jobs, len(todo))} at once")
    running: list[tuple[Point, subprocess.Popen, float]] = []
    failed: list[tuple[Point, str]] = []
    try:
        while todo or running:
            while todo and len(running) < max(1, jobs):
                p, cmd = todo.pop(0)
                if status(p, out) == "done":
                    # finished meanwhile by another process (a `granjet run` of its
                    # config, another sweep on the pool): `granjet run` would refuse it
                    progress(f"{label} {p.slug} seed {p.seed}: done meanwhile, not run")
                    continue
                how = "resuming" if "--resume" in cmd else "starting"
                progress(f"{label} {p.slug} seed {p.seed}: {how}")
                with open(log_file(p, out), "ab") as fh:
                    proc = subprocess.Popen(cmd, stdout=fh, stderr=fh,
                                            preexec_fn=die_with_parent)
                running.append((p, proc, time.perf_counter()))
            time.sleep(0.5)
            for item in list(running):
                p, proc, t0 = item
                if proc.poll() is None:
                    continue
                running.remove(item)
                point_log = log_file(p, out)
                if proc.returncode != 0:
                    failed_file(p, out).write_text(
                        f"exit status {proc.returncode}; see {point_log.name}\n")
                    failed.append((p, str(point_log)))
                    progress(f"{label} {p.slug} seed {p.seed}: FAILED (exit status "
                             f"{proc.returncode}); see {point_log}")
                else:
                    progress(f"{label} {p.slug} seed {p.seed}: done in "
                             f"{time.perf_counter() - t0:.0f} s")
    except KeyboardInterrupt:
        for _, proc, _ in running:
            proc.send_signal(signal.SIGINT)
        for _, proc, _ in running:
            proc.wait()
        raise
    return failed


#: a run's momentum balance closes when the control box's closure (target force over the
#: net momentum outflow, minus 1) is within 3 of its errors of 0, or within this
BALANCE_TOLERANCE = 0.03


def balance_closes(closure: float, err: float) -> bool:
    """Whether a momentum closure is consistent with 0 (see :data:`BALANCE_TOLERANCE`);
    True when it was not measured (in-situ fields)."""
    if not math.isfinite(closure):
        return True
    return abs(closure) <= max(BALANCE_TOLERANCE, 3 * err if math.isfinite(err) else 0.0)


def row(point: Point, out: Path, base: config_mod.Config) -> dict:
    """The table row of one point: swept keys, seed, status, numbers, cost."""
    r = dict(point.values)
    r.update(seed=point.seed, status=status(point, out),
             run_dir=str(point.run_dir(out).resolve()))
    if r["status"] == "failed":
        r["log"] = str(log_file(point, out))
    if r["status"] != "done":
        return r
    s = rundir.read_summary(point.run_dir(out))
    a, sim = s[rundir.ANALYSIS], s[rundir.SIMULATION]
    for num in in_table("sweep"):
        section = a if num.section == rundir.ANALYSIS else sim
        r[num.name] = as_float(section.get(num.name))
        if num.err_key:
            r[num.err_key] = as_float(section.get(num.err_key))
    r["psi0_euler_deg"] = as_float(a.get("psi0_euler_deg"))
    r["balance_closes"] = balance_closes(r.get("budget_momentum_closure", math.nan),
                                         r.get("budget_momentum_closure_err", math.nan))
    r["psi0_err_lower_bound"] = bool(a.get("psi0_err_lower_bound", True))
    r["target_width"] = point.config(base).target_width
    r["grain_to_target"] = 1.0 / r["target_width"]
    return r


def average(rows: list[dict], keys: list[str]) -> list[dict]:
    """One row per grid point: the mean over its analysed seeds and the errors.

    ``<num>_seed_sd`` is the seed-to-seed sample standard deviation (NaN for one seed),
    ``<num>_block_err`` the mean block error, ``<num>_err`` the error of the mean:
    max(seed sd, block error) / sqrt(seeds) (as :func:`granjet.studies.replicas.combine`).
    """
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(repr(r[k]) for k in keys), []).append(r)
    result = []
    for members in groups.values():
        done = [m for m in members if m["status"] == "done"]
        g = {k: members[0][k] for k in keys}
        g.update(seeds=[m["seed"] for m in done], failed=[m["seed"] for m in members
                                                          if m["status"] == "failed"],
                 missing=[m["seed"] for m in members if m["status"] not in ("done",
                                                                               "failed")])
        if done:
            # a point whose momentum balance does not close is flagged, not averaged in
            # silently: its numbers stand, with the flag beside them
            g["balance_closes"] = all(m.get("balance_closes", True) for m in done)
            # one seed's Psi0 error is its run's: a lower bound where the run says so
            # (ejecta.ERROR_RULE); two or more seeds put their scatter into the error
            g["psi0_err_lower_bound"] = (len(done) == 1
                                         and done[0].get("psi0_err_lower_bound", True))
            g["target_width"] = done[0]["target_width"]
            g["grain_to_target"] = done[0]["grain_to_target"]
            g["psi0_euler_deg"] = done[0]["psi0_euler_deg"]
        n = len(done)
        for num in in_table("sweep"):
            key = num.name
            values = [m[key] for m in done if math.isfinite(m.get(key, math.nan))]
            if not values or len(values) < n:
                continue
            mean = sum(values) / n
            g[key] = mean
            if not num.combine:
                continue  # a cost: its mean is all there is
            sd = (math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1
                  else math.nan)
            blocks = [m.get(num.err_key, math.nan) for m in done] if num.err_key else []
            blocks = [b for b in blocks if math.isfinite(b)]
            block = sum(blocks) / len(blocks) if blocks else math.nan
            g[f"{key}_seed_sd"] = sd
            g[f"{key}_block_err"] = block
            spread = max(x for x in (sd, block, 0.0) if math.isfinite(x))
            g[f"{key}_err"] = spread / math.sqrt(n)
        result.append(g)
    return result


def table(base: config_mod.Config, points: list[Point], out: Path,
          where: Path | None = None, keys: list[str] | None = None,
          extra: dict | None = None) -> dict:
    """Write ``sweep.csv`` and ``sweep.json`` (see the module) into ``where`` (default
    ``out``, the directory of the points' runs) and return the table. ``keys``: the
    columns naming a point (default every key the points set); a point that does not set
    one has the base config's value."""
    out = Path(out)
    where = Path(where) if where is not None else out
    where.mkdir(parents=True, exist_ok=True)
    keys = keys or list(dict.fromkeys(k for p in points for k, _ in p.values))
    rows = []
    for p in points:
        cfg = p.config(base).to_dict()
        r = row(p, out, base)
        for key in keys:
            node = cfg
            for part in key.split("."):
                node = node[part]
            r[key] = node
        rows.append({**{k: r.pop(k) for k in keys}, **r})
    result = {"keys": keys, "rows": rows, "points": average(rows, keys),
              "base_config": base.to_dict(), **(extra or {}),
              "versions": provenance.versions()}
    write_json_atomic(where / "sweep.json", result)
    columns = list(dict.fromkeys(c for r in rows for c in r))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, restval="", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: (_show(v) if not isinstance(v, float) else f"{v:.6g}")
                         for k, v in r.items()})
    write_text_atomic(where / "sweep.csv", buf.getvalue())
    return result


def sweep(base: config_mod.Config, sets: dict[str, list], seeds: list[int], out: Path,
          jobs: int = 1, progress: Callable[[str], None] = log.info
          ) -> dict:
    """Run the grid (see the module), write its table and return it.

    Raises
    ------
    EngineError
        After writing the table, if a point failed (naming it and its log).
    """
    points = grid(sets, seeds)
    failed = run_points(base, points, out, jobs=jobs, progress=progress)
    result = table(base, points, out)
    if failed:
        p, log_file = failed[0]
        raise EngineError("sweep", f"point {p.slug} seed {p.seed}",
                          f"{len(failed)} of {len(points)} points failed (listed in "
                          f"{Path(out) / 'sweep.csv'}); see {log_file}; run the same command "
                          "again to retry them", run_dir=Path(out), returncode=1)
    return result


def default_jobs() -> int:
    return os.cpu_count() or 1
