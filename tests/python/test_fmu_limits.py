"""The controller FMU (hetbo export-fmu) and the plant FMUs against values
and call sequences a master or a user may send: sizes whose memory would
abort the host, zero sizes, seeds from 2^53 on, integers through the real
functions, states of another export, steps a plant cannot take. Each is an
error with a log line naming what and why, and the process lives on; and
modelDescription.xml declares exactly what is accepted (types, ranges,
units, log categories, default experiment, output dependencies)."""

import json
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile

import pytest
from fmpy import read_model_description

from conftest import ROOT
from test_fmu_controller import EXPERIMENT, HETBO, PLANT2, PLANT3, TUNED, Log, built, ctrl, hetbo, scripts  # noqa: F401

sys.path.insert(0, str(ROOT / "scripts" / "fmu"))
import master  # noqa: E402

CAP = 4 << 30  # hetbo_mppi::MEMORY_CAP
# T = 10^7, M = 512 on the pendulum (nu = 1, no = 2), hetbo_mppi::memory_needed:
# 8 (T nu + M T (2 nu + 1 + no) + M (4 + no) + nu) bytes.
HUGE = 8 * (10**7 + 512 * 10**7 * 5 + 512 * 6 + 1)


def isolated(code: str, timeout=300):
    """Runs `code` (with master imported and Log defined) in a fresh
    Python, so an abort ends that process, not the test run; returns its
    exit code and the JSON it printed last."""
    prelude = textwrap.dedent(f"""
        import json, sys
        sys.path.insert(0, {str(ROOT / 'scripts' / 'fmu')!r})
        import master
        class Log:
            def __init__(self): self.lines = []
            def fmi3(self, env, status, category, message): self.lines.append((status, category.decode(), message.decode()))
            def fmi2(self, env, name, status, category, message): self.lines.append((status, category.decode(), message.decode()))
        def attempt(f):
            try:
                f()
                return "ok"
            except Exception as e:
                return "error"
    """)
    r = subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(code)], capture_output=True, text=True,
                       timeout=timeout, cwd=ROOT)
    out = r.stdout.strip().splitlines()
    return r.returncode, (json.loads(out[-1]) if out and r.returncode == 0 else r.stderr[-2000:])


@pytest.mark.parametrize("fmi", [3, 2])
def test_sizes_past_the_memory_cap_are_an_error_not_an_abort(ctrl, fmi):
    """horizon = 10^7 with rollouts = 512 used to be accepted at set and to
    abort the process at ExitInitializationMode (exit 134). Now the set is
    refused with the bytes, the instance initializes with its sizes, and
    the order M = 1, T = 10^7, M = 512 is refused at the last set."""
    code = f"""
        log = Log()
        c = master.Block({str(ctrl[('rust', fmi)])!r}, "c", logger=log.fmi{fmi})
        r = {{}}
        r["T"] = attempt(lambda: c.set(["horizon"], [10_000_000]))
        r["after"] = c.get(["horizon", "rollouts"])
        r["M1"] = attempt(lambda: c.set(["rollouts"], [1]))
        r["T2"] = attempt(lambda: c.set(["horizon"], [10_000_000]))
        r["M512"] = attempt(lambda: c.set(["rollouts"], [512]))
        c.set(["horizon", "rollouts"], [20, 512])
        c.init()
        c.set(["theta", "theta_dot"], [3.0, 0.0])
        c.step(0.0, 0.05)
        r["torque"] = c.get(["torque"])[0]
        r["log"] = log.lines
        c.close()
        print(json.dumps(r))
    """
    rc, r = isolated(code)
    assert rc == 0, r
    assert r["T"] == "error" and r["after"] == [20, 512]
    assert (r["M1"], r["T2"], r["M512"]) == ("ok", "ok", "error")
    errors = [m for s, cat, m in r["log"] if cat == "logStatusError"]
    assert any(f"needs {HUGE} bytes" in m and f"cap of {CAP} bytes" in m and "T = 10000000, M = 512" in m
               for m in errors), errors
    assert abs(r["torque"]) <= 2.0


def test_the_cli_refuses_sizes_past_the_memory_cap(built, tmp_path):
    """export-fmu, episode and run check the same cap before building a
    controller: an error naming the bytes, not an allocation abort."""
    big = ["--horizon", "10000000", "--rollouts", "512"]
    r = hetbo("export-fmu", EXPERIMENT, *big, "--out", tmp_path / "x.fmu", check=False)
    assert r.returncode == 1, (r.returncode, r.stderr)
    assert f"needs {HUGE} bytes" in r.stderr and not (tmp_path / "x.fmu").exists()
    r = hetbo("episode", "pendulum", *big, "--steps", "1", check=False)
    assert r.returncode == 1 and f"needs {HUGE} bytes" in r.stderr, (r.returncode, r.stderr)
    exp = tmp_path / "scripts" / "experiments" / "big.lua"
    exp.parent.mkdir(parents=True)
    (tmp_path / "scripts" / "tasks").mkdir()
    (tmp_path / "scripts" / "tasks" / "pendulum.lua").write_text(
        (ROOT / "scripts" / "tasks" / "pendulum.lua").read_text())
    exp.write_text(textwrap.dedent("""\
        return experiment{
          task = require("tasks.pendulum"),
          plant = builtin("pendulum"),
          model = "pendulum",
          mppi = mppi{ horizon = 20, rollouts = 512, lambda = 0.05, sigma = 0.7 },
          search_space = search_space{ lambda = {0.01, 2}, horizon = {10, 10000000} },
          tuner = random{},
          iterations = 1, episodes = 1, steps = 5, seed = 1,
        }
    """))
    r = hetbo("run", exp, "--out", tmp_path / "run", check=False)
    assert r.returncode == 1, (r.returncode, r.stdout, r.stderr)
    assert "bytes" in r.stderr and "T = 10000000, M = 512" in r.stderr, r.stderr


@pytest.mark.parametrize("fmi", [3, 2])
def test_out_of_range_values_are_refused_at_set_with_a_log_line(ctrl, fmi):
    """0 for T or M used to be changed to 1 silently; seed = 2^53 was
    accepted; T, M and the seed were reals. Every value outside the declared
    range is an Error at set, with a log line; the declared ends are
    accepted."""
    md = read_model_description(str(ctrl[("rust", fmi)]))
    var = {v.name: v for v in md.modelVariables}
    ty = "UInt64" if fmi == 3 else "Integer"
    for n in ("horizon", "rollouts", "seed"):
        assert var[n].type == ty, (n, var[n].type)
    # Read from the XML itself: fmpy keeps no min/max of FMI 3.0 integers.
    root = ET.fromstring(zipfile.ZipFile(ctrl[("rust", fmi)]).read("modelDescription.xml"))
    rng = {}
    for sv in root.iter():
        name = sv.get("name")
        if name in ("horizon", "rollouts", "seed"):
            el = sv if fmi == 3 else sv.find("Integer")
            rng[name] = (int(el.get("min")), int(el.get("max")))
    assert rng["horizon"] == rng["rollouts"] == (1, 10_000_000)
    assert rng["seed"] == (0, 2**53 - 1 if fmi == 3 else 2**31 - 1)
    below = {"horizon": 0, "rollouts": 0, "seed": -1 if fmi == 2 else None}
    above = {"horizon": 10_000_001, "rollouts": 10_000_001, "seed": 2**53 if fmi == 3 else None}
    code = f"""
        log = Log()
        c = master.Block({str(ctrl[('rust', fmi)])!r}, "c", logger=log.fmi{fmi})
        rng, below, above = {rng!r}, {below!r}, {above!r}
        r = {{"refused": {{}}, "accepted": {{}}}}
        for n, (lo, hi) in rng.items():
            for v in (below[n], above[n]):
                if v is not None:
                    r["refused"][f"{{n}}={{v}}"] = attempt(lambda: c.set([n], [v]))
        # The declared ends, one at a time (T = 10^7 fits with M = 1).
        c.set(["rollouts"], [1])
        for n, (lo, hi) in rng.items():
            for v in (lo, hi):
                r["accepted"][f"{{n}}={{v}}"] = attempt(lambda: c.set([n], [v]))
            c.set([n], [lo])
        # A non-integer through the real functions of an integer variable.
        vr = c.vr["horizon"]
        setr = c.fmu.setFloat64 if c.v3 else c.fmu.setReal
        r["real"] = attempt(lambda: setr([vr], [2.5]))
        r["horizon"] = c.get(["horizon"])[0]
        r["log"] = log.lines
        c.fmu.freeInstance()
        print(json.dumps(r))
    """
    rc, r = isolated(code)
    assert rc == 0, r
    assert set(r["refused"].values()) == {"error"}, r["refused"]
    assert set(r["accepted"].values()) == {"ok"}, r["accepted"]
    text = "\n".join(m for _, _, m in r["log"])
    for k in r["refused"]:
        n, v = k.split("=")
        assert f"{n} = {v} is outside its range [{rng[n][0]}, " in text, (k, text)
    assert r["real"] == "error" and "variable `horizon` is an integer" in text, text
    assert r["horizon"] == 1


def test_a_state_of_another_export_is_refused_by_name(built, tmp_path):
    """A T = 10, M = 10 state restored into a T = 20, M = 512 export used to
    be taken (the instance then reported T = 10, M = 10, λ = 0.6). Now the
    deserialize is refused, naming both exports; the instance is unchanged."""
    small, big = tmp_path / "small.fmu", tmp_path / "big.fmu"
    hetbo("export-fmu", EXPERIMENT, "--lambda", "0.6", "--sigma", "0.7", "--horizon", "10", "--rollouts", "10",
          "--out", small)
    hetbo("export-fmu", EXPERIMENT, *TUNED, "--out", big)
    a = master.Block(small, "a")
    a.init()
    a.set(["theta", "theta_dot"], [3.0, 0.0])
    a.step(0.0, 0.05)
    blob = a.save()
    a.close()
    log = Log()
    b = master.Block(big, "b", logger=log.fmi3)
    b.init()
    with pytest.raises(Exception):
        b.load(blob)
    assert "T = 10, M = 10" in log.text() and "T = 20, M = 512" in log.text(), log.text()
    assert "it was saved by the controller FMU" in log.text()
    assert b.get(["horizon", "rollouts", "lambda"]) == [20, 512, 0.05]
    b.close()


def test_fmi2_messages_say_guid(ctrl, tmp_path):
    """FMI 2.0 calls the token the GUID; its messages say so."""
    src = zipfile.ZipFile(ctrl[("rust", 2)])
    path = tmp_path / "other.fmu"
    with zipfile.ZipFile(path, "w") as z:
        for n in src.namelist():
            data = src.read(n)
            if n == "resources/controller.json":
                data = data.replace(b'"seed": 7', b'"seed": 8')
            z.writestr(n, data)
    log = Log()
    with pytest.raises(Exception):
        master.Block(path, "c", logger=log.fmi2)
    assert "belongs to GUID" in log.text(), log.text()
    assert "instantiation token" not in log.text()


def _outputs(md):
    return [u.variable for u in md.outputs], md


@pytest.mark.parametrize("which", ["ctrl3", "ctrl2", "plant3", "plant2"])
def test_descriptions_carry_units_categories_experiment_and_dependencies(ctrl, which):
    path = {"ctrl3": ctrl[("rust", 3)], "ctrl2": ctrl[("rust", 2)], "plant3": PLANT3, "plant2": PLANT2}[which]
    md = read_model_description(str(path))
    units = {u.name for u in md.unitDefinitions}
    reals = [v for v in md.modelVariables if v.type in ("Real", "Float64")]
    assert reals and all(v.unit in units for v in reals), [(v.name, v.unit) for v in reals]
    if which.startswith("ctrl"):
        assert {v.name: v.unit for v in reals}["torque"] == "N.m"
        assert md.defaultExperiment.stopTime is not None and float(md.defaultExperiment.stopTime) == 200 * 0.05
    else:
        assert {v.name: v.unit for v in reals}["theta"] == "rad"
        assert float(md.defaultExperiment.stopTime) == 10.0
    assert float(md.defaultExperiment.startTime) == 0.0 and float(md.defaultExperiment.stepSize) == 0.05
    xml = zipfile.ZipFile(path).read("modelDescription.xml").decode()
    for c in ("logAll", "logStatusError", "logStatusFatal"):
        assert f'<Category name="{c}"' in xml
    # No output depends on an input at the same instant.
    assert md.outputs and all(u.dependencies == [] for u in md.outputs), [u.dependencies for u in md.outputs]


@pytest.mark.parametrize("plant", [PLANT3, PLANT2])
def test_a_plant_refuses_a_divisor_of_its_step_as_docs_fmu_md_says(built, plant):
    """docs/fmu.md used to say a plant may run at a divisor of the
    controller's step; hetbo's plants are discrete-time and take whole
    multiples of their step only. The doc says what the FMU does."""
    log = Log()
    p = master.Block(plant, "p", logger=log.fmi3 if "fmi3" in plant.name else log.fmi2)
    p.init()
    with pytest.raises(Exception):
        p.step(0.0, 0.025)
    assert "0.025 s is not a positive whole multiple of the model step 0.05 s" in log.text(), log.text()
    p.step(0.0, 0.1)
    p.close()
    doc = (ROOT / "docs" / "fmu.md").read_text()
    assert "a divisor of it" not in doc
    assert "refuses h = 0.025 s" in doc
