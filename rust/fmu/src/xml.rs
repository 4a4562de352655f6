//! modelDescription.xml of each exported model, generated from the model's
//! own names, dimensions, bounds and step so that it cannot drift from the code.

use crate::error::{FmuError, Result};
use hetbo_mppi::{Builtin, Model};
use std::fmt::Write as _;

/// The FMI version an FMU archive declares (one per archive; the shared
/// library exports both APIs, `fmi2*` and `fmi3*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fmi {
    /// FMI 2.0 (`fmiVersion="2.0"`, `fmi2*` functions).
    V2,
    /// FMI 3.0 (`fmiVersion="3.0"`, `fmi3*` functions).
    V3,
}

impl Fmi {
    /// The `fmiVersion` attribute value.
    pub fn version(self) -> &'static str {
        match self {
            Fmi::V2 => "2.0",
            Fmi::V3 => "3.0",
        }
    }
}

/// The FMUs `scripts/build_fmu.sh` packs: (file stem, model, state support,
/// FMI version). The FMI 3.0 archives carry the suffix `_fmi3`.
pub const FMU_MODELS: [(&str, &str, bool, Fmi); 10] = [
    ("pendulum", "pendulum", true, Fmi::V2),
    ("cartpole", "cartpole", true, Fmi::V2),
    ("acrobot", "acrobot", true, Fmi::V2),
    ("unicycle", "unicycle", true, Fmi::V2),
    ("pendulum_nostate", "pendulum", false, Fmi::V2),
    ("pendulum_fmi3", "pendulum", true, Fmi::V3),
    ("cartpole_fmi3", "cartpole", true, Fmi::V3),
    ("acrobot_fmi3", "acrobot", true, Fmi::V3),
    ("unicycle_fmi3", "unicycle", true, Fmi::V3),
    ("pendulum_nostate_fmi3", "pendulum", false, Fmi::V3),
];

/// FMI name of action `i`: the model's action name, with `_cmd` appended
/// when a state has the same name (the unicycle's `v`, `omega`).
pub fn input_name(m: &Builtin, i: usize) -> String {
    let n = m.action_names()[i];
    if m.state_names().contains(&n) {
        format!("{n}_cmd")
    } else {
        n.to_string()
    }
}

/// GUID of a model + state-support variant, e.g. `hetbo:1:pendulum:state`.
pub fn guid(model: &str, state_support: bool) -> String {
    format!(
        "hetbo:1:{model}:{}",
        if state_support { "state" } else { "nostate" }
    )
}

/// Parses a GUID made by [`guid`].
pub fn parse_guid(g: &str) -> Result<(Builtin, bool)> {
    let parts: Vec<&str> = g.split(':').collect();
    match parts.as_slice() {
        ["hetbo", "1", model, support @ ("state" | "nostate")] => {
            Ok((Builtin::from_name(model)?, *support == "state"))
        }
        _ => Err(FmuError::BadGuid {
            term: "GUID",
            token: g.to_string(),
        }),
    }
}

/// modelIdentifier (and .so name): `hetbo_<model>` plus `_nostate` for the
/// variant without FMU state support.
pub fn model_identifier(model: &str, state_support: bool) -> String {
    if state_support {
        format!("hetbo_{model}")
    } else {
        format!("hetbo_{model}_nostate")
    }
}

/// The unit of a built-in model's state or action, by its name: angles in
/// rad, lengths in m, their rates per s, torques in N.m, forces in N.
pub fn unit_of(name: &str) -> Option<&'static str> {
    Some(match name {
        "theta" | "theta1" | "theta2" | "yaw" => "rad",
        "theta_dot" | "theta1_dot" | "theta2_dot" | "omega" => "rad/s",
        "x" | "y" => "m",
        "x_dot" | "v" => "m/s",
        "torque" | "elbow_torque" => "N.m",
        "force" => "N",
        _ => return None,
    })
}

/// The unit of state `i` of `m`.
fn state_unit(m: &Builtin, i: usize) -> Result<&'static str> {
    let n = m.state_names()[i];
    unit_of(n)
        .ok_or_else(|| FmuError::Resource(format!("no unit known for state `{n}` of {}", m.name())))
}

/// The unit of action `i` of `m`.
fn action_unit(m: &Builtin, i: usize) -> Result<&'static str> {
    let n = m.action_names()[i];
    unit_of(n).ok_or_else(|| {
        FmuError::Resource(format!("no unit known for action `{n}` of {}", m.name()))
    })
}

/// `<UnitDefinitions>` of the units in `used` (SI base-unit exponents; the
/// element is the same in FMI 2.0 and 3.0).
fn unit_definitions(out: &mut String, used: &[&str]) {
    const UNITS: [(&str, &str); 8] = [
        ("1", ""),
        ("s", " s=\"1\""),
        ("rad", " rad=\"1\""),
        ("rad/s", " s=\"-1\" rad=\"1\""),
        ("m", " m=\"1\""),
        ("m/s", " m=\"1\" s=\"-1\""),
        ("N", " kg=\"1\" m=\"1\" s=\"-2\""),
        ("N.m", " kg=\"1\" m=\"2\" s=\"-2\""),
    ];
    let _ = writeln!(out, "  <UnitDefinitions>");
    for (name, base) in UNITS {
        if !used.contains(&name) {
            continue;
        }
        if base.is_empty() {
            let _ = writeln!(out, "    <Unit name=\"{name}\"/>");
        } else {
            let _ = writeln!(out, "    <Unit name=\"{name}\"><BaseUnit{base}/></Unit>");
        }
    }
    let _ = writeln!(out, "  </UnitDefinitions>");
}

/// `<LogCategories>`: the categories of the messages this library sends.
fn log_categories(out: &mut String) {
    let _ = writeln!(out, "  <LogCategories>");
    for (n, d) in [
        ("logAll", "one message per doStep when debug logging is on"),
        ("logStatusError", "a call refused or failed: what, and why"),
        (
            "logStatusFatal",
            "an internal error; the instance cannot be used further",
        ),
    ] {
        let _ = writeln!(out, "    <Category name=\"{n}\" description=\"{d}\"/>");
    }
    let _ = writeln!(out, "  </LogCategories>");
}

/// Stop time of the plants' default experiment (s).
pub const PLANT_STOP_TIME: f64 = 10.0;

/// `<DefaultExperiment>` from `start` 0 to `stop` in steps of `dt`.
fn default_experiment(out: &mut String, stop: f64, dt: f64) {
    let _ = writeln!(
        out,
        "  <DefaultExperiment startTime=\"0.0\" stopTime=\"{stop:?}\" stepSize=\"{dt:?}\"/>"
    );
}

/// The units a plant's variables use, time included.
fn plant_units(m: &Builtin) -> Result<Vec<&'static str>> {
    let mut u = vec!["s"];
    for i in 0..m.state_dim() {
        u.push(state_unit(m, i)?);
    }
    for i in 0..m.action_dim() {
        u.push(action_unit(m, i)?);
    }
    Ok(u)
}

fn real(
    out: &mut String,
    name: &str,
    vr: usize,
    causality: &str,
    variability: &str,
    unit: &str,
    desc: &str,
) {
    let _ = writeln!(
        out,
        "    <ScalarVariable name=\"{name}\" valueReference=\"{vr}\" causality=\"{causality}\" \
         variability=\"{variability}\" description=\"{desc}\">"
    );
    let _ = writeln!(out, "      <Real unit=\"{unit}\"/>");
    let _ = writeln!(out, "    </ScalarVariable>");
}

#[allow(clippy::too_many_arguments)] // one XML attribute each
fn real_start(
    out: &mut String,
    bounds: &str,
    name: &str,
    vr: usize,
    causality: &str,
    variability: &str,
    initial: &str,
    start: f64,
    desc: &str,
) {
    let _ = writeln!(
        out,
        "    <ScalarVariable name=\"{name}\" valueReference=\"{vr}\" causality=\"{causality}\" \
         variability=\"{variability}\"{initial} description=\"{desc}\">"
    );
    let _ = writeln!(out, "      <Real start=\"{start:?}\"{bounds}/>");
    let _ = writeln!(out, "    </ScalarVariable>");
}

/// The modelDescription.xml of `model` (with or without FMU state support).
pub fn model_description(model: &str, state_support: bool) -> Result<String> {
    let m = Builtin::from_name(model)?;
    let (nx, nu) = (m.state_dim(), m.action_dim());
    let (lo, hi) = m.action_bounds();
    let id = model_identifier(model, state_support);
    let flag = if state_support { "true" } else { "false" };
    let mut x = String::new();
    let _ = writeln!(x, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
    let _ = writeln!(
        x,
        "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"hetbo {model}\" guid=\"{}\" \
         description=\"hetbo built-in {model} model (hetbo-mppi), one model step every {dt:?} s\" \
         generationTool=\"hetbo-fmu {ver}\" variableNamingConvention=\"flat\" numberOfEventIndicators=\"0\">",
        guid(model, state_support),
        dt = m.dt(),
        ver = env!("CARGO_PKG_VERSION"),
    );
    let _ = writeln!(
        x,
        "  <CoSimulation modelIdentifier=\"{id}\" canHandleVariableCommunicationStepSize=\"true\" \
         canGetAndSetFMUstate=\"{flag}\" canSerializeFMUstate=\"{flag}\" \
         canNotUseMemoryManagementFunctions=\"true\"/>"
    );
    let units = plant_units(&m)?;
    unit_definitions(&mut x, &units);
    log_categories(&mut x);
    default_experiment(&mut x, PLANT_STOP_TIME, m.dt());
    let _ = writeln!(x, "  <ModelVariables>");
    for (i, n) in m.state_names().iter().enumerate() {
        real(
            &mut x,
            n,
            i,
            "output",
            "continuous",
            state_unit(&m, i)?,
            &format!("state {i} ({n})"),
        );
    }
    for i in 0..nu {
        real_start(
            &mut x,
            &format!(
                " min=\"{:?}\" max=\"{:?}\" unit=\"{}\"",
                lo[i],
                hi[i],
                action_unit(&m, i)?
            ),
            &input_name(&m, i),
            nx + i,
            "input",
            "continuous",
            "",
            0.0,
            &format!("action {i}, clamped to [{:?}, {:?}]", lo[i], hi[i]),
        );
    }
    let init = m.initial_state();
    for (i, n) in m.state_names().iter().enumerate() {
        real_start(
            &mut x,
            &format!(" unit=\"{}\"", state_unit(&m, i)?),
            &format!("{n}_init"),
            nx + nu + i,
            "parameter",
            "fixed",
            " initial=\"exact\"",
            init[i],
            &format!("initial value of {n}"),
        );
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    // A state output moves only in doStep: no input reaches it at the same instant.
    let _ = writeln!(x, "    <Outputs>");
    for i in 0..nx {
        let _ = writeln!(x, "      <Unknown index=\"{}\" dependencies=\"\"/>", i + 1);
    }
    let _ = writeln!(x, "    </Outputs>");
    let _ = writeln!(x, "    <InitialUnknowns>");
    for i in 0..nx {
        let _ = writeln!(x, "      <Unknown index=\"{}\"/>", i + 1);
    }
    let _ = writeln!(x, "    </InitialUnknowns>");
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    Ok(x)
}

/// The value reference of FMI 3.0's independent variable `time`: the one
/// after the FMI 2.0 variables (2·nx + nu), so both versions share the
/// references `0..2nx+nu`.
pub fn time_value_reference(m: &Builtin) -> u32 {
    (2 * m.state_dim() + m.action_dim()) as u32
}

fn float64(
    out: &mut String,
    name: &str,
    vr: usize,
    causality: &str,
    variability: &str,
    extra: &str,
    desc: &str,
) {
    let _ = writeln!(
        out,
        "    <Float64 name=\"{name}\" valueReference=\"{vr}\" causality=\"{causality}\" \
         variability=\"{variability}\"{extra} description=\"{desc}\"/>"
    );
}

/// The FMI 3.0 modelDescription.xml of `model`: the same variables and value
/// references as [`model_description`] as `Float64`, plus the independent
/// variable `time` ([`time_value_reference`]).
pub fn model_description3(model: &str, state_support: bool) -> Result<String> {
    let m = Builtin::from_name(model)?;
    let (nx, nu) = (m.state_dim(), m.action_dim());
    let (lo, hi) = m.action_bounds();
    let id = model_identifier(model, state_support);
    let flag = if state_support { "true" } else { "false" };
    let mut x = String::new();
    let _ = writeln!(x, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
    let _ = writeln!(
        x,
        "<fmiModelDescription fmiVersion=\"3.0\" modelName=\"hetbo {model}\" instantiationToken=\"{}\" \
         description=\"hetbo built-in {model} model (hetbo-mppi), one model step every {dt:?} s\" \
         generationTool=\"hetbo-fmu {ver}\" variableNamingConvention=\"flat\">",
        guid(model, state_support),
        dt = m.dt(),
        ver = env!("CARGO_PKG_VERSION"),
    );
    // No Event Mode, no early return, no intermediate update: a step is h/dt
    // model steps, so the internal step is fixed at the model's dt.
    let _ = writeln!(
        x,
        "  <CoSimulation modelIdentifier=\"{id}\" canHandleVariableCommunicationStepSize=\"true\" \
         fixedInternalStepSize=\"{dt:?}\" canGetAndSetFMUState=\"{flag}\" canSerializeFMUState=\"{flag}\" \
         hasEventMode=\"false\" mightReturnEarlyFromDoStep=\"false\" providesIntermediateUpdate=\"false\"/>",
        dt = m.dt(),
    );
    let units = plant_units(&m)?;
    unit_definitions(&mut x, &units);
    log_categories(&mut x);
    default_experiment(&mut x, PLANT_STOP_TIME, m.dt());
    let _ = writeln!(x, "  <ModelVariables>");
    float64(
        &mut x,
        "time",
        time_value_reference(&m) as usize,
        "independent",
        "continuous",
        " unit=\"s\"",
        "simulation time (s)",
    );
    for (i, n) in m.state_names().iter().enumerate() {
        float64(
            &mut x,
            n,
            i,
            "output",
            "continuous",
            &format!(" unit=\"{}\"", state_unit(&m, i)?),
            &format!("state {i} ({n})"),
        );
    }
    for i in 0..nu {
        float64(
            &mut x,
            &input_name(&m, i),
            nx + i,
            "input",
            "continuous",
            &format!(
                " start=\"0.0\" min=\"{:?}\" max=\"{:?}\" unit=\"{}\"",
                lo[i],
                hi[i],
                action_unit(&m, i)?
            ),
            &format!("action {i}, clamped to [{:?}, {:?}]", lo[i], hi[i]),
        );
    }
    let init = m.initial_state();
    for (i, n) in m.state_names().iter().enumerate() {
        float64(
            &mut x,
            &format!("{n}_init"),
            nx + nu + i,
            "parameter",
            "fixed",
            &format!(
                " initial=\"exact\" start=\"{:?}\" unit=\"{}\"",
                init[i],
                state_unit(&m, i)?
            ),
            &format!("initial value of {n}"),
        );
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    for i in 0..nx {
        let _ = writeln!(x, "    <Output valueReference=\"{i}\" dependencies=\"\"/>");
    }
    for i in 0..nx {
        let _ = writeln!(x, "    <InitialUnknown valueReference=\"{i}\"/>");
    }
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    Ok(x)
}

/// The instantiation token of a controller FMU: FNV-1a of its
/// `controller.json`, so a description and resources from different
/// exports are caught at instantiation.
pub fn controller_guid(spec_json: &str) -> String {
    format!(
        "hetbo:1:mppi:{:016x}",
        hetbo_seed::fnv1a(spec_json.as_bytes())
    )
}

/// modelIdentifier (and .so name) of every controller FMU.
pub const CONTROLLER_IDENTIFIER: &str = "hetbo_mppi";

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// What a controller variable holds: a real with its unit and bounds, or a
/// whole number with its range (horizon, rollouts, seed).
enum Value {
    Real {
        start: Option<f64>,
        min: Option<f64>,
        max: Option<f64>,
        unit: &'static str,
    },
    Int {
        start: u64,
        min: u64,
        max: u64,
    },
}

/// One controller variable as both descriptions need it.
struct CtrlVarDesc {
    name: String,
    causality: &'static str,
    variability: &'static str,
    value: Value,
    desc: String,
}

/// The task parameters' variables of a script cost (none for a built-in
/// one): tunable reals after `time`'s reference, without a unit (a weight's
/// unit is the task's business).
fn task_param_vars(spec: &hetbo_control::ControllerSpec) -> Vec<CtrlVarDesc> {
    let hetbo_control::CostSource::Script { experiment } = &spec.cost else {
        return Vec::new();
    };
    crate::controller::task_param_names(spec)
        .into_iter()
        .zip(&spec.task_params)
        .map(|(name, (p, v))| CtrlVarDesc {
            name,
            causality: "parameter",
            variability: "tunable",
            value: Value::Real {
                start: Some(*v),
                min: None,
                max: None,
                unit: "",
            },
            desc: format!(
                "task parameter p.{p} of the Lua cost of resources/scripts/{experiment}; the next doStep optimises the cost at it"
            ),
        })
        .collect()
}

fn controller_vars(spec: &hetbo_control::ControllerSpec, fmi: Fmi) -> Result<Vec<CtrlVarDesc>> {
    use crate::controller::{SEED_MAX, SIZE_MAX};
    let m = Builtin::from_name(&spec.model)?;
    let mut v = Vec::new();
    for (i, a) in spec.action_names.iter().enumerate() {
        v.push(CtrlVarDesc {
            name: a.clone(),
            causality: "output",
            variability: "discrete",
            value: Value::Real {
                start: None,
                min: spec.action_lo.get(i).copied().filter(|x| x.is_finite()),
                max: spec.action_hi.get(i).copied().filter(|x| x.is_finite()),
                unit: action_unit(&m, i)?,
            },
            desc: format!("action {i}: MPPI's a*_0 of the last doStep, held until the next"),
        });
    }
    for (i, o) in spec.obs_names.iter().enumerate() {
        v.push(CtrlVarDesc {
            name: o.clone(),
            causality: "input",
            variability: "continuous",
            value: Value::Real {
                start: Some(0.0),
                min: None,
                max: None,
                unit: state_unit(&m, i)?,
            },
            desc: format!("observation {i}, the state MPPI rolls out from at the next doStep"),
        });
    }
    v.push(CtrlVarDesc {
        name: "lambda".into(),
        causality: "parameter",
        variability: "tunable",
        value: Value::Real {
            start: Some(spec.lambda),
            min: None,
            max: None,
            unit: "1",
        },
        desc: "MPPI temperature lambda > 0 (in units of the task cost)".into(),
    });
    for (i, n) in crate::controller::sigma_names(spec).into_iter().enumerate() {
        v.push(CtrlVarDesc {
            name: n,
            causality: "parameter",
            variability: "tunable",
            value: Value::Real {
                start: Some(spec.sigma[i]),
                min: None,
                max: None,
                unit: action_unit(&m, i)?,
            },
            desc: format!("control noise sigma_eps > 0 of action {i}"),
        });
    }
    // FMI 2.0 Integer is 32-bit: its seeds end at 2^31 - 1.
    let seed_max = match fmi {
        Fmi::V2 => SEED_MAX.min(i32::MAX as u64),
        Fmi::V3 => SEED_MAX,
    };
    if spec.seed > seed_max {
        return Err(FmuError::Controller(format!(
            "seed {} does not fit FMI {}'s seed parameter [0, {seed_max}]",
            spec.seed,
            fmi.version()
        )));
    }
    for (n, start, min, max, d) in [
        (
            "horizon",
            spec.horizon as u64,
            1,
            SIZE_MAX,
            "horizon T; T x M must fit the memory cap",
        ),
        (
            "rollouts",
            spec.rollouts as u64,
            1,
            SIZE_MAX,
            "rollouts M; T x M must fit the memory cap",
        ),
        ("seed", spec.seed, 0, seed_max, "seed of the control noise"),
    ] {
        if start < min || start > max {
            return Err(FmuError::Controller(format!(
                "{n} = {start} is outside [{min}, {max}]"
            )));
        }
        v.push(CtrlVarDesc {
            name: n.into(),
            causality: "parameter",
            variability: "fixed",
            value: Value::Int { start, min, max },
            desc: d.into(),
        });
    }
    Ok(v)
}

/// The attributes of a real: start, bounds, unit.
fn real_attrs(start: Option<f64>, min: Option<f64>, max: Option<f64>, unit: &str) -> String {
    let mut s = String::new();
    if let Some(x) = start {
        let _ = write!(s, " start=\"{x:?}\"");
    }
    if let Some(x) = min {
        let _ = write!(s, " min=\"{x:?}\"");
    }
    if let Some(x) = max {
        let _ = write!(s, " max=\"{x:?}\"");
    }
    if !unit.is_empty() {
        let _ = write!(s, " unit=\"{unit}\"");
    }
    s
}

/// The modelDescription.xml of a controller FMU (`fmi` 2.0 or 3.0) for a
/// spec whose `controller.json` text is `spec_json`, stepping every `dt`
/// seconds, with a default experiment that stops at `stop` seconds.
pub fn controller_description(
    spec: &hetbo_control::ControllerSpec,
    spec_json: &str,
    dt: f64,
    stop: f64,
    fmi: Fmi,
) -> Result<String> {
    let token = controller_guid(spec_json);
    let vars = controller_vars(spec, fmi)?;
    let task_vars = task_param_vars(spec);
    let cost = match &spec.cost {
        hetbo_control::CostSource::Builtin => format!("the Rust cost of {}", spec.model),
        hetbo_control::CostSource::Script { experiment } => {
            format!("the Lua task of resources/scripts/{experiment}")
        }
    };
    let about = esc(&format!(
        "hetbo MPPI controller of {}: rollout model {}, {cost}; one control step of {dt:?} s per doStep",
        spec.name, spec.model
    ));
    let name = esc(&format!("hetbo MPPI {}", spec.name));
    let ver = env!("CARGO_PKG_VERSION");
    let mut x = String::new();
    let _ = writeln!(x, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
    match fmi {
        Fmi::V2 => {
            let _ = writeln!(
                x,
                "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"{name}\" guid=\"{token}\" \
                 description=\"{about}\" generationTool=\"hetbo {ver}\" \
                 variableNamingConvention=\"flat\" numberOfEventIndicators=\"0\">"
            );
            let _ = writeln!(
                x,
                "  <CoSimulation modelIdentifier=\"{CONTROLLER_IDENTIFIER}\" \
                 canHandleVariableCommunicationStepSize=\"false\" canGetAndSetFMUstate=\"true\" \
                 canSerializeFMUstate=\"true\" canNotUseMemoryManagementFunctions=\"true\"/>"
            );
        }
        Fmi::V3 => {
            let _ = writeln!(
                x,
                "<fmiModelDescription fmiVersion=\"3.0\" modelName=\"{name}\" instantiationToken=\"{token}\" \
                 description=\"{about}\" generationTool=\"hetbo {ver}\" variableNamingConvention=\"flat\">"
            );
            let _ = writeln!(
                x,
                "  <CoSimulation modelIdentifier=\"{CONTROLLER_IDENTIFIER}\" \
                 canHandleVariableCommunicationStepSize=\"false\" fixedInternalStepSize=\"{dt:?}\" \
                 canGetAndSetFMUState=\"true\" canSerializeFMUState=\"true\" hasEventMode=\"false\" \
                 mightReturnEarlyFromDoStep=\"false\" providesIntermediateUpdate=\"false\"/>"
            );
        }
    }
    let mut units = vec!["s"];
    for d in &vars {
        if let Value::Real { unit, .. } = d.value {
            if !unit.is_empty() {
                units.push(unit);
            }
        }
    }
    unit_definitions(&mut x, &units);
    log_categories(&mut x);
    default_experiment(&mut x, stop, dt);
    let _ = writeln!(x, "  <ModelVariables>");
    if fmi == Fmi::V3 {
        let _ = writeln!(
            x,
            "    <Float64 name=\"time\" valueReference=\"{}\" causality=\"independent\" \
             variability=\"continuous\" unit=\"s\" description=\"simulation time (s)\"/>",
            vars.len()
        );
    }
    // `time` (FMI 3.0) has the reference after `vars`, the task
    // parameters those after it, in both versions.
    let time_vr = vars.len();
    let numbered = vars.iter().enumerate().chain(
        task_vars
            .iter()
            .enumerate()
            .map(|(i, d)| (time_vr + 1 + i, d)),
    );
    for (vr, d) in numbered {
        let initial = if d.causality == "parameter" {
            " initial=\"exact\""
        } else {
            ""
        };
        let (n, desc) = (esc(&d.name), esc(&d.desc));
        let (ty, attrs) = match (&d.value, fmi) {
            (
                Value::Real {
                    start,
                    min,
                    max,
                    unit,
                },
                Fmi::V2,
            ) => ("Real", real_attrs(*start, *min, *max, unit)),
            (
                Value::Real {
                    start,
                    min,
                    max,
                    unit,
                },
                Fmi::V3,
            ) => ("Float64", real_attrs(*start, *min, *max, unit)),
            (Value::Int { start, min, max }, Fmi::V2) => (
                "Integer",
                format!(" start=\"{start}\" min=\"{min}\" max=\"{max}\""),
            ),
            (Value::Int { start, min, max }, Fmi::V3) => (
                "UInt64",
                format!(" start=\"{start}\" min=\"{min}\" max=\"{max}\""),
            ),
        };
        match fmi {
            Fmi::V2 => {
                let _ = writeln!(
                    x,
                    "    <ScalarVariable name=\"{n}\" valueReference=\"{vr}\" causality=\"{}\" \
                     variability=\"{}\"{initial} description=\"{desc}\">",
                    d.causality, d.variability
                );
                let _ = writeln!(x, "      <{ty}{attrs}/>");
                let _ = writeln!(x, "    </ScalarVariable>");
            }
            Fmi::V3 => {
                let _ = writeln!(
                    x,
                    "    <{ty} name=\"{n}\" valueReference=\"{vr}\" causality=\"{}\" \
                     variability=\"{}\"{initial}{attrs} description=\"{desc}\"/>",
                    d.causality, d.variability
                );
            }
        }
    }
    let _ = writeln!(x, "  </ModelVariables>");
    // The action is the one computed at the last doStep, held: no input
    // reaches it at the same instant, at initialization neither (it is 0).
    let _ = writeln!(x, "  <ModelStructure>");
    let nu = spec.action_names.len();
    match fmi {
        Fmi::V2 => {
            let _ = writeln!(x, "    <Outputs>");
            for i in 0..nu {
                let _ = writeln!(x, "      <Unknown index=\"{}\" dependencies=\"\"/>", i + 1);
            }
            let _ = writeln!(x, "    </Outputs>");
            let _ = writeln!(x, "    <InitialUnknowns>");
            for i in 0..nu {
                let _ = writeln!(x, "      <Unknown index=\"{}\" dependencies=\"\"/>", i + 1);
            }
            let _ = writeln!(x, "    </InitialUnknowns>");
        }
        Fmi::V3 => {
            for i in 0..nu {
                let _ = writeln!(x, "    <Output valueReference=\"{i}\" dependencies=\"\"/>");
            }
            for i in 0..nu {
                let _ = writeln!(
                    x,
                    "    <InitialUnknown valueReference=\"{i}\" dependencies=\"\"/>"
                );
            }
        }
    }
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    Ok(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guid_round_trips() {
        for (_, model, st, _) in FMU_MODELS {
            let (m, s) = parse_guid(&guid(model, st)).unwrap();
            assert_eq!(m.name(), model);
            assert_eq!(s, st);
        }
        assert!(parse_guid("hetbo:2:pendulum:state").is_err());
        assert!(parse_guid("hetbo:1:nope:state").is_err());
    }

    #[test]
    fn description_names_every_variable() {
        let x = model_description("cartpole", false).unwrap();
        for n in [
            "\"x\"",
            "\"x_dot\"",
            "\"theta_dot\"",
            "\"force\"",
            "\"theta_init\"",
        ] {
            assert!(x.contains(n), "{n} missing");
        }
        assert!(x.contains("canGetAndSetFMUstate=\"false\""));
        assert!(x.contains("modelIdentifier=\"hetbo_cartpole_nostate\""));
    }

    /// Every real variable of every plant has a unit that is defined; the
    /// log categories and a complete default experiment are there; the
    /// outputs depend on no input at the same instant.
    #[test]
    fn plants_declare_units_categories_and_experiment() {
        for (_, model, st, fmi) in FMU_MODELS {
            let x = match fmi {
                Fmi::V2 => model_description(model, st).unwrap(),
                Fmi::V3 => model_description3(model, st).unwrap(),
            };
            let reals = x.matches("<Real").count() + x.matches("<Float64").count();
            assert!(reals > 0);
            assert_eq!(x.matches(" unit=\"").count(), reals, "{model}: {x}");
            for u in x.split(" unit=\"").skip(1) {
                let u = &u[..u.find('"').unwrap()];
                assert!(x.contains(&format!("<Unit name=\"{u}\"")), "{model}: {u}");
            }
            for c in ["logAll", "logStatusError", "logStatusFatal"] {
                assert!(x.contains(&format!("<Category name=\"{c}\"")), "{c}");
            }
            assert!(x.contains("stopTime=\"10.0\""), "{x}");
            assert!(!x.contains("<Unknown index=\"1\"/>") || fmi == Fmi::V2);
            assert!(x.contains("dependencies=\"\""));
        }
        let p = model_description("pendulum", true).unwrap();
        assert!(p.contains("name=\"theta\""));
        assert!(p.contains("<Real unit=\"rad\"/>"));
        assert!(p.contains("<Unit name=\"N.m\"><BaseUnit kg=\"1\" m=\"2\" s=\"-2\"/></Unit>"));
        for b in hetbo_mppi::BUILTIN_NAMES {
            let m = Builtin::from_name(b).unwrap();
            plant_units(&m).unwrap();
        }
    }

    /// horizon, rollouts and seed are integers with the ranges the FMU
    /// accepts; every real has a unit; the action depends on no input.
    #[test]
    fn controller_declares_integer_sizes_units_and_held_outputs() {
        let spec =
            hetbo_control::ControllerSpec::builtin("pendulum", 0.5, vec![2.0], 8, 16, 11).unwrap();
        let json = spec.to_json();
        let x3 = controller_description(&spec, &json, 0.05, 5.0, Fmi::V3).unwrap();
        assert!(x3.contains(
            "<UInt64 name=\"horizon\" valueReference=\"5\" causality=\"parameter\" variability=\"fixed\" initial=\"exact\" start=\"8\" min=\"1\" max=\"10000000\""
        ), "{x3}");
        assert!(x3.contains("<UInt64 name=\"seed\" valueReference=\"7\""));
        assert!(x3.contains("max=\"9007199254740991\""));
        assert!(x3.contains("<Output valueReference=\"0\" dependencies=\"\"/>"));
        assert!(x3.contains("stopTime=\"5.0\" stepSize=\"0.05\""));
        assert!(x3.contains("name=\"torque\"") && x3.contains("unit=\"N.m\""));
        assert_eq!(
            x3.matches(" unit=\"").count(),
            x3.matches("<Float64").count()
        );
        let x2 = controller_description(&spec, &json, 0.05, 5.0, Fmi::V2).unwrap();
        assert!(x2.contains("<Integer start=\"16\" min=\"1\" max=\"10000000\"/>"));
        assert!(x2.contains("<Integer start=\"11\" min=\"0\" max=\"2147483647\"/>"));
        assert!(x2.contains("<Unknown index=\"1\" dependencies=\"\"/>"));
        assert_eq!(x2.matches(" unit=\"").count(), x2.matches("<Real").count());
        assert!(x2.contains("<Category name=\"logAll\""));
        // A seed FMI 2.0's Integer cannot hold is an export error.
        let mut big = spec.clone();
        big.seed = 1 << 40;
        let e = controller_description(&big, &json, 0.05, 5.0, Fmi::V2).unwrap_err();
        assert!(e.to_string().contains("[0, 2147483647]"), "{e}");
        controller_description(&big, &json, 0.05, 5.0, Fmi::V3).unwrap();
    }

    /// With a script cost, each task parameter is a tunable real after
    /// `time`'s reference, named `task.<name>`, starting at the spec's
    /// value; every other variable keeps the reference it has with the
    /// built-in cost; a built-in cost declares none.
    #[test]
    fn controller_declares_task_parameters_after_the_old_references() {
        let rust =
            hetbo_control::ControllerSpec::builtin("cartpole", 1.0, vec![2.0], 10, 64, 5).unwrap();
        let mut spec = rust.clone();
        spec.cost = hetbo_control::CostSource::Script {
            experiment: "experiments/cartpole_weights.lua".into(),
        };
        spec.task_params = [
            ("w_angle", 50.0),
            ("w_omega", 1.0),
            ("w_pos", 0.25),
            ("w_vel", 1.0),
        ]
        .map(|(n, v)| (n.to_string(), v))
        .to_vec();
        let json = spec.to_json();
        for fmi in [Fmi::V2, Fmi::V3] {
            let old = controller_description(&rust, &rust.to_json(), 0.02, 4.0, fmi).unwrap();
            let new = controller_description(&spec, &json, 0.02, 4.0, fmi).unwrap();
            let names = [
                "force",
                "x",
                "x_dot",
                "theta",
                "theta_dot",
                "lambda",
                "sigma",
            ];
            let names = names.iter().chain(&["horizon", "rollouts", "seed"]);
            for (vr, n) in names.enumerate() {
                let tag = format!("name=\"{n}\" valueReference=\"{vr}\" ");
                assert!(old.contains(&tag) && new.contains(&tag), "{tag}");
            }
            assert!(!old.contains("task."), "{old}");
            let head = |p: &str, vr: u32| {
                format!(
                    "name=\"task.{p}\" valueReference=\"{vr}\" causality=\"parameter\" variability=\"tunable\" initial=\"exact\""
                )
            };
            for (p, vr, start) in [
                ("w_angle", 11, "50.0"),
                ("w_omega", 12, "1.0"),
                ("w_pos", 13, "0.25"),
                ("w_vel", 14, "1.0"),
            ] {
                let desc = format!("description=\"task parameter p.{p} of the Lua cost of resources/scripts/experiments/cartpole_weights.lua");
                match fmi {
                    Fmi::V3 => {
                        let want = format!("<Float64 {} start=\"{start}\" {desc}", head(p, vr));
                        assert!(new.contains(&want), "{want}\n{new}");
                    }
                    Fmi::V2 => {
                        let want = format!("<ScalarVariable {} {desc}", head(p, vr));
                        assert!(new.contains(&want), "{want}\n{new}");
                        let at = new.find(&want).unwrap();
                        let next = &new[at..][..new[at..].find("</ScalarVariable>").unwrap()];
                        assert!(
                            next.contains(&format!("<Real start=\"{start}\"/>")),
                            "{next}"
                        );
                    }
                }
            }
            assert_eq!(new.matches("name=\"task.").count(), 4);
            assert_eq!(new.contains("valueReference=\"10\""), fmi == Fmi::V3);
            if fmi == Fmi::V3 {
                assert!(new.contains("name=\"time\" valueReference=\"10\""));
            }
        }
        // A built-in cost: no task variables, whatever the spec carries.
        let mut b = spec.clone();
        b.cost = hetbo_control::CostSource::Builtin;
        let x = controller_description(&b, &b.to_json(), 0.02, 4.0, Fmi::V3).unwrap();
        assert!(!x.contains("task."), "{x}");
    }

    #[test]
    fn fmi3_description_shares_value_references_with_fmi2() {
        let x2 = model_description("cartpole", true).unwrap();
        let x3 = model_description3("cartpole", true).unwrap();
        assert!(x3.contains("fmiVersion=\"3.0\""));
        assert!(x3.contains("canGetAndSetFMUState=\"true\""));
        assert!(x3.contains("instantiationToken=\"hetbo:1:cartpole:state\""));
        // cartpole: nx = 4, nu = 1, so time is vr 9.
        assert!(x3.contains("name=\"time\" valueReference=\"9\" causality=\"independent\""));
        for (n, vr) in [("x", 0), ("theta_dot", 3), ("force", 4), ("theta_init", 7)] {
            let tag = format!("name=\"{n}\" valueReference=\"{vr}\"");
            assert!(x2.contains(&tag) && x3.contains(&tag), "{tag}");
        }
        let x3n = model_description3("pendulum", false).unwrap();
        assert!(x3n.contains("canGetAndSetFMUState=\"false\""));
        assert!(x3n.contains("modelIdentifier=\"hetbo_pendulum_nostate\""));
    }
}
