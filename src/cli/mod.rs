//! The binary's command line: one module per command, each with its clap `Args` and a `run`
//! that turns them into the library's options and prints the result.

pub mod advise;
pub mod bench;
pub mod calib;
pub mod calibrate;
pub mod demo;
pub mod eval;
pub mod infer;
pub mod listen;
pub mod pipeline_args;
pub mod progress;
pub mod report;
pub mod run;
pub mod sim;

use clap::builder::{PossibleValuesParser, TypedValueParser};
use nico_gaze::choice::UnknownChoice;
use std::str::FromStr;

/// A flag selecting one of a library enum's names: clap lists the names in help and errors.
pub fn one_of<T>(names: &'static [&'static str]) -> impl TypedValueParser<Value = T>
where
    T: FromStr<Err = UnknownChoice> + Clone + Send + Sync + 'static,
{
    PossibleValuesParser::new(names).try_map(|name| name.parse::<T>())
}
