"""hetbo's controller and plant FMUs under FMI masters that are not hetbo's
or fmpy's: DNV's libcosim (libcosimpy, FMI 2.0) and the container of
Renault's fmu-manipulation-toolbox (`fmucontainer`, FMI 2.0 and 3.0), whose
checker (`fmutool -check`, schema and semantic checks) also reads every
description. In each master the controller swings the pendulum up and
holds it, and where the master's step order is one of hetbo's own masters'
(scripts/fmu/master.py) the actions and states are the same bits."""

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT
from test_fmu_controller import PLANT2, PLANT3, STEPS, H, built, ctrl, scripts  # noqa: F401

sys.path.insert(0, str(ROOT / "scripts" / "fmu"))
import master  # noqa: E402

VENV_BIN = Path(sys.executable).parent


def need(module: str, package: str):
    """Skips with the reason printed when a foreign master is not installed
    (scripts/requirements.txt pins it; scripts/setup_venv.sh installs it)."""
    if importlib.util.find_spec(module) is None:
        reason = f"{package} is not installed in {sys.prefix} (pip install -r scripts/requirements.txt)"
        print(f"SKIP: {reason}")
        pytest.skip(reason)


def held(states) -> float:
    """max |θ| over the last 2 s."""
    return max(abs(master.wrap(s[0])) for s in states[-40:])


def hetbo_jacobi(controller, plant, steps=STEPS):
    """hetbo's Jacobi order under fmpy (master.jacobi_loop)."""
    c, p = master.Block(controller, "c"), master.Block(plant, "p")
    c.init()
    p.init()
    try:
        return master.jacobi_loop(c, p, steps, H)
    finally:
        c.close()
        p.close()


# ---------------------------------------------------------------- checker

def fmutool_check(path):
    tool = VENV_BIN / "fmutool"
    r = subprocess.run([str(tool), "-input", str(path), "-check"], capture_output=True, text=True, timeout=300)
    return r


@pytest.mark.parametrize("which", ["rust3", "rust2", "lua3", "lua2", "pendulum", "pendulum_fmi3", "cartpole",
                                   "cartpole_fmi3", "acrobot_fmi3", "unicycle", "unicycle_fmi3",
                                   "pendulum_nostate_fmi3"])
def test_the_toolbox_checker_reports_nothing(ctrl, which):
    need("fmu_manipulation_toolbox", "fmu-manipulation-toolbox")
    if which[:-1] in ("rust", "lua"):
        path = ctrl[(which[:-1], int(which[-1]))]
    else:
        path = ROOT / "models" / "fmu" / f"{which}.fmu"
    r = fmutool_check(path)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    # Every line the checker logs is INFO: no WARNING, ERROR or CRITICAL.
    levels = {line.split("|")[0].strip() for line in out.splitlines() if "|" in line}
    assert levels == {"INFO"}, out
    assert "seems to be compliant" in out and "No semantic error" in out, out


# ---------------------------------------------------------------- libcosim

def libcosim_loop(controller, plant, steps=STEPS):
    """The closed loop in libcosim's fixed-step master: both slaves step,
    then libcosim moves the outputs to the connected inputs (a Jacobi
    order). Returns the actions and plant states after each step."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    cmd, pmd, obs, act = master.wiring(controller, plant)
    cvr = {v.name: v.valueReference for v in cmd.modelVariables}
    pvr = {v.name: v.valueReference for v in pmd.modelVariables}
    ex = CosimExecution.from_step_size(step_size=int(round(H * 1e9)))
    c = ex.add_local_slave(CosimLocalSlave(fmu_path=str(controller), instance_name="controller"))
    p = ex.add_local_slave(CosimLocalSlave(fmu_path=str(plant), instance_name="plant"))
    assert c >= 0 and p >= 0, "libcosim could not load the FMUs"
    # libcosim's C functions return 0 on success.
    for n in obs:
        assert ex.connect_real_variables(p, pvr[n], c, cvr[n]) == 0, n
    for n in act:
        assert ex.connect_real_variables(c, cvr[n], p, pvr[n]) == 0, n
    last = CosimObserver.create_last_value()
    ex.add_observer(last)
    actions, states = [], []
    for _ in range(steps):
        assert ex.step(), ex.status()
        actions.append(last.last_real_values(c, [cvr[n] for n in act]))
        states.append(last.last_real_values(p, [pvr[n] for n in obs]))
    del ex
    return {"actions": actions, "states": states}


@pytest.mark.parametrize("kind", ["rust", "lua"])
def test_libcosim_runs_the_closed_loop_like_hetbos_jacobi_master(ctrl, kind):
    need("libcosimpy", "libcosimpy")
    tr = libcosim_loop(ctrl[(kind, 2)], PLANT2)
    assert len(tr["actions"]) == STEPS
    assert held(tr["states"]) < 0.1, f"max |theta| over the last 2 s = {held(tr['states'])}"
    ref = hetbo_jacobi(ctrl[(kind, 2)], PLANT2)
    assert tr["actions"] == ref["actions"]
    assert tr["states"] == ref["states"]


# --------------------------------------------------------------- container

def toolbox_container(controller, plant, fmi: int, out_dir: Path) -> Path:
    """The controller and the plant wired in a container of the toolbox
    (fmucontainer from a CSV description), an FMU of FMI version `fmi`
    whose outputs are the action and the plant state."""
    cmd, pmd, obs, act = master.wiring(controller, plant)
    out_dir.mkdir(parents=True, exist_ok=True)
    shutil.copy(controller, out_dir / "controller.fmu")
    shutil.copy(plant, out_dir / "plant.fmu")
    rows = ["rule;from_fmu;from_port;to_fmu;to_port", "FMU;controller.fmu;;;", "FMU;plant.fmu;;;"]
    rows += [f"LINK;plant.fmu;{n};controller.fmu;{n}" for n in obs]
    rows += [f"LINK;controller.fmu;{n};plant.fmu;{n}" for n in act]
    rows += [f"OUTPUT;controller.fmu;{n};;act_{n}" for n in act]
    rows += [f"OUTPUT;plant.fmu;{n};;obs_{n}" for n in obs]
    (out_dir / "loop.csv").write_text("\n".join(rows) + "\n")
    r = subprocess.run([str(VENV_BIN / "fmucontainer"), "-container", f"loop.csv:{H}", "-fmu-directory",
                        str(out_dir), "-fmi", str(fmi), "-no-auto-input", "-no-auto-output", "-no-auto-link"],
                       capture_output=True, text=True, timeout=600)
    fmu = out_dir / "loop.fmu"
    assert r.returncode == 0 and fmu.exists(), r.stdout + r.stderr
    return fmu


def run_container(path, steps=STEPS):
    b = master.Block(path, "loop")
    try:
        b.init()
        names = b.names("output")
        act = [n for n in names if n.startswith("act_")]
        obs = [n for n in names if n.startswith("obs_")]
        actions, states = [], []
        for k in range(steps):
            b.step(k * H, H)
            actions.append(b.get(act))
            states.append(b.get(obs))
    finally:
        b.close()
    return {"actions": actions, "states": states}


@pytest.mark.parametrize("fmi", [3, 2])
def test_the_toolbox_container_runs_the_closed_loop(ctrl, fmi, tmp_path):
    need("fmu_manipulation_toolbox", "fmu-manipulation-toolbox")
    controller, plant = ctrl[("rust", fmi)], (PLANT3 if fmi == 3 else PLANT2)
    fmu = toolbox_container(controller, plant, fmi, tmp_path / "c")
    tr = run_container(fmu)
    assert held(tr["states"]) < 0.1, f"max |theta| over the last 2 s = {held(tr['states'])}"
    ref = hetbo_jacobi(controller, plant)
    assert tr["actions"] == ref["actions"]
    assert tr["states"] == ref["states"]
