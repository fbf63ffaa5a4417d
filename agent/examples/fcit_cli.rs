//! Runs FCIT ([`ibc_agent::stats::fcit`]) on cases read as JSON, for the Python
//! parity tests and the side-by-side benchmark.
//!
//! ```text
//! cargo run -p ibc-agent --example fcit_cli -- INPUT.json [OUTPUT.json]
//! ```
//!
//! `INPUT.json` (`-` for stdin) is `{"cases": [CASE, ...]}` with
//! `CASE = {"x": M, "y": M, "z": M | null, "config": FcitConfig | absent,
//! "draws": Draws | absent, "repeat": int | absent}` and
//! `M = {"rows": int, "cols": int, "data": [row-major floats]}`. Without
//! `draws` the test draws from `config.seed`; with them it replays them
//! ([`ibc_agent::stats::fcit::test_with_draws`]). The output (stdout without
//! `OUTPUT.json`) is `{"results": [{"outcome": FcitOutcome, "seconds":
//! [per repeat]} | {"error": message}, ...]}`; `seconds` times the test
//! alone, JSON excluded.

use std::io::Read;
use std::process::ExitCode;
use std::time::Instant;

use ibc_agent::stats::fcit::{self, Draws, FcitConfig, FcitError, FcitOutcome, Matrix};
use serde::{Deserialize, Serialize};
use serde_json::json;

#[derive(Deserialize)]
struct Mat {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl Mat {
    fn view(&self) -> Result<Matrix<'_>, FcitError> {
        Matrix::new(&self.data, self.rows, self.cols)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Case {
    x: Mat,
    y: Mat,
    z: Option<Mat>,
    #[serde(default)]
    config: FcitConfig,
    draws: Option<Draws>,
    #[serde(default = "one")]
    repeat: usize,
}

fn one() -> usize {
    1
}

#[derive(Deserialize)]
struct Input {
    cases: Vec<Case>,
}

#[derive(Serialize)]
struct Timed {
    outcome: FcitOutcome,
    seconds: Vec<f64>,
}

fn run_case(case: &Case) -> Result<Timed, FcitError> {
    let (x, y) = (case.x.view()?, case.y.view()?);
    let z = case.z.as_ref().map(Mat::view).transpose()?;
    let mut seconds = Vec::new();
    let mut outcome = None;
    for _ in 0..case.repeat.max(1) {
        let start = Instant::now();
        let o = match &case.draws {
            Some(d) => fcit::test_with_draws(x, y, z, &case.config, d)?,
            None => fcit::test_detailed(x, y, z, &case.config)?,
        };
        seconds.push(start.elapsed().as_secs_f64());
        outcome = Some(o);
    }
    match outcome {
        Some(outcome) => Ok(Timed { outcome, seconds }),
        None => Err(FcitError::Config("no repeat ran".into())),
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(input_path) = args.first() else {
        eprintln!("usage: fcit_cli INPUT.json [OUTPUT.json]  (INPUT '-' reads stdin)");
        return ExitCode::from(2);
    };
    let text = if input_path == "-" {
        let mut s = String::new();
        std::io::stdin().read_to_string(&mut s).map(|_| s)
    } else {
        std::fs::read_to_string(input_path)
    };
    let input: Input = match text
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
    {
        Ok(i) => i,
        Err(e) => {
            eprintln!("fcit_cli: {input_path}: {e}");
            return ExitCode::FAILURE;
        }
    };
    let results: Vec<serde_json::Value> = input
        .cases
        .iter()
        .map(|case| match run_case(case) {
            Ok(t) => json!(t),
            Err(e) => json!({ "error": e.to_string() }),
        })
        .collect();
    let out = json!({ "results": results }).to_string();
    match args.get(1) {
        Some(path) => {
            if let Err(e) = std::fs::write(path, out) {
                eprintln!("fcit_cli: {path}: {e}");
                return ExitCode::FAILURE;
            }
        }
        None => println!("{out}"),
    }
    ExitCode::SUCCESS
}
