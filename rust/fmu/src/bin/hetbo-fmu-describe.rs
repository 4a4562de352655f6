//! Writes the modelDescription.xml of one exported model to stdout:
//! `hetbo-fmu-describe <model> [--nostate] [--fmi3]` (FMI 2.0 unless
//! `--fmi3`), or `--list` for the FMUs `scripts/build_fmu.sh` packs
//! (`<file stem> <model> <modelIdentifier> <state|nostate> <2.0|3.0>`).

use hetbo_fmu::{model_description, model_description3, model_identifier, Fmi, FMU_MODELS};
use std::process::ExitCode;

const USAGE: &str = "usage: hetbo-fmu-describe <model> [--nostate] [--fmi3] | --list";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args == ["--list"] {
        for (stem, model, st, fmi) in FMU_MODELS {
            let kind = if st { "state" } else { "nostate" };
            println!(
                "{stem} {model} {} {kind} {}",
                model_identifier(model, st),
                fmi.version()
            );
        }
        return ExitCode::SUCCESS;
    }
    let (mut model, mut state, mut fmi) = (None, true, Fmi::V2);
    for a in &args {
        match a.as_str() {
            "--nostate" => state = false,
            "--fmi3" => fmi = Fmi::V3,
            m if !m.starts_with('-') && model.is_none() => model = Some(m),
            other => {
                eprintln!("hetbo-fmu-describe: unexpected argument `{other}`\n{USAGE}");
                return ExitCode::from(2);
            }
        }
    }
    let Some(model) = model else {
        eprintln!("{USAGE}");
        return ExitCode::from(2);
    };
    let xml = match fmi {
        Fmi::V2 => model_description(model, state),
        Fmi::V3 => model_description3(model, state),
    };
    match xml {
        Ok(x) => {
            print!("{x}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("hetbo-fmu-describe: {e}");
            ExitCode::FAILURE
        }
    }
}
