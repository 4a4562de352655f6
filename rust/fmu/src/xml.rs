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
        _ => Err(FmuError::BadGuid(g.to_string())),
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

fn real(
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
        "    <ScalarVariable name=\"{name}\" valueReference=\"{vr}\" causality=\"{causality}\" \
         variability=\"{variability}\"{extra} description=\"{desc}\">"
    );
    let _ = writeln!(out, "      <Real/>");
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
    let _ = writeln!(
        x,
        "  <DefaultExperiment startTime=\"0.0\" stepSize=\"{:?}\"/>",
        m.dt()
    );
    let _ = writeln!(x, "  <ModelVariables>");
    for (i, n) in m.state_names().iter().enumerate() {
        real(
            &mut x,
            n,
            i,
            "output",
            "continuous",
            "",
            &format!("state {i} ({n})"),
        );
    }
    for i in 0..nu {
        real_start(
            &mut x,
            &format!(" min=\"{:?}\" max=\"{:?}\"", lo[i], hi[i]),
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
            "",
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
    let _ = writeln!(x, "    <Outputs>");
    for i in 0..nx {
        let _ = writeln!(x, "      <Unknown index=\"{}\"/>", i + 1);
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
    let _ = writeln!(
        x,
        "  <DefaultExperiment startTime=\"0.0\" stepSize=\"{:?}\"/>",
        m.dt()
    );
    let _ = writeln!(x, "  <ModelVariables>");
    float64(
        &mut x,
        "time",
        time_value_reference(&m) as usize,
        "independent",
        "continuous",
        "",
        "simulation time (s)",
    );
    for (i, n) in m.state_names().iter().enumerate() {
        float64(
            &mut x,
            n,
            i,
            "output",
            "continuous",
            "",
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
            &format!(" start=\"0.0\" min=\"{:?}\" max=\"{:?}\"", lo[i], hi[i]),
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
            &format!(" initial=\"exact\" start=\"{:?}\"", init[i]),
            &format!("initial value of {n}"),
        );
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    for i in 0..nx {
        let _ = writeln!(x, "    <Output valueReference=\"{i}\"/>");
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
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in spec_json.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("hetbo:1:mppi:{h:016x}")
}

/// modelIdentifier (and .so name) of every controller FMU.
pub const CONTROLLER_IDENTIFIER: &str = "hetbo_mppi";

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// One controller variable as both descriptions need it.
struct CtrlVarDesc {
    name: String,
    causality: &'static str,
    variability: &'static str,
    start: Option<f64>,
    min: Option<f64>,
    max: Option<f64>,
    desc: String,
}

fn controller_vars(spec: &hetbo_control::ControllerSpec) -> Vec<CtrlVarDesc> {
    let mut v = Vec::new();
    for (i, a) in spec.action_names.iter().enumerate() {
        v.push(CtrlVarDesc {
            name: a.clone(),
            causality: "output",
            variability: "discrete",
            start: None,
            min: spec.action_lo.get(i).copied().filter(|x| x.is_finite()),
            max: spec.action_hi.get(i).copied().filter(|x| x.is_finite()),
            desc: format!("action {i}: MPPI's a*_0 of the last doStep, held until the next"),
        });
    }
    for (i, o) in spec.obs_names.iter().enumerate() {
        v.push(CtrlVarDesc {
            name: o.clone(),
            causality: "input",
            variability: "continuous",
            start: Some(0.0),
            min: None,
            max: None,
            desc: format!("observation {i}, the state MPPI rolls out from at the next doStep"),
        });
    }
    v.push(CtrlVarDesc {
        name: "lambda".into(),
        causality: "parameter",
        variability: "tunable",
        start: Some(spec.lambda),
        min: None,
        max: None,
        desc: "MPPI temperature lambda > 0".into(),
    });
    for (i, n) in crate::controller::sigma_names(spec).into_iter().enumerate() {
        v.push(CtrlVarDesc {
            name: n,
            causality: "parameter",
            variability: "tunable",
            start: Some(spec.sigma[i]),
            min: None,
            max: None,
            desc: format!("control noise sigma_eps > 0 of action {i}"),
        });
    }
    for (n, val, d) in [
        (
            "horizon",
            spec.horizon as f64,
            "horizon T (whole number >= 1)",
        ),
        (
            "rollouts",
            spec.rollouts as f64,
            "rollouts M (whole number >= 1)",
        ),
        (
            "seed",
            spec.seed as f64,
            "seed of the control noise (whole number < 2^53)",
        ),
    ] {
        v.push(CtrlVarDesc {
            name: n.into(),
            causality: "parameter",
            variability: "fixed",
            start: Some(val),
            min: None,
            max: None,
            desc: d.into(),
        });
    }
    v
}

fn bounds_attr(d: &CtrlVarDesc) -> String {
    let mut s = String::new();
    if let Some(x) = d.start {
        let _ = write!(s, " start=\"{x:?}\"");
    }
    if let Some(x) = d.min {
        let _ = write!(s, " min=\"{x:?}\"");
    }
    if let Some(x) = d.max {
        let _ = write!(s, " max=\"{x:?}\"");
    }
    s
}

/// The modelDescription.xml of a controller FMU (`fmi` 2.0 or 3.0) for a
/// spec whose `controller.json` text is `spec_json`.
pub fn controller_description(
    spec: &hetbo_control::ControllerSpec,
    spec_json: &str,
    dt: f64,
    fmi: Fmi,
) -> String {
    let token = controller_guid(spec_json);
    let vars = controller_vars(spec);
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
    let _ = writeln!(
        x,
        "  <DefaultExperiment startTime=\"0.0\" stepSize=\"{dt:?}\"/>"
    );
    let _ = writeln!(x, "  <ModelVariables>");
    if fmi == Fmi::V3 {
        let _ = writeln!(
            x,
            "    <Float64 name=\"time\" valueReference=\"{}\" causality=\"independent\" \
             variability=\"continuous\" description=\"simulation time (s)\"/>",
            vars.len()
        );
    }
    for (vr, d) in vars.iter().enumerate() {
        let initial = if d.causality == "parameter" {
            " initial=\"exact\""
        } else {
            ""
        };
        let (n, desc) = (esc(&d.name), esc(&d.desc));
        match fmi {
            Fmi::V2 => {
                let _ = writeln!(
                    x,
                    "    <ScalarVariable name=\"{n}\" valueReference=\"{vr}\" causality=\"{}\" \
                     variability=\"{}\"{initial} description=\"{desc}\">",
                    d.causality, d.variability
                );
                let _ = writeln!(x, "      <Real{}/>", bounds_attr(d));
                let _ = writeln!(x, "    </ScalarVariable>");
            }
            Fmi::V3 => {
                let _ = writeln!(
                    x,
                    "    <Float64 name=\"{n}\" valueReference=\"{vr}\" causality=\"{}\" \
                     variability=\"{}\"{initial}{} description=\"{desc}\"/>",
                    d.causality,
                    d.variability,
                    bounds_attr(d)
                );
            }
        }
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    let nu = spec.action_names.len();
    match fmi {
        Fmi::V2 => {
            let _ = writeln!(x, "    <Outputs>");
            for i in 0..nu {
                let _ = writeln!(x, "      <Unknown index=\"{}\"/>", i + 1);
            }
            let _ = writeln!(x, "    </Outputs>");
            let _ = writeln!(x, "    <InitialUnknowns>");
            for i in 0..nu {
                let _ = writeln!(x, "      <Unknown index=\"{}\"/>", i + 1);
            }
            let _ = writeln!(x, "    </InitialUnknowns>");
        }
        Fmi::V3 => {
            for i in 0..nu {
                let _ = writeln!(x, "    <Output valueReference=\"{i}\"/>");
            }
            for i in 0..nu {
                let _ = writeln!(x, "    <InitialUnknown valueReference=\"{i}\"/>");
            }
        }
    }
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    x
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
