//! Writes the modelDescription.xml of one exported model to stdout:
//! `hetbo-fmu-describe <model> [--nostate]`, or `--list` for the FMUs
//! `scripts/build_fmu.sh` packs (`<file stem> <model> <modelIdentifier> <state|nostate>`).

use hetbo_fmu::{model_description, model_identifier, FMU_MODELS};
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>()
        .as_slice()
    {
        ["--list"] => {
            for (stem, model, st) in FMU_MODELS {
                let kind = if st { "state" } else { "nostate" };
                println!("{stem} {model} {} {kind}", model_identifier(model, st));
            }
            ExitCode::SUCCESS
        }
        [model] | [model, "--nostate"] => {
            let st = args.len() == 1;
            match model_description(model, st) {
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
        _ => {
            eprintln!("usage: hetbo-fmu-describe <model> [--nostate] | --list");
            ExitCode::from(2)
        }
    }
}
