//! One module per subcommand: parse arguments, call the libraries, print.

pub mod bits;
pub mod formats;
