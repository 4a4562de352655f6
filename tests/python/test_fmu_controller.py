"""hetbo's MPPI controller as an FMU (hetbo export-fmu) under fmpy as the
master: validation, closed loop with hetbo's pendulum plant FMU and with a
foreign (pythonfmu) plant, bit-identity with `hetbo episode`, a Lua cost
from resources/, state save/restore, errors through the logger."""

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from conftest import ROOT

sys.path.insert(0, str(ROOT / "scripts" / "fmu"))
import master  # noqa: E402

TARGET = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))


def _hetbo_binary() -> Path:
    """scripts/test.sh names the binary it built; else the newer of release and debug."""
    if os.environ.get("HETBO_BIN"):
        return Path(os.environ["HETBO_BIN"])
    built = [b for b in (TARGET / "release" / "hetbo", TARGET / "debug" / "hetbo") if b.exists()]
    return max(built, key=lambda b: b.stat().st_mtime) if built else TARGET / "debug" / "hetbo"


HETBO = _hetbo_binary()
# The FMU library scripts/build_fmu.sh builds (release).
LIB = Path(os.environ.get("HETBO_FMU_LIBRARY") or TARGET / "release" / "libhetbo_fmu.so")
EXPERIMENT = ROOT / "scripts" / "experiments" / "pendulum.lua"
PLANT3 = ROOT / "models" / "fmu" / "pendulum_fmi3.fmu"
PLANT2 = ROOT / "models" / "fmu" / "pendulum.fmu"
# Settings that swing the pendulum up from hanging down and hold it.
TUNED = ["--lambda", "0.05", "--sigma", "0.7", "--horizon", "20", "--rollouts", "512"]
SEED = 7
STEPS = 200
H = 0.05

# A pendulum task whose cost also penalises effort: no Rust cost equals it,
# so the controller carries the Lua script in resources/.
EFFORT_TASK = """\
local cos = math.cos
return task{
  name = "pendulum_effort",
  obs_dim = 2, action_dim = 1, action_bounds = {-2, 2},
  obs_names = {"theta", "theta_dot"},
  cost = function(s, a, t)
    local c = cos(s[1]) - 1
    return 50 * c * c + s[2] * s[2] + 0.05 * a[1] * a[1]
  end,
}
"""
WEIGHTED_TASK = """\
return task{
  name = "pendulum_weighted",
  obs_dim = 2, action_dim = 1, action_bounds = {-2, 2},
  params = { w_effort = 0.05 },
  cost = function(s, a, t, p)
    local c = math.cos(s[1]) - 1
    return 50 * c * c + s[2] * s[2] + p.w_effort * a[1] * a[1]
  end,
  score = function(s, a, t)
    local c = math.cos(s[1]) - 1
    return -(50 * c * c + s[2] * s[2])
  end,
}
"""
BAD_TASK = """\
return task{
  name = "pendulum_bad",
  obs_dim = 2, action_dim = 1, action_bounds = {-2, 2},
  cost = function(s, a, t)
    if t == 3 then
      error("no cost at step 3")
    end
    return s[1] * s[1]
  end,
}
"""
EXPERIMENT_OF = """\
return experiment{{
  task = require("tasks.{task}"),
  plant = builtin("pendulum"),
  model = "pendulum",
  mppi = mppi{{ horizon = 20, rollouts = 512, lambda = 0.05, sigma = 0.7 }},
  search_space = search_space{{ lambda = {{0.01, 2}}, sigma = {{0.1, 3}} }},
  tuner = random{{}},
  iterations = 2, episodes = 1, steps = 50, seed = 1,
}}
"""


def hetbo(*args, check=True):
    if args[0] == "export-fmu":
        args = (*args, "--library", LIB)
    r = subprocess.run([str(HETBO), *map(str, args)], capture_output=True, text=True, timeout=600, cwd=ROOT)
    if check and r.returncode != 0:
        raise AssertionError(f"hetbo {' '.join(map(str, args))} failed:\n{r.stdout}\n{r.stderr}")
    return r


@pytest.fixture(scope="session")
def built(fmus):
    """hetbo (scripts/test.sh builds it; else cargo build -p hetbo) and the
    release libhetbo_fmu.so with the plant FMUs and the compiled master
    (scripts/build_fmu.sh)."""
    if not LIB.exists() or not PLANT3.exists() or not master.native_master().exists():
        subprocess.run(["bash", str(ROOT / "scripts" / "build_fmu.sh")], check=True, cwd=ROOT, timeout=3600)
    if not HETBO.exists():
        subprocess.run(["cargo", "build", "-p", "hetbo"], check=True, cwd=ROOT, timeout=3600)
    return HETBO


@pytest.fixture(scope="session")
def scripts(tmp_path_factory):
    """A scripts/ tree with the effort and the failing task."""
    root = tmp_path_factory.mktemp("lua") / "scripts"
    (root / "tasks").mkdir(parents=True)
    (root / "experiments").mkdir()
    for name, src in [("pendulum_effort", EFFORT_TASK), ("pendulum_bad", BAD_TASK),
                      ("pendulum_weighted", WEIGHTED_TASK)]:
        (root / "tasks" / f"{name}.lua").write_text(src)
        (root / "experiments" / f"{name}.lua").write_text(EXPERIMENT_OF.format(task=name))
    return root


@pytest.fixture(scope="session")
def ctrl(built, scripts, tmp_path_factory):
    """Controller FMUs: the pendulum with its Rust cost (FMI 3.0 and 2.0) and
    the effort task with its Lua cost (FMI 3.0 and 2.0)."""
    d = tmp_path_factory.mktemp("ctrl")
    out = {}
    for fmi in (3, 2):
        p = d / f"pendulum_mppi_fmi{fmi}.fmu"
        r = hetbo("export-fmu", EXPERIMENT, *TUNED, "--seed", SEED, "--fmi", fmi, "--out", p)
        assert "the Rust cost of `pendulum`" in r.stdout, r.stdout
        out[("rust", fmi)] = p
        p = d / f"effort_mppi_fmi{fmi}.fmu"
        r = hetbo("export-fmu", scripts / "experiments" / "pendulum_effort.lua", "--seed", SEED,
                  "--fmi", fmi, "--out", p)
        assert "the task's Lua cost" in r.stdout, r.stdout
        out[("lua", fmi)] = p
    return out


def episode_actions(*args, tmp):
    path = tmp / "episode.json"
    hetbo("episode", *args, "--seed", SEED, "--steps", STEPS, "--actions", path)
    return json.loads(path.read_text())


def run_loop(controller, plant, steps=STEPS, logger=None):
    c = master.Block(controller, "controller", logger=logger)
    p = master.Block(plant, "plant")
    c.init()
    p.init()
    try:
        return master.closed_loop(c, p, steps, H)
    finally:
        c.close()
        p.close()


@pytest.mark.parametrize("kind,fmi", [("rust", 3), ("rust", 2), ("lua", 3), ("lua", 2)])
def test_exported_controllers_validate(ctrl, kind, fmi):
    path = str(ctrl[(kind, fmi)])
    assert validate_fmu(path) == []
    md = read_model_description(path)
    assert md.fmiVersion == f"{fmi}.0"
    names = {v.name: v for v in md.modelVariables}
    assert names["torque"].causality == "output"
    assert names["theta"].causality == "input" and names["theta_dot"].causality == "input"
    assert names["lambda"].variability == "tunable" and names["sigma"].variability == "tunable"
    assert all(names[n].variability == "fixed" for n in ("horizon", "rollouts", "seed"))
    files = zipfile.ZipFile(path).namelist()
    assert "resources/controller.json" in files
    carries = {f for f in files if f.startswith("resources/scripts/")}
    if kind == "lua":
        assert carries == {"resources/scripts/experiments/pendulum_effort.lua",
                           "resources/scripts/tasks/pendulum_effort.lua"}
    else:
        assert carries == set()


@pytest.mark.parametrize("fmi,plant", [(3, PLANT3), (2, PLANT2)])
def test_swings_up_and_holds_and_equals_hetbo_episode(ctrl, fmi, plant, tmp_path):
    tr = run_loop(ctrl[("rust", fmi)], plant)
    last2s = [abs(master.wrap(s[0])) for s in tr["states"][-40:]]
    assert max(last2s) < 0.1, f"max |theta| over the last 2 s = {max(last2s)}"
    ref = episode_actions("pendulum", *TUNED, tmp=tmp_path)
    # Bit for bit: JSON floats round-trip exactly.
    assert tr["actions"] == ref["actions"]
    assert tr["states"] == ref["states"]


@pytest.mark.parametrize("fmi", [3, 2])
def test_lua_cost_from_resources_equals_hetbo_episode(ctrl, scripts, fmi, tmp_path):
    tr = run_loop(ctrl[("lua", fmi)], PLANT3)
    ref = episode_actions(scripts / "experiments" / "pendulum_effort.lua", "--init", "nominal", tmp=tmp_path)
    assert ref["controller"]["cost"] == {"script": {"experiment": "experiments/pendulum_effort.lua"}}
    assert tr["actions"] == ref["actions"]
    last2s = [abs(master.wrap(s[0])) for s in tr["states"][-40:]]
    assert max(last2s) < 0.1, f"max |theta| over the last 2 s = {max(last2s)}"


@pytest.mark.parametrize("kind", ["rust", "lua"])
def test_a_compiled_master_gets_hetbo_episodes_actions(ctrl, scripts, kind, tmp_path):
    """Outside Python: the FMI 3.0 binaries loaded with dlopen and driven by
    a compiled master (rust/fmu/examples/native_master.rs)."""
    tr = master.compiled_loop(ctrl[(kind, 3)], PLANT3, STEPS, H)
    if kind == "rust":
        ref = episode_actions("pendulum", *TUNED, tmp=tmp_path)
    else:
        ref = episode_actions(scripts / "experiments" / "pendulum_effort.lua", "--init", "nominal", tmp=tmp_path)
    assert len(tr["actions"]) == STEPS
    assert tr["actions"] == ref["actions"]
    assert tr["states"] == ref["states"]


@pytest.mark.parametrize("kind", ["rust", "lua"])
def test_fmpys_container_fmu_runs_the_controller_beside_the_plant(ctrl, kind, tmp_path):
    """fmpy's compiled master: the controller and the plant packed into one
    container FMU (fmpy.container_fmu), which steps both and exchanges their
    values in native code. It is a Jacobi master, so its actions are those
    of master.jacobi_loop under fmpy's Python API (the plant one step
    behind), bit for bit, whether fmpy asks for one step at a time or for
    50 at once."""
    container = master.build_container(ctrl[(kind, 3)], PLANT3, H, tmp_path / "loop.fmu")
    each = master.container_loop(container, STEPS, H)
    c, p = master.Block(ctrl[(kind, 3)], "c"), master.Block(PLANT3, "p")
    c.init()
    p.init()
    try:
        ref = master.jacobi_loop(c, p, STEPS, H)
    finally:
        c.close()
        p.close()
    assert len(each["actions"]) == STEPS
    assert each["actions"] == ref["actions"]
    assert each["states"] == ref["states"]
    # The loop is the Jacobi one, not closed_loop's: the plant lags.
    assert ref["actions"] != run_loop(ctrl[(kind, 3)], PLANT3)["actions"]
    chunks = master.container_loop(container, STEPS, H, chunk=50)
    assert chunks["actions"] == ref["actions"][49::50]
    assert chunks["states"] == ref["states"][49::50]
    last2s = [abs(master.wrap(s[0])) for s in ref["states"][-40:]]
    assert max(last2s) < 0.1, f"max |theta| over the last 2 s = {max(last2s)}"


def test_a_plant_without_the_controllers_variables_is_named(ctrl, tmp_path):
    """The cart-pole plant has theta and theta_dot but takes `force`, not
    `torque`: both compiled masters refuse to wire it and say what is missing."""
    cartpole = ROOT / "models" / "fmu" / "cartpole_fmi3.fmu"
    with pytest.raises(ValueError, match=r"cartpole_fmi3.fmu: no variables \['torque'\]"):
        master.build_container(ctrl[("rust", 3)], cartpole, H, tmp_path / "loop.fmu")
    with pytest.raises(ValueError, match=r"cartpole_fmi3.fmu: no variables \['torque'\]"):
        master.compiled_loop(ctrl[("rust", 3)], cartpole, 1, H)
    assert not (tmp_path / "loop.fmu").exists()


def test_foreign_pythonfmu_plant(ctrl, tmp_path):
    foreign = master.build_foreign(tmp_path / "foreign")
    # Not hetbo's: pythonfmu's own description (fmpy's validate finds its
    # InitialUnknowns incomplete, which no master here depends on).
    assert "pythonfmu" in (read_model_description(str(foreign)).generationTool or "").lower()
    tr = run_loop(ctrl[("rust", 3)], foreign)
    last2s = [abs(master.wrap(s[0])) for s in tr["states"][-40:]]
    assert max(last2s) < 0.1, f"max |theta| over the last 2 s = {max(last2s)}"


@pytest.mark.parametrize("kind,fmi", [("rust", 3), ("lua", 2)])
def test_state_serialised_and_restored_mid_run_continues_the_same(ctrl, kind, fmi):
    ref = run_loop(ctrl[(kind, fmi)], PLANT3, steps=100)
    c = master.Block(ctrl[(kind, fmi)], "c")
    p = master.Block(PLANT3, "p")
    c.init()
    p.init()
    first = master.closed_loop(c, p, 50, H)
    blob_c, blob_p = c.save(), p.save()
    # Wander off: other observations and λ change the controller's state.
    c.set(["theta", "theta_dot", "lambda"], [0.3, -1.0, 0.9])
    c.step(50 * H, H)
    c.load(blob_c)
    p.load(blob_p)
    rest = master.closed_loop(c, p, 50, H, t0=50 * H)
    c.close()
    p.close()
    assert first["actions"] + rest["actions"] == ref["actions"]
    # Into a fresh instance, from the bytes alone.
    c2 = master.Block(ctrl[(kind, fmi)], "c2")
    p2 = master.Block(PLANT3, "p2")
    c2.init()
    p2.init()
    c2.load(blob_c)
    p2.load(blob_p)
    again = master.closed_loop(c2, p2, 50, H, t0=50 * H)
    c2.close()
    p2.close()
    assert again["actions"] == ref["actions"][50:]


class Log:
    def __init__(self):
        self.lines = []

    def fmi3(self, env, status, category, message):
        self.lines.append((status, message.decode()))

    def fmi2(self, env, name, status, category, message):
        self.lines.append((status, message.decode()))

    def text(self):
        return "\n".join(m for _, m in self.lines)


def test_non_finite_input_is_an_error_in_the_log(ctrl):
    log = Log()
    c = master.Block(ctrl[("rust", 3)], "c", logger=log.fmi3)
    c.init()
    with pytest.raises(Exception):
        c.set(["theta"], [float("nan")])
    assert "theta is not finite" in log.text()
    with pytest.raises(Exception):
        c.set(["lambda"], [-1.0])
    assert "lambda" in log.text()
    with pytest.raises(Exception):
        c.step(0.0, 0.1)
    assert "one control step of 0.05 s" in log.text()
    # The instance keeps working after refused calls.
    c.set(["theta", "theta_dot"], [3.0, 0.0])
    c.step(0.0, H)
    assert abs(c.get(["torque"])[0]) <= 2.0
    c.close()


def test_script_error_names_file_and_line(built, scripts, tmp_path):
    path = tmp_path / "bad.fmu"
    hetbo("export-fmu", scripts / "experiments" / "pendulum_bad.lua", "--cost", "script", "--out", path)
    log = Log()
    c = master.Block(path, "c", logger=log.fmi3)
    c.init()
    c.set(["theta", "theta_dot"], [3.0, 0.0])
    with pytest.raises(Exception):
        c.step(0.0, H)
    assert "tasks/pendulum_bad.lua:6" in log.text(), log.text()
    assert "no cost at step 3" in log.text()
    c.fmu.freeInstance()


@pytest.mark.parametrize("fmi", [3, 2])
def test_missing_resource_fails_instantiation_with_a_message(ctrl, fmi, tmp_path):
    src = zipfile.ZipFile(ctrl[("lua", fmi)])
    path = tmp_path / "stripped.fmu"
    with zipfile.ZipFile(path, "w") as z:
        for n in src.namelist():
            if not n.startswith("resources/scripts/tasks/"):
                z.writestr(n, src.read(n))
    log = Log()
    with pytest.raises(Exception):
        master.Block(path, "c", logger=log.fmi3 if fmi == 3 else log.fmi2)
    assert "tasks.pendulum_effort" in log.text() or "pendulum_effort.lua" in log.text(), log.text()


def test_a_tuned_task_parameter_travels_in_the_fmu(built, scripts, tmp_path):
    """A task parameter set at export (`--param`, as a run's point sets it)
    is in controller.json and in the FMU's cost: its closed loop is `hetbo
    episode --param` bit for bit, and another value gives other actions."""
    exp = scripts / "experiments" / "pendulum_weighted.lua"
    fmu = tmp_path / "weighted.fmu"
    r = hetbo("export-fmu", exp, "--param", "w_effort=2.5", "--seed", SEED, "--out", fmu)
    assert "the task's Lua cost" in r.stdout, r.stdout
    spec = json.loads(zipfile.ZipFile(fmu).read("resources/controller.json"))
    assert spec["task_params"] == [["w_effort", 2.5]]
    tr = run_loop(fmu, PLANT3)
    ref = episode_actions(exp, "--param", "w_effort=2.5", "--init", "nominal", tmp=tmp_path)
    assert ref["controller"]["task_params"] == [["w_effort", 2.5]]
    assert tr["actions"] == ref["actions"]
    default = episode_actions(exp, "--init", "nominal", tmp=tmp_path)
    assert default["actions"] != ref["actions"]
    # The return is the score, whatever the weight.
    assert ref["return"] == sum(ref["rewards"])
    bad = hetbo("export-fmu", exp, "--param", "w_torque=1", "--out", tmp_path / "bad.fmu", check=False)
    assert bad.returncode != 0
    assert "task `pendulum_weighted` has no parameter `w_torque`; its params are w_effort" in bad.stderr


# The shipped cart-pole with its cost weights as task parameters (sorted by
# name: w_angle, w_omega, w_pos, w_vel); --cost script, since at the
# default weights the Rust cost equals the task's and auto would pick it.
WEIGHTS_EXP = ROOT / "scripts" / "experiments" / "cartpole_weights.lua"
WEIGHTS = ["--lambda", "1", "--sigma", "2", "--horizon", "10", "--rollouts", "100", "--cost", "script"]
CARTPOLE = {3: ROOT / "models" / "fmu" / "cartpole_fmi3.fmu", 2: ROOT / "models" / "fmu" / "cartpole.fmu"}
CP_STEPS = 100


def cartpole_loop(controller, fmi, start=None, change=None):
    """CP_STEPS closed-loop steps with the cart-pole plant FMU; `start` is
    set before initialisation, `change = (k, {name: value})` before step k."""
    c = master.Block(controller, "controller")
    p = master.Block(CARTPOLE[fmi], "plant")
    h = c.md.defaultExperiment.stepSize
    c.init(start)
    p.init()
    try:
        if change is None:
            return master.closed_loop(c, p, CP_STEPS, float(h))["actions"]
        k, values = change
        first = master.closed_loop(c, p, k, float(h))["actions"]
        c.set(list(values), list(values.values()))
        rest = master.closed_loop(c, p, CP_STEPS - k, float(h), t0=k * float(h))["actions"]
        return first + rest
    finally:
        c.close()
        p.close()


@pytest.mark.parametrize("fmi", [3, 2])
def test_a_task_parameter_set_in_the_fmu_is_the_export_at_that_value(built, fmi, tmp_path):
    """task.w_angle of an FMU exported at the default (500), set to 50
    before initialisation, gives the actions of the FMU exported with
    `--param w_angle=50` and of `hetbo episode --param w_angle=50`; set
    between steps, it changes the actions from that step on."""
    default = tmp_path / "default.fmu"
    r = hetbo("export-fmu", WEIGHTS_EXP, *WEIGHTS, "--seed", SEED, "--fmi", fmi, "--out", default)
    assert "the task's Lua cost" in r.stdout, r.stdout
    assert "task.w_angle = 500, task.w_omega = 1, task.w_pos = 1, task.w_vel = 1 (tunable)" in r.stdout, r.stdout
    assert validate_fmu(str(default)) == []
    md = read_model_description(str(default))
    by_name = {v.name: v for v in md.modelVariables}
    # The variables every FMU of the model has keep their references.
    for name, vr in [("force", 0), ("x", 1), ("theta_dot", 4), ("lambda", 5), ("sigma", 6), ("seed", 9)]:
        assert by_name[name].valueReference == vr, name
    if fmi == 3:
        assert by_name["time"].valueReference == 10
    task = [(v.name, v.valueReference, float(v.start), v.causality, v.variability)
            for v in md.modelVariables if v.name.startswith("task.")]
    assert task == [(f"task.{n}", vr, start, "parameter", "tunable") for n, vr, start in
                    [("w_angle", 11, 500.0), ("w_omega", 12, 1.0), ("w_pos", 13, 1.0), ("w_vel", 14, 1.0)]]
    assert "p.w_angle" in by_name["task.w_angle"].description

    at50 = tmp_path / "at50.fmu"
    hetbo("export-fmu", WEIGHTS_EXP, *WEIGHTS, "--param", "w_angle=50", "--seed", SEED, "--fmi", fmi,
          "--out", at50)
    assert float({v.name: v for v in read_model_description(str(at50)).modelVariables}["task.w_angle"].start) == 50.0
    want = cartpole_loop(at50, fmi)
    base = cartpole_loop(default, fmi)
    assert base != want
    assert cartpole_loop(default, fmi, start={"task.w_angle": 50.0}) == want
    # hetbo episode, with its own plant, at the same value.
    path = tmp_path / "episode.json"
    hetbo("episode", WEIGHTS_EXP, *WEIGHTS, "--param", "w_angle=50", "--init", "nominal", "--seed", SEED,
          "--steps", CP_STEPS, "--actions", path)
    assert json.loads(path.read_text())["actions"] == want

    # Between steps: the same actions up to the change, others from it on.
    k = 40
    mixed = cartpole_loop(default, fmi, change=(k, {"task.w_angle": 50.0}))
    assert mixed[:k] == base[:k]
    assert mixed[k] != base[k]
    assert sum(a != b for a, b in zip(mixed[k:], base[k:])) > (CP_STEPS - k) // 2


def test_task_parameter_errors_name_the_variable(built, tmp_path):
    """A non-finite task parameter is refused with its name in the log; the
    instance keeps its value. The Rust cost has no task parameters."""
    path = tmp_path / "weights.fmu"
    hetbo("export-fmu", WEIGHTS_EXP, *WEIGHTS, "--out", path)
    log = Log()
    c = master.Block(path, "c", logger=log.fmi3)
    for bad in (float("nan"), float("inf")):
        with pytest.raises(Exception):
            c.set(["task.w_angle"], [bad])
    assert "task.w_angle is not finite" in log.text(), log.text()
    assert c.get(["task.w_angle"]) == [500.0]
    c.init()
    c.set(["task.w_pos"], [3.0])
    assert c.get(["task.w_pos"]) == [3.0]
    with pytest.raises(Exception):
        c.fmu.setFloat64([15], [1.0])
    assert "value reference 15" in log.text(), log.text()
    c.close()
    rust = tmp_path / "rust.fmu"
    r = hetbo("export-fmu", WEIGHTS_EXP, "--out", rust)
    assert "the Rust cost of `cartpole`" in r.stdout, r.stdout
    assert "--cost script makes w_angle, w_omega, w_pos, w_vel tunable" in r.stdout, r.stdout
    assert not [v for v in read_model_description(str(rust)).modelVariables if v.name.startswith("task.")]
