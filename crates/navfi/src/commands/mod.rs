//! One module per subcommand: parse arguments, call the libraries, print.

pub mod bench;
pub mod bits;
pub mod campaign;
pub mod formats;
pub mod gridworld;
pub mod reproduce;
