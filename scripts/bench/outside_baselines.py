#!/usr/bin/env python3
"""Outside baselines: the tuners a user would pick instead of hetbo, tuning hetbo's MPPI.

    scripts/bench/setup_bench_venv.sh
    .venv-bench/bin/python scripts/bench/outside_baselines.py --tasks pendulum --seeds 20
    scripts/bench/setup_gp_venv.sh        # PyTorch, BoTorch, Optuna: optuna-gp, botorch-logei
    .venv-gp/bin/python scripts/bench/outside_baselines.py --methods botorch-logei,optuna-gp
    scripts/bench/setup_hebo_venv.sh      # HEBO pins numpy < 1.25 and pymoo 0.6.0: its own venv
    .venv-hebo/bin/python scripts/bench/outside_baselines.py --methods hebo
    … --resume        # the same command again after it died: keeps its finished seeds

Methods and their recommendation rules (the point re-evaluated at a checkpoint):
- optuna-tpe, optuna-random, optuna-gp: Optuna's TPESampler, RandomSampler and
  GPSampler at their defaults, seeded with the seed index; the best trial
  (Optuna's `best_trial`: the best observed objective).
- botorch-logei: BoTorch's SingleTaskGP (its default priors, outputs
  standardised, inputs mapped to the unit cube, log dimensions in log space)
  with LogExpectedImprovement, optimize_acqf with 10 restarts from 512 raw
  samples; the first trials are the start point and a scrambled Sobol design
  of `--design` points (hetbo's own design size, 4). The recommendation is the
  evaluated point of best posterior mean (hetbo's BO's rule), from the model
  fitted on the first k trials.
- hebo: HEBO (Huawei's NeurIPS 2020 black-box winner) at its defaults, seeded;
  the best observed objective.

For each task (scripts/experiments/<task>.lua) and seed index s, one Optuna
study per sampler (TPESampler(seed=s), RandomSampler(seed=s)) tunes the
experiment's search space (λ, σ_ε) for the experiment's `iterations` trials.
Trial i runs the experiment's n_r episodes through `hetbo evaluate` with
iteration i's episode seeds, so each trial sees exactly the episodes hetbo's
own methods see at that iteration of that seed (common random numbers); the
objective is their mean return (maximised), or the experiment's `objective`
(`hetbo evaluate` describes it; `--objective` overrides) as the empirical
statistic of the trial's episodes: quantile(q) linear between order
statistics, mean_minus_std(k) with the n − 1 standard deviation, cvar(alpha)
the mean of the worst alpha·n (at least the worst one), as hetbo's own
model-free tuners are told. When the experiment has a
`start` point, trial 0 evaluates it (enqueued), as hetbo's methods do.

Scoring is hetbo's: after 5, 10, 20 and all trials, the recommendation (the
trial with the best mean so far, Optuna's best_trial among the first k) is
re-evaluated on N fresh episodes, with the re-evaluation seeds of that seed
index and checkpoint, the same for every method. The best observed y is
kept beside it.

Writes results/bench/outside_<task>.json and prints a Markdown table per
task: re-evaluated mean ± standard error over seeds per checkpoint, and the
best observed y.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import statistics
import subprocess
import sys
import time
from pathlib import Path

import optuna
from optuna.distributions import FloatDistribution, IntDistribution

ROOT = Path(__file__).resolve().parents[2]
METHODS = ("optuna-tpe", "optuna-random", "optuna-gp", "botorch-logei", "hebo")
OPTUNA = {"optuna-tpe": "TPESampler", "optuna-random": "RandomSampler", "optuna-gp": "GPSampler"}


class Evaluate:
    """A running `hetbo evaluate EXPERIMENT`: one JSON request line in, one reply line out."""

    def __init__(self, hetbo: Path, experiment: Path, listen: list[str] | None = None) -> None:
        self.cmd = [str(hetbo), "evaluate", str(experiment)]
        for ep in listen or []:
            self.cmd += ["--listen", ep]
        self.proc = subprocess.Popen(
            self.cmd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            bufsize=1,
            cwd=ROOT,
        )
        self.episodes = 0

    def ask(self, req: dict) -> dict:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(json.dumps(req) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            rc = self.proc.wait()
            raise RuntimeError(f"`{shlex.join(self.cmd)}` ended (exit status {rc}) before answering {req}")
        reply = json.loads(line)
        if "error" in reply:
            raise RuntimeError(f"hetbo evaluate: {reply['error']} (request {req})")
        self.episodes += len(reply.get("returns", []))
        return reply

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        try:
            rc = self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        if rc != 0:
            raise RuntimeError(f"`{shlex.join(self.cmd)}` exited with status {rc}")


def checkpoints_for(iterations: int) -> list[int]:
    """hetbo's checkpoints: 5, 10, 20 and the last (those within the budget)."""
    return sorted({k for k in (5, 10, 20, iterations) if 1 <= k <= iterations})


def distribution(d: dict):
    if d["integer"]:
        return IntDistribution(math.ceil(d["lo"]), math.floor(d["hi"]), log=d["log"])
    return FloatDistribution(d["lo"], d["hi"], log=d["log"])


def sampler_of(method: str, seed: int, tpe_startup: int | None):
    if method == "optuna-tpe":
        kw = {} if tpe_startup is None else {"n_startup_trials": tpe_startup}
        return optuna.samplers.TPESampler(seed=seed, **kw)
    if method == "optuna-random":
        return optuna.samplers.RandomSampler(seed=seed)
    if method == "optuna-gp":
        return optuna.samplers.GPSampler(seed=seed)
    raise ValueError(method)


def objective_fn(spec: str):
    """The statistic `spec` (`mean`, `quantile(0.1)`, `mean_minus_std(1)`, `cvar(0.1)`) of a list of returns."""
    spec = spec.replace(" ", "")
    if spec == "mean":
        return statistics.fmean
    for name in ("quantile", "mean_minus_std", "cvar"):
        if spec.startswith(name + "(") and spec.endswith(")"):
            v = float(spec[len(name) + 1:-1])
            if name in ("quantile", "cvar"):
                if not 0.0 < v < 1.0:
                    raise ValueError(f"{name}({'q' if name == 'quantile' else 'alpha'}) needs 0 < it < 1, got {v}")
                if name == "cvar":
                    return lambda r: cvar_tail(r, v)
                return lambda r: quantile_linear(r, v)
            if v < 0:
                raise ValueError(f"mean_minus_std(k) needs k >= 0, got {v}")
            return lambda r: statistics.fmean(r) - v * statistics.stdev(r)
    raise ValueError(f"unknown objective {spec!r}: use mean, quantile(q), mean_minus_std(k) or cvar(alpha)")


def cvar_tail(v: list[float], alpha: float) -> float:
    """The mean of the lowest alpha·n returns, the last one weighed by its
    fraction (at least the lowest one): hetbo's empirical CVaR."""
    s = sorted(v)
    m = max(alpha * len(s), 1.0)
    whole = math.floor(m)
    part = m - whole
    return (sum(s[:whole]) + (part * s[whole] if part > 0 else 0.0)) / m


def quantile_linear(v: list[float], q: float) -> float:
    """NumPy's default quantile (linear between order statistics), hetbo's too."""
    s = sorted(v)
    h = q * (len(s) - 1)
    i = math.floor(h)
    j = min(i + 1, len(s) - 1)
    return s[i] + (h - i) * (s[j] - s[i])


def first_best(trials: list[dict], k: int) -> int:
    """Index of the best mean among the first k trials (the first one on ties)."""
    return max(range(k), key=lambda j: trials[j]["y"])


class Unit:
    """The search box as the unit cube: log dimensions in log space, integers rounded."""

    def __init__(self, dims: list[dict]) -> None:
        self.dims = dims

    def to_x(self, u: list[float]) -> list[float]:
        x = []
        for d, v in zip(self.dims, u):
            v = min(1.0, max(0.0, float(v)))
            if d["log"]:
                y = math.exp(math.log(d["lo"]) + v * (math.log(d["hi"]) - math.log(d["lo"])))
            else:
                y = d["lo"] + v * (d["hi"] - d["lo"])
            if d["integer"]:
                y = float(min(math.floor(d["hi"]), max(math.ceil(d["lo"]), round(y))))
            x.append(min(d["hi"], max(d["lo"], y)))
        return x

    def to_u(self, x: list[float]) -> list[float]:
        u = []
        for d, v in zip(self.dims, x):
            if d["log"]:
                u.append((math.log(v) - math.log(d["lo"])) / (math.log(d["hi"]) - math.log(d["lo"])))
            else:
                u.append((v - d["lo"]) / (d["hi"] - d["lo"]))
        return u


class OptunaTuner:
    """An Optuna study asked and told by hand; recommends the best observed trial."""

    def __init__(self, method: str, desc: dict, s: int, a) -> None:
        self.names = [d["name"] for d in desc["dims"]]
        self.dists = {d["name"]: distribution(d) for d in desc["dims"]}
        self.study = optuna.create_study(direction="maximize", sampler=sampler_of(method, s, a.tpe_startup))
        if desc.get("start") is not None:
            self.study.enqueue_trial(dict(zip(self.names, desc["start"])))
        self.trial = None

    def ask(self) -> list[float]:
        self.trial = self.study.ask(self.dists)
        return [float(self.trial.params[n]) for n in self.names]

    def tell(self, x: list[float], y: float) -> None:
        self.study.tell(self.trial, y)

    def recommend(self, trials: list[dict], k: int) -> int:
        return first_best(trials, k)

    def finish(self, trials: list[dict], method: str, s: int) -> None:
        if self.study.best_value != trials[first_best(trials, len(trials))]["y"]:
            raise RuntimeError(f"{method} seed {s}: Optuna's best trial is not the best objective")


class BoTorchTuner:
    """SingleTaskGP + LogEI, as BoTorch's tutorials set it up, on the unit cube."""

    def __init__(self, method: str, desc: dict, s: int, a) -> None:
        import torch
        from torch.quasirandom import SobolEngine

        torch.set_num_threads(1)
        torch.manual_seed(s)
        self.torch = torch
        self.unit = Unit(desc["dims"])
        d = len(desc["dims"])
        first = [] if desc.get("start") is None else [self.unit.to_u(desc["start"])]
        sobol = SobolEngine(d, scramble=True, seed=s).draw(a.design).tolist()
        self.design = first + sobol
        self.us: list[list[float]] = []
        self.ys: list[float] = []
        self.best_mean_at: dict[int, int] = {}

    def fit(self):
        from botorch.fit import fit_gpytorch_mll
        from botorch.models import SingleTaskGP
        from botorch.models.transforms import Standardize
        from gpytorch.mlls import ExactMarginalLogLikelihood

        t = self.torch
        X = t.tensor(self.us, dtype=t.double)
        Y = t.tensor([[y] for y in self.ys], dtype=t.double)
        model = SingleTaskGP(X, Y, outcome_transform=Standardize(m=1))
        fit_gpytorch_mll(ExactMarginalLogLikelihood(model.likelihood, model))
        with t.no_grad():
            mean = model.posterior(X).mean.squeeze(-1)
        # The evaluated point of best posterior mean after len(us) trials.
        self.best_mean_at[len(self.us)] = int(t.argmax(mean))
        return model, Y

    def ask(self) -> list[float]:
        if len(self.us) < len(self.design):
            u = self.design[len(self.us)]
        else:
            from botorch.acquisition.analytic import LogExpectedImprovement
            from botorch.optim import optimize_acqf

            t = self.torch
            model, Y = self.fit()
            acq = LogExpectedImprovement(model, best_f=Y.max())
            d = len(self.unit.dims)
            bounds = t.stack([t.zeros(d, dtype=t.double), t.ones(d, dtype=t.double)])
            cand, _ = optimize_acqf(acq, bounds=bounds, q=1, num_restarts=10, raw_samples=512)
            u = cand.squeeze(0).tolist()
        return self.unit.to_x(u)

    def tell(self, x: list[float], y: float) -> None:
        self.us.append(self.unit.to_u(x))
        self.ys.append(y)

    def recommend(self, trials: list[dict], k: int) -> int:
        if k not in self.best_mean_at:
            saved = (self.us, self.ys)
            self.us, self.ys = self.us[:k], self.ys[:k]
            try:
                self.fit()
            finally:
                self.us, self.ys = saved
        return self.best_mean_at[k]

    def finish(self, trials: list[dict], method: str, s: int) -> None:
        pass


class HeboTuner:
    """HEBO at its defaults (it minimises, so it is told −y); recommends the best observed trial."""

    def __init__(self, method: str, desc: dict, s: int, a) -> None:
        import numpy as np
        import torch
        from hebo.design_space.design_space import DesignSpace
        from hebo.optimizers.hebo import HEBO

        torch.set_num_threads(1)
        np.random.seed(s)
        torch.manual_seed(s)
        self.np = np
        self.unit = Unit(desc["dims"])
        self.names = [f"u{i}" for i in range(len(desc["dims"]))]
        space = DesignSpace().parse([{"name": n, "type": "num", "lb": 0.0, "ub": 1.0} for n in self.names])
        self.opt = HEBO(space, scramble_seed=s)
        self.start = desc.get("start")
        self.rec = None

    def ask(self) -> list[float]:
        if self.start is not None:
            x, self.start = self.start, None
            self.rec = None
            return [float(v) for v in x]
        self.rec = self.opt.suggest(n_suggestions=1)
        return self.unit.to_x([float(self.rec[n].iloc[0]) for n in self.names])

    def tell(self, x: list[float], y: float) -> None:
        import pandas as pd

        rec = pd.DataFrame([dict(zip(self.names, self.unit.to_u(x)))]) if self.rec is None else self.rec
        self.opt.observe(rec, self.np.array([[-y]]))

    def recommend(self, trials: list[dict], k: int) -> int:
        return first_best(trials, k)

    def finish(self, trials: list[dict], method: str, s: int) -> None:
        pass


def tuner_of(method: str, desc: dict, s: int, a):
    if method in OPTUNA:
        return OptunaTuner(method, desc, s, a)
    if method == "botorch-logei":
        return BoTorchTuner(method, desc, s, a)
    if method == "hebo":
        return HeboTuner(method, desc, s, a)
    raise ValueError(method)


def run_seed(ev: Evaluate, desc: dict, method: str, s: int, a, reevals: dict) -> dict:
    tuner = tuner_of(method, desc, s, a)
    trials = []
    t0 = time.monotonic()
    for i in range(a.iterations):
        x = tuner.ask()
        r = ev.ask({"x": x, "seed_index": s, "iter": i, "episodes": a.episodes})
        y = a.score(r["returns"])
        tuner.tell(x, y)
        trials.append({"x": x, "returns": r["returns"], "steps": r["steps"], "y": y})
    tuner.finish(trials, method, s)
    cps = {}
    for c in checkpoints_for(a.iterations):
        j = tuner.recommend(trials, c)
        x = trials[j]["x"]
        # Re-evaluation episodes are the same at every checkpoint of a seed.
        key = (s, tuple(x))
        if key not in reevals:
            r = ev.ask({"x": x, "seed_index": s, "reeval": c, "episodes": a.reeval})
            reevals[key] = r["returns"]
        rets = reevals[key]
        cps[str(c)] = {
            "reeval_mean": statistics.fmean(rets),
            "reeval_score": a.score(rets),
            "reeval_returns": rets,
            "x": x,
            "trial": j,
            "best_y": trials[j]["y"],
        }
    return {"seed_index": s, "sampler_seed": s, "checkpoints": cps, "trials": trials,
            "tuner_s": time.monotonic() - t0}


def fmt(v: float) -> str:
    return f"{v:.4g}" if abs(v) < 1e4 else f"{v:.6g}"


def mean_se(vs: list[float]) -> str:
    m = statistics.fmean(vs)
    if len(vs) < 2:
        return f"{fmt(m)} ± –"
    return f"{fmt(m)} ± {fmt(statistics.stdev(vs) / math.sqrt(len(vs)))}"


def table(res: dict) -> str:
    cps = res["settings"]["checkpoints"]
    last = str(cps[-1])
    head = ["method", "seeds"] + [f"re-evaluated @ {c}" for c in cps] + [f"best observed y @ {last}"]
    st = res["settings"]
    lines = [
        f"**{res['task']}** — {st['iterations']} trials × {st['episodes']} episodes × "
        f"{st['steps']} steps per seed; re-evaluated on {st['reeval']} fresh episodes; "
        "mean ± standard error over seeds",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for name, m in res["methods"].items():
        seeds = m["seeds"]
        row = [name, str(len(seeds))]
        row += [mean_se([sd["checkpoints"][str(c)]["reeval_mean"] for sd in seeds]) for c in cps]
        row.append(mean_se([sd["checkpoints"][last]["best_y"] for sd in seeds]))
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def resumed(partial: Path, res: dict) -> dict[str, list]:
    """The finished seeds of each method in `partial`, an earlier run's file,
    which must have been made with the same experiment and settings
    (package versions included): each seed is a function of its index, so
    the seeds kept are the ones this run would compute."""
    if not partial.is_file():
        return {}
    old = json.loads(partial.read_text())
    for key in ("experiment", "describe", "settings"):
        if old.get(key) != res[key]:
            raise SystemExit(f"--resume: {partial} was made with another {key}: "
                             f"{json.dumps(old.get(key))[:300]} against {json.dumps(res[key])[:300]}")
    return {m: v["seeds"] for m, v in old.get("methods", {}).items()}


def write_json(path: Path, data: dict) -> None:
    """Written whole or not at all: a temporary file, fsynced, renamed."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w") as f:
        f.write(json.dumps(data, indent=1) + "\n")
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(path)


def versions(methods: list[str]) -> dict:
    """The versions of the packages the methods ran with."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("optuna", "torch", "botorch", "gpytorch", "HEBO", "numpy", "scipy"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            pass
    return out


def experiment_of(task: str) -> Path:
    p = Path(task)
    if p.suffix == ".lua":
        return p if p.is_absolute() else (Path.cwd() / p)
    return ROOT / "scripts" / "experiments" / f"{task}.lua"


def task_name(task: str) -> str:
    return Path(task).stem


def rel(p: str | Path) -> str:
    """`p` relative to the working directory when it lies inside it."""
    p = Path(p).absolute()
    try:
        return str(p.relative_to(Path.cwd()))
    except ValueError:
        return str(p)


def reproduce(args: list[str]) -> str:
    """The command line that runs this again, from the working directory."""
    cmd = shlex.join([rel(sys.executable), rel(__file__), *args])
    return cmd if Path.cwd() == ROOT else f"cd {shlex.quote(str(Path.cwd()))} && {cmd}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hetbo", type=Path, default=ROOT / "target" / "release" / "hetbo",
                    help="the hetbo binary (default target/release/hetbo)")
    ap.add_argument("--tasks", default="pendulum,cartpole,acrobot",
                    help="comma-separated experiments: names under scripts/experiments or .lua paths")
    ap.add_argument("--seeds", type=int, default=20, help="seed indices K..K+S-1 per method (default 20)")
    ap.add_argument("--listen", action="append", default=None, metavar="EP",
                    help="`hetbo evaluate --listen EP`: its own port beside another running hetbo "
                         "(its simulators then connect there)")
    ap.add_argument("--resume", action="store_true",
                    help="keep the seeds of an earlier run's .partial file (the same command) and run the rest")
    ap.add_argument("--first-seed", type=int, default=0,
                    help="the first seed index K (default 0): a long benchmark runs in parts of seeds, "
                         "each seed exactly as in a run of all seeds; benchmark_report.py joins the parts")
    ap.add_argument("--reeval", type=int, default=30,
                    help="fresh episodes per re-evaluation of a recommendation (default 30)")
    ap.add_argument("--iterations", type=int, default=None,
                    help="trials per study (default: the experiment's `iterations`)")
    ap.add_argument("--episodes", type=int, default=None,
                    help="episodes per trial, n_r (default: the experiment's `episodes`)")
    ap.add_argument("--out", default=None,
                    help="output JSON; {task} is replaced by the task "
                         "(default <repo>/results/bench/outside_{task}.json)")
    ap.add_argument("--methods", default=",".join(METHODS), help=f"comma-separated subset of {', '.join(METHODS)}")
    ap.add_argument("--objective", default=None,
                    help="what each trial maximises: mean, quantile(q), mean_minus_std(k) or cvar(alpha) "
                         "(default: the experiment's objective)")
    ap.add_argument("--design", type=int, default=4,
                    help="botorch-logei's Sobol design after the start point (default 4, hetbo's)")
    ap.add_argument("--tpe-startup", type=int, default=None,
                    help="TPE's random startup trials (default: Optuna's, 10)")
    a = ap.parse_args(argv)
    tasks = [t for t in a.tasks.split(",") if t]
    methods = [m for m in a.methods.split(",") if m]
    for m in methods:
        if m not in METHODS:
            ap.error(f"unknown method {m}: use {', '.join(METHODS)}")
    out_tpl = str(ROOT / "results" / "bench" / "outside_{task}.json") if a.out is None else a.out
    if len(tasks) > 1 and "{task}" not in out_tpl:
        ap.error("--out must contain {task} when several tasks are given")
    if a.first_seed < 0:
        ap.error("--first-seed must be ≥ 0")
    for flag, v in (("--seeds", a.seeds), ("--reeval", a.reeval), ("--iterations", a.iterations),
                    ("--episodes", a.episodes)):
        if v is not None and v < 1:
            ap.error(f"{flag} must be ≥ 1")
    hetbo = a.hetbo if a.hetbo.is_absolute() else Path.cwd() / a.hetbo
    if not hetbo.is_file():
        ap.error(f"{hetbo} not found: build it with `cargo build --release` or give --hetbo")
    for task in tasks:
        if not experiment_of(task).is_file():
            ap.error(f"no experiment {experiment_of(task)} for task {task}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    command = reproduce(sys.argv[1:] if argv is None else argv)
    t_all = time.monotonic()
    for task in tasks:
        t0 = time.monotonic()
        exp = experiment_of(task)
        ev = Evaluate(hetbo, exp, a.listen)
        desc = ev.ask({"describe": True})
        # Defaults from the experiment, resolved per task.
        ta = argparse.Namespace(**vars(a))
        ta.iterations = a.iterations or desc["iterations"]
        ta.episodes = a.episodes or desc["episodes"]
        ta.objective = a.objective or desc.get("objective", "mean")
        try:
            ta.score = objective_fn(ta.objective)
        except ValueError as e:
            ap.error(str(e))
        reevals: dict = {}
        res = {
            "task": task_name(task),
            "experiment": str(exp.relative_to(ROOT)) if exp.is_relative_to(ROOT) else str(exp),
            "describe": desc,
            "settings": {
                "seeds": a.seeds,
                "first_seed": a.first_seed,
                "iterations": ta.iterations,
                "episodes": ta.episodes,
                "reeval": a.reeval,
                "checkpoints": checkpoints_for(ta.iterations),
                "steps": desc["steps"],
                "exp_seed": desc["seed"],
                "start": desc.get("start"),
                "tpe_startup": a.tpe_startup,
                "objective": ta.objective,
                "optuna": optuna.__version__,
                "versions": versions(methods),
                "design": a.design,
            },
            "methods": {},
        }
        out = Path(out_tpl.replace("{task}", res["task"])).absolute()
        out.parent.mkdir(parents=True, exist_ok=True)
        partial = out.with_name(out.stem + ".partial" + out.suffix)
        res["command"] = command
        done = resumed(partial, res) if a.resume else {}
        for m in methods:
            seeds = [sd for sd in done.get(m, []) if a.first_seed <= sd["seed_index"] < a.first_seed + a.seeds]
            res["methods"][m] = {"sampler": OPTUNA.get(m, m), "seeds": seeds}
            if seeds:
                print(f"{res['task']} {m}: {len(seeds)} seed(s) kept from {partial}", file=sys.stderr, flush=True)
            for s in range(a.first_seed, a.first_seed + a.seeds):
                if any(sd["seed_index"] == s for sd in seeds):
                    continue
                seeds.append(run_seed(ev, desc, m, s, ta, reevals))
                seeds.sort(key=lambda sd: sd["seed_index"])
                print(f"{res['task']} {m} seed {s}: re-evaluated "
                      + ", ".join(f"@{c} {fmt(v['reeval_mean'])}" for c, v in seeds[-1]["checkpoints"].items()),
                      file=sys.stderr, flush=True)
                # The seeds so far, so that a run that dies keeps them.
                write_json(partial, {**res, "complete": False})
        ev.close()
        res["episodes_run"] = ev.episodes
        res["wall_s"] = time.monotonic() - t0
        write_json(out, res)
        partial.unlink(missing_ok=True)
        print(table(res))
        print()
        print(f"{ev.episodes} episodes in {res['wall_s']:.1f} s; written to {out}")
        print()
    print(f"command: {command}")
    print(f"wall time: {time.monotonic() - t_all:.1f} s")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except RuntimeError as e:
        print(f"outside_baselines: {e}", file=sys.stderr)
        sys.exit(1)
